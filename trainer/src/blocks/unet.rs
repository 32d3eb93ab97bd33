//! The 2-D U-Net of g_pix and h_pix (original `latentfusion/modules/unet.py:
//! BaseUNet`), built from a parsed config string: optional 1×1 input conv + LReLU, the down blocks,
//! the up blocks (up block i ∈ 1..min(#down, #up) concatenates the down output of the same
//! resolution), optional 1×1 output conv without activation. The original U-Nets are deliberately
//! asymmetric (g_pix: 6 downs, 2–3 ups; h_pix: 2–3 downs, 6 ups).

use crate::ops::leaky_relu;
use burn::config::Config;
use burn::module::Module;
use burn::tensor::{Device, Tensor};

use super::block::{Block2d, Block2dConfig, LRELU_SLOPE};
use super::equalized::{EqualizedConv2d, EqualizedConv2dConfig};
use super::spec::{BlockSpec, BlockStyle, UNetSpec};

/// Configuration of [`UNet2d`].
#[derive(Config, Debug)]
pub struct UNet2dConfig {
    /// Down and up blocks (parsed from e.g. `"64,D,128:128,U,64"`).
    pub spec: UNetSpec,
    /// If set, a 1×1 input conv + LReLU maps this many channels to the spec's input width.
    #[config(default = "None")]
    pub channels_in: Option<usize>,
    /// If set, a 1×1 output conv (no activation) maps the spec's output width to this many channels.
    #[config(default = "None")]
    pub channels_out: Option<usize>,
}

/// The asymmetric 2-D U-Net of the original.
#[derive(Module, Debug)]
pub struct UNet2d {
    /// Optional 1×1 input conv (followed by LReLU).
    pub input_block: Option<EqualizedConv2d>,
    /// Encoder blocks.
    pub down_blocks: Vec<Block2d>,
    /// Decoder blocks.
    pub up_blocks: Vec<Block2d>,
    /// Optional 1×1 output conv.
    pub output_block: Option<EqualizedConv2d>,
    /// Up blocks `1..skip_end` concatenate a skip connection.
    pub skip_end: usize,
}

impl UNet2dConfig {
    /// Builds the [`UNet2d`]; skip widths are added to the inputs of the skip-receiving up blocks.
    pub fn init(&self, device: &Device) -> UNet2d {
        let spec = &self.spec;
        let skips = spec.skip_blocks();
        let conv1x1 = |c_in, c_out| EqualizedConv2dConfig::new(c_in, c_out, 1).init(device);
        let up_blocks = spec.up.blocks.iter().enumerate().map(|(i, b)| {
            let skip = if skips.contains(&i) { b.channels_in } else { 0 };
            block(b, skip, spec.up.style, device)
        });
        UNet2d {
            input_block: self.channels_in.map(|c| conv1x1(c, spec.channels_in())),
            down_blocks: spec.down.blocks.iter().map(|b| block(b, 0, spec.down.style, device)).collect(),
            up_blocks: up_blocks.collect(),
            output_block: self.channels_out.map(|c| conv1x1(spec.channels_out(), c)),
            skip_end: skips.end,
        }
    }
}

/// The block of `spec` in `style`, with `skip` extra input channels.
fn block(spec: &BlockSpec, skip: usize, style: BlockStyle, device: &Device) -> Block2d {
    Block2dConfig::new(spec.channels_in + skip, spec.channels_out)
        .with_resample(spec.resample)
        .with_style(style)
        .init(device)
}

impl UNet2d {
    /// Runs the U-Net.
    ///
    /// # Shapes
    /// - `x`: `[N, C_in, S, S]` (C_in = `channels_in`, or the spec's input width without input conv)
    /// - output: `[N, C_out, S', S']` with S' = `spec.output_side(S)` (C_out = `channels_out` or the
    ///   spec's output width)
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let mut z = match &self.input_block {
            Some(conv) => leaky_relu(conv.forward(x), LRELU_SLOPE),
            None => x,
        };
        // Down outputs, oldest first; up block i takes the i-th newest.
        let mut skips = Vec::with_capacity(self.down_blocks.len());
        for block in &self.down_blocks {
            z = block.forward(z);
            skips.push(z.clone());
        }
        for (i, block) in self.up_blocks.iter().enumerate() {
            if (1..self.skip_end).contains(&i) {
                let skip = skips[skips.len() - 1 - i].clone();
                z = Tensor::cat(vec![z, skip], 1); // [N, 2·C, s, s]
            }
            z = block.forward(z);
        }
        match &self.output_block {
            Some(conv) => conv.forward(z),
            None => z,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::module::Module;
    use burn::tensor::Distribution;

    #[test]
    fn unet_shapes_and_skip_widths_follow_the_spec() {
        let device = Device::flex();
        let spec = UNetSpec::parse("4,D,6,D,8,D,8:8,U,8,U,6,U,5").expect("valid");
        let unet = UNet2dConfig::new(spec).with_channels_in(Some(3)).with_channels_out(Some(2)).init(&device);
        assert_eq!(unet.skip_end, 3);
        let up_in: Vec<_> = unet.up_blocks.iter().map(|b| b.conv1.weight.dims()[1]).collect();
        assert_eq!(up_in, [8, 16, 12], "up blocks 1 and 2 take skips of their own width");
        let x = Tensor::<4>::random([2, 3, 16, 16], Distribution::Normal(0.0, 1.0), &device);
        assert_eq!(unet.forward(x).dims(), [2, 2, 16, 16]);
    }

    #[test]
    fn unet_without_input_and_output_convs() {
        let device = Device::flex();
        let spec = UNetSpec::parse("4,D,4:4,U,3,U,2").expect("valid");
        let unet = UNet2dConfig::new(spec).init(&device);
        assert!(unet.input_block.is_none() && unet.output_block.is_none());
        // Two conv weights + two biases per block, no skips (only one down block).
        let expected: usize = [(4, 4), (4, 3), (3, 2)].iter().map(|&(i, o)| i * o * 9 + o + o * o * 9 + o).sum();
        assert_eq!(unet.num_params(), expected);
        // One-stage blocks in both halves: one conv weight + bias per block.
        let style = BlockStyle { convs: 1, pixel_norm: true };
        let light =
            UNet2dConfig::new(UNetSpec::parse("4,D,4:4,U,3,U,2").expect("valid").with_style(style)).init(&device);
        let expected: usize = [(4, 4), (4, 3), (3, 2)].iter().map(|&(i, o)| i * o * 9 + o).sum();
        assert_eq!(light.num_params(), expected);
        let x = Tensor::<4>::zeros([1, 4, 8, 8], &device);
        assert_eq!(unet.forward(x).dims(), [1, 2, 16, 16]);
    }
}
