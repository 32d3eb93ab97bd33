//! h_cam, the camera-frame 3-D decoder of the rendering network (paper §3.3; original
//! `latentfusion/recon/models.py: Photographer.camera_blocks`): a plain stack of 3-D blocks on the
//! latent resampled into the output camera's frustum (train.sh: `"256,256"`).

use crate::blocks::{BlockStack3d, BlockStack3dConfig};

/// h_cam: `[N, C, D, H, W]` → `[N, C_cam, D, H, W]`.
pub type CameraDecoder = BlockStack3d;

/// Configuration of [`CameraDecoder`].
pub type CameraDecoderConfig = BlockStack3dConfig;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::blocks::StackSpec;
    use burn::module::Module;
    use burn::tensor::{Device, Tensor};

    #[test]
    fn paper_camera_decoder_is_two_256_blocks() {
        let device = Device::flex();
        let decoder = CameraDecoderConfig::new(StackSpec::parse("256,256,256").expect("valid")).init(&device);
        assert_eq!(decoder.num_params(), 4 * (256 * 256 * 27 + 256)); // 7.08M
        let small = CameraDecoderConfig::new(StackSpec::parse("3,2").expect("valid")).init(&device);
        assert_eq!(small.forward(Tensor::zeros([2, 3, 4, 4, 4], &device)).dims(), [2, 2, 4, 4, 4]);
    }
}
