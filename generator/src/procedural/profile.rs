//! 2D shapes for the sweep parts: lathe profiles in (radius, height) (solids, open shells such as
//! vases and mug bodies, tubes such as lamp shades), random smooth radius curves, and extrusion
//! outlines (circles, polygons, stars, blobs).

use std::f32::consts::TAU;

use glam::Vec2;
use rand::Rng;

/// A piecewise-smooth 2D polyline: runs of points, each starting exactly where the previous one
/// ended; the joints between runs are sharp creases. Profiles are (scale or radius, height) and run
/// counter-clockwise around the solid's section; outlines run counter-clockwise around the origin and
/// are star-shaped with respect to it.
pub type Runs = Vec<Vec<Vec2>>;

/// Points along a profile's smooth side.
pub const SIDE_ROWS: usize = 24;
/// Rings on a flat cap.
pub const CAP_RINGS: usize = 3;
/// Segments of a polygon or star edge.
const EDGE_STEPS: usize = 6;
/// Points around a blob outline.
const BLOB_POINTS: usize = 64;

/// `n` equal steps from `a` to `b`, both ends exact.
pub fn segment(a: Vec2, b: Vec2, n: usize) -> Vec<Vec2> {
    (0..=n).map(|i| if i == n { b } else { a.lerp(b, i as f32 / n as f32) }).collect()
}

/// `f` at `n + 1` equally spaced parameters in [0, 1].
pub fn sample(n: usize, f: impl Fn(f32) -> Vec2) -> Vec<Vec2> {
    (0..=n).map(|i| f(i as f32 / n as f32)).collect()
}

/// Drops empty runs and makes every run start bit-exactly where the previous one ended (and, when
/// `closed`, the last one end where the first starts), so that sweeps weld without gaps.
pub fn chained(mut runs: Runs, closed: bool) -> Runs {
    runs.retain(|r| r.windows(2).any(|w| w[0] != w[1]));
    for k in 1..runs.len() {
        runs[k][0] = runs[k - 1][runs[k - 1].len() - 1];
    }
    if closed && let Some(&start) = runs.first().and_then(|r| r.first()) {
        runs.last_mut().and_then(|r| r.last_mut()).into_iter().for_each(|p| *p = start);
    }
    runs
}

/// A smooth random curve on [0, 1]: Catmull-Rom through random control values.
#[derive(Clone, Debug)]
pub struct Wave(Vec<f32>);

impl Wave {
    /// Draws a number of control values from `points` (at least 2), each in `[lo, hi)`.
    pub fn random(rng: &mut impl Rng, points: std::ops::Range<usize>, lo: f32, hi: f32) -> Wave {
        let n = rng.random_range(points).max(2);
        Wave((0..n).map(|_| rng.random_range(lo..hi)).collect())
    }

    /// Value at `t` in [0, 1] (ends clamped).
    pub fn at(&self, t: f32) -> f32 {
        let c = &self.0;
        let x = t.clamp(0.0, 1.0) * (c.len() - 1) as f32;
        let i = (x as usize).min(c.len() - 2);
        let f = x - i as f32;
        let (p0, p1, p2, p3) = (c[i.saturating_sub(1)], c[i], c[i + 1], c[(i + 2).min(c.len() - 1)]);
        let (f2, f3) = (f * f, f * f * f);
        0.5 * (2.0 * p1
            + (p2 - p0) * f
            + (2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3) * f2
            + (3.0 * p1 - p0 - 3.0 * p2 + p3) * f3)
    }
}

/// Closed solid of revolution: bottom disc, side `radius(t)` at height `t · height`, top disc
/// (a zero end radius closes that end in a pole instead).
pub fn solid(radius: impl Fn(f32) -> f32, height: f32) -> Runs {
    let side = sample(SIDE_ROWS, |t| Vec2::new(radius(t), t * height));
    let (bottom, top) = (side[0], side[SIDE_ROWS]);
    chained(vec![segment(Vec2::ZERO, bottom, CAP_RINGS), side, segment(top, Vec2::new(0.0, height), CAP_RINGS)], false)
}

/// Outer wall up and inner wall (`wall` thinner, down to height `floor`) of a thin-walled lathe.
fn walls(radius: impl Fn(f32) -> f32, height: f32, wall: f32, floor: f32) -> (Vec<Vec2>, Vec<Vec2>) {
    let outer = sample(SIDE_ROWS, |t| Vec2::new(radius(t), t * height));
    let inner = sample(SIDE_ROWS, |t| {
        let y = height - t * (height - floor);
        let r = radius(y / height);
        Vec2::new((r - wall).max(0.5 * r), y)
    });
    (outer, inner)
}

/// Open-topped thin-walled vessel (mug body, vase, bowl) with a floor `wall` thick.
pub fn shell(radius: impl Fn(f32) -> f32, height: f32, wall: f32) -> Runs {
    let (outer, inner) = walls(radius, height, wall, wall);
    let (o0, o1, i1) = (outer[0], outer[SIDE_ROWS], inner[SIDE_ROWS]);
    let runs = vec![
        segment(Vec2::ZERO, o0, CAP_RINGS),
        outer,
        segment(o1, inner[0], 1),
        inner,
        segment(i1, Vec2::new(0.0, i1.y), CAP_RINGS),
    ];
    chained(runs, false)
}

/// Tube open at both ends (lamp shade, ring), `wall` thick.
pub fn tube(radius: impl Fn(f32) -> f32, height: f32, wall: f32) -> Runs {
    let (outer, inner) = walls(radius, height, wall, 0.0);
    let (bottom, top) = (segment(inner[SIDE_ROWS], outer[0], 1), segment(outer[SIDE_ROWS], inner[0], 1));
    let runs = vec![bottom, outer, top, inner];
    chained(runs, true)
}

/// Closed circle of `n` segments, radius 1.
pub fn circle(n: usize) -> Runs {
    chained(vec![(0..=n).map(|i| Vec2::from_angle(TAU * i as f32 / n as f32)).collect()], true)
}

/// Closed outline through `corners` (counter-clockwise), one sharp-edged run per side.
fn polyline(corners: &[Vec2]) -> Runs {
    let runs = (0..corners.len()).map(|i| segment(corners[i], corners[(i + 1) % corners.len()], EDGE_STEPS));
    chained(runs.collect(), true)
}

/// Irregular convex-ish polygon, 3 to 8 sides.
pub fn polygon(rng: &mut impl Rng) -> Runs {
    let n = rng.random_range(3..=8);
    let jitter = 0.3 / n as f32;
    let corners: Vec<Vec2> = (0..n)
        .map(|i| {
            let a = TAU * (i as f32 / n as f32 + rng.random_range(-jitter..jitter));
            Vec2::from_angle(a) * rng.random_range(0.75..1.0)
        })
        .collect();
    polyline(&corners)
}

/// Star with 4 to 9 points and a random inner radius.
pub fn star(rng: &mut impl Rng) -> Runs {
    let n = rng.random_range(4..=9);
    let inner = rng.random_range(0.35..0.75);
    let corners: Vec<Vec2> = (0..2 * n)
        .map(|i| Vec2::from_angle(TAU * i as f32 / (2 * n) as f32) * if i % 2 == 0 { 1.0 } else { inner })
        .collect();
    polyline(&corners)
}

/// Smooth blob: radius 1 + a few random low harmonics (kept above 0.4).
pub fn blob(rng: &mut impl Rng) -> Runs {
    let harmonics: Vec<(f32, f32, f32)> =
        (2..=5).map(|k| (k as f32, rng.random_range(0.0..0.5 / k as f32), rng.random_range(0.0..TAU))).collect();
    let points = (0..=BLOB_POINTS).map(|i| {
        let a = TAU * i as f32 / BLOB_POINTS as f32;
        let r: f32 = 1.0 + harmonics.iter().map(|&(k, amp, phase)| amp * (k * a + phase).cos()).sum::<f32>();
        Vec2::from_angle(a) * r.max(0.4)
    });
    chained(vec![points.collect()], true)
}

/// One of polygon, star or blob.
pub fn random_outline(rng: &mut impl Rng) -> Runs {
    match rng.random_range(0..3) {
        0 => polygon(rng),
        1 => star(rng),
        _ => blob(rng),
    }
}

/// A random vase-like lathe profile about one unit tall: solid, open shell or tube.
pub fn random_lathe(rng: &mut impl Rng) -> Runs {
    let wave = Wave::random(rng, 3..7, 0.15, 0.45);
    let height = rng.random_range(0.5..1.2);
    let radius = move |t: f32| wave.at(t).max(0.08);
    match rng.random_range(0..3) {
        0 => solid(radius, height),
        1 => shell(radius, height, 0.03),
        _ => tube(radius, height, 0.03),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn wave_interpolates_its_control_values() {
        let w = Wave(vec![1.0, 3.0, 2.0]);
        assert_eq!((w.at(0.0), w.at(0.5), w.at(1.0)), (1.0, 3.0, 2.0));
        assert!(w.at(0.25) > 1.0 && w.at(0.25) < 3.0);
    }

    #[test]
    fn runs_chain_exactly_and_close() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for runs in [star(&mut rng), polygon(&mut rng), blob(&mut rng), tube(|t| 0.3 + 0.1 * t, 1.0, 0.02)] {
            for k in 1..runs.len() {
                assert_eq!(runs[k][0], *runs[k - 1].last().unwrap());
            }
            assert_eq!(runs[0][0], *runs.last().unwrap().last().unwrap());
        }
        let s = solid(|_| 0.5, 2.0);
        assert_eq!((s.len(), s[0][0], *s[2].last().unwrap()), (3, Vec2::ZERO, Vec2::new(0.0, 2.0)));
    }

    #[test]
    fn outlines_are_counter_clockwise_and_star_shaped() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        for _ in 0..20 {
            let runs = random_outline(&mut rng);
            let pts: Vec<Vec2> = runs.iter().flat_map(|r| r.windows(2).map(|w| w[0])).collect();
            for (i, p) in pts.iter().enumerate() {
                assert!(p.perp_dot(pts[(i + 1) % pts.len()]) > 0.0, "fan triangle {i} not CCW");
            }
        }
    }
}
