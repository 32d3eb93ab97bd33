//! A step's memory, estimated from the layer shapes (`latentfusion train --dry-run`): the tensors
//! that autodiff keeps for the backward pass (per conv stage its output, the LReLU's and
//! PixelNorm's; per block its resampled output; the U-Nets' skip concatenations; the camera
//! transforms' gathered corners), for one worker's share of one accumulation group, plus the parameters with
//! their gradients and Adam's two moments. The backward pass holds about as much again in
//! gradients of activations, so the peak is taken as twice the kept activations.

use crate::blocks::{StackSpec, UNetSpec};
use crate::config::{ConfigError, LatentFusionConfig};

/// Bytes per value (f32).
const F32: u64 = 4;

/// Volumes a resampling transform keeps per output volume: `grid_sample_3d` gathers the eight
/// corners (trilinear weights times values), plus its channel-last table and output.
const TRANSFORM: u64 = 10;

/// What one step needs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StepMemory {
    /// Objects a worker runs through the network at once.
    pub objects: usize,
    /// Bytes of the activations kept for the backward pass (one worker).
    pub activations: u64,
    /// Bytes of parameters, gradients and Adam's moments (one process).
    pub optimizer_state: u64,
}

impl StepMemory {
    /// The estimated peak of one worker (activations and their gradients) plus the process's
    /// optimizer state.
    pub fn peak(&self) -> u64 {
        2 * self.activations + self.optimizer_state
    }
}

/// The memory of a step in which each worker runs `objects` objects with `views_in` input and
/// `views_out` rendered views each, for a network of `parameters` parameters.
pub fn step_memory(
    config: &LatentFusionConfig,
    parameters: usize,
    objects: usize,
    views_in: usize,
    views_out: usize,
) -> Result<StepMemory, ConfigError> {
    let parts = config.parts()?;
    let (n_in, n_out) = ((objects * views_in) as u64, (objects * views_out) as u64);
    let (s, f, n) = (config.image_size, parts.feature_side, config.voxels);
    let latent = parts.object_encoder.channels_out();
    let encode = unet(&parts.pixel_encoder, s)
        + volume(parts.camera_encoder.channels, [f, f, f])
        + stack(&parts.camera_encoder, vec![f, f, f])
        + TRANSFORM * volume(parts.object_encoder.channels, [n, n, n])
        + stack(&parts.object_encoder, vec![n, n, n])
        + volume(latent, [parts.latent_side; 3]);
    let (r, d) = (parts.render_side, parts.render_depth);
    let c_obj = parts.object_decoder.channels_out();
    let render = (1 + TRANSFORM) * volume(c_obj, [d, r, r]) // the expanded latent, then T_o→c
        + stack(&parts.camera_decoder, vec![d, r, r])
        + volume(parts.pixel_decoder.channels_in(), [parts.projected_side, parts.projected_side, 1])
        + unet(&parts.pixel_decoder, parts.projected_side)
        + 2 * volume(1, [s, s, 1]);
    let per_object = volume(latent, [parts.latent_side; 3]) + stack(&parts.object_decoder, vec![parts.latent_side; 3]);
    let values = n_in * encode + n_out * render + objects as u64 * per_object;
    Ok(StepMemory { objects, activations: F32 * values, optimizer_state: 4 * F32 * parameters as u64 })
}

fn volume(channels: usize, sides: [usize; 3]) -> u64 {
    (channels * sides.iter().product::<usize>()) as u64
}

/// Values a block stack keeps per input item of `sides` (2 or 3 sides).
fn stack(spec: &StackSpec, mut sides: Vec<usize>) -> u64 {
    let per_stage = (spec.style.convs * (2 + usize::from(spec.style.pixel_norm))) as u64;
    let mut total = 0;
    for block in &spec.blocks {
        let size = sides.iter().product::<usize>() as u64;
        total += per_stage * block.channels_out as u64 * size;
        let resampled: Vec<usize> = sides.iter().map(|&s| block.resample.side(s).unwrap_or(s)).collect();
        if resampled != sides {
            total += block.channels_out as u64 * resampled.iter().product::<usize>() as u64;
        }
        sides = resampled;
    }
    total
}

/// Values a 2-D U-Net keeps per image of side `side`, its skip concatenations included.
fn unet(spec: &UNetSpec, side: usize) -> u64 {
    let bottom = spec.down.output_side(side).unwrap_or(side);
    let mut concat = 0;
    let mut s = bottom;
    for (i, block) in spec.up.blocks.iter().enumerate() {
        if spec.skip_blocks().contains(&i) {
            concat += (2 * block.channels_in * s * s) as u64;
        }
        s = block.resample.side(s).unwrap_or(s);
    }
    (spec.channels_in() * side * side) as u64
        + stack(&spec.down, vec![side, side])
        + stack(&spec.up, vec![bottom, bottom])
        + concat
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stack_keeps_its_stage_outputs_and_resampled_blocks() {
        let spec = StackSpec::parse("2,4,D,8").unwrap(); // ORIGINAL style: 2 convs, PixelNorm
        // Block 1: 2 stages × 3 tensors × 4 channels × 16²; block 2 at 16² then halved to 8².
        let want = 6 * 4 * 256 + 6 * 8 * 256 + 8 * 64;
        assert_eq!(stack(&spec, vec![16, 16]), want as u64);
    }

    #[test]
    fn memory_grows_with_objects_and_views_and_the_state_with_parameters() {
        let config = LatentFusionConfig::smoke();
        let one = step_memory(&config, 1000, 1, 2, 2).unwrap();
        let two = step_memory(&config, 1000, 2, 2, 2).unwrap();
        assert_eq!(two.activations, 2 * one.activations);
        let more_views = step_memory(&config, 1000, 1, 4, 2).unwrap();
        assert!(more_views.activations > one.activations);
        assert_eq!(one.optimizer_state, 16_000);
        assert_eq!(one.peak(), 2 * one.activations + 16_000);
    }
}
