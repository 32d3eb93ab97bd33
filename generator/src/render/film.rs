//! The film: linear-RGB, depth and mask planes of one image, turned into a core `View`
//! (sRGB-encoded colour, z-depth, 0/255 mask).

use glam::Vec3;
use image::{GrayImage, ImageBuffer, RgbImage};
use latentfusion_core::{Camera, View};

/// One pixel of the film.
#[derive(Clone, Copy, Debug, Default)]
pub struct Pixel {
    /// Mean linear RGB radiance over the pixel's samples.
    pub color: Vec3,
    /// z-depth of the pixel-centre ray, 0 = miss.
    pub depth: f32,
    /// Whether the pixel-centre ray hit the object.
    pub hit: bool,
}

/// Exact sRGB transfer function (IEC 61966-2-1), linear [0, 1] → encoded [0, 1].
#[inline]
pub fn linear_to_srgb(x: f32) -> f32 {
    let x = x.clamp(0.0, 1.0);
    if x <= 0.003_130_8 { 12.92 * x } else { 1.055 * x.powf(1.0 / 2.4) - 0.055 }
}

/// Converts a row-major pixel buffer into a View seen by `camera`.
pub fn develop(pixels: &[Pixel], camera: Camera) -> View {
    let (w, h) = (camera.intrinsics.width, camera.intrinsics.height);
    let mut rgb = vec![0u8; pixels.len() * 3];
    for (out, p) in rgb.chunks_exact_mut(3).zip(pixels) {
        if p.color != Vec3::ZERO {
            // Truncation of v + 0.5 rounds (v >= 0) without a libm call.
            out.copy_from_slice(&p.color.to_array().map(|v| (linear_to_srgb(v) * 255.0 + 0.5) as u8));
        }
    }
    let depth = pixels.iter().map(|p| p.depth).collect();
    let mask = pixels.iter().map(|p| if p.hit { 255 } else { 0 }).collect();
    View {
        color: RgbImage::from_raw(w, h, rgb).expect("film size matches the camera"),
        depth: ImageBuffer::from_raw(w, h, depth).expect("film size matches the camera"),
        mask: GrayImage::from_raw(w, h, mask).expect("film size matches the camera"),
        camera,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn srgb_curve_known_values() {
        assert_eq!(linear_to_srgb(0.0), 0.0);
        assert!((linear_to_srgb(1.0) - 1.0).abs() < 1e-6);
        assert!((linear_to_srgb(0.2158605) - 128.0 / 255.0).abs() < 1e-4);
        assert!((linear_to_srgb(0.002) - 0.02584).abs() < 1e-5);
    }
}
