//! p↓, the 3-D → 2-D projection of the rendering network (paper §3.3; original
//! `latentfusion/modules/geometry.py: FactorProjection3d2d`): the C features × D depths of the camera
//! volume are flattened into C·D channels, then a 1×1 conv, LReLU and PixelNorm. Its output Φ′ is
//! also the feature of the latent loss.

use crate::ops::leaky_relu;
use burn::config::Config;
use burn::module::Module;
use burn::tensor::{Device, Tensor};

use crate::blocks::{EqualizedConv2d, EqualizedConv2dConfig, LRELU_SLOPE, pixel_norm};

/// Configuration of [`Project`].
#[derive(Config, Debug)]
pub struct ProjectConfig {
    /// Feature channels C of the camera volume (h_cam output width).
    pub channels_in: usize,
    /// Depth slices D of the camera volume.
    pub depth: usize,
    /// Output channels (first width of h_pix).
    pub channels_out: usize,
}

/// p↓: camera volume `[N, C, D, H, W]` → image features Φ′ `[N, C_out, H, W]`.
#[derive(Module, Debug)]
pub struct Project {
    /// 1×1 conv `C·D → C_out`.
    pub conv: EqualizedConv2d,
}

impl ProjectConfig {
    /// Builds the [`Project`].
    pub fn init(&self, device: &Device) -> Project {
        Project { conv: EqualizedConv2dConfig::new(self.channels_in * self.depth, self.channels_out, 1).init(device) }
    }
}

impl Project {
    /// Projects a camera volume to image features; feature c at depth d becomes channel `c·D + d`.
    ///
    /// # Shapes
    /// - `x`: `[N, C, D, H, W]`
    /// - output: `[N, C_out, H, W]`
    pub fn forward(&self, x: Tensor<5>) -> Tensor<4> {
        let [n, c, d, h, w] = x.dims();
        let x = x.reshape([n, c * d, h, w]);
        pixel_norm(leaky_relu(self.conv.forward(x), LRELU_SLOPE))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::module::Param;
    use burn::tensor::{TensorData, Tolerance};

    #[test]
    fn project_flattens_features_and_depths_into_channels() {
        let device = Device::flex();
        let mut project = ProjectConfig::new(2, 3, 2).init(&device);
        // Output 0 reads channel 1·D + 2 (feature 1, depth 2), output 1 reads channel 0·D + 1.
        let mut weight = [0.0_f32; 12];
        weight[5] = 1.0;
        weight[6 + 1] = 1.0;
        let weight = Tensor::<1>::from_floats(weight, &device).reshape([2, 6, 1, 1]);
        project.conv.weight = Param::from_tensor(weight);
        // x[feature c, depth d] = c·3 + d + 1.
        let values: Vec<f32> = (0..6).map(|i| i as f32 + 1.0).collect();
        let x = Tensor::<1>::from_floats(values.as_slice(), &device).reshape([1, 2, 3, 1, 1]);
        let y = project.forward(x);
        assert_eq!(y.dims(), [1, 2, 1, 1]);
        // PixelNorm over the two outputs (6, 2)·scale: (6, 2) / sqrt(20).
        let rms = 20.0_f32.sqrt();
        let expected = TensorData::from([[[[6.0 / rms]], [[2.0 / rms]]]]);
        y.into_data().assert_approx_eq::<f32>(&expected, Tolerance::absolute(1e-5));
    }
}
