//! The camera↔object volume transforms (paper §3.1 "camera to object" T_c→o, §3.2 "object to
//! camera" T_o→c; original `latentfusion/modules/geometry.py`:
//! `CameraToObjectTransform`, `ObjectToCameraTransform`), differentiable in K, R, t and the viewport.
//!
//! Geometry (OpenCV axes, x_c = R X + t):
//! - the **object cube** spans [−0.5, 0.5]³; voxel (k, j, i) of an object volume `[B, C, D, H, W]` is
//!   centred at X = (x_i, y_j, z_k) on `linspace(−0.5, 0.5, n)` per axis (W→x, H→y, D→z), ends at the
//!   outer voxel *centres*, as in the original;
//! - the **camera frustum** volume `[B, C, D, H, W]` covers the viewport along W (image x) and H (image
//!   y), and depths [z_c − r, z_c + r] along D, with z_c = t_z (the object-centre depth) and
//!   r = [`OBJECT_RADIUS`] = cube_size/2; its cells partition that box, so cell (k, j, i) is centred at
//!   pixel (x0 + (i + ½)·w/W, y0 + (j + ½)·h/H) and depth z_c − r + (k + ½)·2r/D.
//!
//! Both transforms use this one depth range, as the paper states. The original code does not: its
//! T_c→o samples the frustum at (z − znear)/(zfar − znear) ∈ [0, 1] and its T_o→c spans only
//! [t_z − r, t_z]. That only matters for importing the released weights.
//!
//! Sampling is [`grid_sample_3d`] (trilinear, border, `align_corners = false`): normalised −1/+1 are the
//! outer voxel **edges**, voxel i of n is centred at (2i + 1)/n − 1. Frustum cells are edge-aligned,
//! so their normalised coordinate is the plain `(u − x0)/w·2 − 1`; object voxel centres at ±0.5 are
//! at ±(n − 1)/n, so an object point X samples at g = X/r·(n − 1)/n.

use std::ops::Range;

use burn::tensor::{Device, Int, Tensor, TensorData};
use latentfusion_core::{Camera, Viewport};

use crate::config::OBJECT_RADIUS;
use crate::ops::grid_sample_3d;

/// A batch of posed pinhole cameras with their zoom viewports, as tensors so that pose refinement
/// can differentiate through every field.
#[derive(Clone, Debug)]
pub struct CameraBatch {
    /// `[B, 3, 3]` intrinsics K (upper triangular, K₂₂ = 1), in the pixel frame of `viewport`.
    pub intrinsics: Tensor<3>,
    /// `[B, 3, 3]` rotation R, object to camera.
    pub rotation: Tensor<3>,
    /// `[B, 3]` translation t, object to camera (t_z is the object-centre depth z_c).
    pub translation: Tensor<2>,
    /// `[B, 4]` viewport (x0, y0, x1, y1) in the pixels of K (full-frame pixels for the zoom crop).
    pub viewport: Tensor<2>,
}

impl CameraBatch {
    /// From core cameras and their viewports, given in the pixel frame of `cameras[i].intrinsics`
    /// (full-frame K with the zoom viewport; or a crop's K with the whole crop). Panics when the
    /// lengths differ.
    pub fn from_cameras(cameras: &[Camera], viewports: &[Viewport], device: &Device) -> CameraBatch {
        assert_eq!(cameras.len(), viewports.len(), "CameraBatch::from_cameras: one viewport per camera");
        let n = cameras.len();
        let flat = |f: &dyn Fn(&Camera) -> Vec<f32>| cameras.iter().flat_map(f).collect::<Vec<f32>>();
        let k = flat(&|c| c.intrinsics.k().as_flattened().to_vec());
        let r = flat(&|c| c.camera_from_object.rotation_rows().as_flattened().to_vec());
        let t = flat(&|c| c.camera_from_object.translation.to_array().to_vec());
        let vp: Vec<f32> = viewports.iter().flat_map(|v| [v.x0, v.y0, v.x1, v.y1]).collect();
        CameraBatch {
            intrinsics: Tensor::from_data(TensorData::new(k, [n, 3, 3]), device),
            rotation: Tensor::from_data(TensorData::new(r, [n, 3, 3]), device),
            translation: Tensor::from_data(TensorData::new(t, [n, 3]), device),
            viewport: Tensor::from_data(TensorData::new(vp, [n, 4]), device),
        }
    }

    /// Number of cameras B.
    pub fn len(&self) -> usize {
        self.translation.dims()[0]
    }

    /// Whether the batch has no camera.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The cameras `range` (differentiable: gradients flow back to this batch).
    pub fn slice(&self, range: Range<usize>) -> CameraBatch {
        let (start, len) = (range.start, range.len());
        self.map(|x| x.narrow(0, start, len), |x| x.narrow(0, start, len))
    }

    /// The cameras at `indices`, in that order (repeats allowed).
    pub fn select(&self, indices: &[usize]) -> CameraBatch {
        let ints: Vec<i64> = indices.iter().map(|&i| i as i64).collect();
        let idx = Tensor::<1, Int>::from_data(TensorData::new(ints, [indices.len()]), &self.translation.device());
        self.map(|x| x.select(0, idx.clone()), |x| x.select(0, idx.clone()))
    }

    /// The batch on `device`.
    pub fn to_device(self, device: &Device) -> CameraBatch {
        self.map(|x| x.to_device(device), |x| x.to_device(device))
    }

    /// Applies `f3` to the matrices and `f2` to the vectors.
    fn map(&self, f3: impl Fn(Tensor<3>) -> Tensor<3>, f2: impl Fn(Tensor<2>) -> Tensor<2>) -> CameraBatch {
        CameraBatch {
            intrinsics: f3(self.intrinsics.clone()),
            rotation: f3(self.rotation.clone()),
            translation: f2(self.translation.clone()),
            viewport: f2(self.viewport.clone()),
        }
    }

    /// Column `i` of a `[B, n]` field as `[B, 1, 1]`, to broadcast over points.
    fn column(field: &Tensor<2>, i: usize) -> Tensor<3> {
        let b = field.dims()[0];
        field.clone().narrow(1, i, 1).reshape([b, 1, 1])
    }

    /// K entry (row, col) as `[B, 1, 1]`.
    fn k(&self, row: usize, col: usize) -> Tensor<3> {
        let b = self.len();
        self.intrinsics.clone().narrow(1, row, 1).narrow(2, col, 1).reshape([b, 1, 1])
    }

    /// The frustum's near depth z_c − r, `[B, 1, 1]`.
    fn near(&self) -> Tensor<3> {
        Self::column(&self.translation, 2).sub_scalar(OBJECT_RADIUS)
    }

    /// Viewport origin and size along image axis `axis` (0: x, 1: y), each `[B, 1, 1]`.
    fn viewport_axis(&self, axis: usize) -> (Tensor<3>, Tensor<3>) {
        let lo = Self::column(&self.viewport, axis);
        let size = Self::column(&self.viewport, axis + 2) - lo.clone();
        (lo, size)
    }

    /// Camera-frame points of frustum positions given as fractions (a, b, c) ∈ [0, 1]³ of the viewport
    /// width, height and the depth range: pixel (x0 + a·w, y0 + b·h) back-projected to depth
    /// z = z_c − r + c·2r with the closed-form K⁻¹ (y_n = (v − c_y)/f_y, x_n = (u − c_x − s·y_n)/f_x).
    ///
    /// # Shapes
    /// - `fractions`: `[1, P, 3]` (a, b, c); output `[B, P, 3]`
    fn frustum_points(&self, fractions: Tensor<3>) -> Tensor<3> {
        let axis = |i: usize| fractions.clone().narrow(2, i, 1); // [1, P, 1]
        let (x0, w) = self.viewport_axis(0);
        let (y0, h) = self.viewport_axis(1);
        let u = x0 + axis(0) * w; // [B, P, 1]
        let v = y0 + axis(1) * h;
        let z = self.near() + axis(2).mul_scalar(2.0 * OBJECT_RADIUS);
        let y_n = (v - self.k(1, 2)) / self.k(1, 1);
        let x_n = (u - self.k(0, 2) - self.k(0, 1) * y_n.clone()) / self.k(0, 0);
        Tensor::cat(vec![x_n * z.clone(), y_n * z.clone(), z], 2) // [B, P, 3]
    }
}

/// Voxel lattice of a `[D, H, W]` volume as `[1, D·H·W, 3]` points in (x, y, z) column order, rows
/// ordered (k, j, i) like the flattened volume: x = `coord(i, W)`, y = `coord(j, H)`, z = `coord(k, D)`.
pub(crate) fn voxel_lattice(dims: [usize; 3], coord: impl Fn(usize, usize) -> f32, device: &Device) -> Tensor<3> {
    let [d, h, w] = dims;
    let mut points = Vec::with_capacity(3 * d * h * w);
    for k in 0..d {
        for j in 0..h {
            for i in 0..w {
                points.extend([coord(i, w), coord(j, h), coord(k, d)]);
            }
        }
    }
    Tensor::from_data(TensorData::new(points, [1, d * h * w, 3]), device)
}

/// Entry `i` of `linspace(lo, hi, n)` (the single entry of n = 1 is the midpoint).
pub(crate) fn linspace(lo: f32, hi: f32, i: usize, n: usize) -> f32 {
    if n < 2 { 0.5 * (lo + hi) } else { lo + (hi - lo) * i as f32 / (n - 1) as f32 }
}

/// T_c→o: resamples frustum-aligned camera volumes into the object cube. For each object voxel centre
/// X: x_c = R X + t, (u, v) = π(K x_c) normalised by the viewport to [−1, 1], depth normalised over
/// [z_c − r, z_c + r] to [−1, 1], then trilinear sampling (border padding). Points behind the camera
/// (z ≤ 0) are not guarded: the object is always in front.
///
/// # Shapes
/// - `camera_volume`: `[B, C, D, H, W]` (W along image x over the viewport, H along y, D along depth)
/// - `cameras`: B cameras
/// - output: `[B, C, size, size, size]` in the object frame (D→z, H→y, W→x)
pub fn camera_to_object(camera_volume: Tensor<5>, cameras: &CameraBatch, size: usize) -> Tensor<5> {
    let [b, _, _, _, _] = camera_volume.dims();
    assert_eq!(b, cameras.len(), "camera_to_object: {b} volumes but {} cameras", cameras.len());
    let device = camera_volume.device();
    let r = OBJECT_RADIUS as f32;
    let points = voxel_lattice([size; 3], |i, n| linspace(-r, r, i, n), &device); // [1, P, 3]
    let p = size * size * size;
    let x_c = points.expand([b, p, 3]).matmul(cameras.rotation.clone().swap_dims(1, 2))
        + cameras.translation.clone().reshape([b, 1, 3]); // [B, P, 3] rows (R X + t)ᵀ
    let image = x_c.clone().matmul(cameras.intrinsics.clone().swap_dims(1, 2)); // [B, P, 3] rows (K x_c)ᵀ
    let depth = image.clone().narrow(2, 2, 1); // [B, P, 1]
    let normalise = |axis: usize| {
        let (lo, extent) = cameras.viewport_axis(axis);
        ((image.clone().narrow(2, axis, 1) / depth.clone() - lo) / extent).mul_scalar(2.0).sub_scalar(1.0)
    };
    let gz = (x_c.narrow(2, 2, 1) - CameraBatch::column(&cameras.translation, 2)).div_scalar(OBJECT_RADIUS);
    let grid = Tensor::cat(vec![normalise(0), normalise(1), gz], 2); // [B, P, 3] (x, y, z) ∈ [−1, 1]
    grid_sample_3d(camera_volume, grid.reshape([b, size, size, size, 3])) // [B, C, size, size, size]
}

/// T_o→c: resamples object volumes into each camera's frustum of `size` = [D, H, W] cells. For each
/// cell centre (pixel in the viewport, depth slice in [z_c − r, z_c + r]): back-project with K⁻¹,
/// X = Rᵀ(x_c − t), normalise by the cube (voxel centres ±0.5 → ±(n − 1)/n), trilinear sampling
/// (border padding).
///
/// # Shapes
/// - `object_volume`: `[B, C, N_z, N_y, N_x]` (object frame, D→z, H→y, W→x)
/// - `cameras`: B cameras
/// - output: `[B, C, D, H, W]` frustum-aligned (W along image x, H along y, D along depth)
pub fn object_to_camera(object_volume: Tensor<5>, cameras: &CameraBatch, size: [usize; 3]) -> Tensor<5> {
    let [b, _, nz, ny, nx] = object_volume.dims();
    assert_eq!(b, cameras.len(), "object_to_camera: {b} volumes but {} cameras", cameras.len());
    let device = object_volume.device();
    let [d, h, w] = size;
    let fractions = voxel_lattice(size, |i, n| (i as f32 + 0.5) / n as f32, &device); // [1, P, 3]
    let x_c = cameras.frustum_points(fractions); // [B, P, 3]
    let x_o = (x_c - cameras.translation.clone().reshape([b, 1, 3])).matmul(cameras.rotation.clone()); // rows (Rᵀ(x_c − t))ᵀ
    let scale = |n: usize| (n as f32 - 1.0) / n as f32 / OBJECT_RADIUS as f32;
    let scale = Tensor::<1>::from_floats([scale(nx), scale(ny), scale(nz)], &device).reshape([1, 1, 3]);
    let grid = x_o * scale; // [B, P, 3] (x, y, z), voxel centres at ±(n − 1)/n
    grid_sample_3d(object_volume, grid.reshape([b, d, h, w, 3])) // [B, C, D, H, W]
}

#[cfg(test)]
mod tests {
    use std::f32::consts::FRAC_PI_2;

    use burn::tensor::Distribution;
    use glam::{Mat3, Quat, Vec2, Vec3};
    use latentfusion_core::rotation::random_rotation;
    use latentfusion_core::{Intrinsics, Rigid, seed};
    use rand::Rng as _;

    use super::*;

    /// A 64² test camera with fx ≠ fy and an off-centre principal point (catches axis mix-ups).
    const K: Intrinsics = Intrinsics { fx: 120.0, fy: 110.0, cx: 33.0, cy: 29.0, width: 64, height: 64 };
    const R: f32 = OBJECT_RADIUS as f32;

    fn tensor<const D: usize>(data: &[f32], shape: [usize; D], device: &Device) -> Tensor<D> {
        Tensor::from_data(TensorData::new(data.to_vec(), shape), device)
    }

    fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
        t.into_data().try_into_vec::<f32>().expect("f32 tensor")
    }

    /// Two cameras at random rotations looking at the object, with non-square viewports around the
    /// projected centre that cover about ±`extent` at the centre's depth.
    fn test_cameras(extent: f32) -> (Vec<Camera>, Vec<Viewport>) {
        let mut rng = seed::rng(7, &[]);
        (0..2)
            .map(|b| {
                let t = Vec3::new(0.05 - 0.1 * b as f32, -0.04, 2.2 + 0.5 * b as f32);
                let c = K.project(t);
                let half = K.fx * extent / t.z;
                let vp = Viewport { x0: c.x - half, y0: c.y - 0.9 * half, x1: c.x + half, y1: c.y + 1.1 * half };
                (Camera::new(K, Rigid::from_quat(random_rotation(&mut rng), t)), vp)
            })
            .unzip()
    }

    /// f(p) = 0.3 + a·p + A exp(−|p − c|² / 2σ²): linear plus a Gaussian blob.
    struct Smooth {
        slope: Vec3,
        centre: Vec3,
        amplitude: f32,
        sigma: f32,
    }

    impl Smooth {
        fn at(&self, p: Vec3) -> f32 {
            let blob = (-(p - self.centre).length_squared() / (2.0 * self.sigma * self.sigma)).exp();
            0.3 + self.slope.dot(p) + self.amplitude * blob
        }

        /// Trilinear interpolation error bound at grid spacing `h`: Σ_axes h²/8 · max|∂²f| with
        /// max|∂²f/∂x²| = A/σ² for the blob (the linear part is reproduced exactly).
        fn trilinear_error(&self, h: Vec3) -> f32 {
            h.length_squared() / 8.0 * self.amplitude / (self.sigma * self.sigma)
        }
    }

    /// Values of `f` times (1 + c) at the points of channel c, for B equal batch entries: `[B, 2, P]`.
    fn volume(f: &Smooth, points: &[Vec3], batch: usize) -> Vec<f32> {
        let one: Vec<f32> = (0..2).flat_map(|c| points.iter().map(move |&p| (1 + c) as f32 * f.at(p))).collect();
        one.repeat(batch)
    }

    /// The (x, y, z) lattice points of a `[D, H, W]` volume in flattened order.
    fn lattice(dims: [usize; 3], coord: impl Fn(usize, usize) -> f32) -> Vec<Vec3> {
        let pts = values(voxel_lattice(dims, coord, &Device::flex()));
        pts.chunks(3).map(|p| Vec3::new(p[0], p[1], p[2])).collect()
    }

    fn object_centres(n: usize) -> Vec<Vec3> {
        lattice([n; 3], |i, n| linspace(-R, R, i, n))
    }

    #[test]
    fn object_to_camera_samples_the_object_function_at_the_frustum_points() {
        let device = Device::flex();
        let (cams, vps) = test_cameras(0.6);
        let batch = CameraBatch::from_cameras(&cams, &vps, &device);
        let f =
            Smooth { slope: Vec3::new(0.7, -0.4, 0.9), centre: Vec3::new(0.1, -0.1, 0.05), amplitude: 0.5, sigma: 0.3 };
        let n = 11;
        let object = tensor(&volume(&f, &object_centres(n), 2), [2, 2, n, n, n], &device);
        let size = [5, 6, 7];
        let out = values(object_to_camera(object, &batch, size));
        let tolerance = f.trilinear_error(Vec3::splat(1.0 / (n - 1) as f32)) + 1e-4;
        let cells = lattice(size, |i, n| (i as f32 + 0.5) / n as f32);
        let mut checked = 0;
        for (b, (cam, vp)) in cams.iter().zip(&vps).enumerate() {
            let t = cam.camera_from_object.translation;
            let object_from_camera = cam.camera_from_object.inverse();
            for (p, a) in cells.iter().enumerate() {
                let px = Vec2::new(vp.x0 + a.x * vp.width(), vp.y0 + a.y * vp.height());
                let x = object_from_camera.point(K.unproject(px, t.z - R + a.z * 2.0 * R));
                if x.abs().max_element() > R {
                    continue; // border padding: not f
                }
                for c in 0..2 {
                    let got = out[(b * 2 + c) * cells.len() + p];
                    let want = (1 + c) as f32 * f.at(x);
                    assert!((got - want).abs() < 2.0 * tolerance, "b {b} c {c} cell {p}: {got} vs {want}");
                }
                checked += 1;
            }
        }
        assert!(checked > 60, "only {checked} frustum cells inside the cube");
    }

    #[test]
    fn camera_to_object_samples_the_camera_function_at_the_projected_voxels() {
        let device = Device::flex();
        let (cams, vps) = test_cameras(0.6);
        let batch = CameraBatch::from_cameras(&cams, &vps, &device);
        // The camera volume is a smooth function of the normalised frustum coordinates g ∈ [−1, 1]³.
        let f =
            Smooth { slope: Vec3::new(0.5, 0.8, -0.6), centre: Vec3::new(0.2, -0.1, 0.3), amplitude: 0.4, sigma: 0.5 };
        let [d, h, w] = [6, 7, 8];
        let cells = lattice([d, h, w], |i, n| (2 * i + 1) as f32 / n as f32 - 1.0);
        let camera = tensor(&volume(&f, &cells, 2), [2, 2, d, h, w], &device);
        let n = 9;
        let out = values(camera_to_object(camera, &batch, n));
        let tolerance = f.trilinear_error(Vec3::new(2.0 / w as f32, 2.0 / h as f32, 2.0 / d as f32)) + 1e-4;
        let inner = Vec3::new((w - 1) as f32 / w as f32, (h - 1) as f32 / h as f32, (d - 1) as f32 / d as f32);
        let voxels = object_centres(n);
        let mut checked = 0;
        for (b, (cam, vp)) in cams.iter().zip(&vps).enumerate() {
            let t = cam.camera_from_object.translation;
            for (p, &x) in voxels.iter().enumerate() {
                let x_c = cam.camera_from_object.point(x);
                let px = K.project(x_c);
                let g = Vec3::new(
                    (px.x - vp.x0) / vp.width() * 2.0 - 1.0,
                    (px.y - vp.y0) / vp.height() * 2.0 - 1.0,
                    (x_c.z - t.z) / R,
                );
                if g.abs().cmpgt(inner).any() {
                    continue; // border padding: not f
                }
                for c in 0..2 {
                    let got = out[(b * 2 + c) * voxels.len() + p];
                    let want = (1 + c) as f32 * f.at(g);
                    assert!((got - want).abs() < 2.0 * tolerance, "b {b} c {c} voxel {p}: {got} vs {want}");
                }
                checked += 1;
            }
        }
        assert!(checked > 200, "only {checked} object voxels inside the frustum");
    }

    /// Identity rotation, t = (0, 0, z_c) and a viewport exactly covering the cube's projection at z_c.
    fn centred_camera(device: &Device) -> CameraBatch {
        let k = Intrinsics { fx: 100.0, fy: 100.0, cx: 32.0, cy: 32.0, width: 64, height: 64 };
        let z_c = 2.0;
        let half = k.fx * R / z_c; // 25 px
        let vp = Viewport { x0: k.cx - half, y0: k.cy - half, x1: k.cx + half, y1: k.cy + half };
        CameraBatch::from_cameras(&[Camera::new(k, Rigid::from_quat(Quat::IDENTITY, Vec3::Z * z_c))], &[vp], device)
    }

    fn one_hot_centre(n: usize, device: &Device) -> Tensor<5> {
        Tensor::<5>::zeros([1, 1, n, n, n], device)
            .slice_fill([0..1, 0..1, n / 2..n / 2 + 1, n / 2..n / 2 + 1, n / 2..n / 2 + 1], 1.0)
    }

    #[test]
    fn centre_voxel_maps_to_the_frustum_centre_and_back() {
        let device = Device::flex();
        let camera = centred_camera(&device);
        let n = 5;
        // Frustum cells along W at depth z_c sit at X = −0.4 + 0.2 i; object voxels are 0.25 apart, so
        // the centre voxel's hat function gives 1 − |X|/0.25: [0, 0.2, 1, 0.2, 0]. Same along D.
        let out = object_to_camera(one_hot_centre(n, &device), &camera, [n; 3]);
        let row_w = values(out.clone().slice([0..1, 0..1, 2..3, 2..3, 0..n]));
        let row_d = values(out.slice([0..1, 0..1, 0..n, 2..3, 2..3]));
        for row in [row_w, row_d] {
            for (got, want) in row.iter().zip([0.0, 0.2, 1.0, 0.2, 0.0]) {
                assert!((got - want).abs() < 1e-5, "{row:?}");
            }
        }
        // Back: object voxel X = 0 is the centre cell; X = ±0.25 lands at cell 2 ± 1.25 (weight 0).
        let back = camera_to_object(one_hot_centre(n, &device), &camera, n);
        let row = values(back.slice([0..1, 0..1, 2..3, 2..3, 0..n]));
        for (got, want) in row.iter().zip([0.0, 0.0, 1.0, 0.0, 0.0]) {
            assert!((got - want).abs() < 1e-5, "{row:?}");
        }
    }

    #[test]
    fn rotation_by_90_degrees_about_z_permutes_the_volumes() {
        let device = Device::flex();
        device.seed(5);
        let with_rotation = |r: Mat3| {
            let mut batch = centred_camera(&device);
            let rows = Rigid { rotation: r, translation: Vec3::ZERO }.rotation_rows();
            batch.rotation = tensor(rows.as_flattened(), [1, 3, 3], &device);
            batch
        };
        let (identity, quarter) = (with_rotation(Mat3::IDENTITY), with_rotation(Mat3::from_rotation_z(FRAC_PI_2)));
        let n = 6;
        let volume = Tensor::<5>::random([1, 2, n, n, n], Distribution::Uniform(0.0, 1.0), &device);
        let close = |a: Tensor<5>, b: Tensor<5>| (a - b).abs().max().into_scalar::<f32>() < 1e-4;

        // T_o→c samples V(Rᵀ Y) with Rᵀ (x, y, z) = (y, −x, z): the volume V'[k, j, i] = V[k, n−1−i, j].
        let permuted = volume.clone().flip([3]).swap_dims(3, 4);
        let rotated = object_to_camera(volume.clone(), &quarter, [4, 5, 6]);
        assert!(close(rotated.clone(), object_to_camera(permuted, &identity, [4, 5, 6])));
        assert!(!close(rotated, object_to_camera(volume.clone(), &identity, [4, 5, 6])), "the test must see R");

        // T_c→o: out_R(X) = out_I(R X) with R (x, y, z) = (−y, x, z): out_R[k, j, i] = out_I[k, i, n−1−j].
        let plain = camera_to_object(volume.clone(), &identity, n);
        let rotated = camera_to_object(volume, &quarter, n);
        assert!(close(rotated.clone(), plain.clone().flip([4]).swap_dims(3, 4)));
        assert!(!close(rotated, plain), "the test must see R");
    }

    /// Autodiff gradient of Σ w ⊙ transform(cameras) w.r.t. R (9 entries) and t (3) vs central
    /// differences, to within `tolerance` of the largest gradient entry. Viewport: ±`extent` at z_c.
    fn check_pose_gradient(extent: f32, tolerance: f32, transform: impl Fn(&CameraBatch, &Device) -> Tensor<5>) {
        let (cams, vps) = test_cameras(extent);
        let base = CameraBatch::from_cameras(&cams[..1], &vps[..1], &Device::flex());
        let (r0, t0) = (values(base.rotation.clone()), values(base.translation.clone()));
        let loss = |rotation: Tensor<3>, translation: Tensor<2>| {
            let device = rotation.device();
            let cameras = CameraBatch { rotation, translation, ..base.clone().to_device(&device) };
            let out = transform(&cameras, &device);
            let mut rng = seed::rng(11, &[]);
            let weights: Vec<f32> = (0..out.shape().num_elements()).map(|_| rng.random_range(-1.0..1.0)).collect();
            (out.clone() * tensor(&weights, out.dims(), &device)).sum()
        };
        let ad = Device::flex().autodiff();
        let rotation = tensor(&r0, [1, 3, 3], &ad).require_grad();
        let translation = tensor(&t0, [1, 3], &ad).require_grad();
        let grads = loss(rotation.clone(), translation.clone()).backward();
        let mut analytic = values(rotation.grad(&grads).expect("gradient w.r.t. R"));
        analytic.extend(values(translation.grad(&grads).expect("gradient w.r.t. t")));
        let eps = 1e-3;
        let device = Device::flex();
        let params: Vec<f32> = r0.iter().chain(&t0).copied().collect();
        let numeric: Vec<f32> = (0..12)
            .map(|i| {
                let eval = |delta: f32| {
                    let mut p = params.clone();
                    p[i] += delta;
                    loss(tensor(&p[..9], [1, 3, 3], &device), tensor(&p[9..], [1, 3], &device)).into_scalar::<f32>()
                };
                (eval(eps) - eval(-eps)) / (2.0 * eps)
            })
            .collect();
        let scale = analytic.iter().fold(0.0_f32, |m, g| m.max(g.abs()));
        assert!(scale > 1.0, "gradient vanishes: {analytic:?}");
        for (i, (a, n)) in analytic.iter().zip(&numeric).enumerate() {
            assert!(
                (a - n).abs() < tolerance * scale,
                "param {i}: autodiff {a} vs finite difference {n}\n{analytic:?}\n{numeric:?}"
            );
        }
    }

    /// Trilinear sampling is piecewise linear, so a difference quotient straddling a voxel face (or
    /// the border clamp) differs from the one-sided autodiff slope. A linear volume sampled inside the
    /// cube has no such kinks: tight match. Adding the blob puts kinks at every face: 2 %.
    fn blob_cases() -> [(f32, f32); 2] {
        [(0.0, 2e-3), (0.8, 2e-2)]
    }

    #[test]
    fn object_to_camera_pose_gradients_match_finite_differences() {
        for (amplitude, tolerance) in blob_cases() {
            let slope = Vec3::new(0.7, -0.4, 0.9);
            let f = Smooth { slope, centre: Vec3::new(0.1, -0.1, 0.05), amplitude, sigma: 0.4 };
            let n = 12;
            let data = volume(&f, &object_centres(n), 1);
            // A narrow viewport keeps every frustum sample inside the cube (no border clamp).
            check_pose_gradient(0.1, tolerance, |cams, device| {
                object_to_camera(tensor(&data, [1, 2, n, n, n], device), cams, [4, 6, 6])
            });
        }
    }

    #[test]
    fn camera_to_object_pose_gradients_match_finite_differences() {
        for (amplitude, tolerance) in blob_cases() {
            let slope = Vec3::new(0.5, 0.8, -0.6);
            let f = Smooth { slope, centre: Vec3::new(0.2, -0.1, 0.3), amplitude, sigma: 0.5 };
            let [d, h, w] = [8, 9, 10];
            let data = volume(&f, &lattice([d, h, w], |i, n| (2 * i + 1) as f32 / n as f32 - 1.0), 1);
            // The cube's corners leave the frustum's depth range whatever the viewport (border clamp).
            check_pose_gradient(0.6, tolerance, |cams, device| {
                camera_to_object(tensor(&data, [1, 2, d, h, w], device), cams, 6)
            });
        }
    }

    #[test]
    fn frustum_points_invert_a_skewed_intrinsic() {
        let device = Device::flex();
        let (cams, vps) = test_cameras(0.6);
        let mut batch = CameraBatch::from_cameras(&cams, &vps, &device);
        let k = [[120.0, 4.0, 33.0], [0.0, 110.0, 29.0], [0.0, 0.0, 1.0]];
        batch.intrinsics = tensor(&[k.as_flattened(), k.as_flattened()].concat(), [2, 3, 3], &device);
        let fractions = tensor(&[0.0, 0.0, 0.0, 0.25, 0.5, 1.0, 1.0, 0.75, 0.5], [1, 3, 3], &device);
        let points = batch.frustum_points(fractions.clone());
        let pixels = values(points.clone().matmul(batch.intrinsics.clone().swap_dims(1, 2)));
        let (points, a) = (values(points), values(fractions));
        for b in 0..2 {
            let (vp, t_z) = (vps[b], cams[b].camera_from_object.translation.z);
            for p in 0..3 {
                let q = &pixels[(b * 3 + p) * 3..][..3];
                let a = &a[p * 3..][..3];
                assert!((q[0] / q[2] - (vp.x0 + a[0] * vp.width())).abs() < 1e-3, "u of point {p}");
                assert!((q[1] / q[2] - (vp.y0 + a[1] * vp.height())).abs() < 1e-3, "v of point {p}");
                assert!((points[(b * 3 + p) * 3 + 2] - (t_z - R + 2.0 * R * a[2])).abs() < 1e-5, "depth of point {p}");
            }
        }
    }

    #[test]
    fn camera_batch_layout_slice_and_select() {
        let device = Device::flex();
        let (cams, vps) = test_cameras(0.6);
        let batch = CameraBatch::from_cameras(&cams, &vps, &device);
        assert_eq!((batch.len(), batch.is_empty()), (2, false));
        // Row-major R: row 0 dotted with X is the x of R X.
        let r = values(batch.rotation.clone());
        let x = Vec3::new(0.3, -0.2, 0.1);
        let pose = cams[1].camera_from_object;
        assert!((Vec3::new(r[9], r[10], r[11]).dot(x) - (pose.rotation * x).x).abs() < 1e-6);
        assert_eq!(values(batch.intrinsics.clone())[..9], *K.k().as_flattened());
        let picked = batch.select(&[1, 0, 1]);
        assert_eq!(picked.len(), 3);
        assert_eq!(
            values(picked.translation),
            [pose.translation, cams[0].camera_from_object.translation, pose.translation]
                .map(|t| t.to_array())
                .as_flattened()
        );
        let last = batch.slice(1..2);
        assert_eq!(values(last.viewport), [vps[1].x0, vps[1].y0, vps[1].x1, vps[1].y1]);
        assert_eq!(values(last.rotation), r[9..]);
    }
}
