//! Built-in procedural textures, the default stand-in for LatentFusion's MS-COCO images: fBm noise
//! through a palette, stripes, checks, Voronoi cells and noise-warped stripes. Every pattern has an
//! integer number of periods per tile, so it tiles seamlessly under wrap addressing.

use glam::{Vec2, Vec3};
use rand::Rng;

use super::Texture;
use super::noise::{Fbm, tile_uv};
use super::palette::Palette;

/// Side of a procedural texture when none is given.
pub const DEFAULT_TEXTURE_SIZE: u32 = 256;

/// The kinds of procedural texture.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ProceduralKind {
    /// Fractal value or gradient noise mapped through a palette ramp.
    Noise,
    /// Straight stripes of 2 to 4 palette colours, random angle and widths, hard or soft edges.
    Stripes,
    /// Two-colour checks, random scale, optionally rotated.
    Checks,
    /// Voronoi cells coloured from the palette, optionally with dark borders.
    Cells,
    /// Stripes whose phase is displaced by fBm noise (wood/marble-like).
    WarpedStripes,
}

impl ProceduralKind {
    /// Every kind, in declaration order.
    pub const ALL: [ProceduralKind; 5] = [Self::Noise, Self::Stripes, Self::Checks, Self::Cells, Self::WarpedStripes];

    /// Short name, as recorded in metadata.
    pub fn name(self) -> &'static str {
        match self {
            Self::Noise => "noise",
            Self::Stripes => "stripes",
            Self::Checks => "checks",
            Self::Cells => "cells",
            Self::WarpedStripes => "warped-stripes",
        }
    }

    /// A kind drawn uniformly.
    pub fn random(rng: &mut impl Rng) -> ProceduralKind {
        Self::ALL[rng.random_range(0..Self::ALL.len())]
    }

    /// A random `size` x `size` texture of this kind (size at least 1) with a random palette.
    pub fn generate(self, rng: &mut impl Rng, size: u32) -> Texture {
        let size = size.max(1);
        let palette = Palette::random(rng);
        match self {
            Self::Noise => {
                let field = Fbm::random(rng, size).field(rng, size);
                render(size, |i, _| palette.ramp(field[i]))
            }
            Self::Stripes => {
                let stripes = Stripes::random(rng, &palette);
                render(size, |_, uv| stripes.color(stripes.phase(uv)))
            }
            Self::Checks => {
                let checks = Checks::random(rng, &palette);
                render(size, |_, uv| checks.color(uv))
            }
            Self::Cells => {
                let cells = Cells::random(rng, &palette);
                render(size, |_, uv| cells.color(uv))
            }
            Self::WarpedStripes => {
                let stripes = Stripes::random(rng, &palette);
                let field = Fbm::random(rng, size).field(rng, size);
                let amplitude = rng.random_range(0.2..1.5f32);
                render(size, |i, uv| stripes.color(stripes.phase(uv) + amplitude * field[i]))
            }
        }
    }
}

/// A random procedural texture of a uniformly drawn kind, `size` x `size` texels.
pub fn procedural_texture(rng: &mut impl Rng, size: u32) -> Texture {
    ProceduralKind::random(rng).generate(rng, size)
}

/// Evaluates `f(texel index, texel-centre uv)` over a `size` x `size` tile.
fn render(size: u32, f: impl Fn(usize, Vec2) -> Vec3) -> Texture {
    let texels = (0..size * size).map(|i| f(i as usize, tile_uv(i, size))).collect();
    Texture::from_texels(size, size, texels)
}

/// Stripes across the integer direction `dir`: the phase `dir . uv + offset` has an integer period
/// in u and v. Band i covers phases `[starts[i], starts[i + 1])` of each unit period.
struct Stripes {
    dir: Vec2,
    offset: f32,
    starts: Vec<f32>,
    colors: Vec<Vec3>,
    /// Half-width of the blend across band edges, in phase units (0: hard edges).
    soft: f32,
}

impl Stripes {
    fn random(rng: &mut impl Rng, palette: &Palette) -> Stripes {
        let (a, b) = (rng.random_range(0..=8i32), rng.random_range(-8..=8i32));
        let dir = if a == 0 && b == 0 { Vec2::X } else { Vec2::new(a as f32, b as f32) };
        let n = rng.random_range(2..=4usize);
        let first = rng.random_range(0..palette.len());
        let colors = (0..n).map(|i| palette.color(first + i)).collect();
        let widths: Vec<f32> = (0..n).map(|_| rng.random_range(0.3..1.0f32)).collect();
        let total: f32 = widths.iter().sum();
        let starts = widths.iter().scan(0.0, |s, w| Some(std::mem::replace(s, *s + w / total))).collect();
        let narrowest = widths.iter().fold(f32::INFINITY, |m, &w| m.min(w)) / total;
        let soft = if rng.random_bool(0.5) { rng.random_range(0.1..0.45) * narrowest } else { 0.0 };
        Stripes { dir, offset: rng.random(), starts, colors, soft }
    }

    fn phase(&self, uv: Vec2) -> f32 {
        self.dir.dot(uv) + self.offset
    }

    /// Colour at `phase` (any real; period 1), blended halfway into the neighbour at band edges.
    fn color(&self, phase: f32) -> Vec3 {
        let p = phase - phase.floor();
        let n = self.colors.len();
        let i = self.starts.iter().rposition(|&s| s <= p).unwrap_or(0);
        let (start, end) = (self.starts[i], self.starts.get(i + 1).copied().unwrap_or(1.0));
        let own = self.colors[i];
        if self.soft <= 0.0 {
            return own;
        }
        let edge_blend = |d: f32| 0.5 * (1.0 - smoothstep(d / self.soft));
        if end - p < p - start {
            own.lerp(self.colors[(i + 1) % n], edge_blend(end - p))
        } else {
            own.lerp(self.colors[(i + n - 1) % n], edge_blend(p - start))
        }
    }
}

/// Checks on the lattice spanned by (a, b) and (-b, a): rotated by atan(b / a); `a + b` even makes
/// the colour parity repeat with period 1 in u and v.
struct Checks {
    a: f32,
    b: f32,
    offset: Vec2,
    colors: [Vec3; 2],
}

impl Checks {
    fn random(rng: &mut impl Rng, palette: &Palette) -> Checks {
        let (a, b) = if rng.random_bool(0.5) {
            (2 * rng.random_range(1..=8i32), 0)
        } else {
            let a = rng.random_range(1..=8i32);
            let b = a % 2 + 2 * rng.random_range(0..=3i32);
            (a, if rng.random_bool(0.5) { b } else { -b })
        };
        let first = rng.random_range(0..palette.len());
        let colors = [palette.color(first), palette.color(first + 1)];
        Checks { a: a as f32, b: b as f32, offset: Vec2::new(rng.random(), rng.random()), colors }
    }

    fn color(&self, uv: Vec2) -> Vec3 {
        let s = self.a * uv.x + self.b * uv.y + self.offset.x;
        let t = -self.b * uv.x + self.a * uv.y + self.offset.y;
        self.colors[((s.floor() + t.floor()) as i64).rem_euclid(2) as usize]
    }
}

/// Voronoi cells of random sites under the torus metric (so they tile), optionally with dark borders
/// where the second-nearest site is almost as near as the nearest.
struct Cells {
    sites: Vec<Vec2>,
    colors: Vec<Vec3>,
    /// Border half-width in uv units (0: no borders).
    border: f32,
    border_shade: f32,
}

impl Cells {
    fn random(rng: &mut impl Rng, palette: &Palette) -> Cells {
        let n = rng.random_range(6..=48usize);
        let sites = (0..n).map(|_| Vec2::new(rng.random(), rng.random())).collect();
        let colors = (0..n).map(|_| palette.color(rng.random_range(0..palette.len()))).collect();
        let border = if rng.random_bool(0.5) { rng.random_range(0.004..0.02) } else { 0.0 };
        Cells { sites, colors, border, border_shade: rng.random_range(0.05..0.3) }
    }

    fn color(&self, uv: Vec2) -> Vec3 {
        let (mut d1, mut d2, mut nearest) = (f32::INFINITY, f32::INFINITY, 0);
        for (i, &site) in self.sites.iter().enumerate() {
            let d = site - uv;
            let d = (d - d.round()).length_squared();
            if d < d1 {
                (d2, d1, nearest) = (d1, d, i);
            } else if d < d2 {
                d2 = d;
            }
        }
        let own = self.colors[nearest];
        if self.border <= 0.0 {
            return own;
        }
        let gap = d2.sqrt() - d1.sqrt();
        own.lerp(own * self.border_shade, 1.0 - smoothstep(gap / self.border))
    }
}

/// Hermite smoothstep of `t` clamped to [0, 1].
fn smoothstep(t: f32) -> f32 {
    let t = t.clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

#[cfg(test)]
mod tests {
    use super::*;
    use latentfusion_core::seed;

    const SIZE: u32 = 64;

    /// Mean absolute difference (summed over channels) between column x0 and x1, or rows if `rows`.
    fn line_diff(t: &Texture, a: u32, b: u32, rows: bool) -> f32 {
        let n = t.width();
        let texel = |i, j| if rows { t.texel(j, i) } else { t.texel(i, j) };
        (0..n).map(|j| (texel(a, j) - texel(b, j)).abs().element_sum()).sum::<f32>() / n as f32
    }

    /// How much the wrap-around seam exceeds twice the largest step between neighbouring columns or rows
    /// (a texture that does not tile has a seam many times the largest step).
    fn seam_excess(t: &Texture) -> f32 {
        let n = t.width();
        [false, true]
            .into_iter()
            .map(|rows| {
                let step = (0..n - 1).map(|i| line_diff(t, i, i + 1, rows)).fold(0.0, f32::max);
                line_diff(t, n - 1, 0, rows) - 2.0 * step
            })
            .fold(f32::NEG_INFINITY, f32::max)
    }

    #[test]
    fn every_kind_is_deterministic_varied_in_range_and_seamless() {
        for kind in ProceduralKind::ALL {
            for s in 0..12 {
                let t = kind.generate(&mut seed::rng(s, &[]), SIZE);
                assert_eq!((t.width(), t.height()), (SIZE, SIZE));
                assert!(t == kind.generate(&mut seed::rng(s, &[]), SIZE), "{kind:?} seed {s} not deterministic");
                assert!(
                    t != kind.generate(&mut seed::rng(s + 100, &[]), SIZE),
                    "{kind:?}: seeds {s} and {} agree",
                    s + 100
                );
                assert!(t.texels().iter().all(|c| c.cmpge(Vec3::ZERO).all() && c.cmple(Vec3::ONE).all()), "{kind:?}");
                assert!(t.texels().iter().any(|&c| c != t.texels()[0]), "{kind:?} seed {s} is constant");
                assert!(seam_excess(&t) <= 1e-6, "{kind:?} seed {s}: seam {}", seam_excess(&t));
            }
        }
    }

    #[test]
    fn seam_measure_flags_a_ramp() {
        let ramp = render(SIZE, |_, uv| Vec3::splat(uv.x));
        assert!(seam_excess(&ramp) > 0.5);
    }

    #[test]
    fn random_kind_covers_every_kind() {
        let rng = &mut seed::rng(7, &[]);
        let drawn: Vec<_> = (0..100).map(|_| ProceduralKind::random(rng)).collect();
        for kind in ProceduralKind::ALL {
            assert!(drawn.contains(&kind), "{kind:?} never drawn");
        }
    }

    #[test]
    fn procedural_texture_has_the_requested_size() {
        let t = procedural_texture(&mut seed::rng(1, &[]), DEFAULT_TEXTURE_SIZE);
        assert_eq!((t.width(), t.height()), (DEFAULT_TEXTURE_SIZE, DEFAULT_TEXTURE_SIZE));
        assert_eq!(procedural_texture(&mut seed::rng(1, &[]), 0).width(), 1);
    }

    #[test]
    fn soft_stripes_are_continuous_across_edges() {
        let palette = Palette::random(&mut seed::rng(2, &[]));
        let mut stripes = Stripes::random(&mut seed::rng(2, &[]), &palette);
        stripes.soft = 0.01;
        for &edge in &stripes.starts {
            let (below, above) = (stripes.color(edge - 1e-4), stripes.color(edge + 1e-4));
            assert!((below - above).abs().max_element() < 0.05, "{below} vs {above}");
        }
    }
}
