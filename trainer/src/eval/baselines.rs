//! The two baselines of `eval-recon` (what a network must beat to have learned shape), rendered per
//! pixel of the S×S crop camera (the crop's K from [`Intrinsics::crop`] with the zoom viewport):
//! - **sphere**: the object's bounding sphere (radius d/2 at the object origin), ray–sphere per pixel;
//! - **nearest view**: a reference view's depth back-projected to object space and forward-warped
//!   into the target crop, one pixel per point, with a z-buffer; the mask is the splatted pixels.

use glam::Vec2;
use latentfusion_core::{Intrinsics, Rigid};

use super::metrics::DepthMask;
use crate::data::ViewCamera;

/// The camera of an S×S crop: its own intrinsics and the object-to-camera pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CropCamera {
    /// K of the crop (`width` = `height` = S).
    pub intrinsics: Intrinsics,
    /// x_camera = R x_object + t.
    pub camera_from_object: Rigid,
}

impl CropCamera {
    /// The crop camera of a zoomed view of side `size`.
    pub fn of(view: &ViewCamera, size: u32) -> CropCamera {
        CropCamera {
            intrinsics: view.intrinsics.crop(&view.viewport, size),
            camera_from_object: view.camera_from_object,
        }
    }

    fn pixels(&self) -> usize {
        (self.intrinsics.width * self.intrinsics.height) as usize
    }

    /// The centre of pixel `i` (row-major).
    fn centre(&self, i: usize) -> Vec2 {
        let w = self.intrinsics.width as usize;
        Vec2::new((i % w) as f32 + 0.5, (i / w) as f32 + 0.5)
    }
}

/// The depth and mask of a sphere of `radius` centred at the object origin, seen by `camera`.
pub fn sphere(camera: &CropCamera, radius: f32) -> DepthMask {
    let c = camera.camera_from_object.translation; // the sphere's centre, camera frame
    let mut out = DepthMask::empty(camera.pixels());
    for i in 0..camera.pixels() {
        // Points s·d of the ray (d.z = 1, so s is the depth) with |s d − c| = radius.
        let d = camera.intrinsics.ray_direction(camera.centre(i));
        let (a, b, k) = (d.dot(d), d.dot(c), c.dot(c) - radius * radius);
        let disc = b * b - a * k;
        let s = (b - disc.max(0.0).sqrt()) / a;
        if disc > 0.0 && s > 0.0 {
            (out.depth[i], out.mask[i]) = (s, true);
        }
    }
    out
}

/// `source` (seen by `from`) forward-warped into `to`: every foreground pixel centre is lifted to
/// its 3-D point and lands in the target pixel containing its projection; the nearest point wins.
pub fn reproject(source: &DepthMask, from: &CropCamera, to: &CropCamera) -> DepthMask {
    let to_from = to.camera_from_object.compose(&from.camera_from_object.inverse());
    let (w, h) = (to.intrinsics.width as f32, to.intrinsics.height as f32);
    let mut out = DepthMask::empty(to.pixels());
    for i in (0..from.pixels()).filter(|&i| source.mask[i] && source.depth[i] > 0.0) {
        let x = to_from.point(from.intrinsics.unproject(from.centre(i), source.depth[i]));
        if x.z <= 0.0 {
            continue;
        }
        let p = to.intrinsics.project(x).floor();
        if p.x < 0.0 || p.y < 0.0 || p.x >= w || p.y >= h {
            continue;
        }
        let j = p.y as usize * to.intrinsics.width as usize + p.x as usize;
        if !out.mask[j] || x.z < out.depth[j] {
            (out.depth[j], out.mask[j]) = (x.z, true);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use glam::{Quat, Vec3};
    use latentfusion_core::Viewport;

    use super::*;

    fn camera(pose: Rigid, size: u32) -> CropCamera {
        let full = Intrinsics::ORIGINAL;
        let viewport = Viewport::zoom(&full, pose.translation, size, 2.854 * 256.0 / size as f32);
        CropCamera::of(&ViewCamera { intrinsics: full, camera_from_object: pose, viewport }, size)
    }

    #[test]
    fn sphere_has_its_analytic_depth_and_silhouette() {
        let (z, r, size) = (2.0, 0.4, 64);
        let cam = camera(Rigid::from_quat(Quat::IDENTITY, Vec3::new(0.0, 0.0, z)), size);
        let out = sphere(&cam, r);
        let k = cam.intrinsics;
        // The crop is centred on the sphere: the pixels next to the centre see depth ≈ z − r.
        let centre = (size / 2 * size + size / 2) as usize;
        assert!(out.mask[centre] && (out.depth[centre] - (z - r)).abs() < 1e-3, "{}", out.depth[centre]);
        // Silhouette: a disc of radius f·r/√(z² − r²) pixels.
        let disc = k.fx * r / (z * z - r * r).sqrt();
        let area = out.mask.iter().filter(|&&m| m).count() as f32;
        let want = std::f32::consts::PI * disc * disc;
        assert!((area - want).abs() < 2.0 * std::f32::consts::PI * disc, "{area} vs {want}");
        // Every hit lies on the sphere.
        for i in (0..out.mask.len()).filter(|&i| out.mask[i]) {
            let p = k.unproject(cam.centre(i), out.depth[i]);
            assert!(((p - Vec3::new(0.0, 0.0, z)).length() - r).abs() < 1e-4);
        }
    }

    #[test]
    fn reprojecting_a_view_into_itself_reproduces_its_depth() {
        let pose = Rigid::from_quat(
            Quat::from_axis_angle(Vec3::new(1.0, 2.0, 0.5).normalize(), 0.8),
            Vec3::new(0.1, -0.05, 2.3),
        );
        let cam = camera(pose, 32);
        let source = sphere(&cam, 0.45);
        assert!(source.mask.iter().filter(|&&m| m).count() > 100);
        let same = reproject(&source, &cam, &cam);
        assert_eq!(same.mask, source.mask);
        for (a, b) in same.depth.iter().zip(&source.depth) {
            assert!((a - b).abs() < 1e-5, "{a} vs {b}");
        }
    }

    #[test]
    fn reprojection_moves_points_to_the_other_camera() {
        // Opposite cameras: the surface seen by one is the back of the sphere for the other, so inside
        // the silhouette (away from its rim) the warped depths lie 2·√(r² − ρ²) behind the other's own.
        let (z, r) = (2.0, 0.4);
        let front = camera(Rigid::from_quat(Quat::IDENTITY, Vec3::new(0.0, 0.0, z)), 32);
        let back = camera(Rigid::from_quat(Quat::from_rotation_y(std::f32::consts::PI), Vec3::new(0.0, 0.0, z)), 32);
        let warped = reproject(&sphere(&front, r), &front, &back);
        let own = sphere(&back, r);
        let mut checked = 0;
        for i in (0..own.mask.len()).filter(|&i| warped.mask[i] && own.mask[i] && own.depth[i] < z - 0.3) {
            assert!(warped.depth[i] > own.depth[i] + 0.3, "{} vs {}", warped.depth[i], own.depth[i]);
            let p = back.intrinsics.unproject(back.centre(i), warped.depth[i]);
            assert!(((p - Vec3::new(0.0, 0.0, z)).length() - r).abs() < 0.05, "not on the sphere");
            checked += 1;
        }
        assert!(checked > 50, "{checked}");
    }

    #[test]
    fn a_slightly_rotated_view_of_a_sphere_warps_onto_most_of_its_silhouette() {
        let t = Vec3::new(0.05, 0.0, 2.2);
        let from = camera(Rigid::from_quat(Quat::from_rotation_x(0.3), t), 32);
        let to = camera(Rigid::from_quat(Quat::from_rotation_x(0.3) * Quat::from_rotation_y(0.1), t), 32);
        let warped = reproject(&sphere(&from, 0.45), &from, &to);
        let m = super::super::view_metrics(&warped, &sphere(&to, 0.45), t.z, 0.9).expect("the sphere is in view");
        assert!(m.mask_iou > 0.8 && m.depth_l1 < 0.1, "{m:?}");
    }
}
