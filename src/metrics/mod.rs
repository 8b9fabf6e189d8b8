//! Paper metrics over regions of valid ground truth.
//!
//! Disparity (px): Avg (end-point error), bad-n = % of pixels with error > n (n = 1…5), KITTI D1 =
//! % with error > 3 px *and* > 5 % of the true disparity. Depth (m): RMSE, MAE, AbsRel, SqRel,
//! iRMSE and iMAE (1/km), δ_k = fraction with max(z/z*, z*/z) < 1.25^k. Disparity metrics need disparity
//! (or depth plus a stereo calibration), depth metrics need depth (or disparity plus a calib);
//! what cannot be computed is `null`.

pub mod confidence;
pub mod coverage;
pub mod improved;
pub mod regions;
pub mod table;

use serde::{Deserialize, Serialize};

use crate::scene::{Calib, Representation};
use crate::Map;

pub use confidence::ConfidenceAnalysis;
pub use coverage::CoverageCurve;
pub use improved::improved_percent;
pub use regions::{RegionParams, Regions};

/// The metrics of one region.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct MetricSet {
    /// Pixels evaluated (valid GT and a valid estimate, inside the region).
    pub count: usize,
    /// `count` / valid-GT pixels of the region.
    pub coverage: f64,
    pub avg: Option<f64>,
    pub bad1: Option<f64>,
    pub bad2: Option<f64>,
    pub bad3: Option<f64>,
    pub bad4: Option<f64>,
    pub bad5: Option<f64>,
    pub d1: Option<f64>,
    pub rmse: Option<f64>,
    pub mae: Option<f64>,
    pub abs_rel: Option<f64>,
    pub sq_rel: Option<f64>,
    pub irmse: Option<f64>,
    /// Mean |1/z − 1/z*| (1/km).
    #[serde(default)]
    pub imae: Option<f64>,
    pub delta1: Option<f64>,
    pub delta2: Option<f64>,
    pub delta3: Option<f64>,
}

/// Metrics per region.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct RegionMetrics {
    pub all: MetricSet,
    pub edges: MetricSet,
    pub noguide: MetricSet,
}

/// Disparity of a value in `repr` (None when it cannot be converted).
fn to_disparity(v: f64, repr: Representation, calib: Option<&Calib>) -> Option<f64> {
    match repr {
        Representation::Disparity => Some(v),
        Representation::Depth => calib.filter(|c| c.has_stereo())?.disparity_from_depth(v),
    }
}

fn to_depth(v: f64, repr: Representation, calib: Option<&Calib>) -> Option<f64> {
    match repr {
        Representation::Depth => Some(v),
        Representation::Disparity => calib.filter(|c| c.has_stereo())?.depth_from_disparity(v),
    }
}

/// Evaluates `pred` against `gt` over the pixels where `mask` is true.
pub fn evaluate(
    pred: &Map,
    gt: &Map,
    mask: &[bool],
    repr: Representation,
    calib: Option<&Calib>,
) -> MetricSet {
    let mut region = 0usize;
    let mut pairs: Vec<(f64, f64)> = Vec::new();
    for i in 0..gt.len() {
        if !mask[i] || gt.data[i].is_nan() {
            continue;
        }
        region += 1;
        if !pred.data[i].is_nan() {
            pairs.push((pred.data[i] as f64, gt.data[i] as f64));
        }
    }
    evaluate_pairs(&pairs, region, repr, calib)
}

/// The metrics of `(prediction, GT)` pairs out of a region of `region` valid-GT pixels.
pub fn evaluate_pairs(
    pairs: &[(f64, f64)],
    region: usize,
    repr: Representation,
    calib: Option<&Calib>,
) -> MetricSet {
    let terms = Terms::new(pairs.iter().map(|p| p.1), repr, calib);
    let mut sums = Sums::default();
    for &(p, g) in pairs {
        terms.add(&mut sums, p, g);
    }
    terms.finish(&sums, region)
}

/// How each pair adds to the metrics: which kinds apply, and the depth clamp.
pub(crate) struct Terms<'a> {
    repr: Representation,
    calib: Option<&'a Calib>,
    /// Disparity metrics need disparity, or depth and a stereo calibration.
    disparity: bool,
    /// Depth metrics need depth, or disparity and a stereo calibration.
    depth: bool,
    /// Predicted depth is clamped to [½·min, 2·max] of the GT depth of `pairs`, so that a
    /// disparity at or below -doffs does not make an infinite depth.
    lo: f64,
    hi: f64,
}

/// Running sums of every metric's per-pixel terms (so a metric set can be read after any
/// prefix of an order of the pixels, [`coverage`]).
#[derive(Clone, Debug, Default)]
pub(crate) struct Sums {
    count: usize,
    /// Pairs with a disparity, their summed error, and the counts over 1…5 px and KITTI's D1.
    disparity: usize,
    error: f64,
    bad: [usize; 5],
    d1: usize,
    /// Pairs whose GT has no depth (the depth metrics are then `null`).
    no_depth: usize,
    sq: f64,
    abs: f64,
    rel: f64,
    sq_rel: f64,
    inv_sq: f64,
    inv_abs: f64,
    delta: [usize; 3],
}

impl<'a> Terms<'a> {
    /// The terms for pairs whose GT values are `gt`.
    pub(crate) fn new(
        gt: impl Iterator<Item = f64>,
        repr: Representation,
        calib: Option<&'a Calib>,
    ) -> Self {
        let stereo = calib.is_some_and(|c| c.has_stereo());
        let depth = repr == Representation::Depth || stereo;
        let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
        if depth {
            for z in gt.filter_map(|g| to_depth(g, repr, calib)) {
                lo = lo.min(z);
                hi = hi.max(z);
            }
        }
        Terms {
            repr,
            calib,
            disparity: repr == Representation::Disparity || stereo,
            depth,
            lo: lo * 0.5,
            hi: hi * 2.0,
        }
    }

    /// Adds one pair's terms. A single estimate that has no disparity (depth ≤ 0) is left out
    /// of the disparity metrics rather than voiding them.
    pub(crate) fn add(&self, s: &mut Sums, p: f64, g: f64) {
        let (repr, calib) = (self.repr, self.calib);
        s.count += 1;
        if self.disparity {
            if let (Some(pd), Some(gd)) =
                (to_disparity(p, repr, calib), to_disparity(g, repr, calib))
            {
                let e = (pd - gd).abs();
                s.disparity += 1;
                s.error += e;
                for (t, b) in s.bad.iter_mut().enumerate() {
                    *b += (e > (t + 1) as f64) as usize;
                }
                s.d1 += (e > 3.0 && e > 0.05 * gd.abs()) as usize;
            }
        }
        if self.depth {
            let Some(gz) = to_depth(g, repr, calib) else {
                s.no_depth += 1;
                return;
            };
            let pz = match repr {
                Representation::Depth => p.clamp(self.lo, self.hi),
                Representation::Disparity => to_depth(p, repr, calib)
                    .unwrap_or(self.hi)
                    .clamp(self.lo, self.hi),
            };
            s.sq += (pz - gz).powi(2);
            s.abs += (pz - gz).abs();
            s.rel += (pz - gz).abs() / gz;
            s.sq_rel += (pz - gz).powi(2) / gz;
            s.inv_sq += (1000.0 / pz - 1000.0 / gz).powi(2);
            s.inv_abs += (1000.0 / pz - 1000.0 / gz).abs();
            for (k, d) in s.delta.iter_mut().enumerate() {
                *d += ((pz / gz).max(gz / pz) < 1.25f64.powi(k as i32 + 1)) as usize;
            }
        }
    }

    /// The metric set of what `s` summed, out of `region` valid-GT pixels.
    pub(crate) fn finish(&self, s: &Sums, region: usize) -> MetricSet {
        let mut m = MetricSet {
            count: s.count,
            coverage: s.count as f64 / region.max(1) as f64,
            ..Default::default()
        };
        if s.count == 0 {
            return m;
        }
        if self.disparity && s.disparity > 0 {
            let n = s.disparity as f64;
            let pct = |c: usize| Some(100.0 * c as f64 / n);
            m.avg = Some(s.error / n);
            [m.bad1, m.bad2, m.bad3, m.bad4, m.bad5] = s.bad.map(pct);
            m.d1 = pct(s.d1);
        }
        if self.depth && s.no_depth == 0 {
            let n = s.count as f64;
            m.rmse = Some((s.sq / n).sqrt());
            m.mae = Some(s.abs / n);
            m.abs_rel = Some(s.rel / n);
            m.sq_rel = Some(s.sq_rel / n);
            m.irmse = Some((s.inv_sq / n).sqrt());
            m.imae = Some(s.inv_abs / n);
            [m.delta1, m.delta2, m.delta3] = s.delta.map(|d| Some(d as f64 / n));
        }
        m
    }
}

/// Evaluates every region.
pub fn evaluate_regions(
    pred: &Map,
    gt: &Map,
    regions: &Regions,
    repr: Representation,
    calib: Option<&Calib>,
) -> RegionMetrics {
    RegionMetrics {
        all: evaluate(pred, gt, &regions.all, repr, calib),
        edges: evaluate(pred, gt, &regions.edges, repr, calib),
        noguide: evaluate(pred, gt, &regions.noguide, repr, calib),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn disparity_metrics_by_hand() {
        let gt = Map::from_values(4, 1, vec![10.0, 10.0, 100.0, f32::NAN]);
        let pred = Map::from_values(4, 1, vec![10.5, 13.5, 104.0, 1.0]);
        let m = evaluate(&pred, &gt, &[true; 4], Representation::Disparity, None);
        assert_eq!(m.count, 3);
        assert!((m.avg.unwrap() - 8.0 / 3.0).abs() < 1e-9);
        assert!((m.bad3.unwrap() - 200.0 / 3.0).abs() < 1e-9);
        // 3.5 px on 10 is > 5 %; 4 px on 100 is 4 % — only one D1 outlier.
        assert!((m.d1.unwrap() - 100.0 / 3.0).abs() < 1e-9);
        assert!(m.rmse.is_none(), "no calib: no depth metrics");
    }

    #[test]
    fn depth_metrics_with_calib() {
        let calib = Calib::from_focal_baseline(100.0, 1.0, 4, 1);
        // Disparity 10 ⇔ 10 m, 20 ⇔ 5 m.
        let gt = Map::from_values(2, 1, vec![10.0, 20.0]);
        let pred = Map::from_values(2, 1, vec![10.0, 25.0]);
        let m = evaluate(
            &pred,
            &gt,
            &[true; 2],
            Representation::Disparity,
            Some(&calib),
        );
        // Depths: 10 vs 10, 4 vs 5.
        assert!((m.mae.unwrap() - 0.5).abs() < 1e-9);
        assert!((m.rmse.unwrap() - 0.5f64.sqrt()).abs() < 1e-9);
        assert!((m.abs_rel.unwrap() - 0.1).abs() < 1e-9);
        // 5/4 = 1.25 is not < 1.25: one of two pixels within δ1.
        assert_eq!(m.delta1, Some(0.5));
        assert_eq!(m.delta2, Some(1.0));
        let irmse = ((1000.0f64 / 4.0 - 200.0).powi(2) / 2.0).sqrt();
        assert!((m.irmse.unwrap() - irmse).abs() < 1e-9);
        assert!((m.imae.unwrap() - 25.0).abs() < 1e-9, "|1000/4 − 200| / 2");
    }

    /// A depth scene (GT in metres, no calibration): depth metrics, and no disparity ones.
    #[test]
    fn depth_metrics_of_a_depth_scene() {
        let gt = Map::from_values(3, 1, vec![2.0, 4.0, f32::NAN]);
        let pred = Map::from_values(3, 1, vec![2.5, 4.0, 1.0]);
        let m = evaluate(&pred, &gt, &[true; 3], Representation::Depth, None);
        assert_eq!(m.count, 2);
        assert!((m.mae.unwrap() - 0.25).abs() < 1e-9);
        assert!((m.rmse.unwrap() - 0.125f64.sqrt()).abs() < 1e-9);
        assert!((m.abs_rel.unwrap() - 0.125).abs() < 1e-9);
        // 2.5 / 2 = 1.25 is not < 1.25: one of the two pixels within δ1.
        assert_eq!(m.delta1, Some(0.5));
        assert!(
            m.avg.is_none() && m.bad3.is_none(),
            "no disparity without a calibration"
        );
    }

    #[test]
    fn coverage_counts_missing_predictions() {
        let gt = Map::from_values(2, 1, vec![1.0, 2.0]);
        let pred = Map::from_values(2, 1, vec![1.0, f32::NAN]);
        let m = evaluate(&pred, &gt, &[true; 2], Representation::Disparity, None);
        assert_eq!(m.count, 1);
        assert_eq!(m.coverage, 0.5);
    }
}
