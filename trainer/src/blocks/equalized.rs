//! Equalized-learning-rate convolutions (Karras et al., ProGAN §4.1), as used by every layer of
//! LatentFusion (original `latentfusion/modules/equalized.py`).
//!
//! The weights are drawn from N(0, 1) and the He constant `sqrt(2 / fan_in)` is applied at run time,
//! so Adam sees parameters of unit scale; the bias is a separate, zero-initialised parameter. The
//! scale is folded into the weight before the convolution, which equals scaling the bias-free output.
//! (The original state-dict keys are `<name>.module.weight` and `<name>.bias`; here they are
//! `<name>.weight` and `<name>.bias`.)

use burn::config::Config;
use burn::module::{Initializer, Module, Param};
use burn::tensor::{Device, Tensor};

use crate::ops::{conv2d_same, conv3d_same};

/// Generates an equalized convolution of one spatial rank: its config, module, `init` and `forward`.
macro_rules! equalized_conv {
    ($(#[$doc:meta])* $name:ident, $config:ident, $conv:ident, rank $rank:literal, spatial $dims:literal) => {
        #[doc = concat!("Configuration of [`", stringify!($name), "`]: stride 1, padding `kernel_size / 2`.")]
        #[derive(Config, Debug)]
        pub struct $config {
            /// Input channels C_in.
            pub channels_in: usize,
            /// Output channels C_out.
            pub channels_out: usize,
            /// Kernel side k (odd; the kernel is k in every spatial axis).
            pub kernel_size: usize,
            /// Initialiser of the unscaled weight; N(0, 1) as in the original. Zeros for heads that must
            /// start at exactly 0 (the depth head).
            #[config(default = "Initializer::Normal { mean: 0.0, std: 1.0 }")]
            pub initializer: Initializer,
        }

        $(#[$doc])*
        #[derive(Module, Debug)]
        pub struct $name {
            /// Unscaled weight `[C_out, C_in, k, …]`, initialised N(0, 1).
            pub weight: Param<Tensor<$rank>>,
            /// Bias `[C_out]`, initialised to zero.
            pub bias: Param<Tensor<1>>,
            /// He constant `sqrt(2 / fan_in)`, fan_in = C_in · k^d (not a parameter).
            pub scale: f64,
            /// Zero padding on each side, `k / 2`.
            pub padding: usize,
        }

        impl $config {
            #[doc = concat!("Builds the [`", stringify!($name), "`]; panics on an even or zero kernel.")]
            pub fn init(&self, device: &Device) -> $name {
                assert!(
                    self.kernel_size % 2 == 1,
                    "equalized conv: kernel size {} must be odd",
                    self.kernel_size
                );
                let [c_in, c_out, k] = [self.channels_in, self.channels_out, self.kernel_size];
                let mut shape = [k; $rank];
                shape[0] = c_out;
                shape[1] = c_in;
                let fan_in = c_in * k.pow($dims);
                let fan_out = c_out * k.pow($dims);
                $name {
                    weight: self.initializer.init_with(shape, Some(fan_in), Some(fan_out), device),
                    bias: Initializer::Zeros.init_with([c_out], None, None, device),
                    scale: (2.0 / fan_in as f64).sqrt(),
                    padding: k / 2,
                }
            }
        }

        impl $name {
            /// Applies `conv(x, w · sqrt(2 / fan_in)) + b`.
            ///
            /// # Shapes
            /// - `x`: `[N, C_in, …spatial]`
            /// - output: `[N, C_out, …spatial]` (same spatial size: stride 1, padding k / 2)
            pub fn forward(&self, x: Tensor<$rank>) -> Tensor<$rank> {
                $conv(x, self.weight.val().mul_scalar(self.scale), self.bias.val())
            }
        }
    };
}

equalized_conv!(
    /// Equalized 2-D convolution (original `EqualizedConv2d`).
    EqualizedConv2d, EqualizedConv2dConfig, conv2d_same, rank 4, spatial 2
);
equalized_conv!(
    /// Equalized 3-D convolution (original `EqualizedConv3d`).
    EqualizedConv3d, EqualizedConv3dConfig, conv3d_same, rank 5, spatial 3
);

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::{TensorData, Tolerance};

    #[test]
    fn equalized_conv3d_scales_by_he_constant() {
        let device = Device::flex();
        // All-ones weights on an all-ones input: the centre voxel sums fan_in = 2 · 27 products.
        let conv = EqualizedConv3dConfig::new(2, 3, 3).with_initializer(Initializer::Ones).init(&device);
        let y = conv.forward(Tensor::ones([1, 2, 3, 3, 3], &device));
        assert_eq!(y.dims(), [1, 3, 3, 3, 3]);
        let centre = y.slice([0..1, 0..3, 1..2, 1..2, 1..2]).reshape([3]);
        let fan_in = 2.0 * 27.0_f32;
        let expected = (2.0 / fan_in).sqrt() * fan_in;
        centre.into_data().assert_approx_eq::<f32>(&TensorData::from([expected; 3]), Tolerance::relative(1e-5));
    }

    #[test]
    fn equalized_conv2d_scales_by_he_constant_and_keeps_size() {
        let device = Device::flex();
        let conv = EqualizedConv2dConfig::new(4, 2, 1).with_initializer(Initializer::Ones).init(&device);
        let y = conv.forward(Tensor::ones([2, 4, 5, 7], &device));
        assert_eq!(y.dims(), [2, 2, 5, 7]);
        let expected = (2.0_f32 / 4.0).sqrt() * 4.0;
        let values = y.into_data().try_into_vec::<f32>().expect("f32 data");
        assert!(values.iter().all(|v| (v - expected).abs() < 1e-5), "{values:?}");
    }

    #[test]
    fn equalized_conv_init_is_unit_normal_with_zero_bias() {
        let device = Device::flex();
        device.seed(3);
        let conv = EqualizedConv2dConfig::new(32, 32, 3).init(&device);
        let w = conv.weight.val().into_data().try_into_vec::<f32>().expect("f32 data");
        let n = w.len() as f32;
        let mean = w.iter().sum::<f32>() / n;
        let var = w.iter().map(|v| (v - mean).powi(2)).sum::<f32>() / n;
        assert!(mean.abs() < 0.05 && (var - 1.0).abs() < 0.1, "mean {mean} var {var}");
        let b = conv.bias.val().into_data().try_into_vec::<f32>().expect("f32 data");
        assert!(b.iter().all(|&v| v == 0.0));
        assert!((conv.scale - (2.0 / (32.0 * 9.0_f64)).sqrt()).abs() < 1e-12);
    }
}
