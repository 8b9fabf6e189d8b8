//! The panels around the views: the top bar (open, status, progress, errors), the side panel
//! (signal, method, guidance, display, sweep, export, 3D) and the bottom panel (readout,
//! metrics, plots). They read the state and emit [`Command`]s; widgets edit copies.

use std::path::PathBuf;

use eframe::egui::{self, Color32, RichText};

use super::dialogs::{Ask, Then};
use super::grid::Grid;
use super::plots;
use super::state::{AppState, Command};
use super::view::colorbar_ui;
use crate::expand;
use crate::export::colormap;
use crate::views;

/// Where to save the figure (PNG or SVG).
pub fn ask_figure() -> Command {
    Command::Ask(Box::new(Ask::save(
        "figure",
        &["png", "svg"],
        "superdense_figure.png",
        Then::ExportFigure,
    )))
}

/// A method's controls asking for files: the answer sets that method's parameter.
struct Dialogs<'a> {
    method: expand::ExpansionId,
    out: &'a mut Vec<Command>,
}

impl expand::method::ControlEnv for Dialogs<'_> {
    fn ask_file(&mut self, field: &'static str, what: &str, extensions: &[&str]) {
        self.out.push(Command::Ask(Box::new(Ask::open(
            what,
            extensions,
            Then::MethodFile(self.method, field),
        ))));
    }
}

fn ask(out: &mut Vec<Command>, a: Ask) {
    out.push(Command::Ask(Box::new(a)));
}

/// A one-line text field showing `now`; the edited text when the user changed it.
fn text_field(ui: &mut egui::Ui, now: &str, width: f32, hint: &str) -> Option<String> {
    let mut text = now.to_string();
    ui.add(
        egui::TextEdit::singleline(&mut text)
            .desired_width(width)
            .hint_text(hint),
    );
    (text != now).then_some(text)
}

pub fn top_ui(ui: &mut egui::Ui, st: &AppState, out: &mut Vec<Command>) {
    ui.horizontal(|ui| {
        if ui.button("Open folder…").clicked() {
            ask(out, Ask::folder(Then::OpenPath));
        }
        if ui.button("Open image…").clicked() {
            ask(
                out,
                Ask::open("image", &["png", "jpg", "jpeg"], Then::OpenPath),
            );
        }
        ui.menu_button("Open dataset…", |ui| {
            if ui
                .button("folder…")
                .on_hover_text(
                    "A dataset folder, or an `superdense eval` output folder with its results",
                )
                .clicked()
            {
                ask(out, Ask::folder(Then::OpenDataset));
                ui.close();
            }
            if ui.button("manifest…").clicked() {
                ask(
                    out,
                    Ask::open("manifest", &["csv", "json"], Then::OpenDataset),
                );
                ui.close();
            }
        });
        if st.browser().is_some() && !st.browser_shown() && ui.button("Dataset").clicked() {
            out.push(Command::ShowDataset(true));
        }
        let shown = st.confidence_shown();
        if ui
            .selectable_label(shown, "Confidence")
            .on_hover_text(
                "Sparsification curves and AUSE, reliability and ECE, error and C by distance \
                 to the GT edge, for the shown runs",
            )
            .clicked()
        {
            out.push(Command::ShowConfidence(!shown));
        }
        if st.inspection().is_some() && !st.inspector_shown() && ui.button("Inspector").clicked() {
            out.push(Command::ShowInspector(true));
        }
        ui.menu_button("Recent", |ui| {
            for r in &st.settings.recent {
                if ui.button(r).clicked() {
                    out.push(Command::OpenPath(PathBuf::from(r)));
                    ui.close();
                }
            }
        });
        ui.separator();
        ui.label(st.status_line());
        if let Some(what) = st.files_busy() {
            ui.separator();
            ui.spinner();
            ui.label(what);
            if ui
                .button("Cancel")
                .on_hover_text("Forget this file job (its result will not change anything)")
                .clicked()
            {
                out.push(Command::CancelFiles);
            }
        }
        if let Some(a) = st.activity() {
            ui.separator();
            match a.control.progress() {
                Some((done, total)) => {
                    ui.add(
                        egui::ProgressBar::new(done as f32 / total as f32)
                            .desired_width(200.0)
                            .text(format!("{}: {done}/{total} {}", a.what, a.unit)),
                    );
                }
                None => {
                    ui.spinner();
                    ui.label(&a.what);
                }
            }
            if a.run.is_some()
                && ui
                    .button("Cancel")
                    .on_hover_text("Stop this run (and the other shown runs not computed yet)")
                    .clicked()
            {
                out.push(Command::Cancel);
            }
        } else if st.any_shown_stopped() {
            ui.separator();
            ui.label("cancelled");
            if ui.button("Recompute").clicked() {
                out.push(Command::Retry);
            }
        }
    });
    if let Some(e) = st.error() {
        ui.horizontal(|ui| {
            ui.label(RichText::new(format!("Error: {e}")).color(Color32::from_rgb(255, 120, 100)));
            if ui.small_button("dismiss").clicked() {
                out.push(Command::DismissError);
            }
        });
    }
    if let Some(n) = st.notice() {
        ui.horizontal(|ui| {
            // Monospace: the report is a Markdown table, read as one.
            ui.label(RichText::new(n).monospace());
            if ui.small_button("dismiss").clicked() {
                out.push(Command::DismissError);
            }
        });
    }
}

fn signal_ui(ui: &mut egui::Ui, st: &AppState, out: &mut Vec<Command>) {
    ui.heading("Sparse signal");
    if let Some(src) = st.signal_source() {
        ui.label(RichText::new(format!("now: {src}")).weak());
    }
    ui.horizontal(|ui| {
        if ui
            .button("map file…")
            .on_hover_text("A sparse map (.pfm, .npy, .npz, .png; invalid or 0 = no point)")
            .clicked()
        {
            ask(
                out,
                Ask::open(
                    "sparse map",
                    &["pfm", "npy", "npz", "png"],
                    Then::SparseFile,
                ),
            );
        }
        if ui
            .button("LiDAR scan…")
            .on_hover_text("A raw KITTI Velodyne scan (.bin), projected with the scene's calib")
            .clicked()
        {
            ask(out, Ask::open("Velodyne scan", &["bin"], Then::Lidar));
        }
        if ui
            .button("scene's own")
            .on_hover_text("The signal the scene folder provides (or 15 % drawn from GT)")
            .clicked()
        {
            out.push(Command::SceneSignal);
        }
    });
    ui.horizontal(|ui| {
        ui.label("draw");
        if let Some(t) = text_field(ui, st.sample_text(), 110.0, "uniform:0.15") {
            out.push(Command::SampleText(t));
        }
        let mut seed = st.seed();
        ui.add(egui::DragValue::new(&mut seed).prefix("seed "));
        if seed != st.seed() {
            out.push(Command::Seed(seed));
        }
    });
    ui.horizontal(|ui| {
        if ui
            .button("apply")
            .on_hover_text("uniform:FRACTION, lines:N or radar:N; empty = the scene's own signal")
            .clicked()
        {
            out.push(Command::ApplySample);
        }
        ui.label(RichText::new("uniform:F · lines:N · radar:N").weak());
    });
}

/// Method, guidance and their parameters: the menus and controls come from the registries.
fn method_ui(ui: &mut egui::Ui, st: &AppState, s: &mut super::Settings, out: &mut Vec<Command>) {
    ui.heading("Expansion");
    egui::ComboBox::from_label("method")
        .selected_text(s.expansion.as_str())
        .show_ui(ui, |ui| {
            for &k in expand::all() {
                ui.selectable_value(&mut s.expansion, k, k.as_str())
                    .on_hover_text(k.info().help);
            }
        });
    egui::ComboBox::from_label("guidance")
        .selected_text(s.guidance.as_str())
        .show_ui(ui, |ui| {
            for g in st.guidances() {
                ui.selectable_value(&mut s.guidance, g, g.as_str())
                    .on_hover_text(g.guidance().map_or("", |x| x.info().help));
            }
        });
    if let (Some(_), Ok(g)) = (st.loaded(), s.guidance.guidance()) {
        let id = s.guidance;
        let (mut draft, now) = st.guide_params(id);
        if g.controls(ui, &mut draft) {
            out.push(Command::GuideDraft(id, draft.clone()));
        }
        if now.is_some_and(|now| now != draft)
            && ui
                .button(format!("apply {} settings", g.info().label))
                .on_hover_text("Re-runs with these settings (rebuilds the scene's evaluator)")
                .clicked()
        {
            out.push(Command::ApplyGuide(id));
        }
    }
    ui.checkbox(&mut s.columns, "compare methods in columns (C)");
    if s.columns {
        ui.horizontal_wrapped(|ui| {
            ui.label("columns:");
            for &k in expand::all() {
                let mut on = s.column_methods.contains(&k);
                if ui.checkbox(&mut on, k.as_str()).changed() {
                    s.column_methods.retain(|m| *m != k);
                    if on {
                        s.column_methods.push(k);
                        s.column_methods
                            .sort_by_key(|m| expand::all().iter().position(|a| a == m));
                    }
                }
            }
        });
        ui.label(RichText::new("parameters below apply to every column").weak());
    }
    let p = &mut s.params;
    if let Ok(method) = s.expansion.method() {
        if method.uses_common() || s.columns {
            ui.add(egui::Slider::new(&mut p.common.radius, 1..=32).text("L (patch 2L+1)"));
            ui.add(egui::Slider::new(&mut p.common.falloff_px, 0.5..=16.0).text("falloff px"));
        }
        let id = s.expansion;
        let mut own = p.raw(id);
        if method.controls(ui, &mut own, &mut Dialogs { method: id, out }) {
            p.methods.set_raw(id, own);
        }
    }
}

fn display_ui(ui: &mut egui::Ui, st: &AppState, s: &mut super::Settings, out: &mut Vec<Command>) {
    ui.heading("Display");
    if let (Some(l), Some((lo, hi))) = (st.loaded(), st.range()) {
        let unit = l.info.unit;
        let (mut a, mut b) = (lo, hi);
        ui.horizontal(|ui| {
            ui.label(format!("range ({unit})"));
            ui.add(egui::DragValue::new(&mut a).speed(0.1).prefix("lo "));
            ui.add(egui::DragValue::new(&mut b).speed(0.1).prefix("hi "));
        });
        if (a, b) != (lo, hi) {
            out.push(Command::Range(a, b));
        }
        if ui.small_button("reset range").clicked() {
            out.push(Command::ResetRange);
        }
    }
    if let Some((lo, hi)) = st.range() {
        colorbar_ui(ui, "values", lo, hi, |v| colormap::turbo(v, lo, hi));
        colorbar_ui(ui, "C", 0.0, 1.0, colormap::confidence);
        colorbar_ui(ui, "error", 0.0, 1.0, |t| {
            colormap::KITTI_BINS[((t * 10.0) as usize).min(9)].1
        });
        ui.label(
            RichText::new("error bins double from 1/16 of min(3 px, 5 %); the 5th/6th edge is D1")
                .weak()
                .small(),
        );
    }
    ui.checkbox(
        &mut s.show_edges,
        "overlay GT depth edges (edges region, E)",
    );
    ui.checkbox(
        &mut s.show_image_edges,
        "overlay image edges (|grad I| > 40)",
    );
    if let Some(l) = st.loaded() {
        let now = l.spec.config.eval.regions.edge_width;
        let (mut w, _) = st.edge_width();
        ui.horizontal(|ui| {
            ui.add(
                egui::DragValue::new(&mut w)
                    .range(1..=32)
                    .prefix("edge band ±")
                    .suffix(" px"),
            );
            if w != st.edge_width().0 {
                out.push(Command::EdgeWidth(w));
            }
            if ui
                .add_enabled(w != now, egui::Button::new("apply band"))
                .on_hover_text("Re-evaluates every run with this band (reloads the scene)")
                .clicked()
            {
                out.push(Command::ApplyEdgeWidth);
            }
        });
    }
    let columns = s.columns;
    ui.collapsing(
        if columns {
            "views (rows of the columns)"
        } else {
            "views"
        },
        |ui| {
            let shown = if columns {
                &mut s.column_views
            } else {
                &mut s.views
            };
            for v in views::registry() {
                let mut on = shown.contains(&v.id);
                if ui.checkbox(&mut on, v.title).changed() {
                    if on {
                        shown.push(v.id);
                    } else {
                        shown.retain(|x| *x != v.id);
                    }
                }
            }
        },
    );
    if ui.button("reset zoom (R)").clicked() {
        s.transform = super::Transform::default();
    }
}

fn tools_ui(ui: &mut egui::Ui, st: &AppState, out: &mut Vec<Command>) {
    ui.heading("Density sweep");
    ui.horizontal(|ui| {
        ui.label("densities");
        if let Some(t) = text_field(ui, st.sweep_text(), 150.0, "0.002,0.01,0.15") {
            out.push(Command::SweepText(t));
        }
    });
    ui.horizontal(|ui| {
        if ui
            .button("run sweep")
            .on_hover_text(
                "Uniform signals at these densities; the shown methods under the current \
                 guidance (paper Fig. 7)",
            )
            .clicked()
        {
            out.push(Command::StartSweep);
        }
        if st.sweep_rows().is_some() && ui.button("show").clicked() {
            out.push(Command::ShowSweep(true));
        }
    });
    if cfg!(feature = "train") {
        ui.separator();
        ui.heading("Fit S³");
        if ui
            .button("fit S³ to this scene…")
            .on_hover_text(
                "Fine-tunes S³'s current model on this scene's own sparse points, without GT: \
                 each step holds out a part of them as the targets of the rest. A tenth is kept \
                 apart to score the fit beside nearest and ad-hoc. Writes the model, then S³ \
                 uses it. Runs in the background; Cancel stops it.",
            )
            .clicked()
        {
            ask(
                out,
                Ask::save("ONNX model", &["onnx"], "s3-fitted.onnx", Then::FitS3),
            );
        }
    }
    ui.separator();
    ui.heading("Export");
    if ui
        .button("figure… (.png/.svg, Ctrl+S)")
        .on_hover_text("The grid with titles and colour bars, at native resolution")
        .clicked()
    {
        out.push(ask_figure());
    }
    if ui.button("metrics table… (.md/.csv/.tex)").clicked() {
        ask(
            out,
            Ask::save(
                "table",
                &["md", "csv", "tex"],
                "metrics.md",
                Then::ExportTable,
            ),
        );
    }
    ui.separator();
    ui.heading("3D (rerun)");
    let busy = st.recording_busy();
    let enabled = cfg!(feature = "rerun") && !busy && st.has_3d();
    let why = if !cfg!(feature = "rerun") {
        "built without the `rerun` feature"
    } else if !st.has_3d() {
        "the scene has no calibration to back-project with"
    } else {
        "GT, base and every computed run as depth maps and point clouds"
    };
    ui.horizontal(|ui| {
        if ui
            .add_enabled(enabled, egui::Button::new("3D view"))
            .on_hover_text(why)
            .on_disabled_hover_text(why)
            .clicked()
        {
            out.push(Command::Record3d(None));
        }
        if ui
            .add_enabled(enabled, egui::Button::new("save .rrd…"))
            .on_hover_text(why)
            .on_disabled_hover_text(why)
            .clicked()
        {
            ask(
                out,
                Ask::save(
                    "rerun recording",
                    &["rrd"],
                    "superdense.rrd",
                    Then::Record3d,
                ),
            );
        }
        if busy {
            ui.spinner();
        }
    });
}

pub fn side_ui(ui: &mut egui::Ui, st: &AppState, out: &mut Vec<Command>) {
    let mut s = st.settings.clone();
    signal_ui(ui, st, out);
    ui.separator();
    method_ui(ui, st, &mut s, out);
    ui.separator();
    display_ui(ui, st, &mut s, out);
    ui.separator();
    tools_ui(ui, st, out);
    if s != st.settings {
        out.push(Command::Settings(Box::new(s)));
    }
}

fn readout_ui(ui: &mut egui::Ui, st: &AppState) {
    ui.strong("readout");
    let Some((x, y)) = st.hovered().or(st.slices().map(|s| (s.x, s.row))) else {
        ui.label("hover a view");
        return;
    };
    ui.monospace(format!("x {x:>5}  y {y:>5}"));
    let unit = st.loaded().map(|l| l.info.unit).unwrap_or("");
    let fmt = |v: Option<f32>| v.map(|v| format!("{v:.3}")).unwrap_or("–".into());
    let readout = st.readout(x, y);
    let unit_of = |name: &str| if name == "C" { "" } else { unit };
    for (name, v) in readout.scene_rows() {
        ui.monospace(format!("{name:<8} {:>9} {unit}", fmt(v)));
    }
    if let [run] = &readout.runs[..] {
        for (name, v) in run.rows() {
            ui.monospace(format!("{name:<8} {:>9} {}", fmt(v), unit_of(name)));
        }
        return;
    }
    // One column per method.
    egui::Grid::new("readout_grid").show(ui, |ui| {
        ui.monospace(unit);
        for r in &readout.runs {
            ui.monospace(r.expansion.as_str());
        }
        ui.end_row();
        for (i, name) in ["G_exp", "C", "D_out", "|error|"].iter().enumerate() {
            ui.monospace(*name);
            for r in &readout.runs {
                ui.monospace(fmt(r.rows()[i].1));
            }
            ui.end_row();
        }
    });
}

fn metrics_ui(ui: &mut egui::Ui, st: &AppState) {
    ui.strong("metrics (computed runs; best of each guidance in green)");
    let t = st.metrics_table().shown();
    let best = t.best();
    egui::ScrollArea::both()
        .id_salt("metrics")
        .max_height(200.0)
        .show(ui, |ui| {
            egui::Grid::new("metrics_grid")
                .striped(true)
                .show(ui, |ui| {
                    for c in &t.columns {
                        ui.strong(&c.name);
                    }
                    ui.end_row();
                    for (i, r) in t.rows.iter().enumerate() {
                        for (j, c) in r.cells.iter().enumerate() {
                            let text = c.text();
                            if best.contains(&(i, j)) {
                                ui.label(
                                    RichText::new(text)
                                        .strong()
                                        .color(Color32::from_rgb(120, 230, 140)),
                                );
                            } else {
                                ui.label(text);
                            }
                        }
                        ui.end_row();
                    }
                });
        });
}

pub fn bottom_ui(ui: &mut egui::Ui, st: &AppState, grid: &mut Grid, out: &mut Vec<Command>) {
    ui.horizontal_top(|ui| {
        ui.vertical(|ui| {
            ui.set_width(220.0);
            readout_ui(ui, st);
        });
        ui.separator();
        ui.vertical(|ui| {
            ui.set_width(520.0);
            metrics_ui(ui, st);
        });
        ui.separator();
        ui.vertical(|ui| {
            ui.set_width(250.0);
            plots::scatter_ui(ui, st, grid);
        });
        ui.separator();
        ui.vertical(|ui| plots::slice_ui(ui, st, grid, out));
    });
}
