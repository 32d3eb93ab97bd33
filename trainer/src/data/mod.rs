//! The training data pipeline (original `recon/utils.py:
//! process_batch` and `datasets/training/pyrender.py`): objects read from generator shards, the zoom
//! crop, depth/colour/mask normalisation, input-view augmentations, batches and a prefetching loader.
//!
//! Everything up to [`Batch`] is plain `Vec<f32>` work on worker threads; [`Batch::to_tensors`] is the
//! only place that touches Burn.

mod augment;
mod background;
mod batch;
mod crop;
mod dataset;
#[cfg(test)]
mod fixtures;
mod loader;
mod masks;
mod planar;

use std::path::PathBuf;

use latentfusion_core::shard::ShardError;
use serde::{Deserialize, Serialize};

pub use augment::{AugmentConfig, ColorJitter, augment_input};
pub use background::{BackgroundSource, Backgrounds, SampleBackground};
pub use batch::{Batch, BatchTensors, ViewArrays, ViewTensors};
pub use crop::{
    CropError, CroppedView, DEPTH_EPS, DEPTH_RADIUS, NetView, ViewCamera, masked_depth, normalize_depth, zoom,
};
pub use dataset::{Holdout, Sample, ShardDataset, load_cropped_view, open_shards};
pub use loader::{DataCursor, Loader, Share, build_batch, build_share};
pub use masks::MaskNoise;
pub use planar::{Filter, Planar, resample};

/// How samples are drawn and preprocessed (defaults: the shipped `train.sh` view counts at the paper's
/// 128² input size).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DataConfig {
    /// Crop side S in pixels (paper 128, `train.sh` 256).
    pub size: u32,
    /// Zoom distance d' (`camera_dist`); `None` = `latentfusion_core::viewport::default_camera_dist(size)`.
    pub camera_dist: Option<f32>,
    /// Input views per object (V_in; `train.sh` 8).
    pub input_views: usize,
    /// Target views per object (V_out; `train.sh` 24).
    pub target_views: usize,
    /// One uniform random rotation per batch right-multiplies every camera rotation (`--random-orientation`).
    pub random_orientation: bool,
    /// Input-view augmentations.
    pub augment: AugmentConfig,
}

impl Default for DataConfig {
    fn default() -> Self {
        DataConfig {
            size: 128,
            camera_dist: None,
            input_views: 8,
            target_views: 24,
            random_orientation: true,
            augment: AugmentConfig::default(),
        }
    }
}

impl DataConfig {
    /// The zoom distance d' in use.
    pub fn camera_dist(&self) -> f32 {
        self.camera_dist.unwrap_or_else(|| latentfusion_core::viewport::default_camera_dist(self.size))
    }
}

/// Errors of the data pipeline; each names the file, object or view concerned.
#[derive(Debug, thiserror::Error)]
pub enum DataError {
    /// A shard could not be listed, opened or read.
    #[error(transparent)]
    Shard(#[from] ShardError),
    /// The directory holds no readable shard.
    #[error("dataset {dir}: no readable shard-N.tar ({skipped} unreadable ones skipped, see the warnings)")]
    NoShards {
        /// The dataset directory.
        dir: PathBuf,
        /// How many shards could not be read.
        skipped: usize,
    },
    /// An object has fewer views than a sample needs.
    #[error("shard {shard}: object `{key}` has {views} views, but {needed} distinct views (input + target) are needed")]
    TooFewViews {
        /// The shard file.
        shard: PathBuf,
        /// The object key.
        key: String,
        /// Views in the shard.
        views: usize,
        /// Input + target views requested.
        needed: usize,
    },
    /// A view cannot be zoomed.
    #[error("shard {shard}: view `{key}.{view:03}`: {source}")]
    View {
        /// The shard file.
        shard: PathBuf,
        /// The object key.
        key: String,
        /// The view number.
        view: usize,
        /// What is wrong.
        source: CropError,
    },
    /// A background folder could not be read or holds no image.
    #[error("background folder {path}: {reason}")]
    BackgroundFolder {
        /// The folder.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A background image could not be decoded.
    #[error("background image {path}: {source}")]
    BackgroundImage {
        /// The image file.
        path: PathBuf,
        /// Decoder error.
        source: image::ImageError,
    },
    /// An impossible configuration value.
    #[error("data config: field `{field}`: {reason}")]
    Config {
        /// The offending field.
        field: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// A loader worker thread ended without delivering its batch (it panicked).
    #[error("data loader: worker {worker} stopped before delivering batch {batch}")]
    WorkerStopped {
        /// The worker's number.
        worker: usize,
        /// The batch it owed.
        batch: u64,
    },
}
