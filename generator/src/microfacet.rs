//! Beckmann microfacet distribution (Walter et al. 2007, "Microfacet Models for Refraction through
//! Rough Surfaces"), in pbrt's vocabulary and local shading frame (normal = +z), plus Schlick's
//! Fresnel and the roughness parameters LatentFusion randomises.
//!
//! The paper's text says Beckmann; the released LatentFusion code actually shades with pyrender's
//! GGX. We implement the paper's Beckmann with α = r², r as LatentFusion's
//! roughness, which keeps the same random ranges.

use glam::{Vec2, Vec3};
use rand::Rng;
use std::f32::consts::{PI, TAU};

/// Smallest Beckmann α, as pbrt-v3's `BeckmannDistribution` (keeps D finite at wm = +z).
/// pyrender's α ≥ 0.04 clamp (against point-light fireflies) is deliberately not applied here;
/// material sampling may impose it if wanted.
pub const MIN_ALPHA: f32 = 1e-3;

/// Beckmann distribution of microfacet normals with RMS slope `alpha`, isotropic.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Beckmann {
    /// RMS slope α, at least [`MIN_ALPHA`].
    pub alpha: f32,
}

/// cos²θ of a local-frame unit direction.
#[inline]
fn cos2_theta(w: Vec3) -> f32 {
    w.z * w.z
}

/// tan²θ of a local-frame unit direction; +∞ on the horizon.
#[inline]
fn tan2_theta(w: Vec3) -> f32 {
    (1.0 - cos2_theta(w)).max(0.0) / cos2_theta(w)
}

impl Beckmann {
    /// A distribution with RMS slope `alpha`, clamped to ≥ [`MIN_ALPHA`] (NaN also gives MIN_ALPHA).
    #[inline]
    pub fn new(alpha: f32) -> Self {
        Self { alpha: alpha.max(MIN_ALPHA) }
    }

    /// D(wm) = exp(−tan²θm/α²) / (π α² cos⁴θm); 0 for wm on or below the horizon.
    #[inline]
    pub fn d(&self, wm: Vec3) -> f32 {
        let tan2 = tan2_theta(wm);
        let cos4 = cos2_theta(wm) * cos2_theta(wm);
        if wm.z <= 0.0 || !tan2.is_finite() || cos4 < 1e-16 {
            return 0.0;
        }
        let a2 = self.alpha * self.alpha;
        let e = tan2 / a2;
        // exp(−88) underflows f32; skip libm's slow underflow path.
        if e > 87.0 {
            return 0.0;
        }
        (-e).exp() / (PI * a2 * cos4)
    }

    /// Smith Λ(w) by Walter et al.'s rational approximation (2007, eq. 27, as Mitsuba and pbrt-v3):
    /// with a = 1/(α tanθ), Λ = (1 − 1.259a + 0.396a²)/(3.535a + 2.181a²) for a < 1.6, else 0.
    /// The exact form (erf(a) − 1)/2 + exp(−a²)/(2a√π) needs erfc and exp per direction; the
    /// approximation's G1 is within 0.35% of it. Symmetric in ±z (pbrt); +∞ on the horizon, 0 at
    /// the normal.
    #[inline]
    pub fn lambda(&self, w: Vec3) -> f32 {
        let tan2 = tan2_theta(w);
        if tan2 == 0.0 {
            return 0.0;
        }
        if !tan2.is_finite() {
            return f32::INFINITY;
        }
        let a = 1.0 / (self.alpha * tan2.sqrt());
        if a >= 1.6 {
            return 0.0;
        }
        (1.0 - 1.259 * a + 0.396 * a * a) / (3.535 * a + 2.181 * a * a)
    }

    /// Smith masking G1(w) = 1/(1 + Λ(w)); 0 on the horizon.
    #[inline]
    pub fn g1(&self, w: Vec3) -> f32 {
        1.0 / (1.0 + self.lambda(w))
    }

    /// Height-correlated masking-shadowing G = 1/(1 + Λ(wo) + Λ(wi)) (Heitz 2014, pbrt-v4's choice).
    /// Chosen because it is more accurate: the separable G1·G1 = 1/(1 + Λo + Λi + ΛoΛi) counts
    /// occlusion by the same heights twice, so it is never larger. Mitsuba uses the separable form,
    /// available as [`Beckmann::g_separable`].
    #[inline]
    pub fn g(&self, wo: Vec3, wi: Vec3) -> f32 {
        1.0 / (1.0 + self.lambda(wo) + self.lambda(wi))
    }

    /// Separable masking-shadowing G = G1(wo)·G1(wi) (Walter 2007, Mitsuba).
    #[inline]
    pub fn g_separable(&self, wo: Vec3, wi: Vec3) -> f32 {
        self.g1(wo) * self.g1(wi)
    }

    /// Density of [`Beckmann::sample_wm`] over solid angle: D(wm)·cosθm (full distribution, not
    /// visible normals).
    #[inline]
    pub fn pdf(&self, wm: Vec3) -> f32 {
        self.d(wm) * wm.z
    }

    /// Samples a microfacet normal with density [`Beckmann::pdf`]: tan²θ = −α² ln(1−u1), φ = 2π u2.
    /// `u` in [0, 1)²; u1 → 1 gives a horizon normal (D = 0), never NaN.
    #[inline]
    pub fn sample_wm(&self, u: Vec2) -> Vec3 {
        let tan2 = -self.alpha * self.alpha * (-u.x).ln_1p();
        let cos = 1.0 / (1.0 + tan2).sqrt();
        let sin = (1.0 - cos * cos).max(0.0).sqrt();
        let (sin_phi, cos_phi) = (TAU * u.y).sin_cos();
        Vec3::new(sin * cos_phi, sin * sin_phi, cos)
    }
}

/// Beckmann α from a Blinn-Phong exponent n: α = √(2/(n+2)) (Walter 2007). LatentFusion's
/// roughness r = (2/(n+2))^¼ is √α, so this is also α = r².
#[inline]
pub fn alpha_from_blinn_phong(n: f32) -> f32 {
    (2.0 / (n + 2.0)).sqrt()
}

/// LatentFusion roughness r = (2/(n+2))^¼ over the 100 MERL Blinn-Phong exponents: min, median, max.
/// α = r².
pub const MERL_ROUGHNESS_QUANTILES: [f32; 3] = [0.064, 0.305, 0.903];

/// Draws a Beckmann α like LatentFusion's MERL Blinn-Phong table, reconstructed from its quantiles.
///
/// We do not have the original `merl_blinn_phong.csv`; this is **not** the table. It is a two-piece
/// log-uniform distribution that reproduces the table's documented minimum, median and maximum of
/// α = r² ([`MERL_ROUGHNESS_QUANTILES`]: 0.0041, 0.093, 0.815): with probability ½ α is log-uniform on
/// [min, median], otherwise on [median, max], so half the mass sits in the glossy decade below 0.093.
/// Clamped to ≥ [`MIN_ALPHA`].
pub fn sample_alpha(rng: &mut impl Rng) -> f32 {
    let [lo, mid, hi] = MERL_ROUGHNESS_QUANTILES.map(|r| r * r);
    let (a, b) = if rng.random::<bool>() { (lo, mid) } else { (mid, hi) };
    let t: f32 = rng.random();
    (a * (b / a).powf(t)).max(MIN_ALPHA)
}

/// Schlick's Fresnel F = F0 + (1 − F0)(1 − cosθ)⁵, cosθ clamped to [0, 1].
#[inline]
pub fn fresnel_schlick(f0: Vec3, cos_theta: f32) -> Vec3 {
    let m = 1.0 - cos_theta.clamp(0.0, 1.0);
    let m2 = m * m;
    f0 + (Vec3::ONE - f0) * (m2 * m2 * m)
}

/// Unit direction at polar angle `theta` (radians) and azimuth `phi`, local frame.
#[cfg(test)]
pub(crate) fn spherical(theta: f32, phi: f32) -> Vec3 {
    Vec3::new(theta.sin() * phi.cos(), theta.sin() * phi.sin(), theta.cos())
}

#[cfg(test)]
mod tests {
    use super::*;
    use latentfusion_core::seed;

    /// 2π ∫ f(θ) sinθ dθ over [θ0, θ1], midpoint rule in f64.
    fn integrate_theta(f: impl Fn(f32) -> f32, theta0: f64, theta1: f64, n: usize) -> f64 {
        let h = (theta1 - theta0) / n as f64;
        let sum: f64 = (0..n)
            .map(|i| {
                let t = theta0 + (i as f64 + 0.5) * h;
                f(t as f32) as f64 * t.sin()
            })
            .sum();
        std::f64::consts::TAU * sum * h
    }

    #[test]
    fn d_is_normalised() {
        for alpha in [0.01, 0.05, 0.1, 0.3, 0.7] {
            let b = Beckmann::new(alpha);
            let total =
                integrate_theta(|t| b.d(spherical(t, 0.3)) * t.cos(), 0.0, std::f64::consts::FRAC_PI_2, 200_000);
            assert!((total - 1.0).abs() < 1e-3, "alpha {alpha}: ∫D cos = {total}");
        }
    }

    #[test]
    fn matches_mitsuba_reference_values() {
        // Mitsuba 3's mi.MicrofacetDistribution(Beckmann, 0.3): eval and smith_g1 (Walter's rational
        // G1; the exact erf form gives 0.989848 and 0.645816).
        let b = Beckmann::new(0.3);
        let close = |x: f32, y: f32| (x - y).abs() < 2e-6 * y.max(1.0);
        assert!(close(b.d(Vec3::Z), 3.536777), "{}", b.d(Vec3::Z));
        let d20 = b.d(spherical(20f32.to_radians(), 1.0));
        assert!(close(d20, 1.040903), "{d20}");
        let g70 = b.g1(spherical(70f32.to_radians(), 0.0));
        let g85 = b.g1(spherical(85f32.to_radians(), 2.0));
        assert!(close(g70, 0.992663), "{g70}");
        assert!(close(g85, 0.646018), "{g85}");
    }

    #[test]
    fn guards_give_zero_not_nan() {
        let b = Beckmann::new(0.0);
        assert_eq!(b.alpha, MIN_ALPHA);
        assert_eq!(Beckmann::new(f32::NAN).alpha, MIN_ALPHA);
        assert!(b.d(Vec3::Z).is_finite() && b.d(Vec3::Z) > 0.0);
        assert_eq!(b.lambda(Vec3::Z), 0.0);
        assert_eq!(b.g1(Vec3::Z), 1.0);
        for w in [Vec3::X, Vec3::new(0.6, 0.0, -0.8), -Vec3::Z] {
            assert_eq!(b.d(w), 0.0);
            assert_eq!(b.pdf(w), 0.0);
        }
        assert_eq!(b.g1(Vec3::X), 0.0);
        assert_eq!(b.g(Vec3::X, Vec3::Z), 0.0);
        let big = Beckmann::new(0.5);
        assert_eq!(big.sample_wm(Vec2::ZERO), Vec3::Z);
        let edge = big.sample_wm(Vec2::new(1.0, 0.25));
        assert!(edge.is_finite() && big.d(edge) == 0.0, "{edge}");
        // Large a = 1/(α tanθ): Λ = 0, G1 = 1.
        let g = b.g1(spherical(0.5, 0.0));
        assert!(g > 0.999_99 && g <= 1.0);
    }

    #[test]
    fn height_correlated_g_exceeds_separable() {
        let b = Beckmann::new(0.5);
        let (wo, wi) = (spherical(1.3, 0.0), spherical(1.4, 2.0));
        let (lo, li) = (b.lambda(wo), b.lambda(wi));
        let (g, gs) = (b.g(wo, wi), b.g_separable(wo, wi));
        assert!(lo > 0.05 && li > 0.05, "{lo} {li}");
        assert!((gs - 1.0 / ((1.0 + lo) * (1.0 + li))).abs() < 1e-6);
        assert!(g > gs && (g - 1.0 / (1.0 + lo + li)).abs() < 1e-6, "{g} vs {gs}");
        assert_eq!(b.g(wo, Vec3::Z), b.g1(wo));
    }

    #[test]
    fn sample_wm_matches_pdf() {
        // Chi-square over 16 θ bins × 4 φ bins below θmax plus one tail bin; expected counts
        // integrated from pdf().
        let b = Beckmann::new(0.3);
        let mut rng = seed::rng(7, &[0]);
        let (n, nt, np) = (200_000usize, 16usize, 4usize);
        let theta_max = 0.7f64;
        let mut counts = vec![0usize; nt * np + 1];
        for _ in 0..n {
            let wm = b.sample_wm(Vec2::new(rng.random(), rng.random()));
            let (theta, phi) = (wm.z.acos() as f64, wm.y.atan2(wm.x).rem_euclid(TAU) as f64);
            let it = ((theta / theta_max) * nt as f64) as usize;
            let ip = ((phi / std::f64::consts::TAU) * np as f64) as usize % np;
            counts[if it < nt { it * np + ip } else { nt * np }] += 1;
        }
        let pdf = |t: f32| b.pdf(spherical(t, 0.0));
        let mut expected = vec![0.0; nt * np + 1];
        for it in 0..nt {
            let (t0, t1) = (it as f64 * theta_max / nt as f64, (it + 1) as f64 * theta_max / nt as f64);
            let p = integrate_theta(pdf, t0, t1, 2000) / np as f64;
            expected[it * np..(it + 1) * np].fill(p * n as f64);
        }
        expected[nt * np] = integrate_theta(pdf, theta_max, std::f64::consts::FRAC_PI_2, 20_000) * n as f64;
        let mut chi2 = 0.0;
        for (i, (&c, &e)) in counts.iter().zip(&expected).enumerate() {
            assert!(e > 20.0, "bin {i} too small: {e}");
            chi2 += (c as f64 - e).powi(2) / e;
        }
        // 65 bins: mean 64, sd ≈ 11.3; 120 is ≈ 5 sd.
        assert!(chi2 < 120.0, "chi2 = {chi2}");
    }

    #[test]
    fn blinn_phong_round_trip() {
        for n in [1.0f32, 10.0, 100.0, 1e4, 1e5] {
            let alpha = alpha_from_blinn_phong(n);
            let r = (2.0 / (n + 2.0)).powf(0.25);
            assert!((alpha - r * r).abs() < 1e-6 * alpha.max(1e-3), "n {n}");
            let back = 2.0 / (alpha * alpha) - 2.0;
            assert!((back - n).abs() < 1e-4 * n.max(1.0), "n {n}: {back}");
        }
    }

    #[test]
    fn fresnel_endpoints() {
        let f0 = Vec3::new(0.04, 0.5, 0.9);
        assert!(fresnel_schlick(f0, 1.0).abs_diff_eq(f0, 1e-7));
        assert!(fresnel_schlick(f0, 0.0).abs_diff_eq(Vec3::ONE, 1e-7));
        let mid = fresnel_schlick(f0, 0.5);
        assert!(mid.cmpgt(f0).all() && mid.cmplt(Vec3::ONE).all());
    }

    #[test]
    fn sample_alpha_reproduces_merl_quantiles() {
        let mut rng = seed::rng(3, &[1]);
        let mut a: Vec<f32> = (0..20_001).map(|_| sample_alpha(&mut rng)).collect();
        a.sort_by(f32::total_cmp);
        let (min, med, max) = (a[0], a[a.len() / 2], a[a.len() - 1]);
        assert!((0.004096..0.0045).contains(&min), "min {min}");
        assert!((0.75..=0.8155).contains(&max), "max {max}");
        assert!((med / 0.093 - 1.0).abs() < 0.05, "median {med}");
        // Log-uniform halves: the lower quartile is the geometric mean of min and median.
        let q1 = a[a.len() / 4];
        assert!((q1 / (0.004096f32 * 0.093).sqrt() - 1.0).abs() < 0.08, "q1 {q1}");
    }
}
