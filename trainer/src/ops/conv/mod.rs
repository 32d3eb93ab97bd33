//! Stride-1 "same" convolutions with bias (odd kernel k, zero padding k / 2), the only convolutions of
//! LatentFusion (original `EqualizedConv2d`/`EqualizedConv3d`). On the Flex device they run the
//! im2col + gemm kernels of [`kernel`] with their own backward (weight, bias and input gradients);
//! elsewhere Burn's `conv2d`/`conv3d`.
mod kernel;

use burn::backend::Flex;
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::NoCheckpointing;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::flex::FlexTensor;
use burn::tensor::Tensor;
use burn::tensor::module::{conv2d, conv3d};
use burn::tensor::ops::ConvOptions;

use super::flex::{AutodiffFlex, LoweredAll, flex_tensor, lift, lift_autodiff, lower, lower_all, values};
use kernel::ConvGeometry;

/// `conv2d(x, w, b)` with stride 1 and padding `k / 2` (PyTorch `F.conv2d(x, w, b, padding=k // 2)`).
///
/// # Shapes
/// - `x`: `[N, C_in, H, W]`, `weight`: `[C_out, C_in, k, k]` (k odd), `bias`: `[C_out]`
/// - output: `[N, C_out, H, W]`
pub fn conv2d_same(x: Tensor<4>, weight: Tensor<4>, bias: Tensor<1>) -> Tensor<4> {
    let ([n, c_in, h, w], [c_out, _, kh, kw]) = (x.dims(), weight.dims());
    let geometry = ConvGeometry { batch: n, c_in, c_out, dims: [1, h, w], kernel: [1, kh, kw] };
    match conv_flex(&x, &weight, &bias, geometry) {
        Some(y) => y,
        None => conv2d(x, weight, Some(bias), ConvOptions::new([1, 1], [kh / 2, kw / 2], [1, 1], 1)),
    }
}

/// `conv3d(x, w, b)` with stride 1 and padding `k / 2` (PyTorch `F.conv3d(x, w, b, padding=k // 2)`).
///
/// # Shapes
/// - `x`: `[N, C_in, D, H, W]`, `weight`: `[C_out, C_in, k, k, k]` (k odd), `bias`: `[C_out]`
/// - output: `[N, C_out, D, H, W]`
pub fn conv3d_same(x: Tensor<5>, weight: Tensor<5>, bias: Tensor<1>) -> Tensor<5> {
    let ([n, c_in, d, h, w], [c_out, _, kd, kh, kw]) = (x.dims(), weight.dims());
    let geometry = ConvGeometry { batch: n, c_in, c_out, dims: [d, h, w], kernel: [kd, kh, kw] };
    match conv_flex(&x, &weight, &bias, geometry) {
        Some(y) => y,
        None => conv3d(x, weight, Some(bias), ConvOptions::new([1; 3], [kd / 2, kh / 2, kw / 2], [1; 3], 1)),
    }
}

/// The convolution on the Flex kernels, or `None` off the Flex device.
fn conv_flex<const D: usize>(
    x: &Tensor<D>,
    weight: &Tensor<D>,
    bias: &Tensor<1>,
    g: ConvGeometry,
) -> Option<Tensor<D>> {
    let (x_shape, w_shape) = (x.dims().to_vec(), weight.dims().to_vec());
    assert!(
        w_shape[1] == g.c_in && bias.dims() == [g.c_out] && g.kernel.iter().all(|k| k % 2 == 1),
        "conv: weight {w_shape:?} and bias {:?} do not fit input {x_shape:?} (odd kernels only)",
        bias.dims()
    );
    let mut y_shape = x_shape.clone();
    y_shape[1] = g.c_out;
    Some(match lower_all([lower(x), lower(weight), lower(bias)])? {
        LoweredAll::Plain([x, w, b]) => {
            lift(flex_tensor(kernel::forward(&values(&x), &values(&w), Some(&values(&b)), &g), &y_shape))
        }
        LoweredAll::Autodiff([x, w, b]) => {
            let shapes = Shapes { x: x_shape, weight: w_shape, y: y_shape };
            lift_autodiff(conv_autodiff(x, w, b, g, shapes))
        }
    })
}

/// The tensor shapes of one convolution.
#[derive(Clone, Debug)]
struct Shapes {
    x: Vec<usize>,
    weight: Vec<usize>,
    y: Vec<usize>,
}

/// The forward on autodiff tensors, recording [`ConvBackward`].
fn conv_autodiff(x: AutodiffFlex, w: AutodiffFlex, b: AutodiffFlex, g: ConvGeometry, shapes: Shapes) -> AutodiffFlex {
    let y = kernel::forward(&values(x.primitive()), &values(w.primitive()), Some(&values(b.primitive())), &g);
    let y = flex_tensor(y, &shapes.y);
    match ConvBackward.prepare::<NoCheckpointing>([x.node(), w.node(), b.node()]).compute_bound().stateful() {
        OpsKind::Tracked(prep) => {
            // The input gradient needs the weight, the weight gradient the input.
            let state = ConvState {
                x: w.is_tracked().then(|| x.primitive().clone()),
                weight: x.is_tracked().then(|| w.primitive().clone()),
                geometry: g,
                shapes,
            };
            prep.finish(state, y)
        }
        OpsKind::UnTracked(prep) => prep.finish(y),
    }
}

/// What the backward of a convolution keeps from its forward.
#[derive(Clone, Debug)]
struct ConvState {
    x: Option<FlexTensor>,
    weight: Option<FlexTensor>,
    geometry: ConvGeometry,
    shapes: Shapes,
}

/// The backward of [`conv_autodiff`]: input, weight and bias gradients from the [`kernel`] functions.
#[derive(Debug)]
struct ConvBackward;

impl Backward<Flex, 3> for ConvBackward {
    type State = ConvState;

    fn backward(self, ops: Ops<ConvState, 3>, grads: &mut Gradients, _checkpointer: &mut Checkpointer) {
        let [node_x, node_w, node_b] = ops.parents;
        let (state, g) = (&ops.state, &ops.state.geometry);
        let grad: FlexTensor = grads.consume::<Flex>(&ops.node);
        let grad = values(&grad);
        if let (Some(node), Some(w)) = (node_x, &state.weight) {
            grads.register::<Flex>(node.id, flex_tensor(kernel::input_grad(&grad, &values(w), g), &state.shapes.x));
        }
        if let (Some(node), Some(x)) = (node_w, &state.x) {
            let dw = kernel::weight_grad(&values(x), &grad, g);
            grads.register::<Flex>(node.id, flex_tensor(dw, &state.shapes.weight));
        }
        if let Some(node) = node_b {
            grads.register::<Flex>(node.id, flex_tensor(kernel::bias_grad(&grad, g), &[g.c_out]));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::Device;
    use latentfusion_core::seed::rng;

    use crate::ops::reference::{max_abs_diff, tensor, to_vec, uniform};

    type Conv<const D: usize> = fn(Tensor<D>, Tensor<D>, Tensor<1>) -> Tensor<D>;

    /// Burn's `conv2d` with padding k / 2 (the reference).
    fn burn_conv2d(x: Tensor<4>, w: Tensor<4>, b: Tensor<1>) -> Tensor<4> {
        let k = w.dims()[2];
        conv2d(x, w, Some(b), ConvOptions::new([1, 1], [k / 2, k / 2], [1, 1], 1))
    }

    /// Burn's `conv3d` with padding k / 2 (the reference).
    fn burn_conv3d(x: Tensor<5>, w: Tensor<5>, b: Tensor<1>) -> Tensor<5> {
        let k = w.dims()[2];
        conv3d(x, w, Some(b), ConvOptions::new([1; 3], [k / 2; 3], [1; 3], 1))
    }

    /// Forward on the plain device, and the input, weight and bias gradients of `sum(y · r)` on the
    /// autodiff device, of `ours` against Burn's own convolution `reference`.
    fn check<const D: usize>(x_shape: [usize; D], w_shape: [usize; D], ours: Conv<D>, reference: Conv<D>) {
        let mut rng = rng(5, &[x_shape.iter().product::<usize>() as u64, w_shape[2] as u64]);
        let [x, w, b] =
            [x_shape.iter().product(), w_shape.iter().product(), w_shape[0]].map(|n| uniform(&mut rng, n, -1.0, 1.0));
        let mut y_shape = x_shape;
        y_shape[1] = w_shape[0];
        let r = uniform(&mut rng, y_shape.iter().product(), -1.0, 1.0);
        let plain = Device::flex();
        let forward = |conv: Conv<D>| {
            to_vec(conv(tensor(&x, x_shape, &plain), tensor(&w, w_shape, &plain), tensor(&b, [b.len()], &plain)))
        };
        let (got, want) = (forward(ours), forward(reference));
        assert!(max_abs_diff(&got, &want) < 1e-5, "forward {x_shape:?} * {w_shape:?}");

        let device = Device::flex().autodiff();
        let gradients = |conv: Conv<D>| {
            let (xt, wt) = (tensor(&x, x_shape, &device).require_grad(), tensor(&w, w_shape, &device).require_grad());
            let bt = tensor(&b, [b.len()], &device).require_grad();
            let grads = (conv(xt.clone(), wt.clone(), bt.clone()) * tensor(&r, y_shape, &device)).sum().backward();
            let grad = |t: Option<Vec<f64>>| t.expect("a gradient");
            [grad(xt.grad(&grads).map(to_vec)), grad(wt.grad(&grads).map(to_vec)), grad(bt.grad(&grads).map(to_vec))]
        };
        for (name, (got, want)) in
            ["input", "weight", "bias"].iter().zip(gradients(ours).iter().zip(gradients(reference)))
        {
            let scale = want.iter().fold(1.0f64, |m, v| m.max(v.abs()));
            assert!(max_abs_diff(got, &want) < 1e-5 * scale, "{name} gradient {x_shape:?} * {w_shape:?}");
        }
    }

    #[test]
    fn conv2d_same_matches_burn_forward_and_gradients() {
        check([2, 3, 9, 7], [4, 3, 3, 3], conv2d_same, burn_conv2d);
        check([3, 5, 4, 6], [2, 5, 1, 1], conv2d_same, burn_conv2d);
        check([1, 2, 70, 9], [3, 2, 3, 3], conv2d_same, burn_conv2d); // two im2col tiles
    }

    #[test]
    fn conv3d_same_matches_burn_forward_and_gradients() {
        check([2, 3, 4, 5, 6], [4, 3, 3, 3, 3], conv3d_same, burn_conv3d);
        check([1, 4, 3, 3, 3], [5, 4, 1, 1, 1], conv3d_same, burn_conv3d);
    }

    #[test]
    fn a_constant_input_needs_no_input_gradient() {
        let device = Device::flex().autodiff();
        let x = Tensor::<4>::ones([1, 2, 5, 5], &device);
        let w = Tensor::<4>::ones([3, 2, 3, 3], &device).require_grad();
        let b = Tensor::<1>::zeros([3], &device).require_grad();
        let grads = conv2d_same(x.clone(), w.clone(), b.clone()).sum().backward();
        assert!(x.grad(&grads).is_none());
        let dw = to_vec(w.grad(&grads).expect("weight gradient"));
        assert_eq!(dw[4], 25.0, "the centre tap sees every one of the 25 positions");
        assert_eq!(dw[0], 16.0, "a corner tap sees the 4 × 4 positions whose neighbour is inside");
        assert_eq!(to_vec(b.grad(&grads).expect("bias gradient")), [25.0; 3]);
    }
}
