//! `<key>.object.json`: what the generator recorded of an object (docs/shards.md, field by field).
//! Readers take the object's diameter from it; the rest lets a user trace a sample to its mesh,
//! materials and lights.

use serde::{Deserialize, Serialize};

/// The JSON form of one object of a shard.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObjectJson {
    /// The object's key in the shard (its member names start with it).
    pub key: String,
    /// The object's number in the generate job, over all shards (0-based).
    pub index: u64,
    /// The mesh: `procedural:<category>` or the mesh file's path relative to the input folder.
    pub source: String,
    /// Triangles of the loaded mesh.
    pub triangles: u64,
    /// Diameter after normalisation (2 x the largest distance from the bounding-box centre), in the
    /// object's length unit: every depth and translation of the shard is in this unit.
    pub diameter: f32,
    /// How the source mesh was recentred and scaled.
    pub normalization: Normalization,
    /// The sampled material of each material slot of the mesh.
    pub materials: Vec<MaterialRecord>,
    /// Per view, in view order: its lights.
    pub views: Vec<ViewRecord>,
}

impl ObjectJson {
    /// A minimal record (no mesh, materials or lights): test fixtures and objects made elsewhere.
    pub fn new(key: &str, diameter: f32) -> ObjectJson {
        ObjectJson {
            key: key.into(),
            index: 0,
            source: String::new(),
            triangles: 0,
            diameter,
            normalization: Normalization { offset: [0.0; 3], scale: 1.0 },
            materials: Vec::new(),
            views: Vec::new(),
        }
    }

    /// The first field that no object can have, with the reason.
    pub fn check(&self) -> Result<(), (&'static str, String)> {
        if !(self.diameter.is_finite() && self.diameter > 0.0) {
            return Err(("diameter", format!("{} is not a positive finite length", self.diameter)));
        }
        let Normalization { offset, scale } = self.normalization;
        if !(scale.is_finite() && scale > 0.0 && offset.iter().all(|v| v.is_finite())) {
            return Err(("normalization", format!("scale {scale}, offset {offset:?} is not a finite scaling")));
        }
        Ok(())
    }
}

/// What normalisation did to a mesh: x_normalised = scale · (x_source − offset).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Normalization {
    /// Source-space point moved to the origin (the bounding-box centre).
    pub offset: [f32; 3],
    /// Uniform scale applied after recentring.
    pub scale: f32,
}

/// A material as sampled for one slot (Lambert + Beckmann, metalness workflow).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MaterialRecord {
    /// Uniform colour or texture.
    pub kind: MaterialKind,
    /// Linear RGB colour (uniform) or tint (texture).
    pub color: [f32; 3],
    /// Texture source, if textured.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub texture: Option<String>,
    /// UV / triplanar scale, if textured.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub uv_scale: Option<f32>,
    /// Beckmann roughness α.
    pub alpha: f32,
    /// Metalness in [0, 1].
    pub metalness: f32,
}

/// Where a material's base colour comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MaterialKind {
    /// One colour.
    Uniform,
    /// A texture image times a tint.
    Texture,
}

/// What one view recorded besides its camera.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ViewRecord {
    /// The view's lights, in the camera frame.
    pub lights: Vec<Light>,
}

/// A light of one view, positioned in the camera frame (OpenCV axes).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum Light {
    /// Isotropic point light: irradiance at distance d is `intensity / d²` (pyrender's point light).
    Point {
        /// Position in the camera frame.
        position: [f32; 3],
        /// Colour times intensity, linear RGB.
        intensity: [f32; 3],
    },
    /// Constant ambient term: adds `radiance · albedo` at every visible surface point.
    Ambient {
        /// Ambient radiance, linear RGB.
        radiance: [f32; 3],
    },
}
