//! The `[train]` section of a scale's config (original
//! `tools/train/train_reconstruct.py` and `train.sh`) and the whole config file: `[model]` and
//! `[train]` are read here, `[generate]` and `[pose]` belong to other stages, any other top-level
//! section is an error naming the file.

use std::path::{Path, PathBuf};

use latentfusion_core::config_file::{ConfigFile, ConfigReadError, Unread};
use serde::{Deserialize, Serialize};

use crate::config::LatentFusionConfig;
use crate::data::{AugmentConfig, DataConfig};

/// The depth term of the reconstruction loss.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DepthLoss {
    /// Mean absolute error over all pixels (the paper).
    L1,
    /// The original's `losses.HardPixelLoss`: SmoothL1 (β = 1) over the k hardest pixels of each
    /// view, k = S² halved at each of `hard_pixel_milestones`, down to S²/16.
    HardPixel,
}

/// Loss weights and options (paper §3.4: L1 depth + BCE mask on input and output views; the
/// original's train.sh: top-k SmoothL1 ×25 + BCE ×25 on output views only).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LossConfig {
    /// Which depth loss.
    pub depth: DepthLoss,
    /// Weight of the depth term.
    pub depth_weight: f64,
    /// Weight of the BCE mask term.
    pub mask_weight: f64,
    /// Steps at which the hard-pixel k halves (original: epochs 15/30/45/60 of 4000 steps).
    pub hard_pixel_milestones: Vec<u64>,
    /// Also render and supervise the input views (the paper; train.sh: off).
    pub input_views: bool,
}

impl Default for LossConfig {
    /// The original's train.sh.
    fn default() -> Self {
        LossConfig {
            depth: DepthLoss::HardPixel,
            depth_weight: 25.0,
            mask_weight: 25.0,
            hard_pixel_milestones: vec![60_000, 120_000, 180_000, 240_000],
            input_views: false,
        }
    }
}

/// The `[train]` section. Defaults are the original's `train.sh`; [`TrainConfig::paper`] gives
/// the paper's settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainConfig {
    /// Optimizer steps of the run.
    pub steps: u64,
    /// Objects per optimizer step (the global batch, split over accumulation groups and workers).
    pub batch_objects: usize,
    /// Input views per object (V_in; paper 16, train.sh 8).
    pub input_views: usize,
    /// Target views per object (V_out; paper 16, train.sh 24).
    pub target_views: usize,
    /// Adam learning rate (paper 1e-3, train.sh 7.5e-4).
    pub lr: f64,
    /// Adam (β₁, β₂) (train.sh (0, 0.99); PyTorch default (0.9, 0.999)).
    pub betas: [f64; 2],
    /// Adam ε (PyTorch 1e-8; Burn's default is 1e-5).
    pub epsilon: f64,
    /// Steps at which the learning rate is multiplied by `lr_gamma` (MultiStepLR; train.sh: epoch
    /// 100 = step 400 000).
    pub lr_milestones: Vec<u64>,
    /// Learning-rate factor at each milestone.
    pub lr_gamma: f64,
    /// Clip the global gradient norm (over all parameters, as `torch.nn.utils.clip_grad_norm_`)
    /// to this value; absent = no clipping.
    pub clip_grad_norm: Option<f64>,
    /// Sequential micro-batches per step (gradient accumulation; train.sh 2 groups of 4).
    pub accumulation: usize,
    /// Loss terms and weights.
    pub loss: LossConfig,
    /// Checkpoint every this many steps (and at exit).
    pub checkpoint_every: u64,
    /// Checkpoints kept on disk.
    pub keep_last: usize,
    /// Console progress-bar message every this many steps (metrics.jsonl gets every step).
    pub log_every: u64,
    /// Write an image grid of inputs and predictions every this many steps (0 = never).
    pub image_every: u64,
    /// Data-parallel workers: threads on the CPU device, one per GPU with `cuda`.
    pub workers: usize,
    /// Loader threads that decode and preprocess batches.
    pub data_workers: usize,
    /// Batches the loader keeps ready.
    pub prefetch: usize,
    /// Seed of the model initialisation, the data order and the augmentations.
    pub seed: u64,
    /// Fraction of the objects held out of training (by key hash, see `ShardDataset::split`).
    pub holdout: f64,
    /// One random canonical rotation per batch (`--random-orientation`).
    pub random_orientation: bool,
    /// Input-view augmentations.
    pub augment: AugmentConfig,
}

impl Default for TrainConfig {
    /// The original's train.sh.
    fn default() -> Self {
        TrainConfig {
            steps: 1_500_000,
            batch_objects: 8,
            input_views: 8,
            target_views: 24,
            lr: 7.5e-4,
            betas: [0.0, 0.99],
            epsilon: 1e-8,
            lr_milestones: vec![400_000],
            lr_gamma: 0.5,
            clip_grad_norm: None,
            accumulation: 2,
            loss: LossConfig::default(),
            checkpoint_every: 4000,
            keep_last: 3,
            log_every: 50,
            image_every: 1000,
            workers: 1,
            data_workers: 2,
            prefetch: 4,
            seed: 0,
            holdout: 0.0,
            random_orientation: true,
            augment: AugmentConfig::default(),
        }
    }
}

impl TrainConfig {
    /// The paper's settings (§4): Adam 1e-3 fixed, 20 objects × (16 + 16) views, L1 + BCE on input
    /// and output views, 1.5M iterations.
    pub fn paper() -> Self {
        TrainConfig {
            batch_objects: 20,
            input_views: 16,
            target_views: 16,
            lr: 1e-3,
            betas: [0.9, 0.999],
            lr_milestones: vec![],
            accumulation: 1,
            loss: LossConfig {
                depth: DepthLoss::L1,
                depth_weight: 1.0,
                mask_weight: 1.0,
                input_views: true,
                ..LossConfig::default()
            },
            ..TrainConfig::default()
        }
    }

    /// The learning rate at `step` (0-based): `lr · γ^(milestones ≤ step)`.
    pub fn lr_at(&self, step: u64) -> f64 {
        let passed = self.lr_milestones.iter().filter(|&&m| m <= step).count();
        self.lr * self.lr_gamma.powi(passed as i32)
    }

    /// The data pipeline's settings for a model with crop side `image_size` and zoom `camera_dist`.
    pub fn data_config(&self, model: &LatentFusionConfig) -> DataConfig {
        DataConfig {
            size: model.image_size as u32,
            camera_dist: Some(model.camera_dist as f32),
            input_views: self.input_views,
            target_views: self.target_views,
            random_orientation: self.random_orientation,
            augment: self.augment.clone(),
        }
    }

    /// Checks the values serde cannot; the error names the `[train]` key. (`steps = 0` is refused
    /// here, so that a config or `--steps 0` never writes an untrained model as a finished run;
    /// [`super::train`] itself accepts any step count.)
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        if self.steps == 0 {
            return Err(("steps", "must be at least 1 (0 would write an untrained model)".into()));
        }
        let positive = [
            ("batch_objects", self.batch_objects),
            ("input_views", self.input_views),
            ("target_views", self.target_views),
            ("accumulation", self.accumulation),
            ("workers", self.workers),
            ("data_workers", self.data_workers),
            ("keep_last", self.keep_last),
        ];
        if let Some((key, _)) = positive.iter().find(|(_, v)| *v == 0) {
            return Err((key, "must be positive".into()));
        }
        let shares = self.accumulation * self.workers;
        if self.batch_objects < shares {
            let reason =
                format!("{} objects cannot be split over accumulation × workers = {shares}", self.batch_objects);
            return Err(("batch_objects", reason));
        }
        let finite_positive = [("lr", self.lr), ("epsilon", self.epsilon), ("lr_gamma", self.lr_gamma)];
        if let Some((key, v)) = finite_positive.iter().find(|(_, v)| !(v.is_finite() && *v > 0.0)) {
            return Err((key, format!("must be positive and finite, got {v}")));
        }
        if !self.betas.iter().all(|b| (0.0..1.0).contains(b)) {
            return Err(("betas", format!("must be in [0, 1), got {:?}", self.betas)));
        }
        if self.clip_grad_norm.is_some_and(|c| !(c.is_finite() && c > 0.0)) {
            return Err(("clip_grad_norm", "must be positive and finite".into()));
        }
        if !(0.0..1.0).contains(&self.holdout) {
            return Err(("holdout", format!("must be in [0, 1), got {}", self.holdout)));
        }
        let weights = [self.loss.depth_weight, self.loss.mask_weight];
        if !weights.iter().all(|w| w.is_finite() && *w >= 0.0) {
            return Err(("loss", "weights must be finite and >= 0".into()));
        }
        if self.checkpoint_every == 0 || self.log_every == 0 {
            return Err(("checkpoint_every", "checkpoint_every and log_every must be positive".into()));
        }
        Ok(())
    }
}

/// `[model]` and `[train]` of one config file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunConfig {
    /// The network.
    pub model: LatentFusionConfig,
    /// The training settings.
    pub train: TrainConfig,
}

/// A config file that cannot be used, naming the file and the key.
#[derive(Debug, thiserror::Error)]
pub enum ConfigFileError {
    /// The file could not be read or parsed (a TOML error names the key and line).
    #[error(transparent)]
    Read(#[from] ConfigReadError),
    /// The file has no `[model]` section.
    #[error("config {path}: no [model] section (the network's shape)")]
    NoModel {
        /// The file.
        path: PathBuf,
    },
    /// A `[train]` value out of range.
    #[error("config {path}: [train] {key}: {reason}")]
    Train {
        /// The file.
        path: PathBuf,
        /// The key.
        key: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// An inconsistent `[model]`.
    #[error("config {path}: {source}")]
    Model {
        /// The file.
        path: PathBuf,
        /// What is wrong (names `model.<field>`).
        source: crate::config::ConfigError,
    },
}

impl RunConfig {
    /// Reads `[model]` and `[train]` of a config file and validates them.
    pub fn load(path: &Path) -> Result<RunConfig, ConfigFileError> {
        Self::checked(ConfigFile::read(path)?, path)
    }

    /// Parses config text; `path` names the source in errors.
    pub fn parse(text: &str, path: &Path) -> Result<RunConfig, ConfigFileError> {
        Self::checked(ConfigFile::parse(text, path)?, path)
    }

    /// The validated `[model]` and `[train]` sections of a read file.
    fn checked(
        file: ConfigFile<Unread, Option<LatentFusionConfig>, TrainConfig>,
        path: &Path,
    ) -> Result<RunConfig, ConfigFileError> {
        let model = file.model.ok_or_else(|| ConfigFileError::NoModel { path: path.into() })?;
        let config = RunConfig { model, train: file.train };
        config.validate(path)?;
        Ok(config)
    }

    /// Checks both sections; `path` names the source in errors.
    pub fn validate(&self, path: &Path) -> Result<(), ConfigFileError> {
        self.model.parts().map_err(|source| ConfigFileError::Model { path: path.into(), source })?;
        self.train.validate().map_err(|(key, reason)| ConfigFileError::Train { path: path.into(), key, reason })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn smoke_text(train: &str) -> String {
        let model = toml::to_string(&LatentFusionConfig::smoke()).expect("serialises");
        format!("[generate]\nseed = 3\n\n[model]\n{model}\n[train]\n{train}\n")
    }

    #[test]
    fn parses_model_and_train_and_ignores_other_stages() {
        let text = smoke_text("steps = 7\nbetas = [0.0, 0.99]\n[train.loss]\ndepth = \"l1\"\n");
        let config = RunConfig::parse(&format!("{text}\n[pose]\nanything = 1\n"), Path::new("x.toml")).unwrap();
        assert_eq!(config.model, LatentFusionConfig::smoke());
        assert_eq!((config.train.steps, config.train.loss.depth), (7, DepthLoss::L1));
        assert_eq!(config.train.lr, TrainConfig::default().lr);
    }

    #[test]
    fn errors_name_the_file_and_the_key() {
        let err = |text: &str| RunConfig::parse(text, Path::new("cfg/a.toml")).unwrap_err().to_string();
        let unknown = err(&smoke_text("stepz = 7"));
        assert!(unknown.contains("cfg/a.toml") && unknown.contains("stepz"), "{unknown}");
        let section = err(&format!("{}\n[trian]\nsteps = 1\n", smoke_text("")));
        assert!(section.contains("trian"), "{section}");
        let range = err(&smoke_text("workers = 0"));
        assert!(range.contains("[train] workers"), "{range}");
        // Zero steps would write an untrained model and report success.
        let range = err(&smoke_text("steps = 0"));
        assert!(range.contains("[train] steps"), "{range}");
        let split = err(&smoke_text("batch_objects = 2\nworkers = 3"));
        assert!(split.contains("batch_objects"), "{split}");
        let model = err(&smoke_text("").replace("voxels = 8", "voxels = 4"));
        assert!(model.contains("model.camera_encoder"), "{model}");
        let no_model = err("[train]\nsteps = 1\n");
        assert!(no_model.contains("cfg/a.toml") && no_model.contains("no [model] section"), "{no_model}");
    }

    #[test]
    fn lr_steps_down_at_each_milestone() {
        let config = TrainConfig { lr: 1.0, lr_milestones: vec![10, 20], lr_gamma: 0.5, ..TrainConfig::default() };
        assert_eq!([config.lr_at(0), config.lr_at(9), config.lr_at(10), config.lr_at(25)], [1.0, 1.0, 0.5, 0.25]);
    }

    #[test]
    fn presets_are_valid_and_round_trip() {
        for train in [TrainConfig::default(), TrainConfig::paper()] {
            train.validate().unwrap();
            let back: TrainConfig = toml::from_str(&toml::to_string(&train).unwrap()).unwrap();
            assert_eq!(back, train);
        }
    }

    #[test]
    fn shipped_configs_parse_to_the_presets_with_the_generators_zoom() {
        let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../configs");
        for (file, preset, dist) in [
            ("smoke.toml", LatentFusionConfig::smoke(), 22.832),
            ("cpu-small.toml", LatentFusionConfig::cpu_small(), 10.5),
        ] {
            let config = RunConfig::load(&Path::new(dir).join(file)).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(config.model, LatentFusionConfig { camera_dist: dist, ..preset }, "{file}");
        }
    }
}
