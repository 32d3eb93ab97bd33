//! Test fixtures: a crop-mode shard of analytic spheres (the bounding sphere of diameter d, drawn
//! with [`super::sphere`]) with `diameter` in `object.json`, at the model's crop size and zoom.

use std::path::Path;

use glam::Vec3;
use image::{GrayImage, ImageBuffer, Luma, Rgb, RgbImage};
use latentfusion_core::rotation::random_rotation;
use latentfusion_core::shard::{ObjectJson, ShardWriter, encode_view};
use latentfusion_core::view::View;
use latentfusion_core::{Camera, Intrinsics, Rigid, Viewport, seed};
use rand::Rng;
use serde_json::json;

use super::baselines::{CropCamera, sphere};
use crate::config::LatentFusionConfig;
use crate::data::ViewCamera;

/// Full-frame camera of the fixtures.
const FULL: Intrinsics = Intrinsics::ORIGINAL;

/// Writes shard 0 of `dir`: `objects` spheres (keys `sphere{o}`, diameters in [0.5, 1)) with
/// `views` random views each, crop-mode at the crop size and zoom of `model`.
pub fn write_spheres(dir: &Path, model: &LatentFusionConfig, objects: usize, views: usize) {
    let (size, dist) = (model.image_size as u32, model.camera_dist as f32);
    let mut writer = ShardWriter::create(dir, 0, json!({"fixture": "spheres"})).expect("shard");
    for o in 0..objects {
        let mut rng = seed::rng(23, &[o as u64]);
        let diameter: f32 = rng.random_range(0.5..1.0);
        let encoded: Vec<_> = (0..views)
            .map(|_| {
                let t = Vec3::new(rng.random_range(-0.1..0.1), rng.random_range(-0.1..0.1), rng.random_range(1.8..2.4));
                let pose = Rigid::from_quat(random_rotation(&mut rng), t);
                let viewport = Viewport::zoom(&FULL, t, size, dist);
                let crop = CropCamera::of(&ViewCamera { intrinsics: FULL, camera_from_object: pose, viewport }, size);
                let hit = sphere(&crop, 0.5 * diameter);
                let at = |x: u32, y: u32| (y * size + x) as usize;
                let view = View {
                    color: RgbImage::from_fn(size, size, |x, y| {
                        let i = at(x, y);
                        let shade =
                            if hit.mask[i] { (255.0 * (t.z + 0.5 - hit.depth[i])).clamp(0.0, 255.0) } else { 0.0 };
                        Rgb([shade as u8, 128, 64])
                    }),
                    depth: ImageBuffer::from_fn(size, size, |x, y| Luma([hit.depth[at(x, y)]])),
                    mask: GrayImage::from_fn(size, size, |x, y| Luma([if hit.mask[at(x, y)] { 255 } else { 0 }])),
                    camera: Camera { intrinsics: crop.intrinsics, camera_from_object: pose, viewport: Some(viewport) },
                };
                encode_view(&view, Some(&FULL)).expect("encodes")
            })
            .collect();
        let key = format!("sphere{o}");
        writer.add_object(&key, &ObjectJson::new(&key, diameter), &encoded).expect("adds");
    }
    writer.finish().expect("finishes");
}
