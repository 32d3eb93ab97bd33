//! `latentfusion generate`: a sharded dataset from one config's `[generate]` section.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use latentfusion_generator::config::{GenerateConfig, Lighting, Mode};
use latentfusion_generator::job::Job;
use latentfusion_generator::procedural::Category;
use latentfusion_generator::worker::Worker;

/// Flags override the config file's values.
#[derive(Args, Debug)]
pub struct GenerateArgs {
    /// TOML config; its [generate] section is used (e.g. configs/smoke.toml).
    #[arg(long)]
    config: PathBuf,
    /// Output folder for shard-NNNNNN.tar and .json files.
    #[arg(long)]
    out: PathBuf,
    /// Use the meshes of this folder (searched recursively; ShapeNetCore.v2 layout works) instead of procedural objects.
    #[arg(long)]
    meshes: Option<PathBuf>,
    /// Draw image textures from this folder (e.g. MS-COCO train2017) instead of procedural ones.
    #[arg(long)]
    textures: Option<PathBuf>,
    /// Procedural categories, comma-separated (chair, table, mug, bottle, lamp, tool, assembly, primitives).
    #[arg(long, value_delimiter = ',', value_parser = str::parse::<Category>)]
    categories: Option<Vec<Category>>,
    /// Number of objects in the dataset.
    #[arg(long)]
    objects: Option<usize>,
    /// Views per object.
    #[arg(long)]
    views: Option<usize>,
    /// Global seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Full frames or zoom crops.
    #[arg(long, value_enum)]
    mode: Option<ModeArg>,
    /// Lights drawn anew per view (the original's training data) or once per object, fixed in its
    /// frame (one scene's lighting for every view, as in a capture).
    #[arg(long, value_enum)]
    lighting: Option<LightingArg>,
    /// This worker's index (default: from SLURM_ARRAY_TASK_ID, JOB_COMPLETION_INDEX or OMPI_COMM_WORLD_RANK, else 0).
    #[arg(long)]
    shard_index: Option<usize>,
    /// Number of workers; worker I writes shard files i with i mod N = I.
    #[arg(long)]
    num_shards: Option<usize>,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug)]
enum ModeArg {
    Full,
    Crop,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug)]
enum LightingArg {
    View,
    Object,
}

/// Runs the job and prints the summary; a run in which every object failed is an error.
pub fn run(args: GenerateArgs) -> anyhow::Result<()> {
    super::scale::check(&args.config)?;
    let mut cfg = GenerateConfig::load(&args.config)?;
    cfg.meshes = args.meshes.or(cfg.meshes);
    cfg.textures = args.textures.or(cfg.textures);
    cfg.categories = args.categories.unwrap_or(cfg.categories);
    cfg.objects = args.objects.unwrap_or(cfg.objects);
    cfg.views = args.views.unwrap_or(cfg.views);
    cfg.seed = args.seed.unwrap_or(cfg.seed);
    cfg.mode = args.mode.map_or(cfg.mode, |m| match m {
        ModeArg::Full => Mode::Full,
        ModeArg::Crop => Mode::Crop,
    });
    cfg.lighting = args.lighting.map_or(cfg.lighting, |l| match l {
        LightingArg::View => Lighting::View,
        LightingArg::Object => Lighting::Object,
    });
    cfg.validate(&args.config)?;
    let worker = Worker::resolve(args.shard_index, args.num_shards, |k| std::env::var(k).ok())?;
    tracing::info!(
        objects = cfg.objects,
        views = cfg.views,
        shards = cfg.num_shard_files(),
        worker = worker.index,
        workers = worker.count,
        "generating"
    );
    let job = Job::new(cfg, &args.out, worker, super::show_progress())?;
    let summary = job.run().with_context(|| format!("generating into {}", args.out.display()))?;
    println!(
        "{} shards written, {} already complete; {} objects, {} views in {:.1} s ({:.2} views/s, {:.2} Mrays/s)",
        summary.shards_written,
        summary.shards_skipped,
        summary.objects,
        summary.views,
        summary.seconds,
        summary.views_per_s(),
        summary.rays as f64 / summary.seconds.max(1e-9) / 1e6
    );
    if !summary.failures.is_empty() {
        println!("{} failures (skipped):", summary.failures.len());
        for f in &summary.failures {
            println!("  {}: {}", f.source, f.reason);
        }
    }
    let failed = summary.failures.iter().filter(|f| f.object.is_some()).count();
    if summary.objects == 0 && failed > 0 {
        anyhow::bail!("no object written into {}: all {failed} failed (listed above)", args.out.display());
    }
    Ok(())
}
