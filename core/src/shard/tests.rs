//! Round-trip, determinism and corruption tests of the shard writer and reader.

use std::path::Path;

use glam::{Quat, Vec3};
use image::{GrayImage, ImageBuffer, Luma, Rgb, RgbImage};
use serde_json::json;

use super::*;
use crate::camera::{Camera, Intrinsics, Rigid};
use crate::view::View;
use crate::viewport::Viewport;

/// A view with a colour pattern, a depth gradient inside a disc (0 outside) and the disc's mask.
fn synthetic_view(v: usize, camera: Camera) -> View {
    let (w, h) = (camera.intrinsics.width, camera.intrinsics.height);
    let inside = |x: u32, y: u32| {
        let (dx, dy) = (x as f32 - w as f32 / 2.0, y as f32 - h as f32 / 2.0);
        dx * dx + dy * dy < (w.min(h) as f32 / 2.5).powi(2)
    };
    let z0 = 1.0 + v as f32;
    View {
        color: RgbImage::from_fn(w, h, |x, y| Rgb([(x * 7) as u8, (y * 5) as u8, (v * 40) as u8])),
        depth: ImageBuffer::from_fn(w, h, |x, y| Luma([if inside(x, y) { z0 + 0.01 * x as f32 } else { 0.0 }])),
        mask: GrayImage::from_fn(w, h, |x, y| Luma([if inside(x, y) { 255 } else { 0 }])),
        camera,
    }
}

fn pose(v: usize) -> Rigid {
    Rigid::from_quat(Quat::from_rotation_y(0.4 * v as f32), Vec3::new(0.1, -0.05, 2.0 + v as f32))
}

/// Object "a": two full-frame views (the second far, so its depth_scale exceeds 1e-4); object "b":
/// one crop-mode view with a viewport and the full-frame intrinsics.
fn fixture() -> Vec<(String, Vec<View>, Option<Intrinsics>)> {
    let full = Intrinsics { fx: 40.0, fy: 41.0, cx: 16.2, cy: 11.7, width: 32, height: 24 };
    let mut far = synthetic_view(1, Camera::new(full, pose(1)));
    far.depth.put_pixel(16, 12, Luma([20.0]));
    let a = vec![synthetic_view(0, Camera::new(full, pose(0))), far];
    let vp = Viewport { x0: 4.0, y0: 2.0, x1: 20.0, y1: 18.0 };
    let crop = Camera { intrinsics: full.crop(&vp, 16), camera_from_object: pose(2), viewport: Some(vp) };
    vec![("a".into(), a, None), ("b".into(), vec![synthetic_view(2, crop)], Some(full))]
}

fn write_fixture(dir: &Path, index: usize) -> ShardSummary {
    let mut writer = ShardWriter::create(dir, index, json!({"seed": 7, "generator": "test"})).unwrap();
    for (key, views, full) in fixture() {
        let encoded: Vec<_> = views.iter().map(|v| encode_view(v, full.as_ref()).unwrap()).collect();
        let object = ObjectJson { source: format!("{key}.obj"), ..ObjectJson::new(&key, 0.2) };
        writer.add_object(&key, &object, &encoded).unwrap();
    }
    writer.finish().unwrap()
}

fn assert_views_round_trip(reader: &ShardReader) {
    for (key, views, full) in fixture() {
        for (v, want) in views.iter().enumerate() {
            let got = reader.read_view(&key, v).unwrap();
            let scale = reader.read_camera(&key, v).unwrap().depth_scale.unwrap();
            assert_eq!(scale, depth_scale_for(want.max_depth()));
            assert_eq!(got.color, want.color);
            assert_eq!(got.mask, want.mask);
            for (g, w) in got.depth.pixels().zip(want.depth.pixels()) {
                assert_eq!(g.0[0] == 0.0, w.0[0] == 0.0, "background must round-trip exactly");
                assert!((g.0[0] - w.0[0]).abs() <= scale / 2.0 + 1e-6 * w.0[0], "{} vs {}", g.0[0], w.0[0]);
            }
            assert_eq!(got.camera.intrinsics, want.camera.intrinsics);
            assert_eq!(got.camera.viewport, want.camera.viewport);
            let (gr, wr) = (got.camera.camera_from_object, want.camera.camera_from_object);
            assert!(gr.rotation.abs_diff_eq(wr.rotation, 1e-5) && gr.translation == wr.translation);
            let stored_full = reader.read_camera(&key, v).unwrap().full_frame.map(|f| (f.width, f.height, f.k));
            assert_eq!(stored_full, full.map(|f| (f.width, f.height, f.k())));
        }
    }
}

#[test]
fn views_round_trip_through_a_shard() {
    let dir = tempfile::tempdir().unwrap();
    let summary = write_fixture(dir.path(), 3);
    assert_eq!((summary.objects, summary.views), (2, 3));
    assert_eq!(summary.tar, dir.path().join("shard-000003.tar"));
    let reader = ShardReader::open(&summary.tar).unwrap();
    assert_eq!(reader.objects().iter().map(|o| (o.key.as_str(), o.views)).collect::<Vec<_>>(), [("a", 2), ("b", 1)]);
    assert_eq!(reader.index().meta["seed"], 7);
    let b = reader.read_object("b").unwrap();
    assert_eq!((b.key.as_str(), b.source.as_str(), b.diameter), ("b", "b.obj", 0.2));
    assert!(reader.read_camera("a", 1).unwrap().depth_scale.unwrap() > MIN_DEPTH_SCALE);
    assert_views_round_trip(&reader);
    // The index path opens the same shard.
    assert_eq!(ShardReader::open(&summary.index).unwrap().index(), reader.index());
}

#[test]
fn identical_input_gives_identical_bytes() {
    let (d1, d2) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let (s1, s2) = (write_fixture(d1.path(), 0), write_fixture(d2.path(), 0));
    assert_eq!(std::fs::read(&s1.tar).unwrap(), std::fs::read(&s2.tar).unwrap());
    assert_eq!(std::fs::read(&s1.index).unwrap(), std::fs::read(&s2.index).unwrap());
}

#[test]
fn index_offsets_point_at_the_member_bytes_and_tar_order_is_fixed() {
    let dir = tempfile::tempdir().unwrap();
    let summary = write_fixture(dir.path(), 0);
    let tar = std::fs::read(&summary.tar).unwrap();
    let index = ShardIndex::load(&summary.index).unwrap();
    assert_eq!(index.tar_bytes, tar.len() as u64);
    let mut archive = tar::Archive::new(tar.as_slice());
    let mut names = Vec::new();
    for entry in archive.entries().unwrap() {
        let mut entry = entry.unwrap();
        let name = entry.path().unwrap().to_string_lossy().into_owned();
        let header = entry.header();
        assert_eq!((header.mtime().unwrap(), header.uid().unwrap(), header.gid().unwrap()), (0, 0, 0));
        assert_eq!(header.mode().unwrap(), 0o644);
        assert!(header.username().unwrap().unwrap_or("").is_empty());
        let mut data = Vec::new();
        std::io::Read::read_to_end(&mut entry, &mut data).unwrap();
        let key = name.split_once('.').unwrap().0;
        let [off, size] = index.objects.iter().find(|o| o.key == key).unwrap().members[&name];
        assert_eq!(&tar[off as usize..(off + size) as usize], data.as_slice(), "{name}");
        names.push(name);
    }
    let mut want = vec![object_member("a")];
    want.extend((0..2).flat_map(|v| ViewPart::ALL.map(|p| view_member("a", v, p))));
    want.push(object_member("b"));
    want.extend(ViewPart::ALL.map(|p| view_member("b", 0, p)));
    assert_eq!(names, want);
}

#[test]
fn reader_without_index_rebuilds_it_from_the_tar() {
    let dir = tempfile::tempdir().unwrap();
    let summary = write_fixture(dir.path(), 0);
    let with_index = ShardReader::open(&summary.tar).unwrap().index().objects.clone();
    std::fs::remove_file(&summary.index).unwrap();
    let reader = ShardReader::open(&summary.tar).unwrap();
    assert_eq!(reader.objects(), with_index.as_slice());
    assert!(reader.index().meta.is_null());
    assert_views_round_trip(&reader);
}

#[test]
fn truncated_or_resized_tars_are_errors_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let summary = write_fixture(dir.path(), 0);
    let tar = std::fs::read(&summary.tar).unwrap();
    let index = ShardIndex::load(&summary.index).unwrap();
    let [off, size] = index.objects[1].members[&view_member("b", 0, ViewPart::Color)];
    // Cut in the middle of a member: with the index, a size mismatch; without, a truncation.
    std::fs::write(&summary.tar, &tar[..(off + size / 2) as usize]).unwrap();
    let err = ShardReader::open(&summary.tar).unwrap_err();
    assert!(matches!(err, ShardError::SizeMismatch { .. }), "{err}");
    assert!(err.to_string().contains("shard-000000.tar"), "{err}");
    assert!(!is_complete(dir.path(), 0));
    std::fs::remove_file(&summary.index).unwrap();
    let err = ShardReader::open(&summary.tar).unwrap_err();
    assert!(err.to_string().contains("shard-000000.tar"), "{err}");
    assert!(matches!(err, ShardError::Truncated { .. }) && err.to_string().contains("b.000.color.png"), "{err}");
    // A cut in the middle of a header.
    std::fs::write(&summary.tar, &tar[..(off - 200) as usize]).unwrap();
    let err = ShardReader::open(&summary.tar).unwrap_err().to_string();
    assert!(err.contains("shard-000000.tar"), "{err}");
}

#[test]
fn an_index_with_another_size_or_offset_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let summary = write_fixture(dir.path(), 0);
    let text = std::fs::read_to_string(&summary.index).unwrap();
    let mut index: ShardIndex = serde_json::from_str(&text).unwrap();
    index.tar_bytes += 512;
    std::fs::write(&summary.index, serde_json::to_vec(&index).unwrap()).unwrap();
    let err = ShardReader::open(&summary.tar).unwrap_err().to_string();
    assert!(err.contains("shard-000000.tar") && err.contains("tar_bytes"), "{err}");
    // Offsets swapped between two members: the header check catches it on read.
    index.tar_bytes -= 512;
    let members = &mut index.objects[0].members;
    let (color, depth) = (view_member("a", 0, ViewPart::Color), view_member("a", 0, ViewPart::Depth));
    let c = members[&color];
    members.insert(color.clone(), members[&depth]);
    members.insert(depth, c);
    std::fs::write(&summary.index, serde_json::to_vec(&index).unwrap()).unwrap();
    let reader = ShardReader::open(&summary.tar).unwrap();
    let err = reader.read_member(&color).unwrap_err().to_string();
    assert!(err.contains("shard-000000.tar") && err.contains(&color), "{err}");
    assert!(matches!(reader.read_view("a", 5), Err(ShardError::MissingMember { .. })));
    // Bad JSON names the index file and serde's field.
    std::fs::write(&summary.index, text.replace("\"tar_bytes\"", "\"tar_byte\"")).unwrap();
    let err = ShardReader::open(&summary.tar).unwrap_err().to_string();
    assert!(err.contains("shard-000000.json") && err.contains("tar_byte"), "{err}");
}

#[test]
fn keys_with_dots_and_repeated_keys_are_rejected() {
    let dir = tempfile::tempdir().unwrap();
    let (_, views, _) = fixture().remove(0);
    let encoded = [encode_view(&views[0], None).unwrap()];
    let mut writer = ShardWriter::create(dir.path(), 0, json!({})).unwrap();
    let err = writer.add_object("obj.v2", &ObjectJson::new("obj.v2", 1.0), &encoded).unwrap_err();
    assert!(matches!(err, ShardError::Key { .. }), "{err}");
    writer.add_object("obj", &ObjectJson::new("obj", 1.0), &encoded).unwrap();
    let again = writer.add_object("obj", &ObjectJson::new("obj", 1.0), &encoded);
    assert!(matches!(again, Err(ShardError::Key { .. })));
    let err = writer.add_object("other", &ObjectJson::new("obj", 1.0), &encoded).unwrap_err().to_string();
    assert!(err.contains("key") && err.contains("\"other\""), "the record's key must be the object's: {err}");
    let err = writer.add_object("other", &ObjectJson::new("other", f32::NAN), &encoded).unwrap_err().to_string();
    assert!(err.contains("other.object.json") && err.contains("diameter"), "{err}");
}

#[test]
fn an_unfinished_writer_leaves_only_a_tmp_file() {
    let dir = tempfile::tempdir().unwrap();
    let (_, views, _) = fixture().remove(0);
    let encoded = [encode_view(&views[0], None).unwrap()];
    let mut writer = ShardWriter::create(dir.path(), 4, json!({})).unwrap();
    writer.add_object("obj", &ObjectJson::new("obj", 1.0), &encoded).unwrap();
    drop(writer);
    let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(names, ["shard-000004.tar.tmp"]);
    assert!(!is_complete(dir.path(), 4));
    let folder = ShardFolder::open(dir.path()).unwrap();
    assert!(folder.readers.is_empty() && folder.skipped.is_empty(), "a .tmp is no shard: {folder:?}");
}

#[test]
fn folders_are_read_in_shard_order_and_is_complete_checks_the_pair() {
    let dir = tempfile::tempdir().unwrap();
    for i in [10, 2] {
        write_fixture(dir.path(), i);
    }
    std::fs::write(dir.path().join("notes.tar"), b"").unwrap();
    let tars = |dir: &Path| -> Vec<_> {
        ShardFolder::open(dir).unwrap().readers.iter().map(|r| r.tar_path().to_path_buf()).collect()
    };
    assert_eq!(tars(dir.path()), [dir.path().join(shard_name(2)), dir.path().join(shard_name(10))]);
    assert!(is_complete(dir.path(), 2) && is_complete(dir.path(), 10) && !is_complete(dir.path(), 3));
    std::fs::remove_file(dir.path().join(index_name(10))).unwrap();
    assert!(!is_complete(dir.path(), 10), "a tar without its index is not complete (a reader rebuilds it)");
    write_fixture(dir.path(), 10);
    // Rewriting a complete shard: until finish, the old pair stays complete.
    let writer = ShardWriter::create(dir.path(), 2, json!({})).unwrap();
    assert!(is_complete(dir.path(), 2));
    writer.finish().unwrap();
    assert!(is_complete(dir.path(), 2));
    assert!(ShardReader::open(&dir.path().join(shard_name(2))).unwrap().objects().is_empty());
}

#[test]
fn a_folder_opens_its_readable_shards_rebuilds_missing_indexes_and_reports_the_rest() {
    let dir = tempfile::tempdir().unwrap();
    for i in 0..4 {
        write_fixture(dir.path(), i);
    }
    // 1: truncated, with its index; 2: index lost (rebuilt from the tar); 3: index lost and truncated;
    // 5: an index whose tar is gone.
    let cut = |i: usize| {
        let tar = dir.path().join(shard_name(i));
        let bytes = std::fs::read(&tar).unwrap();
        std::fs::write(&tar, &bytes[..bytes.len() - 1536]).unwrap();
    };
    cut(1);
    std::fs::remove_file(dir.path().join(index_name(2))).unwrap();
    std::fs::remove_file(dir.path().join(index_name(3))).unwrap();
    cut(3);
    std::fs::copy(dir.path().join(index_name(0)), dir.path().join(index_name(5))).unwrap();
    std::fs::write(dir.path().join("shard-000006.tar.tmp"), b"half").unwrap();
    let folder = ShardFolder::open(dir.path()).unwrap();
    let tars: Vec<_> = folder.readers.iter().map(|r| r.tar_path().to_path_buf()).collect();
    assert_eq!(tars, [dir.path().join(shard_name(0)), dir.path().join(shard_name(2))]);
    assert_eq!(folder.readers.iter().map(ShardReader::index_rebuilt).collect::<Vec<_>>(), [false, true]);
    assert_eq!(folder.readers[1].objects(), folder.readers[0].objects(), "the rebuilt index has the same members");
    let skipped: Vec<_> = folder.skipped.iter().map(|s| s.path.clone()).collect();
    let want = [dir.path().join(shard_name(1)), dir.path().join(shard_name(3)), dir.path().join(index_name(5))];
    assert_eq!(skipped, want);
    assert!(folder.skipped[0].reason.contains("tar_bytes"), "{:?}", folder.skipped[0]);
    assert!(folder.skipped[1].reason.contains("truncated"), "{:?}", folder.skipped[1]);
    assert!(folder.skipped[2].reason.contains("without its tar"), "{:?}", folder.skipped[2]);
    assert!(ShardFolder::open(&dir.path().join("nowhere")).is_err());
}
