//! The CLI, as a user runs it, on the bundled sample and (when present) the shared KITTI frames.

use std::path::Path;

use serde_json::Value;

mod common;
use common::{ok, run, s, shared};

fn json(dir: &Path) -> Value {
    let text = std::fs::read_to_string(dir.join("metrics.json")).expect("metrics.json written");
    serde_json::from_str(&text).expect("metrics.json parses")
}

#[test]
fn uniform_sample_lands_on_fifteen_percent_of_valid_gt() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("run");
    ok(&["run", "--expansion", "none", "--out", s(&out)]);
    let j = json(&out);
    assert_eq!(j["scene"]["width"], 741);
    assert_eq!(j["scene"]["representation"], "disparity");
    let f = j["sparse"]["density_of_valid_gt"].as_f64().unwrap();
    assert!((f - 0.15).abs() <= 0.005, "drew {f} of valid GT");
    // The raw signal drawn from the GT is exact at its own pixels.
    let all = &j["runs"][0]["metrics"]["all"];
    assert_eq!(all["avg"].as_f64(), Some(0.0));
    for f in [
        "sparse_over_left.png",
        "expanded.png",
        "confidence.png",
        "output.png",
        "gt.png",
        "error.png",
        "expanded.npy",
        "confidence.npy",
        "output.npy",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
}

/// Ad-hoc and SLIC raise the density at least 5× on the sample at 15 %, and their confident
/// expanded pixels (C > 0.5, source points excluded) stay accurate. Bounds: measured ad-hoc
/// 0.144 px, SLIC 0.598 px (2026-12-14); each bound is ~1.4× the measurement, and both are far
/// below 1 px — OpenCV SGBM scores 1.56 px Avg on this scene (shared/design/peer-numbers.md),
/// so confident pixels worse than that could not improve a stereo estimate by output guidance.
#[test]
fn adhoc_and_slic_densify_and_stay_accurate() {
    let d = tempfile::tempdir().unwrap();
    for method in ["adhoc", "slic"] {
        let out = d.path().join(method);
        ok(&["run", "--expansion", method, "--out", s(&out)]);
        let j = json(&out);
        let sparse = j["sparse"]["density"].as_f64().unwrap();
        let e = &j["runs"][0]["expanded"];
        let dens = e["density"].as_f64().unwrap();
        assert!(dens >= 5.0 * sparse, "{method}: {dens} vs sparse {sparse}");
        let err = e["avg_error_confident"].as_f64().unwrap();
        let bound = if method == "adhoc" { 0.2 } else { 0.85 };
        assert!(
            err < bound,
            "{method}: confident error {err} px (bound {bound})"
        );
        assert!(e["patches"].as_u64().unwrap() > 10_000);
    }
}

/// Output guidance on a base estimate that is off by a constant 3 px everywhere: every
/// expansion must pull D_out towards the GT, and the expansions must do so on more pixels
/// than the raw signal.
#[test]
fn output_guidance_improves_a_biased_base() {
    let d = tempfile::tempdir().unwrap();
    // The bundled GT shifted by 3 px, written as PFM through the CLI's own writer.
    let base = d.path().join("base.pfm");
    let gt = superdense::scene::load_scene(&Default::default())
        .unwrap()
        .gt
        .unwrap();
    superdense::scene::formats::write_map(&base, &gt.map_valid(|v| v + 3.0)).unwrap();
    let out = d.path().join("cmp");
    let o = ok(&[
        "compare",
        "--base",
        s(&base),
        "--no-stereo",
        "--out",
        s(&out),
    ]);
    let table = String::from_utf8_lossy(&o.stdout);
    assert!(table.contains("base D"), "{table}");
    let j = json(&out);
    let base_avg = j["base"]["metrics"]["all"]["avg"].as_f64().unwrap();
    assert!((base_avg - 3.0).abs() < 1e-3, "{base_avg}");
    let runs = j["runs"].as_array().unwrap();
    // The sample has a calibration, so GDC runs on the file's D too.
    assert_eq!(runs.len(), 21, "7 expansions × (none, output, gdc)");
    let gdc = runs
        .iter()
        .find(|r| r["expansion"] == "none" && r["guidance"] == "gdc")
        .unwrap();
    let gdc_avg = gdc["metrics"]["all"]["avg"].as_f64().unwrap();
    assert!(
        gdc_avg < 0.5 * base_avg,
        "GDC {gdc_avg} vs biased base {base_avg}"
    );
    let avg = |e: &str| {
        runs.iter()
            .find(|r| r["expansion"] == e && r["guidance"] == "output")
            .map(|r| r["metrics"]["all"]["avg"].as_f64().unwrap())
            .unwrap()
    };
    for e in ["none", "nearest", "adhoc", "slic"] {
        assert!(avg(e) < base_avg, "{e}: {} vs base {base_avg}", avg(e));
    }
    for e in ["nearest", "adhoc", "slic"] {
        assert!(
            avg(e) < avg("none"),
            "{e} {} must beat the raw signal {}",
            avg(e),
            avg("none")
        );
    }
    let improved = &runs
        .iter()
        .find(|r| r["expansion"] == "adhoc" && r["guidance"] == "output")
        .unwrap()["improved_vs_base"];
    assert!(improved[">0"].as_f64().unwrap() > 50.0, "{improved}");
    for f in ["table.md", "table.csv", "table.tex"] {
        assert!(out.join(f).is_file());
    }
    assert!(std::fs::read_to_string(out.join("table.tex"))
        .unwrap()
        .contains("\\begin{tabular}"));
}

/// A depth scene (the sample's GT turned into metres, no calibration): `table.md` has the
/// depth-completion columns, and every one of their cells holds the number `metrics.json` has.
#[test]
fn a_depth_scene_table_has_the_depth_completion_columns() {
    use ndarray::Array2;
    let d = tempfile::tempdir().unwrap();
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/sample");
    let mut npz =
        ndarray_npy::NpzReader::new(std::fs::File::open(root.join("motorcycle_disp.npz")).unwrap())
            .unwrap();
    let disp: Array2<f32> = npz.by_name("arr_0.npy").unwrap();
    // The sample's calib: f 994.978 px, baseline 0.193001 m, doffs 31.086 px.
    let depth = disp.mapv(|v| {
        if v.is_finite() {
            (994.978 * 0.193001 / (v as f64 + 31.086)) as f32
        } else {
            f32::NAN
        }
    });
    let gt = d.path().join("depth.npy");
    ndarray_npy::write_npy(&gt, &depth).unwrap();
    let out = d.path().join("cmp");
    ok(&[
        "compare",
        "--left",
        s(&root.join("motorcycle_left.png")),
        "--gt",
        s(&gt),
        "--gt-kind",
        "depth",
        "--sample",
        "uniform:0.05",
        "--no-stereo",
        "--out",
        s(&out),
    ]);
    let j = json(&out);
    assert_eq!(j["scene"]["representation"], "depth");
    let md = std::fs::read_to_string(out.join("table.md")).unwrap();
    let rows: Vec<Vec<String>> = md
        .lines()
        .filter(|l| l.starts_with('|') && !l.starts_with("|--") && !l.starts_with("| --"))
        .map(|l| {
            l.trim_matches('|')
                .split('|')
                .map(|c| c.trim().to_string())
                .collect()
        })
        .collect();
    let header = &rows[0];
    let cols = [
        ("MAE (mm)", "mae", 1000.0),
        ("RMSE (mm)", "rmse", 1000.0),
        ("iMAE (1/km)", "imae", 1.0),
        ("iRMSE (1/km)", "irmse", 1.0),
        ("AbsRel", "abs_rel", 1.0),
        ("δ<1.25 (%)", "delta1", 100.0),
    ];
    for (name, _, _) in cols {
        assert!(header.iter().any(|h| h == name), "no {name} in {header:?}");
    }
    assert!(
        !header
            .iter()
            .any(|h| h.starts_with("Avg (") || h.starts_with("bad-")),
        "{header:?}"
    );
    let runs = j["runs"].as_array().unwrap();
    assert_eq!(rows.len() - 1, runs.len(), "{md}");
    for (row, run) in rows[1..].iter().zip(runs) {
        for (name, key, scale) in cols {
            let k = header.iter().position(|h| h == name).unwrap();
            let cell = &row[k];
            match run["metrics"]["all"][key].as_f64() {
                Some(v) => {
                    assert_ne!(
                        cell, "–",
                        "{name} of {}: metrics.json has {v}",
                        run["expansion"]
                    );
                    let shown: f64 = cell.parse().unwrap();
                    let digits = cell.split('.').nth(1).map_or(0, str::len) as i32;
                    assert!(
                        (shown - v * scale).abs() <= 0.51 * 10f64.powi(-digits),
                        "{name}: table {shown} vs metrics.json {}",
                        v * scale
                    );
                }
                None => assert_eq!(cell, "–"),
            }
        }
    }
}

#[test]
fn compare_without_base_lists_every_expansion() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("cmp");
    ok(&[
        "compare",
        "--sample",
        "uniform:0.02",
        "--seed",
        "7",
        "--no-stereo",
        "--out",
        s(&out),
    ]);
    let j = json(&out);
    let names: Vec<&str> = j["runs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["expansion"].as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        ["none", "nearest", "adhoc", "slic", "s3", "ipbasic", "fbs"]
    );
    let csv = std::fs::read_to_string(out.join("table.csv")).unwrap();
    assert_eq!(csv.lines().count(), 8);
    // Each run carries its confidence analysis; the curves are drawn once per method.
    for r in j["runs"].as_array().unwrap() {
        let a = &r["confidence_analysis"];
        // `none` expands nothing beyond its source points, which the analysis leaves out.
        let steps = if r["expansion"] == "none" { 0 } else { 50 };
        assert_eq!(
            a["all"]["fractions"].as_array().map(Vec::len),
            Some(steps),
            "{r}"
        );
        assert_eq!(
            a["edge_profile"]["distance"].as_array().map(Vec::len),
            Some(21)
        );
    }
    let curves = std::fs::read_to_string(out.join("confidence.csv")).unwrap();
    let aadhoc: Vec<&str> = curves
        .lines()
        .filter(|l| l.starts_with("ad-hoc,ause_avg_all,"))
        .collect();
    assert_eq!(aadhoc.len(), 1, "{curves}");
    assert!(image::open(out.join("confidence.png")).unwrap().width() >= 4 * 600);
}

/// `explain` at a pixel of the sample: every source's share sums to 1 and the Eq. 1 sums
/// give the written G_exp; the pixel's GT marks sources on another surface. A pixel outside
/// the image is bad input.
#[test]
fn explain_writes_the_sources_of_a_pixel() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("explain");
    let o = ok(&[
        "explain",
        "--x",
        "350",
        "--y",
        "200",
        "--expansions",
        "adhoc,slic,nearest",
        "--out",
        s(&out),
    ]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("| adhoc"));
    let text = std::fs::read_to_string(out.join("explain.json")).unwrap();
    let j: Value = serde_json::from_str(&text).unwrap();
    let all = j["explanations"].as_array().unwrap();
    assert_eq!(all.len(), 3);
    for e in all {
        let name = e["expansion"].as_str().unwrap();
        assert!(out.join(format!("explain_{name}.png")).is_file());
        let sources = e["sources"].as_array().unwrap();
        if sources.is_empty() || e["rule"] == "source" {
            continue;
        }
        let share: f64 = sources.iter().map(|s| s["share"].as_f64().unwrap()).sum();
        assert!((share - 1.0).abs() < 1e-9, "{name}: {share}");
        let (num, den) = (
            e["weighted_sum"].as_f64().unwrap(),
            e["weight_sum"].as_f64().unwrap(),
        );
        let g = e["value"].as_f64().unwrap();
        assert!((num / den - g).abs() < 1e-3, "{name}: {num}/{den} vs {g}");
        assert!(
            e["gt"].as_f64().is_some(),
            "the sample has GT at (350, 200)"
        );
        assert!(sources.iter().all(|s| s["same_surface"].is_boolean()));
    }
    let bad = d.path().join("bad");
    expect_bad_input(
        &["explain", "--x", "5000", "--y", "1", "--out", s(&bad)],
        &bad,
        "outside",
    );
}

#[test]
fn scale_resizes_the_scene() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("half");
    ok(&[
        "run",
        "--scale",
        "0.5",
        "--expansion",
        "nearest",
        "--out",
        s(&out),
    ]);
    let j = json(&out);
    assert_eq!(j["scene"]["width"], 371);
    assert_eq!(j["scene"]["height"], 250);
}

#[test]
fn lines_and_radar_signals() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("lines");
    ok(&[
        "run",
        "--sample",
        "lines:8",
        "--expansion",
        "adhoc",
        "--out",
        s(&out),
    ]);
    let pts = json(&out)["sparse"]["points"].as_u64().unwrap();
    assert!(pts > 8 * 500 && pts <= 8 * 741, "{pts}");
    let out = d.path().join("radar");
    ok(&[
        "run",
        "--sample",
        "radar:40",
        "--expansion",
        "slic",
        "--out",
        s(&out),
    ]);
    let pts = json(&out)["sparse"]["points"].as_u64().unwrap();
    assert!((30..=40).contains(&pts), "{pts}");
}

#[test]
fn sparse_file_round_trips_as_kitti_png() {
    let d = tempfile::tempdir().unwrap();
    let first = d.path().join("a");
    ok(&[
        "run",
        "--sample",
        "uniform:0.05",
        "--seed",
        "3",
        "--expansion",
        "none",
        "--out",
        s(&first),
    ]);
    let n = json(&first)["sparse"]["points"].as_u64().unwrap();
    // The raw expansion is the signal itself: write it as a KITTI PNG and read it back.
    let m = superdense::scene::formats::npy::read_npy(&first.join("expanded.npy")).unwrap();
    let png = d.path().join("sparse.png");
    superdense::scene::formats::write_map(&png, &m).unwrap();
    let second = d.path().join("b");
    ok(&[
        "run",
        "--sparse",
        s(&png),
        "--expansion",
        "none",
        "--out",
        s(&second),
    ]);
    let j = json(&second);
    assert_eq!(j["sparse"]["points"].as_u64().unwrap(), n);
    // KITTI PNG quantises to 1/256 px.
    assert!(j["runs"][0]["metrics"]["all"]["avg"].as_f64().unwrap() < 1.0 / 256.0);
}

fn expect_bad_input(args: &[&str], out: &Path, needle: &str) {
    let o = run(args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
    assert!(
        err.contains(needle),
        "{args:?}: message must name {needle:?}: {err}"
    );
    assert!(!err.contains("panicked"), "{err}");
    assert!(!out.exists(), "{args:?} left {}", out.display());
}

#[test]
fn bad_input_names_the_file_exits_2_and_writes_nothing() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("never");
    let o = s(&out);
    let sample = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/sample");
    // Truncated PNG.
    let bytes = std::fs::read(sample.join("motorcycle_left.png")).unwrap();
    let trunc = d.path().join("truncated.png");
    std::fs::write(&trunc, &bytes[..bytes.len() / 3]).unwrap();
    expect_bad_input(
        &[
            "run",
            "--left",
            s(&trunc),
            "--sample",
            "uniform:0.1",
            "--out",
            o,
        ],
        &out,
        "truncated.png",
    );
    // Mismatched sizes.
    let small = d.path().join("small.png");
    image::RgbImage::new(64, 48).save(&small).unwrap();
    expect_bad_input(
        &["run", "--right", s(&small), "--out", o],
        &out,
        "small.png",
    );
    // All-invalid GT.
    let nan = d.path().join("allnan.pfm");
    superdense::scene::formats::write_map(&nan, &superdense::Map::invalid(741, 500)).unwrap();
    expect_bad_input(&["run", "--gt", s(&nan), "--out", o], &out, "allnan.pfm");
    // Zero sparse points (a sparse map of NaN).
    expect_bad_input(
        &["run", "--sparse", s(&nan), "--out", o],
        &out,
        "zero points",
    );
    // A calib without what LiDAR projection needs.
    let velo = d.path().join("scan.bin");
    std::fs::write(&velo, [0u8; 32]).unwrap();
    expect_bad_input(
        &[
            "run",
            "--lidar",
            s(&velo),
            "--calib",
            s(&sample.join("calib.txt")),
            "--out",
            o,
        ],
        &out,
        "R0_rect",
    );
    // Truncated LiDAR scan.
    std::fs::write(&velo, [0u8; 30]).unwrap();
    expect_bad_input(&["run", "--lidar", s(&velo), "--out", o], &out, "scan.bin");
    // A file that does not exist, and an unknown map format.
    expect_bad_input(
        &["run", "--gt", "/nonexistent/gt.pfm", "--out", o],
        &out,
        "/nonexistent/gt.pfm",
    );
    let txt = d.path().join("gt.txt");
    std::fs::write(&txt, "1 2 3").unwrap();
    expect_bad_input(&["run", "--gt", s(&txt), "--out", o], &out, "gt.txt");
    // The GUI refuses a bad model or sample rate before it opens a window.
    #[cfg(feature = "gui")]
    {
        expect_bad_input(&["gui", "--s3-model", s(&txt)], &out, "gt.txt");
        expect_bad_input(&["gui", "--s3-sample-rate", "2"], &out, "--s3-sample-rate");
    }
    // Output guidance without a base.
    // Output guidance without a base: no right image (so no matcher) and no --base.
    let (left, gt) = (
        sample.join("motorcycle_left.png"),
        sample.join("motorcycle_disp.npz"),
    );
    let (left, gt) = (s(&left), s(&gt));
    expect_bad_input(
        &[
            "run",
            "--left",
            left,
            "--gt",
            gt,
            "--guidance",
            "output",
            "--out",
            o,
        ],
        &out,
        "--base",
    );
    expect_bad_input(
        &[
            "run",
            "--left",
            left,
            "--gt",
            gt,
            "--guidance",
            "gsm",
            "--out",
            o,
        ],
        &out,
        "stereo pair",
    );
    expect_bad_input(
        &[
            "slice", "--left", left, "--gt", gt, "--row", "10", "--out", o,
        ],
        &out,
        "stereo pair",
    );
    // GDC without a calibration (the right image gives the base D, nothing gives f and B),
    // and out-of-range GDC options.
    let right = sample.join("motorcycle_right.png");
    expect_bad_input(
        &[
            "run",
            "--left",
            left,
            "--right",
            s(&right),
            "--gt",
            gt,
            "--guidance",
            "gdc",
            "--out",
            o,
        ],
        &out,
        "calibration",
    );
    expect_bad_input(
        &["run", "--guidance", "gdc", "--gdc-k", "0", "--out", o],
        &out,
        "--gdc-k",
    );
    expect_bad_input(
        &["run", "--guidance", "gdc", "--gdc-tol", "2", "--out", o],
        &out,
        "--gdc-tol",
    );
    // A slice row outside the image, and bad matcher options.
    expect_bad_input(&["slice", "--row", "900", "--out", o], &out, "outside");
    expect_bad_input(&["run", "--census", "8x7", "--out", o], &out, "--census");
    expect_bad_input(&["run", "--paths", "6", "--out", o], &out, "--paths");
    expect_bad_input(
        &["run", "--guidance", "gsm", "--gsm-h", "50", "--out", o],
        &out,
        "--gsm-h",
    );
    expect_bad_input(
        &["run", "--guidance", "gsm", "--gsm-trust", "1.5", "--out", o],
        &out,
        "--gsm-trust",
    );
    // A malformed calib.
    let cal = d.path().join("calib.txt");
    std::fs::write(&cal, "cam0=[1 0 0; 0 1 0; 0 0 1]\n").unwrap();
    expect_bad_input(&["run", "--calib", s(&cal), "--out", o], &out, "baseline");
}

#[test]
fn kitti_velodyne_projects_to_four_percent() {
    let Some(dir) = shared("kitti_object_000000") else {
        return;
    };
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("lidar");
    ok(&["run", s(&dir), "--expansion", "adhoc", "--out", s(&out)]);
    let j = json(&out);
    assert_eq!(j["scene"]["representation"], "depth");
    assert!(
        j["runs"][0]["metrics"].is_null(),
        "no GT in this frame: metrics null"
    );
    let dens = j["sparse"]["density"].as_f64().unwrap();
    assert!(
        (0.04..=0.045).contains(&dens),
        "projected LiDAR density {dens}"
    );
    assert!(out.join("expanded.png").is_file() && !out.join("error.png").exists());
    // Four beams by elevation slicing: far fewer points, still on lines.
    let out4 = d.path().join("lines4");
    ok(&[
        "run",
        s(&dir),
        "--sample",
        "lines:4",
        "--expansion",
        "none",
        "--out",
        s(&out4),
    ]);
    let n4 = json(&out4)["sparse"]["points"].as_u64().unwrap();
    let n = j["sparse"]["points"].as_u64().unwrap();
    assert!(n4 > 200 && n4 * 10 < n, "{n4} of {n}");
}

#[test]
fn kitti_stereo_frame_loads() {
    let Some(dir) = shared("kitti2015_000046") else {
        return;
    };
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("k");
    ok(&["run", s(&dir), "--expansion", "nearest", "--out", s(&out)]);
    let j = json(&out);
    assert_eq!(j["scene"]["width"], 1242);
    assert_eq!(j["scene"]["height"], 375);
    let pts = j["sparse"]["points"].as_f64().unwrap();
    // 15 % of the 11.8 % valid GT pixels.
    let frac = pts / (1242.0 * 375.0);
    assert!((frac - 0.15 * 0.118).abs() < 0.002, "{frac}");
    assert!(
        j["runs"][0]["metrics"]["all"]["rmse"].is_null(),
        "no calib: no depth metrics"
    );
}

#[test]
fn middlebury_and_kitti_folder_layouts_are_detected() {
    let d = tempfile::tempdir().unwrap();
    let sample = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/sample");
    // A Middlebury folder: im0.png, im1.png, disp0GT.pfm, calib.txt.
    let mb = d.path().join("Motorcycle-perfect");
    std::fs::create_dir(&mb).unwrap();
    std::fs::copy(sample.join("motorcycle_left.png"), mb.join("im0.png")).unwrap();
    std::fs::copy(sample.join("motorcycle_right.png"), mb.join("im1.png")).unwrap();
    std::fs::copy(sample.join("calib.txt"), mb.join("calib.txt")).unwrap();
    let gt =
        superdense::scene::formats::npy::read_npz(&sample.join("motorcycle_disp.npz")).unwrap();
    superdense::scene::formats::write_map(&mb.join("disp0GT.pfm"), &gt).unwrap();
    let out = d.path().join("mb");
    ok(&["run", s(&mb), "--expansion", "none", "--out", s(&out)]);
    let j = json(&out);
    assert_eq!(j["scene"]["name"], "Motorcycle-perfect");
    assert_eq!(j["scene"]["has_calib"], true);
    assert_eq!(j["scene"]["max_disp"], 64);
    // With the calib, depth metrics are there too.
    assert!(j["runs"][0]["metrics"]["all"]["rmse"].is_number());

    // A KITTI stereo folder built from the shared frame, when present.
    let Some(k) = shared("kitti2015_000046") else {
        return;
    };
    let ks = d.path().join("kitti");
    for (sub, file) in [
        ("image_2", "image_2_000046_10.png"),
        ("image_3", "image_3_000046_10.png"),
        ("disp_occ_0", "disp_occ_0_000046_10.png"),
    ] {
        std::fs::create_dir_all(ks.join(sub)).unwrap();
        std::fs::copy(k.join(file), ks.join(sub).join("000046_10.png")).unwrap();
    }
    let out = d.path().join("ks");
    ok(&[
        "run",
        s(&ks),
        "--focal",
        "721.5377",
        "--baseline",
        "0.5372",
        "--expansion",
        "none",
        "--out",
        s(&out),
    ]);
    let j = json(&out);
    assert_eq!(j["scene"]["has_right"], true);
    assert!(
        j["runs"][0]["metrics"]["all"]["delta1"].is_number(),
        "--focal/--baseline give depth metrics"
    );

    // One KITTI frame by its bare names (the KITTI 2012 frame's folder as it ships), its
    // calibration read from calib.txt.
    let Some(k12) = shared("kitti2012_000070") else {
        return;
    };
    let out = d.path().join("k12");
    ok(&["run", s(&k12), "--expansion", "none", "--out", s(&out)]);
    let j = json(&out);
    assert_eq!(j["scene"]["width"], 1241);
    assert_eq!(j["scene"]["has_right"], true);
    assert_eq!(j["scene"]["has_calib"], true);
    assert!(
        j["runs"][0]["metrics"]["all"]["d1"].is_number(),
        "{}",
        j["runs"][0]["metrics"]
    );
}

/// The built-in matcher is the default base D; on the sample it beats OpenCV SGBM's hole-filled
/// bad-3 (8.5 %, shared/design/peer-numbers.md), and GSM with the 15 % GT sample improves bad-3
/// over the unguided matcher by a clear margin (measured: 5.54 % → 2.26 %).
#[test]
fn matcher_is_the_default_base_and_gsm_improves_it() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("cmp");
    let o = ok(&["compare", "--out", s(&out)]);
    let table = String::from_utf8_lossy(&o.stdout);
    assert!(table.contains("base D (stereo)"), "{table}");
    let j = json(&out);
    assert_eq!(j["base"]["source"], "stereo");
    let base = &j["base"]["metrics"]["all"];
    let base_bad3 = base["bad3"].as_f64().unwrap();
    assert!(base_bad3 < 8.5, "unguided bad-3 {base_bad3}");
    assert_eq!(
        base["coverage"].as_f64(),
        Some(1.0),
        "evaluated hole-filled"
    );
    let raw = j["base"]["raw_density"].as_f64().unwrap();
    assert!(raw > 0.5 && raw < 1.0, "raw density {raw}");
    let runs = j["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 28, "7 expansions × (none, output, gsm, gdc)");
    let gsm = runs
        .iter()
        .find(|r| r["expansion"] == "none" && r["guidance"] == "gsm")
        .unwrap();
    let gsm_bad3 = gsm["metrics"]["all"]["bad3"].as_f64().unwrap();
    assert!(
        gsm_bad3 < base_bad3 - 2.0,
        "GSM bad-3 {gsm_bad3} vs unguided {base_bad3}"
    );
    assert!(gsm["stereo_raw_density"].as_f64().unwrap() > 0.5);
    // Rows come grouped by guidance in the Table 6 layout.
    let order: Vec<&str> = runs
        .iter()
        .map(|r| r["guidance"].as_str().unwrap())
        .collect();
    let n = runs.len() / 4;
    assert_eq!(&order[..n], vec!["none"; n]);
    assert_eq!(&order[2 * n..3 * n], vec!["gsm"; n]);
    assert_eq!(&order[3 * n..], vec!["gdc"; n]);
    // GDC (the sample has a calibration): the raw points anchor the graph and the correction
    // lowers the matcher's error, also away from the hints (`noguide`).
    let gdc = runs
        .iter()
        .find(|r| r["expansion"] == "none" && r["guidance"] == "gdc")
        .unwrap();
    let stats = &gdc["gdc"];
    assert!(stats["converged"].as_bool().unwrap(), "{stats}");
    let anchors = stats["anchors"].as_u64().unwrap();
    let points = stats["points"].as_u64().unwrap();
    assert!(anchors > 40_000 && points > 300_000, "{stats}");
    assert_eq!(stats["soft"].as_u64(), Some(0));
    for region in ["all", "noguide"] {
        let b = j["base"]["metrics"][region]["avg"].as_f64().unwrap();
        let g = gdc["metrics"][region]["avg"].as_f64().unwrap();
        assert!(g < 0.9 * b, "{region}: GDC avg {g} vs base {b}");
    }
    // S³-GDC: the expanded points enter with their confidence.
    let adhoc = runs
        .iter()
        .find(|r| r["expansion"] == "adhoc" && r["guidance"] == "gdc")
        .unwrap();
    assert!(
        adhoc["gdc"]["soft"].as_u64().unwrap() > 100_000,
        "{}",
        adhoc["gdc"]
    );
}

#[test]
fn slice_writes_six_slices_and_the_curves() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("slice");
    ok(&[
        "slice",
        "--row",
        "250",
        "--x",
        "400",
        "--expansion",
        "adhoc",
        "--out",
        s(&out),
    ]);
    for v in ["raw", "gsm", "s3"] {
        for k in ["cost", "aggregated"] {
            let p = out.join(format!("slice_{v}_{k}.png"));
            let img = image::open(&p).unwrap();
            assert_eq!((img.width(), img.height()), (741, 64), "{}", p.display());
        }
    }
    let csv = std::fs::read_to_string(out.join("curves.csv")).unwrap();
    let mut lines = csv.lines();
    assert!(lines
        .next()
        .unwrap()
        .starts_with("# row 250, x 400, gt_disparity"));
    assert_eq!(
        lines.next().unwrap(),
        "d,raw,raw_aggregated,gsm,gsm_aggregated,s3,s3_aggregated"
    );
    assert_eq!(lines.count(), 64);
}

#[test]
fn s3_expands_with_the_built_in_model_and_refuses_a_bad_one() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("s3");
    ok(&[
        "run",
        "--expansion",
        "s3",
        "--guidance",
        "none",
        "--no-stereo",
        "--s3-sample-rate",
        "0.5",
        "--out",
        s(&out),
    ]);
    let j = json(&out);
    let run = &j["runs"][0];
    assert_eq!(run["expansion"], "s3");
    let points = j["sparse"]["points"].as_u64().unwrap() as f64;
    let patches = run["expanded"]["patches"].as_u64().unwrap() as f64;
    assert!(
        (patches / points - 0.5).abs() < 0.01,
        "{patches} of {points}"
    );
    let density = run["expanded"]["density"].as_f64().unwrap();
    assert!(density > 0.5, "S³ covers {density}");
    assert_eq!(
        j["expand_params"]["methods"]["s3"]["sample_rate"].as_f64(),
        Some(0.5)
    );
    // A file that is not a model, and a model for another contract: exit 2, file named.
    let junk = d.path().join("junk.onnx");
    std::fs::write(&junk, b"definitely not protobuf").unwrap();
    let bad = |extra: &[&str], name: &str, needle: &str| {
        let o = d.path().join(name);
        let mut args = vec!["run", "--expansion", "s3", "--no-stereo", "--out", s(&o)];
        args.extend_from_slice(extra);
        expect_bad_input(&args, &o, needle);
    };
    bad(&["--s3-model", s(&junk)], "o1", "junk.onnx");
    bad(&["--s3-patch", "18"], "o2", "--s3-patch");
    bad(&["--s3-sample-rate", "0"], "o3", "--s3-sample-rate");
    // The spellings without the method's prefix still run (recorded commands), their errors
    // name today's flag, and --help lists only the prefixed ones.
    bad(&["--model", s(&junk)], "o4", "junk.onnx");
    bad(&["--patch", "18"], "o5", "--s3-patch");
    bad(&["--sample-rate", "0"], "o6", "--s3-sample-rate");
    let help = String::from_utf8_lossy(&ok(&["run", "--help"]).stdout).to_string();
    assert!(
        help.contains("--s3-sample-rate") && help.contains("--s3-model"),
        "{help}"
    );
    for old in ["--model ", "--patch ", "--sample-rate "] {
        assert!(
            !help.contains(&format!("  {old}")),
            "{old} in --help: {help}"
        );
    }
}

/// Without `--sample-rate` S³ runs at the model's own rate: every point for the built-in points
/// model, a quarter for a patch model, what `superdense.sample_rate` says where a model sets it
/// (a value outside (0, 1] is refused, naming the file); metrics.json records the rate.
#[test]
fn s3_runs_at_the_models_own_sample_rate() {
    use prost::Message;
    let d = tempfile::tempdir().unwrap();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let patch_model = root.join("assets/models/s3-b4.onnx");
    let bytes = std::fs::read(&patch_model).unwrap();
    let with_rate = |rate: &str, name: &str| {
        let mut proto = superdense::model::onnx::decode(&patch_model, &bytes).unwrap();
        proto
            .metadata_props
            .push(tract_onnx::pb::StringStringEntryProto {
                key: superdense::model::meta::SAMPLE_RATE.into(),
                value: rate.into(),
            });
        let f = d.path().join(name);
        std::fs::write(&f, proto.encode_to_vec()).unwrap();
        f
    };
    let half = with_rate("0.5", "half.onnx");
    let share = |model: Option<&Path>, name: &str| -> (f64, f64) {
        let out = d.path().join(name);
        let mut args = vec![
            "run",
            "--expansion",
            "s3",
            "--guidance",
            "none",
            "--no-stereo",
            "--out",
            s(&out),
        ];
        if let Some(m) = model {
            args.extend(["--s3-model", s(m)]);
        }
        ok(&args);
        let j = json(&out);
        assert!(j["expand_params"]["methods"]["s3"]["sample_rate"].is_null());
        let points = j["sparse"]["points"].as_u64().unwrap() as f64;
        let patches = j["runs"][0]["expanded"]["patches"].as_u64().unwrap() as f64;
        (
            patches / points,
            j["s3_model"]["sample_rate"].as_f64().unwrap(),
        )
    };
    assert_eq!(share(None, "builtin"), (1.0, 1.0));
    let (got, said) = share(Some(&patch_model), "patch");
    assert!((got - 0.25).abs() < 0.01 && said == 0.25, "{got} {said}");
    let (got, said) = share(Some(&half), "half");
    assert!((got - 0.5).abs() < 0.01 && said == 0.5, "{got} {said}");
    let bad = with_rate("2", "bad-rate.onnx");
    let o = d.path().join("never");
    expect_bad_input(
        &[
            "run",
            "--expansion",
            "s3",
            "--no-stereo",
            "--s3-model",
            s(&bad),
            "--out",
            s(&o),
        ],
        &o,
        "bad-rate.onnx",
    );
}

#[test]
fn sweep_writes_the_csv_and_the_plot() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("sweep");
    ok(&[
        "sweep",
        "--densities",
        "0.01,0.05",
        "--expansions",
        "none,s3",
        "--guidance",
        "gsm",
        "--scale",
        "0.5",
        "--out",
        s(&out),
    ]);
    let csv = std::fs::read_to_string(out.join("sweep.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 2 * 2, "{csv}");
    // The values, by their columns: each row at its requested density, S³ expanding beyond the
    // raw points, and more raw hints helping GSM.
    let head: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let col = |name: &str| head.iter().position(|h| *h == name).expect(name);
    let rows: Vec<Vec<&str>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    let num = |r: &Vec<&str>, name: &str| -> f64 { r[col(name)].parse().unwrap() };
    let row = |density: f64, method: &str| {
        rows.iter()
            .find(|r| {
                r[col("expansion")] == method && (num(r, "density") / density - 1.0).abs() < 0.1
            })
            .unwrap_or_else(|| panic!("no {method} row at {density}: {csv}"))
    };
    for d in [0.01, 0.05] {
        let (raw, s3) = (row(d, "none"), row(d, "s3"));
        assert_eq!(raw[col("guidance")], "gsm");
        assert!(
            (num(raw, "expanded_density") / num(raw, "density") - 1.0).abs() < 0.15,
            "{csv}"
        );
        assert!(
            num(s3, "expanded_density") > 5.0 * num(raw, "expanded_density"),
            "{csv}"
        );
        for r in [raw, s3] {
            let avg = num(r, "avg");
            assert!(avg > 0.0 && avg < 5.0, "{csv}");
        }
    }
    assert!(
        num(row(0.05, "none"), "avg") < num(row(0.01, "none"), "avg"),
        "{csv}"
    );
    assert!(num(row(0.05, "none"), "points") > 4.0 * num(row(0.01, "none"), "points"));
    let png = image::open(out.join("sweep.png")).unwrap();
    assert_eq!((png.width(), png.height()), (1520, 520));
    // Not a blank canvas: lines and text make many non-white pixels.
    let ink = png
        .to_rgb8()
        .pixels()
        .filter(|p| p.0 != [255, 255, 255])
        .count();
    assert!(ink > 20_000, "{ink}");
}

#[cfg(feature = "train")]
#[test]
fn train_writes_a_model_that_run_loads() {
    let d = tempfile::tempdir().unwrap();
    let model = d.path().join("tiny.onnx");
    let train = |out: &Path| {
        ok(&[
            "train",
            "--out",
            s(out),
            "--base",
            "4",
            "--steps",
            "6",
            "--scenes",
            "2",
            "--size",
            "96x64",
            "--max-disp",
            "16",
            "--max-patches",
            "16",
            "--val-scenes",
            "1",
        ])
    };
    train(&model);
    // The held-out scores are part of the training record.
    let bytes = std::fs::read(&model).unwrap();
    let proto = superdense::model::onnx::decode(&model, &bytes).unwrap();
    // The same command again gives the same weights, bit for bit (the record names the seed
    // and the command, so that the shipped models can be remade).
    let again = d.path().join("again.onnx");
    train(&again);
    let again_bytes = std::fs::read(&again).unwrap();
    let again_proto = superdense::model::onnx::decode(&again, &again_bytes).unwrap();
    let weights = |p: &tract_onnx::pb::ModelProto| -> Vec<(String, Vec<u8>)> {
        let g = p.graph.as_ref().unwrap();
        g.initializer
            .iter()
            .map(|t| (t.name.clone(), t.raw_data.clone()))
            .collect()
    };
    let (w1, w2) = (weights(&proto), weights(&again_proto));
    assert!(!w1.is_empty() && w1.iter().all(|(_, b)| !b.is_empty()));
    assert!(
        w1 == w2,
        "two runs of the same command trained different weights"
    );
    let info = superdense::model::onnx::check_contract(&model, &proto).unwrap();
    let val = info.prop(superdense::model::meta::VALIDATION).unwrap();
    assert!(
        val.contains("15.0 %: s3 ") && val.contains("2.0 %: s3 "),
        "{val}"
    );
    let out = d.path().join("r");
    ok(&[
        "run",
        "--expansion",
        "s3",
        "--s3-model",
        s(&model),
        "--guidance",
        "none",
        "--no-stereo",
        "--scale",
        "0.25",
        "--out",
        s(&out),
    ]);
    let report = json(&out);
    assert_eq!(report["runs"][0]["expansion"], "s3");
    // The report names the model and carries its training record.
    let rec = &report["s3_model"];
    assert!(
        rec["name"].as_str().unwrap().ends_with("tiny.onnx"),
        "{rec}"
    );
    let steps: usize = rec["metadata"]["superdense.steps"]
        .as_str()
        .unwrap()
        .parse()
        .unwrap();
    assert!((1..=6).contains(&steps), "{rec}");
    assert!(
        rec["metadata"]["superdense.validation"].is_string(),
        "{rec}"
    );
    // write_atomic's temporary sibling (.tiny.onnx.tmp-PID) is gone: only finished files stay.
    let left: Vec<String> = std::fs::read_dir(d.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with('.') || n.contains("tmp-") || n.contains("partial"))
        .collect();
    assert!(left.is_empty(), "left behind: {left:?}");
}

/// The points models (contract 2) through the user's doors: `train --arch enchead` (and
/// `enchead-rel`, with the nearer-point term) writes one, bit for bit again for the same
/// command, `run` expands every point with it, `--init` trains it further, and a patch-only
/// channel is refused by flag.
#[cfg(feature = "train")]
#[test]
fn train_writes_a_points_model_that_run_expands_at_rate_one() {
    use superdense::model::meta;
    for (arch, name, channels, rate) in [
        ("enchead", "enchead-k4", "r,g,b,nearest_value", None),
        (
            "enchead-rel",
            "enchead-k4-rel",
            "r,g,b,nearest_value,nearest_distance",
            Some("1"),
        ),
    ] {
        let d = tempfile::tempdir().unwrap();
        let train = |out: &Path, extra: &[&str]| {
            let mut args = vec![
                "train",
                "--arch",
                arch,
                "--out",
                s(out),
                "--steps",
                "8",
                "--scenes",
                "2",
                "--size",
                "96x64",
                "--max-disp",
                "16",
                "--max-patches",
                "16",
                "--val-scenes",
                "1",
            ];
            args.extend_from_slice(extra);
            ok(&args)
        };
        // `--step-rate` expands every point of a step, as a points model runs.
        let extra: Vec<&str> = rate.map(|r| vec!["--step-rate", r]).unwrap_or_default();
        let model = d.path().join("pts.onnx");
        train(&model, &extra);
        let again = d.path().join("again.onnx");
        train(&again, &extra);
        // The same weights bit for bit (the files differ only in the recorded --out).
        let weights = |p: &Path| -> Vec<(String, Vec<u8>)> {
            let bytes = std::fs::read(p).unwrap();
            let proto = superdense::model::onnx::decode(p, &bytes).unwrap();
            let g = proto.graph.unwrap();
            g.initializer
                .iter()
                .map(|t| (t.name.clone(), t.raw_data.clone()))
                .collect()
        };
        let (w1, w2) = (weights(&model), weights(&again));
        assert!(w1.iter().any(|(n, _)| n == "head.scalars"));
        assert!(
            w1 == w2,
            "two runs of the same command trained different weights"
        );
        let info = model_record(&model);
        assert_eq!(
            info.prop(meta::CONTRACT),
            Some(superdense::model::CONTRACT_POINTS)
        );
        assert_eq!(info.prop(meta::ARCH), Some(name));
        assert_eq!(info.prop(meta::CHANNELS), Some(channels));
        let recipe = info.prop(meta::RECIPE).unwrap_or_default();
        let want = format!("sample rate {},", rate.unwrap_or("U(0.1, 1.0)"));
        assert!(recipe.contains(&want), "{recipe}");
        let out = d.path().join("r");
        ok(&[
            "run",
            "--expansion",
            "s3",
            "--s3-model",
            s(&model),
            "--s3-sample-rate",
            "1",
            "--guidance",
            "none",
            "--no-stereo",
            "--scale",
            "0.25",
            "--out",
            s(&out),
        ]);
        let j = json(&out);
        assert_eq!(j["runs"][0]["expansion"], "s3");
        let e = &j["runs"][0]["expanded"];
        let sparse = j["sparse"]["density"].as_f64().unwrap();
        assert!(e["density"].as_f64().unwrap() >= 5.0 * sparse, "{e}");
        assert!(e["patches"].as_u64().unwrap() > 1000, "{e}");
        // Fine-tuning starts from the file's weights and keeps its network.
        let tuned = d.path().join("tuned.onnx");
        ok(&[
            "train",
            "--init",
            s(&model),
            "--out",
            s(&tuned),
            "--steps",
            "4",
            "--scenes",
            "2",
            "--size",
            "96x64",
            "--max-disp",
            "16",
            "--max-patches",
            "16",
            "--val-scenes",
            "1",
        ]);
        let t = model_record(&tuned);
        assert_eq!(t.prop(meta::ARCH), Some(name));
        assert!(t.prop(meta::FINE_TUNED_FROM).unwrap().ends_with("pts.onnx"));
    }
    let d = tempfile::tempdir().unwrap();
    let o = run(&[
        "train",
        "--arch",
        "enchead",
        "--channels",
        "r,g,b,radius",
        "--out",
        s(&d.path().join("x.onnx")),
        "--steps",
        "1",
    ]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(
        e.contains("--channels") && e.contains("nearest_value"),
        "{e}"
    );
}

/// The `superdense.*` record of a model file.
#[cfg(feature = "train")]
fn model_record(model: &Path) -> superdense::model::onnx::ModelInfo {
    let bytes = std::fs::read(model).unwrap();
    let proto = superdense::model::onnx::decode(model, &bytes).unwrap();
    superdense::model::onnx::check_contract(model, &proto).unwrap()
}

#[cfg(feature = "train")]
#[test]
fn train_fits_to_a_lidar_scan_without_ground_truth() {
    use superdense::model::meta;
    let Some(dir) = shared("kitti_object_000000") else {
        return;
    };
    let d = tempfile::tempdir().unwrap();
    let model = d.path().join("fitted.onnx");
    let o = ok(&[
        "train",
        "--self-supervised",
        s(&dir),
        "--scenes",
        "0",
        "--steps",
        "12",
        "--max-patches",
        "32",
        "--val-scenes",
        "1",
        "--out",
        s(&model),
    ]);
    let out = String::from_utf8_lossy(&o.stdout);
    // One table: every method on the same evaluation points, S³ before and after.
    let rows: Vec<Vec<String>> = out
        .lines()
        .filter(|l| l.starts_with("| ") && !l.starts_with("| method"))
        .map(|l| l.split('|').map(|c| c.trim().to_string()).collect())
        .collect();
    let names: Vec<&str> = rows.iter().map(|r| r[1].as_str()).collect();
    assert_eq!(
        names,
        [
            "nearest",
            "adhoc",
            "s3 before fitting (rate 1)",
            "s3 fitted (rate 1)"
        ],
        "{out}"
    );
    let total = rows[0][5].split(" of ").nth(1).unwrap().to_string();
    for r in &rows {
        let mae: f64 = r[2].parse().unwrap();
        let rmse: f64 = r[3].parse().unwrap();
        assert!(mae > 0.0 && rmse >= mae, "{out}");
        assert!(r[5].ends_with(&format!(" of {total}")), "{out}");
    }
    // About 10 % of the scan's ~20 000 points were kept apart.
    let total: usize = total.parse().unwrap();
    assert!((1000..4000).contains(&total), "{out}");
    // The record says what it was fitted on and from what.
    let info = model_record(&model);
    let from = info.prop(meta::FINE_TUNED_FROM).unwrap();
    assert!(
        from.contains("built-in") || from.contains("s3-b4"),
        "{from}"
    );
    let data = info.prop(meta::TRAINING_DATA).unwrap();
    assert!(
        data.contains("self-supervised scenes (no GT): kitti_object_000000"),
        "{data}"
    );
    // From the built-in points model the fit runs without the correctness term (fit_bce); from
    // a patch model with it.
    assert!(!info.prop(meta::LOSS).unwrap().contains("BCE"));
    assert_eq!(
        superdense::learn::train::fit_bce(&superdense::learn::train::Init::File(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/models/s3-b4.onnx")
        )),
        1.0
    );
}

#[cfg(feature = "train")]
#[test]
fn train_on_real_frames_records_the_split_and_refuses_an_unknown_validation_frame() {
    use superdense::model::meta;
    let Some(mb) = shared("middlebury_2001_2003") else {
        return;
    };
    let d = tempfile::tempdir().unwrap();
    let model = d.path().join("real.onnx");
    let args = |val: &'static str, out: &Path| -> Vec<String> {
        [
            "train",
            "--real",
            s(&mb),
            "--val-frames",
            val,
            "--scenes",
            "1",
            "--size",
            "96x64",
            "--max-disp",
            "16",
            "--steps",
            "4",
            "--max-patches",
            "16",
            "--val-scenes",
            "1",
            "--out",
            s(out),
        ]
        .iter()
        .map(|a| a.to_string())
        .collect()
    };
    let a = args("teddy", &model);
    ok(&a.iter().map(String::as_str).collect::<Vec<_>>());
    let info = model_record(&model);
    let split = info.prop(meta::SPLIT).unwrap();
    assert_eq!(
        split,
        "train: middlebury_2001_2003/cones, middlebury_2001_2003/tsukuba, \
         middlebury_2001_2003/venus; validation: middlebury_2001_2003/teddy"
    );
    let val = info.prop(meta::VALIDATION).unwrap();
    assert!(val.contains("middlebury_2001_2003 15.0 %: s3 "), "{val}");
    // With real frames the same command still trains the same weights, bit for bit.
    let again = d.path().join("again.onnx");
    let a = args("teddy", &again);
    ok(&a.iter().map(String::as_str).collect::<Vec<_>>());
    let weights = |p: &Path| {
        let bytes = std::fs::read(p).unwrap();
        let proto = superdense::model::onnx::decode(p, &bytes).unwrap();
        let g = proto.graph.unwrap();
        g.initializer
            .into_iter()
            .map(|t| (t.name, t.raw_data))
            .collect::<Vec<_>>()
    };
    assert!(
        weights(&model) == weights(&again),
        "two runs trained different weights"
    );
    let bad = d.path().join("bad.onnx");
    let a = args("teddy,nosuch", &bad);
    let o = run(&a.iter().map(String::as_str).collect::<Vec<_>>());
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("--val-frames") && err.contains("nosuch"),
        "{err}"
    );
    assert!(!bad.exists());
}

#[test]
fn bench_times_s3_at_every_requested_batch_and_refuses_batch_0() {
    let o = ok(&[
        "bench",
        "--what",
        "s3",
        "--repeat",
        "1",
        "--s3-bench-batch",
        "4,32",
        "--s3-rates",
        "0.05",
    ]);
    let text = String::from_utf8_lossy(&o.stdout);
    // The end-to-end expansion: one row per (model, rate), every chosen point expanded.
    let expand: Vec<Vec<&str>> = text
        .lines()
        .filter(|l| l.starts_with(&format!("| {} |", superdense::expand::s3::BUILTIN_LABEL)))
        .map(|l| l.split('|').map(str::trim).collect())
        .collect();
    assert_eq!(expand.len(), 1, "{text}");
    let (done, of): (f64, f64) = (expand[0][3].parse().unwrap(), expand[0][4].parse().unwrap());
    assert!((done - 0.05 * of).abs() <= 1.0, "{text}");
    assert!(expand[0][6].parse::<f64>().unwrap() > 0.0, "{text}");
    // One row per (model, batch): the built-in model at 4 and at 32 patches per call.
    let rows: Vec<Vec<&str>> = text
        .lines()
        .filter(|l| l.starts_with(&format!("| {} (", superdense::expand::s3::BUILTIN_LABEL)))
        .map(|l| l.split('|').map(str::trim).collect())
        .collect();
    assert_eq!(rows.len(), 2, "{text}");
    assert_eq!((rows[0][5], rows[1][5]), ("4", "32"), "{text}");
    for r in &rows {
        let ms: f64 = r[7].parse().expect("ms per patch");
        assert!(ms > 0.0 && ms.is_finite(), "{text}");
    }
    let d = tempfile::tempdir().unwrap();
    expect_bad_input(
        &["bench", "--what", "s3", "--s3-bench-batch", "16,0"],
        &d.path().join("none"),
        "--s3-bench-batch",
    );
}

/// `bench --what stereo` keeps to --mem-budget: over it, only the streamed matcher is timed
/// (with a note saying why) and the process stays far below the whole volume; within it, the
/// whole-volume rows are there too.
#[test]
fn bench_keeps_to_the_memory_budget() {
    let o = ok(&[
        "bench",
        "--what",
        "stereo",
        "--repeat",
        "1",
        "--mem-budget",
        "100M",
    ]);
    let text = String::from_utf8_lossy(&o.stdout);
    let rows = |t: &str, what: &str| t.lines().filter(|l| l.contains(what)).count();
    assert_eq!(rows(&text, "| stereo streamed matcher"), 1, "{text}");
    assert_eq!(rows(&text, "| stereo full matcher"), 0, "{text}");
    assert_eq!(rows(&text, "| stereo SGM aggregation"), 0, "{text}");
    assert!(
        text.contains("whole-volume stereo rows skipped") && text.contains("--mem-budget 100 MiB"),
        "{text}"
    );
    // The process's own peak (Linux), within the budget it was given.
    if let Some(line) = text.lines().find(|l| l.starts_with("peak resident memory")) {
        let mib: f64 = line
            .trim_end_matches(" MiB")
            .rsplit(' ')
            .next()
            .and_then(|v| v.parse().ok())
            .expect("peak MiB");
        assert!(mib <= 100.0, "{text}");
    }
    let o = ok(&["bench", "--what", "stereo", "--repeat", "1"]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert_eq!(rows(&text, "| stereo full matcher"), 1, "{text}");
    assert_eq!(rows(&text, "| stereo streamed matcher"), 1, "{text}");
    assert!(!text.contains("skipped"), "{text}");
}

/// A pair that does not fit the memory budget even streamed is refused before anything is
/// written (exit 2, naming the flag and the size); a budget below the whole volume but above the
/// streamed matcher's runs and reports the same base D.
#[test]
fn a_pair_over_the_memory_budget_is_refused_and_a_tight_one_streams() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("refused");
    expect_bad_input(
        &[
            "run",
            "--expansion",
            "none",
            "--mem-budget",
            "10M",
            "--out",
            s(&out),
        ],
        &out,
        "--mem-budget",
    );
    expect_bad_input(
        &["run", "--mem-budget", "lots", "--out", s(&out)],
        &out,
        "lots",
    );
    let full = d.path().join("full");
    let streamed = d.path().join("streamed");
    let whole = ok(&["run", "--expansion", "none", "--out", s(&full)]);
    let tight = ok(&[
        "run",
        "--expansion",
        "none",
        "--mem-budget",
        "100M",
        "--out",
        s(&streamed),
    ]);
    let base = |p: &Path| json(p)["base"]["metrics"]["all"].clone();
    assert_eq!(base(&full), base(&streamed));
    assert!(base(&full)["avg"].as_f64().is_some());
    // The streamed run says so, and names the one-pass path set; the whole-volume run does not.
    let said = |o: &std::process::Output| String::from_utf8_lossy(&o.stderr).to_string();
    assert!(
        said(&tight).contains("the matcher streams") && said(&tight).contains("--paths 5"),
        "{}",
        said(&tight)
    );
    assert!(!said(&whole).contains("streams"), "{}", said(&whole));
    // With 5 paths it streams too, with its own base D.
    let five = d.path().join("five");
    let o = ok(&[
        "run",
        "--expansion",
        "none",
        "--mem-budget",
        "100M",
        "--paths",
        "5",
        "--out",
        s(&five),
    ]);
    assert!(said(&o).contains("the matcher streams") && !said(&o).contains("--paths 5"));
    assert_ne!(base(&five), base(&full));
    expect_bad_input(
        &["run", "--paths", "6", "--out", s(&out)],
        &out,
        "4, 5 or 8",
    );
}

/// A write that fails midway (the file-size limit reached while writing: EFBIG, the signal that
/// would kill the process ignored) exits 1, names the file, and leaves no output folder and no
/// staged files behind.
#[test]
fn a_write_that_fails_midway_exits_1_and_leaves_nothing() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("run");
    let o = std::process::Command::new("sh")
        .arg("-c")
        .arg(r#"trap '' XFSZ; ulimit -f 16; exec "$@""#)
        .arg("sh")
        .arg(env!("CARGO_BIN_EXE_superdense"))
        .args([
            "run",
            "--expansion",
            "adhoc",
            "--no-stereo",
            "--scale",
            "0.5",
        ])
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("cannot write"), "{err}");
    let left: Vec<_> = std::fs::read_dir(d.path()).unwrap().collect();
    assert!(left.is_empty(), "left behind: {left:?}\n{err}");
}

/// GDC with exact hints (32 scan lines of the sample's GT): neither its Avg nor its bad-3
/// rises over the matcher's (before the leash 1.206 → 1.211 px; with it 1.111 px but bad-3
/// 5.54 → 5.80 %; with the relocation of far hints 1.072 px / 5.41 %), and the hint pixels keep
/// their exact values (the error summed over all pixels equals the sum away from the hints).
#[test]
fn gdc_with_exact_scan_lines_does_not_raise_the_error() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("gdc");
    ok(&[
        "run",
        "--sample",
        "lines:32",
        "--expansion",
        "none",
        "--guidance",
        "gdc",
        "--out",
        s(&out),
    ]);
    let j = json(&out);
    let base = j["base"]["metrics"]["all"]["avg"].as_f64().unwrap();
    let m = &j["runs"][0]["metrics"];
    let avg = m["all"]["avg"].as_f64().unwrap();
    assert!(avg < base, "GDC Avg {avg} over the matcher's {base}");
    let base3 = j["base"]["metrics"]["all"]["bad3"].as_f64().unwrap();
    let bad3 = m["all"]["bad3"].as_f64().unwrap();
    assert!(bad3 < base3, "GDC bad-3 {bad3} over the matcher's {base3}");
    let relocated = j["runs"][0]["gdc"]["relocated"].as_u64().unwrap();
    assert!(relocated > 0, "no hint relocated");
    let sum = |r: &str| m[r]["avg"].as_f64().unwrap() * m[r]["count"].as_f64().unwrap();
    assert!(m["all"]["count"].as_u64() > m["noguide"]["count"].as_u64());
    let at_hints = sum("all") - sum("noguide");
    assert!(
        at_hints.abs() < 1e-3 * sum("all"),
        "error at the exact hints: {at_hints}"
    );
}

/// Every integer flag of the commands that compute on a scene, at 0, 1 and its type's largest
/// value, through the CLI's own parser and the binary (a build with overflow checks, so a
/// wrap is a panic): each run ends with a result or a clear error (exit 0 or 2; `eval`: frames
/// that failed with their reasons, 10 + n), never an internal error, a panic, a signal, or a
/// run that does not end, and within 8 GiB.
#[test]
fn every_integer_flag_at_its_extremes_gives_a_result_or_a_clear_error() {
    use clap::CommandFactory;
    use std::any::TypeId;
    use std::time::{Duration, Instant};
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("o");
    let o = s(&out);
    let sd = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/sample");
    let csv = d.path().join("frames.csv");
    std::fs::write(
        &csv,
        format!(
            "id,left,right,gt,calib,scale\nf0,{l},{r},{g},{c},0.1\n",
            l = sd.join("motorcycle_left.png").display(),
            r = sd.join("motorcycle_right.png").display(),
            g = sd.join("motorcycle_disp.npz").display(),
            c = sd.join("calib.txt").display(),
        ),
    )
    .unwrap();
    let m = s(&csv);
    let tiny = ["--scale", "0.1"];
    // Each command with what it needs to run at all (the flag under test comes last and
    // overrides a value given here).
    let commands: Vec<(&str, Vec<&str>)> = vec![
        ("compare", [&tiny[..], &["--out", o]].concat()),
        (
            "run",
            [
                &tiny[..],
                &["--expansion", "s3", "--guidance", "gdc", "--out", o],
            ]
            .concat(),
        ),
        (
            "explain",
            [&tiny[..], &["--x", "5", "--y", "5", "--out", o]].concat(),
        ),
        ("slice", [&tiny[..], &["--row", "5", "--out", o]].concat()),
        (
            "eval",
            vec![m, "--expansions", "none,adhoc", "--seeds", "0", "--out", o],
        ),
    ];
    let big = "18446744073709551615";
    let window = format!("{big}x{big}");
    let ints: [(TypeId, [&str; 3]); 8] = [
        (TypeId::of::<u8>(), ["0", "1", "255"]),
        (TypeId::of::<u16>(), ["0", "1", "65535"]),
        (TypeId::of::<u32>(), ["0", "1", "4294967295"]),
        (TypeId::of::<i32>(), ["0", "1", "2147483647"]),
        (TypeId::of::<u64>(), ["0", "1", big]),
        (TypeId::of::<i64>(), ["0", "1", "9223372036854775807"]),
        (TypeId::of::<usize>(), ["0", "1", big]),
        // WxH windows (`--census`).
        (TypeId::of::<(usize, usize)>(), ["0x0", "1x1", &window]),
    ];
    let cli = superdense::cli::Cli::command();
    let mut cases: Vec<Vec<String>> = Vec::new();
    for (name, base) in &commands {
        let sub = cli.find_subcommand(name).unwrap();
        for arg in sub.get_arguments() {
            let Some(long) = arg.get_long() else { continue };
            let t = arg.get_value_parser().type_id();
            let Some((_, values)) = ints.iter().find(|(id, _)| t == *id) else {
                continue;
            };
            let flag = format!("--{long}");
            for v in values {
                let mut args: Vec<String> = vec![name.to_string()];
                // The flag's value here replaces the base's.
                let mut it = base.iter();
                while let Some(a) = it.next() {
                    if *a == flag {
                        it.next();
                    } else {
                        args.push(a.to_string());
                    }
                }
                args.extend([flag.clone(), v.to_string()]);
                cases.push(args);
            }
        }
    }
    assert!(
        cases.len() > 60,
        "{} cases: the flags were not found",
        cases.len()
    );
    let failures = std::sync::Mutex::new(Vec::<String>::new());
    let next = std::sync::atomic::AtomicUsize::new(0);
    std::thread::scope(|scope| {
        for t in 0..2 {
            let (cases, failures, next) = (&cases, &failures, &next);
            scope.spawn(move || loop {
                let i = next.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                let Some(args) = cases.get(i) else { break };
                // Each case its own output folder.
                let args: Vec<String> = args
                    .iter()
                    .map(|a| {
                        if a == o {
                            format!("{o}-{t}-{i}")
                        } else {
                            a.clone()
                        }
                    })
                    .collect();
                let mut child = std::process::Command::new("sh")
                    .arg("-c")
                    .arg("ulimit -v 8388608; exec \"$@\"")
                    .arg("sh")
                    .arg(env!("CARGO_BIN_EXE_superdense"))
                    .args(&args)
                    .stdout(std::process::Stdio::null())
                    .stderr(std::process::Stdio::piped())
                    .spawn()
                    .unwrap();
                let t0 = Instant::now();
                let status = loop {
                    if let Some(st) = child.try_wait().unwrap() {
                        break Some(st);
                    }
                    if t0.elapsed() > Duration::from_secs(120) {
                        let _ = child.kill();
                        let _ = child.wait();
                        break None;
                    }
                    std::thread::sleep(Duration::from_millis(20));
                };
                let mut err = String::new();
                if let Some(mut e) = child.stderr.take() {
                    use std::io::Read;
                    let _ = e.read_to_string(&mut err);
                }
                let last = err
                    .lines()
                    .filter(|l| l.starts_with("error"))
                    .last()
                    .unwrap_or("")
                    .to_string();
                let verdict = match status.map(|s| s.code()) {
                    None => Some("did not end in 120 s".to_string()),
                    Some(None) => Some("killed by a signal".to_string()),
                    Some(Some(0)) => None,
                    Some(Some(2)) if !last.is_empty() => None,
                    // `eval`: frames that failed, each with its reason in the summary.
                    Some(Some(c)) if args[0] == "eval" && (11..=110).contains(&c) => None,
                    Some(Some(c)) => Some(format!("exit {c}")),
                };
                eprintln!(
                    "{:?}: {} {}",
                    &args[args.len() - 2..],
                    verdict.as_deref().unwrap_or("ok"),
                    last
                );
                if let Some(v) = verdict {
                    failures
                        .lock()
                        .unwrap()
                        .push(format!("{}: {v}: {last}", args.join(" ")));
                }
            });
        }
    });
    let failures = failures.into_inner().unwrap();
    assert!(
        failures.is_empty(),
        "{} of {} cases:\n{}",
        failures.len(),
        cases.len(),
        failures.join("\n")
    );
}

/// `--version` names the version, the commit the binary was built from and the built-in
/// model's hash, and every `metrics.json` records the same.
#[test]
fn the_version_names_commit_and_model_and_metrics_json_records_them() {
    let o = ok(&["--version"]);
    let line = String::from_utf8_lossy(&o.stdout).trim().to_string();
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("v");
    ok(&[
        "run",
        "--scale",
        "0.2",
        "--expansion",
        "nearest",
        "--out",
        s(&out),
    ]);
    let b = &json(&out)["superdense"];
    let (version, commit, model) = (
        b["version"].as_str().unwrap(),
        b["commit"].as_str().unwrap(),
        b["model"].as_str().unwrap(),
    );
    assert_eq!(version, env!("CARGO_PKG_VERSION"));
    assert!(
        commit == "unknown"
            || (commit.len() == 12 && commit.chars().all(|c| c.is_ascii_hexdigit())),
        "{commit}"
    );
    assert!(
        model.contains("s3-pts-rel") && model.contains("fnv1a64:"),
        "{model}"
    );
    assert_eq!(
        line,
        format!("superdense {version} (commit {commit}, model {model})")
    );
}
