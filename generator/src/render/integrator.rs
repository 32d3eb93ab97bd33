//! The integrator (pbrt `cpu/integrators`): camera rays over pixel rows in parallel, direct lighting
//! from point lights with hard shadows (the original had none) plus ambient, and optional multi-bounce
//! path tracing with BSDF importance sampling. Depth and mask come from the pixel-centre ray.

use glam::{Vec2, Vec3};
use latentfusion_core::{Camera, View};
use rayon::prelude::*;

use super::accel::Hit;
use super::film::{Pixel, develop};
use super::light::{Light, LightSet};
use super::raster::{Raster, TILE_H};
use super::sampler::PixelSampler;
use super::scene::{Object, Shading};

/// How to render.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RenderSettings {
    /// Colour samples per pixel (1 = the pixel centre only).
    pub spp: u32,
    /// Indirect bounces (0 = direct lighting only).
    pub bounces: u32,
    /// Trace shadow rays to the point lights.
    pub shadows: bool,
}

impl Default for RenderSettings {
    fn default() -> Self {
        RenderSettings { spp: 1, bounces: 0, shadows: true }
    }
}

/// A camera ray in object space; `dir` has camera-frame z = 1, so its parameter is z-depth.
#[derive(Clone, Copy)]
struct CameraRay {
    origin: Vec3,
    dir: Vec3,
}

/// Renders `object` seen by `camera` under `lights`; `seed` selects the sample streams.
pub fn render(object: &Object, camera: &Camera, lights: &[Light], settings: &RenderSettings, seed: u64) -> View {
    render_counted(object, camera, lights, settings, seed).0
}

/// How the pixel centres' visibility (depth, mask and the 1-spp colour's first hit) is found.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Primary {
    /// Rasterised ([`Raster`]): the hits the centre rays would find, without tracing them. Views
    /// whose object reaches behind the camera are traced.
    Raster,
    /// One traced camera ray per pixel centre (the reference).
    Trace,
}

/// [`render`], also returning the number of rays: camera samples (rasterised or traced), shadow and
/// bounce rays. Primary visibility is rasterised without bounces and traced with them.
pub fn render_counted(
    object: &Object,
    camera: &Camera,
    lights: &[Light],
    settings: &RenderSettings,
    seed: u64,
) -> (View, u64) {
    let primary = if settings.bounces == 0 { Primary::Raster } else { Primary::Trace };
    render_with(object, camera, lights, settings, seed, primary)
}

/// [`render_counted`] with the primary visibility chosen.
pub fn render_with(
    object: &Object,
    camera: &Camera,
    lights: &[Light],
    settings: &RenderSettings,
    seed: u64,
    primary: Primary,
) -> (View, u64) {
    let k = camera.intrinsics;
    let w = k.width as usize;
    let light_set = LightSet::new(lights, &camera.camera_from_object);
    let object_from_camera = camera.camera_from_object.inverse();
    let origin = object_from_camera.translation;
    let rect = object.screen_bounds(camera);
    let [x0, y0, x1, y1] = rect;
    let raster = if primary == Primary::Raster { Raster::new(&object.mesh, camera, rect) } else { None };
    let mut pixels = vec![Pixel::default(); w * k.height as usize];
    let ray_at = |p: Vec2| CameraRay { origin, dir: object_from_camera.vector(k.ray_direction(p)) };
    let rays = pixels[y0 * w..y1 * w]
        .par_chunks_mut(w * TILE_H)
        .enumerate()
        .map(|(band, rows)| {
            let (top, width) = (y0 + band * TILE_H, x1 - x0);
            let mut hits = vec![None; rows.len() / w * width];
            let mut rays = hits.len() as u64;
            match &raster {
                Some(raster) => raster.band(band, &mut hits),
                None => {
                    for (i, hit) in hits.iter_mut().enumerate() {
                        let ray = ray_at(Vec2::new((x0 + i % width) as f32, (top + i / width) as f32) + 0.5);
                        *hit = object.accel.intersect(ray.origin, ray.dir, 0.0, f32::INFINITY);
                    }
                }
            }
            for (i, &hit) in hits.iter().enumerate() {
                let (x, y) = (x0 + i % width, top + i / width);
                let corner = Vec2::new(x as f32, y as f32);
                let index = (y * w + x) as u64;
                rows[(y - top) * w + x] =
                    shade_pixel(object, &light_set, settings, (seed, index), corner, hit, &ray_at, &mut rays);
            }
            rays
        })
        .sum();
    (develop(&pixels, *camera), rays)
}

/// Depth and mask from the centre hit; colour averaged over `spp` jittered samples (centre if 1).
#[allow(clippy::too_many_arguments)]
fn shade_pixel(
    object: &Object,
    lights: &LightSet,
    settings: &RenderSettings,
    (seed, index): (u64, u64),
    corner: Vec2,
    hit: Option<Hit>,
    ray_at: &impl Fn(Vec2) -> CameraRay,
    rays: &mut u64,
) -> Pixel {
    let mut pixel = Pixel { depth: hit.map_or(0.0, |h| h.t), hit: hit.is_some(), color: Vec3::ZERO };
    for s in 0..settings.spp {
        let mut sampler = PixelSampler::new(seed, index, s as u64);
        // One sample: the centre hit is reused; more: jittered rays over the pixel.
        let (dir, first) = if settings.spp == 1 {
            (ray_at(corner + 0.5).dir, hit)
        } else {
            let ray = ray_at(corner + sampler.get_2d());
            *rays += 1;
            (ray.dir, object.accel.intersect(ray.origin, ray.dir, 0.0, f32::INFINITY))
        };
        pixel.color += radiance(object, lights, settings, dir, first, &mut sampler, rays);
    }
    pixel.color /= settings.spp as f32;
    pixel
}

/// Radiance along a camera ray (direction `dir`, first hit `first`): ambient at the first vertex, then direct lighting at every vertex and
/// BSDF-sampled continuation for `bounces` bounces (point lights cannot be hit, so no MIS is needed).
fn radiance(
    object: &Object,
    lights: &LightSet,
    settings: &RenderSettings,
    dir: Vec3,
    first: Option<Hit>,
    s: &mut PixelSampler,
    rays: &mut u64,
) -> Vec3 {
    let Some(mut hit) = first else { return Vec3::ZERO };
    let mut dir = dir.normalize();
    let mut throughput = Vec3::ONE;
    let mut l = Vec3::ZERO;
    for bounce in 0..=settings.bounces {
        let sh = object.shade(&hit, dir);
        if bounce == 0 {
            l += lights.ambient * sh.albedo;
        }
        l += throughput * direct(object, lights, settings, &sh, rays);
        if bounce == settings.bounces {
            break;
        }
        let Some(bs) = sh.bsdf.sample(sh.wo, s.get_1d(), s.get_2d()) else { break };
        if bs.pdf <= 0.0 {
            break;
        }
        throughput *= bs.f * bs.wi.z.abs() / bs.pdf;
        dir = sh.frame.from_local(bs.wi);
        let origin = sh.offset_origin(dir);
        *rays += 1;
        match object.accel.intersect(origin, dir, 0.0, f32::INFINITY) {
            Some(next) => hit = next,
            None => break,
        }
    }
    l
}

/// Light from every point light, with a shadow ray each.
#[inline]
fn direct(object: &Object, lights: &LightSet, settings: &RenderSettings, sh: &Shading, rays: &mut u64) -> Vec3 {
    let mut l = Vec3::ZERO;
    let bsdf = sh.bsdf.at(sh.wo);
    for light in &lights.points {
        let to_light = light.position - sh.p;
        let d2 = to_light.length_squared();
        let wi = to_light / d2.sqrt();
        if wi.dot(sh.ng) <= 0.0 {
            continue; // behind the surface
        }
        let origin = sh.offset_origin(wi);
        *rays += settings.shadows as u64;
        if settings.shadows && object.accel.occluded(origin, wi, 0.0, (light.position - origin).length()) {
            continue;
        }
        let wi_local = sh.frame.to_local(wi);
        l += bsdf.f(wi_local) * light.intensity * wi_local.z.abs() / d2;
    }
    l
}
