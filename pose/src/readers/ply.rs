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
    let mut reader = Reader::new(BufReader::new(file));
    let parser = Parser::<DefaultElement>::new();
    let header = parser.read_header(&mut reader).map_err(|e| ReaderError::field(path, "header", e.to_string()))?;
    for (name, def) in &header.elements {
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
