//! Planar (channel-major, `[C, H, W]`) f32 images and their resampling with PyTorch `grid_sample`
//! semantics as the original zoom uses them (`align_corners = False`, zero padding): bilinear for
//! colour, nearest for depth and mask.

use image::{GrayImage, RgbImage};
use latentfusion_core::Viewport;
use latentfusion_core::view::DepthImage;

/// A `[channels, height, width]` f32 image, row-major within each channel plane.
#[derive(Clone, Debug, PartialEq)]
pub struct Planar {
    /// Number of channel planes.
    pub channels: usize,
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// `channels · height · width` values.
    pub data: Vec<f32>,
}

/// Resampling filter.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Filter {
    /// Bilinear over the four nearest pixel centres (colour).
    Bilinear,
    /// The nearest pixel centre, ties to even as `torch.nearbyint` (depth, mask).
    Nearest,
}

impl Planar {
    /// An all-zero image.
    pub fn zeros(channels: usize, width: usize, height: usize) -> Planar {
        Planar { channels, width, height, data: vec![0.0; channels * width * height] }
    }

    /// sRGB colour scaled to [0, 1], planes R, G, B.
    pub fn from_rgb(image: &RgbImage) -> Planar {
        let (w, h) = (image.width() as usize, image.height() as usize);
        let mut out = Planar::zeros(3, w, h);
        for (i, p) in image.pixels().enumerate() {
            for c in 0..3 {
                out.data[c * w * h + i] = f32::from(p.0[c]) / 255.0;
            }
        }
        out
    }

    /// A mask as {0, 1} (any non-zero value is foreground).
    pub fn from_mask(mask: &GrayImage) -> Planar {
        let data = mask.pixels().map(|p| if p.0[0] > 0 { 1.0 } else { 0.0 }).collect();
        Planar { channels: 1, width: mask.width() as usize, height: mask.height() as usize, data }
    }

    /// Depth in the object's units, 0 = background.
    pub fn from_depth(depth: &DepthImage) -> Planar {
        let data = depth.pixels().map(|p| p.0[0]).collect();
        Planar { channels: 1, width: depth.width() as usize, height: depth.height() as usize, data }
    }

    /// Pixels per plane.
    pub fn area(&self) -> usize {
        self.width * self.height
    }

    /// Channel plane `c`.
    pub fn plane(&self, c: usize) -> &[f32] {
        &self.data[c * self.area()..(c + 1) * self.area()]
    }

    /// Channel plane `c`, mutable.
    pub fn plane_mut(&mut self, c: usize) -> &mut [f32] {
        let area = self.area();
        &mut self.data[c * area..(c + 1) * area]
    }

    /// The box [0, width) × [0, height) of the whole image.
    pub fn bounds(&self) -> Viewport {
        Viewport { x0: 0.0, y0: 0.0, x1: self.width as f32, y1: self.height as f32 }
    }
}

/// The taps of one output coordinate along one axis: up to two source indices and their weights
/// (a tap outside the image has weight 0: zero padding).
#[derive(Clone, Copy)]
struct Taps {
    index: [usize; 2],
    weight: [f32; 2],
}

/// Taps for sampling source position `x` (pixel units, centres at i + 0.5) on an axis of `len` pixels.
fn taps(x: f32, len: usize, filter: Filter) -> Taps {
    let f = x - 0.5;
    let inside = |i: f32| i >= 0.0 && i < len as f32;
    match filter {
        Filter::Nearest => {
            let i = f.round_ties_even();
            Taps { index: [i.max(0.0) as usize, 0], weight: [if inside(i) { 1.0 } else { 0.0 }, 0.0] }
        }
        Filter::Bilinear => {
            let i0 = f.floor();
            let w1 = f - i0;
            let w = [if inside(i0) { 1.0 - w1 } else { 0.0 }, if inside(i0 + 1.0) { w1 } else { 0.0 }];
            Taps { index: [i0.max(0.0) as usize, (i0 + 1.0).max(0.0) as usize], weight: w }
        }
    }
}

/// Resamples the box `region` of `image` (in its pixel coordinates) to `width` × `height` pixels:
/// output pixel centre u + 0.5 samples source position `region.x0 + (u + 0.5) · region.width() / width`
/// (the rays of [`latentfusion_core::Intrinsics::crop`]; `grid_sample(align_corners=False)`).
pub fn resample(image: &Planar, region: &Viewport, width: usize, height: usize, filter: Filter) -> Planar {
    let (sx, sy) = (region.width() / width as f32, region.height() / height as f32);
    let xs: Vec<Taps> = (0..width).map(|u| taps(region.x0 + (u as f32 + 0.5) * sx, image.width, filter)).collect();
    let ys: Vec<Taps> = (0..height).map(|v| taps(region.y0 + (v as f32 + 0.5) * sy, image.height, filter)).collect();
    let mut out = Planar::zeros(image.channels, width, height);
    for c in 0..image.channels {
        let src = image.plane(c);
        let dst = out.plane_mut(c);
        for (v, ty) in ys.iter().enumerate() {
            for (u, tx) in xs.iter().enumerate() {
                let mut acc = 0.0;
                for (&iy, &wy) in ty.index.iter().zip(&ty.weight).filter(|(_, w)| **w != 0.0) {
                    for (&ix, &wx) in tx.index.iter().zip(&tx.weight).filter(|(_, w)| **w != 0.0) {
                        acc += wy * wx * src[iy * image.width + ix];
                    }
                }
                dst[v * width + u] = acc;
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ramp(w: usize, h: usize) -> Planar {
        // Value at pixel centre (x + 0.5, y + 0.5) is 2·(x + 0.5) + 3·(y + 0.5): linear in position.
        let data = (0..h).flat_map(|y| (0..w).map(move |x| 2.0 * (x as f32 + 0.5) + 3.0 * (y as f32 + 0.5))).collect();
        Planar { channels: 1, width: w, height: h, data }
    }

    #[test]
    fn bilinear_reproduces_a_linear_ramp_and_pads_with_zero() {
        let img = ramp(8, 6);
        let region = Viewport { x0: 1.3, y0: 0.7, x1: 6.1, y1: 5.5 };
        let out = resample(&img, &region, 5, 5, Filter::Bilinear);
        for v in 0..5 {
            for u in 0..5 {
                let x = region.x0 + (u as f32 + 0.5) * region.width() / 5.0;
                let y = region.y0 + (v as f32 + 0.5) * region.height() / 5.0;
                let want = 2.0 * x + 3.0 * y;
                assert!((out.data[v * 5 + u] - want).abs() < 1e-4, "({u},{v}): {} vs {want}", out.data[v * 5 + u]);
            }
        }
        // Entirely outside: zero padding.
        let outside = resample(&img, &Viewport { x0: 20.0, y0: 20.0, x1: 24.0, y1: 24.0 }, 2, 2, Filter::Bilinear);
        assert!(outside.data.iter().all(|&v| v == 0.0));
        // On the left edge of row 3: the tap at x = -1 is zero, so the value halves.
        let edge = resample(&img, &Viewport { x0: -0.5, y0: 3.0, x1: 0.5, y1: 4.0 }, 1, 1, Filter::Bilinear);
        assert!((edge.data[0] - 0.5 * img.data[3 * 8]).abs() < 1e-5, "{}", edge.data[0]);
    }

    #[test]
    fn nearest_picks_the_pixel_containing_the_sample() {
        let img = ramp(4, 4);
        // Identity resampling returns the image exactly; a 2x upsampling repeats each pixel.
        assert_eq!(resample(&img, &img.bounds(), 4, 4, Filter::Nearest), img);
        let up = resample(&img, &img.bounds(), 8, 8, Filter::Nearest);
        for v in 0..8 {
            for u in 0..8 {
                assert_eq!(up.data[v * 8 + u], img.data[(v / 2) * 4 + u / 2]);
            }
        }
    }
}
