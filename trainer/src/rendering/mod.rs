//! The rendering network (paper §3.3; original `Photographer`): h_obj → T_o→c → h_cam → p↓ → h_pix →
//! heads, turning the fused latent Ψ and an output camera into normalised depth and mask logits.

mod camera_decoder;
mod heads;
mod object_decoder;
mod pixel_decoder;
mod project;

pub use camera_decoder::{CameraDecoder, CameraDecoderConfig};
pub use heads::{Heads, HeadsConfig};
pub use object_decoder::{ObjectDecoder, ObjectDecoderConfig};
pub use pixel_decoder::{PixelDecoder, PixelDecoderConfig};
pub use project::{Project, ProjectConfig};
