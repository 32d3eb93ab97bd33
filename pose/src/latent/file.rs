//! The latent object file: the magic `LFLATENT`, the header length (u64 LE), a JSON header (version,
//! shape, object scale, model config, reference cameras, the side of the stored reference crops, the
//! template bank's cameras, FNV-1a hash of the payload), then the payload: Ψ as f32 LE; per reference
//! view its crop's colour (RGB u8), mask (u8) and depth (f32 LE); the template bank's depths (u16 LE,
//! d_n quantised over [−1, 1]) and masks (u8). Written atomically; every way a file can be truncated
//! or corrupt is an error naming the file and field.
//!
//! Version 2 added the reference crops and the template bank (version 1 held Ψ and the cameras only);
//! a version 1 file is an error that says to register the object again.

use std::path::Path;

use glam::Quat;
use image::{GrayImage, ImageBuffer, RgbImage};
use latentfusion_core::camera::{CameraJson, FullFrameJson};
use latentfusion_core::fsutil::write_atomic;
use latentfusion_core::hash::fnv1a;
use latentfusion_core::{Camera, Intrinsics, Viewport};
use latentfusion_trainer::config::LatentFusionConfig;
use serde::{Deserialize, Serialize};

use super::{LatentError, LatentObject, ReferenceCamera, reference_size};
use crate::coarse::TemplateBank;
use crate::ibr::ReferenceView;

const MAGIC: &[u8; 8] = b"LFLATENT";
/// The format version written and the only one read.
const VERSION: u32 = 2;

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Header {
    version: u32,
    shape: [usize; 4],
    object_scale: f32,
    model: LatentFusionConfig,
    references: Vec<ReferenceJson>,
    /// Side of the stored reference crops.
    reference_size: u32,
    bank: Option<BankJson>,
    payload_fnv1a: u64,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct BankJson {
    /// Side of each template.
    size: usize,
    /// The full-frame camera of the templates.
    camera: FullFrameJson,
    distance: f32,
    camera_dist: f32,
    /// One unit quaternion (x, y, z, w) per template.
    rotations: Vec<[f32; 4]>,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ReferenceJson {
    view: usize,
    /// The full-frame camera (no viewport).
    camera: CameraJson,
    viewport: [f32; 4],
}

impl LatentObject {
    /// Writes the object to `path` atomically (see the module doc for the layout).
    pub fn save(&self, path: &Path) -> Result<(), LatentError> {
        if self.views.len() != self.references.len() {
            let reason = format!("{} reference images for {} references", self.views.len(), self.references.len());
            return Err(LatentError::Input(reason));
        }
        let mut payload: Vec<u8> = self.latent.iter().flat_map(|v| v.to_le_bytes()).collect();
        for view in &self.views {
            payload.extend(view.color.as_raw());
            payload.extend(view.mask.as_raw());
            payload.extend(view.depth.as_raw().iter().flat_map(|v| v.to_le_bytes()));
        }
        if let Some(bank) = &self.bank {
            payload.extend(bank.depth.iter().flat_map(|&d| quantise(d).to_le_bytes()));
            payload.extend(bank.mask.iter().map(|&m| u8::from(m)));
        }
        let references = self
            .references
            .iter()
            .map(|r| ReferenceJson {
                view: r.view,
                camera: Camera::new(r.intrinsics, r.camera_from_object).to_json(None, None),
                viewport: [r.viewport.x0, r.viewport.y0, r.viewport.x1, r.viewport.y1],
            })
            .collect();
        let header = Header {
            version: VERSION,
            shape: self.shape,
            object_scale: self.object_scale,
            model: self.model.clone(),
            references,
            reference_size: self.views.first().map_or(reference_size(self.model.image_size), |v| v.intrinsics.width),
            bank: self.bank.as_ref().map(bank_json),
            payload_fnv1a: fnv1a(&payload),
        };
        let json = serde_json::to_vec(&header).expect("the header serialises");
        let mut bytes = Vec::with_capacity(16 + json.len() + payload.len());
        bytes.extend(MAGIC);
        bytes.extend((json.len() as u64).to_le_bytes());
        bytes.extend(json);
        bytes.extend(payload);
        write_atomic(path, &bytes).map_err(|source| LatentError::Io { path: path.into(), source })
    }

    /// Reads an object written by [`LatentObject::save`].
    pub fn load(path: &Path) -> Result<LatentObject, LatentError> {
        let bytes = std::fs::read(path).map_err(|source| LatentError::Io { path: path.into(), source })?;
        let corrupt =
            |field: &str, reason: String| LatentError::Corrupt { path: path.into(), field: field.into(), reason };
        if bytes.len() < 16 || &bytes[..8] != MAGIC {
            return Err(corrupt("magic", "not a latent object file (it must start with LFLATENT)".into()));
        }
        let header_len = u64::from_le_bytes(bytes[8..16].try_into().expect("8 bytes"));
        let rest = bytes.len() - 16;
        let header_len = usize::try_from(header_len).ok().filter(|&n| n <= rest).ok_or_else(|| {
            corrupt("header_len", format!("a header of {header_len} bytes, but only {rest} bytes follow (truncated?)"))
        })?;
        let header_bytes = &bytes[16..16 + header_len];
        let version = serde_json::from_slice::<VersionOnly>(header_bytes).map(|v| v.version).unwrap_or(VERSION);
        if version != VERSION {
            let reason = format!(
                "version {version} cannot be read (this build reads version {VERSION}, which adds the reference \
                 views' images and the template bank): register the object again with `latentfusion register`"
            );
            return Err(corrupt("version", reason));
        }
        let header: Header =
            serde_json::from_slice(header_bytes).map_err(|e| corrupt("header", format!("invalid JSON header: {e}")))?;
        let payload = &bytes[16 + header_len..];
        let expected = payload_len(&header).ok_or_else(|| {
            let reason =
                format!("shape {:?} and the image sizes describe more bytes than a file can hold", header.shape);
            corrupt("shape", reason)
        })?;
        if payload.len() != expected {
            let reason = format!(
                "shape {:?}, {} reference views of {} px and {} templates need {expected} bytes, the file has {} \
                 (truncated?)",
                header.shape,
                header.references.len(),
                header.reference_size,
                header.bank.as_ref().map_or(0, |b| b.rotations.len()),
                payload.len()
            );
            return Err(corrupt("shape", reason));
        }
        if fnv1a(payload) != header.payload_fnv1a {
            return Err(corrupt("payload_fnv1a", "the payload does not match its hash (corrupt file)".into()));
        }
        if !(header.object_scale.is_finite() && header.object_scale > 0.0) {
            return Err(corrupt("object_scale", format!("must be positive and finite, got {}", header.object_scale)));
        }
        header.model.parts().map_err(|e| corrupt("model", e.to_string()))?;
        let name = path.display().to_string();
        let references = header
            .references
            .iter()
            .enumerate()
            .map(|(i, r)| {
                let camera = Camera::from_json(&r.camera, &name)
                    .map_err(|e| corrupt(&format!("references[{i}].camera"), e.to_string()))?;
                let viewport = Viewport::from_array(r.viewport).ok_or_else(|| {
                    let reason = format!("{:?}: expected finite [x0, y0, x1, y1], x1 > x0, y1 > y0", r.viewport);
                    corrupt(&format!("references[{i}].viewport"), reason)
                })?;
                Ok(ReferenceCamera {
                    view: r.view,
                    intrinsics: camera.intrinsics,
                    camera_from_object: camera.camera_from_object,
                    viewport,
                })
            })
            .collect::<Result<Vec<_>, LatentError>>()?;
        let mut payload = Cursor(payload);
        let count = header.shape.iter().product::<usize>();
        let latent = f32s(payload.take(4 * count));
        let views = references.iter().map(|r| read_view(&mut payload, r, header.reference_size)).collect();
        let bank =
            header.bank.as_ref().map(|b| read_bank(&mut payload, b)).transpose().map_err(|r| corrupt("bank", r))?;
        Ok(LatentObject {
            latent,
            shape: header.shape,
            model: header.model,
            object_scale: header.object_scale,
            references,
            views,
            bank,
        })
    }
}

/// The header's version alone, read before the rest so that another version's fields are not an error.
#[derive(Deserialize)]
struct VersionOnly {
    version: u32,
}

/// The payload's bytes that `header` describes; `None` when they overflow `usize` (a hostile
/// shape or size: the unchecked product panicked in debug builds).
fn payload_len(header: &Header) -> Option<usize> {
    let side = header.reference_size as usize;
    let latent = header.shape.iter().try_fold(4usize, |n, &d| n.checked_mul(d))?;
    let views = header.references.len().checked_mul(8)?.checked_mul(side)?.checked_mul(side)?;
    let bank = header
        .bank
        .as_ref()
        .map_or(Some(0), |b| b.rotations.len().checked_mul(3)?.checked_mul(b.size)?.checked_mul(b.size))?;
    latent.checked_add(views)?.checked_add(bank)
}

/// Consecutive parts of a payload whose length was checked.
struct Cursor<'a>(&'a [u8]);

impl<'a> Cursor<'a> {
    fn take(&mut self, n: usize) -> &'a [u8] {
        let (head, tail) = self.0.split_at(n);
        self.0 = tail;
        head
    }
}

fn f32s(bytes: &[u8]) -> Vec<f32> {
    bytes.chunks_exact(4).map(|b| f32::from_le_bytes(b.try_into().expect("4 bytes"))).collect()
}

/// d_n ∈ [−1, 1] as a u16 count.
fn quantise(d: f32) -> u16 {
    ((d.clamp(-1.0, 1.0) + 1.0) * 0.5 * 65535.0).round() as u16
}

fn dequantise(q: u16) -> f32 {
    f32::from(q) / 65535.0 * 2.0 - 1.0
}

/// One reference crop of side `side` at camera `r`.
fn read_view(payload: &mut Cursor, r: &ReferenceCamera, side: u32) -> ReferenceView {
    let area = (side * side) as usize;
    let color = RgbImage::from_raw(side, side, payload.take(3 * area).to_vec()).expect("checked length");
    let mask = GrayImage::from_raw(side, side, payload.take(area).to_vec()).expect("checked length");
    let depth = ImageBuffer::from_raw(side, side, f32s(payload.take(4 * area))).expect("checked length");
    let intrinsics = r.intrinsics.crop(&r.viewport, side);
    ReferenceView { intrinsics, camera_from_object: r.camera_from_object, color, depth, mask }
}

fn bank_json(bank: &TemplateBank) -> BankJson {
    let k = bank.intrinsics;
    BankJson {
        size: bank.size,
        camera: FullFrameJson { width: k.width, height: k.height, k: k.k() },
        distance: bank.distance,
        camera_dist: bank.camera_dist,
        rotations: bank.rotations.iter().map(|q| q.to_array()).collect(),
    }
}

fn read_bank(payload: &mut Cursor, json: &BankJson) -> Result<TemplateBank, String> {
    let n = json.rotations.len() * json.size * json.size;
    let depth = payload.take(2 * n).chunks_exact(2).map(|b| dequantise(u16::from_le_bytes([b[0], b[1]]))).collect();
    let mask = payload.take(n).iter().map(|&m| m != 0).collect();
    let k = json.camera.k;
    let intrinsics = Intrinsics {
        fx: k[0][0],
        fy: k[1][1],
        cx: k[0][2],
        cy: k[1][2],
        width: json.camera.width,
        height: json.camera.height,
    };
    let rotations: Vec<Quat> = json.rotations.iter().map(|&q| Quat::from_array(q)).collect();
    if rotations.iter().any(|q| !q.is_finite() || (q.length() - 1.0).abs() > 1e-3) {
        return Err("a template rotation is not a unit quaternion".into());
    }
    if !(json.distance.is_finite() && json.distance > 0.0 && intrinsics.fx > 0.0 && intrinsics.fy > 0.0) {
        return Err("the template camera needs fx, fy and a distance that are positive".into());
    }
    let (size, distance, camera_dist) = (json.size, json.distance, json.camera_dist);
    Ok(TemplateBank { size, intrinsics, distance, camera_dist, rotations, depth, mask })
}

#[cfg(test)]
mod tests {
    use glam::{Quat, Vec3};
    use image::{Luma, Rgb};
    use latentfusion_core::{Intrinsics, Rigid};

    use super::*;

    fn object() -> LatentObject {
        let k = Intrinsics { fx: 600.0, fy: 610.0, cx: 320.0, cy: 240.0, width: 640, height: 480 };
        let pose = Rigid::from_quat(
            Quat::from_axis_angle(Vec3::new(1.0, 2.0, 3.0).normalize(), 0.7),
            Vec3::new(0.1, -0.2, 3.0),
        );
        let viewport = Viewport { x0: 100.5, y0: 80.25, x1: 300.5, y1: 280.25 };
        let side = 4;
        let view = ReferenceView {
            intrinsics: k.crop(&viewport, side),
            camera_from_object: pose,
            color: RgbImage::from_fn(side, side, |x, y| Rgb([x as u8, y as u8, 7])),
            mask: GrayImage::from_fn(side, side, |x, _| Luma([if x > 1 { 255 } else { 0 }])),
            depth: ImageBuffer::from_fn(side, side, |x, y| Luma([if x > 1 { 2.5 + 0.01 * y as f32 } else { 0.0 }])),
        };
        let bank = TemplateBank {
            size: 2,
            intrinsics: k,
            distance: 2.5,
            camera_dist: 9.0,
            rotations: vec![Quat::IDENTITY, Quat::from_rotation_y(1.0)],
            depth: vec![-1.0, -0.25, 0.5, 1.0, 0.125, 0.0, -0.75, 0.3],
            mask: vec![true, false, true, true, false, false, true, false],
        };
        LatentObject {
            latent: (0..2 * 27).map(|i| (i as f32 * 0.37).sin()).collect(),
            shape: [2, 3, 3, 3],
            model: LatentFusionConfig::smoke(),
            object_scale: 4.5,
            references: vec![ReferenceCamera { view: 5, intrinsics: k, camera_from_object: pose, viewport }],
            views: vec![view],
            bank: Some(bank),
        }
    }

    #[test]
    fn save_load_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("obj/latent.lfl");
        let original = object();
        original.save(&path).unwrap();
        let loaded = LatentObject::load(&path).unwrap();
        assert_eq!((&loaded.latent, loaded.shape, &loaded.model), (&original.latent, original.shape, &original.model));
        assert_eq!((loaded.object_scale, loaded.references.len()), (4.5, 1));
        let (a, b) = (loaded.references[0], original.references[0]);
        assert_eq!((a.view, a.intrinsics, a.viewport), (b.view, b.intrinsics, b.viewport));
        assert!(a.camera_from_object.rotation.abs_diff_eq(b.camera_from_object.rotation, 1e-6));
        assert_eq!(a.camera_from_object.translation, b.camera_from_object.translation);
        let (a, b) = (&loaded.views[0], &original.views[0]);
        assert_eq!((&a.color, &a.mask, &a.depth, a.intrinsics), (&b.color, &b.mask, &b.depth, b.intrinsics));
        let (a, b) = (loaded.bank.unwrap(), original.bank.unwrap());
        assert_eq!(
            (a.size, a.intrinsics, a.distance, a.camera_dist, &a.rotations, &a.mask),
            (b.size, b.intrinsics, b.distance, b.camera_dist, &b.rotations, &b.mask)
        );
        assert!(a.depth.iter().zip(&b.depth).all(|(x, y)| (x - y).abs() < 2e-5), "{:?}", a.depth);
        // Without a bank.
        LatentObject { bank: None, ..object() }.save(&path).unwrap();
        assert!(LatentObject::load(&path).unwrap().bank.is_none());
    }

    fn error_of(bytes: &[u8]) -> String {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.lfl");
        std::fs::write(&path, bytes).unwrap();
        let err = LatentObject::load(&path).unwrap_err().to_string();
        assert!(err.contains("bad.lfl"), "{err}");
        err
    }

    #[test]
    fn truncated_and_corrupt_files_are_errors_naming_the_field() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("good.lfl");
        object().save(&path).unwrap();
        let good = std::fs::read(&path).unwrap();
        assert!(error_of(&good[..good.len() - 3]).contains("field `shape`"));
        assert!(error_of(&good[..40]).contains("field `header_len`"));
        assert!(error_of(&good[..10]).contains("field `magic`"));
        assert!(error_of(b"PLY\nformat ascii 1.0\nend_header\n").contains("field `magic`"));
        let mut flipped = good.clone();
        *flipped.last_mut().unwrap() ^= 1;
        assert!(error_of(&flipped).contains("field `payload_fnv1a`"));
        let edit = |from: &str, to: &str| {
            let mut bytes = good.clone();
            let at = good.windows(from.len()).position(|w| w == from.as_bytes()).unwrap();
            bytes.splice(at..at + from.len(), to.bytes());
            bytes
        };
        // Same-length edits keep the header length valid.
        let err = error_of(&edit("\"version\":2", "\"version\":7"));
        assert!(err.contains("field `version`") && err.contains("version 7"), "{err}");
        let err = error_of(&edit("\"object_scale\"", "\"object_sca1e\""));
        assert!(err.contains("field `header`") && err.contains("object_sca1e"), "{err}");
        let err = error_of(&edit("\"distance\":2.5", "\"distance\":0.0"));
        assert!(err.contains("field `bank`") && err.contains("positive"), "{err}");
    }

    #[test]
    fn a_version_1_file_says_to_register_again() {
        // The version 1 layout: its header had no reference_size or bank, its payload only Ψ.
        let header =
            br#"{"version":1,"shape":[1,1,1,1],"object_scale":1.0,"model":{},"references":[],"payload_fnv1a":0}"#;
        let mut bytes = MAGIC.to_vec();
        bytes.extend((header.len() as u64).to_le_bytes());
        bytes.extend(header);
        bytes.extend(1.0f32.to_le_bytes());
        let err = error_of(&bytes);
        assert!(err.contains("field `version`") && err.contains("version 1") && err.contains("register"), "{err}");
    }

    /// `file` with `from` replaced by `to` in its header, and the header length updated.
    fn header_edit(file: &[u8], from: &str, to: &str) -> Vec<u8> {
        let len = u64::from_le_bytes(file[8..16].try_into().unwrap()) as usize;
        let header = std::str::from_utf8(&file[16..16 + len]).unwrap();
        assert!(header.contains(from), "{from} not in {header}");
        let header = header.replace(from, to);
        [&MAGIC[..], &(header.len() as u64).to_le_bytes(), header.as_bytes(), &file[16 + len..]].concat()
    }

    #[test]
    fn sizes_whose_byte_count_overflows_and_empty_viewports_are_corrupt() {
        // The payload's size overflowed (a panic in debug builds) before it was compared.
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("good.lfl");
        object().save(&path).unwrap();
        let good = std::fs::read(&path).unwrap();
        let huge_shape = format!("\"shape\":[{},3,3,3]", usize::MAX);
        let huge_side = format!("\"reference_size\":{}", u32::MAX);
        for (from, to) in [("\"shape\":[2,3,3,3]", huge_shape.as_str()), ("\"reference_size\":4", &huge_side)] {
            let err = error_of(&header_edit(&good, from, to));
            assert!(err.contains("field `shape`") && err.contains("more bytes than a file can hold"), "{err}");
        }
        // An empty or inverted viewport crops nothing.
        for bad in ["[100.5,80.25,100.5,280.25]", "[300.5,80.25,100.5,280.25]"] {
            let err = error_of(&header_edit(&good, "[100.5,80.25,300.5,280.25]", bad));
            assert!(err.contains("field `references[0].viewport`"), "{err}");
        }
    }
}
