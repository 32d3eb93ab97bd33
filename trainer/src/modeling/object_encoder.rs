//! g_obj, the object-frame 3-D encoder of the modeling network (paper §3.1; original
//! `latentfusion/recon/models.py: Sculptor.object_blocks` + `output_block`): a plain stack of 3-D
//! blocks followed by a 1×1×1 conv without activation, giving each view's latent volume Ψ̂ᵢ.

use burn::config::Config;
use burn::module::Module;
use burn::tensor::{Device, Tensor};

use crate::blocks::{BlockStack3d, BlockStack3dConfig, EqualizedConv3d, EqualizedConv3dConfig, StackSpec};

/// Configuration of [`ObjectEncoder`].
#[derive(Config, Debug)]
pub struct ObjectEncoderConfig {
    /// The blocks (train.sh: `"256,256"`, one Block3d 256→256).
    pub spec: StackSpec,
}

/// g_obj: object-frame volume of one view → latent volume Ψ̂ᵢ.
#[derive(Module, Debug)]
pub struct ObjectEncoder {
    /// The 3-D blocks.
    pub blocks: BlockStack3d,
    /// The 1×1×1 output conv (original `cube_activation_type=None`: no activation).
    pub output_block: EqualizedConv3d,
}

impl ObjectEncoderConfig {
    /// Builds the [`ObjectEncoder`].
    pub fn init(&self, device: &Device) -> ObjectEncoder {
        let channels = self.spec.channels_out();
        ObjectEncoder {
            blocks: BlockStack3dConfig::new(self.spec.clone()).init(device),
            output_block: EqualizedConv3dConfig::new(channels, channels, 1).init(device),
        }
    }
}

impl ObjectEncoder {
    /// Encodes an object-frame volume.
    ///
    /// # Shapes
    /// - `x`: `[N, C_in, N³]` (C_in = the spec's input width)
    /// - output: `[N, C, N'³]` (C = the spec's output width)
    pub fn forward(&self, x: Tensor<5>) -> Tensor<5> {
        self.output_block.forward(self.blocks.forward(x))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn object_encoder_ends_with_a_pointwise_conv() {
        let device = Device::flex();
        let encoder = ObjectEncoderConfig::new(StackSpec::parse("3,5").expect("valid")).init(&device);
        assert_eq!(encoder.output_block.weight.dims(), [5, 5, 1, 1, 1]);
        assert_eq!(encoder.forward(Tensor::zeros([2, 3, 4, 4, 4], &device)).dims(), [2, 5, 4, 4, 4]);
        let empty = ObjectEncoderConfig::new(StackSpec::empty(4)).init(&device);
        assert_eq!(empty.num_params(), 4 * 4 + 4);
    }
}
