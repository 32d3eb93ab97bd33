//! Point-based pose errors in f64 (bop_toolkit `pose_error.py`: add, adi, proj, re, te; LatentFusion
//! `pose/metrics.py`): ADD, ADD-S, LatentFusion's z-flip ADD, Proj.2D, rotation and translation error.
//!
//! Every error of an empty point set is NaN, which fails every threshold (the frame counts as wrong).

use glam::{DMat3, DVec2, DVec3};
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use latentfusion_core::{Intrinsics, Rigid};

/// A pose in f64, x_c = R x + t, converted from the f32 [`Rigid`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose64 {
    /// Rotation R.
    pub rotation: DMat3,
    /// Translation t.
    pub translation: DVec3,
}

impl Pose64 {
    /// The f64 copy of `pose`.
    pub fn from_rigid(pose: &Rigid) -> Pose64 {
        Pose64 { rotation: pose.rotation.as_dmat3(), translation: pose.translation.as_dvec3() }
    }

    /// Applies the pose to a point.
    pub fn apply(&self, p: DVec3) -> DVec3 {
        self.rotation * p + self.translation
    }

    /// `self ∘ (r, t)`: first the object-frame transform (r, t), then this pose.
    pub fn then_object(&self, r: DMat3, t: DVec3) -> Pose64 {
        Pose64 { rotation: self.rotation * r, translation: self.rotation * t + self.translation }
    }

    /// All points under this pose.
    pub fn apply_all(&self, points: &[DVec3]) -> Vec<DVec3> {
        points.iter().map(|&p| self.apply(p)).collect()
    }
}

/// Pixel position of a camera-frame point (z > 0), `K` in f64.
pub(crate) fn project(k: &Intrinsics, p: DVec3) -> DVec2 {
    DVec2::new(f64::from(k.fx) * p.x / p.z + f64::from(k.cx), f64::from(k.fy) * p.y / p.z + f64::from(k.cy))
}

/// Mean of the values; NaN when there are none.
fn mean(values: impl ExactSizeIterator<Item = f64>) -> f64 {
    let n = values.len() as f64;
    values.sum::<f64>() / n
}

/// Mean distance between the poses' images of the same point.
fn add_pose64(points: &[DVec3], gt: &Pose64, est: &Pose64) -> f64 {
    mean(points.iter().map(|&p| gt.apply(p).distance(est.apply(p))))
}

/// ADD: mean_i ‖(R x_i + t) − (R̂ x_i + t̂)‖, in the units of the points and t.
pub fn add(points: &[DVec3], gt: &Rigid, est: &Rigid) -> f64 {
    add_pose64(points, &Pose64::from_rigid(gt), &Pose64::from_rigid(est))
}

/// ADD-S (ADI): for each GT-posed point, the distance to the nearest estimate-posed point, averaged
/// (bop_toolkit `adi`: k-d tree on the estimate points, queried with the GT points; not symmetric).
pub fn adds(points: &[DVec3], gt: &Rigid, est: &Rigid) -> f64 {
    if points.is_empty() {
        return f64::NAN;
    }
    let est = Pose64::from_rigid(est);
    let est_points: Vec<[f64; 3]> = points.iter().map(|&p| est.apply(p).to_array()).collect();
    let tree: ImmutableKdTree<f64, 3> = ImmutableKdTree::new_from_slice(&est_points);
    let gt = Pose64::from_rigid(gt);
    mean(points.iter().map(|&p| tree.nearest_one::<SquaredEuclidean>(&gt.apply(p).to_array()).distance.sqrt()))
}

/// LatentFusion's LINEMOD "ADD" for eggbox and glue (not ADD-S): min(ADD(gt, est), ADD(gt·Rz(180°), est)),
/// the GT flipped by 180° about the object z axis.
pub fn add_zflip(points: &[DVec3], gt: &Rigid, est: &Rigid) -> f64 {
    let (gt, est) = (Pose64::from_rigid(gt), Pose64::from_rigid(est));
    let flipped = gt.then_object(DMat3::from_diagonal(DVec3::new(-1.0, -1.0, 1.0)), DVec3::ZERO);
    add_pose64(points, &gt, &est).min(add_pose64(points, &flipped, &est))
}

/// Proj.2D: mean pixel distance between the points projected with `k` under both poses (bop `proj`).
pub fn proj2d(points: &[DVec3], k: &Intrinsics, gt: &Rigid, est: &Rigid) -> f64 {
    let (gt, est) = (Pose64::from_rigid(gt), Pose64::from_rigid(est));
    mean(points.iter().map(|&p| project(k, gt.apply(p)).distance(project(k, est.apply(p)))))
}

/// Rotation error in degrees: acos(clamp((tr(R̂ Rᵀ) − 1) / 2, −1, 1)) (bop `re`).
pub fn rotation_error_deg(gt: &Rigid, est: &Rigid) -> f64 {
    let (gt, est) = (Pose64::from_rigid(gt), Pose64::from_rigid(est));
    let m = est.rotation * gt.rotation.transpose();
    let trace = m.x_axis.x + m.y_axis.y + m.z_axis.z;
    ((trace - 1.0) / 2.0).clamp(-1.0, 1.0).acos().to_degrees()
}

/// Translation error ‖t − t̂‖ in the units of t (bop `te`).
pub fn translation_error(gt: &Rigid, est: &Rigid) -> f64 {
    gt.translation.as_dvec3().distance(est.translation.as_dvec3())
}

/// Shared fixtures of the metrics tests.
#[cfg(test)]
pub(crate) mod fixtures {
    use glam::{DVec3, Vec3};
    use latentfusion_core::{Rigid, rotation::random_rotation, seed};
    use rand::Rng;

    /// `n` points on the circle of radius `r` in the z = `z` plane (symmetric about the z axis).
    pub fn circle(n: usize, r: f64, z: f64) -> Vec<DVec3> {
        (0..n)
            .map(|i| {
                let a = std::f64::consts::TAU * i as f64 / n as f64;
                DVec3::new(r * a.cos(), r * a.sin(), z)
            })
            .collect()
    }

    /// A cylinder about z: `rings` circles of `n` points, radius `r`, z in [−h/2, h/2].
    pub fn cylinder(rings: usize, n: usize, r: f64, h: f64) -> Vec<DVec3> {
        (0..rings).flat_map(|j| circle(n, r, h * (j as f64 / (rings - 1) as f64 - 0.5))).collect()
    }

    /// `n` random points in the cube [−s, s]³.
    pub fn random_points(seed: u64, n: usize, s: f64) -> Vec<DVec3> {
        let mut rng = seed::rng(seed, &[1]);
        (0..n).map(|_| DVec3::from_array([(); 3].map(|_| rng.random_range(-s..s)))).collect()
    }

    /// A random pose with the object about 0.6 m in front of the camera.
    pub fn random_pose(seed: u64, i: u64) -> Rigid {
        let mut rng = seed::rng(seed, &[2, i]);
        let q = random_rotation(&mut rng);
        let t = Vec3::new(rng.random_range(-0.1..0.1), rng.random_range(-0.1..0.1), rng.random_range(0.5..0.7));
        Rigid::from_quat(q, t)
    }
}

#[cfg(test)]
mod tests {
    use super::fixtures::*;
    use super::*;
    use glam::{Mat3, Quat, Vec3};

    fn shifted(t: Vec3) -> Rigid {
        Rigid { rotation: Mat3::IDENTITY, translation: t }
    }

    #[test]
    fn translation_by_3_4_0_gives_add_0_05() {
        let points = random_points(1, 50, 0.1);
        let gt = shifted(Vec3::new(0.0, 0.0, 0.6));
        let est = shifted(Vec3::new(0.03, 0.04, 0.6));
        assert!((add(&points, &gt, &est) - 0.05).abs() < 1e-7);
        assert!((translation_error(&gt, &est) - 0.05).abs() < 1e-7);
        assert!(rotation_error_deg(&gt, &est).abs() < 1e-9);
    }

    #[test]
    fn rotation_by_90_degrees_of_known_points() {
        // Rz(90°) maps (1,0,0) → (0,1,0): distance √2; (0,0,1) stays: 0; (0,2,0) → (−2,0,0): 2√2.
        let points = [DVec3::X, DVec3::Z, DVec3::new(0.0, 2.0, 0.0)];
        let est = Rigid::from_quat(Quat::from_rotation_z(std::f32::consts::FRAC_PI_2), Vec3::ZERO);
        let expected = (2f64.sqrt() + 0.0 + 2.0 * 2f64.sqrt()) / 3.0;
        assert!((add(&points, &Rigid::IDENTITY, &est) - expected).abs() < 1e-6);
        assert!((rotation_error_deg(&Rigid::IDENTITY, &est) - 90.0).abs() < 1e-4);
    }

    #[test]
    fn proj2d_of_a_pure_z_shift() {
        // A point at (x, y, z) projects to fx·x/z + cx; moving to z' changes u by fx·x·(1/z − 1/z').
        let k = Intrinsics { fx: 500.0, fy: 400.0, cx: 320.0, cy: 240.0, width: 640, height: 480 };
        let points = [DVec3::new(0.1, 0.0, 0.0), DVec3::new(0.0, 0.1, 0.0)];
        let gt = shifted(Vec3::new(0.0, 0.0, 1.0));
        let est = shifted(Vec3::new(0.0, 0.0, 2.0));
        let expected = (500.0 * 0.1 * 0.5 + 400.0 * 0.1 * 0.5) / 2.0;
        assert!((proj2d(&points, &k, &gt, &est) - expected).abs() < 1e-9);
    }

    #[test]
    fn adds_matches_brute_force_and_is_at_most_add() {
        let points = random_points(3, 300, 0.05);
        for i in 0..10 {
            let (gt, est) = (random_pose(4, 2 * i), random_pose(4, 2 * i + 1));
            let (g, e) = (Pose64::from_rigid(&gt), Pose64::from_rigid(&est));
            let brute = mean(
                points
                    .iter()
                    .map(|&p| points.iter().map(|&q| g.apply(p).distance(e.apply(q))).fold(f64::INFINITY, f64::min)),
            );
            let s = adds(&points, &gt, &est);
            assert!((s - brute).abs() < 1e-12, "{s} vs {brute}");
            assert!(s <= add(&points, &gt, &est) + 1e-12);
        }
    }

    #[test]
    fn rotation_about_the_symmetry_axis_fools_add_but_not_adds() {
        let points = cylinder(5, 360, 0.05, 0.1);
        let gt = shifted(Vec3::new(0.0, 0.0, 0.6));
        let est = Rigid::from_quat(Quat::from_rotation_z(1.0), Vec3::new(0.0, 0.0, 0.6));
        // Every rotated point lies within half the point spacing, 0.05·sin(π/360), of a GT point.
        assert!(adds(&points, &gt, &est) < 0.05 * (std::f64::consts::PI / 360.0).sin() + 1e-6);
        assert!(add(&points, &gt, &est) > 0.04); // chord 2·0.05·sin(0.5) ≈ 0.048
    }

    #[test]
    fn zflip_forgives_exactly_the_180_degree_flip() {
        let points = random_points(5, 100, 0.05);
        let gt = random_pose(6, 0);
        let flip = Rigid::from_quat(Quat::from_rotation_z(std::f32::consts::PI), Vec3::ZERO);
        let est = gt.compose(&flip);
        assert!(add_zflip(&points, &gt, &est) < 1e-6);
        assert!(add(&points, &gt, &est) > 0.03);
        let other = random_pose(6, 1);
        let expected = add(&points, &gt, &other).min(add(&points, &est, &other));
        assert!((add_zflip(&points, &gt, &other) - expected).abs() < 1e-6);
    }

    #[test]
    fn empty_points_give_nan() {
        let (gt, est) = (random_pose(7, 0), random_pose(7, 1));
        assert!(add(&[], &gt, &est).is_nan());
        assert!(adds(&[], &gt, &est).is_nan());
        assert!(proj2d(&[], &Intrinsics::ORIGINAL, &gt, &est).is_nan());
    }
}
