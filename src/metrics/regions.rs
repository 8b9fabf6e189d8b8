//! Evaluation regions: `all` valid GT, `edges` (a band around GT depth discontinuities) and
//! `noguide` (valid GT without a raw sparse point).

use serde::{Deserialize, Serialize};

use crate::scene::Representation;
use crate::Map;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RegionParams {
    /// Half-width (px) of the band around discontinuities.
    pub edge_width: usize,
    /// A discontinuity: neighbouring GT values differ by more than this. Disparity: px;
    /// depth: relative (0.05 = 5 %). `None` = 1 px for disparity, 5 % for depth.
    pub edge_threshold: Option<f32>,
}

impl Default for RegionParams {
    fn default() -> Self {
        RegionParams {
            edge_width: 2,
            edge_threshold: None,
        }
    }
}

#[derive(Clone, Debug)]
pub struct Regions {
    pub all: Vec<bool>,
    pub edges: Vec<bool>,
    pub noguide: Vec<bool>,
    /// Signed distance to the nearest GT discontinuity within ±10 px (negative on the
    /// foreground side; [`super::confidence::signed_edge_distance`]).
    pub edge_distance: Vec<Option<i8>>,
}

/// Pixels where the GT jumps to a 4-neighbour.
pub fn discontinuities(gt: &Map, repr: Representation, threshold: Option<f32>) -> Vec<bool> {
    let (w, h) = (gt.width, gt.height);
    let jump = |a: f32, b: f32| match repr {
        Representation::Disparity => (a - b).abs() > threshold.unwrap_or(1.0),
        Representation::Depth => (a - b).abs() > threshold.unwrap_or(0.05) * a.min(b),
    };
    let mut out = vec![false; w * h];
    for y in 0..h {
        for x in 0..w {
            let v = gt.get(x, y);
            if v.is_nan() {
                continue;
            }
            let right = x + 1 < w && !gt.get(x + 1, y).is_nan() && jump(v, gt.get(x + 1, y));
            let down = y + 1 < h && !gt.get(x, y + 1).is_nan() && jump(v, gt.get(x, y + 1));
            if right {
                out[y * w + x] = true;
                out[y * w + x + 1] = true;
            }
            if down {
                out[y * w + x] = true;
                out[(y + 1) * w + x] = true;
            }
        }
    }
    out
}

/// Square dilation by `r` (separable: rows, then columns).
fn dilate(mask: &[bool], w: usize, h: usize, r: usize) -> Vec<bool> {
    if r == 0 {
        return mask.to_vec();
    }
    let mut tmp = vec![false; w * h];
    for y in 0..h {
        // Distance to the last set pixel, scanning both ways.
        let row = &mask[y * w..(y + 1) * w];
        let mut last: Option<usize> = None;
        for x in 0..w {
            if row[x] {
                last = Some(x);
            }
            if last.is_some_and(|l| x - l <= r) {
                tmp[y * w + x] = true;
            }
        }
        last = None;
        for x in (0..w).rev() {
            if row[x] {
                last = Some(x);
            }
            if last.is_some_and(|l| l - x <= r) {
                tmp[y * w + x] = true;
            }
        }
    }
    let mut out = vec![false; w * h];
    for x in 0..w {
        let mut last: Option<usize> = None;
        for y in 0..h {
            if tmp[y * w + x] {
                last = Some(y);
            }
            if last.is_some_and(|l| y - l <= r) {
                out[y * w + x] = true;
            }
        }
        last = None;
        for y in (0..h).rev() {
            if tmp[y * w + x] {
                last = Some(y);
            }
            if last.is_some_and(|l| l - y <= r) {
                out[y * w + x] = true;
            }
        }
    }
    out
}

impl Regions {
    pub fn new(
        gt: &Map,
        sparse_mask: &[bool],
        repr: Representation,
        params: &RegionParams,
    ) -> Regions {
        let all: Vec<bool> = gt.data.iter().map(|v| !v.is_nan()).collect();
        let disc = discontinuities(gt, repr, params.edge_threshold);
        let edge_distance = super::confidence::signed_edge_distance(gt, &disc, repr);
        let band = dilate(&disc, gt.width, gt.height, params.edge_width);
        let edges = band.iter().zip(&all).map(|(&b, &a)| a && b).collect();
        let noguide = all
            .iter()
            .zip(sparse_mask)
            .map(|(&a, &s)| a && !s)
            .collect();
        Regions {
            all,
            edges,
            noguide,
            edge_distance,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn edge_band_around_a_step() {
        // Disparity 10 on the left, 20 on the right of column 5.
        let gt = Map::from_values(
            12,
            3,
            (0..36)
                .map(|i| if i % 12 < 5 { 10.0 } else { 20.0 })
                .collect(),
        );
        let r = Regions::new(
            &gt,
            &[false; 36],
            Representation::Disparity,
            &RegionParams {
                edge_width: 2,
                edge_threshold: None,
            },
        );
        let cols: Vec<usize> = (0..12).filter(|&x| r.edges[12 + x]).collect();
        assert_eq!(cols, vec![2, 3, 4, 5, 6, 7]);
        assert!(r.noguide.iter().all(|&b| b));
    }
}
