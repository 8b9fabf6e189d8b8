//! Semi-global aggregation (Hirschmüller 2008) over 4, 5 or 8 paths.
//!
//! Two threads, each running one [`Half`] of the paths into its own sum; the sums are added at
//! the end. With 4 or 8 paths one sweeps the rows top to bottom (vertical and diagonal paths
//! with line buffers, plus left-to-right along each row), the other bottom to top (plus
//! right-to-left). With 5 (OpenCV StereoSGBM's single-pass set: left, right and the three from
//! above) both sweep top to bottom, so a streamed run needs no second pass. The sum of all paths
//! is a `u16` volume: with costs ≤ 255·(guidance height) and P2 ≤ 2000 it cannot overflow.

use std::sync::{Mutex, PoisonError};

use rayon::prelude::*;

use super::disparity::{wta_one_row, WtaRow};
use super::kernels::{horizontal, vertical_run, Cost, VerticalRow};
use super::volume::pool;
use super::{StereoParams, Volume};
use crate::simd::Avx2;
use crate::Map;

const SENTINEL: u16 = u16::MAX / 2;

/// P2 across an intensity step: `max(P1, P2 / (1 + |ΔI| / 16))`.
#[inline]
fn p2_across(p1: u16, p2: u16, a: u8, b: u8) -> u16 {
    let g = a.abs_diff(b) as u32;
    ((p2 as u32 * 16 / (16 + g)) as u16).max(p1)
}

/// [`p2_across`] for every |ΔI|, so the sweeps look it up instead of dividing.
fn p2_table(p1: u16, p2: u16) -> [u16; 256] {
    std::array::from_fn(|g| p2_across(p1, p2, g as u8, 0))
}

/// Aggregates a cost volume along `params.paths` paths; `gray` is the left image's intensity.
pub fn aggregate<T: Cost>(cv: &Volume<T>, gray: &[u8], params: &StereoParams) -> Volume<u16> {
    sum_halves(aggregate_halves(cv, gray, params))
}

/// The SGM volume from [`aggregate_halves`]' two partial sums (the second goes back to the pool).
pub fn sum_halves([mut sum, other]: [Volume<u16>; 2]) -> Volume<u16> {
    sum.data
        .par_chunks_mut(1 << 16)
        .zip(other.data.par_chunks(1 << 16))
        .for_each(|(a, b)| {
            for (a, &b) in a.iter_mut().zip(b) {
                *a = a.wrapping_add(b);
            }
        });
    sum.offset += other.offset;
    pool::give(other.data);
    sum
}

/// The aggregation as two partial sums whose total is the SGM volume, one per [`Half`] (with 4
/// or 8 paths the top-down sweep with the left-to-right path, and the bottom-up sweep with the
/// right-to-left path), computed on two threads at once. The winner-takes-all adds them on the
/// fly, which saves a pass over memory.
pub fn aggregate_halves<T: Cost>(
    cv: &Volume<T>,
    gray: &[u8],
    params: &StereoParams,
) -> [Volume<u16>; 2] {
    let (w, h, n) = (cv.width, cv.height, cv.ndisp);
    // Both sums are overwritten by the first path of each sweep, so recycled buffers need no
    // clearing. Each half's paths carry the cost volume's offset once each.
    let [a, b] = halves(params.paths);
    let part = |half: &Half| Volume {
        width: w,
        height: h,
        ndisp: n,
        offset: cv.offset * half.paths(),
        data: pool::take(w * h * n),
    };
    let (mut sum, mut other) = (part(&a), part(&b));
    rayon::join(
        || sweep(cv, gray, &mut sum, params, a),
        || sweep(cv, gray, &mut other, params, b),
    );
    [sum, other]
}

/// [`aggregate_halves`] and the winner-takes-all of their total in one go, holding one partial
/// sum instead of two: the two sweeps run towards each other, the first to reach a row keeps
/// its sums there, the second sweeps the row into a scratch row (still in the cache) and takes
/// the row's winner from both at once. Past the crossing every row is the second thread's, so
/// both threads share the winner-takes-all. Same maps as [`super::disparity::wta`] on the two
/// halves (`args.offset` must be [`total_offset`]); a third less memory traffic
/// and one `W × H × D` buffer less.
pub fn aggregate_wta_crossing<T: Cost>(
    cv: &Volume<T>,
    gray: &[u8],
    params: &StereoParams,
    args: &WtaRow,
) -> (Map, Map) {
    let (w, h, n) = (cv.width, cv.height, cv.ndisp);
    let row_len = w * n;
    if row_len == 0 || h == 0 {
        return (Map::invalid(w, h), Map::invalid(w, h));
    }
    let mut held = pool::take(h * row_len);
    // Each row's sums with whether the first sweep to reach it is done with them; a sweep holds
    // the row's lock while it writes or reads them.
    let rows: Vec<Mutex<(bool, &mut [u16])>> = held
        .chunks_mut(row_len)
        .map(|r| Mutex::new((false, r)))
        .collect();
    let avx2 = Avx2::detect();
    let run = |half: Half| {
        let mut s = Sweep::new(gray, w, n, params, half);
        let mut scratch = vec![0u16; row_len];
        let (mut left, mut right) = (Map::invalid(w, h), Map::invalid(w, h));
        let mut taken = vec![false; h];
        for i in 0..h {
            let y = if half.down { i } else { h - 1 - i };
            let mut row = rows[y].lock().unwrap_or_else(PoisonError::into_inner);
            let (first_done, sums) = &mut *row;
            if !*first_done {
                s.row(y, cv.row(y), sums, true, true);
                *first_done = true;
            } else {
                s.row(y, cv.row(y), &mut scratch, true, true);
                let px = y * w..(y + 1) * w;
                wta_one_row(
                    avx2,
                    args,
                    &[sums, &scratch],
                    &mut left.data[px.clone()],
                    &mut right.data[px],
                );
                taken[y] = true;
            }
        }
        (left, right, taken)
    };
    let [a, b] = halves(params.paths);
    let ((mut left, mut right, by_a), (lb, rb, _)) = rayon::join(|| run(a), || run(b));
    for (y, _) in by_a.iter().enumerate().filter(|(_, &t)| !t) {
        let px = y * w..(y + 1) * w;
        left.data[px.clone()].copy_from_slice(&lb.data[px.clone()]);
        right.data[px.clone()].copy_from_slice(&rb.data[px]);
    }
    drop(rows);
    pool::give(held);
    (left, right)
}

/// One sweep over the rows in `half`'s order accumulating its vertical and diagonal paths with
/// line buffers, plus its horizontal path along each row.
fn sweep<T: Cost>(
    cv: &Volume<T>,
    gray: &[u8],
    sum: &mut Volume<u16>,
    params: &StereoParams,
    half: Half,
) {
    let (w, h, n) = (cv.width, cv.height, cv.ndisp);
    let mut s = Sweep::new(gray, w, n, params, half);
    for i in 0..h {
        let y = if half.down { i } else { h - 1 - i };
        s.row(
            y,
            cv.row(y),
            &mut sum.data[y * w * n..(y + 1) * w * n],
            true,
            true,
        );
    }
}

/// The state a sweep carries from one row to the next: `L'` of every pixel and vertical /
/// diagonal direction after the last row swept, laid out `[x][direction][ndisp + 2]` with a
/// sentinel on each side, their minima `[x][direction]`, and which row that was.
#[derive(Clone, Debug)]
pub struct Lines {
    l: Vec<u16>,
    min: Vec<u16>,
    last: Option<usize>,
}

impl Lines {
    fn fresh(w: usize, k: usize, n: usize) -> Self {
        Lines {
            l: vec![SENTINEL; w * k * (n + 2)],
            min: vec![0u16; w * k],
            last: None,
        }
    }

    /// Bytes one state holds.
    pub fn bytes(w: usize, k: usize, n: usize) -> usize {
        2 * w * k * (n + 3)
    }
}

/// Where [`Sweep::vertical`] puts the paths' costs.
enum Target<'s> {
    /// Added into the row's sums (with `assign`, the first path overwrites them).
    Sums { row: &'s mut [u16], assign: bool },
    /// Nowhere (each pixel's go to a scratch curve): the line state only, the pixels cut into
    /// `parts` runs that the thread pool shares (the paths read only the row before).
    StateOnly { parts: usize },
}

/// One of the aggregation's two sweeps: the order of its rows, the predecessor offsets dx of its
/// vertical and diagonal paths (the predecessor of (x, y) is (x − dx, y ∓ 1)), and the
/// direction of its horizontal path.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Half {
    /// Rows top to bottom.
    pub down: bool,
    pub dxs: &'static [isize],
    pub left_to_right: bool,
}

impl Half {
    /// How many paths the half sums: its vertical and diagonal ones and its horizontal one.
    pub fn paths(&self) -> u32 {
        self.dxs.len() as u32 + 1
    }

    /// True for a bottom-up sweep with vertical or diagonal paths: its line state runs against
    /// the rows' order, which the streamed matcher has to checkpoint.
    pub fn needs_checkpoints(&self) -> bool {
        !self.down && !self.dxs.is_empty()
    }
}

/// The constant the sum of all `paths` carries when each cost carries `cost_offset`: every path
/// carries it once.
pub fn total_offset(cost_offset: u32, paths: u8) -> u32 {
    cost_offset * halves(paths).iter().map(Half::paths).sum::<u32>()
}

/// The two halves of `paths` (4, 5 or 8; a validated [`StereoParams`] has one of them).
///
/// 4 and 8 split into a top-down sweep with the left-to-right path and a bottom-up one with the
/// right-to-left path. 5 is OpenCV StereoSGBM's single-pass set: both halves sweep top-down,
/// one with the vertical and top-left paths and left-to-right, the other with the top-right
/// path and right-to-left (3 and 2 paths: the thread with 2 also computes the streamed
/// matcher's cost rows).
pub fn halves(paths: u8) -> [Half; 2] {
    let (down, up): (&'static [isize], &'static [isize]) = match paths {
        8 => (&[0, 1, -1], &[0, 1, -1]),
        5 => (&[0, 1], &[-1]),
        _ => (&[0], &[0]),
    };
    [
        Half {
            down: true,
            dxs: down,
            left_to_right: true,
        },
        Half {
            down: paths == 5,
            dxs: up,
            left_to_right: false,
        },
    ]
}

/// One sweep over rows given one at a time, in its [`Half`]'s order, from
/// any [`Lines`] state: the full-volume aggregation and the streamed one run the same steps.
pub struct Sweep<'a> {
    gray: &'a [u8],
    w: usize,
    n: usize,
    dxs: &'static [isize],
    left_to_right: bool,
    p1: u16,
    p2t: [u16; 256],
    avx2: Option<Avx2>,
    pub state: Lines,
    cur: Lines,
    hprev: Vec<u16>,
    hcur: Vec<u16>,
}

impl<'a> Sweep<'a> {
    /// A sweep over a `w`-pixel-wide, `n`-disparity volume with `half`'s paths and `params`'
    /// penalties, from no predecessor.
    pub fn new(gray: &'a [u8], w: usize, n: usize, params: &StereoParams, half: Half) -> Self {
        let dxs = half.dxs;
        let k = dxs.len();
        Sweep {
            gray,
            w,
            n,
            dxs,
            left_to_right: half.left_to_right,
            p1: params.p1,
            p2t: p2_table(params.p1, params.p2),
            avx2: Avx2::detect(),
            state: Lines::fresh(w, k, n),
            cur: Lines::fresh(w, k, n),
            hprev: vec![SENTINEL; n + 2],
            hcur: vec![SENTINEL; n + 2],
        }
    }

    /// Sweeps row `y` (the next one in this sweep's order) with its costs `crow`, adding the
    /// paths' costs into `srow` (with `assign`, the first path overwrites it instead); with
    /// `horizontal`, the row's horizontal path too.
    pub fn row<T: Cost>(
        &mut self,
        y: usize,
        crow: &[T],
        srow: &mut [u16],
        assign: bool,
        horizontal: bool,
    ) {
        self.vertical(
            y,
            crow,
            Target::Sums {
                row: &mut *srow,
                assign,
            },
        );
        if horizontal {
            self.horizontal(y, crow, srow);
        }
    }

    /// [`Sweep::row`] for its line state only: no horizontal path, no sums kept (each pixel's
    /// go to a scratch curve that stays in the core's cache), the pixels cut into `parts` runs
    /// that the thread pool shares (the vertical and diagonal paths read only the row before).
    pub fn row_state<T: Cost>(&mut self, y: usize, crow: &[T], parts: usize) {
        self.vertical(y, crow, Target::StateOnly { parts });
    }

    /// The vertical and diagonal paths of row `y` into the next line state, and their costs
    /// `into` the row's sums or nowhere.
    fn vertical<T: Cost>(&mut self, y: usize, crow: &[T], into: Target<'_>) {
        let (w, n, k) = (self.w, self.n, self.dxs.len());
        let pad = n + 2;
        let row = VerticalRow {
            costs: crow,
            n,
            dxs: self.dxs,
            gray: &self.gray[y * w..(y + 1) * w],
            prev: self.state.last.map(|py| {
                (
                    &self.gray[py * w..(py + 1) * w],
                    &self.state.l[..],
                    &self.state.min[..],
                )
            }),
            p1: self.p1,
            p2t: &self.p2t,
            assign: matches!(into, Target::Sums { assign: true, .. }),
        };
        let avx2 = self.avx2;
        let (cur, cur_min) = (&mut self.cur.l, &mut self.cur.min);
        match into {
            Target::Sums { row: sums, .. } => {
                vertical_run(avx2, &row, 0, cur, cur_min, &mut sums[..w * n], n)
            }
            // No vertical path: no state to carry.
            Target::StateOnly { .. } if k == 0 => {}
            Target::StateOnly { parts } => {
                let run_px = w.div_ceil(parts.max(1)).max(1);
                cur.par_chunks_mut(run_px * k * pad)
                    .zip(cur_min.par_chunks_mut(run_px * k))
                    .enumerate()
                    .for_each(|(r, (cur, cur_min))| {
                        let mut scratch = vec![0u16; n];
                        vertical_run(avx2, &row, r * run_px, cur, cur_min, &mut scratch, 0)
                    });
            }
        }
        self.cur.last = Some(y);
        std::mem::swap(&mut self.state, &mut self.cur);
    }

    /// The horizontal path along row `y` (in the half's direction), added into `srow`.
    fn horizontal<T: Cost>(&mut self, y: usize, crow: &[T], srow: &mut [u16]) {
        let w = self.w;
        horizontal(
            self.avx2,
            crow,
            self.n,
            &self.gray[y * w..(y + 1) * w],
            self.left_to_right,
            (self.p1, &self.p2t),
            (&mut self.hprev, &mut self.hcur),
            srow,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Brute-force SGM along one path direction for checking the optimised sweeps.
    fn path_reference(
        cv: &Volume<u8>,
        gray: &[u8],
        p: &StereoParams,
        dx: isize,
        dy: isize,
    ) -> Vec<u32> {
        let (w, h, n) = (cv.width as isize, cv.height as isize, cv.ndisp);
        let mut l = vec![0u32; (w * h) as usize * n];
        // Visit pixels so that predecessors come first.
        let ys: Vec<isize> = if dy >= 0 {
            (0..h).collect()
        } else {
            (0..h).rev().collect()
        };
        let xs: Vec<isize> = if dx >= 0 {
            (0..w).collect()
        } else {
            (0..w).rev().collect()
        };
        for &y in &ys {
            for &x in &xs {
                let (px, py) = (x - dx, y - dy);
                let o = ((y * w + x) as usize) * n;
                let c = cv.at(x as usize, y as usize);
                if px < 0 || py < 0 || px >= w || py >= h {
                    for d in 0..n {
                        l[o + d] = c[d] as u32;
                    }
                    continue;
                }
                let po = ((py * w + px) as usize) * n;
                let prev: Vec<u32> = l[po..po + n].to_vec();
                let m = *prev.iter().min().unwrap();
                let p2 = p2_across(
                    p.p1,
                    p.p2,
                    gray[(y * w + x) as usize],
                    gray[(py * w + px) as usize],
                ) as u32;
                for d in 0..n {
                    let mut best = prev[d];
                    if d > 0 {
                        best = best.min(prev[d - 1] + p.p1 as u32);
                    }
                    if d + 1 < n {
                        best = best.min(prev[d + 1] + p.p1 as u32);
                    }
                    best = best.min(m + p2);
                    l[o + d] = c[d] as u32 + best - m;
                }
            }
        }
        l
    }

    /// A `w × h × n` volume with costs `cost(i)` carrying `offset`, and a grey image.
    fn scene<T>(
        w: usize,
        h: usize,
        n: usize,
        cost: impl Fn(usize) -> T,
        offset: u32,
    ) -> (Volume<T>, Vec<u8>) {
        let cv = Volume {
            width: w,
            height: h,
            ndisp: n,
            offset,
            data: (0..w * h * n).map(cost).collect(),
        };
        (cv, (0..w * h).map(|i| ((i * 37) % 200) as u8).collect())
    }

    fn params(paths: u8) -> StereoParams {
        StereoParams {
            paths,
            p1: 5,
            p2: 40,
            ..Default::default()
        }
    }

    /// The crossing sweeps give the winner-takes-all of the two halves bit for bit, for every
    /// path set, both references, with and without the uniqueness test.
    #[test]
    fn crossing_sweeps_equal_the_winner_of_both_halves() {
        use crate::stereo::disparity::{wta, WtaRow};
        for (w, h, n) in [(13usize, 9usize, 6usize), (5, 1, 3), (8, 2, 70)] {
            let (cv, gray) = scene(w, h, n, |i| ((i * 7919 + i / 5 * 31) % 97) as u16 + 3, 3);
            for paths in [4u8, 5, 8] {
                let p = params(paths);
                let [a, b] = aggregate_halves(&cv, &gray, &p);
                assert_eq!(total_offset(cv.offset, paths), a.offset + b.offset);
                for (uniqueness, right_reference) in [(0u8, false), (10, false), (10, true)] {
                    let want = wta(&[&a, &b], true, uniqueness, right_reference);
                    let args = WtaRow {
                        w,
                        n,
                        subpixel: true,
                        uniqueness,
                        offset: a.offset + b.offset,
                        right_reference,
                    };
                    let got = aggregate_wta_crossing(&cv, &gray, &p, &args);
                    let bits = |m: &Map| m.data.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
                    assert_eq!(bits(&got.0), bits(&want.0), "{paths} paths, {w}x{h}x{n}");
                    assert_eq!(bits(&got.1), bits(&want.1), "{paths} paths, {w}x{h}x{n}");
                }
            }
        }
    }

    #[test]
    fn sweeps_equal_the_brute_force_sum_of_paths() {
        let (w, h, n) = (13usize, 9usize, 6usize);
        let (cv, gray) = scene(w, h, n, |i| ((i * 7919 + i / 5 * 31) % 97) as u8, 0);
        for paths in [4u8, 5, 8] {
            let p = params(paths);
            let got = aggregate(&cv, &gray, &p);
            // (dx, dy): the predecessor of (x, y) is (x − dx, y − dy).
            let dirs = match paths {
                4 => vec![(1, 0), (-1, 0), (0, 1), (0, -1)],
                // Left, right and the three from above.
                5 => vec![(1, 0), (-1, 0), (0, 1), (1, 1), (-1, 1)],
                _ => vec![
                    (1, 0),
                    (-1, 0),
                    (0, 1),
                    (0, -1),
                    (1, 1),
                    (-1, 1),
                    (1, -1),
                    (-1, -1),
                ],
            };
            let mut want = vec![0u32; w * h * n];
            for (dx, dy) in dirs {
                for (a, b) in want.iter_mut().zip(path_reference(&cv, &gray, &p, dx, dy)) {
                    *a += b;
                }
            }
            let got: Vec<u32> = got.data.iter().map(|&v| v as u32).collect();
            assert_eq!(got, want, "{paths} paths");
        }
    }
}
