//! The LatentFusion reconstruction network (Park et al., CVPR 2020, §3) and its trainer, in Burn 0.22
//! on the Flex CPU backend (`cuda` feature for GPUs).
//!
//! Pipeline: shard → batch (data) → network (modeling → fusion → rendering) → losses → checkpoint.
// `unsafe` only in ops::gemm (the call into the gemm crate) and allocator (mimalloc's option setter).
#![deny(unsafe_code)]

/// Evaluates `$body` inside a debug span `$name` of target `latentfusion::stage`: the stages of a
/// training step, which the train-step bench times (docs/performance.md).
macro_rules! stage {
    ($name:literal, $body:expr) => {{
        let _stage = tracing::debug_span!(target: "latentfusion::stage", $name).entered();
        $body
    }};
}

pub mod allocator;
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
