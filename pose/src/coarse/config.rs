//! Settings of the coarse search, named like the keys of the original's `configs/cross_entropy_*.toml`
//! (`[args]` and `[loss_weights]`), with the four shipped configs as presets.

use serde::{Deserialize, Serialize};

use crate::losses::LossWeights;

/// In-plane turns of the template bank's matching (10°).
const BANK_ROLLS: usize = 36;
/// Bank matches rendered per query.
const BANK_CANDIDATES: usize = 24;

/// The coarse search's settings; the defaults are [`CoarseConfig::bank`], the presets named after the
/// original's configs leave this port's additions off.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CoarseConfig {
    /// Candidates per iteration (before the flips, a quarter of them are drawn when `sample_flipped`).
    pub num_samples: usize,
    /// Iterations of the cross-entropy method.
    pub num_iters: usize,
    /// Elites kept at the last iteration (the count decays exponentially from `num_samples`).
    pub num_elites: usize,
    /// Components of the diagonal Gaussian mixture (the lattice has this many × `num_samples` points).
    pub num_gmm_components: usize,
    /// α: the weight of the newest mixture when sampling from its blend with the previous one.
    pub learning_rate: f32,
    /// How many of the best candidates seen are returned.
    pub ranking_size: usize,
    /// Whether each sample is also tried flipped by 180° about the object's z, y and x axes.
    pub sample_flipped: bool,
    /// Lattice rotations keep the object's +z up in the image.
    pub init_upright: bool,
    /// Lattice viewpoints are in the object's upper (+z) hemisphere only.
    pub init_hemisphere: bool,
    /// 0: the original's mixture search from the unscored lattice. N > 0: the lattice is scored and
    /// the search runs from its N best distinct rotations, `num_samples` draws per iteration each
    /// ([`super::starts`], this port).
    pub num_starts: usize,
    /// This port: each render also suggests the translation that moves its silhouette centroid and
    /// depth onto the query's, and the searches refit (and start) at those ([`super::align`]).
    pub align_translation: bool,
    /// This port: the lattice is scored against the latent object's template bank ([`super::bank`]),
    /// rendered once at registration, and only its best `bank_candidates` are rendered; the
    /// cross-entropy iterations do not run.
    pub template_bank: bool,
    /// In-plane turns at which each template is matched (`template_bank`).
    pub bank_rolls: usize,
    /// Bank matches rendered and scored per query (`template_bank`).
    pub bank_candidates: usize,
    /// This port: the best N candidates are also scored turned 180° about the camera's viewing axis
    /// and its two image axes ([`super::flips`]; 0 = off).
    pub flip_candidates: usize,
    /// σ of the Gaussian noise added to every sampled translation (object units).
    pub translation_std: f32,
    /// σ of the Gaussian noise added to every sampled log-quaternion ω (radians, half-angle).
    pub quaternion_std: f32,
    /// Loss weights (`[coarse.weights]`, the original's `[loss_weights]`).
    pub weights: LossWeights,
    /// Seed of all the search's random streams.
    pub seed: u64,
    /// Side R of the scoring frame in pixels.
    pub frame_size: usize,
    /// Side of the scoring frame as a multiple of the renderer's zoom crop at the initial translation.
    pub frame_margin: f32,
    /// Candidates rendered and scored per batch.
    pub batch_size: usize,
}

impl Default for CoarseConfig {
    /// The shipped default search, [`CoarseConfig::bank`].
    fn default() -> CoarseConfig {
        CoarseConfig::bank()
    }
}

/// Why a config cannot be searched with.
#[derive(Debug, thiserror::Error)]
#[error("coarse config: field `{field}`: {reason}")]
pub struct ConfigError {
    /// The offending field.
    pub field: &'static str,
    /// What is wrong with it.
    pub reason: String,
}

impl CoarseConfig {
    /// `cross_entropy_quick`: 128 samples, 10 iterations, 48 elites, α 0.75, 8 ranked, depth loss.
    pub fn quick() -> CoarseConfig {
        CoarseConfig {
            num_samples: 128,
            num_iters: 10,
            num_elites: 48,
            num_gmm_components: 6,
            learning_rate: 0.75,
            ranking_size: 8,
            sample_flipped: true,
            init_upright: false,
            init_hemisphere: false,
            num_starts: 0,
            align_translation: false,
            template_bank: false,
            bank_rolls: BANK_ROLLS,
            bank_candidates: BANK_CANDIDATES,
            flip_candidates: 0,
            translation_std: 0.01,
            quaternion_std: 10f32.to_radians(),
            weights: LossWeights { depth: 1.0, ..LossWeights::default() },
            seed: 0,
            frame_size: 128,
            frame_margin: 1.5,
            batch_size: 32,
        }
    }

    /// This port's default (docs/pose.md): the template bank at 36 rolls, its best 24 matches rendered
    /// at their aligned translations, the best 6 also flipped; depth and colour; 3 ranked.
    pub fn bank() -> CoarseConfig {
        CoarseConfig {
            template_bank: true,
            flip_candidates: 6,
            align_translation: true,
            ranking_size: 3,
            weights: LossWeights { depth: 1.0, color: 0.5, ..LossWeights::default() },
            ..CoarseConfig::quick()
        }
    }

    /// `cross_entropy_linemod`: as quick with α 0.9, 16 ranked, an upright upper-hemisphere lattice.
    pub fn linemod() -> CoarseConfig {
        CoarseConfig {
            learning_rate: 0.9,
            ranking_size: 16,
            init_upright: true,
            init_hemisphere: true,
            ..CoarseConfig::quick()
        }
    }

    /// `cross_entropy_slow`: 200 samples, 30 iterations, 64 elites, α 0.3, 64 ranked, depth + 0.2 ov_depth.
    pub fn slow() -> CoarseConfig {
        CoarseConfig {
            num_samples: 200,
            num_iters: 30,
            num_elites: 64,
            learning_rate: 0.3,
            ranking_size: 64,
            weights: LossWeights { depth: 1.0, ov_depth: 0.2, ..LossWeights::default() },
            ..CoarseConfig::quick()
        }
    }

    /// `cross_entropy_latent`: 96 samples, 30 iterations, 48 elites, α 0.3, 16 ranked, latent loss only.
    pub fn latent() -> CoarseConfig {
        CoarseConfig {
            num_samples: 96,
            num_iters: 30,
            learning_rate: 0.3,
            ranking_size: 16,
            weights: LossWeights { latent: 1.0, ..LossWeights::default() },
            ..CoarseConfig::quick()
        }
    }

    /// Samples drawn from the mixture per iteration (a quarter when the flips fill the rest).
    pub fn draws_per_iter(&self) -> usize {
        if self.sample_flipped { self.num_samples / 4 } else { self.num_samples }
    }

    /// Checks the values serde cannot: counts that leave something to fit, α ∈ [0, 1], finite σ.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let bad = |field, reason: &str| Err(ConfigError { field, reason: reason.into() });
        let min_samples = if self.sample_flipped { 4 } else { 1 };
        if self.num_samples < min_samples {
            return bad("num_samples", "must be at least 1 (4 with sample_flipped)");
        }
        if self.num_iters == 0 {
            return bad("num_iters", "must be at least 1");
        }
        if self.num_gmm_components == 0 {
            return bad("num_gmm_components", "must be at least 1");
        }
        // The multi-start searches fit one Gaussian each.
        let components = if self.num_starts > 0 { 1 } else { self.num_gmm_components };
        if self.num_elites < components || self.num_elites > self.num_samples {
            return bad("num_elites", "must lie in [num_gmm_components (1 with num_starts), num_samples]");
        }
        if !(0.0..=1.0).contains(&self.learning_rate) {
            return bad("learning_rate", "α must lie in [0, 1]");
        }
        for (field, std) in [("translation_std", self.translation_std), ("quaternion_std", self.quaternion_std)] {
            if !std.is_finite() || std < 0.0 {
                return bad(field, "must be finite and non-negative");
            }
        }
        if self.ranking_size == 0 {
            return bad("ranking_size", "must be at least 1");
        }
        if self.frame_size == 0 || self.batch_size == 0 {
            return bad(if self.frame_size == 0 { "frame_size" } else { "batch_size" }, "must be at least 1");
        }
        if self.template_bank && (self.bank_rolls == 0 || self.bank_candidates == 0) {
            return bad(if self.bank_rolls == 0 { "bank_rolls" } else { "bank_candidates" }, "must be at least 1");
        }
        if !self.frame_margin.is_finite() || self.frame_margin <= 0.0 {
            return bad("frame_margin", "must be finite and positive");
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_match_the_original_configs() {
        let q = CoarseConfig::quick();
        assert_eq!((q.num_samples, q.num_iters, q.num_elites, q.ranking_size), (128, 10, 48, 8));
        assert_eq!(q.num_gmm_components * q.num_samples, 768);
        let l = CoarseConfig::linemod();
        assert!(l.init_upright && l.init_hemisphere && l.learning_rate == 0.9 && l.ranking_size == 16);
        let s = CoarseConfig::slow();
        assert_eq!((s.num_samples, s.num_iters, s.num_elites, s.ranking_size), (200, 30, 64, 64));
        assert_eq!(s.weights.ov_depth, 0.2);
        let lat = CoarseConfig::latent();
        assert_eq!((lat.num_samples, lat.weights.latent, lat.weights.depth), (96, 1.0, 0.0));
        for c in [q, l, s, lat] {
            assert!(c.validate().is_ok() && c.sample_flipped && !c.template_bank && c.flip_candidates == 0);
        }
        let bank = CoarseConfig::default();
        assert!(bank.template_bank && bank.validate().is_ok() && bank.weights.color > 0.0);
    }

    #[test]
    fn toml_round_trip_and_errors_name_the_field() {
        let text = "num_iters = 3\nsample_flipped = false\n[weights]\ndepth = 1.0\nov_depth = 0.5\n";
        let c: CoarseConfig = toml::from_str(text).expect("valid config");
        assert_eq!((c.num_iters, c.sample_flipped, c.weights.ov_depth, c.num_samples), (3, false, 0.5, 128));
        assert!(c.template_bank, "unset keys take the default search's values");
        assert_eq!(c.draws_per_iter(), 128);
        let back: CoarseConfig = toml::from_str(&toml::to_string(&c).expect("serialises")).expect("parses");
        assert_eq!(back, c);
        let unknown = toml::from_str::<CoarseConfig>("num_sample = 3").expect_err("unknown key");
        assert!(unknown.to_string().contains("num_sample"), "{unknown}");
        let err = CoarseConfig { learning_rate: 1.5, ..CoarseConfig::quick() }.validate().expect_err("α > 1");
        assert_eq!(err.field, "learning_rate");
        let err = CoarseConfig { num_elites: 4, ..CoarseConfig::quick() }.validate().expect_err("elites < comps");
        assert_eq!(err.field, "num_elites");
    }
}
