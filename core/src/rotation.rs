//! Unit quaternions as the original code uses them (`latentfusion/three/quaternion.py`): log/exp with
//! ω the half-angle axis vector, angular distance, Shoemake uniform random rotations, and Fibonacci
//! lattice directions for the coarse pose search.

use glam::{Quat, Vec3};
use rand::Rng;

/// exp(ω) = (cos‖ω‖, sin‖ω‖ · ω/‖ω‖): a rotation by 2‖ω‖ about ω.
pub fn qexp(omega: Vec3) -> Quat {
    let theta = omega.length();
    if theta < 1e-8 {
        return Quat::from_xyzw(omega.x, omega.y, omega.z, 1.0).normalize();
    }
    let v = omega * (theta.sin() / theta);
    Quat::from_xyzw(v.x, v.y, v.z, theta.cos())
}

/// log(q) = acos(w) · v/‖v‖ for the representative with w ≥ 0 (the inverse of [`qexp`]).
pub fn qlog(q: Quat) -> Vec3 {
    let q = if q.w < 0.0 { -q } else { q };
    let v = Vec3::new(q.x, q.y, q.z);
    let s = v.length();
    if s < 1e-8 {
        return v;
    }
    v * (s.atan2(q.w) / s)
}

/// Angular distance between two rotations, radians: 2·acos(|⟨q1, q2⟩|).
pub fn angular_distance(a: Quat, b: Quat) -> f32 {
    2.0 * a.dot(b).abs().min(1.0).acos()
}

/// A uniform random rotation (Shoemake 1992, "Uniform random rotations", Graphics Gems III).
pub fn random_rotation<R: Rng + ?Sized>(rng: &mut R) -> Quat {
    let u1: f32 = rng.random();
    let u2: f32 = rng.random::<f32>() * std::f32::consts::TAU;
    let u3: f32 = rng.random::<f32>() * std::f32::consts::TAU;
    let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
    Quat::from_xyzw(a * u2.sin(), a * u2.cos(), b * u3.sin(), b * u3.cos()).normalize()
}

/// A uniformly distributed random unit vector.
pub fn random_direction<R: Rng + ?Sized>(rng: &mut R) -> Vec3 {
    let z = 2.0 * rng.random::<f32>() - 1.0;
    let phi = std::f32::consts::TAU * rng.random::<f32>();
    let r = (1.0 - z * z).max(0.0).sqrt();
    Vec3::new(r * phi.cos(), r * phi.sin(), z)
}

/// `n` nearly uniform directions on the unit sphere from the Fibonacci (golden-angle) lattice.
pub fn fibonacci_sphere(n: usize) -> Vec<Vec3> {
    let golden = std::f32::consts::PI * (3.0 - 5f32.sqrt());
    (0..n)
        .map(|i| {
            let z = 1.0 - (2.0 * i as f32 + 1.0) / n as f32;
            let r = (1.0 - z * z).max(0.0).sqrt();
            let phi = golden * i as f32;
            Vec3::new(r * phi.cos(), r * phi.sin(), z)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn exp_log_round_trip_and_half_angle() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for _ in 0..100 {
            let q = random_rotation(&mut rng);
            assert!(angular_distance(qexp(qlog(q)), q) < 1e-3);
        }
        // ω = (θ/2) axis is a rotation by θ.
        let q = qexp(Vec3::Z * 0.25);
        assert!(angular_distance(q, Quat::from_rotation_z(0.5)) < 1e-5);
    }

    #[test]
    fn shoemake_is_uniform() {
        // For a uniform rotation, R·e_z is uniform on the sphere: E[z] = 0, E[z²] = 1/3.
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let n = 20_000;
        let zs: Vec<f32> = (0..n).map(|_| (random_rotation(&mut rng) * Vec3::Z).z).collect();
        let m1 = zs.iter().sum::<f32>() / n as f32;
        let m2 = zs.iter().map(|z| z * z).sum::<f32>() / n as f32;
        assert!(m1.abs() < 0.02 && (m2 - 1.0 / 3.0).abs() < 0.02, "{m1} {m2}");
    }

    #[test]
    fn fibonacci_lattice_covers_the_sphere() {
        let pts = fibonacci_sphere(500);
        assert!(pts.iter().all(|p| (p.length() - 1.0).abs() < 1e-5));
        let mean = pts.iter().copied().sum::<Vec3>() / 500.0;
        assert!(mean.length() < 0.01);
        // Every direction has a lattice point within ~2x the mean spacing.
        let probe = fibonacci_sphere(97);
        let spacing = (4.0 * std::f32::consts::PI / 500.0).sqrt();
        for d in probe {
            let best = pts.iter().map(|p| p.dot(d)).fold(-1.0, f32::max).acos();
            assert!(best < 1.5 * spacing, "{best}");
        }
    }
}
