//! Guidance in 3D: graph-based depth correction (GDC, You et al., "Pseudo-LiDAR++", ICLR 2020;
//! paper Eq. 8–9) and its S³ form (Eq. 10).
//!
//! 1. Every pixel of the base depth D inside the depth range is back-projected with the
//!    calibration (integer pixel coordinates, as the official `gdc/gdc.py` does).
//! 2. A kNN graph over the 3D points (k = 10, self excluded): the k nearest in 3D among the nodes
//!    of an 11 × 7 image window around each pixel (a dense map samples each surface on the pixel
//!    grid), the global k-d tree (`kiddo`) only where a window holds fewer than k nodes.
//! 3. Reconstruction weights per point (Eq. 8): the minimum-norm w with Σw = 1 and w·z_N = z_i
//!    on the neighbours' depths — the KKT system `gdc.py` solves per point with `np.linalg.solve`.
//!    Its solution is w = 1/k + α(z_N − z̄), α = (z_i − z̄)/Σ(z_j − z̄)², so we compute it in closed
//!    form. The ridge `ridge` is added to that denominator: it keeps the weights finite where all k
//!    neighbours share one depth (quantised estimates), a case that makes the reference's system
//!    singular and stops it. Where z_i lies outside its neighbours' range (a noisy D has many
//!    such points) those weights extrapolate, some negative and large, and the correction
//!    overshoots; α is shrunk until no weight is negative ([`reconstruction_weights`]), so each point is a
//!    convex combination of its neighbours. Measured on the sample (`docs/BENCHMARKS.md`): raw
//!    15 % Avg 0.542 → 0.518 px, 32 exact scan lines 1.298 → 1.211 px, half the CG iterations.
//!    Stored as f32, as are CG's products and vectors (its iterate and sums excepted; [`pcg`]).
//! 4. The correction (Eq. 9): Z' = argmin ‖(I − W)Z'‖² with the hint points fixed, by
//!    Jacobi-preconditioned conjugate gradient on the normal equations (mixed f32 / f64),
//!    starting from D; with a leash λ₀ Σ (Z' − D)² over the points without a hint
//!    (`--gdc-leash`, default 0.001; 0 is Eq. 9 as published). Why: Eq. 9 spreads a hint's
//!    correction to every point the graph connects, and the graph is built on D. A hint where
//!    D is wrong (a fattened edge, an occlusion) sits in the graph among the neighbours D gave
//!    it — the wrong surface — and drags them along: with 32 exact scan lines on the sample,
//!    78 % of the pixels GDC made wrong by > 3 px lie within 3 px of a GT depth edge, 1–7 rows
//!    from the nearest line, and had moved 8 px on average from a D that was right (0.48 px).
//!    The leash lets a correction fade with graph distance from its hints.
//! 5. The drag itself is cut where the hints say so (`--gdc-relocate`, default 0.2): an anchor
//!    whose hint is more than that fraction of D away from D, while most of the ten or so
//!    anchors nearest to it in the image (within 32 px) agree with D, enters the graph at its
//!    hint depth — its neighbours are found and its weights fitted there, on the surface it lies
//!    on — so it no longer pulls the points of the surface D gave it. Where most nearby anchors
//!    disagree with D, D is what is wrong there (an occluded or mismatched region), and the
//!    anchor stays at D so that its correction spreads. Relocating every far anchor regardless
//!    cost Avg wherever hints are dense (sample, 15 %: 0.515 → 0.803 px at 0.25), because its
//!    wrong-D neighbours then keep their error; with the vote, the sample's 32 exact scan lines
//!    give 1.072 px / 5.41 % against the base's 1.206 / 5.54 (1.111 / 5.80 without relocation).
//!
//! S³-GDC (Eq. 10) writes every node as y = C'·G_exp + (1 − C')·Z' with C' = 1 at raw points,
//! C at expanded points and 0 elsewhere, and minimises ‖(I − W)y‖² over Z'. Taken literally y is
//! unconstrained wherever C' < 1, so its exact minimiser keeps only the C' = 1 points, and what
//! the expansion changed was only where CG stopped (1 452 iterations on the sample, 15 s). We
//! solve the reading the paper gives in words — "Z' is interpolated to the suggested value
//! G_exp with confidence C": expanded points are soft anchors,
//! y = argmin ‖(I − W)y‖² + Σ λ_i (y_i − G_i)², λ_i = C_i / (1 − C_i), raw points fixed.
//! C → 1 is a fixed point, C → 0 plain GDC, and the system is as well conditioned as GDC's
//! (8 iterations for ad-hoc's expansion on the sample); CG starts from the Eq. 3 blend.
//!
//! Defaults from the official implementation (`mileyan/Pseudo_Lidar_V2`, `gdc/gdc.py` and
//! `gdc/main_batch.py`): k = 10; W_tol = 1e-5 (used here as the ridge, in m²); CG relative
//! tolerance 5e-4 (`--recon_tol`); depth range 1 < z < 80 m (`filter_mask`); hints farther than
//! 2 m of depth from the prediction are dropped (the gate); every hint pixel gets its hint value
//! in the output. Not taken: the KITTI road box on x/y and the pitch/grid subsampling, which suit
//! only a car-mounted camera (the subsampling is the reference's speed-up, not part of Eq. 9).

use std::num::NonZero;
use std::time::Instant;

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::{Guidance, GuidanceId, GuidanceInfo, Guided, Input, Requires};
use crate::registry::Params;
use crate::scene::geometry::back_project;
use crate::scene::geometry::{calib_3d, depth_of, repr_to_disparity};
use crate::scene::{Calib, Representation};
use crate::{Error, Map, Result};

pub const ID: GuidanceId = GuidanceId::declare("gdc");

/// `gdc`'s declaration: graph-based depth correction in 3D (GDC, Eq. 8–9) for the raw signal,
/// S³-GDC (Eq. 10) for an expansion.
pub struct GdcGuidance;
pub static GUIDANCE: GdcGuidance = GdcGuidance;

/// What a GDC run reports.
#[derive(Serialize)]
struct GdcRun<'a> {
    /// What the correction did (graph size, anchors, CG iterations).
    gdc: &'a GdcStats,
}

impl Guidance for GdcGuidance {
    type Params = GdcParams;
    fn info(&self) -> GuidanceInfo {
        GuidanceInfo {
            id: ID,
            label: "GDC",
            help: "Graph-based depth correction in 3D (GDC, Eq. 8–9) for the raw signal, S³-GDC \
                   (Eq. 10) for an expansion; needs a base estimate and a calibration",
            requires: Requires {
                base: true,
                calib_3d: true,
                ..Requires::default()
            },
            corrects_base: true,
        }
    }
    /// GDC on the base D, in depth, back in the scene's representation.
    #[cfg(feature = "gui")]
    fn controls(&self, ui: &mut eframe::egui::Ui, p: &mut GdcParams) {
        use eframe::egui::Slider;
        ui.add(Slider::new(&mut p.k, 1..=40).text("GDC k (neighbours)"));
        ui.add(Slider::new(&mut p.gate, 0.0..=10.0).text("GDC gate"));
        ui.add(Slider::new(&mut p.max_depth, 5.0..=200.0).text("GDC max depth (m)"));
        ui.add(Slider::new(&mut p.relocate, 0.0..=1.0).text("GDC relocate"));
        ui.add(
            Slider::new(&mut p.leash, 0.0..=0.1)
                .logarithmic(true)
                .text("GDC leash"),
        );
    }
    fn apply(&self, input: &Input, p: &GdcParams) -> Result<Guided> {
        let what = "guidance gdc";
        let scene = input.scene;
        let calib = calib_3d(scene).ok_or_else(|| Error::input(what, "no calibration"))?;
        let base = input.base(ID)?;
        let to_depth = |m: &Map| depth_of(scene, m).unwrap_or_else(|| m.clone());
        let hints = to_depth(&input.expanded.value);
        let (depth, stats) = correct(
            &to_depth(base),
            &Hints {
                depth: &hints,
                confidence: &input.expanded.confidence,
            },
            &input.signal.mask(),
            calib,
            p,
        )?;
        let out = match scene.representation {
            Representation::Depth => depth,
            Representation::Disparity => {
                repr_to_disparity(&depth, Representation::Depth, Some(calib))
                    .ok_or_else(|| Error::input(what, "no calibration"))?
            }
        };
        Ok(Guided::with_stats(out, &GdcRun { gdc: &stats }))
    }
}

/// GDC settings (defaults: the official implementation's, see the module docs).
#[derive(clap::Args, Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct GdcParams {
    /// GDC: neighbours per 3D point.
    #[arg(id = "gdc_k", long = "gdc-k", default_value_t = 10)]
    pub k: usize,
    /// Ridge in the weight solve, m².
    #[arg(skip = 1e-5)]
    pub ridge: f64,
    /// GDC: conjugate-gradient relative tolerance.
    #[arg(id = "gdc_tol", long = "gdc-tol", default_value_t = 5e-4)]
    pub tolerance: f64,
    /// CG iteration cap.
    #[arg(skip = 2000usize)]
    pub max_iters: usize,
    /// Depth range of the points that enter the graph, m.
    #[arg(skip = 1.0)]
    pub min_depth: f32,
    /// GDC: only points of D nearer than this enter the graph (m).
    #[arg(id = "gdc_max_depth", long = "gdc-max-depth", default_value_t = 80.0)]
    pub max_depth: f32,
    /// GDC: hints farther than this from D are dropped (m of depth).
    #[arg(id = "gdc_gate", long = "gdc-gate", default_value_t = 2.0)]
    pub gate: f32,
    /// GDC: weight of a point's pull back to its own D where no hint is (a leash, λ₀ in
    /// ‖(I − W)Z'‖² + λ₀ Σ (Z' − D)²): corrections fade with graph distance from the hints
    /// instead of reaching every point the graph connects. 0: Eq. 9 as published.
    #[serde(default = "default_leash")]
    #[arg(id = "gdc_leash", long = "gdc-leash", default_value_t = DEFAULT_LEASH)]
    pub leash: f64,
    /// GDC: an anchor whose hint differs from D by more than this fraction of D, where most of
    /// the ten or so anchors nearest to it in the image agree with D, enters the graph at its
    /// hint depth (its neighbours found and its weights fitted there) instead of among the
    /// points of the surface D wrongly gave it. 0: every anchor at D (Eq. 9 as published).
    #[serde(default = "default_relocate")]
    #[arg(id = "gdc_relocate", long = "gdc-relocate", default_value_t = DEFAULT_RELOCATE)]
    pub relocate: f32,
}

/// See [`GdcParams::leash`]. Chosen on the training scenes only (Middlebury 2001–2003, 4
/// scenes × `lines:16`, `lines:32`, `uniform:0.15`, `uniform:0.02`; grid 0, 0.001, 0.003, 0.01,
/// 0.03; docs/BENCHMARKS.md): the smallest value with which GDC raises neither Avg nor bad-3 over
/// the base in any of the 16 cases (0 raises cones' bad-3 at `lines:16`, 6.45 → 6.68 %).
pub const DEFAULT_LEASH: f64 = 0.001;

fn default_leash() -> f64 {
    DEFAULT_LEASH
}

/// See [`GdcParams::relocate`]. Chosen on the training scenes only (the same 16 cases as the
/// leash; grid 0, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.4, 0.5;
/// `bench/results/gdc_relocate_grid.txt`): the value with the lowest mean ratio of GDC's bad-3 to the base's (0.790 against 0.801 with
/// none); its mean Avg ratio is within 0.001 of the lowest (0.15's), and it raises neither Avg
/// nor bad-3 over the base, nor bad-3 over no relocation, in any of the 16.
pub const DEFAULT_RELOCATE: f32 = 0.2;

fn default_relocate() -> f32 {
    DEFAULT_RELOCATE
}

impl Default for GdcParams {
    fn default() -> Self {
        GdcParams {
            k: 10,
            ridge: 1e-5,
            tolerance: 5e-4,
            max_iters: 2000,
            min_depth: 1.0,
            max_depth: 80.0,
            gate: 2.0,
            leash: DEFAULT_LEASH,
            relocate: DEFAULT_RELOCATE,
        }
    }
}

impl Params for GdcParams {
    fn validate(&self) -> Result<()> {
        if !(1..=MAX_K).contains(&self.k) {
            return Err(Error::param(
                "gdc_k",
                format!("must be 1..{MAX_K}, got {}", self.k),
            ));
        }
        if !(self.tolerance > 0.0 && self.tolerance < 1.0) {
            return Err(Error::param(
                "gdc_tol",
                format!("must be in (0, 1), got {}", self.tolerance),
            ));
        }
        if !(self.ridge >= 0.0 && self.ridge.is_finite()) {
            return Err(Error::input("gdc ridge", "must be ≥ 0"));
        }
        if !(self.min_depth >= 0.0 && self.max_depth > self.min_depth) {
            return Err(Error::param(
                "gdc_max_depth",
                format!(
                    "needs 0 ≤ min < max, got {}..{}",
                    self.min_depth, self.max_depth
                ),
            ));
        }
        if !(self.gate > 0.0) {
            return Err(Error::param("gdc_gate", "must be > 0"));
        }
        if !(self.leash >= 0.0 && self.leash.is_finite()) {
            return Err(Error::param("gdc_leash", "must be a number ≥ 0"));
        }
        if !(self.relocate >= 0.0 && self.relocate.is_finite()) {
            return Err(Error::param("gdc_relocate", "must be a number ≥ 0"));
        }
        Ok(())
    }
}

/// What a correction did.
#[derive(Clone, Debug, Default, Serialize, PartialEq)]
pub struct GdcStats {
    /// Neighbours per point in the graph (the `k` it ran with).
    pub k: usize,
    /// Points in the graph.
    pub points: usize,
    /// Points fixed to their hint (C' = 1).
    pub anchors: usize,
    /// Expanded points entering with 0 < C' < 1.
    pub soft: usize,
    /// Hints dropped by the gate.
    pub gated: usize,
    /// Anchors that entered the graph at their hint depth ([`GdcParams::relocate`]).
    pub relocated: usize,
    pub cg_iterations: usize,
    pub cg_rel_residual: f64,
    /// False where CG stopped at the iteration cap.
    pub converged: bool,
    pub graph_ms: f64,
    pub solve_ms: f64,
}

/// Depth hints for the correction: values in metres with their C' (1 = fixed).
pub struct Hints<'a> {
    pub depth: &'a Map,
    pub confidence: &'a Map,
}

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
fn min_norm_alpha(zi: f64, zn: &[f64], ridge: f64) -> (f64, f64) {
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
struct Graph {
    n: usize,
    k: usize,
    cols: Vec<u32>,
    weights: Vec<f32>,
    /// Rows per block of [`Graph::at_a`]: more than twice the farthest column any row reaches
    /// from its own index, so blocks two apart scatter into disjoint ranges.
    block: usize,
}

impl Graph {
    fn new(n: usize, k: usize, cols: Vec<u32>, weights: Vec<f32>) -> Graph {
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
    fn at_a(&self, x: &[f32], out: &mut [f32]) {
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
    fn diag_at_a(&self) -> Vec<f64> {
        let mut d = vec![1.0; self.n];
        for (&j, &v) in self.cols.iter().zip(&self.weights) {
            d[j as usize] += v as f64 * v as f64;
        }
        d
    }
}

/// The normal operator x ↦ S·Aᵀ·A·S·x + Λ·x of the correction, A = I − W, S the mask of the free
/// nodes, Λ the soft terms' weights.
struct Normal<'a> {
    a: &'a Graph,
    s: &'a [f32],
    /// The soft terms' weights λ (added as λ·x; 0 elsewhere).
    lambda: &'a [f32],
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
/// gathers and scatters, and f32 vectors halve what they and the vector passes move (the
/// product alone: 2.7 against 3.4 ms on a 370 k-node graph, docs/BENCHMARKS.md "GDC"); f32's
/// 6e-8 relative rounding lies far below any tolerance CG is run to (5e-4 by default).
///
/// Written here rather than taken from faer: faer's `conjugate_gradient` is a block method for
/// several right-hand sides whose per-iteration dense k×k products (gemm packing, its thread
/// barrier) cost ~9 ms per iteration on a 370 k-point system here, as much as the operator
/// itself; this loop is the textbook algorithm, its vector updates fused into two passes per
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

/// Corrects `base` (depth, m) with `hints`; returns the corrected depth map and statistics.
/// `raw[i]` marks the pixels of the sparse signal itself (C' = 1 there whatever `confidence`
/// says).
pub fn correct(
    base: &Map,
    hints: &Hints,
    raw: &[bool],
    calib: &Calib,
    p: &GdcParams,
) -> Result<(Map, GdcStats)> {
    p.validate()?;
    let (w, h) = (base.width, base.height);
    if (hints.depth.width, hints.depth.height) != (w, h)
        || (hints.confidence.width, hints.confidence.height) != (w, h)
        || raw.len() != w * h
    {
        return Err(Error::input("gdc", "hint and base sizes differ"));
    }
    if !(calib.focal_px > 0.0) {
        return Err(Error::input("calibration", "GDC needs a focal length"));
    }
    let t0 = Instant::now();
    let mut stats = GdcStats {
        k: p.k,
        ..GdcStats::default()
    };

    // Nodes: base pixels in the depth range.
    let pixels: Vec<usize> = (0..w * h)
        .filter(|&i| {
            let z = base.data[i];
            z.is_finite() && z > p.min_depth && z < p.max_depth
        })
        .collect();
    let n = pixels.len();
    stats.points = n;
    let mut out = base.clone();
    let k = p.k;
    if n <= k {
        // Too few points for a graph: only the hints are written.
        write_hints(&mut out, hints, raw);
        return Ok((out, stats));
    }
    // C' per node, the fixed part f = C'·G and the scale s = 1 − C'.
    let mut f = vec![0.0f64; n];
    let mut s = vec![1.0f64; n];
    for (node, &i) in pixels.iter().enumerate() {
        let g = hints.depth.data[i];
        let c = if raw[i] {
            1.0
        } else {
            hints.confidence.data[i].clamp(0.0, 1.0)
        };
        if !g.is_finite() || !(c > 0.0) {
            continue;
        }
        if (g - base.data[i]).abs() >= p.gate {
            stats.gated += 1;
            continue;
        }
        let c = c as f64;
        if c >= 1.0 - 1e-6 {
            stats.anchors += 1;
            f[node] = g as f64;
            s[node] = 0.0;
        } else {
            stats.soft += 1;
            f[node] = c * g as f64;
            s[node] = 1.0 - c;
        }
    }
    let z: Vec<f64> = pixels.iter().map(|&i| base.data[i] as f64).collect();
    // The depth each node enters the graph with: D, or an anchor's hint where the hint is far
    // from D and most of the anchors nearest to it in the image agree with D
    // ([`GdcParams::relocate`], [`anchors_agree`]).
    let far = |node: usize| {
        p.relocate > 0.0
            && s[node] == 0.0
            && (f[node] - z[node]).abs() > p.relocate as f64 * z[node]
    };
    // Per pixel: +1 an anchor that agrees with D, −1 one far from it, 0 no anchor.
    let mut vote = vec![0i8; w * h];
    for (node, &i) in pixels.iter().enumerate() {
        if s[node] == 0.0 {
            vote[i] = if far(node) { -1 } else { 1 };
        }
    }
    let zg: Vec<f64> = (0..n)
        .map(|node| {
            if !far(node) {
                return z[node];
            }
            if anchors_agree(&vote, w, h, pixels[node]) {
                stats.relocated += 1;
                f[node]
            } else {
                z[node]
            }
        })
        .collect();
    drop(vote);
    let pts: Vec<[f32; 3]> = pixels
        .iter()
        .zip(&zg)
        .map(|(&i, &zi)| {
            let q = back_project(calib, (i % w) as f64, (i / w) as f64, zi);
            [q[0] as f32, q[1] as f32, q[2] as f32]
        })
        .collect();
    // Every pixel's 3D point (x, y and z planes; NaN where it is no node) and node index
    // (u32::MAX: none), on the image grid, for the image-window neighbour search.
    let mut planes = [
        vec![f32::NAN; w * h],
        vec![f32::NAN; w * h],
        vec![f32::NAN; w * h],
    ];
    let mut node_of = vec![u32::MAX; w * h];
    for (node, &i) in pixels.iter().enumerate() {
        node_of[i] = node as u32;
        for (plane, &c) in planes.iter_mut().zip(&pts[node]) {
            plane[i] = c;
        }
    }
    // The global k-d tree, built only if some node's window holds fewer than k nodes.
    let tree: std::sync::OnceLock<ImmutableKdTree<f32, 3>> = std::sync::OnceLock::new();
    let qty = NonZero::new(k + 1).unwrap_or(NonZero::<usize>::MIN);
    let grid = Grid {
        w,
        h,
        node_of: &node_of,
        xyz: [&planes[0], &planes[1], &planes[2]],
    };

    if n * (k + 1) >= u32::MAX as usize || w * h >= u32::MAX as usize {
        return Err(Error::input(
            "gdc",
            format!("{n} points of a {w}x{h} image are too many for one graph"),
        ));
    }
    // Rows of W: the k neighbours and their weights; every row has k entries, so the rows are
    // written in place, in parallel.
    let mut col_idx = vec![0u32; n * k];
    // The weights are stored as f32: half the memory and the memory traffic of each product,
    // far below the CG tolerance in precision.
    let mut vals = vec![0.0f32; n * k];
    let short = std::sync::atomic::AtomicBool::new(false);
    // Nodes go in runs of LANES: a run of consecutive pixels on one row, their windows inside
    // the image, is searched at once where the CPU has AVX2 ([`Grid::nearest_lanes`]); any
    // other node alone.
    let lanes = Grid::lanes(k);
    col_idx
        .par_chunks_mut(LANES * k)
        .zip(vals.par_chunks_mut(LANES * k))
        .enumerate()
        .for_each(|(run, (cols, vs))| {
            // Per node: fixed-size buffers on the stack (k ≤ 64), no allocation.
            let first = run * LANES;
            let nodes = first..first + cols.len() / k;
            let mut idx = [[0u32; MAX_K]; LANES];
            let found = match lanes {
                Some(search) if grid.is_run(&pixels[nodes.clone()]) => {
                    search(&grid, pixels[first], &mut idx)
                }
                _ => {
                    let mut found = [false; LANES];
                    for ((f, out), &pixel) in
                        found.iter_mut().zip(&mut idx).zip(&pixels[nodes.clone()])
                    {
                        *f = grid.nearest(pixel, k, out);
                    }
                    found
                }
            };
            for (((i, idx), found), (cols, vs)) in nodes
                .zip(&mut idx)
                .zip(found)
                .zip(cols.chunks_exact_mut(k).zip(vs.chunks_exact_mut(k)))
            {
                if !found {
                    let tree = tree.get_or_init(|| ImmutableKdTree::new_from_slice(&pts));
                    let nn = tree.nearest_n::<SquaredEuclidean>(&pts[i], qty);
                    let mut found: Vec<u32> = nn.iter().map(|m| m.item as u32).collect();
                    // Self is excluded; where duplicates hide it, the farthest neighbour goes.
                    match found.iter().position(|&j| j as usize == i) {
                        Some(pos) => {
                            found.remove(pos);
                        }
                        None => {
                            found.pop();
                        }
                    }
                    if found.len() < k {
                        short.store(true, std::sync::atomic::Ordering::Relaxed);
                        return;
                    }
                    idx[..k].copy_from_slice(&found[..k]);
                }
                let mut zn = [0.0f64; MAX_K];
                for (zj, &j) in zn.iter_mut().zip(&idx[..k]) {
                    *zj = zg[j as usize];
                }
                let mut wts = [0.0f64; MAX_K];
                reconstruction_weights(zg[i], &zn[..k], p.ridge, &mut wts[..k]);
                cols.copy_from_slice(&idx[..k]);
                for (v, &wj) in vs.iter_mut().zip(&wts[..k]) {
                    *v = wj as f32;
                }
            }
        });
    if short.load(std::sync::atomic::Ordering::Relaxed) {
        return Err(Error::input(
            "gdc",
            "the kNN search returned too few neighbours",
        ));
    }
    let graph = Graph::new(n, k, col_idx, vals);

    stats.graph_ms = t0.elapsed().as_secs_f64() * 1e3;

    let t1 = Instant::now();
    // Eq. 9 with anchors and Eq. 10's expanded points as soft anchors (module docs): minimise
    // ‖A·y‖² + Σ λ_i (y_i − G_i)², λ = C / (1 − C), over every node but the fixed ones; with
    // no expanded point it is plain GDC.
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
        a: &graph,
        s: &mask,
        lambda: &lambda,
    };
    // Start from D, and at expanded points from the Eq. 3 blend C·G + (1 − C)·D.
    let mut x: Vec<f64> = (0..n)
        .into_par_iter()
        .map(|i| if s[i] > 0.0 { f[i] + s[i] * z[i] } else { 0.0 })
        .collect();
    let precond = jacobi(&graph, &mask, &lambda);
    let (iters, rel, converged) = pcg(&op, &precond, &rhs, &mut x, p.tolerance, p.max_iters);
    stats.cg_iterations = iters;
    stats.cg_rel_residual = rel;
    stats.converged = converged;
    stats.solve_ms = t1.elapsed().as_secs_f64() * 1e3;

    for (node, &i) in pixels.iter().enumerate() {
        let y = fixed[node] as f64 + mask[node] as f64 * x[node];
        out.data[i] = if y.is_finite() && y > 0.0 {
            y as f32
        } else {
            base.data[i]
        };
    }
    write_hints(&mut out, hints, raw);
    Ok((out, stats))
}

/// How many anchors nearest in the image vote on whether D is right around a far anchor.
const VOTERS: usize = 10;

/// How far (pixels, Chebyshev) the vote looks for them.
const VOTE_RADIUS: usize = 32;

/// Whether more of the [`VOTERS`] other anchors nearest to `pixel` in the image (rings of
/// growing Chebyshev radius, whole rings, up to [`VOTE_RADIUS`]) agree with D (+1 in `vote`)
/// than are far from it (−1).
fn anchors_agree(vote: &[i8], w: usize, h: usize, pixel: usize) -> bool {
    let (x, y) = ((pixel % w) as isize, (pixel / w) as isize);
    let at = |xx: isize, yy: isize| -> i8 {
        if xx >= 0 && yy >= 0 && (xx as usize) < w && (yy as usize) < h {
            vote[yy as usize * w + xx as usize]
        } else {
            0
        }
    };
    let (mut seen, mut sum) = (0usize, 0i32);
    for r in 1..=VOTE_RADIUS as isize {
        let ring = (-r..=r)
            .flat_map(|d| [at(x + d, y - r), at(x + d, y + r)])
            .chain((1 - r..r).flat_map(|d| [at(x - r, y + d), at(x + r, y + d)]));
        for v in ring.filter(|&v| v != 0) {
            seen += 1;
            sum += v as i32;
        }
        if seen >= VOTERS {
            break;
        }
    }
    sum > 0
}

/// Half-width and half-height of the image window searched for a node's neighbours.
const WINDOW: (usize, usize) = (5, 3);

/// Pixels in that window.
const WINDOW_NODES: usize = (2 * WINDOW.0 + 1) * (2 * WINDOW.1 + 1);

/// The largest k ([`GdcParams::validate`]): the per-node buffers are this long.
const MAX_K: usize = 64;

/// The nodes on the image grid, for the neighbour search.
struct Grid<'a> {
    w: usize,
    h: usize,
    /// Node of every pixel (u32::MAX: none).
    node_of: &'a [u32],
    /// The x, y and z planes of every pixel's 3D point (NaN where it is no node).
    xyz: [&'a [f32]; 3],
}

/// The squared distance of `p` from `q`: the one formula of both window searches, so that they
/// see the same bits.
#[inline(always)]
fn squared_distance(q: &[f32; 3], p: [f32; 3]) -> f32 {
    (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)
}

/// Nodes per run of [`Grid::nearest_lanes`]: four 64-bit keys fill an AVX2 register.
const LANES: usize = 4;

/// A search of [`LANES`] nodes at once ([`Grid::lanes`]).
type LaneSearch = fn(&Grid, usize, &mut [[u32; MAX_K]; LANES]) -> [bool; LANES];

impl Grid<'_> {
    /// The k nodes nearest in 3D to the node at `pixel` among the nodes in an 11 × 7 image
    /// window around it (self excluded; ties by node index), written into `out[..k]` nearest
    /// first; false when the window holds fewer than k. A dense depth map samples each surface
    /// on the pixel grid, so a point's nearest 3D neighbours are its image neighbours: measured
    /// on the sample and KITTI 000046, this gives the global k-d tree's accuracy
    /// (docs/BENCHMARKS.md) at a fraction of its time.
    ///
    /// Every pixel of the window is one integer key: the squared distance's bits (a
    /// non-negative f32 orders as its bits do) over the pixel index, u64::MAX where there is no
    /// node or it is the node itself. The k smallest keys are the k nearest nodes, ties to the
    /// lower pixel, which is the lower node. For the default k they are kept by a branchless
    /// chain of compare-exchanges ([`Grid::nearest_chain`]); any other k selects.
    fn nearest(&self, pixel: usize, k: usize, out: &mut [u32; MAX_K]) -> bool {
        match k {
            10 => self.nearest_chain::<10>(pixel, out),
            _ => self.nearest_select(pixel, k, out),
        }
    }

    /// The keys of `pixel`'s window in row order and how many pixels it holds (fewer where the
    /// image border clips it; u64::MAX after them).
    fn window_keys(&self, pixel: usize) -> ([u64; WINDOW_NODES], usize) {
        let mut keys = [u64::MAX; WINDOW_NODES];
        let mut m = 0;
        let (rx, ry) = WINDOW;
        let (x, y) = (pixel % self.w, pixel / self.w);
        let q = self.xyz.map(|c| c[pixel]);
        let (x0, x1) = (x.saturating_sub(rx), (x + rx + 1).min(self.w));
        for yy in y.saturating_sub(ry)..(y + ry + 1).min(self.h) {
            for j in yy * self.w + x0..yy * self.w + x1 {
                let d = squared_distance(&q, self.xyz.map(|c| c[j]));
                keys[m] = if d.is_nan() || j == pixel {
                    u64::MAX
                } else {
                    ((d.to_bits() as u64) << 32) | j as u64
                };
                m += 1;
            }
        }
        (keys, m)
    }

    /// [`Grid::nearest`] for a k known when compiling: the K smallest keys so far, ascending,
    /// and each new key passed down the list by min / max, without a branch. A quickselect over
    /// the 77 keys mispredicts about every other comparison; measured here this chain takes a
    /// third of its time (docs/BENCHMARKS.md, "GDC").
    fn nearest_chain<const K: usize>(&self, pixel: usize, out: &mut [u32; MAX_K]) -> bool {
        let (keys, _) = self.window_keys(pixel);
        let mut best = [u64::MAX; K];
        for &key in &keys {
            let mut key = key;
            for b in best.iter_mut() {
                let lo = (*b).min(key);
                key = (*b).max(key);
                *b = lo;
            }
        }
        self.write_nodes(&best, out)
    }

    /// The search of [`LANES`] nodes at once for this k on this CPU, if there is one: k = 10
    /// with AVX2. Elsewhere the lanes would compile to scalar code no faster than one node at a
    /// time.
    fn lanes(k: usize) -> Option<LaneSearch> {
        #[cfg(target_arch = "x86_64")]
        if k == 10 && crate::stereo::kernels::has_avx2() {
            return Some(|grid, pixel, out| {
                // SAFETY: chosen only where `has_avx2()` found the CPU supports AVX2.
                let best = unsafe { grid.nearest_lanes_avx2(pixel) };
                grid.write_lanes(&best, out)
            });
        }
        let _ = k;
        None
    }

    /// True when `pixels` are [`LANES`] consecutive pixels of one row whose windows all lie
    /// inside the image.
    fn is_run(&self, pixels: &[usize]) -> bool {
        let (rx, ry) = WINDOW;
        let (Some(&first), Some(&last)) = (pixels.first(), pixels.last()) else {
            return false;
        };
        let (x, y) = (first % self.w, first / self.w);
        pixels.len() == LANES
            && last == first + LANES - 1
            && x >= rx
            && x + LANES - 1 + rx < self.w
            && y >= ry
            && y + ry < self.h
    }

    /// [`Grid::nearest_chain`] for the [`LANES`] pixels `pixel..pixel + LANES` of a run
    /// ([`Grid::is_run`]) at once: the same keys (as i64: every node's key is below 2⁶³,
    /// i64::MAX stands for u64::MAX) through the same chain, lane beside lane, so that the
    /// compiler turns each step into vector instructions across the lanes. The node itself,
    /// the window's centre, is left out. Measured: the window keys and chain of the sample's
    /// 370 k nodes in 29 against 73 ms (docs/BENCHMARKS.md "GDC").
    #[inline(always)]
    fn nearest_lanes<const K: usize>(&self, pixel: usize) -> [[i64; LANES]; K] {
        let (rx, ry) = WINDOW;
        let mut q = [[0.0f32; 3]; LANES];
        for (l, q) in q.iter_mut().enumerate() {
            *q = self.xyz.map(|c| c[pixel + l]);
        }
        let mut best = [[i64::MAX; LANES]; K];
        for yy in pixel / self.w - ry..=pixel / self.w + ry {
            let row = yy * self.w + pixel % self.w - rx;
            for j in row..=row + 2 * rx {
                if j == pixel {
                    continue;
                }
                let [xs, ys, zs] = self.xyz.map(|c| &c[j..j + LANES]);
                let mut key = [0i64; LANES];
                for (l, key) in key.iter_mut().enumerate() {
                    let d = squared_distance(&q[l], [xs[l], ys[l], zs[l]]);
                    *key = if d.is_nan() {
                        i64::MAX
                    } else {
                        ((d.to_bits() as i64) << 32) | (j + l) as i64
                    };
                }
                for b in best.iter_mut() {
                    for (b, key) in b.iter_mut().zip(key.iter_mut()) {
                        let lo = (*b).min(*key);
                        *key = (*b).max(*key);
                        *b = lo;
                    }
                }
            }
        }
        best
    }

    /// [`Grid::nearest_lanes`] compiled with AVX2.
    ///
    /// # Safety
    /// The CPU must support AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn nearest_lanes_avx2(&self, pixel: usize) -> [[i64; LANES]; 10] {
        self.nearest_lanes::<10>(pixel)
    }

    /// Each lane of [`Grid::nearest_lanes`]' result as [`Grid::write_nodes`] writes one node.
    fn write_lanes<const K: usize>(
        &self,
        best: &[[i64; LANES]; K],
        out: &mut [[u32; MAX_K]; LANES],
    ) -> [bool; LANES] {
        let mut found = [false; LANES];
        for (l, (found, out)) in found.iter_mut().zip(out).enumerate() {
            let keys: [u64; K] = best.map(|b| {
                if b[l] == i64::MAX {
                    u64::MAX
                } else {
                    b[l] as u64
                }
            });
            *found = self.write_nodes(&keys, out);
        }
        found
    }

    /// [`Grid::nearest`] for any k: every key of the window, the k smallest selected, then
    /// sorted (the same order as the chain's).
    fn nearest_select(&self, pixel: usize, k: usize, out: &mut [u32; MAX_K]) -> bool {
        let (mut keys, m) = self.window_keys(pixel);
        let keys = &mut keys[..m.max(k)];
        if keys.len() > k {
            keys.select_nth_unstable(k - 1);
        }
        let best = &mut keys[..k];
        best.sort_unstable();
        self.write_nodes(best, out)
    }

    /// The nodes of the k smallest keys `best` (ascending) into `out`; false if one is no node.
    fn write_nodes(&self, best: &[u64], out: &mut [u32; MAX_K]) -> bool {
        if best.last().is_none_or(|&key| key == u64::MAX) {
            return false;
        }
        for (o, &key) in out.iter_mut().zip(best) {
            *o = self.node_of[(key & 0xffff_ffff) as usize];
        }
        true
    }
}

/// Every raw hint pixel takes its hint value (as the reference writes its LiDAR back).
fn write_hints(out: &mut Map, hints: &Hints, raw: &[bool]) {
    for (i, &r) in raw.iter().enumerate() {
        let g = hints.depth.data[i];
        if r && g.is_finite() {
            out.data[i] = g;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn calib() -> Calib {
        Calib::from_focal_baseline(100.0, 0.5, 32, 24)
    }

    #[test]
    fn weights_sum_to_one_and_reconstruct() {
        let zn = [2.0, 2.5, 3.0, 3.5, 4.0];
        let mut w = [0.0; 5];
        reconstruction_weights(3.2, &zn, 0.0, &mut w);
        let sum: f64 = w.iter().sum();
        let rec: f64 = w.iter().zip(&zn).map(|(a, b)| a * b).sum();
        assert!((sum - 1.0).abs() < 1e-12);
        assert!((rec - 3.2).abs() < 1e-12);
        // Degenerate neighbourhood: uniform weights, no NaN.
        reconstruction_weights(3.0, &[2.0; 5], 1e-5, &mut w);
        assert!(w.iter().all(|&v| (v - 0.2).abs() < 1e-12));
    }

    /// Inside its neighbours' range a point keeps the exact reconstruction; outside it the
    /// minimum-norm weights would extrapolate with a negative weight, and the weights become the
    /// convex combination nearest to it (none negative, Σw = 1).
    #[test]
    fn weights_are_convex_and_exact_inside_the_range() {
        let zn = [2.0, 2.5, 3.0, 3.5, 4.0];
        let mut w = [0.0; 5];
        let (mean, alpha) = min_norm_alpha(4.5, &zn, 0.0);
        assert!(
            0.2 + alpha * (2.0 - mean) < -1e-9,
            "unclamped, the weight of 2.0 is negative"
        );
        reconstruction_weights(4.5, &zn, 0.0, &mut w);
        assert!(w.iter().all(|&v| v >= -1e-12), "{w:?}");
        assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        let rec: f64 = w.iter().zip(&zn).map(|(a, b)| a * b).sum();
        assert!(rec > 3.5 && rec <= 4.0 + 1e-12, "{rec}");
    }

    /// A small deterministic generator (an LCG) for the tests' inputs.
    fn lcg(mut seed: u64) -> impl FnMut() -> usize {
        move || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 33) as usize
        }
    }

    #[test]
    fn window_chain_equals_window_selection() {
        // A 37 × 23 grid: depths on a few levels (many equal distances, so ties matter),
        // pixels with no node, and every border; the chain for k = 10 and the selection must
        // agree on every pixel, and the selection must be the k smallest (distance, pixel);
        // the lanes must give each run's chains.
        let (w, h) = (37usize, 23usize);
        let mut next = lcg(99);
        let mut pts = vec![[f32::NAN; 3]; w * h];
        let mut node_of = vec![u32::MAX; w * h];
        let mut node = 0u32;
        for (i, p) in pts.iter_mut().enumerate() {
            if next().is_multiple_of(7) {
                continue;
            }
            let z = 1.0 + (next() % 4) as f32 * 0.01;
            *p = [(i % w) as f32 * 0.003, (i / w) as f32 * 0.003, z];
            node_of[i] = node;
            node += 1;
        }
        let planes: [Vec<f32>; 3] = [0, 1, 2].map(|c| pts.iter().map(|p| p[c]).collect());
        let grid = Grid {
            w,
            h,
            node_of: &node_of,
            xyz: [&planes[0], &planes[1], &planes[2]],
        };
        // The lanes, plain and (where the CPU has it) with AVX2, against the chain node by
        // node, on every run of 4 pixels whose windows lie inside the grid (holes included).
        let mut runs = 0;
        for first in 0..w * h - LANES {
            let run: Vec<usize> = (first..first + LANES).collect();
            if !grid.is_run(&run) {
                continue;
            }
            let mut want = [[0u32; MAX_K]; LANES];
            let mut want_found = [false; LANES];
            for l in 0..LANES {
                want_found[l] = grid.nearest_chain::<10>(first + l, &mut want[l]);
            }
            let mut got = [[0u32; MAX_K]; LANES];
            let found = grid.write_lanes(&grid.nearest_lanes::<10>(first), &mut got);
            assert_eq!(found, want_found, "run at {first}");
            if let Some(search) = Grid::lanes(10) {
                let mut fast = [[0u32; MAX_K]; LANES];
                assert_eq!(
                    search(&grid, first, &mut fast),
                    want_found,
                    "run at {first}"
                );
                assert_eq!(
                    fast.map(|o| o[..10].to_vec()),
                    got.map(|o| o[..10].to_vec())
                );
            }
            for l in (0..LANES).filter(|&l| found[l]) {
                assert_eq!(got[l][..10], want[l][..10], "run at {first}, lane {l}");
            }
            runs += 1;
        }
        assert!(runs > 300, "only {runs} runs");
        let mut checked = 0;
        for pixel in (0..w * h).filter(|&i| node_of[i] != u32::MAX) {
            let (mut a, mut b) = ([0u32; MAX_K], [0u32; MAX_K]);
            let chain = grid.nearest_chain::<10>(pixel, &mut a);
            let select = grid.nearest_select(pixel, 10, &mut b);
            assert_eq!(chain, select, "pixel {pixel}");
            if !chain {
                continue;
            }
            assert_eq!(a[..10], b[..10], "pixel {pixel}");
            // Brute force over the window: (squared distance, pixel), self and holes excluded.
            let (x, y) = (pixel % w, pixel / w);
            let q = pts[pixel];
            let mut all: Vec<(f32, usize)> = Vec::new();
            for yy in y.saturating_sub(WINDOW.1)..(y + WINDOW.1 + 1).min(h) {
                for xx in x.saturating_sub(WINDOW.0)..(x + WINDOW.0 + 1).min(w) {
                    let j = yy * w + xx;
                    if j == pixel || node_of[j] == u32::MAX {
                        continue;
                    }
                    let o = pts[j];
                    let d = (o[0] - q[0]).powi(2) + (o[1] - q[1]).powi(2) + (o[2] - q[2]).powi(2);
                    all.push((d, j));
                }
            }
            all.sort_by(|p, q| p.0.total_cmp(&q.0).then(p.1.cmp(&q.1)));
            let want: Vec<u32> = all[..10].iter().map(|&(_, j)| node_of[j]).collect();
            assert_eq!(a[..10], want[..], "pixel {pixel}");
            checked += 1;
        }
        assert!(checked > 500, "only {checked} pixels had 10 neighbours");
    }

    /// The fused blocked product equals Aᵀ·(A·x) taken the plain way, on graphs spanning many
    /// blocks (near neighbours) and one block (a far neighbour), and gives the same bits on one
    /// thread as on two.
    #[test]
    fn fused_product_is_at_a_and_thread_count_free() {
        let (n, k) = (40_000usize, 4usize);
        let mut next = lcg(12345);
        for far in [false, true] {
            let mut cols = vec![0u32; n * k];
            let mut wts = vec![0.0f32; n * k];
            for i in 0..n {
                for s in 0..k {
                    let j = if far && i == 7 && s == 0 {
                        n - 1
                    } else {
                        (i + next() % 201).saturating_sub(100).min(n - 1)
                    };
                    cols[i * k + s] = j as u32;
                    wts[i * k + s] = (next() % 1000) as f32 / 4000.0;
                }
            }
            let g = Graph::new(n, k, cols.clone(), wts.clone());
            assert_eq!(g.n.div_ceil(g.block) > 2, !far, "blocks: {}", g.block);
            let x: Vec<f32> = (0..n).map(|_| (next() % 1000) as f32 / 100.0).collect();
            // The reference in f64.
            let mut ax: Vec<f64> = x.iter().map(|&v| v as f64).collect();
            for i in 0..n {
                for s in 0..k {
                    ax[i] -= wts[i * k + s] as f64 * x[cols[i * k + s] as usize] as f64;
                }
            }
            let mut plain = ax.clone();
            for i in 0..n {
                for s in 0..k {
                    plain[cols[i * k + s] as usize] -= wts[i * k + s] as f64 * ax[i];
                }
            }
            let run = |threads: usize| {
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .expect("thread pool");
                let mut out = vec![0.0f32; n];
                pool.install(|| g.at_a(&x, &mut out));
                out
            };
            let (one, two) = (run(1), run(2));
            assert_eq!(one, two, "far {far}: thread count changed the sums");
            let worst = one
                .iter()
                .zip(&plain)
                .map(|(&a, b)| (a as f64 - b).abs() / b.abs().max(1.0))
                .fold(0.0f64, f64::max);
            // f32 sums of ~2k + 1 terms of size ≤ 10: a few units of f32's last place.
            assert!(worst < 1e-5, "far {far}: {worst}");
        }
    }

    /// A slanted plane seen with a wrong offset in one region: anchors on the true plane pull
    /// the wrong points back.
    #[test]
    fn corrects_towards_anchors() {
        let (w, h) = (32, 24);
        let truth = Map::from_values(
            w,
            h,
            (0..w * h).map(|i| 3.0 + 0.02 * (i % w) as f32).collect(),
        );
        let base = truth.map_valid(|z| z + 0.5);
        let mut hint = Map::invalid(w, h);
        let mut raw = vec![false; w * h];
        for y in (0..h).step_by(4) {
            for x in (0..w).step_by(4) {
                let i = y * w + x;
                hint.data[i] = truth.data[i];
                raw[i] = true;
            }
        }
        let conf = Map::filled(w, h, 0.0);
        let hints = Hints {
            depth: &hint,
            confidence: &conf,
        };
        let (out, stats) =
            correct(&base, &hints, &raw, &calib(), &GdcParams::default()).expect("gdc");
        assert_eq!(stats.anchors, 48);
        assert!(stats.converged);
        let err = |m: &Map| -> f64 {
            (0..w * h)
                .filter(|&i| !raw[i])
                .map(|i| (m.data[i] - truth.data[i]).abs() as f64)
                .sum::<f64>()
                / (w * h - 48) as f64
        };
        assert!(err(&base) > 0.49);
        assert!(err(&out) < 0.05, "mean error after GDC {}", err(&out));
    }

    /// The leash: anchors on one row of a plane seen 0.5 m too far. Without it the correction
    /// reaches every row alike; with it the correction fades with the distance from the row,
    /// and a strong leash keeps the far rows at D.
    #[test]
    fn the_leash_lets_corrections_fade_with_distance() {
        let (w, h) = (32, 24);
        let base = Map::filled(w, h, 3.5);
        let mut hint = Map::invalid(w, h);
        let mut raw = vec![false; w * h];
        for x in 0..w {
            hint.data[2 * w + x] = 3.0;
            raw[2 * w + x] = true;
        }
        let conf = Map::filled(w, h, 0.0);
        let hints = Hints {
            depth: &hint,
            confidence: &conf,
        };
        let run = |leash: f64| {
            let p = GdcParams {
                leash,
                tolerance: 1e-8,
                ..GdcParams::default()
            };
            let (out, _) = correct(&base, &hints, &raw, &calib(), &p).expect("gdc");
            let shift = |y: usize| (3.5 - out.get(w / 2, y)) as f64;
            (shift(3), shift(20))
        };
        let (near0, far0) = run(0.0);
        assert!(
            near0 > 0.4 && far0 > 0.4,
            "plain GDC moves the whole plane: {near0} {far0}"
        );
        let (near, far) = run(0.01);
        assert!(
            near > far && far < 0.5 * far0,
            "leash 0.01: {near} near, {far} far"
        );
        let (_, far_strong) = run(10.0);
        assert!(
            far_strong.abs() < 0.01,
            "a strong leash keeps far points at D: {far_strong}"
        );
    }

    /// A fattened edge: a plane at 3 m (x < 16) before one at 4 m, D fattening the near one to
    /// x < 19, exact hints on row 2. The three hints in the fattened part are 4 m, far from D.
    /// At D they sit among the near plane's points and drag them back; relocated (most hints
    /// around them agree with D) they leave it alone. Where most hints disagree with D (every
    /// hint 0.5 m nearer than D), none is relocated and the correction spreads as in Eq. 9.
    #[test]
    fn far_hints_among_agreeing_ones_enter_the_graph_at_their_depth() {
        let (w, h) = (32, 24);
        let truth = Map::from_values(
            w,
            h,
            (0..w * h)
                .map(|i| if i % w < 16 { 3.0 } else { 4.0 })
                .collect(),
        );
        let base = Map::from_values(
            w,
            h,
            (0..w * h)
                .map(|i| if i % w < 19 { 3.0 } else { 4.0 })
                .collect(),
        );
        let mut hint = Map::invalid(w, h);
        let mut raw = vec![false; w * h];
        for x in 0..w {
            hint.data[2 * w + x] = truth.data[2 * w + x];
            raw[2 * w + x] = true;
        }
        let conf = Map::filled(w, h, 0.0);
        let hints = Hints {
            depth: &hint,
            confidence: &conf,
        };
        let run = |relocate: f32, hints: &Hints| {
            let p = GdcParams {
                relocate,
                ..GdcParams::default()
            };
            correct(&base, hints, &raw, &calib(), &p).expect("gdc")
        };
        // Mean error on the near plane's pixels next to the edge, rows 3–12.
        let near_err = |m: &Map| -> f64 {
            let px: Vec<usize> = (3..13)
                .flat_map(|y| (10..16).map(move |x| y * w + x))
                .collect();
            px.iter()
                .map(|&i| (m.data[i] - truth.data[i]).abs() as f64)
                .sum::<f64>()
                / px.len() as f64
        };
        let (plain, s0) = run(0.0, &hints);
        let (moved, s1) = run(0.2, &hints);
        assert_eq!((s0.relocated, s1.relocated), (0, 3));
        assert!(
            near_err(&plain) > 0.05,
            "at D the far hints drag the near plane: {}",
            near_err(&plain)
        );
        assert!(
            near_err(&moved) < 0.25 * near_err(&plain),
            "relocated: {} against {}",
            near_err(&moved),
            near_err(&plain)
        );
        // Every hint 0.5 m nearer than D: most disagree, none moves, the plane follows them.
        let near = base.map_valid(|z| z - 0.5);
        let mut all = Map::invalid(w, h);
        for x in 0..w {
            all.data[2 * w + x] = near.data[2 * w + x];
        }
        let hints = Hints {
            depth: &all,
            confidence: &conf,
        };
        let (out, s) = run(0.1, &hints);
        assert_eq!(s.relocated, 0);
        assert_eq!(out.data, run(0.0, &hints).0.data);
        let shift = base.get(8, 4) - out.get(8, 4);
        assert!(shift > 0.1, "the correction spreads: {shift}");
    }

    /// Points with C' close to 1 barely move; C' = 0 leaves plain GDC.
    #[test]
    fn soft_points_follow_their_confidence() {
        let (w, h) = (24, 16);
        let base = Map::filled(w, h, 4.0);
        let mut hint = Map::invalid(w, h);
        let mut conf = Map::filled(w, h, 0.0);
        let raw = vec![false; w * h];
        let i = 8 * w + 12;
        hint.data[i] = 3.0;
        conf.data[i] = 0.99;
        let hints = Hints {
            depth: &hint,
            confidence: &conf,
        };
        let (out, stats) =
            correct(&base, &hints, &raw, &calib(), &GdcParams::default()).expect("gdc");
        assert_eq!((stats.anchors, stats.soft), (0, 1));
        // Start at 0.99·3 + 0.01·4 = 3.01; with no anchor the graph would flatten it, but the
        // scaled step leaves it near its blended value.
        assert!((out.data[i] - 3.01).abs() < 0.05, "{}", out.data[i]);
        // A gate of 0.5 m drops that hint altogether.
        let p = GdcParams {
            gate: 0.5,
            ..Default::default()
        };
        let (out, stats) = correct(&base, &hints, &raw, &calib(), &p).expect("gdc");
        assert_eq!(stats.gated, 1);
        assert!((out.data[i] - 4.0).abs() < 1e-4);
    }
}
