//! The S³ model contract: an ONNX file written by the training code runs on tract with the same
//! numbers as candle's forward pass, and on onnxruntime (an independent reader) too; models that
//! break the contract are refused with the file and the reason.
#![cfg(feature = "train")]

use std::path::Path;

use rand::{Rng, SeedableRng};
use superdense::expand::s3::{Control, S3Model};
use superdense::learn::arch::{Arch, EncHead};
use superdense::learn::onnx::{model_bytes, points_model_bytes};
use superdense::learn::points::PointsNet;
use superdense::learn::train::{forward_values, init_net, weights_of};
use superdense::model::onnx::decode;
use superdense::model::{
    extract_patches, image_input, meta, InputSpec, Rect, SparseLookup, POINTS_CHANNELS,
    POINTS_REL_CHANNELS,
};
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

/// The Python with `onnxruntime`, `onnx` and `numpy` (SUPERDENSE_PYTHON; scripts/test.sh sets
/// it); `None` skips the test unless SUPERDENSE_REQUIRE_ORT says it must run.
fn ort_python() -> Option<String> {
    let python = std::env::var("SUPERDENSE_PYTHON").ok();
    if python.is_none() {
        assert!(
            std::env::var_os("SUPERDENSE_REQUIRE_ORT").is_none(),
            "SUPERDENSE_REQUIRE_ORT is set but SUPERDENSE_PYTHON is not"
        );
        eprintln!("skipped: SUPERDENSE_PYTHON is not set");
    }
    python
}

/// Runs `model` on `dir/x.npy` in onnxruntime (`bench/onnx_parity.py`: `onnx.checker`, then
/// max abs difference to `dir/y.npy` under 1e-4).
fn onnx_parity(python: &str, model: &Path, dir: &Path) {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("bench/onnx_parity.py");
    let mut cmd = std::process::Command::new(python);
    cmd.arg(&script)
        .arg(model)
        .arg(dir.join("x.npy"))
        .arg(dir.join("y.npy"));
    if dir.join("points.npy").exists() {
        cmd.arg("--points").arg(dir.join("points.npy"));
    }
    let out = cmd.output().expect("python");
    let text =
        String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{}: {text}", model.display());
    assert!(text.contains("max_abs_diff"), "{}: {text}", model.display());
}

/// The exported file read by onnxruntime from PyPI, the reference ONNX runtime.
#[test]
fn onnxruntime_agrees_with_candle() {
    let Some(python) = ort_python() else {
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
    onnx_parity(&python, &model_path, dir.path());
}

/// The shipped model files: onnxruntime reads them and agrees with tract on the built-in
/// sample's patches (the trained weights, not random ones).
#[test]
fn onnxruntime_agrees_with_tract_on_the_shipped_models() {
    let Some(python) = ort_python() else {
        return;
    };
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let left = image::open(root.join("assets/sample/motorcycle_left.png"))
        .expect("sample image")
        .to_rgb8();
    let (w, h) = (left.width(), left.height());
    // A 15 % signal of plausible disparities, corners included (border padding).
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let mut points: Vec<SparsePoint> = (0..(w as usize * h as usize * 15 / 100))
        .map(|_| SparsePoint {
            x: rng.random_range(0..w),
            y: rng.random_range(0..h),
            value: rng.random_range(10.0..60.0),
        })
        .collect();
    points.sort_by_key(|p| (p.y, p.x));
    points.dedup_by_key(|p| (p.y, p.x));
    let signal = SparseSignal {
        width: w as usize,
        height: h as usize,
        points,
        source: "test".into(),
    };
    let step = signal.points.len() / 30;
    let mut centres: Vec<SparsePoint> = signal.points.iter().step_by(step).copied().collect();
    centres.push(signal.points[0]);
    centres.push(signal.points[signal.points.len() - 1]);
    let scene_left = left;
    let dir = tempfile::tempdir().expect("tmp");
    for file in [
        "assets/models/s3-b4.onnx",
        "assets/models/s3-b8.onnx",
        "assets/models/s3-b16.onnx",
        "assets/models/s3-b4-gsm.onnx",
        "assets/models/s3-b4-real.onnx",
    ] {
        let path = root.join(file);
        let model = S3Model::load(Some(&path)).expect("load");
        let spec = &model.info.spec;
        let (n, c, p) = (centres.len(), spec.channels.len(), model.info.patch);
        let mut input = vec![0.0; n * c * p * p];
        extract_patches(
            spec,
            p,
            &scene_left,
            &SparseLookup::new(&signal),
            &centres,
            &mut input,
        );
        let got = model
            .predict(&scene_left, &signal, &centres, p, 16, &Control::default())
            .expect("tract");
        let x = ndarray::Array4::from_shape_vec((n, c, p, p), input).expect("shape");
        ndarray_npy::write_npy(dir.path().join("x.npy"), &x).expect("npy");
        let y = ndarray::Array4::from_shape_vec((n, 1, p, p), got).expect("shape");
        ndarray_npy::write_npy(dir.path().join("y.npy"), &y).expect("npy");
        onnx_parity(&python, &path, dir.path());
    }
}

/// An expansion's G_exp and C, bit for bit.
fn bits(e: &superdense::expand::Expansion) -> Vec<(u32, u32)> {
    e.value
        .data
        .iter()
        .zip(&e.confidence.data)
        .map(|(v, c)| (v.to_bits(), c.to_bits()))
        .collect()
}

/// The patch cache changes nothing: a run answered from it, and a run at a higher sample rate
/// that reuses the patches of a lower one, equal a cold run bit for bit; the lower rate's
/// points are a subset of the higher one's (the seeded shuffle).
#[test]
fn cached_patches_give_the_cold_run_exactly() {
    use superdense::expand::s3::{self, S3Params};
    use superdense::expand::{make_expander, ExpandConfig};
    let (img, signal) = scene();
    let run = |rate: f32| {
        let mut cfg = ExpandConfig::default();
        let p = S3Params {
            sample_rate: Some(rate),
            ..cfg.get(s3::ID).unwrap()
        };
        cfg.set(s3::ID, &p);
        make_expander(s3::ID, &cfg)
            .unwrap()
            .expand(&img, &signal)
            .unwrap()
    };
    s3::clear_cache();
    let half_cold = run(0.5);
    let half_cached = run(0.5);
    assert_eq!(bits(&half_cold), bits(&half_cached));
    let full_warm = run(1.0);
    s3::clear_cache();
    let full_cold = run(1.0);
    assert_eq!(bits(&full_warm), bits(&full_cold));
    assert!(full_cold.patches > half_cold.patches);
    let a = superdense::model::sample_points(1000, 0.25, 3);
    let b = superdense::model::sample_points(1000, 0.75, 3);
    assert!(
        a.iter().all(|i| b.contains(i)),
        "a lower rate's points are among a higher one's"
    );
    assert!(a.windows(2).all(|w| w[0] < w[1]) && b.iter().all(|&i| i < 1000));
}

/// A point set too large to hold has each network call's patches merged as they come (no
/// patch kept): the expansion is the held path's bit for bit, for the built-in points model
/// (contract 2) and a U-Net (contract 1).
#[test]
fn streamed_patches_give_the_held_expansion_exactly() {
    use superdense::expand::s3::{self, S3Expander, S3Params};
    use superdense::expand::Expander;
    let (img, signal) = scene();
    for model in [
        None,
        Some(Path::new("assets/models/s3-b4.onnx").to_path_buf()),
    ] {
        let p = S3Params {
            sample_rate: Some(1.0),
            model: model.clone(),
            ..S3Params::default()
        };
        let held = S3Expander::new(&p).unwrap();
        let mut streamed = S3Expander::new(&p).unwrap();
        streamed.stream_above = 0;
        s3::clear_cache();
        let a = held.expand(&img, &signal).unwrap();
        s3::clear_cache();
        let b = streamed.expand(&img, &signal).unwrap();
        assert_eq!(a.patches, b.patches, "{model:?}");
        assert!(a.patches == signal.points.len(), "{model:?}");
        assert_eq!(bits(&a), bits(&b), "{model:?}");
        assert!(a.confidence.data.iter().any(|&c| c > 0.0), "{model:?}");
    }
}

fn points_spec(relative: bool) -> InputSpec {
    InputSpec {
        channels: if relative {
            POINTS_REL_CHANNELS.to_vec()
        } else {
            POINTS_CHANNELS.to_vec()
        },
        ..InputSpec::default()
    }
}

/// A points model (contract 2) with seeded weights and a head moved off its start, so every
/// term of the head counts (with `relative`, the nearer-point term too).
fn random_points_model(k: usize, seed: u64, patch: usize, relative: bool) -> (PointsNet, Vec<u8>) {
    let arch = EncHead {
        features: k,
        relative,
    };
    let net = PointsNet::seeded(arch, seed).expect("init");
    let mut w = net.weights().expect("weights");
    let mut head = vec![3.0, 0.7, -1.5, 1.0];
    if relative {
        head.push(-2.5);
    }
    w.insert("head.scalars".into(), (vec![head.len()], head));
    let net = PointsNet::from_weights(arch, &w).expect("weights");
    let bytes = points_model_bytes(&arch, &w, &points_spec(relative), patch, &[]).expect("onnx");
    (net, bytes)
}

/// Contract 2: tract runs the encoder once and the head per batch of points, with the numbers
/// of candle's twin, at the image's borders too (the points include every corner) and for a
/// last batch that is padded.
#[test]
fn tract_runs_a_points_model_like_candle() {
    let (img, mut signal) = scene();
    for (x, y) in [(0, 0), (39, 0), (0, 29), (39, 29)] {
        signal.points.push(SparsePoint { x, y, value: 12.0 });
    }
    for (k, patch, relative) in [(4, 16, false), (3, 8, false), (4, 16, true), (3, 8, true)] {
        let (net, bytes) = random_points_model(k, 5, patch, relative);
        let model = S3Model::from_bytes(Path::new("mem.onnx"), "mem".into(), &bytes).expect("load");
        assert!(model.takes_points());
        let centres = &signal.points[signal.points.len() - 30..];
        let got = model
            .predict(&img, &signal, centres, patch, 7, &Control::default())
            .expect("predict");
        let want = net
            .values(&points_spec(relative), patch, &img, &signal, centres)
            .expect("candle");
        assert_eq!(got.len(), want.len());
        let max = got
            .iter()
            .zip(&want)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(
            max < 1e-4,
            "k {k} P {patch} rel {relative}: max |tract − candle| = {max}"
        );
        let spread =
            want.iter().fold(0f32, |m, v| m.max(*v)) - want.iter().fold(1f32, |m, v| m.min(*v));
        assert!(
            spread > 0.1,
            "the confidences barely vary ({spread}): a weak check"
        );
    }
}

/// Contract 2 in onnxruntime: the same file, the whole image and the points as inputs.
#[test]
fn onnxruntime_agrees_with_candle_on_a_points_model() {
    let Some(python) = ort_python() else {
        return;
    };
    for relative in [false, true] {
        let dir = tempfile::tempdir().expect("tmp");
        let patch = 16;
        let (net, bytes) = random_points_model(4, 9, patch, relative);
        let model_path = dir.path().join("m.onnx");
        std::fs::write(&model_path, &bytes).expect("write");
        let (img, signal) = scene();
        let spec = points_spec(relative);
        let centres = &signal.points[..25];
        let want = net
            .values(&spec, patch, &img, &signal, centres)
            .expect("candle");
        let (w, h) = (img.width() as usize, img.height() as usize);
        let image = image_input(
            &spec,
            &img,
            &signal,
            &SparseLookup::new(&signal),
            Rect { x0: 0, y0: 0, w, h },
        );
        let x =
            ndarray::Array4::from_shape_vec((1, spec.channels.len(), h, w), image).expect("shape");
        ndarray_npy::write_npy(dir.path().join("x.npy"), &x).expect("npy");
        let pts: Vec<f32> = centres
            .iter()
            .flat_map(|p| [p.x as f32, p.y as f32, p.value])
            .collect();
        let pts = ndarray::Array2::from_shape_vec((centres.len(), 3), pts).expect("shape");
        ndarray_npy::write_npy(dir.path().join("points.npy"), &pts).expect("npy");
        let y =
            ndarray::Array4::from_shape_vec((centres.len(), 1, patch, patch), want).expect("shape");
        ndarray_npy::write_npy(dir.path().join("y.npy"), &y).expect("npy");
        onnx_parity(&python, &model_path, dir.path());
    }
}

/// Contract 2 models that break it are refused, naming the file and the reason.
#[test]
fn points_models_that_break_the_contract_are_refused() {
    let (_, bytes) = random_points_model(4, 1, 16, false);
    let p = Path::new("bad2.onnx");
    let err = |b: &[u8]| match S3Model::from_bytes(p, "bad".into(), b) {
        Ok(_) => panic!("accepted a bad model"),
        Err(e) => e.to_string(),
    };
    let relative = with_props(&bytes, |p| {
        for (k, v) in p.iter_mut() {
            if k == meta::CHANNELS {
                *v = "r,g,b,radius".into();
            }
        }
    });
    let e = err(&relative);
    assert!(e.contains("bad2.onnx") && e.contains("radius"), "{e}");
    let no_features = with_props(&bytes, |p| p.retain(|(k, _)| k != meta::FEATURES));
    assert!(err(&no_features).contains(meta::FEATURES));
    let unknown = with_props(&bytes, |p| {
        for (k, v) in p.iter_mut() {
            if k == meta::FEATURES {
                *v = "nowhere".into();
            }
        }
    });
    assert!(err(&unknown).contains("'nowhere'"));
    let channels = with_props(&bytes, |p| {
        for (k, v) in p.iter_mut() {
            if k == meta::CHANNELS {
                *v = "r,g,b".into();
            }
        }
    });
    assert!(err(&channels).contains("[1, 3, H, W]"));
}

/// The confidence floor (`--s3-min-c`): pixels whose C is below it are left unexpanded, the
/// others keep their value and C exactly, the sparse points stay; the inspector says "below the
/// floor" where the floor took a pixel, and otherwise gives the map's values.
#[test]
fn the_confidence_floor_leaves_low_c_pixels_unexpanded() {
    use superdense::expand::explain::Rule;
    use superdense::expand::s3::{S3Expander, S3Params};
    use superdense::expand::Expander;
    let (img, signal) = scene();
    let with = |min_confidence: f32| {
        S3Expander::new(&S3Params {
            min_confidence,
            ..S3Params::default()
        })
        .unwrap()
    };
    let (none, floored) = (with(0.0), with(0.6));
    let (a, b) = (
        none.expand(&img, &signal).unwrap(),
        floored.expand(&img, &signal).unwrap(),
    );
    let source = signal.mask();
    let (mut kept, mut dropped) = (0, 0);
    for (i, (&v, &c)) in a.value.data.iter().zip(&a.confidence.data).enumerate() {
        if source[i] || c >= 0.6 {
            assert_eq!(
                (b.value.data[i].to_bits(), b.confidence.data[i]),
                (v.to_bits(), c),
                "pixel {i}"
            );
            kept += 1;
        } else if c > 0.0 {
            assert!(
                b.value.data[i].is_nan() && b.confidence.data[i] == 0.0,
                "pixel {i}"
            );
            dropped += 1;
        }
    }
    assert!(kept > 60 && dropped > 0, "kept {kept}, dropped {dropped}");
    for y in 0..signal.height {
        for x in 0..signal.width {
            let e = floored.explain(&img, &signal, x, y).unwrap();
            let i = y * signal.width + x;
            let below = !source[i] && a.confidence.data[i] > 0.0 && a.confidence.data[i] < 0.6;
            assert_eq!(e.rule == Rule::BelowFloor, below, "({x}, {y})");
            assert_eq!(e.confidence, b.confidence.data[i], "({x}, {y})");
        }
    }
    let p = S3Params {
        min_confidence: 1.5,
        ..S3Params::default()
    };
    assert!(S3Expander::new(&p).is_err(), "a floor above 1 is refused");
}

/// `bytes` with its `confidence` output divided by `by` (0: +inf everywhere, 0.01: values in
/// (0, 100)), a node added after the network's sigmoid.
fn confidence_divided(bytes: &[u8], by: f32) -> Vec<u8> {
    use prost::Message;
    use tract_onnx::pb;
    let mut m = decode(Path::new("x"), bytes).expect("decode");
    let g = m.graph.as_mut().expect("graph");
    let last = g
        .node
        .iter_mut()
        .find(|n| n.output.iter().any(|o| o == "confidence"))
        .expect("the confidence node");
    last.output = vec!["before_division".into()];
    g.node.push(pb::NodeProto {
        op_type: "Div".into(),
        name: "division".into(),
        input: vec!["before_division".into(), "divisor".into()],
        output: vec!["confidence".into()],
        ..Default::default()
    });
    g.initializer.push(pb::TensorProto {
        name: "divisor".into(),
        data_type: pb::tensor_proto::DataType::Float as i32,
        raw_data: by.to_le_bytes().to_vec(),
        ..Default::default()
    });
    m.encode_to_vec()
}

/// A model whose confidences break the contract (+inf, above 1), of either contract, is
/// refused by `run` with the model, the output and the first bad value, and leaves no output.
#[test]
fn a_model_returning_confidences_outside_0_1_is_refused() {
    #[path = "common/mod.rs"]
    mod common;
    let d = tempfile::tempdir().unwrap();
    let (_, c1) = random_model(4, 3);
    let (_, c2) = random_points_model(4, 3, 8, false);
    for (contract, bytes) in [("patches", c1), ("points", c2)] {
        for (by, word) in [(0.0f32, "gave inf"), (0.01, "gave ")] {
            let model = d.path().join(format!("{contract}-{by}.onnx"));
            std::fs::write(&model, confidence_divided(&bytes, by)).unwrap();
            let out = d.path().join(format!("out-{contract}-{by}"));
            let o = common::run(&[
                "run",
                "--scale",
                "0.25",
                "--expansion",
                "s3",
                "--s3-model",
                common::s(&model),
                "--out",
                common::s(&out),
            ]);
            let err = String::from_utf8_lossy(&o.stderr);
            assert_eq!(o.status.code(), Some(2), "{contract} / {by}: {err}");
            assert!(
                err.contains(&format!("{contract}-{by}.onnx"))
                    && err.contains("output 'confidence'")
                    && err.contains(word)
                    && err.contains("[0, 1]"),
                "{contract} / {by}: {err}"
            );
            assert!(!out.exists(), "{contract} / {by}: an output was left");
        }
    }
}
