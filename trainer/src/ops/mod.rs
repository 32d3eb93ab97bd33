//! Hand-written tensor ops that Burn 0.22.1 lacks, with PyTorch semantics: trilinear 3-D `grid_sample`
//! (border padding) and bilinear/trilinear 2× resampling (`align_corners=False`). All are composed of
//! differentiable Burn ops, so they work on any device, autodiff included; each is tested against a naive
//! reference loop, forward and gradients (`reference` holds the shared test helpers).
mod grid_sample;
#[cfg(test)]
mod reference;
mod resample;

pub use grid_sample::grid_sample_3d;
pub use resample::{downsample2x_2d, downsample2x_3d, resize_bilinear_2d, upsample2x_2d, upsample2x_3d};
