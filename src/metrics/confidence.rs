//! How good a confidence C is, per run: sparsification curves and AUSE (Ilg et al., ECCV 2018),
//! a reliability diagram with its expected calibration error, and error and C against the
//! signed distance to the nearest GT depth discontinuity (the picture of edge bleeding).
//!
//! The pixels analysed are the expanded ones (C > 0) with valid GT that hold no sparse point
//! (a source pixel has C = 1 and its own value by construction). Errors are in the scene's
//! representation: disparity |G_exp − GT| in px and bad = error > 3 px; depth |G_exp − GT| in
//! the scene's unit and bad = max(z/z*, z*/z) ≥ 1.25 (a δ1 failure). Calibration counts a pixel
//! correct within 1 px (depth: 5 % of the GT).

use serde::{Deserialize, Serialize};

use crate::scene::Representation;
use crate::Map;

/// Fractions removed in a sparsification curve: 0, 2 %, …, 98 %.
pub const STEPS: usize = 50;
/// Reliability-diagram bins over C ∈ [0, 1].
pub const BINS: usize = 10;
/// The edge profile's range: −EDGE_RANGE…+EDGE_RANGE px.
pub const EDGE_RANGE: i32 = 10;

/// Everything about one run's confidence.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct ConfidenceAnalysis {
    /// "px" (disparity) or the depth unit.
    pub unit: String,
    /// What "bad" means here ("error > 3 px" or "δ1 failure").
    pub bad_rule: String,
    /// Over every analysed pixel, and over those in the `edges` band.
    pub all: Sparsification,
    pub edges: Sparsification,
    pub calibration: Calibration,
    pub edge_profile: EdgeProfile,
}

/// A sparsification curve pair: the error of what remains after removing the least confident
/// pixels, beside the oracle that removes the largest errors first.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Sparsification {
    pub pixels: usize,
    /// Removed fraction of each point (0 … 0.98).
    pub fractions: Vec<f64>,
    /// Mean error (px or the depth unit) of the remaining pixels.
    pub avg: Vec<f64>,
    pub avg_oracle: Vec<f64>,
    /// % bad of the remaining pixels.
    pub bad: Vec<f64>,
    pub bad_oracle: Vec<f64>,
    /// Area between the curve and its oracle (trapezoids over the removed fraction; the
    /// metric's unit). `None` with fewer than [`STEPS`] pixels.
    pub ause_avg: Option<f64>,
    pub ause_bad: Option<f64>,
}

/// One reliability bin.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct CalibrationBin {
    pub lo: f64,
    pub hi: f64,
    pub count: usize,
    pub mean_confidence: Option<f64>,
    /// Fraction of the bin's pixels within the tolerance of the GT.
    pub accuracy: Option<f64>,
}

/// C against how often the pixel is right.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Calibration {
    /// "1 px" or "5 %".
    pub tolerance: String,
    pub bins: Vec<CalibrationBin>,
    /// Σ_b n_b / N · |accuracy_b − mean C_b|; `None` without pixels.
    pub ece: Option<f64>,
}

/// Mean error, mean C and coverage against the signed distance to the nearest GT
/// discontinuity: negative on the foreground (nearer) side, positive on the background.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct EdgeProfile {
    pub distance: Vec<i32>,
    /// Valid-GT pixels at that distance (not source points).
    pub pixels: Vec<usize>,
    /// Of those, the fraction the method expanded.
    pub coverage: Vec<Option<f64>>,
    pub error: Vec<Option<f64>>,
    pub confidence: Vec<Option<f64>>,
}

/// One analysed pixel.
#[derive(Clone, Copy, Debug)]
pub struct Sample {
    pub confidence: f32,
    pub error: f64,
    pub bad: bool,
}

/// Sparsification of `samples`: removal by increasing C (ties removed in proportion, i.e. the
/// expectation over a random order inside a tie) against removal by decreasing error.
pub fn sparsification(samples: &[Sample]) -> Sparsification {
    let n = samples.len();
    let fractions: Vec<f64> = (0..STEPS).map(|i| i as f64 / STEPS as f64).collect();
    let mut by_c: Vec<Sample> = samples.to_vec();
    by_c.sort_by(|a, b| a.confidence.total_cmp(&b.confidence));
    let mut by_e: Vec<Sample> = samples.to_vec();
    by_e.sort_by(|a, b| b.error.total_cmp(&a.error));
    let curve = |sorted: &[Sample],
                 key: &dyn Fn(&Sample) -> f64,
                 tie: &dyn Fn(&Sample, &Sample) -> bool| {
        let mut prefix = vec![0.0f64; n + 1];
        for (i, s) in sorted.iter().enumerate() {
            prefix[i + 1] = prefix[i] + key(s);
        }
        // Start of the tie group of every position.
        let mut start = vec![0usize; n];
        let mut end = vec![n; n];
        for i in 1..n {
            start[i] = if tie(&sorted[i], &sorted[i - 1]) {
                start[i - 1]
            } else {
                i
            };
        }
        for i in (0..n.saturating_sub(1)).rev() {
            end[i] = if tie(&sorted[i], &sorted[i + 1]) {
                end[i + 1]
            } else {
                i + 1
            };
        }
        fractions
            .iter()
            .map(|f| {
                let r = ((f * n as f64).round() as usize).min(n.saturating_sub(1));
                if n == 0 {
                    return f64::NAN;
                }
                let (g0, g1) = (start[r], end[r]);
                let group = prefix[g1] - prefix[g0];
                let kept = prefix[n] - prefix[g1] + group * (g1 - r) as f64 / (g1 - g0) as f64;
                kept / (n - r) as f64
            })
            .collect::<Vec<f64>>()
    };
    let err = |s: &Sample| s.error;
    let bad = |s: &Sample| 100.0 * s.bad as u8 as f64;
    let same_c = |a: &Sample, b: &Sample| a.confidence == b.confidence;
    let same_e = |a: &Sample, b: &Sample| a.error == b.error;
    let (avg, avg_oracle) = (curve(&by_c, &err, &same_c), curve(&by_e, &err, &same_e));
    let (bad_c, bad_oracle) = (curve(&by_c, &bad, &same_c), curve(&by_e, &bad, &same_e));
    let area = |c: &[f64], o: &[f64]| {
        (n >= STEPS).then(|| {
            let d: Vec<f64> = c.iter().zip(o).map(|(a, b)| a - b).collect();
            d.windows(2).map(|w| (w[0] + w[1]) / 2.0).sum::<f64>() / STEPS as f64
        })
    };
    let (ause_avg, ause_bad) = (area(&avg, &avg_oracle), area(&bad_c, &bad_oracle));
    let finite = |v: Vec<f64>| if n == 0 { Vec::new() } else { v };
    Sparsification {
        pixels: n,
        fractions: if n == 0 {
            Vec::new()
        } else {
            fractions.clone()
        },
        avg: finite(avg),
        avg_oracle: finite(avg_oracle),
        bad: finite(bad_c),
        bad_oracle: finite(bad_oracle),
        ause_avg,
        ause_bad,
    }
}

/// The reliability diagram of `(C, correct)` pairs.
pub fn calibration(pairs: &[(f32, bool)], tolerance: &str) -> Calibration {
    let mut count = [0usize; BINS];
    let mut csum = [0f64; BINS];
    let mut right = [0usize; BINS];
    for &(c, ok) in pairs {
        let b = ((c.clamp(0.0, 1.0) * BINS as f32) as usize).min(BINS - 1);
        count[b] += 1;
        csum[b] += c as f64;
        right[b] += ok as usize;
    }
    let n: usize = count.iter().sum();
    let bins: Vec<CalibrationBin> = (0..BINS)
        .map(|b| CalibrationBin {
            lo: b as f64 / BINS as f64,
            hi: (b + 1) as f64 / BINS as f64,
            count: count[b],
            mean_confidence: (count[b] > 0).then(|| csum[b] / count[b] as f64),
            accuracy: (count[b] > 0).then(|| right[b] as f64 / count[b] as f64),
        })
        .collect();
    let ece = (n > 0).then(|| {
        bins.iter()
            .filter_map(|b| {
                Some(b.count as f64 / n as f64 * (b.accuracy? - b.mean_confidence?).abs())
            })
            .sum()
    });
    Calibration {
        tolerance: tolerance.to_string(),
        bins,
        ece,
    }
}

/// Signed distance (rounded Euclidean, px) of every pixel to the nearest pixel of `disc` within
/// [`EDGE_RANGE`]: negative where the pixel's GT is nearer the foreground value around that
/// discontinuity pixel, positive nearer the background; `None` farther away or without GT.
///
/// Written here rather than taken from a crate: imageproc's distance transforms give no nearest
/// seed (needed for the side) and would bring nalgebra and a font stack for one function; the
/// window is bounded, so a scatter from each discontinuity pixel is O(edge pixels · 441).
pub fn signed_edge_distance(gt: &Map, disc: &[bool], repr: Representation) -> Vec<Option<i8>> {
    let (w, h) = (gt.width, gt.height);
    let r = EDGE_RANGE as usize;
    // Nearest discontinuity pixel (squared distance, its index) of every pixel.
    let mut best: Vec<(u32, u32)> = vec![(u32::MAX, 0); w * h];
    for (q, _) in disc.iter().enumerate().filter(|(_, &d)| d) {
        let (qx, qy) = (q % w, q / w);
        for y in qy.saturating_sub(r)..=(qy + r).min(h - 1) {
            for x in qx.saturating_sub(r)..=(qx + r).min(w - 1) {
                let d2 = (x.abs_diff(qx).pow(2) + y.abs_diff(qy).pow(2)) as u32;
                let i = y * w + x;
                if d2 < best[i].0 {
                    best[i] = (d2, q as u32);
                }
            }
        }
    }
    // Foreground / background value around each discontinuity pixel: the nearest and the
    // farthest GT in its 3×3 neighbourhood (disparity: larger is nearer).
    let near_far = |q: usize| {
        let (qx, qy) = (q % w, q / w);
        let mut vals = Vec::with_capacity(9);
        for y in qy.saturating_sub(1)..=(qy + 1).min(h - 1) {
            for x in qx.saturating_sub(1)..=(qx + 1).min(w - 1) {
                let v = gt.data[y * w + x];
                if v.is_finite() {
                    vals.push(v);
                }
            }
        }
        let lo = vals.iter().copied().fold(f32::INFINITY, f32::min);
        let hi = vals.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        match repr {
            Representation::Disparity => (hi, lo),
            Representation::Depth => (lo, hi),
        }
    };
    best.iter()
        .enumerate()
        .map(|(i, &(d2, q))| {
            let g = gt.data[i];
            if d2 == u32::MAX || !g.is_finite() {
                return None;
            }
            let d = (d2 as f64).sqrt().round() as i32;
            if d > EDGE_RANGE {
                return None;
            }
            let (fg, bg) = near_far(q as usize);
            let sign = if (g - fg).abs() <= (g - bg).abs() {
                -1
            } else {
                1
            };
            Some((sign * d) as i8)
        })
        .collect()
}

/// What an expansion is judged against.
pub struct Truth<'a> {
    pub gt: &'a Map,
    /// Pixels that hold a sparse point (left out).
    pub source: &'a [bool],
    /// The evaluation's edge band.
    pub edges: &'a [bool],
    /// [`signed_edge_distance`] of the GT.
    pub distance: &'a [Option<i8>],
    pub repr: Representation,
    pub unit: &'a str,
}

/// The whole analysis of an expansion (G_exp `value`, C `confidence`) against the GT.
pub fn analyse(value: &Map, confidence: &Map, truth: &Truth) -> ConfidenceAnalysis {
    let Truth {
        gt,
        source,
        edges,
        distance,
        repr,
        unit,
    } = *truth;
    let (mut all, mut band, mut cal) = (Vec::new(), Vec::new(), Vec::new());
    let bins = (2 * EDGE_RANGE + 1) as usize;
    let mut prof_pixels = vec![0usize; bins];
    let mut prof_n = vec![0usize; bins];
    let mut prof_e = vec![0f64; bins];
    let mut prof_c = vec![0f64; bins];
    for i in 0..gt.len() {
        let (g, v, c) = (gt.data[i], value.data[i], confidence.data[i]);
        if source[i] || !g.is_finite() {
            continue;
        }
        let slot = distance[i].map(|d| (d as i32 + EDGE_RANGE) as usize);
        if let Some(s) = slot {
            prof_pixels[s] += 1;
        }
        if !v.is_finite() || c <= 0.0 {
            continue;
        }
        let error = (v - g).abs() as f64;
        let (bad, ok) = match repr {
            Representation::Disparity => (error > 3.0, error <= 1.0),
            Representation::Depth => {
                let ratio = if v > 0.0 && g > 0.0 {
                    (v / g).max(g / v)
                } else {
                    f32::INFINITY
                };
                (ratio >= 1.25, error <= 0.05 * g.abs() as f64)
            }
        };
        let s = Sample {
            confidence: c,
            error,
            bad,
        };
        all.push(s);
        if edges[i] {
            band.push(s);
        }
        cal.push((c, ok));
        if let Some(k) = slot {
            prof_n[k] += 1;
            prof_e[k] += error;
            prof_c[k] += c as f64;
        }
    }
    let (bad_rule, tolerance) = match repr {
        Representation::Disparity => ("error > 3 px", "1 px"),
        Representation::Depth => ("δ1 failure", "5 %"),
    };
    let per = |sum: &[f64]| -> Vec<Option<f64>> {
        sum.iter()
            .zip(&prof_n)
            .map(|(s, &n)| (n > 0).then(|| s / n as f64))
            .collect()
    };
    ConfidenceAnalysis {
        unit: unit.to_string(),
        bad_rule: bad_rule.to_string(),
        all: sparsification(&all),
        edges: sparsification(&band),
        calibration: calibration(&cal, tolerance),
        edge_profile: EdgeProfile {
            distance: (-EDGE_RANGE..=EDGE_RANGE).collect(),
            coverage: prof_n
                .iter()
                .zip(&prof_pixels)
                .map(|(&n, &p)| (p > 0).then(|| n as f64 / p as f64))
                .collect(),
            pixels: prof_pixels,
            error: per(&prof_e),
            confidence: per(&prof_c),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn samples(n: usize, conf: impl Fn(f64) -> f32) -> Vec<Sample> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        (0..n)
            .map(|_| {
                let e: f64 = rng.random_range(0.0..6.0);
                Sample {
                    confidence: conf(e),
                    error: e,
                    bad: e > 3.0,
                }
            })
            .collect()
    }

    #[test]
    fn a_confidence_equal_to_minus_the_error_has_zero_ause() {
        let s = sparsification(&samples(500, |e| -e as f32));
        assert_eq!(s.ause_avg, Some(0.0));
        assert_eq!(s.ause_bad, Some(0.0));
        assert_eq!(s.avg, s.avg_oracle);
    }

    #[test]
    fn a_useless_confidence_has_a_flat_curve_and_a_large_ause() {
        // A constant C: removal is random, so the expected remaining error never changes.
        let s = sparsification(&samples(500, |_| 0.5));
        let first = s.avg[0];
        assert!(
            s.avg.iter().all(|a| (a - first).abs() < 1e-9),
            "{:?}",
            s.avg
        );
        // The oracle falls: most of the area is between them.
        assert!(s.ause_avg.unwrap() > 1.0, "{:?}", s.ause_avg);
        // A confidence that rises with the error is worse still.
        let worst = sparsification(&samples(500, |e| e as f32));
        assert!(worst.ause_avg.unwrap() > s.ause_avg.unwrap() + 0.5);
        assert!(worst.avg.last().unwrap() > &first);
    }

    #[test]
    fn ece_is_zero_when_c_matches_accuracy_and_counts_the_gap() {
        // Bin [0.7, 0.8): C = 0.75, three of four right → |0.75 − 0.75| = 0.
        let pairs = [(0.75, true), (0.75, true), (0.75, true), (0.75, false)];
        let c = calibration(&pairs, "1 px");
        assert_eq!(c.ece, Some(0.0));
        assert_eq!(c.bins[7].count, 4);
        // C = 1 always but half wrong: ECE 0.5, in the last bin.
        let c = calibration(&[(1.0, true), (1.0, false)], "1 px");
        assert_eq!((c.bins[9].count, c.ece), (2, Some(0.5)));
    }

    #[test]
    fn signed_distance_is_negative_on_the_foreground() {
        // Disparity 20 (near) on the left of column 10, 5 behind it.
        let gt = Map::from_values(
            30,
            3,
            (0..90)
                .map(|i| if i % 30 < 10 { 20.0 } else { 5.0 })
                .collect(),
        );
        let disc = crate::metrics::regions::discontinuities(&gt, Representation::Disparity, None);
        let d = signed_edge_distance(&gt, &disc, Representation::Disparity);
        assert_eq!(d[30 + 9], Some(0));
        assert_eq!(d[30 + 5], Some(-4), "foreground side");
        assert_eq!(d[30 + 15], Some(5), "background side");
        assert_eq!(d[30 + 29], None, "beyond the range");
        // Depth: the smaller value is the foreground.
        let depth = Map::from_values(
            30,
            1,
            (0..30).map(|i| if i < 10 { 2.0 } else { 8.0 }).collect(),
        );
        let disc = crate::metrics::regions::discontinuities(&depth, Representation::Depth, None);
        let d = signed_edge_distance(&depth, &disc, Representation::Depth);
        assert_eq!((d[3], d[20]), (Some(-6), Some(10)));
    }

    #[test]
    fn edge_profile_shows_bleeding_on_the_background() {
        // G_exp copies the foreground 3 px into the background: error there, none elsewhere.
        let gt = Map::from_values(
            30,
            1,
            (0..30).map(|i| if i < 10 { 20.0 } else { 5.0 }).collect(),
        );
        let value = Map::from_values(
            30,
            1,
            (0..30).map(|i| if i < 13 { 20.0 } else { 5.0 }).collect(),
        );
        let conf = Map::filled(30, 1, 0.5);
        let disc = crate::metrics::regions::discontinuities(&gt, Representation::Disparity, None);
        let dist = signed_edge_distance(&gt, &disc, Representation::Disparity);
        let truth = Truth {
            gt: &gt,
            source: &[false; 30],
            edges: &disc,
            distance: &dist,
            repr: Representation::Disparity,
            unit: "px",
        };
        let a = analyse(&value, &conf, &truth);
        let at = |d: i32| a.edge_profile.error[(d + EDGE_RANGE) as usize];
        // Distance 0 holds both sides' edge pixels (one right, one 15 px off).
        let got = (at(-3), at(0), at(1), at(2), at(3));
        assert_eq!(
            got,
            (Some(0.0), Some(7.5), Some(15.0), Some(15.0), Some(0.0))
        );
        assert_eq!(
            a.edge_profile.coverage[(2 + EDGE_RANGE) as usize],
            Some(1.0)
        );
        assert_eq!(a.all.pixels, 30);
    }
}
