//! The training run: open the data and the run directory, build or resume the model, optimizer
//! and loader, then loop: batch → data-parallel gradients → finiteness check → global-norm clip →
//! Adam step → metrics, checkpoints and images; at the end (steps done or the stop flag, e.g.
//! Ctrl-C) a final checkpoint (a fresh run first saves checkpoint 0, its initial weights), `loss.png` and `model.safetensors`.

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use burn::module::{Module, ModuleVisitor, Param};
use burn::optim::ModuleOptimizer;
use burn::tensor::activation::sigmoid;
use burn::tensor::{Device, Tensor};
use indicatif::{ProgressBar, ProgressStyle};
use latentfusion_core::fsutil::write_atomic;
use latentfusion_core::shard::SkippedShard;

use super::TrainError;
use super::checkpoint::{Checkpoints, TrainState};
use super::config::{RunConfig, TrainConfig};
use super::exchange::{Exchanged, any_rank, exchange, replicas_agree};
use super::export::export_safetensors;
use super::group::{ProcessGroup, Single};
use super::images::{GridImages, prediction_grid};
use super::log::{MetricsLog, StepMetrics, StepTiming};
use super::optim::{adam, clip_global_norm};
use super::parallel::{Objective, batch_gradients, partition, predict, slice_batch, worker_devices};
use super::plot::loss_plot;
use crate::config::{ConfigError, LatentFusionConfig};
use crate::data::{Batch, DataCursor, Holdout, Loader, ShardDataset, Share};
use crate::latentfusion::LatentFusion;

/// What to run.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// `[model]` and `[train]`.
    pub config: RunConfig,
    /// The shard directory.
    pub data: std::path::PathBuf,
    /// The run directory.
    pub out: std::path::PathBuf,
    /// Continue from the run directory's last checkpoint (a fresh start if it has none).
    pub resume: bool,
    /// Draw a progress bar on the console.
    pub progress: bool,
    /// Set (e.g. by a Ctrl-C handler) to stop after the current step with a checkpoint.
    pub stop: Arc<AtomicBool>,
}

/// How a run ended.
#[derive(Clone, Debug, PartialEq)]
pub struct RunSummary {
    /// The step the run started from (0, or the resumed checkpoint's).
    pub start_step: u64,
    /// Steps completed at the end.
    pub step: u64,
    /// Whether the stop flag ended it early.
    pub interrupted: bool,
    /// The loss of the last step run, if any.
    pub last_loss: Option<f64>,
    /// The shards of the data folder that could not be read and were left out.
    pub skipped: Vec<SkippedShard>,
}

/// Serialises seeded initialisations: Burn's CPU RNG is process-global and parameters are
/// initialised lazily, so the seed, the init and the first touch of every parameter go together.
static INIT: Mutex<()> = Mutex::new(());

/// The network with weights drawn from `seed` (all parameters materialised, so clones share them).
pub fn init_model(config: &LatentFusionConfig, seed: u64, device: &Device) -> Result<LatentFusion, ConfigError> {
    let _guard = INIT.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
    device.seed(seed);
    let model = config.init(device)?;
    model.visit(&mut Materialise);
    Ok(model)
}

struct Materialise;

impl ModuleVisitor for Materialise {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let _ = param.val();
    }
}

/// Runs (or resumes) training as configured, in one process.
pub fn train(options: &RunOptions) -> Result<RunSummary, TrainError> {
    train_in(options, &Single)
}

/// Runs (or resumes) training as one rank of `group`: every rank decodes and differentiates its
/// share of each global batch, the ranks sum their gradients and loss terms, and every rank applies
/// the same Adam step; rank 0 alone writes the run directory.
pub fn train_in(options: &RunOptions, group: &dyn ProcessGroup) -> Result<RunSummary, TrainError> {
    let RunConfig { model: model_config, train: config } = &options.config;
    let share = share_of(config, group.rank(), group.size())?;
    let lead = group.rank() == 0;
    let dataset = open_dataset(options)?;
    let skipped = dataset.skipped().to_vec();
    let checkpoints = Checkpoints::new(&options.out, config.keep_last);
    let resumed = check_run_dir(options, &checkpoints)?;
    // Every rank has read the run directory before rank 0 writes to it.
    group.barrier();
    let bases = worker_devices(config.workers, group.local_rank() * config.workers)?;
    let devices: Vec<Device> = bases.iter().map(|d| d.clone().autodiff()).collect();
    let mut model = init_model(model_config, config.seed, &devices[0])?;
    let mut optim = adam(config);
    let mut state = TrainState { step: 0, cursor: DataCursor::default(), seed: config.seed, kept: vec![] };
    match resumed {
        Some(saved) => {
            model = checkpoints.load_model(model, saved.step)?;
            optim = checkpoints.load_optim(optim, saved.step)?;
            state = saved;
            tracing::info!(step = state.step, rank = group.rank(), "resumed");
        }
        // Checkpoint 0 holds the initial weights: any run can be replayed from it.
        None if lead => {
            write_config(options)?;
            state = checkpoints.save(&model, &optim, &state)?;
        }
        None => {}
    }
    let mut loader = Loader::with_share(Arc::new(dataset), share, config.data_workers, config.prefetch, config.seed)?;
    if state.cursor != DataCursor::default() {
        loader.seek(state.cursor);
    }
    let mut metrics = lead.then(|| MetricsLog::open(&options.out, state.step)).transpose()?;
    let objective = Objective { loss: config.loss.clone(), input_depth: model_config.input_depth };
    let bar = progress_bar(options.progress && lead, config.steps, state.step);
    // A fresh run starts at checkpoint 0, a resumed one at its checkpoint (the same on every rank).
    let (start_step, mut saved_step) = (state.step, state.step);
    let mut last_loss = None;
    let mut stopping = any_rank(options.stop.load(Ordering::Relaxed), group);
    let views = config.batch_objects * (config.input_views + config.target_views);
    while state.step < config.steps && !stopping {
        let began = Instant::now();
        let batch = loader.next_batch()?;
        let data_wait_s = loader.take_wait_time().as_secs_f64();
        let step = state.step + 1;
        let (grads, terms) = batch_gradients(&model, &batch, &devices, config.accumulation, &objective, state.step);
        let exchanged = Instant::now();
        let Exchanged { grads, terms, stop } =
            exchange(&model, grads, terms, options.stop.load(Ordering::Relaxed), group);
        let allreduce_s = if group.size() > 1 { exchanged.elapsed().as_secs_f64() } else { 0.0 };
        stopping = stop;
        let non_finite = |what| TrainError::NonFinite { step, what, terms: format!("{terms:?}") };
        if !terms.is_finite() {
            return Err(non_finite("loss"));
        }
        let (grads, grad_norm) = clip_global_norm(&model, grads, config.clip_grad_norm);
        if !grad_norm.is_finite() {
            return Err(non_finite("gradient norm"));
        }
        let lr = config.lr_at(state.step);
        model = optim.step(lr, model, grads);
        (state.step, state.cursor) = (step, loader.cursor());
        let timing = StepTiming { data_wait_s, allreduce_s, step_s: began.elapsed().as_secs_f64() };
        let line = StepMetrics::new(step, &terms, lr, grad_norm, views, timing);
        if let Some(metrics) = &mut metrics {
            metrics.write(&line)?;
        }
        last_loss = Some(terms.total);
        bar.inc(1);
        if step.is_multiple_of(config.log_every) {
            bar.set_message(format!(
                "loss {:.4} depth {:.4} mask {:.4} {:.1} views/s",
                terms.total, terms.depth, terms.mask, line.views_per_s
            ));
        }
        if step.is_multiple_of(config.checkpoint_every) {
            state = save(&checkpoints, &model, &optim, &state, metrics.as_ref(), group)?;
            saved_step = step;
        }
        if lead && config.image_every > 0 && step.is_multiple_of(config.image_every) {
            write_grid(&model, &batch, &bases[0], &objective, &options.out, step)?;
        }
    }
    bar.finish_and_clear();
    if saved_step != state.step {
        save(&checkpoints, &model, &optim, &state, metrics.as_ref(), group)?;
    }
    if lead {
        export_safetensors(&model, &options.out.join("model.safetensors"))?;
    }
    let interrupted = state.step < config.steps;
    Ok(RunSummary { start_step, step: state.step, interrupted, last_loss, skipped })
}

/// Rank `rank`'s objects of every global batch of `ranks` processes: an equal share, so that a run
/// can resume with another process count whenever that count divides `batch_objects`.
pub(super) fn share_of(config: &TrainConfig, rank: usize, ranks: usize) -> Result<Share, TrainError> {
    let objects = config.batch_objects;
    let per_rank = objects / ranks;
    if !objects.is_multiple_of(ranks) || per_rank < config.accumulation * config.workers {
        return Err(TrainError::Group {
            reason: format!(
                "[train] batch_objects = {objects} cannot be shared equally by {ranks} processes with \
                 accumulation × workers = {} each",
                config.accumulation * config.workers
            ),
        });
    }
    Ok(Share { of: objects, range: partition(objects, ranks)[rank].clone() })
}

/// The training objects: the shards' objects minus the held-out fraction.
fn open_dataset(options: &RunOptions) -> Result<ShardDataset, TrainError> {
    training_part(open_all(options)?, &options.config.train)
}

/// Every object of the run's shards, with the run's preprocessing.
pub(super) fn open_all(options: &RunOptions) -> Result<ShardDataset, TrainError> {
    let RunConfig { model, train } = &options.config;
    Ok(ShardDataset::open(&options.data)?.with_config(train.data_config(model))?)
}

/// `all` without the held-out fraction.
pub(super) fn training_part(all: ShardDataset, train: &TrainConfig) -> Result<ShardDataset, TrainError> {
    if train.holdout == 0.0 {
        return Ok(all);
    }
    let (training, held) = all.split(Holdout::Fraction(train.holdout), train.seed)?;
    tracing::info!(training = training.len(), held_out = held.len(), "dataset split");
    Ok(training)
}

/// Checks the run directory against the request (creating it) and returns the checkpoint to
/// resume from; writes nothing else.
fn check_run_dir(options: &RunOptions, checkpoints: &Checkpoints) -> Result<Option<TrainState>, TrainError> {
    let dir = &options.out;
    let run_dir = |reason: String| TrainError::RunDir { path: dir.clone(), reason };
    latentfusion_core::fsutil::create_dir_all(dir).map_err(|source| TrainError::Io { path: dir.clone(), source })?;
    let latest = checkpoints.latest()?;
    let config_path = dir.join("config.json");
    match (&latest, options.resume) {
        (Some(state), false) => Err(run_dir(format!(
            "holds a checkpoint at step {}: pass --resume to continue it, or choose another --out",
            state.step
        ))),
        (Some(state), true) => {
            let saved = read_config(&config_path)?;
            if saved.model != options.config.model {
                return Err(run_dir(format!(
                    "the [model] section differs from the run's config.json: {:?} vs {:?}",
                    saved.model, options.config.model
                )));
            }
            if state.seed != options.config.train.seed {
                return Err(run_dir(format!(
                    "the run's seed is {}, the config's {}",
                    state.seed, options.config.train.seed
                )));
            }
            if saved.train != options.config.train {
                tracing::warn!("[train] differs from the run's config.json; the resumed run follows the new one");
            }
            Ok(latest)
        }
        (None, _) => Ok(None),
    }
}

/// `config.json` of a fresh run.
fn write_config(options: &RunOptions) -> Result<(), TrainError> {
    let path = options.out.join("config.json");
    let json = serde_json::to_vec_pretty(&options.config).expect("config serialises");
    write_atomic(&path, &json).map_err(|source| TrainError::Io { path, source })
}

fn read_config(path: &Path) -> Result<RunConfig, TrainError> {
    let text = std::fs::read_to_string(path).map_err(|source| TrainError::Io { path: path.into(), source })?;
    serde_json::from_str(&text).map_err(|e| TrainError::Checkpoint { path: path.into(), reason: e.to_string() })
}

/// A checkpoint plus the loss plot, written by rank 0 (`metrics` is its log) once every rank's
/// weights are found equal.
fn save(
    checkpoints: &Checkpoints,
    model: &LatentFusion,
    optim: &ModuleOptimizer,
    state: &TrainState,
    metrics: Option<&MetricsLog>,
    group: &dyn ProcessGroup,
) -> Result<TrainState, TrainError> {
    if !replicas_agree(model, group) {
        let reason = format!("step {}: the processes' weights differ; nothing of this step was saved", state.step);
        return Err(TrainError::Group { reason });
    }
    let Some(metrics) = metrics else { return Ok(state.clone()) };
    let state = checkpoints.save(model, optim, state)?;
    let path = checkpoints.run_dir().join("loss.png");
    loss_plot(&metrics.losses, &checkpoints.run_dir().display().to_string())
        .save(&path)
        .map_err(|e| TrainError::Export { path, reason: e.to_string() })?;
    Ok(state)
}

/// The prediction grid of the batch's first object, rendered without gradients on `device`.
fn write_grid(
    model: &LatentFusion,
    batch: &Batch,
    device: &Device,
    objective: &Objective,
    out: &Path,
    step: u64,
) -> Result<(), TrainError> {
    let one = slice_batch(batch, 0..1);
    let valid = model.valid().to_device(device);
    let (target, _) = predict(&valid, &one.to_tensors(device), objective.input_depth, false);
    let path = out.join("images").join(format!("step-{step:07}.png"));
    let values = |t: Tensor<4>| {
        let fail = |e: burn::tensor::DataError| TrainError::Export { path: path.clone(), reason: format!("{e:?}") };
        t.into_data().convert::<f32>().try_into_vec::<f32>().map_err(fail)
    };
    let (depth, mask) = (values(target.depth)?, values(sigmoid(target.mask_logits))?);
    let grid = prediction_grid(&GridImages { input: &one.input, target: &one.target, depth: &depth, mask: &mask });
    std::fs::create_dir_all(out.join("images")).map_err(|source| TrainError::Io { path: path.clone(), source })?;
    grid.save(&path).map_err(|e| TrainError::Export { path, reason: e.to_string() })
}

fn progress_bar(show: bool, steps: u64, position: u64) -> ProgressBar {
    if !show {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(steps).with_position(position);
    let style = ProgressStyle::with_template("{bar:30} {pos}/{len} {msg} [{elapsed_precise} < {eta_precise}]")
        .expect("valid template");
    bar.set_style(style);
    bar
}

#[cfg(test)]
mod tests {
    use std::path::PathBuf;

    use super::super::config::{DepthLoss, LossConfig};
    use super::super::exchange::flat_weights;
    use super::super::fixtures::write_ellipsoids;
    use super::super::log::read_metrics;
    use super::*;

    /// A smoke-model run on `data` into `out`.
    fn options(data: &Path, out: &Path, steps: u64, workers: usize) -> RunOptions {
        let train = TrainConfig {
            steps,
            batch_objects: 2,
            input_views: 2,
            target_views: 2,
            lr: 1e-3,
            betas: [0.9, 0.999],
            lr_milestones: vec![3],
            accumulation: 1,
            loss: LossConfig { depth: DepthLoss::L1, depth_weight: 1.0, mask_weight: 1.0, ..LossConfig::default() },
            checkpoint_every: 2,
            keep_last: 10,
            log_every: 1,
            image_every: 2,
            workers,
            data_workers: 1,
            prefetch: 2,
            seed: 5,
            ..TrainConfig::default()
        };
        RunOptions {
            config: RunConfig { model: LatentFusionConfig::smoke(), train },
            data: data.into(),
            out: out.into(),
            resume: true,
            progress: false,
            stop: Arc::new(AtomicBool::new(false)),
        }
    }

    /// A dataset and a run directory holding checkpoint 0, with a copy of it.
    fn two_fresh_runs() -> (tempfile::TempDir, PathBuf, PathBuf, PathBuf) {
        let tmp = tempfile::tempdir().unwrap();
        let (data, a, b) = (tmp.path().join("data"), tmp.path().join("a"), tmp.path().join("b"));
        write_ellipsoids(&data, &LatentFusionConfig::smoke(), 1, 4, 5);
        let summary = train(&RunOptions { resume: false, ..options(&data, &a, 0, 1) }).unwrap();
        assert_eq!((summary.step, summary.last_loss), (0, None));
        copy_dir(&a, &b);
        (tmp, data, a, b)
    }

    fn copy_dir(from: &Path, to: &Path) {
        std::fs::create_dir_all(to).unwrap();
        for entry in std::fs::read_dir(from).unwrap() {
            let path = entry.unwrap().path();
            let target = to.join(path.file_name().unwrap());
            if path.is_dir() { copy_dir(&path, &target) } else { std::fs::copy(&path, &target).map(drop).unwrap() }
        }
    }

    fn losses(run: &Path) -> Vec<(u64, f64)> {
        read_metrics(&run.join("metrics.jsonl")).unwrap().iter().map(|m| (m.step, m.loss)).collect()
    }

    #[test]
    fn resume_continues_bit_identically() {
        let (_tmp, data, a, b) = two_fresh_runs();
        let straight = train(&options(&data, &a, 4, 1)).unwrap();
        assert_eq!((straight.start_step, straight.step, straight.interrupted), (0, 4, false));
        let first = train(&options(&data, &b, 3, 1)).unwrap();
        assert_eq!(first.step, 3);
        let second = train(&options(&data, &b, 4, 1)).unwrap();
        assert_eq!((second.start_step, second.step), (3, 4));
        assert_eq!(losses(&a), losses(&b));
        assert_eq!(losses(&a).iter().map(|l| l.0).collect::<Vec<_>>(), [1, 2, 3, 4]);
        let ckpt = Checkpoints::new(&a, 10);
        let bytes = |run: &Path, name: &str| std::fs::read(run.join("checkpoint").join(name)).unwrap();
        // Step 4 used the optimizer state restored at step 3, so equal weights cover it too (the
        // optimizer record's bytes follow a hash-map order and are not comparable).
        assert!(bytes(&a, "model-4.bpk") == bytes(&b, "model-4.bpk"), "weights differ after resume");
        assert!(bytes(&a, "model-4.bpk") != bytes(&a, "model-0.bpk"), "training changed nothing");
        assert_eq!(ckpt.latest().unwrap().unwrap().kept, [0, 2, 4]);
        for file in ["config.json", "loss.png", "model.safetensors", "images/step-0000002.png"] {
            assert!(a.join(file).is_file(), "{file} missing");
        }
        // A finished run cannot be restarted over, only resumed.
        let err = train(&RunOptions { resume: false, ..options(&data, &a, 4, 1) }).unwrap_err();
        assert!(err.to_string().contains("--resume"), "{err}");
    }

    #[test]
    fn two_workers_follow_the_single_worker_trajectory() {
        let (_tmp, data, a, b) = two_fresh_runs();
        train(&options(&data, &a, 3, 1)).unwrap();
        train(&options(&data, &b, 3, 2)).unwrap();
        let (one, two) = (losses(&a), losses(&b));
        assert_eq!(one.len(), 3);
        for ((_, x), (_, y)) in one.iter().zip(&two) {
            assert!((x - y).abs() <= 1e-5 * x.abs(), "{one:?} vs {two:?}");
        }
        let ckpt = |run: &Path| Checkpoints::new(run, 10);
        let device = Device::flex();
        let load = |run: &Path| ckpt(run).load_model(LatentFusionConfig::smoke().init(&device).unwrap(), 3).unwrap();
        let (m1, m2) = (load(&a), load(&b));
        let (w1, w2) = (flat_weights(&m1), flat_weights(&m2));
        let diff = w1.iter().zip(&w2).map(|(x, y)| (x - y).abs()).fold(0f32, f32::max);
        assert!(diff < 1e-4, "weights differ by {diff}");
    }

    #[test]
    fn a_diverging_run_stops_and_keeps_its_last_good_checkpoint() {
        let (_tmp, data, a, _) = two_fresh_runs();
        let mut diverging = options(&data, &a, 30, 1);
        diverging.config.train.lr = 1e30;
        diverging.config.train.checkpoint_every = 1;
        let err = train(&diverging).unwrap_err();
        let TrainError::NonFinite { step, .. } = err else { panic!("{err}") };
        let state = Checkpoints::new(&a, 10).latest().unwrap().unwrap();
        assert_eq!(state.step, step - 1, "{err}");
        assert!(err.to_string().contains("last good checkpoint"));
    }

    #[test]
    fn the_stop_flag_ends_the_run_with_a_checkpoint() {
        let (_tmp, data, a, _) = two_fresh_runs();
        let stopped = options(&data, &a, 5, 1);
        stopped.stop.store(true, Ordering::Relaxed);
        let summary = train(&stopped).unwrap();
        assert_eq!((summary.step, summary.interrupted), (0, true));
        assert!(a.join("model.safetensors").is_file());
    }

    #[test]
    fn one_batch_is_overfitted() {
        let (_tmp, data, _, _) = two_fresh_runs();
        let options = options(&data, Path::new("unused"), 0, 1);
        let RunConfig { model: model_config, train: config } = &options.config;
        let ds = ShardDataset::open(&data).unwrap().with_config(config.data_config(model_config)).unwrap();
        let batch = crate::data::build_batch(&ds, 2, 3, 0).unwrap();
        let device = Device::flex().autodiff();
        let mut model = init_model(model_config, 2, &device).unwrap();
        let mut optim = adam(&TrainConfig { lr: 3e-3, ..config.clone() });
        let objective = Objective { loss: config.loss.clone(), input_depth: false };
        let mut losses = vec![];
        for step in 0..60 {
            let (grads, terms) = batch_gradients(&model, &batch, std::slice::from_ref(&device), 1, &objective, step);
            losses.push(terms.total);
            model = optim.step(3e-3, model, grads);
        }
        let (first, last) = (losses[0], losses[55..].iter().sum::<f64>() / 5.0);
        assert!(last < 0.3 * first, "loss {first} -> {last}: {losses:?}");
    }
}
