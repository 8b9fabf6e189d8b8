//! The graph of Eq. 9: each node's reconstruction weights from its k nearest neighbours in 3D
//! (LLE's, with a ridge), stored as the rows of W, and the products with A = I − W.

use rayon::prelude::*;

/// Reconstruction weights of `zi` from its neighbours' depths `zn`, written into `w`: the
/// minimum-norm w = 1/k + α(zn − z̄) with Σw = 1 and w·zn = zi (up to the ridge), with α shrunk
/// towards 0 until no weight is negative — a convex combination of the neighbours, exact while
/// `zi` lies within their range (module docs).
pub fn reconstruction_weights(zi: f64, zn: &[f64], ridge: f64, w: &mut [f64]) {
    let (mean, alpha) = min_norm_alpha(zi, zn, ridge);
    let k = zn.len() as f64;
    // The largest t ≤ 1 with 1/k + t·α(z_j − z̄) ≥ 0 for every j.
    let t = zn
        .iter()
        .map(|z| alpha * (z - mean))
        .filter(|&d| d < 0.0)
        .map(|d| (1.0 / k) / -d)
        .fold(1.0f64, f64::min);
    for (wj, zj) in w.iter_mut().zip(zn) {
        *wj = 1.0 / k + t * alpha * (zj - mean);
    }
}

/// The mean of `zn` and the α of the minimum-norm weights (the KKT solution; the ridge keeps α
/// finite where every neighbour shares one depth).
pub(super) fn min_norm_alpha(zi: f64, zn: &[f64], ridge: f64) -> (f64, f64) {
    let k = zn.len() as f64;
    let mean = zn.iter().sum::<f64>() / k;
    let spread: f64 = zn.iter().map(|z| (z - mean) * (z - mean)).sum();
    let denom = spread + ridge;
    (
        mean,
        if denom > 0.0 {
            (zi - mean) / denom
        } else {
            0.0
        },
    )
}

/// W of A = I − W: every row holds its node's k neighbours and their weights (the diagonal 1
/// of A is implicit), in a fixed-stride layout, so rows are written in place in parallel and
/// need no row pointers.
///
/// Written here rather than with faer's sparse matrices: what CG needs is Aᵀ·(A·x), and with A
/// and its transpose as two CSR products every iteration read the graph twice and the solve
/// needed a transpose first; [`Graph::at_a`] reads each row once, computing (A·x)_i and
/// scattering A_iᵀ·(A·x)_i at once, in row blocks that no two threads scatter into at the same
/// time. Measured on the sample: docs/BENCHMARKS.md ("GDC").
pub(crate) struct Graph {
    pub(crate) n: usize,
    pub(crate) k: usize,
    pub(crate) cols: Vec<u32>,
    pub(crate) weights: Vec<f32>,
    /// Rows per block of [`Graph::at_a`]: more than twice the farthest column any row reaches
    /// from its own index, so blocks two apart scatter into disjoint ranges.
    pub(crate) block: usize,
}

impl Graph {
    pub(super) fn new(n: usize, k: usize, cols: Vec<u32>, weights: Vec<f32>) -> Graph {
        let span = cols
            .par_chunks(k.max(1))
            .enumerate()
            .map(|(i, row)| {
                row.iter()
                    .map(|&j| (j as usize).abs_diff(i))
                    .max()
                    .unwrap_or(0)
            })
            .max()
            .unwrap_or(0);
        Graph {
            n,
            k,
            cols,
            weights,
            block: (2 * span + 2).max(8192),
        }
    }

    /// out = Aᵀ·A·x. Rows go in blocks of [`Graph::block`]; the even blocks run in parallel,
    /// then the odd ones, each scattering into its own part of `out` (blocks two apart reach
    /// disjoint ranges). Every out_j sums its terms in the same order on every run and for any
    /// number of threads. f32 throughout: CG's vectors are f32 (see [`pcg`]).
    pub(super) fn at_a(&self, x: &[f32], out: &mut [f32]) {
        let k = self.k;
        out.par_iter_mut().for_each(|o| *o = 0.0);
        let blocks = self.n.div_ceil(self.block);
        let half = self.block / 2;
        for parity in 0..2 {
            // The scatter range of each block of this parity, carved out of `out` in order.
            let mut parts: Vec<(usize, &mut [f32], usize)> = Vec::new();
            let mut rest: &mut [f32] = out;
            let mut offset = 0usize;
            for b in (parity..blocks).step_by(2) {
                let start = b * self.block;
                let lo = start.saturating_sub(half);
                let hi = (start + self.block + half).min(self.n);
                let (_, tail) = std::mem::take(&mut rest).split_at_mut(lo - offset);
                let (mine, tail) = tail.split_at_mut(hi - lo);
                rest = tail;
                offset = hi;
                parts.push((b, mine, lo));
            }
            parts.into_par_iter().for_each(|(b, mine, lo)| {
                let rows = b * self.block..((b + 1) * self.block).min(self.n);
                let entries = rows.start * k..rows.end * k;
                let cols = self.cols[entries.clone()].chunks_exact(k);
                let wts = self.weights[entries].chunks_exact(k);
                for (i, (cols, wts)) in rows.zip(cols.zip(wts)) {
                    let mut wx = 0.0f32;
                    for (&j, &v) in cols.iter().zip(wts) {
                        wx += v * x[j as usize];
                    }
                    let t = x[i] - wx;
                    mine[i - lo] += t;
                    for (&j, &v) in cols.iter().zip(wts) {
                        mine[j as usize - lo] -= v * t;
                    }
                }
            });
        }
    }

    /// diag(Aᵀ·A)_j = Σ_i A_ij², in row order.
    pub(super) fn diag_at_a(&self) -> Vec<f64> {
        let mut d = vec![1.0; self.n];
        for (&j, &v) in self.cols.iter().zip(&self.weights) {
            d[j as usize] += v as f64 * v as f64;
        }
        d
    }
}
