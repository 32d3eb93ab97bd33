//! The shard writer: a reproducible POSIX ustar tar (fixed order, mtime 0, uid/gid 0, mode 0644, no
//! owner names) written as `*.tar.tmp` and renamed when finished, then the index, also via a `.tmp`.

use std::collections::{BTreeMap, HashSet};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use super::codec::EncodedView;
use super::error::ShardError;
use super::index::{
    BLOCK, FORMAT, ObjectEntry, ShardIndex, VERSION, ViewPart, object_member, validate_key, view_member,
};
use super::object::ObjectJson;
use super::{index_name, shard_name};
use crate::fsutil::{create_dir_all, rename_durably, tmp_path, write_atomic};

/// What [`ShardWriter::finish`] wrote.
#[derive(Clone, Debug, PartialEq)]
pub struct ShardSummary {
    /// The tar file.
    pub tar: PathBuf,
    /// The index file.
    pub index: PathBuf,
    /// Objects written.
    pub objects: usize,
    /// Views written, all objects together.
    pub views: usize,
    /// Size of the tar in bytes.
    pub tar_bytes: u64,
}

/// Writes one shard. Dropping it unfinished leaves only `shard-N.tar.tmp`, never a complete-looking shard.
pub struct ShardWriter {
    dir: PathBuf,
    shard: usize,
    meta: serde_json::Value,
    fingerprint: Option<String>,
    tmp: PathBuf,
    builder: tar::Builder<BufWriter<File>>,
    position: u64,
    objects: Vec<ObjectEntry>,
    keys: HashSet<String>,
}

impl ShardWriter {
    /// Starts shard `index` in `dir` (created if needed); `meta` goes into the index file.
    pub fn create(dir: &Path, index: usize, meta: serde_json::Value) -> Result<ShardWriter, ShardError> {
        create_dir_all(dir).map_err(|e| ShardError::io(dir, e))?;
        let tmp = tmp_path(&dir.join(shard_name(index)));
        let file = File::create(&tmp).map_err(|e| ShardError::io(&tmp, e))?;
        Ok(ShardWriter {
            dir: dir.to_path_buf(),
            shard: index,
            meta,
            fingerprint: None,
            tmp,
            builder: tar::Builder::new(BufWriter::new(file)),
            position: 0,
            objects: Vec::new(),
            keys: HashSet::new(),
        })
    }

    /// Records `fingerprint` in the index: a name of everything that decides the shard's bytes
    /// (docs/shards.md), which a resuming writer compares with its own.
    pub fn with_fingerprint(self, fingerprint: String) -> ShardWriter {
        ShardWriter { fingerprint: Some(fingerprint), ..self }
    }

    /// Appends one object: `<key>.object.json`, then the four members of each view in order.
    /// The key must pass [`super::validate_key`], be new to this shard and be `object`'s key; `object`
    /// must pass [`ObjectJson::check`].
    pub fn add_object(&mut self, key: &str, object: &ObjectJson, views: &[EncodedView]) -> Result<(), ShardError> {
        validate_key(key, views.len())?;
        if self.keys.contains(key) {
            return Err(ShardError::Key { key: key.into(), reason: "already in this shard".into() });
        }
        let object_name = object_member(key);
        if object.key != key {
            return Err(ShardError::invalid(&self.tmp, &object_name, format!("key: {:?} is not {key:?}", object.key)));
        }
        object
            .check()
            .map_err(|(field, reason)| ShardError::invalid(&self.tmp, &object_name, format!("{field}: {reason}")))?;
        let object_bytes = serde_json::to_vec(object).map_err(|source| ShardError::Json {
            path: self.tmp.display().to_string(),
            member: object_name.clone(),
            source,
        })?;
        let mut members = BTreeMap::new();
        members.insert(object_name.clone(), self.append(&object_name, &object_bytes)?);
        for (v, view) in views.iter().enumerate() {
            for part in ViewPart::ALL {
                let name = view_member(key, v, part);
                let span = self.append(&name, view.bytes(part))?;
                members.insert(name, span);
            }
        }
        self.keys.insert(key.to_string());
        self.objects.push(ObjectEntry { key: key.into(), views: views.len(), members });
        Ok(())
    }

    /// Appends one member with the fixed header; returns [offset of its data, size].
    fn append(&mut self, name: &str, data: &[u8]) -> Result<[u64; 2], ShardError> {
        let io = |e| ShardError::io(&self.tmp, e);
        let size = data.len() as u64;
        let mut header = tar::Header::new_ustar();
        header.set_path(name).map_err(io)?;
        header.set_size(size);
        header.set_mode(0o644);
        header.set_uid(0);
        header.set_gid(0);
        header.set_mtime(0);
        header.set_entry_type(tar::EntryType::Regular);
        header.set_cksum();
        self.builder.append(&header, data).map_err(io)?;
        let offset = self.position + BLOCK;
        self.position = offset + size.div_ceil(BLOCK) * BLOCK;
        Ok([offset, size])
    }

    /// Closes the tar (end-of-archive blocks, fsync, rename), then writes the index atomically.
    /// An index left from an earlier run of this shard is removed before the new tar lands.
    pub fn finish(self) -> Result<ShardSummary, ShardError> {
        let io = |e| ShardError::io(&self.tmp, e);
        let buffered = self.builder.into_inner().map_err(io)?;
        let file = buffered.into_inner().map_err(|e| io(e.into_error()))?;
        file.sync_all().map_err(io)?;
        let tar_bytes = file.metadata().map_err(io)?.len();
        if tar_bytes != self.position + 2 * BLOCK {
            let reason = format!("wrote {tar_bytes} bytes, expected {}", self.position + 2 * BLOCK);
            return Err(ShardError::invalid(&self.tmp, "tar", reason));
        }
        let tar = self.dir.join(shard_name(self.shard));
        let index_path = self.dir.join(index_name(self.shard));
        remove_if_present(&index_path)?;
        rename_durably(&self.tmp, &tar).map_err(|e| ShardError::io(&tar, e))?;
        let summary = ShardSummary {
            tar,
            index: index_path,
            objects: self.objects.len(),
            views: self.objects.iter().map(|o| o.views).sum(),
            tar_bytes,
        };
        let index = ShardIndex {
            format: FORMAT.into(),
            version: VERSION,
            shard: self.shard,
            tar: shard_name(self.shard),
            tar_bytes,
            objects: self.objects,
            meta: self.meta,
            fingerprint: self.fingerprint,
        };
        write_atomically(&summary.index, &index)?;
        Ok(summary)
    }
}

fn remove_if_present(path: &Path) -> Result<(), ShardError> {
    match std::fs::remove_file(path) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(ShardError::io(path, e)),
        _ => Ok(()),
    }
}

/// Serialises `index` and writes it to `path` atomically.
fn write_atomically(path: &Path, index: &ShardIndex) -> Result<(), ShardError> {
    let mut bytes = serde_json::to_vec(index).map_err(|source| ShardError::Json {
        path: path.display().to_string(),
        member: "index".into(),
        source,
    })?;
    bytes.push(b'\n');
    write_atomic(path, &bytes).map_err(|e| ShardError::io(path, e))
}
