//! The fingerprint of a dataset (docs/shards.md, "Atomic writes and resuming"): the FNV-1a hash of
//! the generator's version and its whole `[generate]` config, recorded in every shard index, so that
//! a rerun into a folder resumes only the dataset it would write itself.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use latentfusion_core::hash::fnv1a;
use latentfusion_core::shard::{ShardError, ShardFolder};
use serde_json::Value;

use crate::config::GenerateConfig;

/// The generator's name and version, in every shard's `meta` and fingerprint.
pub const GENERATOR: &str = concat!("latentfusion-generator ", env!("CARGO_PKG_VERSION"));

/// Why a folder cannot be resumed.
#[derive(Debug, thiserror::Error)]
pub enum FingerprintError {
    /// A complete shard of the folder belongs to another dataset.
    #[error(
        "{path}: written with fingerprint {found}, but this run's is {expected} ({differs}); pass another \
         --out, or delete the folder's shards to regenerate them"
    )]
    Mismatch {
        /// The shard's index.
        path: PathBuf,
        /// Its fingerprint (`none` for a shard written before fingerprints).
        found: String,
        /// This run's.
        expected: String,
        /// The `[generate]` keys that differ, as far as the shard's `meta` tells.
        differs: String,
    },
    /// The folder could not be listed.
    #[error(transparent)]
    Shard(#[from] ShardError),
    /// The config could not be serialised.
    #[error("[generate] config: {0}")]
    Config(#[from] serde_json::Error),
}

/// The fingerprint of the dataset `cfg` describes: 16 hex digits of the FNV-1a hash of the compact
/// JSON of ([`GENERATOR`], `cfg`). The worker split is not in it: every worker's shards share it.
pub fn fingerprint(cfg: &GenerateConfig) -> Result<String, FingerprintError> {
    Ok(format!("{:016x}", fnv1a(&serde_json::to_vec(&(GENERATOR, cfg))?)))
}

/// Checks that every complete shard already in `dir` (one with its index file) carries `expected`,
/// the fingerprint of `cfg`. A tar without its index is no dataset's yet: it is rewritten.
pub fn check_folder(dir: &Path, cfg: &GenerateConfig, expected: &str) -> Result<(), FingerprintError> {
    if !dir.is_dir() {
        return Ok(());
    }
    for reader in ShardFolder::open(dir)?.readers.iter().filter(|r| !r.index_rebuilt()) {
        let index = reader.index();
        if index.fingerprint.as_deref() == Some(expected) {
            continue;
        }
        return Err(FingerprintError::Mismatch {
            path: reader.tar_path().with_extension("json"),
            found: index.fingerprint.clone().unwrap_or_else(|| "none (an older generator)".into()),
            expected: expected.into(),
            differs: differing_keys(&index.meta["config"], &serde_json::to_value(cfg)?),
        });
    }
    Ok(())
}

/// The top-level keys in which two configs differ, in words.
fn differing_keys(old: &Value, new: &Value) -> String {
    let (Some(old), Some(new)) = (old.as_object(), new.as_object()) else {
        return "its config is not recorded".into();
    };
    let keys: BTreeSet<&str> =
        new.keys().chain(old.keys()).filter(|k| old.get(*k) != new.get(*k)).map(String::as_str).collect();
    if keys.is_empty() {
        return "the same [generate] config, another generator version".into();
    }
    format!("[generate] differs in {}", keys.into_iter().collect::<Vec<_>>().join(", "))
}

#[cfg(test)]
mod tests {
    use serde_json::json;

    use super::*;

    #[test]
    fn the_fingerprint_follows_every_key_and_only_the_config() {
        let base = GenerateConfig::default();
        let a = fingerprint(&base).unwrap();
        assert_eq!(a.len(), 16);
        assert_eq!(a, fingerprint(&base.clone()).unwrap());
        assert_ne!(a, fingerprint(&GenerateConfig { seed: 1, ..base.clone() }).unwrap());
        assert_ne!(a, fingerprint(&GenerateConfig { spp: 2, ..base }).unwrap());
    }

    #[test]
    fn differing_keys_are_named() {
        let old = json!({"seed": 0, "views": 8, "mode": "crop"});
        let new = json!({"seed": 1, "views": 8, "mode": "full"});
        assert_eq!(differing_keys(&old, &new), "[generate] differs in mode, seed");
        assert!(differing_keys(&old, &old).contains("generator version"));
        assert_eq!(differing_keys(&Value::Null, &new), "its config is not recorded");
    }
}
