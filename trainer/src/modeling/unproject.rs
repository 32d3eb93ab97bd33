//! p↑, the 2-D → 3-D "deprojection" of the modeling network (paper §3.1; original
//! `latentfusion/modules/geometry.py: FactorProjection2d3d`): a 1×1 conv to C'·D channels, LReLU,
//! PixelNorm over all C'·D channels, then the channels are factored into C' features × D depths.

use crate::ops::leaky_relu;
use burn::config::Config;
use burn::module::Module;
use burn::tensor::{Device, Tensor};

use crate::blocks::{EqualizedConv2d, EqualizedConv2dConfig, LRELU_SLOPE, pixel_norm};

/// Configuration of [`Unproject`].
#[derive(Config, Debug)]
pub struct UnprojectConfig {
    /// Input channels (g_pix output width).
    pub channels_in: usize,
    /// Feature channels C' of the camera volume (first width of g_cam).
    pub channels_out: usize,
    /// Depth slices D of the camera volume (the original uses the feature map's side).
    pub depth: usize,
}

/// p↑: image features `[N, C, H, W]` → camera-frustum volume `[N, C', D, H, W]`.
#[derive(Module, Debug)]
pub struct Unproject {
    /// 1×1 conv `C → C'·D`.
    pub conv: EqualizedConv2d,
    /// C'.
    pub channels: usize,
    /// D.
    pub depth: usize,
}

impl UnprojectConfig {
    /// Builds the [`Unproject`].
    pub fn init(&self, device: &Device) -> Unproject {
        let conv = EqualizedConv2dConfig::new(self.channels_in, self.channels_out * self.depth, 1).init(device);
        Unproject { conv, channels: self.channels_out, depth: self.depth }
    }
}

impl Unproject {
    /// Lifts image features to a camera volume; channel `c'·D + d` becomes feature c' at depth d.
    ///
    /// # Shapes
    /// - `x`: `[N, C, H, W]`
    /// - output: `[N, C', D, H, W]`
    pub fn forward(&self, x: Tensor<4>) -> Tensor<5> {
        let [n, _, h, w] = x.dims();
        let x = pixel_norm(leaky_relu(self.conv.forward(x), LRELU_SLOPE)); // [N, C'·D, H, W]
        x.reshape([n, self.channels, self.depth, h, w])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::Distribution;

    #[test]
    fn unproject_factors_normalised_channels_into_features_and_depths() {
        let device = Device::flex();
        let unproject = UnprojectConfig::new(6, 3, 4).init(&device);
        let x = Tensor::<4>::random([2, 6, 5, 5], Distribution::Normal(0.0, 1.0), &device);
        let y = unproject.forward(x);
        assert_eq!(y.dims(), [2, 3, 4, 5, 5]);
        // PixelNorm ran over all C'·D = 12 channels before the reshape.
        let rms = y.reshape([2, 12, 5, 5]).powi_scalar(2).mean_dim(1).sqrt();
        let rms = rms.into_data().try_into_vec::<f32>().expect("f32 data");
        assert!(rms.iter().all(|v| (v - 1.0).abs() < 1e-4), "{rms:?}");
    }
}
