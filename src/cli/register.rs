//! `latentfusion register`: encodes an object's reference views into a latent object file once, so
//! that `estimate` can search poses of it many times.

use std::path::{Path, PathBuf};

use anyhow::Context;
use burn::tensor::Device;
use clap::Args;
use latentfusion_core::fsutil::prepare_file;
use latentfusion_pose::coarse::bank::DEFAULT_VIEWS;
use latentfusion_pose::latent::{LatentObject, NetworkRenderer};
use latentfusion_pose::readers::{PoseDataset, Role, ShardDataset};

use super::model::ModelArgs;

/// Reference views come from shards (full-frame or crop-mode) in object units.
#[derive(Args, Debug)]
pub struct RegisterArgs {
    /// A shard-NNNNNN.tar file or a folder of them.
    #[arg(long)]
    views: PathBuf,
    /// The object's key in the shards.
    #[arg(long)]
    object: String,
    /// The latent object file to write.
    #[arg(long)]
    out: PathBuf,
    /// Reference views, farthest-point sampled from view 0.
    #[arg(long, default_value_t = 8)]
    ref_views: usize,
    #[command(flatten)]
    model: ModelArgs,
}

/// Builds and saves the latent object.
pub fn run(args: RegisterArgs) -> anyhow::Result<()> {
    prepare_file(&args.out).with_context(|| format!("--out {}", args.out.display()))?;
    let device = Device::flex();
    let loaded = args.model.load(&device)?;
    let dir = if args.views.is_file() { args.views.parent().unwrap_or(Path::new(".")) } else { &args.views };
    let dataset = ShardDataset::open(dir)?;
    let obj_id = dataset
        .object_ids()
        .into_iter()
        .find(|&id| dataset.key(id).is_ok_and(|k| k == args.object))
        .with_context(|| format!("{}: no object with key {:?}", args.views.display(), args.object))?;
    let mut views =
        dataset.frames(obj_id, Role::Reference)?.iter().map(|f| dataset.load(f)).collect::<Result<Vec<_>, _>>()?;
    // A crop-mode view is the pinhole image of its own camera, whose K is the crop's (docs/shards.md):
    // encoded as such a full frame, it is zoomed like one (its viewport would need the full frame's K).
    views.iter_mut().for_each(|v| v.camera.viewport = None);
    let mut latent = LatentObject::build(&loaded.model, &loaded.config, &views, args.ref_views, 1.0, &device)
        .with_context(|| format!("encoding {:?}", args.object))?;
    // The coarse search's template bank, rendered once here instead of for every query.
    let renderer = NetworkRenderer::new(loaded.model, &loaded.config, &latent, &device)?;
    latent.render_bank(&renderer, DEFAULT_VIEWS);
    latent.save(&args.out)?;
    println!(
        "{}: {} of {} views encoded with {}, {DEFAULT_VIEWS} templates -> {}",
        args.object,
        latent.references.len(),
        views.len(),
        loaded.weights.display(),
        args.out.display()
    );
    Ok(())
}
