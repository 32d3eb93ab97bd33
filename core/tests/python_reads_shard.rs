//! Cross-language check of the shard format: a shard written by the Rust writer must pass the
//! independent Python checker tests/python/read_shard.py (tarfile + PIL), with and without its index.
//! Skips with a message when python3 or PIL is missing, unless LATENTFUSION_REQUIRE_PYTHON=1.

use std::path::{Path, PathBuf};
use std::process::Command;

use glam::{Quat, Vec3};
use image::{GrayImage, ImageBuffer, Luma, RgbImage};
use latentfusion_core::shard::{ObjectJson, ShardWriter, encode_view};
use latentfusion_core::{Camera, Intrinsics, Rigid, View, Viewport};

fn checker() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/python/read_shard.py")
}

/// Whether python3 with PIL is available; panics if it is not but LATENTFUSION_REQUIRE_PYTHON=1.
fn python_available() -> bool {
    let ok = Command::new("python3").args(["-c", "import PIL"]).output().is_ok_and(|o| o.status.success());
    if !ok {
        assert!(
            std::env::var("LATENTFUSION_REQUIRE_PYTHON").as_deref() != Ok("1"),
            "python3 with PIL is required (LATENTFUSION_REQUIRE_PYTHON=1): pip install pillow"
        );
        eprintln!("skipping: python3 with PIL not found (pip install pillow)");
    }
    ok
}

/// A crop-mode view of 24x24 pixels: a depth ramp over the left two thirds, background elsewhere.
fn crop_view(v: usize) -> (View, Intrinsics) {
    let full = Intrinsics::ORIGINAL;
    let vp = Viewport { x0: 250.0 + v as f32, y0: 180.0, x1: 378.0 + v as f32, y1: 308.0 };
    let pose = Rigid::from_quat(Quat::from_rotation_x(0.3 * v as f32), Vec3::new(0.0, 0.0, 1.5));
    let camera = Camera { intrinsics: full.crop(&vp, 24), camera_from_object: pose, viewport: Some(vp) };
    let hit = |x: u32| x < 16;
    let view = View {
        color: RgbImage::from_fn(24, 24, |x, y| image::Rgb([x as u8 * 10, y as u8 * 10, v as u8])),
        depth: ImageBuffer::from_fn(24, 24, |x, y| Luma([if hit(x) { 1.4 + 0.001 * (x + y) as f32 } else { 0.0 }])),
        mask: GrayImage::from_fn(24, 24, |x, _| Luma([if hit(x) { 255 } else { 0 }])),
        camera,
    };
    (view, full)
}

fn run_checker(tar: &Path) -> String {
    let out = Command::new("python3").arg(checker()).arg(tar).output().expect("python3 runs");
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(out.status.success(), "checker failed:\n{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    stdout
}

#[test]
fn python_reads_a_rust_shard() {
    if !python_available() {
        return;
    }
    let dir = tempfile::tempdir().expect("temp dir");
    let mut writer = ShardWriter::create(dir.path(), 0, serde_json::json!({"seed": 1})).expect("create");
    for key in ["mesh_a", "mesh_b"] {
        let views: Vec<_> = (0..3)
            .map(|v| {
                let (view, full) = crop_view(v);
                encode_view(&view, Some(&full)).expect("encode")
            })
            .collect();
        writer.add_object(key, &ObjectJson { source: key.into(), ..ObjectJson::new(key, 1.0) }, &views).expect("add");
    }
    let summary = writer.finish().expect("finish");
    let line = run_checker(&summary.tar);
    assert!(line.starts_with("OK shard-000000.tar: 2 objects, 6 views") && line.contains("index offsets verified"));
    std::fs::remove_file(&summary.index).expect("remove index");
    assert!(run_checker(&summary.tar).contains("no index"));
    // The checker fails on a broken shard (so its success above means something).
    let bytes = std::fs::read(&summary.tar).expect("read tar");
    std::fs::write(&summary.tar, &bytes[..bytes.len() / 2]).expect("truncate");
    let out = Command::new("python3").arg(checker()).arg(&summary.tar).output().expect("python3 runs");
    assert_eq!(out.status.code(), Some(1), "{}", String::from_utf8_lossy(&out.stderr));
}
