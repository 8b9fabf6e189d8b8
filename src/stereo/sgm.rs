//! Semi-global aggregation (Hirschmüller 2008) over 4 or 8 paths.
//!
//! Horizontal paths run in parallel over rows; vertical and diagonal paths sweep the rows top to
//! bottom and bottom to top with line buffers, in parallel over the pixels of a row. The sum of
//! all paths is a `u16` volume: with costs ≤ 255·(guidance height) and P2 ≤ 2000 it cannot overflow.

use rayon::prelude::*;

use super::kernels::{has_avx2, start, step, Cost};
use super::{StereoParams, Volume};

const SENTINEL: u16 = u16::MAX / 2;

/// P2 across an intensity step: `max(P1, P2 / (1 + |ΔI| / 16))`.
#[inline]
fn p2_across(p1: u16, p2: u16, a: u8, b: u8) -> u16 {
    let g = a.abs_diff(b) as u32;
    ((p2 as u32 * 16 / (16 + g)) as u16).max(p1)
}

/// Aggregates a cost volume along `params.paths` paths; `gray` is the left image's intensity.
pub fn aggregate<T: Cost>(cv: &Volume<T>, gray: &[u8], params: &StereoParams) -> Volume<u16> {
    let (w, h, n) = (cv.width, cv.height, cv.ndisp);
    let avx2 = has_avx2();
    let (p1, p2) = (params.p1, params.p2);
    let pad = n + 2;
    let mut sum = Volume::filled(w, h, n, 0u16);

    // Horizontal paths, both directions, a row per task.
    sum.data.par_chunks_mut(w * n).enumerate().for_each(|(y, srow)| {
        let crow = cv.row(y);
        let g = &gray[y * w..(y + 1) * w];
        let mut prev = vec![SENTINEL; pad];
        let mut cur = vec![SENTINEL; pad];
        let mut m = start(&crow[..n], &mut prev, &mut srow[..n]);
        for x in 1..w {
            let p2x = p2_across(p1, p2, g[x], g[x - 1]);
            m = step(avx2, &crow[x * n..(x + 1) * n], &prev, &mut cur, &mut srow[x * n..(x + 1) * n], p1, p2x, m);
            std::mem::swap(&mut prev, &mut cur);
        }
        let mut m = start(&crow[(w - 1) * n..], &mut prev, &mut srow[(w - 1) * n..]);
        for x in (0..w - 1).rev() {
            let p2x = p2_across(p1, p2, g[x], g[x + 1]);
            m = step(avx2, &crow[x * n..(x + 1) * n], &prev, &mut cur, &mut srow[x * n..(x + 1) * n], p1, p2x, m);
            std::mem::swap(&mut prev, &mut cur);
        }
    });

    // Vertical (and, with 8 paths, diagonal) paths: the predecessor of (x, y) is (x − dx, y ∓ 1).
    let dxs: &[isize] = if params.paths == 8 { &[0, 1, -1] } else { &[0] };
    for down in [true, false] {
        sweep(cv, gray, &mut sum, dxs, down, p1, p2, avx2);
    }
    sum
}

#[allow(clippy::too_many_arguments)]
fn sweep<T: Cost>(cv: &Volume<T>, gray: &[u8], sum: &mut Volume<u16>, dxs: &[isize], down: bool, p1: u16, p2: u16, avx2: bool) {
    let (w, h, n) = (cv.width, cv.height, cv.ndisp);
    let k = dxs.len();
    let pad = n + 2;
    // Line buffers laid out [x][direction][pad]; minima [x][direction].
    let mut prev = vec![SENTINEL; w * k * pad];
    let mut cur = vec![SENTINEL; w * k * pad];
    let mut prev_min = vec![0u16; w * k];
    let mut cur_min = vec![0u16; w * k];
    let rows: Vec<usize> = if down { (0..h).collect() } else { (0..h).rev().collect() };
    for (i, &y) in rows.iter().enumerate() {
        let first = i == 0;
        let py = if down { y.wrapping_sub(1) } else { y + 1 };
        let crow = cv.row(y);
        let srow = &mut sum.data[y * w * n..(y + 1) * w * n];
        let (prev_ref, prev_min_ref) = (&prev, &prev_min);
        cur.par_chunks_mut(k * pad)
            .zip(srow.par_chunks_mut(n))
            .zip(cur_min.par_chunks_mut(k))
            .enumerate()
            .with_min_len(32)
            .for_each(|(x, ((lines, s), mins))| {
                let c = &crow[x * n..(x + 1) * n];
                for (j, &dx) in dxs.iter().enumerate() {
                    let line = &mut lines[j * pad..(j + 1) * pad];
                    let px = x as isize - dx;
                    mins[j] = if first || px < 0 || px >= w as isize {
                        start(c, line, s)
                    } else {
                        let px = px as usize;
                        let p2x = p2_across(p1, p2, gray[y * w + x], gray[py * w + px]);
                        let o = (px * k + j) * pad;
                        step(avx2, c, &prev_ref[o..o + pad], line, s, p1, p2x, prev_min_ref[px * k + j])
                    };
                }
            });
        std::mem::swap(&mut prev, &mut cur);
        std::mem::swap(&mut prev_min, &mut cur_min);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Brute-force SGM along one path direction for checking the optimised sweeps.
    fn path_reference(cv: &Volume<u8>, gray: &[u8], p: &StereoParams, dx: isize, dy: isize) -> Vec<u32> {
        let (w, h, n) = (cv.width as isize, cv.height as isize, cv.ndisp);
        let mut l = vec![0u32; (w * h) as usize * n];
        // Visit pixels so that predecessors come first.
        let ys: Vec<isize> = if dy >= 0 { (0..h).collect() } else { (0..h).rev().collect() };
        let xs: Vec<isize> = if dx >= 0 { (0..w).collect() } else { (0..w).rev().collect() };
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
                let p2 = p2_across(p.p1, p.p2, gray[(y * w + x) as usize], gray[(py * w + px) as usize]) as u32;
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
        let data: Vec<u8> = (0..w * h * n).map(|i| ((i * 7919 + i / 5 * 31) % 97) as u8).collect();
        let cv = Volume { width: w, height: h, ndisp: n, data };
        let gray: Vec<u8> = (0..w * h).map(|i| ((i * 37) % 200) as u8).collect();
        for paths in [4u8, 8] {
            let p = StereoParams { paths, p1: 5, p2: 40, ..Default::default() };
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
