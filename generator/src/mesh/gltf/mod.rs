//! glTF 2.0 / GLB loading with the `gltf` crate: every triangle primitive (list, strip or fan) of
//! every node of the default scene with node transforms applied, TEXCOORD_0, and the base colour factor and texture.
//! Files that require an extension (Draco, meshopt, KTX2, …) are rejected, naming it, and so are
//! byte ranges outside their buffers, attributes of types glTF does not allow ([`check`]) and
//! indices past the vertices.

mod check;
#[cfg(test)]
mod fixtures;

use std::cell::RefCell;
use std::collections::HashMap;
use std::path::Path;
use std::sync::Arc;

use ::gltf::buffer::Data as BufferData;
use ::gltf::image::{Data as ImageData, Format};
use ::gltf::mesh::Mode;
use ::gltf::{Document, Gltf, Node, Primitive};
use glam::{Mat3, Mat4, Vec2, Vec3};
use image::RgbImage;

use super::{MeshError, SourceMaterial, TriMesh, check_indices};

/// Deepest node hierarchy followed (bounds the recursion; cycles are nodes reached twice).
const MAX_DEPTH: usize = 256;

/// What a node visit needs besides the node.
struct Ctx<'a> {
    path: &'a Path,
    buffers: &'a [BufferData],
    /// Slot of primitives without a material (one past the file's materials).
    default_slot: u32,
    /// The nodes visited so far, by index: a node reached twice is malformed (glTF 2.0 §3.5.3: a node
    /// has at most one parent), or a graph listing one child twice per level costs 2^depth visits.
    visited: RefCell<Vec<bool>>,
}

/// Loads a .gltf or .glb file. Not validated: [`super::load_mesh`] validates.
pub fn load_gltf(path: &Path) -> Result<TriMesh, MeshError> {
    let malformed = |reason: String| MeshError::Malformed { path: path.to_owned(), reason };
    let bytes = std::fs::read(path).map_err(|source| MeshError::Io { path: path.to_owned(), source })?;
    check::check_glb_header(&bytes).map_err(malformed)?;
    let Gltf { document, blob } = Gltf::from_slice_without_validation(&bytes).map_err(|e| malformed(e.to_string()))?;
    let required: Vec<&str> = document.extensions_required().collect();
    if !required.is_empty() {
        return Err(malformed(format!("requires unsupported extension(s) {}", required.join(", "))));
    }
    let json = document.into_json();
    check::check_attribute_indices(&json).map_err(malformed)?;
    let document = Document::from_json(json).map_err(|e| malformed(e.to_string()))?;
    let buffers = ::gltf::import_buffers(&document, path.parent(), blob).map_err(|e| malformed(e.to_string()))?;
    check::check_ranges(&document, &buffers).map_err(malformed)?;
    let images = check::check_images(&document)
        .and_then(|()| ::gltf::import_images(&document, path.parent(), &buffers).map_err(|e| e.to_string()));
    let images = images.unwrap_or_else(|e| {
        tracing::warn!("{}: images not loaded ({e}); materials left untextured", path.display());
        Vec::new()
    });
    let scene = document.default_scene().or_else(|| document.scenes().next());
    let scene = scene.ok_or_else(|| malformed("no scene".into()))?;
    let mut materials = materials(&document, &images, path);
    let visited = RefCell::new(vec![false; document.nodes().len()]);
    let ctx = Ctx { path, buffers: &buffers, default_slot: materials.len() as u32, visited };
    let mut mesh = TriMesh::default();
    for node in scene.nodes() {
        visit(&ctx, node, Mat4::IDENTITY, 0, &mut mesh).map_err(malformed)?;
    }
    if mesh.slots.contains(&ctx.default_slot) {
        materials.push(SourceMaterial { name: "default".into(), ..Default::default() });
    }
    mesh.materials = materials;
    Ok(mesh)
}

/// Appends the primitives of `node` and its children, under `parent` (world from parent).
fn visit(ctx: &Ctx, node: Node, parent: Mat4, depth: usize, out: &mut TriMesh) -> Result<(), String> {
    if depth > MAX_DEPTH {
        return Err(format!("node hierarchy deeper than {MAX_DEPTH} (cyclic?) at node {}", node.index()));
    }
    if std::mem::replace(&mut ctx.visited.borrow_mut()[node.index()], true) {
        return Err(format!("node {} is reached twice (a glTF node has at most one parent)", node.index()));
    }
    let world_from_node = parent * Mat4::from_cols_array_2d(&node.transform().matrix());
    for primitive in node.mesh().iter().flat_map(|m| m.primitives()) {
        if !matches!(primitive.mode(), Mode::Triangles | Mode::TriangleStrip | Mode::TriangleFan) {
            tracing::warn!(
                "{}: skipping {:?} primitive of node {}",
                ctx.path.display(),
                primitive.mode(),
                node.index()
            );
            continue;
        }
        let slot = primitive.material().index().map_or(ctx.default_slot, |i| i as u32);
        let mesh = check::check_primitive(&primitive)
            .and_then(|()| primitive_mesh(&primitive, ctx.buffers, world_from_node, slot))
            .map_err(|e| format!("node {} primitive {}: {e}", node.index(), primitive.index()))?;
        out.append(mesh);
    }
    node.children().try_for_each(|child| visit(ctx, child, world_from_node, depth + 1, out))
}

/// One triangle primitive in world space (normals by the inverse transpose; winding kept
/// front-facing under mirroring transforms); an index past the positions is an error.
fn primitive_mesh(p: &Primitive, buffers: &[BufferData], world: Mat4, slot: u32) -> Result<TriMesh, String> {
    let reader = p.reader(|b| buffers.get(b.index()).map(|d| d.0.as_slice()));
    let positions = reader.read_positions().ok_or("POSITION not readable")?;
    let positions: Vec<Vec3> = positions.map(|v| world.transform_point3(Vec3::from(v))).collect();
    let normal_from_object = Mat3::from_mat4(world).inverse().transpose();
    let normals = reader
        .read_normals()
        .map_or_else(Vec::new, |it| it.map(|n| (normal_from_object * Vec3::from(n)).normalize_or_zero()).collect());
    // glTF's v runs top-down; the mesh type (and Texture::sample) use OBJ's bottom-up v.
    let uvs =
        reader.read_tex_coords(0).map_or_else(Vec::new, |t| t.into_f32().map(|[u, v]| Vec2::new(u, 1.0 - v)).collect());
    let indices: Vec<u32> = match reader.read_indices() {
        Some(i) => i.into_u32().collect(),
        None => (0..positions.len() as u32).collect(),
    };
    check_indices(&indices, positions.len())?;
    let mirrored = world.determinant() < 0.0;
    let triangles: Vec<[u32; 3]> = assemble(p.mode(), &indices)
        .into_iter()
        .map(|[a, b, c]| if mirrored { [a, c, b] } else { [a, b, c] })
        .collect();
    Ok(TriMesh { positions, normals, uvs, slots: vec![slot; triangles.len()], triangles, materials: Vec::new() })
}

/// The triangles that `indices` describe under a triangle `mode` (glTF 2.0 §3.7.2.1): a list by
/// threes, a strip as p_i = {v_i, v_{i+(1+i%2)}, v_{i+(2-i%2)}}, a fan as p_i = {v_{i+1}, v_{i+2}, v_0}.
fn assemble(mode: Mode, v: &[u32]) -> Vec<[u32; 3]> {
    let n = v.len().saturating_sub(2);
    match mode {
        Mode::TriangleStrip => (0..n).map(|i| [v[i], v[i + 1 + i % 2], v[i + 2 - i % 2]]).collect(),
        Mode::TriangleFan => (0..n).map(|i| [v[i + 1], v[i + 2], v[0]]).collect(),
        _ => v.chunks_exact(3).map(|t| [t[0], t[1], t[2]]).collect(),
    }
}

/// The file's materials: name, linear base colour factor and decoded base colour texture.
fn materials(document: &Document, images: &[ImageData], path: &Path) -> Vec<SourceMaterial> {
    let mut cache: HashMap<usize, Option<Arc<RgbImage>>> = HashMap::new();
    document
        .materials()
        .map(|m| {
            let pbr = m.pbr_metallic_roughness();
            let [r, g, b, _] = pbr.base_color_factor();
            let texture = pbr.base_color_texture().and_then(|info| {
                let index = info.texture().source().index();
                cache.entry(index).or_insert_with(|| texture(images.get(index), index, path)).clone()
            });
            let name = m.name().map_or_else(|| format!("material{}", m.index().unwrap_or(0)), str::to_owned);
            SourceMaterial { name, base_color: Some([r, g, b]), texture }
        })
        .collect()
}

/// Image `index` converted to RGB; warns (naming the file) when absent or inconsistent.
fn texture(image: Option<&ImageData>, index: usize, path: &Path) -> Option<Arc<RgbImage>> {
    let rgb = image.and_then(to_rgb);
    if rgb.is_none() {
        tracing::warn!("{}: image {index} missing or not decodable; material left untextured", path.display());
    }
    rgb.map(Arc::new)
}

/// Converts a decoded glTF image (8/16-bit integer or 32-bit float channels) to 8-bit RGB; grey
/// (1–2 channel) images are replicated to RGB and alpha is dropped.
fn to_rgb(img: &ImageData) -> Option<RgbImage> {
    let (channels, width) = match img.format {
        Format::R8 => (1, 1),
        Format::R8G8 => (2, 1),
        Format::R8G8B8 => (3, 1),
        Format::R8G8B8A8 => (4, 1),
        Format::R16 => (1, 2),
        Format::R16G16 => (2, 2),
        Format::R16G16B16 => (3, 2),
        Format::R16G16B16A16 => (4, 2),
        Format::R32G32B32FLOAT => (3, 4),
        Format::R32G32B32A32FLOAT => (4, 4),
    };
    let to_u8 = |c: &[u8]| match *c {
        [v] => v,
        [a, b] => (u16::from_ne_bytes([a, b]) >> 8) as u8,
        [a, b, c, d] => (f32::from_ne_bytes([a, b, c, d]).clamp(0.0, 1.0) * 255.0).round() as u8,
        _ => 0,
    };
    let rgb = img
        .pixels
        .chunks_exact(channels * width)
        .flat_map(|px| {
            let ch = |i: usize| to_u8(px.get(i * width..(i + 1) * width).unwrap_or_default());
            if channels < 3 { [ch(0); 3] } else { [ch(0), ch(1), ch(2)] }
        })
        .collect();
    RgbImage::from_raw(img.width, img.height, rgb)
}

#[cfg(test)]
mod tests {
    use super::super::load_mesh;
    use super::fixtures::{f32_bytes, positions_accessor, primitive_glb};
    use super::*;

    /// Positions (0,0,0), (1,0,0), (0,1,0) then three +Z normals, as little-endian f32.
    const BUFFER: &str = "AAAAAAAAAAAAAAAAAACAPwAAAAAAAAAAAAAAAAAAgD8AAAAAAAAAAAAAAAAAAIA/\
        AAAAAAAAAAAAAIA/AAAAAAAAAAAAAIA/";

    /// A parent node translated by (1,2,3) holding a child rotated +90° about X with the triangle,
    /// plus a LINES primitive that must be skipped.
    fn triangle_gltf(extra: &str) -> String {
        format!(
            r#"{{"asset":{{"version":"2.0"}},{extra}"scene":0,"scenes":[{{"nodes":[0]}}],
            "nodes":[{{"translation":[1,2,3],"children":[1]}},
                     {{"rotation":[0.70710678,0,0,0.70710678],"mesh":0}}],
            "meshes":[{{"primitives":[{{"attributes":{{"POSITION":0,"NORMAL":1}},"material":0}},
                                      {{"attributes":{{"POSITION":0}},"mode":1}}]}}],
            "materials":[{{"name":"paint","pbrMetallicRoughness":{{"baseColorFactor":[0.5,0.25,1,1]}}}}],
            "accessors":[
              {{"bufferView":0,"componentType":5126,"count":3,"type":"VEC3","min":[0,0,0],"max":[1,1,0]}},
              {{"bufferView":0,"byteOffset":36,"componentType":5126,"count":3,"type":"VEC3"}}],
            "bufferViews":[{{"buffer":0,"byteLength":72}}],
            "buffers":[{{"byteLength":72,"uri":"data:application/octet-stream;base64,{BUFFER}"}}]}}"#
        )
    }

    fn write(dir: &Path, text: &str) -> std::path::PathBuf {
        let path = dir.join("tri.gltf");
        std::fs::write(&path, text).unwrap();
        path
    }

    #[test]
    fn node_transforms_apply_to_positions_and_normals() {
        let dir = tempfile::tempdir().unwrap();
        let m = load_mesh(&write(dir.path(), &triangle_gltf(""))).unwrap();
        assert_eq!(m.triangles, vec![[0, 1, 2]]);
        let expect = [Vec3::new(1.0, 2.0, 3.0), Vec3::new(2.0, 2.0, 3.0), Vec3::new(1.0, 2.0, 4.0)];
        for (p, e) in m.positions.iter().zip(expect) {
            assert!(p.distance(e) < 1e-6, "{p} vs {e}");
        }
        assert!(m.normals.iter().all(|n| n.distance(Vec3::NEG_Y) < 1e-6), "{:?}", m.normals);
        assert!(m.uvs.is_empty());
        assert_eq!(m.materials.len(), 1);
        assert_eq!((m.materials[0].name.as_str(), m.materials[0].base_color), ("paint", Some([0.5, 0.25, 1.0])));
        assert_eq!(m.slots, vec![0]);
    }

    #[test]
    fn required_extension_is_malformed_naming_it() {
        let dir = tempfile::tempdir().unwrap();
        let ext =
            r#""extensionsUsed":["KHR_draco_mesh_compression"],"extensionsRequired":["KHR_draco_mesh_compression"],"#;
        let e = load_mesh(&write(dir.path(), &triangle_gltf(ext))).unwrap_err();
        assert!(matches!(e, MeshError::Malformed { .. }), "{e}");
        assert!(e.to_string().contains("tri.gltf") && e.to_string().contains("KHR_draco_mesh_compression"), "{e}");
    }

    #[test]
    fn strips_and_fans_are_the_spec_triangles_with_one_winding() {
        let dir = tempfile::tempdir().unwrap();
        let v = [Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::new(1.0, 1.0, 0.0)];
        let mut bin = f32_bytes(&v.map(|p| p.to_array()).concat());
        bin.extend([0u16, 1, 3, 2].iter().flat_map(|i| i.to_le_bytes()));
        let indices = r#"{"bufferView":0,"byteOffset":48,"componentType":5123,"count":4,"type":"SCALAR"}"#;
        let accessors = format!("{},{indices}", positions_accessor(0, 4, [1.0, 1.0, 0.0]));
        let cases = [
            (r#""mode":5"#, [[v[0], v[1], v[2]], [v[1], v[3], v[2]]]),
            (r#""mode":6,"indices":1"#, [[v[1], v[3], v[0]], [v[3], v[2], v[0]]]),
        ];
        for (mode, expect) in cases {
            let glb = primitive_glb(&format!(r#""attributes":{{"POSITION":0}},{mode}"#), &accessors, &bin);
            let m = load_mesh(&fixtures::write(dir.path(), "quad.glb", &glb)).unwrap();
            let got: Vec<[Vec3; 3]> = m.triangles.iter().map(|t| t.map(|i| m.positions[i as usize])).collect();
            assert_eq!(got, expect, "{mode}");
        }
    }

    #[test]
    fn index_past_the_positions_is_malformed() {
        let dir = tempfile::tempdir().unwrap();
        let mut bin = f32_bytes(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
        bin.extend([0u16, 1, 7, 0].iter().flat_map(|i| i.to_le_bytes()));
        let indices = r#"{"bufferView":0,"byteOffset":36,"componentType":5123,"count":3,"type":"SCALAR"}"#;
        let accessors = format!("{},{indices}", positions_accessor(0, 3, [1.0, 1.0, 0.0]));
        let glb = primitive_glb(r#""attributes":{"POSITION":0},"indices":1"#, &accessors, &bin);
        let e = load_mesh(&fixtures::write(dir.path(), "bad.glb", &glb)).unwrap_err();
        let msg = e.to_string();
        assert!(matches!(e, MeshError::Malformed { .. }) && msg.contains("bad.glb"), "{msg}");
        assert!(msg.contains("node 0 primitive 0: vertex index 7 out of range (3 vertices)"), "{msg}");
    }

    #[test]
    fn garbage_is_malformed() {
        let dir = tempfile::tempdir().unwrap();
        let e = load_mesh(&write(dir.path(), "{\"asset\":")).unwrap_err();
        assert!(matches!(e, MeshError::Malformed { .. }) && e.to_string().contains("tri.gltf"), "{e}");
    }

    #[test]
    fn grey_and_16_bit_images_convert_to_rgb() {
        let grey = ImageData { pixels: vec![7, 200, 9, 100], format: Format::R8G8, width: 2, height: 1 };
        assert_eq!(to_rgb(&grey).unwrap().into_raw(), vec![7, 7, 7, 9, 9, 9]);
        let px: Vec<u8> = [0xffffu16, 0x8000, 0x0100].iter().flat_map(|v| v.to_ne_bytes()).collect();
        let deep = ImageData { pixels: px, format: Format::R16G16B16, width: 1, height: 1 };
        assert_eq!(to_rgb(&deep).unwrap().into_raw(), vec![255, 128, 1]);
        let short = ImageData { pixels: vec![1, 2, 3], format: Format::R8G8B8, width: 2, height: 1 };
        assert!(to_rgb(&short).is_none());
    }

    #[test]
    fn shared_duck_glb_is_textured() {
        let path = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared/data/meshes/duck.glb"));
        if !path.exists() {
            eprintln!("skipping: {} absent", path.display());
            return;
        }
        let m = load_mesh(path).unwrap();
        assert_eq!(m.triangles.len(), 4212);
        assert_eq!(m.uvs.len(), m.positions.len());
        let tex = m.materials[0].texture.as_ref().expect("duck.glb base colour texture");
        assert!(tex.width() > 0 && tex.height() > 0);
        assert!((m.materials[0].base_color.unwrap()[0] - 0.6392157).abs() < 1e-6);
    }
}
