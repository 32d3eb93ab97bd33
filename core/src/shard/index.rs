//! Member names, key rules and the index file `shard-NNNNNN.json` (byte offsets of every member's
//! data in the tar), plus the rebuild of an index from the tar headers when the file is missing.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufReader;
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::error::ShardError;

/// The index's `format` field.
pub const FORMAT: &str = "latentfusion-shard";
/// The index's `version` field.
pub const VERSION: u32 = 1;
/// Tar block size: headers and padded member data are multiples of it.
pub const BLOCK: u64 = 512;
/// Longest member name a ustar header holds without a '/' to split at.
const MAX_NAME: usize = 100;

/// The members of one view, in tar order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ViewPart {
    /// `camera.json`: the CameraJson with `depth_scale`.
    Camera = 0,
    /// `color.png`: 8-bit sRGB RGB.
    Color = 1,
    /// `depth.png`: 16-bit grayscale, z = count · depth_scale.
    Depth = 2,
    /// `mask.png`: 8-bit gray, 0 or 255.
    Mask = 3,
}

impl ViewPart {
    /// All parts in tar order.
    pub const ALL: [ViewPart; 4] = [ViewPart::Camera, ViewPart::Color, ViewPart::Depth, ViewPart::Mask];

    /// The member name's extension after `<key>.<view>.`.
    pub fn extension(self) -> &'static str {
        match self {
            ViewPart::Camera => "camera.json",
            ViewPart::Color => "color.png",
            ViewPart::Depth => "depth.png",
            ViewPart::Mask => "mask.png",
        }
    }
}

/// `<key>.object.json`.
pub fn object_member(key: &str) -> String {
    format!("{key}.object.json")
}

/// `<key>.<view:03>.<part extension>`.
pub fn view_member(key: &str, view: usize, part: ViewPart) -> String {
    format!("{key}.{view:03}.{}", part.extension())
}

/// Checks an object key for an object with `views` views: non-empty, no '.', '/', '\\' or control
/// characters (webdataset splits sample keys at the first '.'), and every member name fits a ustar header.
pub fn validate_key(key: &str, views: usize) -> Result<(), ShardError> {
    let reject = |reason: &str| Err(ShardError::Key { key: key.into(), reason: reason.into() });
    if key.is_empty() {
        return reject("empty key");
    }
    if let Some(c) = key.chars().find(|c| matches!(c, '.' | '/' | '\\') || c.is_control()) {
        return reject(&format!("contains {c:?}; keys may not contain '.', '/', '\\' or control characters"));
    }
    if views == 0 {
        return reject("an object needs at least one view");
    }
    if view_member(key, views - 1, ViewPart::Camera).len() > MAX_NAME {
        return reject(&format!("member names longer than {MAX_NAME} bytes do not fit a ustar header"));
    }
    Ok(())
}

/// One object (one webdataset sample) of a shard.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectEntry {
    /// The sample key.
    pub key: String,
    /// Number of views V (members for views 000..V-1).
    pub views: usize,
    /// Member name -> [byte offset of its data in the tar, size in bytes].
    pub members: BTreeMap<String, [u64; 2]>,
}

impl ObjectEntry {
    /// Checks that the object.json and all four members of each view are listed, 512-aligned and
    /// inside a tar of `tar_bytes` bytes.
    fn check(&self, shard: &Path, tar_bytes: u64) -> Result<(), ShardError> {
        let required = (0..self.views).flat_map(|v| ViewPart::ALL.map(|p| view_member(&self.key, v, p)));
        for name in std::iter::once(object_member(&self.key)).chain(required) {
            if !self.members.contains_key(&name) {
                return Err(ShardError::MissingMember { path: shard.display().to_string(), member: name });
            }
        }
        for (name, &[offset, size]) in &self.members {
            if offset < BLOCK || offset % BLOCK != 0 {
                return Err(ShardError::invalid(shard, name, format!("offset {offset} is not a data block offset")));
            }
            let needed = offset.saturating_add(size);
            if needed > tar_bytes {
                let (path, member) = (shard.display().to_string(), name.clone());
                return Err(ShardError::Truncated { path, member, needed, actual: tar_bytes });
            }
        }
        Ok(())
    }
}

/// The index file next to a shard.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShardIndex {
    /// Always [`FORMAT`].
    pub format: String,
    /// Always [`VERSION`].
    pub version: u32,
    /// The shard number.
    pub shard: usize,
    /// The tar's file name (same directory).
    pub tar: String,
    /// The tar's size in bytes.
    pub tar_bytes: u64,
    /// The objects in tar order.
    pub objects: Vec<ObjectEntry>,
    /// Caller-supplied metadata (seed, config, generator version); null when rebuilt from the tar.
    pub meta: serde_json::Value,
    /// What decides the shard's bytes, as the writer names it (docs/shards.md); `None` when rebuilt
    /// from the tar or written before the field existed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fingerprint: Option<String>,
}

impl ShardIndex {
    /// Reads and checks an index file.
    pub fn load(path: &Path) -> Result<ShardIndex, ShardError> {
        let bytes = std::fs::read(path).map_err(|e| ShardError::io(path, e))?;
        let file_name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        let index: ShardIndex = serde_json::from_slice(&bytes).map_err(|source| ShardError::Json {
            path: path.display().to_string(),
            member: file_name,
            source,
        })?;
        index.check(path)?;
        Ok(index)
    }

    fn check(&self, path: &Path) -> Result<(), ShardError> {
        if self.format != FORMAT || self.version != VERSION {
            let reason =
                format!("format {:?} version {}, expected {FORMAT:?} version {VERSION}", self.format, self.version);
            return Err(ShardError::invalid(path, "format", reason));
        }
        if self.tar.is_empty() || self.tar.contains(['/', '\\']) {
            return Err(ShardError::invalid(path, "tar", format!("{:?} is not a file name", self.tar)));
        }
        self.objects.iter().try_for_each(|o| o.check(path, self.tar_bytes))
    }

    /// Checks that the tar at `tar_path` has `tar_bytes` bytes.
    pub fn check_tar_size(&self, tar_path: &Path) -> Result<(), ShardError> {
        let actual = std::fs::metadata(tar_path).map_err(|e| ShardError::io(tar_path, e))?.len();
        if actual != self.tar_bytes {
            return Err(ShardError::SizeMismatch {
                path: tar_path.display().to_string(),
                expected: self.tar_bytes,
                actual,
            });
        }
        Ok(())
    }

    /// Rebuilds the index of a tar from its headers (`meta` is null; `shard` is parsed from the file
    /// name, 0 if it is not `shard-N.tar`). Members of one key must be contiguous, as webdataset needs.
    pub fn scan(tar_path: &Path) -> Result<ShardIndex, ShardError> {
        let io = |e| ShardError::io(tar_path, e);
        let file = File::open(tar_path).map_err(io)?;
        let tar_bytes = file.metadata().map_err(io)?.len();
        let mut archive = tar::Archive::new(BufReader::new(file));
        let mut objects: Vec<ObjectEntry> = Vec::new();
        let mut end = 0;
        for entry in archive.entries_with_seek().map_err(io)? {
            let entry = entry.map_err(io)?;
            let name = entry.path().map_err(io)?.to_string_lossy().into_owned();
            if !entry.header().entry_type().is_file() {
                return Err(ShardError::invalid(tar_path, &name, "not a regular file"));
            }
            let (offset, size) = (entry.raw_file_position(), entry.size());
            let needed = offset.saturating_add(size);
            if needed > tar_bytes {
                let path = tar_path.display().to_string();
                return Err(ShardError::Truncated { path, member: name, needed, actual: tar_bytes });
            }
            add_member(&mut objects, tar_path, name, [offset, size])?;
            end = offset + size.div_ceil(BLOCK) * BLOCK;
        }
        if tar_bytes < end + 2 * BLOCK {
            let (path, member) = (tar_path.display().to_string(), "end-of-archive blocks".to_string());
            return Err(ShardError::Truncated { path, member, needed: end + 2 * BLOCK, actual: tar_bytes });
        }
        let index = ShardIndex {
            format: FORMAT.into(),
            version: VERSION,
            shard: shard_number(tar_path).unwrap_or(0),
            tar: tar_path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default(),
            tar_bytes,
            objects,
            meta: serde_json::Value::Null,
            fingerprint: None,
        };
        index.check(tar_path)?;
        Ok(index)
    }
}

/// Adds a scanned member to the last object or starts a new one.
fn add_member(objects: &mut Vec<ObjectEntry>, tar: &Path, name: String, span: [u64; 2]) -> Result<(), ShardError> {
    let (key, ext) = name.split_once('.').ok_or_else(|| ShardError::invalid(tar, &name, "no '.' in the name"))?;
    if objects.last().is_none_or(|o| o.key != key) {
        if objects.iter().any(|o| o.key == key) {
            return Err(ShardError::invalid(tar, &name, "members of this key are not contiguous"));
        }
        objects.push(ObjectEntry { key: key.into(), views: 0, members: BTreeMap::new() });
    }
    let object = objects.last_mut().ok_or_else(|| ShardError::invalid(tar, &name, "no object"))?;
    if let Some(view) = ext.strip_suffix(".camera.json").and_then(|v| v.parse::<usize>().ok()) {
        object.views = object.views.max(view + 1);
    }
    if object.members.insert(name.clone(), span).is_some() {
        return Err(ShardError::invalid(tar, &name, "repeated member"));
    }
    Ok(())
}

/// N of a `shard-N.tar` or `shard-N.json` path.
pub(crate) fn shard_number(path: &Path) -> Option<usize> {
    path.file_stem()?.to_str()?.strip_prefix("shard-")?.parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_with_dots_slashes_or_no_views_are_rejected() {
        assert!(validate_key("obj_0001-a", 32).is_ok());
        for bad in ["a.b", "a/b", "", "a\\b", "a\nb"] {
            let err = validate_key(bad, 1).unwrap_err();
            assert!(matches!(err, ShardError::Key { .. }), "{bad:?}: {err}");
        }
        assert!(validate_key("k", 0).is_err());
        let long = "x".repeat(84);
        assert!(validate_key(&long, 1000).is_ok(), "84 + len(\".999.camera.json\") = 100 fits");
        assert!(validate_key(&long, 1001).is_err(), "view 1000 makes a 101-byte name");
    }

    #[test]
    fn member_names_follow_the_spec() {
        assert_eq!(object_member("k"), "k.object.json");
        assert_eq!(view_member("k", 7, ViewPart::Depth), "k.007.depth.png");
        assert_eq!(view_member("k", 1234, ViewPart::Camera), "k.1234.camera.json");
        assert_eq!(shard_number(Path::new("/d/shard-000012.tar")), Some(12));
        assert_eq!(shard_number(Path::new("/d/other.tar")), None);
    }

    #[test]
    fn index_check_reports_missing_and_out_of_range_members() {
        let mut members = BTreeMap::new();
        members.insert(object_member("k"), [512, 10]);
        let entry = ObjectEntry { key: "k".into(), views: 1, members };
        let err = entry.check(Path::new("s.json"), 4096).unwrap_err().to_string();
        assert!(err.contains("s.json") && err.contains("k.000.camera.json"), "{err}");
        let mut full = entry.clone();
        for p in ViewPart::ALL {
            full.members.insert(view_member("k", 0, p), [1024, 10]);
        }
        assert!(full.check(Path::new("s.json"), 4096).is_ok());
        assert!(matches!(full.check(Path::new("s.json"), 1000), Err(ShardError::Truncated { .. })));
    }

    #[test]
    fn a_member_size_of_u64_max_is_truncated_not_an_overflow() {
        // offset + size overflowed (a panic in debug builds) in an index; a tar header's is an
        // error too (the tar crate's own, before the scan's check).
        let mut members = BTreeMap::new();
        members.insert(object_member("k"), [512, u64::MAX]);
        let entry = ObjectEntry { key: "k".into(), views: 0, members };
        let err = entry.check(Path::new("s.json"), 4096).unwrap_err();
        assert!(matches!(err, ShardError::Truncated { needed: u64::MAX, .. }), "{err}");
        let mut header = tar::Header::new_gnu();
        header.set_path("k.object.json").unwrap();
        header.set_size(u64::MAX);
        header.set_cksum();
        let dir = tempfile::tempdir().unwrap();
        let tar = dir.path().join("shard-000000.tar");
        std::fs::write(&tar, [header.as_bytes().as_slice(), &[0; 1536]].concat()).unwrap();
        let err = ShardIndex::scan(&tar).unwrap_err().to_string();
        assert!(err.contains("shard-000000.tar"), "{err}");
    }
}
