//! Pose losses between candidates rendered into the scoring frame and the query (original
//! `pose/utils.py: default_pose_loss`), one value per candidate. The latent loss needs the network and
//! lives with it ([`crate::latent`]).

use burn::tensor::Tensor;
use serde::{Deserialize, Serialize};

use crate::frame::{FramePrediction, FrameTarget};

/// Weights of the loss terms (0 = off). The original's configs use depth and ov_depth; mask and IoU
/// are implemented there but weighted 0 everywhere.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LossWeights {
    /// Mean over the frame of |D̂·M̂ − D*| (object units).
    pub depth: f32,
    /// The same L1 averaged over the soft overlap M̂·M* (not in the paper).
    pub ov_depth: f32,
    /// Mask binary cross-entropy.
    pub mask: f32,
    /// log ΣU − log ΣI of the soft masks.
    pub iou: f32,
    /// The latent loss between Φ′ of the render and of the autoencoded query (network only).
    pub latent: f32,
    /// This port: 1 − the normalised cross-correlation of the query's colour and the reference views'
    /// colour reprojected at the query's points ([`crate::ibr::term`]; latent objects only).
    pub color: f32,
}

/// The weighted sum of the image terms for each candidate, `[B]`.
pub fn frame_losses(pred: &FramePrediction, target: &FrameTarget, weights: &LossWeights) -> Tensor<1> {
    let [b, _, h, w] = pred.depth.dims();
    let flat = |x: Tensor<4>| x.reshape([b, h * w]);
    let expand = |x: &Tensor<4>| x.clone().expand([b, 1, h, w]).reshape([b, h * w]);
    let sum = |x: Tensor<2>| x.sum_dim(1).reshape([b]);
    let (d_hat, m_hat) = (flat(pred.depth.clone()), flat(pred.mask.clone()));
    let (d_star, m_star, valid) = (expand(&target.depth), expand(&target.mask), expand(&target.valid));
    let mut total = Tensor::<1>::zeros([b], &pred.depth.device());
    let l1 = (d_hat - d_star).abs() * valid.clone();
    if weights.depth != 0.0 {
        total = total + sum(l1.clone()).div_scalar((h * w) as f32).mul_scalar(weights.depth);
    }
    let overlap = m_hat.clone() * m_star.clone();
    if weights.ov_depth != 0.0 {
        let ov = sum(l1 * overlap.clone()) / sum(overlap.clone()).add_scalar(1e-6);
        total = total + ov.mul_scalar(weights.ov_depth);
    }
    if weights.mask != 0.0 {
        let p = m_hat.clone().clamp(1e-6, 1.0 - 1e-6);
        let bce = -(m_star.clone() * p.clone().log()
            + (m_star.clone().neg().add_scalar(1.0)) * p.neg().add_scalar(1.0).log());
        total = total + sum(bce * valid).div_scalar((h * w) as f32).mul_scalar(weights.mask);
    }
    if weights.iou != 0.0 {
        let union = m_hat + m_star - overlap.clone();
        let iou = sum(union).add_scalar(1e-6).log() - sum(overlap).add_scalar(1e-6).log();
        total = total + iou.mul_scalar(weights.iou);
    }
    total
}
