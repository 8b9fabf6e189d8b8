//! `superdense eval` as a user runs it: a dataset from a manifest of the committed sample
//! (real Middlebury 2014 data at several sizes), killed and resumed, sharded and merged, with a
//! bad frame; and the shared real datasets by their folders when present.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

mod common;
use common::{bin, ok, run, s};

fn sample_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/sample")
}

/// A manifest of the sample at `scales` (each row a frame), written into `dir`.
fn manifest(dir: &Path, scales: &[f64], bad: bool) -> PathBuf {
    let sd = sample_dir();
    let mut text = String::from("id,left,right,gt,calib,scale\n");
    for (i, sc) in scales.iter().enumerate() {
        text += &format!(
            "f{i},{l},{r},{g},{c},{sc}\n",
            l = sd.join("motorcycle_left.png").display(),
            r = sd.join("motorcycle_right.png").display(),
            g = sd.join("motorcycle_disp.npz").display(),
            c = sd.join("calib.txt").display(),
        );
    }
    if bad {
        // Half a PNG: the frame fails, the others go on.
        let bytes = std::fs::read(sd.join("motorcycle_left.png")).unwrap();
        let cut = dir.join("cut.png");
        std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
        text += &format!(
            "zbroken,{},,{},,0.3\n",
            cut.display(),
            sd.join("motorcycle_disp.npz").display()
        );
    }
    let p = dir.join("frames.csv");
    std::fs::write(&p, text).unwrap();
    p
}

const FAST: [&str; 6] = [
    "--expansions",
    "none,nearest,adhoc",
    "--guidance",
    "none,output,gsm",
    "--seeds",
    "0,1",
];

/// `eval M --out OUT` with a method set (`FAST`, `TINY`) and `extra` flags.
fn eval_with<'a>(set: &[&'a str], m: &'a Path, out: &'a Path, extra: &[&'a str]) -> Vec<&'a str> {
    let mut v = vec!["eval", s(m), "--out", s(out)];
    v.extend(set);
    v.extend(extra);
    v
}

fn eval_args<'a>(m: &'a Path, out: &'a Path, extra: &[&'a str]) -> Vec<&'a str> {
    eval_with(&FAST, m, out, extra)
}

/// The summary files, which must not depend on how the run was split.
fn summary(dir: &Path) -> Vec<String> {
    [
        "summary.md",
        "summary.csv",
        "summary.tex",
        "paired.md",
        "paired.csv",
        "confidence.md",
        "confidence.csv",
        "confidence_curves.csv",
    ]
    .iter()
    .map(|f| std::fs::read_to_string(dir.join(f)).unwrap_or_else(|e| panic!("{f}: {e}")))
    .collect()
}

fn frame_files(dir: &Path) -> usize {
    std::fs::read_dir(dir.join("frames"))
        .map(|r| {
            r.flatten()
                .filter(|e| !e.file_name().to_string_lossy().starts_with('.'))
                .count()
        })
        .unwrap_or(0)
}

#[test]
fn killed_and_resumed_gives_the_summary_of_one_run() {
    let d = tempfile::tempdir().unwrap();
    let scales = [0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5, 0.55];
    let m = manifest(d.path(), &scales, false);
    let whole = d.path().join("whole");
    ok(&eval_args(&m, &whole, &[]));
    let text = std::fs::read_to_string(whole.join("summary.csv")).unwrap();
    // 8 frames, every method has them all; base + 3 expansions × 3 guidances, 5 metrics each.
    assert_eq!(text.lines().count(), 1 + (1 + 9) * 5, "{text}");
    assert!(
        text.lines()
            .skip(1)
            .all(|l| l.split(',').nth(5) == Some("8")),
        "{text}"
    );
    assert_eq!(
        std::fs::read_to_string(whole.join("frames.jsonl"))
            .unwrap()
            .lines()
            .count(),
        8 * 2 * (1 + 9)
    );

    // Killed as soon as the first frame is stored.
    let killed = d.path().join("killed");
    let mut child = bin()
        .args(eval_args(&m, &killed, &[]))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while frame_files(&killed) == 0 && t0.elapsed() < Duration::from_secs(120) {
        std::thread::sleep(Duration::from_millis(10));
    }
    child.kill().unwrap();
    let status = child.wait().unwrap();
    let stored = frame_files(&killed);
    eprintln!(
        "killed: {} with {stored} of {} frames stored",
        !status.success(),
        scales.len()
    );
    if !status.success() {
        assert!(
            stored >= 1 && stored < scales.len(),
            "{stored} frames stored"
        );
        // Nothing half-written: every stored frame parses (the summary is not written yet).
        assert!(!killed.join("summary.csv").exists());
    }
    // Without --resume the folder is refused; with it, the rest is evaluated.
    let o = run(&eval_args(&m, &killed, &[]));
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--resume"));
    let o = ok(&eval_args(&m, &killed, &["--resume"]));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("already done") || status.success(), "{err}");
    assert_eq!(summary(&killed), summary(&whole));
    // Resuming with other settings is refused by name.
    let o = run(&eval_args(
        &m,
        &killed,
        &["--resume", "--adhoc-threshold", "40"],
    ));
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("other settings") && err.contains("adhoc") && err.contains("40"),
        "{err}"
    );
    // So is one with other frame settings.
    let o = run(&eval_args(&m, &killed, &["--resume", "--max-disp", "40"]));
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("frames.max_disp"), "{err}");
}

#[test]
fn three_shards_merged_give_the_summary_of_one_run_and_a_bad_frame_is_counted() {
    let d = tempfile::tempdir().unwrap();
    let m = manifest(d.path(), &[0.2, 0.25, 0.3, 0.35, 0.4], true);
    let whole = d.path().join("whole");
    let o = run(&eval_args(&m, &whole, &["--jobs", "2"]));
    // One frame of six failed: exit code 10 + 1, the others evaluated.
    assert_eq!(
        o.status.code(),
        Some(11),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let md = std::fs::read_to_string(whole.join("summary.md")).unwrap();
    assert!(
        md.contains("Failed frames (1)") && md.contains("cut.png"),
        "{md}"
    );
    // AUSE and ECE over the five good frames, per expansion, with intervals.
    let conf = std::fs::read_to_string(whole.join("confidence.csv")).unwrap();
    let row = conf
        .lines()
        .find(|l| l.starts_with("f,adhoc,ause_avg,") || l.contains(",adhoc,ause_avg,"))
        .unwrap_or_else(|| panic!("{conf}"));
    let cells: Vec<&str> = row.split(',').collect();
    assert_eq!(cells[3], "5", "{row}");
    let (lo, mean, hi): (f64, f64, f64) = (
        cells[5].parse().unwrap(),
        cells[4].parse().unwrap(),
        cells[6].parse().unwrap(),
    );
    assert!(lo <= mean && mean <= hi && mean > 0.0, "{row}");
    let curves = std::fs::read_to_string(whole.join("confidence_curves.csv")).unwrap();
    assert!(
        curves
            .lines()
            .any(|l| l.contains(",nearest,edge_error,-3,")),
        "{curves}"
    );
    let mut shards = Vec::new();
    for k in 1..=3 {
        let dir = d.path().join(format!("shard{k}"));
        let shard = format!("{k}/3");
        let o = run(&eval_args(&m, &dir, &["--shard", &shard]));
        // Frame i goes to shard i mod 3 + 1: the broken frame (the sixth) is in shard 3.
        assert_eq!(
            o.status.code(),
            Some(if k == 3 { 11 } else { 0 }),
            "shard {k}"
        );
        assert_eq!(frame_files(&dir), 2, "shard {k}");
        shards.push(dir);
    }
    let merged = d.path().join("merged");
    let mut args = vec!["eval", "merge"];
    args.extend(shards.iter().map(|p| s(p)));
    args.extend(["--out", s(&merged)]);
    ok(&args);
    assert_eq!(summary(&merged), summary(&whole));
    // Shards of other settings do not merge.
    let other = d.path().join("other");
    ok(&[
        "eval",
        s(&m),
        "--out",
        s(&other),
        "--expansions",
        "none",
        "--seeds",
        "0",
        "--frames",
        "f0",
    ]);
    let o = run(&[
        "eval",
        "merge",
        s(&shards[0]),
        s(&other),
        "--out",
        s(&d.path().join("x")),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("other settings"));
}

const TINY: [&str; 6] = [
    "--expansions",
    "none,nearest",
    "--guidance",
    "none",
    "--seeds",
    "0",
];

fn tiny<'a>(m: &'a Path, out: &'a Path, extra: &[&'a str]) -> Vec<&'a str> {
    eval_with(&TINY, m, out, extra)
}

/// Exit 2, with every word in the message.
fn refused(args: &[&str], words: &[&str]) {
    let o = run(args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
    for w in words {
        assert!(err.contains(w), "{w:?} not in: {err}");
    }
}

/// A folder holds one evaluation: `--resume` with another dataset or shard, a record of a
/// frame the dataset does not have, two folders with different results for one frame and a
/// folder merged with itself are all refused, naming what differs.
#[test]
fn resume_and_merge_refuse_what_does_not_belong() {
    let d = tempfile::tempdir().unwrap();
    let (one, two) = (d.path().join("one"), d.path().join("two"));
    std::fs::create_dir_all(&one).unwrap();
    std::fs::create_dir_all(&two).unwrap();
    // Two datasets of one name ("frames"), other images behind the same frame ids.
    let m1 = manifest(&one, &[0.2, 0.25], false);
    let m2 = manifest(&two, &[0.3], false);
    let a = d.path().join("a");
    ok(&tiny(&m1, &a, &[]));
    let summary_a = summary(&a);
    refused(
        &tiny(&m2, &a, &["--resume"]),
        &["--resume", "dataset frames", "two"],
    );

    // Another shard.
    let sh = d.path().join("sh");
    ok(&tiny(&m1, &sh, &["--shard", "1/2"]));
    refused(
        &tiny(&m1, &sh, &["--resume", "--shard", "2/2"]),
        &["shard 1/2 there, shard 2/2 now"],
    );

    // A record of a frame the dataset does not have, put into frames/ by hand.
    let rec = std::fs::read_dir(a.join("frames"))
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .find(|p| p.extension().is_some_and(|x| x == "json"))
        .unwrap();
    let mut v: serde_json::Value = serde_json::from_slice(&std::fs::read(&rec).unwrap()).unwrap();
    v["frame"] = "f9".into();
    let stray = a.join("frames").join("stray.json");
    std::fs::write(&stray, serde_json::to_vec(&v).unwrap()).unwrap();
    refused(&tiny(&m1, &a, &["--resume"]), &["stray.json", "\"f9\""]);
    refused(
        &["eval", "merge", s(&a), "--out", s(&d.path().join("m0"))],
        &["stray.json"],
    );
    std::fs::remove_file(&stray).unwrap();
    // The other dataset's record of f0, under the very name of a's.
    let c = d.path().join("c");
    ok(&tiny(&m2, &c, &[]));
    let theirs = std::fs::read_dir(c.join("frames"))
        .unwrap()
        .flatten()
        .next()
        .unwrap()
        .path();
    let ours = a.join("frames").join(theirs.file_name().unwrap());
    let kept = std::fs::read(&ours).unwrap();
    std::fs::copy(&theirs, &ours).unwrap();
    refused(
        &tiny(&m1, &a, &["--resume"]),
        &[s(&ours), "another dataset behind the name frames"],
    );
    std::fs::write(&ours, kept).unwrap();
    ok(&tiny(&m1, &a, &["--resume"]));
    assert_eq!(summary(&a), summary_a);

    // The same manifest file with another image behind f0: another result for frames/f0.
    let b = d.path().join("b");
    let m1b = manifest(&one, &[0.3, 0.25], false);
    assert_eq!(m1, m1b);
    ok(&tiny(&m1b, &b, &[]));
    let merged = d.path().join("merged");
    refused(
        &["eval", "merge", s(&a), s(&b), "--out", s(&merged)],
        &["another result for frame frames/f0"],
    );
    assert!(!merged.join("summary.md").exists());
    // A folder named twice.
    refused(
        &["eval", "merge", s(&a), s(&a), "--out", s(&merged)],
        &["named twice"],
    );
    // One folder merged alone is itself: same summary, same counts.
    ok(&["eval", "merge", s(&a), "--out", s(&merged)]);
    assert_eq!(summary(&merged), summary_a);
    let m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(merged.join("eval.json")).unwrap()).unwrap();
    assert_eq!(m["datasets"][0]["frames"], 2, "{m}");
    assert_eq!(
        m["datasets"][0]["frame_ids"],
        serde_json::json!(["f0", "f1"]),
        "{m}"
    );
}

/// The shared real sets by their folders alone: the stereo scenes under GSM, the RGB-D frames
/// with depth metrics, the KITTI object frame (no GT) recorded as failed.
#[test]
fn shared_datasets_evaluate_by_their_folders() {
    let (Some(mb), Some(nyu), Some(obj)) = (
        common::shared("middlebury_2001_2003"),
        common::shared("nyu_depth_v2_mini"),
        common::shared("kitti_object_000000"),
    ) else {
        return;
    };
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("e");
    let o = run(&[
        "eval",
        s(&mb),
        s(&nyu),
        s(&obj),
        "--frames",
        "[ct]*",
        "--out",
        s(&out),
        "--expansions",
        "nearest,adhoc",
        "--seeds",
        "0",
        "--scale",
        "0.5",
    ]);
    // nyu's ids (image_N) do not match the glob; the object frame (000000) neither: the four
    // Middlebury scenes but venus.
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    assert!(
        csv.contains("middlebury_2001_2003,all,gsm,adhoc,avg,3,"),
        "{csv}"
    );
    let out2 = d.path().join("e2");
    let o = run(&[
        "eval",
        s(&nyu),
        s(&obj),
        "--out",
        s(&out2),
        "--expansions",
        "nearest",
        "--seeds",
        "0",
        "--sample",
        "uniform:0.02",
        "--frames",
        "image_[01]",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = std::fs::read_to_string(out2.join("summary.csv")).unwrap();
    assert!(
        csv.contains("nyu_depth_v2_mini,all,none,nearest,mae,2,"),
        "{csv}"
    );
    let o = run(&[
        "eval",
        s(&obj),
        "--out",
        s(&d.path().join("e3")),
        "--expansions",
        "nearest",
        "--seeds",
        "0",
    ]);
    assert_eq!(
        o.status.code(),
        Some(11),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let md = std::fs::read_to_string(d.path().join("e3/summary.md")).unwrap();
    assert!(md.contains("no ground truth"), "{md}");
}

/// An RGB-D set has no D of its own: `--base-dir` gives one per frame, and output guidance runs
/// and is scored against it. Here D is the GT 8 % too far — a stand-in for a monocular network's
/// estimate — and guiding it with the 15 % signal must bring it closer.
#[test]
fn rgbd_frames_take_a_base_estimate_from_base_dir() {
    let Some(nyu) = common::shared("nyu_depth_v2_mini") else {
        return;
    };
    let d = tempfile::tempdir().unwrap();
    let bases = d.path().join("bases");
    std::fs::create_dir(&bases).unwrap();
    for id in ["image_0", "image_1"] {
        let spec = superdense::scene::SceneSpec {
            left: Some(nyu.join(format!("{id}.png"))),
            gt: Some(nyu.join(format!("depth_{}.png", &id[6..]))),
            gt_scale: Some(1000.0),
            gt_kind: superdense::scene::Representation::Depth,
            ..Default::default()
        };
        let gt = superdense::scene::load_scene(&spec).unwrap().gt.unwrap();
        let far = gt.map_valid(|v| v * 1.08);
        superdense::scene::formats::write_map(&bases.join(format!("{id}.npy")), &far).unwrap();
    }
    let out = d.path().join("e");
    let o = run(&[
        "eval",
        s(&nyu),
        "--base-dir",
        s(&bases),
        "--frames",
        "image_[01]",
        "--out",
        s(&out),
        "--expansions",
        "nearest",
        "--seeds",
        "0",
        "--scale",
        "0.5",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    let mae = |g: &str, e: &str| -> f64 {
        let key = format!("nyu_depth_v2_mini,all,{g},{e},mae,2,");
        let line = csv
            .lines()
            .find(|l| l.starts_with(&key))
            .unwrap_or_else(|| panic!("{key}\n{csv}"));
        line.split(',').nth(7).unwrap().parse().unwrap()
    };
    let (base, guided) = (mae("base", "–"), mae("output", "nearest"));
    assert!(
        base > 0.1 && guided < 0.5 * base,
        "base {base} guided {guided}"
    );
    // A frame without a base file fails by the name it looked for.
    let o = run(&[
        "eval",
        s(&nyu),
        "--base-dir",
        s(&bases),
        "--frames",
        "image_2",
        "--out",
        s(&d.path().join("e2")),
        "--expansions",
        "nearest",
        "--seeds",
        "0",
        "--scale",
        "0.5",
    ]);
    assert_eq!(o.status.code(), Some(11));
    let md = std::fs::read_to_string(d.path().join("e2/summary.md")).unwrap();
    assert!(md.contains("image_2.pfm"), "{md}");
}

/// `--region matched`: under guidance `none` every expansion is read at the coverage of the
/// one covering least (ad-hoc here; `none`, the bare points, does not count), over its most
/// confident pixels. Ad-hoc itself keeps its plain metrics there; nearest, read on its most
/// confident share only, comes out below its own plain Avg.
#[test]
fn matched_coverage_reads_every_expansion_at_the_least_coverage() {
    let d = tempfile::tempdir().unwrap();
    let m = manifest(d.path(), &[0.3, 0.4], false);
    let csv = |region: &str| {
        let out = d.path().join(region);
        ok(&[
            "eval",
            s(&m),
            "--out",
            s(&out),
            "--expansions",
            "none,nearest,adhoc",
            "--guidance",
            "none",
            "--seeds",
            "0",
            "--region",
            region,
        ]);
        std::fs::read_to_string(out.join("summary.csv")).unwrap()
    };
    let (all, matched) = (csv("all"), csv("matched"));
    let get = |text: &str, region: &str, e: &str, metric: &str| -> f64 {
        let key = format!(",{region},none,{e},{metric},2,");
        let line = text
            .lines()
            .find(|l| l.contains(&key))
            .unwrap_or_else(|| panic!("{key}\n{text}"));
        line.split(',').nth(7).unwrap().parse().unwrap()
    };
    let own = get(&all, "all", "adhoc", "coverage");
    assert!(own > 0.2 && own < 0.99, "ad-hoc's coverage {own}");
    for e in ["nearest", "adhoc"] {
        let q = get(&matched, "matched", e, "coverage");
        assert!((q - own).abs() < 1e-6, "{e} read at {q}, not {own}");
    }
    let adhoc = (
        get(&all, "all", "adhoc", "avg"),
        get(&matched, "matched", "adhoc", "avg"),
    );
    assert!((adhoc.0 - adhoc.1).abs() < 1e-6, "ad-hoc {adhoc:?}");
    let nearest = (
        get(&all, "all", "nearest", "avg"),
        get(&matched, "matched", "nearest", "avg"),
    );
    assert!(nearest.1 < nearest.0, "nearest {nearest:?}");
}
