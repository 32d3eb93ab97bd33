//! Refinement converges from perturbed poses through a differentiable test renderer: the soft-volume
//! object is rendered at the true pose and resampled into a full-frame query (`SoftVolume::query`:
//! mask = hit probability > ½, depth = D̂·M̂ as the depth loss compares it), then 12 candidates
//! perturbed by 10–15° and 0.05–0.1 units are refined with the `adam_slow` preset against it.

#[path = "../../tests/common/slow.rs"]
mod slow;
#[path = "support/soft_volume.rs"]
mod soft_volume;

use burn::tensor::{Tensor, TensorData};
use glam::{Quat, Vec3};
use latentfusion_core::rotation::{angular_distance, random_direction, random_rotation};
use latentfusion_core::{Intrinsics, Rigid, seed};
use latentfusion_pose::coarse::Candidate;
use latentfusion_pose::frame::{FramePrediction, PoseBatch, ScoringFrame};
use latentfusion_pose::refine::{CandidateLoss, RefineConfig, refine, refine_with};
use latentfusion_pose::renderer::PoseRenderer;
use rand::Rng;
use soft_volume::SoftVolume;

/// A 384² query camera: the object (about 0.65 units across) spans about 125 px at depth 2.5, so that
/// the frame's nearest-pixel sampling of the query is fine (7.5 px per frame pixel).
const K: Intrinsics = Intrinsics { fx: 480.0, fy: 480.0, cx: 192.0, cy: 192.0, width: 384, height: 384 };

/// Rotation (radians) and translation errors of `pose` w.r.t. `truth`.
fn errors(pose: &Rigid, truth: &Rigid) -> (f32, f32) {
    (angular_distance(pose.quat(), truth.quat()), pose.translation.distance(truth.translation))
}

/// `n` poses rotated by 10–15° about random axes and shifted by 0.05–0.1 in random directions.
fn perturbed(truth: &Rigid, n: usize, seed_value: u64) -> Vec<Candidate> {
    let mut rng = seed::rng(seed_value, &[2]);
    (0..n)
        .map(|_| {
            let angle = rng.random_range(10.0_f32..15.0).to_radians();
            let rotation = Quat::from_axis_angle(random_direction(&mut rng), angle) * truth.quat();
            let shift = random_direction(&mut rng) * rng.random_range(0.05..0.1);
            Candidate { pose: Rigid::from_quat(rotation, truth.translation + shift), loss: f32::INFINITY }
        })
        .collect()
}

#[test]
fn refinement_converges_from_perturbed_poses_through_a_differentiable_test_renderer() {
    if !slow::slow_tests_enabled("refinement_converges_from_perturbed_poses_through_a_differentiable_test_renderer") {
        return;
    }
    let renderer = SoftVolume::new(32, 15.2); // crops of 195 px (±0.5 units) at depth 2.5
    let truth = Rigid::from_quat(random_rotation(&mut seed::rng(3, &[1])), Vec3::new(0.04, -0.03, 2.5));
    let query = renderer.query(K, truth);
    // The frame is centred on a slightly wrong initial translation, as the coarse stage gives it.
    let centre = truth.translation + Vec3::new(0.02, -0.01, 0.03);
    let frame = ScoringFrame::new(&query, centre, (48, renderer.camera_dist()), 48, 1.25);
    let candidates = perturbed(&truth, 12, 11);
    let refined = refine(&renderer, &frame, &candidates, &RefineConfig::adam_slow());

    assert_eq!(refined.len(), candidates.len());
    assert!(refined.windows(2).all(|w| w[0].loss <= w[1].loss), "ranked by loss");
    let within = |c: &Candidate| {
        let (rotation, translation) = errors(&c.pose, &truth);
        rotation < 2.0_f32.to_radians() && translation < 0.02
    };
    assert!(!candidates.iter().any(within), "the perturbations start outside the tolerance");
    let converged = refined.iter().filter(|c| within(c)).count();
    let report: Vec<_> = refined
        .iter()
        .map(|c| {
            let (r, t) = errors(&c.pose, &truth);
            format!("{:.2}° {:.4} (loss {:.5})", r.to_degrees(), t, c.loss)
        })
        .collect();
    assert!(converged >= 11, "{converged} of 12 within (2°, 0.02):\n{}", report.join("\n"));
    assert!(within(&refined[0]), "the best-ranked candidate converged: {}", report[0]);
}

/// A 32³ soft volume at a random pose (seed stream `stream`) and its 48² scoring frame.
fn small_scene(stream: u64) -> (SoftVolume, Rigid, ScoringFrame) {
    let renderer = SoftVolume::new(32, 15.2);
    let truth = Rigid::from_quat(random_rotation(&mut seed::rng(5, &[stream])), Vec3::new(0.0, 0.02, 2.5));
    let query = renderer.query(K, truth);
    let frame = ScoringFrame::new(&query, truth.translation, (48, renderer.camera_dist()), 48, 1.25);
    (renderer, truth, frame)
}

/// With `keep_best`, a candidate comes back at the lowest loss it reached, never worse than where it
/// started; the same steps without it end worse than they started for some candidate (a learning
/// rate far too large makes Adam overshoot), so the property is the option's doing.
#[test]
fn keep_best_never_returns_a_candidate_worse_than_its_start() {
    let (renderer, truth, frame) = small_scene(1);
    let wild = RefineConfig { num_iters: 6, lr: 0.3, plateau_patience: 100, ..RefineConfig::adam_slow() };
    let loss =
        |c: &Candidate, config: RefineConfig| refine(&renderer, &frame, std::slice::from_ref(c), &config)[0].loss;
    let (mut overshoots, candidates) = (0, perturbed(&truth, 4, 13));
    for c in &candidates {
        let start = loss(c, RefineConfig { num_iters: 0, ..wild.clone() });
        let (last, kept) = (loss(c, wild.clone()), loss(c, RefineConfig { keep_best: true, ..wild.clone() }));
        // (The losses during the steps come from the autodiff device, the others from the plain one.)
        let at_most = |x: f32| kept <= x * (1.0 + 1e-5);
        assert!(at_most(start) && at_most(last), "kept {kept}, start {start}, last step {last}");
        overshoots += usize::from(last > start);
    }
    assert!(overshoots > 0, "no candidate ended worse than it started without keep_best");
}

/// An extra term that adds `penalty` to the first candidate's loss only.
struct PenaliseFirst(f32);

impl CandidateLoss for PenaliseFirst {
    fn loss(&self, poses: &PoseBatch, _prediction: &FramePrediction) -> Tensor<1> {
        let mut values = vec![0.0; poses.len()];
        values[0] = self.0;
        Tensor::from_data(TensorData::new(values, [poses.len()]), &poses.translation.device())
    }
}

/// With `rank_by_image` the refined candidates are ranked by the image losses alone: the true pose,
/// which an extra term penalises, ranks first with it and last without it.
#[test]
fn rank_by_image_ranks_by_the_image_losses_without_the_extra_terms() {
    let (renderer, truth, frame) = small_scene(3);
    let mut candidates = vec![Candidate { pose: truth, loss: f32::INFINITY }];
    candidates.extend(perturbed(&truth, 2, 17));
    let rank = |rank_by_image: bool| {
        let config = RefineConfig { num_iters: 0, rank_by_image, ..RefineConfig::adam_slow() };
        let refined = refine_with(&renderer, &frame, &candidates, &config, Some(&PenaliseFirst(10.0)));
        refined.iter().map(|c| errors(&c.pose, &truth).0).collect::<Vec<f32>>()
    };
    let (by_image, by_total) = (rank(true), rank(false));
    assert!(by_image[0] < 1e-3, "the truth first by its image loss: {by_image:?}");
    assert!(by_total[2] < 1e-3, "the truth last with the penalty: {by_total:?}");
}

/// With `flip_starts` a candidate's 180° turns are refined beside it: from the truth turned about the
/// image's x axis (a front/back flip), the best refined pose is the truth; without them it stays
/// turned.
#[test]
fn flip_starts_refine_the_turns_that_undo_a_front_back_flip() {
    let (renderer, truth, frame) = small_scene(4);
    let flipped = latentfusion_pose::coarse::flips::flips(&truth)[1];
    let start = [Candidate { pose: flipped, loss: f32::INFINITY }];
    let best = |flip_starts: usize| {
        let config = RefineConfig { num_iters: 4, flip_starts, ..RefineConfig::adam_slow() };
        let refined = refine(&renderer, &frame, &start, &config);
        (refined.len(), errors(&refined[0].pose, &truth).0.to_degrees())
    };
    let ((n_with, with), (n_without, without)) = (best(1), best(0));
    assert_eq!((n_with, n_without), (4, 1), "the start and its three turns");
    assert!(with < 5.0, "the turn back found: {with:.1}°");
    assert!(without > 150.0, "refinement alone does not undo the flip: {without:.1}°");
}

/// The turned starts leave the refinement of the candidates as it is without them: from the truth,
/// whose loss stalls at once, the candidate stops after `converge_patience` steps and comes back at
/// the same pose, although its turns, far off, would still be improving.
#[test]
fn flip_starts_leave_the_refinement_of_the_candidates_as_it_was() {
    let (renderer, truth, frame) = small_scene(6);
    let candidates = [Candidate { pose: truth, loss: f32::INFINITY }];
    let near = |flip_starts: usize| {
        let config = RefineConfig { num_iters: 14, converge_patience: 3, flip_starts, ..RefineConfig::adam_slow() };
        let refined = refine(&renderer, &frame, &candidates, &config);
        let near: Vec<Rigid> =
            refined.iter().map(|c| c.pose).filter(|p| errors(p, &truth).0 < 90f32.to_radians()).collect();
        (refined.len(), near)
    };
    let ((n_with, with), (n_without, without)) = (near(1), near(0));
    assert_eq!((n_with, n_without, with.len(), without.len()), (4, 1, 1, 1));
    let (rotation, translation) = errors(&with[0], &without[0]);
    assert!(rotation < 1e-4 && translation < 1e-5, "{rotation} rad, {translation} apart");
}
