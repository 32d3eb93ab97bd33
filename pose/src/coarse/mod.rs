//! The coarse pose search (original `pose/estimation.py: CrossEntropyPoseEstimator`): the initial
//! translation from the query's depth and mask, a Fibonacci lattice of rotations, and the
//! cross-entropy method over [t, log-quaternion ω] with a diagonal Gaussian mixture as its
//! distribution. It returns the best candidates seen, ranked by loss, for the refinement.

pub mod align;
pub mod bank;
pub mod cem;
pub mod config;
pub mod flips;
pub mod gmm;
pub mod init;
pub mod lattice;
mod scorer;
pub mod starts;

pub use bank::TemplateBank;
pub use cem::{CoarseError, coarse_search, coarse_search_with, cross_entropy, elite_count, scoring_frame};
pub use config::{CoarseConfig, ConfigError};
pub use init::{InitError, initial_translation};
pub use lattice::{LatticeOptions, evenly_distributed_quats};

use latentfusion_core::Rigid;

/// One pose hypothesis and its loss (lower is better).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Candidate {
    /// Object-to-camera pose.
    pub pose: Rigid,
    /// The weighted frame loss of the pose.
    pub loss: f32,
}
