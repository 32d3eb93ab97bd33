//! Object symmetries as BOP's `models_info.json` lists them.

use serde::{Deserialize, Serialize};

/// A continuous rotational symmetry: any rotation about `axis` through `offset` (mm in BOP files).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ContinuousSymmetry {
    /// Rotation axis (not necessarily unit length in the files).
    pub axis: [f64; 3],
    /// A point on the axis.
    pub offset: [f64; 3],
}
