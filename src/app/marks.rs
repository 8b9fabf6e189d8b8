//! The contribution inspector's marks over a view: a line from the clicked pixel to each of
//! its sources and a disc per source, sized by its weight share, coloured by whether the GT puts
//! it on the pixel's surface. The inspector fills them in; every view draws them.

use eframe::egui::{self, Color32, Pos2, Stroke};

/// What a view draws over its map for the inspector (image coordinates).
pub struct Marks {
    pub pixel: (usize, usize),
    /// (x, y, share, across the edge by the GT).
    pub sources: Vec<(u32, u32, f64, Option<bool>)>,
}

/// Draws `m` over a view whose image spans `img_rect` at `scale` points per pixel.
pub fn paint(painter: &egui::Painter, img_rect: egui::Rect, scale: f32, m: &Marks) {
    let at = |x: f32, y: f32| {
        Pos2::new(
            img_rect.min.x + (x + 0.5) * scale,
            img_rect.min.y + (y + 0.5) * scale,
        )
    };
    let pixel = at(m.pixel.0 as f32, m.pixel.1 as f32);
    for &(x, y, share, _) in &m.sources {
        let w = 0.8 + 3.5 * share as f32;
        let alpha = (90.0 + 165.0 * share) as u8;
        painter.line_segment(
            [pixel, at(x as f32, y as f32)],
            Stroke::new(w, Color32::from_rgba_unmultiplied(255, 255, 255, alpha)),
        );
    }
    for &(x, y, share, across) in &m.sources {
        let r = 2.0 + 7.0 * (share as f32).sqrt();
        let p = at(x as f32, y as f32);
        let fill = match across {
            Some(true) => Color32::from_rgb(255, 60, 60),
            Some(false) => Color32::from_rgb(80, 230, 120),
            None => Color32::from_gray(220),
        };
        painter.circle(p, r, fill, Stroke::new(1.0, Color32::BLACK));
    }
    let half = (scale / 2.0).max(4.0);
    painter.rect_stroke(
        egui::Rect::from_center_size(pixel, egui::vec2(2.0 * half, 2.0 * half)),
        0.0,
        Stroke::new(2.0, Color32::from_rgb(255, 230, 0)),
        egui::StrokeKind::Outside,
    );
}
