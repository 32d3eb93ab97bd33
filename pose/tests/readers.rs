//! The dataset readers against tiny hand-written BOP, MOPED and shard datasets: cameras, poses in
//! metres (with MOPED's inversion, registration and centring), depth units, masks, models,
//! symmetries and frame order; malformed inputs give errors that name the file and the field.

use std::path::Path;

use glam::{DMat3, DMat4, DVec3, Mat3, Quat, Vec2, Vec3};
use image::{GrayImage, ImageBuffer, Luma, Rgb, RgbImage};
use latentfusion_core::shard::{ObjectJson, ShardWriter, encode_view};
use latentfusion_core::view::View;
use latentfusion_core::{Camera, Intrinsics, Rigid, Viewport};
use latentfusion_pose::metrics::ContinuousSymmetry;
use latentfusion_pose::readers::{
    BopDataset, FrameRef, MopedDataset, PoseDataset, ReaderError, Role, ShardDataset, shards::MAX_MODEL_POINTS,
};
use serde_json::{Value, json};

const W: u32 = 64;
const H: u32 = 48;

fn write(path: &Path, bytes: impl AsRef<[u8]>) {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(path, bytes).unwrap();
}

fn write_json(path: &Path, value: &Value) {
    write(path, serde_json::to_string_pretty(value).unwrap());
}

fn save(path: &Path, save: impl FnOnce(&Path) -> image::ImageResult<()>) {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    save(path).unwrap();
}

/// Colour pattern of image `im`: exact in PNG.
fn color(im: u32) -> RgbImage {
    RgbImage::from_fn(W, H, |x, y| Rgb([(3 * x) as u8, (5 * y) as u8, (7 * im) as u8]))
}

/// Raw 16-bit depth counts of image `im`.
fn depth_count(im: u32, x: u32, y: u32) -> u16 {
    (1000 + x + 100 * y + 7 * im) as u16
}

/// Mask of instance `gt`: the columns x < 10 + 5·gt, written with the value 7 in the first row
/// (any non-zero value is the object).
fn mask(gt: usize) -> GrayImage {
    GrayImage::from_fn(W, H, |x, y| Luma([if x < 10 + 5 * gt as u32 { if y == 0 { 7 } else { 255 } } else { 0 }]))
}

fn ply(header: &str, rows: &[String]) -> String {
    format!("ply\nformat ascii 1.0\n{header}end_header\n{}\n", rows.join("\n"))
}

// ---------------------------------------------------------------------------------------------
// BOP

const K: [f64; 9] = [50.0, 0.0, 31.5, 0.0, 51.0, 23.5, 0.0, 0.0, 1.0];
/// 90° about z, row-major: R x̂ = ŷ.
const RZ90: [f64; 9] = [0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0];
/// Vertices of obj_000001.ply (mm, exact in f32).
const OBJ1: [[f64; 3]; 3] = [[12.5, -7.25, 30.0], [-40.0, 0.5, 1.0], [3.0, 2.0, -1.5]];

/// GT translation (mm) of object `obj` in image `im`.
fn t_mm(im: u32, obj: u32) -> [f64; 3] {
    [10.0 * im as f64, -20.0, 400.0 + 100.0 * obj as f64]
}

/// One scene of a split: for each image, the objects listed in its scene_gt.json in order.
fn write_bop_scene(dir: &Path, images: &[(u32, &[u32])]) {
    let (mut cameras, mut gts) = (serde_json::Map::new(), serde_json::Map::new());
    for &(im, objs) in images {
        cameras.insert(im.to_string(), json!({"cam_K": K, "depth_scale": 0.1, "view_level": 0}));
        let list: Vec<Value> =
            objs.iter().map(|&o| json!({"obj_id": o, "cam_R_m2c": RZ90, "cam_t_m2c": t_mm(im, o)})).collect();
        gts.insert(im.to_string(), Value::Array(list));
        save(&dir.join(format!("rgb/{im:06}.png")), |p| color(im).save(p));
        let depth = ImageBuffer::<Luma<u16>, Vec<u16>>::from_fn(W, H, |x, y| Luma([depth_count(im, x, y)]));
        save(&dir.join(format!("depth/{im:06}.png")), |p| depth.save(p));
        for gt in 0..objs.len() {
            save(&dir.join(format!("mask_visib/{im:06}_{gt:06}.png")), |p| mask(gt).save(p));
        }
    }
    write_json(&dir.join("scene_camera.json"), &Value::Object(cameras));
    write_json(&dir.join("scene_gt.json"), &Value::Object(gts));
}

/// Objects 1 (continuous symmetry about z through (0, 0, 5 mm)) and 2 (a discrete symmetry); train
/// scene 1 shows object 1 in images 0 and 1; test scene 2 shows objects 2 and 1 in images 0, 3, 10.
fn write_bop(root: &Path) {
    let info = json!({
        "1": {"diameter": 100.0, "min_x": -40.0, "min_y": -7.25, "min_z": -1.5, "size_x": 52.5, "size_y": 9.25,
              "size_z": 31.5, "symmetries_continuous": [{"axis": [0, 0, 1], "offset": [0, 0, 5]}]},
        "2": {"diameter": 50.5, "symmetries_discrete": [[-1, 0, 0, 10, 0, -1, 0, -20, 0, 0, 1, 30, 0, 0, 0, 1]]},
    });
    write_json(&root.join("models_eval/models_info.json"), &info);
    let rows: Vec<String> = OBJ1.iter().map(|v| format!("{} {} {} 0 0 1", v[0], v[1], v[2])).collect();
    let header = "element vertex 3\nproperty float x\nproperty float y\nproperty float z\nproperty float nx\n\
        property float ny\nproperty float nz\nelement face 1\nproperty list uchar int vertex_indices\n";
    let mut rows1 = rows;
    rows1.push("3 0 1 2".into());
    write(&root.join("models_eval/obj_000001.ply"), ply(header, &rows1));
    let header2 = "element vertex 2\nproperty double x\nproperty double y\nproperty double z\n";
    write(&root.join("models_eval/obj_000002.ply"), ply(header2, &["0.125 1 2".into(), "-3 4 5.5".into()]));
    write_bop_scene(&root.join("train/000001"), &[(0, &[1]), (1, &[1])]);
    write_bop_scene(&root.join("test/000002"), &[(10, &[2, 1]), (0, &[2, 1]), (3, &[2, 1])]);
}

fn bop_fixture() -> (tempfile::TempDir, BopDataset) {
    let dir = tempfile::tempdir().unwrap();
    write_bop(dir.path());
    let ds = BopDataset::open(dir.path()).unwrap();
    (dir, ds)
}

fn assert_bop_camera(frame: &FrameRef) {
    let k = frame.camera.intrinsics;
    assert_eq!(k, Intrinsics { fx: 50.0, fy: 51.0, cx: 31.5, cy: 23.5, width: W, height: H });
    let pose = frame.camera.camera_from_object;
    assert!(pose.rotation.abs_diff_eq(Mat3::from_cols(Vec3::Y, -Vec3::X, Vec3::Z), 1e-6), "{pose:?}");
    let t = t_mm(frame.im_id, frame.obj_id).map(|v| (v / 1000.0) as f32);
    assert!(pose.translation.abs_diff_eq(Vec3::from(t), 1e-7), "{:?} vs {t:?}", pose.translation);
    assert_eq!(frame.camera.viewport, None);
}

#[test]
fn bop_models_in_metres_with_symmetries() {
    let (_dir, ds) = bop_fixture();
    assert_eq!(ds.object_ids(), vec![1, 2]);
    let m1 = ds.model(1).unwrap();
    assert_eq!(m1.points, OBJ1.map(|v| DVec3::from(v) * 1e-3).to_vec());
    assert!((m1.diameter - 0.1).abs() < 1e-15);
    assert_eq!(m1.symmetries_continuous, vec![ContinuousSymmetry { axis: [0.0, 0.0, 1.0], offset: [0.0, 0.0, 0.005] }]);
    assert!(m1.symmetries_discrete.is_empty());
    let m2 = ds.model(2).unwrap();
    assert_eq!(m2.points, vec![DVec3::new(0.125, 1.0, 2.0) * 1e-3, DVec3::new(-3.0, 4.0, 5.5) * 1e-3]);
    assert!((m2.diameter - 0.0505).abs() < 1e-15 && m2.symmetries_continuous.is_empty());
    let s = m2.symmetries_discrete[0];
    let expected = [-1.0, 0.0, 0.0, 0.01, 0.0, -1.0, 0.0, -0.02, 0.0, 0.0, 1.0, 0.03, 0.0, 0.0, 0.0, 1.0];
    assert!(s.iter().zip(expected).all(|(a, b)| (a - b).abs() < 1e-15), "{s:?}");
}

#[test]
fn bop_frames_cameras_and_order() {
    let (dir, ds) = bop_fixture();
    let refs = ds.frames(1, Role::Reference).unwrap();
    let ids: Vec<_> = refs.iter().map(|f| (f.scene_id, f.im_id, f.gt_index)).collect();
    assert_eq!(ids, vec![(1, 0, 0), (1, 1, 0)]);
    assert_eq!(refs[0].scene_dir, dir.path().join("train/000001"));
    assert!((refs[0].depth_unit - 1e-4).abs() < 1e-18);
    refs.iter().for_each(assert_bop_camera);
    // Image ids sort numerically (10 after 3); object 1 is instance 1 of each test image.
    let queries = ds.frames(1, Role::Query).unwrap();
    let ids: Vec<_> = queries.iter().map(|f| (f.scene_id, f.im_id, f.obj_id, f.gt_index)).collect();
    assert_eq!(ids, vec![(2, 0, 1, 1), (2, 3, 1, 1), (2, 10, 1, 1)]);
    queries.iter().for_each(assert_bop_camera);
    let all = ds.split_frames("test").unwrap();
    let ids: Vec<_> = all.iter().map(|f| (f.im_id, f.obj_id, f.gt_index)).collect();
    assert_eq!(ids, vec![(0, 2, 0), (0, 1, 1), (3, 2, 0), (3, 1, 1), (10, 2, 0), (10, 1, 1)]);
    let swapped = ds.with_splits("test", "train");
    assert_eq!(swapped.frames(2, Role::Reference).unwrap().len(), 3);
    assert_eq!(swapped.frames(1, Role::Query).unwrap(), refs);
}

#[test]
fn bop_view_has_metric_depth_and_the_instance_mask() {
    let (_dir, ds) = bop_fixture();
    let frame = &ds.frames(1, Role::Query).unwrap()[1]; // image 3, instance 1
    let view = ds.load(frame).unwrap();
    assert_eq!(view.camera, frame.camera);
    assert_eq!(view.color, color(3));
    // count · 0.1 mm: (1000 + 5 + 200 + 21) · 1e-4 m at (5, 2).
    assert!((view.depth.get_pixel(5, 2).0[0] - 0.1226).abs() < 1e-7);
    for (x, y, p) in view.depth.enumerate_pixels() {
        assert!((p.0[0] as f64 - depth_count(3, x, y) as f64 * 1e-4).abs() < 1e-7);
    }
    // Instance 1's mask (x < 15), binarised to 0/255.
    let expected = GrayImage::from_fn(W, H, |x, _| Luma([if x < 15 { 255 } else { 0 }]));
    assert_eq!(view.mask, expected);
    // An 8-bit depth image is refused, naming the file.
    let depth = frame.scene_dir.join("depth/000003.png");
    save(&depth, |p| GrayImage::new(W, H).save(p));
    let e = ds.load(frame).unwrap_err().to_string();
    assert!(e.contains("depth/000003.png") && e.contains("expected 16-bit grayscale"), "{e}");
}

#[test]
fn bop_missing_scene_gt_entries_name_the_file_and_field() {
    let (dir, ds) = bop_fixture();
    let path = dir.path().join("test/000002/scene_gt.json");
    let mut gt: Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    gt.as_object_mut().unwrap().remove("3");
    write_json(&path, &gt);
    let e = ds.frames(1, Role::Query).unwrap_err().to_string();
    assert!(e.contains("000002/scene_gt.json") && e.contains("field `3`: missing"), "{e}");
    gt["0"][1].as_object_mut().unwrap().remove("cam_t_m2c");
    write_json(&path, &gt);
    let e = ds.split_frames("test").unwrap_err().to_string();
    assert!(e.contains("scene_gt.json") && e.contains("`0[1].cam_t_m2c`: missing"), "{e}");
    gt["0"][1]["cam_t_m2c"] = json!([1, "two", 3]);
    write_json(&path, &gt);
    let e = ds.split_frames("test").unwrap_err().to_string();
    assert!(e.contains("`0[1].cam_t_m2c`") && e.contains("invalid type"), "{e}");
}

#[test]
fn bop_bad_json_and_bad_ply_name_the_file() {
    let (dir, ds) = bop_fixture();
    let info = dir.path().join("models_eval/models_info.json");
    write(&info, "{\"1\": {\"diameter\": 100.0,");
    let e = BopDataset::open(dir.path()).unwrap_err();
    assert!(matches!(e, ReaderError::Json { .. }), "{e:?}");
    assert!(e.to_string().contains("models_info.json: bad JSON"), "{e}");
    write(&info, "{\"1\": {\"diameter\": \"big\"}}");
    let e = BopDataset::open(dir.path()).unwrap_err().to_string();
    assert!(e.contains("models_info.json") && e.contains("`1.diameter`"), "{e}");
    let obj = dir.path().join("models_eval/obj_000002.ply");
    let header = "element vertex 2\nproperty double x\nproperty double y\nproperty double z\n";
    write(&obj, ply(header, &["0.125 1 2".into(), "-3 abc 5.5".into()]));
    let e = ds.model(2).unwrap_err().to_string();
    assert!(e.contains("obj_000002.ply") && e.contains("element vertex") && e.contains("abc"), "{e}");
    write(&obj, ply("element vertex 1\nproperty double x\nproperty double y\n", &["1 2".into()]));
    let e = ds.model(2).unwrap_err().to_string();
    assert!(e.contains("obj_000002.ply") && e.contains("vertex 0: property z"), "{e}");
    assert!(matches!(ds.frames(9, Role::Query), Err(ReaderError::NoSuchObject { obj_id: 9, .. })));
}

// ---------------------------------------------------------------------------------------------
// MOPED

/// pointcloud_eval.ply (metres): bounding box [0.4, 0.8] x [0, 0.2] x [-0.1, 0.1], centre (0.6, 0.1, 0).
const CLOUD: [[f64; 3]; 4] = [[0.4, 0.0, -0.1], [0.8, 0.2, 0.1], [0.6, 0.1, 0.1], [0.5, 0.05, 0.0]];
const CENTRE: DVec3 = DVec3::new(0.6, 0.1, 0.0);

fn matrix_rows(m: DMat4) -> [[f64; 4]; 4] {
    m.transpose().to_cols_array_2d()
}

fn log_entry(n: usize, world_from_camera: DMat4) -> String {
    let rows = matrix_rows(world_from_camera).map(|r| r.map(|v| format!("{v:.10}")).join("\t"));
    format!("{n} {n} {}\n{}\n", n + 1, rows.join("\n"))
}

/// A capture folder: its trajectory (camera-to-world) and the frames that have masks.
fn write_sequence(dir: &Path, trajectory: &[DMat4], masked: &[u32], registration: &[(&str, DMat4)]) {
    let intrinsics = json!({"width": W, "height": H, "intrinsic_matrix": [50, 0, 0, 0, 51, 0, 31.5, 23.5, 1]});
    write_json(&dir.join("intrinsics.json"), &intrinsics);
    let log: String = trajectory.iter().enumerate().map(|(n, m)| log_entry(n, *m)).collect();
    write(&dir.join("scene/trajectory.log"), log + "\n");
    for (name, m) in registration {
        write_json(&dir.join("registration").join(name), &json!({"transform": matrix_rows(*m)}));
    }
    for &im in masked {
        save(&dir.join(format!("color/{im:06}.jpg")), |p| RgbImage::from_pixel(W, H, Rgb([100, 150, 200])).save(p));
        let depth = ImageBuffer::<Luma<u16>, Vec<u16>>::from_pixel(W, H, Luma([1234 + im as u16]));
        save(&dir.join(format!("depth/{im:06}.png")), |p| depth.save(p));
        save(&dir.join(format!("mask/{im:06}.png")), |p| mask(im as usize).save(p));
    }
}

fn translation(x: f64, y: f64, z: f64) -> DMat4 {
    DMat4::from_translation(DVec3::new(x, y, z))
}

/// Object `toy` (and a folder without `reference/`, which is no object). Reference `seq_a`: 3 log
/// entries, masks for frames 0 and 2, manual.json (x + 0.5) preferred over registration.json.
/// Evaluation `seq_b`: registration.json only, a 90° rotation about z.
fn write_moped(root: &Path) {
    let rows: Vec<String> = CLOUD.iter().map(|p| format!("{} {} {}", p[0], p[1], p[2])).collect();
    let header = "element vertex 4\nproperty double x\nproperty double y\nproperty double z\n";
    write(&root.join("toy/reference/pointcloud_eval.ply"), ply(header, &rows));
    std::fs::create_dir_all(root.join("notes")).unwrap();
    let turned = DMat4::from_rotation_y(1.0) * translation(0.3, 0.0, -2.0);
    let trajectory = [translation(0.0, 0.0, -2.0), turned, translation(0.1, 0.0, -3.0)];
    let registration = [("manual.json", translation(0.5, 0.0, 0.0)), ("registration.json", DMat4::IDENTITY)];
    write_sequence(&root.join("toy/reference/seq_a"), &trajectory, &[0, 2], &registration);
    let rz90 = DMat4::from_rotation_z(std::f64::consts::FRAC_PI_2);
    write_sequence(
        &root.join("toy/evaluation/seq_b"),
        &[translation(0.0, 0.0, -2.0)],
        &[0],
        &[("registration.json", rz90)],
    );
}

fn moped_fixture() -> (tempfile::TempDir, MopedDataset) {
    let dir = tempfile::tempdir().unwrap();
    write_moped(dir.path());
    let ds = MopedDataset::open(dir.path()).unwrap();
    (dir, ds)
}

fn assert_pose(frame: &FrameRef, rotation: DMat3, translation: DVec3) {
    let pose = frame.camera.camera_from_object;
    assert!(pose.rotation.as_dmat3().abs_diff_eq(rotation, 1e-6), "{pose:?} vs {rotation:?}");
    assert!(pose.translation.as_dvec3().abs_diff_eq(translation, 1e-6), "{pose:?} vs {translation:?}");
}

#[test]
fn moped_model_is_centred_on_its_bounding_box() {
    let (_dir, ds) = moped_fixture();
    assert_eq!((ds.object_ids(), ds.object_id("toy"), ds.object_name(1).unwrap()), (vec![1], Some(1), "toy"));
    let model = ds.model(1).unwrap();
    let expected: Vec<DVec3> = CLOUD.iter().map(|&p| DVec3::from(p) - CENTRE).collect();
    assert!(model.points.iter().zip(&expected).all(|(a, b)| a.abs_diff_eq(*b, 1e-15)), "{:?}", model.points);
    // Corners at √(0.2² + 0.1² + 0.1²) from the centre.
    assert!((model.diameter - 2.0 * 0.06f64.sqrt()).abs() < 1e-12, "{}", model.diameter);
    assert!(model.symmetries_discrete.is_empty() && model.symmetries_continuous.is_empty());
}

#[test]
fn moped_poses_invert_the_log_and_apply_registration_and_centring() {
    let (dir, ds) = moped_fixture();
    let refs = ds.frames(1, Role::Reference).unwrap();
    let k = Intrinsics { fx: 50.0, fy: 51.0, cx: 31.5, cy: 23.5, width: W, height: H };
    assert!(refs.iter().all(|f| f.camera.intrinsics == k && f.depth_unit == 1e-3 && f.obj_id == 1));
    assert_eq!(refs.iter().map(|f| (f.scene_id, f.im_id)).collect::<Vec<_>>(), vec![(0, 0), (0, 2)]);
    assert_eq!(refs[0].scene_dir, dir.path().join("toy/reference/seq_a"));
    // x_c = C⁻¹ T⁻¹ (p + c) with C = translate(0, 0, -2), T = translate(0.5, 0, 0): t = c - (0.5, 0, 0) + (0, 0, 2).
    assert_pose(&refs[0], DMat3::IDENTITY, DVec3::new(0.1, 0.1, 2.0));
    // Frame 2 takes log entry 2 (not the second entry): C = translate(0.1, 0, -3).
    assert_pose(&refs[1], DMat3::IDENTITY, DVec3::new(0.0, 0.1, 3.0));
    // Evaluation: T = Rz(90°) so T⁻¹ = Rz(-90°): t = Rz(-90°) c + (0, 0, 2) = (c.y, -c.x, 2).
    let queries = ds.frames(1, Role::Query).unwrap();
    assert_eq!(queries.len(), 1);
    let rz_minus = DMat3::from_cols(DVec3::new(0.0, -1.0, 0.0), DVec3::X, DVec3::Z);
    assert_pose(&queries[0], rz_minus, DVec3::new(0.1, -0.6, 2.0));
    // The pose maps the centred model onto the registered cloud seen by the camera.
    let model = ds.model(1).unwrap();
    let camera_from_world = translation(0.0, 0.0, 2.0);
    for (p, raw) in model.points.iter().zip(CLOUD) {
        let expected = camera_from_world
            .transform_point3(DMat4::from_rotation_z(-std::f64::consts::FRAC_PI_2).transform_point3(DVec3::from(raw)));
        let got = queries[0].camera.camera_from_object.point(p.as_vec3()).as_dvec3();
        assert!(got.abs_diff_eq(expected, 1e-6), "{got} vs {expected}");
    }
}

#[test]
fn moped_view_depth_in_metres() {
    let (_dir, ds) = moped_fixture();
    let frame = &ds.frames(1, Role::Reference).unwrap()[1];
    let view = ds.load(frame).unwrap();
    assert!(view.depth.pixels().all(|p| (p.0[0] - 1.236).abs() < 1e-6));
    assert_eq!(view.mask, GrayImage::from_fn(W, H, |x, _| Luma([if x < 20 { 255 } else { 0 }])));
    // JPEG colour: close to the uniform colour written.
    assert!(view.color.pixels().all(|p| p.0.iter().zip([100u8, 150, 200]).all(|(&a, b)| a.abs_diff(b) <= 3)));
}

#[test]
fn moped_malformed_trajectory_and_missing_entries_name_the_file_and_entry() {
    let (dir, ds) = moped_fixture();
    let log = dir.path().join("toy/reference/seq_a/scene/trajectory.log");
    let text = std::fs::read_to_string(&log).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    write(&log, lines[..5].join("\n"));
    let e = ds.frames(1, Role::Reference).unwrap_err().to_string();
    assert!(e.contains("trajectory.log") && e.contains("`entry 2`: missing: the log has 1 entries"), "{e}");
    let mut broken: Vec<String> = lines.iter().map(|l| l.to_string()).collect();
    broken[7] = "0 1 x 0".into();
    write(&log, broken.join("\n"));
    let e = ds.frames(1, Role::Reference).unwrap_err().to_string();
    assert!(e.contains("trajectory.log") && e.contains("`entry 1 (line 6)`") && e.contains("\"0 1 x 0\""), "{e}");
    let intrinsics = dir.path().join("toy/evaluation/seq_b/intrinsics.json");
    write_json(&intrinsics, &json!({"width": W, "height": H}));
    let e = ds.frames(1, Role::Query).unwrap_err().to_string();
    assert!(e.contains("intrinsics.json") && e.contains("`intrinsic_matrix`: missing"), "{e}");
}

// ---------------------------------------------------------------------------------------------
// Shards

const FULL: Intrinsics = Intrinsics { fx: 60.0, fy: 62.0, cx: 31.3, cy: 23.8, width: W, height: H };
/// The object: a sphere off the object origin.
const CENTER: Vec3 = Vec3::new(0.2, -0.1, 0.15);
const RADIUS: f32 = 0.3;

fn shard_pose(v: usize) -> Rigid {
    let q = Quat::from_axis_angle(Vec3::new(1.0, 2.0, 0.5).normalize(), 1.3 * v as f32);
    let origin = Vec3::new(0.0, 0.0, 1.2);
    Rigid::from_quat(q, origin - q * CENTER) // the sphere's centre on the optical axis at z = 1.2
}

/// The exact view of the sphere through `camera` (z-depth of the first hit of each pixel-centre ray).
fn sphere_view(camera: Camera) -> View {
    let k = camera.intrinsics;
    let centre = camera.camera_from_object.point(CENTER);
    let hit = |x: u32, y: u32| {
        let d = k.ray_direction(Vec2::new(x as f32 + 0.5, y as f32 + 0.5));
        let (a, b, c) = (d.dot(d), d.dot(centre), centre.dot(centre) - RADIUS * RADIUS);
        let disc = b * b - a * c;
        (disc >= 0.0).then(|| (b - disc.sqrt()) / a)
    };
    View {
        color: RgbImage::from_pixel(k.width, k.height, Rgb([90, 90, 90])),
        depth: ImageBuffer::from_fn(k.width, k.height, |x, y| Luma([hit(x, y).unwrap_or(0.0)])),
        mask: GrayImage::from_fn(k.width, k.height, |x, y| Luma([if hit(x, y).is_some() { 255 } else { 0 }])),
        camera,
    }
}

/// Object `full`: 5 full-frame views; object `crop`: 2 crop-mode views (32², zoom distance 3).
fn write_shards(dir: &Path) -> (Vec<View>, Vec<View>) {
    let full: Vec<View> = (0..5).map(|v| sphere_view(Camera::new(FULL, shard_pose(v)))).collect();
    let crop: Vec<View> = (5..7)
        .map(|v| {
            let pose = shard_pose(v);
            let viewport = Viewport::zoom(&FULL, pose.translation, 32, 3.0);
            sphere_view(Camera {
                intrinsics: FULL.crop(&viewport, 32),
                camera_from_object: pose,
                viewport: Some(viewport),
            })
        })
        .collect();
    let mut writer = ShardWriter::create(dir, 0, json!({})).unwrap();
    let encode =
        |views: &[View], k: Option<&Intrinsics>| views.iter().map(|v| encode_view(v, k).unwrap()).collect::<Vec<_>>();
    writer.add_object("full", &ObjectJson::new("full", 1.0), &encode(&full, None)).unwrap();
    writer.add_object("crop", &ObjectJson::new("crop", 1.0), &encode(&crop, Some(&FULL))).unwrap();
    writer.finish().unwrap();
    (full, crop)
}

#[test]
fn shard_frames_carry_the_written_cameras() {
    let dir = tempfile::tempdir().unwrap();
    let (full, crop) = write_shards(dir.path());
    let ds = ShardDataset::open(dir.path()).unwrap();
    assert_eq!((ds.object_ids(), ds.key(1).unwrap(), ds.key(2).unwrap()), (vec![1, 2], "full", "crop"));
    for (obj_id, views) in [(1, &full), (2, &crop)] {
        let frames = ds.frames(obj_id, Role::Query).unwrap();
        assert_eq!(frames, ds.frames(obj_id, Role::Reference).unwrap());
        assert_eq!(frames.iter().map(|f| f.im_id).collect::<Vec<_>>(), (0..views.len() as u32).collect::<Vec<_>>());
        for (frame, view) in frames.iter().zip(views.iter()) {
            let (got, want) = (frame.camera, view.camera);
            assert_eq!((got.intrinsics, got.viewport), (want.intrinsics, want.viewport));
            assert!(got.camera_from_object.rotation.abs_diff_eq(want.camera_from_object.rotation, 1e-5));
            assert!(got.camera_from_object.translation.abs_diff_eq(want.camera_from_object.translation, 1e-6));
            let loaded = ds.load(frame).unwrap();
            assert_eq!((loaded.mask.clone(), loaded.camera), (view.mask.clone(), frame.camera));
            let dz = loaded
                .depth
                .pixels()
                .zip(view.depth.pixels())
                .map(|(a, b)| (a.0[0] - b.0[0]).abs())
                .fold(0.0, f32::max);
            assert!(dz <= 0.6 * frame.depth_unit as f32, "{dz}");
        }
    }
}

#[test]
fn shard_models_lie_on_the_object() {
    let dir = tempfile::tempdir().unwrap();
    let (full, _) = write_shards(dir.path());
    let ds = ShardDataset::open(dir.path()).unwrap();
    let pixels: usize = full.iter().map(View::mask_area).sum();
    assert!(pixels > MAX_MODEL_POINTS, "{pixels} pixels: the fixture must exercise subsampling");
    for obj_id in [1, 2] {
        let model = ds.model(obj_id).unwrap();
        assert_eq!(model, ds.model(obj_id).unwrap(), "deterministic");
        assert!(!model.points.is_empty() && model.points.len() <= MAX_MODEL_POINTS);
        for p in &model.points {
            let r = (*p - CENTER.as_dvec3()).length();
            assert!((r - RADIUS as f64).abs() < 1e-3, "point {p} at {r} from the centre");
        }
        // Views from several sides: the bounding diameter is close to 2r.
        assert!((model.diameter - 2.0 * RADIUS as f64).abs() < 0.06, "{}", model.diameter);
    }
    assert_eq!(ds.model(1).unwrap().points.len(), MAX_MODEL_POINTS);
    assert!(matches!(ds.model(3), Err(ReaderError::NoSuchObject { obj_id: 3, .. })));
}
