//! `latentfusion metrics`: scores a BOP results file against a BOP dataset's ground truth.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use latentfusion_pose::evaluate::{objects_table, score_results};
use latentfusion_pose::metrics::{check_known_ids, read_results};
use latentfusion_pose::readers::{BopDataset, PoseDataset, Role};

/// Queries are the dataset's test split; poses in results.csv are in mm (BOP).
#[derive(Args, Debug)]
pub struct MetricsArgs {
    /// BOP dataset root (scene_gt.json, scene_camera.json, models_eval/).
    #[arg(long)]
    dataset: PathBuf,
    /// BOP results CSV (scene_id,im_id,obj_id,score,R,t,time).
    #[arg(long)]
    results: PathBuf,
    /// METRICS.json to write.
    #[arg(long)]
    out: PathBuf,
}

/// Computes and writes the metrics.
pub fn run(args: MetricsArgs) -> anyhow::Result<()> {
    let dataset = BopDataset::open(&args.dataset)?;
    let rows = read_results(&args.results)?;
    let objects = dataset.object_ids().into_iter().collect();
    check_known_ids(&args.results, &rows, &objects, &dataset.scene_ids(Role::Query)?)?;
    let results: Vec<_> = rows.into_iter().map(|(_, r)| r).collect();
    let report = score_results(&dataset, &results).with_context(|| format!("scoring {}", args.results.display()))?;
    let text = serde_json::to_string_pretty(&report)?;
    latentfusion_core::fsutil::write_atomic(&args.out, text.as_bytes())
        .with_context(|| format!("writing {}", args.out.display()))?;
    print!("{}", objects_table(&report));
    println!("{} results, {} targets -> {}", results.len(), report.mean.frames, args.out.display());
    Ok(())
}
