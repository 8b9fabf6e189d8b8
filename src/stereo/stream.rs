//! The streamed matcher: the same SGM, the same sums, in memory that grows with `W·D·√H`
//! instead of the `W·H·D` volume.
//!
//! SGM's vertical and diagonal paths cross the whole image, so a strip cannot be aggregated on
//! its own without changing the result. Instead the rows are cut into blocks of about √(1.5 H)
//! rows ([`block_rows`]) and two passes are made:
//!
//! 1. the bottom-up sweep runs once over the image (its vertical and diagonal paths only) and
//!    keeps its line buffers at every block boundary — a checkpoint is `W × 3 × (D + 3)` values;
//! 2. block by block from the top, the bottom-up sweep is re-run over the block from its
//!    checkpoint (now with the right-to-left path) while the top-down sweep carries on from the
//!    previous block (with the left-to-right path), each into its own block of partial sums;
//!    the block's rows are then handed on (winner-takes-all, or a slice).
//!
//! With 5 paths (OpenCV StereoSGBM's set, every path from the left, the right or above; see
//! [`super::sgm::halves`]) no path runs against the rows' order: there is no pass 1, and one
//! pass from the top computes each cost row once for both sweeps. Its memory grows with `W·D`.
//!
//! Every path sees exactly the costs and predecessors it sees in the full-volume sweeps, so the
//! partial sums — and the disparities — are bit for bit those of [`super::sgm::aggregate_halves`]
//! (tested below). Costs come row by row from a [`CostRows`] source (the census descriptors, or
//! a guided view of them), so the raw volume is never held either.

use std::ops::Range;

use super::disparity::{wta_block, WtaRow};
use super::rows::CostRows;
use super::sgm::{halves, total_offset, Half, Lines, Sweep};
use super::StereoParams;
use crate::Map;

/// Rows a block has when no sweep is checkpointed (5 paths): the block's sums are all it
/// holds, and its rows share the winner-takes-all's threads.
const UNCHECKPOINTED_BLOCK: usize = 8;

/// The vertical and diagonal paths of the sweep whose line state is checkpointed (0 with 5
/// paths, where none is).
fn checkpointed_paths(paths: u8) -> usize {
    halves(paths)
        .iter()
        .filter(|h| h.needs_checkpoints())
        .map(|h| h.dxs.len())
        .sum()
}

/// The block height that holds the least: the checkpoints take H / B line states of
/// [`Lines::bytes`] each, the two partial sums of a block 4·W·D bytes per row, so
/// B = √(H · k / 2) for the k vertical and diagonal paths of the checkpointed sweep (3 with 8
/// paths). With none checkpointed, [`UNCHECKPOINTED_BLOCK`] rows.
pub fn block_rows(h: usize, paths: u8) -> usize {
    let k = checkpointed_paths(paths);
    let rows = if k == 0 {
        UNCHECKPOINTED_BLOCK
    } else {
        (h as f64 * k as f64 / 2.0).sqrt().ceil() as usize
    };
    rows.clamp(1, h.max(1))
}

/// Runs of pixels each row of pass 1 is cut into, so that both threads share its sweep while
/// one of them also computes the next row's costs (one sweep with a cost row beside it left a
/// thread idle for about half of pass 1).
const PASS1_RUNS: usize = 4;

/// Bytes the streamed aggregation of a `w × h × n` volume of `cost_bytes`-byte costs holds at
/// once, with `block` rows a block: the checkpoints, the block's two partial sums, the two
/// sweeps' line buffers, four cost rows.
pub fn bytes(w: usize, h: usize, n: usize, paths: u8, cost_bytes: usize, block: usize) -> u64 {
    let k = checkpointed_paths(paths);
    let checkpoints = if k == 0 {
        0
    } else {
        h.div_ceil(block.max(1)) as u64 * Lines::bytes(w, k, n) as u64
    };
    let lines: u64 = halves(paths)
        .iter()
        .map(|half| 2 * Lines::bytes(w, half.dxs.len(), n) as u64)
        .sum();
    let block_bytes = (block * w * n * 4) as u64;
    let rows = (4 * w * n * cost_bytes) as u64;
    checkpoints + lines + block_bytes + rows
}

/// Aggregates `src` over all of `params.paths` paths, handing each block of rows to `consumer`
/// with its two partial sums, one per [`Half`] in [`halves`]' order (`rows × w × n` each,
/// wrapping `u16` like the full-volume halves). Blocks come in order from the top. `gray` is
/// the reference image's intensity.
///
/// With a bottom-up half each sweep computes its cost rows as it goes, one row at a time,
/// instead of holding a block of them: the rows' costs are computed three times (once in pass
/// 1, once per sweep in pass 2) against twice, and a block's costs (a third of its bytes with
/// GSM's 16-bit costs) are never held. With two top-down halves both read one cost row.
pub fn aggregate_blocks<R>(
    src: &R,
    gray: &[u8],
    params: &StereoParams,
    block: usize,
    consumer: impl FnMut(Range<usize>, &[u16], &[u16]),
) where
    R: CostRows + ?Sized,
{
    let (w, h, n) = src.dims();
    if w == 0 || h == 0 || n == 0 {
        return;
    }
    let [first, second] = halves(params.paths);
    let block = block.clamp(1, h);
    if second.down {
        one_pass(src, gray, params, block, [first, second], consumer);
    } else {
        two_passes(src, gray, params, block, [first, second], consumer);
    }
}

/// [`aggregate_blocks`] for two top-down halves: one pass from the top, each cost row computed
/// once (beside the second half's sweep of the row above) and read by both sweeps.
fn one_pass<R>(
    src: &R,
    gray: &[u8],
    params: &StereoParams,
    block: usize,
    [a, b]: [Half; 2],
    mut consumer: impl FnMut(Range<usize>, &[u16], &[u16]),
) where
    R: CostRows + ?Sized,
{
    let (w, h, n) = src.dims();
    let row_len = w * n;
    let mut sa = Sweep::new(gray, w, n, params, a);
    let mut sb = Sweep::new(gray, w, n, params, b);
    let (mut cur, mut next) = (
        vec![R::T::default(); row_len],
        vec![R::T::default(); row_len],
    );
    src.fill_row(0, &mut cur);
    let mut sum_a = vec![0u16; block * row_len];
    let mut sum_b = vec![0u16; block * row_len];
    for y0 in (0..h).step_by(block) {
        let rows = y0..(y0 + block).min(h);
        let m = rows.len();
        let (ra, rb) = (&mut sum_a[..m * row_len], &mut sum_b[..m * row_len]);
        for (i, (ra, rb)) in ra
            .chunks_exact_mut(row_len)
            .zip(rb.chunks_exact_mut(row_len))
            .enumerate()
        {
            let y = y0 + i;
            let (cur_row, next_row) = (&cur, &mut next);
            rayon::join(
                || sa.row(y, cur_row, ra, true, true),
                || {
                    sb.row(y, cur_row, rb, true, true);
                    if y + 1 < h {
                        src.fill_row(y + 1, next_row);
                    }
                },
            );
            std::mem::swap(&mut cur, &mut next);
        }
        consumer(rows, ra, rb);
    }
}

/// [`aggregate_blocks`] for a top-down half `a` and a bottom-up one `b`: pass 1 checkpoints
/// `b`'s line state, pass 2 runs both over each block.
fn two_passes<R>(
    src: &R,
    gray: &[u8],
    params: &StereoParams,
    block: usize,
    [a, b]: [Half; 2],
    mut consumer: impl FnMut(Range<usize>, &[u16], &[u16]),
) where
    R: CostRows + ?Sized,
{
    let (w, h, n) = src.dims();
    let row_len = w * n;
    let blocks = h.div_ceil(block);
    let span = |b: usize| b * block..((b + 1) * block).min(h);
    let cost_row = || vec![R::T::default(); row_len];

    // Pass 1: the bottom-up sweep's state entering each block from below, over the rows of
    // blocks 1.. from the bottom; each row's costs are computed while the row below it is
    // swept.
    let mut checkpoints: Vec<Option<Lines>> = vec![None; blocks];
    {
        let mut up = Sweep::new(gray, w, n, params, b);
        let (mut cur, mut next) = (cost_row(), cost_row());
        // `block` ≤ h: the first row of block 1, or h when there is one block.
        let first = block;
        if first < h {
            src.fill_row(h - 1, &mut cur);
        }
        for y in (first..h).rev() {
            if y == h - 1 || (y + 1) % block == 0 {
                checkpoints[y / block] = Some(up.state.clone());
            }
            rayon::join(
                || {
                    if y > first {
                        src.fill_row(y - 1, &mut next);
                    }
                },
                || up.row_state(y, &cur, PASS1_RUNS),
            );
            std::mem::swap(&mut cur, &mut next);
        }
        checkpoints[0] = Some(up.state.clone());
    }

    // Pass 2: block by block from the top, both sweeps over the block, each computing its
    // own cost rows.
    let mut down = Sweep::new(gray, w, n, params, a);
    let mut up = Sweep::new(gray, w, n, params, b);
    let (mut up_costs, mut down_costs) = (cost_row(), cost_row());
    let mut sum_up = vec![0u16; block * row_len];
    let mut sum_down = vec![0u16; block * row_len];
    for (b, checkpoint) in checkpoints.iter_mut().enumerate() {
        let rows = span(b);
        let m = rows.len();
        if let Some(state) = checkpoint.take() {
            up.state = state;
        }
        let (su, sd) = (&mut sum_up[..m * row_len], &mut sum_down[..m * row_len]);
        let y0 = rows.start;
        rayon::join(
            || {
                for i in (0..m).rev() {
                    src.fill_row(y0 + i, &mut up_costs);
                    let r = i * row_len..(i + 1) * row_len;
                    up.row(y0 + i, &up_costs, &mut su[r], true, true);
                }
            },
            || {
                for i in 0..m {
                    src.fill_row(y0 + i, &mut down_costs);
                    let r = i * row_len..(i + 1) * row_len;
                    down.row(y0 + i, &down_costs, &mut sd[r], true, true);
                }
            },
        );
        consumer(rows, sd, su);
    }
}

/// [`super::aggregate_wta`] on a streamed source: the left (or reference) view's disparity and
/// the right view's, bit for bit those of the full-volume matcher.
pub fn aggregate_wta<R>(
    src: &R,
    gray: &[u8],
    params: &StereoParams,
    uniqueness: u8,
    right_reference: bool,
    block: usize,
) -> (Map, Map)
where
    R: CostRows + ?Sized,
{
    let (w, h, n) = src.dims();
    let mut left = Map::invalid(w, h);
    let mut right = Map::invalid(w, h);
    let args = WtaRow {
        w,
        n,
        subpixel: params.subpixel,
        uniqueness,
        offset: total_offset(src.offset(), params.paths),
        right_reference,
    };
    aggregate_blocks(src, gray, params, block, |rows, a, b| {
        let px = rows.start * w..rows.end * w;
        wta_block(
            &args,
            &[a, b],
            &mut left.data[px.clone()],
            &mut right.data[px],
        );
    });
    (left, right)
}

/// One aggregated row (`w × n`, the sum over all paths) of a streamed source.
pub fn aggregated_row<R>(
    src: &R,
    gray: &[u8],
    params: &StereoParams,
    y: usize,
    block: usize,
) -> Vec<u16>
where
    R: CostRows + ?Sized,
{
    let (w, _, n) = src.dims();
    let mut out = vec![0u16; w * n];
    aggregate_blocks(src, gray, params, block, |rows, first, second| {
        if rows.contains(&y) {
            let r = (y - rows.start) * w * n..(y - rows.start + 1) * w * n;
            for ((o, &a), &b) in out.iter_mut().zip(&first[r.clone()]).zip(&second[r]) {
                *o = a.wrapping_add(b);
            }
        }
    });
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stereo::{sgm, Volume};

    fn volume(w: usize, h: usize, n: usize, offset: u32) -> Volume<u16> {
        Volume {
            width: w,
            height: h,
            ndisp: n,
            offset,
            data: (0..w * h * n)
                .map(|i| ((i * 7919 + i / 5 * 31) % 97) as u16 + offset as u16)
                .collect(),
        }
    }

    /// Every block height gives the full-volume sums and disparities exactly.
    #[test]
    fn streamed_sums_equal_the_full_volume_for_any_block_height() {
        let (w, h, n) = (17usize, 23usize, 9usize);
        let cv = volume(w, h, n, 3);
        let gray: Vec<u8> = (0..w * h).map(|i| ((i * 37) % 200) as u8).collect();
        for paths in [4u8, 5, 8] {
            let p = StereoParams {
                paths,
                p1: 5,
                p2: 40,
                ..Default::default()
            };
            let full = sgm::aggregate(&cv, &gray, &p);
            let (fl, fr) = crate::stereo::aggregate_wta(&cv, &gray, &p, 10, false);
            for block in [1, 2, 5, 7, 23, 40] {
                let mut total = vec![0u16; w * h * n];
                let mut seen = Vec::new();
                aggregate_blocks(&cv, &gray, &p, block, |rows, a, b| {
                    seen.push(rows.clone());
                    let o = rows.start * w * n;
                    for (i, (&a, &b)) in a.iter().zip(b).enumerate() {
                        total[o + i] = a.wrapping_add(b);
                    }
                });
                assert_eq!(seen.first().map(|r| r.start), Some(0));
                assert_eq!(seen.last().map(|r| r.end), Some(h));
                assert_eq!(total, full.data, "{paths} paths, block {block}");
                let (l, r) = aggregate_wta(&cv, &gray, &p, 10, false, block);
                let bits = |m: &Map| m.data.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&l), bits(&fl), "left, block {block}");
                assert_eq!(bits(&r), bits(&fr), "right, block {block}");
                let y = h / 2;
                assert_eq!(
                    aggregated_row(&cv, &gray, &p, y, block),
                    full.row(y).to_vec()
                );
            }
        }
    }

    #[test]
    fn memory_grows_with_the_square_root_of_the_height() {
        let at = |h: usize| bytes(1000, h, 128, 8, 2, block_rows(h, 8)) as f64;
        // 16× the rows: about 4× the memory, far from 16×.
        let ratio = at(4000) / at(250);
        assert!((3.0..6.0).contains(&ratio), "{ratio}");
    }
}
