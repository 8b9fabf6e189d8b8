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
    /// A setting has a value it cannot take. `id` is the setting's id — the clap argument id of
    /// the door that sets it (`radius`, `gdc_k`, …): the CLI names it by its flag
    /// (`--gdc-k`), the app by its label.
    #[error("{id}: {reason}")]
    Param { id: &'static str, reason: String },
    /// The user stopped a long computation.
    #[error("cancelled")]
    Cancelled,
    /// A failure inside the program, not caused by the input: the network runtime, the training
    /// framework, the rerun SDK, a thread that could not start. CLI exit code 3.
    #[error("internal error in {what}: {reason} (not caused by the input; please report it)")]
    Internal { what: &'static str, reason: String },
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
    pub fn param(id: &'static str, reason: impl Into<String>) -> Self {
        Error::Param {
            id,
            reason: reason.into(),
        }
    }
    pub fn internal(what: &'static str, reason: impl std::fmt::Display) -> Self {
        Error::Internal {
            what,
            reason: reason.to_string(),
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
        !matches!(
            self,
            Error::Write { .. } | Error::Cancelled | Error::Internal { .. }
        )
    }

    /// True for a failure inside the program (CLI exit code 3).
    pub fn is_internal(&self) -> bool {
        matches!(self, Error::Internal { .. })
    }

    /// The message with a [`Error::Param`]'s id shown as `name(id)` gives it (the CLI's flag,
    /// the app's label); every other error as it displays.
    pub fn describe(&self, name: impl Fn(&str) -> String) -> String {
        match self {
            Error::Param { id, reason } => format!("{}: {reason}", name(id)),
            e => e.to_string(),
        }
    }
}

pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Runs `f`, turning a panic (a bug of ours, never the input's) into an internal error of
/// `what`, so that a caller serving many requests (the app's worker, eval's frame threads)
/// reports it and goes on.
pub fn guarded<T>(what: &'static str, f: impl FnOnce() -> Result<T>) -> Result<T> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(f))
        .unwrap_or_else(|p| Err(Error::internal(what, panic_reason(p.as_ref()))))
}

/// What a caught panic says.
pub fn panic_reason(payload: &(dyn std::any::Any + Send)) -> String {
    let why = payload
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "a panic".into());
    format!("panicked: {why}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_panic_becomes_an_internal_error_and_other_errors_pass_through() {
        let e = guarded("a test", || -> Result<()> { panic!("boom {}", 7) }).unwrap_err();
        assert!(e.is_internal() && !e.is_bad_input(), "{e}");
        let t = e.to_string();
        assert!(
            t.contains("a test") && t.contains("boom 7") && t.contains("please report"),
            "{t}"
        );
        let e = guarded("a test", || -> Result<()> { Err(Error::input("x", "bad")) }).unwrap_err();
        assert!(e.is_bad_input(), "{e}");
        assert_eq!(guarded("a test", || Ok(3)).unwrap(), 3);
    }
}
