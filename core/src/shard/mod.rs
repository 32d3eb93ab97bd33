//! The shard format (specified in docs/shards.md): WebDataset-compatible ustar tars
//! `shard-NNNNNN.tar`, one sample per object holding all its views, each with an index
//! `shard-NNNNNN.json` of member byte offsets. The spec for readers is docs/shards.md.

mod codec;
mod error;
mod folder;
mod index;
mod object;
mod reader;
mod writer;

use std::path::Path;

pub use codec::{EncodedView, MIN_DEPTH_SCALE, depth_scale_for, encode_view};
pub use error::ShardError;
pub use folder::{ShardFolder, SkippedShard};
pub use index::{FORMAT, ObjectEntry, ShardIndex, VERSION, ViewPart, object_member, validate_key, view_member};
pub use object::{Light, MaterialKind, MaterialRecord, Normalization, ObjectJson, ViewRecord};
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

#[cfg(test)]
mod tests;
