//! Statistics over frames: mean, median and percentile-bootstrap intervals (frames resampled
//! with replacement, a fixed seed, so the same values always give the same interval).
//!
//! Written here rather than taken from a crate: the bootstrap is a dozen lines over `rand`
//! (already a dependency), and the statistics crates on crates.io (statrs, …) have
//! distributions and tests but no bootstrap.

use rand::{Rng, SeedableRng};

/// Resamples per interval.
pub const RESAMPLES: usize = 2000;
/// The bootstrap's seed: fixed, so summaries are reproducible and a resumed or merged
/// evaluation gives the same intervals as one run.
pub const SEED: u64 = 0x5eed;

pub fn mean(v: &[f64]) -> Option<f64> {
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

pub fn median(v: &[f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    Some(if n % 2 == 1 {
        s[n / 2]
    } else {
        (s[n / 2 - 1] + s[n / 2]) / 2.0
    })
}

/// The `q`-quantile of sorted values (linear interpolation between ranks).
fn quantile(sorted: &[f64], q: f64) -> f64 {
    let pos = q * (sorted.len() - 1) as f64;
    let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
    sorted[lo] + (sorted[hi] - sorted[lo]) * (pos - lo as f64)
}

/// 95 % percentile-bootstrap interval of the mean of `v` (frames resampled); `None` with
/// fewer than two values (one frame says nothing about the spread between frames). With few
/// frames the percentile interval is too narrow: read it as a lower bound on the uncertainty.
pub fn bootstrap_ci(v: &[f64]) -> Option<(f64, f64)> {
    if v.len() < 2 {
        return None;
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(SEED);
    let n = v.len();
    let mut means: Vec<f64> = (0..RESAMPLES)
        .map(|_| (0..n).map(|_| v[rng.random_range(0..n)]).sum::<f64>() / n as f64)
        .collect();
    means.sort_by(f64::total_cmp);
    Some((quantile(&means, 0.025), quantile(&means, 0.975)))
}

/// A paired comparison of two methods over the same frames: differences `a − b` per frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Paired {
    pub frames: usize,
    pub mean_diff: f64,
    /// `None` with a single frame.
    pub ci: Option<(f64, f64)>,
    /// Frames where `a` is better (by the metric's direction), where `b` is, and ties.
    pub a_better: usize,
    pub b_better: usize,
    pub ties: usize,
    /// Two-sided exact sign test over the frames that are not ties: the chance of a split at
    /// least this uneven if neither method were better. With few frames the bootstrap interval
    /// is too narrow; this is not (4 of 4 frames gives 0.125).
    pub sign_p: f64,
}

impl Paired {
    /// `Some(true)`: a is better and the interval excludes 0; `Some(false)`: b is; `None`: the
    /// interval holds 0, or there is none (not resolved by these frames).
    pub fn verdict(&self, lower_is_better: bool) -> Option<bool> {
        let (lo, hi) = self.ci?;
        if lo > 0.0 {
            Some(!lower_is_better)
        } else if hi < 0.0 {
            Some(lower_is_better)
        } else {
            None
        }
    }
}

/// The paired bootstrap of `(a, b)` values of the same frames.
pub fn paired(pairs: &[(f64, f64)], lower_is_better: bool) -> Option<Paired> {
    let d: Vec<f64> = pairs.iter().map(|(a, b)| a - b).collect();
    let ci = bootstrap_ci(&d);
    let better = |x: f64| if lower_is_better { x < 0.0 } else { x > 0.0 };
    let a_better = d.iter().filter(|&&x| better(x)).count();
    let ties = d.iter().filter(|&&x| x == 0.0).count();
    let b_better = d.len() - a_better - ties;
    Some(Paired {
        frames: d.len(),
        mean_diff: mean(&d)?,
        ci,
        a_better,
        b_better,
        ties,
        sign_p: sign_test(a_better, b_better),
    })
}

/// The two-sided exact binomial sign test of `wins` against `losses` (p = ½ each).
pub fn sign_test(wins: usize, losses: usize) -> f64 {
    let n = wins + losses;
    if n == 0 {
        return 1.0;
    }
    let k = wins.min(losses);
    // P(X ≤ k) for X ~ Binomial(n, ½), summed in logs so large n does not overflow.
    let ln_choose = |n: usize, r: usize| -> f64 {
        (1..=r)
            .map(|i| ((n - r + i) as f64).ln() - (i as f64).ln())
            .sum()
    };
    let tail: f64 = (0..=k)
        .map(|r| (ln_choose(n, r) - n as f64 * std::f64::consts::LN_2).exp())
        .sum();
    (2.0 * tail).min(1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_sign_test_is_exact() {
        assert!((sign_test(4, 0) - 0.125).abs() < 1e-12);
        assert!((sign_test(0, 4) - 0.125).abs() < 1e-12);
        assert!((sign_test(10, 0) - 2.0 / 1024.0).abs() < 1e-12);
        // 9 of 10: 2 · (1 + 10) / 1024.
        assert!((sign_test(9, 1) - 22.0 / 1024.0).abs() < 1e-12);
        assert_eq!(sign_test(5, 5), 1.0);
        assert_eq!(sign_test(0, 0), 1.0);
        assert!(sign_test(600, 400) < 1e-9);
    }

    #[test]
    fn median_and_mean() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(&[4.0, 1.0, 2.0, 3.0]), Some(2.5));
        assert_eq!(mean(&[1.0, 2.0]), Some(1.5));
        assert_eq!(median(&[]), None);
    }

    #[test]
    fn the_interval_holds_the_mean_narrows_with_frames_and_is_reproducible() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let draw = |n: usize, rng: &mut rand_chacha::ChaCha8Rng| -> Vec<f64> {
            (0..n).map(|_| rng.random_range(0.0..2.0)).collect()
        };
        let small = draw(10, &mut rng);
        let big = draw(400, &mut rng);
        let (lo, hi) = bootstrap_ci(&small).unwrap();
        let m = mean(&small).unwrap();
        assert!(lo < m && m < hi, "{lo} {m} {hi}");
        let (blo, bhi) = bootstrap_ci(&big).unwrap();
        assert!(bhi - blo < (hi - lo) / 3.0, "{blo} {bhi} vs {lo} {hi}");
        // Uniform on [0, 2): the true mean 1 lies in the 400-frame interval.
        assert!(blo < 1.0 && 1.0 < bhi, "{blo} {bhi}");
        assert_eq!(bootstrap_ci(&small), bootstrap_ci(&small));
        assert_eq!(bootstrap_ci(&[0.7]), None);
    }

    #[test]
    fn a_consistent_paired_difference_is_resolved_and_noise_is_not() {
        // a beats b by 0.1 on every frame while the frames themselves vary by 10×.
        let pairs: Vec<(f64, f64)> = (0..20)
            .map(|i| {
                let base = 1.0 + i as f64;
                (base - 0.1, base)
            })
            .collect();
        let p = paired(&pairs, true).unwrap();
        assert_eq!((p.a_better, p.b_better, p.ties), (20, 0, 0));
        assert!((p.mean_diff + 0.1).abs() < 1e-12);
        assert_eq!(p.verdict(true), Some(true));
        // An unpaired look at the same numbers could not tell them apart: the per-method
        // intervals overlap.
        let a: Vec<f64> = pairs.iter().map(|p| p.0).collect();
        let b: Vec<f64> = pairs.iter().map(|p| p.1).collect();
        let (ia, ib) = (bootstrap_ci(&a).unwrap(), bootstrap_ci(&b).unwrap());
        assert!(ia.1 > ib.0, "{ia:?} {ib:?}");
        // Differences of both signs around zero: not resolved.
        let noise: Vec<(f64, f64)> = (0..20)
            .map(|i| (1.0 + if i % 2 == 0 { 0.3 } else { -0.3 }, 1.0))
            .collect();
        let p = paired(&noise, true).unwrap();
        assert_eq!(p.verdict(true), None);
        assert_eq!((p.a_better, p.b_better), (10, 10));
        // Higher is better (δ1): a higher a wins.
        assert_eq!(
            paired(&[(0.9, 0.8), (0.95, 0.85)], false)
                .unwrap()
                .verdict(false),
            Some(true)
        );
    }
}
