//! The inspection app driven through egui_kittest, by the labels a user sees: open the sample,
//! hover for the readout, switch methods, click for cost curves, export, and a bad scene that
//! leaves the previous one in place.
#![cfg(feature = "gui")]

use std::time::{Duration, Instant};

use egui_kittest::kittest::Queryable;
use egui_kittest::Harness;
use superdense::app::worker::LoadSpec;
use superdense::app::{App, LaunchOptions};
use superdense::expand::ExpansionKind;
use superdense::guide::gsm::GsmParams;
use superdense::pipeline::EvalParams;
use superdense::scene::SceneSpec;
use superdense::stereo::StereoParams;

fn harness() -> Harness<'static, App> {
    let load = LoadSpec {
        scene: SceneSpec::default(),
        sample: None,
        seed: 0,
        eval: EvalParams::default(),
        stereo: Some(StereoParams::default()),
        gsm: GsmParams::default(),
    };
    Harness::builder()
        .with_size([1600.0, 1000.0])
        .build_eframe(|cc| {
            App::new(
                cc,
                LaunchOptions {
                    load,
                    screenshot: None,
                },
            )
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
    wait(&mut h, "the first result", App::has_result);
    assert!(h.state().error().is_none(), "{:?}", h.state().error());

    // Hover the G_exp view: the readout shows every map's value there.
    h.hover_at(egui::pos2(930.0, 230.0));
    h.run_steps(2);
    let (x, y) = h.state().hovered().expect("a view is under the pointer");
    assert!(x < 741 && y < 500);
    h.get_by_label_contains("G_exp ");
    h.get_by_label_contains("D_out ");

    // Switch the method with its shortcut (4 = SLIC), as a user does.
    h.key_press(egui::Key::Num4);
    wait(&mut h, "the SLIC result", |a| {
        a.settings.expansion == ExpansionKind::Slic && a.has_result()
    });
    assert_eq!(h.state().cached_runs(), 2, "both runs cached");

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
    wait(&mut h, "the cost curves", |a| a.slices().is_some());
    let s = h.state().slices().unwrap();
    assert_eq!(s.volumes.len(), 3);
    assert_eq!(s.volumes[0].curve.len(), 64);
    h.get_by_label_contains("each curve min–max normalised");

    // Export the grid and the metrics table.
    let d = tempfile::tempdir().unwrap();
    let png = d.path().join("grid.png");
    h.state().export_grid(&png).unwrap();
    let img = image::open(&png).unwrap();
    assert_eq!((img.width(), img.height()), (3 * 741 + 16, 2 * 500 + 8));
    let tex = d.path().join("metrics.tex");
    h.state().export_table(&tex).unwrap();
    let t = std::fs::read_to_string(&tex).unwrap();
    assert!(
        t.contains("base D (stereo)") && t.contains("slic") && t.contains("\\begin{tabular}"),
        "{t}"
    );

    // 3D: the sample has a calibration, so the rerun buttons are there and enabled; the
    // recording of the scene and both cached runs is written whole on its own thread.
    #[cfg(feature = "rerun")]
    {
        assert!(h.state().has_3d());
        use egui_kittest::kittest::NodeT;
        let button = h.get_by_label("3D view");
        assert!(
            !button.accesskit_node().is_disabled(),
            "3D view is disabled on the sample"
        );
        h.get_by_label("save .rrd…");
        let rrd = d.path().join("app.rrd");
        let ctx = h.ctx.clone();
        h.state_mut().record_3d(&ctx, Some(rrd.clone()));
        wait(&mut h, "the recording", |a| !a.recording_busy());
        assert!(h.state().error().is_none(), "{:?}", h.state().error());
        assert!(std::fs::metadata(&rrd).unwrap().len() > 1_000_000);
        h.get_by_label_contains("saved ");
    }
}

#[test]
fn the_signal_picker_redraws_the_sparse_signal() {
    let mut h = harness();
    wait(&mut h, "the first result", App::has_result);
    h.get_by_role(egui::accesskit::Role::TextInput).click();
    h.run_steps(1);
    h.get_by_role(egui::accesskit::Role::TextInput)
        .type_text("lines:8");
    h.run_steps(2);
    assert!(
        h.state().sample_text() == "lines:8",
        "typed {:?}",
        h.state().sample_text()
    );
    h.get_by_label("apply").click();
    wait(&mut h, "the line signal", |a| {
        a.signal_source().is_some_and(|s| s.starts_with("lines:8")) && a.has_result()
    });
    // A wrong spec is an error in the window; the scene stays.
    h.get_by_role(egui::accesskit::Role::TextInput).click();
    h.run_steps(1);
    h.get_by_role(egui::accesskit::Role::TextInput)
        .type_text("x");
    h.run_steps(2);
    h.get_by_label("apply").click();
    h.run_steps(2);
    assert!(
        h.state().error().is_some_and(|e| e.contains("--sample")),
        "{:?}",
        h.state().error()
    );
    assert!(h.state().signal_source().unwrap().starts_with("lines:8"));
}

#[test]
fn a_scene_that_fails_to_load_leaves_the_previous_one() {
    let mut h = harness();
    wait(&mut h, "the first result", App::has_result);
    let d = tempfile::tempdir().unwrap();
    h.state_mut().open_path(d.path().join("no-such-scene"));
    wait(&mut h, "the load error", |a| a.error().is_some());
    assert!(h.state().error().unwrap().contains("no-such-scene"));
    assert!(h.state().has_result(), "the sample is still shown");
    h.get_by_label_contains("no-such-scene");
}
