//! Writing a run's small result files (summary.json, viewer.json,
//! status-<process>.json, connect.json) so that a failure names the file and
//! leaves nothing half-written behind.
//!
//! Each file is written to `<name>.tmp` and renamed into place, so a reader
//! never sees half a file. When the write fails (a full disk: ENOSPC), the
//! temporary file is removed again and the error says which file it was:
//! what was already written (the trace, earlier files) stays as it was.

use std::io::Write as _;
use std::path::{Path, PathBuf};

/// A file of the run that could not be written.
#[derive(Debug, thiserror::Error)]
#[error("{}: cannot {op}: {io}", path.display())]
pub struct FileError {
    /// The file that was to be written (not its temporary name).
    pub path: PathBuf,
    /// What failed: "create", "write", "rename into place", ...
    pub op: &'static str,
    /// The OS error.
    pub io: std::io::Error,
}

impl FileError {
    pub fn new(path: &Path, op: &'static str, io: std::io::Error) -> Self {
        FileError {
            path: path.to_path_buf(),
            op,
            io,
        }
    }

    /// Whether the disk (or quota) was full.
    pub fn is_disk_full(&self) -> bool {
        matches!(
            self.io.kind(),
            std::io::ErrorKind::StorageFull | std::io::ErrorKind::QuotaExceeded
        )
    }
}

/// The temporary name `write_atomic` uses for `path`: `<path>.tmp`.
pub fn temp_path(path: &Path) -> PathBuf {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    PathBuf::from(tmp)
}

/// Writes `contents` to `path` atomically (temporary file, then rename).
/// On failure the temporary file is removed and the error names `path`.
pub fn write_atomic(path: &Path, contents: &[u8]) -> Result<(), FileError> {
    let tmp = temp_path(path);
    let written = std::fs::File::create(&tmp)
        .map_err(|e| ("create", e))
        .and_then(|mut f| {
            f.write_all(contents)
                .and_then(|()| f.flush())
                .map_err(|e| ("write", e))
        })
        .and_then(|()| std::fs::rename(&tmp, path).map_err(|e| ("rename into place", e)));
    written.map_err(|(op, io)| {
        // Best effort: a leftover would only be an empty or partial copy.
        let _ = std::fs::remove_file(&tmp);
        FileError::new(path, op, io)
    })
}

/// A file of the run that could not be read back.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    #[error("{}: cannot read: {io}", path.display())]
    Io { path: PathBuf, io: std::io::Error },
    #[error("{}: not valid: {reason}", path.display())]
    Parse { path: PathBuf, reason: String },
}

impl ReadError {
    pub fn io(path: &Path, io: std::io::Error) -> Self {
        ReadError::Io {
            path: path.to_path_buf(),
            io,
        }
    }
    pub fn parse(path: &Path, reason: impl std::fmt::Display) -> Self {
        ReadError::Parse {
            path: path.to_path_buf(),
            reason: reason.to_string(),
        }
    }
}

/// A JSON file of the run read back through the type that wrote it:
/// `None` when there is none, an error naming the file when unreadable.
pub fn read_json_if_present<T: serde::de::DeserializeOwned>(
    path: &Path,
) -> Result<Option<T>, ReadError> {
    match std::fs::read_to_string(path) {
        Ok(text) => serde_json::from_str(&text)
            .map(Some)
            .map_err(|e| ReadError::parse(path, e)),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(ReadError::io(path, e)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_and_replaces_without_a_temporary_left() {
        let dir = std::env::temp_dir().join(format!("hil-bus-files-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("summary.json");
        write_atomic(&path, b"{}\n").unwrap();
        write_atomic(&path, b"{\"a\": 1}\n").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"{\"a\": 1}\n");
        assert!(!temp_path(&path).exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_failed_write_names_the_file() {
        let path = Path::new("/proc/no-such-dir/summary.json");
        let e = write_atomic(path, b"{}").unwrap_err();
        assert_eq!(e.path, path);
        assert_eq!(e.op, "create");
        let text = e.to_string();
        assert!(
            text.starts_with("/proc/no-such-dir/summary.json: cannot create: "),
            "{text}"
        );
    }

    /// /dev/full fails every write with ENOSPC: the error says so, and
    /// names the file (the rename never happens).
    #[test]
    fn a_full_disk_is_reported_as_such() {
        let dir = std::env::temp_dir().join(format!("hil-bus-full-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("viewer.json");
        // The temporary name is a symlink to /dev/full: create succeeds,
        // write fails like on a full file system.
        std::os::unix::fs::symlink("/dev/full", temp_path(&path)).unwrap();
        let e = write_atomic(&path, b"{}").unwrap_err();
        assert!(e.is_disk_full(), "{e}");
        assert_eq!(e.op, "write");
        assert!(e.to_string().contains("viewer.json: cannot write"), "{e}");
        assert!(!path.exists());
        assert!(
            !temp_path(&path).exists(),
            "the temporary name is removed again"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
