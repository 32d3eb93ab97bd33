//! Wavefront OBJ + MTL loading with tobj (ShapeNetCore.v2's `model_normalized.obj` format): one
//! material slot per MTL material, Kd colour, `map_Kd` texture resolved next to the MTL with a
//! case-insensitive fallback. A missing or malformed MTL, or a missing texture, only warns. Bytes
//! that are not UTF-8 (Latin-1 comments and names of older exporters) are decoded lossily: tobj
//! stops at the first such line, and they can only be in names and comments.

use std::cell::RefCell;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use glam::{Vec2, Vec3};
use image::RgbImage;

use super::{MeshError, SourceMaterial, TriMesh};

/// Loads an OBJ file and its MTL libraries. Not validated: [`super::load_mesh`] validates.
///
/// A bad number or an out-of-range face index is [`MeshError::Malformed`] with the line where tobj
/// stopped (for indices, the end of the object holding the face). A file cut inside its last face
/// line loads the prefix: tobj keeps the partial face, and a face of fewer than 3 vertices adds no
/// triangle.
pub fn load_obj(path: &Path) -> Result<TriMesh, MeshError> {
    let bytes = std::fs::read(path).map_err(|source| MeshError::Io { path: path.to_owned(), source })?;
    let obj_dir = path.parent().unwrap_or(Path::new("."));
    // The directory each loaded material came from, indexed like tobj's merged material list.
    let mtl_dirs: RefCell<Vec<PathBuf>> = RefCell::default();
    let options = tobj::LoadOptions { triangulate: true, single_index: true, ..Default::default() };
    let text = String::from_utf8_lossy(&bytes);
    if let Some(line) = overflowing_face(&text) {
        let reason = format!("line {line}: face texture or normal index out of range");
        return Err(MeshError::Malformed { path: path.to_owned(), reason });
    }
    let mut rest = text.as_bytes();
    let loaded = tobj::load_obj_buf(&mut rest, &options, |mtl| load_mtl(&obj_dir.join(mtl), &mtl_dirs));
    let (models, materials) = loaded.map_err(|e| MeshError::Malformed {
        path: path.to_owned(),
        reason: format!("{e} (detected at line {})", line_at(text.as_bytes(), text.len() - rest.len())),
    })?;
    // The loader closure never fails, so tobj's material result is always Ok.
    let materials = materials.unwrap_or_default();
    let mut textures = TextureCache::default();
    let mut slots: Vec<SourceMaterial> =
        materials.iter().zip(mtl_dirs.borrow().iter()).map(|(m, dir)| source_material(m, dir, &mut textures)).collect();
    let default_slot = slots.len();
    let mut mesh = TriMesh::default();
    for model in models {
        let slot = model.mesh.material_id.filter(|&i| i < default_slot).unwrap_or(default_slot);
        mesh.append(model_mesh(&model.mesh, slot as u32));
    }
    if mesh.slots.iter().any(|&s| s as usize == default_slot) {
        slots.push(SourceMaterial { name: "default".into(), ..Default::default() });
    }
    mesh.materials = slots;
    Ok(mesh)
}

/// tobj material loader: a missing or malformed MTL warns and yields no materials.
fn load_mtl(mtl: &Path, dirs: &RefCell<Vec<PathBuf>>) -> tobj::MTLLoadResult {
    let parsed = std::fs::read(mtl).map_err(|e| e.to_string()).and_then(|bytes| {
        let text = String::from_utf8_lossy(&bytes);
        short_colour(&text).map_or(Ok(()), |n| Err(format!("line {n}: a colour needs 3 values")))?;
        tobj::load_mtl_buf(&mut text.as_bytes()).map_err(|e| e.to_string())
    });
    match parsed {
        Ok((materials, names)) => {
            let dir = mtl.parent().unwrap_or(Path::new(".")).to_owned();
            dirs.borrow_mut().extend(std::iter::repeat_n(dir, materials.len()));
            Ok((materials, names))
        }
        Err(e) => {
            tracing::warn!("material library {}: {e}; using default materials", mtl.display());
            Ok(Default::default())
        }
    }
}

/// The line of the first face whose texture or normal index tobj multiplies past `usize` (it does
/// so unchecked: `f 1/-2147483649/1` panicked): a negative index past the `vt`/`vn` lines read so
/// far, or a positive one past the file's lines.
fn overflowing_face(text: &str) -> Option<usize> {
    let lines = text.lines().count();
    let mut counts = [0usize; 2];
    for (n, line) in text.lines().enumerate() {
        let mut words = line.split_whitespace();
        match words.next() {
            Some("vt") => counts[0] += 1,
            Some("vn") => counts[1] += 1,
            Some("f") => {
                let past = |(i, count): (&str, usize)| {
                    i.parse::<isize>().is_ok_and(|x| x.unsigned_abs() > if x < 0 { count } else { lines })
                };
                if words.any(|w| w.split('/').skip(1).zip(counts).any(past)) {
                    return Some(n + 1);
                }
            }
            _ => {}
        }
    }
    None
}

/// The line of the first `Ka`/`Kd`/`Ks`/`Ke` colour with fewer than 3 values (tobj unwraps 3).
fn short_colour(text: &str) -> Option<usize> {
    let short = |l: &str| {
        let mut words = l.split_whitespace();
        matches!(words.next(), Some("Ka" | "Kd" | "Ks" | "Ke")) && words.count() < 3
    };
    text.lines().position(short).map(|i| i + 1)
}

/// 1-based line number of the line that ends at byte `consumed` (the last line tobj read).
fn line_at(bytes: &[u8], consumed: usize) -> usize {
    let read = &bytes[..consumed];
    let newlines = read.iter().filter(|&&b| b == b'\n').count();
    if newlines > 0 && read.last() == Some(&b'\n') { newlines } else { newlines + 1 }
}

/// One tobj model as a TriMesh with every triangle in `slot` (materials left empty).
fn model_mesh(m: &tobj::Mesh, slot: u32) -> TriMesh {
    let triangles: Vec<[u32; 3]> = m.indices.chunks_exact(3).map(|t| [t[0], t[1], t[2]]).collect();
    TriMesh {
        positions: m.positions.chunks_exact(3).map(Vec3::from_slice).collect(),
        normals: m.normals.chunks_exact(3).map(Vec3::from_slice).collect(),
        uvs: m.texcoords.chunks_exact(2).map(Vec2::from_slice).collect(),
        slots: vec![slot; triangles.len()],
        triangles,
        materials: Vec::new(),
    }
}

/// Decoded textures by resolved path, so materials sharing a file share the image.
type TextureCache = HashMap<PathBuf, Option<Arc<RgbImage>>>;

/// A tobj material as a slot: name, Kd and the `map_Kd` texture relative to `mtl_dir`.
fn source_material(m: &tobj::Material, mtl_dir: &Path, cache: &mut TextureCache) -> SourceMaterial {
    let texture = m.diffuse_texture.as_deref().and_then(|name| {
        let file = mtl_dir.join(name.trim().replace('\\', "/"));
        cache.entry(file).or_insert_with_key(|file| load_texture(file)).clone()
    });
    SourceMaterial { name: m.name.clone(), base_color: m.diffuse, texture }
}

/// Decodes a texture to RGB, trying a case-insensitive match of the file name when the exact name
/// is absent (ShapeNet's names are oddly cased). Failure warns (naming the file) and gives `None`.
pub(super) fn load_texture(file: &Path) -> Option<Arc<RgbImage>> {
    let Some(found) = find_case_insensitive(file) else {
        tracing::warn!("texture {} not found; material left untextured", file.display());
        return None;
    };
    match image::open(&found) {
        Ok(img) => Some(Arc::new(img.to_rgb8())),
        Err(e) => {
            tracing::warn!("texture {}: {e}; material left untextured", found.display());
            None
        }
    }
}

/// `file` if it exists, else the entry of its directory whose name matches ignoring ASCII case.
fn find_case_insensitive(file: &Path) -> Option<PathBuf> {
    if file.is_file() {
        return Some(file.to_owned());
    }
    let name = file.file_name()?.to_str()?;
    let dir = file.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let mut matches: Vec<PathBuf> = std::fs::read_dir(dir)
        .ok()?
        .filter_map(Result::ok)
        .filter(|e| e.file_name().to_str().is_some_and(|n| n.eq_ignore_ascii_case(name)))
        .map(|e| e.path())
        .filter(|p| p.is_file())
        .collect();
    matches.sort();
    matches.into_iter().next()
}

#[cfg(test)]
mod tests {
    use super::super::load_mesh;
    use super::*;
    use std::fs;

    const CUBE: &str = "mtllib cube.mtl\n\
        v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n\
        vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n\
        usemtl red\n\
        f 1/1 4/4 3/3 2/2\nf 5/1 6/2 7/3 8/4\nf 1/1 2/2 6/3 5/4\n\
        usemtl wood\n\
        f 4/1 8/2 7/3 3/4\nf 1/1 5/2 8/3 4/4\nf 2/1 3/2 7/3 6/4\n";

    const MTL: &str = "newmtl red\nKd 0.8 0.1 0.1\n\nnewmtl wood\nKd 0.5 0.4 0.3\nmap_Kd Tex/WOOD.png\n";

    fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
        let p = dir.join(name);
        fs::create_dir_all(p.parent().unwrap()).unwrap();
        fs::write(&p, text).unwrap();
        p
    }

    #[test]
    fn cube_with_mtl_has_a_slot_per_material_and_a_decoded_texture() {
        let dir = tempfile::tempdir().unwrap();
        let obj = write(dir.path(), "cube.obj", CUBE);
        write(dir.path(), "cube.mtl", MTL);
        fs::create_dir(dir.path().join("Tex")).unwrap();
        RgbImage::from_pixel(3, 2, image::Rgb([10, 20, 30])).save(dir.path().join("Tex/wood.PNG")).unwrap();
        let m = load_mesh(&obj).unwrap();
        assert_eq!(m.triangles.len(), 12);
        assert_eq!(m.materials.len(), 2);
        assert_eq!(m.materials[0].name, "red");
        assert_eq!(m.materials[0].base_color, Some([0.8, 0.1, 0.1]));
        assert!(m.materials[0].texture.is_none());
        let tex = m.materials[1].texture.as_ref().expect("case-insensitive texture found");
        assert_eq!((tex.width(), tex.height(), tex.get_pixel(2, 1).0), (3, 2, [10, 20, 30]));
        assert_eq!(m.slots, [vec![0; 6], vec![1; 6]].concat());
        assert_eq!(m.uvs.len(), m.positions.len());
        assert!(m.normals.is_empty());
        let b = m.bounds();
        assert_eq!((b.min, b.max), (Vec3::ZERO, Vec3::ONE));
    }

    #[test]
    fn missing_mtl_loads_with_a_default_slot() {
        let dir = tempfile::tempdir().unwrap();
        let obj = write(dir.path(), "cube.obj", CUBE);
        let (m, warns) = warnings(|| load_mesh(&obj).unwrap());
        assert!(warns.iter().any(|w| w.contains("cube.mtl")), "{warns:?}");
        assert_eq!(m.triangles.len(), 12);
        assert_eq!(m.materials.len(), 1);
        assert!(m.materials[0].texture.is_none() && m.materials[0].base_color.is_none());
        assert!(m.slots.iter().all(|&s| s == 0));
    }

    #[test]
    fn malformed_mtl_loads_with_the_default_material_and_a_warning() {
        let dir = tempfile::tempdir().unwrap();
        let obj = write(dir.path(), "cube.obj", CUBE);
        write(dir.path(), "cube.mtl", &MTL.replace("Kd 0.8 0.1 0.1", "Kd 0.8 x 0.1"));
        let (m, warns) = warnings(|| load_mesh(&obj).unwrap());
        assert!(warns.iter().any(|w| w.contains("cube.mtl") && w.contains("using default materials")), "{warns:?}");
        assert_eq!((m.triangles.len(), m.materials.len(), m.materials[0].name.as_str()), (12, 1, "default"));
    }

    #[test]
    fn latin1_comments_and_names_load() {
        let dir = tempfile::tempdir().unwrap();
        let obj = dir.path().join("cube.obj");
        fs::write(&obj, [&b"# Export\xe9 par Caf\xe9\n"[..], CUBE.as_bytes()].concat()).unwrap();
        fs::write(dir.path().join("cube.mtl"), [&b"# mat\xe9riaux\n"[..], MTL.as_bytes()].concat()).unwrap();
        let m = load_mesh(&obj).unwrap();
        assert_eq!(m.triangles.len(), 12);
        let names: Vec<&str> = m.materials.iter().map(|m| m.name.as_str()).collect();
        assert_eq!(names, ["red", "wood"]);
    }

    /// Collects the WARN messages `f` emits.
    fn warnings<T>(f: impl FnOnce() -> T) -> (T, Vec<String>) {
        use std::sync::Mutex;
        use tracing::field::{Field, Visit};
        #[derive(Default)]
        struct Warns(Mutex<Vec<String>>);
        impl Visit for &Warns {
            fn record_debug(&mut self, _: &Field, value: &dyn std::fmt::Debug) {
                self.0.lock().unwrap().push(format!("{value:?}"));
            }
        }
        impl tracing::Subscriber for Warns {
            fn enabled(&self, m: &tracing::Metadata) -> bool {
                *m.level() == tracing::Level::WARN
            }
            fn new_span(&self, _: &tracing::span::Attributes) -> tracing::span::Id {
                tracing::span::Id::from_u64(1)
            }
            fn record(&self, _: &tracing::span::Id, _: &tracing::span::Record) {}
            fn record_follows_from(&self, _: &tracing::span::Id, _: &tracing::span::Id) {}
            fn event(&self, e: &tracing::Event) {
                e.record(&mut &*self);
            }
            fn enter(&self, _: &tracing::span::Id) {}
            fn exit(&self, _: &tracing::span::Id) {}
        }
        let warns = Arc::new(Warns::default());
        let out = tracing::subscriber::with_default(warns.clone(), f);
        let msgs = warns.0.lock().unwrap().clone();
        (out, msgs)
    }

    #[test]
    fn missing_texture_loads_untextured_and_warns_naming_it() {
        let dir = tempfile::tempdir().unwrap();
        let obj = write(dir.path(), "cube.obj", CUBE);
        write(dir.path(), "cube.mtl", MTL);
        let (m, warns) = warnings(|| load_mesh(&obj).unwrap());
        assert!(matches!(warns.as_slice(), [w] if w.contains("WOOD.png") && w.contains("not found")), "{warns:?}");
        assert_eq!(m.materials.len(), 2);
        assert!(m.materials[1].texture.is_none());
        assert_eq!(m.materials[1].base_color, Some([0.5, 0.4, 0.3]));
    }

    #[test]
    fn unreadable_texture_loads_untextured() {
        let dir = tempfile::tempdir().unwrap();
        let obj = write(dir.path(), "cube.obj", CUBE);
        write(dir.path(), "cube.mtl", MTL);
        write(dir.path(), "Tex/WOOD.png", "not a png");
        assert!(load_mesh(&obj).unwrap().materials[1].texture.is_none());
    }

    #[test]
    fn faces_without_material_get_a_default_slot_after_the_mtl_ones() {
        let dir = tempfile::tempdir().unwrap();
        let text = CUBE.replace("usemtl red\n", "");
        let obj = write(dir.path(), "cube.obj", &text);
        write(dir.path(), "cube.mtl", MTL);
        let m = load_mesh(&obj).unwrap();
        assert_eq!(m.materials.len(), 3);
        assert_eq!(m.materials[2].name, "default");
        assert_eq!(m.slots, [vec![2; 6], vec![1; 6]].concat());
    }

    #[test]
    fn out_of_range_face_is_malformed_naming_file_and_line() {
        let dir = tempfile::tempdir().unwrap();
        let obj = write(dir.path(), "bad.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 9\n");
        let e = load_mesh(&obj).unwrap_err();
        assert!(matches!(e, MeshError::Malformed { .. }), "{e}");
        let msg = e.to_string();
        assert!(msg.contains("bad.obj") && msg.contains("out of bounds") && msg.contains("line 5"), "{msg}");
    }

    #[test]
    fn garbage_number_is_malformed_with_its_line() {
        let dir = tempfile::tempdir().unwrap();
        let obj = write(dir.path(), "bad.obj", "v 0 0 0\nv 1 zero 0\nv 0 1 0\nf 1 2 3\n");
        let msg = load_mesh(&obj).unwrap_err().to_string();
        assert!(msg.contains("bad.obj") && msg.contains("position parse error (detected at line 2)"), "{msg}");
    }

    #[test]
    fn truncated_file_mid_face_loads_the_prefix() {
        // Cut inside the last face line: tobj keeps "f 2 4" as a 2-vertex polygon that yields no triangle.
        let dir = tempfile::tempdir().unwrap();
        let obj = write(dir.path(), "cut.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3\nf 2 4");
        let m = load_mesh(&obj).unwrap();
        assert_eq!((m.triangles.len(), m.positions.len()), (1, 3));
    }

    #[test]
    fn truncated_file_mid_vertex_is_malformed() {
        let dir = tempfile::tempdir().unwrap();
        let obj = write(dir.path(), "cut.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nv 1 1");
        let msg = load_mesh(&obj).unwrap_err().to_string();
        assert!(msg.contains("cut.obj") && msg.contains("line 5"), "{msg}");
    }

    #[test]
    fn nan_vertices_drop_their_faces() {
        let dir = tempfile::tempdir().unwrap();
        let text = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv nan 0 0\nf 1 2 3\nf 1 2 4\nf 4 3 2\n";
        let m = load_mesh(&write(dir.path(), "nan.obj", text)).unwrap();
        assert_eq!((m.triangles.len(), m.positions.len()), (1, 3));
        let only_nan = "v nan 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";
        let e = load_mesh(&write(dir.path(), "nan2.obj", only_nan)).unwrap_err();
        assert!(matches!(e, MeshError::Empty { .. }), "{e}");
    }

    #[test]
    fn empty_file_is_empty_error() {
        let dir = tempfile::tempdir().unwrap();
        let e = load_mesh(&write(dir.path(), "empty.obj", "")).unwrap_err();
        assert!(matches!(e, MeshError::Empty { .. }) && e.to_string().contains("empty.obj"), "{e}");
    }

    #[test]
    fn unknown_extension_is_unsupported() {
        let dir = tempfile::tempdir().unwrap();
        let e = load_mesh(&write(dir.path(), "cube.fbx", CUBE)).unwrap_err();
        assert!(matches!(e, MeshError::Unsupported { .. }) && e.to_string().contains("cube.fbx"), "{e}");
        assert!(load_mesh(&write(dir.path(), "CUBE.OBJ", CUBE)).is_ok());
    }

    #[test]
    fn line_numbers_count_the_last_read_line() {
        assert_eq!(line_at(b"a\nb\n", 4), 2);
        assert_eq!(line_at(b"a\nb", 3), 2);
        assert_eq!(line_at(b"", 0), 1);
    }

    #[test]
    fn face_texture_or_normal_indices_that_tobj_would_overflow_are_malformed() {
        // tobj multiplies them unchecked: `f 1/-2147483649/1` panicked.
        let dir = tempfile::tempdir().unwrap();
        let head = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nvn 0 0 1\n";
        for face in ["f 1/-2147483649/1 2/2/1 3/3/1", "f 1/1/9223372036854775807 2/2/1 3/3/1"] {
            let e = load_mesh(&write(dir.path(), "over.obj", &format!("{head}{face}\n"))).unwrap_err().to_string();
            assert!(e.contains("over.obj") && e.contains("line 8: face texture or normal index out of range"), "{e}");
        }
        let relative = format!("{head}f -3/-3/-1 -2/-2/-1 -1/-1/-1\n");
        assert_eq!(load_mesh(&write(dir.path(), "rel.obj", &relative)).unwrap().triangles.len(), 1);
    }

    #[test]
    fn an_mtl_colour_with_fewer_than_three_values_loads_the_default_material() {
        // tobj unwrapped three values of `Kd 0.8 0.1` (a panic).
        let dir = tempfile::tempdir().unwrap();
        let obj = write(dir.path(), "cube.obj", CUBE);
        write(dir.path(), "cube.mtl", "newmtl red\nKd 0.8 0.1\n");
        let (m, warns) = warnings(|| load_mesh(&obj).unwrap());
        assert!(
            warns.iter().any(|w| w.contains("cube.mtl") && w.contains("line 2: a colour needs 3 values")),
            "{warns:?}"
        );
        assert_eq!((m.triangles.len(), m.materials.len(), m.materials[0].name.as_str()), (12, 1, "default"));
    }
}
