//! Atomic file writes: a temporary file next to the target, fsync, rename. A reader never sees a
//! half-written file, and a killed run leaves only `*.tmp` behind.

use std::io::Write;
use std::path::{Path, PathBuf};

/// `path` with `.tmp` appended.
pub fn tmp_path(path: &Path) -> PathBuf {
    let mut name = path.as_os_str().to_owned();
    name.push(".tmp");
    PathBuf::from(name)
}

/// Creates the folder `dir` and its parents, like `std::fs::create_dir_all`, but a file where a
/// folder must be is an error that names that path and says it is a file (not "File exists").
pub fn create_dir_all(dir: &Path) -> std::io::Result<()> {
    if let Some(file) = dir.ancestors().find(|p| p.is_file()) {
        let reason = format!("{} is a file, not a folder", file.display());
        return Err(std::io::Error::new(std::io::ErrorKind::AlreadyExists, reason));
    }
    std::fs::create_dir_all(dir)
}

/// Checks, before any long work, that a file can be written at `path` later: `path` is not a
/// folder, and its folder exists or is created now ([`create_dir_all`]).
pub fn prepare_file(path: &Path) -> std::io::Result<()> {
    if path.is_dir() {
        let reason = format!("{} is a folder, not a file", path.display());
        return Err(std::io::Error::new(std::io::ErrorKind::AlreadyExists, reason));
    }
    path.parent().filter(|p| !p.as_os_str().is_empty()).map_or(Ok(()), create_dir_all)
}

/// Writes `bytes` to `path` atomically (creating the parent folder).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        create_dir_all(parent)?;
    }
    let tmp = tmp_path(path);
    let mut file = std::fs::File::create(&tmp)?;
    file.write_all(bytes)?;
    file.sync_all()?;
    drop(file);
    rename_durably(&tmp, path)
}

/// Renames `from` to `to` and, on Unix, fsyncs the folder so that the rename survives a crash.
pub fn rename_durably(from: &Path, to: &Path) -> std::io::Result<()> {
    std::fs::rename(from, to)?;
    #[cfg(unix)]
    if let Some(dir) = to.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::File::open(dir)?.sync_all()?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn replaces_the_file_and_leaves_no_tmp() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("sub/a.json");
        write_atomic(&path, b"one").unwrap();
        write_atomic(&path, b"two").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"two");
        assert!(!tmp_path(&path).exists());
    }

    #[test]
    fn a_file_where_a_folder_must_be_is_named() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("out");
        std::fs::write(&file, b"x").unwrap();
        for path in [file.clone(), file.join("sub")] {
            let err = create_dir_all(&path).unwrap_err().to_string();
            assert!(err.contains(&file.display().to_string()) && err.contains("is a file"), "{err}");
        }
        let err = prepare_file(&file.join("pose.json")).unwrap_err().to_string();
        assert!(err.contains("is a file"), "{err}");
        let err = prepare_file(dir.path()).unwrap_err().to_string();
        assert!(err.contains("is a folder"), "{err}");
        prepare_file(&dir.path().join("new/pose.json")).unwrap();
        assert!(dir.path().join("new").is_dir() && !dir.path().join("new/pose.json").exists());
        create_dir_all(&dir.path().join("a/b")).unwrap();
        assert!(dir.path().join("a/b").is_dir());
    }
}
