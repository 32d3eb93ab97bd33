//! The data engine of latentfusion-rs: meshes (procedural ShapeNet-like objects or the user's files),
//! random materials, textures and lights, a CPU ray tracer with Beckmann microfacet shading, and
//! deterministic, resumable, sharded datasets.
//!
//! Pipeline: mesh → scene → render → shard.
#![forbid(unsafe_code)]

pub mod bsdf;
pub mod config;
pub mod fingerprint;
pub mod job;
pub mod mesh;
pub mod microfacet;
pub mod procedural;
pub mod render;
pub mod scene;
pub mod texture;
pub mod worker;
