//! Fine stage: gradient refinement of the coarse candidates through the renderer (paper §4.2, original
//! `pose/estimation.py: GradientPoseEstimator`). Each candidate's log-quaternion ω and translation t get
//! their own Adam and ReduceLROnPlateau; all candidates are rendered as one batch on an autodiff
//! device; the loop stops early when the candidates' mean loss stops improving; candidates come back ranked by
//! their loss at the final poses (the original's) or, with `keep_best`, at the lowest-loss pose each
//! reached (this port: Adam at a fixed rate wanders once the loss plateaus; docs/pose.md §4), and with
//! `rank_by_image` ranked by the image losses alone; with `flip_starts` the best candidates' 180° turns
//! are refined beside them.
//!
//! The original also optimises the crop viewport, but at lr 0.01 px it barely moves, so it is not a
//! parameter here: the zoom viewport follows t ([`crate::frame::zoom_viewports`]).

mod adam;
mod config;
mod plateau;
mod rotation;

use burn::tensor::{Device, Tensor, TensorData};
use glam::Vec3;
use latentfusion_core::Rigid;
use latentfusion_core::rotation::{qexp, qlog};

use adam::Adam;
pub use config::{RefineConfig, RefineConfigError};
use plateau::Plateau;
pub use rotation::rotation_from_log_quat;

use crate::coarse::Candidate;
use crate::coarse::flips::flips;
use crate::frame::{FramePrediction, FrameTarget, PoseBatch, ScoringFrame, values};
use crate::losses::frame_losses;
use crate::renderer::PoseRenderer;

/// The parameters of one candidate: ω (3) then t (3).
type Params = [f32; 6];

/// Steps a turned start ([`RefineConfig::flip_starts`]) is refined before it must beat every one of
/// the candidates to stay.
const TRIAL_STEPS: usize = 10;

/// Stop when the best mean loss improved by less than this for `converge_patience` steps.
const CONVERGE_DELTA: f32 = 1e-6;

/// An extra loss term per candidate (the latent loss), added to the image terms.
pub trait CandidateLoss: Sync {
    /// The weighted term `[B]` for `poses` and their prediction in the frame, on the poses' device and
    /// differentiable in them there.
    fn loss(&self, poses: &PoseBatch, prediction: &FramePrediction) -> Tensor<1>;
}

/// The sum of several terms (the latent loss, the colour term).
pub struct Terms<'a>(pub Vec<&'a dyn CandidateLoss>);

impl Terms<'_> {
    /// The sum as one term, None when there is none.
    pub fn some(&self) -> Option<&dyn CandidateLoss> {
        (!self.0.is_empty()).then_some(self as &dyn CandidateLoss)
    }
}

impl CandidateLoss for Terms<'_> {
    fn loss(&self, poses: &PoseBatch, prediction: &FramePrediction) -> Tensor<1> {
        let zero = Tensor::<1>::zeros([poses.len()], &poses.translation.device());
        self.0.iter().fold(zero, |sum, term| sum + term.loss(poses, prediction))
    }
}

/// Refines `candidates` (and the 180° turns of the first `config.flip_starts`) with the image losses
/// of `config.weights` and returns them ranked by loss.
pub fn refine(
    renderer: &dyn PoseRenderer,
    frame: &ScoringFrame,
    candidates: &[Candidate],
    config: &RefineConfig,
) -> Vec<Candidate> {
    refine_with(renderer, frame, candidates, config, None)
}

/// [`refine`] with an optional `extra` term added to every candidate's loss. The turned starts of
/// `config.flip_starts` ride in the same batch, for [`TRIAL_STEPS`] steps or, where one then beats
/// every one of `candidates`, to the end; the stopping rule reads the mean loss of `candidates` alone,
/// so that `candidates` are refined as they are without them.
pub fn refine_with(
    renderer: &dyn PoseRenderer,
    frame: &ScoringFrame,
    candidates: &[Candidate],
    config: &RefineConfig,
    extra: Option<&dyn CandidateLoss>,
) -> Vec<Candidate> {
    let objective = Objective { renderer, frame, config, extra };
    let starts: Vec<Rigid> = candidates.iter().map(|c| c.pose).collect();
    let turned = starts.iter().take(config.flip_starts).flat_map(flips).collect::<Vec<_>>();
    let mut refined = objective.refine_batch(&[starts, turned].concat(), candidates.len());
    refined.sort_by(|a, b| a.loss.total_cmp(&b.loss));
    refined
}

/// ω = log q of the pose's rotation (w ≥ 0) and t.
fn to_params(pose: &Rigid) -> Params {
    let (w, t) = (qlog(pose.quat()), pose.translation);
    [w.x, w.y, w.z, t.x, t.y, t.z]
}

fn to_pose(p: &Params) -> Rigid {
    Rigid::from_quat(qexp(Vec3::new(p[0], p[1], p[2])), Vec3::new(p[3], p[4], p[5]))
}

/// What is minimised.
struct Objective<'a> {
    renderer: &'a dyn PoseRenderer,
    frame: &'a ScoringFrame,
    config: &'a RefineConfig,
    extra: Option<&'a dyn CandidateLoss>,
}

impl Objective<'_> {
    /// The per-candidate losses `[B]` of the poses (ω, t) given as tensors.
    fn forward(&self, omega: Tensor<2>, translation: Tensor<2>, target: &FrameTarget) -> Tensor<1> {
        let poses = PoseBatch { rotation: rotation_from_log_quat(omega), translation };
        let prediction = self.frame.predict(self.renderer, &poses);
        let image = frame_losses(&prediction, target, &self.config.weights);
        match self.extra {
            Some(extra) => image + extra.loss(&poses, &prediction),
            None => image,
        }
    }

    /// Each candidate's loss and its gradient w.r.t. its own (ω, t) (the losses are summed, so a
    /// candidate's gradient is that of its own loss).
    fn loss_and_gradient(&self, params: &[Params], target: &FrameTarget, device: &Device) -> (Vec<f32>, Vec<Params>) {
        let (omega, translation) = tensors(params, device);
        let (omega, translation) = (omega.require_grad(), translation.require_grad());
        let losses = self.forward(omega.clone(), translation.clone(), target);
        let grads = losses.clone().sum().backward();
        let grad = |x: &Tensor<2>| x.grad(&grads).map_or_else(|| vec![0.0; 3 * params.len()], values);
        let (g_omega, g_t) = (grad(&omega), grad(&translation));
        let grads = (0..params.len())
            .map(|i| {
                let (w, t) = (&g_omega[3 * i..3 * i + 3], &g_t[3 * i..3 * i + 3]);
                [w[0], w[1], w[2], t[0], t[1], t[2]]
            })
            .collect();
        (values(losses), grads)
    }

    /// Each candidate's loss, without gradients.
    fn losses(&self, params: &[Params], target: &FrameTarget, device: &Device) -> Vec<f32> {
        let (omega, translation) = tensors(params, device);
        values(self.forward(omega, translation, target))
    }

    /// Refines `starts` as one batch on an autodiff device, stopping on the mean loss of the first
    /// `watched`; the others (turned starts) leave the batch after [`TRIAL_STEPS`] unless one's loss is
    /// then below the best of the watched. Each candidate comes back at its last pose, or at its
    /// lowest-loss one with `keep_best`, with its ranking loss (unsorted).
    fn refine_batch(&self, starts: &[Rigid], watched: usize) -> Vec<Candidate> {
        if starts.is_empty() {
            return Vec::new();
        }
        let config = self.config;
        let device = Device::flex().autodiff();
        let target = self.frame.target(&device);
        let mut params: Vec<Params> = starts.iter().map(to_params).collect();
        let mut adams = vec![Adam::<6>::default(); params.len()];
        let plateau = Plateau::new(config.lr, config.plateau_factor, config.plateau_patience, config.plateau_threshold);
        let mut plateaus = vec![plateau; params.len()];
        let mut convergence = Convergence::new(config.converge_patience);
        // Each candidate's lowest loss seen and its pose (the poses before each step's update).
        let mut best: Vec<(f32, Params)> = params.iter().map(|&p| (f32::INFINITY, p)).collect();
        let mut active: Vec<usize> = (0..params.len()).collect();
        for step in 0..config.num_iters {
            let batch: Vec<Params> = active.iter().map(|&i| params[i]).collect();
            let (losses, grads) = self.loss_and_gradient(&batch, &target, &device);
            for ((&i, loss), grad) in active.iter().zip(&losses).zip(&grads) {
                if *loss < best[i].0 {
                    best[i] = (*loss, params[i]);
                }
                // A candidate whose loss or gradient is not finite keeps its pose.
                if loss.is_finite() && grad.iter().all(|g| g.is_finite()) {
                    adams[i].step(&mut params[i], grad, plateaus[i].lr());
                    plateaus[i].step(*loss);
                }
            }
            let mean = losses[..watched].iter().sum::<f32>() / watched as f32;
            tracing::debug!(step, mean_loss = mean, ?losses, "refine");
            if convergence.step(mean) {
                break;
            }
            if step + 1 == TRIAL_STEPS {
                let best_watched = losses[..watched].iter().copied().fold(f32::INFINITY, f32::min);
                active = active
                    .into_iter()
                    .zip(&losses)
                    .filter(|&(i, l)| i < watched || *l < best_watched)
                    .map(|(i, _)| i)
                    .collect();
            }
        }
        self.ranked(&params, &best)
    }

    /// The candidates kept from the final `params` and each one's `best` (loss, pose), with their
    /// ranking losses: the full loss, or the image losses alone with `rank_by_image`.
    fn ranked(&self, params: &[Params], best: &[(f32, Params)]) -> Vec<Candidate> {
        let plain = Device::flex();
        let target = self.frame.target(&plain);
        let losses = self.losses(params, &target, &plain);
        let last = params.iter().zip(losses);
        let kept = last.zip(best).map(|((p, loss), &(best_loss, best_p))| {
            if self.config.keep_best && best_loss < loss { (best_p, best_loss) } else { (*p, loss) }
        });
        let (kept, mut losses): (Vec<Params>, Vec<f32>) = kept.unzip();
        if self.config.rank_by_image && self.extra.is_some() {
            losses = Objective { extra: None, ..*self }.losses(&kept, &target, &plain);
        }
        kept.iter().zip(losses).map(|(p, loss)| Candidate { pose: to_pose(p), loss }).collect()
    }
}

/// ω `[B, 3]` and t `[B, 3]` on `device`.
fn tensors(params: &[Params], device: &Device) -> (Tensor<2>, Tensor<2>) {
    let column = |range: std::ops::Range<usize>| {
        let data: Vec<f32> = params.iter().flat_map(|p| p[range.clone()].to_vec()).collect();
        Tensor::from_data(TensorData::new(data, [params.len(), 3]), device)
    };
    (column(0..3), column(3..6))
}

/// Early stopping: true once the best loss improved by less than [`CONVERGE_DELTA`] for `patience`
/// consecutive steps.
#[derive(Clone, Debug)]
struct Convergence {
    patience: usize,
    best: f32,
    stalled: usize,
}

impl Convergence {
    fn new(patience: usize) -> Convergence {
        Convergence { patience, best: f32::INFINITY, stalled: 0 }
    }

    fn step(&mut self, loss: f32) -> bool {
        if self.best - loss < CONVERGE_DELTA {
            self.stalled += 1;
        } else {
            self.stalled = 0;
        }
        self.best = self.best.min(loss);
        self.stalled >= self.patience
    }
}

#[cfg(test)]
mod tests {
    use glam::Quat;

    use super::*;

    #[test]
    fn params_round_trip_the_pose() {
        let pose = Rigid::from_quat(Quat::from_axis_angle(Vec3::new(0.3, -0.5, 0.8).normalize(), 2.5), Vec3::Z * 3.0);
        let back = to_pose(&to_params(&pose));
        assert!(back.rotation.abs_diff_eq(pose.rotation, 1e-5) && back.translation == pose.translation);
    }

    #[test]
    fn convergence_needs_patience_consecutive_stalls() {
        let mut c = Convergence::new(2);
        // 1.0 improves on ∞; 0.9999995 stalls (< 1e-6 better); 0.5 improves and resets; two stalls stop.
        let stops: Vec<bool> = [1.0, 0.999_999_5, 0.5, 0.5, 0.6].into_iter().map(|l| c.step(l)).collect();
        assert_eq!(stops, [false, false, false, false, true]);
    }
}
