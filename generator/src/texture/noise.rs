//! Tileable noise: value and gradient (Perlin) noise on an integer lattice wrapped with a period, and
//! their fractal sum (fBm) over a square tile, normalised to [0, 1]. Every octave has an integer
//! number of cells per tile, so the field repeats seamlessly.

use glam::Vec2;
use rand::Rng;
use rand::seq::SliceRandom;

/// Lattice hash and gradient tables drawn from an RNG.
struct Lattice {
    perm: [u8; 256],
    gradients: [Vec2; 256],
}

impl Lattice {
    fn random(rng: &mut impl Rng) -> Lattice {
        let mut perm: [u8; 256] = std::array::from_fn(|i| i as u8);
        perm.shuffle(rng);
        let gradients = std::array::from_fn(|i| Vec2::from_angle(i as f32 * std::f32::consts::TAU / 256.0));
        Lattice { perm, gradients }
    }

    /// Hash of lattice point (x, y) of octave `octave`.
    fn hash(&self, x: u32, y: u32, octave: u32) -> u8 {
        let h = self.perm[((x + octave * 101) & 255) as usize] as u32;
        self.perm[((h + y + octave * 59) & 255) as usize]
    }
}

/// Value noise (lattice values in [0, 1]) or gradient noise (Perlin, about [-0.7, 0.7]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum NoiseBasis {
    /// Smoothly interpolated random lattice values.
    Value,
    /// Perlin gradient noise.
    Gradient,
}

/// fBm parameters: base cells per tile, octave count, amplitude gain per octave.
#[derive(Clone, Copy, Debug)]
pub(super) struct Fbm {
    pub(super) basis: NoiseBasis,
    pub(super) base_period: u32,
    pub(super) octaves: u32,
    pub(super) gain: f32,
}

impl Fbm {
    /// Random parameters for a `size`-texel tile: base period 2 to 8 cells, 3 to 6 octaves (fewer
    /// when the finest octave would have under 2 texels per cell), gain 0.35 to 0.65.
    pub(super) fn random(rng: &mut impl Rng, size: u32) -> Fbm {
        let basis = if rng.random_bool(0.5) { NoiseBasis::Value } else { NoiseBasis::Gradient };
        let base_period = rng.random_range(2..=8u32);
        let mut octaves = rng.random_range(3..=6u32);
        while octaves > 1 && base_period << (octaves - 1) > size / 2 {
            octaves -= 1;
        }
        Fbm { basis, base_period, octaves, gain: rng.random_range(0.35..0.65) }
    }

    /// The fBm over a `size` x `size` tile (row-major), normalised to [0, 1] by its own range.
    pub(super) fn field(&self, rng: &mut impl Rng, size: u32) -> Vec<f32> {
        let lattice = Lattice::random(rng);
        let mut f: Vec<f32> = (0..size * size)
            .map(|i| {
                let uv = tile_uv(i, size);
                (0..self.octaves)
                    .map(|o| {
                        let period = self.base_period << o;
                        self.gain.powi(o as i32) * noise(&lattice, self.basis, uv * period as f32, period, o)
                    })
                    .sum()
            })
            .collect();
        normalise(&mut f);
        f
    }
}

/// Centre of texel `i` (row-major) of a `size` x `size` tile, in [0, 1]^2.
pub(super) fn tile_uv(i: u32, size: u32) -> Vec2 {
    (Vec2::new((i % size) as f32, (i / size) as f32) + 0.5) / size as f32
}

/// Noise at lattice-space point `p`, periodic with `period` cells in x and y.
fn noise(lattice: &Lattice, basis: NoiseBasis, p: Vec2, period: u32, octave: u32) -> f32 {
    let cell = p.floor();
    let d = p - cell;
    let (x0, y0) = ((cell.x as u32) % period, (cell.y as u32) % period);
    let (x1, y1) = ((x0 + 1) % period, (y0 + 1) % period);
    let corner = |x: u32, y: u32, offset: Vec2| {
        let h = lattice.hash(x, y, octave);
        match basis {
            NoiseBasis::Value => h as f32 / 255.0,
            NoiseBasis::Gradient => lattice.gradients[h as usize].dot(d - offset),
        }
    };
    let (fx, fy) = (fade(d.x), fade(d.y));
    let bottom = lerp(corner(x0, y0, Vec2::ZERO), corner(x1, y0, Vec2::X), fx);
    let top = lerp(corner(x0, y1, Vec2::Y), corner(x1, y1, Vec2::ONE), fx);
    lerp(bottom, top, fy)
}

/// Perlin's quintic fade 6t^5 - 15t^4 + 10t^3 (C2 across cells).
fn fade(t: f32) -> f32 {
    t * t * t * (t * (t * 6.0 - 15.0) + 10.0)
}

fn lerp(a: f32, b: f32, t: f32) -> f32 {
    a + (b - a) * t
}

/// Maps `values` affinely onto [0, 1] (a constant field becomes 0.5).
fn normalise(values: &mut [f32]) {
    let (lo, hi) = values.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &v| (lo.min(v), hi.max(v)));
    let span = hi - lo;
    for v in values {
        *v = if span > 0.0 { ((*v - lo) / span).clamp(0.0, 1.0) } else { 0.5 };
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use latentfusion_core::seed;

    #[test]
    fn noise_is_periodic_and_continuous() {
        let lattice = Lattice::random(&mut seed::rng(3, &[]));
        for basis in [NoiseBasis::Value, NoiseBasis::Gradient] {
            for p in [Vec2::new(0.3, 1.7), Vec2::new(4.9, 0.01)] {
                let a = noise(&lattice, basis, p, 5, 1);
                assert!((a - noise(&lattice, basis, p + Vec2::new(5.0, 10.0), 5, 1)).abs() < 1e-5);
                assert!((a - noise(&lattice, basis, p + Vec2::splat(1e-4), 5, 1)).abs() < 1e-2);
            }
            // Gradient noise vanishes on the lattice; value noise equals the lattice value there.
            let at = noise(&lattice, basis, Vec2::new(2.0, 3.0), 5, 0);
            let want = if basis == NoiseBasis::Value { lattice.hash(2, 3, 0) as f32 / 255.0 } else { 0.0 };
            assert!((at - want).abs() < 1e-6);
        }
    }

    #[test]
    fn fbm_field_spans_unit_range() {
        let rng = &mut seed::rng(4, &[]);
        let fbm = Fbm::random(rng, 64);
        assert!(fbm.base_period << (fbm.octaves - 1) <= 32);
        let f = fbm.field(rng, 64);
        assert_eq!(f.len(), 64 * 64);
        let (lo, hi) = f.iter().fold((1.0f32, 0.0f32), |(lo, hi), &v| (lo.min(v), hi.max(v)));
        assert_eq!((lo, hi), (0.0, 1.0));
    }
}
