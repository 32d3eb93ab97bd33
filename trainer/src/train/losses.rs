//! The reconstruction losses (paper §3.4; original `latentfusion/losses.py`, `recon/models.py`):
//! depth L1 (or the original's top-k hard-pixel SmoothL1) on normalised depth and BCE-with-logits
//! on the mask. Every term is a mean over views and pixels, so the loss of a batch is the
//! view-weighted mean of the losses of its parts (what data parallelism relies on).

use burn::tensor::Tensor;
use burn::tensor::activation::log_sigmoid;

use super::config::{DepthLoss, LossConfig};

/// The k of the hard-pixel loss at `step`: `pixels` halved at each passed milestone, at least
/// `pixels / 16` (original `MultiStepMilestoneScheduler`).
pub fn hard_pixel_k(pixels: usize, milestones: &[u64], step: u64) -> usize {
    let halvings = milestones.iter().filter(|&&m| m <= step).count().min(4);
    (pixels >> halvings).max(1)
}

/// Mean absolute depth error `mean |d̂ − d*|` over all pixels.
///
/// # Shapes
/// - `pred`, `target`: `[N, 1, S, S]` normalised depth (background −1)
/// - output: `[1]`
pub fn depth_l1(pred: Tensor<4>, target: Tensor<4>) -> Tensor<1> {
    (pred - target).abs().mean()
}

/// The original's `HardPixelLoss`: per view, SmoothL1 (β = 1: `½e²` for `|e| < 1`, else `|e| − ½`)
/// of the `k` largest pixel errors, mean over views and those pixels.
///
/// # Shapes
/// - `pred`, `target`: `[N, 1, S, S]`
/// - output: `[1]`
pub fn depth_hard_pixel(pred: Tensor<4>, target: Tensor<4>, k: usize) -> Tensor<1> {
    let [n, _, h, w] = pred.dims();
    let e = (pred - target).abs().reshape([n, h * w]); // [N, S²]
    let quadratic = e.clone().lower_elem(1.0);
    let smooth = e.clone().powi_scalar(2).mul_scalar(0.5).mask_where(quadratic.bool_not(), e.sub_scalar(0.5));
    smooth.topk(k.min(h * w), 1).mean() // [N, k] → [1]
}

/// BCE with logits against float targets t ∈ [0, 1], `mean((1 − t)·x − log σ(x))` (stable for any
/// x; Burn's `BinaryCrossEntropyLoss` wants integer targets).
///
/// # Shapes
/// - `logits`, `target`: `[N, 1, S, S]`
/// - output: `[1]`
pub fn mask_bce(logits: Tensor<4>, target: Tensor<4>) -> Tensor<1> {
    ((target.neg().add_scalar(1.0) * logits.clone()) - log_sigmoid(logits)).mean()
}

/// The unweighted terms of one set of rendered views.
#[derive(Debug, Clone)]
pub struct ViewLosses {
    /// The depth term.
    pub depth: Tensor<1>,
    /// The mask term.
    pub mask: Tensor<1>,
}

/// Depth and mask terms of rendered views against their targets. `mask` is in {−1, +1} (the
/// network's convention); the BCE target is `(mask + 1) / 2`.
///
/// # Shapes
/// - `depth`, `mask_logits`, `target_depth`, `target_mask`: `[N, 1, S, S]`
pub fn view_losses(
    depth: Tensor<4>,
    mask_logits: Tensor<4>,
    target_depth: Tensor<4>,
    target_mask: Tensor<4>,
    config: &LossConfig,
    step: u64,
) -> ViewLosses {
    let [_, _, h, w] = depth.dims();
    let depth = match config.depth {
        DepthLoss::L1 => depth_l1(depth, target_depth),
        DepthLoss::HardPixel => {
            depth_hard_pixel(depth, target_depth, hard_pixel_k(h * w, &config.hard_pixel_milestones, step))
        }
    };
    let mask = mask_bce(mask_logits, target_mask.add_scalar(1.0).mul_scalar(0.5));
    ViewLosses { depth, mask }
}

#[cfg(test)]
mod tests {
    use burn::tensor::{Device, TensorData};

    use super::*;

    fn image(values: &[f32], device: &Device) -> Tensor<4> {
        Tensor::from_data(TensorData::new(values.to_vec(), [1, 1, 1, values.len()]), device)
    }

    fn scalar(t: Tensor<1>) -> f32 {
        t.into_scalar()
    }

    #[test]
    fn bce_matches_the_textbook_formula_and_is_stable() {
        let device = Device::flex();
        let (x, t) = ([-3.0f32, 0.0, 2.0, 40.0, -40.0], [0.25f32, 1.0, 0.0, 1.0, 0.0]);
        let want: f32 = x
            .iter()
            .zip(&t)
            .map(|(&x, &t)| {
                let p = 1.0 / (1.0 + (-x as f64).exp());
                -(t as f64 * p.max(1e-300).ln() + (1.0 - t as f64) * (1.0 - p).max(1e-300).ln()) as f32
            })
            .sum::<f32>()
            / 5.0;
        let got = scalar(mask_bce(image(&x, &device), image(&t, &device)));
        assert!((got - want).abs() < 1e-5, "{got} vs {want}");
    }

    #[test]
    fn depth_losses_have_their_analytic_values() {
        let device = Device::flex();
        let pred = image(&[0.0, 0.5, -1.0, 1.0], &device);
        let target = image(&[0.0, 0.0, 1.0, 0.75], &device);
        // Errors 0, 0.5, 2, 0.25.
        assert!((scalar(depth_l1(pred.clone(), target.clone())) - 2.75 / 4.0).abs() < 1e-6);
        // SmoothL1: 0, 0.125, 1.5, 0.03125; the top 2 are 1.5 and 0.125.
        let top2 = scalar(depth_hard_pixel(pred.clone(), target.clone(), 2));
        assert!((top2 - 1.625 / 2.0).abs() < 1e-6, "{top2}");
        let all = scalar(depth_hard_pixel(pred, target, 4));
        assert!((all - 1.65625 / 4.0).abs() < 1e-6, "{all}");
    }

    #[test]
    fn hard_pixel_k_halves_at_milestones_down_to_a_sixteenth() {
        let m = [10, 20, 30, 40, 50];
        let k: Vec<usize> = [0, 10, 25, 45, 60].iter().map(|&s| hard_pixel_k(1024, &m, s)).collect();
        assert_eq!(k, [1024, 512, 256, 64, 64]);
    }

    #[test]
    fn perfect_predictions_have_zero_depth_loss_and_low_bce() {
        let device = Device::flex();
        let depth = image(&[-1.0, 0.3, 0.2], &device);
        let mask = image(&[-1.0, 1.0, 1.0], &device);
        let logits = mask.clone().mul_scalar(30.0);
        let config = LossConfig { depth: DepthLoss::L1, ..LossConfig::default() };
        let losses = view_losses(depth.clone(), logits, depth, mask, &config, 0);
        assert_eq!(scalar(losses.depth), 0.0);
        assert!(scalar(losses.mask) < 1e-10);
    }
}
