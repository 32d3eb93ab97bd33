//! Triangle meshes: the one in-memory form every loader and the procedural generator produce, its
//! validation (NaN and degenerate faces dropped) and the LatentFusion normalisation.

mod discover;
mod gltf;
mod obj;
mod off;
mod ply;
mod stl;

pub use discover::{MESH_EXTENSIONS, discover_meshes, mesh_id};
pub use gltf::load_gltf;
pub use obj::load_obj;
pub use off::load_off;
pub use ply::load_ply;
pub use stl::load_stl;

use std::path::{Path, PathBuf};
use std::sync::Arc;

use glam::{Vec2, Vec3};
use image::RgbImage;

/// Why a mesh could not be used. Always names the file.
#[derive(Debug, thiserror::Error)]
pub enum MeshError {
    /// The file could not be read.
    #[error("mesh {path}: {source}")]
    Io {
        /// Offending file.
        path: PathBuf,
        /// Underlying error.
        source: std::io::Error,
    },
    /// The file is malformed; `reason` names the element or field.
    #[error("mesh {path}: {reason}")]
    Malformed {
        /// Offending file.
        path: PathBuf,
        /// What is wrong, naming the line, element or field.
        reason: String,
    },
    /// The file parsed but holds no usable triangle (empty, or NaN/degenerate faces only).
    #[error("mesh {path}: no usable triangles ({reason})")]
    Empty {
        /// Offending file.
        path: PathBuf,
        /// Counts of what was dropped.
        reason: String,
    },
    /// The extension is not one of the supported formats.
    #[error("mesh {path}: unsupported format (expected .obj, .gltf, .glb, .off, .ply or .stl)")]
    Unsupported {
        /// Offending file.
        path: PathBuf,
    },
}

/// Loads a mesh file by its extension (case-insensitive: obj, gltf, glb, off, ply, stl) and validates it.
pub fn load_mesh(path: &Path) -> Result<TriMesh, MeshError> {
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
    let mesh = match ext.as_str() {
        "obj" => load_obj(path)?,
        "gltf" | "glb" => load_gltf(path)?,
        "off" => load_off(path)?,
        "ply" => load_ply(path)?,
        "stl" => load_stl(path)?,
        _ => return Err(MeshError::Unsupported { path: path.to_owned() }),
    };
    mesh.validated(path)
}

/// A material slot as the source file describes it (ShapeNet: one per `usemtl`).
#[derive(Clone, Debug, Default)]
pub struct SourceMaterial {
    /// Material name in the file.
    pub name: String,
    /// Diffuse / base colour, linear RGB, if the file gives one.
    pub base_color: Option<[f32; 3]>,
    /// Diffuse / base colour texture (sRGB), if the file gives one and it loaded.
    pub texture: Option<Arc<RgbImage>>,
}

/// An indexed triangle mesh. Normals and UVs, when present, are per vertex and share the vertex
/// indexing (loaders split vertices where needed).
#[derive(Clone, Debug, Default)]
pub struct TriMesh {
    /// Vertex positions.
    pub positions: Vec<Vec3>,
    /// Per-vertex shading normals; empty means use face normals.
    pub normals: Vec<Vec3>,
    /// Per-vertex texture coordinates, OBJ convention (v = 0 at the image bottom); empty means the
    /// mesh has no UVs (triplanar texturing).
    pub uvs: Vec<Vec2>,
    /// Triangles as vertex indices.
    pub triangles: Vec<[u32; 3]>,
    /// Material slot of each triangle, indexing `materials`.
    pub slots: Vec<u32>,
    /// Material slots (at least one).
    pub materials: Vec<SourceMaterial>,
}

/// Axis-aligned bounding box.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb {
    /// Minimum corner.
    pub min: Vec3,
    /// Maximum corner.
    pub max: Vec3,
}

impl Aabb {
    /// Centre of the box.
    pub fn center(&self) -> Vec3 {
        0.5 * (self.min + self.max)
    }

    /// The eight corners.
    pub fn corners(&self) -> [Vec3; 8] {
        let (a, b) = (self.min, self.max);
        std::array::from_fn(|i| {
            Vec3::new(
                if i & 1 == 0 { a.x } else { b.x },
                if i & 2 == 0 { a.y } else { b.y },
                if i & 4 == 0 { a.z } else { b.z },
            )
        })
    }
}

/// What normalisation did to a mesh (the record its shard keeps).
pub use latentfusion_core::shard::Normalization;

impl TriMesh {
    /// Bounding box of the vertices used by triangles (all vertices).
    pub fn bounds(&self) -> Aabb {
        let init = Aabb { min: Vec3::splat(f32::INFINITY), max: Vec3::splat(f32::NEG_INFINITY) };
        self.positions.iter().fold(init, |b, &p| Aabb { min: b.min.min(p), max: b.max.max(p) })
    }

    /// Bounding diameter as the original code defines it: 2 · max distance from the bbox centre.
    pub fn diameter(&self) -> f32 {
        let c = self.bounds().center();
        2.0 * self.positions.iter().map(|p| p.distance(c)).fold(0.0, f32::max)
    }

    /// Recentres on the bounding-box centre and scales to `diameter` (original `rendering.load_object`).
    /// On a [`TriMesh::validated`] mesh the scale is finite and positive.
    pub fn normalize(&mut self, diameter: f32) -> Normalization {
        let offset = self.bounds().center();
        let scale = diameter / self.diameter();
        for p in &mut self.positions {
            *p = (*p - offset) * scale;
        }
        Normalization { offset: offset.to_array(), scale }
    }

    /// Drops triangles with non-finite or out-of-range vertices or zero area, and non-finite normals
    /// and UVs; errors (naming `path`) when nothing usable is left, or when the bounding diameter of
    /// what is left is not finite and positive (coordinates so large that f32 distances overflow,
    /// as one vertex at 1e30 does: [`TriMesh::normalize`] would scale by 0).
    pub fn validated(mut self, path: impl Into<PathBuf>) -> Result<TriMesh, MeshError> {
        let n = self.positions.len() as u32;
        let total = self.triangles.len();
        if self.slots.len() != total {
            self.slots.resize(total, 0);
        }
        if self.materials.is_empty() {
            self.materials.push(SourceMaterial::default());
        }
        let max_slot = self.materials.len() as u32 - 1;
        let pos = &self.positions;
        let keep: Vec<bool> = self
            .triangles
            .iter()
            .map(|t| {
                t.iter().all(|&i| i < n && pos[i as usize].is_finite()) && {
                    let [a, b, c] = t.map(|i| pos[i as usize]);
                    (b - a).cross(c - a).length_squared() > 0.0
                }
            })
            .collect();
        let mut it = keep.iter();
        self.triangles.retain(|_| *it.next().unwrap());
        let mut it = keep.iter();
        self.slots.retain(|_| *it.next().unwrap());
        for s in &mut self.slots {
            *s = (*s).min(max_slot);
        }
        if self.normals.len() != self.positions.len() || self.normals.iter().any(|v| !v.is_finite()) {
            self.normals.clear();
        }
        if self.uvs.len() != self.positions.len() || self.uvs.iter().any(|v| !v.is_finite()) {
            self.uvs.clear();
        }
        if self.triangles.is_empty() {
            return Err(MeshError::Empty {
                path: path.into(),
                reason: format!("{total} triangles in the file, all NaN, out of range or degenerate"),
            });
        }
        // Bounds must come from used vertices only: drop unreferenced ones (a NaN vertex may be unused).
        self.compact();
        let diameter = self.diameter();
        if !(diameter.is_finite() && diameter > 0.0) {
            return Err(MeshError::Malformed {
                path: path.into(),
                reason: format!(
                    "bounding diameter {diameter} is not finite and positive (coordinates too large for f32)"
                ),
            });
        }
        Ok(self)
    }

    /// Removes vertices no triangle references, renumbering the triangles.
    fn compact(&mut self) {
        let mut remap = vec![u32::MAX; self.positions.len()];
        let mut order = Vec::with_capacity(self.positions.len());
        for t in &mut self.triangles {
            for i in t.iter_mut() {
                let r = &mut remap[*i as usize];
                if *r == u32::MAX {
                    *r = order.len() as u32;
                    order.push(*i as usize);
                }
                *i = *r;
            }
        }
        self.positions = pick(&self.positions, &order);
        self.normals = pick(&self.normals, &order);
        self.uvs = pick(&self.uvs, &order);
    }

    /// Appends `other`, offsetting its indices and material slots (used to assemble components).
    pub fn append(&mut self, other: TriMesh) {
        let base = self.positions.len() as u32;
        let slot_base = self.materials.len() as u32;
        let has_uv = !self.uvs.is_empty() || self.positions.is_empty();
        let has_n = !self.normals.is_empty() || self.positions.is_empty();
        if has_uv && other.uvs.len() == other.positions.len() {
            self.uvs.extend(other.uvs);
        } else {
            self.uvs.clear();
        }
        if has_n && other.normals.len() == other.positions.len() {
            self.normals.extend(other.normals);
        } else {
            self.normals.clear();
        }
        self.positions.extend(other.positions);
        self.triangles.extend(other.triangles.iter().map(|t| t.map(|i| i + base)));
        self.slots.extend(other.slots.iter().map(|s| s + slot_base));
        self.materials.extend(other.materials);
    }
}

/// Face indices checked against the vertex count: every loader rejects a face past the vertices
/// (naming where it is) rather than dropping it. The error names the index.
fn check_indices(indices: &[u32], vertices: usize) -> Result<(), String> {
    match indices.iter().find(|&&i| i as usize >= vertices) {
        Some(i) => Err(format!("vertex index {i} out of range ({vertices} vertices)")),
        None => Ok(()),
    }
}

/// `v[order[k]]` for each k; an empty attribute stays empty.
fn pick<T: Copy>(v: &[T], order: &[usize]) -> Vec<T> {
    if v.is_empty() { Vec::new() } else { order.iter().map(|&i| v[i]).collect() }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quad() -> TriMesh {
        TriMesh {
            positions: vec![Vec3::ZERO, Vec3::X, Vec3::new(1.0, 1.0, 0.0), Vec3::Y, Vec3::splat(f32::NAN)],
            triangles: vec![[0, 1, 2], [0, 2, 3], [0, 1, 4], [0, 0, 1], [0, 1, 9]],
            ..Default::default()
        }
    }

    #[test]
    fn validation_drops_bad_faces_and_unused_vertices() {
        let m = quad().validated("q.obj").unwrap();
        assert_eq!(m.triangles.len(), 2);
        assert_eq!(m.positions.len(), 4);
        assert_eq!(m.slots, vec![0, 0]);
        assert!(m.bounds().max.is_finite());
    }

    #[test]
    fn nan_only_mesh_is_an_error_naming_the_file() {
        let m = TriMesh { positions: vec![Vec3::NAN; 3], triangles: vec![[0, 1, 2]], ..Default::default() };
        let e = m.validated("bad.obj").unwrap_err().to_string();
        assert!(e.contains("bad.obj") && e.contains("no usable triangles"), "{e}");
    }

    #[test]
    fn meshes_too_large_for_f32_normalisation_are_malformed() {
        let far = |p: Vec3| {
            let mut m = quad();
            m.positions[3] = p;
            m
        };
        let mut huge = quad();
        huge.positions.iter_mut().for_each(|p| *p *= 1e25);
        for m in [far(Vec3::new(0.0, 1e30, 0.0)), huge] {
            let e = m.validated("far.obj").unwrap_err();
            let msg = e.to_string();
            assert!(matches!(e, MeshError::Malformed { .. }) && msg.contains("far.obj"), "{msg}");
            assert!(msg.contains("bounding diameter inf is not finite and positive"), "{msg}");
        }
        // Large but representable: the scale is finite and positive.
        let mut m = far(Vec3::new(0.0, 1e18, 0.0)).validated("far.obj").unwrap();
        let n = m.normalize(1.0);
        assert!(n.scale.is_finite() && n.scale > 0.0, "{n:?}");
    }

    #[test]
    fn normalize_recentres_and_scales_to_the_diameter() {
        let mut m = quad().validated("q.obj").unwrap();
        for p in &mut m.positions {
            *p = *p * 10.0 + Vec3::new(5.0, -3.0, 2.0);
        }
        let n = m.normalize(0.8);
        assert!((m.diameter() - 0.8).abs() < 1e-5);
        assert!(m.bounds().center().length() < 1e-5);
        assert!((n.offset[0] - 10.0).abs() < 1e-5 && (n.scale - 0.8 / (10.0 * 2f32.sqrt())).abs() < 1e-5);
    }
}
