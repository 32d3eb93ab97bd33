//! One query, end to end (paper §4): initial translation → coarse cross-entropy search → gradient
//! refinement of its ranking → the best pose, in object units.

use std::time::Instant;

use latentfusion_core::Rigid;

use crate::coarse::{Candidate, CoarseError, coarse_search_with, initial_translation, scoring_frame};
use crate::config::PoseConfig;
use crate::latent::{LatentLoss, NetworkRenderer};
use crate::query::Query;
use crate::refine::{CandidateLoss, refine, refine_with};
use crate::renderer::PoseRenderer;

/// Why no pose came out.
#[derive(Debug, thiserror::Error)]
pub enum EstimateError {
    /// The coarse search could not run.
    #[error(transparent)]
    Coarse(#[from] CoarseError),
    /// No candidate to return (a zero ranking size, or no initial pose given).
    #[error("no pose candidate: check ranking_size and the initial poses")]
    NoCandidates,
}

/// The result of [`estimate`].
#[derive(Clone, Debug)]
pub struct Estimate {
    /// The best pose (object to camera, object units).
    pub pose: Rigid,
    /// Its loss (lower is better).
    pub loss: f32,
    /// Wall-clock seconds of the whole estimate.
    pub seconds: f64,
    /// The coarse stage's ranking.
    pub coarse: Vec<Candidate>,
    /// The refined candidates, best first (empty when refinement is off).
    pub refined: Vec<Candidate>,
}

impl Estimate {
    /// A confidence in (0, 1]: exp(−loss), higher is better (BOP's `score`).
    pub fn score(&self) -> f64 {
        (-f64::from(self.loss)).exp()
    }
}

/// Estimates the object's pose in `query` with `config`, through the network: the latent loss
/// (the stages' `weights.latent`, metric `refine.latent_metric`) joins the image losses where weighted.
pub fn estimate(renderer: &NetworkRenderer, query: &Query, config: &PoseConfig) -> Result<Estimate, EstimateError> {
    let latent =
        |weight: f32| (weight != 0.0).then(|| LatentLoss::new(renderer, query, weight, config.refine.latent_metric));
    let (coarse, refine) = (latent(config.coarse.weights.latent), latent(config.refine.weights.latent));
    let coarse_extra = coarse.as_ref().map(|l| l as &dyn CandidateLoss);
    let refine_extra = refine.as_ref().map(|l| l as &dyn CandidateLoss);
    estimate_with(renderer, query, config, coarse_extra, refine_extra)
}

/// Estimates the object's pose in `query` with any renderer and optional extra terms per stage.
pub fn estimate_with(
    renderer: &dyn PoseRenderer,
    query: &Query,
    config: &PoseConfig,
    coarse_extra: Option<&dyn CandidateLoss>,
    refine_extra: Option<&dyn CandidateLoss>,
) -> Result<Estimate, EstimateError> {
    let start = Instant::now();
    let coarse = coarse_search_with(renderer, query, &config.coarse, coarse_extra)?;
    let refined = if config.refine.num_iters == 0 {
        Vec::new()
    } else {
        let frame =
            scoring_frame(renderer, query, initial_translation(query).map_err(CoarseError::from)?, &config.coarse);
        refine_with(renderer, &frame, &coarse, &config.refine, refine_extra)
    };
    let best = refined.first().or(coarse.first()).copied().ok_or(EstimateError::NoCandidates)?;
    Ok(Estimate { pose: best.pose, loss: best.loss, seconds: start.elapsed().as_secs_f64(), coarse, refined })
}

/// Refinement only, from given initial poses (the synthetic protocol's "refinement from an initial pose").
pub fn refine_from(
    renderer: &dyn PoseRenderer,
    query: &Query,
    initial: &[Rigid],
    config: &PoseConfig,
) -> Result<Estimate, EstimateError> {
    let start = Instant::now();
    let centre = initial.first().map(|p| p.translation).ok_or(EstimateError::NoCandidates)?;
    let frame = scoring_frame(renderer, query, centre, &config.coarse);
    let candidates: Vec<Candidate> = initial.iter().map(|&pose| Candidate { pose, loss: f32::INFINITY }).collect();
    let refined = refine(renderer, &frame, &candidates, &config.refine);
    let best = refined.first().copied().ok_or(EstimateError::NoCandidates)?;
    Ok(Estimate {
        pose: best.pose,
        loss: best.loss,
        seconds: start.elapsed().as_secs_f64(),
        coarse: candidates,
        refined,
    })
}
