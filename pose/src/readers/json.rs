//! JSON files read as trees, so that every field error names the file and the field's path.

use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;
use serde_json::Value;

use super::ReaderError;

/// A JSON file held as a tree; field reads name the file and the field's path in errors.
pub(crate) struct JsonFile {
    pub(crate) path: PathBuf,
    pub(crate) root: Value,
}

impl JsonFile {
    /// Reads and parses `path`.
    pub(crate) fn read(path: &Path) -> Result<JsonFile, ReaderError> {
        let text = std::fs::read_to_string(path).map_err(|e| ReaderError::io(path, e))?;
        let root = serde_json::from_str(&text)
            .map_err(|source| ReaderError::Json { path: path.display().to_string(), source })?;
        Ok(JsonFile { path: path.to_path_buf(), root })
    }

    /// Field `name` of `value`, which sits at path `at` in the file ("" for the root).
    pub(crate) fn field<T: DeserializeOwned>(&self, value: &Value, at: &str, name: &str) -> Result<T, ReaderError> {
        self.optional(value, at, name)?.ok_or_else(|| ReaderError::field(&self.path, join(at, name), "missing"))
    }

    /// Like [`JsonFile::field`], but `None` when the field is absent or null.
    pub(crate) fn optional<T: DeserializeOwned>(
        &self,
        value: &Value,
        at: &str,
        name: &str,
    ) -> Result<Option<T>, ReaderError> {
        match value.get(name) {
            None | Some(Value::Null) => Ok(None),
            Some(v) => {
                T::deserialize(v).map(Some).map_err(|e| ReaderError::field(&self.path, join(at, name), e.to_string()))
            }
        }
    }

    /// The root object's entries keyed by decimal ids (BOP's `"1"`, `"42"`), sorted by id.
    pub(crate) fn numbered(&self) -> Result<Vec<(u32, &str, &Value)>, ReaderError> {
        let map = self.root.as_object().ok_or_else(|| ReaderError::field(&self.path, "", "expected an object"))?;
        let mut entries = Vec::with_capacity(map.len());
        for (key, value) in map {
            let id = key.parse().map_err(|_| ReaderError::field(&self.path, key, "key is not a decimal id"))?;
            entries.push((id, key.as_str(), value));
        }
        entries.sort_by_key(|e| e.0);
        Ok(entries)
    }
}

fn join(at: &str, name: &str) -> String {
    if at.is_empty() { name.into() } else { format!("{at}.{name}") }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn json_fields_name_their_path() {
        let file = JsonFile { path: "f.json".into(), root: serde_json::json!({"2": {"a": [1, 2]}, "10": {"a": "x"}}) };
        let entries = file.numbered().unwrap();
        assert_eq!(entries.iter().map(|e| e.0).collect::<Vec<_>>(), vec![2, 10]);
        let a: [f64; 2] = file.field(entries[0].2, "2", "a").unwrap();
        assert_eq!(a, [1.0, 2.0]);
        let wrong = file.field::<[f64; 2]>(entries[1].2, "10", "a").unwrap_err().to_string();
        assert!(wrong.contains("f.json") && wrong.contains("`10.a`"), "{wrong}");
        let missing = file.field::<f64>(entries[0].2, "2", "b").unwrap_err().to_string();
        assert!(missing.contains("`2.b`: missing"), "{missing}");
    }
}
