//! The integrator (pbrt `cpu/integrators`): bands of pixel rows in parallel, direct lighting from
//! point lights with hard shadows (the original had none) plus ambient, and optional multi-bounce
//! path tracing with BSDF importance sampling. Depth and mask come from the pixel centre's hit,
//! rasterised or traced ([`Primary`]).

use glam::{Vec2, Vec3};
use latentfusion_core::{Camera, Rigid, View};
use rayon::prelude::*;

use super::accel::Hit;
use super::direct::{direct, direct_band};
use super::film::{Pixel, develop};
use super::light::{Light, LightSet};
use super::raster::{Raster, TILE_H};
use super::sampler::PixelSampler;
use super::scene::Object;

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
    let batched = settings.spp == 1 && settings.bounces == 0;
    render_view(object, camera, lights, settings, (seed, primary, batched))
}

/// [`render_with`]; `batched`: one sample at the pixel centre and direct light only, shaded a band
/// at a time with packets of shadow rays ([`direct_band`]), else pixel by pixel (the same sums).
pub(super) fn render_view(
    object: &Object,
    camera: &Camera,
    lights: &[Light],
    settings: &RenderSettings,
    (seed, primary, batched): (u64, Primary, bool),
) -> (View, u64) {
    let [x0, y0, x1, y1] = object.screen_bounds(camera);
    let ctx = ViewContext::new(object, camera, lights, settings, seed);
    let hits = ctx.centre_hits(primary, [x0, y0, x1, y1]);
    let width = x1 - x0;
    let mut pixels = vec![Pixel::default(); width * (y1 - y0)];
    let rays = pixels
        .par_chunks_mut((width * TILE_H).max(1))
        .zip(&hits)
        .enumerate()
        .map(|(band, (band_pixels, hits))| {
            let top = y0 + band * TILE_H;
            let mut rays = hits.len() as u64;
            if batched {
                ctx.shade_band([x0, top, width], hits, band_pixels, &mut rays);
            } else {
                for (i, (pixel, &hit)) in band_pixels.iter_mut().zip(hits).enumerate() {
                    *pixel = ctx.pixel(x0 + i % width, top + i / width, hit, &mut rays);
                }
            }
            rays
        })
        .sum();
    (develop(&pixels, [x0, y0, x1, y1], *camera), rays)
}

/// What every pixel of one view shares: the scene in object space and the camera's rays.
struct ViewContext<'a> {
    object: &'a Object,
    lights: LightSet,
    settings: &'a RenderSettings,
    seed: u64,
    camera: &'a Camera,
    object_from_camera: Rigid,
}

impl<'a> ViewContext<'a> {
    fn new(
        object: &'a Object,
        camera: &'a Camera,
        lights: &[Light],
        settings: &'a RenderSettings,
        seed: u64,
    ) -> ViewContext<'a> {
        let lights = LightSet::new(lights, &camera.camera_from_object);
        let object_from_camera = camera.camera_from_object.inverse();
        ViewContext { object, lights, settings, seed, camera, object_from_camera }
    }

    /// The pixel centres' hits over `rect`, per band of [`TILE_H`] rows (row-major, the rectangle's
    /// width), rasterised or traced.
    fn centre_hits(&self, primary: Primary, rect: [usize; 4]) -> Vec<Vec<Option<Hit>>> {
        let [x0, y0, x1, y1] = rect;
        let raster = if primary == Primary::Raster { Raster::new(&self.object.mesh, self.camera, rect) } else { None };
        let width = x1 - x0;
        let bands = (y1 - y0).div_ceil(TILE_H);
        let band = |b: usize| {
            let mut hits = vec![None; (y1 - y0 - b * TILE_H).min(TILE_H) * width];
            match &raster {
                Some(raster) => raster.band(b, &mut hits),
                None => {
                    for (i, hit) in hits.iter_mut().enumerate() {
                        let (x, y) = (x0 + i % width, y0 + b * TILE_H + i / width);
                        let ray = self.ray(Vec2::new(x as f32, y as f32) + 0.5);
                        *hit = self.object.accel.intersect(ray.origin, ray.dir, 0.0, f32::INFINITY);
                    }
                }
            }
            hits
        };
        (0..bands).into_par_iter().map(band).collect()
    }

    /// Shades the band whose pixels are `out` (`rect` = [x0, top, width]), one sample at each centre
    /// and direct light only: what [`ViewContext::pixel`] gives with spp 1 and no bounces.
    fn shade_band(&self, [x0, top, width]: [usize; 3], hits: &[Option<Hit>], out: &mut [Pixel], rays: &mut u64) {
        let points: Vec<_> = (hits.iter().enumerate())
            .map(|(i, hit)| {
                let centre = Vec2::new((x0 + i % width) as f32, (top + i / width) as f32) + 0.5;
                hit.map(|hit| self.object.shade(&hit, self.ray(centre).dir.normalize()))
            })
            .collect();
        let direct = direct_band(self.object, &self.lights, self.settings.shadows, &points, width, rays);
        for (((pixel, hit), sh), l) in out.iter_mut().zip(hits).zip(&points).zip(direct) {
            let color = sh.as_ref().map_or(Vec3::ZERO, |sh| self.lights.ambient * sh.albedo + l);
            *pixel = Pixel { depth: hit.map_or(0.0, |h| h.t), hit: hit.is_some(), color };
        }
    }

    /// The camera ray through image position `p`.
    #[inline]
    fn ray(&self, p: Vec2) -> CameraRay {
        let dir = self.object_from_camera.vector(self.camera.intrinsics.ray_direction(p));
        CameraRay { origin: self.object_from_camera.translation, dir }
    }

    /// Pixel (x, y) whose centre sees `hit`: depth and mask from it; colour averaged over `spp`
    /// jittered samples (the centre's hit if 1).
    fn pixel(&self, x: usize, y: usize, hit: Option<Hit>, rays: &mut u64) -> Pixel {
        let spp = self.settings.spp;
        let corner = Vec2::new(x as f32, y as f32);
        let index = (y * self.camera.intrinsics.width as usize + x) as u64;
        let mut pixel = Pixel { depth: hit.map_or(0.0, |h| h.t), hit: hit.is_some(), color: Vec3::ZERO };
        for s in 0..spp {
            let mut sampler = PixelSampler::new(self.seed, index, s as u64);
            let (dir, first) = if spp == 1 {
                (self.ray(corner + 0.5).dir, hit)
            } else {
                let ray = self.ray(corner + sampler.get_2d());
                *rays += 1;
                (ray.dir, self.object.accel.intersect(ray.origin, ray.dir, 0.0, f32::INFINITY))
            };
            pixel.color += self.radiance(dir, first, &mut sampler, rays);
        }
        pixel.color /= spp as f32;
        pixel
    }

    /// Radiance along a camera ray (direction `dir`, first hit `first`): ambient at the first
    /// vertex, then direct lighting at every vertex and BSDF-sampled continuation for `bounces`
    /// bounces (point lights cannot be hit, so no MIS is needed).
    fn radiance(&self, dir: Vec3, first: Option<Hit>, s: &mut PixelSampler, rays: &mut u64) -> Vec3 {
        let Some(mut hit) = first else { return Vec3::ZERO };
        let mut dir = dir.normalize();
        let mut throughput = Vec3::ONE;
        let mut l = Vec3::ZERO;
        for bounce in 0..=self.settings.bounces {
            let sh = self.object.shade(&hit, dir);
            if bounce == 0 {
                l += self.lights.ambient * sh.albedo;
            }
            l += throughput * direct(self.object, &self.lights, self.settings.shadows, &sh, rays);
            if bounce == self.settings.bounces {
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
            match self.object.accel.intersect(origin, dir, 0.0, f32::INFINITY) {
                Some(next) => hit = next,
                None => break,
            }
        }
        l
    }
}
