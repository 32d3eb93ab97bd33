//! The pose overlay: the outline of the object rendered at the estimated pose, drawn on the query's
//! colour image (what a user looks at first to judge an estimate).

use burn::tensor::Device;
use image::{Rgb, RgbImage};
use latentfusion_core::{Intrinsics, Rigid};

use crate::frame::{PoseBatch, values, zoomed_cameras};
use crate::renderer::PoseRenderer;

/// Outline colour.
const OUTLINE: Rgb<u8> = Rgb([0, 255, 64]);

/// `color` with the outline of `renderer`'s object at `pose` (camera `intrinsics`) drawn over it.
pub fn draw_outline(color: &RgbImage, intrinsics: &Intrinsics, renderer: &dyn PoseRenderer, pose: &Rigid) -> RgbImage {
    let mask = full_frame_mask(color.dimensions(), intrinsics, renderer, pose);
    let (w, h) = color.dimensions();
    let at =
        |x: i64, y: i64| x >= 0 && y >= 0 && x < w as i64 && y < h as i64 && mask[(y as u32 * w + x as u32) as usize];
    let mut out = color.clone();
    for y in 0..h as i64 {
        for x in 0..w as i64 {
            let edge = at(x, y) && [(-1, 0), (1, 0), (0, -1), (0, 1)].iter().any(|&(dx, dy)| !at(x + dx, y + dy));
            if edge {
                for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                    if x + dx < w as i64 && y + dy < h as i64 {
                        out.put_pixel((x + dx) as u32, (y + dy) as u32, OUTLINE);
                    }
                }
            }
        }
    }
    out
}

/// The rendered mask (logit > 0) at full-frame resolution, nearest-neighbour from the zoom crop.
fn full_frame_mask((w, h): (u32, u32), k: &Intrinsics, renderer: &dyn PoseRenderer, pose: &Rigid) -> Vec<bool> {
    let device = Device::flex();
    let cameras = zoomed_cameras(k, &PoseBatch::from_poses(&[*pose], &device), renderer);
    let s = renderer.size();
    let vp = values(cameras.viewport.clone());
    let logits = values(renderer.render(&cameras).mask_logits);
    let (sx, sy) = ((vp[2] - vp[0]) / s as f32, (vp[3] - vp[1]) / s as f32);
    let mut mask = vec![false; (w * h) as usize];
    for y in 0..h {
        for x in 0..w {
            let u = ((x as f32 + 0.5 - vp[0]) / sx).floor();
            let v = ((y as f32 + 0.5 - vp[1]) / sy).floor();
            if u >= 0.0 && v >= 0.0 && (u as usize) < s && (v as usize) < s {
                mask[(y * w + x) as usize] = logits[v as usize * s + u as usize] > 0.0;
            }
        }
    }
    mask
}
