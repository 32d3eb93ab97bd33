//! Materials (pbrt `materials.h`): a material evaluates its texture at a surface point and returns a
//! small BSDF by value. Base colour is a uniform colour or a texture (UV-mapped, or triplanar in
//! object space for meshes without UVs); specular is Beckmann with metalness (paper §3.4).

use std::sync::Arc;

use glam::{Vec2, Vec3};
use latentfusion_core::shard::{MaterialKind, MaterialRecord};

use crate::bsdf::Bsdf;
use crate::mesh::SourceMaterial;
use crate::texture::Texture;

/// Where the base colour comes from.
#[derive(Clone, Debug)]
pub enum BaseColor {
    /// One linear-RGB colour.
    Uniform(Vec3),
    /// A texture times a tint, coordinates scaled by `uv_scale` (original: tint U(1, 2)³, scale U(1/8, 1)).
    Texture {
        /// The texture (linear RGB).
        texture: Arc<Texture>,
        /// Multiplies the texel (baseColorFactor).
        tint: Vec3,
        /// Multiplies UVs, or object-space positions for triplanar mapping.
        uv_scale: f32,
        /// Human-readable origin of the texture (file name or procedural kind), for metadata.
        source: String,
    },
}

/// A surface material: base colour, Beckmann roughness α and metalness.
#[derive(Clone, Debug)]
pub struct Material {
    /// Base colour (albedo).
    pub base: BaseColor,
    /// Beckmann RMS slope α.
    pub alpha: f32,
    /// Metalness in [0, 1].
    pub metalness: f32,
}

/// The geometry a material needs at a hit, in object space.
#[derive(Clone, Copy, Debug)]
pub struct SurfacePoint {
    /// Position.
    pub p: Vec3,
    /// Shading normal.
    pub n: Vec3,
    /// Interpolated texture coordinates, if the mesh has UVs.
    pub uv: Option<Vec2>,
}

impl Material {
    /// A grey diffuse-ish default (meshes rendered as they are, without their own material).
    pub fn plain(color: Vec3) -> Material {
        Material { base: BaseColor::Uniform(color), alpha: 0.3, metalness: 0.0 }
    }

    /// The file's own material: its texture, else its base colour, else light grey.
    pub fn from_source(source: &SourceMaterial) -> Material {
        let base = match (&source.texture, source.base_color) {
            (Some(image), color) => BaseColor::Texture {
                texture: Arc::new(Texture::from_srgb(image)),
                tint: color.map_or(Vec3::ONE, Vec3::from),
                uv_scale: 1.0,
                source: source.name.clone(),
            },
            (None, Some(color)) => BaseColor::Uniform(color.into()),
            (None, None) => BaseColor::Uniform(Vec3::splat(0.8)),
        };
        Material { base, alpha: 0.3, metalness: 0.0 }
    }

    /// Base colour at a surface point, linear RGB.
    #[inline]
    pub fn albedo(&self, sp: &SurfacePoint) -> Vec3 {
        match &self.base {
            BaseColor::Uniform(c) => *c,
            BaseColor::Texture { texture, tint, uv_scale, .. } => {
                let texel = match sp.uv {
                    Some(uv) => texture.sample(uv * *uv_scale),
                    None => texture.triplanar(sp.p, sp.n, *uv_scale),
                };
                (texel * *tint).min(Vec3::ONE)
            }
        }
    }

    /// The BSDF for a given albedo (Lambert + Beckmann, metalness workflow).
    #[inline]
    pub fn bsdf(&self, albedo: Vec3) -> Bsdf {
        Bsdf::metal_rough(albedo, self.metalness, self.alpha)
    }

    /// The record of this material in a shard's object.json.
    pub fn info(&self) -> MaterialRecord {
        let (kind, color, texture, uv_scale) = match &self.base {
            BaseColor::Uniform(c) => (MaterialKind::Uniform, c.to_array(), None, None),
            BaseColor::Texture { tint, uv_scale, source, .. } => {
                (MaterialKind::Texture, tint.to_array(), Some(source.clone()), Some(*uv_scale))
            }
        };
        MaterialRecord { kind, color, texture, uv_scale, alpha: self.alpha, metalness: self.metalness }
    }
}
