//! Census transform: one bit per window pixel (centre excluded), set when it is darker than the
//! centre. Borders replicate the edge pixels.

use rayon::prelude::*;

/// Census descriptors of a `w × h` gray image with a `win_w × win_h` window (≤ 65 pixels).
pub fn census(gray: &[u8], w: usize, h: usize, win_w: usize, win_h: usize) -> Vec<u64> {
    let (rx, ry) = ((win_w / 2) as isize, (win_h / 2) as isize);
    let mut out = vec![0u64; w * h];
    out.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        for (x, desc) in row.iter_mut().enumerate() {
            let c = gray[y * w + x];
            let mut bits = 0u64;
            for dy in -ry..=ry {
                let yy = (y as isize + dy).clamp(0, h as isize - 1) as usize;
                for dx in -rx..=rx {
                    if dx == 0 && dy == 0 {
                        continue;
                    }
                    let xx = (x as isize + dx).clamp(0, w as isize - 1) as usize;
                    bits = (bits << 1) | (gray[yy * w + xx] < c) as u64;
                }
            }
            *desc = bits;
        }
    });
    out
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
