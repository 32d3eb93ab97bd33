//! The shard reader: random access to members through the index offsets (rebuilt from the tar
//! headers when the index file is missing), each read checked against the member's tar header.

use std::collections::HashMap;
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use super::codec::{decode_view, parse_camera};
use super::error::ShardError;
use super::index::{BLOCK, ObjectEntry, ShardIndex, ViewPart, object_member, view_member};
use super::object::ObjectJson;
use crate::camera::CameraJson;
use crate::view::View;

/// An open shard. Reads open the tar afresh, so one reader can serve many threads.
#[derive(Clone, Debug)]
pub struct ShardReader {
    tar: PathBuf,
    index: ShardIndex,
    by_key: HashMap<String, usize>,
    rebuilt: bool,
}

impl ShardReader {
    /// Opens a shard from its tar or its index path. Without an index file next to the tar, the
    /// index is rebuilt from the tar headers. Checks the tar's size against the index.
    pub fn open(path: &Path) -> Result<ShardReader, ShardError> {
        let is_index = path.extension().is_some_and(|e| e == "json");
        let (tar, index, rebuilt) = if is_index {
            let index = ShardIndex::load(path)?;
            (path.with_file_name(&index.tar), index, false)
        } else {
            let index_path = path.with_extension("json");
            let rebuilt = !index_path.exists();
            let index = if rebuilt { ShardIndex::scan(path)? } else { ShardIndex::load(&index_path)? };
            (path.to_path_buf(), index, rebuilt)
        };
        index.check_tar_size(&tar)?;
        let by_key = index.objects.iter().enumerate().map(|(i, o)| (o.key.clone(), i)).collect();
        Ok(ShardReader { tar, index, by_key, rebuilt })
    }

    /// Whether the index file was missing and the index was rebuilt from the tar headers (its
    /// `meta` is then null).
    pub fn index_rebuilt(&self) -> bool {
        self.rebuilt
    }

    /// The tar file.
    pub fn tar_path(&self) -> &Path {
        &self.tar
    }

    /// The index (with the writer's `meta`).
    pub fn index(&self) -> &ShardIndex {
        &self.index
    }

    /// The objects in tar order.
    pub fn objects(&self) -> &[ObjectEntry] {
        &self.index.objects
    }

    /// The object with this key.
    pub fn object(&self, key: &str) -> Result<&ObjectEntry, ShardError> {
        let missing = || ShardError::MissingMember { path: self.tar.display().to_string(), member: object_member(key) };
        self.by_key.get(key).map(|&i| &self.index.objects[i]).ok_or_else(missing)
    }

    /// The bytes of member `name` (e.g. `obj.003.color.png`), read at its index offset; its tar
    /// header must carry the same name and size.
    pub fn read_member(&self, name: &str) -> Result<Vec<u8>, ShardError> {
        let key = name.split_once('.').map_or(name, |(k, _)| k);
        let missing = || ShardError::MissingMember { path: self.tar.display().to_string(), member: name.into() };
        let &[offset, size] = self.object(key).map_err(|_| missing())?.members.get(name).ok_or_else(missing)?;
        let io = |e| ShardError::io(&self.tar, e);
        let mut file = File::open(&self.tar).map_err(io)?;
        file.seek(SeekFrom::Start(offset - BLOCK)).map_err(io)?;
        let mut header = [0u8; BLOCK as usize];
        file.read_exact(&mut header).map_err(io)?;
        self.check_header(&header, name, size)?;
        let mut data = vec![0; size as usize];
        file.read_exact(&mut data).map_err(io)?;
        Ok(data)
    }

    fn check_header(&self, bytes: &[u8; BLOCK as usize], name: &str, size: u64) -> Result<(), ShardError> {
        let header = tar::Header::from_byte_slice(bytes);
        let found_name = header.path().map(|p| p.to_string_lossy().into_owned()).unwrap_or_default();
        let found_size = header.size().unwrap_or(u64::MAX);
        if found_name != name || found_size != size {
            let reason =
                format!("index offset points at member {found_name:?} of {found_size} bytes, not {size} bytes");
            return Err(ShardError::invalid(&self.tar, name, reason));
        }
        Ok(())
    }

    /// The object's `object.json`, checked ([`ObjectJson::check`]; the error names the field).
    pub fn read_object(&self, key: &str) -> Result<ObjectJson, ShardError> {
        let name = object_member(key);
        let bytes = self.read_member(&name)?;
        let object: ObjectJson = serde_json::from_slice(&bytes).map_err(|source| ShardError::Json {
            path: self.tar.display().to_string(),
            member: name.clone(),
            source,
        })?;
        object
            .check()
            .map_err(|(field, reason)| ShardError::invalid(&self.tar, &name, format!("{field}: {reason}")))?;
        Ok(object)
    }

    /// The camera JSON of one view (with `depth_scale`, and `viewport`/`full_frame` in crop mode).
    pub fn read_camera(&self, key: &str, view: usize) -> Result<CameraJson, ShardError> {
        let name = view_member(key, view, ViewPart::Camera);
        parse_camera(&self.tar, &name, &self.read_member(&name)?)
    }

    /// Decodes one view: colour, depth in units (count · depth_scale), mask and camera.
    pub fn read_view(&self, key: &str, view: usize) -> Result<View, ShardError> {
        let names = ViewPart::ALL.map(|p| view_member(key, view, p));
        let mut bytes: [Vec<u8>; 4] = Default::default();
        for (slot, name) in bytes.iter_mut().zip(&names) {
            *slot = self.read_member(name)?;
        }
        decode_view(&self.tar, &names, &bytes)
    }
}
