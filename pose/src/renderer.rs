//! What the pose search sees of an object: a renderer of normalised depth and mask logits in zoom
//! crops. The network ([`crate::latent`]) is one; tests use the generator's exact ray tracer (coarse
//! search) and a differentiable soft-volume renderer (refinement).

use burn::tensor::Tensor;
use latentfusion_trainer::transform::CameraBatch;

/// Renders of B cameras, as the network's heads give them.
#[derive(Clone, Debug)]
pub struct Rendered {
    /// `[B, 1, S, S]` normalised depth d_n ∈ (−1, 1): z = t_z + d_n·(r + ε) (trainer `normalize_depth`).
    pub depth: Tensor<4>,
    /// `[B, 1, S, S]` mask logits.
    pub mask_logits: Tensor<4>,
}

/// An object that can be rendered from any pose. On an autodiff device the output must be
/// differentiable in the cameras' rotation and translation (the refinement needs it); the coarse
/// search only needs values.
pub trait PoseRenderer: Sync {
    /// Side S of the square crops it renders.
    fn size(&self) -> usize;

    /// Zoom distance d′ of its crops ([`latentfusion_core::Viewport::zoom`]).
    fn camera_dist(&self) -> f32;

    /// Renders each camera of `cameras` (full-frame K with its zoom viewport), on their device.
    fn render(&self, cameras: &CameraBatch) -> Rendered;
}
