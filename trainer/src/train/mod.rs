//! Training of the reconstruction network (paper §3.4, §4; original
//! `tools/train/train_reconstruct.py`): an explicit loop after Burn's custom-training-loop example
//! (forward → backward → `GradientsParams` → data-parallel sum → global-norm clip → Adam), step
//! checkpoints with bit-identical resume, metrics, plots and a safetensors export.
//!
//! Run directory: `config.json` (before step 0), `metrics.jsonl`, `loss.png`, `images/`,
//! `checkpoint/{model,optim}-{step}.bpk` + `checkpoint/state.json`, `model.safetensors`.

mod checkpoint;
mod config;
mod dry_run;
mod exchange;
mod export;
#[cfg(test)]
mod fixtures;
mod group;
mod images;
mod log;
mod losses;
mod memory;
#[cfg(feature = "mpi")]
mod mpi;
mod optim;
mod parallel;
mod plot;
mod run;
#[cfg(all(test, feature = "vulkan"))]
mod vulkan;

use std::path::PathBuf;

pub use checkpoint::{Checkpoints, TrainState};
pub use config::{ConfigFileError, DepthLoss, LossConfig, RunConfig, TrainConfig};
pub use dry_run::{DryRun, dry_run};
pub use exchange::{Exchanged, all_reduce_grads, exchange, flat_weights, replicas_agree};
pub use export::export_safetensors;
pub use group::{ProcessGroup, Single, WORLD_SIZE_VARS, fingerprint, from_environment, launcher_world_size};
pub use images::{GridImages, prediction_grid};
pub use log::{MetricsLog, StepMetrics, StepTiming, read_metrics};
pub use losses::{ViewLosses, depth_hard_pixel, depth_l1, hard_pixel_k, mask_bce, view_losses};
pub use memory::{StepMemory, step_memory};
pub use optim::{adam, clip_global_norm, global_norm, scale_grads};
pub use parallel::{LossTerms, Objective, batch_gradients, forward_losses, partition, slice_batch, worker_devices};
pub use plot::loss_plot;
pub use run::{RunOptions, RunSummary, init_model, train, train_in};

/// Why a training run stopped with an error; each variant names the file or step concerned.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// The config file.
    #[error(transparent)]
    Config(#[from] ConfigFileError),
    /// The data pipeline.
    #[error(transparent)]
    Data(#[from] crate::data::DataError),
    /// The model config.
    #[error(transparent)]
    Model(#[from] crate::config::ConfigError),
    /// A file of the run directory.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A burnpack record could not be written or read.
    #[error("checkpoint record {path}: {reason}")]
    Record {
        /// The record file.
        path: PathBuf,
        /// What failed.
        reason: String,
    },
    /// A malformed run-directory file (state.json, metrics.jsonl, config.json).
    #[error("{path}: {reason}")]
    Checkpoint {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// The run directory does not fit the request (a checkpoint without `--resume`, a different
    /// model on `--resume`).
    #[error("run directory {path}: {reason}")]
    RunDir {
        /// The run directory.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// The loss or the gradient norm became NaN or infinite; nothing of this step was saved.
    #[error(
        "step {step}: non-finite {what} ({terms}); stopped, the last good checkpoint is intact \
         (try a lower lr or clip_grad_norm)"
    )]
    NonFinite {
        /// The step that failed (1-based).
        step: u64,
        /// "loss" or "gradient norm".
        what: &'static str,
        /// The loss terms, printed.
        terms: String,
    },
    /// The processes of a multi-process run cannot work together (launcher, MPI, batch split).
    #[error("multi-process training: {reason}")]
    Group {
        /// What is wrong.
        reason: String,
    },
    /// The machine has fewer GPUs than the workers need (`--workers`, after the processes
    /// before this one on the machine).
    #[error("the workers need {kind} devices {wanted:?}, but this machine has {found} {kind} device(s)")]
    Devices {
        /// The GPU runtime: "CUDA" or "Vulkan".
        kind: &'static str,
        /// The device indices asked for.
        wanted: std::ops::Range<usize>,
        /// How many devices the machine has.
        found: usize,
    },
    /// The safetensors export failed.
    #[error("export {path}: {reason}")]
    Export {
        /// The file.
        path: PathBuf,
        /// What failed.
        reason: String,
    },
}

impl TrainError {
    /// Whether every rank of a multi-process run meets this error at the same step (it comes from
    /// values the ranks share: the summed loss, the weights), so that all can exit normally;
    /// any other error happens on one rank alone.
    pub fn is_collective(&self) -> bool {
        matches!(self, TrainError::NonFinite { .. } | TrainError::Group { .. })
    }
}
