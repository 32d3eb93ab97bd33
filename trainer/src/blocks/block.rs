//! The convolution block of every LatentFusion sub-network (original
//! `latentfusion/modules/blocks.py: Block`, `create_blocks`): conv3 → LReLU(0.2) → PixelNorm →
//! conv3 → LReLU(0.2) → PixelNorm → optional ×2 / ×0.5 resampling, and a plain stack of 3-D blocks.
//! A [`BlockStyle`] can drop the second stage and/or the PixelNorms (not in the original).

use crate::ops::leaky_relu;
use burn::config::Config;
use burn::module::Module;
use burn::tensor::{Device, Tensor};

use super::equalized::{EqualizedConv2d, EqualizedConv2dConfig, EqualizedConv3d, EqualizedConv3dConfig};
use super::pixel_norm::pixel_norm;
use super::spec::{BlockStyle, Resample, StackSpec};
use crate::ops::{downsample2x_2d, downsample2x_3d, upsample2x_2d, upsample2x_3d};

/// Negative slope of every LeakyReLU in the network (original `relu_slope=0.2`).
pub const LRELU_SLOPE: f64 = 0.2;

/// Kernel side of the block convolutions (original `kernel_size=3, padding=1`).
const BLOCK_KERNEL: usize = 3;

/// Generates a block of one spatial rank: its config, module, `init` and `forward`.
macro_rules! block {
    ($(#[$doc:meta])* $name:ident, $config:ident, $conv:ident, $conv_config:ident, rank $rank:literal,
     $down:ident, $up:ident) => {
        #[doc = concat!("Configuration of [`", stringify!($name), "`].")]
        #[derive(Config, Debug)]
        pub struct $config {
            /// Input channels (including any skip connection).
            pub channels_in: usize,
            /// Output channels of both convolutions.
            pub channels_out: usize,
            /// Resampling after the convolutions.
            #[config(default = "Resample::Keep")]
            pub resample: Resample,
            /// One or two stages, with or without PixelNorm.
            #[config(default = "BlockStyle::ORIGINAL")]
            pub style: BlockStyle,
        }

        $(#[$doc])*
        #[derive(Module, Debug)]
        pub struct $name {
            /// First 3×… convolution, `channels_in → channels_out`.
            pub conv1: $conv,
            /// Second 3×… convolution, `channels_out → channels_out` (absent in a one-stage block).
            pub conv2: Option<$conv>,
            /// Resampling after the convolutions.
            #[module(skip)]
            pub resample: Resample,
            /// Whether every stage ends in PixelNorm.
            #[module(skip)]
            pub pixel_norm: bool,
        }

        impl $config {
            #[doc = concat!("Builds the [`", stringify!($name), "`].")]
            pub fn init(&self, device: &Device) -> $name {
                $name {
                    conv1: $conv_config::new(self.channels_in, self.channels_out, BLOCK_KERNEL).init(device),
                    conv2: (self.style.convs > 1)
                        .then(|| $conv_config::new(self.channels_out, self.channels_out, BLOCK_KERNEL).init(device)),
                    resample: self.resample,
                    pixel_norm: self.style.pixel_norm,
                }
            }
        }

        impl $name {
            /// One or two conv → LReLU (→ PixelNorm) stages, then the resampling.
            ///
            /// # Shapes
            /// - `x`: `[N, channels_in, …spatial]`
            /// - output: `[N, channels_out, …spatial']` with spatial' = spatial, ×2 or ×0.5
            pub fn forward(&self, x: Tensor<$rank>) -> Tensor<$rank> {
                let stage = |conv: &$conv, x| {
                    let x = leaky_relu(conv.forward(x), LRELU_SLOPE);
                    if self.pixel_norm { pixel_norm(x) } else { x }
                };
                let x = stage(&self.conv1, x);
                let x = match &self.conv2 {
                    Some(conv2) => stage(conv2, x),
                    None => x,
                };
                match self.resample {
                    Resample::Keep => x,
                    Resample::Down => $down(x),
                    Resample::Up => $up(x),
                }
            }
        }
    };
}

block!(
    /// 2-D block (bilinear resampling), used by the image U-Nets g_pix and h_pix.
    Block2d, Block2dConfig, EqualizedConv2d, EqualizedConv2dConfig, rank 4, downsample2x_2d, upsample2x_2d
);
block!(
    /// 3-D block (trilinear resampling), used by g_cam, g_obj, h_obj and h_cam.
    Block3d, Block3dConfig, EqualizedConv3d, EqualizedConv3dConfig, rank 5, downsample2x_3d, upsample2x_3d
);

/// Configuration of [`BlockStack3d`].
#[derive(Config, Debug)]
pub struct BlockStack3dConfig {
    /// The blocks (parsed from a string such as `"64,128,256"`; empty for `"none"`).
    pub spec: StackSpec,
}

/// A plain stack of [`Block3d`]s, no skips: the original's camera and object blocks
/// (`create_blocks(config, EqualizedConv3d, ..)`: plain stacks, not U-Nets).
#[derive(Module, Debug)]
pub struct BlockStack3d {
    /// The blocks, applied in order.
    pub blocks: Vec<Block3d>,
}

impl BlockStack3dConfig {
    /// Builds the [`BlockStack3d`].
    pub fn init(&self, device: &Device) -> BlockStack3d {
        let blocks = self.spec.blocks.iter().map(|b| {
            Block3dConfig::new(b.channels_in, b.channels_out)
                .with_resample(b.resample)
                .with_style(self.spec.style)
                .init(device)
        });
        BlockStack3d { blocks: blocks.collect() }
    }
}

impl BlockStack3d {
    /// Applies the blocks in order (identity for an empty stack).
    ///
    /// # Shapes
    /// - `x`: `[N, spec.channels, D, H, W]`
    /// - output: `[N, spec.channels_out(), D', H', W']` (resampled by the blocks' D / U)
    pub fn forward(&self, x: Tensor<5>) -> Tensor<5> {
        self.blocks.iter().fold(x, |x, block| block.forward(x))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::Distribution;

    #[test]
    fn block2d_resamples_after_the_convs() {
        let device = Device::flex();
        let x = Tensor::<4>::random([2, 3, 8, 8], Distribution::Normal(0.0, 1.0), &device);
        let down = Block2dConfig::new(3, 5).with_resample(Resample::Down).init(&device);
        assert_eq!(down.forward(x.clone()).dims(), [2, 5, 4, 4]);
        let up = Block2dConfig::new(3, 4).with_resample(Resample::Up).init(&device);
        assert_eq!(up.forward(x).dims(), [2, 4, 16, 16]);
    }

    #[test]
    fn block3d_output_has_unit_rms_without_resampling() {
        let device = Device::flex();
        device.seed(2);
        let block = Block3dConfig::new(2, 6).init(&device);
        let y = block.forward(Tensor::random([1, 2, 4, 4, 4], Distribution::Normal(0.0, 1.0), &device));
        assert_eq!(y.dims(), [1, 6, 4, 4, 4]);
        let rms = y.powi_scalar(2).mean_dim(1).sqrt().into_data().try_into_vec::<f32>().expect("f32 data");
        assert!(rms.iter().all(|v| (v - 1.0).abs() < 1e-4), "PixelNorm is the last op: {rms:?}");
    }

    #[test]
    fn one_stage_block_without_pixel_norm_is_conv_then_lrelu() {
        let device = Device::flex();
        device.seed(4);
        let style = BlockStyle { convs: 1, pixel_norm: false };
        let block = Block2dConfig::new(3, 4).with_style(style).init(&device);
        assert!(block.conv2.is_none());
        let x = Tensor::<4>::random([1, 3, 6, 6], Distribution::Normal(0.0, 1.0), &device);
        let expected = leaky_relu(block.conv1.forward(x.clone()), LRELU_SLOPE);
        block.forward(x).into_data().assert_eq(&expected.into_data(), true);
        let original = Block2dConfig::new(3, 4).init(&device);
        assert!(original.conv2.is_some() && original.pixel_norm);
    }

    #[test]
    fn block_stack3d_follows_its_spec() {
        let device = Device::flex();
        let spec = StackSpec::parse("2,D,4,U,3").expect("valid");
        let light =
            BlockStack3dConfig::new(spec.clone().with_style(BlockStyle { convs: 1, pixel_norm: false })).init(&device);
        assert!(light.blocks.iter().all(|b| b.conv2.is_none() && !b.pixel_norm));
        let stack = BlockStack3dConfig::new(spec).init(&device);
        assert_eq!(stack.blocks.len(), 2);
        let y = stack.forward(Tensor::zeros([1, 2, 4, 4, 4], &device));
        assert_eq!(y.dims(), [1, 3, 4, 4, 4]);
        let identity = BlockStack3dConfig::new(StackSpec::empty(2)).init(&device);
        let x = Tensor::<5>::random([1, 2, 2, 2, 2], Distribution::Default, &device);
        let y = identity.forward(x.clone());
        y.into_data().assert_eq(&x.into_data(), true);
    }
}
