//! What `eval-recon` reads: the network (a run directory, a `model.safetensors` export or a `.bpk`
//! checkpoint record, each with its model config) and the objects of a shard folder with their
//! diameters and zoomed views.
//!
//! `--checkpoint` may be
//! - a run directory: the weights of its latest complete checkpoint (`checkpoint/state.json`),
//!   else its `model.safetensors`; config `RUN/config.json`;
//! - a `.safetensors` file (PyTorch-style names, as `train` exports): config `config.json` next to
//!   it, else `<stem>.toml` next to it (e.g. `models/default.safetensors` + `models/default.toml`);
//! - a `.bpk` model record (`RUN/checkpoint/model-N.bpk`): config `RUN/config.json`.
//!
//! `--config` (a TOML with `[model]`, or a run's `config.json`) overrides the config found.

use std::path::{Path, PathBuf};

use burn::module::Module;
use burn::store::{ModuleRecord, ModuleSnapshot, PyTorchToBurnAdapter, SafetensorsStore};
use burn::tensor::Device;
use latentfusion_core::shard::{ShardReader, SkippedShard};

use super::EvalError;
use crate::config::LatentFusionConfig;
use crate::data::{CroppedView, DataError, load_cropped_view, open_shards};
use crate::latentfusion::LatentFusion;
use crate::train::{Checkpoints, RunConfig};

/// The network and where it came from.
#[derive(Debug)]
pub struct LoadedModel {
    /// The network with the loaded weights.
    pub model: LatentFusion,
    /// Its `[model]` config.
    pub config: LatentFusionConfig,
    /// The weights file read.
    pub weights: PathBuf,
    /// The config file read.
    pub config_path: PathBuf,
}

/// Loads the network named by `checkpoint` (see the module doc) onto `device`.
pub fn load_model(checkpoint: &Path, config: Option<&Path>, device: &Device) -> Result<LoadedModel, EvalError> {
    let (weights, found_config) = locate(checkpoint)?;
    let config_path = config.map_or(found_config, Path::to_path_buf);
    let config = read_model_config(&config_path)?;
    let model = config.init(device)?;
    let model = match &weights {
        Weights::Checkpoint { run, step } => Checkpoints::new(run, 1).load_model(model, *step)?,
        Weights::Record(path) => load_record(model, path)?,
        Weights::Safetensors(path) => load_safetensors(model, path)?,
    };
    Ok(LoadedModel { model, config, weights: weights.path(), config_path })
}

/// A weights source.
enum Weights {
    Checkpoint { run: PathBuf, step: u64 },
    Record(PathBuf),
    Safetensors(PathBuf),
}

impl Weights {
    fn path(&self) -> PathBuf {
        match self {
            Weights::Checkpoint { run, step } => Checkpoints::new(run, 1).model_path(*step),
            Weights::Record(path) | Weights::Safetensors(path) => path.clone(),
        }
    }
}

/// The weights and the default config file of `checkpoint`.
fn locate(checkpoint: &Path) -> Result<(Weights, PathBuf), EvalError> {
    let fail = |reason: &str| EvalError::Checkpoint { path: checkpoint.into(), reason: reason.into() };
    if checkpoint.is_dir() {
        let config = checkpoint.join("config.json");
        if let Some(state) = Checkpoints::new(checkpoint, 1).latest()? {
            return Ok((Weights::Checkpoint { run: checkpoint.into(), step: state.step }, config));
        }
        let export = checkpoint.join("model.safetensors");
        if export.is_file() {
            return Ok((Weights::Safetensors(export), config));
        }
        return Err(fail("a run directory needs checkpoint/state.json or model.safetensors"));
    }
    if !checkpoint.is_file() {
        return Err(fail("no such file or directory"));
    }
    let dir = checkpoint.parent().unwrap_or(Path::new("."));
    match checkpoint.extension().and_then(|e| e.to_str()) {
        Some("safetensors") => {
            let json = dir.join("config.json");
            let config = if json.is_file() { json } else { checkpoint.with_extension("toml") };
            Ok((Weights::Safetensors(checkpoint.into()), config))
        }
        // RUN/checkpoint/model-N.bpk: the run's config is two levels up.
        Some("bpk") => Ok((Weights::Record(checkpoint.into()), dir.parent().unwrap_or(dir).join("config.json"))),
        _ => Err(fail("expected a run directory, a .safetensors file or a .bpk checkpoint record")),
    }
}

/// The `[model]` of a run's `config.json` or of a TOML config.
fn read_model_config(path: &Path) -> Result<LatentFusionConfig, EvalError> {
    if path.extension().and_then(|e| e.to_str()) != Some("json") {
        return Ok(RunConfig::load(path)?.model);
    }
    let text = std::fs::read_to_string(path).map_err(|source| EvalError::Io { path: path.into(), source })?;
    let config: RunConfig = serde_json::from_str(&text)
        .map_err(|e| EvalError::Checkpoint { path: path.into(), reason: format!("not a run config: {e}") })?;
    Ok(config.model)
}

fn load_record(model: LatentFusion, path: &Path) -> Result<LatentFusion, EvalError> {
    let fail = |e: burn::store::RecordError| EvalError::Checkpoint { path: path.into(), reason: e.to_string() };
    model.try_load_record(ModuleRecord::load(path).map_err(fail)?).map_err(fail)
}

/// Loads a PyTorch-named safetensors export; every parameter must be present and used.
pub fn load_safetensors(mut model: LatentFusion, path: &Path) -> Result<LatentFusion, EvalError> {
    let fail = |reason: String| EvalError::Checkpoint { path: path.into(), reason };
    let mut store = SafetensorsStore::from_file(path).with_from_adapter(PyTorchToBurnAdapter);
    let result = model.load_from(&mut store).map_err(|e| fail(e.to_string()))?;
    if !result.errors.is_empty() || !result.missing.is_empty() || !result.unused.is_empty() {
        return Err(fail(format!("does not match the model config: {result}")));
    }
    Ok(model)
}

/// One object of a shard folder: its key, diameter and views zoomed for the network.
#[derive(Clone, Debug)]
pub struct EvalObject {
    /// Object key.
    pub key: String,
    /// The shard it is in.
    pub shard: PathBuf,
    /// Diameter in the shard's units (`object.json` field `diameter`).
    pub diameter: f32,
    /// Every view, zoomed to the model's crop (clean, no augmentation).
    pub views: Vec<CroppedView>,
}

/// The objects of a shard or of the readable shards of a folder, in shard order.
#[derive(Debug)]
pub struct ObjectSource {
    readers: Vec<ShardReader>,
    skipped: Vec<SkippedShard>,
    objects: Vec<(usize, String)>,
}

impl ObjectSource {
    /// Opens one shard (a `shard-N.tar` or its index), which must be readable, or every shard of a
    /// folder with [`open_shards`]: a lost index is rebuilt, an unreadable shard skipped with a
    /// warning and kept in [`ObjectSource::skipped`].
    pub fn open(path: &Path) -> Result<ObjectSource, EvalError> {
        let (readers, skipped) = if path.is_dir() {
            let folder = open_shards(path)?;
            (folder.readers, folder.skipped)
        } else {
            (vec![ShardReader::open(path).map_err(DataError::from)?], Vec::new())
        };
        let objects =
            readers.iter().enumerate().flat_map(|(s, r)| r.objects().iter().map(move |o| (s, o.key.clone()))).collect();
        Ok(ObjectSource { readers, skipped, objects })
    }

    /// The shards of the folder that could not be read.
    pub fn skipped(&self) -> &[SkippedShard] {
        &self.skipped
    }

    /// Number of objects.
    pub fn len(&self) -> usize {
        self.objects.len()
    }

    /// Whether there is none.
    pub fn is_empty(&self) -> bool {
        self.objects.is_empty()
    }

    /// Object `i` with all its views zoomed to `size`² at zoom distance `camera_dist`.
    pub fn load(&self, i: usize, size: u32, camera_dist: f32) -> Result<EvalObject, EvalError> {
        let (s, key) = &self.objects[i];
        let reader = &self.readers[*s];
        let shard = reader.tar_path().to_path_buf();
        let diameter = reader.read_object(key).map_err(DataError::from)?.diameter;
        let views = (0..reader.object(key).map_err(DataError::from)?.views)
            .map(|v| Ok(load_cropped_view(reader, key, v, size, camera_dist)?))
            .collect::<Result<Vec<_>, EvalError>>()?;
        Ok(EvalObject { key: key.clone(), shard, diameter, views })
    }
}
