//! Stanford PLY loading with ply-rs-bw (ascii and binary), as the BOP benchmark's `models/obj_*.ply`:
//! vertex `x y z`, optional `nx ny nz`, optional UVs (`s t`, `u v` or `texture_u texture_v`), faces as
//! `vertex_indices` / `vertex_index` lists (fan-triangulated), and BOP's `comment TextureFile` texture.

use std::path::Path;

use glam::{Vec2, Vec3};
use ply_rs_bw::parser::{Parser, Reader};
use ply_rs_bw::ply::{DefaultElement, Header, Property};

use super::obj::load_texture;
use super::off::fan;
use super::{MeshError, SourceMaterial, TriMesh, check_indices};

/// Property pairs that may hold texture coordinates, in order of preference.
const UV_NAMES: [[&str; 2]; 4] = [["s", "t"], ["u", "v"], ["texture_u", "texture_v"], ["texture_s", "texture_t"]];

/// Loads a PLY file. Not validated: [`super::load_mesh`] validates.
pub fn load_ply(path: &Path) -> Result<TriMesh, MeshError> {
    let malformed = |reason: String| MeshError::Malformed { path: path.to_owned(), reason };
    let io = |source| MeshError::Io { path: path.to_owned(), source };
    let file = std::fs::File::open(path).map_err(io)?;
    let file_bytes = file.metadata().map_err(io)?.len();
    let parser = Parser::<DefaultElement>::new();
    let mut reader = Reader::new(std::io::BufReader::new(file));
    let header = parser.read_header(&mut reader).map_err(|e| malformed(e.to_string()))?;
    check_counts(&header, file_bytes).map_err(malformed)?;
    let payload = parser.read_payload(&mut reader, &header).map_err(|e| malformed(e.to_string()))?;
    let vertices = payload.get("vertex").map(Vec::as_slice).unwrap_or_default();
    let positions = vectors(vertices, ["x", "y", "z"]).map_err(malformed)?;
    let has = |name: &str| vertices.first().is_some_and(|v| v.contains_key(name));
    let normals = if has("nx") { vectors(vertices, ["nx", "ny", "nz"]).map_err(malformed)? } else { Vec::new() };
    let uvs = match UV_NAMES.iter().find(|[u, v]| has(u) && has(v)) {
        Some(&[u, v]) => vectors(vertices, [u, v]).map_err(malformed)?,
        None => Vec::new(),
    };
    let faces = payload.get("face").map(Vec::as_slice).unwrap_or_default();
    let triangles = triangles(faces, positions.len()).map_err(malformed)?;
    let dir = path.parent().unwrap_or(Path::new("."));
    let materials = vec![texture_material(&header.comments, dir)];
    Ok(TriMesh {
        positions: positions.into_iter().map(Vec3::from_array).collect(),
        normals: normals.into_iter().map(Vec3::from_array).collect(),
        uvs: uvs.into_iter().map(Vec2::from_array).collect(),
        slots: vec![0; triangles.len()],
        triangles,
        materials,
    })
}

/// Every element of a PLY file takes at least one byte, but ply-rs-bw reads an element without
/// properties from no bytes at all, `count` times: a count above the file's size is malformed
/// (unchecked, a huge count grew memory without bound).
fn check_counts(header: &Header, file_bytes: u64) -> Result<(), String> {
    match header.elements.iter().find(|(_, e)| e.count as u64 > file_bytes) {
        Some((name, e)) => {
            Err(format!("element {name}: {} elements cannot fit in a file of {file_bytes} bytes", e.count))
        }
        None => Ok(()),
    }
}

/// The named scalar properties of every vertex as `N`-vectors; errors name the vertex and property.
fn vectors<const N: usize>(vertices: &[DefaultElement], names: [&str; N]) -> Result<Vec<[f32; N]>, String> {
    let value = |i: usize, v: &DefaultElement, name: &str| {
        v.get(name)
            .and_then(Property::to_f32_lossy)
            .ok_or_else(|| format!("vertex {i}: property {name} missing or not a scalar"))
    };
    vertices
        .iter()
        .enumerate()
        .map(|(i, v)| {
            let mut out = [0.0; N];
            for (o, name) in out.iter_mut().zip(names) {
                *o = value(i, v, name)?;
            }
            Ok(out)
        })
        .collect()
}

/// Fan-triangulated faces from the `vertex_indices` (or `vertex_index`) list of each face, each
/// index below `vertices`.
fn triangles(faces: &[DefaultElement], vertices: usize) -> Result<Vec<[u32; 3]>, String> {
    let mut out = Vec::with_capacity(faces.len());
    for (i, f) in faces.iter().enumerate() {
        let list = f.get("vertex_indices").or_else(|| f.get("vertex_index"));
        let poly = list
            .and_then(Property::to_u32_list)
            .ok_or_else(|| format!("face {i}: no vertex_indices list of non-negative integers"))?;
        check_indices(&poly, vertices).map_err(|e| format!("face {i}: {e}"))?;
        fan(&poly, &mut out);
    }
    Ok(out)
}

/// The single material slot, textured from BOP's `comment TextureFile <name>` when present.
fn texture_material(comments: &[String], dir: &Path) -> SourceMaterial {
    let file = comments.iter().find_map(|c| c.trim().strip_prefix("TextureFile")).map(str::trim);
    SourceMaterial {
        name: "ply".into(),
        texture: file.filter(|f| !f.is_empty()).and_then(|f| load_texture(&dir.join(f))),
        ..Default::default()
    }
}

#[cfg(test)]
mod tests {
    use super::super::load_mesh;
    use super::*;

    const HEADER: &str = "ply\nformat FORMAT 1.0\ncomment TextureFile tex.png\nelement vertex 5\n\
        property float x\nproperty float y\nproperty float z\nproperty float nx\nproperty float ny\n\
        property float nz\nproperty float texture_u\nproperty float texture_v\n\
        element face 2\nproperty list uchar int vertex_indices\nend_header\n";

    /// Vertex k: position (k, k², 0) … see `vertex`; a quad and a triangle.
    fn vertex(k: u8) -> [f32; 8] {
        let k = f32::from(k);
        [k, k * k, 1.0 - k, 0.0, 0.0, 1.0, k / 4.0, 1.0 - k / 4.0]
    }

    fn faces() -> [Vec<i32>; 2] {
        [vec![0, 1, 2, 3], vec![1, 4, 2]]
    }

    fn check(m: &TriMesh) {
        assert_eq!(m.positions.len(), 5);
        assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3], [1, 4, 2]]);
        assert_eq!(m.positions[3], Vec3::new(3.0, 9.0, -2.0));
        assert_eq!(m.normals[4], Vec3::Z);
        assert_eq!(m.uvs[2], Vec2::new(0.5, 0.5));
        let tex = m.materials[0].texture.as_ref().expect("TextureFile comment loads the texture");
        assert_eq!(tex.dimensions(), (2, 2));
    }

    fn write(dir: &Path, bytes: &[u8]) -> std::path::PathBuf {
        image::RgbImage::new(2, 2).save(dir.join("tex.png")).unwrap();
        let path = dir.join("obj_000001.ply");
        std::fs::write(&path, bytes).unwrap();
        path
    }

    #[test]
    fn ascii_ply_with_normals_uvs_quad_and_texture() {
        let mut text = HEADER.replace("FORMAT", "ascii");
        for k in 0..5 {
            text += &vertex(k).map(|x| x.to_string()).join(" ");
            text += "\n";
        }
        for f in faces() {
            text += &format!("{} {}\n", f.len(), f.iter().map(i32::to_string).collect::<Vec<_>>().join(" "));
        }
        let dir = tempfile::tempdir().unwrap();
        check(&load_mesh(&write(dir.path(), text.as_bytes())).unwrap());
    }

    #[test]
    fn binary_little_endian_ply() {
        let mut bytes = HEADER.replace("FORMAT", "binary_little_endian").into_bytes();
        for k in 0..5 {
            bytes.extend(vertex(k).iter().flat_map(|x| x.to_le_bytes()));
        }
        for f in faces() {
            bytes.push(f.len() as u8);
            bytes.extend(f.iter().flat_map(|i| i.to_le_bytes()));
        }
        let dir = tempfile::tempdir().unwrap();
        check(&load_mesh(&write(dir.path(), &bytes)).unwrap());
    }

    #[test]
    fn positions_only_ply_with_vertex_index_lists() {
        let text = "ply\nformat ascii 1.0\nelement vertex 3\nproperty double x\nproperty double y\n\
            property double z\nelement face 1\nproperty list uchar uint vertex_index\nend_header\n\
            0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n";
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("tri.PLY");
        std::fs::write(&path, text).unwrap();
        let m = load_mesh(&path).unwrap();
        assert_eq!((m.triangles.clone(), m.normals.len(), m.uvs.len()), (vec![[0, 1, 2]], 0, 0));
        assert!(m.materials[0].texture.is_none());
    }

    #[test]
    fn truncated_and_incomplete_ply_are_malformed() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("cut.ply");
        let mut bytes = HEADER.replace("FORMAT", "binary_little_endian").into_bytes();
        bytes.extend([0u8; 17]);
        std::fs::write(&path, &bytes).unwrap();
        let e = load_mesh(&path).unwrap_err();
        assert!(matches!(e, MeshError::Malformed { .. }) && e.to_string().contains("cut.ply"), "{e}");
        let no_z = "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n0 0\n";
        std::fs::write(&path, no_z).unwrap();
        let e = load_mesh(&path).unwrap_err().to_string();
        assert!(e.contains("vertex 0: property z missing"), "{e}");
    }

    #[test]
    fn out_of_range_face_index_is_malformed_naming_the_face() {
        let text = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n\
            property float z\nelement face 2\nproperty list uchar int vertex_indices\nend_header\n\
            0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n3 0 1 3\n";
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.ply");
        std::fs::write(&path, text).unwrap();
        let e = load_mesh(&path).unwrap_err();
        let msg = e.to_string();
        assert!(matches!(e, MeshError::Malformed { .. }), "{msg}");
        assert!(msg.contains("bad.ply") && msg.contains("face 1: vertex index 3 out of range (3 vertices)"), "{msg}");
    }

    #[test]
    fn elements_without_properties_cannot_claim_more_elements_than_the_file_has_bytes() {
        // ply-rs-bw reads such an element from no bytes, `count` times: memory grew without bound.
        let ply = |count: u64| {
            let header = format!(
                "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\n\
                 property float z\nelement face 1\nproperty list uchar int vertex_indices\nelement junk {count}\n\
                 end_header\n"
            );
            let mut bytes = header.into_bytes();
            bytes.extend([0f32, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0].iter().flat_map(|v| v.to_le_bytes()));
            bytes.push(3);
            bytes.extend([0i32, 1, 2].iter().flat_map(|i| i.to_le_bytes()));
            bytes
        };
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("junk.ply");
        std::fs::write(&path, ply(2)).unwrap();
        assert_eq!(load_mesh(&path).unwrap().triangles.len(), 1);
        for count in [4_000_000, 1 << 40] {
            std::fs::write(&path, ply(count)).unwrap();
            let e = load_mesh(&path).unwrap_err().to_string();
            assert!(e.contains("junk.ply") && e.contains(&format!("element junk: {count} elements cannot fit")), "{e}");
        }
    }
}
