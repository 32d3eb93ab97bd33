//! h_obj, the object-frame 3-D decoder of the rendering network (paper §3.3; original
//! `latentfusion/recon/models.py: Photographer.object_blocks`): a plain stack of 3-D blocks on the
//! fused latent Ψ. train.sh has none (`"none"`); the train_reconstruct.py defaults have one Block3d.
//! It runs once per object, before the latent is repeated per output view (the original repeats
//! first; both give the same result).

use crate::blocks::{BlockStack3d, BlockStack3dConfig};

/// h_obj: `[B, C, N³]` → `[B, C_obj, N'³]`; the identity for an empty stack.
pub type ObjectDecoder = BlockStack3d;

/// Configuration of [`ObjectDecoder`].
pub type ObjectDecoderConfig = BlockStack3dConfig;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::blocks::StackSpec;
    use burn::module::Module;
    use burn::tensor::{Device, Tensor};

    #[test]
    fn train_sh_object_decoder_is_empty() {
        let device = Device::flex();
        let decoder = ObjectDecoderConfig::new(StackSpec::empty(256)).init(&device);
        assert_eq!(decoder.num_params(), 0);
        let decoder = ObjectDecoderConfig::new(StackSpec::parse("4,4").expect("valid")).init(&device);
        assert_eq!(decoder.forward(Tensor::zeros([1, 4, 2, 2, 2], &device)).dims(), [1, 4, 2, 2, 2]);
    }
}
