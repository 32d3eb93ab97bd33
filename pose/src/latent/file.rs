//! The latent object file: the magic `LFLATENT`, the header length (u64 LE), a JSON header (version,
//! shape, object scale, model config, reference cameras, FNV-1a hash of the payload), then Ψ as f32 LE.
//! Written atomically; every way a file can be truncated or corrupt is an error naming the file and field.

use std::path::Path;

use latentfusion_core::camera::CameraJson;
use latentfusion_core::fsutil::write_atomic;
use latentfusion_core::hash::fnv1a;
use latentfusion_core::{Camera, Viewport};
use latentfusion_trainer::config::LatentFusionConfig;
use serde::{Deserialize, Serialize};

use super::{LatentError, LatentObject, ReferenceCamera};

const MAGIC: &[u8; 8] = b"LFLATENT";
/// The format version written and the only one read.
const VERSION: u32 = 1;

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Header {
    version: u32,
    shape: [usize; 4],
    object_scale: f32,
    model: LatentFusionConfig,
    references: Vec<ReferenceJson>,
    payload_fnv1a: u64,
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
        let payload: Vec<u8> = self.latent.iter().flat_map(|v| v.to_le_bytes()).collect();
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
        let header: Header = serde_json::from_slice(&bytes[16..16 + header_len])
            .map_err(|e| corrupt("header", format!("invalid JSON header: {e}")))?;
        if header.version != VERSION {
            return Err(corrupt("version", format!("version {} cannot be read (expected {VERSION})", header.version)));
        }
        let payload = &bytes[16 + header_len..];
        let count = header.shape.iter().product::<usize>();
        if payload.len() != 4 * count {
            let reason = format!(
                "shape {:?} needs {} bytes, the file has {} (truncated?)",
                header.shape,
                4 * count,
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
        let name = path.display().to_string();
        let references = header
            .references
            .iter()
            .enumerate()
            .map(|(i, r)| {
                let camera = Camera::from_json(&r.camera, &name)
                    .map_err(|e| corrupt(&format!("references[{i}].camera"), e.to_string()))?;
                let [x0, y0, x1, y1] = r.viewport;
                let viewport = Viewport { x0, y0, x1, y1 };
                Ok(ReferenceCamera {
                    view: r.view,
                    intrinsics: camera.intrinsics,
                    camera_from_object: camera.camera_from_object,
                    viewport,
                })
            })
            .collect::<Result<Vec<_>, LatentError>>()?;
        let latent = payload.chunks_exact(4).map(|b| f32::from_le_bytes(b.try_into().expect("4 bytes"))).collect();
        Ok(LatentObject {
            latent,
            shape: header.shape,
            model: header.model,
            object_scale: header.object_scale,
            references,
        })
    }
}

#[cfg(test)]
mod tests {
    use glam::{Quat, Vec3};
    use latentfusion_core::{Intrinsics, Rigid};

    use super::*;

    fn object() -> LatentObject {
        let k = Intrinsics { fx: 600.0, fy: 610.0, cx: 320.0, cy: 240.0, width: 640, height: 480 };
        let pose = Rigid::from_quat(
            Quat::from_axis_angle(Vec3::new(1.0, 2.0, 3.0).normalize(), 0.7),
            Vec3::new(0.1, -0.2, 3.0),
        );
        let viewport = Viewport { x0: 100.5, y0: 80.25, x1: 300.5, y1: 280.25 };
        LatentObject {
            latent: (0..2 * 27).map(|i| (i as f32 * 0.37).sin()).collect(),
            shape: [2, 3, 3, 3],
            model: LatentFusionConfig::smoke(),
            object_scale: 4.5,
            references: vec![ReferenceCamera { view: 5, intrinsics: k, camera_from_object: pose, viewport }],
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
        let err = error_of(&edit("\"version\":1", "\"version\":7"));
        assert!(err.contains("field `version`") && err.contains("version 7"), "{err}");
        let err = error_of(&edit("\"object_scale\"", "\"object_sca1e\""));
        assert!(err.contains("field `header`") && err.contains("object_sca1e"), "{err}");
    }
}
