//! Census transform: one bit per window pixel (centre excluded), set when it is darker than the
//! centre. Borders replicate the edge pixels.

use rayon::prelude::*;

/// Census descriptors of a `w × h` gray image with a `win_w × win_h` window (≤ 65 pixels).
/// The image is padded once (edge replication) so the inner loop runs over whole rows for each
/// window offset, which the compiler vectorises.
pub fn census(gray: &[u8], w: usize, h: usize, win_w: usize, win_h: usize) -> Vec<u64> {
    let (rx, ry) = (win_w / 2, win_h / 2);
    let pw = w + 2 * rx;
    let mut padded = vec![0u8; pw * (h + 2 * ry)];
    for (py, prow) in padded.chunks_mut(pw).enumerate() {
        let y = py.saturating_sub(ry).min(h - 1);
        let src = &gray[y * w..(y + 1) * w];
        for (px, v) in prow.iter_mut().enumerate() {
            *v = src[px.saturating_sub(rx).min(w - 1)];
        }
    }
    let mut out = vec![0u64; w * h];
    let avx2 = crate::simd::Avx2::detect();
    out.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        let args = (padded.as_slice(), pw, y, win_w, win_h);
        #[cfg(target_arch = "x86_64")]
        if avx2.is_some() {
            // SAFETY: an `Avx2` token exists only where `Avx2::detect` found AVX2 on this CPU.
            unsafe { census_row_avx2(args, row) };
            return;
        }
        let _ = avx2;
        census_row(args, row);
    });
    out
}

type RowArgs<'a> = (&'a [u8], usize, usize, usize, usize);

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn census_row_avx2(args: RowArgs, row: &mut [u64]) {
    census_row(args, row)
}

/// One output row: for each window offset, one pass over the whole row.
#[inline(always)]
fn census_row((padded, pw, y, win_w, win_h): RowArgs, row: &mut [u64]) {
    let (rx, ry, w) = (win_w / 2, win_h / 2, row.len());
    let centre = &padded[(y + ry) * pw + rx..(y + ry) * pw + rx + w];
    for dy in 0..win_h {
        for dx in 0..win_w {
            if dx == rx && dy == ry {
                continue;
            }
            let nb = &padded[(y + dy) * pw + dx..(y + dy) * pw + dx + w];
            for ((d, &n), &c) in row.iter_mut().zip(nb).zip(centre) {
                *d = (*d << 1) | (n < c) as u64;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bits_mark_darker_neighbours() {
        // 3×3 window on a 3×3 image: centre 5, neighbours 0..8 without the centre.
        let g: Vec<u8> = (0..9).collect();
        let c = census(&g, 3, 3, 3, 3);
        // Neighbours in scan order: 0 1 2 3 | 5 6 7 8 — darker than 4 are 0..3.
        assert_eq!(c[4], 0b1111_0000);
        // A flat image has no darker neighbour.
        assert!(census(&[7; 16], 4, 4, 3, 3).iter().all(|&d| d == 0));
    }
}
