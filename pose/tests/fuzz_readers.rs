//! Fuzz tests of the pose crate's readers (docs/fuzzing.md): seeded byte mutations of a latent
//! object file, a BOP results CSV, each file of a tiny BOP dataset written here (models_info, the
//! model PLY, scene_camera, scene_gt and the rgb, depth and mask PNGs, the rgb also from the
//! photographs of ../shared/data/textures when present) and of a tiny MOPED capture (intrinsics,
//! trajectory log, registration, point cloud, JPEG and PNG images). Every case must be an error
//! naming the file or a result that holds together; none may panic or hold more than the
//! harness's memory limit.

use std::path::{Path, PathBuf};

use glam::{DMat3, Quat, Vec3};
use image::{GrayImage, ImageBuffer, Luma, Rgb, RgbImage};
use latentfusion_core::fuzz::{Fixture, campaign};
use latentfusion_core::{Camera, Intrinsics, Rigid, Viewport};
use latentfusion_pose::coarse::TemplateBank;
use latentfusion_pose::ibr::ReferenceView;
use latentfusion_pose::latent::{LatentObject, ReferenceCamera};
use latentfusion_pose::metrics::{BopResult, read_results, write_results};
use latentfusion_pose::readers::{BopDataset, MopedDataset, PoseDataset, Role};
use latentfusion_trainer::config::LatentFusionConfig;
use serde_json::json;

latentfusion_core::peak_alloc!();

/// Cases per campaign in the default run, in those whose cases read a whole dataset, and in the
/// one that also decodes photographs: about 50 s of cases in all three fuzz test files on a
/// loaded 2-core machine (docs/fuzzing.md).
const CASES: u64 = 2000;
const DATASET: u64 = 1500;
const PHOTO: u64 = 600;

/// `Ok` when `result` is, else `Err` with its message, which must name `named`.
fn named<T, E: std::fmt::Display>(result: Result<T, E>, named: &str) -> Result<T, String> {
    result.map_err(|e| {
        let e = e.to_string();
        assert!(e.contains(named), "error does not name {named}: {e}");
        e
    })
}

/// A latent object with one 4 px reference view and a bank of two 2 px templates.
fn latent_object() -> LatentObject {
    let intrinsics = Intrinsics { fx: 500.0, fy: 510.0, cx: 320.0, cy: 240.0, width: 640, height: 480 };
    let pose = |a: f32| Rigid::from_quat(Quat::from_rotation_z(a), Vec3::new(0.1, 0.0, 3.0));
    let viewport = Viewport { x0: 100.0, y0: 80.0, x1: 300.0, y1: 280.0 };
    let side = 4;
    let view = ReferenceView {
        intrinsics: intrinsics.crop(&viewport, side),
        camera_from_object: pose(0.0),
        color: RgbImage::from_fn(side, side, |x, y| Rgb([x as u8 * 60, y as u8 * 60, 7])),
        mask: GrayImage::from_fn(side, side, |x, _| Luma([if x > 1 { 255 } else { 0 }])),
        depth: ImageBuffer::from_fn(side, side, |x, y| Luma([if x > 1 { 2.5 + 0.01 * y as f32 } else { 0.0 }])),
    };
    let bank = TemplateBank {
        size: 2,
        intrinsics,
        distance: 2.5,
        camera_dist: 9.0,
        rotations: vec![Quat::IDENTITY, Quat::from_rotation_y(1.0)],
        depth: vec![-1.0, -0.25, 0.5, 1.0, 0.125, 0.0, -0.75, 0.3],
        mask: vec![true, false, true, true, false, false, true, false],
    };
    LatentObject {
        latent: (0..2 * 8).map(|i| (i as f32 * 0.3).cos()).collect(),
        shape: [2, 2, 2, 2],
        model: LatentFusionConfig::smoke(),
        object_scale: 2.5,
        references: vec![ReferenceCamera { view: 0, intrinsics, camera_from_object: pose(0.0), viewport }],
        views: vec![view],
        bank: Some(bank),
    }
}

#[test]
fn fuzz_latent_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("object.lfl");
    latent_object().save(&path).unwrap();
    let fixtures = vec![Fixture::new("object.lfl", std::fs::read(&path).unwrap())];
    campaign("latent-file", CASES, fixtures, move |_, b| {
        std::fs::write(&path, b).unwrap();
        let o = named(LatentObject::load(&path), "object.lfl")?;
        assert_eq!(o.latent.len(), o.shape.iter().product::<usize>(), "payload and shape disagree");
        assert!(o.object_scale.is_finite() && o.object_scale > 0.0, "object_scale {}", o.object_scale);
        for r in &o.references {
            let (k, v) = (r.intrinsics, r.viewport);
            assert!(k.fx > 0.0 && k.fx.is_finite() && r.camera_from_object.rotation.is_finite(), "{r:?}");
            assert!(v.width() > 0.0 && v.height() > 0.0 && v.width().is_finite() && v.height().is_finite(), "{v:?}");
        }
        assert!(o.model.parts().is_ok(), "inconsistent model accepted");
        assert_eq!(o.views.len(), o.references.len(), "a view per reference");
        for v in &o.views {
            let size = v.color.dimensions();
            assert!(v.mask.dimensions() == size && v.depth.dimensions() == size, "view images disagree");
        }
        if let Some(b) = &o.bank {
            let n = b.rotations.len() * b.size * b.size;
            assert!(b.depth.len() == n && b.mask.len() == n && b.depth.iter().all(|d| d.is_finite()), "bank");
        }
        Ok(())
    });
}

fn results() -> Vec<BopResult> {
    let pose = |a: f32| Rigid::from_quat(Quat::from_rotation_y(a), Vec3::new(0.01, -0.02, 0.5));
    (0..4).map(|i| BopResult::from_pose_m(2, i, 1 + i % 2, 0.5 + i as f64, &pose(i as f32), 0.25)).collect()
}

#[test]
fn fuzz_results_csv() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("results.csv");
    write_results(&path, &results()).unwrap();
    let written = std::fs::read(&path).unwrap();
    let spaced = String::from_utf8(written.clone()).unwrap().replace(',', " , ").replace('\n', "\r\n");
    let fixtures = vec![Fixture::new("written.csv", written), Fixture::new("spaced.csv", spaced)];
    campaign("results-csv", CASES, fixtures, move |_, b| {
        std::fs::write(&path, b).unwrap();
        for (_, r) in named(read_results(&path), "results.csv")? {
            let finite = r.rotation.iter().chain(&r.translation).chain([&r.score, &r.time]).all(|v| v.is_finite());
            assert!(finite, "non-finite values accepted: {r:?}");
            let m = DMat3::from_cols_array(&r.rotation).transpose();
            assert!((m.transpose() * m).abs_diff_eq(DMat3::IDENTITY, 1e-2) && m.determinant() > 0.0, "R {m}");
        }
        Ok(())
    });
}

const W: u32 = 8;
const H: u32 = 6;

/// Writes `bytes` to `root/rel`, making its folders.
fn put(root: &Path, rel: &str, bytes: &[u8]) {
    let path = root.join(rel);
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(path, bytes).unwrap();
}

/// The PNG (or JPEG) bytes of `image`.
fn encoded(image: impl Into<image::DynamicImage>, format: image::ImageFormat) -> Vec<u8> {
    let mut out = std::io::Cursor::new(Vec::new());
    image.into().write_to(&mut out, format).unwrap();
    out.into_inner()
}

/// A BOP dataset of object 1 (a PLY triangle) in test scene 000002, images 0 and 4.
fn write_bop(root: &Path) {
    let write = |rel: &str, bytes: &[u8]| put(root, rel, bytes);
    let info = json!({"1": {"diameter": 60.0, "symmetries_continuous": [{"axis": [0, 0, 1], "offset": [0, 0, 5]}]}});
    write("models_eval/models_info.json", &serde_json::to_vec_pretty(&info).unwrap());
    let ply = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n\
        element face 1\nproperty list uchar int vertex_indices\nend_header\n10 -5 30\n-20 0.5 1\n3 2 -1.5\n3 0 1 2\n";
    write("models_eval/obj_000001.ply", ply.as_bytes());
    let scene = root.join("test/000002");
    let k = [9.0, 0.0, 3.5, 0.0, 9.5, 2.5, 0.0, 0.0, 1.0];
    let r = [0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0];
    let cameras = json!({"0": {"cam_K": k, "depth_scale": 0.1}, "4": {"cam_K": k, "depth_scale": 1.0}});
    let gts = json!({"0": [{"obj_id": 1, "cam_R_m2c": r, "cam_t_m2c": [0, 10, 400]}],
                     "4": [{"obj_id": 1, "cam_R_m2c": r, "cam_t_m2c": [5, 0, 500]}]});
    write("test/000002/scene_camera.json", &serde_json::to_vec(&cameras).unwrap());
    write("test/000002/scene_gt.json", &serde_json::to_vec(&gts).unwrap());
    for im in [0, 4] {
        std::fs::create_dir_all(scene.join("rgb")).unwrap();
        RgbImage::from_fn(W, H, |x, y| Rgb([x as u8 * 30, y as u8 * 40, im]))
            .save(scene.join(format!("rgb/{im:06}.png")))
            .unwrap();
        std::fs::create_dir_all(scene.join("depth")).unwrap();
        let depth = ImageBuffer::<Luma<u16>, Vec<u16>>::from_fn(W, H, |x, y| Luma([(4000 + x + 10 * y) as u16]));
        depth.save(scene.join(format!("depth/{im:06}.png"))).unwrap();
        std::fs::create_dir_all(scene.join("mask_visib")).unwrap();
        let mask = GrayImage::from_fn(W, H, |x, _| Luma([if x < 4 { 255 } else { 0 }]));
        mask.save(scene.join(format!("mask_visib/{im:06}_000000.png"))).unwrap();
    }
}

/// Reads the whole BOP dataset at `root`: models, frames and views, each checked.
fn read_bop(root: &Path) -> Result<(), String> {
    let dataset = BopDataset::open(root).map_err(|e| e.to_string())?;
    for id in dataset.object_ids() {
        let model = dataset.model(id).map_err(|e| e.to_string())?;
        assert!(model.diameter.is_finite() && model.diameter > 0.0, "diameter {}", model.diameter);
        assert!(!model.points.is_empty() && model.points.iter().all(|p| p.is_finite()), "model points");
        for frame in dataset.frames(id, Role::Query).map_err(|e| e.to_string())? {
            check_view(&dataset, &frame)?;
        }
    }
    Ok(())
}

/// Loads a frame: Ok when its images have the camera's size, its depths are finite and not
/// negative and its camera holds together.
fn check_view(dataset: &dyn PoseDataset, frame: &latentfusion_pose::readers::FrameRef) -> Result<(), String> {
    let view = dataset.load(frame).map_err(|e| e.to_string())?;
    let k = frame.camera.intrinsics;
    let size = (k.width, k.height);
    assert_eq!((view.color.dimensions(), view.depth.dimensions(), view.mask.dimensions()), (size, size, size));
    assert!(view.depth.pixels().all(|p| p.0[0].is_finite() && p.0[0] >= 0.0), "bad depth accepted");
    assert!(frame.depth_unit.is_finite() && frame.depth_unit > 0.0, "depth unit {}", frame.depth_unit);
    camera_holds_together(&frame.camera);
    Ok(())
}

fn camera_holds_together(camera: &Camera) {
    let (k, pose) = (camera.intrinsics, camera.camera_from_object);
    assert!(k.fx > 0.0 && k.fy > 0.0 && k.fx.is_finite() && k.fy.is_finite() && k.width > 0, "accepted {k:?}");
    assert!((pose.rotation.determinant() - 1.0).abs() < 1e-2 && pose.translation.is_finite(), "{pose:?}");
}

/// The dataset's files, relative to its root.
fn files(root: &Path, dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            out.extend(files(root, &path));
        } else {
            out.push(path.strip_prefix(root).unwrap().to_path_buf());
        }
    }
    out.sort();
    out
}

/// A campaign over the dataset at `root` written by `write`: each fixture is named by the file it
/// replaces (relative to the root, and ` <- source` when its bytes come from elsewhere); a case
/// writes the mutated bytes there, reads the dataset with `read`, and puts the file back. Errors
/// must name a file of the dataset.
fn dataset_campaign(
    name: &str,
    cases: u64,
    write: fn(&Path),
    read: fn(&Path) -> Result<(), String>,
    pick: fn(&str) -> bool,
    extra: Vec<Fixture>,
) {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path());
    read(dir.path()).unwrap();
    let originals: Vec<Fixture> = files(dir.path(), dir.path())
        .iter()
        .map(|rel| Fixture::new(rel.to_string_lossy(), std::fs::read(dir.path().join(rel)).unwrap()))
        .collect();
    let mut fixtures: Vec<Fixture> = originals.iter().filter(|f| pick(&f.name)).cloned().collect();
    fixtures.extend(extra);
    let root = dir.path().display().to_string();
    campaign(name, cases, fixtures, move |fixture, b| {
        let rel = fixture.split(" <- ").next().unwrap();
        let path = dir.path().join(rel);
        std::fs::write(&path, b).unwrap();
        let result = read(dir.path());
        std::fs::write(&path, &originals.iter().find(|f| f.name == rel).unwrap().bytes).unwrap();
        // Usually the replaced file; a file that disagrees with it (an image of another size than
        // the mutated intrinsics) may be the one named.
        result.inspect_err(|e| assert!(e.contains(&root), "error names no file of the dataset: {e}"))
    });
}

fn bop_campaign(name: &str, pick: fn(&str) -> bool) {
    dataset_campaign(name, DATASET, write_bop, read_bop, pick, Vec::new());
}

#[test]
fn fuzz_bop_json() {
    bop_campaign("bop-json", |rel| rel.ends_with(".json"));
}

#[test]
fn fuzz_bop_model_ply() {
    bop_campaign("bop-ply", |rel| rel.ends_with(".ply"));
}

#[test]
fn fuzz_bop_images() {
    bop_campaign("bop-png", |rel| rel.ends_with(".png"));
}

#[test]
fn fuzz_bop_photographs() {
    // Real PNGs (8-bit grey and RGB photographs) in the colour image's place.
    let textures = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/textures");
    let photos: Vec<Fixture> = Fixture::shared(&textures, &["brick.png", "chelsea.png"])
        .into_iter()
        .map(|f| Fixture::new(format!("test/000002/rgb/000000.png <- {}", f.name), f.bytes))
        .collect();
    if photos.is_empty() {
        return;
    }
    dataset_campaign("bop-photo", PHOTO, write_bop, read_bop, |_| false, photos);
}

/// A MOPED root with object `drill`: a point cloud, and reference capture `seq` of two frames
/// (intrinsics, trajectory log, registration, JPEG colour, 16-bit depth, masks).
fn write_moped(root: &Path) {
    let ply = "ply\nformat ascii 1.0\nelement vertex 3\nproperty double x\nproperty double y\nproperty double z\n\
        end_header\n0.1 0 0\n0 0.2 0\n0 0 -0.1\n";
    put(root, "drill/reference/pointcloud_eval.ply", ply.as_bytes());
    let intrinsics = json!({"width": W, "height": H, "intrinsic_matrix": [9, 0, 0, 0, 9.5, 0, 3.5, 2.5, 1]});
    put(root, "drill/reference/seq/intrinsics.json", intrinsics.to_string().as_bytes());
    let entry = |n: usize, z: f64| format!("{n} {n} {}\n1 0 0 0.1\n0 0 -1 0\n0 1 0 {z}\n0 0 0 1\n", n + 1);
    put(root, "drill/reference/seq/scene/trajectory.log", format!("{}{}", entry(0, -2.0), entry(1, -2.5)).as_bytes());
    let registration = json!({"transform": [[1, 0, 0, 0.5], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]});
    put(root, "drill/reference/seq/registration/registration.json", registration.to_string().as_bytes());
    for im in 0..2u32 {
        let color = RgbImage::from_fn(W, H, |x, y| Rgb([x as u8 * 30, y as u8 * 40, 50 * im as u8]));
        put(root, &format!("drill/reference/seq/color/{im:06}.jpg"), &encoded(color, image::ImageFormat::Jpeg));
        let depth = ImageBuffer::<Luma<u16>, Vec<u16>>::from_fn(W, H, |x, y| Luma([(2000 + x + 10 * y) as u16]));
        put(root, &format!("drill/reference/seq/depth/{im:06}.png"), &encoded(depth, image::ImageFormat::Png));
        let mask = GrayImage::from_fn(W, H, |x, _| Luma([if x < 4 { 255 } else { 0 }]));
        put(root, &format!("drill/reference/seq/mask/{im:06}.png"), &encoded(mask, image::ImageFormat::Png));
    }
}

/// Reads the whole MOPED root: the model, the reference frames and their views, each checked.
fn read_moped(root: &Path) -> Result<(), String> {
    let dataset = MopedDataset::open(root).map_err(|e| e.to_string())?;
    let model = dataset.model(1).map_err(|e| e.to_string())?;
    assert!(model.diameter.is_finite() && !model.points.is_empty() && model.points.iter().all(|p| p.is_finite()));
    for frame in dataset.frames(1, Role::Reference).map_err(|e| e.to_string())? {
        check_view(&dataset, &frame)?;
    }
    Ok(())
}

#[test]
fn fuzz_moped() {
    dataset_campaign("moped", DATASET, write_moped, read_moped, |_| true, Vec::new());
}
