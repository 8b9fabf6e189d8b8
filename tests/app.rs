//! The inspection app driven through egui_kittest, by the labels a user sees: open the sample,
//! hover for the readout, switch methods, click for cost curves, export, and a bad scene that
//! leaves the previous one in place.
#![cfg(feature = "gui")]

use std::time::{Duration, Instant};

use egui_kittest::kittest::Queryable;
use egui_kittest::Harness;
use superdense::app::worker::LoadSpec;
use superdense::app::{App, Command, LaunchOptions};
use superdense::expand::s3::{self, S3Params};
use superdense::expand::ExpansionId;
use superdense::expand::{adhoc, slic};
use superdense::guide::{gsm, output, GuidanceId};
use superdense::pipeline::PipelineConfig;
use superdense::scene::SceneSpec;

mod common;

fn sample_load() -> LoadSpec {
    LoadSpec {
        scene: SceneSpec::default(),
        sample: None,
        seed: 0,
        config: PipelineConfig::default(),
    }
}

/// The app without a renderer: maps are coloured on the CPU.
fn harness() -> Harness<'static, App> {
    harness_with(sample_load(), false)
}

/// `wgpu`: the app renders through wgpu (lavapipe here), with GPU colour mapping and
/// snapshots.
fn harness_with(load: LoadSpec, wgpu: bool) -> Harness<'static, App> {
    harness_of(LaunchOptions::new(load), wgpu)
}

/// The app as `superdense gui` launches it with `opts`.
fn harness_of(mut opts: LaunchOptions, wgpu: bool) -> Harness<'static, App> {
    let mut b = Harness::builder().with_size([1600.0, 1000.0]);
    if wgpu {
        b = b.wgpu();
    }
    b.build_eframe(|cc| {
        if wgpu {
            // lavapipe is a software adapter, where `auto` colours on the CPU.
            opts.colours = superdense::app::Colours::Gpu;
        }
        App::new(cc, opts)
    })
}

/// Steps the UI until `done` holds (the worker computes in the background).
fn wait(h: &mut Harness<'static, App>, what: &str, done: impl Fn(&App) -> bool) {
    let start = Instant::now();
    while !done(h.state()) {
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "timed out waiting for {what}"
        );
        h.step();
        std::thread::sleep(Duration::from_millis(20));
    }
    h.run_steps(3);
}

#[test]
fn open_the_sample_hover_switch_click_and_export() {
    let mut h = harness();
    wait(&mut h, "the first result", |a: &App| a.state().has_result());
    assert!(
        h.state().state().error().is_none(),
        "{:?}",
        h.state().state().error()
    );

    // Hover the G_exp view: the readout shows every map's value there.
    h.hover_at(egui::pos2(930.0, 230.0));
    h.run_steps(2);
    let (x, y) = h
        .state()
        .state()
        .hovered()
        .expect("a view is under the pointer");
    assert!(x < 741 && y < 500);
    h.get_by_label_contains("G_exp ");
    h.get_by_label_contains("D_out ");

    // Switch the method with its shortcut (4 = SLIC), as a user does.
    h.key_press(egui::Key::Num4);
    wait(&mut h, "the SLIC result", |a| {
        a.state().settings.expansion == slic::ID && a.state().has_result()
    });
    assert_eq!(h.state().state().cached_runs(), 2, "both runs cached");

    // Click a pixel: the raw / GSM / S³ cost curves arrive and the plot shows.
    h.hover_at(egui::pos2(930.0, 230.0));
    h.run_steps(1);
    h.event(egui::Event::PointerButton {
        pos: egui::pos2(930.0, 230.0),
        button: egui::PointerButton::Primary,
        pressed: true,
        modifiers: egui::Modifiers::NONE,
    });
    h.event(egui::Event::PointerButton {
        pos: egui::pos2(930.0, 230.0),
        button: egui::PointerButton::Primary,
        pressed: false,
        modifiers: egui::Modifiers::NONE,
    });
    wait(&mut h, "the cost curves", |a| a.state().slices().is_some());
    let s = h.state().state().slices().unwrap();
    assert_eq!(s.volumes.len(), 3);
    assert_eq!(s.volumes[0].curve.len(), 64);
    h.get_by_label_contains("each curve min–max normalised");

    // Export the grid as a titled figure (PNG and SVG) and the metrics table.
    let d = tempfile::tempdir().unwrap();
    let png = d.path().join("grid.png");
    h.state().state().export_figure(&png).unwrap();
    let img = image::open(&png).unwrap();
    assert!(img.width() > 3 * 741 && img.height() > 2 * 500, "{img:?}");
    let svg = d.path().join("grid.svg");
    h.state().state().export_figure(&svg).unwrap();
    let text = std::fs::read_to_string(&svg).unwrap();
    assert_eq!(text.matches("<image ").count(), 6, "six panels");
    assert!(text.contains(">confidence C<") && text.contains(">G_exp<"));
    // One view at native resolution, as its context menu saves it.
    let one = d.path().join("confidence_slic.png");
    let id = superdense::app::worker::RunKey {
        expansion: slic::ID,
        ..h.state().state().shown_keys()[0].clone()
    }
    .id();
    h.state()
        .state()
        .export_view(superdense::views::CONFIDENCE, &id, &one)
        .unwrap();
    let img = image::open(&one).unwrap();
    assert_eq!((img.width(), img.height()), (741, 500));
    let bad = d.path().join("grid.bmp");
    assert!(h.state().state().export_figure(&bad).is_err() && !bad.exists());
    let tex = d.path().join("metrics.tex");
    h.state().state().export_table(&tex).unwrap();
    let t = std::fs::read_to_string(&tex).unwrap();
    assert!(
        t.contains("base D (stereo)") && t.contains("slic") && t.contains("\\begin{tabular}"),
        "{t}"
    );

    // 3D: the sample has a calibration, so the rerun buttons are there and enabled; the
    // recording of the scene and both cached runs is written whole on its own thread.
    #[cfg(feature = "rerun")]
    {
        assert!(h.state().state().has_3d());
        use egui_kittest::kittest::NodeT;
        let button = h.get_by_label("3D view");
        assert!(
            !button.accesskit_node().is_disabled(),
            "3D view is disabled on the sample"
        );
        h.get_by_label("save .rrd…");
        let rrd = d.path().join("app.rrd");
        h.state_mut().apply(Command::Record3d(Some(rrd.clone())));
        wait(&mut h, "the recording", |a| !a.state().recording_busy());
        assert!(
            h.state().state().error().is_none(),
            "{:?}",
            h.state().state().error()
        );
        assert!(std::fs::metadata(&rrd).unwrap().len() > 1_000_000);
        h.get_by_label_contains("saved ");
    }
}

#[test]
fn the_signal_picker_redraws_the_sparse_signal() {
    let mut h = harness();
    wait(&mut h, "the first result", |a: &App| a.state().has_result());
    h.get_all_by_role(egui::accesskit::Role::TextInput)
        .next()
        .expect("the signal text")
        .click();
    h.run_steps(1);
    h.get_all_by_role(egui::accesskit::Role::TextInput)
        .next()
        .expect("the signal text")
        .type_text("lines:8");
    h.run_steps(2);
    assert!(
        h.state().state().sample_text() == "lines:8",
        "typed {:?}",
        h.state().state().sample_text()
    );
    h.get_by_label("apply").click();
    wait(&mut h, "the line signal", |a| {
        a.state()
            .signal_source()
            .is_some_and(|s| s.starts_with("lines:8"))
            && a.state().has_result()
    });
    // A wrong spec is an error in the window; the scene stays.
    h.get_all_by_role(egui::accesskit::Role::TextInput)
        .next()
        .expect("the signal text")
        .click();
    h.run_steps(1);
    h.get_all_by_role(egui::accesskit::Role::TextInput)
        .next()
        .expect("the signal text")
        .type_text("x");
    h.run_steps(2);
    h.get_by_label("apply").click();
    h.run_steps(2);
    assert!(
        h.state()
            .state()
            .error()
            .is_some_and(|e| e.contains("--sample")),
        "{:?}",
        h.state().state().error()
    );
    assert!(h
        .state()
        .state()
        .signal_source()
        .unwrap()
        .starts_with("lines:8"));
}

/// A number of one run's row of the metrics table (the comparison table's column `column`).
fn table_value(a: &App, e: ExpansionId, g: GuidanceId, column: &str) -> Option<f64> {
    a.state().metrics_table().value(e, g, column)
}

/// The edge-band width re-evaluates the runs: a wider band holds more pixels, so the edges
/// region's error changes.
#[test]
fn the_edge_band_width_reevaluates() {
    let mut h = harness();
    wait(&mut h, "the first result", |a: &App| a.state().has_result());
    let edges_avg = |a: &App| table_value(a, adhoc::ID, output::ID, "Avg edges");
    let before = edges_avg(h.state()).unwrap();
    assert_eq!(h.state().state().edge_width(), (2, Some(2)));
    h.state_mut().apply(Command::EdgeWidth(6));
    h.run_steps(1);
    h.get_by_label("apply band").click();
    wait(&mut h, "the wider band", |a| {
        a.state().edge_width().1 == Some(6) && a.state().has_result()
    });
    let after = edges_avg(h.state()).unwrap();
    // A band three times as wide holds more pixels away from the edge: the error there falls.
    assert!(after < before, "edges Avg {before} → {after}");
}

/// GSM's trust threshold re-runs GSM: with `--gsm-trust 1` (only the sparse points skip the
/// consistency check) ad-hoc's expanded pixels face the check, so its GSM error changes.
#[test]
fn the_gsm_trust_threshold_reruns_gsm() {
    let mut h = harness();
    wait(&mut h, "the first result", |a: &App| a.state().has_result());
    let mut s = h.state().state().settings.clone();
    s.guidance = superdense::guide::gsm::ID;
    h.state_mut().apply(Command::Settings(Box::new(s)));
    wait(&mut h, "the GSM result", |a| {
        a.state()
            .run_of(adhoc::ID)
            .is_some_and(|r| r.record.guidance == superdense::guide::gsm::ID)
    });
    let gsm_avg = |a: &App| table_value(a, adhoc::ID, gsm::ID, "Avg (px)");
    let before = gsm_avg(h.state()).unwrap();
    assert_eq!(h.state().state().gsm_trust(), (0.0, Some(0.0)));
    let (draft, _) = h.state().state().guide_params(gsm::ID);
    let mut p: superdense::guide::gsm::GsmParams = serde_json::from_value(draft).unwrap();
    p.trust = 1.0;
    h.state_mut().apply(Command::GuideDraft(
        gsm::ID,
        serde_json::to_value(p).unwrap(),
    ));
    h.run_steps(1);
    h.get_by_label("apply GSM settings").click();
    wait(&mut h, "GSM under the other rule", |a| {
        a.state().gsm_trust().1 == Some(1.0)
            && a.state()
                .run_of(adhoc::ID)
                .is_some_and(|r| r.record.guidance == superdense::guide::gsm::ID)
    });
    let after = gsm_avg(h.state()).unwrap();
    // Under trust 1 the expanded pixels face the consistency check and the fill: worse.
    assert!(after > before, "ad-hoc GSM Avg {before} → {after}");
}

#[test]
fn a_scene_that_fails_to_load_leaves_the_previous_one() {
    let mut h = harness();
    wait(&mut h, "the first result", |a: &App| a.state().has_result());
    let d = tempfile::tempdir().unwrap();
    h.state_mut()
        .apply(Command::OpenPath(d.path().join("no-such-scene")));
    wait(&mut h, "the load error", |a| a.state().error().is_some());
    assert!(h.state().state().error().unwrap().contains("no-such-scene"));
    assert!(h.state().state().has_result(), "the sample is still shown");
    h.get_by_label_contains("no-such-scene");
}

/// Compare mode on the real renderer: one column per method, the maps coloured on the GPU, a
/// range change that uploads nothing, and snapshots of what a user sees.
#[test]
fn methods_in_columns_on_the_gpu() {
    let mut h = harness_with(sample_load(), true);
    wait(&mut h, "the first result", |a: &App| a.state().has_result());
    assert!(
        h.state().gpu_colouring(),
        "the wgpu renderer has a render state"
    );
    h.run_steps(4);
    wait(&mut h, "an idle worker", |a| a.state().activity().is_none());
    h.snapshot("app_sample_gpu");

    // The GPU colours what the CPU export colours. Zoomed 8× onto the pixel with the largest
    // error, the centre of each view shows that pixel, coloured as figure::render_* colours it
    // (the GPU's turbo table has 1024 entries, so allow a level or two).
    let out = h.state().state().run_of(adhoc::ID).unwrap().output.clone();
    let conf = h
        .state()
        .state()
        .run_of(adhoc::ID)
        .unwrap()
        .expansion
        .confidence
        .clone();
    let gt = h.state().state().gt().unwrap().clone();
    let worst = (0..gt.len())
        .filter(|&i| !gt.data[i].is_nan() && !out.data[i].is_nan())
        .max_by(|&a, &b| {
            let e = |i: usize| (out.data[i] - gt.data[i]).abs();
            e(a).total_cmp(&e(b))
        })
        .unwrap();
    let (px, py) = ((worst % gt.width) as u32, (worst / gt.width) as u32);
    let mut s = h.state().state().settings.clone();
    s.transform = superdense::app::Transform {
        zoom: 8.0,
        center: [px as f32 + 0.5, py as f32 + 0.5],
    };
    h.state_mut().apply(Command::Settings(Box::new(s)));
    h.run_steps(2);
    let frame = h.render().expect("a frame");
    let (lo, hi) = h.state().state().range().unwrap();
    use superdense::export::figure;
    for (label, cpu) in [
        ("guided D_out", figure::render_values(&out, lo, hi)),
        ("error (KITTI colours)", figure::render_error(&out, &gt)),
        ("confidence C", figure::render_confidence(&conf)),
    ] {
        let c = h.get_by_label(label).rect().center();
        let gpu = frame.get_pixel(c.x as u32, c.y as u32).0;
        let want = cpu.get_pixel(px, py).0;
        assert!(
            (0..3).all(|i| (want[i] as i32 - gpu[i] as i32).abs() <= 2),
            "{label} at ({px}, {py}): GPU {gpu:?}, CPU {want:?}"
        );
    }
    let mut s = h.state().state().settings.clone();
    s.transform = Default::default();
    h.state_mut().apply(Command::Settings(Box::new(s)));
    h.run_steps(2);

    // C toggles the columns: ad-hoc | SLIC | S³, rows G_exp / C / error.
    h.key_press(egui::Key::C);
    wait(&mut h, "the three columns", |a| {
        a.state().settings.columns && a.state().has_result()
    });
    assert_eq!(h.state().state().shown_keys().len(), 3);
    assert_eq!(
        h.state().state().cached_runs(),
        3,
        "adhoc (first) + slic + s3"
    );
    h.get_by_label_contains("confidence C · slic").hover();
    h.run_steps(3);
    assert!(h.state().state().hovered().is_some());
    let (x, y) = h.state().state().hovered().unwrap();
    let readout = h.state().state().readout(x, y).rows();
    let names: Vec<&str> = readout.iter().map(|(n, _)| n.as_str()).collect();
    assert!(
        names.contains(&"C s3") && names.contains(&"G_exp adhoc"),
        "{names:?}"
    );
    assert!(readout
        .iter()
        .all(|(n, v)| !n.starts_with("C ") || v.is_some()));
    h.get_by_label("|error|");
    wait(&mut h, "an idle worker", |a| a.state().activity().is_none());
    h.snapshot("app_columns_gpu");

    // Every map is on the GPU now; a new range re-colours without one more upload.
    let before = h.state().gpu_uploaded_texels().expect("GPU path");
    assert!(before > 0);
    let (lo, hi) = h.state().state().range().unwrap();
    h.state_mut().apply(Command::Range(lo + 10.0, hi - 10.0));
    h.run_steps(3);
    assert_eq!(h.state().gpu_uploaded_texels(), Some(before));
}

/// The S³ run reports its patches and stops when cancelled; Recompute runs it again.
#[test]
fn s3_shows_progress_and_cancels() {
    // A signal of its own and an emptied patch cache, so nothing of this run is cached; every
    // point expanded (rate 1, ≈ 51 k patches, seconds of work), and the click comes while less
    // than half is done: the run cannot finish before the cancel reaches it.
    s3::clear_cache();
    let mut load = sample_load();
    load.sample = Some(superdense::signal::SampleSpec::Uniform(0.15));
    load.seed = 7;
    let mut h = harness_with(load, false);
    wait(&mut h, "the first result", |a: &App| a.state().has_result());
    let mut settings = h.state().state().settings.clone();
    let mut p: S3Params = settings.params.get(s3::ID).unwrap();
    // The patch model s3-b4: its cost is per patch, seconds at rate 1, so the cancel comes in
    // time (the built-in points model is done in well under a second).
    p.model =
        Some(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/models/s3-b4.onnx"));
    p.sample_rate = Some(1.0);
    settings.params.set(s3::ID, &p);
    settings.expansion = s3::ID;
    h.state_mut().apply(Command::Settings(Box::new(settings)));
    wait(&mut h, "S³ progress", |a| {
        a.state()
            .activity()
            .and_then(|x| x.control.progress())
            .is_some_and(|(done, total)| total > 40_000 && done > 0 && done < total / 2)
    });
    h.get_by_label_contains("patches");
    h.get_by_label("Cancel").click();
    wait(&mut h, "the cancelled run to stop", |a| {
        a.state().activity().is_none()
    });
    assert!(h.state().state().is_stopped(s3::ID));
    assert!(!h.state().state().has_result());
    h.run_steps(5);
    assert!(
        h.state().state().activity().is_none(),
        "not asked for again"
    );
    h.get_by_label("Recompute").click();
    wait(&mut h, "the S³ result", |a: &App| a.state().has_result());
    assert_eq!(h.state().state().settings.expansion, s3::ID);
    // Resting on the model's name shows its training record.
    h.get_by_label("model: s3-b4.onnx").hover();
    // egui shows a tooltip once the pointer has rested for its delay; three steps were not
    // enough here, so give it plenty.
    h.run_steps(60);
    h.get_by_label_contains("held-out synthetic scenes");
    h.get_by_label("steps");
}

/// `superdense gui --expansion s3 --guidance gsm --model FILE --sample-rate R` starts there:
/// the run uses that model, whose name the panel shows.
#[test]
fn launch_options_choose_the_method_and_the_model() {
    let model =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/models/s3-b4-gsm.onnx");
    let mut opts = LaunchOptions::new(sample_load());
    opts.expansion = Some(s3::ID);
    opts.guidance = Some(superdense::guide::gsm::ID);
    let mut expand = superdense::expand::ExpandConfig::default();
    expand.set(
        s3::ID,
        &S3Params {
            model: Some(model),
            sample_rate: Some(0.1),
            ..S3Params::default()
        },
    );
    opts.expand = Some(expand);
    let mut h = harness_of(opts, false);
    wait(&mut h, "the S³ result", |a: &App| a.state().has_result());
    let st = &h.state().state().settings;
    assert_eq!(st.expansion, s3::ID);
    assert_eq!(st.guidance, superdense::guide::gsm::ID);
    let p: S3Params = st.params.get(s3::ID).unwrap();
    assert_eq!(p.sample_rate, Some(0.1));
    let run = h.state().state().run_of(s3::ID).expect("the S³ run");
    assert_eq!(run.record.guidance, superdense::guide::gsm::ID);
    // Sources keep C = 1; a tenth of them were expanded (a quarter would be the default).
    let sources = run
        .expansion
        .confidence
        .data
        .iter()
        .filter(|&&c| c == 1.0)
        .count();
    assert!(
        run.expansion.patches > 0 && run.expansion.patches * 4 < sources,
        "{} patches for {sources} sources",
        run.expansion.patches
    );
    h.get_by_label("model: s3-b4-gsm.onnx");
}

/// The sparse source picker: a map file, then a raw LiDAR scan (KITTI object frame, when the
/// shared data is present).
#[test]
fn the_source_picker_loads_a_map_file_and_a_lidar_scan() {
    let Some(root) = common::shared("kitti_object_000000") else {
        return;
    };
    let mut load = sample_load();
    load.scene = SceneSpec {
        path: Some(root.clone()),
        ..Default::default()
    };
    let mut h = harness_with(load, false);
    wait(&mut h, "the KITTI frame", |a| {
        a.state().signal_source().is_some()
    });
    let own = h.state().state().signal_source().unwrap().to_string();
    let d = tempfile::tempdir().unwrap();
    let (w, hh) = image::image_dimensions(root.join("image_2_000000.png")).unwrap();
    let mut pts = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::new(w, hh);
    for i in 0..500u32 {
        pts.put_pixel((i * 7) % w, (i * 13) % hh, image::Luma([256 * 20]));
    }
    let file = d.path().join("pts.png");
    pts.save(&file).unwrap();
    h.state_mut().apply(Command::SparseFile(file));
    wait(&mut h, "the map file", |a| {
        a.state()
            .signal_source()
            .is_some_and(|s| s.contains("pts.png"))
    });
    assert!(
        h.state().state().error().is_none(),
        "{:?}",
        h.state().state().error()
    );
    h.state_mut()
        .apply(Command::Lidar(root.join("velodyne_000000.bin")));
    wait(&mut h, "the LiDAR scan", |a| {
        a.state()
            .signal_source()
            .is_some_and(|s| !s.contains("pts.png"))
    });
    assert_eq!(
        h.state().state().signal_source().unwrap(),
        own,
        "the scan is the folder's own signal"
    );
    // A file that is not a scan: an error naming it; the map stays.
    let bad = d.path().join("bad.bin");
    std::fs::write(&bad, b"12345").unwrap();
    h.state_mut().apply(Command::Lidar(bad));
    wait(&mut h, "the load error", |a| a.state().error().is_some());
    assert!(
        h.state().state().error().unwrap().contains("bad.bin"),
        "{:?}",
        h.state().state().error()
    );
}

/// The density sweep from the side panel: rows for the matcher and the shown method at each
/// density, plotted in its window.
#[test]
fn a_density_sweep_runs_and_plots() {
    let mut h = harness_with(sample_load(), true);
    wait(&mut h, "the first result", |a: &App| a.state().has_result());
    h.state_mut().apply(Command::SweepText("0.01, 0.15".into()));
    h.get_by_label("run sweep").click();
    wait(&mut h, "the sweep", |a| a.state().sweep_rows().is_some());
    let rows = h.state().state().sweep_rows().unwrap();
    assert_eq!(rows.len(), 2 * 2, "matcher + adhoc at two densities");
    let adhoc: Vec<f64> = rows
        .iter()
        .filter(|r| r.expansion == Some(adhoc::ID))
        .map(|r| r.metrics.as_ref().unwrap().all.avg.unwrap())
        .collect();
    assert!(adhoc[1] < adhoc[0], "more hints, lower error: {adhoc:?}");
    h.get_by_label_contains("uniform signals drawn from GT");
    h.run_steps(3);
    wait(&mut h, "an idle worker", |a| a.state().activity().is_none());
    h.snapshot("app_sweep_gpu");
    // A bad density list is an error in the window; the last sweep stays.
    h.state_mut().apply(Command::SweepText("0.5, two".into()));
    h.get_by_label("run sweep").click();
    h.run_steps(2);
    assert!(h.state().state().error().is_some_and(|e| e.contains("two")));
    assert!(h.state().state().sweep_rows().is_some());
}

/// `superdense gui --gdc-k 20 --guidance gdc`: the launch options the CLI builds carry the GDC
/// settings into the app, and the run it shows is a GDC correction with k = 20 (every `--gdc-*`
/// flag was once dropped on the way).
#[test]
fn gui_flags_reach_the_runs_gdc_k() {
    use clap::Parser;
    let cli = superdense::cli::Cli::try_parse_from([
        "superdense",
        "gui",
        "--scale",
        "0.5",
        "--gdc-k",
        "20",
        "--guidance",
        "gdc",
    ])
    .unwrap();
    let Some(superdense::cli::Command::Gui(args)) = cli.command else {
        panic!("not gui");
    };
    let opts = superdense::cli::gui_launch_options(&args);
    let mut h = harness_of(opts, false);
    wait(&mut h, "the GDC result", |a| a.state().has_result());
    let run = h.state().state().run_of(adhoc::ID).expect("the ad-hoc run");
    assert_eq!(run.record.guidance, superdense::guide::gdc::ID);
    assert_eq!(run.record.stats["gdc"]["k"], 20, "{:?}", run.record.stats);
}

/// `gui --dataset MANIFEST`: the browser opens with the dataset's frames; *Evaluate* fills the
/// table in the background; a column header sorts worst first; a frame opens in the inspector.
#[test]
fn the_dataset_browser_evaluates_sorts_and_opens_a_frame() {
    use clap::Parser;
    let d = tempfile::tempdir().unwrap();
    let sd = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/sample");
    let mut text = String::from("id,left,right,gt,calib,scale\n");
    for (id, sc) in [("small", 0.2), ("mid", 0.3), ("big", 0.4)] {
        text += &format!(
            "{id},{},{},{},{},{sc}\n",
            sd.join("motorcycle_left.png").display(),
            sd.join("motorcycle_right.png").display(),
            sd.join("motorcycle_disp.npz").display(),
            sd.join("calib.txt").display()
        );
    }
    let m = d.path().join("three.csv");
    std::fs::write(&m, text).unwrap();
    let cli = superdense::cli::Cli::try_parse_from([
        "superdense",
        "gui",
        "--scale",
        "0.25",
        "--guidance",
        "output",
        "--dataset",
        m.to_str().unwrap(),
    ])
    .unwrap();
    let Some(superdense::cli::Command::Gui(args)) = cli.command else {
        panic!("not gui");
    };
    let mut h = harness_of(superdense::cli::gui_launch_options(&args), false);
    wait(&mut h, "the first result", |a| a.state().has_result());
    assert!(h.state().state().browser_shown());
    h.get_by_label("Evaluate").click();
    h.run_steps(2);
    wait(&mut h, "the dataset's results", |a| {
        let b = a.state().browser().unwrap();
        b.progress().is_none() && b.results.len() == 3
    });
    let b = h.state().state().browser().unwrap();
    assert!(b.results.values().all(|r| r.error.is_none()));
    assert_eq!(b.guidance, Some(output::ID));
    // Sort by ad-hoc's Avg: the worst frame first.
    h.get_by_label("adhoc Avg").click();
    h.run_steps(2);
    let b = h.state().state().browser().unwrap();
    let rows = b.rows();
    let avg = |f: &str| {
        b.value(f, adhoc::ID, superdense::app::dataset::Stat::Primary)
            .unwrap()
    };
    assert!(b.descending);
    assert!(
        avg(&rows[0].frame) >= avg(&rows[1].frame) && avg(&rows[1].frame) >= avg(&rows[2].frame)
    );
    let worst = rows[0].frame.clone();
    let width = match worst.as_str() {
        "small" => 148,
        "mid" => 222,
        _ => 296,
    };
    h.get_by_label(&worst).click();
    wait(&mut h, "the opened frame", |a| {
        a.state().loaded().is_some_and(|l| l.info.width == width) && a.state().has_result()
    });
    // The figure and the table export.
    let fig = d.path().join("strips.svg");
    h.state_mut()
        .apply(Command::ExportDatasetFigure(fig.clone()));
    let tab = d.path().join("frames.csv");
    h.state_mut()
        .apply(Command::ExportDatasetTable(tab.clone()));
    wait(&mut h, "the exports", |a| a.state().files_busy().is_none());
    assert!(std::fs::read_to_string(&fig).unwrap().contains("<svg"));
    let csv = std::fs::read_to_string(&tab).unwrap();
    assert_eq!(csv.lines().count(), 4, "{csv}");
    assert!(csv.lines().nth(1).unwrap().starts_with(&worst), "{csv}");
}

/// An `eval` output folder with two datasets: the browser shows the first with its results,
/// the dataset menu switches to the second, and a frame opens with the frame settings it was
/// evaluated with (`--scale`).
#[test]
fn the_browser_reads_an_eval_folder_of_two_datasets() {
    let d = tempfile::tempdir().unwrap();
    let sd = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/sample");
    let row = |id: &str| {
        format!(
            "{id},{},{},{}\n",
            sd.join("motorcycle_left.png").display(),
            sd.join("motorcycle_right.png").display(),
            sd.join("motorcycle_disp.npz").display()
        )
    };
    let (a, b) = (d.path().join("first.csv"), d.path().join("second.csv"));
    std::fs::write(&a, format!("id,left,right,gt\n{}", row("a1"))).unwrap();
    std::fs::write(&b, format!("id,left,right,gt\n{}{}", row("b1"), row("b2"))).unwrap();
    let out = d.path().join("eval");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_superdense"))
        .args([
            "eval",
            a.to_str().unwrap(),
            b.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .args([
            "--expansions",
            "nearest,adhoc",
            "--guidance",
            "output",
            "--seeds",
            "0",
        ])
        .args(["--scale", "0.2"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mut h = harness();
    wait(&mut h, "the first result", |a| a.state().has_result());
    h.state_mut().apply(Command::OpenDataset(out.clone()));
    wait(&mut h, "the eval folder", |a| a.state().browser().is_some());
    let br = h.state().state().browser().unwrap();
    assert_eq!(br.dataset.name, "first");
    assert_eq!(br.eval_datasets, ["first", "second"]);
    assert_eq!(br.results.len(), 1);
    // The dataset menu (the combo box showing "first") switches to the other one.
    h.get_all_by_role(egui::accesskit::Role::ComboBox)
        .find(|n| n.value().as_deref() == Some("first"))
        .expect("the dataset menu")
        .click();
    h.run_steps(2);
    h.get_by_label("second").click();
    h.run_steps(2);
    wait(&mut h, "the second dataset", |a| {
        a.state()
            .browser()
            .is_some_and(|b| b.dataset.name == "second")
    });
    let br = h.state().state().browser().unwrap();
    assert_eq!(br.dataset.name, "second");
    assert_eq!(br.rows().len(), 2);
    assert!(br
        .value("b2", adhoc::ID, superdense::app::dataset::Stat::Primary)
        .is_some());
    // The window of the other dataset is a new one: egui lays it out over a frame first.
    h.run_steps(4);
    h.get_by_label("b2").click();
    // 741 × 0.2 = 148 px: the frame opens as it was evaluated.
    wait(&mut h, "frame b2", |a| {
        a.state().loaded().is_some_and(|l| l.info.width == 148) && a.state().has_result()
    });
}

fn click_at(h: &mut Harness<'static, App>, pos: egui::Pos2) {
    h.hover_at(pos);
    h.run_steps(1);
    for pressed in [true, false] {
        h.event(egui::Event::PointerButton {
            pos,
            button: egui::PointerButton::Primary,
            pressed,
            modifiers: egui::Modifiers::NONE,
        });
    }
}

/// A click opens the contribution inspector: its table lists the pixel's sources, the views
/// of the run draw them, and the shares rebuild the run's G_exp there. The confidence panel
/// shows the run's AUSE and exports its figure and CSV.
#[test]
fn a_click_opens_the_inspector_and_the_confidence_panel_plots() {
    let mut h = harness();
    wait(&mut h, "the first result", |a: &App| a.state().has_result());
    let pos = egui::pos2(930.0, 230.0);
    h.hover_at(pos);
    h.run_steps(2);
    let (x, y) = h
        .state()
        .state()
        .hovered()
        .expect("a view under the pointer");
    click_at(&mut h, pos);
    wait(&mut h, "the explanation", |a| {
        a.state().inspection().is_some_and(|i| !i.items.is_empty())
    });
    let st = h.state().state();
    let id = st.shown_keys()[0].id();
    let i = st.inspection().unwrap();
    assert_eq!((i.x, i.y), (x, y));
    let e = i.of(&id).expect("the shown run is explained").clone();
    assert!(
        !e.sources.is_empty(),
        "a pixel of the sample at 15 % is covered: {e:?}"
    );
    let run = st.shown_run().expect("the shown run");
    let v = run.expansion.value.get(x, y);
    assert!((e.value.unwrap() - v).abs() < 1e-3, "{:?} vs {v}", e.value);
    h.run_steps(3);
    h.get_by_label(&format!("pixel ({x}, {y})"));
    h.get_by_label("source (x, y)");
    let first = &e.sources[0];
    h.get_by_label(&format!("#{} ({}, {})", first.index, first.x, first.y));
    let drawn = h
        .get_all_by_label_contains(&format!(
            "inspecting ({x}, {y}): {} sources",
            e.sources.len()
        ))
        .count();
    assert!(drawn >= 1, "the views draw the sources");
    h.get_by_label("its C_k patch");

    h.get_by_label("Confidence").click();
    h.run_steps(3);
    assert!(
        h.get_all_by_label_contains("AUSE").count() >= 1,
        "the panel shows AUSE"
    );
    let d = tempfile::tempdir().unwrap();
    let svg = d.path().join("c.svg");
    h.state().state().export_confidence_figure(&svg).unwrap();
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.contains("sparsification") && text.contains("reliability"));
    let csv = d.path().join("c.csv");
    h.state().state().export_confidence_table(&csv).unwrap();
    let rows = std::fs::read_to_string(&csv).unwrap();
    assert!(rows.lines().any(|l| l.contains(",ece,")), "{rows}");
}

/// A reload the matcher cannot take within its memory budget shows the refusal (naming the
/// size) and keeps the scene: its runs still answer afterwards.
#[test]
fn a_pair_over_the_memory_budget_is_refused_and_the_scene_stays() {
    let mut h = harness();
    wait(&mut h, "the first result", |a: &App| a.state().has_result());
    h.state_mut().apply(Command::MemBudget(10));
    wait(&mut h, "the refusal", |a| a.state().error().is_some());
    let e = h.state().state().error().unwrap().to_string();
    assert!(e.contains("741x500") && e.contains("10 MiB"), "{e}");
    assert!(h.state().state().has_result(), "the sample is still shown");
    // The worker still serves the sample: another method runs.
    let mut s = h.state().state().settings.clone();
    s.expansion = superdense::expand::nearest::ID;
    h.state_mut().apply(Command::Settings(Box::new(s)));
    wait(&mut h, "the nearest run", |a| {
        a.state().run_of(superdense::expand::nearest::ID).is_some()
    });
}

/// In the in-window browser just asked for: goes to `dir`, clicks `file` if given, then the
/// `button` (Open / Save).
fn browse(h: &mut Harness<'static, App>, dir: &std::path::Path, file: Option<&str>, button: &str) {
    h.run_steps(2);
    h.state_mut()
        .dialogs()
        .in_window()
        .expect("the in-window browser is open")
        .set_path(dir);
    h.run_steps(2);
    if let Some(f) = file {
        h.get_by_label_contains(f).click();
        h.run_steps(2);
    }
    h.get_by_label(button).click();
    h.run_steps(2);
}

/// Where no native dialog exists (as under a bare X server without a desktop portal) every
/// open and save goes through the in-window browser, and the frame never blocks on it:
/// *Open folder…* opens the folder chosen in it, *map file…* makes a map the sparse signal,
/// *model…* sets S³'s model, and the metrics table is saved where the browser points.
#[test]
fn the_in_window_file_browser_opens_a_folder_a_map_a_model_and_saves_a_table() {
    use superdense::app::dialogs::{Backend, Dialogs};
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let d = tempfile::tempdir().unwrap();
    let scene = d.path().join("copy_of_the_sample");
    std::fs::create_dir(&scene).unwrap();
    for f in [
        "motorcycle_left.png",
        "motorcycle_right.png",
        "motorcycle_disp.npz",
        "calib.txt",
    ] {
        std::fs::copy(root.join("assets/sample").join(f), scene.join(f)).unwrap();
    }
    // egui_file marks folders and files with symbols egui's default fonts lack; the app adds
    // a font for them, so the harness's missing-glyph panic checks that they draw.
    let mut h = harness();
    *h.state_mut().dialogs() = Dialogs::new(Backend::InWindow);
    wait(&mut h, "the first result", |a: &App| a.state().has_result());

    h.get_by_label("Open folder…").click();
    h.run_steps(2);
    h.get_by_label_contains("Open a folder");
    browse(&mut h, &scene, None, "Open");
    wait(&mut h, "the folder's scene", |a| {
        a.state()
            .loaded()
            .is_some_and(|l| l.info.name == "copy_of_the_sample")
            && a.state().has_result()
    });
    assert!(!h.state_mut().dialogs().is_open());

    // The sparse source picker's *map file…*: the sample's GT as the sparse map.
    let sparse = d.path().join("maps");
    std::fs::create_dir(&sparse).unwrap();
    std::fs::copy(
        root.join("assets/sample/motorcycle_disp.npz"),
        sparse.join("dense_gt.npz"),
    )
    .unwrap();
    h.get_by_label("map file…").click();
    browse(&mut h, &sparse, Some("dense_gt.npz"), "Open");
    wait(&mut h, "the map file as the signal", |a| {
        a.state()
            .signal_source()
            .is_some_and(|s| s.contains("dense_gt.npz"))
            && a.state().has_result()
    });

    // A method's file parameter: S³'s model.
    let mut s = h.state().state().settings.clone();
    s.expansion = s3::ID;
    h.state_mut().apply(Command::Settings(Box::new(s)));
    h.run_steps(2);
    h.get_by_label("model…").click();
    browse(
        &mut h,
        &root.join("assets/models"),
        Some("s3-b4-gsm.onnx"),
        "Open",
    );
    h.run_steps(1);
    let p: S3Params = h.state().state().settings.params.get(s3::ID).unwrap();
    assert_eq!(
        p.model.as_deref().and_then(|m| m.file_name()),
        Some(std::ffi::OsStr::new("s3-b4-gsm.onnx")),
        "{:?}",
        h.state().state().error()
    );
    h.state_mut().apply(Command::Cancel);

    // A save: the metrics table, under the name the dialog proposes.
    h.get_by_label("metrics table… (.md/.csv/.tex)").click();
    browse(&mut h, d.path(), None, "Save");
    h.run_steps(1);
    wait(&mut h, "the table's write", |a| {
        a.state().files_busy().is_none()
    });
    let table = std::fs::read_to_string(d.path().join("metrics.md")).expect("metrics.md saved");
    assert!(table.contains("Avg"), "{table}");
}

/// S³'s C floor in the app: with the default floor the S³ column leaves its least confident
/// pixels out; at 0 it covers every pixel again (the paper's S³), from the same cached patches.
#[test]
fn the_s3_confidence_floor_changes_its_coverage() {
    let mut h = harness();
    wait(&mut h, "the first result", |a: &App| a.state().has_result());
    let mut s = h.state().state().settings.clone();
    s.expansion = s3::ID;
    s.guidance = superdense::guide::none::ID;
    h.state_mut().apply(Command::Settings(Box::new(s.clone())));
    let none = superdense::guide::none::ID;
    let s3_run = |a: &App| {
        a.state()
            .run_of(s3::ID)
            .is_some_and(|r| r.record.guidance == none)
    };
    wait(&mut h, "the S³ result", s3_run);
    // The run of the current settings (the table lists every cached run).
    let coverage = |a: &App| {
        let r = a.state().run_of(s3::ID)?;
        (r.record.guidance == none).then(|| Some(r.record.metrics.as_ref()?.all.coverage))?
    };
    let floored = coverage(h.state()).unwrap();
    let mut p: S3Params = s.params.get(s3::ID).unwrap();
    assert_eq!(p.min_confidence, s3::DEFAULT_MIN_CONFIDENCE);
    p.min_confidence = 0.0;
    s.params.set(s3::ID, &p);
    h.state_mut().apply(Command::Settings(Box::new(s)));
    wait(&mut h, "S³ without the floor", |a| {
        s3_run(a) && coverage(a).is_some_and(|c| c != floored)
    });
    let all = coverage(h.state()).unwrap();
    assert!(
        floored < all && all > 0.99,
        "coverage {floored} with the floor, {all} without"
    );
}

/// A 10 000-file dataset folder opens on a file thread: the command that asks for it returns
/// before the folder is walked, frames keep coming while it is, and the browser then lists
/// every pair. An export writes the same way, and a cancelled open changes nothing.
#[test]
fn a_large_folder_opens_and_an_export_writes_without_a_frozen_frame() {
    let d = tempfile::tempdir().unwrap();
    let big = d.path().join("big");
    std::fs::create_dir(&big).unwrap();
    // NYU-style pairs: the listing reads names only, so empty files are enough.
    for i in 0..5000 {
        std::fs::write(big.join(format!("image_{i:05}.png")), b"").unwrap();
        std::fs::write(big.join(format!("depth_{i:05}.png")), b"").unwrap();
    }
    let mut h = harness();
    wait(&mut h, "the first result", |a| a.state().has_result());

    h.state_mut().apply(Command::OpenDataset(big.clone()));
    assert!(
        h.state().state().files_busy().is_some() && h.state().state().browser().is_none(),
        "the folder was walked inside the command"
    );
    let mut frames = 0;
    let start = Instant::now();
    while h.state().state().browser().is_none() {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "the folder never opened"
        );
        h.step();
        frames += 1;
        std::thread::sleep(Duration::from_millis(5));
    }
    assert!(frames >= 1, "no frame was drawn while the folder opened");
    let br = h.state().state().browser().unwrap();
    assert_eq!(br.dataset.frames.len(), 5000);
    assert!(h.state().state().files_busy().is_none());

    // A cancelled open: its result never replaces the browser shown.
    let other = d.path().join("other");
    std::fs::create_dir(&other).unwrap();
    std::fs::write(other.join("image_1.png"), b"").unwrap();
    std::fs::write(other.join("depth_1.png"), b"").unwrap();
    h.state_mut().apply(Command::OpenDataset(other));
    h.state_mut().apply(Command::CancelFiles);
    h.run_steps(5);
    std::thread::sleep(Duration::from_millis(200));
    h.run_steps(5);
    assert_eq!(
        h.state().state().browser().unwrap().dataset.frames.len(),
        5000
    );

    // An export: written off the UI thread, then reported.
    let table = d.path().join("metrics.csv");
    h.state_mut().apply(Command::ExportTable(table.clone()));
    assert!(h.state().state().files_busy().is_some());
    wait(&mut h, "the export", |a| a.state().files_busy().is_none());
    assert!(std::fs::read_to_string(&table).unwrap().contains("Avg"));
    assert!(h.state().state().status_line().contains("exported"));
}
