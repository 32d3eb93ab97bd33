//! Renderer benchmark: views/s and Mrays/s of full frames and zoom crops, on procedural objects and
//! the ../shared/data meshes, side by side in one run with the original pipeline's rasteriser
//! (pyrender on OSMesa) and Mitsuba 3 on the same mesh, resolution, poses and lights.
//!
//! Run: `scripts/setup_peers.sh && cargo bench -p latentfusion-generator --bench render`
//! (peers are skipped with a message when their Python environment is missing; set PEERS_PYTHON to
//! another interpreter). Writes bench-out/render.json.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use glam::Vec3;
use latentfusion_core::{Camera, Rigid, seed};
use latentfusion_generator::config::{GenerateConfig, Mode};
use latentfusion_generator::job::Job;
use latentfusion_generator::mesh::{TriMesh, load_mesh};
use latentfusion_generator::procedural::{Category, random_object};
use latentfusion_generator::render::{Light, Material, Object, RenderSettings, render_counted};
use latentfusion_generator::scene::{sample_lights, sample_pose, view_camera};
use latentfusion_generator::worker::Worker;
use serde_json::{Value, json};

const VIEWS: usize = 6;
const REPEATS: usize = 3;

/// One benchmark case: an object and its views (poses and lights shared by every renderer).
struct Case {
    name: String,
    mesh: TriMesh,
    views: Vec<(Rigid, Vec<Light>)>,
}

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let out = root.join("bench-out");
    std::fs::create_dir_all(&out).expect("create bench-out");
    // Mitsuba's perspective sensor needs fx = fy: use the original camera with fy := fx.
    let mut cfg = GenerateConfig::default();
    cfg.camera.fy = cfg.camera.fx;
    let mut cases: Vec<Case> = (0..3).map(|i| procedural_case(&cfg, i)).collect();
    cases.extend(shared_cases(&cfg, &root.join("../shared/data/meshes")));
    println!(
        "{VIEWS} views per case, 640x480 full frames and 128x128 crops, 3-8 shadowed point lights, 1 spp, {} threads",
        rayon::current_num_threads()
    );
    println!(
        "{:<24} {:>7} {:>12} {:>10} {:>12} {:>10} {:>9}",
        "case", "tris", "full s/view", "full Mr/s", "crop s/view", "crop Mr/s", "crop/full"
    );
    let mut report = Vec::new();
    for case in &cases {
        let full = time_rust(&cfg, case, Mode::Full);
        let crop = time_rust(&cfg, case, Mode::Crop);
        println!(
            "{:<24} {:>7} {:>12.4} {:>10.2} {:>12.4} {:>10.2} {:>8.1}x",
            case.name,
            case.mesh.triangles.len(),
            full.0,
            full.1,
            crop.0,
            crop.1,
            full.0 / crop.0
        );
        let peers = run_peers(&root, &out, &cfg, case);
        report.push(json!({"case": case.name, "triangles": case.mesh.triangles.len(),
            "full": {"s_per_view": full.0, "mrays_per_s": full.1}, "crop": {"s_per_view": crop.0, "mrays_per_s": crop.1},
            "crop_speedup": full.0 / crop.0, "peers": peers}));
        print_peer_ratios(&peers, full.0);
    }
    let pipeline = pipeline_throughput(&out);
    let path = out.join("render.json");
    let report = json!({"cases": report, "pipeline": pipeline});
    std::fs::write(&path, serde_json::to_string_pretty(&report).unwrap()).expect("write report");
    println!("report: {}", path.display());
}

/// The whole `generate` pipeline (object, BVH, render, PNG encoding, tar) in views/s, full frames vs
/// 128 x 128 crops, on 4 procedural objects x 32 views (the default) with the default randomisation.
fn pipeline_throughput(out: &Path) -> Value {
    println!("\ngenerate pipeline (render + PNG encoding + shard), 4 procedural objects x 32 views:");
    let mut rows = Vec::new();
    for (mode, spp) in [(Mode::Full, 1), (Mode::Crop, 1), (Mode::Crop, 4)] {
        let dir = out.join(format!("pipeline-{mode:?}-{spp}"));
        let _ = std::fs::remove_dir_all(&dir);
        let cfg = GenerateConfig {
            objects: 4,
            objects_per_shard: 4,
            views: 8,
            mode,
            crop_size: 128,
            spp,
            ..Default::default()
        };
        let summary = Job::new(cfg, &dir, Worker::SOLE, false).and_then(|j| j.run()).expect("generate");
        let bytes: u64 = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().metadata().unwrap().len()).sum();
        println!(
            "  {:<6} spp {spp}: {:>7.1} views/s, {:>6.2} Mrays/s, {:>6.1} KB/view",
            format!("{mode:?}"),
            summary.views_per_s(),
            summary.rays as f64 / summary.seconds / 1e6,
            bytes as f64 / 1e3 / summary.views as f64
        );
        rows.push(json!({"mode": format!("{mode:?}"), "spp": spp, "views_per_s": summary.views_per_s(), "kb_per_view": bytes as f64 / 1e3 / summary.views as f64}));
        let _ = std::fs::remove_dir_all(&dir);
    }
    let ratio = rows[1]["views_per_s"].as_f64().unwrap() / rows[0]["views_per_s"].as_f64().unwrap();
    println!("  crop (1 spp) / full: {ratio:.1}x views/s");
    json!({"rows": rows, "crop_over_full": ratio})
}

fn procedural_case(cfg: &GenerateConfig, i: u64) -> Case {
    let mut rng = seed::rng(99, &[i]);
    let (category, mut mesh) = random_object(&Category::DEFAULT, &mut rng);
    mesh.normalize(1.0);
    Case { name: format!("procedural {}", category.name()), views: views(cfg, i), mesh }
}

fn shared_cases(cfg: &GenerateConfig, dir: &Path) -> Vec<Case> {
    if !dir.exists() {
        println!("(../shared/data absent: real meshes skipped)");
        return Vec::new();
    }
    let mut cases: Vec<Case> = ["bunny.obj", "duck/duck.obj", "teddy.obj"]
        .iter()
        .enumerate()
        .filter_map(|(i, name)| {
            let mut mesh = load_mesh(&dir.join(name)).map_err(|e| println!("skipping {name}: {e}")).ok()?;
            mesh.normalize(1.0);
            Some(Case { name: name.to_string(), mesh, views: views(cfg, 100 + i as u64) })
        })
        .collect();
    // A dense mesh, as ShapeNet models often are: the bunny split twice (16x the triangles).
    if let Some(bunny) = cases.first() {
        let mesh = split_triangles(&split_triangles(&bunny.mesh));
        cases.push(Case { name: "bunny.obj split x16".into(), mesh, views: bunny.views.clone() });
    }
    cases
}

/// Each triangle into four by its edge midpoints (same surface, 4x the triangles).
fn split_triangles(mesh: &TriMesh) -> TriMesh {
    let mut positions = mesh.positions.clone();
    let mut triangles = Vec::with_capacity(mesh.triangles.len() * 4);
    let mut mid = std::collections::HashMap::new();
    for &[a, b, c] in &mesh.triangles {
        let mut m = |i: u32, j: u32| {
            *mid.entry((i.min(j), i.max(j))).or_insert_with(|| {
                positions.push(0.5 * (positions[i as usize] + positions[j as usize]));
                positions.len() as u32 - 1
            })
        };
        let (ab, bc, ca) = (m(a, b), m(b, c), m(c, a));
        triangles.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
    }
    TriMesh { positions, triangles, ..Default::default() }
}

fn views(cfg: &GenerateConfig, i: u64) -> Vec<(Rigid, Vec<Light>)> {
    let mut rng = seed::rng(7, &[i]);
    (0..VIEWS)
        .map(|_| {
            let pose = sample_pose(cfg, 0.5, &mut rng);
            let lights = sample_lights(cfg, pose.translation, &mut rng);
            (pose, lights)
        })
        .collect()
}

/// Median seconds per view over REPEATS passes, and Mrays/s, of our renderer (BVH built once per object).
fn time_rust(cfg: &GenerateConfig, case: &Case, mode: Mode) -> (f64, f64) {
    let cfg = GenerateConfig { mode, crop_size: 128, ..cfg.clone() };
    let object = Object::new(case.mesh.clone(), vec![Material::plain(Vec3::splat(0.8))]);
    let settings = RenderSettings::default();
    let mut passes = Vec::new();
    let mut rays = 0;
    for _ in 0..REPEATS {
        let start = Instant::now();
        rays = 0;
        for (v, (pose, lights)) in case.views.iter().enumerate() {
            let camera = view_camera(&cfg, *pose);
            rays += render_counted(&object, &camera, lights, &settings, v as u64).1;
        }
        passes.push(start.elapsed().as_secs_f64());
    }
    passes.sort_by(f64::total_cmp);
    let pass = passes[REPEATS / 2];
    (pass / VIEWS as f64, rays as f64 / pass / 1e6)
}

/// The peers' Python, if set up (scripts/setup_peers.sh).
fn peers_python(root: &Path) -> Option<PathBuf> {
    let p = std::env::var_os("PEERS_PYTHON").map(PathBuf::from).unwrap_or_else(|| root.join(".venv-peers/bin/python"));
    p.exists().then_some(p)
}

/// Writes the case as a scene JSON (normalised mesh as OBJ) and runs scripts/bench_peers.py on it.
fn run_peers(root: &Path, out: &Path, cfg: &GenerateConfig, case: &Case) -> Value {
    let Some(python) = peers_python(root) else {
        return json!({"skipped": "no peer environment: run scripts/setup_peers.sh"});
    };
    let stem = case.name.replace([' ', '/', '.'], "_");
    let mesh_path = out.join(format!("{stem}.obj"));
    std::fs::write(&mesh_path, obj_text(&case.mesh)).expect("write mesh");
    let k = cfg.camera.intrinsics();
    let views: Vec<Value> = case
        .views
        .iter()
        .map(|(pose, lights)| {
            let cam = Camera::new(k, *pose).to_json(None, None);
            let lights: Vec<Value> = lights
                .iter()
                .filter_map(|l| match l {
                    Light::Point { position, intensity } => {
                        let i = intensity.iter().cloned().fold(0.0, f32::max);
                        Some(json!({"position": position, "color": intensity.map(|c| c / i), "intensity": i}))
                    }
                    Light::Ambient { .. } => None,
                })
                .collect();
            json!({"R": cam.r, "t": cam.t, "lights": lights, "ambient": cfg.ambient})
        })
        .collect();
    let scene = json!({"mesh": mesh_path, "width": k.width, "height": k.height, "K": k.k(), "views": views,
        "base_color": [0.8, 0.8, 0.8], "roughness_alpha": 0.3, "metalness": 0.0, "spp": 1});
    let scene_path = out.join(format!("{stem}.scene.json"));
    let result_path = out.join(format!("{stem}.peers.json"));
    std::fs::write(&scene_path, scene.to_string()).expect("write scene");
    let status = Command::new(python)
        .arg(root.join("scripts/bench_peers.py"))
        .arg("--scene")
        .arg(&scene_path)
        .arg("--repeats")
        .arg(REPEATS.to_string())
        .arg("--out")
        .arg(&result_path)
        .status();
    match status {
        Ok(s) if s.success() => {
            serde_json::from_str(&std::fs::read_to_string(&result_path).unwrap_or_default()).unwrap_or(Value::Null)
        }
        other => json!({"skipped": format!("bench_peers.py failed: {other:?}")}),
    }
}

fn print_peer_ratios(peers: &Value, ours: f64) {
    let Some(map) = peers.as_object() else { return };
    for (name, r) in map {
        match r["s_per_view"].as_f64() {
            Some(s) if r["ok"] == true => {
                println!("    {name:<16} {s:>8.4} s/view  -> ours full frame {:.1}x faster", s / ours)
            }
            _ => println!("    {name:<16} {}", r.get("error").or(r.get("skipped")).unwrap_or(r)),
        }
    }
}

/// Positions and faces as OBJ text.
fn obj_text(mesh: &TriMesh) -> String {
    let mut s = String::new();
    for p in &mesh.positions {
        s += &format!("v {} {} {}\n", p.x, p.y, p.z);
    }
    for t in &mesh.triangles {
        s += &format!("f {} {} {}\n", t[0] + 1, t[1] + 1, t[2] + 1);
    }
    s
}
