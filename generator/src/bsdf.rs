//! The surface BSDF: a Lambertian base (Fresnel-coupled, Ashikhmin–Shirley 2000) plus a Beckmann
//! specular lobe (Walter et al. 2007: Beckmann D, Smith G, Schlick F) in the metalness workflow,
//! with pbrt's three verbs `f`, `sample`, `pdf` in the local shading frame, and the [`Frame`] that
//! maps render space to that frame.
//!
//! LatentFusion's released code shades with pyrender's GGX; this follows the paper's Beckmann.

use crate::microfacet::{Beckmann, fresnel_schlick};
use glam::{Vec2, Vec3};
use std::f32::consts::{FRAC_1_PI, TAU};

/// Dielectric reflectance at normal incidence (η = 1.5), the metalness workflow's F0 for m = 0.
pub const DIELECTRIC_F0: f32 = 0.04;

/// An orthonormal basis whose z axis is a shading normal (Duff et al. 2017, branchless ONB).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Frame {
    /// First tangent.
    pub x: Vec3,
    /// Second tangent, z × x.
    pub y: Vec3,
    /// The normal.
    pub z: Vec3,
}

impl Frame {
    /// The right-handed frame around the unit normal `n` (glam's `any_orthonormal_pair` is Duff's ONB).
    #[inline]
    pub fn from_normal(n: Vec3) -> Self {
        let (x, y) = n.any_orthonormal_pair();
        Self { x, y, z: n }
    }

    /// A render-space vector in this frame's coordinates (normal = +z).
    #[inline]
    pub fn to_local(&self, v: Vec3) -> Vec3 {
        Vec3::new(v.dot(self.x), v.dot(self.y), v.dot(self.z))
    }

    /// A local-frame vector back in render space.
    #[inline]
    pub fn from_local(&self, v: Vec3) -> Vec3 {
        self.x * v.x + self.y * v.y + self.z * v.z
    }
}

/// Coupled Lambertian diffuse plus Beckmann specular reflection. Directions are local (n = +z) and
/// point away from the surface; there is no transmission.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bsdf {
    /// Diffuse albedo ρd.
    pub diffuse: Vec3,
    /// Specular reflectance at normal incidence.
    pub f0: Vec3,
    /// Microfacet distribution of the specular lobe.
    pub spec: Beckmann,
}

/// One sampled direction: `f · cosθi / pdf` is its Monte-Carlo weight.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BsdfSample {
    /// Incident direction, local frame, above the horizon.
    pub wi: Vec3,
    /// BSDF value f(wo, wi).
    pub f: Vec3,
    /// Mixture density of `wi` over solid angle, as [`Bsdf::pdf`].
    pub pdf: f32,
}

/// Rec. 709 luminance.
#[inline]
fn luminance(c: Vec3) -> f32 {
    c.dot(Vec3::new(0.2126, 0.7152, 0.0722))
}

/// Normalised half vector of two upper-hemisphere directions, None if either is at or below the horizon.
#[inline]
fn half_vector(wo: Vec3, wi: Vec3) -> Option<Vec3> {
    if wo.z <= 0.0 || wi.z <= 0.0 {
        return None;
    }
    (wo + wi).try_normalize()
}

impl Bsdf {
    /// Metalness workflow (glTF, LatentFusion's pyrender material): F0 = mix(0.04, albedo, m),
    /// ρd = albedo·(1 − m); `metalness` is clamped to [0, 1], `alpha` as [`Beckmann::new`].
    pub fn metal_rough(albedo: Vec3, metalness: f32, alpha: f32) -> Self {
        let m = metalness.clamp(0.0, 1.0);
        Self { diffuse: albedo * (1.0 - m), f0: Vec3::splat(DIELECTRIC_F0).lerp(albedo, m), spec: Beckmann::new(alpha) }
    }

    /// f(wo, wi) = f_d + D·F(wo·wm)·G/(4 cosθi cosθo), 0 if either is below the horizon, with the
    /// Ashikhmin–Shirley (2000) coupled diffuse
    /// f_d = 28/(23π)·ρd·(1 − F0)·(1 − (1 − cosθi/2)⁵)·(1 − (1 − cosθo/2)⁵).
    ///
    /// Not pyrender's (1 − F(wo·wm))·ρd/π: that weight gains energy (the white furnace gives 1.017
    /// at θo = 57°, α = 0.05, F0 = 0.04), because the specular lobe reflects F(cosθo) while the
    /// diffuse loses only about F0. The coupled form is reciprocal, its albedo is
    /// ρd(1 − F0)(1 − (1 − cosθo/2)⁵), which leaves room for the Schlick-weighted specular lobe, so
    /// the directional albedo stays ≤ 1 (white-furnace test).
    #[inline]
    pub fn f(&self, wo: Vec3, wi: Vec3) -> Vec3 {
        self.at(wo).f(wi)
    }

    /// The BSDF with `wo` fixed: the terms that depend on wo only (Λ(wo), the diffuse coupling) are
    /// computed once, for evaluating many lights at one shading point.
    #[inline]
    pub fn at(&self, wo: Vec3) -> BsdfAt {
        let diffuse = self.diffuse * (Vec3::ONE - self.f0) * ((28.0 / 23.0) * FRAC_1_PI * schlick_complement(wo.z));
        BsdfAt { bsdf: *self, wo, lambda_o: self.spec.lambda(wo), diffuse }
    }

    /// Probability of sampling the specular lobe: its share of F0 vs ρd luminance, in [0.1, 0.9].
    #[inline]
    fn p_spec(&self) -> f32 {
        let (s, d) = (luminance(self.f0), luminance(self.diffuse));
        if s + d > 0.0 { (s / (s + d)).clamp(0.1, 0.9) } else { 0.5 }
    }

    /// Mixture density of [`Bsdf::sample`]: p_spec·D(wm)cosθm/(4|wo·wm|) + (1 − p_spec)·cosθi/π.
    #[inline]
    pub fn pdf(&self, wo: Vec3, wi: Vec3) -> f32 {
        let Some(wm) = half_vector(wo, wi) else { return 0.0 };
        let p = self.p_spec();
        p * self.spec.pdf(wm) / (4.0 * wo.dot(wm)) + (1.0 - p) * wi.z * FRAC_1_PI
    }

    /// Samples wi: with probability p_spec a Beckmann half vector reflected about wo, otherwise a
    /// cosine-weighted direction. `pdf` is the mixture density, so f·cosθi/pdf is unbiased.
    /// None when wo is below the horizon or wi lands below it (zero contribution).
    #[inline]
    pub fn sample(&self, wo: Vec3, uc: f32, u: Vec2) -> Option<BsdfSample> {
        if wo.z <= 0.0 {
            return None;
        }
        let wi = if uc < self.p_spec() {
            let wm = self.spec.sample_wm(u);
            2.0 * wo.dot(wm) * wm - wo
        } else {
            cosine_hemisphere(u)
        };
        let pdf = self.pdf(wo, wi);
        (pdf > 0.0).then(|| BsdfSample { wi, f: self.f(wo, wi), pdf })
    }
}

/// A [`Bsdf`] at a fixed outgoing direction (see [`Bsdf::at`]).
#[derive(Clone, Copy, Debug)]
pub struct BsdfAt {
    bsdf: Bsdf,
    wo: Vec3,
    lambda_o: f32,
    /// ρd(1 − F0)·28/(23π)·(1 − (1 − cosθo/2)⁵).
    diffuse: Vec3,
}

impl BsdfAt {
    /// f(wo, wi) as [`Bsdf::f`]: coupled diffuse plus D·F·G/(4 cosθi cosθo), G height-correlated.
    #[inline]
    pub fn f(&self, wi: Vec3) -> Vec3 {
        let Some(wm) = half_vector(self.wo, wi) else { return Vec3::ZERO };
        let s = &self.bsdf.spec;
        let g = 1.0 / (1.0 + self.lambda_o + s.lambda(wi));
        let specular = fresnel_schlick(self.bsdf.f0, self.wo.dot(wm)) * (s.d(wm) * g / (4.0 * wi.z * self.wo.z));
        self.diffuse * schlick_complement(wi.z) + specular
    }
}

/// 1 − (1 − cosθ/2)⁵, Ashikhmin–Shirley's diffuse Fresnel complement.
#[inline]
fn schlick_complement(cos_theta: f32) -> f32 {
    let m = 1.0 - 0.5 * cos_theta;
    let m2 = m * m;
    1.0 - m2 * m2 * m
}

/// Cosine-weighted direction on the +z hemisphere (density cosθ/π).
#[inline]
fn cosine_hemisphere(u: Vec2) -> Vec3 {
    let r = u.x.sqrt();
    let (s, c) = (TAU * u.y).sin_cos();
    Vec3::new(r * c, r * s, (1.0 - u.x).max(0.0).sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::microfacet::spherical;
    use latentfusion_core::seed;
    use rand::Rng;

    fn random_upper(rng: &mut impl Rng) -> Vec3 {
        spherical(rng.random::<f32>() * 1.55, rng.random::<f32>() * TAU)
    }

    fn u2(rng: &mut impl Rng) -> Vec2 {
        Vec2::new(rng.random(), rng.random())
    }

    /// Mean and standard error of f·cosθi/pdf over `n` samples from `sample`, luminance-free (channel x).
    fn albedo(b: &Bsdf, wo: Vec3, n: usize, rng: &mut impl Rng) -> (f64, f64) {
        let (mut s, mut s2) = (0.0f64, 0.0f64);
        for _ in 0..n {
            let w = b.sample(wo, rng.random(), u2(rng)).map_or(0.0, |s| (s.f.x * s.wi.z / s.pdf) as f64);
            s += w;
            s2 += w * w;
        }
        let mean = s / n as f64;
        (mean, ((s2 / n as f64 - mean * mean) / n as f64).sqrt())
    }

    #[test]
    fn frame_is_orthonormal_and_round_trips() {
        let mut rng = seed::rng(11, &[0]);
        for n in [Vec3::Z, -Vec3::Z, Vec3::X, Vec3::new(0.0, 0.6, -0.8)]
            .into_iter()
            .chain((0..50).map(|_| spherical(rng.random::<f32>() * 3.1, rng.random::<f32>() * TAU)))
        {
            let f = Frame::from_normal(n);
            assert!(f.x.cross(f.y).abs_diff_eq(n, 1e-5), "not right-handed for {n}");
            assert!(f.x.dot(n).abs() < 1e-5 && f.y.dot(n).abs() < 1e-5 && (f.x.length() - 1.0).abs() < 1e-5);
            assert!(f.to_local(n).abs_diff_eq(Vec3::Z, 1e-5));
            let v = Vec3::new(0.3, -1.2, 0.5);
            assert!(f.from_local(f.to_local(v)).abs_diff_eq(v, 1e-5));
        }
    }

    #[test]
    fn metal_rough_mixes_f0_and_diffuse() {
        let albedo = Vec3::new(0.8, 0.4, 0.2);
        let b = Bsdf::metal_rough(albedo, 0.25, 0.2);
        assert!(b.diffuse.abs_diff_eq(albedo * 0.75, 1e-6));
        assert!(b.f0.abs_diff_eq(Vec3::splat(0.03) + albedo * 0.25, 1e-6));
        assert_eq!(b.spec.alpha, 0.2);
    }

    #[test]
    fn f_is_reciprocal_and_zero_below_horizon() {
        let mut rng = seed::rng(11, &[1]);
        for _ in 0..500 {
            let b = Bsdf::metal_rough(Vec3::new(0.9, 0.5, 0.3), rng.random(), rng.random::<f32>() * 0.8);
            let (wo, wi) = (random_upper(&mut rng), random_upper(&mut rng));
            let (a, c) = (b.f(wo, wi), b.f(wi, wo));
            assert!(a.is_finite() && a.cmpge(Vec3::ZERO).all(), "{a}");
            assert!((a - c).abs().max_element() <= 1e-5 * a.max_element().max(1.0), "{a} vs {c}");
            let below = wi * Vec3::new(1.0, 1.0, -1.0);
            assert_eq!(b.f(wo, below), Vec3::ZERO);
            assert_eq!(b.f(below, wo), Vec3::ZERO);
            assert_eq!(b.pdf(wo, below), 0.0);
        }
    }

    #[test]
    fn white_furnace_never_gains_energy() {
        let mut rng = seed::rng(11, &[2]);
        for metalness in [0.0, 1.0] {
            for alpha in [0.05, 0.2, 0.5, 0.9] {
                let b = Bsdf::metal_rough(Vec3::ONE, metalness, alpha);
                for theta in [0.0f32, 0.5, 1.0, 1.3, 1.5] {
                    let (mean, se) = albedo(&b, spherical(theta, 0.7), 20_000, &mut rng);
                    assert!(mean <= 1.0 + 4.0 * se + 1e-3, "m {metalness} α {alpha} θ {theta}: {mean} ± {se}");
                    assert!(mean > 0.3 || theta > 1.2, "m {metalness} α {alpha} θ {theta}: {mean} lost energy");
                    if metalness == 0.0 && theta == 0.0 && alpha <= 0.5 {
                        // Normal incidence: 0.96·(1 − 2⁻⁵) diffuse + ≈ F0 specular = 0.970.
                        assert!((mean - 0.970).abs() < 0.01, "α {alpha}: dielectric albedo {mean}");
                    }
                }
            }
        }
    }

    #[test]
    fn white_metal_loses_only_a_little() {
        // F0 = 1, ρd = 0, α = 0.3: single scattering loses what multiple scattering would return.
        // Quadrature of the same BRDF gives 0.9997, 0.985, 0.95, 0.92 at these angles.
        let b = Bsdf::metal_rough(Vec3::ONE, 1.0, 0.3);
        let mut rng = seed::rng(11, &[3]);
        let mut previous = 1.0f64;
        for theta in [0.0f32, 0.6, 0.9, 1.1] {
            let (mean, se) = albedo(&b, spherical(theta, 0.0), 200_000, &mut rng);
            assert!(mean > 0.9 && mean <= 1.0 + 4.0 * se, "θ {theta}: {mean} ± {se}");
            assert!(theta == 0.0 || mean + 4.0 * se < previous.min(1.0), "θ {theta}: {mean} ± {se} ≥ {previous}");
            previous = mean;
        }
    }

    #[test]
    fn coupled_diffuse_albedo_has_closed_form() {
        // ∫ f_d cosθi dωi = ρd (1 − F0)(1 − (1 − cosθo/2)⁵), by midpoint quadrature in (cosθi, φ).
        let b = Bsdf::metal_rough(Vec3::new(1.0, 0.5, 0.25), 0.0, 0.3);
        let n = 400;
        for theta in [0.0f32, 0.7, 1.4] {
            let wo = spherical(theta, 0.0);
            let at = b.at(wo);
            let sum: Vec3 = (0..n * n)
                .map(|k| {
                    let (z, phi) = (((k / n) as f32 + 0.5) / n as f32, ((k % n) as f32 + 0.5) / n as f32 * TAU);
                    let r = (1.0 - z * z).sqrt();
                    at.diffuse * schlick_complement(Vec3::new(r * phi.cos(), r * phi.sin(), z).z) * z
                })
                .sum();
            let integral = sum * TAU / (n * n) as f32;
            let expected = b.diffuse * (Vec3::ONE - b.f0) * schlick_complement(wo.z);
            assert!(integral.abs_diff_eq(expected, 1e-4), "θ {theta}: {integral} vs {expected}");
        }
    }

    #[test]
    fn sample_weight_matches_f_and_pdf() {
        let mut rng = seed::rng(11, &[4]);
        let b = Bsdf::metal_rough(Vec3::new(0.7, 0.6, 0.5), 0.5, 0.25);
        let wo = spherical(0.6, 1.0);
        for _ in 0..2000 {
            let Some(s) = b.sample(wo, rng.random(), u2(&mut rng)) else { continue };
            assert!(s.wi.z > 0.0 && (s.wi.length() - 1.0).abs() < 1e-4);
            let expected = b.f(wo, s.wi) * s.wi.z / b.pdf(wo, s.wi);
            assert!((s.f * s.wi.z / s.pdf).abs_diff_eq(expected, 1e-4 * expected.max_element()));
        }
    }

    #[test]
    fn sample_histogram_matches_pdf() {
        // Equal-solid-angle bins in (cosθ, φ); expected mass per bin integrated from pdf(wo, wi).
        let b = Bsdf::metal_rough(Vec3::splat(0.8), 0.6, 0.3);
        let wo = spherical(0.7, 0.0);
        let (n, nc, np, sub) = (200_000usize, 10usize, 12usize, 12usize);
        let mut counts = vec![0usize; nc * np];
        let mut rng = seed::rng(11, &[5]);
        for _ in 0..n {
            if let Some(s) = b.sample(wo, rng.random(), u2(&mut rng)) {
                let ic = ((s.wi.z * nc as f32) as usize).min(nc - 1);
                let ip = ((s.wi.y.atan2(s.wi.x).rem_euclid(TAU) / TAU * np as f32) as usize).min(np - 1);
                counts[ic * np + ip] += 1;
            }
        }
        let bin_area = TAU as f64 / (nc * np) as f64;
        let mut chi2 = 0.0;
        for ic in 0..nc {
            for ip in 0..np {
                let mass: f64 = (0..sub * sub)
                    .map(|k| {
                        let z = (ic as f32 + ((k / sub) as f32 + 0.5) / sub as f32) / nc as f32;
                        let phi = (ip as f32 + ((k % sub) as f32 + 0.5) / sub as f32) / np as f32 * TAU;
                        let r = (1.0 - z * z).sqrt();
                        b.pdf(wo, Vec3::new(r * phi.cos(), r * phi.sin(), z)) as f64
                    })
                    .sum::<f64>()
                    * bin_area
                    / (sub * sub) as f64;
                let expected = mass * n as f64;
                if expected > 5.0 {
                    chi2 += (counts[ic * np + ip] as f64 - expected).powi(2) / expected;
                }
            }
        }
        // 120 bins: mean ≈ 120, sd ≈ 15.5; small-bin quadrature error adds a little.
        assert!(chi2 < 200.0, "chi2 = {chi2}");
    }
}
