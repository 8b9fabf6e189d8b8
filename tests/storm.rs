//! The app under a storm of user actions (egui_kittest): a few hundred random loads — the
//! sample, a real KITTI frame, bad files —, method and guidance switches, slider moves, cancels,
//! compare mode, clicks and exports, one frame after another without waiting for the worker.
//! After each: the frame came back promptly and no export is half-written; whenever the app goes
//! idle, the shown runs are those of the chosen settings on the shown scene; at the end,
//! resident memory is within a bound of what it was after the first round of actions.
#![cfg(feature = "gui")]

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use egui_kittest::Harness;
use rand::{Rng, SeedableRng};
use superdense::app::worker::LoadSpec;
use superdense::app::{App, Command, LaunchOptions};
use superdense::expand::{adhoc, nearest, none, slic};
use superdense::guide::{gsm, output};
use superdense::pipeline::PipelineConfig;
use superdense::scene::SceneSpec;

mod common;

/// Actions per storm: a few hundred, sized to CI's time (≈ 15 s here).
const ACTIONS: usize = 400;

fn harness() -> Harness<'static, App> {
    let load = LoadSpec {
        scene: SceneSpec {
            scale: Some(0.5),
            ..Default::default()
        },
        sample: None,
        seed: 0,
        config: PipelineConfig::default(),
    };
    Harness::builder()
        .with_size([1400.0, 900.0])
        .build_eframe(move |cc| App::new(cc, LaunchOptions::new(load)))
}

fn resident_mib() -> f64 {
    let statm = std::fs::read_to_string("/proc/self/statm").unwrap_or_default();
    let pages: f64 = statm
        .split_whitespace()
        .nth(1)
        .and_then(|p| p.parse().ok())
        .unwrap_or(0.0);
    pages * 4096.0 / (1024.0 * 1024.0)
}

/// Steps until the app has been idle for 20 frames in a row (bounded), one frame at a time.
fn settle(h: &mut Harness<'static, App>) {
    let start = Instant::now();
    let mut quiet = 0;
    while quiet < 20 {
        assert!(
            start.elapsed() < Duration::from_secs(180),
            "the app did not settle: {:?}",
            h.state().state().activity().map(|a| a.what)
        );
        h.step();
        std::thread::sleep(Duration::from_millis(10));
        quiet = if idle(h.state()) { quiet + 1 } else { 0 };
    }
}

/// Nothing computing and nothing left to compute: every shown run arrived or was stopped, and
/// a scene is shown or the error says why not.
fn idle(a: &App) -> bool {
    let s = a.state();
    s.activity().is_none()
        && s.files_busy().is_none()
        && s.wanted().is_empty()
        && (s.loaded().is_some() || s.error().is_some())
}

/// Once idle: each shown run is the one the settings ask for, computed on the shown scene.
fn check_consistent(a: &App, step: usize) {
    let s = a.state();
    let Some(l) = s.loaded() else { return };
    for k in s.shown_keys() {
        if let Some(r) = s.run(&k.id()) {
            assert_eq!(r.record.expansion, k.expansion, "step {step}");
            assert_eq!(r.record.guidance, s.settings.guidance, "step {step}");
            assert_eq!(
                (r.output.width, r.output.height),
                (l.info.width, l.info.height),
                "step {step}: a run of another scene is shown"
            );
        }
    }
}

/// No file in `dir` is a temporary or partial one.
fn no_partial_files(dir: &Path, step: usize) {
    for e in std::fs::read_dir(dir).unwrap() {
        let n = e.unwrap().file_name().to_string_lossy().into_owned();
        assert!(
            !(n.starts_with('.') || n.contains("tmp-") || n.contains("partial")),
            "step {step}: {n} left half-written"
        );
    }
}

#[test]
fn the_app_survives_a_storm_of_user_actions() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    // Without the KITTI frame the storm runs on the sample and the broken PNG alone.
    let kitti = common::shared_if_here("kitti2015_000046");
    let d = tempfile::tempdir().unwrap();
    let bad = d.path().join("cut.png");
    let png = std::fs::read(root.join("assets/sample/motorcycle_left.png")).unwrap();
    std::fs::write(&bad, &png[..png.len() / 3]).unwrap();
    let exports = d.path().join("exports");
    std::fs::create_dir(&exports).unwrap();
    let mut scenes: Vec<PathBuf> = vec![root.join("assets/sample"), bad.clone()];
    scenes.extend(kitti);

    let mut h = harness();
    settle(&mut h);
    assert!(
        h.state().state().has_result(),
        "{:?}",
        h.state().state().error()
    );
    // A first round touches every scene with every method once: the memory after it is the
    // reference that the storm must not add to.
    for scene in &scenes {
        h.state_mut().apply(Command::OpenPath(scene.clone()));
        settle(&mut h);
        for &m in &[none::ID, nearest::ID, adhoc::ID, slic::ID] {
            let mut s = h.state().state().settings.clone();
            s.expansion = m;
            s.guidance = gsm::ID;
            h.state_mut().apply(Command::Settings(Box::new(s)));
            settle(&mut h);
        }
    }
    let rss_first = resident_mib();

    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(23);
    let methods = [none::ID, nearest::ID, adhoc::ID, slic::ID];
    let guidances = [superdense::guide::none::ID, output::ID, gsm::ID];
    let mut slowest = Duration::ZERO;
    for step in 0..ACTIONS {
        let st = h.state().state();
        let mut s = st.settings.clone();
        let (w, hh) = st
            .loaded()
            .map(|l| (l.info.width, l.info.height))
            .unwrap_or((1, 1));
        let c = match rng.random_range(0..16) {
            0 => Command::OpenPath(scenes[rng.random_range(0..scenes.len())].clone()),
            1..=3 => {
                s.expansion = methods[rng.random_range(0..methods.len())];
                Command::Settings(Box::new(s))
            }
            4 | 5 => {
                s.guidance = guidances[rng.random_range(0..guidances.len())];
                Command::Settings(Box::new(s))
            }
            6 => {
                s.params.common.radius = rng.random_range(2..12);
                Command::Settings(Box::new(s))
            }
            7 => {
                s.columns = !s.columns;
                s.column_methods = vec![adhoc::ID, nearest::ID];
                Command::Settings(Box::new(s))
            }
            8 => Command::Cancel,
            9 => Command::Retry,
            10 => Command::EdgeWidth(rng.random_range(1..8)),
            11 => Command::ApplyEdgeWidth,
            12 => Command::Hover(Some((rng.random_range(0..w), rng.random_range(0..hh)))),
            13 => Command::Click(rng.random_range(0..w), rng.random_range(0..hh)),
            14 => Command::ExportTable(exports.join(format!("t{step}.csv"))),
            _ => Command::Range(rng.random_range(0.0..20.0), rng.random_range(30.0..80.0)),
        };
        h.state_mut().apply(c);
        let t = Instant::now();
        h.step();
        let frame = t.elapsed();
        slowest = slowest.max(frame);
        // A frame never waits for the worker: it draws what it has.
        assert!(
            frame < Duration::from_secs(3),
            "step {step}: a frame took {frame:?}"
        );
        // An export writes on a file thread: a temporary file may exist only while one is in
        // flight.
        if h.state().state().files_busy().is_none() {
            no_partial_files(&exports, step);
        }
        if step % 40 == 39 {
            settle(&mut h);
            check_consistent(h.state(), step);
            eprintln!("storm step {step}: {:.0} MiB", resident_mib());
        }
    }
    // Back to the sample with the default method: it must compute and show.
    h.state_mut()
        .apply(Command::OpenPath(root.join("assets/sample")));
    settle(&mut h);
    let mut s = h.state().state().settings.clone();
    s.expansion = adhoc::ID;
    s.guidance = output::ID;
    s.columns = false;
    h.state_mut().apply(Command::Settings(Box::new(s)));
    h.state_mut().apply(Command::Retry);
    settle(&mut h);
    check_consistent(h.state(), ACTIONS);
    assert!(
        h.state().state().has_result(),
        "{:?}",
        h.state().state().error()
    );
    no_partial_files(&exports, ACTIONS);
    let rss_last = resident_mib();
    eprintln!(
        "storm: {ACTIONS} actions, slowest frame {slowest:?}, resident {rss_first:.0} → \
         {rss_last:.0} MiB"
    );
    // Flat memory: caches are cleared on every load, the S³ patch cache is capped.
    assert!(
        rss_last < rss_first * 1.25 + 100.0,
        "resident memory grew from {rss_first:.0} to {rss_last:.0} MiB"
    );
}
