//! PLY vertex positions with ply-rs-bw (ascii and binary), as BOP's `models_eval/obj_*.ply` and
//! MOPED's `pointcloud_eval.ply`: the `x y z` properties of element `vertex`; other elements are skipped.

use std::io::BufReader;
use std::path::Path;

use glam::DVec3;
use ply_rs_bw::parser::{Parser, Reader};
use ply_rs_bw::ply::{DefaultElement, Property};

use super::ReaderError;

/// The vertex positions of a PLY file times `scale` (1e-3 for millimetre models).
pub(crate) fn read_points(path: &Path, scale: f64) -> Result<Vec<DVec3>, ReaderError> {
    let file = std::fs::File::open(path).map_err(|e| ReaderError::io(path, e))?;
    let file_bytes = file.metadata().map_err(|e| ReaderError::io(path, e))?.len();
    let mut reader = Reader::new(BufReader::new(file));
    let parser = Parser::<DefaultElement>::new();
    let header = parser.read_header(&mut reader).map_err(|e| ReaderError::field(path, "header", e.to_string()))?;
    for (name, def) in &header.elements {
        // ply-rs-bw reads an element without properties from no bytes, `count` times: a count above
        // the file's size (each element takes a byte at least) grew memory without bound.
        if def.count as u64 > file_bytes {
            let reason = format!("{} elements cannot fit in a file of {file_bytes} bytes", def.count);
            return Err(ReaderError::field(path, format!("element {name}"), reason));
        }
        let elements = parser
            .read_payload_for_element(&mut reader, def, &header)
            .map_err(|e| ReaderError::field(path, format!("element {name}"), e.to_string()))?;
        if name == "vertex" {
            return positions(path, &elements, scale);
        }
    }
    Err(ReaderError::field(path, "element vertex", "missing"))
}

/// `scale · (x, y, z)` of every vertex; errors name the vertex and the property.
fn positions(path: &Path, vertices: &[DefaultElement], scale: f64) -> Result<Vec<DVec3>, ReaderError> {
    if vertices.is_empty() {
        return Err(ReaderError::field(path, "element vertex", "no vertices"));
    }
    let coordinate = |i: usize, v: &DefaultElement, name: &str| {
        let value = v.get(name).and_then(scalar);
        value.filter(|x| x.is_finite()).ok_or_else(|| {
            ReaderError::field(path, format!("vertex {i}: property {name}"), "missing, not a scalar or not finite")
        })
    };
    vertices
        .iter()
        .enumerate()
        .map(|(i, v)| {
            let p = DVec3::new(coordinate(i, v, "x")?, coordinate(i, v, "y")?, coordinate(i, v, "z")?);
            Ok(p * scale)
        })
        .collect()
}

/// A scalar property as f64 (doubles kept exact, unlike `to_f32_lossy`).
fn scalar(p: &Property) -> Option<f64> {
    match *p {
        Property::Double(v) => Some(v),
        Property::Int(v) => Some(f64::from(v)),
        Property::UInt(v) => Some(f64::from(v)),
        ref other => other.to_f32_lossy().map(f64::from),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_element_without_properties_cannot_claim_more_elements_than_the_file_has_bytes() {
        // ply-rs-bw reads such an element from no bytes, `count` times: memory grew without bound.
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("obj_000001.ply");
        let ply = |count: u64| {
            let header = format!(
                "ply\nformat binary_little_endian 1.0\nelement junk {count}\nelement vertex 1\n\
                 property float x\nproperty float y\nproperty float z\nend_header\n"
            );
            [header.as_bytes(), &[0; 12]].concat()
        };
        std::fs::write(&path, ply(3)).unwrap();
        assert_eq!(read_points(&path, 1.0).unwrap(), vec![DVec3::ZERO]);
        std::fs::write(&path, ply(4_000_000)).unwrap();
        let e = read_points(&path, 1.0).unwrap_err().to_string();
        assert!(e.contains("obj_000001.ply: field `element junk`: 4000000 elements cannot fit"), "{e}");
    }
}
