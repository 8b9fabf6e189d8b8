//! The S³ model contract: an ONNX file written by the training code runs on tract with the same
//! numbers as candle's forward pass, and on onnxruntime (an independent reader) too; models that
//! break the contract are refused with the file and the reason.
#![cfg(feature = "train")]

use std::path::Path;

use rand::{Rng, SeedableRng};
use superdense::expand::s3::{Control, S3Model};
use superdense::learn::arch::Arch;
use superdense::learn::onnx::{decode, model_bytes};
use superdense::learn::train::{forward_values, init_net, weights_of};
use superdense::learn::{extract_patches, meta, InputSpec, SparseLookup};
use superdense::signal::{SparsePoint, SparseSignal};

fn random_model(base: usize, seed: u64) -> (superdense::learn::train::Net, Vec<u8>) {
    let spec = InputSpec::default();
    let arch = Arch {
        base,
        in_channels: spec.channels.len(),
    };
    let net = init_net(arch, seed).expect("init");
    let w = weights_of(&net).expect("weights");
    let bytes = model_bytes(&arch, &w, &spec, 16, &[(meta::SEED, seed.to_string())]).expect("onnx");
    (net, bytes)
}

fn scene() -> (image::RgbImage, SparseSignal) {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let img = image::RgbImage::from_fn(40, 30, |_, _| {
        image::Rgb([rng.random(), rng.random(), rng.random()])
    });
    let points = (0..60)
        .map(|_| SparsePoint {
            x: rng.random_range(0..40),
            y: rng.random_range(0..30),
            value: rng.random_range(5.0..50.0),
        })
        .collect();
    (
        img,
        SparseSignal {
            width: 40,
            height: 30,
            points,
            source: "test".into(),
        },
    )
}

#[test]
fn tract_runs_the_exported_file_like_candle() {
    let (img, signal) = scene();
    for base in [4, 8] {
        let (net, bytes) = random_model(base, 7);
        let model = S3Model::from_bytes(Path::new("mem.onnx"), "mem".into(), &bytes).expect("load");
        let centres = &signal.points[..20];
        for patch in [16, 24] {
            let got = model
                .predict(&img, &signal, centres, patch, 8, &Control::default())
                .expect("predict");
            let spec = &model.info.spec;
            let c = spec.channels.len();
            let mut input = vec![0.0; centres.len() * c * patch * patch];
            extract_patches(
                spec,
                patch,
                &img,
                &SparseLookup::new(&signal),
                centres,
                &mut input,
            );
            let want =
                forward_values(&net, input, [centres.len(), c, patch, patch]).expect("candle");
            assert_eq!(got.len(), want.len());
            let max = got
                .iter()
                .zip(&want)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0f32, f32::max);
            assert!(
                max < 1e-4,
                "base {base} P {patch}: max |tract − candle| = {max}"
            );
            assert!(got.iter().all(|v| (0.0..=1.0).contains(v)));
        }
    }
}

fn with_props(bytes: &[u8], f: impl Fn(&mut Vec<(String, String)>)) -> Vec<u8> {
    use prost::Message;
    let mut m = decode(Path::new("x"), bytes).expect("decode");
    let mut props: Vec<(String, String)> = m
        .metadata_props
        .iter()
        .map(|e| (e.key.clone(), e.value.clone()))
        .collect();
    f(&mut props);
    m.metadata_props = props
        .into_iter()
        .map(|(key, value)| tract_onnx::pb::StringStringEntryProto { key, value })
        .collect();
    m.encode_to_vec()
}

#[test]
fn models_that_break_the_contract_are_refused_with_the_reason() {
    let (_, bytes) = random_model(4, 1);
    let p = Path::new("bad.onnx");
    let err = |b: &[u8]| match S3Model::from_bytes(p, "bad".into(), b) {
        Ok(_) => panic!("accepted a bad model"),
        Err(e) => e.to_string(),
    };
    let no_contract = with_props(&bytes, |p| p.retain(|(k, _)| k != meta::CONTRACT));
    let e = err(&no_contract);
    assert!(e.contains("bad.onnx") && e.contains(meta::CONTRACT), "{e}");
    let wrong_channels = with_props(&bytes, |p| {
        for (k, v) in p.iter_mut() {
            if k == meta::CHANNELS {
                *v = "r,g,b".into();
            }
        }
    });
    let e = err(&wrong_channels);
    assert!(e.contains("patches") && e.contains("[N, 3, 16, 16]"), "{e}");
    let unknown = with_props(&bytes, |p| {
        for (k, v) in p.iter_mut() {
            if k == meta::CHANNELS {
                *v = "r,g,b,depth,x,y".into();
            }
        }
    });
    assert!(err(&unknown).contains("unknown input channel 'depth'"));
    assert!(err(b"not a model at all").contains("not an ONNX model"));
}

/// The exported file read by onnxruntime from PyPI, the reference ONNX runtime: set
/// SUPERDENSE_PYTHON to a Python with `onnxruntime` and `numpy` (scripts/test.sh does).
#[test]
fn onnxruntime_agrees_with_candle() {
    let Ok(python) = std::env::var("SUPERDENSE_PYTHON") else {
        assert!(
            std::env::var_os("SUPERDENSE_REQUIRE_ORT").is_none(),
            "SUPERDENSE_REQUIRE_ORT is set but SUPERDENSE_PYTHON is not"
        );
        eprintln!("skipped: SUPERDENSE_PYTHON is not set");
        return;
    };
    let dir = tempfile::tempdir().expect("tmp");
    let (net, bytes) = random_model(8, 3);
    let model_path = dir.path().join("m.onnx");
    std::fs::write(&model_path, &bytes).expect("write");
    let (img, signal) = scene();
    let spec = InputSpec::default();
    let (n, c, p) = (12, spec.channels.len(), 16);
    let mut input = vec![0.0; n * c * p * p];
    extract_patches(
        &spec,
        p,
        &img,
        &SparseLookup::new(&signal),
        &signal.points[..n],
        &mut input,
    );
    let want = forward_values(&net, input.clone(), [n, c, p, p]).expect("candle");
    let arr = ndarray::Array4::from_shape_vec((n, c, p, p), input).expect("shape");
    ndarray_npy::write_npy(dir.path().join("x.npy"), &arr).expect("npy");
    let want = ndarray::Array4::from_shape_vec((n, 1, p, p), want).expect("shape");
    ndarray_npy::write_npy(dir.path().join("y.npy"), &want).expect("npy");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("bench/onnx_parity.py");
    let out = std::process::Command::new(python)
        .arg(&script)
        .arg(&model_path)
        .arg(dir.path().join("x.npy"))
        .arg(dir.path().join("y.npy"))
        .output()
        .expect("python");
    let text =
        String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{text}");
    assert!(text.contains("max_abs_diff"), "{text}");
}
