//! The plots: the density sweep's window, confidence against error in the edge band, and the
//! cost curves and x–d slice of a clicked pixel.

use eframe::egui::{self, Color32, Vec2};

use super::grid::Grid;
use super::method_colour;
use super::state::{AppState, Command};
use super::view::texture;
use crate::expand::ExpansionId;
use crate::export::figure;

/// The sweep's window: Avg and bad-3 against density (log), one line per method, the matcher
/// alone as reference.
pub fn sweep_window(ctx: &egui::Context, st: &AppState, out: &mut Vec<Command>) {
    let Some(rows) = st.sweep_rows() else { return };
    let mut open = st.sweep_shown();
    if !open {
        return;
    }
    let unit = st.loaded().map(|l| l.info.unit).unwrap_or("");
    egui::Window::new("density sweep")
        .open(&mut open)
        .default_pos([560.0, 420.0])
        .default_size([760.0, 330.0])
        .show(ctx, |ui| {
            ui.label(format!(
                "uniform signals drawn from GT · guidance {} · x: density of valid GT pixels (log)",
                rows.iter()
                    .find(|r| r.expansion.is_some())
                    .map_or("–", |r| r.guidance.as_str())
            ));
            ui.columns(2, |cols| {
                for (c, (title, pick)) in cols.iter_mut().zip([
                    (format!("Avg ({unit})"), 0usize),
                    ("bad-3 (%)".to_string(), 1usize),
                ]) {
                    c.strong(&title);
                    egui_plot::Plot::new(format!("sweep_{pick}"))
                        .height(240.0)
                        .legend(egui_plot::Legend::default())
                        .x_axis_label("density")
                        .x_axis_formatter(|m, _| format!("{:.2}%", 100.0 * 10f64.powf(m.value)))
                        .show(c, |p| {
                            let mut names: Vec<Option<ExpansionId>> = Vec::new();
                            for r in rows.iter() {
                                if !names.contains(&r.expansion) {
                                    names.push(r.expansion);
                                }
                            }
                            for n in names {
                                let pts: Vec<[f64; 2]> = rows
                                    .iter()
                                    .filter(|r| r.expansion == n)
                                    .filter_map(|r| {
                                        let m = &r.metrics.as_ref()?.all;
                                        let v = if pick == 0 { m.avg } else { m.bad3 }?;
                                        Some([r.density.log10(), v])
                                    })
                                    .collect();
                                let name = n.map_or("matcher D, no hints", |k| k.as_str());
                                let c = method_colour(n);
                                p.line(egui_plot::Line::new(name, pts.clone()).color(c));
                                p.points(egui_plot::Points::new(name, pts).radius(3.0).color(c));
                            }
                        });
                }
            });
        });
    if !open {
        out.push(Command::ShowSweep(false));
    }
}

/// Confidence against error in the GT edge band, per shown method: where the expansion is
/// sure, is it right?
pub fn scatter_ui(ui: &mut egui::Ui, st: &AppState, grid: &Grid) {
    ui.strong("confidence vs |error| (edge band)");
    let series: Vec<(ExpansionId, Vec<[f64; 2]>)> = st
        .shown_keys()
        .iter()
        .filter_map(|k| grid.scatter(&k.id()).map(|s| (k.expansion, s.to_vec())))
        .collect();
    if series.iter().all(|(_, p)| p.is_empty()) {
        ui.label("needs a computed run and a GT");
        return;
    }
    let unit = st.loaded().map(|l| l.info.unit).unwrap_or("");
    let n: usize = series.iter().map(|(_, p)| p.len()).sum();
    ui.label(format!("{n} expanded pixels near GT depth edges"));
    egui_plot::Plot::new("scatter")
        .height(180.0)
        .legend(egui_plot::Legend::default())
        .x_axis_label("C")
        .y_axis_label(format!("|G_exp − GT| ({unit})"))
        .include_x(0.0)
        .include_x(1.0)
        .include_y(0.0)
        .show(ui, |p| {
            for (kind, pts) in series {
                p.points(
                    egui_plot::Points::new(kind.as_str(), pts)
                        .radius(1.0)
                        .color(method_colour(Some(kind))),
                );
            }
        });
}

/// The cost curves c(d) of the clicked pixel (raw, GSM, S³) and its row's x–d slice.
pub fn slice_ui(ui: &mut egui::Ui, st: &AppState, grid: &mut Grid, out: &mut Vec<Command>) {
    let mut s = st.settings.clone();
    ui.horizontal(|ui| {
        ui.strong("cost curves c(d)");
        ui.checkbox(&mut s.slice_aggregated, "after aggregation");
    });
    if let Some(sl) = st.slices() {
        let agg = s.slice_aggregated;
        ui.label(format!(
            "pixel ({}, {}) · S³ from {} · each curve min–max normalised",
            sl.x, sl.row, sl.expansion
        ));
        let plot = egui_plot::Plot::new("slice_plot")
            .height(180.0)
            .legend(egui_plot::Legend::default())
            .x_axis_label("d (px)");
        let gt = sl.gt_row[sl.x];
        let hint = sl.hint_row[sl.x];
        plot.show(ui, |p| {
            for v in &sl.volumes {
                let c = if agg { &v.agg_curve } else { &v.curve };
                let (lo, hi) = c
                    .iter()
                    .fold((u16::MAX, 0u16), |(l, h), &x| (l.min(x), h.max(x)));
                let span = (hi - lo).max(1) as f64;
                let pts: Vec<[f64; 2]> = c
                    .iter()
                    .enumerate()
                    .map(|(d, &x)| [d as f64, (x - lo) as f64 / span])
                    .collect();
                p.line(egui_plot::Line::new(v.name, pts));
            }
            if gt.is_finite() {
                p.vline(egui_plot::VLine::new("GT", gt as f64).color(Color32::RED));
            }
            if hint.is_finite() {
                p.vline(egui_plot::VLine::new("G_exp", hint as f64).color(Color32::GREEN));
            }
        });
        ui.horizontal(|ui| {
            ui.label(format!("x–d slice of row {}:", sl.row));
            for (i, name) in ["raw", "gsm", "s3"].iter().enumerate() {
                ui.selectable_value(&mut s.slice_volume, i, *name);
            }
        });
        // Keyed by the pixel too: a new click redraws the slice.
        let want = (
            s.slice_volume.min(sl.volumes.len().saturating_sub(1)),
            agg,
            sl.row,
            sl.x,
        );
        if grid.slice_tex.as_ref().is_none_or(|(k, _)| *k != want) {
            let v = &sl.volumes[want.0];
            let row = if agg { &v.agg_row } else { &v.cost_row };
            let none = vec![f32::NAN; sl.gt_row.len()];
            let hints = match want.0 {
                1 => &sl.sparse_row,
                2 => &sl.hint_row,
                _ => &none,
            };
            let img = figure::render_slice(row, sl.ndisp, &sl.gt_row, hints, sl.x);
            grid.slice_tex = Some((want, texture(ui.ctx(), "slice", &img)));
        }
        if let Some((_, t)) = &grid.slice_tex {
            let w = ui.available_width();
            ui.add(egui::Image::new((t.id(), Vec2::new(w, 96.0))));
        }
    } else {
        ui.label("click a pixel (needs a stereo pair) for raw / GSM / S³ cost curves");
    }
    if s != st.settings {
        out.push(Command::Settings(Box::new(s)));
    }
}

/// The confidence panel: for every shown run, the sparsification curve beside its oracle, the
/// reliability diagram, and error and C against the signed distance to the GT edge. The curves
/// come with the run from the worker; drawing them costs no computation.
pub fn confidence_window(ctx: &egui::Context, st: &AppState, out: &mut Vec<Command>) {
    if !st.confidence_shown() {
        return;
    }
    let mut open = true;
    let curves = st.confidence_curves();
    egui::Window::new("confidence analysis")
        .open(&mut open)
        .default_pos([300.0, 380.0])
        .default_size([900.0, 420.0])
        .show(ctx, |ui| {
            if curves.is_empty() {
                ui.label("needs a computed run of a scene with GT");
                return;
            }
            ui.horizontal(|ui| {
                for c in &curves {
                    let a = c.analysis;
                    let [r, g, b] = c.colour;
                    ui.colored_label(
                        Color32::from_rgb(r, g, b),
                        format!(
                            "{}: AUSE {} / edges {}, ECE {}",
                            c.name,
                            fmt3(a.all.ause_avg),
                            fmt3(a.edges.ause_avg),
                            fmt3(a.calibration.ece)
                        ),
                    );
                }
            });
            ui.horizontal(|ui| {
                if ui.button("export figure…").clicked() {
                    out.push(Command::Ask(Box::new(super::dialogs::Ask::save(
                        "figure",
                        &["png", "svg"],
                        "confidence.png",
                        super::dialogs::Then::ExportConfidenceFigure,
                    ))));
                }
                if ui.button("export CSV…").clicked() {
                    out.push(Command::Ask(Box::new(super::dialogs::Ask::save(
                        "CSV",
                        &["csv"],
                        "confidence.csv",
                        super::dialogs::Then::ExportConfidenceTable,
                    ))));
                }
            });
            let panels = crate::export::confidence::panels(&curves);
            ui.columns(panels.len(), |cols| {
                for (k, (c, p)) in cols.iter_mut().zip(&panels).enumerate() {
                    c.strong(&p.title);
                    egui_plot::Plot::new(format!("confidence_{k}"))
                        .height(300.0)
                        .legend(egui_plot::Legend::default())
                        .x_axis_label(p.x_label.clone())
                        .y_axis_label(p.y_label.clone())
                        .include_y(0.0)
                        .show(c, |plot| {
                            for s in &p.series {
                                let pts: Vec<[f64; 2]> =
                                    s.points.iter().map(|&(x, y)| [x, y]).collect();
                                let [r, g, b] = s.colour.unwrap_or([200, 200, 200]);
                                let colour = if s.faint {
                                    Color32::from_rgba_unmultiplied(r, g, b, 110)
                                } else {
                                    Color32::from_rgb(r, g, b)
                                };
                                let width = if s.faint { 1.0 } else { 2.0 };
                                plot.line(
                                    egui_plot::Line::new(s.name.clone(), pts)
                                        .color(colour)
                                        .width(width),
                                );
                            }
                        });
                }
            });
        });
    if !open {
        out.push(Command::ShowConfidence(false));
    }
}

fn fmt3(v: Option<f64>) -> String {
    v.map_or("–".into(), |v| format!("{v:.3}"))
}
