//! `latentfusion estimate`: the pose of a registered object in one RGB-D image with its mask;
//! writes POSE.json ([`PoseJson`]: R as camera.json's nested row-major 3x3, t in the depth's units,
//! score, loss, time) and an overlay PNG next to it.

use std::path::PathBuf;

use anyhow::Context;
use burn::tensor::Device;
use clap::Args;
use latentfusion_core::fsutil::prepare_file;
use latentfusion_pose::config::PoseConfig;
use latentfusion_pose::estimate::estimate;
use latentfusion_pose::evaluate::{save_png, to_query, unscaled};
use latentfusion_pose::latent::{LatentObject, NetworkRenderer};
use latentfusion_pose::overlay::draw_outline;
use latentfusion_pose::query::{QueryFiles, load_query};
use serde::Serialize;

use super::model::ModelArgs;

/// The images are full frames of the same camera.
#[derive(Args, Debug)]
pub struct EstimateArgs {
    /// Latent object written by `latentfusion register`.
    #[arg(long)]
    object: PathBuf,
    /// Colour image (PNG or JPEG).
    #[arg(long)]
    color: PathBuf,
    /// 16-bit depth PNG: z = value × the camera's depth_scale (the shards' camera JSON format).
    #[arg(long)]
    depth: PathBuf,
    /// Object mask PNG (non-zero on the object).
    #[arg(long)]
    mask: PathBuf,
    /// Camera JSON (intrinsics K, width, height, depth_scale > 0; its pose is ignored).
    #[arg(long)]
    camera: PathBuf,
    /// Where to write the pose; the overlay goes to the same name with .png.
    #[arg(long)]
    out: PathBuf,
    /// Search settings: a file with a [pose] section (e.g. configs/pose/quick.toml).
    #[arg(long)]
    config: Option<PathBuf>,
    #[command(flatten)]
    model: ModelArgs,
}

/// POSE.json: the estimated object-to-camera pose, in camera.json's layout (docs/cli.md).
#[derive(Serialize)]
struct PoseJson {
    /// Row-major 3x3 rotation, object to camera.
    #[serde(rename = "R")]
    r: [[f32; 3]; 3],
    /// Translation in the depth's units.
    t: [f32; 3],
    /// Confidence exp(-loss) in (0, 1].
    score: f64,
    /// The search's loss (lower is better).
    loss: f32,
    /// Seconds of the whole estimate.
    time: f64,
}

/// Runs the estimate and writes POSE.json and its overlay.
pub fn run(args: EstimateArgs) -> anyhow::Result<()> {
    // The outputs first: a bad --out fails now, not after the search.
    let overlay = args.out.with_extension("png");
    for path in [&args.out, &overlay] {
        prepare_file(path).with_context(|| format!("--out {}", args.out.display()))?;
    }
    args.config.as_deref().map_or(Ok(()), super::scale::check)?;
    let config = args.config.as_deref().map_or(Ok(PoseConfig::default()), PoseConfig::load)?;
    let object = LatentObject::load(&args.object)?;
    let files = QueryFiles { color: args.color, depth: args.depth, mask: args.mask, camera: args.camera };
    let view = load_query(&files)?;
    let device = Device::flex();
    let loaded = args.model.load(&device)?;
    let renderer = NetworkRenderer::new(loaded.model, &loaded.config, &object, &device)
        .with_context(|| format!("{} does not fit {}", args.object.display(), loaded.weights.display()))?;
    let query = to_query(&view, object.object_scale);
    let found = estimate(&renderer, &object, &query, &config).context("searching the pose")?;
    let pose = unscaled(&found.pose, object.object_scale);
    let t = pose.translation;
    let out = PoseJson {
        r: pose.rotation_rows(),
        t: t.to_array(),
        score: found.score(),
        loss: found.loss,
        time: found.seconds,
    };
    latentfusion_core::fsutil::write_atomic(&args.out, serde_json::to_string_pretty(&out)?.as_bytes())
        .with_context(|| format!("writing {}", args.out.display()))?;
    save_png(&overlay, &draw_outline(&view.color, &query.intrinsics, &renderer, &found.pose))?;
    println!(
        "t = [{:.4}, {:.4}, {:.4}], score {:.4}, {:.2} s -> {}, {}",
        t.x,
        t.y,
        t.z,
        found.score(),
        found.seconds,
        args.out.display(),
        overlay.display()
    );
    Ok(())
}
