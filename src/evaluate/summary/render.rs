//! The summaries as files: the per-dataset and paired tables in Markdown, CSV and LaTeX, the
//! worst frames, and every frame's record as CSV and JSON lines.

use crate::expand::ExpansionId;
use crate::export::table::{cell, Table};
use crate::guide::GuidanceId;
use crate::metrics::RegionMetrics;

use super::{DatasetView, Metric, PairedRow, Region, SummaryRow};
use crate::evaluate::FrameResult;

pub(crate) fn interval(mean: Option<f64>, ci: Option<(f64, f64)>, digits: usize) -> String {
    match (mean, ci) {
        (Some(m), Some((lo, hi))) => format!("{m:.digits$} [{lo:.digits$}, {hi:.digits$}]"),
        // One frame: no interval over frames.
        (Some(m), None) => format!("{m:.digits$} [–]"),
        _ => "–".into(),
    }
}

fn header(d: &DatasetView, region: Region) -> String {
    let seeds: std::collections::BTreeSet<u64> = d
        .frames
        .iter()
        .flat_map(|f| f.runs.iter().map(|s| s.seed))
        .collect();
    let evaluated = d.frames.iter().filter(|f| f.error.is_none()).count();
    format!(
        "{} — {} frames evaluated ({} failed), {}, seeds {}, region `{}`",
        d.name,
        evaluated,
        d.frames.len() - evaluated,
        if d.representation.is_empty() {
            "no frame loaded".to_string()
        } else {
            format!("{} in {}", d.representation, d.unit)
        },
        seeds
            .iter()
            .map(|s| s.to_string())
            .collect::<Vec<_>>()
            .join(", "),
        region.as_str()
    )
}

/// The summary table of one dataset (one row per method).
pub fn summary_table(d: &DatasetView, rows: &[SummaryRow]) -> Table {
    let metrics = d.metrics();
    let mut header = vec!["Guidance".to_string(), "Expansion".into(), "Frames".into()];
    for m in metrics {
        header.push(format!("{} mean [95 % CI]", m.header()));
        header.push(format!("{} median", m.header()));
    }
    if let Some(p) = metrics.first() {
        header.push(format!("{} by seed (min–max)", p.label));
    }
    let mut t = Table {
        header,
        rows: Vec::new(),
    };
    for m in &d.methods {
        let mine: Vec<&SummaryRow> = rows
            .iter()
            .filter(|r| r.dataset == d.name && r.method == *m)
            .collect();
        let mut row = vec![
            m.guidance_name().to_string(),
            m.expansion_name().to_string(),
            mine.first().map_or(0, |r| r.frames).to_string(),
        ];
        for r in &mine {
            row.push(interval(r.mean, r.ci, r.metric.digits));
            row.push(cell(r.median, r.metric.digits));
        }
        if let Some(r) = mine.first() {
            let dg = r.metric.digits;
            row.push(
                r.seed_range
                    .map_or("–".into(), |(lo, hi)| format!("{lo:.dg$}–{hi:.dg$}")),
            );
        }
        t.rows.push(row);
    }
    t
}

/// The long form of every summary row (summary.csv).
pub fn summary_csv(rows: &[SummaryRow], region: Region) -> Table {
    let mut t = Table {
        header: [
            "dataset",
            "region",
            "guidance",
            "expansion",
            "metric",
            "frames",
            "seeds",
            "mean",
            "median",
            "ci_lo",
            "ci_hi",
            "seed_min",
            "seed_max",
        ]
        .map(String::from)
        .to_vec(),
        rows: Vec::new(),
    };
    let num = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v:.6}"));
    for r in rows {
        t.rows.push(vec![
            r.dataset.clone(),
            region.as_str().into(),
            r.method.guidance_name().into(),
            r.method.expansion_name().into(),
            r.metric.key.into(),
            r.frames.to_string(),
            r.seeds.to_string(),
            num(r.mean),
            num(r.median),
            num(r.ci.map(|c| c.0)),
            num(r.ci.map(|c| c.1)),
            num(r.seed_range.map(|c| c.0)),
            num(r.seed_range.map(|c| c.1)),
        ]);
    }
    t
}

/// The worst frames of each method by the primary metric.
pub fn worst_table(d: &DatasetView, region: Region, n: usize) -> Table {
    let Some(metric) = d.metrics().first() else {
        return Table::default();
    };
    let mut t = Table {
        header: vec![
            "Guidance".into(),
            "Expansion".into(),
            format!("Worst frames by {}", metric.header()),
        ],
        rows: Vec::new(),
    };
    for m in &d.methods {
        let mut v = d.values(m, metric, region).frames;
        // Worst first; ties by frame order.
        v.sort_by(|a, b| {
            let o = a.1.total_cmp(&b.1);
            if metric.lower_is_better {
                o.reverse()
            } else {
                o
            }
        });
        let list: Vec<String> = v
            .iter()
            .take(n)
            .map(|(f, x)| format!("{f} ({x:.prec$})", prec = metric.digits))
            .collect();
        t.rows.push(vec![
            m.guidance_name().into(),
            m.expansion_name().into(),
            list.join(", "),
        ]);
    }
    t
}

/// `summary.md`: per dataset its table, worst frames and failures.
pub fn summary_markdown(views: &[DatasetView], rows: &[SummaryRow], region: Region) -> String {
    let mut s = String::from(
        "# Evaluation summary\n\nPer method: the mean over frames (each frame's value the mean \
         over its seeds) with its 95 % bootstrap interval (frames resampled, 2000 resamples, \
         fixed seed; none with one frame, and too narrow with few: a lower bound on the \
         uncertainty), the median, and the spread of the dataset mean between single seeds. \
         `base` is the base estimate D before any guidance.\n",
    );
    for d in views {
        s += &format!("\n## {}\n\n", header(d, region));
        if !d.methods.is_empty() {
            s += &summary_table(d, rows).markdown();
        }
        let worst = worst_table(d, region, 3);
        if !worst.rows.is_empty() && d.frames.len() > 1 {
            s += "\n";
            s += &worst.markdown();
        }
        let failed = d.failed();
        if !failed.is_empty() {
            s += &format!("\nFailed frames ({}):\n\n", failed.len());
            for f in failed {
                s += &format!("- `{}`: {}\n", f.frame, f.error.as_deref().unwrap_or(""));
            }
        }
        let skipped: std::collections::BTreeSet<&String> =
            d.frames.iter().flat_map(|f| &f.skipped).collect();
        if !skipped.is_empty() {
            s += &format!(
                "\nGuidance not available on some frames (not run there): {}\n",
                skipped.into_iter().cloned().collect::<Vec<_>>().join(", ")
            );
        }
    }
    s
}

/// `summary.tex`: one tabular per dataset.
pub fn summary_latex(views: &[DatasetView], rows: &[SummaryRow], region: Region) -> String {
    let mut s = String::new();
    for d in views.iter().filter(|d| !d.methods.is_empty()) {
        s += &format!("% {}\n", header(d, region));
        s += &summary_table(d, rows).latex();
        s += "\n";
    }
    s
}

/// `paired.md`: per dataset, every pair under each guidance, every metric's difference.
pub fn paired_markdown(views: &[DatasetView], rows: &[PairedRow], region: Region) -> String {
    let mut s = String::from(
        "# Paired comparisons\n\nFor each pair of expansions A, B under the same guidance: the \
         mean per-frame difference A − B (each frame's value the mean over its seeds) with its \
         paired-bootstrap 95 % interval, and on how many frames each is better by the first \
         metric. \"better\": the interval excludes 0 and the exact sign test gives p < 0.05; \
         \"ahead, too few frames\": the interval excludes 0 but the frames are too few for the \
         sign test; \"not resolved\": the interval holds 0 — these frames cannot tell the two apart. \
         The sign test's p is exact for any number of frames; with few frames the bootstrap \
         interval is too narrow (4 of 4 frames better is p = 0.125). Under guidance `none` each \
         expansion is scored only where it gives a value: compare errors there together with \
         the coverage difference.\n",
    );
    for d in views {
        let mine: Vec<&PairedRow> = rows.iter().filter(|r| r.dataset == d.name).collect();
        if mine.is_empty() {
            continue;
        }
        let metrics = d.metrics();
        let mut head = vec![
            "Guidance".to_string(),
            "A".into(),
            "B".into(),
            "Frames".into(),
        ];
        for m in metrics {
            head.push(format!("Δ{} (A − B) [95 % CI]", m.header()));
        }
        if let Some(p) = metrics.first() {
            head.push(format!("{}: A better / B better / tie", p.label));
            head.push(format!("{}: sign test p", p.label));
            head.push(format!("{}: verdict", p.label));
        }
        let mut t = Table {
            header: head,
            rows: Vec::new(),
        };
        let mut keys: Vec<(GuidanceId, ExpansionId, ExpansionId)> = Vec::new();
        for r in &mine {
            if !keys.contains(&(r.guidance, r.a, r.b)) {
                keys.push((r.guidance, r.a, r.b));
            }
        }
        for (g, a, b) in keys {
            let of = |m: &Metric| {
                mine.iter()
                    .find(|r| r.guidance == g && r.a == a && r.b == b && r.metric.key == m.key)
            };
            let frames = metrics.first().and_then(of).map_or(0, |r| r.result.frames);
            let mut row = vec![
                g.to_string(),
                a.to_string(),
                b.to_string(),
                frames.to_string(),
            ];
            for m in metrics {
                row.push(of(m).map_or("–".into(), |r| {
                    interval(Some(r.result.mean_diff), r.result.ci, m.digits)
                }));
            }
            if let Some(r) = metrics.first().and_then(of) {
                row.push(format!(
                    "{} / {} / {}",
                    r.result.a_better, r.result.b_better, r.result.ties
                ));
                row.push(format!("{:.3}", r.result.sign_p));
                row.push(r.verdict());
            }
            t.rows.push(row);
        }
        s += &format!("\n## {}\n\n", header(d, region));
        s += &t.markdown();
    }
    s
}

/// `paired.csv`: every pair × metric.
pub fn paired_csv(rows: &[PairedRow], region: Region) -> Table {
    let mut t = Table {
        header: [
            "dataset",
            "region",
            "guidance",
            "a",
            "b",
            "metric",
            "frames",
            "mean_diff",
            "ci_lo",
            "ci_hi",
            "a_better",
            "b_better",
            "ties",
            "sign_p",
            "verdict",
        ]
        .map(String::from)
        .to_vec(),
        rows: Vec::new(),
    };
    for r in rows {
        let p = &r.result;
        t.rows.push(vec![
            r.dataset.clone(),
            region.as_str().into(),
            r.guidance.to_string(),
            r.a.to_string(),
            r.b.to_string(),
            r.metric.key.into(),
            p.frames.to_string(),
            format!("{:.6}", p.mean_diff),
            p.ci.map_or(String::new(), |c| format!("{:.6}", c.0)),
            p.ci.map_or(String::new(), |c| format!("{:.6}", c.1)),
            p.a_better.to_string(),
            p.b_better.to_string(),
            p.ties.to_string(),
            format!("{:.6}", p.sign_p),
            r.verdict(),
        ]);
    }
    t
}

/// The per-run columns of `frames.csv` (region `all`, and the `edges` band's first metrics).
const FRAME_COLUMNS: [&str; 17] = [
    "count", "coverage", "avg", "bad1", "bad2", "bad3", "bad4", "bad5", "d1", "rmse", "mae",
    "abs_rel", "sq_rel", "irmse", "delta1", "delta2", "delta3",
];

fn metric_cells(m: Option<&RegionMetrics>) -> Vec<String> {
    let obj = m.and_then(|m| serde_json::to_value(&m.all).ok());
    let edges = m.and_then(|m| serde_json::to_value(&m.edges).ok());
    let get = |o: &Option<serde_json::Value>, k: &str| -> String {
        match o.as_ref().and_then(|o| o.get(k)) {
            Some(serde_json::Value::Number(n)) => n.to_string(),
            _ => String::new(),
        }
    };
    let mut cells: Vec<String> = FRAME_COLUMNS.iter().map(|k| get(&obj, k)).collect();
    cells.push(get(&edges, "avg"));
    cells.push(get(&edges, "mae"));
    cells
}

/// `frames.csv`: one row per frame × seed × run (and per base estimate, and per failed frame).
pub fn frames_csv(results: &[FrameResult]) -> Table {
    let mut header: Vec<String> = ["dataset", "frame", "seed", "guidance", "expansion", "error"]
        .map(String::from)
        .to_vec();
    header.extend(FRAME_COLUMNS.iter().map(|c| c.to_string()));
    header.extend(["edges_avg", "edges_mae", "expanded_density", "time_ms"].map(String::from));
    let mut t = Table {
        header,
        rows: Vec::new(),
    };
    for f in results {
        let lead = |seed: String, g: &str, e: &str, err: &str| {
            vec![
                f.dataset.clone(),
                f.frame.clone(),
                seed,
                g.into(),
                e.into(),
                err.into(),
            ]
        };
        if let Some(err) = &f.error {
            let mut row = lead(String::new(), "", "", err);
            row.extend(std::iter::repeat_n(String::new(), FRAME_COLUMNS.len() + 4));
            t.rows.push(row);
        }
        for b in &f.base {
            let mut row = lead(b.seed.to_string(), "base", "", "");
            row.extend(metric_cells(b.metrics.as_ref()));
            row.extend([String::new(), String::new()]);
            t.rows.push(row);
        }
        for s in &f.runs {
            let r = &s.run;
            let mut row = lead(
                s.seed.to_string(),
                r.guidance.as_str(),
                r.expansion.as_str(),
                "",
            );
            row.extend(metric_cells(r.metrics.as_ref()));
            row.push(format!("{:.6}", r.expanded.density));
            row.push(format!("{:.1}", r.timings_ms.total));
            t.rows.push(row);
        }
    }
    t
}

/// `frames.jsonl`: one JSON object per line, as `frames.csv`'s rows with every field.
pub fn frames_jsonl(results: &[FrameResult]) -> String {
    use serde_json::{json, Value};
    let mut s = String::new();
    let mut line = |v: Value| {
        s += &v.to_string();
        s.push('\n');
    };
    for f in results {
        if let Some(err) = &f.error {
            line(json!({"dataset": f.dataset, "frame": f.frame, "error": err}));
        }
        for b in &f.base {
            line(json!({
                "dataset": f.dataset, "frame": f.frame, "seed": b.seed, "guidance": "base",
                "source": b.source, "metrics": b.metrics,
            }));
        }
        for r in &f.runs {
            let mut v =
                json!({"dataset": f.dataset, "frame": f.frame, "seed": r.seed, "points": r.points});
            if let (Some(obj), Ok(Value::Object(run))) =
                (v.as_object_mut(), serde_json::to_value(&r.run))
            {
                obj.extend(run);
            }
            line(v);
        }
    }
    s
}
