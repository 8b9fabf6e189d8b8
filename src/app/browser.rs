//! The dataset browser's window: the frames with per-method metrics under one guidance,
//! sortable (worst first), a row opens its frame in the inspector; a strip and box plot per
//! method; evaluation in the background with progress; exports.

use eframe::egui::{self, Color32, RichText};

use super::dataset::{SortKey, Stat};
use super::dialogs::{Ask, Then};
use super::method_colour;
use super::state::{AppState, Command};
use crate::export::plot::{box_spread, strip_offset};

pub fn window(ctx: &egui::Context, st: &AppState, out: &mut Vec<Command>) {
    let Some(b) = st.browser() else { return };
    let mut open = st.browser_shown();
    if !open {
        return;
    }
    egui::Window::new(format!("dataset {}", b.dataset.name))
        .open(&mut open)
        .default_pos([300.0, 120.0])
        .default_size([900.0, 560.0])
        .show(ctx, |ui| {
            ui.horizontal(|ui| {
                ui.label(format!(
                    "{} · {} frames · {}",
                    b.dataset.kind.as_str(),
                    b.dataset.frames.len(),
                    b.source
                ));
            });
            ui.horizontal(|ui| {
                match b.progress() {
                    Some((done, total)) => {
                        ui.add(
                            egui::ProgressBar::new(done as f32 / total.max(1) as f32)
                                .desired_width(220.0)
                                .text(format!("evaluating: {done}/{total} frames")),
                        );
                        if ui.button("Stop").clicked() {
                            out.push(Command::CancelDataset);
                        }
                    }
                    None => {
                        let plan = st.dataset_plan();
                        let what = format!(
                            "every expansion under {}, seed {}, the current settings",
                            plan.guidances.first().map_or("–", |g| g.as_str()),
                            plan.seeds.first().copied().unwrap_or(0)
                        );
                        if ui
                            .button("Evaluate")
                            .on_hover_text(format!(
                                "Evaluate every frame in the background: {what}"
                            ))
                            .clicked()
                        {
                            out.push(Command::EvaluateDataset);
                        }
                    }
                }
                if b.eval_datasets.len() > 1 {
                    ui.separator();
                    ui.label("dataset");
                    egui::ComboBox::from_id_salt("eval dataset")
                        .selected_text(&b.dataset.name)
                        .show_ui(ui, |ui| {
                            for n in &b.eval_datasets {
                                if ui.selectable_label(*n == b.dataset.name, n).clicked() {
                                    out.push(Command::PickDataset(n.clone()));
                                }
                            }
                        });
                }
                let guidances = b.guidances();
                if !guidances.is_empty() {
                    ui.separator();
                    ui.label("guidance");
                    let now = b.guidance;
                    egui::ComboBox::from_id_salt("dataset guidance")
                        .selected_text(now.map_or("–", |g| g.as_str()))
                        .show_ui(ui, |ui| {
                            for g in guidances {
                                if ui.selectable_label(now == Some(g), g.as_str()).clicked() {
                                    out.push(Command::DatasetGuidance(g));
                                }
                            }
                        });
                }
                ui.separator();
                if ui.button("Export figure…").clicked() {
                    let name = format!("{}_per_frame.png", b.dataset.name);
                    out.push(Command::Ask(Box::new(Ask::save(
                        "figure",
                        &["png", "svg"],
                        &name,
                        Then::ExportDatasetFigure,
                    ))));
                }
                if ui.button("Export table…").clicked() {
                    let name = format!("{}_frames.csv", b.dataset.name);
                    out.push(Command::Ask(Box::new(Ask::save(
                        "table",
                        &["csv", "md", "tex"],
                        &name,
                        Then::ExportDatasetTable,
                    ))));
                }
            });
            ui.separator();
            strip_plot(ui, b);
            ui.separator();
            table(ui, b, out);
        });
    if !open {
        out.push(Command::ShowDataset(false));
    }
}

/// Per expansion: every frame's primary metric as a point (jittered by frame), over a box
/// (quartiles, whiskers at the extremes).
fn strip_plot(ui: &mut egui::Ui, b: &super::dataset::Browser) {
    let strips = b.strips();
    if strips.iter().all(|s| s.1.is_empty()) {
        ui.label("no results yet: Evaluate, or open an `superdense eval` output folder");
        return;
    }
    let metric = b.metrics()[0];
    let names: Vec<String> = strips.iter().map(|s| s.0.to_string()).collect();
    egui_plot::Plot::new("dataset strips")
        .height(170.0)
        .y_axis_label(metric.label)
        .x_axis_formatter(move |m, _| {
            let i = m.value.round();
            if (m.value - i).abs() < 1e-6 && i >= 0.0 {
                names.get(i as usize).cloned().unwrap_or_default()
            } else {
                String::new()
            }
        })
        .allow_scroll(false)
        .show(ui, |p| {
            for (i, (e, values)) in strips.iter().enumerate() {
                let c = method_colour(Some(*e));
                let mut v: Vec<f64> = values.iter().map(|x| x.1).collect();
                v.sort_by(f64::total_cmp);
                if let Some([lo, q1, med, q3, hi]) = box_spread(&v) {
                    let elem = egui_plot::BoxElem::new(
                        i as f64,
                        egui_plot::BoxSpread::new(lo, q1, med, q3, hi),
                    )
                    .box_width(0.5)
                    .fill(c.gamma_multiply(0.15))
                    .stroke(egui::Stroke::new(1.0, c));
                    p.box_plot(egui_plot::BoxPlot::new(e.as_str(), vec![elem]).color(c));
                }
                let pts: Vec<[f64; 2]> = values
                    .iter()
                    .enumerate()
                    .map(|(k, (_, y))| [i as f64 + 0.35 * strip_offset(k), *y])
                    .collect();
                p.points(egui_plot::Points::new(e.as_str(), pts).radius(2.5).color(c));
            }
        });
}

fn table(ui: &mut egui::Ui, b: &super::dataset::Browser, out: &mut Vec<Command>) {
    let cols = b.columns();
    let rows = b.rows();
    let arrow = |k: SortKey| {
        if b.sort == k {
            if b.descending {
                " v"
            } else {
                " ^"
            }
        } else {
            ""
        }
    };
    ui.label("click a column to sort (worst first, again to reverse); click a frame to open it");
    egui::ScrollArea::both().max_height(300.0).show(ui, |ui| {
        egui::Grid::new("dataset table")
            .striped(true)
            .min_col_width(60.0)
            .show(ui, |ui| {
                if ui
                    .button(format!("frame{}", arrow(SortKey::Frame)))
                    .clicked()
                {
                    out.push(Command::SortDataset(SortKey::Frame));
                }
                for c in &cols {
                    let k = SortKey::Column(c.expansion, c.stat);
                    if ui.button(format!("{}{}", c.label, arrow(k))).clicked() {
                        out.push(Command::SortDataset(k));
                    }
                }
                ui.end_row();
                for r in &rows {
                    if ui
                        .link(&r.frame)
                        .on_hover_text("open this frame in the inspector")
                        .clicked()
                    {
                        out.push(Command::OpenFrame(r.frame.clone()));
                    }
                    if let Some(e) = &r.error {
                        ui.label(RichText::new(e).color(Color32::from_rgb(255, 120, 100)));
                    } else {
                        for (v, c) in r.cells.iter().zip(&cols) {
                            let text = v.map_or("–".to_string(), |v| {
                                let d = b.metric(c.stat).digits;
                                if c.stat == Stat::VsNearest {
                                    format!("{v:+.d$}")
                                } else {
                                    format!("{v:.d$}")
                                }
                            });
                            ui.label(text);
                        }
                    }
                    ui.end_row();
                }
            });
    });
}
