//! The modeling network (paper §3.1; original `Sculptor`): g_pix → p↑ → g_cam → T_c→o → g_obj,
//! turning each posed input view into an object-frame latent volume Ψ̂ᵢ.

mod camera_encoder;
mod object_encoder;
mod pixel_encoder;
mod unproject;

pub use camera_encoder::{CameraEncoder, CameraEncoderConfig};
pub use object_encoder::{ObjectEncoder, ObjectEncoderConfig};
pub use pixel_encoder::{PixelEncoder, PixelEncoderConfig};
pub use unproject::{Unproject, UnprojectConfig};
