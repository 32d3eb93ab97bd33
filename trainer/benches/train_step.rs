//! Training step time of the LatentFusion network: Burn on Flex (CPU) against the same
//! architecture in PyTorch (scripts/bench_train_torch.py), side by side in one run at the same thread
//! count, with peak memory and an optional per-stage profile. One step is the trainer's own
//! (`batch_gradients` + Adam): encode V_in input views, render V_out target views, L1 depth + BCE mask
//! on the targets (paper §3.4), backward, Adam (paper §4: lr 1e-3, β (0.9, 0.999)).
//!
//! Run: `bash scripts/setup_torch.sh && cargo bench -p latentfusion-trainer --bench train_step --
//! [--config paper-128|cpu-small|smoke|PATH.toml] [--threads 2] [--warmup 2] [--steps 5] [--objects 1]
//! [--views-in 2] [--views-out 2] [--seed 0] [--profile] [--parity] [--no-torch]`. The PyTorch side
//! is skipped with a message when its venv is missing (TORCH_PYTHON: another interpreter).
//!
//! Both sides run in fresh subprocesses (this binary with `--worker SPEC`, and Python), so each peak
//! RSS is its own: they read the same spec JSON (the model config, cameras, optimizer) and the same
//! f32 image file from bench-out/. `--parity` also hands the Burn model's initial weights to PyTorch
//! and checks that the first step's losses agree. `--profile` times the stages of the timed steps from
//! inside the trainer (the `latentfusion::stage` tracing spans of `LatentFusion::encode`/`render` and
//! of the loss and backward). Writes bench-out/train_step.json.

use std::alloc::{GlobalAlloc, Layout};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use burn::module::Module;
use burn::optim::ModuleOptimizer;
use burn::tensor::Device;
use clap::Parser;
use glam::{Quat, Vec3};
use latentfusion_core::fsutil::write_atomic;
use latentfusion_core::rotation::random_rotation;
use latentfusion_core::seed::{self, Rng};
use latentfusion_core::{Intrinsics, Rigid, Viewport};
use latentfusion_trainer::config::LatentFusionConfig;
use latentfusion_trainer::data::{Batch, ViewArrays};
use latentfusion_trainer::latentfusion::LatentFusion;
use latentfusion_trainer::train::{
    DepthLoss, LossConfig, Objective, RunConfig, TrainConfig, adam, batch_gradients, export_safetensors, init_model,
};
use rand::Rng as _;
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};
use tracing::span::Id;
use tracing::{Subscriber, debug_span};
use tracing_subscriber::layer::{Context, Layer, SubscriberExt};
use tracing_subscriber::registry::LookupSpan;

/// The allocator of the `latentfusion` binary, so that the step is timed as `latentfusion train` runs
/// it, counting the buffers of at least [`BUFFER_BYTES`]: every op that writes a fresh output tensor
/// allocates one, so their number per step is a lower bound on the ops of a step.
#[global_allocator]
static ALLOCATOR: Counting = Counting(mimalloc::MiMalloc);

/// Allocations of at least this many bytes count as tensor buffers.
const BUFFER_BYTES: usize = 4096;

/// Buffers of at least [`BUFFER_BYTES`] allocated so far, and their bytes.
static BUFFERS: AtomicU64 = AtomicU64::new(0);
static BUFFER_TOTAL: AtomicU64 = AtomicU64::new(0);

/// mimalloc with a count of the large allocations.
struct Counting(mimalloc::MiMalloc);

// SAFETY: every call is forwarded unchanged to mimalloc; the counters only observe the sizes.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count(layout.size());
        // SAFETY: the caller's contract is mimalloc's.
        unsafe { self.0.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count(layout.size());
        // SAFETY: as above.
        unsafe { self.0.alloc_zeroed(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: as above.
        unsafe { self.0.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count(new_size);
        // SAFETY: as above.
        unsafe { self.0.realloc(ptr, layout, new_size) }
    }
}

#[inline]
fn count(size: usize) {
    if size >= BUFFER_BYTES {
        BUFFERS.fetch_add(1, Ordering::Relaxed);
        BUFFER_TOTAL.fetch_add(size as u64, Ordering::Relaxed);
    }
}

/// (buffers, bytes) allocated so far.
fn buffers() -> (u64, u64) {
    (BUFFERS.load(Ordering::Relaxed), BUFFER_TOTAL.load(Ordering::Relaxed))
}

/// The profiled stages, in order (the same names as bench_train_torch.py's STAGES): the
/// `latentfusion::stage` spans of the trainer, and the optimizer step timed here.
const STAGES: [&str; 11] = [
    "g_pix",
    "p_up+g_cam",
    "T_c->o",
    "g_obj+fusion",
    "h_obj",
    "T_o->c",
    "h_cam",
    "p_down+h_pix+heads",
    "loss",
    "backward",
    "optimizer",
];

/// The tracing target of the trainer's stage spans.
const STAGE_TARGET: &str = "latentfusion::stage";

/// The seed stream of the bench's images and cameras.
const DATA_STREAM: u64 = 3;

/// Relative difference allowed between the two sides' first-step losses with `--parity`.
const PARITY_TOLERANCE: f64 = 1e-6;

/// Training step time of the LatentFusion network, Burn on Flex against PyTorch in the same run.
#[derive(Parser, Debug)]
#[command(name = "train_step")]
struct Args {
    /// The `[model]` of configs/NAME.toml, or of a config file.
    #[arg(long = "config", default_value = "paper-128")]
    preset: String,
    /// Threads of each side (rayon; OpenMP and MKL for PyTorch).
    #[arg(long, default_value_t = 2, value_parser = positive)]
    threads: usize,
    /// Untimed steps first.
    #[arg(long, default_value_t = 2)]
    warmup: usize,
    /// Timed steps (the median is reported).
    #[arg(long, default_value_t = 5, value_parser = positive)]
    steps: usize,
    /// Objects per batch.
    #[arg(long, default_value_t = 1, value_parser = positive)]
    objects: usize,
    /// Input views per object.
    #[arg(long, default_value_t = 2, value_parser = positive)]
    views_in: usize,
    /// Target views per object.
    #[arg(long, default_value_t = 2, value_parser = positive)]
    views_out: usize,
    /// Seed of the weights, images and cameras.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Per-stage times of the timed steps.
    #[arg(long)]
    profile: bool,
    /// Run the Burn steps inside the rayon pool: every op's parallel parts then start on the stack of
    /// the op, so that a sampling profiler attributes them (docs/performance.md).
    #[arg(long)]
    in_pool: bool,
    /// Start PyTorch from the Burn model's weights and compare the losses of every step.
    #[arg(long)]
    parity: bool,
    /// Burn only.
    #[arg(long)]
    no_torch: bool,
    /// Passed by `cargo bench`.
    #[arg(long, hide = true)]
    bench: bool,
    /// Internal: run the Burn side of the spec file SPEC.
    #[arg(long, hide = true, value_name = "SPEC")]
    worker: Option<PathBuf>,
}

/// What both sides run: written by the parent as bench-out/train_step.spec.json.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Spec {
    preset: String,
    config: LatentFusionConfig,
    objects: usize,
    views_in: usize,
    views_out: usize,
    warmup: usize,
    steps: usize,
    threads: usize,
    seed: u64,
    optimizer: OptimizerSpec,
    loss: LossSpec,
    cameras: CameraRoles,
    data: DataSpec,
    /// Where the Burn worker exports its initial weights and PyTorch loads them (`--parity`).
    weights: Option<PathBuf>,
    profile: bool,
    in_pool: bool,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct OptimizerSpec {
    lr: f64,
    betas: [f64; 2],
    epsilon: f64,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct LossSpec {
    depth_weight: f64,
    mask_weight: f64,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct CameraRoles {
    input: Cameras,
    target: Cameras,
}

/// Full-frame K, object-to-camera R (rows) and t, zoom viewport of each view, object-major.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Cameras {
    intrinsics: Vec<[[f32; 3]; 3]>,
    rotation: Vec<[[f32; 3]; 3]>,
    translation: Vec<[f32; 3]>,
    viewport: Vec<[f32; 4]>,
}

/// The image file (next to the spec) and its arrays, stored one after another as little-endian f32.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct DataSpec {
    file: String,
    arrays: Vec<ArraySpec>,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ArraySpec {
    name: String,
    shape: Vec<usize>,
}

/// A count of at least 1.
fn positive(text: &str) -> Result<usize, String> {
    match text.parse::<usize>() {
        Ok(0) => Err("must be at least 1".into()),
        Ok(n) => Ok(n),
        Err(e) => Err(e.to_string()),
    }
}

fn main() {
    let args = Args::parse();
    let outcome = match &args.worker {
        Some(spec) => burn_worker(spec).map(|result| println!("{result}")),
        None => bench(&args),
    };
    if let Err(e) = outcome {
        eprintln!("train_step: {e}");
        std::process::exit(1);
    }
}

/// The `[model]` section of `configs/NAME.toml` (the file a user edits), or of the file at `name`.
fn preset(name: &str) -> Result<LatentFusionConfig, String> {
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs").join(format!("{name}.toml"));
    let path = if shipped.is_file() { shipped } else { PathBuf::from(name) };
    RunConfig::load(&path).map(|c| c.model).map_err(|e| format!("--config {name}: {e}"))
}

// ------------------------------------------------------------------------------------------ parent

/// Writes the spec and data, runs both sides, prints the comparison and writes the report.
fn bench(args: &Args) -> Result<(), String> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let out = root.join("bench-out");
    let config = preset(&args.preset)?;
    config.parts().map_err(|e| e.to_string())?;
    let spec_path = out.join("train_step.spec.json");
    let spec = write_inputs(args, config, &out, &spec_path)?;
    println!(
        "train step: {} ({} px, {}³ voxels, {} fusion), {} object(s) x ({} input + {} target) views, {} threads, \
         {} warm-up + {} timed steps",
        spec.preset,
        spec.config.image_size,
        spec.config.voxels,
        format!("{:?}", spec.config.fusion).to_lowercase(),
        spec.objects,
        spec.views_in,
        spec.views_out,
        spec.threads,
        spec.warmup,
        spec.steps
    );
    let load_before = load_average();
    println!("load average (1, 5, 15 min) before: {load_before}");
    let exe = std::env::current_exe().map_err(|e| format!("current_exe: {e}"))?;
    let mut burn = Command::new(exe);
    burn.arg("--worker").arg(&spec_path).env("RAYON_NUM_THREADS", spec.threads.to_string());
    let burn = run_json(burn, "the Burn worker")?;
    let torch = match (!args.no_torch, torch_python(&root)) {
        (false, _) => json!({"skipped": "--no-torch"}),
        (true, None) => {
            println!(
                "PyTorch side skipped: no torch venv. Install it with `bash scripts/setup_torch.sh` \
                 (or set TORCH_PYTHON to a python with torch and numpy)."
            );
            json!({"skipped": "no torch venv: run bash scripts/setup_torch.sh"})
        }
        (true, Some(python)) => {
            let threads = spec.threads.to_string();
            let mut cmd = Command::new(python);
            cmd.arg(root.join("scripts/bench_train_torch.py")).arg("--spec").arg(&spec_path);
            cmd.env("OMP_NUM_THREADS", &threads).env("MKL_NUM_THREADS", &threads);
            run_json(cmd, "bench_train_torch.py").unwrap_or_else(|e| json!({"skipped": e}))
        }
    };
    if let Some(weights) = &spec.weights {
        let _ = std::fs::remove_file(weights);
    }
    let load_after = load_average();
    println!("load average (1, 5, 15 min) after: {load_after} (on {} cores)", num_cores());
    let checks = report(&spec, &burn, &torch);
    let report = json!({"preset": spec.preset, "config": spec.config, "objects": spec.objects,
        "views_in": spec.views_in, "views_out": spec.views_out, "threads": spec.threads, "warmup": spec.warmup,
        "steps": spec.steps, "burn": burn, "torch": torch, "checks": checks,
        "load_average": {"before": load_before, "after": load_after, "cores": num_cores()}});
    let path = out.join("train_step.json");
    let text = serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?;
    write_atomic(&path, text.as_bytes()).map_err(|e| format!("{}: {e}", path.display()))?;
    println!("report: {}", path.display());
    match checks["failed"].as_array().filter(|f| !f.is_empty()) {
        Some(failed) => Err(format!("checks failed: {failed:?}")),
        None => Ok(()),
    }
}

/// The 1, 5 and 15 minute load averages of the machine (`/proc/loadavg`), or "unknown".
fn load_average() -> String {
    let text = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    let fields: Vec<&str> = text.split_whitespace().take(3).collect();
    if fields.len() == 3 { fields.join(" ") } else { "unknown".into() }
}

/// Logical cores of the machine.
fn num_cores() -> usize {
    std::thread::available_parallelism().map_or(1, usize::from)
}

/// Runs `cmd` (stderr passed through) and parses the last line of its stdout as JSON.
fn run_json(mut cmd: Command, what: &str) -> Result<Value, String> {
    let output = cmd.stderr(Stdio::inherit()).output().map_err(|e| format!("{what}: {e}"))?;
    if !output.status.success() {
        return Err(format!("{what} failed ({})", output.status));
    }
    let text = String::from_utf8_lossy(&output.stdout);
    let last = text.lines().last().unwrap_or_default();
    serde_json::from_str(last).map_err(|e| format!("{what}: unreadable result {last:?}: {e}"))
}

/// The PyTorch interpreter: TORCH_PYTHON, else the venv of scripts/setup_torch.sh.
fn torch_python(root: &Path) -> Option<PathBuf> {
    let venv = std::env::var_os("TORCH_VENV").map(PathBuf::from).unwrap_or_else(|| root.join(".venv-torch"));
    let python = std::env::var_os("TORCH_PYTHON").map(PathBuf::from).unwrap_or_else(|| venv.join("bin/python"));
    python.exists().then_some(python)
}

/// The seeded batch: images into bench-out/train_step.data.f32, cameras and settings into the spec.
fn write_inputs(args: &Args, config: LatentFusionConfig, out: &Path, spec_path: &Path) -> Result<Spec, String> {
    let (b, s) = (args.objects, config.image_size);
    let mut rng = seed::rng(args.seed, &[DATA_STREAM]);
    let (input, target) = (b * args.views_in, b * args.views_out);
    let [input_color, input_mask, input_depth] = images(&mut rng, input, s);
    let [_, target_mask, target_depth] = images(&mut rng, target, s);
    let cameras = CameraRoles { input: cameras(&mut rng, input, &config), target: cameras(&mut rng, target, &config) };
    let arrays = [
        ("input_color", args.views_in, 3, input_color),
        ("input_mask", args.views_in, 1, input_mask),
        ("input_depth", args.views_in, 1, input_depth),
        ("target_mask", args.views_out, 1, target_mask),
        ("target_depth", args.views_out, 1, target_depth),
    ];
    let bytes: Vec<u8> = arrays.iter().flat_map(|a| a.3.iter().flat_map(|v| v.to_le_bytes())).collect();
    let data_path = out.join("train_step.data.f32");
    write_atomic(&data_path, &bytes).map_err(|e| format!("{}: {e}", data_path.display()))?;
    let arrays = arrays.iter().map(|(name, v, c, _)| ArraySpec { name: (*name).into(), shape: vec![b, *v, *c, s, s] });
    let paper = TrainConfig::paper();
    let spec = Spec {
        preset: args.preset.clone(),
        config,
        objects: b,
        views_in: args.views_in,
        views_out: args.views_out,
        warmup: args.warmup,
        steps: args.steps,
        threads: args.threads,
        seed: args.seed,
        optimizer: OptimizerSpec { lr: paper.lr, betas: paper.betas, epsilon: paper.epsilon },
        loss: LossSpec { depth_weight: paper.loss.depth_weight, mask_weight: paper.loss.mask_weight },
        cameras,
        data: DataSpec { file: "train_step.data.f32".into(), arrays: arrays.collect() },
        weights: args.parity.then(|| out.join("train_step.init.safetensors")),
        profile: args.profile,
        in_pool: args.in_pool,
    };
    let text = serde_json::to_string(&spec).map_err(|e| e.to_string())?;
    write_atomic(spec_path, text.as_bytes()).map_err(|e| format!("{}: {e}", spec_path.display()))?;
    Ok(spec)
}

/// `n` views of side `s` as [colour, mask, depth]: a disc mask (±1) of random centre and radius,
/// colour U(−1, 1) on it and 0 off it, normalised depth U(−1, 1) on it and −1 (background) off it.
fn images(rng: &mut Rng, n: usize, s: usize) -> [Vec<f32>; 3] {
    let (mut color, mut mask, mut depth) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..n {
        let side = s as f32;
        let (cx, cy) = (rng.random_range(0.4..0.6) * side, rng.random_range(0.4..0.6) * side);
        let radius = rng.random_range(0.25..0.4) * side;
        let inside: Vec<bool> =
            (0..s * s).map(|p| ((p % s) as f32 + 0.5 - cx).hypot((p / s) as f32 + 0.5 - cy) < radius).collect();
        for _ in 0..3 {
            color.extend(inside.iter().map(|&i| if i { rng.random_range(-1.0..1.0) } else { 0.0 }));
        }
        mask.extend(inside.iter().map(|&i| if i { 1.0 } else { -1.0 }));
        depth.extend(inside.iter().map(|&i| if i { rng.random_range(-1.0..1.0) } else { -1.0 }));
    }
    [color, mask, depth]
}

/// `n` cameras of the original's full-frame K at random rotations, the object 2–3 units away and off
/// the optical axis by up to 10 %, with the zoom viewport of the config's crop size and camera_dist.
fn cameras(rng: &mut Rng, n: usize, config: &LatentFusionConfig) -> Cameras {
    let k = Intrinsics::ORIGINAL;
    let mut cams = Cameras { intrinsics: vec![], rotation: vec![], translation: vec![], viewport: vec![] };
    for _ in 0..n {
        let z = rng.random_range(2.0..3.0);
        let t = Vec3::new(rng.random_range(-0.1..0.1) * z, rng.random_range(-0.1..0.1) * z, z);
        let pose = Rigid::from_quat(random_rotation(rng), t);
        let vp = Viewport::zoom(&k, t, config.image_size as u32, config.camera_dist as f32);
        cams.intrinsics.push(k.k());
        cams.rotation.push(pose.rotation_rows());
        cams.translation.push(t.to_array());
        cams.viewport.push([vp.x0, vp.y0, vp.x1, vp.y1]);
    }
    cams
}

// ------------------------------------------------------------------------------------------ report

/// Prints the comparison table (and the profile); returns the checks with the names of failed ones.
fn report(spec: &Spec, burn: &Value, torch: &Value) -> Value {
    let num = |v: &Value, key: &str| v[key].as_f64();
    println!(
        "{:<6} {:>12} {:>9} {:>9} {:>9} {:>10} {:>9} {:>12}",
        "side", "step s (med)", "min s", "peak MB", "base MB", "peak-base", "cpu/wall", "parameters"
    );
    for (name, side) in [("burn", burn), ("torch", torch)] {
        let Some(median) = num(side, "median_s") else {
            println!("{name:<6} {}", side.get("skipped").unwrap_or(side));
            continue;
        };
        let field = |key: &str| num(side, key).unwrap_or(f64::NAN);
        let (peak, base, cpu) = (field("peak_mb"), field("base_mb"), field("cpu_per_wall"));
        println!(
            "{name:<6} {median:>12.3} {:>9.3} {peak:>9.0} {base:>9.0} {:>10.0} {cpu:>9.2} {:>12}",
            field("min_s"),
            peak - base,
            side["params"]
        );
        if cpu < 0.8 * spec.threads as f64 {
            println!(
                "       ({name}: cpu/wall {cpu:.2} is below 0.8 x {} threads: another process competed for the cores)",
                spec.threads
            );
        }
    }
    if let (Some(n), Some(mb)) = (num(burn, "buffers_per_step"), num(burn, "buffer_mb_per_step")) {
        println!(
            "burn: {n:.0} tensor buffers (>= {BUFFER_BYTES} bytes, one per op writing a fresh output) a step, {mb:.0} MB"
        );
    }
    let mut failed = Vec::new();
    let mut checks = json!({});
    if let (Some(b), Some(t)) = (num(burn, "median_s"), num(torch, "median_s")) {
        let memory = num(burn, "peak_mb").zip(num(torch, "peak_mb")).map(|(mb_burn, mb_torch)| mb_burn / mb_torch);
        println!(
            "burn / torch: {:.2}x step time (targets in docs/performance.md), {:.2}x peak memory",
            b / t,
            memory.unwrap_or(f64::NAN)
        );
        checks["step_ratio"] = json!(b / t);
        checks["peak_memory_ratio"] = json!(memory);
        let same = burn["params"] == torch["params"];
        println!(
            "parameter counts {}: burn {} torch {}",
            if same { "equal" } else { "DIFFER" },
            burn["params"],
            torch["params"]
        );
        checks["params_equal"] = json!(same);
        if !same {
            failed.push("params_equal");
        }
        if spec.weights.is_some() && !parity(burn, torch, &mut checks) {
            failed.push("parity");
        }
        print_profile(burn, Some(torch));
    } else {
        print_profile(burn, None);
    }
    checks["failed"] = json!(failed);
    checks
}

/// Compares the per-step losses of the two sides trained from the same weights; true when the first
/// step's losses agree to [`PARITY_TOLERANCE`].
fn parity(burn: &Value, torch: &Value, checks: &mut Value) -> bool {
    let losses =
        |v: &Value| -> Vec<f64> { v["losses"].as_array().into_iter().flatten().filter_map(Value::as_f64).collect() };
    let rel: Vec<f64> =
        losses(burn).iter().zip(losses(torch)).map(|(b, t)| (b - t).abs() / t.abs().max(1e-12)).collect();
    println!("parity (same initial weights): loss per step, burn vs torch");
    for (i, (b, t)) in losses(burn).iter().zip(losses(torch)).enumerate() {
        println!("  step {:>2}: {b:.7} {t:.7} (rel. diff {:.1e})", i + 1, rel[i]);
    }
    let ok = rel.first().is_some_and(|&r| r < PARITY_TOLERANCE);
    checks["parity_rel_diff"] = json!(rel);
    ok
}

/// The per-stage medians in ms and % of each side's step, and burn / torch per stage.
fn print_profile(burn: &Value, torch: Option<&Value>) {
    let stages = |v: &Value| -> Option<Vec<f64>> { STAGES.iter().map(|s| v["profile"][*s].as_f64()).collect() };
    let Some(b) = stages(burn) else { return };
    let t = torch.and_then(stages);
    let (bt, tt) = (b.iter().sum::<f64>(), t.as_ref().map(|t| t.iter().sum::<f64>()));
    println!("profile (median ms per stage; Burn: the {} timed steps, PyTorch: as many extra steps):", burn["steps"]);
    println!("  {:<20} {:>10} {:>6} {:>10} {:>6} {:>8}", "stage", "burn ms", "%", "torch ms", "%", "ratio");
    for (i, stage) in STAGES.iter().chain(["total"].iter()).enumerate() {
        let (bs, ts) = if i < STAGES.len() { (b[i], t.as_ref().map(|t| t[i])) } else { (bt, tt) };
        let torch_cols = match (ts, tt) {
            (Some(ts), Some(tt)) => format!("{:>10.1} {:>6.1} {:>7.2}x", ts * 1e3, 100.0 * ts / tt, bs / ts),
            _ => String::new(),
        };
        println!("  {stage:<20} {:>10.1} {:>6.1} {torch_cols}", bs * 1e3, 100.0 * bs / bt);
    }
}

// ------------------------------------------------------------------------------------------ Burn worker

/// The Burn side in its own process: seeded init, `warmup + steps` trainer steps, peak RSS, and with
/// `profile` the stage spans of the timed steps.
fn burn_worker(spec_path: &Path) -> Result<Value, String> {
    latentfusion_trainer::allocator::keep_freed_pages();
    let text = std::fs::read_to_string(spec_path).map_err(|e| format!("{}: {e}", spec_path.display()))?;
    let spec: Spec = serde_json::from_str(&text).map_err(|e| format!("{}: {e}", spec_path.display()))?;
    // RAYON_NUM_THREADS is set by the parent; this only matters when the worker is run by hand.
    let _ = rayon::ThreadPoolBuilder::new().num_threads(spec.threads).build_global();
    let stages = StageTimes::default();
    if spec.profile {
        let subscriber = tracing_subscriber::registry().with(stages.clone());
        tracing::subscriber::set_global_default(subscriber).map_err(|e| format!("stage spans: {e}"))?;
    }
    let base_mb = status_mb("VmRSS");
    let device = Device::flex().autodiff();
    let mut model = init_model(&spec.config, spec.seed, &device).map_err(|e| e.to_string())?;
    if let Some(path) = &spec.weights {
        export_safetensors(&model, path).map_err(|e| e.to_string())?;
    }
    let batch = load_batch(spec_path, &spec)?;
    let objective = Objective {
        loss: LossConfig {
            depth: DepthLoss::L1,
            depth_weight: spec.loss.depth_weight,
            mask_weight: spec.loss.mask_weight,
            input_views: false,
            ..LossConfig::default()
        },
        input_depth: spec.config.input_depth,
    };
    let o = &spec.optimizer;
    let mut optim = adam(&TrainConfig { lr: o.lr, betas: o.betas, epsilon: o.epsilon, ..TrainConfig::paper() });
    let devices = [device.clone()];
    let (mut seconds, mut losses, mut cpu, mut profile) = (Vec::new(), Vec::new(), 0.0, Vec::new());
    let mut allocated = Vec::new();
    let pool = rayon::ThreadPoolBuilder::new().num_threads(spec.threads).build().map_err(|e| e.to_string())?;
    for step in 0..spec.warmup + spec.steps {
        stages.take();
        let (start, start_cpu, start_buffers) = (Instant::now(), cpu_seconds(), buffers());
        let run = |model: LatentFusion, optim: &mut ModuleOptimizer| {
            let (grads, terms) = batch_gradients(&model, &batch, &devices, 1, &objective, step as u64);
            (debug_span!(target: STAGE_TARGET, "optimizer").in_scope(|| optim.step(o.lr, model, grads)), terms)
        };
        let (next, terms) = match spec.in_pool {
            true => pool.install(|| run(model, &mut optim)),
            false => run(model, &mut optim),
        };
        model = next;
        seconds.push(start.elapsed().as_secs_f64());
        losses.push(terms.total);
        if step >= spec.warmup {
            cpu += cpu_seconds() - start_cpu;
            profile.push(stages.take());
            let (n, bytes) = buffers();
            allocated.push((n - start_buffers.0, bytes - start_buffers.1));
        }
        eprintln!("[burn] step {}: {:.3} s, loss {:.6}", step + 1, seconds[step], terms.total);
    }
    let peak_mb = status_mb("VmHWM");
    let timed = seconds[spec.warmup..].to_vec();
    let stage = |name: &str| median(&profile.iter().map(|p| p.get(name).copied().unwrap_or(0.0)).collect::<Vec<_>>());
    let profile: Option<HashMap<&str, f64>> = spec.profile.then(|| STAGES.iter().map(|s| (*s, stage(s))).collect());
    Ok(json!({"ok": true, "params": model.num_params(), "step_s": seconds, "median_s": median(&timed),
        "min_s": timed.iter().copied().fold(f64::INFINITY, f64::min), "timed_s": timed, "losses": losses,
        "peak_mb": peak_mb, "base_mb": base_mb, "cpu_per_wall": cpu / seconds[spec.warmup..].iter().sum::<f64>(),
        "threads": rayon::current_num_threads(), "steps": spec.steps, "profile": profile,
        "buffers_per_step": median(&allocated.iter().map(|a| a.0 as f64).collect::<Vec<_>>()),
        "buffer_mb_per_step": median(&allocated.iter().map(|a| a.1 as f64 / 1e6).collect::<Vec<_>>())}))
}

/// Seconds spent inside each `latentfusion::stage` span since the last [`StageTimes::take`].
#[derive(Clone, Default)]
struct StageTimes(Arc<Mutex<HashMap<&'static str, Duration>>>);

/// When the current stretch of a span began.
struct Entered(Instant);

impl StageTimes {
    /// The seconds per stage, and a fresh start.
    fn take(&self) -> HashMap<&'static str, f64> {
        let mut times = self.0.lock().expect("stage times");
        times.drain().map(|(name, d)| (name, d.as_secs_f64())).collect()
    }
}

impl<S: Subscriber + for<'a> LookupSpan<'a>> Layer<S> for StageTimes {
    fn on_enter(&self, id: &Id, ctx: Context<'_, S>) {
        let Some(span) = ctx.span(id).filter(|s| s.metadata().target() == STAGE_TARGET) else { return };
        span.extensions_mut().replace(Entered(Instant::now()));
    }

    fn on_exit(&self, id: &Id, ctx: Context<'_, S>) {
        let Some(span) = ctx.span(id) else { return };
        if let Some(Entered(start)) = span.extensions().get::<Entered>() {
            *self.0.lock().expect("stage times").entry(span.name()).or_default() += start.elapsed();
        }
    }
}

/// The batch from the spec's cameras and the data file (target colour is unused: zeros).
fn load_batch(spec_path: &Path, spec: &Spec) -> Result<Batch, String> {
    let path = spec_path.with_file_name(&spec.data.file);
    let bytes = std::fs::read(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut floats = bytes.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]));
    let mut arrays = std::collections::HashMap::new();
    for a in &spec.data.arrays {
        let values: Vec<f32> = floats.by_ref().take(a.shape.iter().product()).collect();
        if values.len() != a.shape.iter().product::<usize>() {
            return Err(format!("{}: too short for array {}", path.display(), a.name));
        }
        arrays.insert(a.name.as_str(), values);
    }
    if floats.next().is_some() {
        return Err(format!("{}: longer than the spec's arrays", path.display()));
    }
    let mut take = |name: &str| arrays.remove(name).ok_or_else(|| format!("{}: no array {name}", spec_path.display()));
    let views = |views: usize, cams: &Cameras, color: Vec<f32>, mask: Vec<f32>, depth: Vec<f32>| ViewArrays {
        objects: spec.objects,
        views,
        size: spec.config.image_size,
        color,
        mask,
        depth,
        intrinsics: cams.intrinsics.iter().flatten().flatten().copied().collect(),
        rotation: cams.rotation.iter().flatten().flatten().copied().collect(),
        translation: cams.translation.iter().flatten().copied().collect(),
        viewport: cams.viewport.iter().flatten().copied().collect(),
    };
    let input =
        views(spec.views_in, &spec.cameras.input, take("input_color")?, take("input_mask")?, take("input_depth")?);
    let target_color = vec![0.0; 3 * spec.objects * spec.views_out * spec.config.image_size.pow(2)];
    let target = views(spec.views_out, &spec.cameras.target, target_color, take("target_mask")?, take("target_depth")?);
    Ok(Batch {
        objects: spec.objects,
        global_objects: spec.objects,
        keys: vec!["bench".into(); spec.objects],
        orientation: Quat::IDENTITY,
        input_clean: input.clone(),
        input,
        target,
    })
}

/// The median (the mean of the middle two for an even count, as Python's `statistics.median`).
fn median(values: &[f64]) -> f64 {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => v[n / 2],
        n => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}

/// A `/proc/self/status` memory field (VmRSS, VmHWM) in MB.
fn status_mb(field: &str) -> f64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let kb =
        status.lines().find_map(|l| l.strip_prefix(field)?.strip_prefix(':')?.split_whitespace().next()?.parse().ok());
    kb.map_or(f64::NAN, |kb: f64| kb / 1024.0)
}

/// User + system CPU seconds of this process (all threads), from `/proc/self/stat` (USER_HZ = 100).
fn cpu_seconds() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let fields: Vec<&str> = stat.rsplit_once(')').map_or("", |(_, rest)| rest).split_whitespace().collect();
    let ticks = |i: usize| fields.get(i).and_then(|f| f.parse::<f64>().ok()).unwrap_or(f64::NAN);
    (ticks(11) + ticks(12)) / 100.0
}
