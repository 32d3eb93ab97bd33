//! Types every stage of latentfusion-rs shares, defined once: the pinhole camera and the
//! object-to-camera pose in OpenCV axes, the zoom viewport, rotations, the View and the shard format.
//!
//! Conventions (LatentFusion, Park et al. 2020, and its original code):
//! - camera axes x right, y down, z forward; pixel centres at (x + 0.5, y + 0.5);
//! - `camera_from_object` maps object points to camera points: x_c = R x_o + t;
//! - depth is camera-frame z (not ray length), 0 where nothing is hit;
//! - quaternions are unit (w, x, y, z) in JSON; their log ω is the half-angle axis vector.
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod camera;
pub mod config_file;
pub mod figure;
pub mod fsutil;
#[doc(hidden)]
pub mod fuzz;
pub mod hash;
pub mod rotation;
pub mod seed;
pub mod shard;
pub mod view;
pub mod viewport;

pub use camera::{Camera, CameraError, Intrinsics, Rigid};
pub use view::View;
pub use viewport::Viewport;
