//! A diagonal-covariance Gaussian mixture fitted by EM, as the original's
//! `sklearn.mixture.GaussianMixture(covariance_type='diag', reg_covar=1e-5)`: k-means initialisation
//! (k-means++ seeding), at most 100 EM iterations, tolerance 1e-3 on the mean log-likelihood. Blends
//! concatenate components like `CrossEntropyPoseEstimator._combined_gmm`.

use rand::Rng;

/// sklearn's `reg_covar`: added to every variance.
pub const REG_COVAR: f64 = 1e-5;
const MAX_ITER: usize = 100;
const TOL: f64 = 1e-3;
const KMEANS_ITERS: usize = 50;

/// A mixture of axis-aligned Gaussians in D dimensions.
#[derive(Clone, Debug, PartialEq)]
pub struct Gmm<const D: usize> {
    /// Component weights (sum 1).
    pub weights: Vec<f64>,
    /// Component means.
    pub means: Vec<[f64; D]>,
    /// Component variances (diagonal covariances).
    pub variances: Vec<[f64; D]>,
}

impl<const D: usize> Gmm<D> {
    /// Fits `components` Gaussians to `points` (fewer when there are fewer points). The k-means++
    /// seeding draws from `rng`.
    ///
    /// # Panics
    /// When `points` is empty or `components` is 0.
    pub fn fit(points: &[[f64; D]], components: usize, rng: &mut impl Rng) -> Gmm<D> {
        assert!(!points.is_empty() && components > 0, "Gmm::fit needs points and components");
        let k = components.min(points.len());
        let labels = kmeans(points, k, rng);
        let mut resp: Vec<Vec<f64>> =
            labels.iter().map(|&l| (0..k).map(|c| if c == l { 1.0 } else { 0.0 }).collect()).collect();
        let mut gmm = Gmm::m_step(points, &resp);
        let mut previous = f64::NEG_INFINITY;
        for _ in 0..MAX_ITER {
            let lower_bound = gmm.e_step(points, &mut resp);
            gmm = Gmm::m_step(points, &resp);
            if (lower_bound - previous).abs() < TOL {
                break;
            }
            previous = lower_bound;
        }
        gmm
    }

    /// Number of components.
    pub fn len(&self) -> usize {
        self.weights.len()
    }

    /// Whether the mixture has no component.
    pub fn is_empty(&self) -> bool {
        self.weights.is_empty()
    }

    /// log p(x) of each component plus its log weight.
    fn weighted_log_probs(&self, x: &[f64; D]) -> Vec<f64> {
        let log_2pi = (2.0 * std::f64::consts::PI).ln();
        (0..self.len())
            .map(|c| {
                let (m, v) = (&self.means[c], &self.variances[c]);
                let quad: f64 = (0..D).map(|d| (x[d] - m[d]).powi(2) / v[d] + v[d].ln() + log_2pi).sum();
                self.weights[c].ln() - 0.5 * quad
            })
            .collect()
    }

    /// The log density log p(x) of the mixture.
    pub fn log_density(&self, x: &[f64; D]) -> f64 {
        log_sum_exp(&self.weighted_log_probs(x))
    }

    /// Responsibilities of each component for each point; returns the mean log-likelihood.
    fn e_step(&self, points: &[[f64; D]], resp: &mut [Vec<f64>]) -> f64 {
        let mut total = 0.0;
        for (x, r) in points.iter().zip(resp.iter_mut()) {
            let lp = self.weighted_log_probs(x);
            let norm = log_sum_exp(&lp);
            total += norm;
            r.iter_mut().zip(&lp).for_each(|(r, l)| *r = (l - norm).exp());
        }
        total / points.len() as f64
    }

    /// Weights, means and regularised variances from responsibilities (sklearn's 10·ε on the counts).
    fn m_step(points: &[[f64; D]], resp: &[Vec<f64>]) -> Gmm<D> {
        let k = resp[0].len();
        let counts: Vec<f64> = (0..k).map(|c| resp.iter().map(|r| r[c]).sum::<f64>() + 10.0 * f64::EPSILON).collect();
        let means: Vec<[f64; D]> = (0..k)
            .map(|c| {
                std::array::from_fn(|d| points.iter().zip(resp).map(|(x, r)| r[c] * x[d]).sum::<f64>() / counts[c])
            })
            .collect();
        let variances = (0..k)
            .map(|c| {
                std::array::from_fn(|d| {
                    let ss: f64 = points.iter().zip(resp).map(|(x, r)| r[c] * (x[d] - means[c][d]).powi(2)).sum();
                    ss / counts[c] + REG_COVAR
                })
            })
            .collect();
        let weights = counts.iter().map(|n| n / points.len() as f64).collect();
        Gmm { weights, means, variances }
    }

    /// One draw from the mixture.
    pub fn sample(&self, rng: &mut impl Rng) -> [f64; D] {
        let c = pick(&self.weights, rng);
        std::array::from_fn(|d| self.means[c][d] + self.variances[c][d].sqrt() * standard_normal(rng))
    }

    /// The mixture that draws from `old` with probability 1 − α and from `new` with probability α:
    /// the components of both, their weights scaled by 1 − α and α.
    pub fn blend(old: &Gmm<D>, new: &Gmm<D>, alpha: f64) -> Gmm<D> {
        let weights = old.weights.iter().map(|w| (1.0 - alpha) * w).chain(new.weights.iter().map(|w| alpha * w));
        Gmm {
            weights: weights.collect(),
            means: [old.means.as_slice(), new.means.as_slice()].concat(),
            variances: [old.variances.as_slice(), new.variances.as_slice()].concat(),
        }
    }
}

/// A standard normal draw (Box–Muller).
pub fn standard_normal(rng: &mut impl Rng) -> f64 {
    let u1: f64 = 1.0 - rng.random::<f64>(); // (0, 1]
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// An index drawn with probability proportional to `weights`.
fn pick(weights: &[f64], rng: &mut impl Rng) -> usize {
    let total: f64 = weights.iter().sum();
    let mut u = rng.random::<f64>() * total;
    for (i, w) in weights.iter().enumerate() {
        if u < *w {
            return i;
        }
        u -= w;
    }
    weights.iter().rposition(|&w| w > 0.0).unwrap_or(weights.len() - 1)
}

fn log_sum_exp(values: &[f64]) -> f64 {
    let max = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if max == f64::NEG_INFINITY {
        return max;
    }
    max + values.iter().map(|v| (v - max).exp()).sum::<f64>().ln()
}

fn squared_distance<const D: usize>(a: &[f64; D], b: &[f64; D]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum()
}

/// Labels of Lloyd's k-means from k-means++ seeds (uniform picks once every point is a centre).
fn kmeans<const D: usize>(points: &[[f64; D]], k: usize, rng: &mut impl Rng) -> Vec<usize> {
    let mut centres = vec![points[rng.random_range(0..points.len())]];
    while centres.len() < k {
        let d2: Vec<f64> = points
            .iter()
            .map(|p| centres.iter().map(|c| squared_distance(p, c)).fold(f64::INFINITY, f64::min))
            .collect();
        let next = if d2.iter().sum::<f64>() > 0.0 { pick(&d2, rng) } else { rng.random_range(0..points.len()) };
        centres.push(points[next]);
    }
    let nearest = |p: &[f64; D], centres: &[[f64; D]]| {
        (0..k)
            .min_by(|&a, &b| squared_distance(p, &centres[a]).total_cmp(&squared_distance(p, &centres[b])))
            .unwrap_or(0)
    };
    let mut labels: Vec<usize> = points.iter().map(|p| nearest(p, &centres)).collect();
    for _ in 0..KMEANS_ITERS {
        for (c, centre) in centres.iter_mut().enumerate() {
            let members: Vec<&[f64; D]> =
                points.iter().zip(&labels).filter(|(_, l)| **l == c).map(|(p, _)| p).collect();
            if !members.is_empty() {
                *centre = std::array::from_fn(|d| members.iter().map(|p| p[d]).sum::<f64>() / members.len() as f64);
            }
        }
        let next: Vec<usize> = points.iter().map(|p| nearest(p, &centres)).collect();
        if next == labels {
            break;
        }
        labels = next;
    }
    labels
}

#[cfg(test)]
mod tests {
    use super::*;
    use latentfusion_core::seed;

    fn draw(rng: &mut impl Rng, mean: [f64; 2], var: [f64; 2]) -> [f64; 2] {
        std::array::from_fn(|d| mean[d] + var[d].sqrt() * standard_normal(rng))
    }

    #[test]
    fn em_recovers_two_separated_diagonal_gaussians() {
        let mut rng = seed::rng(11, &[]);
        let (ma, va, mb, vb) = ([0.0, 0.0], [1.0, 0.25], [10.0, -5.0], [0.5, 2.0]);
        let points: Vec<[f64; 2]> =
            (0..3000).map(|i| if i % 10 < 3 { draw(&mut rng, ma, va) } else { draw(&mut rng, mb, vb) }).collect();
        let gmm = Gmm::fit(&points, 2, &mut rng);
        let a = if gmm.means[0][0] < 5.0 { 0 } else { 1 };
        let b = 1 - a;
        assert!((gmm.weights[a] - 0.3).abs() < 0.01 && (gmm.weights[b] - 0.7).abs() < 0.01, "{gmm:?}");
        for (c, m, v) in [(a, ma, va), (b, mb, vb)] {
            for d in 0..2 {
                assert!((gmm.means[c][d] - m[d]).abs() < 0.1, "{gmm:?}");
                assert!((gmm.variances[c][d] / v[d] - 1.0).abs() < 0.15, "{gmm:?}");
            }
        }
        // A fitted component of constant data keeps sklearn's regularised variance.
        let flat = Gmm::fit(&[[1.0, 2.0]; 10], 3, &mut rng);
        assert!(flat.variances.iter().flatten().all(|v| (v - REG_COVAR).abs() < 1e-12), "{flat:?}");
        assert!((flat.weights.iter().sum::<f64>() - 1.0).abs() < 1e-9);
    }

    #[test]
    fn blend_scales_weights_and_draws_in_proportion() {
        let one =
            |m: f64| Gmm { weights: vec![0.25, 0.75], means: vec![[m], [m + 1.0]], variances: vec![[0.01], [0.01]] };
        let (old, new) = (one(0.0), one(100.0));
        let mix = Gmm::blend(&old, &new, 0.8);
        let expected = [0.2 * 0.25, 0.2 * 0.75, 0.8 * 0.25, 0.8 * 0.75];
        assert!(mix.weights.iter().zip(expected).all(|(w, e)| (w - e).abs() < 1e-12), "{mix:?}");
        assert_eq!(mix.means, vec![[0.0], [1.0], [100.0], [101.0]]);
        let mut rng = seed::rng(5, &[]);
        let n = 20_000;
        let from_new = (0..n).filter(|_| mix.sample(&mut rng)[0] > 50.0).count() as f64 / n as f64;
        assert!((from_new - 0.8).abs() < 0.01, "{from_new}");
        // The mixture density integrates the right mass near each mean: p(100) ∝ 0.8·0.25 / √(2π·0.01).
        let expected_density = 0.2 / (2.0 * std::f64::consts::PI * 0.01).sqrt();
        assert!((mix.log_density(&[100.0]).exp() / expected_density - 1.0).abs() < 1e-6);
    }

    #[test]
    fn standard_normal_moments() {
        let mut rng = seed::rng(9, &[]);
        let xs: Vec<f64> = (0..50_000).map(|_| standard_normal(&mut rng)).collect();
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / xs.len() as f64;
        assert!(mean.abs() < 0.02 && (var - 1.0).abs() < 0.02, "{mean} {var}");
    }
}
