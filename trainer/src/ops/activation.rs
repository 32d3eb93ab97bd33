//! LeakyReLU, the activation of every block (original `relu_slope=0.2`), with its own backward on the
//! Flex autodiff device: Burn composes it of a comparison, a product and a mask (three passes and
//! buffers forward, as many backward); here one pass each way, with the same values
//! (`x < 0 ? s·x : x`, gradient `x < 0 ? s·g : g`).

use burn::backend::Flex;
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::NoCheckpointing;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::flex::FlexTensor;
use burn::tensor::Tensor;
use rayon::prelude::*;

use super::flex::{AutodiffFlex, Lowered, flex_tensor, lift_autodiff, lower, values};

/// Elements per parallel task.
const CHUNK: usize = 1 << 14;

/// `x` where `x ≥ 0`, `slope · x` where `x < 0` (Burn's `activation::leaky_relu`).
///
/// # Shapes
/// - `x`: any; output: the same
pub fn leaky_relu<const D: usize>(x: Tensor<D>, slope: f64) -> Tensor<D> {
    match lower(&x) {
        Some(Lowered::Autodiff(x)) => lift_autodiff(leaky_relu_autodiff(x, slope as f32)),
        _ => burn::tensor::activation::leaky_relu(x, slope),
    }
}

/// `f(x, other)` element by element over matching chunks, on the rayon pool.
fn map2(x: &[f32], other: &[f32], f: impl Fn(f32, f32) -> f32 + Sync) -> Vec<f32> {
    let mut out = vec![0.0; x.len()];
    out.par_chunks_mut(CHUNK).zip(x.par_chunks(CHUNK).zip(other.par_chunks(CHUNK))).for_each(|(out, (x, o))| {
        out.iter_mut().zip(x.iter().zip(o)).for_each(|(out, (&x, &o))| *out = f(x, o));
    });
    out
}

fn leaky_relu_autodiff(x: AutodiffFlex, slope: f32) -> AutodiffFlex {
    let shape = x.primitive().layout().shape().to_vec();
    let input = values(x.primitive());
    let y = flex_tensor(map2(&input, &input, |v, _| if v < 0.0 { v * slope } else { v }), &shape);
    match LeakyReluBackward.prepare::<NoCheckpointing>([x.node()]).compute_bound().stateful() {
        OpsKind::Tracked(prep) => prep.finish((x.primitive().clone(), slope), y),
        OpsKind::UnTracked(prep) => prep.finish(y),
    }
}

/// The backward of [`leaky_relu_autodiff`]; keeps the input and the slope.
#[derive(Debug)]
struct LeakyReluBackward;

impl Backward<Flex, 1> for LeakyReluBackward {
    type State = (FlexTensor, f32);

    fn backward(self, ops: Ops<(FlexTensor, f32), 1>, grads: &mut Gradients, _checkpointer: &mut Checkpointer) {
        let [node] = ops.parents;
        let grad: FlexTensor = grads.consume::<Flex>(&ops.node);
        let (x, slope) = &ops.state;
        if let Some(node) = node {
            let dx = map2(&values(x), &values(&grad), |x, g| if x < 0.0 { g * slope } else { g });
            grads.register::<Flex>(node.id, flex_tensor(dx, x.layout().shape()));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::Device;

    use crate::ops::reference::{tensor, to_vec};

    #[test]
    fn leaky_relu_gives_burns_values_and_gradients() {
        let x = [-2.0f32, -0.0, 0.0, 0.5, -1e-3, 3.0];
        let g = [1.0f32, 2.0, -1.0, 0.25, 4.0, -3.0];
        let device = Device::flex().autodiff();
        let run = |f: fn(Tensor<1>, f64) -> Tensor<1>| {
            let xt = tensor(&x, [6], &device).require_grad();
            let y = f(xt.clone(), 0.2);
            let grads = (y.clone() * tensor(&g, [6], &device)).sum().backward();
            (to_vec(y), to_vec(xt.grad(&grads).expect("input gradient")))
        };
        assert_eq!(run(leaky_relu), run(burn::tensor::activation::leaky_relu));
    }
}
