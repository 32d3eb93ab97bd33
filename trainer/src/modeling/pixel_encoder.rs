//! g_pix, the image encoder of the modeling network (paper §3.1 "Modeling"; original
//! `latentfusion/recon/models.py: Sculptor.image_encoder`): an asymmetric 2-D U-Net over the
//! concatenated input channels [RGB, (depth), mask], with a 1×1 input conv.

use burn::config::Config;
use burn::module::Module;
use burn::tensor::{Device, Tensor};

use crate::blocks::{UNet2d, UNet2dConfig, UNetSpec};

/// Configuration of [`PixelEncoder`].
#[derive(Config, Debug)]
pub struct PixelEncoderConfig {
    /// The U-Net (train.sh: `"64,D,128,D,196,D,256,D,512,D,512,D,512:512,U,512,U,256"`).
    pub spec: UNetSpec,
    /// Whether a normalised depth channel is fed between colour and mask (original `input_depth`;
    /// train.sh trains without it).
    #[config(default = false)]
    pub input_depth: bool,
}

/// g_pix: 2-D features of each input view.
#[derive(Module, Debug)]
pub struct PixelEncoder {
    /// The U-Net, with a 1×1 input conv from the 4 or 5 input channels.
    pub unet: UNet2d,
    /// Whether a depth channel is expected.
    pub input_depth: bool,
}

impl PixelEncoderConfig {
    /// Input channels: RGB (3) + mask (1) + optional depth (1).
    pub fn channels_in(&self) -> usize {
        4 + usize::from(self.input_depth)
    }

    /// Builds the [`PixelEncoder`].
    pub fn init(&self, device: &Device) -> PixelEncoder {
        let unet = UNet2dConfig::new(self.spec.clone()).with_channels_in(Some(self.channels_in())).init(device);
        PixelEncoder { unet, input_depth: self.input_depth }
    }
}

impl PixelEncoder {
    /// Encodes views given as colour in [−1, 1], mask in {−1, 1} and (if configured) normalised depth.
    /// The channel order [RGB, depth, mask] is the original's. Panics if `depth` is given without
    /// `input_depth` or missing with it (a programming error).
    ///
    /// # Shapes
    /// - `color`: `[N, 3, S, S]`, `mask`: `[N, 1, S, S]`, `depth`: `[N, 1, S, S]`
    /// - output: `[N, C, S', S']` (C = the spec's output width, S' = `spec.output_side(S)`)
    pub fn forward(&self, color: Tensor<4>, mask: Tensor<4>, depth: Option<Tensor<4>>) -> Tensor<4> {
        let channels = match (depth, self.input_depth) {
            (Some(depth), true) => vec![color, depth, mask],
            (None, false) => vec![color, mask],
            (depth, input_depth) => {
                panic!("g_pix: input_depth is {input_depth} but depth given: {}", depth.is_some())
            }
        };
        self.unet.forward(Tensor::cat(channels, 1)) // [N, 4 or 5, S, S] → [N, C, S', S']
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pixel_encoder_takes_depth_between_colour_and_mask() {
        let device = Device::flex();
        let spec = UNetSpec::parse("4,D,6,D,8:8,U,6").expect("valid");
        let encoder = PixelEncoderConfig::new(spec).with_input_depth(true).init(&device);
        assert_eq!(encoder.unet.input_block.as_ref().map(|c| c.weight.dims()), Some([4, 5, 1, 1]));
        let view = |c| Tensor::<4>::ones([2, c, 16, 16], &device);
        assert_eq!(encoder.forward(view(3), view(1), Some(view(1))).dims(), [2, 6, 8, 8]);
    }

    #[test]
    #[should_panic(expected = "input_depth is false")]
    fn pixel_encoder_rejects_unexpected_depth() {
        let device = Device::flex();
        let encoder = PixelEncoderConfig::new(UNetSpec::parse("4,D,4:4,U,4").expect("valid")).init(&device);
        let view = |c| Tensor::<4>::ones([1, c, 8, 8], &device);
        encoder.forward(view(3), view(1), Some(view(1)));
    }
}
