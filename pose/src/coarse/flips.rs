//! Flip hypotheses (this port; docs/pose.md): an object whose silhouette and depth look nearly the
//! same from the front and the back can leave the search turned by 180°. The best candidates are
//! also scored turned 180° about the ray through the object's centre (the camera's viewing axis moved
//! onto it) and about the two image axes across that ray, and the ranking keeps distinct poses.

use glam::{Quat, Vec3};
use latentfusion_core::Rigid;
use latentfusion_core::rotation::angular_distance;

use super::Candidate;
use super::cem::{ScoreFn, score_and_align};
use super::config::CoarseConfig;

/// Poses of the final ranking are at least this far apart in rotation (radians) when enough are.
pub const SEPARATION: f32 = 10.0 * std::f32::consts::PI / 180.0;

/// `pose` turned 180° about the viewing ray through its centre, then about the image's x and y axes
/// across that ray; the translation stays.
pub fn flips(pose: &Rigid) -> [Rigid; 3] {
    let towards = Quat::from_rotation_arc(Vec3::Z, pose.translation.normalize_or(Vec3::Z));
    [Vec3::Z, Vec3::X, Vec3::Y].map(|axis| {
        let turn = Quat::from_axis_angle(towards * axis, std::f32::consts::PI);
        Rigid::from_quat(turn * pose.quat(), pose.translation)
    })
}

/// `ranking` (sorted, at least `flip_candidates` long where it can be) with the flips of its best
/// `config.flip_candidates` scored and merged (also at their suggested translations with
/// `align_translation`), cut to `config.ranking_size` distinct poses ([`distinct`]).
pub(super) fn with_flips(score: ScoreFn, ranking: Vec<Candidate>, config: &CoarseConfig) -> Vec<Candidate> {
    let flipped: Vec<Rigid> = ranking.iter().take(config.flip_candidates).flat_map(|c| flips(&c.pose)).collect();
    // Every pose is kept for `distinct` to choose from.
    let (merged, _) = score_and_align(score, flipped, ranking, (usize::MAX, config.align_translation));
    distinct(merged, config.ranking_size)
}

/// The first `size` of `sorted` that lie at least [`SEPARATION`] from those kept before them, then,
/// if fewer, the best of the rest.
pub fn distinct(sorted: Vec<Candidate>, size: usize) -> Vec<Candidate> {
    let (mut kept, mut rest) = (Vec::new(), Vec::new());
    for c in sorted {
        let far = kept.iter().all(|k: &Candidate| angular_distance(k.pose.quat(), c.pose.quat()) >= SEPARATION);
        if far && kept.len() < size { kept.push(c) } else { rest.push(c) }
    }
    kept.extend(rest.into_iter().take(size.saturating_sub(kept.len())));
    kept
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flips_turn_by_half_a_turn_about_the_ray_and_across_it() {
        let pose = Rigid::from_quat(Quat::from_euler(glam::EulerRot::XYZ, 0.3, -1.2, 2.0), Vec3::new(0.4, -0.2, 2.0));
        let ray = pose.translation.normalize();
        for (i, flip) in flips(&pose).iter().enumerate() {
            assert!((angular_distance(flip.quat(), pose.quat()) - std::f32::consts::PI).abs() < 1e-3);
            assert_eq!(flip.translation, pose.translation);
            // Object points on the ray stay on it under the turn about the ray; the others mirror it.
            let on_ray = pose.inverse().point(pose.translation + ray);
            let moved = flip.point(on_ray) - pose.translation;
            let want = if i == 0 { ray } else { -ray };
            assert!((moved - want).length() < 1e-4, "{i}: {moved} vs {want}");
        }
    }

    #[test]
    fn the_ranking_keeps_distinct_poses_first() {
        let at = |deg: f32, loss: f32| Candidate {
            pose: Rigid::from_quat(Quat::from_rotation_y(deg.to_radians()), Vec3::Z * 2.0),
            loss,
        };
        let kept = distinct(vec![at(0.0, 0.1), at(3.0, 0.2), at(40.0, 0.3), at(45.0, 0.4)], 3);
        let losses: Vec<f32> = kept.iter().map(|c| c.loss).collect();
        assert_eq!(losses, [0.1, 0.3, 0.2]);
    }
}
