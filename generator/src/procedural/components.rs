//! Parametric parts. Each is a closed, outward-wound (counter-clockwise) `TriMesh` with smooth
//! per-vertex normals, parametric UVs and one material slot named after its kind. Boxes and
//! superquadrics are centred on the origin; sweeps (frusta, lathes, extrusions) stand on y = 0 around
//! the +y axis; tori lie in the xz plane.

use std::f32::consts::{FRAC_PI_2, FRAC_PI_4, TAU};

use glam::{Vec2, Vec3};

use super::grid::{arc_params, grid, merge, smoothed, sweep, sweep_point};
use super::profile::{self, CAP_RINGS, Runs, chained, sample, segment};
use crate::mesh::{SourceMaterial, TriMesh};

/// Segments around a circle.
const AROUND: usize = 40;
/// Segments of a box bevel (a quarter circle is two bevels, one per face).
const BEVEL_STEPS: usize = 3;
/// Segments across a box face's flat part.
const FLAT_STEPS: usize = 6;
/// Rows along a frustum's side.
const FRUSTUM_ROWS: usize = 6;
/// Segments around a torus tube.
const TUBE_STEPS: usize = 24;
/// Rows from pole to pole of a superquadric.
const LATITUDES: usize = 24;

/// Gives `mesh` its single material slot, named `kind`.
fn part(kind: &str, mut mesh: TriMesh) -> TriMesh {
    mesh.materials = vec![SourceMaterial { name: kind.to_owned(), ..Default::default() }];
    mesh
}

/// Box of half extents `half` with edges rounded to `radius` (clamped to 0.1%..90% of the smallest
/// half extent).
pub fn rounded_box(half: Vec3, radius: f32) -> TriMesh {
    let r = radius.clamp(1e-3 * half.min_element(), 0.9 * half.min_element());
    let coords: [Vec<f32>; 3] = std::array::from_fn(|k| box_coords(half[k], r));
    let faces = (0..6).map(|f| box_face(&coords, half, r, f % 3, if f < 3 { 1.0 } else { -1.0 }));
    part("box", smoothed(merge(faces)))
}

/// Ascending face coordinates along one axis: tangent-spaced bevel bands (even angle steps on the
/// rounded edge) around an evenly split flat part; the ends are exactly ±h.
fn box_coords(h: f32, r: f32) -> Vec<f32> {
    let band: Vec<f32> = (0..=BEVEL_STEPS)
        .map(|i| if i == BEVEL_STEPS { h } else { h - r + r * (FRAC_PI_4 * i as f32 / BEVEL_STEPS as f32).tan() })
        .collect();
    let flat = (1..FLAT_STEPS).map(|i| (h - r) * (2.0 * i as f32 / FLAT_STEPS as f32 - 1.0));
    band.iter().rev().map(|x| -x).chain(flat).chain(band.iter().copied()).collect()
}

/// The face of the rounded box normal to axis `k` on side `sign`.
fn box_face(coords: &[Vec<f32>; 3], half: Vec3, r: f32, k: usize, sign: f32) -> TriMesh {
    let (a, b) = ((k + 1) % 3, (k + 2) % 3);
    let mut across = coords[a].clone();
    if sign < 0.0 {
        across.reverse();
    }
    let inner = half - Vec3::splat(r);
    let rows: Vec<Vec<Vec3>> = coords[b]
        .iter()
        .map(|&y| {
            across
                .iter()
                .map(|&x| {
                    let mut q = Vec3::ZERO;
                    (q[k], q[a], q[b]) = (sign * half[k], x, y);
                    let core = q.clamp(-inner, inner);
                    core + r * (q - core).normalize()
                })
                .collect()
        })
        .collect();
    let params = |n: usize| (0..n).map(|i| i as f32 / (n - 1) as f32).collect::<Vec<f32>>();
    grid(&rows, &params(across.len()), &params(coords[b].len()))
}

/// Capped truncated cone from radius `r0` at y = 0 to `r1` at y = `height` (`r1 = 0`: a pointed
/// cone); kind "cylinder" when the radii agree, else "cone".
pub fn frustum(r0: f32, r1: f32, height: f32) -> TriMesh {
    let (bottom, top) = (Vec2::new(r0, 0.0), Vec2::new(r1, height));
    let profile = chained(
        vec![
            segment(Vec2::ZERO, bottom, CAP_RINGS),
            segment(bottom, top, FRUSTUM_ROWS),
            segment(top, Vec2::new(0.0, height), CAP_RINGS),
        ],
        false,
    );
    part(if r0 == r1 { "cylinder" } else { "cone" }, sweep(&profile::circle(AROUND), &profile))
}

/// Capped cylinder of `radius` from y = 0 to y = `height`.
pub fn cylinder(radius: f32, height: f32) -> TriMesh {
    frustum(radius, radius, height)
}

/// `x^e` keeping the sign of `x`.
fn signed_pow(x: f32, e: f32) -> f32 {
    x.signum() * x.abs().powf(e)
}

/// Superquadric sweep (Barr 1981) with semi-axes `radii`, latitude exponent `e1` and longitude exponent `e2`.
fn superquadric_mesh(radii: Vec3, e1: f32, e2: f32) -> TriMesh {
    let outline = chained(
        vec![sample(AROUND, |t| {
            let (s, c) = (TAU * t).sin_cos();
            Vec2::new(radii.x * signed_pow(c, e2), radii.z * signed_pow(s, e2))
        })],
        true,
    );
    let profile = vec![
        (0..=LATITUDES)
            .map(|j| match j {
                0 => Vec2::new(0.0, -radii.y),
                _ if j == LATITUDES => Vec2::new(0.0, radii.y),
                _ => {
                    let (s, c) = (FRAC_PI_2 * (2.0 * j as f32 / LATITUDES as f32 - 1.0)).sin_cos();
                    Vec2::new(signed_pow(c, e1), radii.y * signed_pow(s, e1))
                }
            })
            .collect(),
    ];
    sweep(&outline, &profile)
}

/// Superquadric: exponents below 1 are boxy, 1 is an ellipsoid, 2 a double pyramid, above 2 pinched.
pub fn superquadric(radii: Vec3, e1: f32, e2: f32) -> TriMesh {
    part("superquadric", superquadric_mesh(radii, e1, e2))
}

/// Ellipsoid with semi-axes `radii`.
pub fn ellipsoid(radii: Vec3) -> TriMesh {
    part("ellipsoid", superquadric_mesh(radii, 1.0, 1.0))
}

/// Tube section of a torus: circle of radius `minor` around (`major`, 0), counter-clockwise.
fn tube_ring(major: f32, minor: f32) -> Runs {
    let ring = sample(TUBE_STEPS, |t| Vec2::new(major, 0.0) + minor * Vec2::from_angle(TAU * t));
    chained(vec![ring], true)
}

/// Torus around the y axis.
pub fn torus(major: f32, minor: f32) -> TriMesh {
    part("torus", sweep(&profile::circle(AROUND), &tube_ring(major, minor)))
}

/// Arc of a torus from the +x axis turning `angle` radians about +y, closed by flat end caps
/// (a mug handle).
pub fn torus_arc(major: f32, minor: f32, angle: f32) -> TriMesh {
    let steps = ((AROUND as f32 * angle / TAU).ceil() as usize).max(4);
    let path = vec![sample(steps, |t| Vec2::from_angle(angle * t))];
    let ring = tube_ring(major, minor);
    let cap = |o: Vec2, flip: bool| {
        let mut rim = ring[0].clone();
        if flip {
            rim.reverse();
        }
        let rows = vec![
            vec![sweep_point(o, Vec2::new(major, 0.0)); rim.len()],
            rim.iter().map(|&q| sweep_point(o, q)).collect(),
        ];
        smoothed(grid(&rows, &arc_params(&ring)[0], &[0.0, 1.0]))
    };
    let caps = [cap(path[0][0], true), cap(path[0][steps], false)];
    part("torus_arc", merge([sweep(&path, &ring)].into_iter().chain(caps)))
}

/// Surface of revolution of a (radius, height) profile about +y.
pub fn lathe(profile: &Runs) -> TriMesh {
    part("lathe", sweep(&profile::circle(AROUND), profile))
}

/// Prism of a star-shaped `outline` from y = 0 to `height`; `bevel` > 0 rounds both rims, insetting
/// the caps by that fraction of the outline radius (clamped to 0.4 and a third of the height).
pub fn extrusion(outline: &Runs, height: f32, bevel: f32) -> TriMesh {
    let b = bevel.clamp(0.0, 0.4).min(height / 3.0);
    let side = if b > 0.0 {
        let round = |t: f32| Vec2::new(1.0 - b + b * (FRAC_PI_2 * t).sin(), b * (1.0 - (FRAC_PI_2 * t).cos()));
        let lower = sample(CAP_RINGS + 1, round);
        let upper = lower.iter().rev().map(|p| Vec2::new(p.x, height - p.y));
        lower.iter().copied().chain(upper).collect()
    } else {
        segment(Vec2::new(1.0, 0.0), Vec2::new(1.0, height), FRUSTUM_ROWS)
    };
    let (first, last) = (side[0], side[side.len() - 1]);
    let profile = chained(
        vec![segment(Vec2::ZERO, first, CAP_RINGS), side, segment(last, Vec2::new(0.0, height), CAP_RINGS)],
        false,
    );
    part("extrusion", sweep(outline, &profile))
}

#[cfg(test)]
mod tests {
    use std::f64::consts::PI;

    use super::*;
    use crate::procedural::tests::{assert_watertight, assert_well_formed, signed_volume};
    use rand::{Rng, SeedableRng};

    /// Asserts a well-formed, watertight, outward part; returns its volume.
    fn closed(m: &TriMesh, what: &str) -> f64 {
        assert_well_formed(m, what);
        assert_watertight(m, what);
        let v = signed_volume(m);
        assert!(v > 0.0, "{what}: inward (volume {v})");
        v
    }

    /// Asserts a closed, outward part whose volume is `expected` within the relative `tol`.
    fn check(m: &TriMesh, what: &str, expected: f64, tol: f64) {
        let v = closed(m, what);
        assert!((v / expected - 1.0).abs() < tol, "{what}: volume {v}, expected {expected}");
    }

    #[test]
    fn primitives_are_closed_outward_with_analytic_volumes() {
        let (a, b, c) = (0.5, 0.3, 0.2);
        check(&ellipsoid(Vec3::ONE), "sphere", 4.0 / 3.0 * PI, 0.02);
        check(&ellipsoid(Vec3::new(a, b, c)), "ellipsoid", 4.0 / 3.0 * PI * (a * b * c) as f64, 0.02);
        check(&cylinder(0.3, 1.2), "cylinder", PI * 0.09 * 1.2, 0.02);
        check(&frustum(0.4, 0.1, 0.5), "cone", PI * 0.5 / 3.0 * (0.16 + 0.04 + 0.01), 0.02);
        check(&frustum(0.4, 0.0, 0.5), "pointed cone", PI * 0.5 / 3.0 * 0.16, 0.02);
        check(&torus(0.5, 0.1), "torus", 2.0 * PI * PI * 0.5 * 0.01, 0.02);
        check(&torus_arc(0.5, 0.1, 3.0), "torus arc", PI * 0.01 * 0.5 * 3.0, 0.02);
        let (h, r) = (Vec3::new(0.5, 0.3, 0.2), 0.1f32);
        let k = (h - Vec3::splat(r)).as_dvec3();
        let r = r as f64;
        let rounded = 8.0 * k.x * k.y * k.z
            + 8.0 * r * (k.x * k.y + k.y * k.z + k.z * k.x)
            + 2.0 * PI * r * r * (k.x + k.y + k.z)
            + 4.0 / 3.0 * PI * r * r * r;
        check(&rounded_box(h, 0.1), "rounded box", rounded, 0.02);
        check(&rounded_box(h, 0.0), "sharp box", 8.0 * (0.5 * 0.3 * 0.2), 0.02);
    }

    #[test]
    fn lathes_of_analytic_profiles_have_their_volumes() {
        let (r, h, w) = (0.3f32, 0.8f32, 0.05f32);
        let (rd, hd, wd) = (r as f64, h as f64, w as f64);
        check(&lathe(&profile::solid(|_| r, h)), "constant lathe", PI * rd * rd * hd, 0.02);
        let shell = PI * (rd * rd * hd - (rd - wd) * (rd - wd) * (hd - wd));
        check(&lathe(&profile::shell(|_| r, h, w)), "shell lathe", shell, 0.02);
        check(&lathe(&profile::tube(|_| r, h, w)), "tube lathe", PI * (rd * rd - (rd - wd) * (rd - wd)) * hd, 0.02);
    }

    #[test]
    fn random_parts_are_closed_and_outward() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        for i in 0..12 {
            let radii = Vec3::new(0.5, 0.7, 0.3);
            let sq = superquadric(radii, rng.random_range(0.2..2.5), rng.random_range(0.2..2.5));
            assert!(closed(&sq, "superquadric") < 8.0 * 0.105, "superquadric {i} exceeds its box");
            closed(&lathe(&profile::random_lathe(&mut rng)), "random lathe");
            closed(
                &extrusion(&profile::random_outline(&mut rng), 0.5, if i % 2 == 0 { 0.2 } else { 0.0 }),
                "extrusion",
            );
        }
    }

    #[test]
    fn unbevelled_extrusion_volume_is_outline_area_times_height() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        for _ in 0..6 {
            let outline = profile::random_outline(&mut rng);
            let pts: Vec<Vec2> = outline.iter().flat_map(|r| r.windows(2).map(|w| w[0])).collect();
            let area: f64 = (0..pts.len()).map(|i| pts[i].perp_dot(pts[(i + 1) % pts.len()]) as f64 / 2.0).sum();
            check(&extrusion(&outline, 0.7, 0.0), "extrusion", area * 0.7, 1e-4);
        }
    }

    #[test]
    fn parts_carry_one_slot_named_after_their_kind() {
        let names: Vec<String> =
            [rounded_box(Vec3::ONE, 0.2), cylinder(1.0, 1.0), frustum(1.0, 0.5, 1.0), torus(1.0, 0.2)]
                .iter()
                .map(|m| {
                    assert!(m.slots.iter().all(|&s| s == 0) && m.materials.len() == 1);
                    m.materials[0].name.clone()
                })
                .collect();
        assert_eq!(names, ["box", "cylinder", "cone", "torus"]);
    }
}
