//! `fbs`: the Fast Bilateral Solver (Barron & Poole, "The Fast Bilateral Solver", ECCV 2016)
//! completing the sparse points with the image as the guide.
//!
//! Every pixel is splatted into a bilateral grid over (x, y, Y, U, V) (the image in YUV, cells
//! of σ_xy px and σ_luma / σ_chroma grey levels), where it is solved for
//! `(λ·(D_m − D_n·B·D_n) + diag(S·c))·y = S·(c·t)`: t the points' values, c = 1 at the points
//! and 0 elsewhere, B the grid's [1 2 1] blur along each of its five axes and D_n, D_m from its
//! bistochastisation (10 iterations), as in the paper's reference code. The reference's λ = 128
//! is for a dense target (every pixel a value); with sparse points the data term is ~50× weaker
//! per cell and that λ smooths across the whole grid, so the default is 0.5, chosen on training
//! frames only (Middlebury cones and KITTI completed-depth mono 000002 at 2 %: Avg 0.70 → 0.30
//! px, MAE 2.97 → 1.07 m from λ = 128; smaller λ lowered the error further but cut the coverage).
//! Cells without data start at their pixels' nearest points' mean (the reference starts them
//! at 0, which sparse points leave far from the answer). The pixel's value is
//! its cell's y (the solver's output, at the points too). The system is solved by conjugate
//! gradients with the Jacobi preconditioner, matrix-free over the occupied cells' neighbour
//! lists: a few dozen lines that need neither a sparse-matrix crate nor assembling the matrix
//! (faer's and sprs' solvers would need it assembled, and add a large dependency for it).
//!
//! **Confidence.** The same system solved for a target of 1 at the points while every pixel
//! also pulls its cell towards 0 with weight ε (`--fbs-prior`): C is the share of the pixel's
//! value that the points give rather than that pull — near 1 where points are dense in the
//! pixel's bilateral neighbourhood, falling where the value is carried far across the grid.
//! Pixels whose C is below 10⁻³ (cells the solve does not reach) are left unexpanded.
//!
//! **Inspector.** The value at a pixel is a linear function of the points' values; the
//! adjoint solve `A·z = e_v` (v the pixel's cell) gives every point's weight z_{v(k)} in it
//! (they sum to 1, since a constant target is solved exactly). The inspector lists the points
//! of the largest weight, their shares renormalised over those listed.

use image::RgbImage;
use rayon::prelude::*;
use rustc_hash::FxHashMap;
use serde::{Deserialize, Serialize};

use super::explain::{explain_single, Explanation, Rule, Source};
use super::{
    check_sizes, Common, Expander, Expansion, ExpansionId, Method, MethodInfo, MethodParams,
};
use crate::control::Control;
use crate::signal::SparseSignal;
use crate::{Error, Map, Result};

/// `fbs`'s id.
pub const ID: ExpansionId = ExpansionId::declare("fbs");

#[derive(clap::Args, Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct FbsParams {
    /// FBS: the grid's spatial cell, σ_xy (px).
    #[arg(id = "fbs_sigma_xy", long = "fbs-sigma-xy", default_value_t = 8.0)]
    pub sigma_xy: f32,
    /// FBS: the grid's luma cell, σ_luma (grey levels of Y, 0–255).
    #[arg(id = "fbs_sigma_luma", long = "fbs-sigma-luma", default_value_t = 4.0)]
    pub sigma_luma: f32,
    /// FBS: the grid's chroma cell, σ_chroma (levels of U and V).
    #[arg(
        id = "fbs_sigma_chroma",
        long = "fbs-sigma-chroma",
        default_value_t = 4.0
    )]
    pub sigma_chroma: f32,
    /// FBS: the smoothness weight λ (0.5, chosen on training frames; the reference's 128 is
    /// for dense targets and over-smooths sparse points).
    #[arg(id = "fbs_lambda", long = "fbs-lambda", default_value_t = 0.5)]
    pub lambda: f32,
    /// FBS: conjugate-gradient iterations at most (each solve).
    #[arg(id = "fbs_iterations", long = "fbs-iterations", default_value_t = 60)]
    pub iterations: usize,
    /// FBS: the confidence's pull towards 0 per pixel, ε (see the method's doc).
    #[arg(id = "fbs_prior", long = "fbs-prior", default_value_t = 0.01)]
    pub prior: f32,
}

impl Default for FbsParams {
    fn default() -> Self {
        FbsParams {
            sigma_xy: 8.0,
            sigma_luma: 4.0,
            sigma_chroma: 4.0,
            lambda: 0.5,
            iterations: 60,
            prior: 0.01,
        }
    }
}

impl MethodParams for FbsParams {
    fn validate(&self) -> Result<()> {
        let positive = |v: f32, id: &'static str, lo: f32| {
            if v.is_finite() && v >= lo {
                Ok(())
            } else {
                Err(Error::param(
                    id,
                    format!("must be a number ≥ {lo}, got {v}"),
                ))
            }
        };
        positive(self.sigma_xy, "fbs_sigma_xy", 1.0)?;
        positive(self.sigma_luma, "fbs_sigma_luma", 0.5)?;
        positive(self.sigma_chroma, "fbs_sigma_chroma", 0.5)?;
        positive(self.lambda, "fbs_lambda", 1e-6)?;
        positive(self.prior, "fbs_prior", 1e-9)?;
        if !(1..=2000).contains(&self.iterations) {
            return Err(Error::param(
                "fbs_iterations",
                format!("must be in 1..=2000, got {}", self.iterations),
            ));
        }
        Ok(())
    }
}

/// `fbs`'s declaration.
pub struct FbsMethod;
pub static METHOD: FbsMethod = FbsMethod;

impl Method for FbsMethod {
    type Params = FbsParams;
    fn info(&self) -> MethodInfo {
        MethodInfo {
            id: ID,
            label: "FBS",
            help: "Fast Bilateral Solver (ECCV 2016): edge-aware completion guided by the image",
            colour: [230, 90, 160],
            key: Some('7'),
            uses_image: true,
        }
    }
    fn expander(&self, _: &Common, p: &FbsParams, _: &Control) -> Result<Box<dyn Expander>> {
        Ok(Box::new(Fbs { params: p.clone() }))
    }
    fn uses_common(&self) -> bool {
        false
    }
    #[cfg(feature = "gui")]
    fn controls(
        &self,
        ui: &mut eframe::egui::Ui,
        p: &mut FbsParams,
        _: &mut dyn super::method::ControlEnv,
    ) {
        use eframe::egui::Slider;
        ui.add(
            Slider::new(&mut p.sigma_xy, 1.0..=64.0)
                .logarithmic(true)
                .text("σ_xy (px)"),
        );
        ui.add(
            Slider::new(&mut p.sigma_luma, 0.5..=64.0)
                .logarithmic(true)
                .text("σ_luma"),
        );
        ui.add(
            Slider::new(&mut p.sigma_chroma, 0.5..=64.0)
                .logarithmic(true)
                .text("σ_chroma"),
        );
        ui.add(
            Slider::new(&mut p.lambda, 0.1..=4096.0)
                .logarithmic(true)
                .text("λ"),
        );
        ui.add(Slider::new(&mut p.iterations, 1..=500).text("CG iterations"));
    }
}

struct Fbs {
    params: FbsParams,
}

const NONE: u32 = u32::MAX;
/// The grid's five axes.
const DIM: usize = 5;

/// The bilateral grid of one image: each pixel's cell, the cells' neighbours along every
/// axis, and the bistochastisation's D_n and D_m.
struct Grid {
    cell_of: Vec<u32>,
    cells: usize,
    /// Cell i's occupied neighbours (at −1 and +1 along each axis, in that order) are
    /// `adjacent[start[i]..start[i + 1]]`.
    start: Vec<u32>,
    adjacent: Vec<u32>,
    n: Vec<f64>,
    m: Vec<f64>,
}

impl Grid {
    fn new(image: &RgbImage, p: &FbsParams) -> Grid {
        let w = image.width() as usize;
        let px = image.as_raw();
        let key = |i: usize| -> [i32; DIM] {
            let (r, g, b) = (px[3 * i] as f32, px[3 * i + 1] as f32, px[3 * i + 2] as f32);
            // The reference's YUV (JPEG's), chroma offset by 128.
            let y = 0.299 * r + 0.587 * g + 0.114 * b;
            let u = -0.168736 * r - 0.331264 * g + 0.5 * b + 128.0;
            let v = 0.5 * r - 0.418688 * g - 0.081312 * b + 128.0;
            [
                ((i % w) as f32 / p.sigma_xy) as i32,
                ((i / w) as f32 / p.sigma_xy) as i32,
                (y / p.sigma_luma) as i32,
                (u / p.sigma_chroma) as i32,
                (v / p.sigma_chroma) as i32,
            ]
        };
        let npx = px.len() / 3;
        let keys: Vec<[i32; DIM]> = (0..npx).into_par_iter().map(key).collect();
        // Cells are found by their key packed into one integer (24 bits per axis, offset by
        // one so that a neighbour at −1 packs too): hashing and comparing it is several times
        // cheaper than the five-int array. The validated σ keep every axis far below 2^24.
        let pack = |k: &[i32; DIM]| -> u128 {
            k.iter()
                .fold(0u128, |a, &c| a << 24 | ((c + 1) as u128 & 0xFF_FFFF))
        };
        let mut index: FxHashMap<u128, u32> =
            FxHashMap::with_capacity_and_hasher(npx / 8, Default::default());
        let mut cell_keys: Vec<[i32; DIM]> = Vec::new();
        let cell_of: Vec<u32> = keys
            .iter()
            .map(|k| {
                *index.entry(pack(k)).or_insert_with(|| {
                    cell_keys.push(*k);
                    (cell_keys.len() - 1) as u32
                })
            })
            .collect();
        let cells = cell_keys.len();
        let neighbours: Vec<[u32; 2 * DIM]> = cell_keys
            .par_iter()
            .map(|k| {
                let mut out = [NONE; 2 * DIM];
                for d in 0..DIM {
                    for (s, off) in [-1i32, 1].into_iter().enumerate() {
                        let mut nk = *k;
                        nk[d] += off;
                        out[2 * d + s] = index.get(&pack(&nk)).copied().unwrap_or(NONE);
                    }
                }
                out
            })
            .collect();
        let mut start = Vec::with_capacity(cells + 1);
        start.push(0u32);
        let mut adjacent = Vec::with_capacity(cells * 2 * DIM);
        for nb in &neighbours {
            adjacent.extend(nb.iter().copied().filter(|&j| j != NONE));
            start.push(adjacent.len() as u32);
        }
        drop(neighbours);
        let mut counts = vec![0f64; cells];
        for &c in &cell_of {
            counts[c as usize] += 1.0;
        }
        let mut g = Grid {
            cell_of,
            cells,
            start,
            adjacent,
            n: vec![1.0; cells],
            m: vec![0.0; cells],
        };
        // Bistochastisation: n ← sqrt(n·m / B n), ten times; then m = n·B n.
        let mut bn = vec![0f64; cells];
        for _ in 0..10 {
            g.blur(&g.n, &mut bn);
            let n: Vec<f64> = (0..cells)
                .into_par_iter()
                .map(|i| (g.n[i] * counts[i] / bn[i]).sqrt())
                .collect();
            g.n = n;
        }
        g.blur(&g.n, &mut bn);
        g.m = (0..cells).map(|i| g.n[i] * bn[i]).collect();
        g
    }

    /// Cell i's occupied neighbours.
    #[inline(always)]
    fn adjacent(&self, i: usize) -> &[u32] {
        &self.adjacent[self.start[i] as usize..self.start[i + 1] as usize]
    }

    /// B x: 2·DIM·x plus every neighbour's x.
    fn blur(&self, x: &[f64], out: &mut [f64]) {
        out.par_iter_mut().enumerate().for_each(|(i, o)| {
            let mut s = 2.0 * DIM as f64 * x[i];
            for &j in self.adjacent(i) {
                s += x[j as usize];
            }
            *o = s;
        });
    }

    /// Splats per-pixel values into the cells (sums).
    fn splat(&self, per_pixel: impl Fn(usize) -> f64) -> Vec<f64> {
        let mut out = vec![0f64; self.cells];
        for (i, &c) in self.cell_of.iter().enumerate() {
            out[c as usize] += per_pixel(i);
        }
        out
    }
}

/// K systems `(λ·(D_m − D_n·B·D_n) + diag(data_k))·y_k = b_k` on one grid, solved together:
/// one pass over the cells' neighbours serves all K (the grid's random reads are what a solve
/// costs), each system with its own CG scalars and stop.
struct Systems<'a, const K: usize> {
    grid: &'a Grid,
    lambda: f64,
    data: Vec<[f64; K]>,
}

impl<const K: usize> Systems<'_, K> {
    /// `out = A y`; `ny` is scratch (n ⊙ y, read at the neighbours: one load per neighbour
    /// for all K).
    fn apply(&self, y: &[[f64; K]], ny: &mut [[f64; K]], out: &mut [[f64; K]]) {
        let g = self.grid;
        ny.par_iter_mut().zip(y).zip(&g.n).for_each(|((o, y), &n)| {
            for k in 0..K {
                o[k] = n * y[k];
            }
        });
        let ny = &*ny;
        out.par_iter_mut().enumerate().for_each(|(i, o)| {
            let mut b: [f64; K] = std::array::from_fn(|k| 2.0 * DIM as f64 * g.n[i] * y[i][k]);
            for &j in g.adjacent(i) {
                let q = &ny[j as usize];
                for k in 0..K {
                    b[k] += q[k];
                }
            }
            for k in 0..K {
                o[k] = self.lambda * (g.m[i] * y[i][k] - g.n[i] * b[k]) + self.data[i][k] * y[i][k];
            }
        });
    }

    fn diagonal(&self, i: usize, k: usize) -> f64 {
        let g = self.grid;
        self.lambda * (g.m[i] - 2.0 * DIM as f64 * g.n[i] * g.n[i]) + self.data[i][k]
    }

    /// Preconditioned conjugate gradients from `y` (Jacobi; each system stops at `iterations`
    /// or a residual below 10⁻⁶ of its b's norm). A stopped system's search direction is
    /// zeroed, so its y, r and z stay as they were.
    fn solve(&self, b: &[[f64; K]], y: &mut [[f64; K]], iterations: usize) {
        let n = b.len();
        let inv_diag: Vec<[f64; K]> = (0..n)
            .map(|i| std::array::from_fn(|k| 1.0 / self.diagonal(i, k).max(1e-5)))
            .collect();
        let mut ny = vec![[0f64; K]; n];
        let mut ay = vec![[0f64; K]; n];
        self.apply(y, &mut ny, &mut ay);
        let mut r: Vec<[f64; K]> = (0..n)
            .map(|i| std::array::from_fn(|k| b[i][k] - ay[i][k]))
            .collect();
        let mut z: Vec<[f64; K]> = (0..n)
            .map(|i| std::array::from_fn(|k| r[i][k] * inv_diag[i][k]))
            .collect();
        let mut p = z.clone();
        let b_norm = dot(b, b).map(|s| s.sqrt().max(1e-300));
        let mut rz = dot(&r, &z);
        let mut rr = dot(&r, &r);
        let mut active = [true; K];
        let mut ap = vec![[0f64; K]; n];
        for _ in 0..iterations {
            for k in 0..K {
                active[k] &= rr[k].sqrt() > 1e-6 * b_norm[k];
            }
            if !active.contains(&true) {
                break;
            }
            self.apply(&p, &mut ny, &mut ap);
            let pap = dot(&p, &ap);
            let mut alpha = [0f64; K];
            for k in 0..K {
                active[k] &= pap[k] > 0.0;
                if active[k] {
                    alpha[k] = rz[k] / pap[k];
                }
            }
            if !active.contains(&true) {
                break;
            }
            // y += α p, r −= α Ap, z = r / diag, with r·z and r·r in the same pass.
            let (rz_next, rr_next) = y
                .par_chunks_mut(CHUNK)
                .zip(r.par_chunks_mut(CHUNK))
                .zip(z.par_chunks_mut(CHUNK))
                .enumerate()
                .map(|(c, ((y, r), z))| {
                    let o = c * CHUNK;
                    let (mut rz, mut rr) = ([0f64; K], [0f64; K]);
                    for i in 0..y.len() {
                        for k in 0..K {
                            y[i][k] += alpha[k] * p[o + i][k];
                            r[i][k] -= alpha[k] * ap[o + i][k];
                            z[i][k] = r[i][k] * inv_diag[o + i][k];
                            rz[k] += r[i][k] * z[i][k];
                            rr[k] += r[i][k] * r[i][k];
                        }
                    }
                    (rz, rr)
                })
                .reduce(|| ([0.0; K], [0.0; K]), |a, b| (add(a.0, b.0), add(a.1, b.1)));
            let beta: [f64; K] = std::array::from_fn(|k| if active[k] { rz_next[k] / rz[k] } else { 0.0 });
            let keep: [f64; K] = std::array::from_fn(|k| if active[k] { 1.0 } else { 0.0 });
            (rz, rr) = (rz_next, rr_next);
            p.par_iter_mut().zip(&z).for_each(|(p, z)| {
                for k in 0..K {
                    p[k] = keep[k] * (z[k] + beta[k] * p[k]);
                }
            });
        }
    }
}

/// The rows of the CG's fused passes that one task takes.
const CHUNK: usize = 4096;

fn add<const K: usize>(a: [f64; K], b: [f64; K]) -> [f64; K] {
    std::array::from_fn(|k| a[k] + b[k])
}

/// Σ a ⊙ b per system, in chunks.
fn dot<const K: usize>(a: &[[f64; K]], b: &[[f64; K]]) -> [f64; K] {
    a.par_chunks(CHUNK)
        .zip(b.par_chunks(CHUNK))
        .map(|(a, b)| {
            let mut s = [0f64; K];
            for (x, y) in a.iter().zip(b) {
                for k in 0..K {
                    s[k] += x[k] * y[k];
                }
            }
            s
        })
        .reduce(|| [0.0; K], add)
}

/// A solve's result: the cells' values and confidences, and the grid with its data weights.
struct Solved {
    grid: Grid,
    data: Vec<f64>,
    values: Vec<f64>,
    confidence: Vec<f64>,
}

impl Fbs {
    fn solve(&self, image: &RgbImage, signal: &SparseSignal) -> Solved {
        let p = &self.params;
        let grid = Grid::new(image, p);
        let w = signal.width;
        // c and c·t per pixel (the last point on a pixel, as every run's finish).
        let mut target = vec![f64::NAN; signal.width * signal.height];
        for pt in &signal.points {
            if pt.value.is_finite() {
                target[pt.y as usize * w + pt.x as usize] = pt.value as f64;
            }
        }
        let data = grid.splat(|i| if target[i].is_nan() { 0.0 } else { 1.0 });
        let b = grid.splat(|i| if target[i].is_nan() { 0.0 } else { target[i] });
        // The start: each cell's data mean (the reference's), and for a cell without data the
        // mean of its pixels' nearest points (the reference starts those at 0, which sparse
        // points leave far from the answer for many iterations).
        let total: f64 = data.iter().sum();
        let nearest = super::nearest::nearest_labels(signal);
        let fill = grid.splat(|i| {
            signal
                .points
                .get(nearest[i] as usize)
                .map_or(0.0, |p| p.value as f64)
        });
        let counts = grid.splat(|_| 1.0);
        // System 0: the values; system 1: the confidence (the same matrix with the prior's
        // pull towards 0 added to the data term, for a target of 1 at the points).
        let systems = Systems::<2> {
            grid: &grid,
            lambda: p.lambda as f64,
            data: (0..grid.cells)
                .map(|i| [data[i], data[i] + p.prior as f64 * counts[i]])
                .collect(),
        };
        let mut y: Vec<[f64; 2]> = (0..grid.cells)
            .map(|i| {
                let value = if data[i] > 0.0 {
                    b[i] / data[i]
                } else {
                    fill[i] / counts[i]
                };
                [value, data[i] / systems.data[i][1]]
            })
            .collect();
        if total > 0.0 {
            let rhs: Vec<[f64; 2]> = (0..grid.cells).map(|i| [b[i], data[i]]).collect();
            systems.solve(&rhs, &mut y, p.iterations);
        }
        let (values, confidence) = y.into_iter().map(|[v, c]| (v, c)).unzip();
        Solved {
            grid,
            data,
            values,
            confidence,
        }
    }

    fn maps(&self, s: &Solved, signal: &SparseSignal) -> Expansion {
        let (w, h) = (signal.width, signal.height);
        let mut value = Map::invalid(w, h);
        let mut confidence = Map::filled(w, h, 0.0);
        for (i, &c) in s.grid.cell_of.iter().enumerate() {
            let (v, conf) = (s.values[c as usize], s.confidence[c as usize]);
            if conf >= 1e-3 && v.is_finite() {
                value.data[i] = v as f32;
                confidence.data[i] = conf.min(1.0) as f32;
            }
        }
        Expansion {
            value,
            confidence,
            patches: signal.points.len(),
        }
    }
}

/// How many sources the inspector lists.
const LISTED: usize = 32;

impl Expander for Fbs {
    fn name(&self) -> &'static str {
        ID.as_str()
    }
    fn expand(&self, image: &RgbImage, signal: &SparseSignal) -> Result<Expansion> {
        check_sizes(image, signal)?;
        let s = self.solve(image, signal);
        Ok(self.maps(&s, signal))
    }
    fn explain(
        &self,
        image: &RgbImage,
        signal: &SparseSignal,
        x: usize,
        y: usize,
    ) -> Result<Explanation> {
        check_sizes(image, signal)?;
        let s = self.solve(image, signal);
        let run = self.maps(&s, signal);
        let i = y * signal.width + x;
        let mut e = explain_single(self.name(), signal, (x, y), None);
        e.confidence = run.confidence.data[i];
        let v = run.value.data[i];
        if v.is_nan() {
            return Ok(e);
        }
        // The adjoint: z = A⁻¹ e_v, every point's weight z at its own cell.
        let system = Systems::<1> {
            grid: &s.grid,
            lambda: self.params.lambda as f64,
            data: s.data.iter().map(|&d| [d]).collect(),
        };
        let cell = s.grid.cell_of[i] as usize;
        let mut unit = vec![[0f64]; s.grid.cells];
        unit[cell] = [1.0];
        let mut z = vec![[0f64]; s.grid.cells];
        system.solve(&unit, &mut z, self.params.iterations);
        let z: Vec<f64> = z.into_iter().map(|[z]| z).collect();
        let w = signal.width;
        let mut weights: Vec<(usize, f64)> = signal
            .points
            .iter()
            .enumerate()
            .map(|(k, p)| {
                (
                    k,
                    z[s.grid.cell_of[p.y as usize * w + p.x as usize] as usize].max(0.0),
                )
            })
            .filter(|&(_, q)| q > 0.0)
            .collect();
        let weight_sum: f64 = weights.iter().map(|w| w.1).sum();
        let weighted_sum: f64 = weights
            .iter()
            .map(|&(k, q)| q * signal.points[k].value as f64)
            .sum();
        weights.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
        weights.truncate(LISTED);
        let listed: f64 = weights.iter().map(|w| w.1).sum();
        e.sources = weights
            .iter()
            .map(|&(k, q)| {
                let p = signal.points[k];
                Source {
                    index: k,
                    x: p.x,
                    y: p.y,
                    value: p.value,
                    confidence: q as f32,
                    share: q / listed,
                    same_surface: None,
                }
            })
            .collect();
        e.rule = Rule::Filled;
        e.value = Some(v);
        e.weighted_sum = weighted_sum;
        e.weight_sum = weight_sum;
        e.stage = Some(format!(
            "the bilateral solve: G_exp = Σ z_k·d_k / Σ z_k over every point (Σ z_k = {weight_sum:.4}); \
             the {} points of the largest weight z_k are listed, shares among them",
            e.sources.len()
        ));
        Ok(e)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::signal::SparsePoint;

    /// Two colour halves, a point column in each: each half takes its own side's value, and
    /// the adjoint's weights sum to 1 and rebuild the value.
    #[test]
    fn completes_within_each_colour_region_and_the_weights_rebuild_the_value() {
        let (w, h) = (48u32, 32u32);
        let image = RgbImage::from_fn(w, h, |x, _| {
            if x < 24 {
                image::Rgb([200, 40, 40])
            } else {
                image::Rgb([30, 60, 220])
            }
        });
        let mut points = Vec::new();
        for y in (0..h).step_by(4) {
            points.push(SparsePoint {
                x: 4,
                y,
                value: 10.0,
            });
            points.push(SparsePoint {
                x: 40,
                y,
                value: 30.0,
            });
        }
        let s = SparseSignal {
            width: w as usize,
            height: h as usize,
            points,
            source: "t".into(),
        };
        let f = Fbs {
            params: FbsParams::default(),
        };
        let e = f.expand(&image, &s).unwrap();
        let (left, right) = (e.value.get(20, 10), e.value.get(28, 10));
        assert!((left - 10.0).abs() < 0.2, "left half {left}");
        assert!((right - 30.0).abs() < 0.2, "right half {right}");
        let c = e.confidence.get(20, 10);
        assert!(c > 0.0 && c <= 1.0, "{c}");
        let x = f.explain(&image, &s, 20, 10).unwrap();
        assert!((x.weight_sum - 1.0).abs() < 1e-3, "Σ z = {}", x.weight_sum);
        assert!(((x.weighted_sum / x.weight_sum) as f32 - left).abs() < 1e-2);
        assert!(
            x.sources.iter().all(|s| s.value == 10.0),
            "the largest weights are the left's"
        );
    }

    #[test]
    fn bad_parameters_are_refused_by_name() {
        for p in [
            FbsParams {
                sigma_xy: 0.0,
                ..Default::default()
            },
            FbsParams {
                lambda: f32::NAN,
                ..Default::default()
            },
            FbsParams {
                iterations: 0,
                ..Default::default()
            },
        ] {
            let e = p.validate().unwrap_err().to_string();
            assert!(e.starts_with("fbs_"), "{e}");
        }
    }
}
