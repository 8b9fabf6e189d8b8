//! The k-nearest-neighbour search of every node: in its image window first (a grid of 3D
//! points, several nodes at once with AVX2), the global k-d tree only where a window holds too
//! few nodes; and the rows of W it gives.

use std::num::NonZero;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::OnceLock;

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use rayon::prelude::*;

use super::graph::{reconstruction_weights, Graph};
use super::GdcParams;
use crate::scene::geometry::back_project;
use crate::scene::Calib;
use crate::{Error, Result};

/// The graph of Eq. 9 over the nodes at `pixels` of a `w × h` image, each back-projected at
/// its depth in `zg`: every node's k nearest neighbours in 3D and its reconstruction weights.
pub(crate) fn neighbour_graph(
    pixels: &[usize],
    zg: &[f64],
    (w, h): (usize, usize),
    calib: &Calib,
    p: &GdcParams,
) -> Result<Graph> {
    let (n, k) = (pixels.len(), p.k);
    if n * (k + 1) >= u32::MAX as usize || w * h >= u32::MAX as usize {
        return Err(Error::input(
            "gdc",
            format!("{n} points of a {w}x{h} image are too many for one graph"),
        ));
    }
    let pts: Vec<[f32; 3]> = pixels
        .iter()
        .zip(zg)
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
    let grid = Grid {
        w,
        h,
        node_of: &node_of,
        xyz: [&planes[0], &planes[1], &planes[2]],
    };
    let (col_idx, vals) = rows(&grid, pixels, &pts, zg, p)?;
    Ok(Graph::new(n, k, col_idx, vals))
}

/// Rows of W: each node's k neighbours and their weights. Every row has k entries, so the rows
/// are written in place, in parallel. The weights are stored as f32: half the memory and the
/// memory traffic of each product, far below the CG tolerance in precision.
fn rows(
    grid: &Grid,
    pixels: &[usize],
    pts: &[[f32; 3]],
    zg: &[f64],
    p: &GdcParams,
) -> Result<(Vec<u32>, Vec<f32>)> {
    let (n, k) = (pixels.len(), p.k);
    let mut col_idx = vec![0u32; n * k];
    let mut vals = vec![0.0f32; n * k];
    // The global k-d tree, built only if some node's window holds fewer than k nodes.
    let tree: OnceLock<ImmutableKdTree<f32, 3>> = OnceLock::new();
    let short = AtomicBool::new(false);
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
                    search(grid, pixels[first], &mut idx)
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
                    let tree = tree.get_or_init(|| ImmutableKdTree::new_from_slice(pts));
                    if !tree_neighbours(tree, pts, i, k, idx) {
                        short.store(true, Ordering::Relaxed);
                        return;
                    }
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
    if short.load(Ordering::Relaxed) {
        return Err(Error::input(
            "gdc",
            "the kNN search returned too few neighbours",
        ));
    }
    Ok((col_idx, vals))
}

/// Node `i`'s k nearest other nodes from the global tree into `out`; false if there are fewer.
fn tree_neighbours(
    tree: &ImmutableKdTree<f32, 3>,
    pts: &[[f32; 3]],
    i: usize,
    k: usize,
    out: &mut [u32; MAX_K],
) -> bool {
    let qty = NonZero::new(k + 1).unwrap_or(NonZero::<usize>::MIN);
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
        return false;
    }
    out[..k].copy_from_slice(&found[..k]);
    true
}

/// Half-width and half-height of the image window searched for a node's neighbours.
pub(super) const WINDOW: (usize, usize) = (5, 3);

/// Pixels in that window.
const WINDOW_NODES: usize = (2 * WINDOW.0 + 1) * (2 * WINDOW.1 + 1);

/// The largest k ([`GdcParams::validate`]): the per-node buffers are this long.
pub(super) const MAX_K: usize = 64;

/// The nodes on the image grid, for the neighbour search.
pub(super) struct Grid<'a> {
    pub(super) w: usize,
    pub(super) h: usize,
    /// Node of every pixel (u32::MAX: none).
    pub(super) node_of: &'a [u32],
    /// The x, y and z planes of every pixel's 3D point (NaN where it is no node).
    pub(super) xyz: [&'a [f32]; 3],
}

/// The squared distance of `p` from `q`: the one formula of both window searches, so that they
/// see the same bits.
#[inline(always)]
fn squared_distance(q: &[f32; 3], p: [f32; 3]) -> f32 {
    (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)
}

/// Nodes per run of [`Grid::nearest_lanes`]: four 64-bit keys fill an AVX2 register.
pub(crate) const LANES: usize = 4;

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
    pub(crate) fn nearest_chain<const K: usize>(
        &self,
        pixel: usize,
        out: &mut [u32; MAX_K],
    ) -> bool {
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
    pub(crate) fn lanes(k: usize) -> Option<LaneSearch> {
        #[cfg(target_arch = "x86_64")]
        if k == 10 && crate::simd::Avx2::detect().is_some() {
            return Some(|grid, pixel, out| {
                // SAFETY: chosen only where `Avx2::detect` found AVX2 on this CPU (a token
                // existed), and `LaneSearch` is private to this module.
                let best = unsafe { grid.nearest_lanes_avx2(pixel) };
                grid.write_lanes(&best, out)
            });
        }
        let _ = k;
        None
    }

    /// True when `pixels` are [`LANES`] consecutive pixels of one row whose windows all lie
    /// inside the image.
    pub(crate) fn is_run(&self, pixels: &[usize]) -> bool {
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
    /// the window's centre, is left out. Measured in docs/BENCHMARKS.md ("GDC"): well over
    /// twice as fast as one node at a time.
    #[inline(always)]
    pub(crate) fn nearest_lanes<const K: usize>(&self, pixel: usize) -> [[i64; LANES]; K] {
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
    pub(crate) fn write_lanes<const K: usize>(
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
    pub(crate) fn nearest_select(&self, pixel: usize, k: usize, out: &mut [u32; MAX_K]) -> bool {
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
