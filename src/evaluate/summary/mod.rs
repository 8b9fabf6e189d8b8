//! What an evaluation's outputs say: per method the mean, median and 95 % bootstrap interval
//! over frames (each frame's value the mean over its seeds), the spread between seeds, paired
//! comparisons of expansions under the same guidance, the worst frames, and the failures.
//! Every value here depends only on the frames' metrics (no timings), so a resumed, sharded
//! or merged evaluation gives the same summary as one run.

use std::collections::BTreeMap;

use crate::expand::{self, ExpansionId};
use crate::guide::{self, GuidanceId};
use crate::metrics::{MetricSet, RegionMetrics};

use super::stats;
use super::{FrameResult, SeedRun};

mod render;

pub use self::render::{
    frames_csv, frames_jsonl, paired_csv, paired_markdown, summary_csv, summary_latex,
    summary_markdown, summary_table, worst_table,
};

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
