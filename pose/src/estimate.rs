//! One query, end to end (paper §4): initial translation → coarse cross-entropy search → gradient
//! refinement of its ranking → the best pose, in object units.

use std::time::Instant;

use latentfusion_core::Rigid;

use crate::coarse::{Candidate, CoarseError, coarse_search, initial_translation};
use crate::config::PoseConfig;
use crate::frame::ScoringFrame;
use crate::query::Query;
use crate::refine::refine;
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

/// Estimates the object's pose in `query` with `config`.
pub fn estimate(renderer: &dyn PoseRenderer, query: &Query, config: &PoseConfig) -> Result<Estimate, EstimateError> {
    let start = Instant::now();
    let coarse = coarse_search(renderer, query, &config.coarse)?;
    let refined = if config.refine.num_iters == 0 {
        Vec::new()
    } else {
        let frame =
            scoring_frame(renderer, query, initial_translation(query).map_err(CoarseError::from)?, &config.coarse);
        refine(renderer, &frame, &coarse, &config.refine)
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

/// The scoring window of the coarse search at `centre` (also the refinement's).
fn scoring_frame(
    renderer: &dyn PoseRenderer,
    query: &Query,
    centre: glam::Vec3,
    config: &crate::coarse::CoarseConfig,
) -> ScoringFrame {
    let margin = config.frame_margin * renderer.size() as f32 / config.frame_size as f32;
    ScoringFrame::new(query, centre, config.frame_size, renderer.camera_dist(), margin)
}
