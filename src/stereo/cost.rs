//! Matching cost of every left pixel at every disparity (right pixel x − d), as `u8`:
//! census Hamming distance, or AD-census (Mei et al. 2011): ρ(census, 30) + ρ(AD, 10) with
//! ρ(c, λ) = 1 − exp(−c/λ), scaled to 0–255. Disparities that leave the right image cost 255.
//!
//! [`CensusCost`] keeps the census descriptors of both images (16 bytes a pixel) and computes any
//! row of the volume on demand, so the streamed matcher never holds the `W × H × D` volume;
//! [`matching_cost`] fills the whole volume from the same rows.

use image::RgbImage;
use serde::{Deserialize, Serialize};

use super::census::census;
use super::kernels::{hamming, Simd};
use super::rows::CostRows;
use super::{gray, StereoParams, Volume};

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum CostKind {
    /// Census Hamming distance × 4 (0–252).
    Census,
    /// Census combined with the mean absolute colour difference.
    AdCensus,
}

/// The largest raw cost (also `rows`' cost outside the image).
pub const MAX_COST: u8 = u8::MAX;

const LAMBDA_CENSUS: f32 = 30.0;
const LAMBDA_AD: f32 = 10.0;

fn rho(c: f32, lambda: f32) -> f32 {
    1.0 - (-c / lambda).exp()
}

/// The raw matching cost of a pair, row by row: the census descriptors of both images (and,
/// for AD-census, the images' colours).
pub struct CensusCost {
    width: usize,
    height: usize,
    ndisp: usize,
    kind: CostKind,
    left: Vec<u64>,
    /// The right descriptors, each row reversed: disparity d of left pixel x is element
    /// (w − 1 − x) + d of its row.
    right_rev: Vec<u64>,
    /// RGB of both images (AD-census only; empty otherwise).
    left_rgb: Vec<u8>,
    right_rgb: Vec<u8>,
    lut_census: [u8; 65],
    lut_ad: [u8; 256],
    simd: Simd,
}

impl CensusCost {
    /// Bytes this holds for a `w × h` pair.
    pub fn bytes(w: usize, h: usize, kind: CostKind) -> usize {
        w * h * (16 + if kind == CostKind::AdCensus { 6 } else { 0 })
    }

    pub fn new(left: &RgbImage, right: &RgbImage, ndisp: usize, params: &StereoParams) -> Self {
        let (w, h) = (left.width() as usize, left.height() as usize);
        let cl = census(&gray(left), w, h, params.census_w, params.census_h);
        let mut cr = census(&gray(right), w, h, params.census_w, params.census_h);
        for row in cr.chunks_mut(w.max(1)) {
            row.reverse();
        }
        let ad = params.cost == CostKind::AdCensus;
        CensusCost {
            width: w,
            height: h,
            ndisp,
            kind: params.cost,
            left: cl,
            right_rev: cr,
            left_rgb: if ad {
                left.as_raw().clone()
            } else {
                Vec::new()
            },
            right_rgb: if ad {
                right.as_raw().clone()
            } else {
                Vec::new()
            },
            lut_census: std::array::from_fn(|i| {
                (127.5 * rho(i as f32, LAMBDA_CENSUS)).round() as u8
            }),
            lut_ad: std::array::from_fn(|i| (127.5 * rho(i as f32, LAMBDA_AD)).round() as u8),
            simd: Simd::detect(),
        }
    }

    /// The whole volume (every row filled in parallel).
    pub fn volume(&self) -> Volume<u8> {
        super::rows::materialise(self)
    }
}

impl CostRows for CensusCost {
    type T = u8;
    fn dims(&self) -> (usize, usize, usize) {
        (self.width, self.height, self.ndisp)
    }
    fn offset(&self) -> u32 {
        0
    }
    fn fill_row(&self, y: usize, row: &mut [u8]) {
        let (w, ndisp) = (self.width, self.ndisp);
        let rev = &self.right_rev[y * w..(y + 1) * w];
        let (lp, rp) = (&self.left_rgb, &self.right_rgb);
        for x in 0..w {
            let top = ndisp.min(x + 1);
            row[x * ndisp + top..(x + 1) * ndisp].fill(MAX_COST);
            let out = &mut row[x * ndisp..x * ndisp + top];
            let right_run = &rev[w - 1 - x..w - 1 - x + top];
            let l = self.left[y * w + x];
            match self.kind {
                CostKind::Census => hamming::<true>(self.simd, l, right_run, out),
                CostKind::AdCensus => {
                    hamming::<false>(self.simd, l, right_run, out);
                    let l = &lp[(y * w + x) * 3..(y * w + x) * 3 + 3];
                    for (d, o) in out.iter_mut().enumerate() {
                        let r = &rp[(y * w + x - d) * 3..(y * w + x - d) * 3 + 3];
                        let ad = (l[0].abs_diff(r[0]) as u16
                            + l[1].abs_diff(r[1]) as u16
                            + l[2].abs_diff(r[2]) as u16)
                            / 3;
                        *o = self.lut_census[*o as usize].saturating_add(self.lut_ad[ad as usize]);
                    }
                }
            }
        }
    }
}

/// The raw cost volume of a pair.
pub fn matching_cost(
    left: &RgbImage,
    right: &RgbImage,
    ndisp: usize,
    params: &StereoParams,
) -> Volume<u8> {
    CensusCost::new(left, right, ndisp, params).volume()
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
