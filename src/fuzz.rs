//! Fuzz targets: one per parser of user files, declared once in [`TARGETS`].
//!
//! The libFuzzer binary in `fuzz/` runs one of them by name (`scripts/fuzz.sh`), and
//! `tests/fuzz_corpus.rs` replays every committed corpus and regression input through all of
//! them in `cargo test`. A target feeds its bytes to the parser a user's file reaches and checks
//! what comes back: an error must name its file and give a reason, a map must hold
//! width × height values, and nothing may panic (the fuzzer reports a panic as a crash).

use std::path::{Path, PathBuf};

use crate::scene::formats::{self, calib, npy, pfm, png16, velodyne};
use crate::{Error, Map, Result};

/// One fuzz target: its name (the corpus folder `fuzz/corpus/<name>/`), what it covers, and
/// the function the fuzzer calls.
pub struct Target {
    pub name: &'static str,
    pub covers: &'static str,
    pub run: fn(&[u8]),
}

/// Every target. The settings target needs the app (feature `gui`).
pub const TARGETS: &[Target] = &[
    Target {
        name: "pfm",
        covers: "PFM maps (scene::formats::pfm)",
        run: pfm_map,
    },
    Target {
        name: "npy",
        covers: ".npy maps (scene::formats::npy::decode_npy)",
        run: npy_map,
    },
    Target {
        name: "npz",
        covers: ".npz archives, compressed or not (scene::formats::npy::decode_npz)",
        run: npz_map,
    },
    Target {
        name: "png_map",
        covers: "8/16-bit gray PNG maps, KITTI's uint16 (scene::formats::png16)",
        run: png_map,
    },
    Target {
        name: "image",
        covers: "left/right PNG and JPEG images (scene::formats::decode_image)",
        run: image,
    },
    Target {
        name: "calib",
        covers: "Middlebury calib.txt, KITTI object / cam_to_cam calibrations, bare K \
                 (scene::formats::calib)",
        run: calibration,
    },
    Target {
        name: "velodyne",
        covers: "raw Velodyne scans, decoded and projected (scene::formats::velodyne, \
                 signal::lidar)",
        run: velodyne_scan,
    },
    Target {
        name: "onnx",
        covers: "the S³ model contract check (model::onnx::decode, check_contract)",
        run: onnx_contract,
    },
    Target {
        name: "manifest",
        covers: "dataset manifests, CSV and JSON (dataset::manifest); first byte picks the \
                 format",
        run: manifest,
    },
    Target {
        name: "dataset_folder",
        covers: "dataset folder detection and listing, then loading its frames \
                 (dataset::open, scene::load_scene) on a file tree built from the input",
        run: dataset_folder,
    },
    Target {
        name: "eval_json",
        covers: "an evaluation folder's eval.json (evaluate::store::parse_manifest), compared \
                 with itself and another as --resume does",
        run: eval_json,
    },
    Target {
        name: "frame_record",
        covers: "an evaluation's frame records (evaluate::store::parse_record) against a \
                 folder's eval.json, then every summary file rendered from every record that \
                 parses (evaluate::store::render_outputs); 0 bytes separate records",
        run: frame_record,
    },
    Target {
        name: "model_metadata",
        covers: "a contract-2 S³ model's metadata_props (key=value lines over the built-in \
                 points model's), loaded as `--s3-model` loads a file (expand::s3::S3Model) and run \
                 on a tiny scene when accepted",
        run: model_metadata,
    },
    #[cfg(feature = "gui")]
    Target {
        name: "settings",
        covers: "the app's persisted settings (RON, as eframe stores them), sanitised as the \
                 app does on start (app::settings::Settings::sanitized)",
        run: crate::app::settings::fuzz_settings,
    },
];

/// The target called `name`.
pub fn target(name: &str) -> Option<&'static Target> {
    TARGETS.iter().find(|t| t.name == name)
}

/// A decoded map must hold exactly width × height values.
fn check_map(map: &Map) {
    assert_eq!(map.data.len(), map.width * map.height, "map size");
}

/// An error must name the file it is about (when it is about a file) and give a reason.
fn check_error(e: &Error, path: &Path) {
    let text = e.to_string();
    assert!(!text.trim().is_empty(), "empty error message");
    match e {
        Error::Read { path: p, .. } | Error::Format { path: p, .. } => {
            assert!(
                p.starts_with(path) || path.starts_with(p),
                "error names {} for {}",
                p.display(),
                path.display()
            );
        }
        Error::Internal { .. } => panic!("a parser reported an internal error: {text}"),
        _ => {}
    }
}

fn check<T>(r: &Result<T>, path: &Path, ok: impl FnOnce(&T)) {
    match r {
        Ok(v) => ok(v),
        Err(e) => check_error(e, path),
    }
}

fn pfm_map(data: &[u8]) {
    if let Ok(m) = pfm::decode(data) {
        check_map(&m);
    }
}

fn npy_map(data: &[u8]) {
    let path = Path::new("fuzz.npy");
    check(&npy::decode_npy(data, path), path, check_map);
}

fn npz_map(data: &[u8]) {
    let path = Path::new("fuzz.npz");
    check(
        &npy::decode_npz(std::io::Cursor::new(data), path),
        path,
        check_map,
    );
}

fn png_map(data: &[u8]) {
    let path = Path::new("fuzz.png");
    // The first byte picks an explicit scale (KITTI's 256, Middlebury 2001's 8) or the default.
    let (scale, bytes) = match data.split_first() {
        Some((b, rest)) => (
            match b % 3 {
                0 => None,
                1 => Some(256.0),
                _ => Some(8.0),
            },
            rest,
        ),
        None => (None, data),
    };
    check(&png16::decode(bytes, path, scale), path, check_map);
}

fn image(data: &[u8]) {
    let path = Path::new("fuzz.img");
    check(&formats::decode_image(data, path), path, |img| {
        assert!(img.width() > 0 && img.height() > 0);
    });
}

fn calibration(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(c) = calib::parse(text) {
        // Whatever parsed must convert without panicking.
        let _ = c.depth_from_disparity(10.0);
        let _ = c.disparity_from_depth(2.0);
        let _ = c.scaled(0.5);
        if let Some(l) = &c.lidar {
            let _ = l.project([1.0, 0.5, -0.2]);
        }
    }
}

fn velodyne_scan(data: &[u8]) {
    let Ok(points) = velodyne::decode(data) else {
        return;
    };
    // KITTI's object-frame chain shape with round numbers (not KITTI's values).
    let lidar = calib::LidarCalib {
        p2: [
            [700.0, 0.0, 600.0, 45.0],
            [0.0, 700.0, 180.0, 0.0],
            [0.0, 0.0, 1.0, 0.003],
        ],
        r0_rect: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        cam_from_velo: [
            [0.0, -1.0, 0.0, 0.0],
            [0.0, 0.0, -1.0, -0.08],
            [1.0, 0.0, 0.0, -0.27],
        ],
    };
    let hits = crate::signal::lidar::project(&points, &lidar, 64, 20);
    for h in &hits {
        assert!(
            (h.x as usize) < 64 && (h.y as usize) < 20,
            "hit outside the image"
        );
    }
    let _ = crate::signal::lidar::slice_by_elevation(&hits, 4);
}

fn onnx_contract(data: &[u8]) {
    let path = Path::new("fuzz.onnx");
    match crate::model::onnx::decode(path, data) {
        Ok(m) => check(&crate::model::onnx::check_contract(path, &m), path, |_| {}),
        Err(e) => check_error(&e, path),
    }
}

fn manifest(data: &[u8]) {
    let (json, bytes) = match data.split_first() {
        Some((b, rest)) => (b % 2 == 1, rest),
        None => (false, data),
    };
    let path = Path::new(if json { "fuzz/m.json" } else { "fuzz/m.csv" });
    check(
        &crate::dataset::manifest::parse(bytes, path),
        path,
        |frames| {
            for f in frames {
                assert!(!f.id.is_empty(), "a frame without an id");
            }
        },
    );
}

fn eval_json(data: &[u8]) {
    use crate::evaluate::store;
    let path = Path::new("fuzz/eval.json");
    let r = store::parse_manifest(path, data);
    check(&r, path, |m| {
        assert!(
            store::manifest_difference(m, m).is_none(),
            "differs from itself"
        );
        let mut other = m.clone();
        other.shard = match m.shard {
            Some(_) => None,
            None => Some(crate::evaluate::Shard { k: 1, n: 2 }),
        };
        assert!(
            store::manifest_difference(m, &other).is_some(),
            "another shard is the same"
        );
        for d in &m.datasets {
            assert_eq!(
                d.frames,
                d.frame_ids.len(),
                "a count that is not its list's"
            );
            let _ = m.settings_hash(d);
        }
    });
}

/// The folder [`frame_record`] checks records against: dataset `d` of frames 0, 1, 2.
fn fuzz_manifest() -> crate::evaluate::store::Manifest {
    use crate::evaluate::store::{DatasetEntry, Manifest};
    Manifest::new(
        serde_json::json!({"fuzz": 1}),
        vec![DatasetEntry::new(
            "d".into(),
            PathBuf::from("/fuzz/d"),
            "scenes".into(),
            vec!["0".into(), "1".into(), "2".into()],
        )],
        None,
    )
}

fn frame_record(data: &[u8]) {
    use crate::evaluate::{store, summary::Region};
    let m = fuzz_manifest();
    let h = m.holdings();
    let mut results = Vec::new();
    for (i, part) in data.split(|&b| b == 0).take(8).enumerate() {
        // Records parse under their own name, so that a parsed record is judged on its content.
        let key = serde_json::from_slice::<serde_json::Value>(part)
            .ok()
            .and_then(|v| {
                Some(format!(
                    "{}/{}",
                    v.get("dataset")?.as_str()?,
                    v.get("frame")?.as_str()?
                ))
            })
            .unwrap_or_else(|| format!("x/{i}"));
        let path = PathBuf::from("fuzz/frames").join(store::file_name(&key));
        let r = store::parse_record(&path, part, &h);
        check(&r, &path, |r| {
            assert!(store::foreign(&h, &store::file_name(&r.key()), r).is_none());
        });
        // Rendered whether or not it belongs here: whatever a record holds, no panic.
        if let Ok(r) = serde_json::from_slice::<crate::evaluate::FrameResult>(part) {
            results.push(r);
        }
    }
    for region in [Region::All, Region::Edges, Region::Noguide, Region::Matched] {
        let _ = store::render_outputs(&results, region);
    }
}

fn model_metadata(data: &[u8]) {
    use prost::Message;
    let Some(builtin) = crate::expand::s3::builtin_bytes() else {
        return;
    };
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let path = Path::new("fuzz.onnx");
    let Ok(mut proto) = crate::model::onnx::decode(path, builtin) else {
        return;
    };
    // Each `key=value` line sets one entry; `key` alone removes it.
    for line in text.lines() {
        let (key, value) = match line.split_once('=') {
            Some((k, v)) => (k, Some(v)),
            None => (line, None),
        };
        proto.metadata_props.retain(|e| e.key != key);
        if let Some(value) = value {
            proto
                .metadata_props
                .push(tract_onnx::pb::StringStringEntryProto {
                    key: key.into(),
                    value: value.into(),
                });
        }
    }
    let bytes = proto.encode_to_vec();
    let loaded = crate::expand::s3::S3Model::from_bytes(path, "fuzz.onnx".into(), &bytes);
    check(&loaded, path, |model| {
        let Ok(patch) = model.patch(None) else { return };
        if patch > 32 {
            return;
        }
        let image = image::RgbImage::from_fn(12, 9, |x, y| {
            image::Rgb([(x * 20) as u8, (y * 25) as u8, 90])
        });
        let points = vec![
            crate::signal::SparsePoint {
                x: 2,
                y: 3,
                value: 10.0,
            },
            crate::signal::SparsePoint {
                x: 9,
                y: 6,
                value: 30.0,
            },
        ];
        let signal = crate::signal::SparseSignal {
            width: 12,
            height: 9,
            points: points.clone(),
            source: "fuzz".into(),
        };
        let r = model.predict(
            &image,
            &signal,
            &points,
            patch,
            2,
            &crate::control::Control::default(),
        );
        check(&r, path, |c| {
            assert_eq!(
                c.len(),
                points.len() * patch * patch,
                "confidences for every point"
            );
            assert!(
                c.iter().all(|v| (0.0..=1.0).contains(v)),
                "a confidence outside [0, 1]"
            );
        });
    });
}

/// Names of the file tree [`dataset_folder`] builds: what each layout looks for.
const TREE_NAMES: &[&str] = &[
    "im0.png",
    "im1.png",
    "disp0.pfm",
    "disp0GT.pfm",
    "calib.txt",
    "imL.png",
    "imR.png",
    "groundtruth.png",
    "im2.png",
    "im6.png",
    "disp2.png",
    "image_2/000000_10.png",
    "image_3/000000_10.png",
    "disp_occ_0/000000_10.png",
    "calib_cam_to_cam/000000.txt",
    "image/0000000005.png",
    "velodyne_raw/0000000005.png",
    "groundtruth_depth/0000000005.png",
    "intrinsics/0000000005.txt",
    "rgb.txt",
    "depth.txt",
    "rgb/1.png",
    "depth/1.png",
    "image_0.png",
    "depth_0.png",
    "image_2_000046.png",
    "image_3_000046.png",
    "disp_occ_0_000046.png",
    "calib_000046.txt",
    "velodyne_000046.bin",
    "a/im0.png",
    "a/im1.png",
    "a/disp0.pfm",
    "a/calib.txt",
    "b/imL.png",
    "b/imR.png",
    "b/groundtruth.png",
    "m.csv",
];

/// A scratch folder for this process (the fuzzer runs one input at a time).
fn scratch() -> PathBuf {
    std::env::temp_dir().join(format!("superdense-fuzz-{}", std::process::id()))
}

/// The input as a file tree: entries of (name index, length as 2 bytes little-endian, that
/// many bytes of content). Returns the root (`None` when nothing could be written).
pub fn build_tree(data: &[u8], root: &Path) -> Option<()> {
    let _ = std::fs::remove_dir_all(root);
    std::fs::create_dir_all(root).ok()?;
    let mut rest = data;
    while rest.len() >= 3 {
        let name = TREE_NAMES[rest[0] as usize % TREE_NAMES.len()];
        let len = (u16::from_le_bytes([rest[1], rest[2]]) as usize).min(rest.len() - 3);
        let content = &rest[3..3 + len];
        rest = &rest[3 + len..];
        let path = root.join(name);
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).ok()?;
        }
        std::fs::write(&path, content).ok()?;
    }
    Some(())
}

fn dataset_folder(data: &[u8]) {
    let root = scratch();
    if build_tree(data, &root).is_none() {
        return;
    }
    let opened = crate::dataset::open(&root, None, &crate::dataset::Overrides::default());
    if let Ok(ds) = &opened {
        for f in ds.frames.iter().take(3) {
            // A manifest in the tree may name files anywhere: any path may be named.
            let r = crate::scene::load_scene(&f.spec);
            check(&r, Path::new(""), |s| {
                assert!(s.width() > 0 && s.height() > 0, "a scene without pixels");
            });
        }
    }
    check(&opened, &root, |_| {});
    let _ = std::fs::remove_dir_all(&root);
}
