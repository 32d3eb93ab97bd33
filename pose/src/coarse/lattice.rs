//! Initial rotations of the coarse search (original `three/orientation.py: evenly_distributed_quats`):
//! the camera looks at the object from the points of a Fibonacci (sunflower) lattice on the sphere,
//! rolled at random or kept upright.

use glam::{Mat3, Quat, Vec3};
use latentfusion_core::rotation::random_direction;
use rand::Rng;

/// Where the lattice viewpoints lie and how the cameras are rolled. "Up" is the object's +z axis.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LatticeOptions {
    /// The object's +z axis points up in every image (no random roll).
    pub upright: bool,
    /// Viewpoints only on the object's upper (+z) hemisphere.
    pub hemisphere: bool,
}

/// `n` viewpoints on the unit sphere (or its +z half): φ = acos(1 − 2(i + ½)/n) (the hemisphere
/// halves the 2), θ = π(1 + √5)(i + ½).
pub fn lattice_points(n: usize, hemisphere: bool) -> Vec<Vec3> {
    let span = if hemisphere { 1.0 } else { 2.0 };
    (0..n)
        .map(|i| {
            let k = i as f64 + 0.5;
            let phi = (1.0 - span * k / n as f64).acos();
            let theta = std::f64::consts::PI * (1.0 + 5f64.sqrt()) * k;
            Vec3::new((theta.cos() * phi.sin()) as f32, (theta.sin() * phi.sin()) as f32, phi.cos() as f32)
        })
        .collect()
}

/// `n` object-to-camera rotations, one per lattice viewpoint: the camera's +z (forward) axis points
/// from the viewpoint to the object's origin, and its down axis is random (`rng`) or, when upright,
/// the object's −z projected onto the image plane.
pub fn evenly_distributed_quats(n: usize, rng: &mut impl Rng, options: LatticeOptions) -> Vec<Quat> {
    lattice_points(n, options.hemisphere)
        .into_iter()
        .map(|ray| {
            let forward = -ray;
            let down = if options.upright { -(Vec3::Z + forward) } else { random_down(forward, rng) };
            look_rotation(forward, down)
        })
        .collect()
}

/// A random down direction not parallel to `forward`.
fn random_down(forward: Vec3, rng: &mut impl Rng) -> Vec3 {
    loop {
        let d = random_direction(rng);
        if d.cross(forward).length() > 1e-3 {
            return d;
        }
    }
}

/// The rotation whose rows are the camera's right, down and forward axes in object coordinates
/// (`down` is made orthogonal to `forward`).
fn look_rotation(forward: Vec3, down: Vec3) -> Quat {
    let right = down.cross(forward).normalize();
    let down = forward.cross(right).normalize();
    Quat::from_mat3(&Mat3::from_cols(right, down, forward).transpose()).normalize()
}

#[cfg(test)]
mod tests {
    use super::*;
    use latentfusion_core::seed;

    #[test]
    fn lattice_points_are_evenly_spread() {
        for n in [50, 200, 768] {
            let pts = lattice_points(n, false);
            assert!(pts.iter().all(|p| (p.length() - 1.0).abs() < 1e-5));
            // Mean spacing of n points on the sphere is √(4π/n); the sunflower lattice keeps every
            // pair at least half of that apart, and covers the sphere: its mean is the centre.
            let spacing = (4.0 * std::f32::consts::PI / n as f32).sqrt();
            let min_angle = (0..n)
                .flat_map(|i| (i + 1..n).map(move |j| (i, j)))
                .map(|(i, j)| pts[i].dot(pts[j]).clamp(-1.0, 1.0).acos())
                .fold(f32::INFINITY, f32::min);
            assert!(min_angle > 0.5 * spacing, "n {n}: {min_angle} vs {spacing}");
            let mean = pts.iter().copied().sum::<Vec3>() / n as f32;
            assert!(mean.length() < 0.01, "{mean}");
        }
    }

    #[test]
    fn cameras_look_at_the_object_from_the_lattice() {
        let mut rng = seed::rng(3, &[]);
        let quats = evenly_distributed_quats(64, &mut rng, LatticeOptions::default());
        for (q, ray) in quats.iter().zip(lattice_points(64, false)) {
            // The camera centre −Rᵀt lies on the ray for t = (0, 0, d): Rᵀ e_z = −ray.
            assert!((q.inverse() * Vec3::Z + ray).length() < 1e-5);
            assert!((q.length() - 1.0).abs() < 1e-5);
        }
        // Rolls are random: the images' down axes differ.
        let downs: Vec<Vec3> = quats.iter().map(|q| q.inverse() * Vec3::Y).collect();
        assert!(downs.windows(2).all(|w| w[0].dot(w[1]) < 0.999));
    }

    #[test]
    fn upright_and_hemisphere_options_hold() {
        let mut rng = seed::rng(4, &[]);
        let options = LatticeOptions { upright: true, hemisphere: true };
        let quats = evenly_distributed_quats(200, &mut rng, options);
        for q in &quats {
            let forward = q.inverse() * Vec3::Z;
            assert!(forward.z < 0.0, "viewpoint below the equator: {forward}");
            // Object +z maps to a camera direction with no x part and pointing up (−y) in the image.
            let up = *q * Vec3::Z;
            assert!(up.x.abs() < 1e-5 && up.y < 0.0, "{up}");
        }
        let full = evenly_distributed_quats(200, &mut rng, LatticeOptions { upright: true, hemisphere: false });
        let below = full.iter().filter(|q| (q.inverse() * Vec3::Z).z > 0.0).count();
        assert_eq!(below, 100);
    }
}
