//! `latentfusion train`: trains the reconstruction network from a config's `[model]` and `[train]`
//! sections on generator shards; Ctrl-C (or SIGTERM, as a scheduler's pre-emption sends) stops
//! after the current step with a checkpoint. Under `mpirun` / `srun` (cargo feature `mpi`) every
//! process is one rank of the same run.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::Context;
use clap::Args;
use latentfusion_trainer::train::{DryRun, ProcessGroup, RunConfig, RunOptions, dry_run, from_environment, train_in};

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
    #[arg(long, required_unless_present = "dry_run")]
    out: Option<PathBuf>,
    /// Continue from the run directory's last checkpoint (starts fresh if it has none).
    #[arg(long)]
    resume: bool,
    /// Data-parallel workers per process (threads on the CPU; GPUs with the `cuda` feature).
    #[arg(long)]
    workers: Option<usize>,
    /// Total optimizer steps of the run.
    #[arg(long)]
    steps: Option<u64>,
    /// Check the config and the data, build the network and print what a step needs; train nothing.
    #[arg(long)]
    dry_run: bool,
}

/// Exit code of a run stopped by a signal before its last step (128 + SIGINT), so that a script's
/// next stage does not start on an unfinished model.
pub const INTERRUPTED: u8 = 130;

/// Runs training (or the dry run) and prints where the run stands.
pub fn run(args: TrainArgs) -> anyhow::Result<ExitCode> {
    super::scale::check(&args.config)?;
    let mut config = RunConfig::load(&args.config)?;
    config.train.workers = args.workers.unwrap_or(config.train.workers);
    config.train.steps = args.steps.unwrap_or(config.train.steps);
    config.validate(&args.config)?;
    let group = from_environment()?;
    let out = args.out.clone().unwrap_or_default();
    let stop = Arc::new(AtomicBool::new(false));
    let options =
        RunOptions { config, data: args.data, out, resume: args.resume, progress: super::show_progress(), stop };
    if args.dry_run {
        let report =
            dry_run(&options, group.size()).with_context(|| format!("dry run of {}", args.config.display()))?;
        print_dry_run(&args.config, &options, &report);
        return Ok(ExitCode::SUCCESS);
    }
    install_stop_handler(&options.stop)?;
    let summary = match train_in(&options, group.as_ref()) {
        Ok(summary) => summary,
        // Every rank met it at the same step: rank 0 reports it, all exit.
        Err(e) if e.is_collective() && group.rank() > 0 => return Ok(ExitCode::FAILURE),
        Err(e) if !e.is_collective() && group.size() > 1 => abort_job(group.as_ref(), &anyhow::Error::new(e)),
        Err(e) => return Err(e).with_context(|| format!("training into {}", options.out.display())),
    };
    let code = if summary.interrupted { ExitCode::from(INTERRUPTED) } else { ExitCode::SUCCESS };
    if group.rank() > 0 {
        return Ok(code);
    }
    let loss = summary.last_loss.map_or("-".into(), |l| format!("{l:.5}"));
    let how = if summary.interrupted { "interrupted" } else { "done" };
    println!(
        "{how}: steps {}..{} of {}, last loss {loss}; checkpoint and model.safetensors in {}",
        summary.start_step,
        summary.step,
        options.config.train.steps,
        options.out.display()
    );
    for shard in &summary.skipped {
        println!("skipped unreadable shard {}: {}", shard.path.display(), shard.reason);
    }
    Ok(code)
}

/// Ctrl-C, SIGTERM and SIGHUP set the stop flag (every rank stops at the same step, the one where
/// any rank saw it); a second one quits at once.
fn install_stop_handler(stop: &Arc<AtomicBool>) -> anyhow::Result<()> {
    let flag = Arc::clone(stop);
    ctrlc::set_handler(move || {
        if flag.swap(true, Ordering::Relaxed) {
            std::process::exit(130);
        }
        eprintln!("stopping after this step (Ctrl-C again to quit without a checkpoint)");
    })
    .context("installing the Ctrl-C handler")
}

/// An error on one rank alone ends the whole job, so that no other rank waits in a collective.
fn abort_job(group: &dyn ProcessGroup, error: &anyhow::Error) -> ! {
    eprintln!("error: rank {} of {}: {}", group.rank(), group.size(), crate::report(error));
    group.abort(1)
}

fn print_dry_run(config: &std::path::Path, options: &RunOptions, r: &DryRun) {
    let train = &options.config.train;
    println!("config {}: [model] and [train] valid", config.display());
    println!("network: {} parameters", thousands(r.parameters as u64));
    println!(
        "step: {} objects x ({} + {}) views = {} views, over {} process(es) x {} worker(s), {} accumulation group(s)",
        train.batch_objects,
        train.input_views,
        train.target_views,
        thousands(r.views_per_step as u64),
        r.processes,
        r.workers,
        train.accumulation
    );
    println!(
        "memory per worker (estimate from the layer shapes): {} object(s) at once, activations {}, \
         parameters + gradients + Adam {}, peak about {}",
        r.memory.objects,
        size(r.memory.activations),
        size(r.memory.optimizer_state),
        size(r.memory.peak())
    );
    println!(
        "data {}: {} shard(s), {} objects ({} for training), {} views",
        options.data.display(),
        r.shards,
        thousands(r.objects as u64),
        thousands(r.training_objects as u64),
        thousands(r.views as u64)
    );
    println!("dry run: nothing trained or written");
}

/// Bytes in GiB, or MiB below 1 GiB.
fn size(bytes: u64) -> String {
    let mib = bytes as f64 / f64::from(1u32 << 20);
    if mib < 1024.0 { format!("{mib:.1} MiB") } else { format!("{:.2} GiB", mib / 1024.0) }
}

/// `72565826` → `72,565,826`.
fn thousands(n: u64) -> String {
    let digits = n.to_string();
    let mut out = String::new();
    for (i, c) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i).is_multiple_of(3) {
            out.push(',');
        }
        out.push(c);
    }
    out
}

#[cfg(test)]
mod tests {
    #[test]
    fn thousands_are_separated() {
        assert_eq!(super::thousands(72_565_826), "72,565,826");
        assert_eq!(super::thousands(999), "999");
        assert_eq!(super::thousands(1000), "1,000");
        assert_eq!(super::thousands(0), "0");
    }

    #[test]
    fn sizes_switch_to_gib_at_one_gib() {
        assert_eq!(super::size(3 << 20), "3.0 MiB");
        assert_eq!(super::size(5 << 29), "2.50 GiB");
    }
}
