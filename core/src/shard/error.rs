//! The shard format's error type: every variant names the shard file and, where there is one, the member.

use std::path::Path;

use crate::camera::CameraError;

/// Errors of writing and reading shards.
#[derive(Debug, thiserror::Error)]
pub enum ShardError {
    /// An I/O error on a shard or index file.
    #[error("shard {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// Underlying error.
        source: std::io::Error,
    },
    /// The tar ends before a member's header or data does.
    #[error("shard {path}: truncated at member `{member}`: needs bytes up to {needed}, the file has {actual}")]
    Truncated {
        /// The tar file.
        path: String,
        /// The member cut short.
        member: String,
        /// End offset the member needs.
        needed: u64,
        /// The file's size.
        actual: u64,
    },
    /// The tar's size is not the index's `tar_bytes`.
    #[error("shard {path}: size {actual} bytes, but the index says tar_bytes = {expected}")]
    SizeMismatch {
        /// The tar file.
        path: String,
        /// `tar_bytes` of the index.
        expected: u64,
        /// Size on disk.
        actual: u64,
    },
    /// A member that the format requires is absent.
    #[error("shard {path}: missing member `{member}`")]
    MissingMember {
        /// The shard file.
        path: String,
        /// The member's name.
        member: String,
    },
    /// A PNG member could not be decoded.
    #[error("shard {path}: member `{member}`: bad PNG: {source}")]
    Png {
        /// The shard file.
        path: String,
        /// The member's name.
        member: String,
        /// Decoder error.
        source: png::DecodingError,
    },
    /// PNG encoding failed.
    #[error("encoding `{member}`: {source}")]
    PngEncode {
        /// The member kind being encoded.
        member: &'static str,
        /// Encoder error.
        source: png::EncodingError,
    },
    /// A JSON member or the index could not be parsed (serde's message names the field).
    #[error("shard {path}: member `{member}`: bad JSON: {source}")]
    Json {
        /// The shard or index file.
        path: String,
        /// The member's name (the index file's name for the index).
        member: String,
        /// Parser error.
        source: serde_json::Error,
    },
    /// A member's camera JSON holds an impossible camera.
    #[error("shard {path}: {source}")]
    Camera {
        /// The shard file.
        path: String,
        /// Camera validation error (names the member and field).
        source: CameraError,
    },
    /// A member or index field is well-formed but wrong (PNG colour type, image size, offsets, ...).
    #[error("shard {path}: member `{member}`: {reason}")]
    Invalid {
        /// The shard or index file.
        path: String,
        /// The member or index field.
        member: String,
        /// What is wrong.
        reason: String,
    },
    /// A View cannot be encoded (NaN depth, mismatched image sizes, non-binary mask).
    #[error("encoding view: field `{field}`: {reason}")]
    View {
        /// `color`, `depth`, `mask` or `camera`.
        field: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// An object key is not allowed.
    #[error("shard key {key:?}: {reason}")]
    Key {
        /// The key.
        key: String,
        /// Why it is rejected.
        reason: String,
    },
}

impl ShardError {
    /// An I/O error on `path`.
    pub(crate) fn io(path: &Path, source: std::io::Error) -> ShardError {
        ShardError::Io { path: path.display().to_string(), source }
    }

    /// A wrong field or member of `path`.
    pub(crate) fn invalid(path: &Path, member: &str, reason: impl Into<String>) -> ShardError {
        ShardError::Invalid { path: path.display().to_string(), member: member.into(), reason: reason.into() }
    }
}
