//! MOPED (the paper's dataset, Experiments on the MOPED Dataset; the original's
//! `latentfusion/datasets/realsense.py`): one folder per object with `reference/<seq>/` and
//! `evaluation/<seq>/` captures (`color/NNNNNN.jpg`, `depth/NNNNNN.png` in mm, `mask/NNNNNN.png`,
//! `intrinsics.json`, `scene/trajectory.log`, `registration/`) and `reference/pointcloud_eval.ply`.
//!
//! Object frame: the registered frame shifted to the bounding-box centre of `pointcloud_eval.ply`,
//! for the points and every pose (the original centres on the bbox centre of its IsolationForest-
//! filtered `integrated_cropped.ply` points instead).

use std::path::{Path, PathBuf};

use glam::{DMat4, DVec3, DVec4};
use latentfusion_core::view::View;

use super::ply::read_points;
use super::{
    FrameRef, JsonFile, ObjectModel, Pinhole, PoseDataset, ReaderError, Role, ViewFiles, bounding_centre, file_name,
    load_view, make_camera, subdirs,
};

/// Metres per depth count.
const DEPTH_UNIT: f64 = 1e-3;

/// A MOPED root. Objects are its sub-folders that hold a `reference` folder, sorted by name; an
/// object's id is 1 + its position.
#[derive(Clone, Debug)]
pub struct MopedDataset {
    root: PathBuf,
    objects: Vec<String>,
}

impl MopedDataset {
    /// Lists the objects of `root`.
    pub fn open(root: &Path) -> Result<MopedDataset, ReaderError> {
        let objects: Vec<String> =
            subdirs(root)?.iter().filter(|d| d.join("reference").is_dir()).map(|d| file_name(d).to_string()).collect();
        if objects.is_empty() {
            return Err(ReaderError::field(root, "objects", "no sub-folder with a `reference` folder"));
        }
        Ok(MopedDataset { root: root.to_path_buf(), objects })
    }

    /// The object's folder name (e.g. `black_drill`).
    pub fn object_name(&self, obj_id: u32) -> Result<&str, ReaderError> {
        let index = (obj_id as usize).checked_sub(1).filter(|&i| i < self.objects.len());
        let dataset = self.root.display().to_string();
        index.map(|i| self.objects[i].as_str()).ok_or(ReaderError::NoSuchObject { dataset, obj_id })
    }

    /// The id of the object named `name`.
    pub fn object_id(&self, name: &str) -> Option<u32> {
        self.objects.iter().position(|o| o == name).map(|i| i as u32 + 1)
    }

    /// The capture folders of an object in a role (`reference/*` or `evaluation/*`), sorted by name;
    /// a frame's `scene_id` is its folder's position here.
    pub fn sequences(&self, obj_id: u32, role: Role) -> Result<Vec<PathBuf>, ReaderError> {
        let folder = match role {
            Role::Reference => "reference",
            Role::Query => "evaluation",
        };
        subdirs(&self.root.join(self.object_name(obj_id)?).join(folder))
    }

    /// `pointcloud_eval.ply` in the registered frame, and its bounding-box centre.
    fn registered_points(&self, obj_id: u32) -> Result<(Vec<DVec3>, DVec3), ReaderError> {
        let path = self.root.join(self.object_name(obj_id)?).join("reference/pointcloud_eval.ply");
        let points = read_points(&path, 1.0)?;
        let centre = bounding_centre(&points);
        Ok((points, centre))
    }
}

impl PoseDataset for MopedDataset {
    fn object_ids(&self) -> Vec<u32> {
        (1..=self.objects.len() as u32).collect()
    }

    /// The centred `pointcloud_eval.ply` points; no symmetries (the paper treats rinse_aid and
    /// cheezit as symmetric through ADD-S only); diameter = LatentFusion's bounding diameter.
    fn model(&self, obj_id: u32) -> Result<ObjectModel, ReaderError> {
        let (points, centre) = self.registered_points(obj_id)?;
        Ok(ObjectModel::asymmetric(points.into_iter().map(|p| p - centre).collect()))
    }

    fn frames(&self, obj_id: u32, role: Role) -> Result<Vec<FrameRef>, ReaderError> {
        let (_, centre) = self.registered_points(obj_id)?;
        let mut frames = Vec::new();
        for (scene_id, dir) in self.sequences(obj_id, role)?.iter().enumerate() {
            frames.extend(sequence_frames(dir, scene_id as u32, obj_id, centre)?);
        }
        Ok(frames)
    }

    /// `color/{im:06}.jpg`, `depth/{im:06}.png` (mm), `mask/{im:06}.png`.
    fn load(&self, frame: &FrameRef) -> Result<View, ReaderError> {
        let file = |folder: &str, ext: &str| frame.scene_dir.join(format!("{folder}/{:06}.{ext}", frame.im_id));
        let files = ViewFiles { color: file("color", "jpg"), depth: file("depth", "png"), mask: file("mask", "png") };
        load_view(&files, &frame.camera, frame.depth_unit)
    }
}

/// The frames of one capture folder, one per mask file, ascending. Frame n takes the log's entry n
/// (0-based position, which Open3D also writes as the entry header's first int), as the original's
/// `extrinsics[valid_ids]`; camera_from_object = trajectory⁻¹ · registration⁻¹ · shift(centre).
fn sequence_frames(dir: &Path, scene_id: u32, obj_id: u32, centre: DVec3) -> Result<Vec<FrameRef>, ReaderError> {
    let pinhole = read_intrinsics(&dir.join("intrinsics.json"))?;
    let log = dir.join("scene/trajectory.log");
    let trajectory = read_trajectory(&log)?;
    let world_from_object = read_registration(dir)?.inverse() * DMat4::from_translation(centre);
    let mut frames = Vec::new();
    for im_id in mask_frames(&dir.join("mask"))? {
        let world_from_camera = trajectory.get(im_id as usize).ok_or_else(|| {
            ReaderError::field(
                &log,
                format!("entry {im_id}"),
                format!("missing: the log has {} entries", trajectory.len()),
            )
        })?;
        let source = format!("{} entry {im_id}", log.display());
        let camera = make_camera(&source, &pinhole, world_from_camera.inverse() * world_from_object)?;
        let scene_dir = dir.to_path_buf();
        frames.push(FrameRef { scene_id, im_id, obj_id, gt_index: 0, camera, scene_dir, depth_unit: DEPTH_UNIT });
    }
    Ok(frames)
}

/// Open3D `intrinsics.json`: `width`, `height` and `intrinsic_matrix`, 9 values column-major.
fn read_intrinsics(path: &Path) -> Result<Pinhole, ReaderError> {
    let file = JsonFile::read(path)?;
    let width = file.field(&file.root, "", "width")?;
    let height = file.field(&file.root, "", "height")?;
    let m: [f64; 9] = file.field(&file.root, "", "intrinsic_matrix")?;
    Ok(Pinhole { size: (width, height), k: [[m[0], m[3], m[6]], [m[1], m[4], m[7]], [m[2], m[5], m[8]]] })
}

/// `registration/manual.json`, else `registration/registration.json` (`{"transform": 4x4 rows}`,
/// object_from_world), else the identity, as the original.
fn read_registration(dir: &Path) -> Result<DMat4, ReaderError> {
    let Some(path) =
        ["manual.json", "registration.json"].map(|f| dir.join("registration").join(f)).into_iter().find(|p| p.exists())
    else {
        return Ok(DMat4::IDENTITY);
    };
    let file = JsonFile::read(&path)?;
    let rows: [[f64; 4]; 4] = file.field(&file.root, "", "transform")?;
    affine(rows).map_err(|reason| ReaderError::field(&path, "transform", reason))
}

/// An Open3D trajectory log: per entry a line of 3 integers, then the 4 rows of camera-to-world.
fn read_trajectory(path: &Path) -> Result<Vec<DMat4>, ReaderError> {
    let text = std::fs::read_to_string(path).map_err(|e| ReaderError::io(path, e))?;
    let lines: Vec<(usize, &str)> = text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()).collect();
    lines
        .chunks(5)
        .enumerate()
        .map(|(n, entry)| {
            let field = format!("entry {n} (line {})", entry[0].0 + 1);
            trajectory_entry(entry).map_err(|reason| ReaderError::field(path, field, reason))
        })
        .collect()
}

/// One log entry: the header line, then 4 matrix rows.
fn trajectory_entry(entry: &[(usize, &str)]) -> Result<DMat4, String> {
    if entry.len() != 5 {
        return Err(format!("{} lines, expected a header and 4 matrix rows", entry.len()));
    }
    let header: Result<Vec<i64>, _> = entry[0].1.split_whitespace().map(str::parse).collect();
    if header.map_or(true, |h| h.len() != 3) {
        return Err(format!("header {:?} is not 3 integers", entry[0].1.trim()));
    }
    let mut rows = [[0.0; 4]; 4];
    for (row, &(_, line)) in rows.iter_mut().zip(&entry[1..]) {
        let values: Vec<f64> =
            line.split_whitespace().map(str::parse).collect::<Result<_, _>>().map_err(|e| format!("{line:?}: {e}"))?;
        *row = values.try_into().map_err(|v: Vec<f64>| format!("{line:?}: {} values, expected 4", v.len()))?;
    }
    affine(rows)
}

/// A 4x4 matrix from its rows; the last row must be (0, 0, 0, 1) and all values finite.
fn affine(rows: [[f64; 4]; 4]) -> Result<DMat4, String> {
    let m = DMat4::from_cols_array_2d(&rows).transpose();
    if !m.is_finite() || !m.row(3).abs_diff_eq(DVec4::W, 1e-9) {
        return Err(format!("expected finite values and a last row (0, 0, 0, 1): {rows:?}"));
    }
    Ok(m)
}

/// The frame numbers of the `NNNNNN.png` files of a mask folder, ascending.
fn mask_frames(dir: &Path) -> Result<Vec<u32>, ReaderError> {
    let io = |e| ReaderError::io(dir, e);
    let mut frames = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(io)? {
        let path = entry.map_err(io)?.path();
        let Some(stem) = path.file_name().and_then(|n| n.to_str()).and_then(|n| n.strip_suffix(".png")) else {
            continue;
        };
        match stem.parse::<u32>() {
            Ok(n) if stem.len() == 6 && stem.bytes().all(|b| b.is_ascii_digit()) => frames.push(n),
            _ => return Err(ReaderError::field(&path, "file name", "expected a 6-digit frame number, NNNNNN.png")),
        }
    }
    if frames.is_empty() {
        return Err(ReaderError::field(dir, "mask", "no NNNNNN.png files"));
    }
    frames.sort_unstable();
    Ok(frames)
}
