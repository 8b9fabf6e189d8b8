//! Line plots as PNG (plotters on a bitmap, text in DejaVu Sans, shipped in `assets/fonts/`).

use std::path::Path;
use std::sync::OnceLock;

use plotters::prelude::*;

use crate::{Error, Result};

/// DejaVu Sans (Bitstream Vera licence, `assets/fonts/LICENSE-DejaVu.txt`).
static FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

pub(crate) fn font() -> Result<()> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        plotters::style::register_font("sans-serif", FontStyle::Normal, FONT).is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err(Error::input("plot", "the built-in font did not load"))
    }
}

/// One line: a name and its (x, y) points.
#[derive(Default)]
pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64)>,
    /// Its colour (sRGB); `None`: the palette's next.
    pub colour: Option<[u8; 3]>,
    /// A reference line (an oracle, the diagonal): thin, pale, no markers.
    pub faint: bool,
}

/// One panel of a figure.
pub struct Panel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub series: Vec<Series>,
    pub log_x: bool,
}

fn pe<E: std::fmt::Debug>(path: &Path) -> impl Fn(E) -> Error + '_ {
    move |e| Error::write(path, format!("plot: {e:?}"))
}

fn range(vals: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    let (lo, hi) = vals
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    (lo <= hi).then_some((lo, hi))
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    p: &Panel,
    path: &Path,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let pts = || p.series.iter().flat_map(|s| s.points.iter());
    let (x0, x1) = range(pts().map(|q| q.0)).unwrap_or((0.001, 1.0));
    let (x0, x1) = if x0 < x1 {
        (x0, x1)
    } else {
        (x0 - 1.0, x1 + 1.0)
    };
    let (_, y1) = range(pts().map(|q| q.1)).unwrap_or((0.0, 1.0));
    let y1 = if y1 > 0.0 { y1 * 1.08 } else { 1.0 };
    let mut builder = ChartBuilder::on(area);
    builder
        .caption(&p.title, ("sans-serif", 22))
        .margin(14)
        .x_label_area_size(44)
        .y_label_area_size(60);
    let colours = |i: usize| Palette99::pick(i).mix(0.95);
    macro_rules! body {
        ($chart:expr) => {{
            let mut chart = $chart;
            chart
                .configure_mesh()
                .x_labels(8)
                .max_light_lines(1)
                .x_desc(&p.x_label)
                .y_desc(&p.y_label)
                .label_style(("sans-serif", 15))
                .draw()
                .map_err(pe(path))?;
            for (i, s) in p.series.iter().enumerate() {
                let c = match s.colour {
                    Some([r, g, b]) => RGBColor(r, g, b).mix(if s.faint { 0.45 } else { 0.95 }),
                    None => colours(i),
                };
                let width = if s.faint { 1 } else { 2 };
                chart
                    .draw_series(LineSeries::new(s.points.clone(), c.stroke_width(width)))
                    .map_err(pe(path))?
                    .label(&s.name)
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 22, y)], c.stroke_width(width + 1))
                    });
                if !s.faint {
                    chart
                        .draw_series(s.points.iter().map(|&q| Circle::new(q, 3, c.filled())))
                        .map_err(pe(path))?;
                }
            }
            chart
                .configure_series_labels()
                .label_font(("sans-serif", 15))
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .position(SeriesLabelPosition::UpperRight)
                .draw()
                .map_err(pe(path))?;
        }};
    }
    if p.log_x {
        body!(builder
            .build_cartesian_2d((x0 * 0.9..x1 * 1.1).log_scale(), 0.0..y1)
            .map_err(pe(path))?);
    } else {
        body!(builder
            .build_cartesian_2d(x0..x1, 0.0..y1)
            .map_err(pe(path))?);
    }
    Ok(())
}

/// Draws the panels side by side into a PNG at `path` (written atomically).
pub fn panels_png(path: &Path, panels: &[Panel], panel_w: u32, h: u32) -> Result<()> {
    panels_figure(path, panels, panel_w, h)
}

/// Draws the panels side by side: `.svg` by the extension, else PNG (written atomically).
pub fn panels_figure(path: &Path, panels: &[Panel], panel_w: u32, h: u32) -> Result<()> {
    font()?;
    let w = panel_w * panels.len().max(1) as u32;
    let svg_ext = path
        .extension()
        .is_some_and(|e| e.to_string_lossy().eq_ignore_ascii_case("svg"));
    if svg_ext {
        let mut svg = String::new();
        {
            let root = SVGBackend::with_string(&mut svg, (w, h)).into_drawing_area();
            root.fill(&WHITE).map_err(pe(path))?;
            let areas = root.split_evenly((1, panels.len().max(1)));
            for (area, p) in areas.iter().zip(panels) {
                draw_panel(area, p, path)?;
            }
            root.present().map_err(pe(path))?;
        }
        return crate::io::write_atomic(path, svg.as_bytes());
    }
    let mut buf = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(pe(path))?;
        let areas = root.split_evenly((1, panels.len().max(1)));
        for (area, p) in areas.iter().zip(panels) {
            draw_panel(area, p, path)?;
        }
        root.present().map_err(pe(path))?;
    }
    let img = image::RgbImage::from_raw(w, h, buf)
        .ok_or_else(|| Error::write(path, "plot buffer has the wrong size"))?;
    super::write_png(path, &img)
}

/// A box's five numbers of values sorted ascending: min, quartiles (nearest rank) and max;
/// `None` without values. Shared by the exported strip plot and the app's.
pub fn box_spread(sorted: &[f64]) -> Option<[f64; 5]> {
    let (&lo, &hi) = (sorted.first()?, sorted.last()?);
    let q = |f: f64| sorted[((sorted.len() - 1) as f64 * f).round() as usize];
    Some([lo, q(0.25), q(0.5), q(0.75), hi])
}

/// Where the `k`-th point of a strip sits across its group, in [−0.5, 0.5): fixed by its
/// position, so the points do not move as frames arrive.
pub fn strip_offset(k: usize) -> f64 {
    ((k * 37) % 17) as f64 / 17.0 - 0.5
}

/// One group of a strip plot: a name and its values (one per frame).
pub type Strip = (String, Vec<f64>);

fn draw_strips<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    title: &str,
    y_label: &str,
    groups: &[Strip],
    path: &Path,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let (lo, hi) = range(groups.iter().flat_map(|g| g.1.iter().copied())).unwrap_or((0.0, 1.0));
    let pad = ((hi - lo) * 0.08).max(1e-6);
    let n = groups.len().max(1);
    let names: Vec<String> = groups.iter().map(|g| g.0.clone()).collect();
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 20))
        .margin(14)
        .x_label_area_size(40)
        .y_label_area_size(64)
        .build_cartesian_2d(-0.5..(n as f64 - 0.5), (lo - pad)..(hi + pad))
        .map_err(pe(path))?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(n)
        .x_label_formatter(&|x| {
            let i = x.round();
            if (x - i).abs() < 1e-6 && i >= 0.0 {
                names.get(i as usize).cloned().unwrap_or_default()
            } else {
                String::new()
            }
        })
        .y_desc(y_label)
        .label_style(("sans-serif", 15))
        .draw()
        .map_err(pe(path))?;
    for (i, (_, values)) in groups.iter().enumerate() {
        let c = Palette99::pick(i).mix(0.95);
        let x = i as f64;
        let mut v: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
        v.sort_by(f64::total_cmp);
        let Some([lo, q1, med, q3, hi]) = box_spread(&v) else {
            continue;
        };
        let rect = Rectangle::new([(x - 0.25, q1), (x + 0.25, q3)], c.mix(0.2).filled());
        chart.draw_series([rect]).map_err(pe(path))?;
        let lines = [
            vec![(x - 0.25, med), (x + 0.25, med)],
            vec![(x, lo), (x, q1)],
            vec![(x, q3), (x, hi)],
        ];
        chart
            .draw_series(
                lines
                    .into_iter()
                    .map(|l| PathElement::new(l, c.stroke_width(2))),
            )
            .map_err(pe(path))?;
        chart
            .draw_series(
                values
                    .iter()
                    .enumerate()
                    .map(|(k, &y)| Circle::new((x + 0.35 * strip_offset(k), y), 3, c.filled())),
            )
            .map_err(pe(path))?;
    }
    Ok(())
}

/// A strip plot with a box per group (quartiles, median, whiskers to the extremes): `.png` or
/// `.svg` by the extension, written atomically.
pub fn strip_plot(path: &Path, title: &str, y_label: &str, groups: &[Strip]) -> Result<()> {
    font()?;
    let (w, h) = (160 * groups.len().max(3) as u32 + 120, 480u32);
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    if ext == "svg" {
        let mut svg = String::new();
        {
            let root = SVGBackend::with_string(&mut svg, (w, h)).into_drawing_area();
            root.fill(&WHITE).map_err(pe(path))?;
            draw_strips(&root, title, y_label, groups, path)?;
            root.present().map_err(pe(path))?;
        }
        return crate::io::write_atomic(path, svg.as_bytes());
    }
    let mut buf = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(pe(path))?;
        draw_strips(&root, title, y_label, groups, path)?;
        root.present().map_err(pe(path))?;
    }
    let img = image::RgbImage::from_raw(w, h, buf)
        .ok_or_else(|| Error::write(path, "plot buffer has the wrong size"))?;
    super::write_png(path, &img)
}

#[cfg(test)]
mod strip_tests {
    use super::*;

    #[test]
    fn strip_plots_write_png_and_svg() {
        let d = tempfile::tempdir().unwrap();
        let groups = vec![
            ("nearest".to_string(), vec![0.5, 0.7, 0.9]),
            ("adhoc".to_string(), vec![0.4, 0.45]),
        ];
        let png = d.path().join("s.png");
        strip_plot(&png, "t", "Avg (px)", &groups).unwrap();
        assert!(image::open(&png).unwrap().width() > 400);
        let svg = d.path().join("s.svg");
        strip_plot(&svg, "t", "Avg (px)", &groups).unwrap();
        let text = std::fs::read_to_string(&svg).unwrap();
        assert!(text.starts_with("<svg") && text.contains("nearest") && text.contains("<circle"));
    }
}
