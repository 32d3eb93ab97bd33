//! Lights (pbrt `lights.h`): point lights placed around the object, and an ambient term as in the
//! original's pyrender scene (ambient 0.1 times the base colour).

use glam::Vec3;
use latentfusion_core::Rigid;

/// A light of one view, positioned in the camera frame (the type its shard records).
pub use latentfusion_core::shard::Light;

/// A point light in object space, ready for shading.
#[derive(Clone, Copy, Debug)]
pub struct PointLight {
    /// Position in object space.
    pub position: Vec3,
    /// Radiant intensity, linear RGB.
    pub intensity: Vec3,
}

/// A view's lights in object space.
#[derive(Clone, Debug, Default)]
pub struct LightSet {
    /// Point lights.
    pub points: Vec<PointLight>,
    /// Summed ambient radiance.
    pub ambient: Vec3,
}

impl LightSet {
    /// Moves camera-frame lights into object space.
    pub fn new(lights: &[Light], camera_from_object: &Rigid) -> LightSet {
        let object_from_camera = camera_from_object.inverse();
        let mut set = LightSet::default();
        for light in lights {
            match *light {
                Light::Point { position, intensity } => set.points.push(PointLight {
                    position: object_from_camera.point(position.into()),
                    intensity: intensity.into(),
                }),
                Light::Ambient { radiance } => set.ambient += Vec3::from(radiance),
            }
        }
        set
    }
}
