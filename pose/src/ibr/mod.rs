//! Image-based rendering without the learned blending (paper §3.3 "Image Based Rendering": a pixel of
//! depth z at (u, v) is the object-frame point X = E⁻¹(K⁻¹(u, v, 1)ᵀ z), which lands at x′ᵢ = KᵢWᵢX in
//! reference view i; of the paper's weightings this is the second, by the similarity of the input and
//! query cameras; its blending U-Net is not used). A point takes the colour of the
//! [`IbrSettings::neighbours`] reference views nearest in viewing direction that see it: the reference
//! depth where it lands must agree with the point's own depth in that view within
//! [`IbrSettings::tolerance`] object diameters (the occlusion test), and the views that pass are blended
//! by direction similarity. Points no view passes are invalid. docs/pose.md describes how the pose
//! search uses it ([`term::ColorTerm`]) and `latentfusion novel-view` shows it ([`novel`]).

pub mod novel;
pub mod term;

use glam::{Vec2, Vec3};
use image::{GrayImage, Luma, Rgb, RgbImage};
use latentfusion_core::view::{DepthImage, View};
use latentfusion_core::{Intrinsics, Rigid, Viewport};
use serde::{Deserialize, Serialize};

/// κ of the view weights exp(κ (cos θ − 1)), θ the angle between the query's and the reference's
/// directions from the object centre: 1 for the same direction, 0.34 at 30°, 0.02 at 60°.
const SHARPNESS: f32 = 8.0;

/// How reference colour is carried to a new view.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct IbrSettings {
    /// Reference views blended per point: the K nearest in viewing direction.
    pub neighbours: usize,
    /// The occlusion test's tolerance on depth, in object diameters (object units).
    pub tolerance: f32,
}

impl Default for IbrSettings {
    fn default() -> Self {
        IbrSettings { neighbours: 3, tolerance: 0.03 }
    }
}

impl IbrSettings {
    /// Checks the values serde cannot.
    pub fn validate(&self) -> Result<(), String> {
        if self.neighbours == 0 {
            return Err("ibr.neighbours: at least 1".into());
        }
        if !(self.tolerance.is_finite() && self.tolerance > 0.0) {
            return Err("ibr.tolerance: must be positive and finite".into());
        }
        Ok(())
    }
}

/// A reference view as reprojection reads it: the zoom crop at the scoring resolution, its own
/// pinhole camera, in object units.
#[derive(Clone, Debug, PartialEq)]
pub struct ReferenceView {
    /// The crop's pinhole intrinsics (`width` = `height` = its side).
    pub intrinsics: Intrinsics,
    /// Object-to-camera pose, object units.
    pub camera_from_object: Rigid,
    /// sRGB colour, the mean of the full frame's object pixels under each crop pixel.
    pub color: RgbImage,
    /// z-depth in object units at the pixel centre (nearest), 0 where unknown or off the object.
    pub depth: DepthImage,
    /// Object mask at the pixel centre (nearest), 0 or 255.
    pub mask: GrayImage,
}

impl ReferenceView {
    /// The `size`² crop of `view` (full frame, depth in object units, pose in object units) over
    /// `viewport` (full-frame pixels).
    pub fn crop(view: &View, viewport: &Viewport, size: u32) -> ReferenceView {
        let step = viewport.width() / size as f32;
        let (w, h) = view.color.dimensions();
        let centre =
            |i: u32, j: u32| Vec2::new(viewport.x0 + (i as f32 + 0.5) * step, viewport.y0 + (j as f32 + 0.5) * step);
        let pixel = |p: Vec2| {
            let (x, y) = (p.x.floor(), p.y.floor());
            (x >= 0.0 && y >= 0.0 && (x as u32) < w && (y as u32) < h).then_some((x as u32, y as u32))
        };
        let on = |(x, y): (u32, u32)| view.mask.get_pixel(x, y).0[0] > 0;
        let mut mask = GrayImage::new(size, size);
        let mut depth = DepthImage::new(size, size);
        let mut color = RgbImage::new(size, size);
        for j in 0..size {
            for i in 0..size {
                if let Some(p) = pixel(centre(i, j)).filter(|&p| on(p)) {
                    mask.put_pixel(i, j, Luma([255]));
                    depth.put_pixel(i, j, *view.depth.get_pixel(p.0, p.1));
                }
                let lo = Vec2::new(viewport.x0 + i as f32 * step, viewport.y0 + j as f32 * step);
                color.put_pixel(i, j, footprint_mean(&view.color, &view.mask, lo, step).unwrap_or(Rgb([0, 0, 0])));
            }
        }
        let intrinsics = view.camera.intrinsics.crop(viewport, size);
        ReferenceView { intrinsics, camera_from_object: view.camera.camera_from_object, color, depth, mask }
    }

    /// The unit direction from the object's centre to the camera.
    pub fn direction(&self) -> Vec3 {
        self.camera_from_object.inverse().translation.normalize_or_zero()
    }

    /// The colour at crop position `p` (pixels) of a surface point at depth `z` in this view: bilinear
    /// over the neighbouring pixel centres on the mask whose depth is within `tolerance` of `z`; None
    /// when no neighbour passes (occluded, off the object or outside the crop).
    pub fn sample(&self, p: Vec2, z: f32, tolerance: f32) -> Option<Vec3> {
        let q = p - Vec2::splat(0.5);
        let (x0, y0) = (q.x.floor(), q.y.floor());
        let (fx, fy) = (q.x - x0, q.y - y0);
        let (mut sum, mut weight) = (Vec3::ZERO, 0.0);
        for (dx, dy, w) in
            [(0, 0, (1.0 - fx) * (1.0 - fy)), (1, 0, fx * (1.0 - fy)), (0, 1, (1.0 - fx) * fy), (1, 1, fx * fy)]
        {
            let (x, y) = (x0 as i64 + dx, y0 as i64 + dy);
            let size = self.intrinsics.width as i64;
            if x < 0 || y < 0 || x >= size || y >= size || w <= 0.0 {
                continue;
            }
            let (x, y) = (x as u32, y as u32);
            let d = self.depth.get_pixel(x, y).0[0];
            if self.mask.get_pixel(x, y).0[0] > 0 && d > 0.0 && (d - z).abs() < tolerance {
                let c = self.color.get_pixel(x, y).0;
                sum += w * Vec3::new(c[0] as f32, c[1] as f32, c[2] as f32) / 255.0;
                weight += w;
            }
        }
        (weight > 1e-6).then(|| sum / weight)
    }
}

/// The mean colour of the object pixels whose centres lie in the square of side `step` from `lo`
/// (full-frame pixels), or of the pixel under its centre when the square holds no pixel centre.
fn footprint_mean(color: &RgbImage, mask: &GrayImage, lo: Vec2, step: f32) -> Option<Rgb<u8>> {
    let (w, h) = color.dimensions();
    let first = |a: f32| (a - 0.5).ceil().max(0.0) as u32;
    let (x0, y0) = (first(lo.x), first(lo.y));
    let (x1, y1) = (first(lo.x + step).min(w), first(lo.y + step).min(h));
    let (mut sum, mut count) = ([0u32; 3], 0u32);
    for y in y0..y1 {
        for x in x0..x1 {
            if mask.get_pixel(x, y).0[0] > 0 {
                let c = color.get_pixel(x, y).0;
                (0..3).for_each(|k| sum[k] += u32::from(c[k]));
                count += 1;
            }
        }
    }
    if count == 0 {
        let c = lo + Vec2::splat(0.5 * step);
        let (x, y) = (c.x.floor(), c.y.floor());
        let inside = x >= 0.0 && y >= 0.0 && (x as u32) < w && (y as u32) < h;
        return (inside && mask.get_pixel(x as u32, y as u32).0[0] > 0).then(|| *color.get_pixel(x as u32, y as u32));
    }
    Some(Rgb(sum.map(|s| ((s + count / 2) / count) as u8)))
}

/// The `k` reference views nearest to direction `eye` (from the object's centre to the new camera)
/// and their weights exp(κ (cos θ − 1)), nearest first.
pub fn nearest_views(views: &[ReferenceView], eye: Vec3, k: usize) -> Vec<(usize, f32)> {
    let eye = eye.normalize_or_zero();
    let mut cosines: Vec<(usize, f32)> = views.iter().enumerate().map(|(i, v)| (i, v.direction().dot(eye))).collect();
    cosines.sort_by(|a, b| b.1.total_cmp(&a.1));
    cosines.truncate(k);
    cosines.into_iter().map(|(i, c)| (i, (SHARPNESS * (c - 1.0)).exp())).collect()
}

/// The reprojected colour (linear in sRGB values, [0, 1]) of object-frame `points` seen from a camera
/// whose centre is at `eye` (object frame): the blend over the nearest views that pass the occlusion
/// test; None where none does.
pub fn reproject(views: &[ReferenceView], points: &[Vec3], eye: Vec3, settings: &IbrSettings) -> Vec<Option<Vec3>> {
    let nearest = nearest_views(views, eye, settings.neighbours);
    points
        .iter()
        .map(|&point| {
            let (mut sum, mut weight) = (Vec3::ZERO, 0.0);
            for &(i, w) in &nearest {
                let view = &views[i];
                let x = view.camera_from_object.point(point);
                if x.z <= 0.0 {
                    continue;
                }
                if let Some(c) = view.sample(view.intrinsics.project(x), x.z, settings.tolerance) {
                    sum += w * c;
                    weight += w;
                }
            }
            (weight > 0.0).then(|| sum / weight)
        })
        .collect()
}
