//! g_cam, the camera-frame 3-D encoder of the modeling network (paper §3.1; original
//! `latentfusion/recon/models.py: Sculptor.camera_blocks`). In the original it is a plain stack of
//! 3-D blocks, not a U-Net; train.sh: `"64,128,256"` (Block3d 64→128, 128→256).

use crate::blocks::{BlockStack3d, BlockStack3dConfig};

/// g_cam: `[N, C', D, H, W]` → `[N, C_cam, D, H, W]` in the camera frustum.
pub type CameraEncoder = BlockStack3d;

/// Configuration of [`CameraEncoder`].
pub type CameraEncoderConfig = BlockStack3dConfig;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::blocks::StackSpec;
    use burn::module::Module;
    use burn::tensor::{Device, Tensor};

    #[test]
    fn train_sh_camera_encoder_is_two_blocks() {
        let device = Device::flex();
        let encoder = CameraEncoderConfig::new(StackSpec::parse("64,128,256").expect("valid")).init(&device);
        let block = |i: usize, o: usize| i * o * 27 + o + o * o * 27 + o;
        assert_eq!(encoder.num_params(), block(64, 128) + block(128, 256)); // 3.32M
        let small = CameraEncoderConfig::new(StackSpec::parse("2,3").expect("valid")).init(&device);
        assert_eq!(small.forward(Tensor::zeros([2, 2, 4, 4, 4], &device)).dims(), [2, 3, 4, 4, 4]);
    }
}
