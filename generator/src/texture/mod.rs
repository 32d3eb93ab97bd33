//! Textures: linear-RGB texel grids decoded once from sRGB images, sampled bilinearly with wrap
//! addressing (or triplanar for meshes without UVs), built-in procedural textures and a folder of
//! user images (LatentFusion textures each mesh component with a random MS-COCO image).

mod library;
mod noise;
mod palette;
mod procedural;
mod sample;

pub use library::{TextureError, TextureLibrary, load_texture};
pub use procedural::{DEFAULT_TEXTURE_SIZE, ProceduralKind, procedural_texture};

use glam::Vec3;
use image::RgbImage;

/// A linear-RGB texture: `width * height` texels stored row by row, row 0 at the top of the image.
#[derive(Clone, PartialEq)]
pub struct Texture {
    texels: Vec<Vec3>,
    width: u32,
    height: u32,
}

impl Texture {
    /// Converts an 8-bit sRGB image to linear RGB with the exact sRGB curve (IEC 61966-2-1).
    /// An empty image gives a 1x1 black texture, so sampling never divides by zero.
    pub fn from_srgb(image: &RgbImage) -> Texture {
        if image.width() == 0 || image.height() == 0 {
            return Texture::from_texels(1, 1, vec![Vec3::ZERO]);
        }
        let lut: [f32; 256] = std::array::from_fn(|i| srgb_to_linear(i as f32 / 255.0));
        let texels = image.pixels().map(|p| Vec3::new(lut[p[0] as usize], lut[p[1] as usize], lut[p[2] as usize]));
        Texture::from_texels(image.width(), image.height(), texels.collect())
    }

    /// A texture from linear texels, row 0 at the top; `texels.len()` must be `width * height > 0`.
    fn from_texels(width: u32, height: u32, texels: Vec<Vec3>) -> Texture {
        debug_assert!(width > 0 && height > 0 && texels.len() == width as usize * height as usize);
        Texture { texels, width, height }
    }

    /// Width in texels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height in texels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// All texels, row by row, row 0 at the top of the image.
    pub fn texels(&self) -> &[Vec3] {
        &self.texels
    }

    /// The texel in column `x` and row `y` (row 0 at the top), both wrapped into the texture.
    pub fn texel(&self, x: u32, y: u32) -> Vec3 {
        self.texels[(y % self.height) as usize * self.width as usize + (x % self.width) as usize]
    }
}

impl std::fmt::Debug for Texture {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Texture({}x{})", self.width, self.height)
    }
}

/// The sRGB electro-optical transfer function: encoded value in [0, 1] to linear.
pub fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 { c / 12.92 } else { ((c + 0.055) / 1.055).powf(2.4) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn srgb_to_linear_known_values() {
        let img = RgbImage::from_raw(3, 1, vec![0, 0, 0, 255, 255, 255, 128, 10, 200]).unwrap();
        let t = Texture::from_srgb(&img);
        assert_eq!(t.texel(0, 0), Vec3::ZERO);
        assert_eq!(t.texel(1, 0), Vec3::ONE);
        let p = t.texel(2, 0);
        assert!((p.x - 0.2158605).abs() < 1e-6, "{p}");
        // 10/255 is on the linear segment of the curve.
        assert!((p.y - 10.0 / 255.0 / 12.92).abs() < 1e-7, "{p}");
        assert!((p.z - 0.5775804).abs() < 1e-6, "{p}");
    }

    #[test]
    fn empty_image_gives_a_black_texel() {
        let t = Texture::from_srgb(&RgbImage::new(0, 5));
        assert_eq!((t.width(), t.height(), t.texels()), (1, 1, &[Vec3::ZERO][..]));
    }
}
