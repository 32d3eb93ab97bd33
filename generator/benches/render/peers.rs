//! The peer renderers of the bench (scripts/bench_peers.py: pyrender on OSMesa, Mitsuba 3), run on
//! the same mesh, camera, poses and lights as ours.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use latentfusion_core::Camera;
use latentfusion_generator::config::GenerateConfig;
use latentfusion_generator::mesh::TriMesh;
use latentfusion_generator::render::Light;
use serde_json::{Value, json};

use super::{Case, REPEATS};

/// The peers' Python, if set up (scripts/setup_peers.sh).
fn peers_python(root: &Path) -> Option<PathBuf> {
    let p = std::env::var_os("PEERS_PYTHON").map(PathBuf::from).unwrap_or_else(|| root.join(".venv-peers/bin/python"));
    p.exists().then_some(p)
}

/// Writes the case as a scene JSON (normalised mesh as OBJ) and runs scripts/bench_peers.py on it.
pub fn run_peers(root: &Path, out: &Path, cfg: &GenerateConfig, case: &Case) -> Value {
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
    // The script's progress goes to stderr; its result (also printed on stdout) is read from --out.
    let status = Command::new(python)
        .arg(root.join("scripts/bench_peers.py"))
        .arg("--scene")
        .arg(&scene_path)
        .arg("--repeats")
        .arg(REPEATS.to_string())
        .arg("--out")
        .arg(&result_path)
        .stdout(Stdio::null())
        .status();
    match status {
        Ok(s) if s.success() => {
            serde_json::from_str(&std::fs::read_to_string(&result_path).unwrap_or_default()).unwrap_or(Value::Null)
        }
        other => json!({"skipped": format!("bench_peers.py failed: {other:?}")}),
    }
}

/// Seconds per view of each peer that ran (name, s/view), in the report's order.
pub fn peer_times(peers: &Value) -> Vec<(String, f64)> {
    let Some(map) = peers.as_object() else { return Vec::new() };
    map.iter()
        .filter(|(_, r)| r["ok"] == true)
        .filter_map(|(n, r)| Some((n.clone(), r["s_per_view"].as_f64()?)))
        .collect()
}

/// Why each peer that did not run did not.
pub fn print_peer_failures(peers: &Value) {
    match peers.as_object() {
        Some(map) => {
            for (name, r) in map.iter().filter(|(_, r)| r["ok"] != true) {
                println!("    {name:<16} {}", r.get("error").or(r.get("skipped")).unwrap_or(r));
            }
        }
        None => println!("    peers: {peers}"),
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
