//! The project's own shards (docs/shards.md, `latentfusion_core::shard`) as a pose dataset with exact
//! ground truth: every object key's views (full-frame or crop-mode) with their cameras, in object
//! units (scale 1), and a model back-projected from the views' depth.

use std::path::{Path, PathBuf};

use glam::{DVec3, Vec2};
use latentfusion_core::Camera;
use latentfusion_core::shard::{ShardReader, ViewPart, view_member};
use latentfusion_core::view::View;
use latentfusion_trainer::data::open_shards;

use super::{FrameRef, ObjectModel, PoseDataset, ReaderError, Role, bounding_diameter};

/// The most points an object's model keeps.
pub const MAX_MODEL_POINTS: usize = 2048;

/// The readable shards of a folder. Objects are numbered from 1 in shard order, then tar order.
#[derive(Clone, Debug)]
pub struct ShardDataset {
    dir: PathBuf,
    shards: Vec<ShardReader>,
    /// (shard position, key) per object.
    objects: Vec<(usize, String)>,
}

impl ShardDataset {
    /// Opens every shard of `dir` (`latentfusion_trainer::data::open_shards`: a lost index is
    /// rebuilt, an unreadable shard skipped with a warning).
    pub fn open(dir: &Path) -> Result<ShardDataset, ReaderError> {
        let shards = open_shards(dir)?.readers;
        let objects: Vec<_> =
            shards.iter().enumerate().flat_map(|(s, r)| r.objects().iter().map(move |o| (s, o.key.clone()))).collect();
        if objects.is_empty() {
            return Err(ReaderError::field(dir, "shards", "no readable shard with objects"));
        }
        Ok(ShardDataset { dir: dir.to_path_buf(), shards, objects })
    }

    /// The shard key of an object.
    pub fn key(&self, obj_id: u32) -> Result<&str, ReaderError> {
        self.object(obj_id).map(|(_, _, key)| key)
    }

    /// (shard position, reader, key) of an object.
    fn object(&self, obj_id: u32) -> Result<(u32, &ShardReader, &str), ReaderError> {
        let dataset = self.dir.display().to_string();
        let index = (obj_id as usize).checked_sub(1).filter(|&i| i < self.objects.len());
        let (shard, key) = index.map(|i| &self.objects[i]).ok_or(ReaderError::NoSuchObject { dataset, obj_id })?;
        Ok((*shard as u32, &self.shards[*shard], key))
    }

    /// The object's views, decoded.
    fn views(&self, obj_id: u32) -> Result<Vec<View>, ReaderError> {
        let (_, reader, key) = self.object(obj_id)?;
        (0..reader.object(key)?.views).map(|v| Ok(reader.read_view(key, v)?)).collect()
    }
}

impl PoseDataset for ShardDataset {
    fn object_ids(&self) -> Vec<u32> {
        (1..=self.objects.len() as u32).collect()
    }

    /// The object-frame points of every view's mask pixels with depth, evenly subsampled (every
    /// (n / [`MAX_MODEL_POINTS`])-th point) to at most [`MAX_MODEL_POINTS`]; the diameter is the
    /// bounding diameter of all the points. No symmetries.
    fn model(&self, obj_id: u32) -> Result<ObjectModel, ReaderError> {
        let points: Vec<DVec3> = self.views(obj_id)?.iter().flat_map(back_project).collect();
        if points.is_empty() {
            let (_, reader, key) = self.object(obj_id)?;
            return Err(ReaderError::field(reader.tar_path(), key, "no view has depth on its mask"));
        }
        let diameter = bounding_diameter(&points);
        let n = points.len().min(MAX_MODEL_POINTS);
        let kept = (0..n).map(|i| points[i * points.len() / n]).collect();
        Ok(ObjectModel { points: kept, diameter, symmetries_discrete: Vec::new(), symmetries_continuous: Vec::new() })
    }

    /// All the object's views, for either role: the caller picks references (e.g. by farthest-point
    /// sampling) and queries among them.
    fn frames(&self, obj_id: u32, _role: Role) -> Result<Vec<FrameRef>, ReaderError> {
        let (scene_id, reader, key) = self.object(obj_id)?;
        let mut frames = Vec::new();
        for view in 0..reader.object(key)?.views {
            let json = reader.read_camera(key, view)?;
            let source = format!("{} member {}", reader.tar_path().display(), view_member(key, view, ViewPart::Camera));
            frames.push(FrameRef {
                scene_id,
                im_id: view as u32,
                obj_id,
                gt_index: 0,
                camera: Camera::from_json(&json, &source)?,
                scene_dir: reader.tar_path().to_path_buf(),
                depth_unit: json.depth_scale.map_or(1.0, f64::from),
            });
        }
        Ok(frames)
    }

    fn load(&self, frame: &FrameRef) -> Result<View, ReaderError> {
        let (_, reader, key) = self.object(frame.obj_id)?;
        Ok(reader.read_view(key, frame.im_id as usize)?)
    }
}

/// The object-frame points of a view's mask pixels with depth (pixel centres, z-depth).
fn back_project(view: &View) -> Vec<DVec3> {
    let object_from_camera = view.camera.camera_from_object.inverse();
    let k = &view.camera.intrinsics;
    let on_object = |&(x, y, z): &(u32, u32, f32)| z > 0.0 && view.mask.get_pixel(x, y).0[0] > 0;
    let pixels = view.depth.enumerate_pixels().map(|(x, y, d)| (x, y, d.0[0])).filter(on_object);
    pixels
        .map(|(x, y, z)| {
            let camera_point = k.unproject(Vec2::new(x as f32 + 0.5, y as f32 + 0.5), z);
            object_from_camera.point(camera_point).as_dvec3()
        })
        .collect()
}
