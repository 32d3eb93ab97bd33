//! The query observation: one full-frame RGB-D image with the object's mask, in object-normalised
//! units (depth × the latent object's scale, so the object's diameter is about 1).

use glam::Vec3;
use image::{GrayImage, RgbImage};
use latentfusion_core::Intrinsics;
use latentfusion_core::view::DepthImage;

/// What the pose is estimated from.
#[derive(Clone, Debug)]
pub struct Query {
    /// Full-frame intrinsics of the images.
    pub intrinsics: Intrinsics,
    /// sRGB colour (only drawn on; the depth losses do not use it).
    pub color: RgbImage,
    /// z-depth in object units, 0 where unknown.
    pub depth: DepthImage,
    /// Object mask, non-zero on the object.
    pub mask: GrayImage,
}

impl Query {
    /// Whether pixel (x, y) is on the object mask.
    pub fn on_mask(&self, x: u32, y: u32) -> bool {
        self.mask.get_pixel(x, y).0[0] > 0
    }

    /// The depth of pixel (x, y) (0 = unknown).
    pub fn depth_at(&self, x: u32, y: u32) -> f32 {
        self.depth.get_pixel(x, y).0[0]
    }

    /// The camera-frame point of pixel centre (x, y) at depth z.
    pub fn unproject(&self, x: f32, y: f32, z: f32) -> Vec3 {
        self.intrinsics.unproject(glam::Vec2::new(x, y), z)
    }
}
