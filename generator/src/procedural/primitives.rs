//! Simple objects as in the CPU feasibility prototype:
//! 1 to 3 ellipsoids, boxes and elliptic cylinders with half sizes U(0.12, 0.45), each turned at
//! random. The prototype offset the extra primitives freely (they could float); here they are glued
//! onto the first one, so the object stays one connected shape.

use glam::{Affine3A, Vec3};
use latentfusion_core::rotation::random_rotation;
use rand::Rng;

use super::assembly::{attached, surface_point, unit_diagonal};
use super::components::{cylinder, ellipsoid, rounded_box};
use super::grid::{merge, transformed};
use crate::mesh::TriMesh;

/// A random object of 1 to 3 primitives.
pub(crate) fn primitives(rng: &mut impl Rng) -> TriMesh {
    let count = rng.random_range(1..=3);
    let (first, size) = primitive(rng);
    let first = transformed(first, Affine3A::from_quat(random_rotation(rng)) * Affine3A::from_scale(Vec3::splat(size)));
    let mut parts = vec![first];
    while parts.len() < count {
        let (p, n) = surface_point(rng, &parts[0], false);
        let (child, size) = primitive(rng);
        parts.push(attached(rng, child, size, p, n));
    }
    merge(parts)
}

/// A random primitive at unit bounding diagonal, centred, with its true diagonal.
fn primitive(rng: &mut impl Rng) -> (TriMesh, f32) {
    let half = Vec3::from_array(std::array::from_fn(|_| rng.random_range(0.12..0.45)));
    let mesh = match rng.random_range(0..3) {
        0 => ellipsoid(half),
        1 => rounded_box(half, 0.0),
        _ => transformed(cylinder(1.0, 2.0 * half.y), Affine3A::from_scale(Vec3::new(half.x, 1.0, half.z))),
    };
    let b = mesh.bounds();
    let size = b.max.distance(b.min);
    (unit_diagonal(mesh), size)
}
