//! End-to-end test of `latentfusion eval-recon` as the README runs it: generate a tiny smoke
//! dataset, train configs/smoke.toml for a few steps, evaluate the run directory and its `.bpk`
//! checkpoint, and check report.json and predictions.png.

use std::path::Path;
use std::process::Output;

mod common;
use common::{bin, ok};

fn eval(checkpoint: &Path, data: &Path, out: &Path, extra: &[&str]) -> Output {
    let mut c = bin();
    c.args(["eval-recon", "--checkpoint"]).arg(checkpoint).arg("--data").arg(data).arg("--out").arg(out);
    c.args(["--ref-views", "3"]).args(extra).output().unwrap()
}

fn report(dir: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(dir.join("report.json")).unwrap()).unwrap()
}

fn metric(v: &serde_json::Value) -> (f64, f64) {
    let (l1, iou) = (v["depth_l1"].as_f64().unwrap(), v["mask_iou"].as_f64().unwrap());
    assert!(l1.is_finite() && l1 >= 0.0 && (0.0..=1.0).contains(&iou), "{v}");
    (l1, iou)
}

#[test]
fn eval_recon_reports_the_network_and_both_baselines() {
    let tmp = tempfile::tempdir().unwrap();
    let (data, run, out) = (tmp.path().join("data"), tmp.path().join("run"), tmp.path().join("eval"));
    let config = ["--config", "configs/smoke.toml"];
    // 8 views: the smoke config trains on 4 input + 4 target views per object.
    ok(bin()
        .arg("generate")
        .args(config)
        .args(["--objects", "4", "--views", "8", "--out"])
        .arg(&data)
        .output()
        .unwrap());
    let mut train = bin();
    train.arg("train").args(config).args(["--steps", "5", "--data"]).arg(&data).arg("--out").arg(&run);
    ok(train.output().unwrap());

    let text = ok(eval(&run, &data, &out, &[]));
    assert!(text.contains("4 objects, 3 reference views"), "{text}");
    let r = report(&out);
    assert_eq!((r["objects"].as_u64(), r["ref_views"].as_u64()), (Some(4), Some(3)));
    metric(&r);
    let sphere = metric(&r["baselines"]["sphere"]);
    metric(&r["baselines"]["nearest_view"]);
    // The bounding sphere covers each object: a decent but imperfect silhouette.
    assert!(sphere.1 > 0.2 && sphere.1 < 1.0, "{r}");
    let objects = r["per_object"].as_array().unwrap();
    assert_eq!(objects.len(), 4);
    for o in objects {
        metric(o);
        assert_eq!(o["target_views"].as_u64(), Some(5));
        assert_eq!(o["reference_views"][0].as_u64(), Some(0), "farthest-point sampling starts at view 0");
        assert!((0.5..=1.0).contains(&o["diameter"].as_f64().unwrap()));
    }
    assert!(image::open(out.join("predictions.png")).is_ok());

    // The checkpoint record of the last step is the same model; --objects picks the first ones.
    let bpk = run.join("checkpoint/model-5.bpk");
    ok(eval(&bpk, &data, &tmp.path().join("bpk"), &["--objects", "2"]));
    let r2 = report(&tmp.path().join("bpk"));
    assert_eq!(r2["objects"].as_u64(), Some(2));
    assert_eq!(r2["per_object"][1]["depth_l1"], r["per_object"][1]["depth_l1"]);

    // Without --checkpoint, $LATENTFUSION_MODEL names the model (before models/default.safetensors).
    let env_out = tmp.path().join("env");
    let mut by_env = bin();
    by_env.env("LATENTFUSION_MODEL", &bpk).args(["eval-recon", "--data"]).arg(&data).arg("--out").arg(&env_out);
    ok(by_env.args(["--ref-views", "3", "--objects", "2"]).output().unwrap());
    assert_eq!(report(&env_out)["per_object"][1]["depth_l1"], r["per_object"][1]["depth_l1"]);

    // No objects is an error (it printed a report of -0.0 and exited 0), and so is an output folder
    // that is a file, before the network is even loaded.
    let none = eval(&run, &data, &tmp.path().join("none"), &["--objects", "0"]);
    assert!(!none.status.success() && String::from_utf8_lossy(&none.stderr).contains("--objects"));
    let file = tmp.path().join("bad.toml");
    std::fs::write(&file, "").unwrap();
    let to_file = eval(&tmp.path().join("nowhere"), &data, &file, &[]);
    let stderr = String::from_utf8_lossy(&to_file.stderr);
    assert!(!to_file.status.success() && stderr.contains("bad.toml is a file"), "{stderr}");

    let missing = eval(&tmp.path().join("nowhere"), &data, &out, &[]);
    assert!(!missing.status.success());
    assert!(String::from_utf8_lossy(&missing.stderr).contains("nowhere"));

    // A TOML --config is checked end to end like every command's: a key in the wrong section names itself.
    let bad = tmp.path().join("bad.toml");
    let smoke = std::fs::read_to_string("configs/smoke.toml").unwrap();
    std::fs::write(&bad, smoke.replacen("[generate]\n", "[generate]\nrender_depth = 8\n", 1)).unwrap();
    let misplaced = eval(&run, &data, &out, &["--config", bad.to_str().unwrap()]);
    assert!(!misplaced.status.success());
    let stderr = String::from_utf8_lossy(&misplaced.stderr);
    assert!(stderr.contains("render_depth") && stderr.contains("bad.toml"), "{stderr}");
}
