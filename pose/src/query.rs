//! The query observation: one full-frame RGB-D image with the object's mask, in object-normalised
//! units (depth × the latent object's scale, so the object's diameter is about 1), and the reading
//! of a query's files through the dataset readers' one image loader.

use std::path::{Path, PathBuf};

use glam::Vec3;
use image::{GrayImage, RgbImage};
use latentfusion_core::camera::CameraJson;
use latentfusion_core::view::{DepthImage, View};
use latentfusion_core::{Camera, Intrinsics};

use crate::readers::{ReaderError, ViewFiles, load_view};

/// The files of one query: colour, depth and mask images and the camera JSON (docs/shards.md's
/// camera format: `K`, `width`, `height` and `depth_scale`; its `R` and `t` are not used).
#[derive(Clone, Debug)]
pub struct QueryFiles {
    /// Colour image (PNG or JPEG).
    pub color: PathBuf,
    /// 16-bit grayscale depth PNG: z = count × `depth_scale`.
    pub depth: PathBuf,
    /// Mask image (non-zero on the object).
    pub mask: PathBuf,
    /// Camera JSON.
    pub camera: PathBuf,
}

/// Reads a query's files with the loader of the dataset readers (a 16-bit grayscale depth PNG,
/// every image of the camera's size), depth in the camera's units (count × `depth_scale`, which
/// must be positive). A crop-mode camera (with `viewport`) is the pinhole camera of its own image,
/// its `K` being the crop's (docs/shards.md).
pub fn load_query(files: &QueryFiles) -> Result<View, ReaderError> {
    let (camera, depth_scale) = read_camera(&files.camera)?;
    let images = ViewFiles { color: files.color.clone(), depth: files.depth.clone(), mask: files.mask.clone() };
    load_view(&images, &camera, depth_scale)
}

/// The camera of a camera JSON and its `depth_scale`.
fn read_camera(path: &Path) -> Result<(Camera, f64), ReaderError> {
    let bytes = std::fs::read(path).map_err(|e| ReaderError::io(path, e))?;
    let json: CameraJson = serde_json::from_slice(&bytes)
        .map_err(|source| ReaderError::Json { path: path.display().to_string(), source })?;
    let camera = Camera { viewport: None, ..Camera::from_json(&json, &path.display().to_string())? };
    match json.depth_scale {
        Some(s) if s.is_finite() && s > 0.0 => Ok((camera, f64::from(s))),
        Some(s) => Err(ReaderError::field(path, "depth_scale", format!("must be positive and finite, got {s}"))),
        None => Err(ReaderError::field(
            path,
            "depth_scale",
            "missing: depth units per count of the 16-bit depth PNG (e.g. 0.001 for millimetres)",
        )),
    }
}

/// What the pose is estimated from.
#[derive(Clone, Debug)]
pub struct Query {
    /// Full-frame intrinsics of the images.
    pub intrinsics: Intrinsics,
    /// sRGB colour (only drawn on; the depth losses do not use it).
    pub color: RgbImage,
    /// z-depth in object units, 0 where unknown.
    pub depth: DepthImage,
    /// Object mask, non-zero on the object.
    pub mask: GrayImage,
}

impl Query {
    /// Whether pixel (x, y) is on the object mask.
    pub fn on_mask(&self, x: u32, y: u32) -> bool {
        self.mask.get_pixel(x, y).0[0] > 0
    }

    /// The depth of pixel (x, y) (0 = unknown).
    pub fn depth_at(&self, x: u32, y: u32) -> f32 {
        self.depth.get_pixel(x, y).0[0]
    }

    /// The camera-frame point of pixel centre (x, y) at depth z.
    pub fn unproject(&self, x: f32, y: f32, z: f32) -> Vec3 {
        self.intrinsics.unproject(glam::Vec2::new(x, y), z)
    }
}

#[cfg(test)]
mod tests {
    use image::{ImageBuffer, Luma, Rgb};
    use latentfusion_core::Rigid;

    use super::*;

    /// A 4 × 3 query's files in `dir`: colour, a 16-bit depth of 1000 counts, a mask, and a camera
    /// JSON with this `depth_scale`.
    fn write_query(dir: &Path, depth_scale: Option<f32>) -> QueryFiles {
        let k = Intrinsics { fx: 5.0, fy: 5.0, cx: 2.0, cy: 1.5, width: 4, height: 3 };
        let camera = Camera::new(k, Rigid::IDENTITY).to_json(None, depth_scale);
        let files = QueryFiles {
            color: dir.join("color.png"),
            depth: dir.join("depth.png"),
            mask: dir.join("mask.png"),
            camera: dir.join("camera.json"),
        };
        RgbImage::from_pixel(4, 3, Rgb([10, 20, 30])).save(&files.color).unwrap();
        ImageBuffer::<Luma<u16>, _>::from_pixel(4, 3, Luma([1000])).save(&files.depth).unwrap();
        GrayImage::from_pixel(4, 3, Luma([1])).save(&files.mask).unwrap();
        std::fs::write(&files.camera, serde_json::to_vec(&camera).unwrap()).unwrap();
        files
    }

    #[test]
    fn a_query_reads_like_a_dataset_view() {
        let dir = tempfile::tempdir().unwrap();
        let files = write_query(dir.path(), Some(0.001));
        let view = load_query(&files).unwrap();
        assert!(view.depth.pixels().all(|p| (p.0[0] - 1.0).abs() < 1e-6), "1000 counts of 1 mm");
        assert!(view.mask.pixels().all(|p| p.0[0] == 255));
        assert_eq!((view.camera.intrinsics.width, view.color.get_pixel(0, 0)), (4, &Rgb([10, 20, 30])));
    }

    #[test]
    fn a_depth_that_is_not_16_bit_grey_or_a_bad_depth_scale_is_an_error_naming_it() {
        let dir = tempfile::tempdir().unwrap();
        let files = write_query(dir.path(), Some(0.001));
        // 8-bit grey and RGB depth PNGs were read as counts × 257.
        GrayImage::from_pixel(4, 3, Luma([4])).save(&files.depth).unwrap();
        let err = load_query(&files).unwrap_err().to_string();
        assert!(err.contains("depth.png") && err.contains("16-bit"), "{err}");
        RgbImage::from_pixel(4, 3, Rgb([4, 4, 4])).save(&files.depth).unwrap();
        assert!(load_query(&files).unwrap_err().to_string().contains("16-bit"));
        for scale in [Some(0.0), Some(-1.0), None] {
            let files = write_query(dir.path(), scale);
            let err = load_query(&files).unwrap_err().to_string();
            assert!(err.contains("camera.json") && err.contains("depth_scale"), "{scale:?}: {err}");
        }
    }
}
