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
