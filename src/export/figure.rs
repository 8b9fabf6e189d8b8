//! Map → picture renderings used by `run` (and later the GUI's exports).

use image::{Rgb, RgbImage};

use super::colormap;
use crate::signal::SparseSignal;
use crate::Map;

/// Turbo over `[lo, hi]`; invalid pixels black.
pub fn render_values(map: &Map, lo: f32, hi: f32) -> RgbImage {
    RgbImage::from_fn(map.width as u32, map.height as u32, |x, y| {
        let v = map.get(x as usize, y as usize);
        if v.is_nan() {
            Rgb([0, 0, 0])
        } else {
            Rgb(colormap::turbo(v, lo, hi))
        }
    })
}

/// Confidence in [0, 1] (viridis).
pub fn render_confidence(c: &Map) -> RgbImage {
    RgbImage::from_fn(c.width as u32, c.height as u32, |x, y| {
        Rgb(colormap::confidence(c.get(x as usize, y as usize)))
    })
}

/// KITTI-style error map of `pred` against `gt`; pixels without GT or estimate black.
pub fn render_error(pred: &Map, gt: &Map) -> RgbImage {
    RgbImage::from_fn(gt.width as u32, gt.height as u32, |x, y| {
        let (p, g) = (
            pred.get(x as usize, y as usize),
            gt.get(x as usize, y as usize),
        );
        if p.is_nan() || g.is_nan() {
            Rgb([0, 0, 0])
        } else {
            Rgb(colormap::kitti_error((p - g).abs(), g))
        }
    })
}

/// The left image, dimmed to 40 %, with every sparse point drawn in turbo over `[lo, hi]`.
pub fn render_sparse_over(image: &RgbImage, signal: &SparseSignal, lo: f32, hi: f32) -> RgbImage {
    let mut out = RgbImage::from_fn(image.width(), image.height(), |x, y| {
        let p = image.get_pixel(x, y).0;
        Rgb([
            (p[0] as u32 * 2 / 5) as u8,
            (p[1] as u32 * 2 / 5) as u8,
            (p[2] as u32 * 2 / 5) as u8,
        ])
    });
    for p in &signal.points {
        out.put_pixel(p.x, p.y, Rgb(colormap::turbo(p.value, lo, hi)));
    }
    out
}

/// An x–d cost slice along one row (paper Fig. 6): x to the right, disparity upwards (d = 0 at
/// the bottom). Each column is normalised to its own min–max (dark = low cost); the GT disparity
/// is marked red, the guidance value green (drawn over the GT where both agree), and column `x` (where the curves are taken)
/// with a blue tick at the top and bottom.
pub fn render_slice(
    row: &[u16],
    ndisp: usize,
    gt: &[f32],
    hint: &[f32],
    x_mark: usize,
) -> RgbImage {
    let w = row.len() / ndisp.max(1);
    let mut img = RgbImage::new(w as u32, ndisp as u32);
    for x in 0..w {
        let c = &row[x * ndisp..(x + 1) * ndisp];
        let (lo, hi) = c
            .iter()
            .fold((u16::MAX, 0u16), |(l, h), &v| (l.min(v), h.max(v)));
        let span = (hi - lo).max(1) as f32;
        for (d, &v) in c.iter().enumerate() {
            let g = (255.0 * (v - lo) as f32 / span) as u8;
            img.put_pixel(x as u32, (ndisp - 1 - d) as u32, Rgb([g, g, g]));
        }
        let mark = |img: &mut RgbImage, d: f32, colour: [u8; 3]| {
            if d.is_finite() && d >= 0.0 && (d.round() as usize) < ndisp {
                img.put_pixel(
                    x as u32,
                    (ndisp - 1 - d.round() as usize) as u32,
                    Rgb(colour),
                );
            }
        };
        mark(&mut img, gt[x], [255, 0, 0]);
        mark(&mut img, hint[x], [0, 220, 0]);
    }
    if x_mark < w && ndisp >= 4 {
        for d in [0, 1, ndisp - 2, ndisp - 1] {
            img.put_pixel(x_mark as u32, d as u32, Rgb([40, 120, 255]));
        }
    }
    img
}

/// The largest `--zoom` of the inspector's picture.
pub const MAX_ZOOM: u32 = 64;
/// The inspector's picture is at most this many pixels a side where a zoom of 1 allows it:
/// `zoom` is lowered to fit.
pub const MAX_FIGURE_SIDE: u32 = 4096;

/// The contribution inspector's picture: the image around pixel (x, y) (±`window` px, cut at
/// the image's borders) zoomed `zoom`× (clamped to 1..=[`MAX_ZOOM`], and lowered, down to 1,
/// to keep the picture within [`MAX_FIGURE_SIDE`] px a side), dimmed, with a line from the
/// pixel to every source of its G_exp (width by the weight
/// share) and the source as a disc in turbo over `range` (size by share). The disc's ring is
/// red when the GT puts the source on another surface than the pixel, white when on the same,
/// grey without GT; the pixel itself is outlined in yellow.
pub fn render_explanation(
    image: &RgbImage,
    e: &crate::expand::explain::Explanation,
    window: usize,
    zoom: u32,
    range: (f32, f32),
) -> RgbImage {
    use plotters::prelude::*;
    let (w, h) = (image.width() as usize, image.height() as usize);
    if w == 0 || h == 0 {
        return RgbImage::new(1, 1);
    }
    // The pixel is inside the image (the inspector checks it); the window is cut at the
    // image's borders, whatever its size.
    let (ex, ey) = (e.x.min(w - 1), e.y.min(h - 1));
    let x0 = ex.saturating_sub(window);
    let y0 = ey.saturating_sub(window);
    let x1 = ex.saturating_add(window).min(w - 1);
    let y1 = ey.saturating_add(window).min(h - 1);
    let side = (x1 + 1 - x0).max(y1 + 1 - y0) as u32;
    let zoom = zoom
        .clamp(1, MAX_ZOOM)
        .min((MAX_FIGURE_SIDE / side.max(1)).max(1));
    let (cw, ch) = ((x1 + 1 - x0) as u32 * zoom, (y1 + 1 - y0) as u32 * zoom);
    let mut buf = Vec::with_capacity((cw * ch * 3) as usize);
    for py in 0..ch {
        for px in 0..cw {
            let p = image
                .get_pixel(x0 as u32 + px / zoom, y0 as u32 + py / zoom)
                .0;
            buf.extend(p.iter().map(|&c| (c as u32 * 3 / 5) as u8));
        }
    }
    let centre = |x: usize, y: usize| {
        (
            ((x as i64 - x0 as i64) * zoom as i64 + zoom as i64 / 2) as i32,
            ((y as i64 - y0 as i64) * zoom as i64 + zoom as i64 / 2) as i32,
        )
    };
    {
        let root = BitMapBackend::with_buffer(&mut buf, (cw, ch)).into_drawing_area();
        let pixel = centre(e.x, e.y);
        // Drawing into memory cannot fail but for a coordinate overflow: ignore such a shape.
        for s in e.sources.iter().rev() {
            let at = centre(s.x as usize, s.y as usize);
            let width = (1.0 + s.share * 8.0).round() as u32;
            let line = RGBColor(255, 255, 255).mix(0.35 + 0.6 * s.share);
            root.draw(&PathElement::new(vec![pixel, at], line.stroke_width(width)))
                .ok();
        }
        for s in e.sources.iter().rev() {
            let at = centre(s.x as usize, s.y as usize);
            let [r, g, b] = super::colormap::turbo(s.value, range.0, range.1);
            let radius = (zoom as f64 * (0.25 + 0.9 * s.share.sqrt())).round() as i32;
            root.draw(&Circle::new(at, radius, RGBColor(r, g, b).filled()))
                .ok();
            let ring = match s.same_surface {
                Some(false) => RGBColor(255, 40, 40),
                Some(true) => RGBColor(255, 255, 255),
                None => RGBColor(160, 160, 160),
            };
            root.draw(&Circle::new(at, radius, ring.stroke_width(2)))
                .ok();
        }
        let half = zoom as i32 / 2;
        let (px, py) = pixel;
        let outline = RGBColor(255, 230, 0).stroke_width(2);
        root.draw(&Rectangle::new(
            [(px - half, py - half), (px + half, py + half)],
            outline,
        ))
        .ok();
        root.present().ok();
    }
    RgbImage::from_raw(cw, ch, buf).unwrap_or_else(|| RgbImage::new(1, 1))
}
