//! Renderer benchmark: time per view of full frames and zoom crops, on procedural objects and the
//! ../shared/data meshes, side by side in one run with the original pipeline's rasteriser (pyrender
//! on OSMesa) and Mitsuba 3 on the same mesh, resolution, poses and lights; plus our CPU time per
//! view, rays and hit pixels per CPU second (per core), the PNG encoding share, and the ray-traced
//! primary visibility (the reference) beside the rasterised default.
//!
//! Run: `scripts/setup_peers.sh && cargo bench -p latentfusion-generator --bench render`
//! (peers are skipped with a message when their Python environment is missing; set PEERS_PYTHON to
//! another interpreter; RENDER_BENCH_ONLY=text keeps the cases whose name contains it and skips the
//! pipeline). Writes bench-out/render.json.

#[path = "render/peers.rs"]
mod peers;

use std::path::Path;
use std::time::Instant;

use glam::Vec3;
use latentfusion_core::shard::{ViewPart, encode_view};
use latentfusion_core::{Rigid, View, seed};
use latentfusion_generator::config::{GenerateConfig, Mode};
use latentfusion_generator::job::Job;
use latentfusion_generator::mesh::{TriMesh, load_mesh};
use latentfusion_generator::procedural::{Category, random_object};
use latentfusion_generator::render::{Light, Material, Object, Primary, RenderSettings, render_with};
use latentfusion_generator::scene::{sample_lights, sample_pose, view_camera};
use latentfusion_generator::worker::Worker;
use serde_json::{Value, json};

use peers::{peer_times, print_peer_failures, run_peers};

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
        "ms: wall ms per view (median of {REPEATS} passes); CPU: CPU ms per view; Mr/s, Mpx/s: rays and hit pixels"
    );
    println!("per CPU second (per core); PNG: encoding ms per view (one thread) and its share of render + PNG;");
    println!("traced: the ray-traced primary visibility's ms per view; peers: their ms per view / ours (full frames)");
    println!(
        "{:<22} {:>6} | {:>6} {:>6} {:>5} {:>5} {:>5} {:>4} | {:>6} | {:>5} {:>5} | {:>6} {:>5} | peers",
        "case", "tris", "ms", "CPU", "Mr/s", "Mpx/s", "PNG", "%", "traced", "crop", "f/c", "crop-t", "f/c"
    );
    let mut report = Vec::new();
    let only = std::env::var("RENDER_BENCH_ONLY").ok();
    for case in cases.iter().filter(|c| only.as_ref().is_none_or(|o| c.name.contains(o.as_str()))) {
        let full = time_case(&cfg, case, Mode::Full, Primary::Raster);
        let traced = time_case(&cfg, case, Mode::Full, Primary::Trace);
        let crop = time_case(&cfg, case, Mode::Crop, Primary::Raster);
        let crop_traced = time_case(&cfg, case, Mode::Crop, Primary::Trace);
        let peers = run_peers(&root, &out, &cfg, case);
        let ratios: Vec<String> =
            peer_times(&peers).iter().map(|(n, s)| format!("{n} {:.1} ms {:.1}x", s * 1e3, s / full.wall)).collect();
        println!(
            "{:<22} {:>6} | {:>6.2} {:>6.2} {:>5.1} {:>5.1} {:>5.2} {:>3.0}% | {:>6.2} | {:>5.2} {:>4.1}x | {:>6.2} {:>4.1}x | {}",
            case.name,
            case.mesh.triangles.len(),
            full.wall * 1e3,
            full.cpu * 1e3,
            full.rays / full.cpu / 1e6,
            full.hits / full.cpu / 1e6,
            full.png * 1e3,
            100.0 * full.png / (full.wall + full.png),
            traced.wall * 1e3,
            crop.wall * 1e3,
            full.wall / crop.wall,
            crop_traced.wall * 1e3,
            traced.wall / crop_traced.wall,
            ratios.join(", ")
        );
        print_peer_failures(&peers);
        report.push(json!({"case": case.name, "triangles": case.mesh.triangles.len(), "full": full.json(),
            "full_traced": traced.json(), "crop": crop.json(), "crop_traced": crop_traced.json(),
            "crop_speedup": full.wall / crop.wall, "peers": peers}));
    }
    let pipeline = if only.is_none() { pipeline_throughput(&out) } else { Value::Null };
    let path = out.join("render.json");
    let report = json!({"cases": report, "pipeline": pipeline});
    std::fs::write(&path, serde_json::to_string_pretty(&report).unwrap()).expect("write report");
    println!("report: {}", path.display());
}

/// The whole `generate` pipeline (object, BVH, render, PNG encoding, tar) in views/s, full frames vs
/// 128 x 128 crops, on 4 procedural objects x 8 views with the default randomisation.
fn pipeline_throughput(out: &Path) -> Value {
    println!("\ngenerate pipeline (render + PNG encoding + shard), 4 procedural objects x 8 views:");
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

/// Our renderer on one case: per view.
struct Timing {
    /// Wall seconds (median pass).
    wall: f64,
    /// CPU seconds, all threads (wall x threads where the OS does not say).
    cpu: f64,
    /// Rays: camera samples, rasterised or traced, and shadow rays.
    rays: f64,
    /// Pixels that see the object.
    hits: f64,
    /// Seconds to PNG-encode the view (one thread).
    png: f64,
    /// Encoded bytes (colour, depth, mask, camera).
    bytes: f64,
}

impl Timing {
    fn json(&self) -> Value {
        json!({"s_per_view": self.wall, "cpu_s_per_view": self.cpu, "rays_per_view": self.rays,
            "hit_pixels_per_view": self.hits, "mrays_per_cpu_s": self.rays / self.cpu / 1e6,
            "png_s_per_view": self.png, "png_bytes_per_view": self.bytes})
    }
}

/// CPU seconds used by all threads of this process so far (Linux schedstat, nanoseconds), if known.
fn cpu_seconds() -> Option<f64> {
    let tasks = std::fs::read_dir("/proc/self/task").ok()?;
    let ns = tasks.filter_map(|t| {
        let text = std::fs::read_to_string(t.ok()?.path().join("schedstat")).ok()?;
        text.split_whitespace().next()?.parse::<u64>().ok()
    });
    Some(ns.sum::<u64>() as f64 * 1e-9)
}

/// REPEATS passes over the case's views (BVH built once per object), then PNG encoding of the last
/// pass's views.
fn time_case(cfg: &GenerateConfig, case: &Case, mode: Mode, primary: Primary) -> Timing {
    let cfg = GenerateConfig { mode, crop_size: 128, ..cfg.clone() };
    let object = Object::new(case.mesh.clone(), vec![Material::plain(Vec3::splat(0.8))]);
    let settings = RenderSettings::default();
    let (mut passes, mut rays, mut views) = (Vec::new(), 0, Vec::<View>::new());
    let cpu0 = cpu_seconds();
    for _ in 0..REPEATS {
        let start = Instant::now();
        (rays, views) = (0, Vec::new());
        for (v, (pose, lights)) in case.views.iter().enumerate() {
            let (view, n) = render_with(&object, &view_camera(&cfg, *pose), lights, &settings, v as u64, primary);
            rays += n;
            views.push(view);
        }
        passes.push(start.elapsed().as_secs_f64());
    }
    let n = (REPEATS * VIEWS) as f64;
    let cpu = match (cpu0, cpu_seconds()) {
        (Some(a), Some(b)) => (b - a) / n,
        _ => passes.iter().sum::<f64>() * rayon::current_num_threads() as f64 / n,
    };
    passes.sort_by(f64::total_cmp);
    let full = cfg.camera.intrinsics();
    let start = Instant::now();
    let encoded: Vec<_> = views.iter().map(|v| encode_view(v, (mode == Mode::Crop).then_some(&full))).collect();
    let png = start.elapsed().as_secs_f64() / VIEWS as f64;
    if let Ok(dir) = std::env::var("DUMP") {
        for (i, v) in views.iter().enumerate() {
            let stem = format!("{dir}/{}-{mode:?}-{i}", case.name.replace(['/', ' ', '.'], "_"));
            std::fs::write(format!("{stem}.rgb"), v.color.as_raw()).unwrap();
            std::fs::write(format!("{stem}.mask"), v.mask.as_raw()).unwrap();
            let d: Vec<u8> = v.depth.as_raw().iter().flat_map(|d| d.to_le_bytes()).collect();
            std::fs::write(format!("{stem}.depth"), d).unwrap();
            std::fs::write(format!("{stem}.size"), format!("{} {}", v.color.width(), v.color.height())).unwrap();
        }
    }
    let bytes: usize = encoded.iter().flatten().flat_map(|e| ViewPart::ALL.map(|p| e.bytes(p).len())).sum();
    let hits: usize = views.iter().map(|v| v.mask.as_raw().iter().filter(|m| **m > 0).count()).sum();
    let per_view = |x: f64| x / VIEWS as f64;
    Timing {
        wall: per_view(passes[REPEATS / 2]),
        cpu,
        rays: per_view(rays as f64),
        hits: per_view(hits as f64),
        png,
        bytes: per_view(bytes as f64),
    }
}
