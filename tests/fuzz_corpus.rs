//! The fuzz targets (superdense::fuzz) on their committed inputs: every seed of
//! fuzz/corpus/<target>/ and every input a fuzzer run found and that was fixed,
//! fuzz/regressions/<target>/. `scripts/fuzz.sh` runs the same targets under libFuzzer.

use std::path::{Path, PathBuf};

use superdense::fuzz::TARGETS;

fn fuzz_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz")
}

fn files(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .map(|r| r.filter_map(|e| e.ok().map(|e| e.path())).collect())
        .unwrap_or_default();
    v.retain(|p| p.is_file());
    v.sort();
    v
}

/// Every target has seeds and every corpus folder is a target.
#[test]
fn every_target_has_a_seed_corpus_and_every_corpus_a_target() {
    for t in TARGETS {
        let seeds = files(&fuzz_dir().join("corpus").join(t.name));
        assert!(!seeds.is_empty(), "no seeds for fuzz target {}", t.name);
    }
    for d in std::fs::read_dir(fuzz_dir().join("corpus")).unwrap() {
        let name = d.unwrap().file_name().to_string_lossy().into_owned();
        assert!(
            TARGETS.iter().any(|t| t.name == name),
            "fuzz/corpus/{name} is not a target of superdense::fuzz::TARGETS"
        );
    }
}

/// The seeds and the regression inputs run through their targets without a panic.
#[test]
fn the_committed_fuzz_inputs_pass_their_targets() {
    let mut n = 0;
    for t in TARGETS {
        for sub in ["corpus", "regressions"] {
            for f in files(&fuzz_dir().join(sub).join(t.name)) {
                let bytes = std::fs::read(&f).unwrap();
                let r = std::panic::catch_unwind(|| (t.run)(&bytes));
                assert!(
                    r.is_ok(),
                    "fuzz target {} panicked on {}",
                    t.name,
                    f.display()
                );
                n += 1;
            }
        }
    }
    assert!(n >= TARGETS.len());
}

/// The seeds are inputs that parse (a seed that fails at once teaches the fuzzer little):
/// the real sample's crops in every map format decode to the same values.
#[test]
fn the_map_seeds_decode_to_the_same_crop() {
    use superdense::scene::formats::{npy, pfm, png16};
    let c = fuzz_dir().join("corpus");
    let a = pfm::decode(&std::fs::read(c.join("pfm/crop_le.pfm")).unwrap()).unwrap();
    let p = Path::new("x");
    let b = npy::decode_npy(&std::fs::read(c.join("npy/crop_f4.npy")).unwrap(), p).unwrap();
    let z = npy::decode_npz(std::fs::File::open(c.join("npz/crop.npz")).unwrap(), p).unwrap();
    let png = std::fs::read(c.join("png_map/kitti16.png")).unwrap();
    let k = png16::decode(&png[1..], p, None).unwrap();
    assert_eq!((a.width, a.height), (32, 24));
    let same = |m: &superdense::Map, n: &superdense::Map| {
        (m.width, m.height) == (n.width, n.height)
            && m.data
                .iter()
                .zip(&n.data)
                .all(|(x, y)| x == y || (x.is_nan() && y.is_nan()))
    };
    assert!(same(&a, &b) && same(&a, &z));
    for (x, y) in a.data.iter().zip(&k.data) {
        assert!(
            (x - y).abs() <= 0.5 / 256.0 + 1e-6 || (x.is_nan() && y.is_nan()),
            "{x} {y}"
        );
    }
}

/// fuzz/seeds.py writes the file-tree seeds with the names of `superdense::fuzz`'s list: each
/// seed builds the tree of its layout, and a Middlebury 2014 seed opens as a scene.
#[test]
fn the_tree_seeds_build_their_layouts() {
    let d = tempfile::tempdir().unwrap();
    let seeds = fuzz_dir().join("corpus/dataset_folder");
    let expect = [
        (
            "middlebury2014.bin",
            &["im0.png", "im1.png", "disp0.pfm", "calib.txt"][..],
        ),
        (
            "kitti_stereo.bin",
            &["image_2/000000_10.png", "disp_occ_0/000000_10.png"][..],
        ),
        (
            "tum.bin",
            &["rgb.txt", "depth.txt", "rgb/1.png", "depth/1.png"][..],
        ),
        ("manifest.bin", &["m.csv", "im0.png"][..]),
    ];
    for (seed, files) in expect {
        let root = d.path().join(seed);
        let bytes = std::fs::read(seeds.join(seed)).unwrap();
        superdense::fuzz::build_tree(&bytes, &root).unwrap();
        for f in files {
            assert!(root.join(f).is_file(), "{seed}: {f} missing");
        }
    }
    let ds = superdense::dataset::open(
        &d.path().join("middlebury2014.bin"),
        None,
        &superdense::dataset::Overrides::default(),
    )
    .unwrap();
    let scene = superdense::scene::load_scene(&ds.frames[0].spec).unwrap();
    assert_eq!((scene.width(), scene.height()), (12, 8));
}
