//! The cross-entropy method over 6-D pose parameters [t, ω = log q] (original
//! `CrossEntropyPoseEstimator`): a mixture fitted to lattice rotations at the initial translation,
//! then per iteration draws from the blend of the previous and current mixture plus Gaussian noise,
//! their three 180° flips, scoring in one frame, an exponentially shrinking elite set and a refit.
//! With `num_starts` > 0 the same iterations run from several scored lattice rotations instead
//! ([`super::starts`], this port).

use glam::{Quat, Vec3};
use latentfusion_core::Rigid;
use latentfusion_core::rotation::{qexp, qlog};
use latentfusion_core::seed;
use rand::Rng;

use super::Candidate;
use super::bank::TemplateBank;
use super::bank::search::bank_search;
use super::config::{CoarseConfig, ConfigError};
use super::flips::with_flips;
use super::gmm::{Gmm, standard_normal};
use super::init::{InitError, initial_translation};
use super::lattice::{LatticeOptions, evenly_distributed_quats};
use super::scorer::Scorer;
use super::starts::multi_start;
use crate::frame::ScoringFrame;
use crate::query::Query;
use crate::refine::CandidateLoss;
use crate::renderer::PoseRenderer;

/// The search's parameters of one pose: translation then log-quaternion.
type Params = [f64; 6];

/// A scoring function of the search: per pose its loss (lower is better) and the translation its
/// render suggests ([`super::align`]; the pose's own translation without alignment).
pub(super) type ScoreFn<'a> = &'a dyn Fn(&[Rigid]) -> Vec<(f32, Vec3)>;

/// A scored pose and the translation its render suggests.
#[derive(Clone, Copy, Debug)]
pub(super) struct Scored {
    pub candidate: Candidate,
    pub aligned: Vec3,
}

impl Scored {
    /// The pose's rotation at the suggested translation.
    pub fn aligned_pose(&self) -> Rigid {
        Rigid::from_quat(self.candidate.pose.quat(), self.aligned)
    }
}

/// Random streams of the search under the config's seed.
const LATTICE_STREAM: u64 = 0;
const FIT_STREAM: u64 = 1;
const SAMPLE_STREAM: u64 = 2;

/// Why the coarse search could not run.
#[derive(Debug, thiserror::Error)]
pub enum CoarseError {
    /// The config is unusable.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// No initial translation: the query's mask or depth is empty.
    #[error(transparent)]
    Init(#[from] InitError),
    /// `template_bank` is on but the object has no template bank.
    #[error("the search uses a template bank (template_bank = true) but the latent object has none: register it again")]
    NoBank,
}

/// The elite count at iteration `step` of `num_steps` (original `ExponentialScheduler`): decays
/// exponentially from `initial` at step 0 to `last` at step `num_steps − 1`, rounded down.
pub fn elite_count(initial: usize, last: usize, num_steps: usize, step: usize) -> usize {
    if step + 1 >= num_steps {
        return if num_steps <= 1 { initial } else { last };
    }
    let ratio = last as f64 / initial as f64;
    let value = initial as f64 * ratio.powf(step as f64 / (num_steps - 1) as f64);
    (value + 1e-9).floor() as usize
}

/// The best `config.ranking_size` poses seen by the cross-entropy search for `query`, sorted by loss.
/// Deterministic for `config.seed`.
pub fn coarse_search(
    renderer: &dyn PoseRenderer,
    query: &Query,
    config: &CoarseConfig,
) -> Result<Vec<Candidate>, CoarseError> {
    coarse_search_with(renderer, query, config, None, None)
}

/// [`coarse_search`] with an `extra` term (the latent loss, the colour term) added to every
/// candidate's image loss, from the object's template `bank` when `config.template_bank` is on, and
/// with the flips of the best `config.flip_candidates` ([`with_flips`]).
pub fn coarse_search_with(
    renderer: &dyn PoseRenderer,
    query: &Query,
    config: &CoarseConfig,
    extra: Option<&dyn CandidateLoss>,
    bank: Option<&TemplateBank>,
) -> Result<Vec<Candidate>, CoarseError> {
    config.validate()?;
    let t0 = initial_translation(query)?;
    let scorer = Scorer::new(renderer, query, t0, config, extra);
    let score = |poses: &[Rigid]| scorer.score(poses);
    let size = config.ranking_size.max(config.flip_candidates);
    let wide = CoarseConfig { ranking_size: size, ..config.clone() };
    let ranking = match (config.template_bank, bank) {
        (true, Some(bank)) => bank_search(&score, bank, query, t0, config, size),
        (true, None) => return Err(CoarseError::NoBank),
        (false, _) => search(&score, t0, &wide)?,
    };
    Ok(if config.flip_candidates > 0 { with_flips(&score, ranking, config) } else { ranking })
}

/// The search's scoring window around `centre`: `frame_size`² pixels over `frame_margin` × the
/// renderer's zoom crop there (the refinement scores in the same window).
pub fn scoring_frame(renderer: &dyn PoseRenderer, query: &Query, centre: Vec3, config: &CoarseConfig) -> ScoringFrame {
    let crop = (renderer.size(), renderer.camera_dist());
    ScoringFrame::new(query, centre, crop, config.frame_size, config.frame_margin)
}

/// The cross-entropy method from lattice rotations at `t0`, with `score` giving one loss per pose
/// (lower is better); from `config.num_starts` scored lattice rotations when that is positive
/// ([`multi_start`]). Deterministic for `config.seed` when `score` is.
///
/// # Panics
/// When `score` returns a different number of losses than it was given poses.
pub fn cross_entropy(
    score: impl Fn(&[Rigid]) -> Vec<f32>,
    t0: Vec3,
    config: &CoarseConfig,
) -> Result<Vec<Candidate>, ConfigError> {
    let unaligned = |poses: &[Rigid]| score(poses).into_iter().zip(poses).map(|(l, p)| (l, p.translation)).collect();
    search(&unaligned, t0, config)
}

/// [`cross_entropy`] with a score that also suggests translations.
fn search(score: ScoreFn, t0: Vec3, config: &CoarseConfig) -> Result<Vec<Candidate>, ConfigError> {
    config.validate()?;
    let options = LatticeOptions { upright: config.init_upright, hemisphere: config.init_hemisphere };
    let mut rng = seed::rng(config.seed, &[LATTICE_STREAM]);
    let lattice = evenly_distributed_quats(config.num_gmm_components * config.num_samples, &mut rng, options);
    let lattice: Vec<Rigid> = lattice.iter().map(|&q| Rigid::from_quat(q, t0)).collect();
    if config.num_starts > 0 {
        return Ok(multi_start(score, lattice, config));
    }
    let params: Vec<Params> = lattice.iter().map(to_params).collect();
    Ok(iterate(score, fit(&params, config, &[FIT_STREAM, 0]), config, &[]))
}

/// The iterations from the mixture `gmm`: draws from its blend with the previous one, scoring, elites
/// (at their suggested translations) and a refit; the best `config.ranking_size` poses seen.
/// `stream` keeps the random draws of separate searches apart.
pub(super) fn iterate(score: ScoreFn, mut gmm: Gmm<6>, config: &CoarseConfig, stream: &[u64]) -> Vec<Candidate> {
    let path = |kind: u64, step: usize| [&[kind, step as u64], stream].concat();
    let mut previous: Option<Gmm<6>> = None;
    let mut ranking: Vec<Candidate> = Vec::new();
    for step in 0..config.num_iters {
        let blend = previous.as_ref().map(|p| Gmm::blend(p, &gmm, config.learning_rate as f64));
        let mut rng = seed::rng(config.seed, &path(SAMPLE_STREAM, step));
        let scored = score_sorted(score, sample_poses(blend.as_ref().unwrap_or(&gmm), config, &mut rng));
        let elites = elite_count(config.num_samples, config.num_elites, config.num_iters, step).min(scored.len());
        let elite_params: Vec<Params> = scored[..elites].iter().map(|s| to_params(&s.aligned_pose())).collect();
        previous = Some(std::mem::replace(&mut gmm, fit(&elite_params, config, &path(FIT_STREAM, step + 1))));
        tracing::debug!(step, elites, best = scored[0].candidate.loss, "coarse search iteration");
        ranking = ranked(ranking, scored.iter().map(|s| s.candidate), config.ranking_size);
    }
    ranking
}

/// `poses` scored by `score` and sorted by loss (NaN last; ties keep their order).
pub(super) fn score_sorted(score: ScoreFn, poses: Vec<Rigid>) -> Vec<Scored> {
    let losses = score(&poses);
    assert_eq!(losses.len(), poses.len(), "cross_entropy: one loss per pose");
    let mut scored: Vec<Scored> = poses
        .into_iter()
        .zip(losses)
        .map(|(pose, (loss, aligned))| Scored { candidate: Candidate { pose, loss }, aligned })
        .collect();
    scored.sort_by(|a, b| sort_key(&a.candidate).total_cmp(&sort_key(&b.candidate)));
    scored
}

/// `ranking` with `poses` scored and merged in, and with `align` also merged at the translations their
/// renders suggest (scored again there), the best `size` kept; also the last poses scored, sorted
/// (the aligned ones with `align`).
pub(super) fn score_and_align(
    score: ScoreFn,
    poses: Vec<Rigid>,
    ranking: Vec<Candidate>,
    (size, align): (usize, bool),
) -> (Vec<Candidate>, Vec<Scored>) {
    let mut scored = score_sorted(score, poses);
    let mut ranking = ranked(ranking, scored.iter().map(|s| s.candidate), size);
    if align && !scored.is_empty() {
        scored = score_sorted(score, scored.iter().map(Scored::aligned_pose).collect());
        ranking = ranked(ranking, scored.iter().map(|s| s.candidate), size);
    }
    (ranking, scored)
}

/// The best `size` of `ranking` and `more` together.
pub(super) fn ranked(
    mut ranking: Vec<Candidate>,
    more: impl IntoIterator<Item = Candidate>,
    size: usize,
) -> Vec<Candidate> {
    ranking.extend(more);
    ranking = sorted(ranking);
    ranking.truncate(size);
    ranking
}

fn fit(params: &[Params], config: &CoarseConfig, path: &[u64]) -> Gmm<6> {
    Gmm::fit(params, config.num_gmm_components, &mut seed::rng(config.seed, path))
}

/// Candidates sorted by loss, NaN last; ties keep their order.
fn sorted(mut candidates: Vec<Candidate>) -> Vec<Candidate> {
    candidates.sort_by(|a, b| sort_key(a).total_cmp(&sort_key(b)));
    candidates
}

fn sort_key(c: &Candidate) -> f32 {
    if c.loss.is_nan() { f32::INFINITY } else { c.loss }
}

fn to_params(pose: &Rigid) -> Params {
    let (t, w) = (pose.translation, qlog(pose.quat()));
    [t.x, t.y, t.z, w.x, w.y, w.z].map(f64::from)
}

fn from_params(p: &Params) -> Rigid {
    let v = |i: usize| Vec3::new(p[i] as f32, p[i + 1] as f32, p[i + 2] as f32);
    Rigid::from_quat(qexp(v(3)), v(0))
}

/// Draws from `gmm` with noise N(0, σ_t²) on t and N(0, σ_ω²) on ω, followed (when flipping) by the
/// same draws rotated 180° about the object's z, y and x axes.
fn sample_poses(gmm: &Gmm<6>, config: &CoarseConfig, rng: &mut impl Rng) -> Vec<Rigid> {
    let sigma = |i: usize| if i < 3 { config.translation_std } else { config.quaternion_std } as f64;
    let draws: Vec<Rigid> = (0..config.draws_per_iter())
        .map(|_| {
            let mut p = gmm.sample(rng);
            p.iter_mut().enumerate().for_each(|(i, x)| *x += sigma(i) * standard_normal(rng));
            from_params(&p)
        })
        .collect();
    if !config.sample_flipped {
        return draws;
    }
    let flips = [Vec3::Z, Vec3::Y, Vec3::X].map(|axis| Quat::from_axis_angle(axis, std::f32::consts::PI));
    let flipped = flips.iter().flat_map(|f| draws.iter().map(move |d| Rigid::from_quat(d.quat() * *f, d.translation)));
    draws.iter().copied().chain(flipped).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn elite_schedule_decays_exponentially() {
        let counts: Vec<usize> = (0..10).map(|s| elite_count(128, 48, 10, s)).collect();
        // 128 · 0.375^(s/9), floored.
        assert_eq!(counts, vec![128, 114, 102, 92, 82, 74, 66, 59, 53, 48]);
        assert_eq!(elite_count(200, 64, 30, 29), 64);
        assert_eq!(elite_count(200, 64, 30, 0), 200);
        assert_eq!(elite_count(128, 48, 1, 0), 128);
    }

    #[test]
    fn converges_on_an_analytic_loss() {
        // A smooth loss with its minimum at `target`, 0.15 from the initial translation.
        let target =
            Rigid::from_quat(Quat::from_euler(glam::EulerRot::XYZ, 2.0, -0.7, 0.4), Vec3::new(0.05, -0.1, 2.1));
        let t0 = Vec3::new(0.0, 0.0, 2.0);
        let angle = |p: &Rigid| latentfusion_core::rotation::angular_distance(p.quat(), target.quat());
        let loss = |p: &Rigid| angle(p) + 5.0 * (p.translation - target.translation).length();
        let config = CoarseConfig {
            num_samples: 128,
            num_iters: 30,
            num_elites: 6,
            sample_flipped: false,
            quaternion_std: 0.03,
            translation_std: 0.02,
            ranking_size: 5,
            ..CoarseConfig::quick()
        };
        let run = || cross_entropy(|poses| poses.iter().map(loss).collect(), t0, &config).expect("valid config");
        let ranking = run();
        assert_eq!(ranking.len(), 5);
        assert!(ranking.windows(2).all(|w| w[0].loss <= w[1].loss));
        assert!(ranking.iter().all(|c| (c.loss - loss(&c.pose)).abs() < 1e-6));
        let best = ranking[0].pose;
        let dt = (best.translation - target.translation).length();
        assert!(angle(&best).to_degrees() < 5.0 && dt < 0.02, "{}° {dt}", angle(&best).to_degrees());
        // The same seed gives the same search; another seed another one.
        assert_eq!(run(), ranking);
        let score = |poses: &[Rigid]| poses.iter().map(loss).collect();
        let other = cross_entropy(score, t0, &CoarseConfig { seed: 1, ..config.clone() }).expect("valid config");
        assert_ne!(other, ranking);
        let err = cross_entropy(score, t0, &CoarseConfig { num_iters: 0, ..config }).expect_err("no iterations");
        assert_eq!(err.field, "num_iters");
    }

    #[test]
    fn elites_refit_at_the_suggested_translations() {
        // No translation noise: only the suggestions (always the target's t) can move t away from t0.
        let target = Vec3::new(0.2, -0.1, 2.3);
        let t0 = Vec3::new(0.0, 0.0, 2.0);
        let loss = |p: &Rigid| (p.translation - target).length();
        let score = |poses: &[Rigid]| poses.iter().map(|p| (loss(p), target)).collect::<Vec<_>>();
        let config = CoarseConfig {
            num_samples: 32,
            num_iters: 3,
            num_elites: 8,
            sample_flipped: false,
            translation_std: 0.0,
            ..CoarseConfig::quick()
        };
        for num_starts in [0, 2] {
            let config = CoarseConfig { num_starts, ..config.clone() };
            let found = search(&score, t0, &config).expect("valid config")[0];
            assert!(loss(&found.pose) < 1e-3, "{num_starts} starts: {}", found.pose.translation);
            let unaligned = cross_entropy(|p: &[Rigid]| p.iter().map(loss).collect(), t0, &config).expect("valid");
            let missed = loss(&unaligned[0].pose);
            assert!(missed > 0.05, "{num_starts} starts: without suggestions t moves by the fit alone ({missed})");
        }
    }

    #[test]
    fn params_round_trip_and_flips_rotate_about_object_axes() {
        let pose = Rigid::from_quat(Quat::from_euler(glam::EulerRot::XYZ, 0.3, -1.2, 2.0), Vec3::new(0.1, -0.2, 2.0));
        let back = from_params(&to_params(&pose));
        assert!(latentfusion_core::rotation::angular_distance(back.quat(), pose.quat()) < 1e-4);
        assert!((back.translation - pose.translation).length() < 1e-6);
        let gmm = Gmm { weights: vec![1.0], means: vec![to_params(&pose)], variances: vec![[0.0; 6]] };
        let config =
            CoarseConfig { num_samples: 8, translation_std: 0.0, quaternion_std: 0.0, ..CoarseConfig::quick() };
        let poses = sample_poses(&gmm, &config, &mut seed::rng(1, &[]));
        assert_eq!(poses.len(), 8);
        // Draw 2 is the z flip of draw 0: the object's z axis is kept, x and y are reversed.
        let (d, f) = (poses[0], poses[2]);
        assert!((f.vector(Vec3::Z) - d.vector(Vec3::Z)).length() < 1e-5);
        assert!((f.vector(Vec3::X) + d.vector(Vec3::X)).length() < 1e-5);
        // Draw 6 is the x flip of draw 0.
        assert!((poses[6].vector(Vec3::X) - d.vector(Vec3::X)).length() < 1e-5);
        assert!((poses[6].vector(Vec3::Y) + d.vector(Vec3::Y)).length() < 1e-5);
    }
}
