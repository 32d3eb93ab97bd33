//! The zoom viewport (original `Camera.zoom`): a square box of side S·d'/z in
//! full-frame pixels, centred on the projection of the object origin.

use glam::Vec3;

use crate::camera::Intrinsics;

/// An axis-aligned box in full-frame pixel coordinates, [x0, x1) x [y0, y1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Viewport {
    /// Left edge, pixels.
    pub x0: f32,
    /// Top edge, pixels.
    pub y0: f32,
    /// Right edge, pixels.
    pub x1: f32,
    /// Bottom edge, pixels.
    pub y1: f32,
}

/// The original's `recon/utils.py: optimal_camera_dist`: the distance at which a sphere of `radius`
/// just fits an image of `size` px with focal length `focal` px, plus `slack` (the original passes
/// 128 / size), giving 5.78 at 128 px and 2.85 at 256 px.
pub fn optimal_camera_dist(focal: f64, size: u32, radius: f64, slack: f64) -> f64 {
    let theta = (size as f64 / 2.0).atan2(focal); // half field of view
    let x = radius * theta.cos() / theta.sin();
    // Law of cosines in the triangle camera – tangent point – sphere centre.
    let d = (x * x + radius * radius - 2.0 * x * radius * (std::f64::consts::FRAC_PI_2 - theta).cos()).sqrt();
    d + slack
}

/// The default `camera_dist` d' for crop size S: the original's values at S = 128 (5.78) and 256
/// (2.854, train.sh); other sizes keep train.sh's framing (the object covers the same fraction of the
/// crop when d' scales as 1/S: 11.42 at 64 px, 22.83 at 32 px).
pub fn default_camera_dist(size: u32) -> f32 {
    let dist = |s| optimal_camera_dist(Intrinsics::ORIGINAL.fy as f64, s, 0.5, 128.0 / s as f64);
    match size {
        128 | 256 => dist(size) as f32,
        s => (dist(256) * 256.0 / s as f64) as f32,
    }
}

impl Viewport {
    /// `[x0, y0, x1, y1]` as a viewport; `None` unless finite with x1 > x0 and y1 > y0 (an empty,
    /// inverted or unbounded box crops nothing).
    pub fn from_array(v: [f32; 4]) -> Option<Viewport> {
        let [x0, y0, x1, y1] = v;
        (v.iter().all(|c| c.is_finite()) && x1 > x0 && y1 > y0).then_some(Viewport { x0, y0, x1, y1 })
    }

    /// Width in pixels.
    pub fn width(&self) -> f32 {
        self.x1 - self.x0
    }

    /// Height in pixels.
    pub fn height(&self) -> f32 {
        self.y1 - self.y0
    }

    /// The zoom box for an object whose origin is at camera-frame `origin`: side `size·camera_dist/z`
    /// (the focal length cancels, as in the original), centred on the origin's projection.
    pub fn zoom(k: &Intrinsics, origin: Vec3, size: u32, camera_dist: f32) -> Viewport {
        let c = k.project(origin);
        let half = 0.5 * size as f32 * camera_dist / origin.z;
        Viewport { x0: c.x - half, y0: c.y - half, x1: c.x + half, y1: c.y + half }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_camera_dist_matches_the_original_values() {
        assert!((default_camera_dist(128) - 5.783).abs() < 1e-3);
        assert!((default_camera_dist(256) - 2.854).abs() < 1e-3);
        assert!((default_camera_dist(64) - 2.854 * 4.0).abs() < 4e-3);
    }

    #[test]
    fn zoom_box_is_centred_and_scales_with_depth() {
        let k = Intrinsics::ORIGINAL;
        let near = Viewport::zoom(&k, Vec3::new(0.1, 0.0, 2.0), 128, 5.78);
        let far = Viewport::zoom(&k, Vec3::new(0.2, 0.0, 4.0), 128, 5.78);
        assert!((near.width() - 128.0 * 5.78 / 2.0).abs() < 1e-3);
        assert!((near.width() - 2.0 * far.width()).abs() < 1e-3);
        // Same ray through both origins: same centre.
        assert!(((near.x0 + near.x1) - (far.x0 + far.x1)).abs() < 1e-3);
        // At z = d' the crop is native resolution only when fx = S·d'/side, i.e. side = S.
        let native = Viewport::zoom(&k, Vec3::new(0.0, 0.0, 5.78), 128, 5.78);
        assert!((native.width() - 128.0).abs() < 1e-3);
    }
}
