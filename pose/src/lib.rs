//! LatentFusion pose estimation (Park et al., CVPR 2020, §4; original `latentfusion/pose/`): a latent
//! object built once from posed reference views, a coarse cross-entropy search over poses, gradient
//! refinement through the rendering network, the published metrics and the dataset readers.
//!
//! Pipeline: reference views → [`latent`] object → query → [`coarse`] search → [`refine`] → pose →
//! [`metrics`]. The search and the refinement see the object only through a [`renderer::PoseRenderer`]
//! (the network, or an exact ray tracer and a differentiable soft-volume renderer in tests).
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod coarse;
pub mod config;
pub mod estimate;
pub mod evaluate;
pub mod frame;
pub mod ibr;
pub mod latent;
pub mod losses;
pub mod metrics;
pub mod overlay;
pub mod query;
pub mod readers;
pub mod refine;
pub mod renderer;
