//! The `[generate]` section of a scale's TOML config (configs/*.toml). Defaults are the original
//! code's settings; unknown keys are errors naming the file and the key.

use std::path::{Path, PathBuf};

use latentfusion_core::Intrinsics;
use latentfusion_core::config_file::{ConfigFile, ConfigReadError};
use serde::{Deserialize, Serialize};

use crate::procedural::Category;

/// Config errors; every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read or parsed (a TOML error names the key and line).
    #[error(transparent)]
    Read(#[from] ConfigReadError),
    /// A value is out of range.
    #[error("config {path}: [generate] {field}: {reason}")]
    Invalid {
        /// Config file.
        path: PathBuf,
        /// Offending key.
        field: &'static str,
        /// What is wrong.
        reason: String,
    },
}

/// The crop sides `crop_size` may take, pixels (the paper's 128 and the shipped 256 and 64 among them).
pub const CROP_SIZES: std::ops::RangeInclusive<u32> = 64..=256;

/// Whole-frame rendering (the default) or the S x S zoom crop the network sees.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// Full camera frame (640x480 by default).
    #[default]
    Full,
    /// The zoom viewport rendered directly at `crop_size` pixels (about 19x fewer rays at S = 128).
    Crop,
}

/// Where a view's lights come from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Lighting {
    /// Drawn anew for every view, around the object in the camera frame (the original's training
    /// data: no two views of an object share their lights).
    #[default]
    View,
    /// Drawn once per object and fixed in the object's frame, so that every view of the object sees
    /// one scene's lighting from its own side (a capture in one room: references and query alike).
    Object,
}

impl Lighting {
    fn is_view(&self) -> bool {
        *self == Lighting::View
    }
}

/// How Beckmann roughness α is drawn.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Roughness {
    /// `"merl"`: the original's MERL Blinn-Phong exponent distribution (α from about 0.004 to 0.8).
    Named(RoughnessName),
    /// `[lo, hi]`: α log-uniform in the range.
    Range([f32; 2]),
}

/// Named roughness distributions.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RoughnessName {
    /// The MERL-derived distribution.
    Merl,
}

/// The camera: pinhole intrinsics of the full frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraConfig {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Focal lengths and principal point, pixels.
    pub fx: f32,
    /// See `fx`.
    pub fy: f32,
    /// See `fx`.
    pub cx: f32,
    /// See `fx`.
    pub cy: f32,
}

impl Default for CameraConfig {
    fn default() -> Self {
        let k = Intrinsics::ORIGINAL;
        CameraConfig { width: k.width, height: k.height, fx: k.fx, fy: k.fy, cx: k.cx, cy: k.cy }
    }
}

impl CameraConfig {
    /// As core intrinsics.
    pub fn intrinsics(&self) -> Intrinsics {
        Intrinsics { fx: self.fx, fy: self.fy, cx: self.cx, cy: self.cy, width: self.width, height: self.height }
    }
}

/// `[generate]`: everything that decides a dataset's bytes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GenerateConfig {
    /// Global seed; shard i uses a seed derived from (seed, i).
    pub seed: u64,
    /// Total number of objects.
    pub objects: usize,
    /// Objects per shard file.
    pub objects_per_shard: usize,
    /// Views per object (original: 8 input + 24 output = 32).
    pub views: usize,
    /// Full frames or zoom crops.
    pub mode: Mode,
    /// Crop side S in crop mode, 64 to 256 (128 in the paper, 256 in the shipped config).
    pub crop_size: u32,
    /// The zoom's target distance d'; default from S (5.78 for 128, 2.854 for 256).
    pub camera_dist: Option<f32>,
    /// Full-frame camera.
    pub camera: CameraConfig,
    /// Colour samples per pixel.
    pub spp: u32,
    /// Indirect bounces (0 = direct lighting).
    pub bounces: u32,
    /// Hard shadows from the point lights (the original had none).
    pub shadows: bool,
    /// Procedural categories, drawn uniformly per object (repeat one to weight it); default the
    /// seven ShapeNet-like ones, `"primitives"` is the feasibility prototype's simple objects.
    pub categories: Vec<Category>,
    /// Use the meshes of this folder instead of procedural objects.
    pub meshes: Option<PathBuf>,
    /// Draw image textures from this folder instead of procedural textures.
    pub textures: Option<PathBuf>,
    /// Object diameter range (original code U(0.5, 1.0); the paper says 1).
    pub diameter: [f32; 2],
    /// Probability that a component gets an image texture (original code 0.9, paper 0.5).
    pub p_texture: f32,
    /// Texture tint range per channel (original baseColorFactor U(1, 2)).
    pub texture_tint: [f32; 2],
    /// UV scale range (original U(1/8, 1)).
    pub uv_scale: [f32; 2],
    /// Uniform colour range per channel (original U(0.2, 1)).
    pub uniform_color: [f32; 2],
    /// Beckmann α distribution.
    pub roughness: Roughness,
    /// Metalness range.
    pub metalness: [f32; 2],
    /// Number of point lights per view, inclusive range (original 3 to 8).
    pub lights: [u32; 2],
    /// Lights drawn per view (the original) or once per object. Left out of the written config when
    /// per view, so that datasets of earlier generators keep their fingerprints.
    #[serde(skip_serializing_if = "Lighting::is_view")]
    pub lighting: Lighting,
    /// Light intensity range (original U(1.2, 20)).
    pub light_intensity: [f32; 2],
    /// Light colour range per channel (original U(0.2, 1)).
    pub light_color: [f32; 2],
    /// Light distance from the object centre (original U(1.5, 3)).
    pub light_distance: [f32; 2],
    /// Ambient radiance (original 0.1).
    pub ambient: f32,
    /// Object translation ranges in the camera frame (original x U(-0.4, 0.4), y U(-0.2, 0.2), z U(1.5, 3)).
    pub translation_x: [f32; 2],
    /// See `translation_x`.
    pub translation_y: [f32; 2],
    /// See `translation_x`.
    pub translation_z: [f32; 2],
}

impl Default for GenerateConfig {
    fn default() -> Self {
        GenerateConfig {
            seed: 0,
            objects: 64,
            objects_per_shard: 16,
            views: 32,
            mode: Mode::Full,
            crop_size: 128,
            camera_dist: None,
            camera: CameraConfig::default(),
            spp: 1,
            bounces: 0,
            shadows: true,
            categories: Category::DEFAULT.to_vec(),
            meshes: None,
            textures: None,
            diameter: [0.5, 1.0],
            p_texture: 0.9,
            texture_tint: [1.0, 2.0],
            uv_scale: [0.125, 1.0],
            uniform_color: [0.2, 1.0],
            roughness: Roughness::Named(RoughnessName::Merl),
            metalness: [0.0, 1.0],
            lights: [3, 8],
            lighting: Lighting::View,
            light_intensity: [1.2, 20.0],
            light_color: [0.2, 1.0],
            light_distance: [1.5, 3.0],
            ambient: 0.1,
            translation_x: [-0.4, 0.4],
            translation_y: [-0.2, 0.2],
            translation_z: [1.5, 3.0],
        }
    }
}

impl GenerateConfig {
    /// Reads the `[generate]` section of a config file and validates it.
    pub fn load(path: &Path) -> Result<GenerateConfig, ConfigError> {
        Self::checked(ConfigFile::read(path)?, path)
    }

    /// Parses config text; `path` names the source in errors.
    pub fn parse(text: &str, path: &Path) -> Result<GenerateConfig, ConfigError> {
        Self::checked(ConfigFile::parse(text, path)?, path)
    }

    /// The validated `[generate]` section of a read file.
    fn checked(file: ConfigFile<GenerateConfig>, path: &Path) -> Result<GenerateConfig, ConfigError> {
        file.generate.validate(path)?;
        Ok(file.generate)
    }

    /// The zoom target distance d'.
    pub fn camera_dist(&self) -> f32 {
        self.camera_dist.unwrap_or_else(|| latentfusion_core::viewport::default_camera_dist(self.crop_size))
    }

    /// Number of shard files the dataset has.
    pub fn num_shard_files(&self) -> usize {
        self.objects.div_ceil(self.objects_per_shard)
    }

    /// Checks ranges; errors name the key.
    pub fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        let bad = |field, reason: String| Err(ConfigError::Invalid { path: path.into(), field, reason });
        let ranges: [(&'static str, [f32; 2], f32); 12] = [
            ("diameter", self.diameter, 1e-6),
            ("texture_tint", self.texture_tint, 0.0),
            ("uv_scale", self.uv_scale, 1e-6),
            ("uniform_color", self.uniform_color, 0.0),
            ("metalness", self.metalness, 0.0),
            ("light_intensity", self.light_intensity, 0.0),
            ("light_color", self.light_color, 0.0),
            ("light_distance", self.light_distance, 1e-6),
            ("translation_x", self.translation_x, f32::NEG_INFINITY),
            ("translation_y", self.translation_y, f32::NEG_INFINITY),
            ("translation_z", self.translation_z, 1e-3),
            ("metalness", [self.metalness[1], 1.0], 0.0),
        ];
        for (field, [lo, hi], min) in ranges {
            if !(lo.is_finite() && hi.is_finite() && lo <= hi && lo >= min) {
                return bad(field, format!("expected [lo, hi] with {min} <= lo <= hi, got [{lo}, {hi}]"));
            }
        }
        if let Roughness::Range([lo, hi]) = self.roughness
            && !(lo > 0.0 && lo <= hi && hi <= 1.0)
        {
            return bad("roughness", format!("expected \"merl\" or [lo, hi] with 0 < lo <= hi <= 1, got [{lo}, {hi}]"));
        }
        if !(0.0..=1.0).contains(&self.p_texture) {
            return bad("p_texture", format!("expected a probability, got {}", self.p_texture));
        }
        if self.lights[0] > self.lights[1] {
            return bad("lights", format!("expected [min, max] with min <= max, got {:?}", self.lights));
        }
        let positive = [
            ("objects", self.objects),
            ("objects_per_shard", self.objects_per_shard),
            ("views", self.views),
            ("spp", self.spp as usize),
        ];
        for (field, v) in positive {
            if v == 0 {
                return bad(field, "must be at least 1".into());
            }
        }
        if !CROP_SIZES.contains(&self.crop_size) {
            return bad(
                "crop_size",
                format!("expected {} to {} pixels, got {}", CROP_SIZES.start(), CROP_SIZES.end(), self.crop_size),
            );
        }
        if self.categories.is_empty() {
            return bad("categories", "expected at least one category".into());
        }
        if self.meshes.is_some() && self.categories != Category::DEFAULT {
            return bad("categories", "chooses procedural objects; it does not apply with meshes".into());
        }
        if self.views > 1000 {
            return bad("views", format!("at most 1000 views per object (3-digit member names), got {}", self.views));
        }
        let c = &self.camera;
        if c.width == 0 || c.height == 0 || c.fx <= 0.0 || c.fy <= 0.0 {
            return bad("camera", "width, height, fx and fy must be positive".into());
        }
        if self.translation_z[0] <= self.diameter[1] / 2.0 {
            return bad("translation_z", "the nearest object would reach the camera (z <= radius)".into());
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_file_gives_the_original_defaults() {
        let c = GenerateConfig::parse("", Path::new("x.toml")).unwrap();
        assert_eq!(c, GenerateConfig::default());
        assert_eq!(c.camera.intrinsics(), Intrinsics::ORIGINAL);
        assert!((c.camera_dist() - 5.783).abs() < 1e-3);
    }

    #[test]
    fn categories_parse_by_name() {
        let c =
            GenerateConfig::parse("[generate]\ncategories = [\"primitives\", \"mug\"]\n", Path::new("x.toml")).unwrap();
        assert_eq!(c.categories, [Category::Primitives, Category::Mug]);
    }

    #[test]
    fn other_stages_sections_are_left_to_them() {
        let text = "[generate]\nviews = 4\nroughness = [0.1, 0.5]\n[train]\nanything = 1\n[model]\n[pose]\n";
        let c = GenerateConfig::parse(text, Path::new("x.toml")).unwrap();
        assert_eq!((c.views, c.roughness), (4, Roughness::Range([0.1, 0.5])));
    }

    #[test]
    fn unknown_keys_and_sections_are_errors_naming_file_and_key() {
        let e = GenerateConfig::parse("[generate]\nveiws = 4\n", Path::new("smoke.toml")).unwrap_err().to_string();
        assert!(e.contains("smoke.toml") && e.contains("veiws"), "{e}");
        let e = GenerateConfig::parse("[genrate]\n", Path::new("smoke.toml")).unwrap_err().to_string();
        assert!(e.contains("genrate"), "{e}");
        let e = GenerateConfig::parse("[generate.camera]\nfocal = 3\n", Path::new("a.toml")).unwrap_err().to_string();
        assert!(e.contains("focal"), "{e}");
    }

    #[test]
    fn out_of_range_values_name_the_key() {
        for (text, key) in [
            ("diameter = [1.0, 0.5]", "diameter"),
            ("p_texture = 1.5", "p_texture"),
            ("lights = [8, 3]", "lights"),
            ("views = 0", "views"),
            ("crop_size = 32", "crop_size"),
            ("crop_size = 512", "crop_size"),
            ("roughness = [0.0, 0.5]", "roughness"),
            ("mode = \"half\"", "mode"),
            ("categories = []", "categories"),
            ("categories = [\"chairs\"]", "categories"),
            ("categories = [\"mug\"]\nmeshes = \"m\"", "categories"),
        ] {
            let e = GenerateConfig::parse(&format!("[generate]\n{text}\n"), Path::new("c.toml")).unwrap_err();
            assert!(e.to_string().contains(key), "{text}: {e}");
        }
    }
}
