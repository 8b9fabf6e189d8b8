//! Rerun recordings written by the CLI, checked with the real `rerun` CLI (`rerun rrd verify`,
//! `rerun rrd print`). `scripts/test.sh` installs it (rerun-sdk 0.36.3 from PyPI) and sets
//! `SUPERDENSE_RERUN`; without it these tests say so and check only what the file system shows.
#![cfg(feature = "rerun")]

use std::path::{Path, PathBuf};
use std::process::Command;

mod common;
use common::{bin, ok as superdense, s};

/// The rerun CLI: `SUPERDENSE_RERUN`, else `rerun` on PATH. Required when
/// `SUPERDENSE_REQUIRE_RERUN=1` (set by scripts/test.sh, so CI cannot skip these checks).
fn rerun_cli() -> Option<PathBuf> {
    let p = std::env::var_os("SUPERDENSE_RERUN")
        .map(PathBuf::from)
        .or_else(|| {
            let ok = Command::new("rerun")
                .arg("--version")
                .output()
                .is_ok_and(|o| o.status.success());
            ok.then(|| PathBuf::from("rerun"))
        });
    if p.is_none() {
        assert!(
            std::env::var_os("SUPERDENSE_REQUIRE_RERUN").is_none(),
            "SUPERDENSE_REQUIRE_RERUN is set but no rerun CLI was found"
        );
        eprintln!("no rerun CLI (run the tests with scripts/test.sh): skipping the rrd checks");
    }
    p
}

/// Verifies `rrd` and returns `rerun rrd print` of it.
fn verify_and_print(rerun: &Path, rrd: &Path) -> String {
    let v = Command::new(rerun)
        .args(["rrd", "verify", s(rrd)])
        .env("RERUN_ANALYTICS", "0")
        .output()
        .expect("rerun rrd verify runs");
    assert!(
        v.status.success(),
        "rerun rrd verify failed: {}",
        String::from_utf8_lossy(&v.stderr)
    );
    let p = Command::new(rerun)
        .args(["rrd", "print", s(rrd)])
        .env("RERUN_ANALYTICS", "0")
        .output()
        .expect("rerun rrd print runs");
    assert!(p.status.success(), "{}", String::from_utf8_lossy(&p.stderr));
    String::from_utf8_lossy(&p.stdout).into_owned() + &String::from_utf8_lossy(&p.stderr)
}

fn assert_entities(listing: &str, entities: &[&str]) {
    for e in entities {
        let needle = format!(" - {e} - ");
        assert!(
            listing.contains(&needle),
            "entity {e} missing from the recording:\n{listing}"
        );
    }
}

/// The sample under S³-GDC: camera, image, GT / base / guided maps and clouds, raw and expanded
/// points, the metrics text and a blueprint.
#[test]
fn sample_recording_has_every_map_and_cloud() {
    let d = tempfile::tempdir().unwrap();
    let rrd = d.path().join("sample.rrd");
    superdense(&[
        "run",
        "--expansion",
        "adhoc",
        "--guidance",
        "gdc",
        "--out",
        s(&d.path().join("run")),
        "--rrd",
        s(&rrd),
    ]);
    let size = std::fs::metadata(&rrd).expect("recording written").len();
    assert!(size > 1_000_000, "{size} bytes");
    // No partial file is left beside it.
    let names: Vec<String> = std::fs::read_dir(d.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(names.iter().all(|n| !n.contains("partial")), "{names:?}");
    let Some(rerun) = rerun_cli() else { return };
    let listing = verify_and_print(&rerun, &rrd);
    assert_entities(
        &listing,
        &[
            "/world",
            "/world/camera",
            "/world/camera/image",
            "/world/sparse",
            "/world/gt",
            "/world/base",
            "/world/gdc/adhoc",
            "/world/expanded/adhoc",
            "/maps/gt",
            "/maps/base",
            "/maps/gdc/adhoc",
            "/maps/confidence/adhoc",
            "/info",
        ],
    );
    assert!(listing.contains("Points3D"), "{listing}");
    assert!(listing.contains("DepthImage"), "{listing}");
    assert!(listing.contains("Pinhole"), "{listing}");
    assert!(
        listing.contains("BlueprintActivationCommand"),
        "no blueprint:\n{listing}"
    );
}

/// The real LiDAR path: the KITTI object frame's projected Velodyne scan and its expansion.
#[test]
fn kitti_lidar_recording() {
    let Some(scene) = common::shared("kitti_object_000000").and_then(|p| p.canonicalize().ok())
    else {
        return;
    };
    let d = tempfile::tempdir().unwrap();
    let rrd = d.path().join("kitti.rrd");
    superdense(&[
        "run",
        s(&scene),
        "--expansion",
        "adhoc",
        "--out",
        s(&d.path().join("run")),
        "--rrd",
        s(&rrd),
    ]);
    let Some(rerun) = rerun_cli() else { return };
    let listing = verify_and_print(&rerun, &rrd);
    assert_entities(
        &listing,
        &[
            "/world/camera",
            "/world/sparse",
            "/world/none/adhoc",
            "/world/expanded/adhoc",
            "/maps/none/adhoc",
        ],
    );
}

/// Without a calibration a recording is refused before any compute, naming the reason, and no
/// file is written.
#[test]
fn recording_needs_a_calibration() {
    let d = tempfile::tempdir().unwrap();
    let assets = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/sample");
    let rrd = d.path().join("x.rrd");
    let o = bin()
        .args([
            "run",
            "--left",
            s(&assets.join("motorcycle_left.png")),
            "--right",
            s(&assets.join("motorcycle_right.png")),
            "--gt",
            s(&assets.join("motorcycle_disp.npz")),
            "--out",
            s(&d.path().join("run")),
            "--rrd",
            s(&rrd),
        ])
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("no calibration"), "{err}");
    assert!(!rrd.exists());
    assert!(!d.path().join("run").exists());
}
