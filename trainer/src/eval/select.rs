//! Which views an evaluation uses: reference views by farthest-point sampling of the camera
//! positions, from view 0, deterministic (as the original, `three/utils.py: farthest_points` in
//! `sample_evenly`), and, for the nearest-view baseline, the reference
//! closest in rotation to a target.

use glam::Vec3;
use latentfusion_core::Rigid;

/// `count` of the camera positions (object frame) by farthest-point sampling: view 0 first, then
/// repeatedly the view farthest from those chosen (largest minimum distance; ties to the lower
/// index). Deterministic; returns all views when `count` ≥ their number.
pub fn farthest_point_sampling(positions: &[Vec3], count: usize) -> Vec<usize> {
    let mut chosen: Vec<usize> = Vec::with_capacity(count.min(positions.len()));
    let mut distance = vec![f32::INFINITY; positions.len()];
    let mut next = 0;
    while chosen.len() < count.min(positions.len()) {
        chosen.push(next);
        for (d, p) in distance.iter_mut().zip(positions) {
            *d = d.min(p.distance(positions[next]));
        }
        // The first maximum, so ties go to the lower index; chosen views have distance 0.
        next = (0..positions.len()).fold(0, |best, i| if distance[i] > distance[best] { i } else { best });
    }
    chosen
}

/// The angle (radians, in [0, π]) of the rotation between two camera rotations, R_a R_bᵀ.
pub fn rotation_angle(a: &Rigid, b: &Rigid) -> f32 {
    let dot = a.quat().dot(b.quat()).abs().min(1.0);
    2.0 * dot.acos()
}

/// Index into `candidates` of the pose closest in rotation to `target` (the first on ties);
/// `None` for no candidates.
pub fn nearest_in_rotation(target: &Rigid, candidates: &[Rigid]) -> Option<usize> {
    let angles = candidates.iter().map(|c| rotation_angle(target, c));
    angles.enumerate().min_by(|(_, a), (_, b)| a.total_cmp(b)).map(|(i, _)| i)
}

#[cfg(test)]
mod tests {
    use glam::Quat;

    use super::*;

    #[test]
    fn farthest_point_sampling_starts_at_view_0_and_spreads_out() {
        let p = [
            Vec3::new(0.0, 0.0, 2.0),
            Vec3::new(0.1, 0.0, 2.0),
            Vec3::new(0.0, 0.0, -2.0),
            Vec3::new(2.0, 0.0, 0.0),
            Vec3::new(-2.0, 0.1, 0.0),
        ];
        // View 2 is farthest from 0; then 3 is 2.828 from both and 4 (0.1 off the plane) 2.830: 4.
        assert_eq!(farthest_point_sampling(&p, 3), [0, 2, 4]);
        assert_eq!(farthest_point_sampling(&p, 3), farthest_point_sampling(&p, 3));
        assert_eq!(farthest_point_sampling(&p, 1), [0]);
        let all = farthest_point_sampling(&p, 9);
        assert_eq!(all.len(), 5);
        let mut sorted = all.clone();
        sorted.sort();
        assert_eq!(sorted, [0, 1, 2, 3, 4], "each view once");
        assert_eq!(all[4], 1, "the near-duplicate of view 0 comes last");
        // Equal distances: the lower index.
        let square = [Vec3::X, Vec3::Y, -Vec3::Y, -Vec3::X];
        assert_eq!(farthest_point_sampling(&square, 2), [0, 3]);
        assert_eq!(farthest_point_sampling(&square, 3), [0, 3, 1]);
    }

    #[test]
    fn nearest_in_rotation_uses_the_angle_between_rotations() {
        let pose = |axis: Vec3, angle: f32| Rigid::from_quat(Quat::from_axis_angle(axis, angle), Vec3::Z * 2.0);
        let target = pose(Vec3::X, 0.3);
        assert!((rotation_angle(&target, &pose(Vec3::X, -0.2)) - 0.5).abs() < 1e-5);
        // q and −q are the same rotation.
        let flipped = Rigid::from_quat(-Quat::from_axis_angle(Vec3::X, 0.3), Vec3::ZERO);
        assert!(rotation_angle(&target, &flipped) < 1e-3);
        let candidates = [pose(Vec3::Y, 1.0), pose(Vec3::X, 0.6), pose(Vec3::Z, 0.4), pose(Vec3::X, 0.0)];
        // Angles: about 1.04, 0.3, 0.5, 0.3: the first of the two 0.3s.
        assert_eq!(nearest_in_rotation(&target, &candidates), Some(1));
        assert_eq!(nearest_in_rotation(&target, &[]), None);
    }
}
