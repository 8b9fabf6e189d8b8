//! The hot loops, compiled twice: for the baseline target and with AVX2 (+ POPCNT), chosen at
//! run time. The code is the same plain Rust; only the instructions the compiler may use differ.
//! The safe wrappers take the CPU's feature as a proof token ([`crate::simd`]), so no caller can
//! choose a variant that this CPU cannot run.

use crate::simd::{Avx2, Avx512Popcnt};

/// A cost element: raw costs are `u8`, guided costs `u16`.
pub trait Cost: Copy + Default + Send + Sync + Into<u16> + 'static {}
impl Cost for u8 {}
impl Cost for u16 {}

/// Disparities per vector chunk of the path recurrence: 16 `u16` fill an AVX2 register.
///
/// Left to itself the compiler vectorises the recurrence 64 disparities a step and finishes the
/// rest one at a time, with a mispredicted branch each: at 240 disparities 48 of them went that
/// way and took most of the matcher's time (a 1482×1000 pair: 1.8 s at 120 disparities, 0.24 s
/// at 128). So that loop now covers only the largest multiple of 64, and the rest runs over
/// chunks of this fixed length, each vectorised whole; a rest that is not a multiple of
/// [`LANES`] ends with one chunk that overlaps the one before (those lanes are computed again,
/// to the same values, and not added twice).
const LANES: usize = 16;

/// One chunk of [`step_impl`]: `L` for the disparities of `cost`, from the predecessor's
/// `L'(d − 1)`, `L'(d)` and `L'(d + 1)` (`left`, `mid`, `right`), into `cur`; of those, the
/// first `done` were added into `sum` by the chunk before. Folds each `L` into `low`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn step_chunk<T: Cost, const ASSIGN: bool>(
    cost: &[T; LANES],
    [left, mid, right]: [&[u16; LANES]; 3],
    cur: &mut [u16; LANES],
    sum: &mut [u16; LANES],
    (p1, jump, prev_min): (u16, u16, u16),
    done: usize,
    low: &mut [u16; LANES],
) {
    for i in 0..LANES {
        let near = left[i].min(right[i]).saturating_add(p1);
        let best = mid[i].min(near).min(jump);
        let v = cost[i].into().wrapping_add(best.wrapping_sub(prev_min));
        cur[i] = v;
        let add = if i >= done { v } else { 0 };
        sum[i] = if ASSIGN { v } else { sum[i].wrapping_add(add) };
        low[i] = low[i].min(v);
    }
}

/// One SGM step along a path for one pixel:
/// `L(d) = C(d) + min(L'(d), L'(d±1) + P1, min L' + P2) − min L'`, where `prev` and `cur` are
/// padded by one sentinel on each side. Adds `L` into `sum` (or, with `ASSIGN`, stores it there)
/// and returns `min L`.
#[inline(always)]
fn step_impl<T: Cost, const ASSIGN: bool>(
    cost: &[T],
    prev: &[u16],
    cur: &mut [u16],
    sum: &mut [u16],
    p1: u16,
    p2: u16,
    prev_min: u16,
) -> u16 {
    let n = cost.len();
    let (prev, cur, sum) = (&prev[..n + 2], &mut cur[1..n + 1], &mut sum[..n]);
    let jump = prev_min.saturating_add(p2);
    // The bulk, a multiple of 64 disparities (or all of a count below LANES), in the
    // compiler's own vector loop, which so never reaches its one-at-a-time rest.
    let bulk = if n < LANES { n } else { n - n % (4 * LANES) };
    let mut m = u16::MAX;
    {
        let (cost, prev) = (&cost[..bulk], &prev[..bulk + 2]);
        let (cur, sum) = (&mut cur[..bulk], &mut sum[..bulk]);
        for i in 0..bulk {
            let near = prev[i].min(prev[i + 2]).saturating_add(p1);
            let best = prev[i + 1].min(near).min(jump);
            let v = cost[i].into().wrapping_add(best.wrapping_sub(prev_min));
            cur[i] = v;
            sum[i] = if ASSIGN { v } else { sum[i].wrapping_add(v) };
            m = m.min(v);
        }
    }
    if bulk == n {
        return m;
    }
    // The rest in chunks of LANES, the last one overlapping the one before.
    let k = (p1, jump, prev_min);
    let mut low = [m; LANES];
    let mut at = bulk;
    while at < n {
        let from = at.min(n - LANES);
        let shifted = |o: usize| prev[from + o..].first_chunk::<LANES>();
        let (c, u, s) = (
            cost[from..].first_chunk::<LANES>(),
            cur[from..].first_chunk_mut::<LANES>(),
            sum[from..].first_chunk_mut::<LANES>(),
        );
        if let (Some(c), Some(l), Some(md), Some(r), Some(u), Some(s)) =
            (c, shifted(0), shifted(1), shifted(2), u, s)
        {
            step_chunk::<T, ASSIGN>(c, [l, md, r], u, s, k, at - from, &mut low);
        }
        at = from + LANES;
    }
    low.into_iter().fold(u16::MAX, u16::min)
}

/// The start of a path: `L(d) = C(d)`.
#[inline(always)]
fn start_impl<T: Cost, const ASSIGN: bool>(cost: &[T], cur: &mut [u16], sum: &mut [u16]) -> u16 {
    let n = cost.len();
    let mut m = u16::MAX;
    for i in 0..n {
        let v: u16 = cost[i].into();
        cur[i + 1] = v;
        sum[i] = if ASSIGN { v } else { sum[i].wrapping_add(v) };
        m = m.min(v);
    }
    m
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn step_avx2<T: Cost, const ASSIGN: bool>(
    cost: &[T],
    prev: &[u16],
    cur: &mut [u16],
    sum: &mut [u16],
    p1: u16,
    p2: u16,
    prev_min: u16,
) -> u16 {
    step_impl::<T, ASSIGN>(cost, prev, cur, sum, p1, p2, prev_min)
}

/// [`step_impl`] with the best instructions this CPU has.
#[inline]
#[allow(clippy::too_many_arguments)]
pub fn step<T: Cost, const ASSIGN: bool>(
    avx2: Option<Avx2>,
    cost: &[T],
    prev: &[u16],
    cur: &mut [u16],
    sum: &mut [u16],
    p1: u16,
    p2: u16,
    prev_min: u16,
) -> u16 {
    #[cfg(target_arch = "x86_64")]
    if avx2.is_some() {
        // SAFETY: an `Avx2` token exists only where `Avx2::detect` found AVX2 on this CPU.
        return unsafe { step_avx2::<T, ASSIGN>(cost, prev, cur, sum, p1, p2, prev_min) };
    }
    let _ = avx2;
    step_impl::<T, ASSIGN>(cost, prev, cur, sum, p1, p2, prev_min)
}

/// One row of a sweep's vertical and diagonal paths (`sgm::Sweep`), as [`vertical_run`] reads
/// it: the row's costs (`w × n`), the predecessor offsets, the intensities, and the line state
/// after the row before (`None` at a sweep's first row), laid out `[x][path][n + 2]` with its
/// minima `[x][path]`.
pub struct VerticalRow<'a, T> {
    pub costs: &'a [T],
    pub n: usize,
    pub dxs: &'a [isize],
    pub gray: &'a [u8],
    /// The row before: its intensities, line state and minima.
    pub prev: Option<(&'a [u8], &'a [u16], &'a [u16])>,
    pub p1: u16,
    /// P2 by |ΔI| between a pixel and its predecessor.
    pub p2t: &'a [u16; 256],
    /// The first path overwrites the sums instead of adding into them.
    pub assign: bool,
}

#[inline(always)]
fn vertical_impl<T: Cost>(
    r: &VerticalRow<'_, T>,
    x0: usize,
    cur: &mut [u16],
    cur_min: &mut [u16],
    sums: &mut [u16],
    stride: usize,
) {
    let (n, k, w) = (r.n, r.dxs.len(), r.gray.len());
    let pad = n + 2;
    if k == 0 {
        return;
    }
    for i in 0..cur_min.len() / k {
        let x = x0 + i;
        let c = &r.costs[x * n..(x + 1) * n];
        let s = &mut sums[i * stride..i * stride + n];
        for (j, &dx) in r.dxs.iter().enumerate() {
            let line = &mut cur[(i * k + j) * pad..(i * k + j + 1) * pad];
            let px = x as isize - dx;
            let first = r.assign && j == 0;
            cur_min[i * k + j] = match r.prev {
                Some((pg, prev, prev_min)) if px >= 0 && (px as usize) < w => {
                    let px = px as usize;
                    let p2 = r.p2t[r.gray[x].abs_diff(pg[px]) as usize];
                    let (pl, pm) = (&prev[(px * k + j) * pad..], prev_min[px * k + j]);
                    if first {
                        step_impl::<T, true>(c, pl, line, s, r.p1, p2, pm)
                    } else {
                        step_impl::<T, false>(c, pl, line, s, r.p1, p2, pm)
                    }
                }
                _ if first => start_impl::<T, true>(c, line, s),
                _ => start_impl::<T, false>(c, line, s),
            };
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn vertical_avx2<T: Cost>(
    r: &VerticalRow<'_, T>,
    x0: usize,
    cur: &mut [u16],
    cur_min: &mut [u16],
    sums: &mut [u16],
    stride: usize,
) {
    vertical_impl(r, x0, cur, cur_min, sums, stride)
}

/// The vertical and diagonal paths of the pixels from `x0` of row `r` (as many as `cur_min`
/// has slots for), into their slices `cur` and `cur_min` of the next line state, and into
/// `sums`: pixel i's at `i · stride` (`stride` 0: one scratch curve for all). One call per run
/// of pixels, so that the steps inline into one loop (a call per step cost about a third of
/// the step's own time at 128 disparities).
pub fn vertical_run<T: Cost>(
    avx2: Option<Avx2>,
    r: &VerticalRow<'_, T>,
    x0: usize,
    cur: &mut [u16],
    cur_min: &mut [u16],
    sums: &mut [u16],
    stride: usize,
) {
    #[cfg(target_arch = "x86_64")]
    if avx2.is_some() {
        // SAFETY: an `Avx2` token exists only where `Avx2::detect` found AVX2 on this CPU.
        return unsafe { vertical_avx2(r, x0, cur, cur_min, sums, stride) };
    }
    let _ = avx2;
    vertical_impl(r, x0, cur, cur_min, sums, stride)
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn horizontal_impl<T: Cost>(
    costs: &[T],
    n: usize,
    gray: &[u8],
    left_to_right: bool,
    (p1, p2t): (u16, &[u16; 256]),
    (prev, cur): (&mut Vec<u16>, &mut Vec<u16>),
    sums: &mut [u16],
) {
    let w = gray.len();
    let mut m = 0u16;
    for i in 0..w {
        let x = if left_to_right { i } else { w - 1 - i };
        let c = &costs[x * n..(x + 1) * n];
        let s = &mut sums[x * n..(x + 1) * n];
        m = if i == 0 {
            start_impl::<T, false>(c, cur, s)
        } else {
            let px = if left_to_right { x - 1 } else { x + 1 };
            let p2 = p2t[gray[x].abs_diff(gray[px]) as usize];
            step_impl::<T, false>(c, prev, cur, s, p1, p2, m)
        };
        std::mem::swap(prev, cur);
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[allow(clippy::too_many_arguments)]
unsafe fn horizontal_avx2<T: Cost>(
    costs: &[T],
    n: usize,
    gray: &[u8],
    left_to_right: bool,
    p: (u16, &[u16; 256]),
    lines: (&mut Vec<u16>, &mut Vec<u16>),
    sums: &mut [u16],
) {
    horizontal_impl(costs, n, gray, left_to_right, p, lines, sums)
}

/// The horizontal path along a row of `gray.len()` pixels (`n` disparities), added into `sums`;
/// `lines` are two padded curves of `n + 2` to swap between.
#[allow(clippy::too_many_arguments)]
pub fn horizontal<T: Cost>(
    avx2: Option<Avx2>,
    costs: &[T],
    n: usize,
    gray: &[u8],
    left_to_right: bool,
    p: (u16, &[u16; 256]),
    lines: (&mut Vec<u16>, &mut Vec<u16>),
    sums: &mut [u16],
) {
    #[cfg(target_arch = "x86_64")]
    if avx2.is_some() {
        // SAFETY: an `Avx2` token exists only where `Avx2::detect` found AVX2 on this CPU.
        return unsafe { horizontal_avx2(costs, n, gray, left_to_right, p, lines, sums) };
    }
    let _ = avx2;
    horizontal_impl(costs, n, gray, left_to_right, p, lines, sums)
}

/// Hamming distances of one left descriptor against a run of right descriptors (the right row
/// reversed, so that disparity d is element d), into `out`.
/// With `SCALE4` the census cost 4·h (≤ 255) is stored instead of h.
#[inline(always)]
fn hamming_impl<const SCALE4: bool>(left: u64, right_rev: &[u64], out: &mut [u8]) {
    for (o, &r) in out.iter_mut().zip(right_rev) {
        let h = (left ^ r).count_ones() as u16;
        *o = if SCALE4 {
            (4 * h).min(255) as u8
        } else {
            h as u8
        };
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,popcnt")]
unsafe fn hamming_avx2<const SCALE4: bool>(left: u64, right_rev: &[u64], out: &mut [u8]) {
    hamming_impl::<SCALE4>(left, right_rev, out)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512bw,avx512vpopcntdq")]
unsafe fn hamming_avx512<const SCALE4: bool>(left: u64, right_rev: &[u64], out: &mut [u8]) {
    hamming_impl::<SCALE4>(left, right_rev, out)
}

/// Which vector instructions the Hamming kernel may use. The vector variants carry their
/// proof tokens, so a `Simd` names only instructions this CPU has.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Simd {
    Base,
    Avx2(Avx2),
    /// AVX-512 with the vector population count.
    Avx512(Avx512Popcnt),
}

impl Simd {
    /// The widest level this CPU runs.
    pub fn detect() -> Simd {
        if let Some(t) = Avx512Popcnt::detect() {
            return Simd::Avx512(t);
        }
        match Avx2::detect() {
            Some(t) => Simd::Avx2(t),
            None => Simd::Base,
        }
    }
}

/// The Hamming distances (or, with `SCALE4`, the census costs 4·h capped at 255) of one
/// pixel's census descriptor at disparities 0..out.len().
#[inline]
pub fn hamming<const SCALE4: bool>(simd: Simd, left: u64, right_rev: &[u64], out: &mut [u8]) {
    #[cfg(target_arch = "x86_64")]
    match simd {
        // SAFETY: the variant's token exists only where its `detect` found those features.
        Simd::Avx512(_) => return unsafe { hamming_avx512::<SCALE4>(left, right_rev, out) },
        // SAFETY: as above.
        Simd::Avx2(_) => return unsafe { hamming_avx2::<SCALE4>(left, right_rev, out) },
        Simd::Base => {}
    }
    let _ = simd;
    hamming_impl::<SCALE4>(left, right_rev, out)
}

/// Winner-takes-all of one cost curve: the index and value of the first minimum, and the
/// smallest cost more than one step away from it (`u16::MAX` if none). The minimum is taken
/// over keys `cost << 16 | d`, so one vectorisable `u32` min finds both the cost and the first
/// index.
#[inline(always)]
pub(crate) fn argmin(c: &[u16]) -> (usize, u16, u16) {
    let key = c
        .iter()
        .enumerate()
        .map(|(d, &v)| ((v as u32) << 16) | d as u32)
        .fold(u32::MAX, u32::min);
    let (best, m) = ((key & 0xFFFF) as usize, (key >> 16) as u16);
    let lo = c[..best.saturating_sub(1)]
        .iter()
        .copied()
        .fold(u16::MAX, u16::min);
    let hi = c
        .get(best + 2..)
        .unwrap_or(&[])
        .iter()
        .copied()
        .fold(u16::MAX, u16::min);
    (best, m, lo.min(hi))
}

/// Folds one left pixel's curve into the right view's running minimum: `rk[d]` belongs to
/// right pixel x − d and holds the key `cost << 16 | d` of its best match so far.
#[inline(always)]
pub(crate) fn right_update(c: &[u16], rk: &mut [u32]) {
    for (d, (&v, k)) in c.iter().zip(rk.iter_mut()).enumerate() {
        *k = (*k).min(((v as u32) << 16) | d as u32);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn step_matches_the_recurrence_on_both_paths() {
        let cost: Vec<u8> = vec![5, 1, 9, 3];
        // prev L' = [4, 0, 7, 2], padded with sentinels.
        let s = u16::MAX / 2;
        let prev = vec![s, 4, 0, 7, 2, s];
        for avx2 in [None, Avx2::detect()] {
            let mut cur = vec![s; 6];
            let mut sum = vec![100u16; 4];
            let m = step::<u8, false>(avx2, &cost, &prev, &mut cur, &mut sum, 2, 6, 0);
            // d=0: min(4, 0+2, 0+6) = 2 → 7; d=1: min(0, ..) = 0 → 1;
            // d=2: min(7, 0+2 (d=1), 6) = 2 → 11; d=3: min(2, 7+2, 6) = 2 → 5.
            assert_eq!(&cur[1..5], &[7, 1, 11, 5]);
            assert_eq!(sum, vec![107, 101, 111, 105]);
            assert_eq!(m, 1);
        }
    }
}

#[cfg(test)]
mod simd_tests {
    use super::*;

    #[test]
    fn chunked_steps_equal_the_plain_recurrence_for_every_count() {
        // Every disparity count through the chunked and the whole-loop paths, both builds, both
        // cost types, adding and assigning.
        fn plain(cost: &[u16], prev: &[u16], sum: &mut [u16], assign: bool) -> (Vec<u16>, u16) {
            let (p1, p2, pm) = (7u16, 90u16, 11u16);
            let mut cur = vec![0u16; cost.len()];
            for d in 0..cost.len() {
                let near = prev[d].min(prev[d + 2]).saturating_add(p1);
                let v = cost[d] + prev[d + 1].min(near).min(pm + p2) - pm;
                cur[d] = v;
                sum[d] = if assign { v } else { sum[d].wrapping_add(v) };
            }
            let m = cur.iter().copied().min().unwrap_or(u16::MAX);
            (cur, m)
        }
        for n in (1..=80).chain([120, 127, 128, 129, 200, 240, 256]) {
            let cost8: Vec<u8> = (0..n).map(|d| (d * 37 % 101) as u8).collect();
            let cost16: Vec<u16> = cost8.iter().map(|&c| c as u16 * 3).collect();
            let mut prev: Vec<u16> = (0..n + 2).map(|d| (d * 53 % 211) as u16 + 11).collect();
            prev[0] = u16::MAX / 2;
            prev[n + 1] = u16::MAX / 2;
            let sum0: Vec<u16> = (0..n).map(|d| (d * 13) as u16).collect();
            for avx2 in [None, Avx2::detect()] {
                for assign in [false, true] {
                    for wide in [false, true] {
                        let c16 = if wide {
                            cost16.clone()
                        } else {
                            cost8.iter().map(|&c| c as u16).collect()
                        };
                        let mut want_sum = sum0.clone();
                        let (want, want_m) = plain(&c16, &prev, &mut want_sum, assign);
                        let (mut cur, mut sum) = (vec![0u16; n + 2], sum0.clone());
                        let m = match (wide, assign) {
                            (true, true) => step::<u16, true>(
                                avx2, &cost16, &prev, &mut cur, &mut sum, 7, 90, 11,
                            ),
                            (true, false) => step::<u16, false>(
                                avx2, &cost16, &prev, &mut cur, &mut sum, 7, 90, 11,
                            ),
                            (false, true) => {
                                step::<u8, true>(avx2, &cost8, &prev, &mut cur, &mut sum, 7, 90, 11)
                            }
                            (false, false) => step::<u8, false>(
                                avx2, &cost8, &prev, &mut cur, &mut sum, 7, 90, 11,
                            ),
                        };
                        let case = format!("n {n}, avx2 {avx2:?}, assign {assign}, u16 {wide}");
                        assert_eq!(&cur[1..n + 1], &want[..], "{case}");
                        assert_eq!(sum, want_sum, "{case}");
                        assert_eq!(m, want_m, "{case}");
                    }
                }
            }
        }
    }

    #[test]
    fn every_hamming_level_agrees() {
        let right: Vec<u64> = (0..100u64)
            .map(|i| i.wrapping_mul(0x9E37_79B9_7F4A_7C15))
            .collect();
        let mut want = vec![0u8; 100];
        hamming::<false>(Simd::Base, 0xDEAD_BEEF_1234_5678, &right, &mut want);
        assert_eq!(
            want[3],
            (0xDEAD_BEEF_1234_5678u64 ^ right[3]).count_ones() as u8
        );
        let levels = [
            Avx2::detect().map(Simd::Avx2),
            Avx512Popcnt::detect().map(Simd::Avx512),
        ];
        for level in levels.into_iter().flatten() {
            let mut got = vec![0u8; 100];
            hamming::<false>(level, 0xDEAD_BEEF_1234_5678, &right, &mut got);
            assert_eq!(got, want, "{level:?}");
        }
    }

    #[test]
    fn argmin_finds_the_first_minimum_and_right_update_keeps_the_best() {
        let c = [9u16, 3, 7, 3, 8];
        assert_eq!(argmin(&c), (1, 3, 3));
        let key = |cost: u32, d: u32| cost << 16 | d;
        let mut rk = [key(5, 4), key(5, 4), key(5, 4), key(1, 4), key(5, 4)];
        right_update(&c, &mut rk);
        assert_eq!(rk, [key(5, 4), key(3, 1), key(5, 4), key(1, 4), key(5, 4)]);
    }
}
