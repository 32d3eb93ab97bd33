//! The `[refine]` section: iterations, Adam's learning rate, the plateau schedule, early stopping and the
//! loss weights, with the original's three Adam presets (`configs/adam_*.toml`).

use serde::{Deserialize, Serialize};

use crate::latent::LatentMetric;
use crate::losses::LossWeights;

/// Gradient refinement settings. Defaults: [`RefineConfig::adam_color`] (this port's default search).
/// The image terms of `weights` go to [`crate::losses::frame_losses`]; `weights.latent` and
/// `latent_metric` configure the caller's [`crate::latent::LatentLoss`] (passed to
/// [`crate::refine::refine_with`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RefineConfig {
    /// Adam steps at most (`num_iters`).
    pub num_iters: usize,
    /// Initial learning rate of every parameter (the original's 0.01).
    pub lr: f32,
    /// Learning-rate factor on a plateau (the original's 0.5).
    pub plateau_factor: f32,
    /// Steps without relative improvement tolerated before the learning rate drops.
    pub plateau_patience: usize,
    /// Relative improvement that counts (torch's `threshold`, mode `rel`).
    pub plateau_threshold: f32,
    /// Stop after this many consecutive steps improving the best mean loss by less than 1e-6.
    pub converge_patience: usize,
    /// Return each candidate at the lowest loss it reached (this port) rather than where its last step
    /// left it (the original's).
    pub keep_best: bool,
    /// Rank the refined candidates by the image losses alone, without the extra terms (colour, latent)
    /// that steered them (this port: the colour term proposes, depth decides; docs/pose.md §4).
    pub rank_by_image: bool,
    /// The first `flip_starts` candidates (the coarse ranking's best) are also refined turned 180° (the
    /// three turns of [`crate::coarse::flips::flips`]), so that a front/back flip the coarse ranking
    /// preferred still meets the truth on the refined losses (this port; 0 = off, the original's).
    pub flip_starts: usize,
    /// Loss weights.
    pub weights: LossWeights,
    /// Distance of the latent loss: `cosine` (the original code) or `l1` (the paper).
    pub latent_metric: LatentMetric,
}

/// A `[refine]` field out of range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("refine.{field}: {reason}")]
pub struct RefineConfigError {
    /// The field.
    pub field: &'static str,
    /// What is wrong with it.
    pub reason: String,
}

impl Default for RefineConfig {
    fn default() -> Self {
        RefineConfig::adam_color()
    }
}

impl RefineConfig {
    /// The names accepted by [`RefineConfig::preset`].
    pub const PRESETS: [&'static str; 4] = ["adam_quick", "adam_slow", "adam_latent", "adam_color"];

    /// `adam_quick` (MOPED notebook): 100 steps, plateau patience 10 / threshold 1e-4, convergence
    /// patience 10, depth 1 + ov_depth 0.3.
    pub fn adam_quick() -> Self {
        RefineConfig {
            num_iters: 100,
            plateau_threshold: 1e-4,
            converge_patience: 10,
            weights: LossWeights { depth: 1.0, ov_depth: 0.3, ..LossWeights::default() },
            ..RefineConfig::adam_slow()
        }
    }

    /// `adam_slow` (LINEMOD): 150 steps, plateau patience 10 / threshold 1e-5, convergence patience 25,
    /// depth 1.
    pub fn adam_slow() -> Self {
        RefineConfig {
            num_iters: 150,
            lr: 0.01,
            plateau_factor: 0.5,
            plateau_patience: 10,
            plateau_threshold: 1e-5,
            converge_patience: 25,
            keep_best: false,
            rank_by_image: false,
            flip_starts: 0,
            weights: LossWeights { depth: 1.0, ..LossWeights::default() },
            latent_metric: LatentMetric::Cosine,
        }
    }

    /// `adam_latent`: `adam_slow` with depth 1 + ov_depth 0.3 + latent 0.2.
    pub fn adam_latent() -> Self {
        let weights = LossWeights { depth: 1.0, ov_depth: 0.3, latent: 0.2, ..LossWeights::default() };
        RefineConfig { weights, ..RefineConfig::adam_slow() }
    }

    /// This port's default (docs/pose.md): `adam_quick`'s schedule for at most 60 steps, stopping
    /// after 8 without improvement, depth 1 + ov_depth 0.3 + colour 0.5.
    pub fn adam_color() -> Self {
        RefineConfig {
            num_iters: 60,
            plateau_patience: 5,
            converge_patience: 8,
            keep_best: true,
            rank_by_image: true,
            flip_starts: 1,
            weights: LossWeights { depth: 1.0, ov_depth: 0.3, color: 0.5, ..LossWeights::default() },
            ..RefineConfig::adam_quick()
        }
    }

    /// The preset called `name` (one of [`RefineConfig::PRESETS`]).
    pub fn preset(name: &str) -> Option<Self> {
        match name {
            "adam_quick" => Some(RefineConfig::adam_quick()),
            "adam_slow" => Some(RefineConfig::adam_slow()),
            "adam_latent" => Some(RefineConfig::adam_latent()),
            "adam_color" => Some(RefineConfig::adam_color()),
            _ => None,
        }
    }

    /// Checks the ranges: positive finite `lr`, `plateau_factor` in (0, 1), finite non-negative
    /// `plateau_threshold` below 1 and loss weights.
    pub fn validate(&self) -> Result<(), RefineConfigError> {
        let fail = |field, reason: &str| Err(RefineConfigError { field, reason: reason.into() });
        if !(self.lr.is_finite() && self.lr > 0.0) {
            return fail("lr", "must be positive and finite");
        }
        if !(self.plateau_factor > 0.0 && self.plateau_factor < 1.0) {
            return fail("plateau_factor", "must be in (0, 1)");
        }
        if !(self.plateau_threshold >= 0.0 && self.plateau_threshold < 1.0) {
            return fail("plateau_threshold", "must be in [0, 1)");
        }
        let w = &self.weights;
        let named = [("weights.depth", w.depth), ("weights.ov_depth", w.ov_depth), ("weights.mask", w.mask)];
        let named =
            named.into_iter().chain([("weights.iou", w.iou), ("weights.latent", w.latent), ("weights.color", w.color)]);
        for (field, value) in named {
            if !(value.is_finite() && value >= 0.0) {
                return fail(field, "must be finite and non-negative");
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_follow_the_original_configs() {
        let slow = RefineConfig::adam_slow();
        assert_eq!(RefineConfig::default(), RefineConfig::adam_color());
        assert_eq!((slow.num_iters, slow.plateau_patience, slow.converge_patience), (150, 10, 25));
        assert_eq!((slow.lr, slow.plateau_factor, slow.plateau_threshold, slow.weights.depth), (0.01, 0.5, 1e-5, 1.0));
        let quick = RefineConfig::adam_quick();
        assert_eq!((quick.num_iters, quick.converge_patience, quick.plateau_threshold), (100, 10, 1e-4));
        assert_eq!((quick.weights.ov_depth, quick.weights.latent), (0.3, 0.0));
        let latent = RefineConfig::adam_latent();
        assert_eq!((latent.weights.depth, latent.weights.ov_depth, latent.weights.latent), (1.0, 0.3, 0.2));
        assert_eq!(latent.latent_metric, LatentMetric::Cosine);
        for name in RefineConfig::PRESETS {
            assert!(RefineConfig::preset(name).is_some_and(|c| c.validate().is_ok()), "{name}");
        }
        assert_eq!(RefineConfig::preset("adam"), None);
    }

    #[test]
    fn toml_sections_override_the_defaults_and_reject_unknown_fields() {
        let config: RefineConfig =
            toml::from_str("num_iters = 7\nlatent_metric = \"l1\"\n[weights]\nov_depth = 0.5\n").unwrap();
        assert_eq!((config.num_iters, config.latent_metric), (7, LatentMetric::L1));
        assert_eq!(config.lr, 0.01);
        // A `[weights]` table replaces the defaults as a whole: depth is 0 unless given.
        assert_eq!((config.weights.depth, config.weights.ov_depth), (0.0, 0.5));
        let err = toml::from_str::<RefineConfig>("num_iter = 7\n").unwrap_err().to_string();
        assert!(err.contains("num_iter"), "{err}");
        let err = toml::from_str::<RefineConfig>("[weights]\ndepht = 1.0\n").unwrap_err().to_string();
        assert!(err.contains("depht"), "{err}");
    }

    #[test]
    fn validate_names_the_field() {
        let bad = |edit: fn(&mut RefineConfig)| {
            let mut c = RefineConfig::default();
            edit(&mut c);
            c.validate().unwrap_err().to_string()
        };
        assert!(bad(|c| c.lr = 0.0).starts_with("refine.lr:"));
        assert!(bad(|c| c.plateau_factor = 1.0).starts_with("refine.plateau_factor:"));
        assert!(bad(|c| c.plateau_threshold = f32::NAN).starts_with("refine.plateau_threshold:"));
        assert!(bad(|c| c.weights.latent = -1.0).starts_with("refine.weights.latent:"));
        assert!(bad(|c| c.weights.color = f32::INFINITY).starts_with("refine.weights.color:"));
    }
}
