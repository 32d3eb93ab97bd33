//! End-to-end test of `latentfusion train` as the README runs it: generate the smoke dataset,
//! train configs/smoke.toml on it, check that it learns (the mean loss of the last
//! 10% of steps below 0.7× the first 10%), the run directory, and `--resume`.

use std::path::Path;
use std::process::Output;

mod common;
use common::{bin, ok};
#[path = "common/slow.rs"]
mod slow;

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
    if !slow::slow_tests_enabled("smoke_config_learns_and_resumes") {
        return;
    }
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

#[test]
fn dry_run_checks_every_shipped_config_and_writes_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    // 32 views: as many as the paper configs sample (16 + 16, 8 + 24).
    let generate = ["generate", "--config", "configs/smoke.toml", "--objects", "2", "--views", "32", "--out"];
    ok(bin().args(generate).arg(&data).output().unwrap());
    let before: Vec<_> = std::fs::read_dir(&data).unwrap().map(|e| e.unwrap().path()).collect();
    for (config, parameters) in [
        ("configs/paper-128.toml", "72,565,826 parameters"),
        ("configs/original-256.toml", " parameters"),
        ("configs/cpu-small.toml", "77,698 parameters"),
        ("configs/cpu-medium.toml", "86,738 parameters"),
        ("configs/smoke.toml", " parameters"),
    ] {
        let text = ok(bin().args(["train", "--dry-run", "--config", config, "--data"]).arg(&data).output().unwrap());
        assert!(text.contains(parameters), "{config}: {text}");
        for line in ["step: ", "memory per worker", "2 objects (2 for training), 64 views", "nothing trained"] {
            assert!(text.contains(line), "{config}: no {line:?} in {text}");
        }
    }
    let paper = ok(bin()
        .args(["train", "--dry-run", "--config", "configs/paper-128.toml", "--data"])
        .arg(&data)
        .output()
        .unwrap());
    assert!(paper.contains("20 objects x (16 + 16) views = 640 views"), "{paper}");
    let after: Vec<_> = std::fs::read_dir(&data).unwrap().map(|e| e.unwrap().path()).collect();
    assert_eq!(before, after, "the dry run wrote into the data folder");

    // Too few views for the config is found before any training.
    let few = tmp.path().join("few");
    ok(bin()
        .args(["generate", "--config", "configs/smoke.toml", "--objects", "1", "--views", "8", "--out"])
        .arg(&few)
        .output()
        .unwrap());
    let out =
        bin().args(["train", "--dry-run", "--config", "configs/paper-128.toml", "--data"]).arg(&few).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("32"), "{err}");
}

#[test]
fn an_unreadable_shard_is_skipped_and_named_in_the_summary() {
    let tmp = tempfile::tempdir().unwrap();
    let (data, run) = (tmp.path().join("data"), tmp.path().join("run"));
    let generate = ["generate", "--config", "configs/smoke.toml", "--objects", "2", "--out"];
    ok(bin().args(generate).arg(&data).output().unwrap());
    // A second shard cut short, without its index: the index is rebuilt from the tar, which fails.
    let tar = std::fs::read(data.join("shard-000000.tar")).unwrap();
    std::fs::write(data.join("shard-000001.tar"), &tar[..tar.len() / 2]).unwrap();
    let text = ok(train(&data, &run, &["--steps", "2"]));
    assert!(text.contains("done: steps 0..2"), "{text}");
    assert!(text.contains("skipped unreadable shard") && text.contains("shard-000001.tar"), "{text}");
    assert!(!text.contains("shard-000000.tar"), "the readable shard is not listed: {text}");
}

#[cfg(not(feature = "mpi"))]
#[test]
fn a_build_without_mpi_refuses_to_be_one_of_several_processes() {
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    for var in ["OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "SLURM_STEP_NUM_TASKS"] {
        let out = bin()
            .env(var, "2")
            .args(["train", "--config", "configs/smoke.toml", "--data", "nowhere", "--out"])
            .arg(&run)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && err.contains("--features mpi"), "{var}: {err}");
        assert!(!run.exists(), "{var}: the refused run wrote {}", run.display());
    }
}

/// The settings of a config file: its lines without comments and blank lines.
fn settings(path: &str) -> Vec<String> {
    let text = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join(path)).unwrap();
    let lines = text.lines().map(|line| line.split('#').next().unwrap_or("").trim().to_string());
    lines.filter(|line| !line.is_empty()).collect()
}

#[test]
fn the_shipped_model_s_config_holds_the_settings_of_cpu_medium() {
    // README: `train --config configs/cpu-medium.toml` reproduces models/default.safetensors.
    let (shipped, scale) = (settings("models/default.toml"), settings("configs/cpu-medium.toml"));
    assert!(shipped.iter().any(|line| line == "steps = 10000"), "{shipped:?}");
    assert_eq!(shipped, scale, "models/default.toml and configs/cpu-medium.toml differ");
}
