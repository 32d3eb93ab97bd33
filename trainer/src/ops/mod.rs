//! Hand-written tensor ops, with PyTorch semantics. Trilinear 3-D `grid_sample` (border padding) and
//! bilinear/trilinear 2× resampling (`align_corners=False`), which Burn 0.22.1 lacks; the "same"
//! convolutions and the LeakyReLU of every layer; Adam as one pass per parameter (`FusedAdam`).
//! The resampling ops are composed of differentiable Burn ops, so they work on any device, autodiff
//! included. `grid_sample_3d`, the convolutions, LeakyReLU and Adam run hand-written kernels with
//! their own backward on the Flex device (`flex` bridges to them, `gemm` is their matrix product)
//! and composed Burn ops elsewhere; docs/performance.md measures why. Each is tested against a naive
//! reference loop or Burn's own op, forward and gradients (`reference` holds the shared test helpers).
mod activation;
mod adam;
mod conv;
mod flex;
mod gemm;
mod grid_sample;
#[cfg(test)]
mod reference;
mod resample;

pub use activation::leaky_relu;
pub use adam::FusedAdam;
pub use conv::{conv2d_same, conv3d_same};
pub use grid_sample::grid_sample_3d;
pub use resample::{downsample2x_2d, downsample2x_3d, resize_bilinear_2d, upsample2x_2d, upsample2x_3d};
