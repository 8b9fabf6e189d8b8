//! From an aggregated volume to a disparity map: winner-takes-all with parabolic sub-pixel
//! refinement, the left–right consistency check, and hole filling.

use rayon::prelude::*;

use super::kernels::{argmin, right_update};
use super::Volume;
use crate::map::flood_fill4;
use crate::simd::Avx2;
use crate::Map;

/// Left disparity (sub-pixel when asked) and right disparity (integer, from the same volume:
/// d_R(x) = argmin_d S(x + d, d)). With `uniqueness` u > 0 (%), a left pixel is rejected when
/// a cost more than one step away from the winner is within u % of it:
/// `second·(100 − u) ≤ best·100`, as OpenCV's uniqueness ratio.
///
/// `parts` are partial sums of the aggregated volume (one volume, or the two halves of
/// the matcher's two-threaded aggregation, `sgm::aggregate_halves`), added here pixel by pixel.
///
/// `right_reference`: the volume is referenced to the right image (`R(x_r, d)` matches left
/// pixel x_r + d), so a pixel's disparities are limited by the right border instead of the left,
/// and the second map returned is meaningless.
pub fn wta(
    parts: &[&Volume<u16>],
    subpixel: bool,
    uniqueness: u8,
    right_reference: bool,
) -> (Map, Map) {
    let Some(agg) = parts.first() else {
        return (Map::invalid(0, 0), Map::invalid(0, 0));
    };
    let (w, h, n) = (agg.width, agg.height, agg.ndisp);
    let offset: u32 = parts.iter().map(|p| p.offset).sum();
    let mut left = Map::invalid(w, h);
    let mut right = Map::invalid(w, h);
    let rows: Vec<&[u16]> = parts.iter().map(|p| p.data.as_slice()).collect();
    let args = WtaRow {
        w,
        n,
        subpixel,
        uniqueness,
        offset,
        right_reference,
    };
    wta_block(&args, &rows, &mut left.data, &mut right.data);
    (left, right)
}

/// [`wta`] of a block of consecutive rows: `parts` are the partial sums of those rows
/// (`rows × w × n` each), `left` and `right` the rows' output (`rows × w`), filled in parallel.
pub fn wta_block(a: &WtaRow, parts: &[&[u16]], left: &mut [f32], right: &mut [f32]) {
    let (w, n) = (a.w, a.n);
    if w == 0 {
        return;
    }
    let avx2 = Avx2::detect();
    left.par_chunks_mut(w)
        .zip(right.par_chunks_mut(w))
        .enumerate()
        .for_each(|(y, (lrow, rrow))| {
            let rows: Vec<&[u16]> = parts
                .iter()
                .map(|p| &p[y * w * n..(y + 1) * w * n])
                .collect();
            wta_one_row(avx2, a, &rows, lrow, rrow);
        });
}

/// [`wta`] of one row: `rows` are the partial sums' rows (`w × n` each), `lrow` and `rrow` its
/// output, with AVX2 where the token says this CPU has it.
pub fn wta_one_row(
    avx2: Option<Avx2>,
    a: &WtaRow,
    rows: &[&[u16]],
    lrow: &mut [f32],
    rrow: &mut [f32],
) {
    #[cfg(target_arch = "x86_64")]
    if avx2.is_some() {
        // SAFETY: an `Avx2` token exists only where `Avx2::detect` found AVX2 on this CPU.
        unsafe { wta_row_avx2(a, rows, lrow, rrow) };
        return;
    }
    let _ = avx2;
    wta_row(a, rows, lrow, rrow);
}

/// What [`wta`] does to each row (see there).
pub struct WtaRow {
    pub w: usize,
    pub n: usize,
    pub subpixel: bool,
    pub uniqueness: u8,
    /// The constant every aggregated cost carries, removed before the uniqueness ratio.
    pub offset: u32,
    pub right_reference: bool,
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn wta_row_avx2(a: &WtaRow, rows: &[&[u16]], lrow: &mut [f32], rrow: &mut [f32]) {
    wta_row(a, rows, lrow, rrow)
}

/// One row of [`wta`]; `rows` are the partial sums' rows (`w × n` each).
#[inline(always)]
fn wta_row(a: &WtaRow, rows: &[&[u16]], lrow: &mut [f32], rrow: &mut [f32]) {
    let (w, n) = (a.w, a.n);
    // Right view, indexed by w − 1 − x_r so that one left pixel's disparities are contiguous.
    let mut rk = vec![u32::MAX; w + n];
    let mut total = vec![0u16; n];
    for x in 0..w {
        let top = if a.right_reference {
            n.min(w - x)
        } else {
            n.min(x + 1)
        };
        let t = &mut total[..top];
        t.copy_from_slice(&rows[0][x * n..x * n + top]);
        for r in &rows[1..] {
            for (t, &v) in t.iter_mut().zip(&r[x * n..x * n + top]) {
                *t = t.wrapping_add(v);
            }
        }
        let c: &[u16] = t;
        let base = w - 1 - x;
        if !a.right_reference {
            right_update(c, &mut rk[base..base + top]);
        }
        let (best, min, second) = argmin(c);
        // `second == u16::MAX`: no cost more than one step from the winner.
        let ambiguous = a.uniqueness > 0 && second != u16::MAX && {
            let (second, min) = (
                (second as u32).saturating_sub(a.offset),
                (min as u32).saturating_sub(a.offset),
            );
            second * (100 - a.uniqueness as u32) <= min * 100
        };
        if ambiguous {
            lrow[x] = f32::NAN;
            continue;
        }
        let mut v = best as f32;
        if a.subpixel && best > 0 && best + 1 < top {
            let (p, q, r) = (c[best - 1] as f32, c[best] as f32, c[best + 1] as f32);
            let den = p - 2.0 * q + r;
            if den > 0.0 {
                v += ((p - r) / (2.0 * den)).clamp(-0.5, 0.5);
            }
        }
        lrow[x] = v;
    }
    for (xr, r) in rrow.iter_mut().enumerate() {
        *r = (rk[w - 1 - xr] & 0xFFFF) as f32;
    }
}

/// Removes speckles: 4-connected regions whose neighbouring disparities differ by at most
/// `range` px and that hold at most `max_size` pixels become invalid (OpenCV's speckle filter).
pub fn remove_speckles(map: &mut Map, max_size: usize, range: f32) {
    if max_size == 0 {
        return;
    }
    let (w, h) = (map.width, map.height);
    let mut seen = vec![false; w * h];
    let mut region: Vec<usize> = Vec::new();
    for start in 0..w * h {
        if seen[start] || map.data[start].is_nan() {
            continue;
        }
        seen[start] = true;
        let data = &map.data;
        flood_fill4(w, h, start, &mut region, |i, j| {
            let ok = !seen[j] && !data[j].is_nan() && (data[j] - data[i]).abs() <= range;
            seen[j] |= ok;
            ok
        });
        if region.len() <= max_size {
            for &i in &region {
                map.data[i] = f32::NAN;
            }
        }
    }
}

/// Invalidates left pixels whose disparity disagrees with the right view's by more than `tol`.
pub fn lr_check(left: &mut Map, right: &Map, tol: f32) {
    let w = left.width;
    left.data
        .par_chunks_mut(w)
        .enumerate()
        .for_each(|(y, row)| {
            for (x, d) in row.iter_mut().enumerate() {
                if d.is_nan() {
                    continue;
                }
                let xr = (x as f32 - *d).round();
                if xr < 0.0 || (right.get(xr as usize, y) - *d).abs() > tol {
                    *d = f32::NAN;
                }
            }
        });
}

/// The KITTI stereo devkit's background interpolation: along each row, a run of invalid pixels
/// between two valid ones takes the smaller (farther) of the two disparities; rows are then
/// extrapolated to the left and right borders, and columns to the top and bottom borders.
pub fn fill_background(map: &Map) -> Map {
    let (w, h) = (map.width, map.height);
    let mut out = map.clone();
    out.data.par_chunks_mut(w).for_each(|row| {
        let mut count = 0usize;
        for u in 0..w {
            if !row[u].is_nan() {
                if count > 0 {
                    let (u1, u2) = (u - count, u - 1);
                    if u1 > 0 {
                        let v = row[u1 - 1].min(row[u2 + 1]);
                        row[u1..=u2].fill(v);
                    }
                }
                count = 0;
            } else {
                count += 1;
            }
        }
        if let Some(first) = row.iter().position(|v| !v.is_nan()) {
            let v = row[first];
            row[..first].fill(v);
        }
        if let Some(last) = row.iter().rposition(|v| !v.is_nan()) {
            let v = row[last];
            row[last + 1..].fill(v);
        }
    });
    for u in 0..w {
        if let Some(first) = (0..h).find(|&v| !out.get(u, v).is_nan()) {
            let val = out.get(u, first);
            for v in 0..first {
                out.set(u, v, val);
            }
        }
        if let Some(last) = (0..h).rev().find(|&v| !out.get(u, v).is_nan()) {
            let val = out.get(u, last);
            for v in last + 1..h {
                out.set(u, v, val);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn background_fill_takes_the_farther_side_and_extrapolates() {
        let n = f32::NAN;
        let m = Map::from_values(6, 2, vec![n, 5.0, n, n, 9.0, n, n, n, n, n, n, n]);
        let f = fill_background(&m);
        assert_eq!(&f.data[..6], &[5.0, 5.0, 5.0, 5.0, 9.0, 9.0]);
        assert_eq!(&f.data[6..], &[5.0, 5.0, 5.0, 5.0, 9.0, 9.0]);
    }

    #[test]
    fn speckles_go_big_regions_stay() {
        let mut m = Map::from_values(6, 1, vec![1.0, 1.5, 9.0, 2.0, 2.5, 3.0]);
        remove_speckles(&mut m, 2, 1.0);
        // {1, 1.5} (2 px) and {9} go; {2, 2.5, 3} (3 px) stays.
        assert!(m.data[0].is_nan() && m.data[1].is_nan() && m.data[2].is_nan());
        assert_eq!(&m.data[3..], &[2.0, 2.5, 3.0]);
    }

    #[test]
    fn uniqueness_rejects_ambiguous_pixels() {
        // Minimum 10 at d = 1; d = 3 costs 10.5: within 10 %.
        let agg = Volume {
            width: 4,
            height: 1,
            ndisp: 4,
            offset: 0,
            data: [[0u16; 4]; 3]
                .concat()
                .into_iter()
                .chain([50, 10, 30, 11])
                .collect(),
        };
        assert!(wta(&[&agg], false, 10, false).0.get(3, 0).is_nan());
        assert_eq!(wta(&[&agg], false, 5, false).0.get(3, 0), 1.0);
        // Two halves add up to the same volume.
        let half = Volume {
            data: agg.data.iter().map(|v| v / 2).collect(),
            ..agg.clone()
        };
        let rest = Volume {
            data: agg.data.iter().map(|v| v - v / 2).collect(),
            ..agg.clone()
        };
        let bits = |m: Map| m.data.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(
            bits(wta(&[&half, &rest], true, 10, false).0),
            bits(wta(&[&agg], true, 10, false).0)
        );
    }

    #[test]
    fn wta_subpixel_and_lr_check() {
        // One row, 8 px, 4 disparities; every pixel's minimum at d = 2 with a symmetric parabola
        // except pixel 5 whose curve leans towards d = 3.
        let (w, n) = (8, 4);
        let mut data = Vec::new();
        for x in 0..w {
            data.extend_from_slice(if x == 5 {
                &[30u16, 20, 10, 12]
            } else {
                &[30u16, 20, 10, 20]
            });
        }
        let agg = Volume {
            width: w,
            height: 1,
            ndisp: n,
            offset: 0,
            data,
        };
        let (mut l, r) = wta(&[&agg], true, 0, false);
        assert_eq!(l.get(4, 0), 2.0);
        let v = l.get(5, 0);
        assert!(v > 2.0 && v < 2.5, "{v}");
        // Pixels 0, 1 cannot reach d = 2 within the image.
        assert!(l.get(1, 0) < 2.0);
        assert_eq!(r.get(2, 0), 2.0);
        lr_check(&mut l, &r, 1.0);
        assert_eq!(l.get(4, 0), 2.0);
    }
}
