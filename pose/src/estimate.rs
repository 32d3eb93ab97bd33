//! One query, end to end (paper §4): initial translation → coarse search (the cross-entropy method,
//! or this port's template bank with flips) → gradient refinement of its ranking → the best pose, in
//! object units.

use std::time::Instant;

use latentfusion_core::Rigid;

use crate::coarse::{Candidate, CoarseError, TemplateBank, coarse_search_with, initial_translation, scoring_frame};
use crate::config::PoseConfig;
use crate::frame::ScoringFrame;
use crate::ibr::term::ColorTerm;
use crate::latent::{LatentLoss, LatentObject, NetworkRenderer};
use crate::losses::LossWeights;
use crate::query::Query;
use crate::refine::{CandidateLoss, Terms, refine_with};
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

/// What a search knows of the object beyond its renderer, stage by stage.
#[derive(Clone, Copy, Default)]
pub struct Stages<'a> {
    /// The template bank (for `template_bank`).
    pub bank: Option<&'a TemplateBank>,
    /// Terms added to the coarse stage's image losses.
    pub coarse: Option<&'a dyn CandidateLoss>,
    /// Terms added to the refinement's image losses.
    pub refine: Option<&'a dyn CandidateLoss>,
}

/// The network-side terms of one stage: the latent loss and the colour term where weighted.
struct StageTerms<'a> {
    latent: Option<LatentLoss<'a>>,
    color: Option<ColorTerm>,
}

impl<'a> StageTerms<'a> {
    fn new(
        renderer: &'a NetworkRenderer,
        object: &LatentObject,
        query: &'a Query,
        frame: &ScoringFrame,
        (weights, config): (&LossWeights, &PoseConfig),
    ) -> Self {
        let latent = (weights.latent != 0.0)
            .then(|| LatentLoss::new(renderer, query, weights.latent, config.refine.latent_metric));
        let color =
            (weights.color != 0.0).then(|| ColorTerm::new(query, frame, &object.views, config.ibr, weights.color));
        StageTerms { latent, color }
    }

    fn terms(&self) -> Terms<'_> {
        let latent = self.latent.as_ref().map(|l| l as &dyn CandidateLoss);
        Terms(latent.into_iter().chain(self.color.as_ref().map(|c| c as &dyn CandidateLoss)).collect())
    }
}

/// Estimates the pose of `object` (drawn by `renderer`) in `query` with `config`: the latent loss
/// (metric `refine.latent_metric`) and the colour term (the object's reference views, `config.ibr`)
/// join each stage's image losses where its weights give them, and the coarse stage uses the object's
/// template bank when `coarse.template_bank` is on.
pub fn estimate(
    renderer: &NetworkRenderer,
    object: &LatentObject,
    query: &Query,
    config: &PoseConfig,
) -> Result<Estimate, EstimateError> {
    let start = Instant::now();
    let t0 = initial_translation(query).map_err(CoarseError::from)?;
    let frame = scoring_frame(renderer, query, t0, &config.coarse);
    let coarse = StageTerms::new(renderer, object, query, &frame, (&config.coarse.weights, config));
    let refine = StageTerms::new(renderer, object, query, &frame, (&config.refine.weights, config));
    let (coarse, refine) = (coarse.terms(), refine.terms());
    let stages = Stages { bank: object.bank.as_ref(), coarse: coarse.some(), refine: refine.some() };
    let found = estimate_with(renderer, query, config, &stages)?;
    Ok(Estimate { seconds: start.elapsed().as_secs_f64(), ..found })
}

/// Estimates the object's pose in `query` with any renderer and what `stages` give.
pub fn estimate_with(
    renderer: &dyn PoseRenderer,
    query: &Query,
    config: &PoseConfig,
    stages: &Stages,
) -> Result<Estimate, EstimateError> {
    let start = Instant::now();
    let coarse = coarse_search_with(renderer, query, &config.coarse, stages.coarse, stages.bank)?;
    let refined = if config.refine.num_iters == 0 {
        Vec::new()
    } else {
        let frame =
            scoring_frame(renderer, query, initial_translation(query).map_err(CoarseError::from)?, &config.coarse);
        refine_with(renderer, &frame, &coarse, &config.refine, stages.refine)
    };
    let best = refined.first().or(coarse.first()).copied().ok_or(EstimateError::NoCandidates)?;
    Ok(Estimate { pose: best.pose, loss: best.loss, seconds: start.elapsed().as_secs_f64(), coarse, refined })
}

/// Refinement only, from given initial poses (the synthetic protocol's "refinement from an initial
/// pose"), with the refinement's latent loss and colour term where weighted.
pub fn refine_from(
    renderer: &NetworkRenderer,
    object: &LatentObject,
    query: &Query,
    initial: &[Rigid],
    config: &PoseConfig,
) -> Result<Estimate, EstimateError> {
    let start = Instant::now();
    let centre = initial.first().map(|p| p.translation).ok_or(EstimateError::NoCandidates)?;
    let frame = scoring_frame(renderer, query, centre, &config.coarse);
    let terms = StageTerms::new(renderer, object, query, &frame, (&config.refine.weights, config));
    let terms = terms.terms();
    let candidates: Vec<Candidate> = initial.iter().map(|&pose| Candidate { pose, loss: f32::INFINITY }).collect();
    let refined = refine_with(renderer, &frame, &candidates, &config.refine, terms.some());
    let best = refined.first().copied().ok_or(EstimateError::NoCandidates)?;
    Ok(Estimate {
        pose: best.pose,
        loss: best.loss,
        seconds: start.elapsed().as_secs_f64(),
        coarse: candidates,
        refined,
    })
}
