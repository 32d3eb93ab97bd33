//! Finding the user's mesh files: a `paths.txt` index at the root (as LatentFusion's ShapeNet loader
//! reads it) or else a sorted recursive search, which finds ShapeNetCore.v2's
//! `synset/model/models/model_normalized.obj`; and stable dataset keys for them.

use std::path::{Component, Path, PathBuf};

use super::MeshError;

/// File extensions [`super::load_mesh`] reads (compared case-insensitively).
pub const MESH_EXTENSIONS: [&str; 6] = ["obj", "gltf", "glb", "off", "ply", "stl"];

/// The mesh files under `dir`: the relative paths listed in `dir/paths.txt` (one per line, blank lines
/// and `#` comments skipped, in file order) when it exists, else every file with a supported extension
/// found recursively (hidden entries skipped, symlinked folders not followed), sorted.
pub fn discover_meshes(dir: &Path) -> Result<Vec<PathBuf>, MeshError> {
    let index = dir.join("paths.txt");
    if index.is_file() {
        let text = std::fs::read_to_string(&index).map_err(io(&index))?;
        return Ok(text
            .lines()
            .map(str::trim)
            .filter(|l| !l.is_empty() && !l.starts_with('#'))
            .map(|l| dir.join(l))
            .collect());
    }
    let mut found = Vec::new();
    let mut pending = vec![dir.to_owned()];
    while let Some(folder) = pending.pop() {
        for entry in std::fs::read_dir(&folder).map_err(io(&folder))? {
            let entry = entry.map_err(io(&folder))?;
            let path = entry.path();
            if entry.file_name().to_string_lossy().starts_with('.') {
                continue;
            }
            let kind = entry.file_type().map_err(io(&path))?;
            if kind.is_dir() {
                pending.push(path);
            } else if is_mesh_file(&path) && path.is_file() {
                found.push(path);
            }
        }
    }
    found.sort();
    Ok(found)
}

/// Maps an I/O error on `path` to [`MeshError::Io`].
fn io(path: &Path) -> impl FnOnce(std::io::Error) -> MeshError + '_ {
    move |source| MeshError::Io { path: path.to_owned(), source }
}

/// Whether `path` has one of [`MESH_EXTENSIONS`].
fn is_mesh_file(path: &Path) -> bool {
    path.extension().and_then(|e| e.to_str()).is_some_and(|e| MESH_EXTENSIONS.iter().any(|m| m.eq_ignore_ascii_case(e)))
}

/// Stable key of `path` under `root`: `synset-model` for ShapeNet's `synset/model/models/<file>`, else
/// the relative path without extension; every character outside `[A-Za-z0-9_-]` becomes `_`.
pub fn mesh_id(root: &Path, path: &Path) -> String {
    let rel = path.strip_prefix(root).unwrap_or(path).with_extension("");
    let parts: Vec<String> = rel
        .components()
        .filter_map(|c| match c {
            Component::Normal(s) => Some(s.to_string_lossy().into_owned()),
            _ => None,
        })
        .collect();
    let key = match parts.as_slice() {
        [synset, model, models, _] if models == "models" => format!("{synset}-{model}"),
        _ => parts.join("/"),
    };
    key.chars().map(|c| if c.is_ascii_alphanumeric() || c == '_' || c == '-' { c } else { '_' }).collect()
}

#[cfg(test)]
mod tests {
    use super::super::load_mesh;
    use super::*;
    use std::fs;

    fn touch(root: &Path, rel: &str) {
        let p = root.join(rel);
        fs::create_dir_all(p.parent().unwrap()).unwrap();
        fs::write(p, "").unwrap();
    }

    #[test]
    fn shapenet_tree_is_found_sorted_without_hidden_or_other_files() {
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path();
        for rel in [
            "03001627/bbb/models/model_normalized.obj",
            "02691156/aaa/models/model_normalized.obj",
            "02691156/aaa/models/model_normalized.mtl",
            "02691156/aaa/models/model_normalized.json",
            "02691156/aaa/images/texture0.jpg",
            "02691156/.cache/models/model_normalized.obj",
            ".hidden.obj",
            "extra/Scan.PLY",
            "extra/part.stl",
        ] {
            touch(root, rel);
        }
        let found = discover_meshes(root).unwrap();
        let ids: Vec<String> = found.iter().map(|p| mesh_id(root, p)).collect();
        assert_eq!(ids, ["02691156-aaa", "03001627-bbb", "extra_Scan", "extra_part"]);
        assert_eq!(found[0], root.join("02691156/aaa/models/model_normalized.obj"));
    }

    #[test]
    fn paths_txt_lists_the_meshes_in_its_order() {
        let dir = tempfile::tempdir().unwrap();
        touch(dir.path(), "a/x.obj");
        touch(dir.path(), "b/y.obj");
        fs::write(dir.path().join("paths.txt"), "# index\nb/y.obj\n\n  a/x.obj  \n").unwrap();
        let found = discover_meshes(dir.path()).unwrap();
        assert_eq!(found, vec![dir.path().join("b/y.obj"), dir.path().join("a/x.obj")]);
    }

    #[test]
    fn missing_folder_is_an_io_error_naming_it() {
        let e = discover_meshes(Path::new("/nonexistent/meshes")).unwrap_err();
        assert!(matches!(e, MeshError::Io { .. }) && e.to_string().contains("/nonexistent/meshes"), "{e}");
    }

    #[test]
    fn mesh_ids_are_sanitised_relative_paths() {
        let root = Path::new("/data");
        assert_eq!(mesh_id(root, Path::new("/data/random_objects/000.obj")), "random_objects_000");
        assert_eq!(mesh_id(root, Path::new("/data/my model.v2.ply")), "my_model_v2");
        assert_eq!(mesh_id(root, Path::new("/data/s/m/models/model_normalized.obj")), "s-m");
        assert_eq!(mesh_id(root, Path::new("/elsewhere/duck.glb")), "elsewhere_duck");
    }

    /// Triangle counts from shared/data/README.md.
    const COUNTS: [(&str, usize); 5] = [
        ("duck/duck.obj", 4212),
        ("duck.glb", 4212),
        ("teddy.obj", 2432),
        ("soccerball.obj", 9048), // 5,481 polygon faces (hexagons, pentagons) triangulated
        ("bunny.obj", 3674),
    ];

    #[test]
    fn every_shared_mesh_loads_with_the_documented_counts() {
        let root = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared/data/meshes"));
        if !root.exists() {
            eprintln!("skipping: {} absent", root.display());
            return;
        }
        let found = discover_meshes(root).unwrap();
        assert_eq!(found.len(), COUNTS.len() + 50, "{found:?}");
        for path in &found {
            let m = load_mesh(path).unwrap_or_else(|e| panic!("{e}"));
            let rel = path.strip_prefix(root).unwrap().to_string_lossy().into_owned();
            match COUNTS.iter().find(|(name, _)| *name == rel) {
                Some(&(_, n)) => assert_eq!(m.triangles.len(), n, "{rel}"),
                None => assert!((48..=2746).contains(&m.triangles.len()), "{rel}: {}", m.triangles.len()),
            }
        }
        let duck = load_mesh(&root.join("duck/duck.obj")).unwrap();
        let tex = duck.materials[0].texture.as_ref().expect("duck texture");
        // The duck has UVs but no `vn` lines: shading falls back to face normals.
        assert!(tex.width() > 0 && duck.uvs.len() == duck.positions.len() && duck.normals.is_empty());
        assert_eq!(duck.materials[0].name, "blinn3");
    }
}
