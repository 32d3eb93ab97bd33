//! Trilinear 3-D `grid_sample` with border padding (PyTorch `F.grid_sample(input_5d, grid, mode="bilinear",
//! padding_mode="border", align_corners=False)`), which Burn 0.22.1 lacks. LatentFusion uses it to resample
//! object volumes between camera and object frames (paper §4.1–4.2, original `latentfusion/modules/geometry.py`:
//! `CameraToObjectTransform`, `ObjectToCameraTransform`) and, in pose refinement, differentiates through the grid.
//! On the Flex device it runs the kernel of [`kernel`] with its own backward; elsewhere the same arithmetic
//! composed of differentiable Burn ops.
mod kernel;

use std::sync::Arc;

use burn::backend::Flex;
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::NoCheckpointing;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::flex::FlexTensor;
use burn::tensor::{Int, Tensor};

use super::flex::{AutodiffFlex, LoweredAll, flex_tensor, lift, lift_autodiff, lower, lower_all, values};
use kernel::Taps;

/// Samples `input` at the normalised points of `grid` with trilinear interpolation, border padding and
/// `align_corners = false`, exactly as PyTorch's `F.grid_sample` on 5-D tensors.
///
/// Grid point `(x, y, z)` in `[-1, 1]` addresses the volume's corners: `x` indexes W, `y` H and `z` D; the
/// voxel coordinate is `ix = ((x + 1)·W − 1) / 2`, clamped to `[0, W − 1]` (border padding). On an
/// autodiff device gradients reach both `input` and `grid` (as in PyTorch, zero for the grid where the
/// clamp is active).
///
/// # Shapes
/// - `input`: `[N, C, D, H, W]`
/// - `grid`: `[N, Do, Ho, Wo, 3]`
/// - output: `[N, C, Do, Ho, Wo]`
pub fn grid_sample_3d(input: Tensor<5>, grid: Tensor<5>) -> Tensor<5> {
    let [n, c, d, h, w] = input.dims();
    let [gn, od, oh, ow, three] = grid.dims();
    assert!(gn == n && three == 3, "grid_sample_3d: grid {:?} does not fit input {:?}", grid.dims(), input.dims());
    let shape = Shape { channels: c, volume: [d, h, w], output: [n, c, od, oh, ow], grid: grid.dims() };
    match lower_all([lower(&input), lower(&grid)]) {
        Some(LoweredAll::Plain([input, grid])) => {
            let taps = Taps::new(&values(&grid), shape.volume, n);
            lift(flex_tensor(taps.forward(&values(&input), c), &shape.output))
        }
        Some(LoweredAll::Autodiff([input, grid])) => lift_autodiff(sample_autodiff(input, grid, shape)),
        None => composed(input, grid),
    }
}

/// The shapes of one `grid_sample_3d`.
#[derive(Clone, Debug)]
struct Shape {
    channels: usize,
    volume: [usize; 3],
    output: [usize; 5],
    grid: [usize; 5],
}

/// The kernel's forward on autodiff tensors, recording [`SampleBackward`] with the taps.
fn sample_autodiff(input: AutodiffFlex, grid: AutodiffFlex, shape: Shape) -> AutodiffFlex {
    let taps = Taps::new(&values(grid.primitive()), shape.volume, shape.output[0]);
    let out = flex_tensor(taps.forward(&values(input.primitive()), shape.channels), &shape.output);
    match SampleBackward.prepare::<NoCheckpointing>([input.node(), grid.node()]).compute_bound().stateful() {
        OpsKind::Tracked(prep) => {
            // The grid gradient needs the input values; the input gradient only the taps.
            let input = grid.is_tracked().then(|| input.primitive().clone());
            prep.finish(SampleState { taps: Arc::new(taps), input, shape }, out)
        }
        OpsKind::UnTracked(prep) => prep.finish(out),
    }
}

/// What the backward of a `grid_sample_3d` keeps: the taps of the forward and, for the grid
/// gradient, the input.
#[derive(Clone, Debug)]
struct SampleState {
    taps: Arc<Taps>,
    input: Option<FlexTensor>,
    shape: Shape,
}

/// The backward of [`sample_autodiff`].
#[derive(Debug)]
struct SampleBackward;

impl Backward<Flex, 2> for SampleBackward {
    type State = SampleState;

    fn backward(self, ops: Ops<SampleState, 2>, grads: &mut Gradients, _checkpointer: &mut Checkpointer) {
        let [node_input, node_grid] = ops.parents;
        let state = &ops.state;
        let grad: FlexTensor = grads.consume::<Flex>(&ops.node);
        let (grad, c) = (values(&grad), state.shape.channels);
        if let Some(node) = node_input {
            let [n, ..] = state.shape.output;
            let [d, h, w] = state.shape.volume;
            grads.register::<Flex>(node.id, flex_tensor(state.taps.input_grad(&grad, c), &[n, c, d, h, w]));
        }
        if let (Some(node), Some(input)) = (node_grid, &state.input) {
            let grid_grad = state.taps.grid_grad(&values(input), &grad, c);
            grads.register::<Flex>(node.id, flex_tensor(grid_grad, &state.shape.grid));
        }
    }
}

/// [`grid_sample_3d`] from differentiable Burn ops (one `select` on a channel-last table for all eight
/// corners), for devices without the kernel.
fn composed(input: Tensor<5>, grid: Tensor<5>) -> Tensor<5> {
    let [n, c, d, h, w] = input.dims();
    let [_, od, oh, ow, _] = grid.dims();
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

    /// Forward, input gradient and grid gradient of `sample` for `sum(out · weights)`, on `device`.
    fn sample_and_gradients(
        sample: fn(Tensor<5>, Tensor<5>) -> Tensor<5>,
        [input, grid, weights]: [&[f32]; 3],
        shape: [usize; 5],
        points: usize,
    ) -> [Vec<f64>; 3] {
        let device = Device::flex().autodiff();
        let [n, c, ..] = shape;
        let vol = tensor::<5>(input, shape, &device).require_grad();
        let pts = tensor::<5>(grid, [n, points, 1, 1, 3], &device).require_grad();
        let out = sample(vol.clone(), pts.clone());
        let grads = (out.clone() * tensor::<5>(weights, [n, c, points, 1, 1], &device)).sum().backward();
        [
            to_vec(out),
            to_vec(vol.grad(&grads).expect("volume gradient")),
            to_vec(pts.grad(&grads).expect("grid gradient")),
        ]
    }

    #[test]
    fn the_flex_kernel_gives_the_composed_ops_values_and_gradients() {
        let mut rng = rng(4, &[]);
        let shape = [2, 5, 4, 6, 3];
        let [n, c, d, h, w] = shape;
        let points = 40;
        let input = uniform(&mut rng, shape.iter().product(), -1.0, 1.0);
        let grid = random_grid(&mut rng, n * points, [d, h, w], 0.0);
        let weights = uniform(&mut rng, n * c * points, -1.0, 1.0);
        let data = [&input[..], &grid[..], &weights[..]];
        let [out, grad_vol, grad_grid] = sample_and_gradients(grid_sample_3d, data, shape, points);
        let [want_out, want_vol, want_grid] = sample_and_gradients(composed, data, shape, points);
        assert_eq!(out, want_out, "the same arithmetic in the same order");
        assert_eq!(grad_vol, want_vol, "the same scatter order");
        assert!(max_abs_diff(&grad_grid, &want_grid) < 1e-5, "grid gradient");
        let plain = grid_sample_3d(
            tensor(&input, shape, &Device::flex()),
            tensor(&grid, [n, points, 1, 1, 3], &Device::flex()),
        );
        assert_eq!(to_vec(plain), want_out, "plain and autodiff devices agree");
    }
}
