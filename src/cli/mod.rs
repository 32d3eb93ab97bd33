//! Command-line interface: one subcommand per stage.

mod estimate;
mod eval_recon;
mod evaluate;
mod generate;
mod inspect;
mod metrics;
mod model;
mod novel_view;
mod register;
mod render;
mod scale;
mod train;

use std::io::IsTerminal;

use clap::{Parser, Subcommand};
use tracing_subscriber::EnvFilter;

/// LatentFusion in Rust: 6D pose of unseen objects from a few posed RGB-D reference views.
#[derive(Parser, Debug)]
#[command(name = "latentfusion", version, about)]
pub struct Cli {
    /// More logging (-v info, -vv debug); RUST_LOG overrides.
    #[arg(short, long, global = true, action = clap::ArgAction::Count)]
    pub verbose: u8,
    /// No progress bars, warnings and errors only.
    #[arg(short, long, global = true)]
    pub quiet: bool,
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Subcommand, Debug)]
pub enum Command {
    /// Render a sharded synthetic dataset (procedural ShapeNet-like objects or your meshes).
    #[command(args_override_self = true)]
    Generate(generate::GenerateArgs),
    /// Render one mesh with a given camera: colour, mask, 16-bit depth PNG, float depth .npy.
    Render(render::RenderArgs),
    /// List a shard's objects and views and write a contact sheet PNG.
    Inspect(inspect::InspectArgs),
    /// Train the reconstruction network on shards: checkpoints, metrics, loss plot, safetensors export.
    Train(train::TrainArgs),
    /// Evaluate a trained network on held-out shards against the sphere and nearest-view baselines.
    EvalRecon(eval_recon::EvalReconArgs),
    /// Encode an object's reference views into a latent object file (once per object).
    Register(register::RegisterArgs),
    /// Estimate a registered object's pose in one RGB-D image with its mask: POSE.json and an overlay PNG.
    Estimate(estimate::EstimateArgs),
    /// Render a registered object at any camera: the network's depth, the reference colour reprojected.
    NovelView(novel_view::NovelViewArgs),
    /// Estimate and score poses over a BOP, MOPED or shard dataset: tables, curves, results.csv, metrics.json.
    Evaluate(evaluate::EvaluateArgs),
    /// Score a BOP results CSV against a BOP dataset: ADD(-S), Proj.2D, (5°, 5 cm), AUCs, MSSD/MSPD AR.
    Metrics(metrics::MetricsArgs),
}

/// Structured logs on stderr (tracing), coloured only when stderr is a terminal (a log file or a
/// pipe gets plain text) and NO_COLOR is unset or empty.
pub fn init_logging(verbose: u8, quiet: bool) {
    let level = match (quiet, verbose) {
        (true, _) => "warn",
        (false, 0) => "warn,latentfusion=info",
        (false, 1) => "info",
        _ => "debug",
    };
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new(level));
    let ansi = std::io::stderr().is_terminal() && std::env::var_os("NO_COLOR").is_none_or(|v| v.is_empty());
    tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).with_ansi(ansi).init();
    QUIET.set(quiet).ok();
}

static QUIET: std::sync::OnceLock<bool> = std::sync::OnceLock::new();

/// Whether progress bars should be drawn.
pub fn show_progress() -> bool {
    !QUIET.get().copied().unwrap_or(false)
}

/// Runs a subcommand; the exit code of one that ended without an error (`train` stopped by a
/// signal is not a success).
pub fn run(command: Command) -> anyhow::Result<std::process::ExitCode> {
    match command {
        Command::Train(args) => return train::run(args),
        Command::Generate(args) => generate::run(args),
        Command::Render(args) => render::run(args),
        Command::Inspect(args) => inspect::run(args),
        Command::EvalRecon(args) => eval_recon::run(args),
        Command::Register(args) => register::run(args),
        Command::Estimate(args) => estimate::run(args),
        Command::NovelView(args) => novel_view::run(args),
        Command::Evaluate(args) => evaluate::run(args),
        Command::Metrics(args) => metrics::run(args),
    }?;
    Ok(std::process::ExitCode::SUCCESS)
}
