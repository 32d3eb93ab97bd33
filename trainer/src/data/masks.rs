//! Mask noise for input views (the UOIS/DexNet augmentations of the
//! original `augment/masks.py`): random add, random cut and random ellipses, applied in sequence,
//! each with its own probability, each kept only if the foreground stays 10–98 % of the image
//! (up to 10 tries, else that step is skipped).
//!
//! Simplified against the original: the added chunk is an axis-aligned box of 10–40 % of the mask's
//! bounding box placed on the box's border; the cut removes 25–50 % of the bounding box from one side;
//! ellipse radii are Gamma(2, 0.0125·side) (mean 0.025·side, side = the larger bounding-box side),
//! centred uniformly in the bounding box, with a random orientation.

use rand::Rng;
use serde::{Deserialize, Serialize};

use super::planar::Planar;

/// Allowed foreground fraction of a noisy mask.
const VALID_FRACTION: std::ops::RangeInclusive<f32> = 0.1..=0.98;
/// Tries per operation before it is skipped.
const TRIES: usize = 10;
/// Mean number of ellipses (Poisson).
const ELLIPSES_MEAN: f64 = 50.0;

/// Probabilities of the three mask-noise operations (`train.sh` values by default).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MaskNoise {
    /// `RandomAdd` probability (0.15).
    pub add_p: f32,
    /// `RandomCut` probability (0.05).
    pub cut_p: f32,
    /// `RandomEllipses` probability (0.2).
    pub ellipses_p: f32,
}

impl Default for MaskNoise {
    fn default() -> Self {
        MaskNoise { add_p: 0.15, cut_p: 0.05, ellipses_p: 0.2 }
    }
}

/// The mask's bounding box, pixel index ranges [x0, x1) × [y0, y1).
#[derive(Clone, Copy, Debug)]
struct Bbox {
    x0: f32,
    y0: f32,
    x1: f32,
    y1: f32,
}

type Op = fn(&mut Planar, Bbox, &mut dyn rand::RngCore);

impl MaskNoise {
    /// A noisy copy of a `{0, 1}` mask; an empty mask is returned unchanged.
    pub fn apply<R: Rng>(&self, mask: &Planar, rng: &mut R) -> Planar {
        let mut out = mask.clone();
        let ops: [(f32, Op); 3] =
            [(self.add_p, random_add), (self.cut_p, random_cut), (self.ellipses_p, random_ellipses)];
        for (p, op) in ops {
            if rng.random::<f32>() >= p {
                continue;
            }
            let Some(bbox) = bbox(&out) else { return out };
            for _ in 0..TRIES {
                let mut candidate = out.clone();
                op(&mut candidate, bbox, rng);
                if VALID_FRACTION.contains(&foreground(&candidate)) {
                    out = candidate;
                    break;
                }
            }
        }
        out
    }
}

/// Foreground fraction of a mask.
fn foreground(mask: &Planar) -> f32 {
    mask.data.iter().filter(|&&v| v > 0.5).count() as f32 / mask.data.len() as f32
}

fn bbox(mask: &Planar) -> Option<Bbox> {
    let w = mask.width;
    let mut b: Option<Bbox> = None;
    for (i, _) in mask.data.iter().enumerate().filter(|(_, v)| **v > 0.5) {
        let (x, y) = ((i % w) as f32, (i / w) as f32);
        let e = b.get_or_insert(Bbox { x0: x, y0: y, x1: x + 1.0, y1: y + 1.0 });
        *e = Bbox { x0: e.x0.min(x), y0: e.y0.min(y), x1: e.x1.max(x + 1.0), y1: e.y1.max(y + 1.0) };
    }
    b
}

/// Sets every pixel whose centre satisfies `inside` to `value`.
fn paint(mask: &mut Planar, value: f32, inside: impl Fn(f32, f32) -> bool) {
    let w = mask.width;
    for (i, v) in mask.data.iter_mut().enumerate() {
        if inside((i % w) as f32 + 0.5, (i / w) as f32 + 0.5) {
            *v = value;
        }
    }
}

/// `RandomAdd`: a box of 10–40 % of the bounding box's sides centred on a random point of its border.
fn random_add(mask: &mut Planar, b: Bbox, rng: &mut dyn rand::RngCore) {
    let (bw, bh) = (b.x1 - b.x0, b.y1 - b.y0);
    let (hw, hh) = (0.5 * bw * rng.random_range(0.1..0.4), 0.5 * bh * rng.random_range(0.1..0.4));
    let t: f32 = rng.random();
    let (cx, cy) = match rng.random_range(0..4) {
        0 => (b.x0 + t * bw, b.y0),
        1 => (b.x0 + t * bw, b.y1),
        2 => (b.x0, b.y0 + t * bh),
        _ => (b.x1, b.y0 + t * bh),
    };
    paint(mask, 1.0, |x, y| (x - cx).abs() < hw && (y - cy).abs() < hh);
}

/// `RandomCut`: removes 25–50 % of the bounding box from one of its sides.
fn random_cut(mask: &mut Planar, b: Bbox, rng: &mut dyn rand::RngCore) {
    let f: f32 = rng.random_range(0.25..0.5);
    let (cut_x, cut_y) = (f * (b.x1 - b.x0), f * (b.y1 - b.y0));
    match rng.random_range(0..4) {
        0 => paint(mask, 0.0, |x, _| x < b.x0 + cut_x),
        1 => paint(mask, 0.0, |x, _| x > b.x1 - cut_x),
        2 => paint(mask, 0.0, |_, y| y < b.y0 + cut_y),
        _ => paint(mask, 0.0, |_, y| y > b.y1 - cut_y),
    }
}

/// `RandomEllipses`: Poisson(50) ellipses, each added or dropped with probability 1/2.
fn random_ellipses(mask: &mut Planar, b: Bbox, rng: &mut dyn rand::RngCore) {
    let scale = 0.0125 * (b.x1 - b.x0).max(b.y1 - b.y0);
    let gamma2 =
        |rng: &mut dyn rand::RngCore| -scale * ((1.0 - rng.random::<f32>()).ln() + (1.0 - rng.random::<f32>()).ln());
    for _ in 0..poisson(rng, ELLIPSES_MEAN) {
        let (cx, cy) = (rng.random_range(b.x0..b.x1), rng.random_range(b.y0..b.y1));
        let (ra, rb) = (gamma2(rng).max(0.5), gamma2(rng).max(0.5));
        let (s, c) = rng.random_range(0.0..std::f32::consts::PI).sin_cos();
        let value = if rng.random::<bool>() { 1.0 } else { 0.0 };
        paint(mask, value, |x, y| {
            let (dx, dy) = (x - cx, y - cy);
            let (u, v) = (c * dx + s * dy, -s * dx + c * dy);
            (u / ra).powi(2) + (v / rb).powi(2) <= 1.0
        });
    }
}

/// A Poisson(λ) sample (Knuth's product method; fine for λ ≈ 50 in f64).
fn poisson(rng: &mut dyn rand::RngCore, lambda: f64) -> usize {
    let limit = (-lambda).exp();
    let (mut k, mut p) = (0, rng.random::<f64>());
    while p > limit {
        k += 1;
        p *= rng.random::<f64>();
    }
    k
}

#[cfg(test)]
mod tests {
    use latentfusion_core::seed;

    use super::*;

    fn disc(size: usize, radius: f32) -> Planar {
        let mut m = Planar::zeros(1, size, size);
        let c = size as f32 / 2.0;
        paint(&mut m, 1.0, |x, y| (x - c).powi(2) + (y - c).powi(2) < radius * radius);
        m
    }

    #[test]
    fn mask_noise_keeps_the_foreground_fraction_valid_or_the_mask_unchanged() {
        let always = MaskNoise { add_p: 1.0, cut_p: 1.0, ellipses_p: 1.0 };
        let mut changed = 0;
        for radius in [6.0, 12.0, 17.0] {
            let mask = disc(32, radius);
            for s in 0..30 {
                let noisy = always.apply(&mask, &mut seed::rng(s, &[radius as u64]));
                assert!(noisy.data.iter().all(|&v| v == 0.0 || v == 1.0));
                if noisy != mask {
                    changed += 1;
                    let f = foreground(&noisy);
                    assert!(VALID_FRACTION.contains(&f), "radius {radius} seed {s}: fraction {f}");
                }
            }
        }
        assert!(changed > 60, "only {changed} of 90 masks changed");
        // A tiny mask (1 % of the image) can never become valid: every step is rejected.
        let tiny = disc(32, 2.0);
        assert_eq!(always.apply(&tiny, &mut seed::rng(1, &[])), tiny);
        // Deterministic per seed.
        let m = disc(32, 12.0);
        assert_eq!(always.apply(&m, &mut seed::rng(5, &[])), always.apply(&m, &mut seed::rng(5, &[])));
    }

    #[test]
    fn cut_removes_a_side_and_add_grows_the_mask() {
        let mask = disc(32, 12.0);
        let b = bbox(&mask).unwrap();
        let before = foreground(&mask);
        let mut cut = mask.clone();
        random_cut(&mut cut, b, &mut seed::rng(2, &[]));
        assert!(foreground(&cut) < 0.9 * before);
        assert!(cut.data.iter().zip(&mask.data).all(|(c, m)| c <= m), "a cut only removes pixels");
        let mut add = mask.clone();
        random_add(&mut add, b, &mut seed::rng(2, &[]));
        assert!(foreground(&add) > before);
        assert!(add.data.iter().zip(&mask.data).all(|(a, m)| a >= m), "an add only adds pixels");
    }

    #[test]
    fn poisson_mean_is_lambda() {
        let mut rng = seed::rng(9, &[]);
        let n = 2000;
        let mean = (0..n).map(|_| poisson(&mut rng, 50.0)).sum::<usize>() as f64 / n as f64;
        assert!((mean - 50.0).abs() < 1.0, "{mean}");
    }
}
