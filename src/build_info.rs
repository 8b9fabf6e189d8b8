//! What a result was made with: the version, the git commit of the build and the built-in S³
//! model, as `superdense --version` prints them and `metrics.json` / `eval.json` record them.

use serde::{Deserialize, Serialize};

/// The build of this binary.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BuildInfo {
    pub version: String,
    /// `git rev-parse --short=12 HEAD` at build time ("unknown" outside a checkout).
    pub commit: String,
    /// The built-in S³ model: its file and the FNV-1a 64 hash of its bytes.
    pub model: String,
}

impl BuildInfo {
    pub fn current() -> BuildInfo {
        BuildInfo {
            version: env!("CARGO_PKG_VERSION").into(),
            commit: env!("SUPERDENSE_COMMIT").into(),
            model: match crate::expand::s3::builtin_bytes() {
                Some(b) => format!(
                    "{} fnv1a64:{:016x}",
                    crate::expand::s3::BUILTIN_NAME,
                    crate::io::fnv1a64(b)
                ),
                None => "none".into(),
            },
        }
    }

    /// One line: `0.1.0 (commit 1a2b3c4d5e6f, model built-in … fnv1a64:…)`.
    pub fn line(&self) -> String {
        format!(
            "{} (commit {}, model {})",
            self.version, self.commit, self.model
        )
    }
}
