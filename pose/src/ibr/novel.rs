//! A novel view of a latent object (what `latentfusion novel-view` writes): the network's depth and
//! mask rendered at a camera, and the reference views' colour reprojected onto that depth
//! ([`super::reproject`]), over the camera's full frame.

use burn::tensor::Device;
use burn::tensor::activation::sigmoid;
use glam::Vec2;
use image::{GenericImage, GrayImage, Luma, Rgb, RgbImage};
use latentfusion_core::view::DepthImage;
use latentfusion_core::{Camera, Viewport};
use latentfusion_trainer::data::{DEPTH_EPS, DEPTH_RADIUS};

use super::{IbrSettings, ReferenceView, footprint_mean, nearest_views, reproject};
use crate::frame::{PoseBatch, values, zoomed_cameras};
use crate::renderer::PoseRenderer;

/// Mask probability above which a full-frame pixel is on the rendered object.
const ON_MASK: f32 = 0.5;
/// [`NovelView::valid`] where the object is rendered but no reference view sees the point.
pub const UNSEEN: u8 = 128;

/// A rendered and reprojected view at a camera's full frame.
#[derive(Clone, Debug)]
pub struct NovelView {
    /// Reprojected sRGB colour, black where no reference view sees the point or off the object.
    pub color: RgbImage,
    /// Rendered z-depth in object units, 0 off the rendered mask.
    pub depth: DepthImage,
    /// 255 where the colour is reprojected, [`UNSEEN`] on the rendered object where it is not, 0 off it.
    pub valid: GrayImage,
    /// Index of the reference view nearest in viewing direction.
    pub nearest: usize,
    /// The renderer's zoom crop at this camera (full-frame pixels).
    pub viewport: Viewport,
}

impl NovelView {
    /// The fraction of the rendered object's pixels that took a reference colour.
    pub fn coverage(&self) -> f32 {
        let on = self.valid.pixels().filter(|p| p.0[0] > 0).count();
        let seen = self.valid.pixels().filter(|p| p.0[0] == 255).count();
        if on == 0 { 0.0 } else { seen as f32 / on as f32 }
    }

    /// The view's zoom crop next to the nearest reference view's, both at the references' side and
    /// magnified `zoom` times.
    pub fn side_by_side(&self, views: &[ReferenceView], zoom: u32) -> RgbImage {
        let reference = &views[self.nearest].color;
        let s = reference.width();
        let step = self.viewport.width() / s as f32;
        let seen = GrayImage::from_fn(self.valid.width(), self.valid.height(), |x, y| {
            Luma([if self.valid.get_pixel(x, y).0[0] == 255 { 255 } else { 0 }])
        });
        let crop = RgbImage::from_fn(s, s, |i, j| {
            let lo = Vec2::new(self.viewport.x0 + i as f32 * step, self.viewport.y0 + j as f32 * step);
            footprint_mean(&self.color, &seen, lo, step).unwrap_or(Rgb([0, 0, 0]))
        });
        let mut out = RgbImage::new(2 * s, s);
        out.copy_from(&crop, 0, 0).expect("fits");
        out.copy_from(reference, s, 0).expect("fits");
        image::imageops::resize(&out, 2 * s * zoom, s * zoom, image::imageops::FilterType::Nearest)
    }
}

/// The novel view of `renderer`'s object at `camera` (full-frame intrinsics, pose in object units),
/// coloured from `views`.
pub fn novel_view(
    renderer: &dyn PoseRenderer,
    views: &[ReferenceView],
    camera: &Camera,
    settings: &IbrSettings,
) -> NovelView {
    let device = Device::flex();
    let pose = camera.camera_from_object;
    let k = camera.intrinsics;
    let cameras = zoomed_cameras(&k, &PoseBatch::from_poses(&[pose], &device), renderer);
    let vp = values(cameras.viewport.clone());
    let viewport = Viewport { x0: vp[0], y0: vp[1], x1: vp[2], y1: vp[3] };
    let rendered = renderer.render(&cameras);
    let prob = values(sigmoid(rendered.mask_logits));
    let z: Vec<f32> =
        values(rendered.depth).iter().map(|d| pose.translation.z + d * (DEPTH_RADIUS + DEPTH_EPS)).collect();
    let weighted: Vec<f32> = z.iter().zip(&prob).map(|(z, p)| z * p).collect();
    let s = renderer.size();
    let (w, h) = (k.width, k.height);
    let mut depth = DepthImage::new(w, h);
    let mut valid = GrayImage::new(w, h);
    let (mut pixels, mut points) = (Vec::new(), Vec::new());
    let object_from_camera = pose.inverse();
    for y in 0..h {
        for x in 0..w {
            let px = Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
            let u = (px - Vec2::new(viewport.x0, viewport.y0)) * (s as f32 / viewport.width());
            let p = bilinear(&prob, s, u);
            if p <= ON_MASK {
                continue;
            }
            let z = bilinear(&weighted, s, u) / p;
            depth.put_pixel(x, y, Luma([z]));
            valid.put_pixel(x, y, Luma([UNSEEN]));
            pixels.push((x, y));
            points.push(object_from_camera.point(k.unproject(px, z)));
        }
    }
    let eye = object_from_camera.translation;
    let mut color = RgbImage::new(w, h);
    for (&(x, y), c) in pixels.iter().zip(reproject(views, &points, eye, settings)) {
        if let Some(c) = c {
            color.put_pixel(x, y, Rgb(c.to_array().map(|v| (255.0 * v).round().clamp(0.0, 255.0) as u8)));
            valid.put_pixel(x, y, Luma([255]));
        }
    }
    let nearest = nearest_views(views, eye, 1).first().map_or(0, |n| n.0);
    NovelView { color, depth, valid, nearest, viewport }
}

/// Bilinear sample of an `s`² plane at crop position `u` (pixel centres at i + ½), zero outside.
fn bilinear(plane: &[f32], s: usize, u: Vec2) -> f32 {
    let q = u - Vec2::splat(0.5);
    let (x0, y0) = (q.x.floor(), q.y.floor());
    let (fx, fy) = (q.x - x0, q.y - y0);
    let at = |x: f32, y: f32| {
        let inside = x >= 0.0 && y >= 0.0 && (x as usize) < s && (y as usize) < s;
        if inside { plane[y as usize * s + x as usize] } else { 0.0 }
    };
    (1.0 - fy) * ((1.0 - fx) * at(x0, y0) + fx * at(x0 + 1.0, y0))
        + fy * ((1.0 - fx) * at(x0, y0 + 1.0) + fx * at(x0 + 1.0, y0 + 1.0))
}
