//! `eval`'s confidence outputs: per dataset and expansion, AUSE (all pixels and the edges band)
//! and ECE over frames with bootstrap intervals (`confidence.md` / `.csv`), and the mean curves
//! (`confidence_curves.csv`): sparsification and oracle, the reliability diagram and the error
//! by distance to the GT edge.
//!
//! The analysis belongs to the expansion, not the guidance (it judges G_exp and C), so each
//! frame × seed × expansion counts once: from the run under the first guidance in registry
//! order. A frame's value is the mean over its seeds, as in the summary.

use std::collections::BTreeMap;

use super::stats;
use super::summary::DatasetView;
use crate::expand::{self, ExpansionId};
use crate::export::table::{cell, Table};
use crate::guide;
use crate::metrics::confidence::{ConfidenceAnalysis, BINS, EDGE_RANGE};

/// The analyses of one expansion on one frame, one per seed.
fn analyses(f: &super::FrameResult, e: ExpansionId) -> Vec<&ConfidenceAnalysis> {
    let first = guide::all().iter().copied().find(|g| {
        f.runs
            .iter()
            .any(|r| r.run.expansion == e && r.run.guidance == *g)
    });
    f.runs
        .iter()
        .filter(|r| r.run.expansion == e && Some(r.run.guidance) == first)
        .filter_map(|r| r.run.confidence_analysis.as_ref())
        .collect()
}

/// The expansions a dataset has analyses for, in registry order.
fn expansions(v: &DatasetView) -> Vec<ExpansionId> {
    expand::all()
        .iter()
        .copied()
        .filter(|&e| v.frames.iter().any(|f| !analyses(f, e).is_empty()))
        .collect()
}

/// A scalar of an analysis.
pub struct Score {
    pub key: &'static str,
    pub label: &'static str,
    pub get: fn(&ConfidenceAnalysis) -> Option<f64>,
}

pub const SCORES: [Score; 4] = [
    Score {
        key: "ause_avg",
        label: "AUSE (error)",
        get: |a| a.all.ause_avg,
    },
    Score {
        key: "ause_bad",
        label: "AUSE (% bad)",
        get: |a| a.all.ause_bad,
    },
    Score {
        key: "ause_avg_edges",
        label: "AUSE edges (error)",
        get: |a| a.edges.ause_avg,
    },
    Score {
        key: "ece",
        label: "ECE",
        get: |a| a.calibration.ece,
    },
];

/// A frame's value of a score: the mean over its seeds that have it.
fn frame_value(list: &[&ConfidenceAnalysis], s: &Score) -> Option<f64> {
    let v: Vec<f64> = list.iter().filter_map(|a| (s.get)(a)).collect();
    stats::mean(&v)
}

/// One line of the table: a score of an expansion over a dataset's frames.
pub struct ScoreRow {
    pub dataset: String,
    pub expansion: ExpansionId,
    pub score: &'static str,
    pub frames: usize,
    pub mean: Option<f64>,
    pub ci: Option<(f64, f64)>,
}

pub fn score_rows(views: &[DatasetView]) -> Vec<ScoreRow> {
    let mut out = Vec::new();
    for v in views {
        for e in expansions(v) {
            for s in &SCORES {
                let vals: Vec<f64> = v
                    .frames
                    .iter()
                    .filter_map(|f| frame_value(&analyses(f, e), s))
                    .collect();
                out.push(ScoreRow {
                    dataset: v.name.clone(),
                    expansion: e,
                    score: s.key,
                    frames: vals.len(),
                    mean: stats::mean(&vals),
                    ci: stats::bootstrap_ci(&vals),
                });
            }
        }
    }
    out
}

fn ci_text(ci: Option<(f64, f64)>) -> String {
    ci.map_or("–".into(), |(a, b)| format!("[{a:.3}, {b:.3}]"))
}

pub fn confidence_csv(rows: &[ScoreRow]) -> Table {
    Table {
        header: [
            "dataset",
            "expansion",
            "score",
            "frames",
            "mean",
            "ci_low",
            "ci_high",
        ]
        .map(String::from)
        .to_vec(),
        rows: rows
            .iter()
            .map(|r| {
                vec![
                    r.dataset.clone(),
                    r.expansion.to_string(),
                    r.score.to_string(),
                    r.frames.to_string(),
                    cell(r.mean, 5),
                    cell(r.ci.map(|c| c.0), 5),
                    cell(r.ci.map(|c| c.1), 5),
                ]
            })
            .collect(),
    }
}

/// A table per dataset: one row per expansion, a column per score (mean and 95 % interval).
pub fn confidence_markdown(views: &[DatasetView], rows: &[ScoreRow]) -> String {
    let mut out = String::from(
        "# Confidence analysis\n\nAUSE: area between the sparsification curve (least confident \
         pixels removed first) and its oracle (largest errors first), over the removed fraction \
         0…0.98, in the metric's unit; lower is better. ECE: expected calibration error of C \
         against the share of pixels within 1 px (depth: 5 %) of the GT. Expanded pixels with \
         GT, source points left out; mean over frames (each the mean of its seeds) with a 95 % \
         bootstrap interval.\n",
    );
    for v in views {
        let exps = expansions(v);
        if exps.is_empty() {
            continue;
        }
        out.push_str(&format!("\n## {} ({})\n\n", v.name, v.unit));
        let mut t = Table {
            header: vec!["expansion".into(), "frames".into()],
            rows: Vec::new(),
        };
        for s in &SCORES {
            t.header.push(s.label.into());
            t.header.push("95 % CI".into());
        }
        for e in exps {
            let mine: Vec<&ScoreRow> = rows
                .iter()
                .filter(|r| r.dataset == v.name && r.expansion == e)
                .collect();
            let mut row = vec![
                e.info().label.to_string(),
                mine.first().map_or(0, |r| r.frames).to_string(),
            ];
            for r in &mine {
                row.push(cell(r.mean, 3));
                row.push(ci_text(r.ci));
            }
            t.rows.push(row);
        }
        out.push_str(&t.markdown());
    }
    out
}

/// The mean curves, long format: dataset, expansion, curve, x, y (and pixels behind y).
pub fn curves_csv(views: &[DatasetView]) -> Table {
    let mut t = Table {
        header: ["dataset", "expansion", "curve", "x", "y", "pixels"]
            .map(String::from)
            .to_vec(),
        rows: Vec::new(),
    };
    for v in views {
        for e in expansions(v) {
            let per_frame: Vec<Vec<&ConfidenceAnalysis>> = v
                .frames
                .iter()
                .map(|f| analyses(f, e))
                .filter(|a| !a.is_empty())
                .collect();
            let mut push = |curve: &str, x: f64, y: Option<f64>, n: usize| {
                t.rows.push(vec![
                    v.name.clone(),
                    e.to_string(),
                    curve.to_string(),
                    format!("{x}"),
                    cell(y, 5),
                    n.to_string(),
                ]);
            };
            // Sparsification: the mean over frames of each frame's mean over seeds.
            type Get = fn(&ConfidenceAnalysis) -> &Vec<f64>;
            let curves: [(&str, Get); 4] = [
                ("sparsification_avg", |a| &a.all.avg),
                ("oracle_avg", |a| &a.all.avg_oracle),
                ("sparsification_bad", |a| &a.all.bad),
                ("oracle_bad", |a| &a.all.bad_oracle),
            ];
            for (name, get) in curves {
                let mut sums: BTreeMap<usize, Vec<f64>> = BTreeMap::new();
                for f in &per_frame {
                    let mut frame: BTreeMap<usize, Vec<f64>> = BTreeMap::new();
                    for a in f {
                        for (i, &y) in get(a).iter().enumerate() {
                            frame.entry(i).or_default().push(y);
                        }
                    }
                    for (i, ys) in frame {
                        if let Some(m) = stats::mean(&ys) {
                            sums.entry(i).or_default().push(m);
                        }
                    }
                }
                for (i, ys) in sums {
                    let x = i as f64 / crate::metrics::confidence::STEPS as f64;
                    push(name, x, stats::mean(&ys), ys.len());
                }
            }
            // Reliability and the edge profile: pooled over every frame and seed.
            let all: Vec<&ConfidenceAnalysis> = per_frame.iter().flatten().copied().collect();
            for b in 0..BINS {
                let (mut n, mut right, mut c) = (0usize, 0.0, 0.0);
                for a in &all {
                    if let Some(bin) = a.calibration.bins.get(b) {
                        n += bin.count;
                        right += bin.accuracy.unwrap_or(0.0) * bin.count as f64;
                        c += bin.mean_confidence.unwrap_or(0.0) * bin.count as f64;
                    }
                }
                let x = (b as f64 + 0.5) / BINS as f64;
                push(
                    "reliability_accuracy",
                    x,
                    (n > 0).then(|| right / n as f64),
                    n,
                );
                push(
                    "reliability_confidence",
                    x,
                    (n > 0).then(|| c / n as f64),
                    n,
                );
            }
            for (k, d) in (-EDGE_RANGE..=EDGE_RANGE).enumerate() {
                let (mut n, mut err, mut conf, mut px) = (0usize, 0.0, 0.0, 0usize);
                for a in &all {
                    let p = &a.edge_profile;
                    let pixels = p.pixels.get(k).copied().unwrap_or(0);
                    let m = (pixels as f64 * p.coverage.get(k).copied().flatten().unwrap_or(0.0))
                        .round();
                    px += pixels;
                    n += m as usize;
                    err += p.error.get(k).copied().flatten().unwrap_or(0.0) * m;
                    conf += p.confidence.get(k).copied().flatten().unwrap_or(0.0) * m;
                }
                let x = d as f64;
                push("edge_error", x, (n > 0).then(|| err / n as f64), n);
                push("edge_confidence", x, (n > 0).then(|| conf / n as f64), n);
                push(
                    "edge_coverage",
                    x,
                    (px > 0).then(|| n as f64 / px as f64),
                    px,
                );
            }
        }
    }
    t
}
