//! Direct lighting from point lights (pbrt's `SampleLd` for delta lights): per light, the shadow
//! ray from the shading point and, when nothing blocks it, f · I · cosθi / d². One shading point at a
//! time, or a band of them with the shadow rays of each light traced as packets over tiles of pixels.

use glam::Vec3;
use obvhs::ray::Ray;

use super::light::{LightSet, PointLight};
use super::raster::TILE_H;
use super::scene::{Object, Shading};
use super::shadow::{PACKET, occluded_packet};
use crate::bsdf::BsdfAt;

/// Pixel columns per packet tile: a tile is TILE_H rows of them, at most [`PACKET`] points.
const TILE_COLUMNS: usize = PACKET / TILE_H;

/// The shadow ray from `sh` towards `light` and the squared distance to it; None when the light is
/// behind the surface.
#[inline]
fn light_ray(sh: &Shading, light: &PointLight) -> Option<(Ray, f32)> {
    let to_light = light.position - sh.p;
    let d2 = to_light.length_squared();
    let wi = to_light / d2.sqrt();
    if wi.dot(sh.ng) <= 0.0 {
        return None;
    }
    let origin = sh.offset_origin(wi);
    Some((Ray::new(origin.into(), wi.into(), 0.0, (light.position - origin).length()), d2))
}

/// The light `light` reflects towards the viewer along `ray`'s direction, unshadowed.
#[inline]
fn light_value(sh: &Shading, bsdf: &BsdfAt, light: &PointLight, ray: &Ray, d2: f32) -> Vec3 {
    let wi_local = sh.frame.to_local(ray.direction.into());
    bsdf.f(wi_local) * light.intensity * wi_local.z.abs() / d2
}

/// Light from every point light at `sh`, with a shadow ray each when `shadows`.
#[inline]
pub fn direct(object: &Object, lights: &LightSet, shadows: bool, sh: &Shading, rays: &mut u64) -> Vec3 {
    let mut l = Vec3::ZERO;
    let bsdf = sh.bsdf.at(sh.wo);
    for light in &lights.points {
        let Some((ray, d2)) = light_ray(sh, light) else { continue };
        *rays += shadows as u64;
        if !(shadows && object.accel.occluded_ray(&ray)) {
            l += light_value(sh, &bsdf, light, &ray, d2);
        }
    }
    l
}

/// [`direct`] at every shading point of a band (`points`: one per pixel, row-major with `width`
/// columns, None without a hit); the sums are the same as [`direct`]'s.
pub fn direct_band(
    object: &Object,
    lights: &LightSet,
    shadows: bool,
    points: &[Option<Shading>],
    width: usize,
    rays: &mut u64,
) -> Vec<Vec3> {
    let bsdfs: Vec<Option<BsdfAt>> = points.iter().map(|p| p.as_ref().map(|sh| sh.bsdf.at(sh.wo))).collect();
    let mut l = vec![Vec3::ZERO; points.len()];
    let (mut packet, mut which, mut stack) = (Vec::with_capacity(PACKET), Vec::with_capacity(PACKET), Vec::new());
    let rows = points.len() / width.max(1);
    for light in &lights.points {
        for x0 in (0..width).step_by(TILE_COLUMNS) {
            packet.clear();
            which.clear();
            let tile = (0..rows).flat_map(|r| (x0..(x0 + TILE_COLUMNS).min(width)).map(move |x| r * width + x));
            for k in tile {
                if let Some((ray, d2)) = points[k].as_ref().and_then(|sh| light_ray(sh, light)) {
                    packet.push(ray);
                    which.push((k, d2));
                }
            }
            let blocked = if shadows { occluded_packet(&object.accel, light.position, &packet, &mut stack) } else { 0 };
            *rays += if shadows { packet.len() as u64 } else { 0 };
            for (j, (&(k, d2), ray)) in which.iter().zip(&packet).enumerate() {
                if let (0, Some(sh), Some(bsdf)) = (blocked >> j & 1, &points[k], &bsdfs[k]) {
                    l[k] += light_value(sh, bsdf, light, ray, d2);
                }
            }
        }
    }
    l
}
