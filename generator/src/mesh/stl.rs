//! STL loading with stl_io, binary and ASCII: one triangle per facet, vertices merged where their
//! positions are equal, facet normals ignored (shading uses the winding's face normals), one
//! untextured material. A binary file is told by its size (84 bytes, then 50 per facet) even when
//! its free-text header starts with `solid`, as some exporters write it; an ASCII file may leave its
//! `solid` unnamed and hold several solids, each read.

use std::io::Cursor;
use std::path::Path;

use glam::Vec3;

use super::{MeshError, SourceMaterial, TriMesh};

/// Header bytes of a binary STL: 80 free ones, then the facet count (u32, little-endian).
const HEADER: usize = 84;
/// Bytes of one binary facet: normal, three vertices (12 f32) and a 2-byte attribute.
const FACET: u64 = 50;

/// Loads an STL file. Not validated: [`super::load_mesh`] validates.
pub fn load_stl(path: &Path) -> Result<TriMesh, MeshError> {
    let malformed = |reason: String| MeshError::Malformed { path: path.to_owned(), reason };
    let bytes = std::fs::read(path).map_err(|source| MeshError::Io { path: path.to_owned(), source })?;
    let solids = if bytes.starts_with(b"solid") && !binary_size_matches(&bytes) {
        ascii_solids(&String::from_utf8_lossy(&bytes)).into_iter().map(String::into_bytes).collect()
    } else {
        vec![binary(bytes).map_err(&malformed)?]
    };
    let mut mesh = TriMesh::default();
    for (i, solid) in solids.into_iter().enumerate() {
        let part = stl_io::read_stl(&mut Cursor::new(solid)).map_err(|e| malformed(format!("solid {i}: {e}")))?;
        mesh.append(TriMesh {
            positions: part.vertices.iter().map(|v| Vec3::from_array(v.0)).collect(),
            slots: vec![0; part.faces.len()],
            triangles: part.faces.iter().map(|f| f.vertices.map(|i| i as u32)).collect(),
            ..Default::default()
        });
    }
    mesh.materials = vec![SourceMaterial { name: "stl".into(), ..Default::default() }];
    Ok(mesh)
}

/// Whether the file is exactly as long as a binary STL of the facet count in its header says.
fn binary_size_matches(bytes: &[u8]) -> bool {
    facet_count(bytes).is_some_and(|n| HEADER as u64 + FACET * n == bytes.len() as u64)
}

fn facet_count(bytes: &[u8]) -> Option<u64> {
    let count: [u8; 4] = bytes.get(HEADER - 4..HEADER)?.try_into().ok()?;
    Some(u64::from(u32::from_le_bytes(count)))
}

/// A binary file checked for length and made readable by stl_io, which takes any file starting
/// with `solid ` for ASCII: a `solid` at the start of the header (free text) is blanked.
fn binary(mut bytes: Vec<u8>) -> Result<Vec<u8>, String> {
    let n = facet_count(&bytes).ok_or_else(|| format!("{} bytes: too short for a binary STL header", bytes.len()))?;
    let need = HEADER as u64 + FACET * n;
    if (bytes.len() as u64) < need {
        return Err(format!("binary STL of {n} facets needs {need} bytes, the file has {} (truncated?)", bytes.len()));
    }
    if bytes.len() as u64 > need {
        tracing::warn!("binary STL: {} bytes after its {n} facets ignored", bytes.len() as u64 - need);
    }
    if bytes.starts_with(b"solid") {
        bytes[..5].fill(b' ');
    }
    Ok(bytes)
}

/// The solids of an ASCII file, one text each from its `solid` line on, with the name stl_io
/// requires on that line (a space after `solid`).
fn ascii_solids(text: &str) -> Vec<String> {
    let mut solids: Vec<String> = Vec::new();
    for line in text.lines() {
        let trimmed = line.trim_start();
        if let Some(name) = trimmed.strip_prefix("solid") {
            solids.push(format!("solid {}\n", name.trim()));
        } else if let Some(solid) = solids.last_mut() {
            solid.push_str(line);
            solid.push('\n');
        }
    }
    solids
}

#[cfg(test)]
mod tests {
    use super::super::load_mesh;
    use super::*;

    /// A unit right tetrahedron, outward counter-clockwise facets.
    const TETRA: [[[f32; 3]; 3]; 4] = [
        [[0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]],
        [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]],
        [[0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]],
        [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
    ];

    fn binary_stl(header: &[u8; 80]) -> Vec<u8> {
        let mut b = header.to_vec();
        b.extend((TETRA.len() as u32).to_le_bytes());
        for facet in TETRA {
            b.extend([0f32; 3].iter().chain(facet.iter().flatten()).flat_map(|v| v.to_le_bytes()));
            b.extend([0, 0]);
        }
        b
    }

    fn ascii_facets(facets: &[[[f32; 3]; 3]]) -> String {
        let vertex = |v: &[f32; 3]| format!("      vertex {} {} {}\n", v[0], v[1], v[2]);
        facets
            .iter()
            .map(|f| {
                let v: String = f.iter().map(vertex).collect();
                format!("  facet normal 0 0 0\n    outer loop\n{v}    endloop\n  endfacet\n")
            })
            .collect()
    }

    fn load(name: &str, bytes: &[u8]) -> Result<TriMesh, MeshError> {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(name);
        std::fs::write(&path, bytes).unwrap();
        load_mesh(&path)
    }

    fn assert_tetra(m: &TriMesh) {
        assert_eq!((m.positions.len(), m.triangles.len(), m.materials.len()), (4, 4, 1), "shared vertices merged");
        let got: Vec<[Vec3; 3]> = m.triangles.iter().map(|t| t.map(|i| m.positions[i as usize])).collect();
        let expect: Vec<[Vec3; 3]> = TETRA.iter().map(|f| f.map(Vec3::from_array)).collect();
        assert_eq!(got, expect);
        assert_eq!(m.slots, vec![0; 4]);
    }

    #[test]
    fn binary_stl_even_with_a_solid_header() {
        assert_tetra(&load("t.stl", &binary_stl(&[b'x'; 80])).unwrap());
        let mut header = [b' '; 80];
        header[..12].copy_from_slice(b"solid part 1");
        assert_tetra(&load("T.STL", &binary_stl(&header)).unwrap());
    }

    #[test]
    fn ascii_stl_named_unnamed_and_with_two_solids() {
        let one = format!("solid tetra\n{}endsolid tetra\n", ascii_facets(&TETRA));
        assert_tetra(&load("t.stl", one.as_bytes()).unwrap());
        let two = format!(
            "solid\r\n{}endsolid\r\nsolid b\n{}endsolid b\n",
            ascii_facets(&TETRA[..2]).replace('\n', "\r\n"),
            ascii_facets(&TETRA[2..])
        );
        let m = load("t.stl", two.as_bytes()).unwrap();
        assert_eq!(m.triangles.len(), 4);
    }

    #[test]
    fn truncated_and_garbled_stl_are_malformed_naming_the_file() {
        let mut cut = binary_stl(&[0; 80]);
        cut.truncate(cut.len() - 7);
        let e = load("cut.stl", &cut).unwrap_err().to_string();
        assert!(e.contains("cut.stl") && e.contains("4 facets needs 284 bytes, the file has 277"), "{e}");
        let e = load("short.stl", b"12 bytes....").unwrap_err().to_string();
        assert!(e.contains("short.stl") && e.contains("too short"), "{e}");
        let bad = format!("solid t\n{}endsolid t\n", ascii_facets(&TETRA)).replace("vertex 1 0 0", "vertex 1 zero 0");
        let e = load("bad.stl", bad.as_bytes()).unwrap_err();
        assert!(matches!(e, MeshError::Malformed { .. }) && e.to_string().contains("bad.stl"), "{e}");
    }
}
