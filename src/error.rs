//! Library errors. Every error that a user can cause names the file (or the
//! option) and the reason.

use std::path::{Path, PathBuf};

/// Errors of the compute core.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A file could not be opened or read.
    #[error("{}: cannot read: {source}", path.display())]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A file was read but its content is not what it should be.
    #[error("{}: {reason}", path.display())]
    Format { path: PathBuf, reason: String },
    /// An input that is not a single file (an option, a combination of files) is unusable.
    #[error("{what}: {reason}")]
    Input { what: String, reason: String },
    /// An output file could not be written.
    #[error("{}: cannot write: {reason}", path.display())]
    Write { path: PathBuf, reason: String },
    /// The user stopped a long computation.
    #[error("cancelled")]
    Cancelled,
}

impl Error {
    pub fn read(path: &Path, source: std::io::Error) -> Self {
        Error::Read {
            path: path.to_path_buf(),
            source,
        }
    }
    pub fn format(path: &Path, reason: impl Into<String>) -> Self {
        Error::Format {
            path: path.to_path_buf(),
            reason: reason.into(),
        }
    }
    pub fn input(what: impl Into<String>, reason: impl Into<String>) -> Self {
        Error::Input {
            what: what.into(),
            reason: reason.into(),
        }
    }
    pub fn write(path: &Path, reason: impl std::fmt::Display) -> Self {
        Error::Write {
            path: path.to_path_buf(),
            reason: reason.to_string(),
        }
    }
    /// True when the error was caused by the user's input (CLI exit code 2).
    pub fn is_bad_input(&self) -> bool {
        !matches!(self, Error::Write { .. } | Error::Cancelled)
    }
}

pub type Result<T, E = Error> = std::result::Result<T, E>;
