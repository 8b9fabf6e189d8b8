//! The supplementary table's "% of pixels improved by > n": among the pixels where both results
//! and the GT are valid, the share whose absolute error dropped by more than n.

use crate::Map;

/// For each threshold n, % of evaluated pixels with |before − gt| − |after − gt| > n.
pub fn improved_percent(
    before: &Map,
    after: &Map,
    gt: &Map,
    mask: &[bool],
    thresholds: &[f32],
) -> Vec<f64> {
    let mut counts = vec![0usize; thresholds.len()];
    let mut total = 0usize;
    for i in 0..gt.len() {
        let (b, a, g) = (before.data[i], after.data[i], gt.data[i]);
        if !mask[i] || g.is_nan() || b.is_nan() || a.is_nan() {
            continue;
        }
        total += 1;
        let gain = (b - g).abs() - (a - g).abs();
        for (c, &t) in counts.iter_mut().zip(thresholds) {
            if gain > t {
                *c += 1;
            }
        }
    }
    counts
        .iter()
        .map(|&c| 100.0 * c as f64 / total.max(1) as f64)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_gains_above_thresholds() {
        let gt = Map::from_values(4, 1, vec![0.0; 4]);
        let before = Map::from_values(4, 1, vec![3.0, 1.0, 0.5, 0.0]);
        let after = Map::from_values(4, 1, vec![0.0, 0.0, 0.5, 1.0]);
        let p = improved_percent(&before, &after, &gt, &[true; 4], &[2.0, 0.5, 0.0]);
        assert_eq!(p, vec![25.0, 50.0, 50.0]);
    }
}
