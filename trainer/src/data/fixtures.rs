//! Test fixtures: tiny synthetic shards of flat squares at the object-centre depth, as full-frame
//! views and as crop-mode renderings of the same cameras.

use std::path::Path;

use glam::{Quat, Vec2, Vec3};
use image::{GrayImage, ImageBuffer, Luma, Rgb, RgbImage};
use latentfusion_core::shard::{ObjectJson, ShardWriter, encode_view};
use latentfusion_core::view::View;
use latentfusion_core::{Camera, Intrinsics, Rigid, Viewport};
use serde_json::json;

/// The fixtures' full-frame camera.
pub const FULL: Intrinsics = Intrinsics { fx: 60.0, fy: 62.0, cx: 31.3, cy: 23.8, width: 64, height: 48 };
/// Crop size and zoom distance the fixtures are made for (the crop stays inside the frame).
pub const SIZE: u32 = 16;
/// Zoom distance: a 40-pixel box at t_z = 2.
pub const DIST: f32 = 5.0;

/// Pose of view `v`: a rotation that varies with v, the origin near the optical axis at z ∈ [2, 2.8].
pub fn pose(v: usize) -> Rigid {
    let q = Quat::from_axis_angle(Vec3::new(1.0, 2.0, 0.5).normalize(), 0.7 * v as f32);
    Rigid::from_quat(q, Vec3::new(0.02 * v as f32 - 0.04, 0.01, 2.0 + 0.1 * (v % 9) as f32))
}

/// Whether full-frame position `p` lies on the square [20, 44) × [12, 36).
fn on_square(p: Vec2) -> bool {
    (20.0..44.0).contains(&p.x) && (12.0..36.0).contains(&p.y)
}

/// Colour at full-frame position `p`, linear in p (integral at pixel centres).
fn color_at(p: Vec2) -> Rgb<u8> {
    Rgb([(3.0 * (p.x - 0.5) + 20.0).round() as u8, (4.0 * (p.y - 0.5) + 10.0).round() as u8, 128])
}

/// A view whose pixel (x, y) shows full-frame position `at(x, y)`.
fn render(camera: Camera, at: impl Fn(u32, u32) -> Vec2) -> View {
    let (w, h, t_z) = (camera.intrinsics.width, camera.intrinsics.height, camera.camera_from_object.translation.z);
    View {
        color: RgbImage::from_fn(w, h, |x, y| color_at(at(x, y))),
        depth: ImageBuffer::from_fn(w, h, |x, y| Luma([if on_square(at(x, y)) { t_z } else { 0.0 }])),
        mask: GrayImage::from_fn(w, h, |x, y| Luma([if on_square(at(x, y)) { 255 } else { 0 }])),
        camera,
    }
}

/// The full-frame view of `pose`.
pub fn full_view(pose: Rigid) -> View {
    render(Camera::new(FULL, pose), |x, y| Vec2::new(x as f32 + 0.5, y as f32 + 0.5))
}

/// The crop-mode rendering of the same camera: the zoom viewport drawn directly at `size`².
pub fn crop_view(pose: Rigid, size: u32, dist: f32) -> View {
    let viewport = Viewport::zoom(&FULL, pose.translation, size, dist);
    let k = FULL.crop(&viewport, size);
    let camera = Camera { intrinsics: k, camera_from_object: pose, viewport: Some(viewport) };
    render(camera, |u, v| FULL.project(k.ray_direction(Vec2::new(u as f32 + 0.5, v as f32 + 0.5))))
}

/// Writes shard `index` of `dir` with these objects (key, views, full-frame K of crop-mode views).
pub fn write_shard(dir: &Path, index: usize, objects: &[(String, Vec<View>, Option<Intrinsics>)]) {
    let mut writer = ShardWriter::create(dir, index, json!({"test": true})).unwrap();
    for (key, views, full) in objects {
        let encoded: Vec<_> = views.iter().map(|v| encode_view(v, full.as_ref()).unwrap()).collect();
        writer.add_object(key, &ObjectJson::new(key, 1.0), &encoded).unwrap();
    }
    writer.finish().unwrap();
}

/// `shards` shards of `objects` full-frame objects each, `views` views per object, keys `s{n}o{j}`.
pub fn write_dataset(dir: &Path, shards: usize, objects: usize, views: usize) {
    for n in 0..shards {
        let objs: Vec<_> = (0..objects)
            .map(|j| (format!("s{n}o{j}"), (0..views).map(|v| full_view(pose(v + j))).collect(), None))
            .collect();
        write_shard(dir, n, &objs);
    }
}
