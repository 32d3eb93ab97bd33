//! Dataset readers: BOP (LINEMOD, LINEMOD-Occluded, ...), MOPED and the project's own shards, in one
//! shape: an [`ObjectModel`] (the ADD/ADD-S points), cheap [`FrameRef`]s (cameras read from JSON, no
//! image decoding) and the [`View`] of a frame. BOP and MOPED are in metres, shards in object units.
//! The original's readers (`latentfusion/datasets/{bop,realsense}.py`) also normalise (object_scale,
//! image_scale); these do not: callers scale.
//!
//! External files tolerate fields they do not use; every error names the file and the field.

pub mod bop;
pub mod moped;
mod ply;
pub mod shards;

use std::path::{Path, PathBuf};

use glam::{DMat4, DVec3};
use image::{DynamicImage, ImageBuffer, Luma};
use latentfusion_core::camera::CameraJson;
use latentfusion_core::shard::ShardError;
use latentfusion_core::view::{DepthImage, View};
use latentfusion_core::{Camera, CameraError};
use serde::de::DeserializeOwned;
use serde_json::Value;

use crate::metrics::ContinuousSymmetry;

pub use bop::BopDataset;
pub use moped::MopedDataset;
pub use shards::ShardDataset;

/// Errors of the dataset readers; each names the file and, where there is one, the field.
#[derive(Debug, thiserror::Error)]
pub enum ReaderError {
    /// A file or folder could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file or folder.
        path: String,
        /// Underlying error.
        source: std::io::Error,
    },
    /// A JSON file is not valid JSON.
    #[error("{path}: bad JSON: {source}")]
    Json {
        /// The file.
        path: String,
        /// Parser error (line and column).
        source: serde_json::Error,
    },
    /// A field is missing, of the wrong type or holds an impossible value.
    #[error("{path}: field `{field}`: {reason}")]
    Field {
        /// The file.
        path: String,
        /// The field (a JSON path like `3[0].cam_t_m2c`, a PLY element, a log entry, an image property).
        field: String,
        /// What is wrong.
        reason: String,
    },
    /// An image could not be decoded.
    #[error("{path}: {source}")]
    Image {
        /// The image file.
        path: String,
        /// Decoder error.
        source: image::ImageError,
    },
    /// A camera is impossible (K not a pinhole matrix, R not a rotation).
    #[error(transparent)]
    Camera(#[from] CameraError),
    /// A shard could not be read.
    #[error(transparent)]
    Shard(#[from] ShardError),
    /// The dataset has no object with this id.
    #[error("{dataset}: no object with id {obj_id}")]
    NoSuchObject {
        /// The dataset's root.
        dataset: String,
        /// The id asked for.
        obj_id: u32,
    },
}

impl ReaderError {
    /// An I/O error on `path`.
    pub(crate) fn io(path: &Path, source: std::io::Error) -> ReaderError {
        ReaderError::Io { path: path.display().to_string(), source }
    }

    /// A bad `field` of `path`.
    pub(crate) fn field(path: &Path, field: impl Into<String>, reason: impl Into<String>) -> ReaderError {
        ReaderError::Field { path: path.display().to_string(), field: field.into(), reason: reason.into() }
    }
}

/// An object's evaluation points and symmetries (BOP `models_info.json` semantics, metres).
#[derive(Clone, Debug, PartialEq)]
pub struct ObjectModel {
    /// Points in the object frame (the ADD/ADD-S points).
    pub points: Vec<DVec3>,
    /// Object diameter.
    pub diameter: f64,
    /// Discrete symmetries: 4x4 row-major object-frame transforms, translation part in metres.
    pub symmetries_discrete: Vec<[f64; 16]>,
    /// Continuous symmetries, offset in metres.
    pub symmetries_continuous: Vec<ContinuousSymmetry>,
}

impl ObjectModel {
    /// A model without symmetries whose diameter is the [`bounding_diameter`] of its points.
    pub fn asymmetric(points: Vec<DVec3>) -> ObjectModel {
        let diameter = bounding_diameter(&points);
        ObjectModel { points, diameter, symmetries_discrete: Vec::new(), symmetries_continuous: Vec::new() }
    }
}

/// The centre of the points' axis-aligned bounding box (the origin for no points).
pub fn bounding_centre(points: &[DVec3]) -> DVec3 {
    let Some(&first) = points.first() else { return DVec3::ZERO };
    let (lo, hi) = points.iter().fold((first, first), |(lo, hi), &p| (lo.min(p), hi.max(p)));
    0.5 * (lo + hi)
}

/// LatentFusion's bounding diameter (`three.points_diameter`): twice the largest distance of a point
/// from the [`bounding_centre`] (0 for no points).
pub fn bounding_diameter(points: &[DVec3]) -> f64 {
    let centre = bounding_centre(points);
    2.0 * points.iter().map(|p| p.distance(centre)).fold(0.0, f64::max)
}

/// One object instance in one image: ids, the GT camera, and where its images are.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameRef {
    /// BOP scene id; MOPED: the sequence's position among the object's sequences of its role (sorted
    /// by name); shards: the shard's position in the folder.
    pub scene_id: u32,
    /// BOP image id; MOPED: the frame number (mask file stem); shards: the view index.
    pub im_id: u32,
    /// The object's id (see each dataset for its numbering).
    pub obj_id: u32,
    /// Position of this instance in the image's `scene_gt.json` list (0 for MOPED and shards).
    pub gt_index: usize,
    /// K and the GT camera_from_object (metres; shards: object units).
    pub camera: Camera,
    /// The folder holding the frame's images (BOP `<split>/<scene>`, MOPED `<obj>/<role>/<seq>`;
    /// shards: the tar).
    pub scene_dir: PathBuf,
    /// Depth per count of the 16-bit depth PNG: metres (BOP `depth_scale`/1000, MOPED 0.001; shards:
    /// object units, the view's `depth_scale`).
    pub depth_unit: f64,
}

/// What a frame is for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    /// Posed views the latent object is built from (BOP `train`, MOPED `reference`).
    Reference,
    /// Views whose pose is estimated (BOP `test`, MOPED `evaluation`).
    Query,
}

/// A dataset of objects with evaluation models and posed frames.
pub trait PoseDataset {
    /// The object ids, ascending.
    fn object_ids(&self) -> Vec<u32>;

    /// The evaluation model of an object.
    fn model(&self, obj_id: u32) -> Result<ObjectModel, ReaderError>;

    /// The frames showing an object in the given role, in dataset order (scene, image, instance).
    fn frames(&self, obj_id: u32, role: Role) -> Result<Vec<FrameRef>, ReaderError>;

    /// Decodes a frame: colour, depth (metres; shards: object units), the instance's mask (0/255), camera.
    fn load(&self, frame: &FrameRef) -> Result<View, ReaderError>;
}

/// A JSON file held as a tree; field reads name the file and the field's path in errors.
pub(crate) struct JsonFile {
    pub(crate) path: PathBuf,
    pub(crate) root: Value,
}

impl JsonFile {
    /// Reads and parses `path`.
    pub(crate) fn read(path: &Path) -> Result<JsonFile, ReaderError> {
        let text = std::fs::read_to_string(path).map_err(|e| ReaderError::io(path, e))?;
        let root = serde_json::from_str(&text)
            .map_err(|source| ReaderError::Json { path: path.display().to_string(), source })?;
        Ok(JsonFile { path: path.to_path_buf(), root })
    }

    /// Field `name` of `value`, which sits at path `at` in the file ("" for the root).
    pub(crate) fn field<T: DeserializeOwned>(&self, value: &Value, at: &str, name: &str) -> Result<T, ReaderError> {
        self.optional(value, at, name)?.ok_or_else(|| ReaderError::field(&self.path, join(at, name), "missing"))
    }

    /// Like [`JsonFile::field`], but `None` when the field is absent or null.
    pub(crate) fn optional<T: DeserializeOwned>(
        &self,
        value: &Value,
        at: &str,
        name: &str,
    ) -> Result<Option<T>, ReaderError> {
        match value.get(name) {
            None | Some(Value::Null) => Ok(None),
            Some(v) => {
                T::deserialize(v).map(Some).map_err(|e| ReaderError::field(&self.path, join(at, name), e.to_string()))
            }
        }
    }

    /// The root object's entries keyed by decimal ids (BOP's `"1"`, `"42"`), sorted by id.
    pub(crate) fn numbered(&self) -> Result<Vec<(u32, &str, &Value)>, ReaderError> {
        let map = self.root.as_object().ok_or_else(|| ReaderError::field(&self.path, "", "expected an object"))?;
        let mut entries = Vec::with_capacity(map.len());
        for (key, value) in map {
            let id = key.parse().map_err(|_| ReaderError::field(&self.path, key, "key is not a decimal id"))?;
            entries.push((id, key.as_str(), value));
        }
        entries.sort_by_key(|e| e.0);
        Ok(entries)
    }
}

fn join(at: &str, name: &str) -> String {
    if at.is_empty() { name.into() } else { format!("{at}.{name}") }
}

/// An image size and a row-major K, in pixels.
pub(crate) struct Pinhole {
    /// Width and height.
    pub(crate) size: (u32, u32),
    /// The 3x3 intrinsic matrix, row-major.
    pub(crate) k: [[f64; 3]; 3],
}

/// A validated camera from the pinhole and camera_from_object; `source` names the file and entry in
/// errors. R is re-orthonormalised (through its quaternion).
pub(crate) fn make_camera(source: &str, pinhole: &Pinhole, camera_from_object: DMat4) -> Result<Camera, ReaderError> {
    let row = |i: usize| camera_from_object.row(i).to_array().map(|v| v as f32);
    let rows = [row(0), row(1), row(2)];
    let json = CameraJson {
        width: pinhole.size.0,
        height: pinhole.size.1,
        k: pinhole.k.map(|r| r.map(|v| v as f32)),
        r: rows.map(|r| [r[0], r[1], r[2]]),
        t: rows.map(|r| r[3]),
        viewport: None,
        full_frame: None,
        depth_scale: None,
    };
    Ok(Camera::from_json(&json, source)?)
}

/// Opens an image (format from its bytes).
fn open_image(path: &Path) -> Result<DynamicImage, ReaderError> {
    let reader = image::ImageReader::open(path).and_then(|r| r.with_guessed_format());
    let decoded = reader.map_err(|e| ReaderError::io(path, e))?.decode();
    decoded.map_err(|source| ReaderError::Image { path: path.display().to_string(), source })
}

/// An image's width and height from its header (no decoding).
pub(crate) fn image_size(path: &Path) -> Result<(u32, u32), ReaderError> {
    let reader = image::ImageReader::open(path).and_then(|r| r.with_guessed_format());
    let size = reader.map_err(|e| ReaderError::io(path, e))?.into_dimensions();
    size.map_err(|source| ReaderError::Image { path: path.display().to_string(), source })
}

/// The files of one view.
pub(crate) struct ViewFiles {
    /// Colour image (any 8/16-bit format; converted to 8-bit RGB).
    pub(crate) color: PathBuf,
    /// 16-bit grayscale depth PNG.
    pub(crate) depth: PathBuf,
    /// Mask image (non-zero = object).
    pub(crate) mask: PathBuf,
}

/// Decodes a view's files: depth = count · `frame.depth_unit`, mask 0/255; all images must have the
/// camera's size.
pub(crate) fn load_view(files: &ViewFiles, frame: &FrameRef) -> Result<View, ReaderError> {
    let color = open_image(&files.color)?.to_rgb8();
    let depth: DepthImage = match open_image(&files.depth)? {
        DynamicImage::ImageLuma16(raw) => ImageBuffer::from_fn(raw.width(), raw.height(), |x, y| {
            Luma([(f64::from(raw.get_pixel(x, y).0[0]) * frame.depth_unit) as f32])
        }),
        other => {
            let reason = format!("expected 16-bit grayscale, found {:?}", other.color());
            return Err(ReaderError::field(&files.depth, "depth", reason));
        }
    };
    let mut mask = open_image(&files.mask)?.to_luma8();
    mask.pixels_mut().for_each(|p| p.0[0] = if p.0[0] > 0 { 255 } else { 0 });
    let k = &frame.camera.intrinsics;
    let sizes =
        [(&files.color, color.dimensions()), (&files.depth, depth.dimensions()), (&files.mask, mask.dimensions())];
    for (path, size) in sizes {
        if size != (k.width, k.height) {
            let reason = format!("image is {}x{}, the camera's is {}x{}", size.0, size.1, k.width, k.height);
            return Err(ReaderError::field(path, "size", reason));
        }
    }
    Ok(View { color, depth, mask, camera: frame.camera })
}

/// The sub-folders of `dir`, sorted by name.
pub(crate) fn subdirs(dir: &Path) -> Result<Vec<PathBuf>, ReaderError> {
    let io = |e| ReaderError::io(dir, e);
    let mut dirs = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(io)? {
        let path = entry.map_err(io)?.path();
        if path.is_dir() {
            dirs.push(path);
        }
    }
    dirs.sort();
    Ok(dirs)
}

/// The file name of `path` as text ("" when it has none).
pub(crate) fn file_name(path: &Path) -> &str {
    path.file_name().and_then(|n| n.to_str()).unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bounding_diameter_is_twice_the_largest_distance_from_the_box_centre() {
        // Box [0, 2] x [0, 1] x [0, 0]: centre (1, 0.5, 0); farthest point (0, 0, 0) at √1.25.
        let points = [DVec3::ZERO, DVec3::new(2.0, 1.0, 0.0), DVec3::new(1.5, 0.5, 0.0)];
        assert_eq!(bounding_centre(&points), DVec3::new(1.0, 0.5, 0.0));
        assert!((bounding_diameter(&points) - 2.0 * 1.25f64.sqrt()).abs() < 1e-12);
        assert_eq!(bounding_diameter(&[]), 0.0);
    }

    #[test]
    fn json_fields_name_their_path() {
        let file = JsonFile { path: "f.json".into(), root: serde_json::json!({"2": {"a": [1, 2]}, "10": {"a": "x"}}) };
        let entries = file.numbered().unwrap();
        assert_eq!(entries.iter().map(|e| e.0).collect::<Vec<_>>(), vec![2, 10]);
        let a: [f64; 2] = file.field(entries[0].2, "2", "a").unwrap();
        assert_eq!(a, [1.0, 2.0]);
        let wrong = file.field::<[f64; 2]>(entries[1].2, "10", "a").unwrap_err().to_string();
        assert!(wrong.contains("f.json") && wrong.contains("`10.a`"), "{wrong}");
        let missing = file.field::<f64>(entries[0].2, "2", "b").unwrap_err().to_string();
        assert!(missing.contains("`2.b`: missing"), "{missing}");
    }
}
