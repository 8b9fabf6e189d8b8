//! From an aggregated volume to a disparity map: winner-takes-all with parabolic sub-pixel
//! refinement, the left–right consistency check, and hole filling.

use rayon::prelude::*;

use super::Volume;
use crate::Map;

/// Left disparity (sub-pixel when asked) and right disparity (integer, from the same volume:
/// d_R(x) = argmin_d S(x + d, d)).
pub fn wta(agg: &Volume<u16>, subpixel: bool) -> (Map, Map) {
    let (w, h, n) = (agg.width, agg.height, agg.ndisp);
    let mut left = Map::invalid(w, h);
    let mut right = Map::invalid(w, h);
    left.data
        .par_chunks_mut(w)
        .zip(right.data.par_chunks_mut(w))
        .enumerate()
        .for_each(|(y, (lrow, rrow))| {
            for x in 0..w {
                let c = agg.at(x, y);
                let top = n.min(x + 1);
                let mut best = 0;
                for d in 1..top {
                    if c[d] < c[best] {
                        best = d;
                    }
                }
                let mut v = best as f32;
                if subpixel && best > 0 && best + 1 < top {
                    let (a, b, e) = (c[best - 1] as f32, c[best] as f32, c[best + 1] as f32);
                    let den = a - 2.0 * b + e;
                    if den > 0.0 {
                        v += ((a - e) / (2.0 * den)).clamp(-0.5, 0.5);
                    }
                }
                lrow[x] = v;
                // Right image pixel x sees left pixel x + d.
                let mut rbest = 0;
                let mut rcost = u16::MAX;
                for d in 0..n.min(w - x) {
                    let cd = agg.at(x + d, y)[d];
                    if cd < rcost {
                        rcost = cd;
                        rbest = d;
                    }
                }
                rrow[x] = rbest as f32;
            }
        });
    (left, right)
}

/// Invalidates left pixels whose disparity disagrees with the right view's by more than `tol`.
pub fn lr_check(left: &mut Map, right: &Map, tol: f32) {
    let w = left.width;
    left.data.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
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
    fn wta_subpixel_and_lr_check() {
        // One row, 8 px, 4 disparities; every pixel's minimum at d = 2 with a symmetric parabola
        // except pixel 5 whose curve leans towards d = 3.
        let (w, n) = (8, 4);
        let mut data = Vec::new();
        for x in 0..w {
            data.extend_from_slice(if x == 5 { &[30u16, 20, 10, 12] } else { &[30u16, 20, 10, 20] });
        }
        let agg = Volume { width: w, height: 1, ndisp: n, data };
        let (mut l, r) = wta(&agg, true);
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
