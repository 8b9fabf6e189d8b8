//! Helpers shared by the integration tests that drive the `superdense` binary.
#![allow(dead_code)]

use std::path::Path;
use std::process::{Command, Output};

pub fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_superdense"))
}

pub fn run(args: &[&str]) -> Output {
    bin()
        .args(args)
        .output()
        .expect("the superdense binary runs")
}

/// Runs `superdense args`, which must succeed.
pub fn ok(args: &[&str]) -> Output {
    let o = run(args);
    assert!(
        o.status.success(),
        "superdense {args:?} failed: {}\n{}",
        String::from_utf8_lossy(&o.stderr),
        String::from_utf8_lossy(&o.stdout)
    );
    o
}

pub fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Where the shared real data is: `SUPERDENSE_SHARED_DATA` (scripts/test.sh sets it, also for
/// a clone elsewhere on the machine), else `../shared/data` beside the clone.
pub fn shared_root() -> std::path::PathBuf {
    match std::env::var_os("SUPERDENSE_SHARED_DATA") {
        Some(p) => p.into(),
        None => Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data"),
    }
}

/// A real frame of `../shared/data` (KITTI, NYU: their terms keep them outside the repository).
/// `None` when absent, unless `SUPERDENSE_REQUIRE_SHARED` is set (.ci/run sets it, so that CI
/// cannot pass by skipping them): then a missing folder fails the test. A skip is recorded by
/// the test's name for scripts/test.sh's closing count ([`superdense::testing::skipped`]).
pub fn shared(rel: &str) -> Option<std::path::PathBuf> {
    let p = shared_root().join(rel);
    if p.exists() {
        return Some(p);
    }
    superdense::testing::skipped(env!("CARGO_CRATE_NAME"), &p);
    None
}

/// [`shared`] for a test that goes on without the frame (recorded as shortened, not skipped).
pub fn shared_if_here(rel: &str) -> Option<std::path::PathBuf> {
    let p = shared_root().join(rel);
    if p.exists() {
        return Some(p);
    }
    superdense::testing::shortened(env!("CARGO_CRATE_NAME"), &p);
    None
}
