//! Bilinear/trilinear 2× up- and downsampling with PyTorch's `align_corners=False` semantics
//! (`F.interpolate(scale_factor=2 or 0.5, mode="bilinear"/"trilinear")`), used between the U-Net levels of
//! the original LatentFusion (`latentfusion/modules/blocks.py`). Burn 0.22.1 has only 2-D `interpolate`;
//! the 3-D versions are two separable 2-D passes (trilinear = bilinear over (H, W), then linear over D).
use burn::tensor::Tensor;
use burn::tensor::module::{avg_pool2d, interpolate};
use burn::tensor::ops::{AvgPoolOptions, InterpolateMode, InterpolateOptions};

/// Bilinear resize to `out = [Ho, Wo]` with `align_corners = false` (PyTorch `F.interpolate(size=out,
/// mode="bilinear", align_corners=False)`, no antialiasing).
///
/// # Shapes
/// - `x`: `[N, C, H, W]` → `[N, C, Ho, Wo]`
pub fn resize_bilinear_2d(x: Tensor<4>, out: [usize; 2]) -> Tensor<4> {
    let options = InterpolateOptions::new(InterpolateMode::Bilinear).with_align_corners(false).with_output_size(out);
    interpolate(x, options)
}

/// Bilinear 2× upsampling, PyTorch `F.interpolate(scale_factor=2, mode="bilinear", align_corners=False)`.
///
/// # Shapes
/// - `x`: `[N, C, H, W]` → `[N, C, 2H, 2W]`
pub fn upsample2x_2d(x: Tensor<4>) -> Tensor<4> {
    let [_, _, h, w] = x.dims();
    resize_bilinear_2d(x, [2 * h, 2 * w])
}

/// Bilinear 2× downsampling, PyTorch `F.interpolate(scale_factor=0.5, mode="bilinear", align_corners=False)`,
/// which samples at the centre of each 2×2 block and therefore equals 2×2 average pooling (odd sizes drop
/// the last row/column, as PyTorch's `floor(H / 2)` output does).
///
/// # Shapes
/// - `x`: `[N, C, H, W]` → `[N, C, H / 2, W / 2]`
pub fn downsample2x_2d(x: Tensor<4>) -> Tensor<4> {
    avg_pool2d(x, AvgPoolOptions::new([2, 2]))
}

/// Trilinear 2× upsampling, PyTorch `F.interpolate(scale_factor=2, mode="trilinear", align_corners=False)`.
///
/// # Shapes
/// - `x`: `[N, C, D, H, W]` → `[N, C, 2D, 2H, 2W]`
pub fn upsample2x_3d(x: Tensor<5>) -> Tensor<5> {
    let [n, c, d, h, w] = x.dims();
    let planes = upsample2x_2d(x.reshape([n, c * d, h, w])); // [N, C·D, 2H, 2W]
    // Linear along D; the flattened (2H·2W) axis keeps its size, which is the identity at align_corners=false.
    let depth = resize_bilinear_2d(planes.reshape([n, c, d, 4 * h * w]), [2 * d, 4 * h * w]);
    depth.reshape([n, c, 2 * d, 2 * h, 2 * w])
}

/// Trilinear 2× downsampling, PyTorch `F.interpolate(scale_factor=0.5, mode="trilinear",
/// align_corners=False)` = 2×2×2 average pooling (odd sizes drop the last slice, as in PyTorch).
///
/// # Shapes
/// - `x`: `[N, C, D, H, W]` → `[N, C, D / 2, H / 2, W / 2]`
pub fn downsample2x_3d(x: Tensor<5>) -> Tensor<5> {
    let [n, c, d, h, w] = x.dims();
    let (oh, ow) = (h / 2, w / 2);
    let planes = downsample2x_2d(x.reshape([n, c * d, h, w])); // [N, C·D, H/2, W/2]
    let depth = avg_pool2d(planes.reshape([n, c, d, oh * ow]), AvgPoolOptions::new([2, 1])); // [N, C, D/2, ·]
    depth.reshape([n, c, d / 2, oh, ow])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ops::reference::{fd_gradient, max_abs_diff, tensor, to_vec, uniform, widen};
    use burn::tensor::Device;
    use latentfusion_core::seed::rng;

    /// Naive PyTorch `align_corners=False` (multi)linear resampling of `planes` row-major grids of size
    /// `dims` to `out`, with source index `max((dst + 0.5)·scale − 0.5, 0)` on axis `a` (`scale = scales[a]`:
    /// 1 / factor for `scale_factor`, in / out for `size`).
    fn naive(input: &[f64], dims: &[usize], out: &[usize], scales: &[f64]) -> Vec<f64> {
        let taps: Vec<Vec<[(usize, f64); 2]>> = (0..dims.len())
            .map(|a| {
                (0..out[a])
                    .map(|dst| {
                        let src = ((dst as f64 + 0.5) * scales[a] - 0.5).max(0.0);
                        let i0 = src.floor() as usize;
                        let f = src - i0 as f64;
                        [(i0, 1.0 - f), ((i0 + 1).min(dims[a] - 1), f)]
                    })
                    .collect()
            })
            .collect();
        let (in_len, out_len) = (dims.iter().product::<usize>(), out.iter().product::<usize>());
        let mut result = Vec::with_capacity(input.len() / in_len * out_len);
        for plane in input.chunks(in_len) {
            for o in 0..out_len {
                let mut acc = 0.0;
                for corner in 0..1usize << dims.len() {
                    let (mut idx, mut weight, mut rest) = (0, 1.0, o);
                    for a in (0..dims.len()).rev() {
                        let (i, w) = taps[a][rest % out[a]][(corner >> a) & 1];
                        rest /= out[a];
                        idx += i * dims[a..].iter().skip(1).product::<usize>();
                        weight *= w;
                    }
                    acc += weight * plane[idx];
                }
                result.push(acc);
            }
        }
        result
    }

    /// Compares `op` with [`naive`] forward (Flex) and its autodiff gradient of `sum(out · w)` with f64
    /// finite differences of the naive loop (Flex autodiff), on `N = 2, C = 3` planes of size `dims`.
    fn check<const D: usize>(op: fn(Tensor<D>) -> Tensor<D>, dims: &[usize], out: &[usize], scales: &[f64]) {
        let mut rng = rng(7, &[dims.len() as u64, out[0] as u64]);
        let shape: [usize; D] = std::array::from_fn(|i| if i < 2 { [2, 3][i] } else { dims[i - 2] });
        let input = uniform(&mut rng, shape.iter().product(), -1.0, 1.0);
        let expected = naive(&widen(&input), dims, out, scales);
        let got = op(tensor(&input, shape, &Device::flex()));
        let out_shape: [usize; D] = std::array::from_fn(|i| if i < 2 { shape[i] } else { out[i - 2] });
        assert_eq!(got.dims(), out_shape);
        assert!(max_abs_diff(&to_vec(got), &expected) < 1e-5, "forward {dims:?} -> {out:?}");

        let device = Device::flex().autodiff();
        let weights = uniform(&mut rng, expected.len(), -1.0, 1.0);
        let x = tensor(&input, shape, &device).require_grad();
        let loss = (op(x.clone()) * tensor(&weights, out_shape, &device)).sum();
        let grad = to_vec(x.grad(&loss.backward()).expect("input gradient"));
        let weights = widen(&weights);
        let loss = |v: &[f64]| naive(v, dims, out, scales).iter().zip(&weights).map(|(o, w)| o * w).sum::<f64>();
        assert!(max_abs_diff(&grad, &fd_gradient(loss, &widen(&input), 1e-3)) < 1e-4, "gradient {dims:?}");
    }

    /// Gradient of `sum(op(x))`: every input element receives the same total weight.
    fn sum_gradient<const D: usize>(op: fn(Tensor<D>) -> Tensor<D>, shape: [usize; D]) -> Vec<f64> {
        let x = Tensor::<D>::ones(shape, &Device::flex().autodiff()).require_grad();
        to_vec(x.grad(&op(x.clone()).sum().backward()).expect("input gradient"))
    }

    #[test]
    fn resample_2d_matches_naive_bilinear() {
        check(upsample2x_2d, &[3, 4], &[6, 8], &[0.5; 2]);
        check(downsample2x_2d, &[6, 4], &[3, 2], &[2.0; 2]);
        check(downsample2x_2d, &[5, 7], &[2, 3], &[2.0; 2]);
        check(|x| resize_bilinear_2d(x, [3, 9]), &[5, 4], &[3, 9], &[5.0 / 3.0, 4.0 / 9.0]);
    }

    #[test]
    fn resample_3d_matches_naive_trilinear() {
        check(upsample2x_3d, &[2, 3, 4], &[4, 6, 8], &[0.5; 3]);
        check(downsample2x_3d, &[4, 6, 2], &[2, 3, 1], &[2.0; 3]);
        check(downsample2x_3d, &[5, 4, 3], &[2, 2, 1], &[2.0; 3]);
    }

    #[test]
    fn resample_gradients_of_sum_are_uniform() {
        let uniform_at = |g: Vec<f64>, v: f64| g.iter().all(|x| (x - v).abs() < 1e-5);
        assert!(uniform_at(sum_gradient(upsample2x_2d, [1, 2, 3, 4]), 4.0));
        assert!(uniform_at(sum_gradient(downsample2x_2d, [1, 2, 4, 6]), 0.25));
        assert!(uniform_at(sum_gradient(upsample2x_3d, [1, 2, 3, 2, 4]), 8.0));
        assert!(uniform_at(sum_gradient(downsample2x_3d, [1, 2, 4, 2, 6]), 0.125));
    }
}
