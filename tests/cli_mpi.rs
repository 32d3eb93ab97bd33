//! `mpirun -np 2 latentfusion train` against the one-process run (cargo feature `mpi`): the same
//! losses and weights, one run directory, resume across process counts, and a killed rank ending
//! the job. Skips with a message when `mpirun` is absent, unless LATENTFUSION_REQUIRE_MPI is set
//! (CI sets it). OpenMPI stays on the loopback interface.
//!
//! Two ranks of one worker run exactly the computation of one process with two workers (each
//! forward pass holds one object, the two gradients are summed once), so those runs agree bit for
//! bit. Against one process with one worker (one forward pass over both objects) they agree to
//! rounding at first; the smoke network amplifies that rounding about tenfold a step (Adam moves
//! parameters whose gradients are near zero by ±lr), as it does between one and two workers.
#![cfg(feature = "mpi")]

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use latentfusion_trainer::train::{Checkpoints, RunConfig, flat_weights, read_metrics};

mod common;
use common::{bin, ok};

/// Relative tolerance of the first steps' losses against one process with one worker.
const ROUNDING: f64 = 1e-6;

fn mpirun_available() -> bool {
    let found = Command::new("mpirun").arg("--version").output().is_ok_and(|o| o.status.success());
    if !found {
        assert!(
            std::env::var_os("LATENTFUSION_REQUIRE_MPI").is_none(),
            "LATENTFUSION_REQUIRE_MPI is set but mpirun is absent"
        );
        eprintln!(
            "skipped: mpirun not found (install openmpi-bin; set LATENTFUSION_REQUIRE_MPI to make this an error)"
        );
    }
    found
}

/// `mpirun -np N latentfusion --quiet train ...`, on loopback only.
fn mpirun(ranks: usize) -> Command {
    let plain = bin();
    let mut c = Command::new("mpirun");
    c.current_dir(env!("CARGO_MANIFEST_DIR")).args(["-np", &ranks.to_string(), "--oversubscribe"]);
    for (key, value) in plain.get_envs() {
        if value.is_none() {
            c.env_remove(key);
        }
    }
    c.env("OMPI_MCA_btl", "self,vader")
        .env("OMPI_MCA_oob_tcp_if_include", "lo")
        .env("OMPI_MCA_btl_tcp_if_include", "lo")
        .env("OMPI_ALLOW_RUN_AS_ROOT", "1")
        .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1");
    c.arg(plain.get_program()).args(plain.get_args());
    c
}

fn train_args(c: &mut Command, config: &Path, data: &Path, run: &Path, steps: u64) {
    c.args(["train", "--config"]).arg(config).arg("--data").arg(data).arg("--out").arg(run);
    c.args(["--steps", &steps.to_string()]);
}

fn one_process(config: &Path, data: &Path, run: &Path, steps: u64, extra: &[&str]) -> Output {
    let mut c = bin();
    train_args(&mut c, config, data, run, steps);
    c.args(extra).output().unwrap()
}

fn ranks(n: usize, config: &Path, data: &Path, run: &Path, steps: u64, extra: &[&str]) -> Output {
    let mut c = mpirun(n);
    train_args(&mut c, config, data, run, steps);
    c.args(extra).output().unwrap()
}

/// The smoke config with checkpoints every `every` steps.
fn config(dir: &Path, every: u64) -> PathBuf {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join("configs/smoke.toml")).unwrap();
    let text = text.replace("checkpoint_every = 50", &format!("checkpoint_every = {every}"));
    let path = dir.join("smoke.toml");
    std::fs::write(&path, text).unwrap();
    path
}

fn losses(run: &Path) -> Vec<(u64, f64)> {
    read_metrics(&run.join("metrics.jsonl")).unwrap().iter().map(|m| (m.step, m.loss)).collect()
}

fn weights(config: &Path, run: &Path, step: u64) -> Vec<f32> {
    let model = RunConfig::load(config).unwrap().model.init(&burn::tensor::Device::flex()).unwrap();
    flat_weights(&Checkpoints::new(run, 10).load_model(model, step).unwrap())
}

/// The same losses at every step (one line each) and the same final weights, bit for bit.
fn assert_same_run(config: &Path, a: &Path, b: &Path, steps: u64) {
    let (la, lb) = (losses(a), losses(b));
    assert_eq!(la.iter().map(|l| l.0).collect::<Vec<_>>(), (1..=steps).collect::<Vec<_>>(), "one line per step");
    assert_eq!(la, lb, "losses of {} and {}", a.display(), b.display());
    assert!(weights(config, a, steps) == weights(config, b, steps), "weights of {} and {}", a.display(), b.display());
}

#[test]
fn two_ranks_train_the_one_process_run_and_resume_across_rank_counts() {
    if !mpirun_available() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let (data, config) = (tmp.path().join("data"), config(tmp.path(), 10));
    ok(bin().args(["generate", "--config", "configs/smoke.toml", "--out"]).arg(&data).output().unwrap());
    let run = |name: &str| tmp.path().join(name);
    let (single, workers, two, mixed) = (run("single"), run("workers"), run("two"), run("mixed"));
    ok(one_process(&config, &data, &single, 3, &[]));
    ok(one_process(&config, &data, &workers, 20, &["--workers", "2"]));
    let text = ok(ranks(2, &config, &data, &two, 20, &[]));
    assert_eq!(text.matches("done: steps 0..20").count(), 1, "rank 0 alone reports: {text}");
    assert_same_run(&config, &workers, &two, 20);
    for ((step, a), (_, b)) in losses(&single).iter().zip(losses(&two)) {
        assert!((a - b).abs() <= ROUNDING * a, "step {step}: one worker {a}, two ranks {b}");
    }
    let metrics = read_metrics(&two.join("metrics.jsonl")).unwrap();
    assert!(metrics.iter().all(|m| m.allreduce_s > 0.0), "allreduce_s is timed");
    // views/s counts the global batch: 2 objects x (4 + 4) views a step.
    assert!(metrics.iter().all(|m| (m.views_per_s * m.step_s - 16.0).abs() < 1e-6), "{:?}", metrics[0]);
    let names: Vec<String> = std::fs::read_dir(two.join("checkpoint"))
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    assert_eq!(names.iter().filter(|n| n.starts_with("model-")).count(), 2, "{names:?}");

    // 10 steps in one process, then 10 more with 2 ranks.
    ok(one_process(&config, &data, &mixed, 10, &["--workers", "2"]));
    let text = ok(ranks(2, &config, &data, &mixed, 20, &["--resume"]));
    assert!(text.contains("steps 10..20"), "{text}");
    assert_same_run(&config, &workers, &mixed, 20);
}

/// The OpenMPI rank of process `pid`, from its environment.
fn rank_of(pid: u32) -> Option<String> {
    let env = std::fs::read(format!("/proc/{pid}/environ")).ok()?;
    env.split(|&b| b == 0)
        .find_map(|kv| kv.strip_prefix(b"OMPI_COMM_WORLD_RANK=").map(|v| String::from_utf8_lossy(v).into_owned()))
}

/// The processes started by mpirun `parent` (its children), with their ranks.
fn ranks_of(parent: u32) -> Vec<(u32, String)> {
    let parent_of = |pid: u32| {
        let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
        status.lines().find_map(|l| l.strip_prefix("PPid:")).and_then(|p| p.trim().parse::<u32>().ok())
    };
    let pids = std::fs::read_dir("/proc").unwrap().filter_map(|e| e.ok()?.file_name().to_str()?.parse::<u32>().ok());
    pids.filter(|&p| parent_of(p) == Some(parent)).filter_map(|p| Some((p, rank_of(p)?))).collect()
}

/// Starts 2 ranks on a long run, sends `signal` to rank 1 once checkpoint 4 exists, and returns
/// mpirun's exit status (within 60 s of the signal) and its stdout.
fn signal_rank_1(config: &Path, data: &Path, run: &Path, signal: &str) -> (std::process::ExitStatus, String) {
    let mut c = mpirun(2);
    train_args(&mut c, config, data, run, 10_000);
    let mut job = c.stdout(Stdio::piped()).stderr(Stdio::null()).spawn().unwrap();
    let checkpoints = Checkpoints::new(run, 2);
    let deadline = Instant::now() + Duration::from_secs(120);
    while checkpoints.latest().ok().flatten().is_none_or(|s| s.step < 4) {
        assert!(Instant::now() < deadline, "no checkpoint at step 4 within 2 minutes");
        std::thread::sleep(Duration::from_millis(100));
    }
    let (rank1, _) = ranks_of(job.id()).into_iter().find(|(_, r)| r == "1").expect("rank 1 is a child of mpirun");
    Command::new("kill").args([signal, &rank1.to_string()]).status().unwrap();
    let signalled = Instant::now();
    let status = loop {
        if let Some(status) = job.try_wait().unwrap() {
            break status;
        }
        assert!(signalled.elapsed() < Duration::from_secs(60), "mpirun still running 60 s after {signal}");
        std::thread::sleep(Duration::from_millis(100));
    };
    let mut stdout = String::new();
    std::io::Read::read_to_string(&mut job.stdout.take().unwrap(), &mut stdout).unwrap();
    (status, stdout)
}

#[test]
fn a_killed_rank_ends_the_job_and_the_run_resumes_from_its_last_checkpoint() {
    if !mpirun_available() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let (data, config, run) = (tmp.path().join("data"), config(tmp.path(), 2), tmp.path().join("run"));
    ok(bin().args(["generate", "--config", "configs/smoke.toml", "--out"]).arg(&data).output().unwrap());
    let (status, _) = signal_rank_1(&config, &data, &run, "-KILL");
    assert!(!status.success(), "mpirun exited 0 after a rank was killed");
    let last = Checkpoints::new(&run, 2).latest().unwrap().expect("a checkpoint survives").step;
    let text = ok(one_process(&config, &data, &run, last + 2, &["--resume"]));
    assert!(text.contains(&format!("steps {last}..{}", last + 2)), "{text}");
}

#[test]
fn a_signal_on_one_rank_and_a_diverging_loss_stop_every_rank_at_the_same_step() {
    if !mpirun_available() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let (data, config, run) = (tmp.path().join("data"), config(tmp.path(), 2), tmp.path().join("run"));
    ok(bin().args(["generate", "--config", "configs/smoke.toml", "--out"]).arg(&data).output().unwrap());

    // SIGTERM (a scheduler's pre-emption) to rank 1 alone: both stop after the same step, rank 0
    // saves a checkpoint there, and the job exits non-zero.
    let (status, stdout) = signal_rank_1(&config, &data, &run, "-TERM");
    assert!(!status.success() && stdout.contains("interrupted: steps 0.."), "{status}: {stdout}");
    let checkpoints = Checkpoints::new(&run, 2);
    let last = losses(&run).last().expect("steps were logged").0;
    assert_eq!(checkpoints.latest().unwrap().unwrap().step, last, "a checkpoint at the step where both stopped");

    // A diverging loss: every rank fails at the same step; the checkpoint before it stays.
    let diverging = tmp.path().join("diverging.toml");
    let text = std::fs::read_to_string(&config).unwrap().replace("lr = 1e-3", "lr = 1e30");
    std::fs::write(&diverging, text.replace("checkpoint_every = 2", "checkpoint_every = 1")).unwrap();
    let out = ranks(2, &diverging, &data, &tmp.path().join("nan"), 50, &[]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    // A rank that went on alone would wait forever in the next all-reduce: returning at all shows
    // that both stopped at the same step. Rank 0 alone reports it.
    let failed: Vec<&str> = err.lines().filter(|l| l.contains("non-finite")).collect();
    assert_eq!(failed.len(), 1, "{err}");
    let step: u64 = failed[0].split("step ").nth(1).and_then(|s| s.split(':').next()).unwrap().parse().unwrap();
    let kept = Checkpoints::new(&tmp.path().join("nan"), 2).latest().unwrap().unwrap().step;
    assert_eq!(kept, step - 1, "{err}");
}
