//! End-to-end test of `latentfusion train` as the README runs it: generate the smoke dataset,
//! train configs/smoke.toml on it, check that it learns (issue 3 §6: the mean loss of the last
//! 10% of steps below 0.7× the first 10%), the run directory, and `--resume`.

use std::path::Path;
use std::process::Output;

mod common;
use common::{bin, ok};

fn train(data: &Path, run: &Path, extra: &[&str]) -> Output {
    let mut c = bin();
    c.args(["train", "--config", "configs/smoke.toml", "--data"]).arg(data).arg("--out").arg(run).args(extra);
    c.output().unwrap()
}

fn losses(run: &Path) -> Vec<f64> {
    let text = std::fs::read_to_string(run.join("metrics.jsonl")).unwrap();
    text.lines()
        .map(|l| {
            let m: serde_json::Value = serde_json::from_str(l).unwrap();
            for key in ["step", "loss", "depth", "mask", "lr", "views_per_s", "data_wait_s"] {
                assert!(m[key].is_number(), "{key} missing in {l}");
            }
            m["loss"].as_f64().unwrap()
        })
        .collect()
}

#[test]
fn smoke_config_learns_and_resumes() {
    let tmp = tempfile::tempdir().unwrap();
    let (data, run) = (tmp.path().join("data"), tmp.path().join("run"));
    ok(bin().args(["generate", "--config", "configs/smoke.toml", "--out"]).arg(&data).output().unwrap());
    let text = ok(train(&data, &run, &[]));
    assert!(text.contains("done: steps 0..150"), "{text}");

    let loss = losses(&run);
    assert_eq!(loss.len(), 150);
    let tenth = loss.len() / 10;
    let mean = |l: &[f64]| l.iter().sum::<f64>() / l.len() as f64;
    let (first, last) = (mean(&loss[..tenth]), mean(&loss[loss.len() - tenth..]));
    assert!(last < 0.7 * first, "loss fell only from {first} to {last}");
    for file in ["config.json", "loss.png", "model.safetensors", "checkpoint/state.json", "checkpoint/model-150.bpk"] {
        assert!(run.join(file).is_file(), "{file} missing");
    }
    assert!(run.join("images/step-0000050.png").is_file());
    // keep_last = 2: checkpoints 0 and 50 are pruned.
    let names: Vec<String> = std::fs::read_dir(run.join("checkpoint"))
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|n| n.starts_with("model-"))
        .collect();
    assert_eq!(names.len(), 2, "{names:?}");
    assert!(!run.join("checkpoint/model-0.bpk").exists());

    // Without --resume the finished run is refused; with it, the run goes on from step 150.
    let refused = train(&data, &run, &["--steps", "155"]);
    assert!(!refused.status.success());
    assert!(String::from_utf8_lossy(&refused.stderr).contains("--resume"));
    let text = ok(train(&data, &run, &["--resume", "--steps", "155", "--workers", "2"]));
    assert!(text.contains("steps 150..155"), "{text}");
    let resumed = losses(&run);
    assert_eq!(resumed.len(), 155);
    assert_eq!(resumed[..150], loss[..]);
}

#[test]
fn config_errors_name_the_file_and_the_section() {
    let tmp = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/smoke.toml")).unwrap();
    let config = tmp.path().join("bad.toml");
    std::fs::write(&config, format!("{text}\n[trainer]\nsteps = 1\n")).unwrap();
    let out = bin()
        .args(["train", "--config"])
        .arg(&config)
        .args(["--data", "nowhere", "--out"])
        .arg(tmp.path().join("run"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.contains("bad.toml") && err.contains("trainer"), "{err}");
}
