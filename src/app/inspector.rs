//! The contribution inspector: a clicked pixel's sources drawn over every view of their run
//! (a line to the pixel and a disc per source, sized by its weight share in Eq. 1, ringed red
//! when the GT puts it on another surface), and a window with each shown run's table — position,
//! d_k, C_k at the pixel, share, surface — the Eq. 1 sums, G_exp, Eq. 2's C, the GT and the
//! error, and the chosen source's image crop and confidence patch.

use std::collections::HashMap;

use eframe::egui::{self, Color32, RichText, TextureHandle};
use image::{Rgb, RgbImage};

use super::marks::Marks;
use super::method_colour;
use super::state::{AppState, Command};
use super::view::texture;
use crate::expand::explain::{Explanation, Rule};
use crate::export::colormap;

/// The marks of run `id`'s views, once its explanation arrived.
pub fn marks(st: &AppState, id: &str) -> Option<Marks> {
    let e = st.inspection()?.of(id)?;
    Some(Marks {
        pixel: (e.x, e.y),
        sources: e
            .sources
            .iter()
            .map(|s| (s.x, s.y, s.share, s.same_surface.map(|b| !b)))
            .collect(),
    })
}

/// Thumbnail textures of the chosen sources, made once per (run, pixel, source).
#[derive(Default)]
pub struct Thumbs {
    cache: HashMap<String, (TextureHandle, TextureHandle)>,
}

impl Thumbs {
    fn get(
        &mut self,
        ctx: &egui::Context,
        st: &AppState,
        id: &str,
        e: &Explanation,
        source: usize,
    ) -> Option<(TextureHandle, TextureHandle)> {
        let key = format!("{id}|{}|{}|{source}", e.x, e.y);
        if let Some(t) = self.cache.get(&key) {
            return Some(t.clone());
        }
        let l = st.loaded()?;
        let k = e.sources.iter().position(|s| s.index == source)?;
        let (s, patch) = (&e.sources[k], e.patches.get(k)?);
        let side = patch.side() as u32;
        let left = &l.scene.left;
        let (w, h) = (left.width() as i64, left.height() as i64);
        let crop = RgbImage::from_fn(side, side, |i, j| {
            let x = (s.x as i64 + i as i64 - patch.reach as i64).clamp(0, w - 1);
            let y = (s.y as i64 + j as i64 - patch.reach as i64).clamp(0, h - 1);
            *left.get_pixel(x as u32, y as u32)
        });
        let conf = RgbImage::from_fn(side, side, |i, j| {
            Rgb(colormap::confidence(patch.values[(j * side + i) as usize]))
        });
        if self.cache.len() > 64 {
            self.cache.clear();
        }
        let t = (
            texture(ctx, &format!("crop {key}"), &crop),
            texture(ctx, &format!("patch {key}"), &conf),
        );
        self.cache.insert(key, t.clone());
        Some(t)
    }
}

fn opt(v: Option<f32>) -> String {
    v.map_or("–".into(), |v| format!("{v:.3}"))
}

/// The inspector's window.
pub fn window(ctx: &egui::Context, st: &AppState, thumbs: &mut Thumbs, out: &mut Vec<Command>) {
    if !st.inspector_shown() {
        return;
    }
    let Some(insp) = st.inspection() else { return };
    let unit = st.loaded().map(|l| l.info.unit).unwrap_or("");
    let mut open = true;
    egui::Window::new("inspector")
        .open(&mut open)
        .default_pos([980.0, 90.0])
        .default_size([520.0, 560.0])
        .show(ctx, |ui| {
            ui.strong(format!("pixel ({}, {})", insp.x, insp.y));
            if insp.items.is_empty() {
                ui.horizontal(|ui| {
                    ui.spinner();
                    ui.label("replaying the patches that cover this pixel…");
                });
                return;
            }
            egui::ScrollArea::vertical().show(ui, |ui| {
                for item in &insp.items {
                    let colour = method_colour(Some(item.expansion));
                    ui.separator();
                    ui.label(RichText::new(item.expansion.info().label).strong().color(colour));
                    let e = match &item.result {
                        Ok(e) => e,
                        Err(why) => {
                            ui.label(why);
                            continue;
                        }
                    };
                    let rule = match e.rule {
                        Rule::Eq1 => "Eq. 1 over the covering patches, C by Eq. 2",
                        Rule::Nearest => "the nearest point's value (no merging)",
                        Rule::Source => "a sparse point: its own value, C = 1",
                        Rule::Empty => "no patch covers this pixel",
                        Rule::BelowFloor => {
                            "Eq. 1 over the covering patches, C below the floor (--s3-min-c): left unexpanded"
                        }
                        Rule::Filled => "the method's own stages (no patches)",
                    };
                    ui.label(rule);
                    if let Some(stage) = &e.stage {
                        ui.label(stage);
                    }
                    ui.label(format!(
                        "Σ C_k·d_k = {:.3}, Σ C_k = {:.3}: G_exp {} {unit}, C {:.3}; GT {}, error {}",
                        e.weighted_sum,
                        e.weight_sum,
                        opt(e.value),
                        e.confidence,
                        opt(e.gt),
                        opt(e.error)
                    ));
                    let across = e.across_edge().count();
                    if across > 0 {
                        let share: f64 = e.across_edge().map(|s| s.share).sum();
                        ui.colored_label(
                            Color32::from_rgb(255, 90, 90),
                            format!(
                                "{across} of {} sources lie on another surface by the GT: {:.0} % of the weight",
                                e.sources.len(),
                                100.0 * share
                            ),
                        );
                    }
                    sources_table(ui, item.id.as_str(), e, insp.selected_source(&item.id), out);
                    if let Some(k) = insp.selected_source(&item.id) {
                        if let Some((crop, patch)) = thumbs.get(ctx, st, &item.id, e, k) {
                            ui.horizontal(|ui| {
                                let size = egui::vec2(136.0, 136.0);
                                ui.vertical(|ui| {
                                    ui.label(format!("source #{k}: image crop"));
                                    ui.image((crop.id(), size));
                                });
                                ui.vertical(|ui| {
                                    ui.label("its C_k patch");
                                    ui.image((patch.id(), size));
                                });
                            });
                        }
                    }
                }
            });
        });
    if !open {
        out.push(Command::ShowInspector(false));
    }
}

fn sources_table(
    ui: &mut egui::Ui,
    id: &str,
    e: &Explanation,
    selected: Option<usize>,
    out: &mut Vec<Command>,
) {
    if e.sources.is_empty() {
        return;
    }
    egui::Grid::new(format!("sources {id}"))
        .striped(true)
        .num_columns(6)
        .show(ui, |ui| {
            for h in ["source (x, y)", "d_k", "C_k", "share", "surface", ""] {
                ui.strong(h);
            }
            ui.end_row();
            for s in e.sources.iter().take(60) {
                let red = s.same_surface == Some(false);
                let text = |t: String| {
                    if red {
                        RichText::new(t).color(Color32::from_rgb(255, 90, 90))
                    } else {
                        RichText::new(t)
                    }
                };
                let name = format!("#{} ({}, {})", s.index, s.x, s.y);
                if ui
                    .selectable_label(selected == Some(s.index), text(name))
                    .clicked()
                {
                    out.push(Command::InspectSource(id.to_string(), s.index));
                }
                ui.label(text(format!("{:.3}", s.value)));
                ui.label(text(format!("{:.3}", s.confidence)));
                ui.label(text(format!("{:.3}", s.share)));
                ui.label(text(match s.same_surface {
                    Some(true) => "same".into(),
                    Some(false) => "across edge".into(),
                    None => "–".into(),
                }));
                ui.end_row();
            }
        });
    if e.sources.len() > 60 {
        ui.label(format!("… and {} more", e.sources.len() - 60));
    }
}
