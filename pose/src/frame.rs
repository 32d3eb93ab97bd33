//! The scoring frame: one square window of the query image around the initial translation, in which
//! every candidate's render is compared with the query. The original compares at full image
//! resolution after uncropping (`pose/utils.py`); one fixed window keeps the losses of all candidates
//! comparable at a fraction of the cost, and its pixels cover the object at any plausible pose.

use burn::tensor::activation::sigmoid;
use burn::tensor::{Device, Tensor, TensorData};
use glam::{Mat3, Vec3};
use latentfusion_core::{Intrinsics, Rigid, Viewport};
use latentfusion_trainer::data::{DEPTH_EPS, DEPTH_RADIUS};
use latentfusion_trainer::ops::grid_sample_3d;
use latentfusion_trainer::transform::CameraBatch;

use crate::query::Query;
use crate::renderer::{PoseRenderer, Rendered};

/// The smallest resampled mask weight that depth is divided by (depth is ~0 below it anyway).
const SILHOUETTE_EPS: f32 = 1e-4;

/// B object-to-camera poses as tensors (differentiable where they come from parameters).
#[derive(Clone, Debug)]
pub struct PoseBatch {
    /// `[B, 3, 3]` rotation R.
    pub rotation: Tensor<3>,
    /// `[B, 3]` translation t (t_z is the object-centre depth).
    pub translation: Tensor<2>,
}

impl PoseBatch {
    /// The poses as tensors on `device`.
    pub fn from_poses(poses: &[Rigid], device: &Device) -> PoseBatch {
        let n = poses.len();
        let r: Vec<f32> = poses.iter().flat_map(|p| p.rotation_rows().into_iter().flatten()).collect();
        let t: Vec<f32> = poses.iter().flat_map(|p| p.translation.to_array()).collect();
        PoseBatch {
            rotation: Tensor::from_data(TensorData::new(r, [n, 3, 3]), device),
            translation: Tensor::from_data(TensorData::new(t, [n, 3]), device),
        }
    }

    /// Back to rigid transforms (the rotation is re-orthonormalised through its quaternion).
    pub fn to_poses(&self) -> Vec<Rigid> {
        let r = values(self.rotation.clone());
        let t = values(self.translation.clone());
        (0..t.len() / 3)
            .map(|i| {
                let m = &r[9 * i..9 * i + 9];
                let rows = [[m[0], m[1], m[2]], [m[3], m[4], m[5]], [m[6], m[7], m[8]]];
                let q = glam::Quat::from_mat3(&Mat3::from_cols_array_2d(&rows).transpose()).normalize();
                Rigid::from_quat(q, Vec3::from_slice(&t[3 * i..3 * i + 3]))
            })
            .collect()
    }

    /// Number of poses B.
    pub fn len(&self) -> usize {
        self.translation.dims()[0]
    }

    /// Whether there is no pose.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// The flat f32 values of a tensor.
pub(crate) fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().convert::<f32>().try_into_vec::<f32>().expect("f32 tensor")
}

/// The zoom viewports `[B, 4]` (x0, y0, x1, y1) of translations `[B, 3]`, as
/// [`Viewport::zoom`] computes them, differentiable in t: centre K·t/t_z, side S·d′/t_z.
pub fn zoom_viewports(k: &Intrinsics, translation: Tensor<2>, size: usize, camera_dist: f32) -> Tensor<2> {
    let axis = |i: usize| translation.clone().narrow(1, i, 1); // [B, 1]
    let z = axis(2);
    let cx = axis(0).div(z.clone()).mul_scalar(k.fx).add_scalar(k.cx);
    let cy = axis(1).div(z.clone()).mul_scalar(k.fy).add_scalar(k.cy);
    let half = z.recip().mul_scalar(0.5 * size as f32 * camera_dist);
    Tensor::cat(vec![cx.clone() - half.clone(), cy.clone() - half.clone(), cx + half.clone(), cy + half], 1)
}

/// The cameras of `poses` with full-frame K and the renderer's zoom viewports (recomputed from t).
pub fn zoomed_cameras(k: &Intrinsics, poses: &PoseBatch, renderer: &dyn PoseRenderer) -> CameraBatch {
    let device = poses.translation.device();
    let b = poses.len();
    let viewport = zoom_viewports(k, poses.translation.clone(), renderer.size(), renderer.camera_dist());
    let k: Vec<f32> = (0..b).flat_map(|_| k.k().into_iter().flatten()).collect();
    CameraBatch {
        intrinsics: Tensor::from_data(TensorData::new(k, [b, 3, 3]), &device),
        rotation: poses.rotation.clone(),
        translation: poses.translation.clone(),
        viewport,
    }
}

/// The query's targets in the frame, each `[1, 1, R, R]`.
#[derive(Clone, Debug)]
pub struct FrameTarget {
    /// z-depth in object units (0 where unknown).
    pub depth: Tensor<4>,
    /// Mask in {0, 1}.
    pub mask: Tensor<4>,
    /// 1 where the pixel counts: not (on the mask with unknown depth), as the original drops those.
    pub valid: Tensor<4>,
}

/// B candidates rendered into the frame, each `[B, 1, R, R]`.
#[derive(Clone, Debug)]
pub struct FramePrediction {
    /// Predicted z-depth times the predicted mask probability, D̂·M̂ (0 outside the render's crop); D̂
    /// is resampled weighted by the render's own mask (the original resamples it nearest).
    pub depth: Tensor<4>,
    /// Mask probability M̂ = σ(resampled logits), as the original (0 outside the render's crop).
    pub mask: Tensor<4>,
    /// The renders in their own crops.
    pub rendered: Rendered,
}

/// A square window of the query: `size`² pixels over `viewport` (full-frame pixels).
#[derive(Clone, Debug)]
pub struct ScoringFrame {
    /// Full-frame intrinsics of the query.
    pub intrinsics: Intrinsics,
    /// The window in full-frame pixels.
    pub viewport: Viewport,
    /// Side R in pixels.
    pub size: usize,
    depth: Vec<f32>,
    mask: Vec<f32>,
}

impl ScoringFrame {
    /// The window of side `margin` × the zoom box (`crop` px at zoom `camera_dist`) of an object at
    /// `centre` (camera frame), sampled at `size`² pixel centres (nearest neighbour; outside the image
    /// counts as background, depth 0).
    pub fn new(
        query: &Query,
        centre: Vec3,
        (crop, camera_dist): (usize, f32),
        size: usize,
        margin: f32,
    ) -> ScoringFrame {
        let zoom = Viewport::zoom(&query.intrinsics, centre, crop as u32, camera_dist);
        let (cx, cy) = (0.5 * (zoom.x0 + zoom.x1), 0.5 * (zoom.y0 + zoom.y1));
        let half = 0.5 * margin * zoom.width();
        let viewport = Viewport { x0: cx - half, y0: cy - half, x1: cx + half, y1: cy + half };
        let (w, h) = query.mask.dimensions();
        let step = viewport.width() / size as f32;
        let mut depth = vec![0.0; size * size];
        let mut mask = vec![0.0; size * size];
        for j in 0..size {
            for i in 0..size {
                let x = (viewport.x0 + (i as f32 + 0.5) * step).floor();
                let y = (viewport.y0 + (j as f32 + 0.5) * step).floor();
                if x >= 0.0 && y >= 0.0 && (x as u32) < w && (y as u32) < h {
                    let (x, y) = (x as u32, y as u32);
                    depth[j * size + i] = query.depth_at(x, y);
                    mask[j * size + i] = if query.on_mask(x, y) { 1.0 } else { 0.0 };
                }
            }
        }
        ScoringFrame { intrinsics: query.intrinsics, viewport, size, depth, mask }
    }

    /// The query mask sampled at the frame's pixels, row-major, in {0, 1}.
    pub fn mask_values(&self) -> &[f32] {
        &self.mask
    }

    /// The query z-depth sampled at the frame's pixels, row-major (0 where unknown).
    pub fn depth_values(&self) -> &[f32] {
        &self.depth
    }

    /// The query's targets on `device`.
    pub fn target(&self, device: &Device) -> FrameTarget {
        let r = self.size;
        let image = |v: Vec<f32>| Tensor::<4>::from_data(TensorData::new(v, [1, 1, r, r]), device);
        let valid = self.mask.iter().zip(&self.depth).map(|(&m, &d)| if m > 0.5 && d <= 0.0 { 0.0 } else { 1.0 });
        FrameTarget { depth: image(self.depth.clone()), mask: image(self.mask.clone()), valid: image(valid.collect()) }
    }

    /// Renders `poses` (zoom viewports recomputed from their translations, as the original's coarse
    /// stage does) and resamples depth and mask into the frame, differentiably in the poses.
    pub fn predict(&self, renderer: &dyn PoseRenderer, poses: &PoseBatch) -> FramePrediction {
        let b = poses.len();
        let cameras = zoomed_cameras(&self.intrinsics, poses, renderer);
        let viewport = cameras.viewport.clone();
        let rendered = renderer.render(&cameras);
        let t_z = poses.translation.clone().narrow(1, 2, 1).reshape([b, 1, 1, 1]);
        let z = rendered.depth.clone().mul_scalar(DEPTH_RADIUS + DEPTH_EPS) + t_z;
        let grid = self.crop_grid(viewport); // [B, 1, R, R, 3]
        let inside = grid.clone().detach().narrow(4, 0, 2).abs().lower_equal_elem(1.0).float().min_dim(4); // [B, 1, R, R, 1]
        let inside = inside.reshape([b, 1, self.size, self.size]);
        let uncrop =
            |x: Tensor<4>| grid_sample_3d(x.unsqueeze_dim(2), grid.clone()).reshape([b, 1, self.size, self.size]);
        let mask = sigmoid(uncrop(rendered.mask_logits.clone())) * inside.clone();
        // Depth is resampled over the render's silhouette only (weighted by its mask), so that a frame
        // pixel on an edge does not blend the object's depth with the background's.
        let prob = sigmoid(rendered.mask_logits.clone());
        let depth = uncrop(z * prob.clone()) / uncrop(prob).clamp_min(SILHOUETTE_EPS) * mask.clone();
        FramePrediction { depth, mask, rendered }
    }

    /// Where the frame's pixel centres fall in each crop `[B, 4]`, as `grid_sample_3d` coordinates
    /// (x, y edge-aligned in [−1, 1] over the crop, z = 0 for the single depth slice).
    fn crop_grid(&self, viewport: Tensor<2>) -> Tensor<5> {
        let (b, r) = (viewport.dims()[0], self.size);
        let device = viewport.device();
        let step = self.viewport.width() / r as f32;
        let coords = |lo: f32| (0..r).map(|i| lo + (i as f32 + 0.5) * step).collect::<Vec<f32>>();
        let u = Tensor::<1>::from_floats(coords(self.viewport.x0).as_slice(), &device).reshape([1, 1, r]);
        let v = Tensor::<1>::from_floats(coords(self.viewport.y0).as_slice(), &device).reshape([1, r, 1]);
        let column = |i: usize| viewport.clone().narrow(1, i, 1).reshape([b, 1, 1]);
        let gx = ((u - column(0)) / (column(2) - column(0))).mul_scalar(2.0).sub_scalar(1.0).expand([b, r, r]);
        let gy = ((v - column(1)) / (column(3) - column(1))).mul_scalar(2.0).sub_scalar(1.0).expand([b, r, r]);
        let gz = gx.zeros_like();
        Tensor::stack::<4>(vec![gx, gy, gz], 3).reshape([b, 1, r, r, 3])
    }
}

#[cfg(test)]
mod tests {
    use image::{GrayImage, RgbImage};
    use latentfusion_core::view::DepthImage;

    use super::*;

    /// A renderer whose 16 px crop is the object on its left half (d_n = 0.4, logit +10) and
    /// background on the right (d_n = −1, logit −10), from any pose.
    struct HalfPlane;

    impl PoseRenderer for HalfPlane {
        fn size(&self) -> usize {
            16
        }

        fn camera_dist(&self) -> f32 {
            2.0
        }

        fn render(&self, cameras: &CameraBatch) -> Rendered {
            let device = cameras.translation.device();
            let image = |on: f32, off: f32| {
                let v: Vec<f32> = (0..256).map(|i| if i % 16 < 8 { on } else { off }).collect();
                Tensor::<4>::from_data(TensorData::new(v, [1, 1, 16, 16]), &device)
            };
            Rendered { depth: image(0.4, -1.0), mask_logits: image(10.0, -10.0) }
        }
    }

    #[test]
    fn edge_pixels_keep_the_object_depth() {
        let k = Intrinsics { fx: 100.0, fy: 100.0, cx: 32.0, cy: 32.0, width: 64, height: 64 };
        let (w, h) = (64, 64);
        let query = Query {
            intrinsics: k,
            color: RgbImage::new(w, h),
            depth: DepthImage::new(w, h),
            mask: GrayImage::new(w, h),
        };
        // The crop spans x ∈ [24, 40) at z = 2; a 21 px frame over 1.5 × that has a pixel centre at
        // x = 32.0, half on the object's last column (centre 31.5) and half on the background's first.
        let centre = Vec3::new(0.0, 0.0, 2.0);
        let frame = ScoringFrame::new(&query, centre, (16, 2.0), 21, 1.5);
        let device = Device::flex();
        let pred = frame
            .predict(&HalfPlane, &PoseBatch::from_poses(&[Rigid::from_quat(glam::Quat::IDENTITY, centre)], &device));
        let (depth, mask) = (values(pred.depth), values(pred.mask));
        let object_z = 2.0 + 0.4 * (DEPTH_RADIUS + DEPTH_EPS);
        let edges = mask.iter().filter(|&&m| (0.05..0.95).contains(&m)).count();
        assert!(edges > 0, "the frame samples the silhouette's edge");
        for (d, m) in depth.iter().zip(&mask).filter(|(_, m)| **m > 0.05) {
            assert!((d / m - object_z).abs() < 1e-3, "depth {} on mask {m}, object at {object_z}", d / m);
        }
    }
}
