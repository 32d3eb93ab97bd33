//! `latentfusion eval-recon`: depth and mask of held-out objects rendered from N reference views,
//! against the sphere and nearest-view baselines (trainer's `eval::baselines`); writes `report.json` and
//! `predictions.png`.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use latentfusion_trainer::eval::{EvalOptions, eval_recon};

use super::model::ModelArgs;

/// Evaluates every object of `--data`: pass held-out shards (e.g. `generate` with another --seed).
#[derive(Args, Debug)]
pub struct EvalReconArgs {
    #[command(flatten)]
    model: ModelArgs,
    /// Folder of shard-NNNNNN.tar files (every object of its readable shards is evaluated; unreadable
    /// shards are skipped and listed), or one shard-NNNNNN.tar, which must be readable.
    #[arg(long)]
    data: PathBuf,
    /// Output folder for report.json and predictions.png.
    #[arg(long)]
    out: PathBuf,
    /// Reference views per object, chosen by farthest-point sampling of the camera positions from view 0.
    #[arg(long, default_value_t = 8)]
    ref_views: usize,
    /// Model config overriding the checkpoint's (a TOML with [model], or a run's config.json).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Evaluate only the first K objects.
    #[arg(long)]
    objects: Option<usize>,
}

/// Runs the evaluation and prints the means.
pub fn run(args: EvalReconArgs) -> anyhow::Result<()> {
    if let Some(toml) = args.config.as_deref().filter(|p| p.extension().is_some_and(|e| e == "toml")) {
        super::scale::check(toml)?;
    }
    let options = EvalOptions {
        checkpoint: args.model.path()?,
        config: args.config,
        data: args.data,
        out: args.out,
        ref_views: args.ref_views,
        objects: args.objects,
    };
    let report = eval_recon(&options).with_context(|| format!("evaluating {}", options.checkpoint.display()))?;
    let (s, n) = (report.baselines.sphere, report.baselines.nearest_view);
    println!(
        "{} objects, {} reference views: depth L1 {:.4} d, mask IoU {:.4} (sphere {:.4} d, {:.4}; nearest view {:.4} d, {:.4}); {}",
        report.objects,
        report.ref_views,
        report.model.depth_l1,
        report.model.mask_iou,
        s.depth_l1,
        s.mask_iou,
        n.depth_l1,
        n.mask_iou,
        options.out.join("report.json").display()
    );
    if report.empty_views > 0 {
        println!("{} target views with an empty true mask left out of the means", report.empty_views);
    }
    for skipped in &report.skipped_shards {
        println!("skipped unreadable shard {}: {}", skipped.path.display(), skipped.reason);
    }
    Ok(())
}
