//! The output heads of the rendering network (paper §3.3; original `Photographer.output_blocks` and
//! `interpret_logits`): two separate 1×1 convs on the h_pix features, depth → tanh (normalised depth
//! in [−1, 1]) and mask logits (sigmoid in the loss). The depth conv's weight starts at zero so that
//! tanh cannot start saturated (the CPU feasibility prototype had a default-initialised head stuck at
//! tanh ≈ 1 in 1 of 5 seeds); the original initialises it N(0, 1) like every equalized conv.

use burn::config::Config;
use burn::module::{Initializer, Module};
use burn::tensor::{Device, Tensor};

use crate::blocks::{EqualizedConv2d, EqualizedConv2dConfig};

/// Configuration of [`Heads`].
#[derive(Config, Debug)]
pub struct HeadsConfig {
    /// Input channels (h_pix output width).
    pub channels_in: usize,
}

/// Depth and mask heads.
#[derive(Module, Debug)]
pub struct Heads {
    /// 1×1 conv `C → 1`, zero-initialised weight, followed by tanh.
    pub depth: EqualizedConv2d,
    /// 1×1 conv `C → 1`, mask logits.
    pub mask: EqualizedConv2d,
}

impl HeadsConfig {
    /// Builds the [`Heads`].
    pub fn init(&self, device: &Device) -> Heads {
        let conv = EqualizedConv2dConfig::new(self.channels_in, 1, 1);
        Heads { depth: conv.clone().with_initializer(Initializer::Zeros).init(device), mask: conv.init(device) }
    }
}

impl Heads {
    /// Returns `(depth, mask_logits)`: normalised depth `tanh(·)` and the mask logits.
    ///
    /// # Shapes
    /// - `x`: `[N, C, S, S]`
    /// - output: `([N, 1, S, S], [N, 1, S, S])`
    pub fn forward(&self, x: Tensor<4>) -> (Tensor<4>, Tensor<4>) {
        (self.depth.forward(x.clone()).tanh(), self.mask.forward(x))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::Distribution;

    #[test]
    fn depth_head_is_exactly_zero_at_init_and_mask_head_is_not() {
        let device = Device::flex();
        device.seed(5);
        let heads = HeadsConfig::new(4).init(&device);
        let x = Tensor::<4>::random([2, 4, 3, 3], Distribution::Normal(0.0, 1.0), &device);
        let (depth, mask) = heads.forward(x);
        assert_eq!(depth.dims(), [2, 1, 3, 3]);
        assert_eq!(mask.dims(), [2, 1, 3, 3]);
        let depth = depth.into_data().try_into_vec::<f32>().expect("f32 data");
        assert!(depth.iter().all(|&v| v == 0.0), "{depth:?}");
        let mask = mask.into_data().try_into_vec::<f32>().expect("f32 data");
        assert!(mask.iter().any(|&v| v != 0.0));
    }
}
