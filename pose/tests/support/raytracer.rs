//! A test-only exact [`PoseRenderer`]: the generator's BVH ray-traced into each camera's zoom crop,
//! giving normalised depth and ±10 mask logits (no shading), and full-frame queries of the same mesh.

use burn::tensor::{Tensor, TensorData};
use glam::{Vec2, Vec3};
use image::{GrayImage, RgbImage};
use latentfusion_core::view::DepthImage;
use latentfusion_core::{Intrinsics, Rigid, Viewport};
use latentfusion_generator::mesh::TriMesh;
use latentfusion_generator::render::accel::Accel;
use latentfusion_pose::query::Query;
use latentfusion_pose::renderer::{PoseRenderer, Rendered};
use latentfusion_trainer::data::{DEPTH_EPS, DEPTH_RADIUS};
use latentfusion_trainer::transform::CameraBatch;
use rayon::prelude::*;

/// Mask logit of a hit pixel (minus that for a miss).
const LOGIT: f32 = 10.0;

/// A mesh behind the renderer trait.
pub struct RayTracer {
    accel: Accel,
    size: usize,
    camera_dist: f32,
}

impl RayTracer {
    /// Renders `mesh` (object units) into `size`² crops of zoom distance `camera_dist`.
    pub fn new(mesh: &TriMesh, size: usize, camera_dist: f32) -> RayTracer {
        RayTracer { accel: Accel::build(mesh), size, camera_dist }
    }

    /// z-depth (0 where the ray misses) of every pixel centre of `k`'s image, row-major.
    pub fn depth(&self, k: &Intrinsics, pose: &Rigid) -> Vec<f32> {
        let object_from_camera = pose.inverse();
        let origin = object_from_camera.translation;
        let pixels = (0..k.height).flat_map(|y| (0..k.width).map(move |x| Vec2::new(x as f32 + 0.5, y as f32 + 0.5)));
        // Camera rays with unit z: the hit parameter is the z-depth.
        let trace = |px: Vec2| {
            let dir: Vec3 = object_from_camera.vector(k.ray_direction(px));
            self.accel.intersect(origin, dir, 0.0, f32::INFINITY).map_or(0.0, |hit| hit.t)
        };
        pixels.map(trace).collect()
    }

    /// A full-frame query of the mesh at `pose`: depth in object units, the mask of hit pixels.
    pub fn query(&self, k: &Intrinsics, pose: &Rigid) -> Query {
        let depth = self.depth(k, pose);
        let mask: Vec<u8> = depth.iter().map(|&z| if z > 0.0 { 255 } else { 0 }).collect();
        let (w, h) = (k.width, k.height);
        Query {
            intrinsics: *k,
            color: RgbImage::new(w, h),
            depth: DepthImage::from_raw(w, h, depth).expect("one depth per pixel"),
            mask: GrayImage::from_raw(w, h, mask).expect("one mask value per pixel"),
        }
    }

    /// Normalised depth d_n and mask logits of one camera's crop.
    fn crop(&self, k: &[f32], rotation: &[f32], t: &[f32], viewport: &[f32]) -> (Vec<f32>, Vec<f32>) {
        let full = Intrinsics { fx: k[0], fy: k[4], cx: k[2], cy: k[5], width: 0, height: 0 };
        let viewport = Viewport { x0: viewport[0], y0: viewport[1], x1: viewport[2], y1: viewport[3] };
        let crop = full.crop(&viewport, self.size as u32);
        let rows = [
            [rotation[0], rotation[1], rotation[2]],
            [rotation[3], rotation[4], rotation[5]],
            [rotation[6], rotation[7], rotation[8]],
        ];
        let depth = self.depth(&crop, &Rigid::from_rows(rows, [t[0], t[1], t[2]]));
        let normalise =
            |z: f32| if z > 0.0 { ((z - t[2]) / (DEPTH_RADIUS + DEPTH_EPS)).clamp(-1.0, 1.0) } else { -1.0 };
        let logits = depth.iter().map(|&z| if z > 0.0 { LOGIT } else { -LOGIT }).collect();
        (depth.into_iter().map(normalise).collect(), logits)
    }
}

/// The flat f32 values of a tensor.
fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().convert::<f32>().try_into_vec::<f32>().expect("f32 tensor")
}

impl PoseRenderer for RayTracer {
    fn size(&self) -> usize {
        self.size
    }

    fn camera_dist(&self) -> f32 {
        self.camera_dist
    }

    fn render(&self, cameras: &CameraBatch) -> Rendered {
        let device = cameras.translation.device();
        let (k, r) = (values(cameras.intrinsics.clone()), values(cameras.rotation.clone()));
        let (t, v) = (values(cameras.translation.clone()), values(cameras.viewport.clone()));
        let b = t.len() / 3;
        let crops: Vec<(Vec<f32>, Vec<f32>)> =
            (0..b).into_par_iter().map(|i| self.crop(&k[9 * i..], &r[9 * i..], &t[3 * i..], &v[4 * i..])).collect();
        let (depth, logits): (Vec<Vec<f32>>, Vec<Vec<f32>>) = crops.into_iter().unzip();
        let s = self.size;
        let image = |x: Vec<Vec<f32>>| Tensor::<4>::from_data(TensorData::new(x.concat(), [b, 1, s, s]), &device);
        Rendered { depth: image(depth), mask_logits: image(logits) }
    }
}
