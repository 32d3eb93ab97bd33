//! R(ω) of the log-quaternion ω as differentiable tensor ops, in the half-angle convention of
//! [`latentfusion_core::rotation::qexp`] (original `three/quaternion.py: qexp`): q = (cos|ω|, sin|ω|·ω/|ω|).

use burn::tensor::Tensor;

/// Below this |ω| the Taylor series of sin|ω|/|ω| and cos|ω| in |ω|² replace the closed forms, so no
/// gradient divides by |ω| (their truncation error at the switch is |ω|⁶/720 ≈ 1e-15).
const SERIES_BELOW: f32 = 1e-2;

/// The rotation matrices `[B, 3, 3]` (row-major R, x_c = R x_o + t) of log-quaternions `omega` `[B, 3]`,
/// differentiable in ω everywhere, including ω = 0.
pub fn rotation_from_log_quat(omega: Tensor<2>) -> Tensor<3> {
    let b = omega.dims()[0];
    let theta2 = omega.clone().powi_scalar(2).sum_dim(1); // [B, 1] |ω|²
    let small = theta2.clone().lower_elem(SERIES_BELOW * SERIES_BELOW);
    // Closed forms with |ω| clamped away from 0: where the clamp is active the series is selected.
    let theta = theta2.clone().clamp_min(SERIES_BELOW * SERIES_BELOW).sqrt();
    let sinc = theta.clone().sin() / theta.clone();
    let cos = theta.cos();
    let theta4 = theta2.clone().powi_scalar(2);
    let sinc_series = theta2.clone().mul_scalar(-1.0 / 6.0).add_scalar(1.0) + theta4.clone().div_scalar(120.0);
    let cos_series = theta2.mul_scalar(-0.5).add_scalar(1.0) + theta4.div_scalar(24.0);
    let w = cos.mask_where(small.clone(), cos_series);
    let v = omega * sinc.mask_where(small, sinc_series); // [B, 3]
    let axis = |i: usize| v.clone().narrow(1, i, 1); // [B, 1]
    let (x, y, z) = (axis(0), axis(1), axis(2));
    let sq = |a: &Tensor<2>| a.clone().powi_scalar(2);
    let mul = |a: &Tensor<2>, b: &Tensor<2>| a.clone() * b.clone();
    let one_minus_twice = |s: Tensor<2>| s.mul_scalar(-2.0).add_scalar(1.0);
    let twice = |s: Tensor<2>| s.mul_scalar(2.0);
    let entries = vec![
        one_minus_twice(sq(&y) + sq(&z)),
        twice(mul(&x, &y) - mul(&w, &z)),
        twice(mul(&x, &z) + mul(&w, &y)),
        twice(mul(&x, &y) + mul(&w, &z)),
        one_minus_twice(sq(&x) + sq(&z)),
        twice(mul(&y, &z) - mul(&w, &x)),
        twice(mul(&x, &z) - mul(&w, &y)),
        twice(mul(&y, &z) + mul(&w, &x)),
        one_minus_twice(sq(&x) + sq(&y)),
    ];
    Tensor::cat(entries, 1).reshape([b, 3, 3])
}

#[cfg(test)]
mod tests {
    use burn::tensor::{Device, TensorData};
    use glam::Vec3;
    use latentfusion_core::Rigid;
    use latentfusion_core::rotation::qexp;

    use super::*;
    use crate::frame::values;

    fn omega(w: &[Vec3], device: &Device) -> Tensor<2> {
        let data: Vec<f32> = w.iter().flat_map(|v| v.to_array()).collect();
        Tensor::from_data(TensorData::new(data, [w.len(), 3]), device)
    }

    const CASES: [Vec3; 5] = [
        Vec3::ZERO,
        Vec3::new(1e-4, -2e-4, 5e-5),
        Vec3::new(0.006, 0.007, -0.004), // just below the series switch
        Vec3::new(0.3, -0.2, 0.5),
        Vec3::new(-1.2, 0.4, 0.9), // |ω| > π/2: rotation by more than 180°
    ];

    #[test]
    fn matches_core_qexp_and_glam() {
        let r = values(rotation_from_log_quat(omega(&CASES, &Device::flex())));
        for (i, w) in CASES.iter().enumerate() {
            let want = Rigid::from_quat(qexp(*w), Vec3::ZERO).rotation_rows();
            for (k, (got, want)) in r[9 * i..9 * i + 9].iter().zip(want.as_flattened()).enumerate() {
                assert!((got - want).abs() < 2e-6, "case {i} entry {k}: {got} vs {want}");
            }
        }
    }

    /// Autodiff gradient of Σ W ⊙ R(ω) for fixed weights W.
    fn gradient(w: Vec3, weights: &[f32; 9]) -> [f32; 3] {
        let device = Device::flex().autodiff();
        let x = omega(&[w], &device).require_grad();
        let wt = Tensor::<3>::from_data(TensorData::new(weights.to_vec(), [1, 3, 3]), &device);
        let grads = (rotation_from_log_quat(x.clone()) * wt).sum().backward();
        let g = values(x.grad(&grads).expect("gradient w.r.t. ω"));
        [g[0], g[1], g[2]]
    }

    /// The same from central differences of glam's matrix of core's qexp (an independent implementation).
    fn numeric_gradient(w: Vec3, weights: &[f32; 9], eps: f32) -> [f32; 3] {
        let loss = |w: Vec3| -> f64 {
            let rows = Rigid::from_quat(qexp(w), Vec3::ZERO).rotation_rows();
            rows.as_flattened().iter().zip(weights).map(|(r, k)| f64::from(r * k)).sum()
        };
        let axis = [Vec3::X, Vec3::Y, Vec3::Z];
        axis.map(|e| ((loss(w + e * eps) - loss(w - e * eps)) / (2.0 * f64::from(eps))) as f32)
    }

    const WEIGHTS: [f32; 9] = [0.3, -1.1, 0.7, 0.5, 0.2, -0.9, 1.3, -0.4, 0.8];

    #[test]
    fn gradients_match_finite_differences_including_near_zero() {
        for (i, w) in CASES.iter().enumerate() {
            let (got, want) = (gradient(*w, &WEIGHTS), numeric_gradient(*w, &WEIGHTS, 1e-3));
            for k in 0..3 {
                assert!(got[k].is_finite() && (got[k] - want[k]).abs() < 2e-3, "case {i}: {got:?} vs {want:?}");
            }
        }
    }

    #[test]
    fn gradient_at_zero_is_twice_the_cross_product_generator() {
        // R ≈ I + 2[ω]ₓ near 0, so ∂ΣW⊙R/∂ωₖ = 2 Σ W ⊙ [eₖ]ₓ: [e_x]ₓ has −1 at (1,2), +1 at (2,1), …
        let w = WEIGHTS;
        let want = [2.0 * (w[7] - w[5]), 2.0 * (w[2] - w[6]), 2.0 * (w[3] - w[1])];
        let got = gradient(Vec3::ZERO, &WEIGHTS);
        for k in 0..3 {
            assert!((got[k] - want[k]).abs() < 1e-5, "{got:?} vs {want:?}");
        }
    }
}
