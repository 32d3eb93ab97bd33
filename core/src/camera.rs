//! The pinhole camera (K, width, height) and the rigid object-to-camera transform [R|t].

use glam::{Mat3, Quat, Vec2, Vec3};
use serde::{Deserialize, Serialize};

use crate::viewport::Viewport;

/// Errors of camera files and matrices.
#[derive(Debug, thiserror::Error)]
pub enum CameraError {
    /// The JSON could not be read or parsed.
    #[error("camera {path}: {source}")]
    Json {
        /// File the camera came from.
        path: String,
        /// Parser error (names the field).
        source: serde_json::Error,
    },
    /// I/O error reading the file.
    #[error("camera {path}: {source}")]
    Io {
        /// File the camera came from.
        path: String,
        /// Underlying error.
        source: std::io::Error,
    },
    /// A field holds an impossible value.
    #[error("camera {path}: field `{field}`: {reason}")]
    Invalid {
        /// File the camera came from.
        path: String,
        /// Offending field.
        field: &'static str,
        /// What is wrong with it.
        reason: String,
    },
}

/// Pinhole intrinsics in pixels. Pixel (i, j) covers [i, i+1) x [j, j+1); its centre is (i+0.5, j+0.5).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Intrinsics {
    /// Focal length along x, pixels.
    pub fx: f32,
    /// Focal length along y, pixels.
    pub fy: f32,
    /// Principal point x, pixels.
    pub cx: f32,
    /// Principal point y, pixels.
    pub cy: f32,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
}

impl Intrinsics {
    /// The original LatentFusion camera (`consts.INTRINSIC`, a RealSense at 640x480).
    pub const ORIGINAL: Intrinsics =
        Intrinsics { fx: 615.1436, fy: 615.4991, cx: 315.3623, cy: 251.5415, width: 640, height: 480 };

    /// The 3x3 matrix K, row-major.
    pub fn k(&self) -> [[f32; 3]; 3] {
        [[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]]
    }

    /// Pixel coordinates of a camera-frame point (z > 0).
    pub fn project(&self, p: Vec3) -> Vec2 {
        Vec2::new(self.fx * p.x / p.z + self.cx, self.fy * p.y / p.z + self.cy)
    }

    /// Camera-frame direction through pixel position `px`, scaled so that its z is 1:
    /// a ray parameter along it is z-depth.
    pub fn ray_direction(&self, px: Vec2) -> Vec3 {
        Vec3::new((px.x - self.cx) / self.fx, (px.y - self.cy) / self.fy, 1.0)
    }

    /// Camera-frame point at pixel position `px` and depth `z`.
    pub fn unproject(&self, px: Vec2, z: f32) -> Vec3 {
        self.ray_direction(px) * z
    }

    /// The camera that sees only `viewport`, resampled to `size` x `size` pixels: the zoom crop
    /// rendered directly (same rays as resampling the full frame with `align_corners = false`).
    pub fn crop(&self, viewport: &Viewport, size: u32) -> Intrinsics {
        let sx = size as f32 / viewport.width();
        let sy = size as f32 / viewport.height();
        Intrinsics {
            fx: self.fx * sx,
            fy: self.fy * sy,
            cx: (self.cx - viewport.x0) * sx,
            cy: (self.cy - viewport.y0) * sy,
            width: size,
            height: size,
        }
    }
}

/// A rigid transform x' = R x + t. Stored as a rotation matrix; `quat()` gives the unit quaternion.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rigid {
    /// Rotation matrix R.
    pub rotation: Mat3,
    /// Translation t.
    pub translation: Vec3,
}

impl Rigid {
    /// The identity transform.
    pub const IDENTITY: Rigid = Rigid { rotation: Mat3::IDENTITY, translation: Vec3::ZERO };

    /// From a unit quaternion and a translation.
    pub fn from_quat(q: Quat, t: Vec3) -> Rigid {
        Rigid { rotation: Mat3::from_quat(q.normalize()), translation: t }
    }

    /// The rotation as a unit quaternion.
    pub fn quat(&self) -> Quat {
        Quat::from_mat3(&self.rotation).normalize()
    }

    /// Applies the transform to a point.
    pub fn point(&self, p: Vec3) -> Vec3 {
        self.rotation * p + self.translation
    }

    /// Applies the rotation only (directions).
    pub fn vector(&self, v: Vec3) -> Vec3 {
        self.rotation * v
    }

    /// The inverse transform: x = Rᵀ (x' − t).
    pub fn inverse(&self) -> Rigid {
        let r_t = self.rotation.transpose();
        Rigid { rotation: r_t, translation: -(r_t * self.translation) }
    }

    /// `self ∘ other`: first `other`, then `self` (`a_from_c = a_from_b.compose(&b_from_c)` reads right to left).
    pub fn compose(&self, other: &Rigid) -> Rigid {
        Rigid {
            rotation: self.rotation * other.rotation,
            translation: self.rotation * other.translation + self.translation,
        }
    }

    /// R as row-major rows (the JSON layout).
    pub fn rotation_rows(&self) -> [[f32; 3]; 3] {
        let r = self.rotation.transpose(); // columns of Rᵀ are the rows of R
        [r.x_axis.to_array(), r.y_axis.to_array(), r.z_axis.to_array()]
    }

    /// From row-major rows of R and a translation.
    pub fn from_rows(rows: [[f32; 3]; 3], t: [f32; 3]) -> Rigid {
        let rt = Mat3::from_cols(rows[0].into(), rows[1].into(), rows[2].into());
        Rigid { rotation: rt.transpose(), translation: t.into() }
    }
}

/// A posed pinhole camera looking at one object, with the zoom viewport when the view is a crop.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    /// Intrinsics of the stored image (of the crop, in crop mode).
    pub intrinsics: Intrinsics,
    /// x_camera = R x_object + t (OpenCV axes), the paper's T_o→c.
    pub camera_from_object: Rigid,
    /// In crop mode: the square of the full frame that the image covers, full-frame pixels.
    pub viewport: Option<Viewport>,
}

/// The JSON form of a camera: `{"width", "height", "K", "R", "t"}` (R, t object to camera), plus the
/// optional `viewport` `[x0, y0, x1, y1]` and `depth_scale` (depth units per 16-bit PNG count).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraJson {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Row-major 3x3 intrinsic matrix.
    #[serde(rename = "K")]
    pub k: [[f32; 3]; 3],
    /// Row-major 3x3 rotation, object to camera.
    #[serde(rename = "R")]
    pub r: [[f32; 3]; 3],
    /// Translation, object to camera.
    pub t: [f32; 3],
    /// The crop's square in full-frame pixels, crop mode only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub viewport: Option<[f32; 4]>,
    /// The full frame's intrinsics (width, height, K) in crop mode.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub full_frame: Option<FullFrameJson>,
    /// Depth units per count of the 16-bit depth PNG next to this camera.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub depth_scale: Option<f32>,
}

/// Full-frame intrinsics stored with a crop-mode camera.
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FullFrameJson {
    /// Full-frame width, pixels.
    pub width: u32,
    /// Full-frame height, pixels.
    pub height: u32,
    /// Row-major full-frame K.
    #[serde(rename = "K")]
    pub k: [[f32; 3]; 3],
}

impl Camera {
    /// Full-frame camera.
    pub fn new(intrinsics: Intrinsics, camera_from_object: Rigid) -> Camera {
        Camera { intrinsics, camera_from_object, viewport: None }
    }

    /// To the JSON form, with an optional depth scale.
    pub fn to_json(&self, full_frame: Option<&Intrinsics>, depth_scale: Option<f32>) -> CameraJson {
        CameraJson {
            width: self.intrinsics.width,
            height: self.intrinsics.height,
            k: self.intrinsics.k(),
            r: self.camera_from_object.rotation_rows(),
            t: self.camera_from_object.translation.to_array(),
            viewport: self.viewport.map(|v| [v.x0, v.y0, v.x1, v.y1]),
            full_frame: full_frame.map(|f| FullFrameJson { width: f.width, height: f.height, k: f.k() }),
            depth_scale,
        }
    }

    /// From the JSON form; `path` names the source in errors. Checks K, R and the image size.
    pub fn from_json(json: &CameraJson, path: &str) -> Result<Camera, CameraError> {
        let invalid = |field, reason: &str| CameraError::Invalid { path: path.into(), field, reason: reason.into() };
        if json.width == 0 || json.height == 0 {
            return Err(invalid("width", "image size must be positive"));
        }
        let k = json.k;
        let finite = k.iter().flatten().chain(json.r.iter().flatten()).chain(json.t.iter()).all(|v| v.is_finite());
        if !finite {
            return Err(invalid("K", "K, R and t must be finite"));
        }
        if !is_pinhole(&k) {
            return Err(invalid("K", PINHOLE));
        }
        let pose = Rigid::from_rows(json.r, json.t);
        let rtr = pose.rotation.transpose() * pose.rotation;
        if !rtr.abs_diff_eq(Mat3::IDENTITY, 1e-3) || pose.rotation.determinant() < 0.0 {
            return Err(invalid("R", "not a rotation matrix (RᵀR = I, det R = 1)"));
        }
        let intrinsics =
            Intrinsics { fx: k[0][0], fy: k[1][1], cx: k[0][2], cy: k[1][2], width: json.width, height: json.height };
        let viewport = json.viewport.map(|v| {
            Viewport::from_array(v)
                .ok_or_else(|| invalid("viewport", "expected finite [x0, y0, x1, y1], x1 > x0, y1 > y0"))
        });
        let viewport = viewport.transpose()?;
        if let Some(f) = &json.full_frame
            && (f.width == 0 || f.height == 0 || !f.k.iter().flatten().all(|v| v.is_finite()) || !is_pinhole(&f.k))
        {
            return Err(invalid("full_frame", &format!("expected a positive size and finite K {PINHOLE}")));
        }
        Ok(Camera { intrinsics, camera_from_object: Rigid::from_quat(pose.quat(), pose.translation), viewport })
    }

    /// Reads a camera JSON file.
    pub fn load(path: &std::path::Path) -> Result<Camera, CameraError> {
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| CameraError::Io { path: name.clone(), source })?;
        let json: CameraJson =
            serde_json::from_str(&text).map_err(|source| CameraError::Json { path: name.clone(), source })?;
        Camera::from_json(&json, &name)
    }
}

/// What [`is_pinhole`] accepts.
const PINHOLE: &str = "expected [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] with fx, fy > 0";

/// Whether `k` (finite) is a pinhole matrix with positive focal lengths.
fn is_pinhole(k: &[[f32; 3]; 3]) -> bool {
    k[0][0] > 0.0 && k[1][1] > 0.0 && k[0][1] == 0.0 && k[1][0] == 0.0 && k[2] == [0.0, 0.0, 1.0]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn project_unproject_round_trip() {
        let k = Intrinsics::ORIGINAL;
        let p = Vec3::new(0.3, -0.2, 2.0);
        let px = k.project(p);
        assert!((k.unproject(px, p.z) - p).length() < 1e-5);
    }

    #[test]
    fn rigid_inverse_and_rows_round_trip() {
        let q = Quat::from_axis_angle(Vec3::new(1.0, 2.0, 3.0).normalize(), 0.7);
        let a = Rigid::from_quat(q, Vec3::new(0.1, 0.2, 2.0));
        let p = Vec3::new(0.3, -0.4, 0.5);
        assert!((a.inverse().point(a.point(p)) - p).length() < 1e-5);
        let b = Rigid::from_rows(a.rotation_rows(), a.translation.to_array());
        assert!(b.rotation.abs_diff_eq(a.rotation, 1e-6));
        // Row 0 of R dotted with p is x of R p.
        assert!((Vec3::from(a.rotation_rows()[0]).dot(p) - (a.rotation * p).x).abs() < 1e-6);
    }

    #[test]
    fn json_round_trip_and_validation() {
        let cam = Camera::new(Intrinsics::ORIGINAL, Rigid::from_quat(Quat::from_rotation_y(0.5), Vec3::Z * 2.0));
        let json = cam.to_json(None, Some(1e-4));
        let text = serde_json::to_string(&json).unwrap();
        let back = Camera::from_json(&serde_json::from_str(&text).unwrap(), "mem").unwrap();
        assert!(back.camera_from_object.rotation.abs_diff_eq(cam.camera_from_object.rotation, 1e-6));
        let mut bad = json.clone();
        bad.r[0][0] = 3.0;
        let err = Camera::from_json(&bad, "cam.json").unwrap_err().to_string();
        assert!(err.contains("cam.json") && err.contains("`R`"), "{err}");
        // An empty or inverted viewport crops nothing; a full frame needs a size and a pinhole K.
        let crop = cam.to_json(Some(&Intrinsics::ORIGINAL), Some(1e-4));
        let frame = |size: &str, fx: &str| {
            format!(r#""viewport":[1,2,30,40],"full_frame":{{{size},"K":[[{fx},0,1],[0,1,1],[0,0,1]]}}"#)
        };
        for (field, edit) in [
            ("viewport", r#""viewport":[1.0,2.0,1.0,40.0]"#.to_string()),
            ("viewport", r#""viewport":[10.0,2.0,1.0,40.0]"#.to_string()),
            ("full_frame", frame(r#""width":640,"height":480"#, "0")),
            ("full_frame", frame(r#""width":0,"height":480"#, "1")),
        ] {
            let mut text = serde_json::to_string(&CameraJson { full_frame: None, ..crop.clone() }).unwrap();
            text.insert_str(text.len() - 1, &format!(",{edit}"));
            let err = Camera::from_json(&serde_json::from_str(&text).unwrap(), "cam.json").unwrap_err().to_string();
            assert!(err.contains(&format!("field `{field}`")), "{edit}: {err}");
        }
        let unknown = text.replace("\"width\"", "\"widht\"");
        assert!(serde_json::from_str::<CameraJson>(&unknown).unwrap_err().to_string().contains("widht"));
    }

    #[test]
    fn crop_intrinsics_see_the_same_rays() {
        let k = Intrinsics::ORIGINAL;
        let vp = Viewport { x0: 200.0, y0: 100.0, x1: 328.0, y1: 228.0 };
        let c = k.crop(&vp, 64);
        // Crop pixel centre (0.5, 0.5) covers full-frame (201, 101).
        let d_crop = c.ray_direction(Vec2::new(0.5, 0.5));
        let d_full = k.ray_direction(Vec2::new(201.0, 101.0));
        assert!((d_crop - d_full).length() < 1e-6);
    }
}
