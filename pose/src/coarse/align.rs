//! Translation alignment (this port; not in the original): every render in the scoring frame also
//! tells where its translation should move, so that the search spends its draws on rotation. The
//! silhouette's centroid moves onto the query's (x, y) and its depth onto the query's depth by the
//! median offset over the overlap (z). The original's depth loss is dominated by silhouette pixels
//! (each costs its whole depth), so a few centimetres of z barely change it.

use glam::{Vec2, Vec3};
use latentfusion_core::Rigid;

use super::init::lower_median;
use crate::frame::{FramePrediction, ScoringFrame, values};

/// The mask probability above which a pixel counts as on the render's silhouette.
const ON_MASK: f32 = 0.5;

/// The query's side of the alignment: its silhouette's centroid and its depth per frame pixel.
#[derive(Clone, Debug)]
pub struct AlignTarget {
    /// Centroid of the query mask in full-frame pixels (None when the mask misses the frame).
    centroid: Option<Vec2>,
    /// Query z-depth where the pixel is on the query mask with a depth, else None.
    depth: Vec<Option<f32>>,
}

impl AlignTarget {
    /// The query's centroid and depths in `frame`.
    pub fn new(frame: &ScoringFrame) -> AlignTarget {
        let (mask, depth) = (frame.mask_values(), frame.depth_values());
        let depth = (0..mask.len()).map(|i| (mask[i] > ON_MASK && depth[i] > 0.0).then_some(depth[i])).collect();
        AlignTarget { centroid: centroid(frame, mask), depth }
    }

    /// For each pose of `poses` rendered as `pred`, the translation that aligns its render with the
    /// query: the centroid shift back-projected at the shifted depth. A render with no silhouette (or a
    /// query without one in the frame) keeps its translation, one without overlap its z.
    pub fn translations(&self, frame: &ScoringFrame, poses: &[Rigid], pred: &FramePrediction) -> Vec<Vec3> {
        let area = frame.size * frame.size;
        let (mask, depth) = (values(pred.mask.clone()), values(pred.depth.clone()));
        poses
            .iter()
            .enumerate()
            .map(|(b, pose)| {
                let (m, d) = (&mask[b * area..(b + 1) * area], &depth[b * area..(b + 1) * area]);
                self.translation(frame, pose.translation, m, d)
            })
            .collect()
    }

    /// The aligned translation of one render: mask probabilities `m` and D̂·M̂ values `d`.
    fn translation(&self, frame: &ScoringFrame, t: Vec3, m: &[f32], d: &[f32]) -> Vec3 {
        let (Some(target), Some(render)) = (self.centroid, centroid(frame, m)) else { return t };
        let offsets: Vec<f32> =
            (0..m.len()).filter(|&i| m[i] > ON_MASK).filter_map(|i| self.depth[i].map(|z| z - d[i] / m[i])).collect();
        let z = t.z + lower_median(offsets).unwrap_or(0.0);
        let k = &frame.intrinsics;
        let aligned = k.unproject(k.project(t) + target - render, z);
        if aligned.is_finite() && aligned.z > 0.0 { aligned } else { t }
    }
}

/// The centroid in full-frame pixels of the frame pixels whose `mask` exceeds [`ON_MASK`] (a hard
/// silhouette: a network's soft background would pull a weighted centroid to the frame's centre).
fn centroid(frame: &ScoringFrame, mask: &[f32]) -> Option<Vec2> {
    let step = frame.viewport.width() / frame.size as f32;
    let (mut sum, mut count) = (Vec2::ZERO, 0usize);
    for (i, _) in mask.iter().enumerate().filter(|(_, m)| **m > ON_MASK) {
        let (x, y) = ((i % frame.size) as f32 + 0.5, (i / frame.size) as f32 + 0.5);
        sum += Vec2::new(frame.viewport.x0 + x * step, frame.viewport.y0 + y * step);
        count += 1;
    }
    (count > 0).then(|| sum / count as f32)
}

#[cfg(test)]
mod tests {
    use burn::tensor::{Device, Tensor, TensorData};
    use image::{GrayImage, Luma, RgbImage};
    use latentfusion_core::Intrinsics;
    use latentfusion_core::view::DepthImage;

    use super::*;
    use crate::query::Query;
    use crate::renderer::Rendered;

    const SIDE: u32 = 64;

    /// A 10 × 10 px square at x, y ∈ [x0, x0 + 10) × [y0, y0 + 10) with depth `z`, as (mask, depth).
    fn square(x0: u32, y0: u32, z: f32) -> (Vec<f32>, Vec<f32>) {
        let on = |i: u32| (x0..x0 + 10).contains(&(i % SIDE)) && (y0..y0 + 10).contains(&(i / SIDE));
        (0..SIDE * SIDE).map(|i| if on(i) { (1.0, z) } else { (0.0, 0.0) }).unzip()
    }

    /// A frame that is the whole 64 × 64 query image (frame pixel = image pixel).
    fn frame() -> ScoringFrame {
        let k = Intrinsics { fx: 100.0, fy: 100.0, cx: 32.0, cy: 32.0, width: SIDE, height: SIDE };
        let (mask, depth) = square(20, 20, 2.0);
        let query = Query {
            intrinsics: k,
            color: RgbImage::new(SIDE, SIDE),
            depth: DepthImage::from_raw(SIDE, SIDE, depth).expect("one depth per pixel"),
            mask: GrayImage::from_fn(SIDE, SIDE, |x, y| {
                Luma([if mask[(y * SIDE + x) as usize] > 0.0 { 255 } else { 0 }])
            }),
        };
        // The zoom box of 64 px at camera_dist 2 spans 64 · 2 / z = 64 px at z = 2, centred at (32, 32).
        ScoringFrame::new(&query, Vec3::new(0.0, 0.0, 2.0), (64, 2.0), SIDE as usize, 1.0)
    }

    fn prediction(mask: Vec<f32>, depth: Vec<f32>) -> FramePrediction {
        let device = Device::flex();
        let image = |v: Vec<f32>| Tensor::<4>::from_data(TensorData::new(v, [1, 1, 64, 64]), &device);
        let d_m: Vec<f32> = mask.iter().zip(&depth).map(|(m, d)| m * d).collect();
        let rendered = Rendered { depth: image(vec![0.0; 4096]), mask_logits: image(vec![0.0; 4096]) };
        FramePrediction { depth: image(d_m), mask: image(mask), rendered }
    }

    #[test]
    fn moves_the_centroid_and_the_depth_onto_the_query() {
        let frame = frame();
        let align = AlignTarget::new(&frame);
        // The render sits 4 px right, 2 px down and 0.1 nearer; the query's square spans x, y ∈ [20, 30).
        let (mask, depth) = square(24, 22, 1.9);
        let pose = Rigid::from_quat(glam::Quat::IDENTITY, Vec3::new(0.05, -0.02, 1.9));
        let t = align.translations(&frame, &[pose], &prediction(mask, depth))[0];
        // project(t) = (32 + 100 · 0.05 / 1.9, 32 − 100 · 0.02 / 1.9); shifted by (−4, −2) px; z = 2.0.
        let k = frame.intrinsics;
        let moved = k.project(pose.translation) - Vec2::new(4.0, 2.0);
        let want = k.unproject(moved, 2.0);
        assert!((t - want).length() < 1e-4, "{t} vs {want}");
        // A render without a silhouette keeps its translation.
        let empty = align.translations(&frame, &[pose], &prediction(vec![0.0; 4096], vec![0.0; 4096]))[0];
        assert_eq!(empty, pose.translation);
    }

    #[test]
    fn depth_offset_is_the_median_over_the_overlap() {
        let frame = frame();
        let align = AlignTarget::new(&frame);
        // Same place as the query; 60 of the 100 pixels 0.2 too near, 40 (a far outlier band) 1.0 too far.
        let (mask, mut depth) = square(20, 20, 1.8);
        depth.iter_mut().enumerate().filter(|(i, d)| **d > 0.0 && (i / 64) >= 26).for_each(|(_, d)| *d = 3.0);
        let pose = Rigid::from_quat(glam::Quat::IDENTITY, Vec3::new(0.0, 0.0, 1.8));
        let t = align.translations(&frame, &[pose], &prediction(mask, depth))[0];
        assert!((t.z - 2.0).abs() < 1e-5, "{t}");
    }
}
