//! The normal equations of Eq. 9 / Eq. 10 and their solve: the operator AᵀA restricted to the
//! free nodes plus the soft anchors' λ, its Jacobi preconditioner, and preconditioned CG.

use rayon::prelude::*;

use super::graph::Graph;
use super::select::Nodes;
use super::{GdcParams, GdcStats};

/// Eq. 9 with anchors and Eq. 10's expanded points as soft anchors (module docs of `gdc`):
/// minimise ‖A·y‖² + Σ λ_i (y_i − G_i)², λ = C / (1 − C), over every node but the fixed ones;
/// with no expanded point it is plain GDC. Returns y per node; the CG counts go into `stats`.
pub(crate) fn solve(graph: &Graph, nodes: &Nodes, p: &GdcParams, stats: &mut GdcStats) -> Vec<f64> {
    let (f, s, z) = (&nodes.f, &nodes.s, &nodes.z);
    let n = s.len();
    let mask: Vec<f32> = s
        .par_iter()
        .map(|&v| if v > 0.0 { 1.0 } else { 0.0 })
        .collect();
    let fixed: Vec<f32> = (0..n)
        .into_par_iter()
        .map(|i| if s[i] > 0.0 { 0.0 } else { f[i] as f32 })
        .collect();
    // λ and the target of each soft term: an expanded point's G (λ = C / (1 − C)); a point
    // with no hint its own D (λ = the leash).
    let (lambda, target): (Vec<f64>, Vec<f64>) = (0..n)
        .into_par_iter()
        .map(|i| {
            let v = s[i];
            if v > 0.0 && v < 1.0 {
                ((1.0 - v) / v, f[i] / (1.0 - v))
            } else if v >= 1.0 && p.leash > 0.0 {
                (p.leash, z[i])
            } else {
                (0.0, 0.0)
            }
        })
        .unzip();
    let mut ataf = vec![0.0f32; n];
    graph.at_a(&fixed, &mut ataf);
    let rhs: Vec<f32> = (0..n)
        .into_par_iter()
        .map(|i| (-(mask[i] * ataf[i]) as f64 + lambda[i] * target[i]) as f32)
        .collect();
    drop((ataf, target));
    let lambda: Vec<f32> = lambda.into_par_iter().map(|l| l as f32).collect();
    let op = Normal {
        a: graph,
        s: &mask,
        lambda: &lambda,
    };
    // Start from D, and at expanded points from the Eq. 3 blend C·G + (1 − C)·D.
    let mut x: Vec<f64> = (0..n)
        .into_par_iter()
        .map(|i| if s[i] > 0.0 { f[i] + s[i] * z[i] } else { 0.0 })
        .collect();
    let precond = jacobi(graph, &mask, &lambda);
    let (iters, rel, converged) = pcg(&op, &precond, &rhs, &mut x, p.tolerance, p.max_iters);
    stats.cg_iterations = iters;
    stats.cg_rel_residual = rel;
    stats.converged = converged;
    (0..n)
        .map(|i| fixed[i] as f64 + mask[i] as f64 * x[i])
        .collect()
}

/// The normal operator x ↦ S·Aᵀ·A·S·x + Λ·x of the correction, A = I − W, S the mask of the free
/// nodes, Λ the soft terms' weights.
struct Normal<'a> {
    pub(crate) a: &'a Graph,
    pub(crate) s: &'a [f32],
    /// The soft terms' weights λ (added as λ·x; 0 elsewhere).
    pub(crate) lambda: &'a [f32],
}

/// Elements per chunk of the parallel vector operations: partial sums are taken per chunk and
/// added in chunk order, so a correction gives the same result on every run and thread count.
const CHUNK: usize = 8192;

impl Normal<'_> {
    /// out = S·Aᵀ·A·S·x + Λ·x for an `x` that is 0 at the fixed nodes (where S is 0, so S·x = x;
    /// CG keeps its iterates and directions so); returns x·out.
    fn apply(&self, x: &[f32], out: &mut [f32]) -> f64 {
        self.a.at_a(x, out);
        let parts: Vec<f64> = out
            .par_chunks_mut(CHUNK)
            .zip(x.par_chunks(CHUNK))
            .zip(self.s.par_chunks(CHUNK).zip(self.lambda.par_chunks(CHUNK)))
            .map(|((o, x), (s, l))| {
                let mut xo = 0.0f64;
                for i in 0..o.len() {
                    o[i] = o[i] * s[i] + l[i] * x[i];
                    xo += x[i] as f64 * o[i] as f64;
                }
                xo
            })
            .collect();
        parts.iter().sum()
    }
}

/// A Jacobi preconditioner for [`Normal`]: 1 / (diag(Aᵀ·A) + λ) at the free nodes, 1 at the
/// fixed ones.
fn jacobi(a: &Graph, s: &[f32], lambda: &[f32]) -> Vec<f32> {
    a.diag_at_a()
        .into_iter()
        .zip(s.iter().zip(lambda))
        .map(|(d, (&s, &l))| {
            let d = d + l as f64;
            if s > 0.0 && d > 0.0 {
                (1.0 / d) as f32
            } else {
                1.0
            }
        })
        .collect()
}

/// a·b in parallel, accumulated in f64 and summed in a fixed order (fixed chunks, then in
/// sequence), so that a correction gives the same result on every run.
fn dot(a: &[f32], b: &[f32]) -> f64 {
    let parts: Vec<f64> = a
        .par_chunks(CHUNK)
        .zip(b.par_chunks(CHUNK))
        .map(|(x, y)| x.iter().zip(y).map(|(&x, &y)| x as f64 * y as f64).sum())
        .collect();
    parts.iter().sum()
}

/// Preconditioned conjugate gradient on `op` from `x` (0 at the fixed nodes, as `b` must be),
/// until ‖b − op·x‖ ≤ tol·‖b‖ or `max_iters`; returns (iterations, relative residual,
/// converged).
///
/// Mixed precision: the iterate `x` is f64; the residual, the directions and the products are
/// f32, with every dot product accumulated in f64. The products are bound by the graph's
/// gathers and scatters, and f32 vectors halve what they and the vector passes move
/// (docs/BENCHMARKS.md, "GDC"); f32's
/// 6e-8 relative rounding lies far below any tolerance CG is run to (5e-4 by default).
///
/// Written here rather than taken from faer: faer's `conjugate_gradient` is a block method for
/// several right-hand sides whose per-iteration dense k×k products (gemm packing, its thread
/// barrier) cost as much per iteration as the operator itself on the sample's graph; this loop is the textbook algorithm, its vector updates fused into two passes per
/// iteration (the vectors do not fit in cache together with the graph).
fn pcg(
    op: &Normal,
    precond: &[f32],
    b: &[f32],
    x: &mut [f64],
    tol: f64,
    max_iters: usize,
) -> (usize, f64, bool) {
    let n = b.len();
    let b_norm = dot(b, b).sqrt();
    if b_norm == 0.0 {
        return (0, 0.0, true);
    }
    let mut q = vec![0.0f32; n];
    let x0: Vec<f32> = x.par_iter().map(|&v| v as f32).collect();
    op.apply(&x0, &mut q);
    drop(x0);
    let mut r: Vec<f32> = b.par_iter().zip(q.par_iter()).map(|(b, q)| b - q).collect();
    let mut p: Vec<f32> = r
        .par_iter()
        .zip(precond.par_iter())
        .map(|(r, m)| r * m)
        .collect();
    let mut rz = dot(&r, &p);
    let mut rel = dot(&r, &r).sqrt() / b_norm;
    for it in 0..max_iters {
        if rel <= tol {
            return (it, rel, true);
        }
        let pq = op.apply(&p, &mut q);
        if pq <= 0.0 || !pq.is_finite() {
            // Only a zero direction (the fixed points' rows) gives this: nothing left to move.
            return (it, rel, false);
        }
        let alpha = rz / pq;
        // x += α·p, r −= α·q, with r·r and r·z (z = M·r) in the same pass.
        let parts: Vec<(f64, f64)> = x
            .par_chunks_mut(CHUNK)
            .zip(r.par_chunks_mut(CHUNK))
            .zip(p.par_chunks(CHUNK).zip(q.par_chunks(CHUNK)))
            .zip(precond.par_chunks(CHUNK))
            .map(|(((xs, rs), (ps, qs)), ms)| {
                let (mut rr, mut rzs) = (0.0f64, 0.0f64);
                for i in 0..xs.len() {
                    xs[i] += alpha * ps[i] as f64;
                    let ri = (rs[i] as f64 - alpha * qs[i] as f64) as f32;
                    rs[i] = ri;
                    rr += ri as f64 * ri as f64;
                    rzs += ri as f64 * (ri * ms[i]) as f64;
                }
                (rr, rzs)
            })
            .collect();
        let (rr, rz_new) = parts
            .iter()
            .fold((0.0, 0.0), |(a, b), &(c, d)| (a + c, b + d));
        rel = rr.sqrt() / b_norm;
        let beta = (rz_new / rz) as f32;
        rz = rz_new;
        // p = M·r + β·p.
        p.par_iter_mut()
            .zip(r.par_iter().zip(precond.par_iter()))
            .for_each(|(p, (r, m))| *p = r * m + beta * *p);
    }
    (max_iters, rel, rel <= tol)
}
