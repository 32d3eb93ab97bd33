//! The reconstruction metrics of `eval-recon`, the same for the network and the
//! baselines: depth L1 over the union of the predicted and true masks, in units of the object's
//! diameter, and mask IoU.
//!
//! Units: shards store depth in the object's length unit (the generator scales each object to a
//! diameter d from `object.json`, d ≤ 1). The network's normalised depth d_n ∈ [−1, 1] spans
//! [t_z − r − ε, t_z + r + ε] with r = [`DEPTH_RADIUS`] = 0.5 and ε = [`DEPTH_EPS`] = 0.01 (a range of
//! 2r + 0.02 = 1.02 units, whatever d is), so [`denormalize_depth`] gives units, and every error is
//! divided by d. Background: a pixel outside a method's mask has that method's depth at the far
//! plane t_z + d/2 (the back of the object's bounding sphere), so on the union of the masks a pixel
//! seen by only one side costs its distance to that plane (at most about one diameter).

use crate::data::{CroppedView, DEPTH_EPS, DEPTH_RADIUS};

/// A depth map with its mask, `S²` row-major: depth in the object's units, meaningful on the mask.
#[derive(Clone, Debug, PartialEq)]
pub struct DepthMask {
    /// Camera-frame z, units.
    pub depth: Vec<f32>,
    /// Foreground pixels.
    pub mask: Vec<bool>,
}

impl DepthMask {
    /// The true depth and mask of a zoomed view.
    pub fn from_crop(view: &CroppedView) -> DepthMask {
        DepthMask { depth: view.depth.plane(0).to_vec(), mask: view.mask.plane(0).iter().map(|&m| m > 0.5).collect() }
    }

    /// An empty (all-background) map of `pixels` pixels.
    pub fn empty(pixels: usize) -> DepthMask {
        DepthMask { depth: vec![0.0; pixels], mask: vec![false; pixels] }
    }
}

/// Depth error and mask IoU of one view, or their means.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct Metrics {
    /// Mean |d̂ − d*| over the union of the masks, in object diameters.
    pub depth_l1: f64,
    /// |P ∩ T| / |P ∪ T|.
    pub mask_iou: f64,
}

impl Metrics {
    /// The mean of each metric (zero for no items).
    pub fn mean(items: &[Metrics]) -> Metrics {
        let n = items.len().max(1) as f64;
        Metrics {
            depth_l1: items.iter().map(|m| m.depth_l1).sum::<f64>() / n,
            mask_iou: items.iter().map(|m| m.mask_iou).sum::<f64>() / n,
        }
    }
}

/// Inverse of [`crate::data::normalize_depth`] on its unclamped range: units from d_n ∈ [−1, 1].
pub fn denormalize_depth(depth_n: f32, t_z: f32) -> f32 {
    let near = t_z - DEPTH_RADIUS - DEPTH_EPS;
    near + (depth_n + 1.0) * 0.5 * 2.0 * (DEPTH_RADIUS + DEPTH_EPS)
}

/// The metrics of `pred` against `truth` for an object of `diameter` whose centre is at depth
/// `t_z` (see the module doc for the background convention), or `None` when the true mask is empty:
/// such a view has nothing to score (an empty prediction would count as a perfect one).
pub fn view_metrics(pred: &DepthMask, truth: &DepthMask, t_z: f32, diameter: f32) -> Option<Metrics> {
    if !truth.mask.contains(&true) {
        return None;
    }
    let far = t_z + 0.5 * diameter;
    let with_background = |m: &DepthMask, i: usize| if m.mask[i] { m.depth[i] } else { far };
    let (mut union, mut both, mut error) = (0usize, 0usize, 0.0f64);
    for i in 0..truth.mask.len() {
        if pred.mask[i] || truth.mask[i] {
            union += 1;
            both += usize::from(pred.mask[i] && truth.mask[i]);
            error += f64::from((with_background(pred, i) - with_background(truth, i)).abs());
        }
    }
    Some(Metrics { depth_l1: error / union as f64 / f64::from(diameter), mask_iou: both as f64 / union as f64 })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::normalize_depth;

    /// A 4×4 map with `mask` set where `f(i)` holds, depth `z` there.
    fn map(z: f32, f: impl Fn(usize) -> bool) -> DepthMask {
        DepthMask { depth: (0..16).map(|i| if f(i) { z } else { 0.0 }).collect(), mask: (0..16).map(f).collect() }
    }

    #[test]
    fn identical_masks_have_iou_one_and_disjoint_ones_zero() {
        let iou = |p: &DepthMask, t: &DepthMask| view_metrics(p, t, 2.0, 0.8).unwrap().mask_iou;
        let a = map(2.0, |i| i < 6);
        assert_eq!(view_metrics(&a, &a, 2.0, 0.8), Some(Metrics { depth_l1: 0.0, mask_iou: 1.0 }));
        let b = map(2.0, |i| i >= 6);
        assert_eq!(iou(&a, &b), 0.0);
        // Half overlap: 4 of 8 pixels shared.
        let c = map(2.0, |i| (2..10).contains(&i));
        let d = map(2.0, |i| (6..14).contains(&i));
        assert!((iou(&c, &d) - 4.0 / 12.0).abs() < 1e-12);
        let empty = DepthMask::empty(16);
        assert_eq!(iou(&empty, &a), 0.0);
    }

    #[test]
    fn an_empty_true_mask_is_not_scored() {
        // It scored IoU 1 and depth L1 0 against an empty prediction: a perfect score from no object.
        let empty = DepthMask::empty(16);
        assert_eq!(view_metrics(&empty, &empty, 2.0, 0.8), None);
        assert_eq!(view_metrics(&map(2.0, |i| i < 6), &empty, 2.0, 0.8), None);
    }

    #[test]
    fn depth_error_is_in_diameters_with_background_at_the_far_plane() {
        // Same masks, depth off by 0.1 units, diameter 0.5: 0.2 diameters.
        let truth = map(2.0, |i| i < 8);
        let shifted = map(2.1, |i| i < 8);
        assert!((view_metrics(&shifted, &truth, 2.0, 0.5).unwrap().depth_l1 - 0.2).abs() < 1e-6);
        // The prediction misses half the mask: those 4 pixels cost |far − 2.0| = 0.25 units = 0.5 d,
        // the other 4 cost 0.2 d; mean over the union of 8.
        let half = map(2.1, |i| i < 4);
        let m = view_metrics(&half, &truth, 2.0, 0.5).unwrap();
        assert!((m.depth_l1 - (4.0 * 0.2 + 4.0 * 0.5) / 8.0).abs() < 1e-6, "{m:?}");
        assert!((m.mask_iou - 0.5).abs() < 1e-12);
    }

    #[test]
    fn denormalisation_inverts_the_network_normalisation() {
        for (z, t_z) in [(1.6, 2.0), (2.0, 2.0), (2.45, 2.0), (3.1, 3.3)] {
            assert!((denormalize_depth(normalize_depth(z, t_z), t_z) - z).abs() < 1e-5);
        }
        assert!((denormalize_depth(-1.0, 2.0) - 1.49).abs() < 1e-6);
        assert!((denormalize_depth(1.0, 2.0) - 2.51).abs() < 1e-6);
    }

    #[test]
    fn means_average_each_metric() {
        let m = Metrics::mean(&[Metrics { depth_l1: 0.1, mask_iou: 1.0 }, Metrics { depth_l1: 0.3, mask_iou: 0.5 }]);
        assert!((m.depth_l1 - 0.2).abs() < 1e-12 && (m.mask_iou - 0.75).abs() < 1e-12);
    }
}
