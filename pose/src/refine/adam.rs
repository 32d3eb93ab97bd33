//! Adam (Kingma & Ba 2015) on one candidate's parameters, written out as `torch.optim.Adam` computes it
//! (bias-corrected moments, ε added to √v̂; the original refines each candidate with its own Adam).

/// β₁, the decay of the first moment.
const BETA1: f32 = 0.9;
/// β₂, the decay of the second moment.
const BETA2: f32 = 0.999;
/// ε added to √v̂ (torch's default).
const EPS: f32 = 1e-8;

/// The moment estimates of `N` parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct Adam<const N: usize> {
    m: [f32; N],
    v: [f32; N],
    steps: i32,
}

impl<const N: usize> Default for Adam<N> {
    fn default() -> Self {
        Adam { m: [0.0; N], v: [0.0; N], steps: 0 }
    }
}

impl<const N: usize> Adam<N> {
    /// One step with learning rate `lr`: m ← β₁m + (1−β₁)g, v ← β₂v + (1−β₂)g²,
    /// p ← p − lr·m̂/(√v̂ + ε) with m̂ = m/(1−β₁ᵗ), v̂ = v/(1−β₂ᵗ).
    pub fn step(&mut self, params: &mut [f32; N], grad: &[f32; N], lr: f32) {
        self.steps += 1;
        let (c1, c2) = (1.0 - BETA1.powi(self.steps), 1.0 - BETA2.powi(self.steps));
        for i in 0..N {
            self.m[i] = BETA1 * self.m[i] + (1.0 - BETA1) * grad[i];
            self.v[i] = BETA2 * self.v[i] + (1.0 - BETA2) * grad[i] * grad[i];
            params[i] -= lr * (self.m[i] / c1) / ((self.v[i] / c2).sqrt() + EPS);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_steps_match_the_hand_computed_values() {
        let mut adam = Adam::<2>::default();
        let mut p = [0.5, -1.0];
        // Step 1: m̂ = g, v̂ = g², so each parameter moves by lr·sign(g).
        adam.step(&mut p, &[1.0, -0.001], 0.01);
        assert!((p[0] - 0.49).abs() < 1e-7 && (p[1] + 0.99).abs() < 1e-6, "{p:?}");
        // Step 2, parameter 0 with g = −2: m = 0.09 − 0.2 = −0.11, v = 0.000999 + 0.004 = 0.004999,
        // m̂ = −0.11/0.19 = −0.578947, v̂ = 0.004999/0.001999 = 2.500750, √v̂ = 1.581376:
        // p = 0.49 + 0.01·0.578947/1.581376 = 0.49366104. Parameter 1 with g = 0: m = −0.00009,
        // v = 9.99e-10, m̂ = −0.000473684, √v̂ = 0.000706930: p = −0.9900001 + 0.01·0.670059 = −0.98329961.
        adam.step(&mut p, &[-2.0, 0.0], 0.01);
        assert!((p[0] - 0.493_661_04).abs() < 1e-6, "{p:?}");
        assert!((p[1] + 0.983_299_6).abs() < 1e-6, "{p:?}");
    }

    #[test]
    fn the_step_size_does_not_depend_on_the_gradient_scale() {
        let run = |scale: f32| {
            let (mut adam, mut p) = (Adam::<1>::default(), [0.0]);
            for g in [0.3, -0.1, 0.2] {
                adam.step(&mut p, &[g * scale], 0.01);
            }
            p[0]
        };
        assert!((run(1.0) - run(1000.0)).abs() < 1e-6);
        assert!(run(1.0) < 0.0, "moves against the mean gradient");
    }
}
