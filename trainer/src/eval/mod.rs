//! `eval-recon`: for each object of a shard folder, the latent object is built from N
//! reference views (farthest-point sampling of the camera positions from view 0) and rendered at
//! the object's other views; depth L1 (in object diameters, over the union of the masks) and mask
//! IoU are averaged over views, then objects, for the network and two baselines (the bounding
//! sphere, and the nearest reference view reprojected). Writes `DIR/report.json` and
//! `DIR/predictions.png`.
//!
//! Every object of the folder is evaluated: pass a held-out folder (e.g. `latentfusion generate`
//! with another `--seed`), not the training data.

mod baselines;
#[cfg(test)]
mod fixtures;
mod load;
mod metrics;
mod report;
mod run;
mod select;

use std::path::PathBuf;

pub use baselines::{CropCamera, reproject, sphere};
pub use load::{EvalObject, LoadedModel, ObjectSource, load_model, load_safetensors};
pub use metrics::{DepthMask, Metrics, denormalize_depth, view_metrics};
pub use report::{Baselines, GridRow, ObjectReport, Report, predictions_grid, write_png};
pub use run::{EvalOptions, eval_recon, evaluate_object};
pub use select::{farthest_point_sampling, nearest_in_rotation, rotation_angle};

/// Why an evaluation failed; each variant names the file or object concerned.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// The shards or a view of them.
    #[error(transparent)]
    Data(#[from] crate::data::DataError),
    /// A TOML config file.
    #[error(transparent)]
    Config(#[from] crate::train::ConfigFileError),
    /// An inconsistent `[model]`.
    #[error(transparent)]
    Model(#[from] crate::config::ConfigError),
    /// A run directory's checkpoint.
    #[error(transparent)]
    Train(#[from] crate::train::TrainError),
    /// The weights or config named by `--checkpoint` cannot be used.
    #[error("checkpoint {path}: {reason}")]
    Checkpoint {
        /// The file or directory.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// An object that cannot be evaluated.
    #[error("shard {shard}: object `{key}`: {reason}")]
    Object {
        /// The shard file.
        shard: PathBuf,
        /// The object key.
        key: String,
        /// What is wrong.
        reason: String,
    },
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The network's output could not be read back.
    #[error("reading the network's output: {0}")]
    Output(String),
    /// Bad options.
    #[error("eval-recon: {0}")]
    Options(String),
}
