//! Step checkpoints in the burn-train layout: `RUN_DIR/checkpoint/
//! {model,optim}-{step}.bpk` (burnpack records), then `state.json` (step, data cursor, seed, kept
//! steps), each written atomically. `state.json` is written last and names only complete
//! checkpoints, so a run killed mid-save resumes from the previous one. The learning-rate schedule
//! is a pure function of the step and needs no record.

use std::path::{Path, PathBuf};

use burn::module::Module;
use burn::optim::{ModuleOptimizer, OptimizerRecord};
use burn::store::ModuleRecord;
use latentfusion_core::fsutil::write_atomic;
use serde::{Deserialize, Serialize};

use super::TrainError;
use crate::data::DataCursor;
use crate::latentfusion::LatentFusion;

/// What a checkpoint needs besides the weights and the optimizer state.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainState {
    /// Optimizer steps completed.
    pub step: u64,
    /// The loader's position after the last batch of `step`.
    pub cursor: DataCursor,
    /// The run's seed (data order, augmentations; the initial weights came from it).
    pub seed: u64,
    /// Steps of the complete checkpoints on disk, oldest first (`step` is the last).
    pub kept: Vec<u64>,
}

/// The checkpoint folder of a run.
#[derive(Clone, Debug)]
pub struct Checkpoints {
    dir: PathBuf,
    keep_last: usize,
}

impl Checkpoints {
    /// The checkpoints of the run in `run_dir`, keeping the last `keep_last`.
    pub fn new(run_dir: &Path, keep_last: usize) -> Checkpoints {
        Checkpoints { dir: run_dir.join("checkpoint"), keep_last: keep_last.max(1) }
    }

    /// The run directory holding the checkpoint folder.
    pub fn run_dir(&self) -> &Path {
        self.dir.parent().expect("the checkpoint folder is inside the run directory")
    }

    /// `model-{step}.bpk`.
    pub fn model_path(&self, step: u64) -> PathBuf {
        self.dir.join(format!("model-{step}.bpk"))
    }

    /// `optim-{step}.bpk`.
    pub fn optim_path(&self, step: u64) -> PathBuf {
        self.dir.join(format!("optim-{step}.bpk"))
    }

    /// `state.json`.
    pub fn state_path(&self) -> PathBuf {
        self.dir.join("state.json")
    }

    /// The state of the last complete checkpoint, if any.
    pub fn latest(&self) -> Result<Option<TrainState>, TrainError> {
        let path = self.state_path();
        let text = match std::fs::read_to_string(&path) {
            Ok(text) => text,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(source) => return Err(TrainError::Io { path, source }),
        };
        let state = serde_json::from_str(&text)
            .map_err(|e| TrainError::Checkpoint { path: path.clone(), reason: e.to_string() })?;
        Ok(Some(state))
    }

    /// Writes the checkpoint of `state.step` (model, optimizer, then `state.json`) and deletes the
    /// checkpoints beyond the last `keep_last`; returns the state as written.
    pub fn save(
        &self,
        model: &LatentFusion,
        optim: &ModuleOptimizer,
        state: &TrainState,
    ) -> Result<TrainState, TrainError> {
        let step = state.step;
        let record =
            |path: &Path, e: burn::store::RecordError| TrainError::Record { path: path.into(), reason: e.to_string() };
        let (model_path, optim_path) = (self.model_path(step), self.optim_path(step));
        let bytes = model.clone().into_record().into_bytes().map_err(|e| record(&model_path, e))?;
        write_atomic(&model_path, &bytes).map_err(|source| TrainError::Io { path: model_path.clone(), source })?;
        let bytes = optim.to_record().into_bytes().map_err(|e| record(&optim_path, e))?;
        write_atomic(&optim_path, &bytes).map_err(|source| TrainError::Io { path: optim_path.clone(), source })?;

        let mut kept: Vec<u64> = state.kept.iter().copied().filter(|&s| s != step).collect();
        kept.push(step);
        let dropped: Vec<u64> = kept.drain(..kept.len().saturating_sub(self.keep_last)).collect();
        let written = TrainState { kept, ..state.clone() };
        let json = serde_json::to_vec_pretty(&written).expect("TrainState serialises");
        let state_path = self.state_path();
        write_atomic(&state_path, &json).map_err(|source| TrainError::Io { path: state_path, source })?;
        for old in dropped {
            for path in [self.model_path(old), self.optim_path(old)] {
                // Already gone is fine: the state no longer names it.
                let _ = std::fs::remove_file(path);
            }
        }
        Ok(written)
    }

    /// Loads the weights of checkpoint `step` into `model` (parameter ids included, so the
    /// optimizer state matches).
    pub fn load_model(&self, model: LatentFusion, step: u64) -> Result<LatentFusion, TrainError> {
        let path = self.model_path(step);
        let fail = |e: burn::store::RecordError| TrainError::Record { path: path.clone(), reason: e.to_string() };
        model.try_load_record(ModuleRecord::load(&path).map_err(fail)?).map_err(fail)
    }

    /// Loads the optimizer state of checkpoint `step`.
    pub fn load_optim(&self, optim: ModuleOptimizer, step: u64) -> Result<ModuleOptimizer, TrainError> {
        let path = self.optim_path(step);
        let record = OptimizerRecord::load(&path)
            .map_err(|e| TrainError::Record { path: path.clone(), reason: e.to_string() })?;
        Ok(optim.load_record(record))
    }
}
