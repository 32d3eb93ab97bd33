//! The files of a view on disk: cameras from a pinhole and a pose, images checked against the camera,
//! folder listings.

use std::path::{Path, PathBuf};

use glam::DMat4;
use image::{DynamicImage, ImageBuffer, Luma};
use latentfusion_core::Camera;
use latentfusion_core::camera::CameraJson;
use latentfusion_core::view::{DepthImage, View};

use super::ReaderError;

/// An image size and a row-major K, in pixels.
pub(crate) struct Pinhole {
    /// Width and height.
    pub(crate) size: (u32, u32),
    /// The 3x3 intrinsic matrix, row-major.
    pub(crate) k: [[f64; 3]; 3],
}

/// A validated camera from the pinhole and camera_from_object; `source` names the file and entry in
/// errors. R is re-orthonormalised (through its quaternion).
pub(crate) fn make_camera(source: &str, pinhole: &Pinhole, camera_from_object: DMat4) -> Result<Camera, ReaderError> {
    let row = |i: usize| camera_from_object.row(i).to_array().map(|v| v as f32);
    let rows = [row(0), row(1), row(2)];
    let json = CameraJson {
        width: pinhole.size.0,
        height: pinhole.size.1,
        k: pinhole.k.map(|r| r.map(|v| v as f32)),
        r: rows.map(|r| [r[0], r[1], r[2]]),
        t: rows.map(|r| r[3]),
        viewport: None,
        full_frame: None,
        depth_scale: None,
    };
    Ok(Camera::from_json(&json, source)?)
}

/// Opens an image (format from its bytes).
fn open_image(path: &Path) -> Result<DynamicImage, ReaderError> {
    let reader = image::ImageReader::open(path).and_then(|r| r.with_guessed_format());
    let decoded = reader.map_err(|e| ReaderError::io(path, e))?.decode();
    decoded.map_err(|source| ReaderError::Image { path: path.display().to_string(), source })
}

/// An image's width and height from its header (no decoding).
pub(crate) fn image_size(path: &Path) -> Result<(u32, u32), ReaderError> {
    let reader = image::ImageReader::open(path).and_then(|r| r.with_guessed_format());
    let size = reader.map_err(|e| ReaderError::io(path, e))?.into_dimensions();
    size.map_err(|source| ReaderError::Image { path: path.display().to_string(), source })
}

/// The files of one view.
pub(crate) struct ViewFiles {
    /// Colour image (any 8/16-bit format; converted to 8-bit RGB).
    pub(crate) color: PathBuf,
    /// 16-bit grayscale depth PNG.
    pub(crate) depth: PathBuf,
    /// Mask image (non-zero = object).
    pub(crate) mask: PathBuf,
}

/// Decodes a view's files, the one loader of views stored as image files: the BOP and MOPED frames
/// and `estimate`'s query ([`crate::query::load_query`]). Depth = count · `depth_unit` of a 16-bit
/// grayscale PNG (an 8-bit or colour depth image is an error naming the file, never rescaled), the
/// colour becomes 8-bit RGB, the mask 0/255 (non-zero = object); every image must have the camera's size.
pub(crate) fn load_view(files: &ViewFiles, camera: &Camera, depth_unit: f64) -> Result<View, ReaderError> {
    let color = open_image(&files.color)?.to_rgb8();
    let depth: DepthImage = match open_image(&files.depth)? {
        DynamicImage::ImageLuma16(raw) => ImageBuffer::from_fn(raw.width(), raw.height(), |x, y| {
            Luma([(f64::from(raw.get_pixel(x, y).0[0]) * depth_unit) as f32])
        }),
        other => {
            let reason = format!("expected 16-bit grayscale, found {:?}", other.color());
            return Err(ReaderError::field(&files.depth, "depth", reason));
        }
    };
    let mut mask = open_image(&files.mask)?.to_luma8();
    mask.pixels_mut().for_each(|p| p.0[0] = if p.0[0] > 0 { 255 } else { 0 });
    let k = &camera.intrinsics;
    let sizes =
        [(&files.color, color.dimensions()), (&files.depth, depth.dimensions()), (&files.mask, mask.dimensions())];
    for (path, size) in sizes {
        if size != (k.width, k.height) {
            let reason = format!("image is {}x{}, the camera's is {}x{}", size.0, size.1, k.width, k.height);
            return Err(ReaderError::field(path, "size", reason));
        }
    }
    Ok(View { color, depth, mask, camera: *camera })
}

/// The sub-folders of `dir`, sorted by name.
pub(crate) fn subdirs(dir: &Path) -> Result<Vec<PathBuf>, ReaderError> {
    let io = |e| ReaderError::io(dir, e);
    let mut dirs = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(io)? {
        let path = entry.map_err(io)?.path();
        if path.is_dir() {
            dirs.push(path);
        }
    }
    dirs.sort();
    Ok(dirs)
}

/// The file name of `path` as text ("" when it has none).
pub(crate) fn file_name(path: &Path) -> &str {
    path.file_name().and_then(|n| n.to_str()).unwrap_or_default()
}
