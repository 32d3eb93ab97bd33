//! Pixel-wise feature normalisation (Karras et al., ProGAN §4.2), the only normalisation in
//! LatentFusion (original `latentfusion/modules/__init__.py: PixelNorm`).

use burn::tensor::Tensor;

/// ε inside the square root, as in the original.
pub const PIXEL_NORM_EPS: f64 = 1e-8;

/// Normalises every spatial position to unit RMS over channels: `x / sqrt(mean_c x² + 1e-8)`.
///
/// # Shapes
/// - `x`: `[N, C, …spatial]` (any rank ≥ 2; channels on axis 1)
/// - output: same as `x`
pub fn pixel_norm<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    let mean_square = x.clone().powi_scalar(2).mean_dim(1); // [N, 1, …spatial]
    x / mean_square.add_scalar(PIXEL_NORM_EPS).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::{Device, Distribution};

    #[test]
    fn pixel_norm_gives_unit_rms_over_channels() {
        let device = Device::flex();
        device.seed(1);
        let x = Tensor::<5>::random([2, 6, 3, 4, 5], Distribution::Normal(0.5, 3.0), &device);
        let rms = pixel_norm(x).powi_scalar(2).mean_dim(1).sqrt(); // [2, 1, 3, 4, 5]
        let values = rms.into_data().try_into_vec::<f32>().expect("f32 data");
        assert_eq!(values.len(), 2 * 3 * 4 * 5);
        assert!(values.iter().all(|v| (v - 1.0).abs() < 1e-5), "{values:?}");
    }

    #[test]
    fn pixel_norm_divides_each_position_by_its_own_rms() {
        let device = Device::flex();
        // One position with channels (3, 4): rms = sqrt(12.5).
        let x = Tensor::<4>::from_floats([[[[3.0]], [[4.0]]]], &device);
        let y = pixel_norm(x).into_data().try_into_vec::<f32>().expect("f32 data");
        let rms = 12.5_f32.sqrt();
        assert!((y[0] - 3.0 / rms).abs() < 1e-6 && (y[1] - 4.0 / rms).abs() < 1e-6, "{y:?}");
    }
}
