//! A scale's config file (configs/*.toml): one TOML file describes one scale end to end in the
//! sections `[generate]`, `[model]`, `[train]` and `[pose]`; each stage reads and validates its own
//! and accepts the others unread. Any other top-level key is an error.

use std::path::{Path, PathBuf};

use serde::Deserialize;
use serde::de::DeserializeOwned;

/// A section a stage does not read (kept as raw TOML, checked by its own stage).
pub type Unread = Option<toml::Table>;

/// The sections of a config file; a stage names the types of those it reads, the rest stay
/// [`Unread`]. Absent sections take their type's default (`None` for an `Option`).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConfigFile<G = Unread, M = Unread, T = Unread, P = Unread> {
    /// `[generate]`: the dataset generator.
    #[serde(default)]
    pub generate: G,
    /// `[model]`: the network.
    #[serde(default)]
    pub model: M,
    /// `[train]`: the trainer.
    #[serde(default)]
    pub train: T,
    /// `[pose]`: pose estimation.
    #[serde(default)]
    pub pose: P,
}

/// A config file that could not be read or parsed; both name the file.
#[derive(Debug, thiserror::Error)]
pub enum ConfigReadError {
    /// The file could not be read.
    #[error("config {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// TOML syntax, an unknown section or key, or a wrong type (the message names key and line).
    #[error("config {path}: {source}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// The parser error.
        source: toml::de::Error,
    },
}

impl<G, M, T, P> ConfigFile<G, M, T, P>
where
    Self: DeserializeOwned,
{
    /// Reads and parses the file at `path`.
    pub fn read(path: &Path) -> Result<Self, ConfigReadError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigReadError::Io { path: path.into(), source })?;
        Self::parse(&text, path)
    }

    /// Parses config text; `path` names the source in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Self, ConfigReadError> {
        toml::from_str(text).map_err(|source| ConfigReadError::Parse { path: path.into(), source })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, Default, Deserialize, PartialEq)]
    #[serde(default, deny_unknown_fields)]
    struct Section {
        steps: usize,
    }

    type TrainOnly = ConfigFile<Unread, Unread, Section>;

    #[test]
    fn a_stage_reads_its_section_and_leaves_the_others_unread() {
        let text = "[generate]\nanything = 1\n[model]\nwidth = \"x\"\n[train]\nsteps = 7\n";
        let file = TrainOnly::parse(text, Path::new("a.toml")).expect("parses");
        assert_eq!(file.train, Section { steps: 7 });
        assert!(file.generate.is_some() && file.model.is_some() && file.pose.is_none());
    }

    #[test]
    fn absent_sections_take_their_defaults() {
        let file = TrainOnly::parse("", Path::new("a.toml")).expect("parses");
        assert_eq!(file.train, Section::default());
    }

    #[test]
    fn unknown_keys_name_the_file_the_key_and_the_line() {
        for (text, key) in [("[train]\nstep = 7\n", "step"), ("[trian]\nsteps = 7\n", "trian")] {
            let err = TrainOnly::parse(text, Path::new("scale.toml")).expect_err("unknown key");
            let message = err.to_string();
            assert!(matches!(err, ConfigReadError::Parse { .. }), "{message}");
            assert!(message.contains("scale.toml") && message.contains(key), "{message}");
            assert!(message.contains("line"), "{message}");
        }
    }

    #[test]
    fn a_missing_file_is_an_io_error_naming_it() {
        let err = TrainOnly::read(Path::new("/nonexistent/scale.toml")).expect_err("no file");
        assert!(matches!(err, ConfigReadError::Io { .. }));
        assert!(err.to_string().contains("/nonexistent/scale.toml"), "{err}");
    }
}
