//! The renderer, split like pbrt-v4: acceleration structure, sampler, lights, materials, film and
//! integrator as separate small pieces, over one object per scene.

pub mod accel;
pub mod film;
pub mod integrator;
pub mod light;
pub mod material;
pub mod sampler;
pub mod scene;

pub use integrator::{RenderSettings, render, render_counted};
pub use light::Light;
pub use material::{BaseColor, Material};
pub use scene::Object;

#[cfg(test)]
mod tests;
