//! The shard format (rendering-notes §6, style-anchors pattern 7): WebDataset-compatible ustar tars
//! `shard-NNNNNN.tar`, one sample per object holding all its views, each with an index
//! `shard-NNNNNN.json` of member byte offsets. The spec for readers is docs/shards.md.

mod codec;
mod error;
mod index;
mod reader;
mod writer;

use std::path::{Path, PathBuf};

pub use codec::{EncodedView, MIN_DEPTH_SCALE, depth_scale_for, encode_view};
pub use error::ShardError;
pub use index::{FORMAT, ObjectEntry, ShardIndex, VERSION, ViewPart, object_member, validate_key, view_member};
pub use reader::ShardReader;
pub use writer::{ShardSummary, ShardWriter};

/// `shard-{index:06}.tar`.
pub fn shard_name(index: usize) -> String {
    format!("shard-{index:06}.tar")
}

/// `shard-{index:06}.json`, the index next to the tar.
pub fn index_name(index: usize) -> String {
    format!("shard-{index:06}.json")
}

/// Whether shard `index` in `dir` is complete (a resume check): its index exists and parses, and
/// its tar exists with `tar_bytes` bytes. A leftover `.tmp` never counts.
pub fn is_complete(dir: &Path, index: usize) -> bool {
    let tar = shard_name(index);
    ShardIndex::load(&dir.join(index_name(index)))
        .is_ok_and(|i| i.tar == tar && i.check_tar_size(&dir.join(&tar)).is_ok())
}

/// The `shard-N.tar` files of `dir`, sorted by N (complete or not; see [`is_complete`]).
pub fn list_shards(dir: &Path) -> Result<Vec<PathBuf>, ShardError> {
    let io = |e| ShardError::io(dir, e);
    let mut shards = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(io)? {
        let path = entry.map_err(io)?.path();
        if path.extension().is_some_and(|e| e == "tar")
            && let Some(n) = index::shard_number(&path)
        {
            shards.push((n, path));
        }
    }
    shards.sort();
    Ok(shards.into_iter().map(|(_, p)| p).collect())
}

/// The complete shards of `dir` (see [`is_complete`]), sorted by N: what a reader should open.
pub fn list_complete_shards(dir: &Path) -> Result<Vec<PathBuf>, ShardError> {
    let shards = list_shards(dir)?;
    Ok(shards.into_iter().filter(|p| index::shard_number(p).is_some_and(|n| is_complete(dir, n))).collect())
}

#[cfg(test)]
mod tests;
