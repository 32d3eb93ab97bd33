//! Area under the accuracy-vs-threshold curve, F(τ) = #(e ≤ τ)/n over [0, max], in percent: the exact
//! integral and the gridded variants of LatentFusion (`pose/plotting.py`, 1000-point linspace) and
//! FoundationPose (`compute_auc_sklearn`, 101 points), both trapezoid rule / max; and the recall.
//!
//! Conventions: no errors (or a `max` that is not positive) give 0; a NaN error never counts as correct;
//! an error of exactly `max` adds nothing to the exact AUC but half a grid step to the gridded ones.

/// Exact AUC: ∫₀^max F(τ) dτ / max · 100 = 100/(n·max) · Σᵢ clamp(max − eᵢ, 0, max), no grid.
pub fn auc_exact(errors: &[f64], max: f64) -> f64 {
    if !has_area(errors, max) {
        return 0.0;
    }
    let area: f64 = errors.iter().filter(|e| !e.is_nan()).map(|&e| (max - e).clamp(0.0, max)).sum();
    100.0 * area / (errors.len() as f64 * max)
}

/// LatentFusion's AUC: F at `linspace(0, max, 1000)`, trapezoid rule, / max, in percent.
pub fn auc_lf(errors: &[f64], max: f64) -> f64 {
    auc_grid(errors, max, 1000)
}

/// FoundationPose's AUC: F at the 101 thresholds 0, max/100, …, max, trapezoid rule, / max, in percent.
pub fn auc_101(errors: &[f64], max: f64) -> f64 {
    auc_grid(errors, max, 101)
}

/// Whether there is anything to integrate: some errors and a positive range.
fn has_area(errors: &[f64], max: f64) -> bool {
    !errors.is_empty() && max > 0.0
}

/// Trapezoid AUC of F sampled at `points` evenly spaced thresholds from 0 to `max` (both included).
fn auc_grid(errors: &[f64], max: f64, points: usize) -> f64 {
    if !has_area(errors, max) {
        return 0.0;
    }
    let mut sorted: Vec<f64> = errors.iter().copied().filter(|e| !e.is_nan()).collect();
    sorted.sort_by(f64::total_cmp);
    let n = errors.len() as f64;
    let step = max / (points - 1) as f64;
    // numpy's linspace: i·step, with the last point exactly max.
    let tau = |i: usize| if i == points - 1 { max } else { i as f64 * step };
    let accuracy = |t: f64| sorted.partition_point(|&e| e <= t) as f64 / n;
    let area: f64 = (1..points)
        .map(|i| {
            let (a, b) = (tau(i - 1), tau(i));
            (b - a) * (accuracy(a) + accuracy(b)) / 2.0
        })
        .sum();
    100.0 * area / max
}

/// Recall in percent: the share of errors strictly below `threshold` (bop_toolkit's `e < th`).
pub fn recall(errors: &[f64], threshold: f64) -> f64 {
    if errors.is_empty() {
        return 0.0;
    }
    100.0 * errors.iter().filter(|&&e| e < threshold).count() as f64 / errors.len() as f64
}

#[cfg(test)]
mod tests {
    use super::*;
    use latentfusion_core::seed;
    use rand::Rng;

    const VARIANTS: [fn(&[f64], f64) -> f64; 3] = [auc_exact, auc_lf, auc_101];

    #[test]
    fn all_zero_errors_give_100_and_errors_beyond_max_give_0() {
        for auc in VARIANTS {
            assert!((auc(&[0.0; 7], 0.1) - 100.0).abs() < 1e-9);
            assert_eq!(auc(&[0.1 + 1e-9, 0.2, 5.0, f64::INFINITY, f64::NAN], 0.1), 0.0);
            assert_eq!(auc(&[], 0.1), 0.0);
        }
        // An error of exactly max: F reaches 1 only at τ = max, a zero-width step for the exact integral,
        // half of the last grid interval for the trapezoid.
        assert_eq!(auc_exact(&[0.1], 0.1), 0.0);
        assert!((auc_101(&[0.1], 0.1) - 0.5).abs() < 1e-9);
    }

    #[test]
    fn exact_auc_of_a_hand_computed_case() {
        // Errors 0.02 and 0.06 over [0, 0.1]: F = 0 to 0.02, 1/2 to 0.06, 1 after:
        // area = 0.5·0.04 + 1·0.04 = 0.06, so AUC = 60 %.
        assert!((auc_exact(&[0.02, 0.06], 0.1) - 60.0).abs() < 1e-9);
        // A third error beyond max adds nothing but one to n: 0.06 · 2/3 / 0.1 = 40 %.
        assert!((auc_exact(&[0.02, 0.06, 0.3], 0.1) - 40.0).abs() < 1e-9);
    }

    #[test]
    fn the_101_point_grid_by_hand() {
        // One error at 0.0002 over [0, 0.1]: F(0) = 0, then 1 from 0.001 on. The trapezoid loses half
        // the first step, 100 − 0.5 = 99.5 %, where the exact area loses only 0.2 %.
        assert!((auc_101(&[0.0002], 0.1) - 99.5).abs() < 1e-9);
        assert!((auc_exact(&[0.0002], 0.1) - 99.8).abs() < 1e-9);
    }

    #[test]
    fn variants_agree_within_the_grid_error() {
        // The trapezoid of a monotone step function from 0 to at most 1 errs by ≤ step/2 in total,
        // i.e. 50/(points − 1) percent.
        let mut rng = seed::rng(11, &[]);
        for trial in 0..20 {
            let n = 1 + trial * 17;
            let errors: Vec<f64> = (0..n).map(|_| rng.random_range(0.0..0.15)).collect();
            let exact = auc_exact(&errors, 0.1);
            assert!((auc_lf(&errors, 0.1) - exact).abs() <= 50.0 / 999.0 + 1e-9);
            assert!((auc_101(&errors, 0.1) - exact).abs() <= 50.0 / 100.0 + 1e-9);
        }
    }

    #[test]
    fn recall_is_strict_at_equality() {
        assert_eq!(recall(&[0.1, 0.05, 0.2, 0.0999], 0.1), 50.0);
        assert_eq!(recall(&[5.0], 5.0), 0.0);
        assert_eq!(recall(&[f64::NAN, 1.0], 5.0), 50.0);
        assert_eq!(recall(&[], 5.0), 0.0);
    }
}
