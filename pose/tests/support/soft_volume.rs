//! A differentiable test renderer: an asymmetric soft occupancy grid (a box plus an offset ellipsoid,
//! 32³ over the object cube [−0.5, 0.5]³) resampled into each camera's frustum with the trainer's
//! T_o→c (`object_to_camera`, depths [t_z − 0.5, t_z + 0.5]) and composited front to back: the mask
//! is the probability that a ray hits, the depth the expected normalised depth of the first hit.
//! Everything is differentiable in the cameras, as the refinement needs.

use burn::tensor::{Device, Tensor, TensorData};
use glam::Vec3;
use image::{GrayImage, ImageBuffer, Luma, RgbImage};
use latentfusion_core::{Camera, Intrinsics, Rigid, Viewport};
use latentfusion_pose::query::Query;
use latentfusion_pose::renderer::{PoseRenderer, Rendered};
use latentfusion_trainer::data::{DEPTH_EPS, DEPTH_RADIUS};
use latentfusion_trainer::transform::{CameraBatch, object_to_camera};

/// Voxels per side of the occupancy grid.
const GRID: usize = 32;
/// Depth slices of the frustum.
const SLICES: usize = 32;
/// Opacity of a fully occupied slice (about 1/32 of the object size thick).
const ALPHA: f32 = 0.5;
/// Width of the soft surface, object units (about one voxel).
const SOFTNESS: f32 = 0.03;

/// The soft-volume object rendered in `size`² crops.
pub struct SoftVolume {
    occupancy: Vec<f32>,
    size: usize,
    camera_dist: f32,
}

impl SoftVolume {
    /// The test object rendered at `size`² with zoom distance `camera_dist`.
    pub fn new(size: usize, camera_dist: f32) -> SoftVolume {
        let coord = |i: usize| -0.5 + i as f32 / (GRID - 1) as f32; // voxel centres, ends included
        let border = |i: usize| i == 0 || i == GRID - 1;
        let mut occupancy = Vec::with_capacity(GRID * GRID * GRID);
        for k in 0..GRID {
            for j in 0..GRID {
                for i in 0..GRID {
                    // Border padding repeats the outer layer outside the cube: keep it empty.
                    let empty = border(i) || border(j) || border(k);
                    occupancy.push(if empty { 0.0 } else { occupancy_at(Vec3::new(coord(i), coord(j), coord(k))) });
                }
            }
        }
        SoftVolume { occupancy, size, camera_dist }
    }

    /// A full-frame query of the object at `pose` (`k` of a square image): the renderer's own crop at
    /// the pose's zoom viewport, resampled bilinearly at the image's pixel centres (zero outside the
    /// crop), as the scoring frame resamples candidates. Mask where the hit probability p exceeds ½,
    /// depth z·p (object units) wherever p > 0: the query shows exactly what the depth loss compares,
    /// D̂·M̂, so the true pose is its minimum up to the frame's nearest-pixel sampling.
    pub fn query(&self, k: Intrinsics, pose: Rigid) -> Query {
        let viewport = Viewport::zoom(&k, pose.translation, self.size as u32, self.camera_dist);
        let cameras = CameraBatch::from_cameras(&[Camera::new(k, pose)], &[viewport], &Device::flex());
        let rendered = self.render(&cameras);
        let read = |t: Tensor<4>| t.into_data().convert::<f32>().try_into_vec::<f32>().expect("f32");
        let (depth, logits) = (read(rendered.depth), read(rendered.mask_logits));
        let p: Vec<f32> = logits.iter().map(|l| 1.0 / (1.0 + (-l).exp())).collect();
        let z: Vec<f32> =
            depth.iter().zip(&p).map(|(d, p)| (pose.translation.z + d * (DEPTH_RADIUS + DEPTH_EPS)) * p).collect();
        let sample = |image: &[f32], x: u32, y: u32| self.bilinear(image, &viewport, x as f32 + 0.5, y as f32 + 0.5);
        Query {
            intrinsics: k,
            color: RgbImage::new(k.width, k.height),
            depth: ImageBuffer::from_fn(k.width, k.height, |x, y| Luma([sample(&z, x, y)])),
            mask: GrayImage::from_fn(k.width, k.height, |x, y| Luma([if sample(&p, x, y) > 0.5 { 255 } else { 0 }])),
        }
    }

    /// Bilinear sample (align_corners = false, clamped at the border) of a `size`² crop over
    /// `viewport` at full-frame position (u, v); 0 outside the crop.
    fn bilinear(&self, image: &[f32], viewport: &Viewport, u: f32, v: f32) -> f32 {
        let s = self.size;
        let (fx, fy) = ((u - viewport.x0) / viewport.width(), (v - viewport.y0) / viewport.height());
        if !(0.0..=1.0).contains(&fx) || !(0.0..=1.0).contains(&fy) {
            return 0.0;
        }
        let pos = |f: f32| (f * s as f32 - 0.5).clamp(0.0, (s - 1) as f32);
        let (x, y) = (pos(fx), pos(fy));
        let (x0, y0) = (x.floor() as usize, y.floor() as usize);
        let (x1, y1) = ((x0 + 1).min(s - 1), (y0 + 1).min(s - 1));
        let (ax, ay) = (x - x0 as f32, y - y0 as f32);
        let row = |j: usize| image[j * s + x0] * (1.0 - ax) + image[j * s + x1] * ax;
        row(y0) * (1.0 - ay) + row(y1) * ay
    }
}

/// Soft occupancy in [0, 1]: a box centred off the origin united with an ellipsoid at one corner.
fn occupancy_at(p: Vec3) -> f32 {
    let q = (p - Vec3::new(-0.06, 0.02, 0.0)).abs() - Vec3::new(0.26, 0.17, 0.13);
    let box_sdf = q.max(Vec3::ZERO).length() + q.max_element().min(0.0);
    let e = (p - Vec3::new(0.17, -0.16, 0.1)) / Vec3::new(0.17, 0.12, 0.14);
    let ellipsoid_sdf = (e.length() - 1.0) * 0.12;
    let sigmoid = |x: f32| 1.0 / (1.0 + (-x).exp());
    sigmoid(-box_sdf.min(ellipsoid_sdf) / SOFTNESS)
}

impl PoseRenderer for SoftVolume {
    fn size(&self) -> usize {
        self.size
    }

    fn camera_dist(&self) -> f32 {
        self.camera_dist
    }

    fn render(&self, cameras: &CameraBatch) -> Rendered {
        let device = cameras.translation.device();
        let (b, s) = (cameras.len(), self.size);
        let grid = Tensor::<5>::from_data(TensorData::new(self.occupancy.clone(), [1, 1, GRID, GRID, GRID]), &device);
        let alpha = object_to_camera(grid.expand([b, 1, GRID, GRID, GRID]), cameras, [SLICES, s, s]).mul_scalar(ALPHA);
        let log_clear = alpha.clone().neg().add_scalar(1.0).log(); // [B, 1, D, S, S]
        let before = log_clear.clone().cumsum(2) - log_clear; // log transmittance in front of each slice
        let weight = before.exp() * alpha; // probability that the first hit is in the slice
        let slices: Vec<f32> = (0..SLICES)
            .map(|k| ((k as f32 + 0.5) / SLICES as f32 * 2.0 - 1.0) * DEPTH_RADIUS / (DEPTH_RADIUS + DEPTH_EPS))
            .collect();
        let slices = Tensor::<5>::from_data(TensorData::new(slices, [1, 1, SLICES, 1, 1]), &device);
        let hit = weight.clone().sum_dim(2); // [B, 1, 1, S, S]
        let depth = (weight * slices).sum_dim(2) / hit.clone().add_scalar(1e-4);
        let p = hit.clamp(1e-4, 1.0 - 1e-4);
        let logits = p.clone().log() - p.neg().add_scalar(1.0).log();
        Rendered { depth: depth.reshape([b, 1, s, s]), mask_logits: logits.reshape([b, 1, s, s]) }
    }
}
