//! The confidence analysis of runs as a figure (sparsification with its oracle, the
//! reliability diagram, error and C against the signed distance to the GT edge) and as a
//! long-format table — shared by the app's panel exports and `compare`.

use std::path::Path;

use super::plot::{panels_figure, Panel, Series};
use super::table::{cell, Table};
use crate::metrics::confidence::ConfidenceAnalysis;
use crate::Result;

/// One run's analysis with its name and colour.
pub struct Curves<'a> {
    pub name: String,
    pub colour: [u8; 3],
    pub analysis: &'a ConfidenceAnalysis,
}

/// The panels of the figure (the app draws the same data with egui_plot).
pub fn panels(runs: &[Curves]) -> Vec<Panel> {
    let unit = runs.first().map_or("px", |r| r.analysis.unit.as_str());
    let line = |name: String, colour: [u8; 3], faint: bool, pts: Vec<(f64, f64)>| Series {
        name,
        points: pts,
        colour: Some(colour),
        faint,
    };
    let mut sparsification = Vec::new();
    let mut reliability = vec![Series {
        name: "calibrated".into(),
        points: vec![(0.0, 0.0), (1.0, 1.0)],
        colour: Some([120, 120, 120]),
        faint: true,
    }];
    let mut edge_error = Vec::new();
    let mut edge_conf = Vec::new();
    // A method with no expanded pixel (`none`: only source points) has nothing to draw.
    for r in runs.iter().filter(|r| r.analysis.all.pixels > 0) {
        let a = r.analysis;
        let s = &a.all;
        let ause = s.ause_avg.map_or("–".into(), |v| format!("{v:.3}"));
        let pts = |ys: &[f64]| -> Vec<(f64, f64)> {
            s.fractions
                .iter()
                .copied()
                .zip(ys.iter().copied())
                .collect()
        };
        sparsification.push(line(
            format!("{} (AUSE {ause})", r.name),
            r.colour,
            false,
            pts(&s.avg),
        ));
        sparsification.push(line(
            format!("{} oracle", r.name),
            r.colour,
            true,
            pts(&s.avg_oracle),
        ));
        let ece = a.calibration.ece.map_or("–".into(), |v| format!("{v:.3}"));
        reliability.push(line(
            format!("{} (ECE {ece})", r.name),
            r.colour,
            false,
            a.calibration
                .bins
                .iter()
                .filter_map(|b| Some((b.mean_confidence?, b.accuracy?)))
                .collect(),
        ));
        let p = &a.edge_profile;
        let by_distance = |v: &[Option<f64>]| -> Vec<(f64, f64)> {
            p.distance
                .iter()
                .zip(v)
                .filter_map(|(&d, y)| Some((d as f64, (*y)?)))
                .collect()
        };
        edge_error.push(line(r.name.clone(), r.colour, false, by_distance(&p.error)));
        edge_conf.push(line(
            r.name.clone(),
            r.colour,
            false,
            by_distance(&p.confidence),
        ));
    }
    vec![
        Panel {
            title: "sparsification (all expanded pixels)".into(),
            x_label: "fraction removed, least confident first".into(),
            y_label: format!("mean |G_exp − GT| of the rest ({unit})"),
            series: sparsification,
            log_x: false,
        },
        Panel {
            title: "reliability".into(),
            x_label: "mean C of the bin".into(),
            y_label: runs.first().map_or("fraction right".into(), |r| {
                format!("fraction within {}", r.analysis.calibration.tolerance)
            }),
            series: reliability,
            log_x: false,
        },
        Panel {
            title: "error by distance to the GT edge".into(),
            x_label: "signed distance (px): foreground < 0 < background".into(),
            y_label: format!("mean |G_exp − GT| ({unit})"),
            series: edge_error,
            log_x: false,
        },
        Panel {
            title: "confidence by distance to the GT edge".into(),
            x_label: "signed distance (px): foreground < 0 < background".into(),
            y_label: "mean C".into(),
            series: edge_conf,
            log_x: false,
        },
    ]
}

/// The figure as PNG or SVG (by the extension), written atomically.
pub fn write_figure(path: &Path, runs: &[Curves]) -> Result<()> {
    panels_figure(path, &panels(runs), 620, 460)
}

/// Every curve and score, long format: run, curve, x, y, pixels behind y.
pub fn table(runs: &[Curves]) -> Table {
    let mut t = Table {
        header: ["run", "curve", "x", "y", "pixels"]
            .map(String::from)
            .to_vec(),
        rows: Vec::new(),
    };
    for r in runs {
        let a = r.analysis;
        let mut push = |curve: &str, x: String, y: Option<f64>, n: usize| {
            t.rows.push(vec![
                r.name.clone(),
                curve.to_string(),
                x,
                cell(y, 5),
                n.to_string(),
            ]);
        };
        for (name, s) in [("all", &a.all), ("edges", &a.edges)] {
            for (i, f) in s.fractions.iter().enumerate() {
                let x = format!("{f:.2}");
                push(
                    &format!("sparsification_avg_{name}"),
                    x.clone(),
                    s.avg.get(i).copied(),
                    s.pixels,
                );
                push(
                    &format!("oracle_avg_{name}"),
                    x.clone(),
                    s.avg_oracle.get(i).copied(),
                    s.pixels,
                );
                push(
                    &format!("sparsification_bad_{name}"),
                    x.clone(),
                    s.bad.get(i).copied(),
                    s.pixels,
                );
                push(
                    &format!("oracle_bad_{name}"),
                    x,
                    s.bad_oracle.get(i).copied(),
                    s.pixels,
                );
            }
            push(
                &format!("ause_avg_{name}"),
                String::new(),
                s.ause_avg,
                s.pixels,
            );
            push(
                &format!("ause_bad_{name}"),
                String::new(),
                s.ause_bad,
                s.pixels,
            );
        }
        for b in &a.calibration.bins {
            let x = format!("{:.1}-{:.1}", b.lo, b.hi);
            push(
                "reliability_confidence",
                x.clone(),
                b.mean_confidence,
                b.count,
            );
            push("reliability_accuracy", x, b.accuracy, b.count);
        }
        push("ece", String::new(), a.calibration.ece, a.all.pixels);
        let p = &a.edge_profile;
        for (k, d) in p.distance.iter().enumerate() {
            let n = p.pixels.get(k).copied().unwrap_or(0);
            push(
                "edge_error",
                d.to_string(),
                p.error.get(k).copied().flatten(),
                n,
            );
            push(
                "edge_confidence",
                d.to_string(),
                p.confidence.get(k).copied().flatten(),
                n,
            );
            push(
                "edge_coverage",
                d.to_string(),
                p.coverage.get(k).copied().flatten(),
                n,
            );
        }
    }
    t
}
