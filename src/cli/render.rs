//! `latentfusion render`: one mesh as it is (its own units, unless --normalize) with a given camera.

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::Args;
use latentfusion_core::fsutil::write_atomic;
use latentfusion_core::shard::{ViewPart, encode_view};
use latentfusion_core::{Camera, View, seed};
use latentfusion_generator::config::GenerateConfig;
use latentfusion_generator::mesh::load_mesh;
use latentfusion_generator::render::{Material, Object, RenderSettings, render};
use latentfusion_generator::scene::sample_lights;

#[derive(Args, Debug)]
pub struct RenderArgs {
    /// Mesh file (.obj, .gltf, .glb, .off, .ply, .stl).
    #[arg(long)]
    mesh: PathBuf,
    /// Camera JSON: {"width", "height", "K", "R", "t"} with R, t mapping object to camera (OpenCV axes).
    #[arg(long)]
    camera: PathBuf,
    /// Output folder: color.png, mask.png, depth.png (16-bit), depth.npy (float32 z), camera.json.
    #[arg(long)]
    out: PathBuf,
    /// Recentre on the bounding-box centre and scale to unit diameter first.
    #[arg(long)]
    normalize: bool,
    /// Number of random point lights around the object (distances scale with its diameter).
    #[arg(long, default_value_t = 3)]
    lights: u32,
    /// Colour samples per pixel.
    #[arg(long, default_value_t = 4)]
    spp: u32,
    /// Indirect bounces.
    #[arg(long, default_value_t = 0)]
    bounces: u32,
    /// Seed of the lights and samples.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

/// Renders and writes the outputs.
pub fn run(args: RenderArgs) -> anyhow::Result<()> {
    let camera = Camera::load(&args.camera)?;
    let mut mesh = load_mesh(&args.mesh)?;
    if args.normalize {
        mesh.normalize(1.0);
    }
    let diameter = mesh.diameter();
    let center = camera.camera_from_object.point(mesh.bounds().center());
    let materials = mesh.materials.iter().map(Material::from_source).collect();
    let object = Object::new(mesh, materials);
    // The generator's light ranges, scaled from a unit-diameter object to this one.
    let defaults = GenerateConfig::default();
    let cfg = GenerateConfig {
        lights: [args.lights; 2],
        light_distance: defaults.light_distance.map(|d| d * diameter),
        light_intensity: defaults.light_intensity.map(|i| i * diameter * diameter),
        ..defaults
    };
    let lights = sample_lights(&cfg, center, &mut seed::rng(args.seed, &[]));
    let settings = RenderSettings { spp: args.spp.max(1), bounces: args.bounces, shadows: true };
    let view = render(&object, &camera, &lights, &settings, seed::derive(args.seed, &[1]));
    if view.mask_area() == 0 {
        anyhow::bail!(
            "{}: the mesh covers no pixel of the {}x{} image (is it in front of the camera?); nothing written",
            args.mesh.display(),
            view.mask.width(),
            view.mask.height()
        );
    }
    write_outputs(&view, &args.out).with_context(|| format!("writing {}", args.out.display()))?;
    println!(
        "{}: {} pixels of {} covered; depth {:.4} to {:.4}",
        args.out.display(),
        view.mask_area(),
        view.mask.len(),
        min_depth(&view),
        view.max_depth()
    );
    Ok(())
}

fn min_depth(view: &View) -> f32 {
    view.depth.pixels().map(|p| p.0[0]).filter(|&z| z > 0.0).fold(f32::INFINITY, f32::min)
}

fn write_outputs(view: &View, out: &Path) -> anyhow::Result<()> {
    let encoded = encode_view(view, None)?;
    for (name, part) in [
        ("camera.json", ViewPart::Camera),
        ("color.png", ViewPart::Color),
        ("depth.png", ViewPart::Depth),
        ("mask.png", ViewPart::Mask),
    ] {
        write_atomic(&out.join(name), encoded.bytes(part))?;
    }
    write_atomic(&out.join("depth.npy"), &npy_f32(view.depth.as_raw(), view.depth.height(), view.depth.width()))?;
    Ok(())
}

/// A little-endian float32 .npy (format 1.0) of shape (rows, cols).
fn npy_f32(data: &[f32], rows: u32, cols: u32) -> Vec<u8> {
    let mut header = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': ({rows}, {cols}), }}");
    // Magic (6) + version (2) + length (2) + header + '\n' is a multiple of 64.
    let pad = 64 - (10 + header.len() + 1) % 64;
    header.extend(std::iter::repeat_n(' ', pad % 64));
    header.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend((header.len() as u16).to_le_bytes());
    out.extend(header.as_bytes());
    out.extend(data.iter().flat_map(|v| v.to_le_bytes()));
    out
}

#[cfg(test)]
mod tests {
    #[test]
    fn npy_header_is_aligned_and_sized() {
        let bytes = super::npy_f32(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0], 2, 3);
        let header_len = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
        assert_eq!((10 + header_len) % 64, 0);
        assert_eq!(bytes.len(), 10 + header_len + 24);
        assert_eq!(&bytes[10 + header_len..10 + header_len + 4], &1f32.to_le_bytes());
    }
}
