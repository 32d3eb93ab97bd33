//! The View: one rendered or captured image of an object with its camera.

use image::{GrayImage, ImageBuffer, Luma, RgbImage};

use crate::camera::Camera;

/// Depth image: camera-frame z per pixel in the object's units, 0 where nothing was hit.
pub type DepthImage = ImageBuffer<Luma<f32>, Vec<f32>>;

/// One view: 8-bit sRGB colour, z-depth, binary mask (0 or 255) and the camera that took it.
#[derive(Clone, Debug)]
pub struct View {
    /// sRGB colour.
    pub color: RgbImage,
    /// z-depth, 0 = background.
    pub depth: DepthImage,
    /// Object mask, 0 or 255.
    pub mask: GrayImage,
    /// The posed camera (with the viewport in crop mode).
    pub camera: Camera,
}

impl View {
    /// The largest depth in the view (0 for an empty view).
    pub fn max_depth(&self) -> f32 {
        self.depth.pixels().map(|p| p.0[0]).fold(0.0, f32::max)
    }

    /// Number of mask pixels.
    pub fn mask_area(&self) -> usize {
        self.mask.pixels().filter(|p| p.0[0] > 0).count()
    }
}
