//! BOP'19 symmetry-aware errors (bop_toolkit `pose_error.mssd`, `mspd`) and their average recall over
//! the `eval_bop19_pose.py` threshold grids, for one estimate per target (no greedy matching).

use glam::DVec3;
use latentfusion_core::{Intrinsics, Rigid};

use super::auc::recall;
use super::points::{Pose64, project};
use super::symmetry::SymmetryTransform;

/// MSSD thresholds as fractions of the diameter: `np.arange(0.05, 0.51, 0.05)`.
pub const MSSD_THRESHOLDS: [f64; 10] = arange(0.05, 0.05);

/// MSPD thresholds in px at a 640 px wide image: `np.arange(5, 51, 5)`.
pub const MSPD_THRESHOLDS: [f64; 10] = arange(5.0, 5.0);

/// Ten values start + i·step, as numpy's `arange` computes them.
const fn arange(start: f64, step: f64) -> [f64; 10] {
    let mut out = [0.0; 10];
    let mut i = 0;
    while i < 10 {
        out[i] = start + i as f64 * step;
        i += 1;
    }
    out
}

/// min over S of max over points of `distance(est(x), gt∘S(x))`; NaN without points or symmetries.
fn min_max_over_symmetries(
    points: &[DVec3],
    gt: &Rigid,
    est: &Rigid,
    syms: &[SymmetryTransform],
    distance: impl Fn(DVec3, DVec3) -> f64,
) -> f64 {
    let (gt, est) = (Pose64::from_rigid(gt), Pose64::from_rigid(est));
    let est_points = est.apply_all(points);
    // f64::max ignores a NaN operand, so folding from NaN gives NaN only for an empty set.
    let worst = |&(r, t): &SymmetryTransform| {
        let gt_sym = gt.then_object(r, t);
        points.iter().zip(&est_points).map(|(&x, &e)| distance(e, gt_sym.apply(x))).fold(f64::NAN, f64::max)
    };
    syms.iter().map(worst).fold(f64::NAN, f64::min)
}

/// MSSD: min_S max_i ‖(R̂ x_i + t̂) − (R R_S x_i + R t_S + t)‖, in the units of the points.
pub fn mssd(points: &[DVec3], gt: &Rigid, est: &Rigid, syms: &[SymmetryTransform]) -> f64 {
    min_max_over_symmetries(points, gt, est, syms, DVec3::distance)
}

/// MSPD: min_S max_i of the pixel distance of the projections with `k`, scaled by 640 / `image_width`
/// (BOP'19 thresholds are for 640 px wide images).
pub fn mspd(
    points: &[DVec3],
    k: &Intrinsics,
    gt: &Rigid,
    est: &Rigid,
    syms: &[SymmetryTransform],
    image_width: u32,
) -> f64 {
    let px = min_max_over_symmetries(points, gt, est, syms, |a, b| project(k, a).distance(project(k, b)));
    px * 640.0 / f64::from(image_width)
}

/// Mean recall (percent) over `thresholds`, each a strict `error < threshold`.
pub fn average_recall(errors: &[f64], thresholds: &[f64]) -> f64 {
    thresholds.iter().map(|&t| recall(errors, t)).sum::<f64>() / thresholds.len() as f64
}

/// AR_MSSD (percent) of MSSD errors already divided by the object diameter.
pub fn mssd_ar(normalized_errors: &[f64]) -> f64 {
    average_recall(normalized_errors, &MSSD_THRESHOLDS)
}

/// AR_MSPD (percent) of MSPD errors already scaled to a 640 px wide image.
pub fn mspd_ar(errors_px: &[f64]) -> f64 {
    average_recall(errors_px, &MSPD_THRESHOLDS)
}

#[cfg(test)]
mod tests {
    use super::super::points::fixtures::*;
    use super::super::points::{add, proj2d};
    use super::super::symmetry::{ContinuousSymmetry, symmetry_transforms};
    use super::*;
    use glam::{Quat, Vec3};

    const Z_AXIS: ContinuousSymmetry = ContinuousSymmetry { axis: [0.0, 0.0, 1.0], offset: [0.0, 0.0, 0.0] };

    #[test]
    fn thresholds_are_the_bop19_grids() {
        assert!((MSSD_THRESHOLDS[0] - 0.05).abs() < 1e-15 && (MSSD_THRESHOLDS[9] - 0.5).abs() < 1e-15);
        assert_eq!(MSPD_THRESHOLDS, [5.0, 10.0, 15.0, 20.0, 25.0, 30.0, 35.0, 40.0, 45.0, 50.0]);
    }

    #[test]
    fn without_symmetries_mssd_is_the_max_distance() {
        let points = random_points(21, 200, 0.05);
        let gt = random_pose(22, 0);
        let est = Rigid { translation: gt.translation + Vec3::new(0.003, 0.0, 0.004), ..gt };
        let identity = symmetry_transforms(&[], &[]);
        assert!((mssd(&points, &gt, &est, &identity) - 0.005).abs() < 1e-7);
        // MSSD is a max, ADD the mean of the same distances.
        let other = random_pose(22, 1);
        assert!(mssd(&points, &gt, &other, &identity) >= add(&points, &gt, &other));
    }

    #[test]
    fn continuous_symmetry_forgives_rotations_about_the_axis() {
        let points = cylinder(4, 64, 0.05, 0.08);
        let syms = symmetry_transforms(&[], &[Z_AXIS]);
        let gt = random_pose(23, 0);
        let est = gt.compose(&Rigid::from_quat(Quat::from_rotation_z(2.0), Vec3::ZERO));
        // The nearest discretised rotation is at most π/315 away: the rim moves ≤ 0.05·π/315 ≈ 0.0005.
        assert!(mssd(&points, &gt, &est, &syms) < 0.0006);
        assert!(mssd(&points, &gt, &est, &symmetry_transforms(&[], &[])) > 0.05);
    }

    #[test]
    fn mspd_scales_to_640_px_and_bounds_proj2d() {
        let k = Intrinsics { fx: 600.0, fy: 600.0, cx: 640.0, cy: 360.0, width: 1280, height: 720 };
        let points = random_points(24, 100, 0.05);
        let (gt, est) = (random_pose(25, 0), random_pose(25, 1));
        let syms = symmetry_transforms(&[], &[]);
        let at_640 = mspd(&points, &k, &gt, &est, &syms, 640);
        assert!((mspd(&points, &k, &gt, &est, &syms, 1280) - at_640 / 2.0).abs() < 1e-9);
        assert!(at_640 >= proj2d(&points, &k, &gt, &est));
    }

    #[test]
    fn average_recall_over_the_grids() {
        // 0.12·d passes the 8 thresholds 0.15..0.50; 0.5·d (equal to the last) passes none.
        assert!((mssd_ar(&[0.12, 0.5]) - 40.0).abs() < 1e-9);
        // 5 px fails only the strict 5 px threshold; 0 px passes all.
        assert!((mspd_ar(&[5.0, 0.0]) - 95.0).abs() < 1e-9);
        assert_eq!(mspd_ar(&[]), 0.0);
    }
}
