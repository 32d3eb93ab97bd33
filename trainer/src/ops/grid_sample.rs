//! Trilinear 3-D `grid_sample` with border padding (PyTorch `F.grid_sample(input_5d, grid, mode="bilinear",
//! padding_mode="border", align_corners=False)`), which Burn 0.22.1 lacks. LatentFusion uses it to resample
//! object volumes between camera and object frames (paper §4.1–4.2, original `latentfusion/modules/geometry.py`:
//! `CameraToObjectTransform`, `ObjectToCameraTransform`) and, in pose refinement, differentiates through the grid.
use burn::tensor::{Int, Tensor};

/// Samples `input` at the normalised points of `grid` with trilinear interpolation, border padding and
/// `align_corners = false`, exactly as PyTorch's `F.grid_sample` on 5-D tensors.
///
/// Grid point `(x, y, z)` in `[-1, 1]` addresses the volume's corners: `x` indexes W, `y` H and `z` D; the
/// voxel coordinate is `ix = ((x + 1)·W − 1) / 2`, clamped to `[0, W − 1]` (border padding). Built from
/// differentiable ops (one `select` on a channel-last table for all eight corners), so on an autodiff
/// device gradients reach both `input` and `grid` (as in PyTorch, zero for the grid where the clamp is
/// active).
///
/// Cost, measured once by hand (Flex, 2 shared cores, dev profile with Burn at opt-level 3): fwd+bwd for
/// input `[4, 16, 16, 16, 16]` at a `[4, 16, 16, 16, 3]` grid, gradients to both, ≈ 10–20 ms.
///
/// # Shapes
/// - `input`: `[N, C, D, H, W]`
/// - `grid`: `[N, Do, Ho, Wo, 3]`
/// - output: `[N, C, Do, Ho, Wo]`
pub fn grid_sample_3d(input: Tensor<5>, grid: Tensor<5>) -> Tensor<5> {
    let [n, c, d, h, w] = input.dims();
    let [gn, od, oh, ow, three] = grid.dims();
    assert!(gn == n && three == 3, "grid_sample_3d: grid {:?} does not fit input {:?}", grid.dims(), input.dims());
    let p = od * oh * ow;
    let grid = grid.reshape([n * p, 3]);
    let axis = |k: usize, size: usize| Axis::new(grid.clone().narrow(1, k, 1).reshape([n * p]), size);
    let (x, y, z) = (axis(0, w), axis(1, h), axis(2, d));

    // Flat table index of each of the 8 corners, ordered (dz, dy, dx) like the weights below.
    let device = input.device();
    let batch = Tensor::<1, Int>::arange(0..n as i64, &device).mul_scalar((d * h * w) as i64);
    let batch = batch.reshape([n, 1]).expand([n, p]).reshape([1, 1, 1, n * p]);
    let idx = z.index.mul_scalar((h * w) as i64).reshape([2, 1, 1, n * p])
        + y.index.mul_scalar(w as i64).reshape([1, 2, 1, n * p])
        + x.index.reshape([1, 1, 2, n * p])
        + batch; // [2, 2, 2, N·P]
    let weight =
        z.weight.reshape([2, 1, 1, n * p]) * y.weight.reshape([1, 2, 1, n * p]) * x.weight.reshape([1, 1, 2, n * p]);

    let table = input.permute([0, 2, 3, 4, 1]).reshape([n * d * h * w, c]); // channel-last [N·D·H·W, C]
    let corners = table.select(0, idx.reshape([8 * n * p])).reshape([8, n * p, c]);
    let out = (corners * weight.reshape([8, n * p, 1])).sum_dim(0); // [1, N·P, C]
    out.reshape([n, od, oh, ow, c]).permute([0, 4, 1, 2, 3])
}

/// The two interpolation taps along one axis for every grid point: lower/upper voxel index and weight.
struct Axis {
    /// `[2, N·P]`: `i0` and `i1 = min(i0 + 1, size − 1)`.
    index: Tensor<2, Int>,
    /// `[2, N·P]`: `1 − f` and `f`, with `f = i − i0` (differentiable in the grid coordinate).
    weight: Tensor<2>,
}

impl Axis {
    /// Unnormalises `coord` (`align_corners = false`), clamps it to the border and splits it into taps.
    fn new(coord: Tensor<1>, size: usize) -> Self {
        let pos = coord.add_scalar(1.0).mul_scalar(size as f64 / 2.0).sub_scalar(0.5).clamp(0.0, size as f64 - 1.0);
        let lower = pos.clone().detach().floor();
        let frac = pos - lower.clone();
        let i0 = lower.int();
        let i1 = i0.clone().add_scalar(1).clamp_max(size as i64 - 1);
        Self {
            index: Tensor::stack(vec![i0, i1], 0),
            weight: Tensor::stack(vec![frac.clone().neg().add_scalar(1.0), frac], 0),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ops::reference::{fd_gradient, max_abs_diff, tensor, to_vec, uniform, widen};
    use burn::tensor::Device;
    use latentfusion_core::seed::{Rng, rng};
    use rand::Rng as _;

    const SHAPE: [usize; 5] = [2, 3, 4, 5, 6];

    /// Naive per-output-voxel PyTorch `grid_sample` (trilinear, border, `align_corners=False`) in f64.
    fn naive(input: &[f64], [n, c, d, h, w]: [usize; 5], grid: &[f64]) -> Vec<f64> {
        let p = grid.len() / (3 * n);
        let mut out = vec![0.0; n * c * p];
        for b in 0..n {
            for q in 0..p {
                let g = &grid[(b * p + q) * 3..][..3];
                let taps = |v: f64, s: usize| {
                    let pos = (((v + 1.0) * s as f64 - 1.0) / 2.0).clamp(0.0, s as f64 - 1.0);
                    let i0 = pos.floor() as usize;
                    [(i0, 1.0 - (pos - i0 as f64)), ((i0 + 1).min(s - 1), pos - i0 as f64)]
                };
                let (tx, ty, tz) = (taps(g[0], w), taps(g[1], h), taps(g[2], d));
                for ch in 0..c {
                    let vol = &input[(b * c + ch) * d * h * w..][..d * h * w];
                    let mut acc = 0.0;
                    for (z, wz) in tz {
                        for (y, wy) in ty {
                            for (x, wx) in tx {
                                acc += wz * wy * wx * vol[(z * h + y) * w + x];
                            }
                        }
                    }
                    out[(b * c + ch) * p + q] = acc;
                }
            }
        }
        out
    }

    /// Random grid coordinates whose voxel positions stay ≥ `margin` away from voxel centres (the kinks of
    /// trilinear weights and of the border clamp); some fall outside `[-1, 1]` to exercise the border.
    fn random_grid(rng: &mut Rng, points: usize, [d, h, w]: [usize; 3], margin: f64) -> Vec<f32> {
        let mut grid = Vec::with_capacity(points * 3);
        for _ in 0..points {
            for s in [w, h, d] {
                let cell = rng.random_range(-1..=s as i64) as f64;
                let pos = cell + rng.random_range(margin..1.0 - margin);
                grid.push(((2.0 * pos + 1.0) / s as f64 - 1.0) as f32);
            }
        }
        grid
    }

    #[test]
    fn grid_sample_3d_matches_naive_trilinear_border() {
        let device = Device::flex();
        let mut rng = rng(1, &[]);
        let [n, _, d, h, w] = SHAPE;
        let input = uniform(&mut rng, SHAPE.iter().product(), -1.0, 1.0);
        let grid = random_grid(&mut rng, n * 3 * 4 * 5, [d, h, w], 0.0);
        assert!(grid.iter().any(|g| g.abs() > 1.0), "the grid must exercise border padding");
        let out = grid_sample_3d(tensor(&input, SHAPE, &device), tensor(&grid, [n, 3, 4, 5, 3], &device));
        assert_eq!(out.dims(), [n, 3, 3, 4, 5]);
        let expected = naive(&widen(&input), SHAPE, &widen(&grid));
        assert!(max_abs_diff(&to_vec(out), &expected) < 1e-5);
    }

    #[test]
    fn grid_sample_3d_identity_grid_reproduces_input() {
        let device = Device::flex();
        let mut rng = rng(2, &[]);
        let [n, _, d, h, w] = SHAPE;
        let input = uniform(&mut rng, SHAPE.iter().product(), -1.0, 1.0);
        let centre = |i: usize, s: usize| ((2 * i + 1) as f32) / s as f32 - 1.0;
        let mut grid = Vec::new();
        for _ in 0..n {
            for z in 0..d {
                for y in 0..h {
                    for x in 0..w {
                        grid.extend([centre(x, w), centre(y, h), centre(z, d)]);
                    }
                }
            }
        }
        let out = grid_sample_3d(tensor(&input, SHAPE, &device), tensor(&grid, [n, d, h, w, 3], &device));
        assert!(max_abs_diff(&to_vec(out), &widen(&input)) < 1e-6);
    }

    #[test]
    fn grid_sample_3d_gradients_match_finite_differences() {
        let device = Device::flex().autodiff();
        let mut rng = rng(3, &[]);
        let shape = [2, 3, 4, 4, 4];
        let [n, c, d, h, w] = shape;
        let points = 5;
        let input = uniform(&mut rng, shape.iter().product(), -1.0, 1.0);
        let grid = random_grid(&mut rng, n * points, [d, h, w], 0.05);
        let weights = uniform(&mut rng, n * c * points, -1.0, 1.0);

        let vol = tensor::<5>(&input, shape, &device).require_grad();
        let pts = tensor::<5>(&grid, [n, points, 1, 1, 3], &device).require_grad();
        let out = grid_sample_3d(vol.clone(), pts.clone());
        let loss = (out * tensor::<5>(&weights, [n, c, points, 1, 1], &device)).sum();
        let grads = loss.backward();
        let grad_vol = to_vec(vol.grad(&grads).expect("volume gradient"));
        let grad_grid = to_vec(pts.grad(&grads).expect("grid gradient"));

        let (input, grid, weights) = (widen(&input), widen(&grid), widen(&weights));
        let loss = |v: &[f64], g: &[f64]| naive(v, shape, g).iter().zip(&weights).map(|(o, w)| o * w).sum::<f64>();
        let fd_vol = fd_gradient(|v| loss(v, &grid), &input, 1e-3);
        let fd_grid = fd_gradient(|g| loss(&input, g), &grid, 1e-3);
        assert!(max_abs_diff(&grad_vol, &fd_vol) < 1e-4, "volume gradient");
        assert!(max_abs_diff(&grad_grid, &fd_grid) < 1e-3, "grid gradient");
        assert!(fd_grid.iter().any(|g| g.abs() > 0.1), "the grid gradient must not be trivially zero");
        assert!(fd_grid.contains(&0.0), "some points must sit in the clamped border region");
    }
}
