//! `latentfusion train`: trains the reconstruction network from a config's `[model]` and `[train]`
//! sections on generator shards; Ctrl-C stops after the current step with a checkpoint.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::Context;
use clap::Args;
use latentfusion_trainer::train::{RunConfig, RunOptions, train};

/// Flags override the config file's values.
#[derive(Args, Debug)]
pub struct TrainArgs {
    /// TOML config with [model] and [train] sections (e.g. configs/smoke.toml).
    #[arg(long)]
    config: PathBuf,
    /// Folder of shard-NNNNNN.tar files written by `latentfusion generate`.
    #[arg(long)]
    data: PathBuf,
    /// Run directory: config.json, metrics.jsonl, loss.png, images/, checkpoint/, model.safetensors.
    #[arg(long)]
    out: PathBuf,
    /// Continue from the run directory's last checkpoint (starts fresh if it has none).
    #[arg(long)]
    resume: bool,
    /// Data-parallel workers (threads on the CPU; GPUs with the `cuda` feature).
    #[arg(long)]
    workers: Option<usize>,
    /// Total optimizer steps of the run.
    #[arg(long)]
    steps: Option<u64>,
}

/// Runs training and prints where the run stands.
pub fn run(args: TrainArgs) -> anyhow::Result<()> {
    super::scale::check(&args.config)?;
    let mut config = RunConfig::load(&args.config)?;
    config.train.workers = args.workers.unwrap_or(config.train.workers);
    config.train.steps = args.steps.unwrap_or(config.train.steps);
    config.validate(&args.config)?;
    let stop = Arc::new(AtomicBool::new(false));
    let flag = Arc::clone(&stop);
    ctrlc::set_handler(move || {
        if flag.swap(true, Ordering::Relaxed) {
            std::process::exit(130);
        }
        eprintln!("stopping after this step (Ctrl-C again to quit without a checkpoint)");
    })
    .context("installing the Ctrl-C handler")?;
    let options = RunOptions {
        config,
        data: args.data,
        out: args.out.clone(),
        resume: args.resume,
        progress: super::show_progress(),
        stop,
    };
    let summary = train(&options).with_context(|| format!("training into {}", args.out.display()))?;
    let loss = summary.last_loss.map_or("-".into(), |l| format!("{l:.5}"));
    let how = if summary.interrupted { "interrupted" } else { "done" };
    println!(
        "{how}: steps {}..{} of {}, last loss {loss}; checkpoint and model.safetensors in {}",
        summary.start_step,
        summary.step,
        options.config.train.steps,
        args.out.display()
    );
    Ok(())
}
