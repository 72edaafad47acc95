//! The typed errors of the viewer library: reading a recording back
//! ([`ReadError`]) and writing one ([`TraceError`]). Each names the file (or
//! the entity) it is about; the rig adds its own context on top.

use std::path::PathBuf;

/// A recording that cannot be read, or whose signals are not all there.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// The file cannot be opened or read.
    #[error("opening {}: {source}", path.display())]
    Open {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// Not an RRD stream at all (empty, another format, corrupt header).
    #[error("{} is not a readable .rrd file: {reason}", path.display())]
    NotRrd { path: PathBuf, reason: String },
    /// An entity or series of the signal schema is missing or its rows do
    /// not line up ([`crate::rrd::Trace::messages`]).
    #[error("{}: {reason}", path.display())]
    Schema { path: PathBuf, reason: String },
}

impl ReadError {
    /// The file it is about.
    pub fn path(&self) -> &std::path::Path {
        match self {
            ReadError::Open { path, .. }
            | ReadError::NotRrd { path, .. }
            | ReadError::Schema { path, .. } => path,
        }
    }
}

/// A recording that cannot be written.
#[derive(Debug, thiserror::Error)]
pub enum TraceError {
    /// The trace file cannot be created.
    #[error("creating trace file {}: {reason}", path.display())]
    Create { path: PathBuf, reason: String },
    /// The SDK refused a block (or the series names) of an entity.
    #[error("{what} of {entity}: {reason}")]
    Log {
        what: &'static str,
        entity: String,
        reason: String,
    },
    /// Writing what is pending to the file failed.
    #[error("flushing trace file {}: {reason}", path.display())]
    Flush { path: PathBuf, reason: String },
    /// The live viewer's address is not one (`--live`).
    #[error("live viewer: {0}")]
    Live(String),
    /// A writer option is out of range.
    #[error("{0}")]
    Options(&'static str),
}
