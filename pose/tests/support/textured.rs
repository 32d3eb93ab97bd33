//! Test scenes for image-based rendering: a textured procedural object ray traced by the generator
//! under ambient light only (so its colour does not depend on the view), reference crops from 8
//! directions, and queries of it.

use std::sync::Arc;

use glam::{Quat, Vec2, Vec3};
use latentfusion_core::rotation::fibonacci_sphere;
use latentfusion_core::view::View;
use latentfusion_core::{Camera, Intrinsics, Rigid, Viewport, seed};
use latentfusion_generator::procedural::{Category, object};
use latentfusion_generator::render::{BaseColor, Light, Material, Object, Primary, RenderSettings, render_with};
use latentfusion_generator::texture::ProceduralKind;
use latentfusion_pose::ibr::ReferenceView;

/// A 160 × 120 camera.
pub const K: Intrinsics = Intrinsics { fx: 200.0, fy: 200.0, cx: 80.0, cy: 60.0, width: 160, height: 120 };
/// Camera distance from the object's centre (object units).
pub const DISTANCE: f32 = 2.5;
/// Side of the reference crops.
pub const CROP: u32 = 144;
/// Zoom distance of the crops: 144 · 2.5 / 2.5 = 144 full-frame pixels (1.8 diameters at 200 px / 2.5),
/// one crop pixel per full-frame pixel.
pub const CROP_DIST: f32 = 2.5;

/// A procedural object of `category` (diameter 1) textured with fBm noise in object space (triplanar:
/// the parts' own UVs would squeeze a whole texture around a chair leg, below a pixel per period),
/// matte, non-metallic.
pub fn textured_object(category: Category, index: u64) -> Object {
    let mut mesh = object(category, &mut seed::rng(31, &[index]));
    mesh.normalize(1.0);
    mesh.uvs.clear();
    let texture = Arc::new(ProceduralKind::Noise.generate(&mut seed::rng(32, &[index]), 256));
    let base = BaseColor::Texture { texture, tint: Vec3::ONE, uv_scale: 1.0, source: "noise".into() };
    Object::new(mesh, vec![Material { base, alpha: 1.0, metalness: 0.0 }])
}

/// The pose of a camera at `DISTANCE` along `direction` looking at the object's centre, rolled by
/// `roll` radians about its viewing axis.
pub fn looking_from(direction: Vec3, roll: f32) -> Rigid {
    let rotation = Quat::from_rotation_z(roll) * Quat::from_rotation_arc(-direction.normalize(), Vec3::Z);
    Rigid::from_quat(rotation, Vec3::Z * DISTANCE)
}

/// The ray-traced full-frame view at `pose` under ambient light (colour = albedo).
pub fn render_view(object: &Object, pose: Rigid) -> View {
    let lights = [Light::Ambient { radiance: [1.0; 3] }];
    let settings = RenderSettings { spp: 1, bounces: 0, shadows: false };
    render_with(object, &Camera::new(K, pose), &lights, &settings, 0, Primary::Trace).0
}

/// The crops of views from 8 Fibonacci directions.
pub fn references(object: &Object) -> Vec<ReferenceView> {
    fibonacci_sphere(8)
        .into_iter()
        .enumerate()
        .map(|(i, d)| {
            let view = render_view(object, looking_from(d, 0.7 * i as f32));
            let viewport = Viewport::zoom(&K, view.camera.camera_from_object.translation, CROP, CROP_DIST);
            ReferenceView::crop(&view, &viewport, CROP)
        })
        .collect()
}

/// The object-frame points of `view`'s pixels on its mask, with their pixel indices.
pub fn surface_points(view: &View) -> (Vec<usize>, Vec<Vec3>) {
    let object_from_camera = view.camera.camera_from_object.inverse();
    let (w, h) = view.mask.dimensions();
    (0..w * h)
        .filter_map(|i| {
            let (x, y) = (i % w, i / w);
            let z = view.depth.get_pixel(x, y).0[0];
            let on = view.mask.get_pixel(x, y).0[0] > 0 && z > 0.0;
            let p = K.unproject(Vec2::new(x as f32 + 0.5, y as f32 + 0.5), z);
            on.then(|| (i as usize, object_from_camera.point(p)))
        })
        .unzip()
}
