//! Encoding of one View into its four shard members (camera JSON, sRGB colour PNG, 16-bit depth PNG,
//! 0/255 mask PNG) and the decoding back. Depth follows BOP semantics: `z = count · depth_scale`, 0 =
//! background, with a per-view `depth_scale` chosen so that the farthest pixel fits 16 bits.

use std::io::Cursor;
use std::path::Path;

use image::{GrayImage, ImageBuffer, RgbImage};
use png::{BitDepth, ColorType};

use super::error::ShardError;
use super::index::ViewPart;
use crate::camera::{Camera, CameraJson, Intrinsics};
use crate::view::{DepthImage, View};

/// The smallest depth scale (0.1 mm when the unit is the metre): views nearer than 6.5535 units use it.
pub const MIN_DEPTH_SCALE: f32 = 1e-4;

/// The four encoded members of one view, ready for [`super::ShardWriter::add_object`].
#[derive(Clone, Debug, PartialEq)]
pub struct EncodedView {
    depth_scale: f32,
    parts: [Vec<u8>; 4],
}

impl EncodedView {
    /// Depth units per count of the depth PNG (also in the camera JSON).
    pub fn depth_scale(&self) -> f32 {
        self.depth_scale
    }

    /// The encoded bytes of one member.
    pub fn bytes(&self, part: ViewPart) -> &[u8] {
        &self.parts[part as usize]
    }
}

/// The depth scale of a view whose largest depth is `max_depth`: `max(1e-4, max_depth / 65535)`.
pub fn depth_scale_for(max_depth: f32) -> f32 {
    (max_depth / 65535.0).max(MIN_DEPTH_SCALE)
}

/// Encodes a view (a pure function: call it on any thread pool). `full_frame` is the uncropped
/// camera's intrinsics, stored with crop-mode cameras. Rejects NaN, infinite or negative depth, a
/// mask with values other than 0 and 255, an invalid camera and images of different sizes.
pub fn encode_view(view: &View, full_frame: Option<&Intrinsics>) -> Result<EncodedView, ShardError> {
    check_sizes(view)?;
    check_mask(&view.mask)?;
    let depth_scale = depth_scale_for(view.max_depth());
    let depth_be = quantise_depth(&view.depth, depth_scale)?;
    let camera = camera_bytes(&view.camera, full_frame, depth_scale)?;
    let (w, h) = view.color.dimensions();
    let color = encode_png(view.color.as_raw(), w, h, ColorType::Rgb, BitDepth::Eight, ViewPart::Color)?;
    let depth = encode_png(&depth_be, w, h, ColorType::Grayscale, BitDepth::Sixteen, ViewPart::Depth)?;
    let mask = encode_png(view.mask.as_raw(), w, h, ColorType::Grayscale, BitDepth::Eight, ViewPart::Mask)?;
    Ok(EncodedView { depth_scale, parts: [camera, color, depth, mask] })
}

fn view_error(field: &'static str, reason: impl Into<String>) -> ShardError {
    ShardError::View { field, reason: reason.into() }
}

fn check_sizes(view: &View) -> Result<(), ShardError> {
    let size = view.color.dimensions();
    let k = &view.camera.intrinsics;
    if size.0 == 0 || size.1 == 0 {
        return Err(view_error("color", "empty image"));
    }
    if view.depth.dimensions() != size {
        return Err(view_error("depth", format!("size {:?} differs from color {size:?}", view.depth.dimensions())));
    }
    if view.mask.dimensions() != size {
        return Err(view_error("mask", format!("size {:?} differs from color {size:?}", view.mask.dimensions())));
    }
    if (k.width, k.height) != size {
        return Err(view_error(
            "camera",
            format!("intrinsics size {}x{} differs from color {size:?}", k.width, k.height),
        ));
    }
    Ok(())
}

fn check_mask(mask: &GrayImage) -> Result<(), ShardError> {
    match mask.as_raw().iter().position(|&m| m != 0 && m != 255) {
        Some(i) => {
            let (x, y) = (i as u32 % mask.width(), i as u32 / mask.width());
            Err(view_error("mask", format!("pixel ({x}, {y}) is {}, expected 0 or 255", mask.as_raw()[i])))
        }
        None => Ok(()),
    }
}

/// `round(z / scale)` as big-endian 16-bit samples (the PNG's byte order); a hit nearer than
/// scale/2 is stored as 1 so that it stays a hit.
fn quantise_depth(depth: &DepthImage, scale: f32) -> Result<Vec<u8>, ShardError> {
    let mut counts = vec![0u8; depth.len() * 2];
    for (i, (&z, count)) in depth.as_raw().iter().zip(counts.chunks_exact_mut(2)).enumerate() {
        if z == 0.0 {
            continue;
        }
        let (x, y) = (i as u32 % depth.width(), i as u32 / depth.width());
        if !z.is_finite() || z < 0.0 {
            return Err(view_error("depth", format!("pixel ({x}, {y}) is {z}, expected finite and >= 0")));
        }
        // Round half up by truncation (v >= 0); `f64::round` is a libm call on baseline x86-64.
        let q = (f64::from(z) / f64::from(scale) + 0.5) as u64;
        if q > u64::from(u16::MAX) {
            return Err(view_error("depth", format!("pixel ({x}, {y}) = {z} overflows 16 bits at scale {scale}")));
        }
        count.copy_from_slice(&(q as u16).max(1).to_be_bytes());
    }
    Ok(counts)
}

fn camera_bytes(camera: &Camera, full_frame: Option<&Intrinsics>, scale: f32) -> Result<Vec<u8>, ShardError> {
    let json = camera.to_json(full_frame, Some(scale));
    Camera::from_json(&json, "view").map_err(|e| view_error("camera", e.to_string()))?;
    serde_json::to_vec(&json).map_err(|e| view_error("camera", e.to_string()))
}

fn encode_png(
    data: &[u8],
    width: u32,
    height: u32,
    color: ColorType,
    depth: BitDepth,
    part: ViewPart,
) -> Result<Vec<u8>, ShardError> {
    let err = |source| ShardError::PngEncode { member: part.extension(), source };
    let mut out = Vec::new();
    let mut encoder = png::Encoder::new(&mut out, width, height);
    encoder.set_color(color);
    encoder.set_depth(depth);
    encoder.set_compression(png::Compression::Fast);
    // One filter per member instead of trying every filter on every row (the render bench's PNG
    // column): Paeth keeps the depth PNG's size, Up costs the colour and mask PNGs a few percent.
    encoder.set_filter(if part == ViewPart::Depth { png::Filter::Paeth } else { png::Filter::Up });
    if part == ViewPart::Color {
        encoder.set_source_srgb(png::SrgbRenderingIntent::Perceptual);
    }
    let mut writer = encoder.write_header().map_err(err)?;
    writer.write_image_data(data).map_err(err)?;
    writer.finish().map_err(err)?;
    Ok(out)
}

/// Parses a camera member.
pub(crate) fn parse_camera(shard: &Path, member: &str, bytes: &[u8]) -> Result<CameraJson, ShardError> {
    serde_json::from_slice(bytes).map_err(|source| ShardError::Json {
        path: shard.display().to_string(),
        member: member.into(),
        source,
    })
}

/// Decodes a view from its camera JSON and the three PNG members (`names` and `bytes` in
/// [`ViewPart::ALL`] order, camera first).
pub(crate) fn decode_view(shard: &Path, names: &[String; 4], bytes: &[Vec<u8>; 4]) -> Result<View, ShardError> {
    let json = parse_camera(shard, &names[0], &bytes[0])?;
    let source_name = format!("{}:{}", shard.display(), names[0]);
    let camera = Camera::from_json(&json, &source_name)
        .map_err(|source| ShardError::Camera { path: shard.display().to_string(), source })?;
    let scale = match json.depth_scale {
        Some(s) if s.is_finite() && s > 0.0 => s,
        other => return Err(ShardError::invalid(shard, &names[0], format!("depth_scale {other:?}: expected > 0"))),
    };
    let size = (json.width, json.height);
    let png = |i: usize, color, depth| decode_png(shard, &names[i], &bytes[i], size, color, depth);
    let color = png(1, ColorType::Rgb, BitDepth::Eight)?;
    let counts = png(2, ColorType::Grayscale, BitDepth::Sixteen)?;
    let mask = png(3, ColorType::Grayscale, BitDepth::Eight)?;
    // Masks are 0 or 255 only (docs/shards.md); other values were accepted as partial coverage.
    if let Some(i) = mask.iter().position(|&m| m != 0 && m != 255) {
        let reason = format!("pixel ({}, {}) is {}, expected 0 or 255", i as u32 % size.0, i as u32 / size.0, mask[i]);
        return Err(ShardError::invalid(shard, &names[3], reason));
    }
    let depth: Vec<f32> = counts.chunks_exact(2).map(|c| f32::from(u16::from_be_bytes([c[0], c[1]])) * scale).collect();
    let (w, h) = size;
    let invalid = |i: usize| ShardError::invalid(shard, &names[i], "pixel buffer has the wrong length");
    Ok(View {
        color: RgbImage::from_raw(w, h, color).ok_or_else(|| invalid(1))?,
        depth: ImageBuffer::from_raw(w, h, depth).ok_or_else(|| invalid(2))?,
        mask: GrayImage::from_raw(w, h, mask).ok_or_else(|| invalid(3))?,
        camera,
    })
}

/// Decodes a PNG member that must have exactly this size, colour type and bit depth; returns its
/// raw samples (16-bit samples big-endian).
fn decode_png(
    shard: &Path,
    member: &str,
    bytes: &[u8],
    size: (u32, u32),
    color: ColorType,
    depth: BitDepth,
) -> Result<Vec<u8>, ShardError> {
    let err = |source| ShardError::Png { path: shard.display().to_string(), member: member.into(), source };
    let mut decoder = png::Decoder::new(Cursor::new(bytes));
    decoder.set_transformations(png::Transformations::IDENTITY);
    let mut reader = decoder.read_info().map_err(err)?;
    let info = reader.info();
    let found = (info.width, info.height, info.color_type, info.bit_depth);
    if found != (size.0, size.1, color, depth) {
        let reason = format!("found {found:?}, expected {}x{} {color:?} {depth:?}", size.0, size.1);
        return Err(ShardError::invalid(shard, member, reason));
    }
    let len = reader.output_buffer_size().ok_or_else(|| ShardError::invalid(shard, member, "image too large"))?;
    // Deflate expands at most 1032-fold (RFC 1951: a 258-byte match per 2 bits), so a header that
    // claims more samples than that is corrupt; unchecked, its size was allocated up front.
    if len / 1032 > bytes.len() {
        let reason = format!("a {}x{} image cannot be held in {} bytes", size.0, size.1, bytes.len());
        return Err(ShardError::invalid(shard, member, reason));
    }
    let mut buf = vec![0; len];
    let frame = reader.next_frame(&mut buf).map_err(err)?;
    buf.truncate(frame.buffer_size());
    Ok(buf)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Rigid;
    use image::{Luma, Rgb};

    fn flat_view(w: u32, h: u32, z: f32) -> View {
        let k = Intrinsics { fx: 50.0, fy: 50.0, cx: w as f32 / 2.0, cy: h as f32 / 2.0, width: w, height: h };
        View {
            color: RgbImage::from_pixel(w, h, Rgb([10, 20, 30])),
            depth: ImageBuffer::from_pixel(w, h, Luma([z])),
            mask: GrayImage::from_pixel(w, h, Luma([255])),
            camera: Camera::new(k, Rigid::IDENTITY),
        }
    }

    #[test]
    fn a_png_claiming_more_pixels_than_its_bytes_can_hold_is_an_error_not_an_allocation() {
        // Its output buffer was allocated from the header: 1000 x 2e9 RGB pixels are 6e12 bytes,
        // which no machine has (the process aborted); each row fits png's limits.
        let (w, h) = (1000u32, 2_000_000_000u32);
        let ihdr = [&w.to_be_bytes()[..], &h.to_be_bytes(), &[8, 2, 0, 0, 0]].concat();
        let idat = [0x78, 0x01, 0x01, 0x00, 0x00, 0xff, 0xff, 0x00, 0x00, 0x00, 0x01];
        let png = crate::fuzz::png_of(&[(b"IHDR", &ihdr), (b"IDAT", &idat), (b"IEND", &[])]);
        let decoded = decode_png(Path::new("s.tar"), "k.000.color.png", &png, (w, h), ColorType::Rgb, BitDepth::Eight);
        let err = decoded.unwrap_err().to_string();
        assert!(err.contains("`k.000.color.png`: a 1000x2000000000 image cannot be held in 68 bytes"), "{err}");
    }

    #[test]
    fn a_mask_member_with_values_other_than_0_and_255_is_invalid() {
        let encoded = encode_view(&flat_view(3, 2, 1.0), None).unwrap();
        let names = ViewPart::ALL.map(|p| super::super::index::view_member("k", 0, p));
        let mut bytes = encoded.parts.clone();
        let mut mask = GrayImage::from_pixel(3, 2, Luma([255]));
        mask.put_pixel(1, 1, Luma([7]));
        bytes[3] = encode_png(mask.as_raw(), 3, 2, ColorType::Grayscale, BitDepth::Eight, ViewPart::Mask).unwrap();
        let err = decode_view(Path::new("s.tar"), &names, &bytes).unwrap_err().to_string();
        assert!(err.contains("member `k.000.mask.png`: pixel (1, 1) is 7, expected 0 or 255"), "{err}");
    }

    #[test]
    fn depth_scale_keeps_the_far_plane_in_16_bits() {
        assert_eq!(depth_scale_for(0.0), MIN_DEPTH_SCALE);
        assert_eq!(depth_scale_for(3.5), MIN_DEPTH_SCALE);
        let s = depth_scale_for(100.0);
        assert!((s - 100.0 / 65535.0).abs() < 1e-9);
        // The farthest pixel quantises to exactly 65535, never above.
        let counts = quantise_depth(&ImageBuffer::from_pixel(1, 1, Luma([100.0])), s).unwrap();
        assert_eq!(counts, 65535u16.to_be_bytes());
    }

    #[test]
    fn tiny_hits_stay_hits_and_zero_stays_background() {
        let depth = ImageBuffer::from_raw(3, 1, vec![0.0, 1e-6, 2.6e-4]).unwrap();
        assert_eq!(quantise_depth(&depth, 1e-4).unwrap(), [0u16, 1, 3].map(u16::to_be_bytes).concat());
    }

    #[test]
    fn bad_views_are_errors_naming_the_field() {
        let mut v = flat_view(4, 3, 1.0);
        v.depth.put_pixel(2, 1, Luma([f32::NAN]));
        let err = encode_view(&v, None).unwrap_err().to_string();
        assert!(err.contains("`depth`") && err.contains("(2, 1)"), "{err}");
        let mut v = flat_view(4, 3, 1.0);
        v.mask.put_pixel(0, 0, Luma([7]));
        assert!(encode_view(&v, None).unwrap_err().to_string().contains("`mask`"));
        let mut v = flat_view(4, 3, 1.0);
        v.camera.intrinsics.width = 5;
        assert!(encode_view(&v, None).unwrap_err().to_string().contains("`camera`"));
    }

    #[test]
    fn encoded_pngs_decode_to_the_input() {
        let v = flat_view(5, 4, 2.0);
        let enc = encode_view(&v, None).unwrap();
        let names = ViewPart::ALL.map(|p| format!("k.000.{}", p.extension()));
        let bytes = ViewPart::ALL.map(|p| enc.bytes(p).to_vec());
        let back = decode_view(Path::new("mem.tar"), &names, &bytes).unwrap();
        assert_eq!(back.color, v.color);
        assert_eq!(back.mask, v.mask);
        assert!(back.depth.pixels().all(|p| (p.0[0] - 2.0).abs() <= 0.5e-4 + 1e-6));
        // A colour PNG in the depth slot is a typed error naming the member.
        let swapped = [bytes[0].clone(), bytes[1].clone(), bytes[1].clone(), bytes[3].clone()];
        let err = decode_view(Path::new("mem.tar"), &names, &swapped).unwrap_err().to_string();
        assert!(err.contains("mem.tar") && err.contains("k.000.depth.png"), "{err}");
    }
}
