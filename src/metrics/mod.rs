//! Paper metrics over regions of valid ground truth.
//!
//! Disparity (px): Avg (end-point error), bad-n = % of pixels with error > n (n = 1…5), KITTI D1 =
//! % with error > 3 px *and* > 5 % of the true disparity. Depth (m): RMSE, MAE, AbsRel, SqRel,
//! iRMSE (1/km), δ_k = fraction with max(z/z*, z*/z) < 1.25^k. Disparity metrics need disparity
//! (or depth plus a stereo calibration), depth metrics need depth (or disparity plus a calib);
//! what cannot be computed is `null`.

pub mod confidence;
pub mod improved;
pub mod regions;

use serde::{Deserialize, Serialize};

use crate::scene::{Calib, Representation};
use crate::Map;

pub use confidence::ConfidenceAnalysis;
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
    let mut m = MetricSet {
        count: pairs.len(),
        coverage: pairs.len() as f64 / region.max(1) as f64,
        ..Default::default()
    };
    if pairs.is_empty() {
        return m;
    }
    // Disparity metrics.
    // Disparity metrics need disparity, or depth and a stereo calibration. A single estimate
    // that has no disparity (depth ≤ 0) is left out rather than voiding the metrics.
    let stereo = calib.is_some_and(|c| c.has_stereo());
    let disp: Option<Vec<(f64, f64)>> = (repr == Representation::Disparity || stereo).then(|| {
        pairs
            .iter()
            .filter_map(|&(p, g)| {
                Some((to_disparity(p, repr, calib)?, to_disparity(g, repr, calib)?))
            })
            .collect()
    });
    if let Some(d) = disp.filter(|d| !d.is_empty()) {
        let n = d.len() as f64;
        let err: Vec<f64> = d.iter().map(|(p, g)| (p - g).abs()).collect();
        let pct = |t: f64| Some(100.0 * err.iter().filter(|&&e| e > t).count() as f64 / n);
        m.avg = Some(err.iter().sum::<f64>() / n);
        m.bad1 = pct(1.0);
        m.bad2 = pct(2.0);
        m.bad3 = pct(3.0);
        m.bad4 = pct(4.0);
        m.bad5 = pct(5.0);
        m.d1 = Some(
            100.0
                * d.iter()
                    .filter(|(p, g)| (p - g).abs() > 3.0 && (p - g).abs() > 0.05 * g.abs())
                    .count() as f64
                / n,
        );
    }
    // Depth metrics (predicted depth clamped to [½·min, 2·max] of the evaluated GT depth, so a
    // disparity at or below -doffs does not make an infinite depth).
    let gt_depth: Option<Vec<f64>> = (repr == Representation::Depth || stereo)
        .then(|| {
            pairs
                .iter()
                .map(|&(_, g)| to_depth(g, repr, calib))
                .collect::<Option<Vec<f64>>>()
        })
        .flatten();
    if let Some(gz) = gt_depth {
        let lo = gz.iter().copied().fold(f64::INFINITY, f64::min) * 0.5;
        let hi = gz.iter().copied().fold(0.0, f64::max) * 2.0;
        let pz: Vec<f64> = pairs
            .iter()
            .map(|&(p, _)| match repr {
                Representation::Depth => p.clamp(lo, hi),
                Representation::Disparity => to_depth(p, repr, calib).unwrap_or(hi).clamp(lo, hi),
            })
            .collect();
        let n = gz.len() as f64;
        let mean = |f: &dyn Fn(f64, f64) -> f64| {
            pz.iter().zip(&gz).map(|(&p, &g)| f(p, g)).sum::<f64>() / n
        };
        m.rmse = Some(mean(&|p, g| (p - g).powi(2)).sqrt());
        m.mae = Some(mean(&|p, g| (p - g).abs()));
        m.abs_rel = Some(mean(&|p, g| (p - g).abs() / g));
        m.sq_rel = Some(mean(&|p, g| (p - g).powi(2) / g));
        m.irmse = Some(mean(&|p, g| (1000.0 / p - 1000.0 / g).powi(2)).sqrt());
        let delta = |k: i32| {
            Some(mean(&|p, g| {
                ((p / g).max(g / p) < 1.25f64.powi(k)) as u8 as f64
            }))
        };
        m.delta1 = delta(1);
        m.delta2 = delta(2);
        m.delta3 = delta(3);
    }
    m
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
