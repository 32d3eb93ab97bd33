//! Generic random assemblies: 3 to 8 random parts, each glued onto a surface point of an earlier
//! one (sunk slightly into it), either freely or in mirrored pairs about x = 0 for symmetry.

use glam::{Affine3A, Quat, Vec3};
use rand::Rng;

use super::components::{cylinder, ellipsoid, extrusion, frustum, lathe, rounded_box, superquadric, torus};
use super::compose::mirrored;
use super::grid::{merge, transformed};
use super::profile;
use crate::mesh::TriMesh;

/// A random assembly about one unit across.
pub(crate) fn assembly(rng: &mut impl Rng) -> TriMesh {
    let symmetric = rng.random_bool(0.6);
    let count = if symmetric { 1 + 2 * rng.random_range(1..=3) } else { rng.random_range(3..=8) };
    let turn = if symmetric {
        Quat::from_rotation_x(rng.random_range(0.0..std::f32::consts::TAU))
    } else {
        random_rotation(rng)
    };
    let mut parts = vec![transformed(random_part(rng, symmetric), Affine3A::from_quat(turn))];
    while parts.len() < count {
        let parent = &parts[rng.random_range(0..parts.len())];
        let size = rng.random_range(0.3..0.8) * parent.bounds().max.distance(parent.bounds().min);
        let (p, n) = surface_point(rng, parent, symmetric);
        let child = random_part(rng, false);
        let child = attached(rng, child, size, p, n);
        if symmetric {
            parts.push(mirrored(child.clone()));
        }
        parts.push(child);
    }
    merge(parts)
}

/// A uniformly random rotation (Shoemake's method).
fn random_rotation(rng: &mut impl Rng) -> Quat {
    let [u, v, w]: [f32; 3] = std::array::from_fn(|_| rng.random());
    let (a, b) = ((1.0 - u).sqrt(), u.sqrt());
    let (v, w) = (std::f32::consts::TAU * v, std::f32::consts::TAU * w);
    Quat::from_xyzw(a * v.sin(), a * v.cos(), b * w.sin(), b * w.cos()).normalize()
}

/// A random part of random proportions, centred on its bounding box, bounding diagonal 1.
/// `symmetric` keeps to parts that are mirror-symmetric about x = 0 under any rotation about x.
fn random_part(rng: &mut impl Rng, symmetric: bool) -> TriMesh {
    let mut r = |lo: f32, hi: f32| rng.random_range(lo..hi);
    let dims = Vec3::new(r(0.2, 1.0), r(0.2, 1.0), r(0.2, 1.0));
    let m = match rng.random_range(0..if symmetric { 7 } else { 8 }) {
        0 => rounded_box(dims, rng.random_range(0.05..0.5) * dims.min_element()),
        1 => cylinder(dims.x, dims.y),
        2 => frustum(dims.x, dims.x * rng.random_range(0.0..0.9), dims.y),
        3 => ellipsoid(dims),
        4 => superquadric(dims, rng.random_range(0.2..2.5), rng.random_range(0.2..2.5)),
        5 => torus(dims.x, dims.x * rng.random_range(0.1..0.5)),
        6 => lathe(&profile::random_lathe(rng)),
        _ => {
            let outline = profile::random_outline(rng);
            let bevel = if rng.random_bool(0.5) { rng.random_range(0.05..0.3) } else { 0.0 };
            transformed(extrusion(&outline, dims.y, bevel), Affine3A::from_scale(Vec3::new(dims.x, 1.0, dims.z)))
        }
    };
    unit_diagonal(m)
}

/// `m` centred on its bounding box and scaled to a unit bounding diagonal.
pub(super) fn unit_diagonal(m: TriMesh) -> TriMesh {
    let b = m.bounds();
    transformed(
        m,
        Affine3A::from_scale(Vec3::splat(1.0 / b.max.distance(b.min))) * Affine3A::from_translation(-b.center()),
    )
}

/// A random vertex of `m` and its normal; with `symmetric`, the one farthest from x = 0 out of a
/// few draws, reflected to the +x side (its mirror image is on the mirrored twin).
pub(super) fn surface_point(rng: &mut impl Rng, m: &TriMesh, symmetric: bool) -> (Vec3, Vec3) {
    let draws = if symmetric { 8 } else { 1 };
    let pick = (0..draws)
        .map(|_| rng.random_range(0..m.positions.len()))
        .max_by(|&i, &j| m.positions[i].x.abs().total_cmp(&m.positions[j].x.abs()));
    let i = pick.unwrap_or(0);
    let (p, n) = (m.positions[i], m.normals[i]);
    if symmetric && p.x < 0.0 { (p * Vec3::new(-1.0, 1.0, 1.0), n * Vec3::new(-1.0, 1.0, 1.0)) } else { (p, n) }
}

/// `child` (unit diagonal) scaled to `size` and turned so that one of its surface points faces
/// into the parent's surface at `p` (normal `n`), sunk a little below it.
pub(super) fn attached(rng: &mut impl Rng, child: TriMesh, size: f32, p: Vec3, n: Vec3) -> TriMesh {
    let i = rng.random_range(0..child.positions.len());
    let (q, m) = (child.positions[i] * size, child.normals[i]);
    let turn = Quat::from_axis_angle(n, rng.random_range(0.0..std::f32::consts::TAU)) * Quat::from_rotation_arc(-m, n);
    let sink = rng.random_range(0.03..0.1) * size;
    let place =
        Affine3A::from_rotation_translation(turn, p - n * sink - turn * q) * Affine3A::from_scale(Vec3::splat(size));
    transformed(child, place)
}
