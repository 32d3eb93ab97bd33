//! Counter-based per-pixel sample streams: the value of (view, pixel, sample, dimension) is a hash,
//! so images never depend on thread scheduling (pbrt-v4 `IndependentSampler`).

use glam::Vec2;
use latentfusion_core::seed::{mix64, unit_f32};

/// The sample stream of one pixel sample.
pub struct PixelSampler {
    base: u64,
    dimension: u64,
}

impl PixelSampler {
    /// Stream for `sample` of pixel `pixel` in the view seeded by `view_seed`.
    #[inline]
    pub fn new(view_seed: u64, pixel: u64, sample: u64) -> PixelSampler {
        PixelSampler { base: mix64(view_seed ^ mix64(pixel ^ mix64(sample))), dimension: 0 }
    }

    /// Next uniform value in [0, 1).
    #[inline]
    pub fn get_1d(&mut self) -> f32 {
        self.dimension += 1;
        unit_f32(mix64(self.base.wrapping_add(self.dimension)))
    }

    /// Next uniform point in [0, 1)².
    #[inline]
    pub fn get_2d(&mut self) -> Vec2 {
        Vec2::new(self.get_1d(), self.get_1d())
    }
}
