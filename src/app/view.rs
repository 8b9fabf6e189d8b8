//! One map view: shared zoom and pan, a crosshair that follows the pointer in every view, the
//! context menu; and the colour bars.

use eframe::egui::{
    self, Color32, ColorImage, Pos2, Rect, Sense, Stroke, TextureHandle, TextureOptions, Vec2,
};
use image::RgbImage;

pub use super::state::Transform;

impl Transform {
    /// Screen rect of the image and points-per-pixel inside a view rect.
    fn layout(&self, view: Rect, w: f32, h: f32) -> (Rect, f32) {
        let fit = (view.width() / w).min(view.height() / h);
        let scale = fit * self.zoom;
        let c = if self.center[0].is_nan() {
            [w / 2.0, h / 2.0]
        } else {
            self.center
        };
        let min = view.center() - Vec2::new(c[0] * scale, c[1] * scale);
        (
            Rect::from_min_size(min, Vec2::new(w * scale, h * scale)),
            scale,
        )
    }

    /// Image pixel under a screen position.
    pub fn to_image(&self, view: Rect, w: f32, h: f32, p: Pos2) -> (f32, f32) {
        let (r, s) = self.layout(view, w, h);
        ((p.x - r.min.x) / s, (p.y - r.min.y) / s)
    }
}

/// A texture made from a picture.
pub fn texture(ctx: &egui::Context, name: &str, img: &RgbImage) -> TextureHandle {
    let ci = ColorImage::from_rgb([img.width() as usize, img.height() as usize], img.as_raw());
    ctx.load_texture(name, ci, TextureOptions::NEAREST)
}

/// A view's picture: a colour-mapped texture (CPU path) or maps coloured on the GPU.
#[derive(Clone)]
pub enum ViewImage {
    Texture(egui::TextureId),
    Gpu(super::gpu::Source),
}

/// What the pointer did in a view this frame.
#[derive(Default)]
pub struct ViewEvents {
    pub hovered: Option<(usize, usize)>,
    pub clicked: Option<(usize, usize)>,
    /// The user asked to save this view (its context menu).
    pub export: bool,
}

/// Draws one view: the texture under the shared transform, the crosshair at `cross`, edge
/// overlay, title; handles pan (drag) and zoom (scroll) on the shared transform.
#[allow(clippy::too_many_arguments)]
pub fn map_view_ui(
    ui: &mut egui::Ui,
    image: Option<ViewImage>,
    overlays: &[TextureHandle],
    title: &str,
    size: Vec2,
    (w, h): (usize, usize),
    tf: &mut Transform,
    cross: Option<(usize, usize)>,
    slot: u64,
    marks: Option<&super::marks::Marks>,
) -> ViewEvents {
    let (rect, resp) = ui.allocate_exact_size(size, Sense::click_and_drag());
    // The view's title is its accessible name (screen readers, and the tests' queries), with
    // what the inspector draws over it.
    let name = match marks {
        Some(m) => format!(
            "{title} · inspecting ({}, {}): {} sources",
            m.pixel.0,
            m.pixel.1,
            m.sources.len()
        ),
        None => title.to_string(),
    };
    resp.widget_info(|| egui::WidgetInfo::labeled(egui::Role::Image, true, &name));
    let painter = ui.painter_at(rect);
    painter.rect_filled(rect, 0.0, Color32::from_gray(24));
    let (wf, hf) = (w as f32, h as f32);
    let (img_rect, scale) = tf.layout(rect, wf, hf);
    let uv = Rect::from_min_max(Pos2::ZERO, Pos2::new(1.0, 1.0));
    match image {
        Some(ViewImage::Texture(t)) => {
            painter.image(t, img_rect, uv, Color32::WHITE);
        }
        Some(ViewImage::Gpu(src)) => {
            painter.add(super::gpu::paint(rect, img_rect, scale, slot, src));
        }
        None => {
            painter.text(
                rect.center(),
                egui::Align2::CENTER_CENTER,
                "—",
                egui::FontId::proportional(16.0),
                Color32::GRAY,
            );
        }
    }
    for o in overlays {
        painter.image(o.id(), img_rect, uv, Color32::WHITE);
    }
    let mut ev = ViewEvents::default();
    resp.context_menu(|ui| {
        if ui.button("save this view as PNG…").clicked() {
            ev.export = true;
            ui.close();
        }
    });
    if let Some(p) = resp.hover_pos() {
        let (x, y) = tf.to_image(rect, wf, hf, p);
        if x >= 0.0 && y >= 0.0 && x < wf && y < hf {
            ev.hovered = Some((x as usize, y as usize));
        }
        let scroll = ui.input(|i| i.smooth_scroll_delta.y);
        if scroll != 0.0 {
            // Zoom about the pointer: the pixel under it stays put.
            let before = (x, y);
            tf.zoom = (tf.zoom * (scroll / 200.0).exp()).clamp(1.0, 64.0);
            let (r2, s2) = tf.layout(rect, wf, hf);
            let after = ((p.x - r2.min.x) / s2, (p.y - r2.min.y) / s2);
            let c = if tf.center[0].is_nan() {
                [wf / 2.0, hf / 2.0]
            } else {
                tf.center
            };
            tf.center = [c[0] + before.0 - after.0, c[1] + before.1 - after.1];
        }
    }
    if resp.dragged() {
        let d = resp.drag_delta();
        let c = if tf.center[0].is_nan() {
            [wf / 2.0, hf / 2.0]
        } else {
            tf.center
        };
        tf.center = [
            (c[0] - d.x / scale).clamp(0.0, wf),
            (c[1] - d.y / scale).clamp(0.0, hf),
        ];
    }
    if resp.double_clicked() {
        *tf = Transform::default();
    } else if resp.clicked() {
        ev.clicked = ev.hovered;
    }
    if let Some((x, y)) = cross {
        let sx = img_rect.min.x + (x as f32 + 0.5) * scale;
        let sy = img_rect.min.y + (y as f32 + 0.5) * scale;
        let stroke = Stroke::new(1.0, Color32::from_rgba_unmultiplied(255, 255, 255, 160));
        painter.line_segment(
            [Pos2::new(rect.min.x, sy), Pos2::new(rect.max.x, sy)],
            stroke,
        );
        painter.line_segment(
            [Pos2::new(sx, rect.min.y), Pos2::new(sx, rect.max.y)],
            stroke,
        );
    }
    if let Some(m) = marks {
        super::marks::paint(&painter, img_rect, scale, m);
    }
    let bg = Color32::from_rgba_unmultiplied(0, 0, 0, 170);
    let galley = painter.layout_no_wrap(
        title.to_string(),
        egui::FontId::proportional(13.0),
        Color32::WHITE,
    );
    let tr = Rect::from_min_size(rect.min, galley.size() + Vec2::new(8.0, 4.0));
    painter.rect_filled(tr, 2.0, bg);
    painter.galley(rect.min + Vec2::new(4.0, 2.0), galley, Color32::WHITE);
    ev
}

/// A horizontal colour bar with its range, for one map kind.
pub fn colorbar_ui(
    ui: &mut egui::Ui,
    label: &str,
    lo: f32,
    hi: f32,
    colour: impl Fn(f32) -> [u8; 3],
) {
    ui.horizontal(|ui| {
        ui.label(format!("{label} {lo:.2}"));
        let (rect, _) = ui.allocate_exact_size(Vec2::new(140.0, 12.0), Sense::hover());
        let p = ui.painter_at(rect);
        let n = 70;
        for i in 0..n {
            let t = i as f32 / (n - 1) as f32;
            let c = colour(lo + t * (hi - lo));
            let x0 = rect.min.x + rect.width() * i as f32 / n as f32;
            let x1 = rect.min.x + rect.width() * (i + 1) as f32 / n as f32;
            p.rect_filled(
                Rect::from_min_max(Pos2::new(x0, rect.min.y), Pos2::new(x1, rect.max.y)),
                0.0,
                Color32::from_rgb(c[0], c[1], c[2]),
            );
        }
        ui.label(format!("{hi:.2}"));
    });
}
