//! `latentfusion novel-view`: what a registered object has become, seen from any camera: the
//! network's depth there and the reference views' colour reprojected onto it (docs/pose.md). The
//! output folder is one view in the shards' per-view format (camera.json, color.png, 16-bit
//! depth.png, mask.png: 255 where a reference view gave the colour), plus side_by_side.png: the
//! view's zoom crop next to the nearest reference view's.

use std::path::PathBuf;

use anyhow::Context;
use burn::tensor::Device;
use clap::Args;
use latentfusion_core::fsutil::{create_dir_all, write_atomic};
use latentfusion_core::shard::{ViewPart, encode_view};
use latentfusion_core::{Camera, Rigid, View};
use latentfusion_pose::config::PoseConfig;
use latentfusion_pose::evaluate::save_png;
use latentfusion_pose::ibr::novel::novel_view;
use latentfusion_pose::latent::{LatentObject, NetworkRenderer};

use super::model::ModelArgs;

/// Renders a latent object at one camera.
#[derive(Args, Debug)]
pub struct NovelViewArgs {
    /// Latent object written by `latentfusion register`.
    #[arg(long)]
    object: PathBuf,
    /// Camera JSON: K, width, height and the object-to-camera R, t in the reference views' units.
    #[arg(long)]
    camera: PathBuf,
    /// Output folder: camera.json, color.png, depth.png, mask.png, side_by_side.png.
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    model: ModelArgs,
}

/// Renders, reprojects and writes the view.
pub fn run(args: NovelViewArgs) -> anyhow::Result<()> {
    create_dir_all(&args.out).with_context(|| format!("--out {}", args.out.display()))?;
    let object = LatentObject::load(&args.object)?;
    let camera = Camera { viewport: None, ..Camera::load(&args.camera)? };
    let pose = camera.camera_from_object;
    if pose.translation.z <= 0.0 {
        anyhow::bail!(
            "{}: field `t`: the object's centre must be in front of the camera (t_z > 0)",
            args.camera.display()
        );
    }
    let device = Device::flex();
    let loaded = args.model.load(&device)?;
    let renderer = NetworkRenderer::new(loaded.model, &loaded.config, &object, &device)
        .with_context(|| format!("{} does not fit {}", args.object.display(), loaded.weights.display()))?;
    let scale = object.object_scale;
    let scaled = Rigid { translation: pose.translation * scale, ..pose };
    let ibr = PoseConfig::default().ibr;
    let found = novel_view(&renderer, &object.views, &Camera::new(camera.intrinsics, scaled), &ibr);
    let mut depth = found.depth.clone();
    depth.pixels_mut().for_each(|p| p.0[0] /= scale);
    let mask = image::GrayImage::from_fn(depth.width(), depth.height(), |x, y| {
        image::Luma([if found.valid.get_pixel(x, y).0[0] == 255 { 255 } else { 0 }])
    });
    let view = View { color: found.color.clone(), depth, mask, camera: Camera::new(camera.intrinsics, pose) };
    let encoded = encode_view(&view, None)?;
    for (name, part) in [
        ("camera.json", ViewPart::Camera),
        ("color.png", ViewPart::Color),
        ("depth.png", ViewPart::Depth),
        ("mask.png", ViewPart::Mask),
    ] {
        let path = args.out.join(name);
        write_atomic(&path, encoded.bytes(part)).with_context(|| format!("writing {}", path.display()))?;
    }
    save_png(&args.out.join("side_by_side.png"), &found.side_by_side(&object.views, 2))?;
    let nearest = object.references[found.nearest].view;
    println!(
        "{}: {:.1} % of the rendered object coloured from the references (nearest: reference view {nearest}) -> {}",
        args.object.display(),
        100.0 * found.coverage(),
        args.out.display()
    );
    Ok(())
}
