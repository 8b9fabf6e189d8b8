//! Matched coverage: an expansion's metrics over its most confident pixels at each share of the
//! valid GT, so that expansions covering different shares compare on as many pixels each.
//!
//! Under guidance `none` each expansion is scored only where it gives a value: ad-hoc's
//! windows cover 35–99 % of the pixels, nearest and S³ nearly all of them, so their plain
//! metrics do not compare. A [`CoverageCurve`] orders the covered valid-GT pixels by priority
//! — the sparse points first, then C descending, ties in a fixed pseudo-random order (the
//! expectation of a random order, as the sparsification curves remove ties in proportion) —
//! and evaluates the first ones at every [`STEP`] of coverage up to the expansion's own, which
//! ends the curve.
//! `eval --region matched` reads each curve at the coverage of the expansion that covers
//! least on that frame and seed ([`CoverageCurve::at`]).

use rayon::slice::ParallelSliceMut;
use serde::{Deserialize, Serialize};

use super::{MetricSet, Sums, Terms};
use crate::scene::{Calib, Representation};
use crate::Map;

/// The curve's spacing, as a share of the valid-GT pixels.
pub const STEP: f64 = 0.02;

/// The metrics of the most confident pixels at a series of coverages.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct CoverageCurve {
    /// Coverage of each point (share of the region's valid-GT pixels), ascending: every
    /// [`STEP`] below the expansion's own coverage, then its own.
    pub coverage: Vec<f64>,
    /// The metrics of the first pixels in priority order at each.
    pub metrics: Vec<MetricSet>,
}

/// A fixed pseudo-random order of pixel `i` inside a tie (SplitMix64's finaliser).
fn scramble(i: usize) -> u64 {
    let mut z = (i as u64).wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The curve of `value` (G_exp, NaN where the expansion gives none) with its `confidence`
/// against `gt` over the pixels of `region`; `source` marks the sparse points, which come
/// first. `None` where the region has no valid GT.
pub fn curve(
    value: &Map,
    confidence: &Map,
    source: &[bool],
    gt: &Map,
    region: &[bool],
    repr: Representation,
    calib: Option<&Calib>,
) -> Option<CoverageCurve> {
    let valid = |i: usize| region[i] && !gt.data[i].is_nan();
    let n = (0..gt.len()).filter(|&i| valid(i)).count();
    if n == 0 {
        return None;
    }
    // One sort key per covered pixel (12 bytes with its index): sparse points first, then C
    // descending (NaN C last), then the scramble.
    let key = |i: usize| {
        let c = confidence.data[i];
        // C's bits in an order that sorts descending: positive floats compare as their bits.
        let c_desc = if c.is_nan() {
            u32::MAX
        } else {
            let b = c.to_bits();
            let ascending = if b >> 31 == 1 { !b } else { b | 1 << 31 };
            !ascending
        };
        ((!source[i]) as u64) << 63 | (c_desc as u64) << 31 | scramble(i) >> 33
    };
    let mut covered: Vec<(u64, u32)> = (0..gt.len())
        .filter(|&i| valid(i) && !value.data[i].is_nan())
        .map(|i| (key(i), i as u32))
        .collect();
    covered.par_sort_unstable();
    let pair = |&(_, i): &(u64, u32)| (value.data[i as usize] as f64, gt.data[i as usize] as f64);
    // One pass in priority order, the metrics read at every STEP of coverage and at the end.
    // The depth clamp's bounds are those of all the covered pixels (the plain metrics' at
    // the last point).
    let terms = Terms::new(covered.iter().map(|c| pair(c).1), repr, calib);
    let mut sums = Sums::default();
    let mut metrics = Vec::new();
    let mut next = 1usize;
    for (done, c) in covered.iter().enumerate() {
        let (p, g) = pair(c);
        terms.add(&mut sums, p, g);
        let at = done + 1;
        if at < covered.len() && at as f64 >= (next as f64 * STEP * n as f64).round() {
            metrics.push(terms.finish(&sums, n));
            while (next as f64 * STEP * n as f64).round() <= at as f64 {
                next += 1;
            }
        }
    }
    metrics.push(terms.finish(&sums, n));
    Some(CoverageCurve {
        coverage: metrics.iter().map(|m| m.coverage).collect(),
        metrics,
    })
}

impl CoverageCurve {
    /// The expansion's own coverage (the curve's last point).
    pub fn own(&self) -> Option<f64> {
        self.coverage.last().copied()
    }

    /// The metrics at coverage `q`: the point's where one is at `q`, else linear between the
    /// two points around it (each metric both have); `None` above the expansion's own coverage
    /// or below the first point.
    pub fn at(&self, q: f64) -> Option<MetricSet> {
        const EPS: f64 = 1e-12;
        let hi = self.coverage.iter().position(|&c| c >= q - EPS)?;
        let b = self.metrics.get(hi)?;
        if (self.coverage[hi] - q).abs() <= EPS {
            return Some(b.clone());
        }
        let lo = hi.checked_sub(1)?;
        let a = self.metrics.get(lo)?;
        let t = (q - self.coverage[lo]) / (self.coverage[hi] - self.coverage[lo]);
        let mix = |x: Option<f64>, y: Option<f64>| Some(x? + t * (y? - x?));
        Some(MetricSet {
            count: (a.count as f64 + t * (b.count as f64 - a.count as f64)).round() as usize,
            coverage: q,
            avg: mix(a.avg, b.avg),
            bad1: mix(a.bad1, b.bad1),
            bad2: mix(a.bad2, b.bad2),
            bad3: mix(a.bad3, b.bad3),
            bad4: mix(a.bad4, b.bad4),
            bad5: mix(a.bad5, b.bad5),
            d1: mix(a.d1, b.d1),
            rmse: mix(a.rmse, b.rmse),
            mae: mix(a.mae, b.mae),
            abs_rel: mix(a.abs_rel, b.abs_rel),
            sq_rel: mix(a.sq_rel, b.sq_rel),
            irmse: mix(a.irmse, b.irmse),
            imae: mix(a.imae, b.imae),
            delta1: mix(a.delta1, b.delta1),
            delta2: mix(a.delta2, b.delta2),
            delta3: mix(a.delta3, b.delta3),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The curve of a one-row disparity map over every pixel.
    fn row_curve(value: &Map, confidence: &Map, source: &[bool], gt: &Map) -> CoverageCurve {
        let region = vec![true; gt.len()];
        curve(
            value,
            confidence,
            source,
            gt,
            &region,
            Representation::Disparity,
            None,
        )
        .expect("curve")
    }

    /// Ten valid pixels on a row: a sparse point (exact), then pixels whose error falls as C
    /// rises, two left without a value. The curve keeps the point first and the most
    /// confident next; it ends at the expansion's own coverage (0.8) with its plain metrics.
    #[test]
    fn the_most_confident_pixels_come_first_and_the_curve_ends_at_the_own_coverage() {
        let gt = Map::filled(10, 1, 10.0);
        let mut value = Map::from_values(10, 1, (0..10).map(|i| 10.0 + i as f32).collect());
        value.data[0] = 10.0;
        value.data[8] = f32::NAN;
        value.data[9] = f32::NAN;
        // C falls with the error; the source point's C is low, but it comes first anyway.
        let mut c = Map::from_values(10, 1, (0..10).map(|i| 1.0 - i as f32 / 10.0).collect());
        c.data[0] = 0.0;
        let mut source = vec![false; 10];
        source[0] = true;
        let k = row_curve(&value, &c, &source, &gt);
        assert_eq!(k.own(), Some(0.8));
        let all = vec![true; 10];
        let plain = crate::metrics::evaluate(&value, &gt, &all, Representation::Disparity, None);
        assert_eq!(k.metrics.last(), Some(&plain));
        // At 0.2: the point (error 0) and pixel 1 (error 1).
        let m = k.at(0.2).expect("0.2");
        assert_eq!((m.count, m.avg), (2, Some(0.5)));
        // At 0.5: errors 0..4.
        assert_eq!(k.at(0.5).and_then(|m| m.avg), Some(2.0));
        // Halfway between two points: the mean of their values.
        let (a, b) = (k.at(0.4).and_then(|m| m.avg), k.at(0.5).and_then(|m| m.avg));
        let mid = k.at(0.45).and_then(|m| m.avg).expect("0.45");
        let want = a.zip(b).map(|(a, b)| (a + b) / 2.0).expect("0.4, 0.5");
        assert!((mid - want).abs() < 1e-9, "{mid} against {want}");
        assert!(k.at(0.9).is_none(), "above its own coverage");
        // Ordered by C, every prefix has a lower mean error than the whole.
        assert!(k.metrics.windows(2).all(|w| w[0].avg <= w[1].avg));
    }

    /// Ties in C are broken in a fixed scrambled order, not by position: with all C equal and
    /// the error rising along the row, the first half has about the mean error of the whole.
    #[test]
    fn ties_are_not_broken_by_position() {
        let n = 1000;
        let gt = Map::filled(n, 1, 0.0);
        let value = Map::from_values(n, 1, (0..n).map(|i| i as f32 / n as f32).collect());
        let k = row_curve(&value, &Map::filled(n, 1, 0.5), &vec![false; n], &gt);
        let half = k.at(0.5).and_then(|m| m.avg).expect("half");
        assert!((half - 0.5).abs() < 0.05, "{half}");
    }
}
