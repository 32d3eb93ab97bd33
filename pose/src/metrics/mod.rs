//! Pose error metrics in their published variants (pose-metrics-and-peers §1): ADD, ADD-S, Proj.2D and
//! friends ([`points`]), AUC and recall ([`auc`]), BOP symmetries ([`symmetry`]) and MSSD / MSPD
//! ([`bop`]), the BOP results CSV ([`results`]) and the per-object report ([`summary`]).

pub mod auc;
pub mod bop;
pub mod points;
pub mod results;
pub mod summary;
pub mod symmetry;

pub use auc::{auc_101, auc_exact, auc_lf, recall};
pub use bop::{MSPD_THRESHOLDS, MSSD_THRESHOLDS, average_recall, mspd, mspd_ar, mssd, mssd_ar};
pub use points::{Pose64, add, add_zflip, adds, proj2d, rotation_error_deg, translation_error};
pub use results::{BopResult, ResultsError, check_known_ids, read_results, write_results};
pub use summary::{EvalObject, FrameErrors, MetricsBlock, MetricsReport, summarize};
pub use symmetry::{ContinuousSymmetry, MAX_SYM_DISC_STEP, SymmetryTransform, symmetry_transforms};
