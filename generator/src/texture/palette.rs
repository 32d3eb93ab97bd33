//! Random harmonious palettes for the procedural textures: a random base hue plus the offsets of a
//! colour scheme (analogous, complementary, triadic, split-complementary, monochrome), random
//! saturation, values spread so neighbouring colours stay distinct.

use glam::Vec3;
use rand::Rng;
use rand::seq::SliceRandom;

use super::srgb_to_linear;

/// Hue offsets in turns of each colour scheme; colour i takes offset `i % len`.
const SCHEMES: [&[f32]; 5] = [
    &[0.0, 0.08, -0.08],          // analogous
    &[0.0, 0.5],                  // complementary
    &[0.0, 1.0 / 3.0, 2.0 / 3.0], // triadic
    &[0.0, 0.42, 0.58],           // split-complementary
    &[0.0],                       // monochrome
];

/// 2 to 5 linear-RGB colours in [0, 1].
#[derive(Clone, Debug)]
pub(super) struct Palette {
    colors: Vec<Vec3>,
}

impl Palette {
    /// A random palette of 2 to 5 colours.
    pub(super) fn random(rng: &mut impl Rng) -> Palette {
        let n = rng.random_range(2..=5usize);
        let offsets = SCHEMES[rng.random_range(0..SCHEMES.len())];
        let hue = rng.random::<f32>();
        let saturation = rng.random_range(0.25..0.9f32);
        let (v_lo, v_hi) = (rng.random_range(0.15..0.45f32), rng.random_range(0.75..1.0f32));
        let mut values: Vec<f32> = (0..n).map(|i| v_lo + (v_hi - v_lo) * i as f32 / (n - 1) as f32).collect();
        values.shuffle(rng);
        let colors = values
            .into_iter()
            .enumerate()
            .map(|(i, v)| {
                let h = hue + offsets[i % offsets.len()] + rng.random_range(-0.02..0.02f32);
                let s = (saturation + rng.random_range(-0.15..0.15f32)).clamp(0.0, 1.0);
                hsv_to_srgb(h, s, v).map(srgb_to_linear)
            })
            .collect();
        Palette { colors }
    }

    /// Number of colours.
    pub(super) fn len(&self) -> usize {
        self.colors.len()
    }

    /// Colour `i`, cycling through the palette.
    pub(super) fn color(&self, i: usize) -> Vec3 {
        self.colors[i % self.colors.len()]
    }

    /// The palette as a piecewise-linear ramp over `t` in [0, 1] (clamped).
    pub(super) fn ramp(&self, t: f32) -> Vec3 {
        let x = t.clamp(0.0, 1.0) * (self.colors.len() - 1) as f32;
        let i = (x as usize).min(self.colors.len() - 2);
        self.colors[i].lerp(self.colors[i + 1], x - i as f32)
    }
}

/// HSV (hue in turns, wrapped; saturation and value in [0, 1]) to sRGB-encoded RGB in [0, 1].
fn hsv_to_srgb(h: f32, s: f32, v: f32) -> Vec3 {
    let k = |n: f32| {
        let k = (n + 6.0 * (h - h.floor())) % 6.0;
        v - v * s * k.min(4.0 - k).clamp(0.0, 1.0)
    };
    Vec3::new(k(5.0), k(3.0), k(1.0))
}

#[cfg(test)]
mod tests {
    use super::*;
    use latentfusion_core::seed;

    #[test]
    fn hsv_primaries() {
        assert_eq!(hsv_to_srgb(0.0, 1.0, 1.0), Vec3::X);
        assert!((hsv_to_srgb(1.0 / 3.0, 1.0, 1.0) - Vec3::Y).abs().max_element() < 1e-6);
        assert!((hsv_to_srgb(-1.0 / 3.0, 1.0, 0.5) - Vec3::Z * 0.5).abs().max_element() < 1e-6);
        assert_eq!(hsv_to_srgb(0.3, 0.0, 0.7), Vec3::splat(0.7));
    }

    #[test]
    fn palettes_have_2_to_5_distinct_colours_in_range() {
        for s in 0..200 {
            let p = Palette::random(&mut seed::rng(s, &[]));
            assert!((2..=5).contains(&p.len()));
            for i in 0..p.len() {
                let c = p.color(i);
                assert!(c.cmpge(Vec3::ZERO).all() && c.cmple(Vec3::ONE).all(), "{c}");
                assert!((p.color(i + 1) - c).abs().max_element() > 1e-3, "seed {s}: equal neighbours");
            }
            assert_eq!(p.ramp(0.0), p.color(0));
            assert!((p.ramp(1.0) - p.color(p.len() - 1)).abs().max_element() < 1e-6);
        }
    }
}
