//! The grid of views: each cell is a view of [`crate::views`] for one run, coloured on the GPU
//! (float textures and a shader) or on the CPU (egui textures), both derived from the view's
//! declared colouring.

use std::collections::HashMap;
use std::sync::Arc;

use eframe::egui::{self, Color32, TextureHandle, Vec2};
use image::RgbImage;

use super::gpu;
use super::state::{AppState, Command};
use super::view::{map_view_ui, texture, ViewImage};
use super::worker::Loaded;
use crate::pipeline::RunOutput;
use crate::views::{Colouring, MapRef, ViewId};
use crate::Map;

/// One run's maps as the views show them (shared with the GPU path, which uploads each once).
struct RunMapsArc {
    expanded: Arc<Map>,
    confidence: Arc<Map>,
    output: Arc<Map>,
    /// (C, |G_exp − GT|) of expanded pixels in the GT edge band (source points excluded),
    /// subsampled to at most 5000 points.
    scatter: Vec<[f64; 2]>,
}

/// The scene's maps as the views show them.
struct SceneMapsArc {
    left: Arc<RgbImage>,
    sparse: Arc<Map>,
    gt: Option<Arc<Map>>,
    base: Option<Arc<Map>>,
    edges: Option<TextureHandle>,
    image_edges: Option<TextureHandle>,
}

/// What drawing keeps between frames: the views' maps and textures, the x–d slice texture.
pub struct Grid {
    /// The generation of the scene these belong to.
    generation: Option<u64>,
    scene: Option<SceneMapsArc>,
    runs: HashMap<String, RunMapsArc>,
    /// CPU-coloured textures by (view, run id), with the range they were coloured for.
    textures: HashMap<(ViewId, String), ((f32, f32), TextureHandle)>,
    /// The x–d image of the clicked row: ((volume index, aggregated, row, x), texture).
    pub slice_tex: Option<((usize, bool, usize, usize), TextureHandle)>,
    /// Where the grid of views lies (the frame benchmark points there).
    pub rect: egui::Rect,
}

impl Default for Grid {
    fn default() -> Self {
        Grid {
            generation: None,
            scene: None,
            runs: HashMap::new(),
            textures: HashMap::new(),
            slice_tex: None,
            rect: egui::Rect::NOTHING,
        }
    }
}

impl Grid {
    /// Builds the views' maps for the scene and every shown run (and, without the GPU path,
    /// their CPU-coloured textures for the current range).
    pub fn prepare(&mut self, ctx: &egui::Context, st: &AppState, gpu: bool) {
        let (Some(l), Some(range)) = (st.loaded(), st.range()) else {
            return;
        };
        if self.generation != Some(l.generation) {
            *self = Grid {
                rect: self.rect,
                ..Grid::default()
            };
            self.generation = Some(l.generation);
        }
        if self.scene.is_none() {
            self.scene = Some(scene_maps(ctx, l));
        }
        let shown: Vec<String> = st.shown_keys().iter().map(|k| k.id()).collect();
        for id in &shown {
            if let Some(run) = st.run(id) {
                self.runs.entry(id.clone()).or_insert_with(|| RunMapsArc {
                    expanded: Arc::new(run.expansion.value.clone()),
                    confidence: Arc::new(run.expansion.confidence.clone()),
                    output: Arc::new(run.output.clone()),
                    scatter: edge_scatter(l, run),
                });
            }
        }
        if gpu {
            return;
        }
        let (cells, _) = st.cells();
        for (v, id, _) in cells {
            let Some(info) = v.info() else { continue };
            let key = (
                v,
                if info.per_run() {
                    id.clone()
                } else {
                    String::new()
                },
            );
            let fresh = self
                .textures
                .get(&key)
                .is_some_and(|(r, _)| !info.colouring.uses_range() || *r == range);
            if fresh {
                continue;
            }
            if let Some(img) = st.render_cell(v, &id) {
                let t = texture(ctx, info.file, &img);
                self.textures.insert(key, (range, t));
            }
        }
    }

    /// The scatter of the run `id` (empty until it is computed).
    pub fn scatter(&self, id: &str) -> Option<&[[f64; 2]]> {
        self.runs.get(id).map(|r| r.scatter.as_slice())
    }

    /// The picture of view `v` for run `id` (scene views ignore it).
    fn view_image(&self, st: &AppState, v: ViewId, id: &str, gpu: bool) -> Option<ViewImage> {
        let info = v.info()?;
        if !gpu {
            let key = (
                v,
                if info.per_run() {
                    id.to_string()
                } else {
                    String::new()
                },
            );
            return self
                .textures
                .get(&key)
                .map(|(_, t)| ViewImage::Texture(t.id()));
        }
        let sv = self.scene.as_ref()?;
        let rv = self.runs.get(id);
        let (lo, hi) = st.range()?;
        let map = |r: MapRef| -> Option<Arc<Map>> {
            match r {
                MapRef::Gt => sv.gt.clone(),
                MapRef::Base => sv.base.clone(),
                MapRef::Sparse => Some(sv.sparse.clone()),
                MapRef::Expanded => rv.map(|r| r.expanded.clone()),
                MapRef::Confidence => rv.map(|r| r.confidence.clone()),
                MapRef::Output => rv.map(|r| r.output.clone()),
            }
        };
        use gpu::Source;
        let src = match info.colouring {
            Colouring::Values(m) => Source::values(map(m)?, lo, hi),
            Colouring::Confidence(m) => Source::confidence(map(m)?),
            Colouring::Error(m) => Source::error(map(m)?, map(MapRef::Gt)?),
            Colouring::SparseOver => Source::sparse(sv.left.clone(), sv.sparse.clone(), lo, hi),
        };
        Some(ViewImage::Gpu(src))
    }

    /// Draws the grid; pointer, click and export requests become commands.
    pub fn ui(&mut self, ui: &mut egui::Ui, st: &AppState, gpu: bool, out: &mut Vec<Command>) {
        let Some(l) = st.loaded() else {
            ui.centered_and_justified(|ui| {
                ui.spinner();
            });
            return;
        };
        let (w, h) = (l.info.width, l.info.height);
        let (cells, cols) = st.cells();
        let rows = cells.len().div_ceil(cols.max(1)).max(1);
        let avail = ui.available_size();
        self.rect = ui.max_rect();
        let cell = Vec2::new(
            avail.x / cols.max(1) as f32 - 6.0,
            avail.y / rows as f32 - 6.0,
        );
        let mut tf = st.settings.transform;
        let cross = st.hovered();
        let mut hovered = None;
        let mut clicked = None;
        let mut export = None;
        let sv = self.scene.as_ref();
        let overlays: Vec<TextureHandle> = [
            (st.settings.show_edges, sv.and_then(|t| t.edges.clone())),
            (
                st.settings.show_image_edges,
                sv.and_then(|t| t.image_edges.clone()),
            ),
        ]
        .into_iter()
        .filter_map(|(on, t)| t.filter(|_| on))
        .collect();
        egui::Grid::new("views")
            .spacing(Vec2::splat(6.0))
            .show(ui, |ui| {
                for (i, (v, id, title)) in cells.iter().enumerate() {
                    let title = if st.is_stopped_id(id) {
                        format!("{title} (cancelled)")
                    } else {
                        title.clone()
                    };
                    let marks = super::inspector::marks(st, id);
                    let ev = map_view_ui(
                        ui,
                        self.view_image(st, *v, id, gpu),
                        &overlays,
                        &title,
                        cell,
                        (w, h),
                        &mut tf,
                        cross,
                        i as u64,
                        marks.as_ref(),
                    );
                    hovered = hovered.or(ev.hovered);
                    clicked = clicked.or(ev.clicked);
                    if ev.export {
                        export = Some((*v, id.clone(), title.clone()));
                    }
                    if (i + 1) % cols.max(1) == 0 {
                        ui.end_row();
                    }
                }
            });
        if tf != st.settings.transform {
            let mut s = st.settings.clone();
            s.transform = tf;
            out.push(Command::Settings(Box::new(s)));
        }
        if hovered != st.hovered() {
            out.push(Command::Hover(hovered));
        }
        if let Some((v, id, title)) = export {
            let name = format!("{}.png", title.replace([' ', '·', '(', ')'], "_"));
            out.push(Command::Ask(Box::new(super::dialogs::Ask::save(
                "PNG",
                &["png"],
                &name,
                super::dialogs::Then::ExportView(v, id),
            ))));
        }
        if let Some((x, y)) = clicked {
            out.push(Command::Click(x, y));
        }
    }
}

fn scene_maps(ctx: &egui::Context, l: &Loaded) -> SceneMapsArc {
    let edges = l.regions.as_ref().map(|r| {
        let img = RgbImage::from_fn(l.info.width as u32, l.info.height as u32, |x, y| {
            let e = r.edges[y as usize * l.info.width + x as usize];
            image::Rgb(if e { [255, 0, 255] } else { [0, 0, 0] })
        });
        overlay_texture(ctx, &img, Color32::from_rgba_unmultiplied(255, 0, 255, 150))
    });
    SceneMapsArc {
        left: Arc::new(l.scene.left.clone()),
        sparse: Arc::new(l.sparse_map.clone()),
        gt: l.scene.gt.clone().map(Arc::new),
        base: l.base.as_ref().map(|(b, _)| Arc::new(b.clone())),
        edges,
        image_edges: Some(overlay_texture(
            ctx,
            &image_edges(&l.scene.left),
            Color32::from_rgba_unmultiplied(0, 255, 255, 140),
        )),
    }
}

/// (C, |G_exp − GT|) of the expanded pixels in the edge band, at most 5000 (every k-th).
fn edge_scatter(l: &Loaded, run: &RunOutput) -> Vec<[f64; 2]> {
    let (Some(gt), Some(r)) = (l.scene.gt.as_ref(), l.regions.as_ref()) else {
        return Vec::new();
    };
    let (v, c) = (&run.expansion.value, &run.expansion.confidence);
    let idx: Vec<usize> = (0..gt.len())
        .filter(|&i| {
            r.edges[i] && l.sparse_map.data[i].is_nan() && c.data[i] > 0.0 && !v.data[i].is_nan()
        })
        .collect();
    let step = idx.len().div_ceil(5000).max(1);
    idx.iter()
        .step_by(step)
        .map(|&i| [c.data[i] as f64, (v.data[i] - gt.data[i]).abs() as f64])
        .collect()
}

/// The left image's intensity edges: central-difference gradient magnitude of the luma above
/// 40 (of 255), as a mask (non-zero = edge).
pub fn image_edges(img: &RgbImage) -> RgbImage {
    let (w, h) = img.dimensions();
    let luma = |x: u32, y: u32| {
        let p = img.get_pixel(x.min(w - 1), y.min(h - 1)).0;
        0.299 * p[0] as f32 + 0.587 * p[1] as f32 + 0.114 * p[2] as f32
    };
    RgbImage::from_fn(w, h, |x, y| {
        let gx = luma(x + 1, y) - luma(x.saturating_sub(1), y);
        let gy = luma(x, y + 1) - luma(x, y.saturating_sub(1));
        let e = (gx * gx + gy * gy).sqrt() / 2.0 > 40.0;
        image::Rgb(if e { [255, 255, 255] } else { [0, 0, 0] })
    })
}

fn overlay_texture(ctx: &egui::Context, mask: &RgbImage, colour: Color32) -> TextureHandle {
    let pixels: Vec<Color32> = mask
        .pixels()
        .map(|p| {
            if p.0[0] > 0 {
                colour
            } else {
                Color32::TRANSPARENT
            }
        })
        .collect();
    let ci = egui::ColorImage::new([mask.width() as usize, mask.height() as usize], pixels);
    ctx.load_texture("edges", ci, egui::TextureOptions::NEAREST)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn image_edges_mark_a_step_and_not_a_flat_area() {
        let img = RgbImage::from_fn(20, 10, |x, _| {
            image::Rgb(if x < 10 { [0, 0, 0] } else { [200, 200, 200] })
        });
        let e = image_edges(&img);
        assert!(e.get_pixel(10, 5).0[0] > 0 && e.get_pixel(9, 5).0[0] > 0);
        assert_eq!(e.get_pixel(3, 5).0[0], 0);
        assert_eq!(e.get_pixel(16, 5).0[0], 0);
    }
}
