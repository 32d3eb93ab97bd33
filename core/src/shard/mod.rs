//! Shard format (in progress).
