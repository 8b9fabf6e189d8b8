//! Semi-global aggregation (Hirschmüller 2008) over 4 or 8 paths.
//!
//! Two threads: one sweeps the rows top to bottom (vertical and diagonal paths with line buffers,
//! plus left-to-right along each row), the other bottom to top (plus right-to-left), each into
//! its own sum; the sums are added at the end. The sum of
//! all paths is a `u16` volume: with costs ≤ 255·(guidance height) and P2 ≤ 2000 it cannot overflow.

use rayon::prelude::*;

use super::kernels::{has_avx2, start, step, Cost};
use super::volume::pool;
use super::{StereoParams, Volume};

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

/// The aggregation as two partial sums whose total is the SGM volume: the top-down sweep with
/// the left-to-right path, and the bottom-up sweep with the right-to-left path, computed on two
/// threads at once. The winner-takes-all adds them on the fly, which saves a pass over memory.
pub fn aggregate_halves<T: Cost>(
    cv: &Volume<T>,
    gray: &[u8],
    params: &StereoParams,
) -> [Volume<u16>; 2] {
    let (w, h, n) = (cv.width, cv.height, cv.ndisp);
    // Predecessor offsets dx of the vertical (and, with 8 paths, diagonal) paths: the
    // predecessor of (x, y) is (x − dx, y ∓ 1).
    let dxs = path_offsets(params.paths);
    // Both sums are overwritten by the first path of each sweep, so recycled buffers need no
    // clearing.
    // Each half sums dxs.len() + 1 paths, each carrying the cost volume's offset once.
    let offset = cv.offset * (dxs.len() as u32 + 1);
    let mut sum = Volume {
        width: w,
        height: h,
        ndisp: n,
        offset,
        data: pool::take(w * h * n),
    };
    let mut other = Volume {
        width: w,
        height: h,
        ndisp: n,
        offset,
        data: pool::take(w * h * n),
    };
    rayon::join(
        || sweep(cv, gray, &mut sum, params, true),
        || sweep(cv, gray, &mut other, params, false),
    );
    [sum, other]
}

/// One sweep over the rows (top-down when `down`, else bottom-up) accumulating the vertical and
/// diagonal paths with line buffers, plus the horizontal path along each row (left-to-right when
/// `down`, else right-to-left).
fn sweep<T: Cost>(
    cv: &Volume<T>,
    gray: &[u8],
    sum: &mut Volume<u16>,
    params: &StereoParams,
    down: bool,
) {
    let (w, h, n) = (cv.width, cv.height, cv.ndisp);
    let mut s = Sweep::new(gray, w, n, params, down);
    for i in 0..h {
        let y = if down { i } else { h - 1 - i };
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

/// One sweep direction over rows given one at a time, in order (top-down when `down`), from
/// any [`Lines`] state: the full-volume aggregation and the streamed one run the same steps.
pub struct Sweep<'a> {
    gray: &'a [u8],
    w: usize,
    n: usize,
    dxs: &'static [isize],
    down: bool,
    p1: u16,
    p2t: [u16; 256],
    avx2: bool,
    pub state: Lines,
    cur: Lines,
    hprev: Vec<u16>,
    hcur: Vec<u16>,
}

impl<'a> Sweep<'a> {
    /// A sweep over a `w`-pixel-wide, `n`-disparity volume with `params`' paths and penalties,
    /// from no predecessor.
    pub fn new(gray: &'a [u8], w: usize, n: usize, params: &StereoParams, down: bool) -> Self {
        let dxs = path_offsets(params.paths);
        let k = dxs.len();
        Sweep {
            gray,
            w,
            n,
            dxs,
            down,
            p1: params.p1,
            p2t: p2_table(params.p1, params.p2),
            avx2: has_avx2(),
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
        let (p1, avx2, pad) = (self.p1, self.avx2, n + 2);
        let g = &self.gray[y * w..(y + 1) * w];
        let py = self.state.last;
        let (prev, prev_min) = (&self.state.l, &self.state.min);
        let (dxs, p2t, gray) = (self.dxs, &self.p2t, self.gray);
        let assign = matches!(into, Target::Sums { assign: true, .. });
        // The vertical and diagonal paths of the pixels from `x0`, into their slices of the
        // new line state, its minima and the sums (or a scratch curve).
        let run =
            |x0: usize, cur: &mut [u16], cur_min: &mut [u16], mut srow: Option<&mut [u16]>| {
                let mut scratch = if srow.is_none() {
                    vec![0u16; n]
                } else {
                    Vec::new()
                };
                for i in 0..cur_min.len() / k.max(1) {
                    let x = x0 + i;
                    let c = &crow[x * n..(x + 1) * n];
                    let s = match srow.as_deref_mut() {
                        Some(r) => &mut r[i * n..(i + 1) * n],
                        None => &mut scratch[..],
                    };
                    for (j, &dx) in dxs.iter().enumerate() {
                        let o = (i * k + j) * pad;
                        let line = &mut cur[o..o + pad];
                        let px = x as isize - dx;
                        let first_path = assign && j == 0;
                        cur_min[i * k + j] = match py {
                            Some(py) if px >= 0 && px < w as isize => {
                                let px = px as usize;
                                let p2x = p2t[g[x].abs_diff(gray[py * w + px]) as usize];
                                let (po, pm) = ((px * k + j) * pad, prev_min[px * k + j]);
                                let pl = &prev[po..po + pad];
                                if first_path {
                                    step::<T, true>(avx2, c, pl, line, s, p1, p2x, pm)
                                } else {
                                    step::<T, false>(avx2, c, pl, line, s, p1, p2x, pm)
                                }
                            }
                            _ if first_path => start::<T, true>(c, line, s),
                            _ => start::<T, false>(c, line, s),
                        };
                    }
                }
            };
        let (cur, cur_min) = (&mut self.cur.l, &mut self.cur.min);
        match into {
            Target::Sums { row, .. } => run(0, cur, cur_min, Some(&mut row[..w * n])),
            Target::StateOnly { parts } => {
                let run_px = w.div_ceil(parts.max(1)).max(1);
                cur.par_chunks_mut(run_px * k * pad)
                    .zip(cur_min.par_chunks_mut(run_px * k))
                    .enumerate()
                    .for_each(|(r, (cur, cur_min))| run(r * run_px, cur, cur_min, None));
            }
        }
        self.cur.last = Some(y);
        std::mem::swap(&mut self.state, &mut self.cur);
    }

    /// The horizontal path along row `y` (left to right top-down, else right to left), added
    /// into `srow`.
    fn horizontal<T: Cost>(&mut self, y: usize, crow: &[T], srow: &mut [u16]) {
        let (w, n, p1, avx2) = (self.w, self.n, self.p1, self.avx2);
        let g = &self.gray[y * w..(y + 1) * w];
        let xs: Box<dyn Iterator<Item = usize>> = if self.down {
            Box::new(0..w)
        } else {
            Box::new((0..w).rev())
        };
        let mut m = 0u16;
        let mut last: Option<usize> = None;
        for x in xs {
            let c = &crow[x * n..(x + 1) * n];
            let s = &mut srow[x * n..(x + 1) * n];
            m = match last {
                None => start::<T, false>(c, &mut self.hcur, s),
                Some(px) => step::<T, false>(
                    avx2,
                    c,
                    &self.hprev,
                    &mut self.hcur,
                    s,
                    p1,
                    self.p2t[g[x].abs_diff(g[px]) as usize],
                    m,
                ),
            };
            std::mem::swap(&mut self.hprev, &mut self.hcur);
            last = Some(x);
        }
    }
}

/// The predecessor offsets dx of the vertical (and, with 8 paths, diagonal) paths: the
/// predecessor of (x, y) is (x − dx, y ∓ 1).
pub fn path_offsets(paths: u8) -> &'static [isize] {
    if paths == 8 {
        &[0, 1, -1]
    } else {
        &[0]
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

    #[test]
    fn sweeps_equal_the_brute_force_sum_of_paths() {
        let (w, h, n) = (13usize, 9usize, 6usize);
        let data: Vec<u8> = (0..w * h * n)
            .map(|i| ((i * 7919 + i / 5 * 31) % 97) as u8)
            .collect();
        let cv = Volume {
            width: w,
            height: h,
            ndisp: n,
            offset: 0,
            data,
        };
        let gray: Vec<u8> = (0..w * h).map(|i| ((i * 37) % 200) as u8).collect();
        for paths in [4u8, 8] {
            let p = StereoParams {
                paths,
                p1: 5,
                p2: 40,
                ..Default::default()
            };
            let got = aggregate(&cv, &gray, &p);
            let mut dirs = vec![(1, 0), (-1, 0), (0, 1), (0, -1)];
            if paths == 8 {
                dirs.extend([(1, 1), (-1, 1), (1, -1), (-1, -1)]);
            }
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
