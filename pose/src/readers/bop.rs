//! BOP datasets (bop_toolkit `docs/bop_datasets_format.md`, read as the original's
//! `latentfusion/datasets/bop.py` does): `models_eval/models_info.json` and `obj_XXXXXX.ply` for the
//! models, `<split>/<6-digit scene>/scene_camera.json` and `scene_gt.json` for the frames, and
//! `rgb/`, `depth/`, `mask_visib/` images. Millimetres become metres; depth = count · depth_scale mm.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use glam::{DMat3, DMat4, DVec3};
use latentfusion_core::view::View;
use serde_json::Value;

use super::ply::read_points;
use super::{
    FrameRef, JsonFile, ObjectModel, Pinhole, PoseDataset, ReaderError, Role, ViewFiles, file_name, image_size,
    load_view, make_camera, subdirs,
};
use crate::metrics::ContinuousSymmetry;

/// Metres per millimetre.
const MM: f64 = 1e-3;

/// A BOP dataset folder such as `lm/` or `lmo/`. Object ids are BOP's `obj_id`s.
#[derive(Clone, Debug)]
pub struct BopDataset {
    root: PathBuf,
    reference_split: String,
    query_split: String,
    /// `models_info.json` per object, in metres; the points are read on demand.
    info: BTreeMap<u32, ObjectModel>,
}

impl BopDataset {
    /// Opens `root`, reading `models_eval/models_info.json`. References come from split `train` and
    /// queries from `test` (LatentFusion's LINEMOD protocol); see [`BopDataset::with_splits`].
    pub fn open(root: &Path) -> Result<BopDataset, ReaderError> {
        let info = read_models_info(&root.join("models_eval/models_info.json"))?;
        Ok(BopDataset { root: root.to_path_buf(), reference_split: "train".into(), query_split: "test".into(), info })
    }

    /// The same dataset with references from split `reference` and queries from split `query`.
    pub fn with_splits(self, reference: &str, query: &str) -> BopDataset {
        BopDataset { reference_split: reference.into(), query_split: query.into(), ..self }
    }

    /// The split folder name of a role.
    pub fn split(&self, role: Role) -> &str {
        match role {
            Role::Reference => &self.reference_split,
            Role::Query => &self.query_split,
        }
    }

    /// Every GT instance of every scene of `split` (folders with numeric names), ordered by scene,
    /// image and position in `scene_gt.json`.
    pub fn split_frames(&self, split: &str) -> Result<Vec<FrameRef>, ReaderError> {
        self.frames_of(split, None)
    }

    /// The scene ids of a role's split (its folders with numeric names), ascending.
    pub fn scene_ids(&self, role: Role) -> Result<BTreeSet<u32>, ReaderError> {
        Ok(self.scenes(self.split(role))?.into_iter().map(|(id, _)| id).collect())
    }

    /// The scenes of `split`: (id, folder) of its folders with numeric names, by name.
    fn scenes(&self, split: &str) -> Result<Vec<(u32, PathBuf)>, ReaderError> {
        let dirs = subdirs(&self.root.join(split))?;
        Ok(dirs.into_iter().filter_map(|dir| Some((file_name(&dir).parse().ok()?, dir))).collect())
    }

    /// The frames of `split`, of object `only` when given.
    fn frames_of(&self, split: &str, only: Option<u32>) -> Result<Vec<FrameRef>, ReaderError> {
        let mut frames = Vec::new();
        for (scene_id, dir) in self.scenes(split)? {
            frames.extend(scene_frames(scene_id, &dir, only)?);
        }
        Ok(frames)
    }

    fn info(&self, obj_id: u32) -> Result<&ObjectModel, ReaderError> {
        let dataset = self.root.display().to_string();
        self.info.get(&obj_id).ok_or(ReaderError::NoSuchObject { dataset, obj_id })
    }
}

impl PoseDataset for BopDataset {
    fn object_ids(&self) -> Vec<u32> {
        self.info.keys().copied().collect()
    }

    /// `models_info.json` fields and the vertices of `models_eval/obj_{id:06}.ply`, in metres.
    fn model(&self, obj_id: u32) -> Result<ObjectModel, ReaderError> {
        let info = self.info(obj_id)?;
        let points = read_points(&self.root.join(format!("models_eval/obj_{obj_id:06}.ply")), MM)?;
        Ok(ObjectModel { points, ..info.clone() })
    }

    fn frames(&self, obj_id: u32, role: Role) -> Result<Vec<FrameRef>, ReaderError> {
        self.info(obj_id)?;
        self.frames_of(self.split(role), Some(obj_id))
    }

    /// `rgb/{im:06}.png` (or `.jpg`), `depth/{im:06}.png`, `mask_visib/{im:06}_{gt:06}.png`.
    fn load(&self, frame: &FrameRef) -> Result<View, ReaderError> {
        let dir = &frame.scene_dir;
        let files = ViewFiles {
            color: color_path(dir, frame.im_id),
            depth: dir.join(format!("depth/{:06}.png", frame.im_id)),
            mask: dir.join(format!("mask_visib/{:06}_{:06}.png", frame.im_id, frame.gt_index)),
        };
        load_view(&files, &frame.camera, frame.depth_unit)
    }
}

/// `rgb/{im:06}.png`, or the `.jpg` of PBR renderings when there is no PNG.
fn color_path(dir: &Path, im_id: u32) -> PathBuf {
    let png = dir.join(format!("rgb/{im_id:06}.png"));
    let jpg = png.with_extension("jpg");
    if !png.exists() && jpg.exists() { jpg } else { png }
}

/// `{obj_id: {diameter, symmetries_discrete?, symmetries_continuous?}}` (mm) as models without points.
fn read_models_info(path: &Path) -> Result<BTreeMap<u32, ObjectModel>, ReaderError> {
    let file = JsonFile::read(path)?;
    let mut models = BTreeMap::new();
    for (obj_id, key, entry) in file.numbered()? {
        let diameter: f64 = file.field(entry, key, "diameter")?;
        if !(diameter.is_finite() && diameter > 0.0) {
            return Err(ReaderError::field(path, format!("{key}.diameter"), "must be positive"));
        }
        let discrete: Vec<[f64; 16]> = file.optional(entry, key, "symmetries_discrete")?.unwrap_or_default();
        let continuous: Vec<ContinuousSymmetry> =
            file.optional(entry, key, "symmetries_continuous")?.unwrap_or_default();
        let model = ObjectModel {
            points: Vec::new(),
            diameter: diameter * MM,
            symmetries_discrete: discrete.into_iter().map(discrete_in_metres).collect(),
            symmetries_continuous: continuous
                .into_iter()
                .map(|s| ContinuousSymmetry { offset: s.offset.map(|o| o * MM), ..s })
                .collect(),
        };
        models.insert(obj_id, model);
    }
    if models.is_empty() {
        return Err(ReaderError::field(path, "", "no objects"));
    }
    Ok(models)
}

/// A row-major 4x4 symmetry with its translation (elements 3, 7, 11) from mm to metres.
fn discrete_in_metres(mut m: [f64; 16]) -> [f64; 16] {
    for i in [3, 7, 11] {
        m[i] *= MM;
    }
    m
}

/// The GT instances of one scene folder (those of object `only`, when given): `scene_camera.json`
/// lists the images, `scene_gt.json` must hold an entry for each. Reads the header of each colour
/// image that shows a wanted instance, for the image size.
fn scene_frames(scene_id: u32, dir: &Path, only: Option<u32>) -> Result<Vec<FrameRef>, ReaderError> {
    let cameras = JsonFile::read(&dir.join("scene_camera.json"))?;
    let gts = JsonFile::read(&dir.join("scene_gt.json"))?;
    let gt_by_id: BTreeMap<u32, (&str, &Value)> = gts.numbered()?.into_iter().map(|(id, k, v)| (id, (k, v))).collect();
    let mut frames = Vec::new();
    for (im_id, key, camera) in cameras.numbered()? {
        let (k, depth_scale) = image_camera(&cameras, key, camera)?;
        let &(gt_key, list) = gt_by_id
            .get(&im_id)
            .ok_or_else(|| ReaderError::field(&gts.path, key, "missing (scene_camera.json lists this image)"))?;
        let instances = list.as_array().ok_or_else(|| ReaderError::field(&gts.path, gt_key, "expected a list"))?;
        let mut wanted = Vec::new();
        for (gt_index, instance) in instances.iter().enumerate() {
            let at = format!("{gt_key}[{gt_index}]");
            let (obj_id, pose) = instance_pose(&gts, instance, &at)?;
            if only.is_none_or(|o| o == obj_id) {
                wanted.push((gt_index, at, obj_id, pose));
            }
        }
        if wanted.is_empty() {
            continue;
        }
        let pinhole = Pinhole { size: image_size(&color_path(dir, im_id))?, k };
        for (gt_index, at, obj_id, pose) in wanted {
            // K comes from scene_camera.json, R and t from scene_gt.json: the error names both.
            let source = format!("{} {key} and {} {at}", cameras.path.display(), gts.path.display());
            let camera = make_camera(&source, &pinhole, pose)?;
            let (scene_dir, depth_unit) = (dir.to_path_buf(), depth_scale * MM);
            frames.push(FrameRef { scene_id, im_id, obj_id, gt_index, camera, scene_dir, depth_unit });
        }
    }
    Ok(frames)
}

/// `cam_K` (as rows) and `depth_scale` of the `scene_camera.json` entry `key`.
fn image_camera(cameras: &JsonFile, key: &str, entry: &Value) -> Result<([[f64; 3]; 3], f64), ReaderError> {
    let k: [f64; 9] = cameras.field(entry, key, "cam_K")?;
    let depth_scale: f64 = cameras.field(entry, key, "depth_scale")?;
    // Depths are f32 counts times depth_scale mm: 1e39 made every depth inf, 1e-300 every depth 0.
    let unit = depth_scale * MM;
    if !((unit as f32) >= f32::MIN_POSITIVE && ((f64::from(u16::MAX) * unit) as f32).is_finite()) {
        let reason = format!("{depth_scale} must be positive and keep the depths of 16-bit counts within f32");
        return Err(ReaderError::field(&cameras.path, format!("{key}.depth_scale"), reason));
    }
    Ok(([[k[0], k[1], k[2]], [k[3], k[4], k[5]], [k[6], k[7], k[8]]], depth_scale))
}

/// The `obj_id` and camera_from_object (metres) of the `scene_gt.json` instance at path `at`.
fn instance_pose(gts: &JsonFile, instance: &Value, at: &str) -> Result<(u32, DMat4), ReaderError> {
    let obj_id = gts.field(instance, at, "obj_id")?;
    let r: [f64; 9] = gts.field(instance, at, "cam_R_m2c")?;
    let t: [f64; 3] = gts.field(instance, at, "cam_t_m2c")?;
    Ok((obj_id, DMat4::from_mat3_translation(DMat3::from_cols_array(&r).transpose(), DVec3::from(t) * MM)))
}

#[cfg(test)]
mod tests {
    use serde_json::json;

    use super::*;

    /// A scene folder with one 8x6 image of object 1, its camera entry being `camera`.
    fn scene(camera: Value) -> tempfile::TempDir {
        let dir = tempfile::tempdir().unwrap();
        let gt = json!({"0": [{"obj_id": 1, "cam_R_m2c": [1, 0, 0, 0, 1, 0, 0, 0, 1], "cam_t_m2c": [0, 0, 400]}]});
        std::fs::write(dir.path().join("scene_camera.json"), json!({ "0": camera }).to_string()).unwrap();
        std::fs::write(dir.path().join("scene_gt.json"), gt.to_string()).unwrap();
        std::fs::create_dir(dir.path().join("rgb")).unwrap();
        image::RgbImage::new(8, 6).save(dir.path().join("rgb/000000.png")).unwrap();
        dir
    }

    const K: [f64; 9] = [9.0, 0.0, 3.5, 0.0, 9.5, 2.5, 0.0, 0.0, 1.0];

    #[test]
    fn a_bad_cam_k_names_scene_camera_json() {
        // K comes from scene_camera.json; the error named only scene_gt.json (R and t).
        let good = scene(json!({"cam_K": K, "depth_scale": 1.0}));
        assert_eq!(scene_frames(2, good.path(), None).unwrap().len(), 1);
        let bad = scene(json!({"cam_K": [-9.0, 0.0, 3.5, 0.0, 9.5, 2.5, 0.0, 0.0, 1.0], "depth_scale": 1.0}));
        let e = scene_frames(2, bad.path(), None).unwrap_err().to_string();
        assert!(e.contains("scene_camera.json 0 and ") && e.contains("scene_gt.json 0[0]: field `K`"), "{e}");
    }

    #[test]
    fn a_depth_scale_that_takes_depths_out_of_f32_is_an_error() {
        // 1e39 is a finite f64 but made every depth inf; 1e-300 made every depth 0.
        for scale in [1e39, 1e-300, 0.0, -1.0] {
            let dir = scene(json!({"cam_K": K, "depth_scale": scale}));
            let e = scene_frames(2, dir.path(), None).unwrap_err().to_string();
            assert!(e.contains("scene_camera.json: field `0.depth_scale`") && e.contains("within f32"), "{e}");
        }
        // The largest and smallest scales of real datasets are fine.
        for scale in [10.0, 0.1] {
            assert_eq!(
                scene_frames(2, scene(json!({"cam_K": K, "depth_scale": scale})).path(), None).unwrap().len(),
                1
            );
        }
    }
}
