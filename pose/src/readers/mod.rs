//! Dataset readers: BOP (LINEMOD, LINEMOD-Occluded, ...), MOPED and the project's own shards, in one
//! shape: an [`ObjectModel`] (the ADD/ADD-S points), cheap [`FrameRef`]s (cameras read from JSON, no
//! image decoding) and the [`View`] of a frame. BOP and MOPED are in metres, shards in object units.
//! The original's readers (`latentfusion/datasets/{bop,realsense}.py`) also normalise (object_scale,
//! image_scale); these do not: callers scale.
//!
//! External files tolerate fields they do not use; every error names the file and the field.

pub mod bop;
mod files;
mod json;
pub mod moped;
mod ply;
pub mod shards;

use std::path::{Path, PathBuf};

use glam::DVec3;
use latentfusion_core::shard::ShardError;
use latentfusion_core::view::View;
use latentfusion_core::{Camera, CameraError};
use latentfusion_trainer::data::DataError;

use crate::metrics::ContinuousSymmetry;

pub use bop::BopDataset;
pub use moped::MopedDataset;
pub use shards::ShardDataset;

pub(crate) use files::{Pinhole, ViewFiles, file_name, image_size, load_view, make_camera, subdirs};
pub(crate) use json::JsonFile;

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
    /// A shard folder has no readable shard.
    #[error(transparent)]
    Shards(#[from] DataError),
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
}
