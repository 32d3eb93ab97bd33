//! h_pix, the image decoder of the rendering network (paper §3.3; original
//! `latentfusion/recon/models.py: Photographer.image_decoder`): an asymmetric 2-D U-Net without input
//! or output conv (train.sh: 2 downs, 6 ups, `"256,D,512,D,512:512,U,512,U,512,U,256,U,196,U,128,U,64"`).
//! The output heads follow in [`super::Heads`].

use crate::blocks::{UNet2d, UNet2dConfig};

/// h_pix: Φ′ `[N, C, H, W]` → `[N, C_pix, S, S]`.
pub type PixelDecoder = UNet2d;

/// Configuration of [`PixelDecoder`] (leave `channels_in` and `channels_out` unset, as the original).
pub type PixelDecoderConfig = UNet2dConfig;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::blocks::UNetSpec;
    use burn::tensor::{Device, Tensor};

    #[test]
    fn pixel_decoder_upsamples_to_the_image() {
        let device = Device::flex();
        let spec = UNetSpec::parse("4,D,6,D,6:6,U,6,U,4,U,3,U,2").expect("valid");
        let decoder = PixelDecoderConfig::new(spec).init(&device);
        assert!(decoder.input_block.is_none() && decoder.output_block.is_none());
        assert_eq!(decoder.up_blocks[1].conv1.weight.dims()[1], 12, "one skip at up block 1");
        assert_eq!(decoder.forward(Tensor::zeros([3, 4, 4, 4], &device)).dims(), [3, 2, 16, 16]);
    }
}
