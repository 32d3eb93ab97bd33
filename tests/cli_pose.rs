//! End-to-end tests of the pose commands as the README runs them: `register` an object of full-frame
//! shards with a briefly trained smoke network, render it at a query camera (`novel-view`),
//! `estimate` its pose in one of its views, `evaluate` the shards, and `metrics` of a BOP results
//! file against a tiny BOP dataset written here.

use std::path::{Path, PathBuf};

mod common;
use common::{bin, ok};

/// A fast search (the shipped configs take minutes per query on a CPU).
const TINY_SEARCH: &str = "[pose]\nref_views = 4\n[pose.coarse]\nnum_samples = 16\nnum_iters = 2\nnum_elites = 8\n\
num_gmm_components = 2\nranking_size = 2\nframe_size = 32\nbatch_size = 16\n[pose.coarse.weights]\ndepth = 1.0\n\
[pose.refine]\nnum_iters = 3\n[pose.refine.weights]\ndepth = 1.0\n";

/// Generates 2 full-frame objects × 8 views and trains the smoke network on them for 3 steps.
fn data_and_model(dir: &Path) -> (PathBuf, PathBuf) {
    let (data, run) = (dir.join("data"), dir.join("run"));
    let config = ["--config", "configs/smoke.toml"];
    let mut generate = bin();
    generate.arg("generate").args(config).args(["--mode", "full", "--objects", "2", "--views", "8", "--out"]);
    ok(generate.arg(&data).output().unwrap());
    let mut train = bin();
    ok(train
        .arg("train")
        .args(config)
        .args(["--steps", "3", "--data"])
        .arg(&data)
        .arg("--out")
        .arg(&run)
        .output()
        .unwrap());
    (data, run)
}

/// The first object's key and the files of its view `view`, extracted from shard 0 by the index.
fn extract_view(data: &Path, view: usize, out: &Path) -> String {
    let index: serde_json::Value =
        serde_json::from_slice(&std::fs::read(data.join("shard-000000.json")).unwrap()).unwrap();
    let object = &index["objects"][0];
    let key = object["key"].as_str().unwrap().to_owned();
    let tar = std::fs::read(data.join("shard-000000.tar")).unwrap();
    for part in ["color.png", "depth.png", "mask.png", "camera.json"] {
        let span = &object["members"][format!("{key}.{view:03}.{part}")];
        let (start, len) = (span[0].as_u64().unwrap() as usize, span[1].as_u64().unwrap() as usize);
        std::fs::write(out.join(part), &tar[start..start + len]).unwrap();
    }
    key
}

#[test]
fn register_estimate_and_evaluate_on_shards() {
    let tmp = tempfile::tempdir().unwrap();
    let (data, run) = data_and_model(tmp.path());
    let search = tmp.path().join("tiny.toml");
    std::fs::write(&search, TINY_SEARCH).unwrap();
    let key = extract_view(&data, 5, tmp.path());
    let latent = tmp.path().join("object.latent");
    let mut register = bin();
    register.args(["register", "--views"]).arg(&data).args(["--object", &key, "--ref-views", "4", "--out"]);
    let text = ok(register.arg(&latent).arg("--checkpoint").arg(&run).output().unwrap());
    assert!(text.contains("4 of 8 views"), "{text}");

    // novel-view at the query's camera: the network's depth there, coloured from the references.
    let novel = tmp.path().join("novel");
    let mut novel_view = bin();
    novel_view.args(["novel-view", "--object"]).arg(&latent).arg("--checkpoint").arg(&run);
    novel_view.arg("--camera").arg(tmp.path().join("camera.json")).arg("--out").arg(&novel);
    let text = ok(novel_view.output().unwrap());
    assert!(text.contains("coloured from the references"), "{text}");
    let depth = image::open(novel.join("depth.png")).unwrap();
    assert!(matches!(depth, image::DynamicImage::ImageLuma16(_)) && depth.width() == 640, "16-bit full frame");
    let mask = image::open(novel.join("mask.png")).unwrap().to_luma8();
    assert!(mask.pixels().any(|p| p.0[0] == 255) && mask.pixels().all(|p| p.0[0] == 0 || p.0[0] == 255));
    for file in ["color.png", "camera.json", "side_by_side.png"] {
        assert!(novel.join(file).is_file(), "{file}");
    }
    // A camera that has the object behind it names the field.
    let mut behind: serde_json::Value =
        serde_json::from_slice(&std::fs::read(tmp.path().join("camera.json")).unwrap()).unwrap();
    behind["t"][2] = serde_json::json!(-1.0);
    let behind_path = tmp.path().join("behind.json");
    std::fs::write(&behind_path, behind.to_string()).unwrap();
    let mut bad = bin();
    bad.args(["novel-view", "--object"]).arg(&latent).arg("--checkpoint").arg(&run).arg("--camera");
    let stderr = failure(bad.arg(&behind_path).arg("--out").arg(tmp.path().join("novel2")));
    assert!(stderr.contains("behind.json") && stderr.contains("field `t`"), "{stderr}");

    let pose = tmp.path().join("pose.json");
    let mut estimate = bin();
    estimate.args(["estimate", "--object"]).arg(&latent).arg("--checkpoint").arg(&run).arg("--config").arg(&search);
    for part in ["color", "depth", "mask"] {
        estimate.arg(format!("--{part}")).arg(tmp.path().join(format!("{part}.png")));
    }
    ok(estimate.arg("--camera").arg(tmp.path().join("camera.json")).arg("--out").arg(&pose).output().unwrap());
    let p: serde_json::Value = serde_json::from_slice(&std::fs::read(&pose).unwrap()).unwrap();
    let rows: Vec<Vec<f64>> = serde_json::from_value(p["R"].clone()).expect("R is camera.json's nested 3x3");
    assert!(rows.iter().all(|row| row.len() == 3) && rows.len() == 3, "{p}");
    let r = rows.concat();
    let det =
        r[0] * (r[4] * r[8] - r[5] * r[7]) - r[1] * (r[3] * r[8] - r[5] * r[6]) + r[2] * (r[3] * r[7] - r[4] * r[6]);
    assert!((det - 1.0).abs() < 1e-4, "R is a rotation: {p}");
    assert!(p["t"][2].as_f64().unwrap() > 0.5, "the object is in front of the camera: {p}");
    let score = p["score"].as_f64().unwrap();
    assert!(score > 0.0 && score <= 1.0 && p["time"].as_f64().unwrap() > 0.0, "{p}");
    let overlay = image::open(pose.with_extension("png")).unwrap();
    assert_eq!((overlay.width(), overlay.height()), (640, 480));

    // The latent loss in both stages (configs/pose/latent.toml's coarse stage scores with it alone).
    let latent_search =
        TINY_SEARCH.replace("[pose.coarse.weights]\ndepth = 1.0", "[pose.coarse.weights]\nlatent = 1.0");
    let latent_search =
        latent_search.replace("[pose.refine.weights]\ndepth = 1.0", "[pose.refine.weights]\ndepth = 1.0\nlatent = 0.2");
    assert_ne!(latent_search, TINY_SEARCH);
    std::fs::write(&search, latent_search).unwrap();
    ok(estimate.output().unwrap());
    let q: serde_json::Value = serde_json::from_slice(&std::fs::read(&pose).unwrap()).unwrap();
    assert!(q["loss"].as_f64().unwrap().is_finite() && q["loss"] != p["loss"], "{q} vs {p}");
    std::fs::write(&search, TINY_SEARCH).unwrap();

    let report = tmp.path().join("report");
    let mut evaluate = bin();
    evaluate.args(["evaluate", "--format", "shards", "--dataset"]).arg(&data).arg("--out").arg(&report);
    evaluate.args(["--queries", "1", "--overlays", "1", "--checkpoint"]).arg(&run).arg("--config").arg(&search);
    let text = ok(evaluate.output().unwrap());
    assert!(text.contains("| **mean** | 2 |"), "{text}");
    let csv = std::fs::read_to_string(report.join("results.csv")).unwrap();
    assert_eq!(csv.lines().next(), Some("scene_id,im_id,obj_id,score,R,t,time"));
    assert_eq!(csv.lines().count(), 3, "{csv}");
    let metrics: serde_json::Value =
        serde_json::from_slice(&std::fs::read(report.join("metrics.json")).unwrap()).unwrap();
    assert_eq!(metrics["objects"].as_object().unwrap().len(), 2);
    assert_eq!(metrics["mean"]["frames"].as_u64(), Some(2));
    for file in ["curves.png", "objects.md", "frames.json"] {
        assert!(report.join(file).is_file(), "{file}");
    }
    assert_eq!(std::fs::read_dir(report.join("overlays")).unwrap().count(), 2);

    // An output folder that is a file is named as such.
    let file = tmp.path().join("camera.json");
    let mut to_file = bin();
    to_file.args(["evaluate", "--format", "shards", "--dataset"]).arg(&data).arg("--out").arg(&file);
    let stderr = failure(to_file.arg("--checkpoint").arg(&run).arg("--config").arg(&search));
    assert!(stderr.contains("camera.json") && stderr.contains("is a file"), "{stderr}");

    // Bad input names the file: a camera without depth_scale or with depth_scale 0 (it used to read
    // as "no valid depth on its mask"), an 8-bit depth PNG (it used to be scaled by 257 and searched).
    let camera = tmp.path().join("camera.json");
    let good_camera = std::fs::read(&camera).unwrap();
    let mut json: serde_json::Value = serde_json::from_slice(&good_camera).unwrap();
    json["depth_scale"] = serde_json::json!(0.0);
    std::fs::write(&camera, json.to_string()).unwrap();
    let stderr = failure(&mut estimate);
    assert!(stderr.contains("camera.json") && stderr.contains("depth_scale"), "{stderr}");
    std::fs::write(&camera, &good_camera).unwrap();
    let depth8 = tmp.path().join("depth8.png");
    image::open(tmp.path().join("depth.png")).unwrap().to_luma8().save(&depth8).unwrap();
    let mut with_depth8 = bin();
    with_depth8.args(["estimate", "--object"]).arg(&latent).arg("--checkpoint").arg(&run).arg("--config").arg(&search);
    for (part, path) in
        [("color", tmp.path().join("color.png")), ("depth", depth8), ("mask", tmp.path().join("mask.png"))]
    {
        with_depth8.arg(format!("--{part}")).arg(path);
    }
    let stderr = failure(with_depth8.arg("--camera").arg(&camera).arg("--out").arg(&pose));
    assert!(stderr.contains("depth8.png") && stderr.contains("16-bit"), "{stderr}");
    json.as_object_mut().unwrap().remove("depth_scale");
    std::fs::write(&camera, json.to_string()).unwrap();
    let failed = estimate.output().unwrap();
    assert!(!failed.status.success() && String::from_utf8_lossy(&failed.stderr).contains("depth_scale"));
    // The output path is checked before anything is loaded or searched.
    let mut early = bin();
    early.args(["estimate", "--object", "nowhere.latent", "--color", "c", "--depth", "d", "--mask", "m"]);
    let stderr = failure(early.args(["--camera", "c", "--out"]).arg(tmp.path().join("camera.json/pose.json")));
    assert!(stderr.contains("camera.json") && stderr.contains("is a file"), "{stderr}");
    let mut missing = bin();
    missing.args(["estimate", "--object", "nowhere.latent", "--color", "c", "--depth", "d", "--mask", "m"]);
    let failed = missing.args(["--camera", "c", "--out", "o"]).output().unwrap();
    assert!(!failed.status.success() && String::from_utf8_lossy(&failed.stderr).contains("nowhere.latent"));
}

/// stderr of a command that must fail.
fn failure(command: &mut std::process::Command) -> String {
    let out = command.output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!out.status.success(), "the command succeeded: {}{stderr}", String::from_utf8_lossy(&out.stdout));
    stderr
}

#[test]
fn register_reads_crop_mode_shards() {
    let tmp = tempfile::tempdir().unwrap();
    let (_, run) = data_and_model(tmp.path());
    let crop = tmp.path().join("crop");
    let mut generate = bin();
    generate.args(["generate", "--config", "configs/smoke.toml", "--objects", "1", "--views", "8", "--out"]);
    ok(generate.arg(&crop).output().unwrap());
    let key = extract_view(&crop, 0, tmp.path());
    let camera: serde_json::Value =
        serde_json::from_slice(&std::fs::read(tmp.path().join("camera.json")).unwrap()).unwrap();
    assert!(camera["full_frame"].is_object(), "a crop-mode shard: {camera}");
    let mut register = bin();
    register.args(["register", "--views"]).arg(&crop).args(["--object", &key, "--ref-views", "4", "--out"]);
    let text = ok(register.arg(tmp.path().join("crop.latent")).arg("--checkpoint").arg(&run).output().unwrap());
    assert!(text.contains("4 of 8 views"), "{text}");
}

/// A BOP dataset with one object (a 0.1 m cube's 8 corners) in two test images.
fn tiny_bop(root: &Path) {
    let models = root.join("models_eval");
    std::fs::create_dir_all(&models).unwrap();
    let info = r#"{"1": {"diameter": 173.2, "min_x": -50, "min_y": -50, "min_z": -50, "size_x": 100, "size_y": 100, "size_z": 100}}"#;
    std::fs::write(models.join("models_info.json"), info).unwrap();
    let mut ply = String::from(
        "ply\nformat ascii 1.0\nelement vertex 8\nproperty float x\nproperty float y\nproperty float z\nend_header\n",
    );
    for i in 0..8 {
        let c = |b: usize| if i >> b & 1 == 1 { 50 } else { -50 };
        ply += &format!("{} {} {}\n", c(0), c(1), c(2));
    }
    std::fs::write(models.join("obj_000001.ply"), ply).unwrap();
    let scene = root.join("test/000001");
    std::fs::create_dir_all(scene.join("rgb")).unwrap();
    let mut cameras = serde_json::Map::new();
    let mut gt = serde_json::Map::new();
    for im in 0..2 {
        image::RgbImage::new(64, 48).save(scene.join(format!("rgb/{im:06}.png"))).unwrap();
        cameras.insert(
            im.to_string(),
            serde_json::json!({"cam_K": [500, 0, 32, 0, 500, 24, 0, 0, 1], "depth_scale": 1.0}),
        );
        let pose = serde_json::json!({"obj_id": 1, "cam_R_m2c": [1, 0, 0, 0, 1, 0, 0, 0, 1], "cam_t_m2c": [0, 0, 800 + 100 * im]});
        gt.insert(im.to_string(), serde_json::json!([pose]));
    }
    std::fs::write(scene.join("scene_camera.json"), serde_json::Value::Object(cameras).to_string()).unwrap();
    std::fs::write(scene.join("scene_gt.json"), serde_json::Value::Object(gt).to_string()).unwrap();
}

#[test]
fn metrics_scores_a_bop_results_file() {
    let tmp = tempfile::tempdir().unwrap();
    tiny_bop(tmp.path());
    // Image 0: exact; image 1: 30 mm off along x (ADD 30 mm > 0.1 d = 17.3 mm, still within 5 cm).
    let results = "scene_id,im_id,obj_id,score,R,t,time\n\
        1,0,1,0.9,1 0 0 0 1 0 0 0 1,0 0 800,0.5\n\
        1,1,1,0.8,1 0 0 0 1 0 0 0 1,30 0 900,0.5\n";
    let csv = tmp.path().join("results.csv");
    std::fs::write(&csv, results).unwrap();
    let out = tmp.path().join("metrics.json");
    let mut metrics = bin();
    ok(metrics
        .arg("metrics")
        .arg("--dataset")
        .arg(tmp.path())
        .arg("--results")
        .arg(&csv)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap());
    let m: serde_json::Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
    let block = &m["objects"]["1"];
    assert_eq!(block["frames"].as_u64(), Some(2), "{m}");
    assert_eq!(block["add_recall_0.1d"].as_f64(), Some(50.0), "{m}");
    assert_eq!(block["rete_5deg_5cm"].as_f64(), Some(100.0), "{m}");
    assert_eq!(m["mean"], m["objects"]["1"], "one object: the mean is that object");

    // A row of a scene the dataset does not have is an error naming its line (it was dropped).
    std::fs::write(&csv, format!("{results}7,0,1,0.9,1 0 0 0 1 0 0 0 1,0 0 800,0.5\n")).unwrap();
    let stderr = failure(&mut metrics);
    assert!(stderr.contains("line 4") && stderr.contains("scene_id") && stderr.contains('7'), "{stderr}");
    // So is a rotation that is not one (5·I scored as a perfect pose).
    std::fs::write(&csv, results.replace("1,1,1,0.8,1 0 0 0 1 0 0 0 1", "1,1,1,0.8,5 0 0 0 5 0 0 0 5")).unwrap();
    let stderr = failure(&mut metrics);
    assert!(stderr.contains("line 3") && stderr.contains("`R`"), "{stderr}");

    // A missing estimate is a miss, not a skipped frame.
    std::fs::write(&csv, results.lines().take(2).collect::<Vec<_>>().join("\n")).unwrap();
    ok(metrics.output().unwrap());
    let m: serde_json::Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
    assert_eq!((m["mean"]["frames"].as_u64(), m["mean"]["rete_5deg_5cm"].as_f64()), (Some(2), Some(50.0)), "{m}");
}
