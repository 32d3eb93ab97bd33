//! What the `gltf` crate's import and reader assume of a file, checked before they run: each
//! bufferView inside its buffer, each accessor (and sparse part) inside its bufferView, with a
//! count of at least 1 (glTF 2.0 §5.1), and the attributes this loader reads of the types the
//! spec allows (§3.7.2.1). Unchecked, a short BIN chunk panics in the crate's image import (it
//! slices a bufferView without a bound check), a zero count overflows `count - 1`, and a float
//! index accessor reaches an `unreachable!`.

use ::gltf::accessor::{Accessor, DataType, Dimensions};
use ::gltf::buffer::{Data, View};
use ::gltf::mesh::Semantic;
use ::gltf::{Document, Primitive};

/// Every bufferView and accessor of `document` lies inside the bytes of `buffers`; the error names
/// the first that does not.
pub(super) fn check_ranges(document: &Document, buffers: &[Data]) -> Result<(), String> {
    for view in document.views() {
        let (b, len) = (view.buffer().index(), buffers.get(view.buffer().index()).map_or(0, |d| d.len()));
        if view.offset().checked_add(view.length()).is_none_or(|end| end > len) {
            return Err(format!(
                "bufferView {} (bytes {}..{}+{}) overruns buffer {b}, which holds {len} bytes",
                view.index(),
                view.offset(),
                view.offset(),
                view.length()
            ));
        }
    }
    document.accessors().try_for_each(|a| check_accessor(&a))
}

/// One accessor's dense and sparse parts fit their bufferViews.
fn check_accessor(a: &Accessor) -> Result<(), String> {
    let name = format!("accessor {}", a.index());
    if let Some(view) = a.view() {
        let stride = view.stride().unwrap_or(a.size());
        within(&name, &view, a.offset(), stride, a.count(), a.size())?;
    } else if a.count() == 0 {
        return Err(format!("{name}: count 0 (must be at least 1)"));
    }
    if let Some(sparse) = a.sparse() {
        let (indices, values) = (sparse.indices(), sparse.values());
        let index_size = indices.index_type().size();
        let index_stride = indices.view().stride().unwrap_or(index_size);
        let what = format!("{name} sparse indices");
        within(&what, &indices.view(), indices.offset(), index_stride, sparse.count(), index_size)?;
        let value_stride = values.view().stride().unwrap_or(a.size());
        let what = format!("{name} sparse values");
        within(&what, &values.view(), values.offset(), value_stride, sparse.count(), a.size())?;
    }
    Ok(())
}

/// `count` (at least 1) elements of `size` bytes, `stride` apart (at least `size`) from byte
/// `offset`, end inside `view`.
fn within(what: &str, view: &View, offset: usize, stride: usize, count: usize, size: usize) -> Result<(), String> {
    if count == 0 {
        return Err(format!("{what}: count 0 (must be at least 1)"));
    }
    if stride < size {
        return Err(format!("{what}: byteStride {stride} below the element size {size}"));
    }
    let end = stride.checked_mul(count - 1).and_then(|s| s.checked_add(size)).and_then(|s| s.checked_add(offset));
    match end {
        Some(end) if end <= view.length() => Ok(()),
        _ => Err(format!(
            "{what}: {count} elements of {size} bytes from byte {offset} (stride {stride}) overrun bufferView {}, \
             which holds {} bytes",
            view.index(),
            view.length()
        )),
    }
}

/// The attributes and indices of `p` that the loader reads have the types glTF allows for them.
pub(super) fn check_primitive(p: &Primitive) -> Result<(), String> {
    use DataType::{F32, U8, U16, U32};
    for (semantic, accessor) in p.attributes() {
        let ok = match semantic {
            Semantic::Positions | Semantic::Normals => is(&accessor, Dimensions::Vec3, &[F32]),
            Semantic::TexCoords(0) => is(&accessor, Dimensions::Vec2, &[F32, U8, U16]),
            _ => continue,
        };
        if !ok {
            return Err(type_error(&semantic.to_string(), &accessor));
        }
    }
    match p.indices() {
        Some(a) if !is(&a, Dimensions::Scalar, &[U8, U16, U32]) => Err(type_error("indices", &a)),
        _ => Ok(()),
    }
}

fn is(a: &Accessor, dims: Dimensions, types: &[DataType]) -> bool {
    a.dimensions() == dims && types.contains(&a.data_type())
}

fn type_error(what: &str, a: &Accessor) -> String {
    format!(
        "{what} accessor {} is {:?} {:?}, a type glTF does not allow there",
        a.index(),
        a.dimensions(),
        a.data_type()
    )
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use super::super::super::{MeshError, load_mesh};
    use super::super::fixtures::{f32_bytes, glb, write};

    /// Positions (0,0,0), (1,0,0), (0,1,0) as little-endian f32 (36 bytes), then 4 spare bytes.
    fn triangle_bytes() -> Vec<u8> {
        f32_bytes(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0])
    }

    /// One textured triangle: accessor 0 (positions) on bufferView 0 = bytes 0..36, the texture's
    /// PNG in bufferView 1 = bytes 36..100, buffer 0 described by `buffer`; `primitive` is the
    /// primitive's JSON before its material, `accessors` follows accessor 0.
    fn document(buffer: &str, primitive: &str, accessors: &str) -> String {
        let primitive = if primitive.is_empty() { POSITIONS } else { primitive };
        format!(
            r#"{{"asset":{{"version":"2.0"}},"scene":0,"scenes":[{{"nodes":[0]}}],"nodes":[{{"mesh":0}}],
            "meshes":[{{"primitives":[{{{primitive}"material":0}}]}}],
            "materials":[{{"pbrMetallicRoughness":{{"baseColorTexture":{{"index":0}}}}}}],
            "textures":[{{"source":0}}],"images":[{{"bufferView":1,"mimeType":"image/png"}}],
            "accessors":[{{"bufferView":0,"componentType":5126,"count":3,"type":"VEC3","min":[0,0,0],"max":[1,1,0]}}{accessors}],
            "bufferViews":[{{"buffer":0,"byteLength":36}},{{"buffer":0,"byteOffset":36,"byteLength":64}}],
            "buffers":[{buffer}]}}"#
        )
    }

    const POSITIONS: &str = r#""attributes":{"POSITION":0},"#;

    fn malformed(path: &Path, expect: &str) {
        let e = load_mesh(path).unwrap_err();
        let msg = e.to_string();
        assert!(matches!(e, MeshError::Malformed { .. }), "{msg}");
        assert!(msg.contains(&path.display().to_string()) && msg.contains(expect), "{msg}");
    }

    #[test]
    fn glb_whose_bin_chunk_is_shorter_than_a_buffer_view_is_malformed() {
        // The buffer's byteLength is edited to the short chunk: the gltf crate's own length check
        // passes, and its image import sliced bufferView 1 out of range (a panic).
        let dir = tempfile::tempdir().unwrap();
        let path = write(dir.path(), "short.glb", &glb(&document(r#"{"byteLength":40}"#, "", ""), &triangle_bytes()));
        malformed(&path, "bufferView 1 (bytes 36..36+64) overruns buffer 0, which holds 40 bytes");
    }

    #[test]
    fn gltf_whose_external_bin_is_shorter_than_its_buffer_views_is_malformed() {
        let dir = tempfile::tempdir().unwrap();
        write(dir.path(), "short.bin", &triangle_bytes());
        let text = document(r#"{"byteLength":40,"uri":"short.bin"}"#, "", "");
        malformed(&write(dir.path(), "short.gltf", text.as_bytes()), "bufferView 1");
    }

    #[test]
    fn accessors_outside_their_view_with_zero_count_or_bad_types_are_malformed() {
        let dir = tempfile::tempdir().unwrap();
        let mut bin = triangle_bytes();
        bin.resize(100, 0);
        let buffer = r#"{"byteLength":100}"#;
        let cases = [
            // 4 positions need 48 bytes of the 36-byte bufferView 0.
            (
                r#""attributes":{"POSITION":0},"indices":1,"#,
                r#",{"bufferView":0,"componentType":5126,"count":4,"type":"VEC3"}"#,
                "overrun",
            ),
            // A zero count overflowed the reader's `count - 1`.
            (
                r#""attributes":{"POSITION":0},"indices":1,"#,
                r#",{"bufferView":0,"componentType":5125,"count":0,"type":"SCALAR"}"#,
                "count 0",
            ),
            // Float indices reached the reader's `unreachable!`.
            (
                r#""attributes":{"POSITION":0},"indices":1,"#,
                r#",{"bufferView":0,"componentType":5126,"count":3,"type":"SCALAR"}"#,
                "indices accessor 1",
            ),
            (
                r#""attributes":{"POSITION":0,"NORMAL":1},"#,
                r#",{"bufferView":0,"componentType":5126,"count":4,"type":"VEC2"}"#,
                "NORMAL accessor 1",
            ),
        ];
        for (i, (primitive, accessor, expect)) in cases.into_iter().enumerate() {
            let path = write(dir.path(), &format!("case{i}.glb"), &glb(&document(buffer, primitive, accessor), &bin));
            malformed(&path, expect);
        }
    }
}
