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

/// A GLB's length field covers its 12-byte header (the gltf crate subtracts the header unchecked).
pub(super) fn check_glb_header(bytes: &[u8]) -> Result<(), String> {
    let length = bytes.get(8..12).and_then(|l| <[u8; 4]>::try_from(l).ok()).map(u32::from_le_bytes);
    match length {
        Some(n) if bytes.starts_with(b"glTF") && n < 12 => Err(format!("GLB length {n} is shorter than its header")),
        _ => Ok(()),
    }
}

/// Every primitive attribute names an existing accessor (gltf-json's validation indexes the
/// POSITION accessor before it checks the index).
pub(super) fn check_attribute_indices(root: &::gltf::json::Root) -> Result<(), String> {
    for (m, mesh) in root.meshes.iter().enumerate() {
        for (p, primitive) in mesh.primitives.iter().enumerate() {
            if let Some(a) = primitive.attributes.values().find(|a| a.value() >= root.accessors.len()) {
                return Err(format!("mesh {m} primitive {p}: attribute accessor {} does not exist", a.value()));
            }
        }
    }
    Ok(())
}

/// Each image has a `mimeType` when it has a bufferView and a `uri` when it has none (glTF 2.0
/// §5.18; the gltf crate unwraps both).
pub(super) fn check_images(document: &Document) -> Result<(), String> {
    let lacking =
        |i: &::gltf::json::Image| if i.buffer_view.is_some() { i.mime_type.is_none() } else { i.uri.is_none() };
    match document.as_json().images.iter().position(lacking) {
        Some(i) => Err(format!("image {i} has a bufferView but no mimeType, or neither a bufferView nor a uri")),
        None => Ok(()),
    }
}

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

    #[test]
    fn headers_and_references_that_panicked_the_gltf_crate_are_malformed_or_untextured() {
        let dir = tempfile::tempdir().unwrap();
        let mut bin = triangle_bytes();
        bin.resize(100, 0);
        let buffer = r#"{"byteLength":100}"#;
        // A GLB length below its 12-byte header (the gltf crate subtracted the header unchecked).
        let mut short = glb(&document(buffer, "", ""), &bin);
        short[8..12].copy_from_slice(&4u32.to_le_bytes());
        malformed(&write(dir.path(), "short.glb", &short), "GLB length 4 is shorter than its header");
        // A POSITION accessor that does not exist (gltf-json's validation indexed it).
        let missing = glb(&document(buffer, r#""attributes":{"POSITION":9},"#, ""), &bin);
        malformed(&write(dir.path(), "missing.glb", &missing), "primitive 0: attribute accessor 9 does not exist");
        // An image with a bufferView but no mimeType, or with neither bufferView nor uri (the gltf
        // crate unwrapped both): the mesh loads untextured.
        let image = r#""images":[{"bufferView":1,"mimeType":"image/png"}]"#;
        for (name, images) in [("nomime.glb", r#""images":[{"bufferView":1}]"#), ("nosource.glb", r#""images":[{}]"#)] {
            let json = document(buffer, "", "").replace(image, images);
            let m = load_mesh(&write(dir.path(), name, &glb(&json, &bin))).unwrap();
            assert!(m.materials.iter().all(|s| s.texture.is_none()) && m.triangles.len() == 1, "{name}");
        }
    }

    #[test]
    fn node_graphs_that_reach_a_node_twice_are_malformed() {
        // A node listing its child twice per level cost 2^depth visits of the child's mesh (glTF 2.0
        // §3.5.3: a node has one parent at most); a cycle was cut only by the depth limit.
        let dir = tempfile::tempdir().unwrap();
        let mut bin = triangle_bytes();
        bin.resize(100, 0);
        let json = document(r#"{"byteLength":100}"#, "", "");
        let cases = [
            ("twice.glb", r#""nodes":[{"children":[1,1]},{"mesh":0}]"#, "node 1 is reached twice"),
            ("cycle.glb", r#""nodes":[{"mesh":0,"children":[0]}]"#, "node 0 is reached twice"),
        ];
        for (name, nodes, expect) in cases {
            let text = json.replace(r#""nodes":[{"mesh":0}]"#, nodes);
            malformed(&write(dir.path(), name, &glb(&text, &bin)), expect);
        }
    }
}
