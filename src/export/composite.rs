//! Composite figures for papers and talks: a grid of titled panels at native resolution with a
//! colour bar per map kind, as PNG (text in the bundled DejaVu Sans) or SVG (the panels embedded
//! as PNG, text and colour bars as vectors, so titles stay editable).

use std::fmt::Write as _;
use std::path::Path;

use base64::Engine as _;
use image::{Rgb, RgbImage};
use plotters::prelude::*;

use super::colormap;
use crate::{Error, Result};

/// One titled panel.
pub struct FigurePanel {
    pub title: String,
    pub image: RgbImage,
}

/// The colour bar of one map kind.
#[derive(Clone, Debug, PartialEq)]
pub enum Legend {
    /// Turbo over [lo, hi], labelled (e.g. "disparity (px)").
    Values { label: String, lo: f32, hi: f32 },
    /// Viridis over [0, 1].
    Confidence,
    /// The ten KITTI error bins (units of min(|err| / 3 px, |err| / GT / 5 %); 1 = D1 outlier).
    Error,
}

/// A grid of panels (all the same size) with legends under it and a caption above.
pub struct Figure {
    pub caption: String,
    pub panels: Vec<FigurePanel>,
    pub cols: usize,
    pub legends: Vec<Legend>,
}

const MARGIN: u32 = 16;
const GAP: u32 = 16;
const CAPTION_H: u32 = 36;
const TITLE_H: u32 = 32;
const LEGEND_H: u32 = 64;
const BAR_W: u32 = 360;
const BAR_H: u32 = 18;
const ERROR_EDGES: [&str; 9] = ["1/16", "1/8", "1/4", "1/2", "1", "2", "4", "8", "16"];

/// Where everything goes (shared by PNG and SVG, so both look the same).
struct Layout {
    w: u32,
    h: u32,
    pw: u32,
    ph: u32,
    cols: u32,
    legend_y: u32,
}

impl Figure {
    fn layout(&self) -> Result<Layout> {
        let first = self
            .panels
            .first()
            .ok_or_else(|| Error::input("figure", "no panel to draw"))?;
        let (pw, ph) = first.image.dimensions();
        if self.panels.iter().any(|p| p.image.dimensions() != (pw, ph)) {
            return Err(Error::input("figure", "panels differ in size"));
        }
        let cols = self.cols.clamp(1, self.panels.len()) as u32;
        let rows = (self.panels.len() as u32).div_ceil(cols);
        let grid_w = cols * pw + (cols - 1) * GAP;
        let legends_w = self.legends.len() as u32 * (BAR_W + 2 * GAP);
        let w = 2 * MARGIN + grid_w.max(legends_w);
        let grid_h = rows * (TITLE_H + ph) + (rows - 1) * GAP;
        let legend_y = MARGIN + CAPTION_H + grid_h + GAP;
        let h = legend_y + if self.legends.is_empty() { 0 } else { LEGEND_H } + MARGIN;
        Ok(Layout {
            w,
            h,
            pw,
            ph,
            cols,
            legend_y,
        })
    }

    /// Top-left corner of panel `i`'s title bar.
    fn cell(&self, l: &Layout, i: usize) -> (u32, u32) {
        let (c, r) = (i as u32 % l.cols, i as u32 / l.cols);
        (
            MARGIN + c * (l.pw + GAP),
            MARGIN + CAPTION_H + r * (TITLE_H + l.ph + GAP),
        )
    }

    /// Left edge of legend `k`.
    fn legend_x(&self, k: usize) -> u32 {
        MARGIN + k as u32 * (BAR_W + 2 * GAP)
    }

    /// The figure as an RGB image.
    pub fn png(&self) -> Result<RgbImage> {
        super::plot::font()?;
        let l = self.layout()?;
        let mut img = RgbImage::from_pixel(l.w, l.h, Rgb([255, 255, 255]));
        for (i, p) in self.panels.iter().enumerate() {
            let (x, y) = self.cell(&l, i);
            image::imageops::replace(&mut img, &p.image, x as i64, (y + TITLE_H) as i64);
        }
        let by = l.legend_y + 24;
        for (k, lg) in self.legends.iter().enumerate() {
            let x0 = self.legend_x(k);
            for dx in 0..BAR_W {
                let t = dx as f32 / (BAR_W - 1) as f32;
                let c = bar_colour(lg, t);
                for dy in 0..BAR_H {
                    img.put_pixel(x0 + dx, by + dy, Rgb(c));
                }
            }
        }
        let mut buf = img.into_raw();
        let err = |e: plotters::drawing::DrawingAreaErrorKind<_>| {
            Error::input("figure", format!("text: {e:?}"))
        };
        {
            let root = BitMapBackend::with_buffer(&mut buf, (l.w, l.h)).into_drawing_area();
            let text = |s: &str, x: u32, y: u32, size: u32| {
                root.draw(&Text::new(
                    s.to_string(),
                    (x as i32, y as i32),
                    ("sans-serif", size).into_font().color(&BLACK),
                ))
            };
            text(&self.caption, MARGIN, MARGIN, 22).map_err(err)?;
            for (i, p) in self.panels.iter().enumerate() {
                let (x, y) = self.cell(&l, i);
                text(&p.title, x, y + 4, 20).map_err(err)?;
            }
            for (k, lg) in self.legends.iter().enumerate() {
                let x0 = self.legend_x(k);
                text(&legend_title(lg), x0, l.legend_y, 16).map_err(err)?;
                for (t, s) in ticks(lg) {
                    let x = x0 + (t * (BAR_W - 1) as f32) as u32;
                    let w = (s.chars().count() as u32 * 8).min(x - x0 + 8);
                    text(&s, x.saturating_sub(w / 2), by + BAR_H + 4, 14).map_err(err)?;
                }
            }
            root.present().map_err(err)?;
        }
        RgbImage::from_raw(l.w, l.h, buf)
            .ok_or_else(|| Error::input("figure", "buffer has the wrong size"))
    }

    /// The figure as SVG.
    pub fn svg(&self) -> Result<String> {
        let l = self.layout()?;
        let mut s = String::new();
        let font = r#"font-family="DejaVu Sans, Helvetica, Arial, sans-serif""#;
        let _ = writeln!(
            s,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}">"#,
            w = l.w,
            h = l.h
        );
        let _ = writeln!(s, r#"<rect width="100%" height="100%" fill="white"/>"#);
        let _ = writeln!(
            s,
            r#"<text x="{MARGIN}" y="{}" font-size="22" {font}>{}</text>"#,
            MARGIN + 20,
            xml(&self.caption)
        );
        for (i, p) in self.panels.iter().enumerate() {
            let (x, y) = self.cell(&l, i);
            let mut png = std::io::Cursor::new(Vec::new());
            p.image
                .write_to(&mut png, image::ImageFormat::Png)
                .map_err(|e| Error::input("figure", e.to_string()))?;
            let b64 = base64::engine::general_purpose::STANDARD.encode(png.into_inner());
            let _ = writeln!(
                s,
                r#"<text x="{x}" y="{}" font-size="20" {font}>{}</text>"#,
                y + 22,
                xml(&p.title)
            );
            let _ = writeln!(
                s,
                r#"<image x="{x}" y="{}" width="{}" height="{}" style="image-rendering:pixelated" href="data:image/png;base64,{b64}"/>"#,
                y + TITLE_H,
                l.pw,
                l.ph
            );
        }
        let by = l.legend_y + 24;
        for (k, lg) in self.legends.iter().enumerate() {
            let x0 = self.legend_x(k);
            let _ = writeln!(
                s,
                r#"<text x="{x0}" y="{}" font-size="16" {font}>{}</text>"#,
                l.legend_y + 16,
                xml(&legend_title(lg))
            );
            if *lg == Legend::Error {
                // Discrete bins: one rectangle each.
                for b in 0..10u32 {
                    let c = bar_colour(lg, (b as f32 + 0.5) / 10.0);
                    let _ = writeln!(
                        s,
                        r#"<rect x="{}" y="{by}" width="{}" height="{BAR_H}" fill="{}"/>"#,
                        x0 + b * BAR_W / 10,
                        BAR_W / 10 + 1,
                        hex(c)
                    );
                }
            } else {
                let _ = writeln!(s, r#"<defs><linearGradient id="bar{k}">"#);
                for i in 0..=32 {
                    let t = i as f32 / 32.0;
                    let _ = writeln!(
                        s,
                        r#"<stop offset="{t:.4}" stop-color="{}"/>"#,
                        hex(bar_colour(lg, t))
                    );
                }
                let _ = writeln!(s, "</linearGradient></defs>");
                let _ = writeln!(
                    s,
                    r#"<rect x="{x0}" y="{by}" width="{BAR_W}" height="{BAR_H}" fill="url(#bar{k})"/>"#
                );
            }
            for (t, label) in ticks(lg) {
                let x = x0 as f32 + t * (BAR_W - 1) as f32;
                let _ = writeln!(
                    s,
                    r#"<text x="{x:.1}" y="{}" font-size="14" text-anchor="middle" {font}>{}</text>"#,
                    by + BAR_H + 16,
                    xml(&label)
                );
            }
        }
        s.push_str("</svg>\n");
        Ok(s)
    }

    /// Writes the figure atomically; the format follows the extension (.png or .svg).
    pub fn write(&self, path: &Path) -> Result<()> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        match ext.as_deref() {
            Some("png") => super::write_png(path, &self.png()?),
            Some("svg") => super::write_atomic(path, self.svg()?.as_bytes()),
            _ => Err(Error::input(
                path.display().to_string(),
                "a figure is written as .png or .svg",
            )),
        }
    }
}

fn legend_title(lg: &Legend) -> String {
    match lg {
        Legend::Values { label, .. } => label.clone(),
        Legend::Confidence => "confidence C".into(),
        Legend::Error => "error / min(3 px, 5 %)  (1 = D1 outlier)".into(),
    }
}

fn bar_colour(lg: &Legend, t: f32) -> [u8; 3] {
    match lg {
        Legend::Values { .. } => colormap::turbo(t, 0.0, 1.0),
        Legend::Confidence => colormap::confidence(t),
        Legend::Error => colormap::KITTI_BINS[((t * 10.0) as usize).min(9)].1,
    }
}

/// (position in [0, 1], label) of a legend's ticks.
fn ticks(lg: &Legend) -> Vec<(f32, String)> {
    match lg {
        Legend::Values { lo, hi, .. } => (0..=4)
            .map(|i| {
                let t = i as f32 / 4.0;
                (t, format!("{:.1}", lo + t * (hi - lo)))
            })
            .collect(),
        Legend::Confidence => (0..=4)
            .map(|i| (i as f32 / 4.0, format!("{:.2}", i as f32 / 4.0)))
            .collect(),
        Legend::Error => ERROR_EDGES
            .iter()
            .enumerate()
            .map(|(i, s)| ((i + 1) as f32 / 10.0, s.to_string()))
            .collect(),
    }
}

fn hex(c: [u8; 3]) -> String {
    format!("#{:02x}{:02x}{:02x}", c[0], c[1], c[2])
}

fn xml(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fig() -> Figure {
        let a = RgbImage::from_pixel(40, 30, Rgb([10, 200, 30]));
        Figure {
            caption: "scene <x> & y".into(),
            panels: vec![
                FigurePanel {
                    title: "G_exp".into(),
                    image: a.clone(),
                },
                FigurePanel {
                    title: "confidence C".into(),
                    image: a.clone(),
                },
                FigurePanel {
                    title: "error".into(),
                    image: a,
                },
            ],
            cols: 2,
            legends: vec![
                Legend::Values {
                    label: "disparity (px)".into(),
                    lo: 0.0,
                    hi: 64.0,
                },
                Legend::Confidence,
                Legend::Error,
            ],
        }
    }

    #[test]
    fn png_places_panels_titles_and_bars() {
        let f = fig();
        let img = f.png().unwrap();
        let l = f.layout().unwrap();
        assert_eq!((img.width(), img.height()), (l.w, l.h));
        // The second panel sits right of the first, under its title bar.
        let (x, y) = f.cell(&l, 1);
        assert_eq!(img.get_pixel(x + 5, y + TITLE_H + 5).0, [10, 200, 30]);
        // The third starts the second row.
        let (x3, y3) = f.cell(&l, 2);
        assert_eq!(x3, MARGIN);
        assert!(y3 > y + TITLE_H + 30);
        // Titles are drawn: some dark pixels in the first title bar.
        let (x0, y0) = f.cell(&l, 0);
        let dark = (x0..x0 + 40)
            .flat_map(|x| (y0..y0 + TITLE_H).map(move |y| (x, y)))
            .filter(|&(x, y)| img.get_pixel(x, y).0[0] < 100)
            .count();
        assert!(dark > 10, "no title text drawn");
        // The error bar runs through the ten bins, blue to red.
        let ex = f.legend_x(2);
        assert_eq!(
            img.get_pixel(ex + 2, l.legend_y + 30).0,
            colormap::KITTI_BINS[0].1
        );
        assert_eq!(
            img.get_pixel(ex + BAR_W - 2, l.legend_y + 30).0,
            colormap::KITTI_BINS[9].1
        );
        // The confidence bar ends yellow (viridis 1).
        let bx = f.legend_x(1) + BAR_W - 1;
        assert_eq!(
            img.get_pixel(bx, l.legend_y + 30).0,
            colormap::confidence(1.0)
        );
    }

    #[test]
    fn svg_is_well_formed_and_escapes_text() {
        let s = fig().svg().unwrap();
        assert!(s.starts_with("<svg") && s.trim_end().ends_with("</svg>"));
        assert_eq!(s.matches("<image ").count(), 3);
        assert!(s.contains("scene &lt;x&gt; &amp; y"));
        assert_eq!(s.matches("<linearGradient").count(), 2);
        assert_eq!(s.matches("<text").count(), 1 + 3 + 3 + 5 + 5 + 9);
    }

    #[test]
    fn write_refuses_other_extensions_and_leaves_nothing() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("fig.jpg");
        let e = fig().write(&p).unwrap_err().to_string();
        assert!(e.contains("fig.jpg") && e.contains(".svg"), "{e}");
        assert!(!p.exists());
        fig().write(&d.path().join("fig.svg")).unwrap();
        let back = image::open(d.path().join("fig.png"));
        assert!(back.is_err());
    }
}
