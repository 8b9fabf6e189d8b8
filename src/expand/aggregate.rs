//! Merging per-point confidence patches: Eq. 1 (confidence-weighted interpolation of the source
//! values) and Eq. 2 (maximum confidence), with G_exp = G and C = 1 at source pixels.

use rayon::prelude::*;

use super::Expansion;
use crate::signal::{SparsePoint, SparseSignal};
use crate::Map;

/// Where a patch method puts its C_k values: the Eq. 1 / Eq. 2 [`Accumulator`] of a run, or the
/// contribution inspector's recorder (`explain::Recorder`), which keeps one point's patch.
/// A method writes its per-point patch once, generic over the sink, so the inspector replays
/// exactly the run's arithmetic.
pub trait PatchSink {
    fn width(&self) -> usize;
    fn height(&self) -> usize;
    /// Adds C_k(p) = `conf` for a point of value `value` at pixel index `i`.
    fn add(&mut self, i: usize, value: f32, conf: f32);
}

/// Running sums of Eq. 1 and the running max of Eq. 2.
pub struct Accumulator {
    width: usize,
    height: usize,
    num: Vec<f32>,
    den: Vec<f32>,
    cmax: Vec<f32>,
}

impl Accumulator {
    pub fn new(width: usize, height: usize) -> Self {
        let n = width * height;
        Accumulator {
            width,
            height,
            num: vec![0.0; n],
            den: vec![0.0; n],
            cmax: vec![0.0; n],
        }
    }

    pub fn merge(mut self, other: Accumulator) -> Accumulator {
        for i in 0..self.num.len() {
            self.num[i] += other.num[i];
            self.den[i] += other.den[i];
            self.cmax[i] = self.cmax[i].max(other.cmax[i]);
        }
        self
    }

    /// Eq. 1 and Eq. 2, then the source pixels are set to their own value with C = 1.
    pub fn finish(self, signal: &SparseSignal, patches: usize) -> Expansion {
        let (w, h) = (self.width, self.height);
        let mut value = Map::invalid(w, h);
        let mut confidence = Map::filled(w, h, 0.0);
        for i in 0..w * h {
            if self.den[i] > 0.0 {
                value.data[i] = self.num[i] / self.den[i];
                confidence.data[i] = self.cmax[i].min(1.0);
            }
        }
        for p in &signal.points {
            let i = p.y as usize * w + p.x as usize;
            value.data[i] = p.value;
            confidence.data[i] = 1.0;
        }
        Expansion {
            value,
            confidence,
            patches,
        }
    }
}

impl PatchSink for Accumulator {
    fn width(&self) -> usize {
        self.width
    }

    fn height(&self) -> usize {
        self.height
    }

    #[inline]
    fn add(&mut self, i: usize, value: f32, conf: f32) {
        if conf > 0.0 {
            self.num[i] += conf * value;
            self.den[i] += conf;
            if conf > self.cmax[i] {
                self.cmax[i] = conf;
            }
        }
    }
}

/// Calls `patch(point, acc)` for every point, in parallel (one accumulator per worker),
/// and merges the patches by Eq. 1 / Eq. 2. `patch` adds its C_k values with
/// [`PatchSink::add`].
pub fn aggregate<F>(signal: &SparseSignal, patch: F) -> Expansion
where
    F: Fn(&SparsePoint, &mut Accumulator) + Sync,
{
    let (w, h) = (signal.width, signal.height);
    let workers = rayon::current_num_threads().max(1);
    let chunk = signal.points.len().div_ceil(workers).max(1);
    let acc = signal
        .points
        .par_chunks(chunk)
        .map(|pts| {
            let mut acc = Accumulator::new(w, h);
            for p in pts {
                patch(p, &mut acc);
            }
            acc
        })
        .reduce_with(Accumulator::merge)
        .unwrap_or_else(|| Accumulator::new(w, h));
    acc.finish(signal, signal.points.len())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn two_points() -> SparseSignal {
        SparseSignal {
            width: 5,
            height: 1,
            points: vec![
                SparsePoint {
                    x: 0,
                    y: 0,
                    value: 10.0,
                },
                SparsePoint {
                    x: 4,
                    y: 0,
                    value: 20.0,
                },
            ],
            source: "test".into(),
        }
    }

    #[test]
    fn eq1_interpolates_eq2_takes_max() {
        let s = two_points();
        // Point 0 gives 0.3 to pixel 2, point 1 gives 0.2: the weights sum to 0.5, so Eq. 1's
        // division by ΣC matters (without it G_exp would be 7). Point 1 gives 1.5 to pixel 1:
        // Eq. 2 takes it, clamped to 1. Both give 0.5 to each other's pixel.
        let e = aggregate(&s, |p, acc| {
            let c2 = if p.x == 0 { 0.3 } else { 0.2 };
            acc.add(2, p.value, c2);
            if p.x == 4 {
                acc.add(1, p.value, 1.5);
            }
            acc.add(if p.x == 0 { 4 } else { 0 }, p.value, 0.5);
        });
        let g = e.value.get(2, 0);
        assert!((g - (0.3 * 10.0 + 0.2 * 20.0) / 0.5).abs() < 1e-5, "{g}");
        assert_eq!(e.confidence.get(2, 0), 0.3);
        assert_eq!(e.value.get(1, 0), 20.0);
        assert_eq!(e.confidence.get(1, 0), 1.0);
        // Source pixels keep their own value and C = 1.
        assert_eq!(e.value.get(0, 0), 10.0);
        assert_eq!(e.confidence.get(4, 0), 1.0);
        // Nothing expanded at pixel 3.
        assert!(e.value.get(3, 0).is_nan());
        assert_eq!(e.confidence.get(3, 0), 0.0);
        assert_eq!(e.patches, 2);
    }
}
