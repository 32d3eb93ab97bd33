//! The film: linear-RGB, depth and mask planes of one image, turned into a core `View`
//! (sRGB-encoded colour, z-depth, 0/255 mask).

use std::sync::LazyLock;

use glam::Vec3;
use image::{GrayImage, ImageBuffer, RgbImage};
use latentfusion_core::{Camera, View};
use rayon::prelude::*;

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

/// Linear values at which the 8-bit sRGB code steps up: code c (1..=255) starts where the exact
/// curve reaches (c − ½)/255, i.e. at the inverse curve of that value (entry 0 is unused).
static SRGB_STEPS: LazyLock<[f32; 256]> = LazyLock::new(|| {
    std::array::from_fn(|c| {
        let e = (c as f64 - 0.5) / 255.0;
        let linear = if e <= 0.04045 { e / 12.92 } else { ((e + 0.055) / 1.055).powf(2.4) };
        linear as f32
    })
});

/// Codes per unit of the coarse table that starts the search in [`SRGB_STEPS`].
const COARSE: usize = 4096;

/// The code at the start of each of the COARSE buckets of [0, 1].
static SRGB_COARSE: LazyLock<[u8; COARSE + 1]> = LazyLock::new(|| {
    let steps = &*SRGB_STEPS;
    std::array::from_fn(|i| (steps[1..].partition_point(|&s| s <= i as f32 / COARSE as f32)) as u8)
});

/// The 8-bit sRGB code nearest to linear `x` (clamped to [0, 1]): `linear_to_srgb(x)·255`
/// rounded, found by comparing with the step table instead of evaluating the curve (the slope
/// is under one code per coarse bucket, so at most a step or two from the bucket's code).
#[inline]
pub fn encode_srgb8(x: f32) -> u8 {
    let x = x.clamp(0.0, 1.0);
    let steps = &*SRGB_STEPS;
    let mut c = SRGB_COARSE[(x * COARSE as f32) as usize] as usize;
    while c < 255 && x >= steps[c + 1] {
        c += 1;
    }
    while c > 0 && x < steps[c] {
        c -= 1;
    }
    c as u8
}

/// Develops the pixels of `rect` = [x0, y0, x1, y1) (row-major, the rectangle's width) into a View
/// seen by `camera`; everything outside the rectangle is background.
pub fn develop(pixels: &[Pixel], rect: [usize; 4], camera: Camera) -> View {
    let (w, h) = (camera.intrinsics.width as usize, camera.intrinsics.height as usize);
    let [x0, y0, x1, _] = rect;
    let width = x1 - x0;
    let mut rgb = vec![0u8; w * h * 3];
    let mut depth = vec![0f32; w * h];
    let mut mask = vec![0u8; w * h];
    // Rows in parallel: a full frame's planes are 640 x 480 however small the object's box.
    let rows = rgb.par_chunks_mut(w * 3).zip(depth.par_chunks_mut(w)).zip(mask.par_chunks_mut(w));
    rows.skip(y0).zip(pixels.par_chunks(width.max(1))).for_each(|(((rgb, depth), mask), row)| {
        for (i, p) in row.iter().enumerate() {
            if p.color != Vec3::ZERO {
                rgb[(x0 + i) * 3..(x0 + i) * 3 + 3].copy_from_slice(&p.color.to_array().map(encode_srgb8));
            }
            depth[x0 + i] = p.depth;
            mask[x0 + i] = if p.hit { 255 } else { 0 };
        }
    });
    let (w, h) = (w as u32, h as u32);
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

    #[test]
    fn table_encoding_rounds_the_exact_curve() {
        // Every code is reached, in order, and each x lands on the rounded curve except within
        // float error of a step.
        let mut last = 0;
        for i in 0..=200_000 {
            let x = i as f32 / 200_000.0;
            let code = encode_srgb8(x);
            assert!(code == last || code == last + 1, "x {x}: {last} -> {code}");
            last = code;
            let exact = f64::from(linear_to_srgb(x)) * 255.0;
            if (exact - exact.floor() - 0.5).abs() > 1e-3 {
                assert_eq!(code, exact.round() as u8, "x {x}");
            }
        }
        assert_eq!(last, 255);
        assert_eq!((encode_srgb8(-1.0), encode_srgb8(2.0), encode_srgb8(f32::NAN)), (0, 255, 0));
    }
}
