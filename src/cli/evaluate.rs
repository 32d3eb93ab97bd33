//! `latentfusion evaluate`: pose estimation over a whole dataset (BOP, MOPED or the project's own
//! shards) with per-object tables, accuracy curves, BOP results.csv and metrics.json.

use std::path::PathBuf;

use anyhow::Context;
use burn::tensor::Device;
use clap::{Args, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use latentfusion_core::fsutil::create_dir_all;
use latentfusion_pose::config::PoseConfig;
use latentfusion_pose::evaluate::{EvaluateOptions, evaluate, objects_table};
use latentfusion_pose::readers::{BopDataset, MopedDataset, PoseDataset, ShardDataset};

use super::model::ModelArgs;

/// Dataset layouts.
#[derive(Clone, Copy, Debug, ValueEnum)]
enum Format {
    /// BOP (lm, lmo, ...): references from train/, queries from test/.
    Bop,
    /// MOPED: references from <object>/reference, queries from <object>/evaluation.
    Moped,
    /// `latentfusion generate --mode full` shards: references farthest-point sampled, the other views are queries.
    Shards,
}

/// Writes REPORT_DIR/{results.csv, metrics.json, frames.json, objects.md, curves.png, overlays/}.
#[derive(Args, Debug)]
pub struct EvaluateArgs {
    /// The dataset's root folder.
    #[arg(long)]
    dataset: PathBuf,
    /// Its layout.
    #[arg(long, value_enum)]
    format: Format,
    /// The report folder.
    #[arg(long)]
    out: PathBuf,
    /// Search settings: a file with a [pose] section (e.g. configs/pose/linemod.toml).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Reference views per object (overrides the config's ref_views).
    #[arg(long)]
    ref_views: Option<usize>,
    /// At most this many queries per object, evenly spaced.
    #[arg(long)]
    queries: Option<usize>,
    /// Only these object ids (comma-separated; shards number objects from 1 in shard order).
    #[arg(long, value_delimiter = ',')]
    objects: Vec<u32>,
    /// Pose overlays written per object.
    #[arg(long, default_value_t = 2)]
    overlays: usize,
    #[command(flatten)]
    model: ModelArgs,
}

/// Runs the evaluation and prints the table.
pub fn run(args: EvaluateArgs) -> anyhow::Result<()> {
    create_dir_all(&args.out).with_context(|| format!("--out {}", args.out.display()))?;
    args.config.as_deref().map_or(Ok(()), super::scale::check)?;
    let mut config = args.config.as_deref().map_or(Ok(PoseConfig::default()), PoseConfig::load)?;
    config.ref_views = args.ref_views.unwrap_or(config.ref_views);
    config.validate().map_err(|reason| anyhow::anyhow!("--ref-views: {reason}"))?;
    let dataset: Box<dyn PoseDataset> = match args.format {
        Format::Bop => Box::new(BopDataset::open(&args.dataset)?),
        Format::Moped => Box::new(MopedDataset::open(&args.dataset)?),
        Format::Shards => Box::new(ShardDataset::open(&args.dataset)?),
    };
    let device = Device::flex();
    let loaded = args.model.load(&device)?;
    let options = EvaluateOptions {
        config,
        unit_scale: matches!(args.format, Format::Shards),
        queries: args.queries,
        objects: args.objects,
        overlays: args.overlays,
        dataset_name: args.dataset.display().to_string(),
    };
    let bar = if super::show_progress() { ProgressBar::new(0) } else { ProgressBar::hidden() };
    bar.set_style(
        ProgressStyle::with_template("object {msg} {bar:30} {pos}/{len} queries {elapsed}").expect("template"),
    );
    let progress = |obj_id: u32, done: usize, total: usize| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
        bar.set_message(obj_id.to_string());
    };
    let report = evaluate(dataset.as_ref(), &loaded.model, &loaded.config, &options, &args.out, &progress)
        .with_context(|| format!("evaluating {}", args.dataset.display()))?;
    bar.finish_and_clear();
    print!("{}", objects_table(&report));
    println!("report: {}", args.out.display());
    Ok(())
}
