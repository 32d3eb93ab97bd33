//! The zoom crop and the network's normalisations (original `Camera.zoom`,
//! `Camera.normalize_depth`, `augment.gan_normalize`).
//!
//! A full-frame view is cut to the S×S box of side S·d'/t_z centred on the projected object origin;
//! a crop-mode view already is that crop and is only resampled when its size differs from S.

use latentfusion_core::view::View;
use latentfusion_core::{Intrinsics, Rigid, Viewport};

use super::planar::{Filter, Planar, resample};

/// Object radius r of the depth normalisation (`z_span = cube_size / 2`).
pub const DEPTH_RADIUS: f32 = 0.5;
/// Slack added on both sides of the depth range (the original's 0.01).
pub const DEPTH_EPS: f32 = 0.01;

/// Why a view cannot be zoomed.
#[derive(Debug, thiserror::Error)]
pub enum CropError {
    /// The object origin is not in front of the camera.
    #[error("field `t`: object origin at z = {z}, the zoom needs z > 0")]
    BehindCamera {
        /// t_z of the view.
        z: f32,
    },
    /// A crop-mode camera without the `full_frame` intrinsics.
    #[error("field `full_frame`: a crop-mode camera (with `viewport`) needs the full-frame intrinsics")]
    MissingFullFrame,
}

/// The camera of a zoomed view as the network sees it: full-frame K, pose and the crop's viewport.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ViewCamera {
    /// Full-frame intrinsics.
    pub intrinsics: Intrinsics,
    /// x_camera = R x_object + t.
    pub camera_from_object: Rigid,
    /// The crop's box in full-frame pixels.
    pub viewport: Viewport,
}

/// A view zoomed to S×S, before normalisation: colour in [0, 1], mask in {0, 1}, depth in units.
#[derive(Clone, Debug, PartialEq)]
pub struct CroppedView {
    /// `[3, S, S]` sRGB colour in [0, 1].
    pub color: Planar,
    /// `[1, S, S]` mask in {0, 1}.
    pub mask: Planar,
    /// `[1, S, S]` camera-frame z, 0 = background.
    pub depth: Planar,
    /// The view's camera.
    pub camera: ViewCamera,
}

/// Zooms `view` to `size`×`size` (original `Camera.zoom(image, size, camera_dist)`): bilinear colour,
/// nearest depth and mask, zero padding. `full_frame` is the stored full-frame K of a crop-mode view,
/// whose stored viewport and images are used as they are (resampled only if their size is not `size`).
pub fn zoom(
    view: &View,
    full_frame: Option<Intrinsics>,
    size: u32,
    camera_dist: f32,
) -> Result<CroppedView, CropError> {
    let pose = view.camera.camera_from_object;
    let (w, h) = view.color.dimensions();
    // `region` is the box in the stored image's pixels: the viewport of a full frame, all of a crop.
    let (intrinsics, viewport, region) = match view.camera.viewport {
        Some(viewport) => {
            let all = Viewport { x0: 0.0, y0: 0.0, x1: w as f32, y1: h as f32 };
            (full_frame.ok_or(CropError::MissingFullFrame)?, viewport, all)
        }
        None if pose.translation.z > 0.0 => {
            let k = view.camera.intrinsics;
            let viewport = Viewport::zoom(&k, pose.translation, size, camera_dist);
            (k, viewport, viewport)
        }
        None => return Err(CropError::BehindCamera { z: pose.translation.z }),
    };
    let as_stored = view.camera.viewport.is_some() && (w, h) == (size, size);
    let s = size as usize;
    let sample = |img: Planar, filter| if as_stored { img } else { resample(&img, &region, s, s, filter) };
    Ok(CroppedView {
        color: sample(Planar::from_rgb(&view.color), Filter::Bilinear),
        mask: sample(Planar::from_mask(&view.mask), Filter::Nearest),
        depth: sample(Planar::from_depth(&view.depth), Filter::Nearest),
        camera: ViewCamera { intrinsics, camera_from_object: pose, viewport },
    })
}

/// `Camera.normalize_depth`: d_n = clamp((d − (t_z − r − ε)) / (2r + 2ε), 0, 1) · 2 − 1, so the object's
/// depth range maps to [−1, 1] around its centre depth t_z and background (d = 0) to −1.
pub fn normalize_depth(depth: f32, t_z: f32) -> f32 {
    let near = t_z - DEPTH_RADIUS - DEPTH_EPS;
    ((depth - near) / (2.0 * (DEPTH_RADIUS + DEPTH_EPS))).clamp(0.0, 1.0) * 2.0 - 1.0
}

/// The masked ground-truth depth `((d_n/2 + 0.5) · mask) · 2 − 1` (mask in {0, 1}).
pub fn masked_depth(depth_n: f32, mask: f32) -> f32 {
    ((depth_n * 0.5 + 0.5) * mask) * 2.0 - 1.0
}

/// A view as the network takes it: colour `(2c − 1) · mask` (background 0), mask in {−1, +1}, masked
/// normalised depth, all `[C, S, S]` planar.
#[derive(Clone, Debug, PartialEq)]
pub struct NetView {
    /// `3 · S · S` colour in [−1, 1], 0 off the mask.
    pub color: Vec<f32>,
    /// `S · S` mask in {−1, +1}.
    pub mask: Vec<f32>,
    /// `S · S` masked normalised depth in [−1, 1].
    pub depth: Vec<f32>,
    /// The view's camera.
    pub camera: ViewCamera,
}

impl NetView {
    /// Normalises `view`'s clean images.
    pub fn clean(view: &CroppedView) -> NetView {
        NetView::normalize(view, &view.color, &view.mask)
    }

    /// Normalises `color` (in [0, 1]) masked by `mask` (in {0, 1}; the noisy mask for input views,
    /// `--crop-random-background`); the depth is masked by the view's clean mask.
    pub fn normalize(view: &CroppedView, color: &Planar, mask: &Planar) -> NetView {
        let m = mask.plane(0);
        let area = m.len();
        let color = color.data.iter().enumerate().map(|(i, &c)| (2.0 * c - 1.0) * m[i % area]).collect();
        let t_z = view.camera.camera_from_object.translation.z;
        let clean = view.mask.plane(0);
        let depth = view.depth.data.iter().zip(clean).map(|(&d, &mc)| masked_depth(normalize_depth(d, t_z), mc));
        NetView { color, mask: m.iter().map(|&v| 2.0 * v - 1.0).collect(), depth: depth.collect(), camera: view.camera }
    }
}

#[cfg(test)]
mod tests {
    use glam::{Mat3, Vec2, Vec3};
    use image::{GrayImage, ImageBuffer, Luma, Rgb, RgbImage};
    use latentfusion_core::Camera;

    use super::*;

    const FULL: Intrinsics = Intrinsics { fx: 60.0, fy: 62.0, cx: 31.3, cy: 23.8, width: 64, height: 48 };

    /// A full-frame view whose colour is linear in the pixel position and whose mask is a checkerboard
    /// of 3-pixel cells; depth = 2 + 0.01·x.
    fn pattern_view(pose: Rigid) -> View {
        let (w, h) = (FULL.width, FULL.height);
        let color = RgbImage::from_fn(w, h, |x, y| Rgb([(3 * x + 20) as u8, (4 * y + 10) as u8, 128]));
        let mask = GrayImage::from_fn(w, h, |x, y| Luma([if (x / 3 + y / 3) % 2 == 0 { 255 } else { 0 }]));
        let depth = ImageBuffer::from_fn(w, h, |x, _| Luma([2.0 + 0.01 * x as f32]));
        View { color, depth, mask, camera: Camera::new(FULL, pose) }
    }

    #[test]
    fn zoom_crop_samples_the_rays_of_the_crop_camera() {
        let pose = Rigid { rotation: Mat3::IDENTITY, translation: Vec3::new(0.05, -0.03, 2.2) };
        let view = pattern_view(pose);
        let (size, dist) = (16, 1.7);
        let crop = zoom(&view, None, size, dist).unwrap();
        let vp = Viewport::zoom(&FULL, pose.translation, size, dist);
        assert_eq!(crop.camera.viewport, vp);
        assert_eq!(crop.camera.intrinsics, FULL);
        // The crop-mode camera of the same view: each crop pixel centre's ray hits full-frame position p.
        let k_crop = FULL.crop(&vp, size);
        let s = size as usize;
        let mut checked = 0;
        for v in 0..s {
            for u in 0..s {
                let ray = k_crop.ray_direction(Vec2::new(u as f32 + 0.5, v as f32 + 0.5));
                let p = FULL.project(ray);
                // Colour is linear in the position of the pixel centre: bilinear interpolation is exact.
                let r = (3.0 * (p.x - 0.5) + 20.0) / 255.0;
                let g = (4.0 * (p.y - 0.5) + 10.0) / 255.0;
                assert!((crop.color.plane(0)[v * s + u] - r).abs() < 1e-4, "red at ({u},{v})");
                assert!((crop.color.plane(1)[v * s + u] - g).abs() < 1e-4, "green at ({u},{v})");
                // Nearest: the full-frame pixel that contains p (away from pixel borders).
                let (fx, fy) = (p.x.fract(), p.y.fract());
                if fx.min(1.0 - fx) > 1e-3 && fy.min(1.0 - fy) > 1e-3 {
                    let (x, y) = (p.x.floor() as u32, p.y.floor() as u32);
                    assert_eq!(crop.mask.plane(0)[v * s + u], f32::from(view.mask.get_pixel(x, y).0[0] / 255));
                    assert_eq!(crop.depth.plane(0)[v * s + u], view.depth.get_pixel(x, y).0[0]);
                    checked += 1;
                }
            }
        }
        assert!(checked > s * s / 2, "{checked}");
    }

    #[test]
    fn crop_mode_views_are_used_as_stored_or_resampled() {
        let pose = Rigid { rotation: Mat3::IDENTITY, translation: Vec3::new(0.0, 0.0, 2.0) };
        let vp = Viewport { x0: 10.0, y0: 5.0, x1: 42.0, y1: 37.0 };
        let mut view = pattern_view(pose);
        view.camera = Camera { intrinsics: FULL.crop(&vp, 64), camera_from_object: pose, viewport: Some(vp) };
        let stored = view.color.clone();
        view.color = RgbImage::from_fn(64, 64, |x, y| *stored.get_pixel(x, y % 48));
        view.mask = GrayImage::from_fn(64, 64, |x, y| *view.mask.get_pixel(x, y % 48));
        view.depth = ImageBuffer::from_fn(64, 64, |x, y| *view.depth.get_pixel(x, y % 48));
        let same = zoom(&view, Some(FULL), 64, 9.9).unwrap();
        assert_eq!(same.color, Planar::from_rgb(&view.color));
        assert_eq!((same.camera.viewport, same.camera.intrinsics), (vp, FULL));
        assert!(matches!(zoom(&view, None, 64, 1.0), Err(CropError::MissingFullFrame)));
        // Half the size: nearest picks every other stored pixel, the viewport stays.
        let half = zoom(&view, Some(FULL), 32, 9.9).unwrap();
        assert_eq!(half.camera.viewport, vp);
        for (i, &m) in half.mask.data.iter().enumerate() {
            let (u, v) = (i % 32, i / 32);
            let want = Planar::from_mask(&view.mask).data[(2 * v) * 64 + 2 * u];
            assert_eq!(m, want, "({u},{v})");
        }
    }

    #[test]
    fn depth_normalisation_spans_the_object_and_masks_background() {
        let t_z = 2.5;
        assert!((normalize_depth(t_z - DEPTH_RADIUS - DEPTH_EPS, t_z) + 1.0).abs() < 1e-6);
        assert!((normalize_depth(t_z + DEPTH_RADIUS + DEPTH_EPS, t_z) - 1.0).abs() < 1e-6);
        assert!(normalize_depth(t_z, t_z).abs() < 1e-6);
        assert_eq!(normalize_depth(0.0, t_z), -1.0);
        assert_eq!(normalize_depth(10.0, t_z), 1.0);
        assert_eq!(masked_depth(0.3, 0.0), -1.0);
        assert!((masked_depth(0.3, 1.0) - 0.3).abs() < 1e-6);
    }

    #[test]
    fn net_view_masks_colour_to_zero_and_maps_mask_to_plus_minus_one() {
        let pose = Rigid { rotation: Mat3::IDENTITY, translation: Vec3::new(0.0, 0.0, 2.2) };
        let crop = zoom(&pattern_view(pose), None, 8, 1.7).unwrap();
        let net = NetView::clean(&crop);
        let area = 64;
        for i in 0..area {
            let m = crop.mask.data[i];
            assert_eq!(net.mask[i], 2.0 * m - 1.0);
            for c in 0..3 {
                let want = if m > 0.0 { 2.0 * crop.color.data[c * area + i] - 1.0 } else { 0.0 };
                assert_eq!(net.color[c * area + i], want);
            }
            let d = crop.depth.data[i];
            let want = if m > 0.0 { normalize_depth(d, 2.2) } else { -1.0 };
            assert!((net.depth[i] - want).abs() < 1e-6);
        }
    }
}
