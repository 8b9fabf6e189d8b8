//! What an evaluation's outputs say: per method the mean, median and 95 % bootstrap interval
//! over frames (each frame's value the mean over its seeds), the spread between seeds, paired
//! comparisons of expansions under the same guidance, the worst frames, and the failures.
//! Every value here depends only on the frames' metrics (no timings), so a resumed, sharded
//! or merged evaluation gives the same summary as one run.

use std::collections::BTreeMap;

use crate::expand::{self, ExpansionId};
use crate::export::table::{cell, Table};
use crate::guide::{self, GuidanceId};
use crate::metrics::{MetricSet, RegionMetrics};

use super::stats;
use super::{FrameResult, SeedRun};

/// The region a summary is computed over.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum Region {
    /// Every pixel with valid GT.
    #[default]
    All,
    /// The band around GT depth discontinuities.
    Edges,
    /// Pixels without a sparse point.
    Noguide,
    /// Under guidance `none`: every valid-GT pixel, each expansion read at the coverage of the
    /// expansion that covers least on that frame and seed (its most confident pixels, as many
    /// as that one covers; `metrics::coverage`); other guidances and the base as `all`. A
    /// guidance-none run stored without a coverage curve has no value here.
    Matched,
}

impl Region {
    pub fn as_str(self) -> &'static str {
        match self {
            Region::All => "all",
            Region::Edges => "edges",
            Region::Noguide => "noguide",
            Region::Matched => "matched",
        }
    }
    fn of(self, m: &RegionMetrics) -> &MetricSet {
        match self {
            Region::All | Region::Matched => &m.all,
            Region::Edges => &m.edges,
            Region::Noguide => &m.noguide,
        }
    }

    /// `run`'s metrics in this region: under [`Region::Matched`] with a coverage curve, the
    /// curve read at the frame and seed's matched coverage.
    fn metrics_of(self, f: &FrameResult, run: &SeedRun) -> Option<MetricSet> {
        let curve = run.run.coverage_curve.as_ref();
        match (self, curve) {
            (Region::Matched, Some(c)) => c.at(matched_coverage(f, run.seed)?),
            // A guidance-none run recorded without a curve (an older store): no matched value,
            // rather than its plain one under the matched label.
            (Region::Matched, None) if run.run.guidance == guide::none::ID => None,
            _ => Some(self.of(run.run.metrics.as_ref()?).clone()),
        }
    }
}

/// The coverage that [`Region::Matched`] reads every expansion at on frame `f` and `seed`: the
/// least own coverage among the expansions (other than `none`, which only holds the sparse
/// points) that have a coverage curve.
pub fn matched_coverage(f: &FrameResult, seed: u64) -> Option<f64> {
    f.runs
        .iter()
        .filter(|r| r.seed == seed && r.run.expansion != expand::none::ID)
        .filter_map(|r| r.run.coverage_curve.as_ref()?.own())
        .min_by(f64::total_cmp)
}

pub use crate::metrics::table::{Metric, COVERAGE};

/// The summaries' metrics of a representation (its core metrics and the coverage, from the one
/// list of `metrics::table`).
pub fn metrics_of(representation: &str) -> &'static [Metric] {
    let repr = if representation == crate::scene::Representation::Depth.as_str() {
        crate::scene::Representation::Depth
    } else {
        crate::scene::Representation::Disparity
    };
    crate::metrics::table::core(repr)
}

/// A row of a summary: a guidance × expansion, or the base estimate D (`expansion: None`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub struct Method {
    /// `None`: the base estimate.
    pub guidance: Option<GuidanceId>,
    pub expansion: Option<ExpansionId>,
}

impl Method {
    pub fn guidance_name(&self) -> &'static str {
        self.guidance.map_or("base", |g| g.as_str())
    }
    pub fn expansion_name(&self) -> &'static str {
        self.expansion.map_or("–", |e| e.as_str())
    }
    /// This method's `metric` on one frame, per seed (the base estimate's for `base`).
    pub fn per_seed(&self, f: &FrameResult, metric: &Metric, region: Region) -> Vec<(u64, f64)> {
        match self.guidance {
            None => f
                .base
                .iter()
                .filter_map(|b| Some((b.seed, (metric.get)(region.of(b.metrics.as_ref()?))?)))
                .collect(),
            Some(g) => f
                .runs
                .iter()
                .filter(|s| s.run.guidance == g && Some(s.run.expansion) == self.expansion)
                .filter_map(|s| Some((s.seed, (metric.get)(&region.metrics_of(f, s)?)?)))
                .collect(),
        }
    }

    /// This method's `metric` on one frame: the mean over its seeds.
    pub fn frame_value(&self, f: &FrameResult, metric: &Metric, region: Region) -> Option<f64> {
        let xs: Vec<f64> = self
            .per_seed(f, metric, region)
            .iter()
            .map(|p| p.1)
            .collect();
        stats::mean(&xs)
    }

    /// Registry order: the base first, then by guidance, then expansion.
    fn order(&self) -> (usize, usize) {
        let g = self.guidance.map_or(0, |g| {
            1 + guide::all()
                .iter()
                .position(|x| *x == g)
                .unwrap_or(usize::MAX - 1)
        });
        let e = self.expansion.map_or(0, |e| {
            1 + expand::all()
                .iter()
                .position(|x| *x == e)
                .unwrap_or(usize::MAX - 1)
        });
        (g, e)
    }
}

/// One method's value on each frame (the mean over the frame's seeds) and per seed.
#[derive(Clone, Debug, Default)]
pub struct Values {
    /// (frame, value), in frame order.
    pub frames: Vec<(String, f64)>,
    /// seed → the dataset mean of that seed's values.
    pub by_seed: BTreeMap<u64, f64>,
}

/// The results of one dataset, and what its summary is made of.
pub struct DatasetView<'a> {
    pub name: String,
    pub representation: String,
    pub unit: String,
    pub frames: Vec<&'a FrameResult>,
    pub methods: Vec<Method>,
}

impl<'a> DatasetView<'a> {
    /// The datasets of `results` (sorted as the outputs list them), in order.
    pub fn split(results: &'a [FrameResult]) -> Vec<DatasetView<'a>> {
        let mut out: Vec<DatasetView<'a>> = Vec::new();
        for r in results {
            let i = match out.iter().position(|d| d.name == r.dataset) {
                Some(i) => i,
                None => {
                    out.push(DatasetView {
                        name: r.dataset.clone(),
                        representation: String::new(),
                        unit: String::new(),
                        frames: Vec::new(),
                        methods: Vec::new(),
                    });
                    out.len() - 1
                }
            };
            let d = &mut out[i];
            if d.representation.is_empty() {
                if let (Some(rep), Some(unit)) = (&r.representation, &r.unit) {
                    d.representation = rep.clone();
                    d.unit = unit.clone();
                }
            }
            d.frames.push(r);
            if !r.base.is_empty() {
                let m = Method {
                    guidance: None,
                    expansion: None,
                };
                if !d.methods.contains(&m) {
                    d.methods.push(m);
                }
            }
            for s in &r.runs {
                let m = Method {
                    guidance: Some(s.run.guidance),
                    expansion: Some(s.run.expansion),
                };
                if !d.methods.contains(&m) {
                    d.methods.push(m);
                }
            }
        }
        for d in &mut out {
            d.methods.sort_by_key(|m| m.order());
        }
        out
    }

    pub fn metrics(&self) -> &'static [Metric] {
        metrics_of(&self.representation)
    }

    /// A method's values of a metric over the frames that have it.
    pub fn values(&self, m: &Method, metric: &Metric, region: Region) -> Values {
        let mut v = Values::default();
        let mut seeds: BTreeMap<u64, Vec<f64>> = BTreeMap::new();
        for f in &self.frames {
            let per_seed = m.per_seed(f, metric, region);
            if per_seed.is_empty() {
                continue;
            }
            for (seed, x) in &per_seed {
                seeds.entry(*seed).or_default().push(*x);
            }
            let mean = per_seed.iter().map(|p| p.1).sum::<f64>() / per_seed.len() as f64;
            v.frames.push((f.frame.clone(), mean));
        }
        v.by_seed = seeds
            .into_iter()
            .filter_map(|(s, xs)| Some((s, stats::mean(&xs)?)))
            .collect();
        v
    }

    pub fn failed(&self) -> Vec<&FrameResult> {
        self.frames
            .iter()
            .copied()
            .filter(|f| f.error.is_some())
            .collect()
    }
}

/// One summary line: a method's metric over a dataset.
#[derive(Clone, Debug, PartialEq)]
pub struct SummaryRow {
    pub dataset: String,
    pub method: Method,
    pub metric: Metric,
    pub frames: usize,
    pub seeds: usize,
    pub mean: Option<f64>,
    pub median: Option<f64>,
    pub ci: Option<(f64, f64)>,
    /// The smallest and largest dataset mean over single seeds.
    pub seed_range: Option<(f64, f64)>,
}

impl PartialEq for Metric {
    fn eq(&self, other: &Metric) -> bool {
        self.key == other.key
    }
}

/// Every method × metric of every dataset.
pub fn summary_rows(views: &[DatasetView], region: Region) -> Vec<SummaryRow> {
    let mut rows = Vec::new();
    for d in views {
        for m in &d.methods {
            for metric in d.metrics() {
                let v = d.values(m, metric, region);
                let xs: Vec<f64> = v.frames.iter().map(|f| f.1).collect();
                let seed_means: Vec<f64> = v.by_seed.values().copied().collect();
                rows.push(SummaryRow {
                    dataset: d.name.clone(),
                    method: *m,
                    metric: *metric,
                    frames: xs.len(),
                    seeds: v.by_seed.len(),
                    mean: stats::mean(&xs),
                    median: stats::median(&xs),
                    ci: stats::bootstrap_ci(&xs),
                    seed_range: (!seed_means.is_empty()).then(|| {
                        let lo = seed_means.iter().copied().fold(f64::INFINITY, f64::min);
                        let hi = seed_means.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                        (lo, hi)
                    }),
                });
            }
        }
    }
    rows
}

/// One paired comparison: expansions `a` and `b` under one guidance, on the frames both have.
#[derive(Clone, Debug, PartialEq)]
pub struct PairedRow {
    pub dataset: String,
    pub guidance: GuidanceId,
    pub a: ExpansionId,
    pub b: ExpansionId,
    pub metric: Metric,
    pub result: stats::Paired,
}

impl PairedRow {
    pub fn verdict(&self) -> String {
        // Resolved needs both: the paired interval away from 0 and a sign test that few
        // frames cannot pass by chance.
        let p = self.result.sign_p;
        let winner = |w: ExpansionId| {
            if p < 0.05 {
                format!("{w} better")
            } else {
                format!("{w} ahead, too few frames (sign test p = {p:.3})")
            }
        };
        match self.result.verdict(self.metric.lower_is_better) {
            Some(true) => winner(self.a),
            Some(false) => winner(self.b),
            None if self.result.ci.is_none() => "one frame: no interval".into(),
            None => "not resolved".into(),
        }
    }
}

/// Every pair of expansions under each guidance, per dataset and metric.
pub fn paired_rows(views: &[DatasetView], region: Region) -> Vec<PairedRow> {
    let mut rows = Vec::new();
    for d in views {
        let guided: Vec<&Method> = d.methods.iter().filter(|m| m.guidance.is_some()).collect();
        for (i, ma) in guided.iter().enumerate() {
            for mb in &guided[i + 1..] {
                let (Some(g), Some(a), Some(b)) = (ma.guidance, ma.expansion, mb.expansion) else {
                    continue;
                };
                if mb.guidance != Some(g) {
                    continue;
                }
                for metric in d.metrics() {
                    let va = d.values(ma, metric, region);
                    let vb: BTreeMap<String, f64> =
                        d.values(mb, metric, region).frames.into_iter().collect();
                    let pairs: Vec<(f64, f64)> = va
                        .frames
                        .iter()
                        .filter_map(|(f, x)| Some((*x, *vb.get(f)?)))
                        .collect();
                    if let Some(result) = stats::paired(&pairs, metric.lower_is_better) {
                        rows.push(PairedRow {
                            dataset: d.name.clone(),
                            guidance: g,
                            a,
                            b,
                            metric: *metric,
                            result,
                        });
                    }
                }
            }
        }
    }
    rows
}

fn interval(mean: Option<f64>, ci: Option<(f64, f64)>, digits: usize) -> String {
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
