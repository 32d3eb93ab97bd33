//! The `[pose]` section of a config file: `[pose.coarse]` (cross-entropy search) and `[pose.refine]`
//! (gradient refinement), plus the number of reference views. configs/pose/*.toml ship the original's
//! recipes; a scale's own config (configs/smoke.toml, …) may carry one too.

use std::path::{Path, PathBuf};

use latentfusion_core::config_file::{ConfigFile, ConfigReadError, Unread};
use serde::{Deserialize, Serialize};

use crate::coarse::CoarseConfig;
use crate::ibr::IbrSettings;
use crate::refine::RefineConfig;

/// How a pose is searched for.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PoseConfig {
    /// Reference views encoded into a latent object (farthest-point sampled; MOPED's best: 8).
    pub ref_views: usize,
    /// The coarse stage.
    pub coarse: CoarseConfig,
    /// The fine stage; `num_iters = 0` skips it.
    pub refine: RefineConfig,
    /// The reprojection of the reference views' colour (the stages' `weights.color`).
    pub ibr: IbrSettings,
}

impl Default for PoseConfig {
    /// This port's search from scratch (docs/pose.md): the template bank with colour and flips, then
    /// `adam_color`, 8 reference views.
    fn default() -> Self {
        PoseConfig {
            ref_views: 8,
            coarse: CoarseConfig::bank(),
            refine: RefineConfig::adam_color(),
            ibr: IbrSettings::default(),
        }
    }
}

/// A `[pose]` section that cannot be used, naming the file and the key.
#[derive(Debug, thiserror::Error)]
pub enum PoseConfigError {
    /// The file could not be read or parsed (a TOML error names the key and line).
    #[error(transparent)]
    Read(#[from] ConfigReadError),
    /// A value out of range.
    #[error("config {path}: [pose] {reason}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong (names the field).
        reason: String,
    },
}

impl PoseConfig {
    /// Reads the `[pose]` section of a config file (defaults where it is absent) and validates it.
    pub fn load(path: &Path) -> Result<PoseConfig, PoseConfigError> {
        Self::checked(ConfigFile::read(path)?, path)
    }

    /// Parses config text; `path` names the source in errors.
    pub fn parse(text: &str, path: &Path) -> Result<PoseConfig, PoseConfigError> {
        Self::checked(ConfigFile::parse(text, path)?, path)
    }

    /// The validated `[pose]` section of a read file.
    fn checked(
        file: ConfigFile<Unread, Unread, Unread, PoseConfig>,
        path: &Path,
    ) -> Result<PoseConfig, PoseConfigError> {
        file.pose.validate().map_err(|reason| PoseConfigError::Invalid { path: path.into(), reason })?;
        Ok(file.pose)
    }

    /// Checks every field.
    pub fn validate(&self) -> Result<(), String> {
        if self.ref_views == 0 {
            return Err("ref_views: at least 1".into());
        }
        self.coarse.validate().map_err(|e| e.to_string())?;
        self.ibr.validate()?;
        self.refine.validate().map_err(|e| e.to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_pose_configs_parse_and_match_the_original_recipes() {
        let dir = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../configs/pose"));
        let expect = [
            ("quick.toml", CoarseConfig::quick(), RefineConfig::adam_quick()),
            ("linemod.toml", CoarseConfig::linemod(), RefineConfig::adam_slow()),
            ("slow.toml", CoarseConfig::slow(), RefineConfig::adam_slow()),
            ("latent.toml", CoarseConfig::latent(), RefineConfig::adam_quick()),
        ];
        for (file, coarse, refine) in expect {
            let config = PoseConfig::load(&dir.join(file)).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!((config.coarse, config.refine), (coarse, refine), "{file}");
        }
    }

    #[test]
    fn the_depth_recipe_is_the_default_search_without_colour() {
        let dir = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../configs/pose"));
        let config = PoseConfig::load(&dir.join("depth.toml")).unwrap_or_else(|e| panic!("{e}"));
        let default = PoseConfig::default();
        assert!(default.coarse.weights.color > 0.0 && default.refine.weights.color > 0.0);
        let mut want = default.clone();
        want.coarse.weights.color = 0.0;
        want.refine.weights.color = 0.0;
        assert_eq!(config, want);
    }

    #[test]
    fn unknown_keys_and_bad_values_name_the_key() {
        let path = Path::new("x.toml");
        let err = PoseConfig::parse("[pose.coarse]\nnum_sample = 3\n", path).unwrap_err().to_string();
        assert!(err.contains("num_sample") && err.contains("x.toml"), "{err}");
        let err = PoseConfig::parse("[pose]\nref_views = 0\n", path).unwrap_err().to_string();
        assert!(err.contains("ref_views"), "{err}");
        let scale = PoseConfig::parse("[model]\nimage_size = 32\n[pose.refine]\nnum_iters = 7\n", path).unwrap();
        assert_eq!(scale.refine.num_iters, 7);
    }
}
