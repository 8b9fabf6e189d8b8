//! The contribution inspector's core: which points' patches cover one pixel, each one's C_k at
//! that pixel and its weight share in Eq. 1, and the Eq. 1 / Eq. 2 result rebuilt from them.
//!
//! A patch method writes each point's patch once, generic over [`PatchSink`]; a run feeds it
//! the [`super::aggregate::Accumulator`], the inspector a [`Recorder`] for each point near the
//! pixel. The explanation therefore replays the run's own arithmetic instead of a second
//! description of the method, and its G_exp and C equal the run's (tested per method).

use serde::{Deserialize, Serialize};

use super::aggregate::PatchSink;
use crate::scene::Representation;
use crate::signal::{SparsePoint, SparseSignal};

/// How the pixel's value came about.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Rule {
    /// Eq. 1 over the patches that cover the pixel, C by Eq. 2.
    Eq1,
    /// `nearest`: the value of the nearest point, C by its distance.
    Nearest,
    /// A sparse point lies on the pixel: G_exp = its value, C = 1 (no patch counts).
    Source,
    /// Nothing covers the pixel.
    Empty,
    /// Eq. 1 over the covering patches gave a C (Eq. 2) below the method's floor
    /// (`--s3-min-c`): the pixel is left unexpanded.
    BelowFloor,
    /// The method's own stages made the value (IP-Basic's morphology, a solver): G_exp and C
    /// are the run's; `stage` says which stage, `sources` the points that carried the value.
    Filled,
}

/// One point whose patch covers the pixel.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Source {
    /// The point's index in the signal.
    pub index: usize,
    pub x: u32,
    pub y: u32,
    /// d_k, the point's value.
    pub value: f32,
    /// C_k at the pixel.
    pub confidence: f32,
    /// C_k / Σ C_j: its weight in Eq. 1 (1 for `nearest`).
    pub share: f64,
    /// On the pixel's surface by the GT: |GT(p) − d_k| ≤ 1 px (depth: ≤ 5 % of GT(p));
    /// `None` without GT at the pixel.
    pub same_surface: Option<bool>,
}

/// A source's whole confidence patch C_k, on the (2·reach+1)² window centred on the point
/// (row-major; 0 where the patch does not reach or outside the image).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct SourcePatch {
    pub index: usize,
    pub reach: usize,
    pub values: Vec<f32>,
}

impl SourcePatch {
    pub fn side(&self) -> usize {
        2 * self.reach + 1
    }
}

/// Everything that made G_exp and C at one pixel.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Explanation {
    pub expansion: String,
    pub x: usize,
    pub y: usize,
    pub rule: Rule,
    /// Points whose patch covers the pixel, largest share first.
    pub sources: Vec<Source>,
    /// Σ C_k·d_k and Σ C_k of Eq. 1 (f64 sums of the f32 values).
    pub weighted_sum: f64,
    pub weight_sum: f64,
    /// G_exp at the pixel (`None`: nothing expanded there).
    pub value: Option<f32>,
    /// C at the pixel (Eq. 2, 1 at a source pixel).
    pub confidence: f32,
    /// The sparse point on the pixel, if any (it overrides Eq. 1).
    pub at_source: Option<usize>,
    /// GT at the pixel and G_exp − GT, when the scene has GT there.
    pub gt: Option<f32>,
    pub error: Option<f32>,
    /// Each source's C_k patch (same order as `sources`).
    pub patches: Vec<SourcePatch>,
    /// The method's stage that made the value ([`Rule::Filled`]), in words.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stage: Option<String>,
}

impl Explanation {
    /// Marks the pixel filled by a method's own rule with value `v` at confidence `c` (the
    /// single-weight sums Eq. 1 would give it).
    pub fn filled(&mut self, v: f32, c: f32) {
        self.rule = Rule::Filled;
        self.value = Some(v);
        self.confidence = c;
        self.weighted_sum = c as f64 * v as f64;
        self.weight_sum = c as f64;
    }

    /// Sources that the GT puts on another surface than the pixel.
    pub fn across_edge(&self) -> impl Iterator<Item = &Source> {
        self.sources
            .iter()
            .filter(|s| s.same_surface == Some(false))
    }

    /// Adds the GT at the pixel: the error and each source's surface test.
    pub fn with_gt(mut self, gt: Option<f32>, repr: Representation) -> Self {
        let gt = gt.filter(|g| g.is_finite());
        self.gt = gt;
        self.error = match (self.value, gt) {
            (Some(v), Some(g)) => Some(v - g),
            _ => None,
        };
        for s in &mut self.sources {
            s.same_surface = gt.map(|g| same_surface(g, s.value, repr));
        }
        self
    }
}

/// The inspector's surface rule: |GT(p) − d| within 1 px, or 5 % of GT(p) for depth.
pub fn same_surface(gt: f32, d: f32, repr: Representation) -> bool {
    match repr {
        Representation::Disparity => (gt - d).abs() <= 1.0,
        Representation::Depth => (gt - d).abs() <= 0.05 * gt.abs(),
    }
}

/// Records one point's patch: its C at the target pixel and its whole window.
pub struct Recorder {
    width: usize,
    height: usize,
    target: usize,
    cx: usize,
    cy: usize,
    reach: usize,
    at_target_sum: f32,
    at_target_max: f32,
    patch: Vec<f32>,
}

impl Recorder {
    fn new(width: usize, height: usize, target: usize, p: &SparsePoint, reach: usize) -> Self {
        let side = 2 * reach + 1;
        Recorder {
            width,
            height,
            target,
            cx: p.x as usize,
            cy: p.y as usize,
            reach,
            at_target_sum: 0.0,
            at_target_max: 0.0,
            patch: vec![0.0; side * side],
        }
    }
}

impl PatchSink for Recorder {
    fn width(&self) -> usize {
        self.width
    }
    fn height(&self) -> usize {
        self.height
    }
    fn add(&mut self, i: usize, _value: f32, conf: f32) {
        // The accumulator's rule: only positive confidences count.
        if conf <= 0.0 {
            return;
        }
        if i == self.target {
            self.at_target_sum += conf;
            self.at_target_max = self.at_target_max.max(conf);
        }
        let (x, y) = (i % self.width, i / self.width);
        let dx = (x + self.reach).checked_sub(self.cx);
        let dy = (y + self.reach).checked_sub(self.cy);
        let side = 2 * self.reach + 1;
        if let (Some(dx), Some(dy)) = (dx, dy) {
            if dx < side && dy < side {
                self.patch[dy * side + dx] += conf;
            }
        }
    }
}

/// The sparse point that a run's finish puts on pixel (x, y): the last one there.
fn source_at(signal: &SparseSignal, x: usize, y: usize) -> Option<usize> {
    signal
        .points
        .iter()
        .rposition(|p| p.x as usize == x && p.y as usize == y)
}

/// Explains pixel (x, y) of a patch method: `candidates` are the indices of the points the run
/// expanded (all, or S³'s sample), `reach` bounds how far a patch extends from its point
/// (Chebyshev, px), and `patch(index, point, sink)` writes a point's patch as the run does.
pub fn explain_patches<F>(
    expansion: &str,
    signal: &SparseSignal,
    candidates: impl IntoIterator<Item = usize>,
    (x, y): (usize, usize),
    reach: usize,
    patch: F,
) -> Explanation
where
    F: Fn(usize, &SparsePoint, &mut Recorder),
{
    let (w, h) = (signal.width, signal.height);
    let target = y * w + x;
    let mut found: Vec<(Source, SourcePatch, f32)> = Vec::new();
    for k in candidates {
        let Some(p) = signal.points.get(k) else {
            continue;
        };
        if (p.x as usize).abs_diff(x) > reach || (p.y as usize).abs_diff(y) > reach {
            continue;
        }
        let mut rec = Recorder::new(w, h, target, p, reach);
        patch(k, p, &mut rec);
        if rec.at_target_sum > 0.0 {
            found.push((
                Source {
                    index: k,
                    x: p.x,
                    y: p.y,
                    value: p.value,
                    confidence: rec.at_target_sum,
                    share: 0.0,
                    same_surface: None,
                },
                SourcePatch {
                    index: k,
                    reach,
                    values: rec.patch,
                },
                rec.at_target_max,
            ));
        }
    }
    let weight_sum: f64 = found.iter().map(|f| f.0.confidence as f64).sum();
    let weighted_sum: f64 = found
        .iter()
        .map(|f| f.0.confidence as f64 * f.0.value as f64)
        .sum();
    let cmax = found.iter().map(|f| f.2).fold(0.0f32, f32::max);
    for f in &mut found {
        f.0.share = f.0.confidence as f64 / weight_sum;
    }
    found.sort_by(|a, b| {
        b.0.share
            .total_cmp(&a.0.share)
            .then(a.0.index.cmp(&b.0.index))
    });
    let at_source = source_at(signal, x, y);
    let (rule, value, confidence) = match at_source {
        Some(k) => (Rule::Source, Some(signal.points[k].value), 1.0),
        None if weight_sum > 0.0 => (
            Rule::Eq1,
            Some((weighted_sum / weight_sum) as f32),
            cmax.min(1.0),
        ),
        None => (Rule::Empty, None, 0.0),
    };
    let (sources, patches) = found.into_iter().map(|f| (f.0, f.1)).unzip();
    Explanation {
        expansion: expansion.to_string(),
        x,
        y,
        rule,
        sources,
        weighted_sum,
        weight_sum,
        value,
        confidence,
        at_source,
        gt: None,
        error: None,
        patches,
        stage: None,
    }
}

/// The explanation of a method that has no inspector of its own: its run's G_exp and C at the
/// pixel, no sources (a sparse point on the pixel is named).
pub fn explain_output(
    expansion: &str,
    signal: &SparseSignal,
    run: &super::Expansion,
    (x, y): (usize, usize),
) -> Explanation {
    let mut e = explain_single(expansion, signal, (x, y), None);
    let i = y * run.value.width + x;
    let (v, c) = (run.value.data[i], run.confidence.data[i]);
    if !v.is_nan() {
        e.filled(v, c);
        e.stage = Some("the method's output (it has no inspector of its own)".into());
    } else {
        e.confidence = c;
    }
    e
}

/// The explanation of a method whose pixel takes one point's value (`nearest`), or nothing.
pub fn explain_single(
    expansion: &str,
    signal: &SparseSignal,
    (x, y): (usize, usize),
    chosen: Option<(usize, f32)>,
) -> Explanation {
    let at_source = source_at(signal, x, y);
    let mut e = explain_patches(
        expansion,
        signal,
        std::iter::empty(),
        (x, y),
        0,
        |_, _, _| {},
    );
    e.at_source = at_source;
    if let Some((k, c)) = chosen {
        let p = signal.points[k];
        e.rule = Rule::Nearest;
        e.sources.push(Source {
            index: k,
            x: p.x,
            y: p.y,
            value: p.value,
            confidence: c,
            share: 1.0,
            same_surface: None,
        });
        e.weighted_sum = c as f64 * p.value as f64;
        e.weight_sum = c as f64;
        e.value = Some(p.value);
        e.confidence = c;
    }
    e
}

#[cfg(test)]
mod tests {
    use super::*;

    fn signal() -> SparseSignal {
        let pt = |x, y, value| SparsePoint { x, y, value };
        SparseSignal {
            width: 10,
            height: 5,
            points: vec![pt(1, 2, 10.0), pt(5, 2, 30.0), pt(9, 0, 99.0)],
            source: "t".into(),
        }
    }

    /// A patch rule for the tests: C = 1 / (1 + |dx|) along the point's row, within 4 px.
    fn row_patch(_: usize, p: &SparsePoint, s: &mut Recorder) {
        let w = s.width();
        for x in p.x.saturating_sub(4)..=(p.x + 4).min(w as u32 - 1) {
            let c = 1.0 / (1.0 + (x as f32 - p.x as f32).abs());
            s.add(p.y as usize * w + x as usize, p.value, c);
        }
    }

    #[test]
    fn shares_sum_to_one_and_rebuild_eq1() {
        let s = signal();
        let e = explain_patches("t", &s, 0..3, (3, 2), 4, row_patch);
        assert_eq!(e.rule, Rule::Eq1);
        assert_eq!(e.sources.len(), 2, "the far point's patch does not reach");
        let total: f64 = e.sources.iter().map(|s| s.share).sum();
        assert!((total - 1.0).abs() < 1e-12);
        // Both points are 2 px away: equal weights, G_exp is the mean.
        assert_eq!(e.value, Some(20.0));
        assert!((e.confidence - 1.0 / 3.0).abs() < 1e-6);
        // The whole patch of the first source is kept, centred on its point.
        let p = &e.patches[e.sources.iter().position(|s| s.index == 0).unwrap()];
        assert_eq!(p.side(), 9);
        assert_eq!(p.values[4 * 9 + 4], 1.0);
        assert_eq!(p.values[3 * 9 + 4], 0.0, "nothing off the row");
    }

    #[test]
    fn a_source_pixel_overrides_eq1_and_gt_marks_the_far_surface() {
        let s = signal();
        let e = explain_patches("t", &s, 0..3, (5, 2), 4, row_patch)
            .with_gt(Some(30.5), Representation::Disparity);
        assert_eq!(e.rule, Rule::Source);
        assert_eq!(
            (e.value, e.confidence, e.at_source),
            (Some(30.0), 1.0, Some(1))
        );
        assert_eq!(e.error, Some(-0.5));
        let far: Vec<usize> = e.across_edge().map(|s| s.index).collect();
        assert_eq!(far, vec![0], "10 is not on the 30.5 surface, 30 is");
        let empty = explain_patches("t", &s, 0..3, (3, 4), 4, row_patch);
        assert_eq!((empty.rule, empty.value), (Rule::Empty, None));
    }

    /// The inspector reproduces every registered method's G_exp and C at random pixels, and
    /// its shares sum to 1 (a synthetic scene: colour blocks, a random 8 % signal).
    #[test]
    fn the_inspector_reproduces_every_method_at_random_pixels() {
        use proptest::prelude::*;
        use rand::{Rng, SeedableRng};
        let (w, h) = (96usize, 72usize);
        let image = image::RgbImage::from_fn(w as u32, h as u32, |x, y| {
            let b = ((x / 24) * 3 + y / 18) as u8;
            image::Rgb([
                b.wrapping_mul(53),
                b.wrapping_mul(97),
                255 - b.wrapping_mul(29),
            ])
        });
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut points = Vec::new();
        for i in 0..w * h {
            if rng.random_bool(0.08) {
                let jitter: f32 = rng.random_range(0.0..2.0);
                points.push(SparsePoint {
                    x: (i % w) as u32,
                    y: (i / w) as u32,
                    value: 5.0 + ((i % w) / 24 * 10) as f32 + jitter,
                });
            }
        }
        let signal = SparseSignal {
            width: w,
            height: h,
            points,
            source: "test".into(),
        };
        let config = super::super::ExpandConfig::default();
        for &id in super::super::all() {
            let ex = super::super::make_expander(id, &config).unwrap();
            let run = ex.expand(&image, &signal).unwrap();
            let mut runner = proptest::test_runner::TestRunner::new(ProptestConfig {
                cases: 64,
                failure_persistence: None,
                ..ProptestConfig::default()
            });
            runner
                .run(&(0..w, 0..h), |(x, y)| {
                    let e = ex.explain(&image, &signal, x, y).unwrap();
                    let (v, c) = (run.value.get(x, y), run.confidence.get(x, y));
                    prop_assert_eq!(e.confidence, c, "{} C at ({}, {})", id, x, y);
                    match e.value {
                        None => prop_assert!(v.is_nan(), "{} at ({}, {}): run has {}", id, x, y, v),
                        Some(g) => prop_assert!(
                            (g - v).abs() <= 1e-4 * v.abs().max(1.0),
                            "{} G_exp at ({}, {}): {} vs the run's {}",
                            id,
                            x,
                            y,
                            g,
                            v
                        ),
                    }
                    if !e.sources.is_empty() {
                        let total: f64 = e.sources.iter().map(|s| s.share).sum();
                        prop_assert!((total - 1.0).abs() < 1e-9, "{} shares sum to {}", id, total);
                    }
                    Ok(())
                })
                .unwrap_or_else(|err| panic!("{id}: {err}"));
        }
    }

    #[test]
    fn the_surface_rule_is_relative_for_depth() {
        assert!(same_surface(10.0, 10.4, Representation::Depth));
        assert!(!same_surface(10.0, 10.6, Representation::Depth));
        assert!(same_surface(10.0, 11.0, Representation::Disparity));
        assert!(!same_surface(10.0, 11.1, Representation::Disparity));
    }
}
