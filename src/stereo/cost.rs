//! Matching cost of every left pixel at every disparity (right pixel x − d), as `u8`:
//! census Hamming distance, or AD-census (Mei et al. 2011): ρ(census, 30) + ρ(AD, 10) with
//! ρ(c, λ) = 1 − exp(−c/λ), scaled to 0–255. Disparities that leave the right image cost 255.

use image::RgbImage;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::census::census;
use super::kernels::{hamming, Simd};
use super::{gray, StereoParams, Volume};

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum CostKind {
    /// Census Hamming distance × 4 (0–252).
    Census,
    /// Census combined with the mean absolute colour difference.
    AdCensus,
}

/// The largest raw cost.
pub const MAX_COST: u8 = 255;

const LAMBDA_CENSUS: f32 = 30.0;
const LAMBDA_AD: f32 = 10.0;

fn rho(c: f32, lambda: f32) -> f32 {
    1.0 - (-c / lambda).exp()
}

/// The raw cost volume of a pair.
pub fn matching_cost(
    left: &RgbImage,
    right: &RgbImage,
    ndisp: usize,
    params: &StereoParams,
) -> Volume<u8> {
    let (w, h) = (left.width() as usize, left.height() as usize);
    let cl = census(&gray(left), w, h, params.census_w, params.census_h);
    let cr = census(&gray(right), w, h, params.census_w, params.census_h);
    // AD-census: ρ of the Hamming distance and of the mean absolute colour difference.
    let lut_census: [u8; 65] =
        std::array::from_fn(|i| (127.5 * rho(i as f32, LAMBDA_CENSUS)).round() as u8);
    let lut_ad: [u8; 256] =
        std::array::from_fn(|i| (127.5 * rho(i as f32, LAMBDA_AD)).round() as u8);
    let simd = Simd::detect();
    let (lp, rp) = (left.as_raw(), right.as_raw());
    // Every element is written below (Hamming costs, MAX_COST beyond the image).
    let mut data: Vec<u8> = super::volume::pool::take(w * h * ndisp);
    data.par_chunks_mut(w * ndisp)
        .enumerate()
        .for_each(|(y, row)| {
            // The right row reversed: disparity d of left pixel x is element (w − 1 − x) + d.
            let rev: Vec<u64> = cr[y * w..(y + 1) * w].iter().rev().copied().collect();
            for x in 0..w {
                let top = ndisp.min(x + 1);
                row[x * ndisp + top..(x + 1) * ndisp].fill(MAX_COST);
                let out = &mut row[x * ndisp..x * ndisp + top];
                let right_run = &rev[w - 1 - x..w - 1 - x + top];
                match params.cost {
                    CostKind::Census => hamming::<true>(simd, cl[y * w + x], right_run, out),
                    CostKind::AdCensus => {
                        hamming::<false>(simd, cl[y * w + x], right_run, out);
                        let l = &lp[(y * w + x) * 3..(y * w + x) * 3 + 3];
                        for (d, o) in out.iter_mut().enumerate() {
                            let r = &rp[(y * w + x - d) * 3..(y * w + x - d) * 3 + 3];
                            let ad = (l[0].abs_diff(r[0]) as u16
                                + l[1].abs_diff(r[1]) as u16
                                + l[2].abs_diff(r[2]) as u16)
                                / 3;
                            *o = lut_census[*o as usize].saturating_add(lut_ad[ad as usize]);
                        }
                    }
                }
            }
        });
    Volume {
        width: w,
        height: h,
        ndisp,
        offset: 0,
        data,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A random texture shifted by 5 px: the cost minimum of interior pixels is at d = 5.
    #[test]
    fn minimum_at_the_true_shift() {
        let (w, h, shift) = (64u32, 24u32, 5u32);
        let tex =
            |x: u32, y: u32| ((x.wrapping_mul(2654435761) ^ y.wrapping_mul(40503)) >> 7) as u8;
        let left = RgbImage::from_fn(w, h, |x, y| {
            let v = tex(x, y);
            image::Rgb([v, v / 2, 255 - v])
        });
        let right = RgbImage::from_fn(w, h, |x, y| {
            let v = tex(x + shift, y);
            image::Rgb([v, v / 2, 255 - v])
        });
        for kind in [CostKind::Census, CostKind::AdCensus] {
            let p = StereoParams {
                cost: kind,
                ..Default::default()
            };
            let cv = matching_cost(&left, &right, 16, &p);
            for y in 4..20 {
                for x in 20..58 {
                    let c = cv.at(x, y);
                    let best = (0..16).min_by_key(|&d| c[d]).unwrap();
                    assert_eq!(best, shift as usize, "{kind:?} at ({x},{y}): {c:?}");
                }
            }
            // Out of the right image: maximum cost.
            assert_eq!(cv.at(3, 10)[4..], [MAX_COST; 12]);
        }
    }
}
