//! The LatentFusion reconstruction network (Park et al., CVPR 2020, §3) and its trainer, in Burn 0.22
//! on the Flex CPU backend (`cuda` feature for GPUs).
//!
//! Pipeline: shard → batch (data) → network (modeling → fusion → rendering) → losses → checkpoint.
#![forbid(unsafe_code)]

pub mod blocks;
pub mod config;
pub mod data;
pub mod eval;
pub mod fusion;
pub mod latentfusion;
pub mod modeling;
pub mod ops;
pub mod rendering;
pub mod train;
pub mod transform;
