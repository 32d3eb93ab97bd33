//! Opening every shard of a folder for reading: a tar without its index is read through an index
//! rebuilt from its headers (docs/shards.md, "The index file"); a shard that cannot be read (truncated,
//! a bad index, an index without its tar) is skipped and reported with the reason, never dropped silently.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Serialize;

use super::error::ShardError;
use super::index::shard_number;
use super::reader::ShardReader;

/// A shard of a folder that could not be read, and why.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct SkippedShard {
    /// The tar (or, for an index without its tar, the index).
    pub path: PathBuf,
    /// The error that made it unreadable.
    pub reason: String,
}

/// The shards of a folder: the readable ones, sorted by N, and the skipped ones.
#[derive(Clone, Debug)]
pub struct ShardFolder {
    /// Readers of the readable shards (some may have an index rebuilt from the tar, see
    /// [`ShardReader::index_rebuilt`]).
    pub readers: Vec<ShardReader>,
    /// The shards that could not be read.
    pub skipped: Vec<SkippedShard>,
}

impl ShardFolder {
    /// Opens every `shard-N.tar` of `dir` (and notes every `shard-N.json` without its tar). Only a
    /// folder that cannot be listed is an error.
    pub fn open(dir: &Path) -> Result<ShardFolder, ShardError> {
        let mut folder = ShardFolder { readers: Vec::new(), skipped: Vec::new() };
        for files in shard_files(dir)?.into_values() {
            match files {
                ShardFiles { tar: Some(tar), .. } => match ShardReader::open(&tar) {
                    Ok(reader) => folder.readers.push(reader),
                    Err(e) => folder.skipped.push(SkippedShard { path: tar, reason: e.to_string() }),
                },
                ShardFiles { tar: None, index: Some(index) } => {
                    let reason = format!("shard {}: an index without its tar", index.display());
                    folder.skipped.push(SkippedShard { path: index, reason });
                }
                ShardFiles { tar: None, index: None } => {}
            }
        }
        Ok(folder)
    }
}

/// The files of shard N in a folder.
#[derive(Default)]
struct ShardFiles {
    tar: Option<PathBuf>,
    index: Option<PathBuf>,
}

/// The `shard-N.tar` and `shard-N.json` files of `dir` by N.
fn shard_files(dir: &Path) -> Result<BTreeMap<usize, ShardFiles>, ShardError> {
    let io = |e| ShardError::io(dir, e);
    let mut shards: BTreeMap<usize, ShardFiles> = BTreeMap::new();
    for entry in std::fs::read_dir(dir).map_err(io)? {
        let path = entry.map_err(io)?.path();
        let Some(n) = shard_number(&path) else { continue };
        match path.extension().and_then(|e| e.to_str()) {
            Some("tar") => shards.entry(n).or_default().tar = Some(path),
            Some("json") => shards.entry(n).or_default().index = Some(path),
            _ => {}
        }
    }
    Ok(shards)
}
