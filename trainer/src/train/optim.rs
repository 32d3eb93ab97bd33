//! The optimizer side of a step: Adam with the configured betas and ε,
//! gradient scaling, and global-norm clipping over all parameters as PyTorch's
//! `clip_grad_norm_` (Burn's `GradientClipping::Norm` clips each tensor on its own).

use burn::module::{Module, ModuleVisitor, Param};
use burn::optim::{GradientsParams, ModuleOptimizer};
use burn::tensor::Tensor;

use super::config::TrainConfig;
use crate::ops::FusedAdam;

/// Adam as configured (no weight decay; clipping is done by [`clip_global_norm`]): Burn's Adam,
/// fused into one pass per parameter on the Flex device ([`FusedAdam`]).
pub fn adam(config: &TrainConfig) -> ModuleOptimizer {
    ModuleOptimizer::from(FusedAdam::new([config.betas[0] as f32, config.betas[1] as f32], config.epsilon as f32))
}

/// `‖g‖₂` over every parameter gradient of `module` in `grads` (as one vector).
pub fn global_norm<M: Module>(module: &M, grads: &GradientsParams) -> f64 {
    let mut visitor = SquaredNorm { grads, sum: None };
    module.visit(&mut visitor);
    visitor.sum.map_or(0.0, |s| f64::from(s.into_scalar::<f32>()).sqrt())
}

/// Multiplies every gradient of `module` in `grads` by `factor`.
pub fn scale_grads<M: Module>(module: &M, grads: GradientsParams, factor: f64) -> GradientsParams {
    let mut visitor = Scale { grads, factor };
    module.visit(&mut visitor);
    visitor.grads
}

/// Clips the global norm to `max_norm` (PyTorch: factor `max_norm / (‖g‖ + 1e-6)` when below 1);
/// returns the gradients and the norm before clipping.
pub fn clip_global_norm<M: Module>(
    module: &M,
    grads: GradientsParams,
    max_norm: Option<f64>,
) -> (GradientsParams, f64) {
    let norm = global_norm(module, &grads);
    match max_norm {
        Some(max) if norm.is_finite() && norm > max => (scale_grads(module, grads, max / (norm + 1e-6)), norm),
        _ => (grads, norm),
    }
}

struct SquaredNorm<'a> {
    grads: &'a GradientsParams,
    sum: Option<Tensor<1>>,
}

impl ModuleVisitor for SquaredNorm<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        if let Some(g) = self.grads.get::<D>(param.id) {
            let s = g.powi_scalar(2).sum();
            self.sum = Some(match self.sum.take() {
                Some(acc) => acc + s,
                None => s,
            });
        }
    }
}

struct Scale {
    grads: GradientsParams,
    factor: f64,
}

impl ModuleVisitor for Scale {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        if let Some(g) = self.grads.remove::<D>(param.id) {
            self.grads.register::<D>(param.id, g.mul_scalar(self.factor));
        }
    }
}

#[cfg(test)]
mod tests {
    use burn::module::Param;
    use burn::tensor::{Device, TensorData};

    use super::*;

    #[derive(Module, Debug)]
    struct Two {
        a: Param<Tensor<1>>,
        b: Param<Tensor<2>>,
    }

    fn two_with_grads(device: &Device) -> (Two, GradientsParams) {
        let ad = device.clone().autodiff();
        let a = Tensor::<1>::from_data(TensorData::new(vec![1.0f32, 2.0], [2]), &ad);
        let b = Tensor::<2>::from_data(TensorData::new(vec![0.5f32; 4], [2, 2]), &ad);
        let model = Two { a: Param::from_tensor(a), b: Param::from_tensor(b) };
        // loss = 3·Σa + 2·Σb²: ∂a = 3 (twice), ∂b = 4b = 2 (four times); ‖g‖ = √(18 + 16) = √34.
        let loss = model.a.val().sum().mul_scalar(3.0) + model.b.val().powi_scalar(2).sum().mul_scalar(2.0);
        let grads = GradientsParams::from_grads(loss.backward(), &model);
        (model, grads)
    }

    #[test]
    fn global_norm_spans_all_tensors_and_clipping_scales_uniformly() {
        let device = Device::flex();
        let (model, grads) = two_with_grads(&device);
        assert!((global_norm(&model, &grads) - 34f64.sqrt()).abs() < 1e-5);
        let (clipped, before) = clip_global_norm(&model, grads, Some(1.0));
        assert!((before - 34f64.sqrt()).abs() < 1e-5);
        assert!((global_norm(&model, &clipped) - 1.0).abs() < 1e-5);
        let a = clipped.get::<1>(model.a.id).unwrap().into_data().try_to_vec::<f32>().unwrap();
        let want = 3.0 / 34f32.sqrt();
        assert!(a.iter().all(|&x| (x - want).abs() < 1e-5), "{a:?}");
    }

    #[test]
    fn norm_below_the_limit_is_left_alone() {
        let device = Device::flex();
        let (model, grads) = two_with_grads(&device);
        let (kept, norm) = clip_global_norm(&model, grads, Some(100.0));
        assert!((global_norm(&model, &kept) - norm).abs() < 1e-6);
    }
}
