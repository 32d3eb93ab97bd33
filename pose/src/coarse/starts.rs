//! The multi-start search (this port; not in the original): the lattice rotations are scored at the
//! initial translation, and the cross-entropy iterations run from each of the best `num_starts` of
//! them that lie at least [`MIN_SEPARATION`] apart, with one Gaussian over the pose's offset from its
//! start. The original's single mixture collapses onto one mode, so near-symmetric objects (a chair
//! turned by 90° or 180°) can end in a wrong mode that scores worse than the true pose. With
//! `align_translation` the searches also follow the translations their renders suggest
//! ([`super::align`]).

use glam::Vec3;
use latentfusion_core::Rigid;
use latentfusion_core::rotation::angular_distance;

use super::Candidate;
use super::cem::{ScoreFn, Scored, iterate, ranked, score_and_align, score_sorted};
use super::config::CoarseConfig;
use super::gmm::Gmm;

/// The smallest rotation between two starts (radians).
pub const MIN_SEPARATION: f32 = 30.0 * std::f32::consts::PI / 180.0;
/// σ of each start's Gaussian in translation (object units).
const START_STD_T: f64 = 0.05;
/// σ of each start's Gaussian in log-quaternion ω (radians, half-angle: about 17° of rotation).
const START_STD_W: f64 = 0.15;
/// Draws per iteration of the final search, as a multiple of `num_samples`.
pub const POLISH_DRAWS: usize = 4;
/// Rounds in which, with `align_translation`, the ranked poses are also scored at the translations
/// their renders suggest (the search's draws scatter t by σ; the suggestion is sharper).
const SNAP_ROUNDS: usize = 2;

/// The best `config.ranking_size` poses seen over the scored `lattice`, the searches from its best
/// distinct rotations and a final search around the best of them with [`POLISH_DRAWS`]× the draws and
/// a third of the spread. The lattice holds `num_gmm_components × num_samples` rotations, as in the
/// original; each search fits a single Gaussian and draws no flips (the starts cover the other modes).
/// With `align_translation` the lattice is scored again at its suggested translations, and the
/// searches start from those.
pub(super) fn multi_start(score: ScoreFn, lattice: Vec<Rigid>, config: &CoarseConfig) -> Vec<Candidate> {
    let size = config.ranking_size;
    let (mut ranking, scored) = score_and_align(score, lattice, Vec::new(), (size, config.align_translation));
    let starts = distinct(&scored, config.num_starts);
    let local = CoarseConfig { num_gmm_components: 1, sample_flipped: false, ..config.clone() };
    for (i, start) in starts.iter().enumerate() {
        ranking = ranked(ranking, search_from(score, start, 1.0, &local, i), size);
    }
    let polish = CoarseConfig { num_samples: POLISH_DRAWS * config.num_samples, ..local };
    let best = ranking[0].pose;
    ranking = ranked(ranking, search_from(score, &best, 1.0 / 3.0, &polish, starts.len()), size);
    if config.align_translation { snap(score, ranking, size) } else { ranking }
}

/// [`SNAP_ROUNDS`] rounds of scoring the ranked poses at the translations their renders suggest.
fn snap(score: ScoreFn, mut ranking: Vec<Candidate>, size: usize) -> Vec<Candidate> {
    for _ in 0..SNAP_ROUNDS {
        let suggested = score_sorted(score, ranking.iter().map(|c| c.pose).collect());
        let snapped = score_sorted(score, suggested.iter().map(Scored::aligned_pose).collect());
        ranking = ranked(ranking, snapped.iter().map(|s| s.candidate), size);
    }
    ranking
}

/// The cross-entropy iterations over offsets from `start`, from a Gaussian `spread` × the start σ.
fn search_from(score: ScoreFn, start: &Rigid, spread: f64, config: &CoarseConfig, index: usize) -> Vec<Candidate> {
    let offset_score = |offsets: &[Rigid]| score(&offsets.iter().map(|o| about(start, o)).collect::<Vec<_>>());
    let found = iterate(&offset_score, start_gmm(start.translation, spread), config, &[index as u64]);
    found.into_iter().map(|c| Candidate { pose: about(start, &c.pose), ..c }).collect()
}

/// The pose whose rotation is `offset`'s (a camera-frame rotation) after `start`'s, at `offset`'s
/// translation.
fn about(start: &Rigid, offset: &Rigid) -> Rigid {
    Rigid::from_quat(offset.quat() * start.quat(), offset.translation)
}

/// The first Gaussian of a search from a start at translation `t`: zero rotation offset, `spread` ×
/// the start σ.
fn start_gmm(t: Vec3, spread: f64) -> Gmm<6> {
    let (vt, vw) = ((spread * START_STD_T).powi(2), (spread * START_STD_W).powi(2));
    Gmm {
        weights: vec![1.0],
        means: vec![[f64::from(t.x), f64::from(t.y), f64::from(t.z), 0.0, 0.0, 0.0]],
        variances: vec![[vt, vt, vt, vw, vw, vw]],
    }
}

/// Up to `n` poses of `sorted`, best first, each at least [`MIN_SEPARATION`] in rotation from those
/// before it, at their suggested translations.
fn distinct(sorted: &[Scored], n: usize) -> Vec<Rigid> {
    let mut starts: Vec<Rigid> = Vec::new();
    for s in sorted {
        if starts.len() == n {
            break;
        }
        let pose = s.aligned_pose();
        if starts.iter().all(|start| angular_distance(start.quat(), pose.quat()) >= MIN_SEPARATION) {
            starts.push(pose);
        }
    }
    starts
}

#[cfg(test)]
mod tests {
    use glam::Quat;

    use super::*;

    #[test]
    fn starts_are_the_best_poses_far_enough_apart() {
        let pose = |deg: f32, loss: f32| Scored {
            candidate: Candidate { pose: Rigid::from_quat(Quat::from_rotation_y(deg.to_radians()), Vec3::Z), loss },
            aligned: Vec3::new(0.1, 0.0, 2.0),
        };
        let sorted = [pose(0.0, 0.1), pose(10.0, 0.2), pose(45.0, 0.3), pose(60.0, 0.4), pose(90.0, 0.5)];
        let starts = distinct(&sorted, 3);
        let angles: Vec<f32> = starts.iter().map(|s| angular_distance(s.quat(), Quat::IDENTITY).to_degrees()).collect();
        assert_eq!(angles.len(), 3);
        assert!([0.0, 45.0, 90.0].iter().zip(&angles).all(|(a, b)| (a - b).abs() < 1e-3), "{angles:?}");
        // The starts sit at the suggested translations.
        assert!(starts.iter().all(|s| s.translation == Vec3::new(0.1, 0.0, 2.0)));
        // An offset of identity is the start itself; offsets rotate in the camera frame.
        let start = starts[1];
        let same = about(&start, &Rigid::from_quat(Quat::IDENTITY, start.translation));
        assert!(angular_distance(same.quat(), start.quat()) < 1e-6);
        let turned = about(&start, &Rigid::from_quat(Quat::from_rotation_z(0.3), Vec3::Z));
        assert!((angular_distance(turned.quat(), start.quat()) - 0.3).abs() < 1e-5);
    }
}
