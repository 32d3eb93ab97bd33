//! Test-only helpers shared by the op tests: tensors from/to `Vec`s, seeded random data, and f64 central
//! finite differences against the naive reference loops.
use burn::tensor::{Device, Tensor, TensorData};
use latentfusion_core::seed::Rng;
use rand::Rng as _;

/// `len` values drawn uniformly from `[lo, hi)`.
pub fn uniform(rng: &mut Rng, len: usize, lo: f32, hi: f32) -> Vec<f32> {
    (0..len).map(|_| rng.random_range(lo..hi)).collect()
}

/// A float tensor of the given shape holding `data` (row-major).
pub fn tensor<const D: usize>(data: &[f32], shape: [usize; D], device: &Device) -> Tensor<D> {
    Tensor::from_data(TensorData::new(data.to_vec(), shape), device)
}

/// The tensor's values, row-major, widened to f64.
pub fn to_vec<const D: usize>(t: Tensor<D>) -> Vec<f64> {
    widen(&t.into_data().try_into_vec::<f32>().expect("f32 tensor"))
}

/// Widens f32 values to f64.
pub fn widen(v: &[f32]) -> Vec<f64> {
    v.iter().map(|&x| f64::from(x)).collect()
}

/// Largest absolute element-wise difference (panics on a length mismatch).
pub fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len(), "length mismatch");
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

/// Central finite-difference gradient of `f` at `x` with step `h`.
pub fn fd_gradient(f: impl Fn(&[f64]) -> f64, x: &[f64], h: f64) -> Vec<f64> {
    let mut x = x.to_vec();
    (0..x.len())
        .map(|i| {
            let x0 = x[i];
            x[i] = x0 + h;
            let up = f(&x);
            x[i] = x0 - h;
            let down = f(&x);
            x[i] = x0;
            (up - down) / (2.0 * h)
        })
        .collect()
}
