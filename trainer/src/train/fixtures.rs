//! Test fixtures: tiny crop-mode shards of analytic ellipsoids (one ray–ellipsoid intersection per
//! pixel, Lambert shading), rendered with the zoom the model expects, so the loader resamples
//! nothing.

use std::path::Path;

use glam::{Vec2, Vec3};
use image::{GrayImage, ImageBuffer, Luma, Rgb, RgbImage};
use latentfusion_core::rotation::random_rotation;
use latentfusion_core::shard::{ObjectJson, ShardWriter, encode_view};
use latentfusion_core::view::View;
use latentfusion_core::{Camera, Intrinsics, Rigid, Viewport, seed};
use rand::Rng;
use serde_json::json;

use crate::config::LatentFusionConfig;

/// Full-frame camera of the fixtures.
const FULL: Intrinsics = Intrinsics::ORIGINAL;

/// Depth z of the first hit of the camera ray `d` (z = 1) with the ellipsoid of semi-axes `axes`
/// centred at the object origin, and the camera-frame normal there.
fn hit(pose: &Rigid, axes: Vec3, d: Vec3) -> Option<(f32, Vec3)> {
    let inv = pose.inverse();
    let (o, dir) = (inv.point(Vec3::ZERO) / axes, inv.vector(d) / axes);
    let (a, b, c) = (dir.dot(dir), o.dot(dir), o.dot(o) - 1.0);
    let disc = b * b - a * c;
    let s = (-b - disc.max(0.0).sqrt()) / a;
    (disc > 0.0 && s > 0.0).then(|| {
        let n = pose.vector(((o + dir * s) / axes).normalize());
        (s, n)
    })
}

/// A crop-mode view of the ellipsoid `axes` seen from `pose`, `size`² pixels.
fn render(pose: Rigid, axes: Vec3, tint: [f32; 3], size: u32, dist: f32) -> View {
    let viewport = Viewport::zoom(&FULL, pose.translation, size, dist);
    let k = FULL.crop(&viewport, size);
    let hits: Vec<Option<(f32, Vec3)>> = (0..size * size)
        .map(|i| hit(&pose, axes, k.ray_direction(Vec2::new((i % size) as f32 + 0.5, (i / size) as f32 + 0.5))))
        .collect();
    let at = |x: u32, y: u32| hits[(y * size + x) as usize];
    let light = Vec3::new(-0.4, -0.6, -0.7).normalize();
    View {
        color: RgbImage::from_fn(size, size, |x, y| {
            let shade = at(x, y).map_or(0.0, |(_, n)| 0.2 + 0.8 * n.dot(light).max(0.0));
            Rgb(tint.map(|c| (255.0 * c * shade) as u8))
        }),
        depth: ImageBuffer::from_fn(size, size, |x, y| Luma([at(x, y).map_or(0.0, |(z, _)| z)])),
        mask: GrayImage::from_fn(size, size, |x, y| Luma([if at(x, y).is_some() { 255 } else { 0 }])),
        camera: Camera { intrinsics: k, camera_from_object: pose, viewport: Some(viewport) },
    }
}

/// Writes `shards` shards of `objects` ellipsoids with `views` random views each into `dir`, at the
/// crop size and zoom of `model`.
pub fn write_ellipsoids(dir: &Path, model: &LatentFusionConfig, shards: usize, objects: usize, views: usize) {
    let (size, dist) = (model.image_size as u32, model.camera_dist as f32);
    for s in 0..shards {
        let mut writer = ShardWriter::create(dir, s, json!({"fixture": "ellipsoids"})).expect("shard");
        for o in 0..objects {
            let mut rng = seed::rng(17, &[s as u64, o as u64]);
            let axes = Vec3::new(rng.random_range(0.2..0.5), rng.random_range(0.15..0.4), rng.random_range(0.1..0.3));
            let tint = [rng.random_range(0.3..1.0), rng.random_range(0.3..1.0), rng.random_range(0.3..1.0)];
            let encoded: Vec<_> = (0..views)
                .map(|_| {
                    let t =
                        Vec3::new(rng.random_range(-0.1..0.1), rng.random_range(-0.1..0.1), rng.random_range(1.8..2.4));
                    let pose = Rigid::from_quat(random_rotation(&mut rng), t);
                    encode_view(&render(pose, axes, tint, size, dist), Some(&FULL)).expect("encodes")
                })
                .collect();
            let key = format!("e{s}o{o}");
            writer.add_object(&key, &ObjectJson::new(&key, 2.0 * axes.max_element()), &encoded).expect("adds");
        }
        writer.finish().expect("finishes");
    }
}
