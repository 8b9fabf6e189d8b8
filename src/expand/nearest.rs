//! `nearest`: each pixel takes the value of its nearest point (Euclidean) when that point's
//! (2L+1)² patch contains it; C falls with the distance. No image is used: the reference every
//! image-guided expansion must beat.
//!
//! The nearest point of every pixel comes from an exact Euclidean distance transform with
//! labels (Felzenszwalb & Huttenlocher, "Distance Transforms of Sampled Functions", 2012): a
//! pass down and up every column finds each pixel's nearest point in that column, then a lower
//! envelope of parabolas along every row picks the nearest column — linear time, rows in
//! parallel, integer arithmetic throughout (no rounding can flip a comparison). Written here
//! because no crate offers a labelled exact EDT on arbitrary point sets (imageproc's
//! `euclidean_squared_distance_transform` returns distances without the labels).
//!
//! **Ties.** Among points at the same distance the one of the smallest column wins, then the
//! one of the smallest row; of points on the same pixel, the last in the signal (as every run's
//! finish puts it there). The inspector (`explain`) finds the same point by a direct search
//! with the same rule, and a test compares the two at every pixel.

use image::RgbImage;
use rayon::prelude::*;

use super::explain::{explain_single, Explanation};
use super::method::NoParams;
use super::{check_sizes, inverse_distance, Common, Expander, Expansion, ExpansionId, Method, MethodInfo};
use crate::control::Control;
use crate::signal::SparseSignal;
use crate::{Map, Result};

pub struct Nearest {
    pub radius: usize,
    pub falloff_px: f32,
}

/// `nearest`'s id.
pub const ID: ExpansionId = ExpansionId::declare("nearest");

/// `nearest`'s declaration.
pub struct NearestMethod;
pub static METHOD: NearestMethod = NearestMethod;

impl Method for NearestMethod {
    type Params = NoParams;
    fn info(&self) -> MethodInfo {
        MethodInfo {
            id: ID,
            label: "nearest",
            help: "Each pixel within L takes the nearest point's value (no image)",
            colour: [255, 160, 40],
            key: Some('2'),
            uses_image: false,
        }
    }
    fn expander(&self, c: &Common, _: &NoParams, _: &Control) -> Result<Box<dyn Expander>> {
        Ok(Box::new(Nearest {
            radius: c.radius,
            falloff_px: c.falloff_px,
        }))
    }
}

/// No point (an empty label).
const NONE: u32 = u32::MAX;

/// Every pixel's nearest point (its index in `signal.points`; `NONE` when there are none),
/// by the exact labelled EDT with the tie rule of the module's doc.
pub fn nearest_labels(signal: &SparseSignal) -> Vec<u32> {
    let (w, h) = (signal.width, signal.height);
    let mut labels = vec![NONE; w * h];
    if signal.points.is_empty() || w == 0 || h == 0 {
        return labels;
    }
    // The point on each pixel (the last of several).
    let mut at = vec![NONE; w * h];
    for (k, p) in signal.points.iter().enumerate() {
        at[p.y as usize * w + p.x as usize] = k as u32;
    }
    // Column pass, in blocks of columns in parallel, each block row by row (cache-friendly):
    // the nearest point above (or on) each pixel, then below; the nearer wins, the upper one
    // on a tie. Block b's rows are `cols[b]` (the point's row and label), BLOCK wide (the
    // last may be narrower).
    const BLOCK: usize = 64;
    let cols: Vec<Vec<(u32, u32)>> = (0..w.div_ceil(BLOCK))
        .into_par_iter()
        .map(|b| {
            let (x0, bw) = (b * BLOCK, BLOCK.min(w - b * BLOCK));
            let mut col = vec![(NONE, NONE); bw * h];
            // Per column of the block, the row and label of the last point passed.
            let mut last = vec![(NONE, NONE); bw];
            for y in 0..h {
                let at_row = &at[y * w + x0..y * w + x0 + bw];
                for ((l, &a), c) in last.iter_mut().zip(at_row).zip(&mut col[y * bw..(y + 1) * bw]) {
                    if a != NONE {
                        *l = (y as u32, a);
                    }
                    *c = *l;
                }
            }
            last.fill((NONE, NONE));
            for y in (0..h).rev() {
                let at_row = &at[y * w + x0..y * w + x0 + bw];
                for ((l, &a), c) in last.iter_mut().zip(at_row).zip(&mut col[y * bw..(y + 1) * bw]) {
                    if a != NONE {
                        *l = (y as u32, a);
                    }
                    let (below_row, below) = *l;
                    let (up_row, up) = *c;
                    if below == NONE {
                        continue;
                    }
                    // NONE above: the point below wins; else the nearer, the upper on a tie.
                    if up == NONE || (below_row as usize - y) < (y - up_row as usize) {
                        *c = *l;
                    }
                }
            }
            col
        })
        .collect();
    // Row pass: for pixel x, the column q minimising (x − q)² + g(q), g(q) the squared vertical
    // distance to column q's nearest point (the lower envelope of parabolas, kept in arrays:
    // the columns `v`, their f(q) = g(q) + q² and where each starts to be the lowest, as the
    // fraction zn / zd with zd > 0, zd = 0 for −∞). i64 holds every term for images up to
    // 2^20 px a side (far beyond what a scene can be).
    struct RowBuffers {
        crow: Vec<(u32, u32)>,
        v: Vec<usize>,
        f: Vec<i64>,
        zn: Vec<i64>,
        zd: Vec<i64>,
    }
    labels.par_chunks_mut(w).enumerate().for_each_init(
        || RowBuffers {
            crow: vec![(NONE, NONE); w],
            v: vec![0; w],
            f: vec![0; w],
            zn: vec![0; w],
            zd: vec![0; w],
        },
        |RowBuffers { crow, v, f, zn, zd }, (y, out)| {
            for (b, col) in cols.iter().enumerate() {
                let bw = col.len() / h;
                crow[b * BLOCK..b * BLOCK + bw].copy_from_slice(&col[y * bw..(y + 1) * bw]);
            }
            let mut n = 0usize;
            for (q, &(row, l)) in crow.iter().enumerate() {
                if l == NONE {
                    continue;
                }
                let dy = row as i64 - y as i64;
                let fq = dy * dy + (q * q) as i64;
                loop {
                    if n == 0 {
                        (v[0], f[0], zn[0], zd[0]) = (q, fq, 0, 0);
                        n = 1;
                        break;
                    }
                    let t = n - 1;
                    // s = (f(q) − f(p)) / (2(q − p)), p the envelope's last column.
                    let (num, den) = (fq - f[t], 2 * (q - v[t]) as i64);
                    // Pop p while s ≤ its start (p is lowest nowhere, or at one tied point).
                    if zd[t] != 0 && num * zd[t] <= zn[t] * den {
                        n = t;
                        continue;
                    }
                    (v[n], f[n], zn[n], zd[n]) = (q, fq, num, den);
                    n += 1;
                    break;
                }
            }
            if n == 0 {
                return;
            }
            let mut k = 0;
            for (x, o) in out.iter_mut().enumerate() {
                // The next parabola takes over only where it is strictly lower (x past its
                // start): a tie keeps the smaller column.
                while k + 1 < n && zn[k + 1] < x as i64 * zd[k + 1] {
                    k += 1;
                }
                *o = crow[v[k]].1;
            }
        },
    );
    labels
}

/// Pixel (x, y)'s nearest point by a direct search with the same tie rule as
/// [`nearest_labels`] (the inspector's, and the tests' reference).
pub fn nearest_direct(signal: &SparseSignal, x: usize, y: usize) -> Option<usize> {
    let mut best: Option<(u64, u32, u32, usize)> = None;
    for (k, p) in signal.points.iter().enumerate() {
        let dx = p.x as i64 - x as i64;
        let dy = p.y as i64 - y as i64;
        let key = ((dx * dx + dy * dy) as u64, p.x, p.y, k);
        // Smaller distance, then column, then row; of one pixel's points, the last.
        let better = match best {
            None => true,
            Some(b) => (key.0, key.1, key.2) < (b.0, b.1, b.2) || (key.0, key.1, key.2) == (b.0, b.1, b.2),
        };
        if better {
            best = Some(key);
        }
    }
    best.map(|b| b.3)
}

impl Nearest {
    /// Pixel (x, y)'s C when its nearest point `k` lies within L (Chebyshev) of it.
    fn accept(&self, signal: &SparseSignal, k: usize, x: usize, y: usize) -> Option<(usize, f32)> {
        let l = self.radius as f32;
        let p = signal.points.get(k)?;
        let dx = (p.x as f32 - x as f32).abs();
        let dy = (p.y as f32 - y as f32).abs();
        let d = ((dx * dx + dy * dy) as f64).sqrt() as f32;
        (dx <= l && dy <= l).then(|| (k, inverse_distance(d, self.falloff_px)))
    }
}

impl Expander for Nearest {
    fn name(&self) -> &'static str {
        ID.as_str()
    }
    fn expand(&self, image: &RgbImage, signal: &SparseSignal) -> Result<Expansion> {
        check_sizes(image, signal)?;
        let (w, h) = (signal.width, signal.height);
        let labels = nearest_labels(signal);
        let mut value = Map::invalid(w, h);
        let mut confidence = Map::filled(w, h, 0.0);
        value
            .data
            .par_chunks_mut(w.max(1))
            .zip(confidence.data.par_chunks_mut(w.max(1)))
            .enumerate()
            .for_each(|(y, (vrow, crow))| {
                for x in 0..w {
                    let k = labels[y * w + x];
                    if k == NONE {
                        continue;
                    }
                    if let Some((k, c)) = self.accept(signal, k as usize, x, y) {
                        vrow[x] = signal.points[k].value;
                        crow[x] = c;
                    }
                }
            });
        Ok(Expansion {
            value,
            confidence,
            patches: signal.points.len(),
        })
    }
    fn explain(&self, image: &RgbImage, signal: &SparseSignal, x: usize, y: usize) -> Result<Explanation> {
        check_sizes(image, signal)?;
        let chosen = nearest_direct(signal, x, y).and_then(|k| self.accept(signal, k, x, y));
        Ok(explain_single(self.name(), signal, (x, y), chosen))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::signal::SparsePoint;

    #[test]
    fn takes_the_nearest_value_within_l() {
        let s = SparseSignal {
            width: 20,
            height: 3,
            points: vec![
                SparsePoint {
                    x: 2,
                    y: 1,
                    value: 5.0,
                },
                SparsePoint {
                    x: 8,
                    y: 1,
                    value: 9.0,
                },
            ],
            source: "t".into(),
        };
        let e = Nearest {
            radius: 4,
            falloff_px: 2.0,
        }
        .expand(&RgbImage::new(20, 3), &s)
        .unwrap();
        assert_eq!(e.value.get(4, 1), 5.0);
        assert_eq!(e.value.get(6, 0), 9.0);
        assert_eq!(e.confidence.get(2, 1), 1.0);
        assert!((e.confidence.get(4, 1) - 0.5).abs() < 1e-6);
        // Beyond L of every point: nothing.
        assert!(e.value.get(13, 1).is_nan());
        assert_eq!(e.confidence.get(13, 1), 0.0);
    }

    /// The labelled EDT finds, at every pixel, the point a direct search with the same tie
    /// rule finds — random signals, with duplicates, ties (a lattice), empty rows and columns.
    #[test]
    fn the_distance_transform_equals_a_direct_search_at_every_pixel() {
        use proptest::prelude::*;
        let mut runner = proptest::test_runner::TestRunner::new(ProptestConfig {
            cases: 96,
            failure_persistence: None,
            ..ProptestConfig::default()
        });
        let case = (1usize..40, 1usize..30, proptest::collection::vec((0u32..40, 0u32..30), 0..40), 0u32..4);
        runner
            .run(&case, |(w, h, pts, lattice)| {
                let mut points: Vec<SparsePoint> = pts
                    .iter()
                    .map(|&(x, y)| SparsePoint { x: x % w as u32, y: y % h as u32, value: (x * 31 + y) as f32 })
                    .collect();
                if lattice > 0 {
                    // Equidistant points everywhere.
                    let step = 2 * lattice as usize;
                    for y in (0..h).step_by(step) {
                        for x in (0..w).step_by(step) {
                            points.push(SparsePoint { x: x as u32, y: y as u32, value: 1.0 });
                        }
                    }
                }
                let s = SparseSignal { width: w, height: h, points, source: "t".into() };
                let labels = nearest_labels(&s);
                for y in 0..h {
                    for x in 0..w {
                        let got = labels[y * w + x];
                        let want = nearest_direct(&s, x, y).map_or(NONE, |k| k as u32);
                        prop_assert_eq!(got, want, "({}, {}) of {}x{}", x, y, w, h);
                    }
                }
                Ok(())
            })
            .unwrap();
    }
}
