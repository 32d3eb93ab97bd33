//! Adam (Kingma & Ba 2015; paper §4 trains with it) as one pass over each parameter's values on the
//! Flex device: Burn's `Adam` runs about ten tensor ops per parameter, each a pass over memory and a
//! new buffer. Same arithmetic in the same f32 order as Burn's `AdaptiveMomentum`, same state
//! ([`AdamState`], so checkpoints of either load in the other); other devices run Burn's `Adam`.

use burn::optim::{Adam, AdamConfig, AdamState, AdaptiveMomentumState, LearningRate, Optimizer};
use burn::tensor::{Device, Tensor};
use rayon::prelude::*;

use super::flex::{Lowered, flex_tensor, into_values, lift, lower};

/// Elements per parallel task.
const CHUNK: usize = 1 << 15;

/// Adam without weight decay or AMSGrad, fused on Flex.
#[derive(Clone)]
pub struct FusedAdam {
    beta_1: f32,
    beta_2: f32,
    epsilon: f32,
    /// Burn's Adam of the same settings, for tensors off the Flex device.
    fallback: Adam,
}

impl FusedAdam {
    /// Adam with moment decays `betas` and `epsilon` (added to `√v̂`).
    pub fn new(betas: [f32; 2], epsilon: f32) -> Self {
        let config = AdamConfig::new().with_beta_1(betas[0]).with_beta_2(betas[1]).with_epsilon(epsilon);
        Self { beta_1: betas[0], beta_2: betas[1], epsilon, fallback: config.build() }
    }
}

impl Optimizer for FusedAdam {
    type State<const D: usize> = AdamState<D>;

    fn step<const D: usize>(
        &self,
        lr: LearningRate,
        tensor: Tensor<D>,
        grad: Tensor<D>,
        state: Option<AdamState<D>>,
    ) -> (Tensor<D>, Option<AdamState<D>>) {
        let lowered = match (lower(&tensor), lower(&grad), &state) {
            (Some(Lowered::Plain(p)), Some(Lowered::Plain(g)), None) => Some((p, g, None, 1)),
            (Some(Lowered::Plain(p)), Some(Lowered::Plain(g)), Some(s)) => {
                match (lower(&s.momentum.moment_1), lower(&s.momentum.moment_2)) {
                    (Some(Lowered::Plain(m)), Some(Lowered::Plain(v))) => {
                        Some((p, g, Some((m, v)), s.momentum.time + 1))
                    }
                    _ => None,
                }
            }
            _ => None,
        };
        let Some((param, g, moments, time)) = lowered else {
            return self.fallback.step(lr, tensor, grad, state);
        };
        let shape = tensor.dims();
        // Drop the other references to the buffers, so that they are updated in place.
        drop((tensor, grad, state));
        let (mut m, mut v) = match moments {
            Some((m, v)) => (into_values(m), into_values(v)),
            None => (vec![0.0; g.layout().num_elements()], vec![0.0; g.layout().num_elements()]),
        };
        let mut p = into_values(param);
        self.update(lr as f32, time, &mut p, &into_values(g), &mut m, &mut v);
        let state = AdamState::new(AdaptiveMomentumState::new(time, to_tensor(m, shape), to_tensor(v, shape)));
        (to_tensor(p, shape), Some(state))
    }

    fn to_device<const D: usize>(state: AdamState<D>, device: &Device) -> AdamState<D> {
        Adam::to_device(state, device)
    }
}

impl FusedAdam {
    /// One Adam step of `p` at step `time` (1-based; the moments start at zero at step 1), as Burn's
    /// `AdaptiveMomentum::transform` computes it:
    /// `m = β₁m + (1 − β₁)g`, `v = β₂v + (1 − β₂)g²`, `p −= lr · (m·c) / (√v + ε·√(1 − β₂ᵗ))` with
    /// `c = √(1 − β₂ᵗ) / (1 − β₁ᵗ)`.
    fn update(&self, lr: f32, time: usize, p: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32]) {
        let first = time == 1;
        let (b1, b2) = (self.beta_1, self.beta_2);
        let (f1, f2) = (1.0 - b1, 1.0 - b2);
        let bias_2 = (1.0 - b2.powi(time as i32)).sqrt();
        let combined = bias_2 / (1.0 - b1.powi(time as i32));
        let eps = self.epsilon * bias_2;
        p.par_chunks_mut(CHUNK)
            .zip(g.par_chunks(CHUNK))
            .zip(m.par_chunks_mut(CHUNK))
            .zip(v.par_chunks_mut(CHUNK))
            .for_each(|(((p, g), m), v)| {
                for (((p, &g), m), v) in p.iter_mut().zip(g).zip(m).zip(v) {
                    (*m, *v) = if first { (g * f1, g * g * f2) } else { (*m * b1 + g * f1, *v * b2 + g * g * f2) };
                    *p -= (*m * combined) / (v.sqrt() + eps) * lr;
                }
            });
    }
}

/// A plain Flex tensor of `shape` from its values.
fn to_tensor<const D: usize>(data: Vec<f32>, shape: [usize; D]) -> Tensor<D> {
    lift(flex_tensor(data, &shape))
}

#[cfg(test)]
mod tests {
    use burn::module::{Module, Param};
    use burn::optim::{GradientsParams, ModuleOptimizer};
    use burn::tensor::TensorData;

    use super::*;

    #[derive(Module, Debug)]
    struct Two {
        a: Param<Tensor<1>>,
        b: Param<Tensor<2>>,
    }

    fn model() -> Two {
        let device = Device::flex().autodiff();
        let a = Tensor::<1>::from_data(TensorData::new(vec![1.0f32, -2.0, 0.5], [3]), &device);
        let b = Tensor::<2>::from_data(TensorData::new(vec![0.25f32, 3.0, -1.5, 0.0], [2, 2]), &device);
        Two { a: Param::from_tensor(a), b: Param::from_tensor(b) }
    }

    /// Gradients of a loss whose gradient changes from step to step (Σ a³ + Σ sin(b)·step).
    fn grads(model: &Two, step: usize) -> GradientsParams {
        let loss = model.a.val().powi_scalar(3).sum() + model.b.val().sin().sum().mul_scalar(step as f64 + 1.0);
        GradientsParams::from_grads(loss.backward(), model)
    }

    fn values(model: &Two) -> Vec<f32> {
        let mut v = model.a.val().into_data().try_into_vec::<f32>().expect("f32");
        v.extend(model.b.val().into_data().try_into_vec::<f32>().expect("f32"));
        v
    }

    fn burn_adam() -> ModuleOptimizer {
        AdamConfig::new().with_beta_1(0.9).with_beta_2(0.99).with_epsilon(1e-8).init()
    }

    fn fused_adam() -> ModuleOptimizer {
        ModuleOptimizer::from(FusedAdam::new([0.9, 0.99], 1e-8))
    }

    #[test]
    fn fused_adam_takes_burns_steps_bit_for_bit() {
        let (mut ours, mut theirs) = (model(), model());
        let (mut fused, mut burn) = (fused_adam(), burn_adam());
        for step in 0..4 {
            ours = fused.step(1e-2, ours.clone(), grads(&ours, step));
            theirs = burn.step(1e-2, theirs.clone(), grads(&theirs, step));
            assert_eq!(values(&ours), values(&theirs), "step {step}");
        }
    }

    #[test]
    fn fused_adam_resumes_from_a_burn_adam_record() {
        let (mut ours, mut theirs) = (model(), model());
        let mut burn = burn_adam();
        for step in 0..2 {
            theirs = burn.step(1e-2, theirs.clone(), grads(&theirs, step));
        }
        ours = ours.load_record(theirs.clone().into_record());
        let mut fused = fused_adam().load_record(burn.to_record());
        ours = fused.step(1e-2, ours.clone(), grads(&ours, 2));
        theirs = burn.step(1e-2, theirs.clone(), grads(&theirs, 2));
        assert_eq!(values(&ours), values(&theirs));
    }
}
