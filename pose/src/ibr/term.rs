//! The colour term of the pose losses (this port; docs/pose.md): the query's own surface points (its
//! frame pixels on the mask, back-projected at their measured depth) are carried by a candidate pose
//! into the object frame and reprojected into the reference views ([`super`]); the term is
//! 1 − ρ, ρ the normalised cross-correlation of the query's colour and the reprojected colour over
//! the points that some view sees, per channel, averaged over R, G and B. ρ does not change when a
//! channel of the query is scaled or offset (its view's lighting), and the reprojection is
//! differentiable in the pose (bilinear reference colour), so the term serves the coarse scoring and
//! the refinement alike. A flipped pose whose depth and silhouette match the query's still takes the
//! colour of the object's other side.

use burn::tensor::{Device, Tensor, TensorData};
use glam::Vec2;
use latentfusion_trainer::ops::grid_sample_3d;

use super::{IbrSettings, ReferenceView, nearest_views};
use crate::frame::{FramePrediction, PoseBatch, ScoringFrame};
use crate::query::Query;
use crate::refine::CandidateLoss;

/// At most this many query points enter the term (an even subsample of the frame's).
const MAX_POINTS: usize = 2048;
/// Below this many reprojected points a candidate's term is 1 (no correlation measurable).
const MIN_POINTS: f32 = 32.0;
/// ε added to √(var_q var_c) (colour values in [0, 1]): a flat patch does not divide by zero.
const EPS: f32 = 1e-4;
/// A reference mask value that counts as on the object after bilinear sampling.
const ON_MASK: f32 = 0.5;

/// A reference view's images as one tensor's data: colour × mask (3), mask, depth × mask.
struct ReferenceData {
    data: Vec<f32>,
    size: usize,
    /// K of the crop.
    k: [f32; 4],
    /// R row-major and t.
    rotation: [[f32; 3]; 3],
    translation: [f32; 3],
}

impl ReferenceData {
    fn new(view: &ReferenceView) -> ReferenceData {
        let s = view.intrinsics.width as usize;
        let mut data = vec![0.0; 5 * s * s];
        for (i, ((c, m), d)) in view.color.pixels().zip(view.mask.pixels()).zip(view.depth.pixels()).enumerate() {
            let m = if m.0[0] > 0 && d.0[0] > 0.0 { 1.0 } else { 0.0 };
            (0..3).for_each(|k| data[k * s * s + i] = m * f32::from(c.0[k]) / 255.0);
            data[3 * s * s + i] = m;
            data[4 * s * s + i] = m * d.0[0];
        }
        let k = view.intrinsics;
        let pose = view.camera_from_object;
        ReferenceData {
            data,
            size: s,
            k: [k.fx, k.fy, k.cx, k.cy],
            rotation: pose.rotation_rows(),
            translation: pose.translation.to_array(),
        }
    }
}

/// The colour term of one query against a latent object's reference views.
pub struct ColorTerm {
    /// Camera-frame query points, `P × 3`.
    points: Vec<f32>,
    /// Their colours in [0, 1], channel-major `3 × P`.
    colors: Vec<f32>,
    references: Vec<ReferenceData>,
    views: Vec<ReferenceView>,
    settings: IbrSettings,
    weight: f32,
}

impl ColorTerm {
    /// The term `weight` · (1 − ρ) for `query` (object units) scored in `frame`, reprojected into
    /// `views`.
    pub fn new(
        query: &Query,
        frame: &ScoringFrame,
        views: &[ReferenceView],
        settings: IbrSettings,
        weight: f32,
    ) -> Self {
        let (mask, depth) = (frame.mask_values(), frame.depth_values());
        let on: Vec<usize> = (0..mask.len()).filter(|&i| mask[i] > 0.5 && depth[i] > 0.0).collect();
        let stride = on.len().div_ceil(MAX_POINTS).max(1);
        let step = frame.viewport.width() / frame.size as f32;
        let (mut points, mut colors) = (Vec::new(), vec![Vec::new(), Vec::new(), Vec::new()]);
        for &i in on.iter().step_by(stride) {
            let lo = Vec2::new(
                frame.viewport.x0 + (i % frame.size) as f32 * step,
                frame.viewport.y0 + (i / frame.size) as f32 * step,
            );
            let Some(c) = super::footprint_mean(&query.color, &query.mask, lo, step) else { continue };
            points.extend(query.unproject(lo.x + 0.5 * step, lo.y + 0.5 * step, depth[i]).to_array());
            (0..3).for_each(|k| colors[k].push(f32::from(c.0[k]) / 255.0));
        }
        let references = views.iter().map(ReferenceData::new).collect();
        ColorTerm { points, colors: colors.concat(), references, views: views.to_vec(), settings, weight }
    }

    /// Number of query points the term compares.
    pub fn len(&self) -> usize {
        self.points.len() / 3
    }

    /// Whether the query gave no point (then the term is 1 for every pose).
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Per candidate and reference view, the view's blend weight (0 outside the nearest), `[B, N]`.
    fn view_weights(&self, poses: &PoseBatch) -> Vec<f32> {
        let n = self.views.len();
        poses
            .to_poses()
            .iter()
            .flat_map(|pose| {
                let mut row = vec![0.0; n];
                for (i, w) in nearest_views(&self.views, pose.inverse().translation, self.settings.neighbours) {
                    row[i] = w;
                }
                row
            })
            .collect()
    }

    /// The reprojected colour `[3, B, P]` and the blend weight of each point `[1, B, P]` (0 where no
    /// view sees it; constant), for object-frame points `[B, P, 3]`.
    fn reprojected(&self, object_points: Tensor<3>, weights: &[f32], device: &Device) -> (Tensor<3>, Tensor<3>) {
        let [b, p, _] = object_points.dims();
        let n = self.references.len();
        let mut sum = Tensor::<3>::zeros([3, b, p], device);
        let mut total = Tensor::<3>::zeros([1, b, p], device);
        for (i, reference) in self.references.iter().enumerate() {
            let view_weight: Vec<f32> = (0..b).map(|k| weights[k * n + i]).collect();
            if view_weight.iter().all(|&w| w == 0.0) {
                continue;
            }
            let (color, weight) = self.sample(reference, object_points.clone(), device);
            let view_weight = Tensor::<3>::from_data(TensorData::new(view_weight, [1, b, 1]), device);
            let weight = weight * view_weight;
            sum = sum + color * weight.clone();
            total = total + weight;
        }
        (sum / total.clone().clamp_min(1e-6), total)
    }

    /// One reference's colour `[3, B, P]` at the points and whether it sees them `[1, B, P]` (constant).
    fn sample(&self, reference: &ReferenceData, object_points: Tensor<3>, device: &Device) -> (Tensor<3>, Tensor<3>) {
        let [b, p, _] = object_points.dims();
        let s = reference.size;
        let r_t = Tensor::<2>::from_data(TensorData::new(reference.rotation.concat(), [3, 3]), device).transpose();
        let t = Tensor::<1>::from_floats(reference.translation, device).reshape([1, 1, 3]);
        let x = object_points.matmul(r_t.unsqueeze::<3>().expand([b, 3, 3])) + t; // [B, P, 3]
        let axis = |k: usize| x.clone().narrow(2, k, 1); // [B, P, 1]
        let z = axis(2);
        let [fx, fy, cx, cy] = reference.k;
        let grid_coordinate = |along: Tensor<3>, f: f32, c: f32| {
            (along / z.clone().clamp_min(1e-3)).mul_scalar(f).add_scalar(c).mul_scalar(2.0 / s as f32).sub_scalar(1.0)
        };
        let (gx, gy) = (grid_coordinate(axis(0), fx, cx), grid_coordinate(axis(1), fy, cy));
        let grid = Tensor::cat(vec![gx.clone(), gy.clone(), gx.zeros_like()], 2).reshape([1, 1, 1, b * p, 3]);
        let image = Tensor::<5>::from_data(TensorData::new(reference.data.clone(), [1, 5, 1, s, s]), device);
        let sampled = grid_sample_3d(image, grid).reshape([5, b, p]);
        let mask = sampled.clone().narrow(0, 3, 1);
        let color = sampled.clone().narrow(0, 0, 3) / mask.clone().clamp_min(1e-3);
        // The occlusion test and the bounds, without gradients.
        let depth = (sampled.narrow(0, 4, 1) / mask.clone().clamp_min(1e-3)).detach();
        let z = z.detach().reshape([1, b, p]);
        let inside = |g: Tensor<3>| g.detach().abs().lower_equal_elem(1.0).float().reshape([1, b, p]);
        let seen = mask.detach().greater_elem(ON_MASK).float()
            * (depth - z.clone()).abs().lower_elem(self.settings.tolerance).float()
            * z.greater_elem(0.0).float();
        (color, seen * inside(gx) * inside(gy))
    }
}

impl CandidateLoss for ColorTerm {
    fn loss(&self, poses: &PoseBatch, _prediction: &FramePrediction) -> Tensor<1> {
        self.losses(poses)
    }
}

impl ColorTerm {
    /// The weighted term of each pose `[B]`, on the poses' device and differentiable in them there.
    pub fn losses(&self, poses: &PoseBatch) -> Tensor<1> {
        let device = poses.translation.device();
        let b = poses.len();
        let p = self.len();
        if p == 0 {
            return Tensor::<1>::ones([b], &device).mul_scalar(self.weight);
        }
        let points = Tensor::<3>::from_data(TensorData::new(self.points.clone(), [1, p, 3]), &device);
        let t = poses.translation.clone().reshape([b, 1, 3]);
        // x_o = Rᵀ (x_c − t), as rows: (x_c − t)ᵀ R.
        let object_points = (points - t).matmul(poses.rotation.clone());
        let (color, weight) = self.reprojected(object_points, &self.view_weights(poses), &device);
        let seen = weight.greater_elem(0.0).float(); // [1, B, P]
        let query = Tensor::<3>::from_data(TensorData::new(self.colors.clone(), [3, 1, p]), &device);
        let count = seen.clone().sum_dim(2); // [1, B, 1]
        let mean = |x: Tensor<3>| (x * seen.clone()).sum_dim(2) / count.clone().clamp_min(1.0);
        let centred = |x: Tensor<3>| (x.clone() - mean(x)) * seen.clone();
        let (dq, dc) = (centred(query.expand([3, b, p])), centred(color));
        let moment = |x: Tensor<3>| x.sum_dim(2) / count.clone().clamp_min(1.0); // [3, B, 1]
        let cov = moment(dq.clone() * dc.clone());
        let spread = (moment(dq.powi_scalar(2)) * moment(dc.powi_scalar(2))).sqrt().add_scalar(EPS);
        let rho = (cov / spread).mean_dim(0).reshape([b]);
        let enough = count.reshape([b]).greater_equal_elem(MIN_POINTS).float().detach();
        // 1 − ρ where enough points are seen, 1 where not.
        (rho * enough).neg().add_scalar(1.0).mul_scalar(self.weight)
    }
}
