//! `latentfusion train --dry-run`: the config, the data and the batch split checked, the network
//! built and a step's memory estimated, before a long run is queued.

use burn::module::Module;
use burn::tensor::Device;

use super::TrainError;
use super::config::RunConfig;
use super::memory::{StepMemory, step_memory};
use super::run::{RunOptions, init_model, open_all, share_of, training_part};

/// What `train --dry-run` reports.
#[derive(Clone, Debug, PartialEq)]
pub struct DryRun {
    /// Parameters of the network.
    pub parameters: usize,
    /// Views (input + target) of one global batch.
    pub views_per_step: usize,
    /// Processes the run was checked for.
    pub processes: usize,
    /// Data-parallel workers per process.
    pub workers: usize,
    /// The estimated memory of one worker's step.
    pub memory: StepMemory,
    /// Shards, objects and views on disk.
    pub shards: usize,
    /// Objects on disk.
    pub objects: usize,
    /// Views on disk.
    pub views: usize,
    /// Objects left for training after the held-out fraction.
    pub training_objects: usize,
}

/// Checks the config, the data (every object has enough views) and the batch split over
/// `processes`, builds the network and estimates a step's memory, without training or writing.
pub fn dry_run(options: &RunOptions, processes: usize) -> Result<DryRun, TrainError> {
    let RunConfig { model: model_config, train: config } = &options.config;
    let all = open_all(options)?;
    all.check_views()?;
    let (shards, objects, views) = (all.shard_paths().len(), all.len(), all.views());
    let training_objects = training_part(all, config)?.len();
    share_of(config, 0, processes)?;
    let parameters = init_model(model_config, config.seed, &Device::flex())?.num_params();
    let groups = processes * config.accumulation * config.workers;
    let rendered = config.target_views + if config.loss.input_views { config.input_views } else { 0 };
    let per_worker = config.batch_objects.div_ceil(groups);
    let memory = step_memory(model_config, parameters, per_worker, config.input_views, rendered)?;
    let views_per_step = config.batch_objects * (config.input_views + config.target_views);
    Ok(DryRun {
        parameters,
        views_per_step,
        processes,
        workers: config.workers,
        memory,
        shards,
        objects,
        views,
        training_objects,
    })
}
