//! What the test suites share about the real frames of `../shared/data` (KITTI, NYU), which stay
//! outside the repository by their terms: a test that needs one and does not find it skips, by
//! name, unless `SUPERDENSE_REQUIRE_SHARED` says the frames must be there (`.ci/run`).
//! `scripts/test.sh` counts the skips in one closing line.

use std::io::Write;
use std::path::Path;

/// The file `scripts/test.sh` gives (`SUPERDENSE_SKIP_LOG`): one line per skip, `skipped NAME`
/// or `shortened NAME`.
pub const SKIP_LOG: &str = "SUPERDENSE_SKIP_LOG";

/// A test of `suite` did not find `missing` and stops: with `SUPERDENSE_REQUIRE_SHARED` set it
/// fails (a panic in the test); otherwise the skip is said on stderr and recorded by the test's
/// name (the test harness names each test's thread after it).
pub fn skipped(suite: &str, missing: &Path) {
    record(suite, missing, "skipped");
}

/// A test of `suite` did not find `missing` and goes on without it (as [`skipped`], recorded as
/// shortened).
pub fn shortened(suite: &str, missing: &Path) {
    record(suite, missing, "shortened");
}

fn record(suite: &str, missing: &Path, how: &str) {
    assert!(
        std::env::var_os("SUPERDENSE_REQUIRE_SHARED").is_none(),
        "SUPERDENSE_REQUIRE_SHARED is set but {} is missing",
        missing.display()
    );
    let test = std::thread::current()
        .name()
        .unwrap_or("an unnamed test")
        .to_string();
    eprintln!("{how}: {suite}::{test}: {} not present", missing.display());
    if let Some(log) = std::env::var_os(SKIP_LOG) {
        // Appends of one short line each: whole lines even with tests in parallel.
        if let Ok(mut f) = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(log)
        {
            let _ = writeln!(f, "{how} {suite}::{test}");
        }
    }
}
