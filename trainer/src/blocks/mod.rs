//! Shared building blocks of the LatentFusion networks (original `latentfusion/modules/`):
//! equalized-LR convolutions, PixelNorm, the conv block, plain 3-D block stacks and the asymmetric
//! 2-D U-Net, all configured by the original's block strings (`"64,D,128:128,U,64"`).

mod block;
mod equalized;
mod pixel_norm;
mod spec;
mod unet;

pub use block::{Block2d, Block2dConfig, Block3d, Block3dConfig, BlockStack3d, BlockStack3dConfig, LRELU_SLOPE};
pub use equalized::{EqualizedConv2d, EqualizedConv2dConfig, EqualizedConv3d, EqualizedConv3dConfig};
pub use pixel_norm::{PIXEL_NORM_EPS, pixel_norm};
pub use spec::{BlockSpec, BlockStyle, Resample, SpecError, StackSpec, UNetSpec};
pub use unet::{UNet2d, UNet2dConfig};
