//! The latent loss (paper §4.2 "latent loss", original `pose/utils.py: default_pose_loss` key `latent`):
//! a distance between Φ′ (p↓'s features) of the latent object rendered at θ and of the query encoded
//! as a single view at θ and rendered at θ. The original uses the cosine distance, the paper L1. The
//! query is cropped at each candidate's own zoom viewport (the original crops it with the query's own
//! camera, the ground truth on datasets); the crop is a constant, the cameras are not.

use burn::tensor::Tensor;
use glam::Mat3;
use latentfusion_core::Viewport;
use latentfusion_trainer::data::{CroppedView, Filter, NetView, Planar, ViewArrays, ViewCamera, resample};
use serde::{Deserialize, Serialize};

use super::NetworkRenderer;
use crate::frame::{FramePrediction, PoseBatch, values, zoomed_cameras};
use crate::query::Query;
use crate::refine::CandidateLoss;

/// How Φ′ of the render and of the autoencoded query are compared.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LatentMetric {
    /// 1 − cos between the flattened features (the original code).
    #[default]
    Cosine,
    /// Mean absolute difference (the paper).
    L1,
}

/// The latent loss of one query, weighted, as a refinement term ([`crate::refine::refine_with`]).
pub struct LatentLoss<'a> {
    renderer: &'a NetworkRenderer,
    query: &'a Query,
    color: Planar,
    mask: Planar,
    depth: Planar,
    weight: f32,
    metric: LatentMetric,
}

impl<'a> LatentLoss<'a> {
    /// The term `weight` · distance for `query` (object units) drawn by `renderer`; from a
    /// [`crate::refine::RefineConfig`]: `weight = weights.latent`, `metric = latent_metric`.
    pub fn new(renderer: &'a NetworkRenderer, query: &'a Query, weight: f32, metric: LatentMetric) -> Self {
        let (color, mask, depth) =
            (Planar::from_rgb(&query.color), Planar::from_mask(&query.mask), Planar::from_depth(&query.depth));
        LatentLoss { renderer, query, color, mask, depth, weight, metric }
    }

    /// The query zoomed like a reference view at each candidate's viewport (clean normalisation).
    fn crops(&self, poses: &PoseBatch, viewports: &[Viewport]) -> Vec<NetView> {
        let s = self.renderer.size;
        poses
            .to_poses()
            .into_iter()
            .zip(viewports)
            .map(|(pose, viewport)| {
                let crop = |image: &Planar, filter| resample(image, viewport, s, s, filter);
                let camera =
                    ViewCamera { intrinsics: self.query.intrinsics, camera_from_object: pose, viewport: *viewport };
                NetView::clean(&CroppedView {
                    color: crop(&self.color, Filter::Bilinear),
                    mask: crop(&self.mask, Filter::Nearest),
                    depth: crop(&self.depth, Filter::Nearest),
                    camera,
                })
            })
            .collect()
    }
}

impl CandidateLoss for LatentLoss<'_> {
    fn loss(&self, poses: &PoseBatch, _prediction: &FramePrediction) -> Tensor<1> {
        let target = poses.translation.device();
        let b = poses.len();
        let cameras = zoomed_cameras(&self.query.intrinsics, poses, self.renderer);
        let viewports: Vec<Viewport> = values(cameras.viewport.clone().detach())
            .chunks(4)
            .map(|v| Viewport { x0: v[0], y0: v[1], x1: v[2], y1: v[3] })
            .collect();
        let crops = self.crops(poses, &viewports);
        let per_object: Vec<&[NetView]> = crops.chunks(1).collect();
        let device = self.renderer.device_for(&target);
        let input = ViewArrays::stack(&per_object, self.renderer.size, Mat3::IDENTITY).to_tensors(&device);
        let cameras = cameras.to_device(&device);
        let model = &self.renderer.model;
        let depth = self.renderer.input_depth.then(|| input.depth.clone());
        let encoded = model.encode(input.color, input.mask, depth, &cameras); // [B, C, N, N, N]
        let autoencoded = flat(model.render(encoded, &cameras, 1).latent_2d);
        let rendered = flat(model.render(self.renderer.latent.clone(), &cameras, b).latent_2d);
        let distance = match self.metric {
            LatentMetric::Cosine => {
                let dot = (rendered.clone() * autoencoded.clone()).sum_dim(1);
                let norm = |x: Tensor<2>| x.powi_scalar(2).sum_dim(1).sqrt();
                let cos = dot / (norm(rendered) * norm(autoencoded)).add_scalar(1e-8);
                cos.neg().add_scalar(1.0)
            }
            LatentMetric::L1 => (rendered - autoencoded).abs().mean_dim(1),
        };
        distance.reshape([b]).mul_scalar(self.weight).to_device(&target)
    }
}

/// `[B, C, H, W]` → `[B, C·H·W]`.
fn flat(x: Tensor<4>) -> Tensor<2> {
    let [b, c, h, w] = x.dims();
    x.reshape([b, c * h * w])
}

#[cfg(test)]
mod tests {
    use burn::tensor::Device;
    use glam::{Quat, Vec3};
    use latentfusion_core::Rigid;

    use super::super::tests::{query, renderer};
    use super::*;
    use crate::coarse::Candidate;
    use crate::frame::ScoringFrame;
    use crate::refine::{RefineConfig, refine_with};
    use crate::renderer::PoseRenderer;

    /// Two candidates near the query's pose `truth`.
    fn candidates(truth: Rigid) -> [Rigid; 2] {
        let a = Rigid { translation: Vec3::new(0.05, -0.02, 2.6), ..truth };
        [a, Rigid::from_quat(Quat::from_rotation_y(0.4) * a.quat(), Vec3::new(-0.03, 0.04, 2.4))]
    }

    /// The term for `poses` on `device`, and the poses' translation tensor.
    fn term(loss: &LatentLoss, frame: &ScoringFrame, poses: &[Rigid], device: &Device) -> (Tensor<1>, Tensor<2>) {
        let mut batch = PoseBatch::from_poses(poses, device);
        if device.is_autodiff() {
            batch.translation = batch.translation.require_grad();
        }
        let prediction = frame.predict(loss.renderer, &batch);
        (loss.loss(&batch, &prediction), batch.translation)
    }

    #[test]
    fn candidates_are_scored_independently_in_range_and_with_gradients() {
        let (renderer, _) = renderer();
        let (query, truth) = query();
        let frame = ScoringFrame::new(&query, truth.translation, (24, renderer.camera_dist()), 24, 1.2);
        let poses = candidates(truth);
        let cosine = LatentLoss::new(&renderer, &query, 0.5, LatentMetric::Cosine);
        let plain = Device::flex();
        let both = values(term(&cosine, &frame, &poses, &plain).0);
        let first = values(term(&cosine, &frame, &poses[..1], &plain).0);
        assert!((both[0] - first[0]).abs() < 1e-5, "{both:?} vs {first:?}");
        assert!(both.iter().all(|l| (0.0..=1.0).contains(l)) && (both[0] - both[1]).abs() > 1e-6, "{both:?}");
        let l1 = LatentLoss::new(&renderer, &query, 1.0, LatentMetric::L1);
        let l1 = values(term(&l1, &frame, &poses, &plain).0);
        assert!(l1.iter().all(|l| l.is_finite() && *l > 0.0) && l1 != both, "{l1:?}");
        let (out, translation) = term(&cosine, &frame, &poses, &Device::flex().autodiff());
        assert!((values(out.clone())[1] - both[1]).abs() < 1e-5);
        let g = values(translation.grad(&out.sum().backward()).expect("gradient w.r.t. t"));
        assert!(g.iter().all(|v| v.is_finite()) && g.iter().any(|v| v.abs() > 1e-7), "{g:?}");
    }

    #[test]
    fn refine_takes_the_latent_term() {
        let (renderer, _) = renderer();
        let (query, truth) = query();
        let frame = ScoringFrame::new(&query, truth.translation, (24, renderer.camera_dist()), 24, 1.2);
        let latent = LatentLoss::new(&renderer, &query, 0.2, LatentMetric::Cosine);
        let start: Vec<Candidate> = candidates(truth).map(|pose| Candidate { pose, loss: f32::INFINITY }).into();
        let config = RefineConfig { num_iters: 2, ..RefineConfig::adam_latent() };
        let refined = refine_with(&renderer, &frame, &start, &config, Some(&latent));
        assert_eq!(refined.len(), 2);
        assert!(refined.iter().all(|c| c.loss.is_finite() && c.pose != start[0].pose && c.pose != start[1].pose));
        // The scores include the latent term (1 − cos > 0): above the image terms alone.
        let score = |extra: Option<&dyn CandidateLoss>| {
            let unrefined = RefineConfig { num_iters: 0, ..config.clone() };
            refine_with(&renderer, &frame, &start, &unrefined, extra).iter().map(|c| c.loss).sum::<f32>()
        };
        assert!(score(Some(&latent)) > score(None) + 1e-6);
    }
}
