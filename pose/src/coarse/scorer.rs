//! Candidate scoring of the coarse stage: poses rendered in batches into one scoring frame around the
//! initial translation, their weighted frame losses plus an optional extra term, and the translations
//! their renders suggest ([`super::align`]).

use burn::tensor::Device;
use glam::Vec3;
use latentfusion_core::Rigid;

use super::align::AlignTarget;
use super::cem::scoring_frame;
use super::config::CoarseConfig;
use crate::frame::{FrameTarget, PoseBatch, ScoringFrame, values};
use crate::losses::{LossWeights, frame_losses};
use crate::query::Query;
use crate::refine::CandidateLoss;
use crate::renderer::PoseRenderer;

/// Renders and scores candidate poses in one frame around the initial translation.
pub(super) struct Scorer<'a> {
    renderer: &'a dyn PoseRenderer,
    frame: ScoringFrame,
    target: FrameTarget,
    weights: LossWeights,
    batch_size: usize,
    device: Device,
    /// An extra per-candidate term (the latent loss).
    extra: Option<&'a dyn CandidateLoss>,
    /// The query's side of the translation alignment, when `align_translation` is on.
    align: Option<AlignTarget>,
}

impl<'a> Scorer<'a> {
    pub(super) fn new(
        renderer: &'a dyn PoseRenderer,
        query: &Query,
        t0: Vec3,
        config: &CoarseConfig,
        extra: Option<&'a dyn CandidateLoss>,
    ) -> Scorer<'a> {
        let frame = scoring_frame(renderer, query, t0, config);
        let device = Device::flex();
        let target = frame.target(&device);
        let align = config.align_translation.then(|| AlignTarget::new(&frame));
        let (weights, batch_size) = (config.weights, config.batch_size);
        Scorer { renderer, frame, target, weights, batch_size, device, extra, align }
    }

    /// The loss of each pose and its suggested translation, scored `batch_size` at a time.
    pub(super) fn score(&self, poses: &[Rigid]) -> Vec<(f32, Vec3)> {
        poses
            .chunks(self.batch_size)
            .flat_map(|chunk| {
                let batch = PoseBatch::from_poses(chunk, &self.device);
                let pred = self.frame.predict(self.renderer, &batch);
                let loss = frame_losses(&pred, &self.target, &self.weights);
                let losses = values(match self.extra {
                    Some(extra) => loss + extra.loss(&batch, &pred),
                    None => loss,
                });
                let aligned = match &self.align {
                    Some(align) => align.translations(&self.frame, chunk, &pred),
                    None => chunk.iter().map(|p| p.translation).collect(),
                };
                losses.into_iter().zip(aligned).collect::<Vec<_>>()
            })
            .collect()
    }
}
