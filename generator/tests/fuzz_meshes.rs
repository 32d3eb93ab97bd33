//! Fuzz tests of the mesh loaders (docs/fuzzing.md): seeded byte mutations of small meshes written
//! here (a textured cube in every format) and of the meshes in ../shared/data/meshes when present,
//! each loaded with `load_mesh`. Every case must be an error naming the file (what `generate`
//! counts as a skipped mesh) or a mesh that holds together (indices in range, finite positions, a
//! finite normalisation); none may panic or hold more than the harness's memory limit. Hostile
//! headers that claim huge counts must be errors, never reservations.

use std::path::{Path, PathBuf};

use glam::Vec3;
use latentfusion_core::fuzz::{Fixture, campaign};
use latentfusion_generator::mesh::{MeshError, TriMesh, load_mesh};

latentfusion_core::peak_alloc!();

/// Cases per campaign in the default run, and in those whose cases cost twice as much (real
/// meshes of thousands of triangles, the GLB's texture): about 50 s of cases in all three fuzz
/// test files on a loaded 2-core machine (docs/fuzzing.md).
const CASES: u64 = 2000;
const HEAVY: u64 = 1500;

const CUBE: [[f32; 3]; 8] =
    [[0., 0., 0.], [1., 0., 0.], [1., 1., 0.], [0., 1., 0.], [0., 0., 1.], [1., 0., 1.], [1., 1., 1.], [0., 1., 1.]];
const QUADS: [[u32; 4]; 6] = [[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [3, 7, 6, 2], [0, 4, 7, 3], [1, 2, 6, 5]];

fn triangles() -> Vec<[u32; 3]> {
    QUADS.iter().flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]]).collect()
}

/// ../shared/data/meshes (absent in a user's clone: its fixtures are skipped with a message).
fn shared_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/meshes")
}

/// A 2x2 PNG.
fn png() -> Vec<u8> {
    let mut out = std::io::Cursor::new(Vec::new());
    image::RgbImage::from_fn(2, 2, |x, y| image::Rgb([x as u8 * 200, y as u8 * 200, 90]))
        .write_to(&mut out, image::ImageFormat::Png)
        .unwrap();
    out.into_inner()
}

/// A temp dir holding the cube's MTL and texture and, when shared, the duck's.
fn mesh_dir() -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("cube.mtl"), MTL).unwrap();
    std::fs::write(dir.path().join("tex.png"), png()).unwrap();
    for f in Fixture::shared(&shared_dir(), &["duck/duck.mtl", "duck/duckCM.png"]) {
        std::fs::write(dir.path().join(Path::new(&f.name).file_name().unwrap()), f.bytes).unwrap();
    }
    dir
}

/// What a loaded mesh must satisfy: the checks `validated` promises, and a finite normalisation.
fn check(mut m: TriMesh) {
    let n = m.positions.len();
    assert!(!m.triangles.is_empty(), "accepted a mesh without triangles");
    assert!(m.triangles.iter().flatten().all(|&i| (i as usize) < n), "index out of range");
    assert!(m.positions.iter().all(|p| p.is_finite()), "non-finite position");
    assert!(m.normals.is_empty() || m.normals.len() == n, "normals not per vertex");
    assert!(m.uvs.is_empty() || m.uvs.len() == n, "uvs not per vertex");
    assert_eq!(m.slots.len(), m.triangles.len());
    assert!(m.slots.iter().all(|&s| (s as usize) < m.materials.len()), "slot without material");
    let norm = m.normalize(1.0);
    assert!(norm.scale.is_finite() && norm.scale > 0.0, "normalisation {norm:?}");
    assert!(m.positions.iter().all(|p| p.is_finite() && p.abs().max_element() <= 1.0), "normalised out of range");
}

/// Loads `path`: Ok when it loads and holds together, Err when it is an error naming `named`.
fn outcome(path: &Path, named: &str) -> Result<(), String> {
    match load_mesh(path) {
        Ok(m) => {
            check(m);
            Ok(())
        }
        Err(e) => {
            let msg = e.to_string();
            assert!(msg.contains(named), "error does not name {named}: {msg}");
            Err(msg)
        }
    }
}

/// A campaign whose cases are written to `file` in a [`mesh_dir`], plus `companions` (fixed files).
fn run(name: &str, cases: u64, file: &str, fixtures: Vec<Fixture>, companions: &[(&str, &[u8])]) {
    let dir = mesh_dir();
    for (n, bytes) in companions {
        std::fs::write(dir.path().join(n), bytes).unwrap();
    }
    let path = dir.path().join(file);
    let file = file.to_string();
    campaign(name, cases, fixtures, move |_, bytes| {
        std::fs::write(&path, bytes).unwrap();
        let _keep = &dir;
        outcome(&path, &file)
    });
}

const MTL: &str = "newmtl red\nKd 0.8 0.1 0.1\nNs 10\nd 1\n\nnewmtl wood\nKd 0.5 0.4 0.3\nmap_Kd tex.png\n";

fn obj() -> String {
    let mut s = String::from("# cube\nmtllib cube.mtl\no cube\n");
    for p in CUBE {
        s += &format!("v {} {} {}\n", p[0], p[1], p[2]);
        s += &format!("vt {} {}\n", p[0], p[1]);
    }
    s += "vn 0 0 1\nvn 0 0 -1\ns off\n";
    for (i, q) in QUADS.iter().enumerate() {
        s += if i == 0 {
            "usemtl red\n"
        } else if i == 3 {
            "usemtl wood\n"
        } else {
            ""
        };
        let v: Vec<String> = q.iter().map(|&k| format!("{0}/{0}/{1}", k + 1, 1 + i % 2)).collect();
        s += &format!("f {}\n", v.join(" "));
    }
    s
}

#[test]
fn fuzz_obj() {
    let mut fixtures = vec![Fixture::new("cube.obj", obj())];
    let names = ["teddy.obj", "bunny.obj", "duck/duck.obj", "random_objects/000.obj", "random_objects/009.obj"];
    fixtures.extend(Fixture::shared(&shared_dir(), &names));
    run("obj", HEAVY, "case.obj", fixtures, &[]);
}

#[test]
fn fuzz_mtl() {
    let mut fixtures = vec![Fixture::new("cube.mtl", MTL)];
    fixtures.extend(Fixture::shared(&shared_dir(), &["duck/duck.mtl"]));
    let cube = obj().replace("mtllib cube.mtl", "mtllib case.mtl");
    // The mutated MTL is loaded through the OBJ that names it; errors name the OBJ.
    let dir = mesh_dir();
    let (obj, path) = (dir.path().join("cube.obj"), dir.path().join("case.mtl"));
    std::fs::write(&obj, cube).unwrap();
    campaign("mtl", CASES, fixtures, move |_, bytes| {
        std::fs::write(&path, bytes).unwrap();
        let _keep = &dir;
        outcome(&obj, "cube.obj")
    });
}

/// The cube as PLY with normals and UVs: `format` ascii or binary, `le` the byte order of binary.
fn ply(format: &str, le: bool) -> Vec<u8> {
    let header = format!(
        "ply\nformat {format} 1.0\ncomment TextureFile tex.png\nelement vertex 8\nproperty float x\n\
         property float y\nproperty float z\nproperty float nx\nproperty float ny\nproperty float nz\n\
         property float s\nproperty float t\nelement face 6\nproperty list uchar int vertex_indices\nend_header\n"
    );
    let rows = CUBE.map(|p| [p[0], p[1], p[2], 0.0, 0.0, 1.0, p[0], p[1]]);
    let mut out = header.into_bytes();
    if format == "ascii" {
        for r in rows {
            out.extend(format!("{}\n", r.map(|v| v.to_string()).join(" ")).bytes());
        }
        for q in QUADS {
            out.extend(format!("4 {} {} {} {}\n", q[0], q[1], q[2], q[3]).bytes());
        }
        return out;
    }
    let word = |bits: u32| if le { bits.to_le_bytes() } else { bits.to_be_bytes() };
    out.extend(rows.iter().flatten().flat_map(|v| word(v.to_bits())));
    for q in QUADS {
        out.push(4);
        out.extend(q.iter().flat_map(|&i| word(i)));
    }
    out
}

#[test]
fn fuzz_ply() {
    let fixtures = vec![
        Fixture::new("ascii.ply", ply("ascii", true)),
        Fixture::new("le.ply", ply("binary_little_endian", true)),
        Fixture::new("be.ply", ply("binary_big_endian", false)),
    ];
    run("ply", CASES, "case.ply", fixtures, &[]);
}

fn off() -> String {
    let v: String = CUBE.iter().map(|p| format!("{} {} {}\n", p[0], p[1], p[2])).collect();
    let f: String = QUADS.iter().map(|q| format!("4 {} {} {} {} 255 0 0\n", q[0], q[1], q[2], q[3])).collect();
    format!("OFF\n# cube\n8 6 12\n{v}{f}")
}

#[test]
fn fuzz_off() {
    let fixtures =
        vec![Fixture::new("cube.off", off()), Fixture::new("glued.off", off().replace("OFF\n# cube\n", "OFF"))];
    run("off", CASES, "case.off", fixtures, &[]);
}

fn facets() -> Vec<[[f32; 3]; 3]> {
    triangles().iter().map(|t| t.map(|i| CUBE[i as usize])).collect()
}

fn stl_binary() -> Vec<u8> {
    let mut b = vec![b'x'; 80];
    b.extend((facets().len() as u32).to_le_bytes());
    for f in facets() {
        b.extend([[0f32; 3]].iter().chain(&f).flatten().flat_map(|v| v.to_le_bytes()));
        b.extend([0, 0]);
    }
    b
}

fn stl_ascii() -> String {
    let facet = |f: &[[f32; 3]; 3]| {
        let v: String = f.iter().map(|p| format!("vertex {} {} {}\n", p[0], p[1], p[2])).collect();
        format!("facet normal 0 0 0\nouter loop\n{v}endloop\nendfacet\n")
    };
    let all: Vec<String> = facets().iter().map(facet).collect();
    format!("solid a\n{}endsolid a\nsolid b\n{}endsolid b\n", all[..6].concat(), all[6..].concat())
}

#[test]
fn fuzz_stl() {
    let fixtures = vec![Fixture::new("binary.stl", stl_binary()), Fixture::new("ascii.stl", stl_ascii())];
    run("stl", CASES, "case.stl", fixtures, &[]);
}

/// The cube's buffer: positions, UVs, u16 indices, the texture PNG (4-byte aligned parts).
fn gltf_bin() -> (Vec<u8>, [usize; 4]) {
    let mut bin: Vec<u8> = CUBE.iter().flatten().flat_map(|v| v.to_le_bytes()).collect();
    bin.extend(CUBE.iter().flat_map(|p| [p[0], 1.0 - p[1]]).flat_map(|v| v.to_le_bytes()));
    bin.extend(triangles().iter().flatten().flat_map(|&i| (i as u16).to_le_bytes()));
    let png_at = bin.len();
    bin.extend(png());
    let png_len = bin.len() - png_at;
    bin.resize(bin.len().div_ceil(4) * 4, 0);
    (bin, [96, 64, 72, png_len])
}

/// The cube as glTF JSON: a parent node scaled and translated, a child rotated holding a list
/// primitive and a strip primitive, a textured material; `buffer` is the buffer's JSON.
fn gltf_json(buffer: &str) -> String {
    let (_, [p, t, i, png]) = gltf_bin();
    format!(
        r#"{{"asset":{{"version":"2.0"}},"scene":0,"scenes":[{{"nodes":[0]}}],
        "nodes":[{{"translation":[1,2,3],"scale":[2,2,2],"children":[1]}},{{"rotation":[0,0.38268343,0,0.9238795],"mesh":0}}],
        "meshes":[{{"primitives":[{{"attributes":{{"POSITION":0,"TEXCOORD_0":1}},"indices":2,"material":0}},
          {{"attributes":{{"POSITION":0}},"indices":3,"mode":5}}]}}],
        "materials":[{{"name":"paint","pbrMetallicRoughness":{{"baseColorFactor":[0.5,0.25,1,1],"baseColorTexture":{{"index":0}}}}}}],
        "textures":[{{"source":0}}],"images":[{{"bufferView":3,"mimeType":"image/png"}}],
        "accessors":[{{"bufferView":0,"componentType":5126,"count":8,"type":"VEC3","min":[0,0,0],"max":[1,1,1]}},
          {{"bufferView":1,"componentType":5126,"count":8,"type":"VEC2"}},
          {{"bufferView":2,"componentType":5123,"count":36,"type":"SCALAR"}},
          {{"bufferView":2,"byteOffset":4,"componentType":5123,"count":8,"type":"SCALAR"}}],
        "bufferViews":[{{"buffer":0,"byteLength":{p}}},{{"buffer":0,"byteOffset":{p},"byteLength":{t}}},
          {{"buffer":0,"byteOffset":{},"byteLength":{i}}},{{"buffer":0,"byteOffset":{},"byteLength":{png}}}],
        "buffers":[{buffer}]}}"#,
        p + t,
        p + t + i,
    )
}

/// A GLB container: the JSON chunk (space padded) and the BIN chunk (zero padded).
fn glb(json: &str, bin: &[u8]) -> Vec<u8> {
    let mut body = Vec::new();
    for (kind, data, pad) in [(*b"JSON", json.as_bytes(), b' '), (*b"BIN\0", bin, 0)] {
        let padded = data.len().div_ceil(4) * 4;
        body.extend((padded as u32).to_le_bytes());
        body.extend(kind);
        body.extend(data);
        body.resize(body.len() + padded - data.len(), pad);
    }
    let total = (12 + body.len()) as u32;
    [b"glTF".as_slice(), &2u32.to_le_bytes(), &total.to_le_bytes(), &body].concat()
}

#[test]
fn fuzz_gltf_json() {
    let (bin, _) = gltf_bin();
    let json = gltf_json(&format!(r#"{{"byteLength":{},"uri":"cube.bin"}}"#, bin.len()));
    run("gltf-json", CASES, "case.gltf", vec![Fixture::new("cube.gltf", json)], &[("cube.bin", &bin)]);
}

#[test]
fn fuzz_gltf_bin() {
    let (bin, _) = gltf_bin();
    let json = gltf_json(&format!(r#"{{"byteLength":{},"uri":"case.bin"}}"#, bin.len()));
    // The mutated buffer is loaded through the fixed JSON; errors name the .gltf.
    let dir = mesh_dir();
    let (gltf, path) = (dir.path().join("cube.gltf"), dir.path().join("case.bin"));
    std::fs::write(&gltf, json).unwrap();
    campaign("gltf-bin", CASES, vec![Fixture::new("cube.bin", bin)], move |_, bytes| {
        std::fs::write(&path, bytes).unwrap();
        let _keep = &dir;
        outcome(&gltf, "cube.gltf")
    });
}

#[test]
fn fuzz_glb() {
    let (bin, _) = gltf_bin();
    let json = gltf_json(&format!(r#"{{"byteLength":{}}}"#, bin.len()));
    let mut fixtures = vec![Fixture::new("cube.glb", glb(&json, &bin))];
    fixtures.extend(Fixture::shared(&shared_dir(), &["duck.glb"]));
    run("glb", HEAVY, "case.glb", fixtures, &[]);
}

/// Loads `bytes` as `name` in a fresh dir.
fn load(name: &str, bytes: &[u8]) -> Result<TriMesh, MeshError> {
    let dir = mesh_dir();
    let path = dir.path().join(name);
    std::fs::write(&path, bytes).unwrap();
    load_mesh(&path)
}

fn malformed(name: &str, bytes: &[u8], expect: &str) {
    match load(name, bytes) {
        Err(e @ MeshError::Malformed { .. }) => {
            let msg = e.to_string();
            assert!(msg.contains(name) && msg.contains(expect), "{msg}");
        }
        other => panic!("{name}: expected a Malformed error with {expect:?}, got {other:?}"),
    }
}

/// 2^40 elements exceed any machine's memory: a loader that reserved from these counts would abort
/// the test process, so passing means each count was checked against the file first.
const HUGE: u64 = 1 << 40;

#[test]
fn huge_header_counts_are_errors_not_reservations() {
    malformed("v.off", format!("OFF\n{HUGE} {HUGE} 0\n0 0 0\n").as_bytes(), "file ends after 1 of");
    let ply = |format: &str, body: &[u8]| {
        let header = format!(
            "ply\nformat {format} 1.0\nelement vertex {HUGE}\nproperty float x\nproperty float y\n\
             property float z\nelement face {HUGE}\nproperty list uchar int vertex_indices\nend_header\n"
        );
        [header.as_bytes(), body].concat()
    };
    malformed("a.ply", &ply("ascii", b"0 0 0\n1 0 0\n"), "a.ply");
    malformed("b.ply", &ply("binary_little_endian", &[0; 40]), "b.ply");
    let mut stl = stl_binary();
    stl[80..84].copy_from_slice(&u32::MAX.to_le_bytes());
    malformed("c.stl", &stl, "4294967295 facets needs");
    let (bin, _) = gltf_bin();
    let json =
        gltf_json(&format!(r#"{{"byteLength":{}}}"#, bin.len())).replace(r#""count":36"#, r#""count":4294967296"#);
    malformed("d.glb", &glb(&json, &bin), "accessor 2");
}

#[test]
fn fixtures_load_as_the_cube() {
    for (name, bytes) in [
        ("c.obj", obj().into_bytes()),
        ("c.ply", ply("binary_big_endian", false)),
        ("c.off", off().into_bytes()),
        ("c.stl", stl_ascii().into_bytes()),
        ("c.glb", {
            let (bin, _) = gltf_bin();
            glb(&gltf_json(&format!(r#"{{"byteLength":{}}}"#, bin.len())), &bin)
        }),
    ] {
        let m = load(name, &bytes).unwrap_or_else(|e| panic!("{e}"));
        // The GLB adds a strip of 5 triangles, and scales by 2.
        let glb = name == "c.glb";
        assert_eq!(m.triangles.len(), if glb { 17 } else { 12 }, "{name}");
        let (b, d) = (m.bounds(), m.diameter());
        assert!((d - if glb { 2.0 } else { 1.0 } * 3f32.sqrt()).abs() < 1e-4, "{name}: {d} {b:?}");
        assert!(m.materials.iter().any(|s| s.texture.is_some()) || name == "c.off" || name == "c.stl", "{name}");
        assert!(b.max.is_finite() && b.min != Vec3::splat(f32::INFINITY));
    }
}
