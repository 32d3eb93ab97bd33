//! The renderer, split like pbrt-v4: acceleration structure, sampler, lights, materials, film and
//! integrator as separate small pieces, over one object per scene.

pub mod accel;
pub mod direct;
pub mod film;
pub mod grid;
pub mod integrator;
pub mod light;
pub mod material;
pub mod raster;
pub mod sampler;
pub mod scene;
pub mod shadow;

pub use integrator::{Primary, RenderSettings, render, render_counted, render_with};
pub use light::Light;
pub use material::{BaseColor, Material};
pub use scene::Object;

#[cfg(test)]
mod raster_tests;
#[cfg(test)]
mod tests;
