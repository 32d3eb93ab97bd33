//! Scene randomisation: per component a random material, per view a random
//! object pose that keeps the object in frame and 3 to 8 coloured point lights around it (or one
//! set of lights per object, fixed in its frame). Every draw takes an explicit RNG, so a scene is a
//! pure function of its seed.

use glam::Vec3;
use latentfusion_core::rotation::{random_direction, random_rotation};
use latentfusion_core::seed;
use latentfusion_core::{Camera, Intrinsics, Rigid, Viewport};
use rand::Rng;
use rayon::prelude::*;

use crate::config::{GenerateConfig, Mode, Roughness};
use crate::microfacet::sample_alpha;
use crate::render::{BaseColor, Light, Material};
use crate::texture::TextureLibrary;

/// A sample of a uniform range [lo, hi).
pub fn uniform(rng: &mut impl Rng, [lo, hi]: [f32; 2]) -> f32 {
    if lo == hi { lo } else { rng.random_range(lo..hi) }
}

fn uniform3(rng: &mut impl Rng, range: [f32; 2]) -> Vec3 {
    Vec3::new(uniform(rng, range), uniform(rng, range), uniform(rng, range))
}

/// One random material per mesh slot: a texture with probability p_texture, else a uniform colour.
/// Each slot draws from its own seed, so procedural textures are generated in parallel.
pub fn sample_materials(
    cfg: &GenerateConfig,
    slots: usize,
    textures: &TextureLibrary,
    rng: &mut impl Rng,
) -> Vec<Material> {
    let seeds: Vec<u64> = (0..slots.max(1)).map(|_| rng.random()).collect();
    seeds.par_iter().map(|&s| sample_material(cfg, textures, &mut seed::rng(s, &[]))).collect()
}

fn sample_material(cfg: &GenerateConfig, textures: &TextureLibrary, rng: &mut impl Rng) -> Material {
    let textured = rng.random::<f32>() < cfg.p_texture;
    let base = match textured.then(|| textures.pick(rng)).flatten() {
        Some((texture, source)) => BaseColor::Texture {
            texture,
            tint: uniform3(rng, cfg.texture_tint),
            uv_scale: uniform(rng, cfg.uv_scale),
            source,
        },
        None => BaseColor::Uniform(uniform3(rng, cfg.uniform_color)),
    };
    let alpha = match cfg.roughness {
        Roughness::Named(_) => sample_alpha(rng),
        Roughness::Range([lo, hi]) => (lo.ln() + rng.random::<f32>() * (hi.ln() - lo.ln())).exp(),
    };
    Material { base, alpha, metalness: uniform(rng, cfg.metalness) }
}

/// Whether a sphere of `radius` at camera-frame `center` lies inside the view frustum: on the inner
/// side of the four planes through the camera centre and the image edges, by at least `radius`.
pub fn sphere_in_frame(k: &Intrinsics, center: Vec3, radius: f32) -> bool {
    let (w, h) = (k.width as f32, k.height as f32);
    let planes = [
        Vec3::new(1.0, 0.0, k.cx / k.fx),
        Vec3::new(-1.0, 0.0, (w - k.cx) / k.fx),
        Vec3::new(0.0, 1.0, k.cy / k.fy),
        Vec3::new(0.0, -1.0, (h - k.cy) / k.fy),
    ];
    center.z > radius && planes.iter().all(|n| n.normalize().dot(center) >= radius)
}

/// A uniform random rotation and a translation from the configured ranges, redrawn until the object's
/// bounding sphere is in frame (after 100 tries the translation is pulled to the optical axis).
pub fn sample_pose(cfg: &GenerateConfig, radius: f32, rng: &mut impl Rng) -> Rigid {
    let k = cfg.camera.intrinsics();
    let q = random_rotation(rng);
    let mut t = Vec3::ZERO;
    for _ in 0..100 {
        t = Vec3::new(
            uniform(rng, cfg.translation_x),
            uniform(rng, cfg.translation_y),
            uniform(rng, cfg.translation_z),
        );
        if sphere_in_frame(&k, t, radius) {
            return Rigid::from_quat(q, t);
        }
    }
    let z = t.z.max(cfg.translation_z[1]);
    Rigid::from_quat(q, Vec3::new(k.width as f32 / 2.0 - k.cx, k.height as f32 / 2.0 - k.cy, k.fx) * (z / k.fx))
}

/// The view's camera: the full frame, or in crop mode the zoom viewport's own pinhole camera.
pub fn view_camera(cfg: &GenerateConfig, camera_from_object: Rigid) -> Camera {
    let k = cfg.camera.intrinsics();
    match cfg.mode {
        Mode::Full => Camera::new(k, camera_from_object),
        Mode::Crop => {
            let viewport = Viewport::zoom(&k, camera_from_object.translation, cfg.crop_size, cfg.camera_dist());
            Camera { intrinsics: k.crop(&viewport, cfg.crop_size), camera_from_object, viewport: Some(viewport) }
        }
    }
}

/// 3 to 8 point lights at random directions and distances around the object centre, plus ambient.
pub fn sample_lights(cfg: &GenerateConfig, object_center: Vec3, rng: &mut impl Rng) -> Vec<Light> {
    let n = rng.random_range(cfg.lights[0]..=cfg.lights[1]);
    let mut lights: Vec<Light> = (0..n)
        .map(|_| {
            let position = object_center + random_direction(rng) * uniform(rng, cfg.light_distance);
            let intensity = uniform3(rng, cfg.light_color) * uniform(rng, cfg.light_intensity);
            Light::Point { position: position.into(), intensity: intensity.into() }
        })
        .collect();
    lights.push(Light::Ambient { radiance: [cfg.ambient; 3] });
    lights
}

/// `lights` of the object's frame as seen from the camera at `camera_from_object`.
pub fn lights_in_camera_frame(lights: &[Light], camera_from_object: &Rigid) -> Vec<Light> {
    let moved = |light: &Light| match *light {
        Light::Point { position, intensity } => {
            Light::Point { position: camera_from_object.point(position.into()).into(), intensity }
        }
        ambient @ Light::Ambient { .. } => ambient,
    };
    lights.iter().map(moved).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn poses_keep_the_object_in_frame_and_in_range() {
        let cfg = GenerateConfig::default();
        let mut rng = seed::rng(3, &[]);
        for _ in 0..500 {
            let pose = sample_pose(&cfg, 0.5, &mut rng);
            let t = pose.translation;
            assert!(sphere_in_frame(&cfg.camera.intrinsics(), t, 0.5), "{t}");
            assert!((1.5..=3.0).contains(&t.z));
            assert!(t.x.abs() <= 0.4 && t.y.abs() <= 0.2);
        }
    }

    #[test]
    fn in_frame_check_agrees_with_projected_sphere_samples() {
        // Points on the sphere's surface project inside the image whenever the check passes.
        let k = Intrinsics::ORIGINAL;
        let mut rng = seed::rng(4, &[]);
        for _ in 0..300 {
            let c = Vec3::new(rng.random_range(-1.0..1.0), rng.random_range(-0.8..0.8), rng.random_range(1.0..3.0));
            if !sphere_in_frame(&k, c, 0.5) {
                continue;
            }
            for _ in 0..50 {
                let p = k.project(c + random_direction(&mut rng) * 0.5);
                assert!(p.x >= 0.0 && p.x <= 640.0 && p.y >= 0.0 && p.y <= 480.0, "{c} -> {p}");
            }
        }
    }

    #[test]
    fn lights_follow_the_original_ranges() {
        let cfg = GenerateConfig::default();
        let mut rng = seed::rng(5, &[]);
        let center = Vec3::new(0.1, 0.0, 2.0);
        for _ in 0..100 {
            let lights = sample_lights(&cfg, center, &mut rng);
            let points: Vec<_> = lights
                .iter()
                .filter_map(|l| match l {
                    Light::Point { position, intensity } => Some((Vec3::from(*position), Vec3::from(*intensity))),
                    Light::Ambient { .. } => None,
                })
                .collect();
            assert!((3..=8).contains(&points.len()));
            for (p, i) in points {
                let d = p.distance(center);
                assert!((1.5 - 1e-4..=3.0 + 1e-4).contains(&d));
                assert!(i.max_element() <= 20.0 && i.min_element() >= 0.2 * 1.2);
            }
        }
    }

    #[test]
    fn crop_camera_centres_the_object_origin() {
        let cfg = GenerateConfig { mode: Mode::Crop, ..Default::default() };
        let cam = view_camera(&cfg, Rigid::from_quat(glam::Quat::IDENTITY, Vec3::new(0.2, -0.1, 2.0)));
        let c = cam.intrinsics.project(Vec3::new(0.2, -0.1, 2.0));
        assert!((c - glam::Vec2::splat(64.0)).length() < 1e-3);
        assert_eq!(cam.intrinsics.width, 128);
        assert!((cam.viewport.unwrap().width() - 128.0 * cfg.camera_dist() / 2.0).abs() < 1e-3);
    }
}
