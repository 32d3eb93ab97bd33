//! Fuzz tests of the shard reader (docs/fuzzing.md): seeded byte mutations of a small shard written
//! here (two objects, full-frame and crop-mode views) in its tar (with and without the index file),
//! its index, its camera and object JSON and its PNG members, each read back in full through
//! `ShardReader`, and of a camera.json file read by `Camera::load`. Every case must be an error
//! naming the shard (or the camera file) or an object and views that hold together; none may
//! panic or hold more than the harness's memory limit. Last, the harness's own tests.

use std::path::{Path, PathBuf};

use glam::{Quat, Vec3};
use image::{GrayImage, ImageBuffer, Luma, Rgb, RgbImage};
use latentfusion_core::fuzz::{Fixture, MEMORY_LIMIT, campaign, fix_crcs};
use latentfusion_core::shard::{ObjectJson, ShardReader, ShardWriter, encode_view};
use latentfusion_core::{Camera, Intrinsics, Rigid, View, Viewport};
use serde_json::json;

latentfusion_core::peak_alloc!();

/// Cases per campaign in the default run.
const CASES: u64 = 2000;

/// A `w`x`h` view of a disc at depth `z`, posed by `camera`.
fn disc(camera: Camera, z: f32) -> View {
    let (w, h) = (camera.intrinsics.width, camera.intrinsics.height);
    let hit = move |x: u32, y: u32| (x as f32 - w as f32 / 2.0).hypot(y as f32 - h as f32 / 2.0) < w as f32 / 3.0;
    View {
        color: RgbImage::from_fn(w, h, |x, y| Rgb([(x * 20) as u8, (y * 30) as u8, 128])),
        depth: ImageBuffer::from_fn(w, h, |x, y| Luma([if hit(x, y) { z + 0.01 * y as f32 } else { 0.0 }])),
        mask: GrayImage::from_fn(w, h, |x, y| Luma([if hit(x, y) { 255 } else { 0 }])),
        camera,
    }
}

/// Writes shard 3 into `dir`: object "mug" with two full-frame 8x6 views, object "cup" with one
/// 6x6 crop-mode view. Returns the tar's path.
fn write_shard(dir: &Path) -> PathBuf {
    let full = Intrinsics { fx: 9.0, fy: 9.5, cx: 4.1, cy: 2.9, width: 8, height: 6 };
    let pose = |a: f32| Rigid::from_quat(Quat::from_rotation_x(a), Vec3::new(0.0, 0.1, 2.0 + a));
    let vp = Viewport { x0: 1.0, y0: 0.0, x1: 7.0, y1: 6.0 };
    let crop = Camera { intrinsics: full.crop(&vp, 6), camera_from_object: pose(0.5), viewport: Some(vp) };
    let mut writer = ShardWriter::create(dir, 3, json!({"seed": 1})).unwrap();
    let mug: Vec<_> =
        [0.0, 1.0].iter().map(|&a| encode_view(&disc(Camera::new(full, pose(a)), 2.0), None).unwrap()).collect();
    writer.add_object("mug", &ObjectJson { source: "mug.obj".into(), ..ObjectJson::new("mug", 0.1) }, &mug).unwrap();
    let cup = [encode_view(&disc(crop, 3.0), Some(&full)).unwrap()];
    writer.add_object("cup", &ObjectJson { source: "cup.glb".into(), ..ObjectJson::new("cup", 2.5) }, &cup).unwrap();
    writer.finish().unwrap().tar
}

/// Reads everything in the shard at `path`: Ok when it all reads, each object passes its check and
/// each view matches its camera.
fn read_all(path: &Path) -> Result<(), String> {
    let reader = ShardReader::open(path).map_err(|e| e.to_string())?;
    for object in reader.objects() {
        let json = reader.read_object(&object.key).map_err(|e| e.to_string())?;
        assert!(json.check().is_ok(), "accepted {json:?}");
        for v in 0..object.views {
            let camera = reader.read_camera(&object.key, v).map_err(|e| e.to_string())?;
            let view = reader.read_view(&object.key, v).map_err(|e| e.to_string())?;
            let size = (camera.width, camera.height);
            assert_eq!((view.color.dimensions(), view.depth.dimensions(), view.mask.dimensions()), (size, size, size));
            assert!(view.depth.pixels().all(|p| p.0[0].is_finite() && p.0[0] >= 0.0), "bad depth accepted");
            assert!(view.mask.pixels().all(|p| p.0[0] == 0 || p.0[0] == 255), "non-binary mask accepted");
            holds_together(&view.camera);
        }
    }
    Ok(())
}

/// What an accepted camera must satisfy: finite positive focal lengths, a rotation, a finite box.
fn holds_together(camera: &Camera) {
    let (k, r) = (camera.intrinsics, camera.camera_from_object.rotation);
    assert!(k.fx > 0.0 && k.fy > 0.0 && k.fx.is_finite() && k.cx.is_finite() && k.width > 0, "accepted {k:?}");
    assert!((r.determinant() - 1.0).abs() < 1e-2 && camera.camera_from_object.translation.is_finite(), "R {r}");
    if let Some(v) = camera.viewport {
        assert!(v.width() > 0.0 && v.height() > 0.0 && v.width().is_finite() && v.height().is_finite(), "{v:?}");
    }
}

/// `read_all`, asserting that an error names `named`.
fn outcome(path: &Path, named: &str) -> Result<(), String> {
    read_all(path).inspect_err(|e| assert!(e.contains(named), "error does not name {named}: {e}"))
}

/// A fresh shard in a temp dir: (dir, tar path, tar bytes, index path, index bytes).
fn shard() -> (tempfile::TempDir, PathBuf, Vec<u8>, PathBuf, Vec<u8>) {
    let dir = tempfile::tempdir().unwrap();
    let tar = write_shard(dir.path());
    let index = tar.with_extension("json");
    let (tar_bytes, index_bytes) = (std::fs::read(&tar).unwrap(), std::fs::read(&index).unwrap());
    (dir, tar, tar_bytes, index, index_bytes)
}

#[test]
fn fuzz_tar_with_index() {
    let (dir, tar, bytes, ..) = shard();
    campaign("shard-tar", CASES, vec![Fixture::new("shard-000003.tar", bytes)], move |_, b| {
        std::fs::write(&tar, b).unwrap();
        let _keep = &dir;
        outcome(&tar, "shard-000003")
    });
}

#[test]
fn fuzz_tar_without_index() {
    let (dir, tar, bytes, index, _) = shard();
    std::fs::remove_file(index).unwrap();
    campaign("shard-tar-scan", CASES, vec![Fixture::new("shard-000003.tar", bytes)], move |_, b| {
        std::fs::write(&tar, b).unwrap();
        let _keep = &dir;
        outcome(&tar, "shard-000003.tar")
    });
}

#[test]
fn fuzz_index() {
    let (dir, _, _, index, bytes) = shard();
    // A mutated `tar` field names another file: the error names that path, in the same folder.
    let folder = dir.path().display().to_string();
    campaign("shard-index", CASES, vec![Fixture::new("shard-000003.json", bytes)], move |_, b| {
        std::fs::write(&index, b).unwrap();
        let _keep = &dir;
        outcome(&index, &folder)
    });
}

/// The members of the shard's tar, in order.
fn members(tar: &[u8]) -> Vec<(String, Vec<u8>)> {
    let mut archive = tar::Archive::new(tar);
    let mut out = Vec::new();
    for entry in archive.entries().unwrap() {
        let mut entry = entry.unwrap();
        let name = entry.path().unwrap().to_string_lossy().into_owned();
        let mut data = Vec::new();
        std::io::Read::read_to_end(&mut entry, &mut data).unwrap();
        out.push((name, data));
    }
    out
}

/// A ustar tar of `members`, as the shard writer lays it out.
fn tar_of(members: &[(String, Vec<u8>)]) -> Vec<u8> {
    let mut builder = tar::Builder::new(Vec::new());
    for (name, data) in members {
        let mut header = tar::Header::new_ustar();
        header.set_path(name).unwrap();
        header.set_size(data.len() as u64);
        header.set_mode(0o644);
        header.set_cksum();
        builder.append(&header, data.as_slice()).unwrap();
    }
    builder.into_inner().unwrap()
}

/// Member campaigns: each fixture is one member of the shard; a case replaces that member (as
/// mutated, and for PNGs also with its chunk CRCs fixed) in a tar read without its index.
fn member_campaign(name: &str, pick: fn(&str) -> bool) {
    let (dir, tar, bytes, index, _) = shard();
    std::fs::remove_file(index).unwrap();
    let all = members(&bytes);
    let fixtures = all.iter().filter(|(n, _)| pick(n)).map(|(n, d)| Fixture::new(n.clone(), d.clone())).collect();
    campaign(name, CASES, fixtures, move |member, b| {
        let _keep = &dir;
        let mut variants = vec![b.to_vec()];
        if member.ends_with(".png") {
            variants.push(fix_crcs(b.to_vec()));
        }
        let mut result = Ok(());
        for variant in variants {
            let replaced: Vec<_> =
                all.iter().map(|(n, d)| (n.clone(), if n == member { variant.clone() } else { d.clone() })).collect();
            std::fs::write(&tar, tar_of(&replaced)).unwrap();
            result = result.and(outcome(&tar, "shard-000003.tar"));
        }
        result
    });
}

#[test]
fn fuzz_png_members() {
    member_campaign("shard-png", |n| n.ends_with(".png"));
}

#[test]
fn fuzz_camera_and_object_json_members() {
    member_campaign("shard-json", |n| n.ends_with(".json"));
}

#[test]
fn fuzz_camera_json_file() {
    let (dir, _, bytes, ..) = shard();
    let fixtures = members(&bytes)
        .into_iter()
        .filter(|(n, _)| n.ends_with("camera.json"))
        .map(|(n, d)| Fixture::new(n, d))
        .collect();
    let path = dir.path().join("camera.json");
    campaign("camera-json", CASES, fixtures, move |_, b| {
        std::fs::write(&path, b).unwrap();
        let _keep = &dir;
        match Camera::load(&path) {
            Ok(camera) => {
                holds_together(&camera);
                Ok(())
            }
            Err(e) => {
                let e = e.to_string();
                assert!(e.contains("camera.json"), "error does not name the file: {e}");
                Err(e)
            }
        }
    });
}

#[test]
fn the_fixture_shard_reads_back() {
    let (_dir, tar, bytes, ..) = shard();
    read_all(&tar).unwrap();
    let all = members(&bytes);
    assert_eq!(all.len(), 2 + 4 * 3);
    assert_eq!(fix_crcs(all[2].1.clone()), all[2].1, "the CRCs were already right");
}

// The harness (latentfusion_core::fuzz), tested here because a campaign needs the counting allocator.

fn panic_text(payload: Box<dyn std::any::Any + Send>) -> String {
    payload.downcast::<String>().map(|s| *s).unwrap_or_default()
}

/// Whether this run sets its own case count or seed.
fn long_or_replay() -> bool {
    std::env::var_os("LATENTFUSION_FUZZ_CASES").is_some() || std::env::var_os("LATENTFUSION_FUZZ_SEED").is_some()
}

#[test]
fn harness_a_panicking_parser_fails_the_campaign_naming_seed_and_edits() {
    let fixtures = vec![Fixture::new("digits", "12345678")];
    let caught = std::panic::catch_unwind(|| {
        campaign("self-test", 50, fixtures, |_, b| if b.len() > 8 { panic!("too long") } else { Ok(()) })
    });
    let message = panic_text(caught.unwrap_err());
    assert!(message.contains("seed ") && message.contains("(digits: ") && message.contains("too long"), "{message}");
}

#[test]
fn harness_counts_accepted_and_rejected_cases() {
    let fixtures = vec![Fixture::new("a", "abc"), Fixture::new("b", "1 2 3")];
    let r = campaign("counts", 200, fixtures, |_, b| if b.contains(&b'1') { Ok(()) } else { Err("no 1".into()) });
    if !long_or_replay() {
        assert_eq!(r.cases, 200);
    }
    assert_eq!(r.accepted + r.rejected, r.cases);
    assert!(r.accepted > 0 && r.rejected > 0 || long_or_replay(), "{r:?}");
}

#[test]
fn harness_fails_a_case_that_holds_more_than_the_memory_limit() {
    let caught = std::panic::catch_unwind(|| {
        campaign("memory", 3, vec![Fixture::new("any", "x")], |_, _| {
            let held = std::hint::black_box(vec![0u8; MEMORY_LIMIT + 1]);
            Err(format!("{} bytes", held.len()))
        })
    });
    let message = panic_text(caught.unwrap_err());
    assert!(message.contains(&format!("bytes, over {MEMORY_LIMIT}")), "{message}");
    let small = campaign("small", 3, vec![Fixture::new("any", "x")], |_, b| {
        Err(format!("{}", std::hint::black_box(vec![0u8; 1000 + b.len()]).len()))
    });
    assert!(small.peak.0 >= 1000 && small.peak.0 < 1 << 20, "{small:?}");
}
