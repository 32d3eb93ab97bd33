//! End-to-end tests of `latentfusion generate`, `render` and `inspect`, driven exactly as the README
//! and the issues write them: determinism, resume after an interruption, scheduler variables, errors.

use std::path::{Path, PathBuf};
use std::process::Command;

mod common;
use common::{bin, ok};

/// configs/smoke.toml with shards of 2 objects, next to `out`.
fn smoke_config(out: &Path) -> PathBuf {
    let text = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/smoke.toml")).unwrap();
    assert!(text.contains("objects_per_shard = 8"));
    let path = out.with_extension("toml");
    std::fs::write(&path, text.replace("objects_per_shard = 8", "objects_per_shard = 2")).unwrap();
    path
}

/// The smoke config, made smaller: 4 objects in 2 shards of 2, 3 views each.
fn generate(out: &Path, extra: &[&str]) -> Command {
    let mut c = bin();
    c.args(["generate", "--config"]).arg(smoke_config(out));
    c.args(["--objects", "4", "--views", "3", "--out"]).arg(out).args(extra);
    c
}

/// Every shard file of a folder, name → bytes (summaries excluded: they hold timings).
fn shard_bytes(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().path()).collect();
    files.sort();
    files
        .into_iter()
        .filter(|p| p.file_name().unwrap().to_str().unwrap().starts_with("shard-"))
        .map(|p| (p.file_name().unwrap().to_str().unwrap().to_string(), std::fs::read(&p).unwrap()))
        .collect()
}

#[test]
fn same_seed_same_bytes_and_a_killed_run_resumes() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    ok(generate(&a, &[]).output().unwrap());
    ok(generate(&b, &[]).output().unwrap());
    let first = shard_bytes(&a);
    assert_eq!(first.len(), 4, "2 shards, each a tar and an index");
    assert_eq!(first, shard_bytes(&b));
    // Simulated interruption: shard 1 lost, a half-written temporary left behind.
    std::fs::remove_file(a.join("shard-000001.json")).unwrap();
    std::fs::rename(a.join("shard-000001.tar"), a.join("shard-000001.tar.tmp")).unwrap();
    let text = ok(generate(&a, &[]).output().unwrap());
    assert!(text.contains("1 shards written, 1 already complete"), "{text}");
    assert_eq!(first, shard_bytes(&a));
    // A different seed gives different data.
    let c = tmp.path().join("c");
    ok(generate(&c, &["--seed", "7"]).output().unwrap());
    assert_ne!(first, shard_bytes(&c));
}

#[test]
fn workers_from_flags_and_schedulers_partition_the_same_dataset() {
    let tmp = tempfile::tempdir().unwrap();
    let whole = tmp.path().join("whole");
    ok(generate(&whole, &[]).output().unwrap());
    let split = tmp.path().join("split");
    ok(generate(&split, &["--shard-index", "0", "--num-shards", "2"]).output().unwrap());
    assert_eq!(shard_bytes(&split).len(), 2, "worker 0 of 2 writes shard 0 only");
    ok(generate(&split, &[])
        .env("SLURM_ARRAY_TASK_ID", "2")
        .env("SLURM_ARRAY_TASK_MIN", "1")
        .env("SLURM_ARRAY_TASK_COUNT", "2")
        .output()
        .unwrap());
    assert_eq!(shard_bytes(&split), shard_bytes(&whole));
    let k8s = tmp.path().join("k8s");
    ok(generate(&k8s, &["--num-shards", "2"]).env("JOB_COMPLETION_INDEX", "1").output().unwrap());
    ok(generate(&k8s, &[]).env("OMPI_COMM_WORLD_RANK", "0").env("OMPI_COMM_WORLD_SIZE", "2").output().unwrap());
    assert_eq!(shard_bytes(&k8s), shard_bytes(&whole));
}

#[test]
fn logs_on_a_pipe_carry_no_colour_codes() {
    let tmp = tempfile::tempdir().unwrap();
    let out = generate(&tmp.path().join("d"), &["--objects", "1", "--views", "1"])
        .env("RUST_LOG", "info")
        .env_remove("NO_COLOR")
        .output();
    let out = out.unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success() && err.contains("generating"), "{err}");
    assert!(!err.contains('\x1b'), "ANSI escapes in piped logs: {err:?}");
}

#[test]
fn inspect_lists_objects_and_writes_a_contact_sheet() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("d");
    ok(generate(&data, &["--mode", "full"]).output().unwrap());
    let sheet = tmp.path().join("sheet.png");
    let mut cmd = bin();
    cmd.args(["inspect"]).arg(data.join("shard-000000.tar")).arg("--out").arg(&sheet);
    let text = ok(cmd.output().unwrap());
    assert!(text.contains("2 objects, 6 views"), "{text}");
    assert!(text.contains("procedural:"), "{text}");
    let img = image::open(&sheet).unwrap();
    assert!(img.width() > 3 * 3 * 100 && img.height() > 2 * 100);
}

#[test]
fn categories_flag_chooses_the_procedural_objects() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("d");
    ok(generate(&data, &["--categories", "primitives,mug"]).output().unwrap());
    let mut cmd = bin();
    cmd.args(["inspect"]).arg(data.join("shard-000000.tar")).arg("--out").arg(tmp.path().join("s.png"));
    let text = ok(cmd.output().unwrap());
    let sources: Vec<&str> = text.split_whitespace().filter(|w| w.starts_with("procedural:")).collect();
    assert_eq!(sources.len(), 2, "{text}");
    assert!(sources.iter().all(|s| ["procedural:primitives", "procedural:mug"].contains(s)), "{text}");
    let out = generate(&tmp.path().join("e"), &["--categories", "chairs"]).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("chairs") && err.contains("primitives"), "{err}");
}

#[test]
fn lighting_flag_is_recorded_and_changes_the_dataset() {
    let tmp = tempfile::tempdir().unwrap();
    let (view, object) = (tmp.path().join("v"), tmp.path().join("o"));
    ok(generate(&view, &[]).output().unwrap());
    ok(generate(&object, &["--lighting", "object"]).output().unwrap());
    let config = |dir: &Path| {
        let index: serde_json::Value =
            serde_json::from_slice(&std::fs::read(dir.join("shard-000000.json")).unwrap()).unwrap();
        index["meta"]["config"].clone()
    };
    assert_eq!(config(&object)["lighting"], "object");
    assert!(config(&view).get("lighting").is_none(), "the default is left out of the written config");
    assert_ne!(shard_bytes(&view), shard_bytes(&object));
}

#[test]
fn bad_input_gives_clear_errors_not_panics() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = tmp.path().join("bad.toml");
    std::fs::write(&cfg, "[generate]\nviews = 3\nobjcts = 2\n").unwrap();
    let out = bin().args(["generate", "--config"]).arg(&cfg).arg("--out").arg(tmp.path().join("o")).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("bad.toml") && err.contains("objcts"), "{err}");
    // A truncated shard: inspect fails with the file named, exit code 1 (a panic would be 101).
    let data = tmp.path().join("d");
    ok(generate(&data, &[]).output().unwrap());
    let tar = data.join("shard-000000.tar");
    let bytes = std::fs::read(&tar).unwrap();
    std::fs::write(&tar, &bytes[..bytes.len() / 2]).unwrap();
    std::fs::remove_file(data.join("shard-000000.json")).unwrap();
    let out = bin().arg("inspect").arg(&tar).arg("--out").arg(tmp.path().join("s.png")).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("shard-000000.tar"), "{err}");
    // A missing mesh folder.
    let out = generate(&tmp.path().join("m"), &["--meshes", "/nonexistent/meshes"]).output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent/meshes"));
}

#[test]
fn render_writes_depth_matching_the_analytic_cube() {
    let tmp = tempfile::tempdir().unwrap();
    // A cube of side 2 (units: whatever the mesh says), face z = -1 towards the camera at distance 4.
    let obj = tmp.path().join("cube.obj");
    let v: String =
        (0..8).map(|i| format!("v {} {} {}\n", [-1, 1][i & 1], [-1, 1][(i >> 1) & 1], [-1, 1][(i >> 2) & 1])).collect();
    let f = "f 1 3 4 2\nf 5 6 8 7\nf 1 2 6 5\nf 3 7 8 4\nf 1 5 7 3\nf 2 4 8 6\n";
    std::fs::write(&obj, format!("{v}{f}")).unwrap();
    let cam = tmp.path().join("camera.json");
    std::fs::write(
        &cam,
        r#"{"width": 64, "height": 48, "K": [[60, 0, 31.7], [0, 60, 23.7], [0, 0, 1]],
        "R": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "t": [0, 0, 5]}"#,
    )
    .unwrap();
    let out = tmp.path().join("r");
    let mut cmd = bin();
    cmd.args(["render", "--mesh"]).arg(&obj).arg("--camera").arg(&cam).arg("--out").arg(&out);
    ok(cmd.output().unwrap());
    for f in ["color.png", "mask.png", "depth.png", "depth.npy", "camera.json"] {
        assert!(out.join(f).exists(), "{f}");
    }
    let npy = std::fs::read(out.join("depth.npy")).unwrap();
    let header = u16::from_le_bytes([npy[8], npy[9]]) as usize;
    let depth: Vec<f32> = npy[10 + header..].chunks(4).map(|c| f32::from_le_bytes(c.try_into().unwrap())).collect();
    assert_eq!(depth.len(), 64 * 48);
    assert!((depth[24 * 64 + 32] - 4.0).abs() < 1e-4, "{}", depth[24 * 64 + 32]);
    assert_eq!(depth[0], 0.0);
    let mask = image::open(out.join("mask.png")).unwrap().to_luma8();
    // The face spans x in [31.7 - 15, 31.7 + 15): pixel centres 17.5 ..= 46.5 are inside.
    assert_eq!([16, 17, 46, 47].map(|x| mask.get_pixel(x, 24).0[0]), [0, 255, 255, 0]);
}

/// A 16x16 camera 3 units in front of the origin, looking down +z.
fn write_camera(path: &Path) {
    let json = r#"{"width": 16, "height": 16, "K": [[16, 0, 8], [0, 16, 8], [0, 0, 1]],
        "R": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "t": [0, 0, 3]}"#;
    std::fs::write(path, json).unwrap();
}

/// A unit right tetrahedron as OBJ.
fn write_tetrahedron(path: &Path) {
    std::fs::write(path, "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n").unwrap();
}

#[test]
fn a_bad_mesh_is_skipped_and_listed_never_aborting_the_run() {
    let tmp = tempfile::tempdir().unwrap();
    let meshes = tmp.path().join("meshes");
    std::fs::create_dir_all(&meshes).unwrap();
    write_tetrahedron(&meshes.join("a_tri.obj"));
    std::fs::write(meshes.join("b_nan.obj"), "v nan 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
    std::fs::write(meshes.join("c_empty.ply"), "").unwrap();
    let out = tmp.path().join("d");
    let text =
        ok(generate(&out, &["--meshes", meshes.to_str().unwrap(), "--objects", "3", "--views", "2"]).output().unwrap());
    assert!(text.contains("1 objects, 2 views"), "{text}");
    assert!(text.contains("2 failures") && text.contains("b_nan.obj") && text.contains("c_empty.ply"), "{text}");
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("summary-0000-of-0001.json")).unwrap()).unwrap();
    assert_eq!(summary["failures"].as_array().unwrap().len(), 2);
    // Without the good mesh every object fails: the run lists them and exits 1.
    std::fs::remove_file(meshes.join("a_tri.obj")).unwrap();
    let empty = tmp.path().join("e");
    // A shard of failures only is not written, so a rerun tries again instead of finding it complete.
    for run in ["first", "rerun"] {
        let out = generate(&empty, &["--meshes", meshes.to_str().unwrap(), "--objects", "3"]).output().unwrap();
        let (text, err) = (String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
        assert_eq!(out.status.code(), Some(1), "{run}: {text}{err}");
        assert!(text.contains("3 failures") && text.contains("b_nan.obj"), "{run}: {text}");
        assert!(err.contains("no object written") && err.contains("all 3 failed"), "{run}: {err}");
        let shards: Vec<_> = std::fs::read_dir(&empty)
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .filter(|n| n.starts_with("shard-"))
            .collect();
        assert!(shards.is_empty(), "{run}: {shards:?}");
    }
}

#[test]
fn shared_meshes_and_textures_render_into_shards() {
    let shared = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data");
    if !shared.exists() {
        eprintln!("skipping: {} absent (real meshes and textures)", shared.display());
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("d");
    let (meshes, textures) = (shared.join("meshes"), shared.join("textures"));
    let args = [
        "--meshes",
        meshes.to_str().unwrap(),
        "--textures",
        textures.to_str().unwrap(),
        "--objects",
        "55",
        "--views",
        "1",
    ];
    let text = ok(generate(&out, &args).output().unwrap());
    assert!(text.contains("55 objects, 55 views") && !text.contains("failures"), "{text}");
    // Every view sees its object.
    let mut cmd = bin();
    let sheet = tmp.path().join("s.png");
    ok(cmd.arg("inspect").arg(out.join("shard-000000.tar")).arg("--out").arg(&sheet).output().unwrap());
    for entry in std::fs::read_dir(&out).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "json")
            && path.file_name().unwrap().to_str().unwrap().starts_with("shard-")
        {
            let index: serde_json::Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
            assert!(!index["objects"].as_array().unwrap().is_empty());
        }
    }
}

#[test]
fn a_gltf_whose_bin_is_shorter_than_its_views_is_skipped_and_render_names_it() {
    let tmp = tempfile::tempdir().unwrap();
    let meshes = tmp.path().join("meshes");
    std::fs::create_dir_all(&meshes).unwrap();
    write_tetrahedron(&meshes.join("a_tri.obj"));
    // 36 bytes of positions; the texture's bufferView (bytes 36..100) lies past the 40-byte .bin,
    // whose byteLength says 40: the gltf crate's image import panicked on it.
    let bytes: Vec<u8> = [0f32, 0., 0., 1., 0., 0., 0., 1., 0., 0.].iter().flat_map(|v| v.to_le_bytes()).collect();
    std::fs::write(meshes.join("b_short.bin"), bytes).unwrap();
    let gltf = r#"{"asset":{"version":"2.0"},"scenes":[{"nodes":[0]}],"nodes":[{"mesh":0}],
        "meshes":[{"primitives":[{"attributes":{"POSITION":0},"material":0}]}],
        "materials":[{"pbrMetallicRoughness":{"baseColorTexture":{"index":0}}}],
        "textures":[{"source":0}],"images":[{"bufferView":1,"mimeType":"image/png"}],
        "accessors":[{"bufferView":0,"componentType":5126,"count":3,"type":"VEC3","min":[0,0,0],"max":[1,1,0]}],
        "bufferViews":[{"buffer":0,"byteLength":36},{"buffer":0,"byteOffset":36,"byteLength":64}],
        "buffers":[{"byteLength":40,"uri":"b_short.bin"}]}"#;
    let bad = meshes.join("b_short.gltf");
    std::fs::write(&bad, gltf).unwrap();
    let out = tmp.path().join("d");
    let text =
        ok(generate(&out, &["--meshes", meshes.to_str().unwrap(), "--objects", "2", "--views", "1"]).output().unwrap());
    assert!(text.contains("1 objects, 1 views") && text.contains("1 failures"), "{text}");
    assert!(text.contains("b_short.gltf: mesh") && text.contains("bufferView 1"), "{text}");
    let cam = tmp.path().join("camera.json");
    write_camera(&cam);
    let mut cmd = bin();
    cmd.args(["render", "--mesh"]).arg(&bad).arg("--camera").arg(&cam).arg("--out").arg(tmp.path().join("r"));
    let out = cmd.output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("b_short.gltf") && err.contains("overruns buffer 0"), "{err}");
}

#[test]
fn meshes_that_normalise_to_nothing_are_skipped_and_render_refuses_them() {
    let tmp = tempfile::tempdir().unwrap();
    let meshes = tmp.path().join("meshes");
    std::fs::create_dir_all(&meshes).unwrap();
    write_tetrahedron(&meshes.join("a_tri.obj"));
    // One vertex at 1e30: f32 distances overflow, the scale was 0. One at 1e18: the scale is finite
    // but the other vertices collapse onto one point, and every mask was empty.
    let tetra = std::fs::read_to_string(meshes.join("a_tri.obj")).unwrap();
    for (name, far) in [("b_1e30.obj", "1e30"), ("c_1e18.obj", "1e18")] {
        std::fs::write(meshes.join(name), format!("{tetra}v {far} {far} {far}\nf 1 2 5\n")).unwrap();
    }
    let out = tmp.path().join("d");
    let text =
        ok(generate(&out, &["--meshes", meshes.to_str().unwrap(), "--objects", "3", "--views", "2"]).output().unwrap());
    assert!(text.contains("1 objects, 2 views") && text.contains("2 failures"), "{text}");
    assert!(text.contains("b_1e30.obj: mesh") && text.contains("bounding diameter inf"), "{text}");
    assert!(text.contains("c_1e18.obj: 2 of 2 views show nothing"), "{text}");
    let cam = tmp.path().join("camera.json");
    write_camera(&cam);
    for (name, expect) in [("b_1e30.obj", "not finite and positive"), ("c_1e18.obj", "covers no pixel")] {
        let r = tmp.path().join("r");
        let mut cmd = bin();
        cmd.args(["render", "--normalize", "--mesh"]).arg(meshes.join(name)).arg("--camera").arg(&cam).arg("--out");
        let out = cmd.arg(&r).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{err}");
        assert!(err.contains(name) && err.contains(expect), "{err}");
        assert!(!r.join("mask.png").exists());
    }
}

#[test]
fn a_reader_that_goes_away_ends_inspect_without_a_panic() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("d");
    ok(generate(&data, &[]).output().unwrap());
    let mut cmd = bin();
    cmd.arg("inspect").arg(data.join("shard-000000.tar")).arg("--out").arg(tmp.path().join("s.png"));
    let mut child = cmd.stdout(std::process::Stdio::piped()).stderr(std::process::Stdio::piped()).spawn().unwrap();
    drop(child.stdout.take()); // `| head` that has read what it wanted
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("panicked") && out.status.code() != Some(101), "{:?}: {err}", out.status);
}
