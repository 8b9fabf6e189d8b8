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
//!    convex combination of its neighbours. On the sample this lowers the error for raw uniform
//!    and scan-line hints and halves the CG iterations (docs/BENCHMARKS.md, "GDC").
//!    Stored as f32, as are CG's products and vectors (its iterate and sums excepted; `solve::pcg`).
//! 4. The correction (Eq. 9): Z' = argmin ‖(I − W)Z'‖² with the hint points fixed, by
//!    Jacobi-preconditioned conjugate gradient on the normal equations (mixed f32 / f64),
//!    starting from D; with a leash λ₀ Σ (Z' − D)² over the points without a hint
//!    (`--gdc-leash`, default 0.001; 0 is Eq. 9 as published). Why: Eq. 9 spreads a hint's
//!    correction to every point the graph connects, and the graph is built on D. A hint where
//!    D is wrong (a fattened edge, an occlusion) sits in the graph among the neighbours D gave
//!    it — the wrong surface — and drags them along: with exact scan lines on the sample, most of
//!    the pixels GDC made wrong lie next to a GT depth edge, a few rows from the nearest line,
//!    where D was right (docs/BENCHMARKS.md, "The leash").
//!    The leash lets a correction fade with graph distance from its hints.
//! 5. The drag itself is cut where the hints say so (`--gdc-relocate`, default 0.2): an anchor
//!    whose hint is more than that fraction of D away from D, while most of the ten or so
//!    anchors nearest to it in the image (within 32 px) agree with D, enters the graph at its
//!    hint depth — its neighbours are found and its weights fitted there, on the surface it lies
//!    on — so it no longer pulls the points of the surface D gave it. Where most nearby anchors
//!    disagree with D, D is what is wrong there (an occluded or mismatched region), and the
//!    anchor stays at D so that its correction spreads. Relocating every far anchor regardless
//!    raises the error wherever hints are dense, because its wrong-D neighbours then keep their
//!    error; with the vote, exact scan lines on the sample end below the base, and below GDC
//!    without relocation (docs/BENCHMARKS.md, "Far hints enter the graph at their own depth").
//!
//! S³-GDC (Eq. 10) writes every node as y = C'·G_exp + (1 − C')·Z' with C' = 1 at raw points,
//! C at expanded points and 0 elsewhere, and minimises ‖(I − W)y‖² over Z'. Taken literally y is
//! unconstrained wherever C' < 1, so its exact minimiser keeps only the C' = 1 points, and what
//! the expansion changed was only where CG stopped (at its iteration limit on the sample). We
//! solve the reading the paper gives in words — "Z' is interpolated to the suggested value
//! G_exp with confidence C": expanded points are soft anchors,
//! y = argmin ‖(I − W)y‖² + Σ λ_i (y_i − G_i)², λ_i = C_i / (1 − C_i), raw points fixed.
//! C → 1 is a fixed point, C → 0 plain GDC, and the system is as well conditioned as GDC's
//! (a few iterations for ad-hoc's expansion on the sample); CG starts from the Eq. 3 blend.
//!
//! Defaults from the official implementation (`mileyan/Pseudo_Lidar_V2`, `gdc/gdc.py` and
//! `gdc/main_batch.py`): k = 10; W_tol = 1e-5 (used here as the ridge, in m²); CG relative
//! tolerance 5e-4 (`--recon_tol`); depth range 1 < z < 80 m (`filter_mask`); hints farther than
//! 2 m of depth from the prediction are dropped (the gate); every hint pixel gets its hint value
//! in the output. Not taken: the KITTI road box on x/y and the pitch/grid subsampling, which suit
//! only a car-mounted camera (the subsampling is the reference's speed-up, not part of Eq. 9).

use std::time::Instant;

use serde::{Deserialize, Serialize};

use super::{Guidance, GuidanceId, GuidanceInfo, Guided, Input, Requires};
use crate::registry::Params;
use crate::scene::geometry::{calib_3d, depth_of, repr_to_disparity};
use crate::scene::{Calib, Representation};
use crate::{Error, Map, Result};

mod graph;
mod knn;
mod select;
mod solve;

pub use self::graph::reconstruction_weights;
use self::knn::{neighbour_graph, MAX_K};
use self::select::Nodes;
use self::solve::solve;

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
/// 0.03; docs/BENCHMARKS.md, "The leash"): the smallest value with which GDC raises neither
/// Avg nor bad-3 over the base in any of the 16 cases (0 raises one of them).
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

/// Corrects `base` (depth, m) with `hints`; returns the corrected depth map and statistics.
/// `raw[i]` marks the pixels of the sparse signal itself (C' = 1 there whatever `confidence`
/// says). The stages: the nodes and their C' (`select`), the relocation vote, each node's k
/// neighbours and weights (`knn`, `graph`), and the solve of Eq. 9 / Eq. 10 (`solve`).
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
    let nodes = Nodes::select(base, hints, raw, p, &mut stats);
    let n = nodes.pixels.len();
    stats.points = n;
    let mut out = base.clone();
    if n <= p.k {
        // Too few points for a graph: only the hints are written.
        write_hints(&mut out, hints, raw);
        return Ok((out, stats));
    }
    let zg = nodes.graph_depths(w, h, p, &mut stats);
    let graph = neighbour_graph(&nodes.pixels, &zg, (w, h), calib, p)?;
    stats.graph_ms = t0.elapsed().as_secs_f64() * 1e3;

    let t1 = Instant::now();
    let y = solve(&graph, &nodes, p, &mut stats);
    stats.solve_ms = t1.elapsed().as_secs_f64() * 1e3;
    for (&i, y) in nodes.pixels.iter().zip(y) {
        out.data[i] = if y.is_finite() && y > 0.0 {
            y as f32
        } else {
            base.data[i]
        };
    }
    write_hints(&mut out, hints, raw);
    Ok((out, stats))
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
    use super::graph::min_norm_alpha;
    use super::knn::{Grid, LANES, WINDOW};
    use super::*;
    use crate::guide::gdc::graph::Graph;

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
