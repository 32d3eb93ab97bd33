//! The synthetic pose protocol of the paper's ModelNet table (DeepIM's): for each held-out object of
//! full-frame shards, P (initial, target) pairs, the target a non-reference view and the initial pose
//! the target's perturbed by N(0, 15°) per rotation axis and N(0, (0.01, 0.01, 0.05)) in t (object
//! units, diameter ≈ 1, read as metres); refinement only, then coarse + refinement from scratch.
//! Reports (5°, 5 cm), ADD < 0.1 d, Proj.2D < 5 px and seconds per query; writes bench-out/pose.json.
//!
//! Run: `cargo bench -p latentfusion-pose --bench synthetic -- --data SHARDS [--checkpoint MODEL]
//! [--objects N] [--pairs P] [--config configs/pose/quick.toml] [--skip-coarse] [--skip-refine]`.

use std::path::{Path, PathBuf};

use burn::tensor::Device;
use glam::{Quat, Vec3};
use latentfusion_core::fsutil::write_atomic;
use latentfusion_core::{Rigid, seed};
use latentfusion_pose::config::PoseConfig;
use latentfusion_pose::estimate::{Estimate, estimate, refine_from};
use latentfusion_pose::evaluate::to_query;
use latentfusion_pose::latent::{LatentObject, NetworkRenderer};
use latentfusion_pose::metrics::{EvalObject, FrameErrors, MetricsBlock, summarize};
use latentfusion_pose::readers::{PoseDataset, Role, ShardDataset};
use latentfusion_trainer::eval::{farthest_point_sampling, load_model};
use rand::Rng;
use serde_json::json;

/// The CLI's allocator, so that seconds per query are what `latentfusion estimate` takes.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// One N(0, σ²) draw.
fn normal(rng: &mut impl Rng, sigma: f32) -> f32 {
    sigma * latentfusion_pose::coarse::gmm::standard_normal(rng) as f32
}

struct Args {
    data: PathBuf,
    checkpoint: PathBuf,
    config: Option<PathBuf>,
    objects: usize,
    pairs: usize,
    skip_coarse: bool,
    skip_refine: bool,
}

fn parse_args() -> Args {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut args = Args {
        data: PathBuf::new(),
        checkpoint: root.join("models/default.safetensors"),
        config: None,
        objects: 4,
        pairs: 10,
        skip_coarse: false,
        skip_refine: false,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || it.next().unwrap_or_else(|| panic!("{flag} needs a value"));
        match flag.as_str() {
            "--data" => args.data = value().into(),
            "--checkpoint" => args.checkpoint = value().into(),
            "--config" => args.config = Some(value().into()),
            "--objects" => args.objects = value().parse().expect("--objects N"),
            "--pairs" => args.pairs = value().parse().expect("--pairs P"),
            "--skip-coarse" => args.skip_coarse = true,
            "--skip-refine" => args.skip_refine = true,
            "--bench" => {}
            other => panic!("unknown flag {other}"),
        }
    }
    assert!(!args.data.as_os_str().is_empty(), "--data SHARDS (full-frame shards: generate --mode full)");
    args
}

/// The DeepIM perturbation of `pose`.
fn perturb(pose: &Rigid, rng: &mut impl Rng) -> Rigid {
    let deg = 15f32.to_radians();
    let (ax, ay, az) = (normal(rng, deg), normal(rng, deg), normal(rng, deg));
    let q = Quat::from_euler(glam::EulerRot::XYZ, ax, ay, az) * pose.quat();
    let t = pose.translation + Vec3::new(normal(rng, 0.01), normal(rng, 0.01), normal(rng, 0.05));
    Rigid::from_quat(q.normalize(), t)
}

fn main() {
    let args = parse_args();
    let config = args.config.as_deref().map_or(Ok(PoseConfig::default()), PoseConfig::load).expect("pose config");
    let device = Device::flex();
    let loaded = load_model(&args.checkpoint, None, &device).expect("model");
    let dataset = ShardDataset::open(&args.data).expect("shards");
    let (mut initial_frames, mut refine_frames, mut full_frames) = (Vec::new(), Vec::new(), Vec::new());
    let (mut refine_s, mut full_s) = (Vec::new(), Vec::new());
    for obj_id in dataset.object_ids().into_iter().take(args.objects) {
        let model = dataset.model(obj_id).expect("model points");
        let frames = dataset.frames(obj_id, Role::Query).expect("frames");
        let positions: Vec<_> = frames.iter().map(|f| f.camera.camera_from_object.inverse().translation).collect();
        let refs = farthest_point_sampling(&positions, config.ref_views);
        let views: Vec<_> = refs.iter().map(|&i| dataset.load(&frames[i]).expect("view")).collect();
        let mut latent =
            LatentObject::build(&loaded.model, &loaded.config, &views, views.len(), 1.0, &device).expect("latent");
        let renderer = NetworkRenderer::new(loaded.model.clone(), &loaded.config, &latent, &device).expect("renderer");
        if config.coarse.template_bank && !args.skip_coarse {
            latent.render_bank(&renderer, latentfusion_pose::coarse::bank::DEFAULT_VIEWS);
        }
        let targets: Vec<_> = (0..frames.len()).filter(|i| !refs.contains(i)).collect();
        let name = obj_id.to_string();
        let symmetries = [(glam::DMat3::IDENTITY, glam::DVec3::ZERO)];
        let object =
            EvalObject { obj_id: &name, points: &model.points, diameter_m: model.diameter, symmetries: &symmetries };
        let mut rng = seed::rng(0, &[u64::from(obj_id)]);
        for pair in 0..args.pairs {
            let frame = &frames[targets[pair % targets.len()]];
            let query = to_query(&dataset.load(frame).expect("view"), 1.0);
            let gt = frame.camera.camera_from_object;
            let record = |found: Estimate, frames: &mut Vec<FrameErrors>, seconds: &mut Vec<f64>| {
                frames.push(FrameErrors::new(&object, &frame.camera.intrinsics, &gt, &found.pose));
                seconds.push(found.seconds);
            };
            let initial = perturb(&gt, &mut rng);
            initial_frames.push(FrameErrors::new(&object, &frame.camera.intrinsics, &gt, &initial));
            if !args.skip_refine {
                let found = refine_from(&renderer, &latent, &query, &[initial], &config).expect("refine");
                record(found, &mut refine_frames, &mut refine_s);
            }
            if !args.skip_coarse {
                record(estimate(&renderer, &latent, &query, &config).expect("estimate"), &mut full_frames, &mut full_s);
            }
            eprintln!("object {obj_id} pair {pair} done");
        }
    }
    let row = |label: &str, frames: &[FrameErrors], seconds: &[f64]| {
        let m: MetricsBlock = summarize(frames).mean;
        let per_query = seconds.iter().sum::<f64>() / seconds.len().max(1) as f64;
        println!(
            "{label:<28} (5°, 5cm) {:5.1}  ADD<0.1d {:5.1}  Proj.2D<5px {:5.1}  {per_query:6.1} s/query  ({} queries)",
            m.rete_5deg_5cm,
            m.add_recall_01d,
            m.proj2d_recall_5px,
            frames.len()
        );
        json!({"rete_5deg_5cm": m.rete_5deg_5cm, "add_recall_0.1d": m.add_recall_01d, "proj2d_recall_5px": m.proj2d_recall_5px, "seconds_per_query": per_query, "queries": frames.len()})
    };
    let initial = row("initial (perturbed) poses", &initial_frames, &[]);
    let refine = row("refinement from perturbed", &refine_frames, &refine_s);
    let full = row("coarse + refinement", &full_frames, &full_s);
    let out = json!({"data": args.data, "checkpoint": args.checkpoint, "objects": args.objects, "pairs": args.pairs, "initial": initial, "refine_only": refine, "coarse_refine": full});
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../bench-out/pose.json");
    write_atomic(&path, serde_json::to_string_pretty(&out).expect("json").as_bytes()).expect("bench-out/pose.json");
}
