//! The built-in stereo matcher: census (or AD-census) matching cost → semi-global aggregation
//! (4, 5 or 8 paths, P2 adapted to the image gradient) → winner-takes-all with sub-pixel
//! refinement and a uniqueness test → left–right consistency → speckle removal → hole filling. The cost volume is stored compactly (u8
//! raw, u16 guided and aggregated) and every stage runs in parallel (rayon).
//!
//! Cost-volume guidance (GSM, S³) modulates the raw volume before aggregation, so SGM propagates
//! it; see the `gsm` guidance.

pub mod census;
pub mod cost;
pub mod disparity;
pub mod kernels;
pub mod rows;
pub mod sgm;
pub mod stream;
pub mod volume;

use image::RgbImage;
use serde::{Deserialize, Serialize};

pub use cost::CostKind;
pub use rows::CostRows;
pub use volume::Volume;

use crate::{Error, Map, Result};

/// Every switch of the matcher, with documented defaults.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StereoParams {
    /// Census window (odd width × odd height, at most 65 pixels).
    pub census_w: usize,
    pub census_h: usize,
    pub cost: CostKind,
    /// 4, 5 or 8 aggregation paths (5: OpenCV StereoSGBM's single-pass set, left, right and the
    /// three from above, which the streamed matcher runs in one pass; see `sgm::halves`).
    pub paths: u8,
    /// Penalty for a ±1 disparity change between neighbours (cost units, 0–255 scale).
    pub p1: u16,
    /// Penalty for larger jumps, divided by `1 + |ΔI| / 16` across an intensity edge (never below P1).
    pub p2: u16,
    pub subpixel: bool,
    pub lr_check: bool,
    /// Largest |d_L − d_R| (px) that passes the consistency check.
    pub lr_tolerance: f32,
    /// Uniqueness ratio, % (0 = off).
    pub uniqueness: u8,
    /// Speckle filter: regions of at most this many pixels (0 = off) …
    pub speckle_size: usize,
    /// … whose neighbouring disparities differ by at most this (px) are removed.
    pub speckle_range: f32,
    /// Fill invalid pixels (KITTI devkit background interpolation).
    pub fill: bool,
    /// The most memory the matcher's volumes may take, MiB: above it the matcher streams its
    /// rows ([`stream`]), and a pair that needs more even then is refused before anything is
    /// allocated. Changes no disparity.
    #[serde(default = "default_mem_budget")]
    pub mem_budget_mib: u64,
}

/// The default memory budget, MiB: well under the memory of a laptop, and enough to keep the
/// whole volume (the fastest way) for KITTI and half-size Middlebury pairs.
pub const DEFAULT_MEM_BUDGET_MIB: u64 = 2048;

fn default_mem_budget() -> u64 {
    DEFAULT_MEM_BUDGET_MIB
}

/// How the matcher holds its cost volumes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Plan {
    /// The raw volume is kept and every aggregation holds its whole volume.
    Full,
    /// Nothing `W × H × D` is held: costs are computed row by row from the census descriptors
    /// and aggregated in blocks of this many rows ([`stream`]).
    Streamed { block_rows: usize },
}

/// Bytes of the largest moment of the full-volume matcher, per disparity cell: under GSM the
/// kept raw volume (1), the guided volume (2), the one partial sum the winner-takes-all holds
/// (2, `sgm::aggregate_wta_crossing`) and the right view's raw volume (1).
const FULL_BYTES_PER_CELL: u64 = 6;

/// Bytes per pixel the rest of a run holds beside the matcher (images, the maps of the base, the
/// signal, an expansion and a guided run): 1.6× the most measured on the full-size sample
/// (2964×2000, 960 disparities, streamed, `/usr/bin/time`, every guidance with ad-hoc) —
/// `run --expansion adhoc --guidance gsm` peaked 69 bytes a pixel above this module's estimate
/// of the streamed matcher (docs/BENCHMARKS.md, "Bounded memory").
const PIXEL_BYTES: u64 = 112;

const MIB: u64 = 1 << 20;

impl StereoParams {
    /// The memory plan for a `w × h` pair with `ndisp` disparities: the whole volume when it
    /// fits the budget, else streamed; a pair that does not fit even streamed is refused.
    pub fn plan(&self, w: usize, h: usize, ndisp: usize) -> Result<Plan> {
        let budget = self.mem_budget_mib.saturating_mul(MIB);
        let pixels = (w * h) as u64;
        let full = pixels * ndisp as u64 * FULL_BYTES_PER_CELL + pixels * PIXEL_BYTES;
        if full <= budget {
            return Ok(Plan::Full);
        }
        let block_rows = stream::block_rows(h, self.paths);
        let streamed = stream::bytes(w, h, ndisp, self.paths, 2, block_rows)
            + cost::CensusCost::bytes(w, h, self.cost) as u64
            + pixels * PIXEL_BYTES;
        if streamed <= budget {
            return Ok(Plan::Streamed { block_rows });
        }
        Err(Error::param(
            "mem_budget",
            format!(
                "a {w}x{h} pair with {ndisp} disparities needs about {} MiB even with the \
                 streamed matcher (the whole volume: {} MiB), over the budget of {} MiB: raise \
                 the budget, lower the disparity range or scale the images down",
                streamed.div_ceil(MIB),
                full.div_ceil(MIB),
                self.mem_budget_mib
            ),
        ))
    }
}

impl Default for StereoParams {
    fn default() -> Self {
        StereoParams {
            census_w: 9,
            census_h: 7,
            cost: CostKind::Census,
            paths: 8,
            p1: 10,
            p2: 120,
            subpixel: true,
            lr_check: true,
            lr_tolerance: 1.0,
            uniqueness: 10,
            speckle_size: 100,
            speckle_range: 2.0,
            fill: true,
            mem_budget_mib: DEFAULT_MEM_BUDGET_MIB,
        }
    }
}

impl StereoParams {
    pub fn validate(&self) -> Result<()> {
        if self.census_w.is_multiple_of(2)
            || self.census_h.is_multiple_of(2)
            || self
                .census_w
                .checked_mul(self.census_h)
                .is_none_or(|n| n > 65)
        {
            return Err(Error::param(
                "census",
                format!(
                    "window {}x{} must be odd × odd with at most 65 pixels (e.g. 9x7)",
                    self.census_w, self.census_h
                ),
            ));
        }
        if ![4, 5, 8].contains(&self.paths) {
            return Err(Error::param(
                "paths",
                format!("must be 4, 5 or 8, got {}", self.paths),
            ));
        }
        if self.p1 == 0 || self.p2 < self.p1 || self.p2 > 2000 {
            return Err(Error::param("p1", "need 0 < P1 ≤ P2 ≤ 2000 (--p1, --p2)"));
        }
        if self.uniqueness >= 100 {
            return Err(Error::param("uniqueness", "must be below 100 (%)"));
        }
        if !(self.speckle_range >= 0.0 && self.speckle_range.is_finite()) {
            return Err(Error::param("speckle_range", "must be ≥ 0"));
        }
        if !(self.lr_tolerance >= 0.0) {
            return Err(Error::param("lr_tolerance", "must be ≥ 0"));
        }
        if self.mem_budget_mib == 0 {
            return Err(Error::param("mem_budget", "must be at least 1 MiB"));
        }
        Ok(())
    }
}

/// A matcher's result.
#[derive(Clone, Debug)]
pub struct StereoResult {
    /// The disparity used downstream (filled if `fill`), px.
    pub disparity: Map,
    /// After the consistency check, before filling (`NaN` = rejected).
    pub raw: Map,
    /// Fraction of pixels valid in `raw`.
    pub raw_density: f64,
}

/// 8-bit luma (BT.601 weights), the intensity used by census and the P2 adaptation.
pub fn gray(img: &RgbImage) -> Vec<u8> {
    img.as_raw()
        .chunks_exact(3)
        .map(|p| ((77 * p[0] as u32 + 150 * p[1] as u32 + 29 * p[2] as u32) >> 8) as u8)
        .collect()
}

/// Checks the pair and the disparity range.
pub fn check_pair(left: &RgbImage, right: &RgbImage, ndisp: usize) -> Result<()> {
    if left.dimensions() != right.dimensions() {
        return Err(Error::input(
            "stereo",
            format!(
                "left is {:?} but right is {:?}",
                left.dimensions(),
                right.dimensions()
            ),
        ));
    }
    if !(2..=1024).contains(&ndisp) || ndisp >= left.width() as usize {
        return Err(Error::param(
            "max_disp",
            format!(
                "{ndisp} disparities for a {}-pixel-wide image (need 2 ≤ n < width, ≤ 1024)",
                left.width()
            ),
        ));
    }
    Ok(())
}

/// Aggregated volume (or its partial sums) → disparity (WTA, sub-pixel, uniqueness, LR check,
/// speckles, fill).
pub fn disparity_from_aggregated(parts: &[&Volume<u16>], params: &StereoParams) -> StereoResult {
    let (left, right) = disparity::wta(parts, params.subpixel, params.uniqueness, false);
    finish(left, &right, params, None)
}

/// Left disparity + right-view disparity → consistency check, speckle removal, fill. Pixels
/// where `trusted` is true keep their winner-takes-all disparity through both filters (guided
/// pixels whose hint is trusted: an occluded pixel fails the consistency check however good its
/// hint is).
pub fn finish(
    mut left: Map,
    right: &Map,
    params: &StereoParams,
    trusted: Option<&[bool]>,
) -> StereoResult {
    let before = trusted.map(|_| left.clone());
    if params.lr_check {
        disparity::lr_check(&mut left, right, params.lr_tolerance);
    }
    disparity::remove_speckles(&mut left, params.speckle_size, params.speckle_range);
    if let (Some(t), Some(b)) = (trusted, before) {
        for (i, _) in t.iter().enumerate().filter(|(_, &t)| t) {
            left.data[i] = b.data[i];
        }
    }
    let raw_density = left.count_valid() as f64 / left.len().max(1) as f64;
    let disparity = if params.fill {
        disparity::fill_background(&left)
    } else {
        left.clone()
    };
    StereoResult {
        disparity,
        raw: left,
        raw_density,
    }
}

/// Aggregates a cost volume and takes the winner-takes-all of the total (see
/// [`disparity::wta`] for `uniqueness` and `right_reference`); the partial sums go back to the
/// buffer pool.
pub fn aggregate_wta<T: kernels::Cost>(
    cv: &Volume<T>,
    gray: &[u8],
    params: &StereoParams,
    uniqueness: u8,
    right_reference: bool,
) -> (Map, Map) {
    let args = disparity::WtaRow {
        w: cv.width,
        n: cv.ndisp,
        subpixel: params.subpixel,
        uniqueness,
        offset: sgm::total_offset(cv.offset, params.paths),
        right_reference,
    };
    sgm::aggregate_wta_crossing(cv, gray, params, &args)
}

/// The unguided matcher on a raw cost volume already computed.
pub fn match_volume(cv: &Volume<u8>, gray: &[u8], params: &StereoParams) -> StereoResult {
    let (left, right) = aggregate_wta(cv, gray, params, params.uniqueness, false);
    finish(left, &right, params, None)
}

/// [`match_pair`], also returning the volumes it matched on: the raw matching cost and the SGM
/// total over all paths (training's GSM term reads them). One aggregation serves the
/// winner-takes-all and the returned total.
pub fn match_pair_keeping_volumes(
    left: &RgbImage,
    right: &RgbImage,
    ndisp: usize,
    params: &StereoParams,
) -> Result<(StereoResult, Volume<u8>, Volume<u16>)> {
    params.validate()?;
    check_pair(left, right, ndisp)?;
    let cv = cost::matching_cost(left, right, ndisp, params);
    let halves = sgm::aggregate_halves(&cv, &gray(left), params);
    let (l, r) = disparity::wta(
        &[&halves[0], &halves[1]],
        params.subpixel,
        params.uniqueness,
        false,
    );
    Ok((finish(l, &r, params, None), cv, sgm::sum_halves(halves)))
}

/// The whole matcher on a pair, unguided.
pub fn match_pair(
    left: &RgbImage,
    right: &RgbImage,
    ndisp: usize,
    params: &StereoParams,
) -> Result<StereoResult> {
    params.validate()?;
    check_pair(left, right, ndisp)?;
    let cv = cost::matching_cost(left, right, ndisp, params);
    let res = match_volume(&cv, &gray(left), params);
    volume::pool::give(cv.data);
    Ok(res)
}

/// A pair's raw matching cost as its [`Plan`] holds it: the whole volume, or the census
/// descriptors that compute any row of it.
pub enum RawCost {
    Volume(Volume<u8>),
    Census {
        cost: Box<cost::CensusCost>,
        block_rows: usize,
    },
}

impl RawCost {
    pub fn new(
        left: &RgbImage,
        right: &RgbImage,
        ndisp: usize,
        params: &StereoParams,
        plan: Plan,
    ) -> Self {
        let census = cost::CensusCost::new(left, right, ndisp, params);
        match plan {
            Plan::Full => RawCost::Volume(census.volume()),
            Plan::Streamed { block_rows } => RawCost::Census {
                cost: Box::new(census),
                block_rows,
            },
        }
    }

    /// The plan this cost was made for.
    pub fn plan(&self) -> Plan {
        match self {
            RawCost::Volume(_) => Plan::Full,
            RawCost::Census { block_rows, .. } => Plan::Streamed {
                block_rows: *block_rows,
            },
        }
    }
}

impl rows::CostRows for RawCost {
    type T = u8;
    fn dims(&self) -> (usize, usize, usize) {
        match self {
            RawCost::Volume(v) => v.dims(),
            RawCost::Census { cost, .. } => cost.dims(),
        }
    }
    fn offset(&self) -> u32 {
        match self {
            RawCost::Volume(v) => v.offset,
            RawCost::Census { cost, .. } => cost.offset(),
        }
    }
    fn fill_row(&self, y: usize, row: &mut [u8]) {
        match self {
            RawCost::Volume(v) => v.fill_row(y, row),
            RawCost::Census { cost, .. } => cost.fill_row(y, row),
        }
    }
}

/// [`aggregate_wta`] under a plan: the whole volume built from `src` (or taken as it is when
/// `src` is already one), or the streamed aggregation. Both give the same maps.
pub fn aggregate_wta_planned<R>(
    src: &R,
    gray: &[u8],
    params: &StereoParams,
    uniqueness: u8,
    right_reference: bool,
    plan: Plan,
) -> (Map, Map)
where
    R: rows::CostRows + ?Sized,
    R::T: volume::pool::Pooled,
{
    match plan {
        Plan::Full => {
            let v = rows::materialise(src);
            let out = aggregate_wta(&v, gray, params, uniqueness, right_reference);
            volume::pool::give(v.data);
            out
        }
        Plan::Streamed { block_rows } => {
            stream::aggregate_wta(src, gray, params, uniqueness, right_reference, block_rows)
        }
    }
}

/// One row of the aggregated volume (the sum over all paths) under a plan.
pub fn aggregated_row<R>(
    src: &R,
    gray: &[u8],
    params: &StereoParams,
    y: usize,
    plan: Plan,
) -> Vec<u16>
where
    R: rows::CostRows + ?Sized,
    R::T: volume::pool::Pooled,
{
    match plan {
        Plan::Full => {
            let v = rows::materialise(src);
            let agg = sgm::aggregate(&v, gray, params);
            volume::pool::give(v.data);
            let row = agg.row(y).to_vec();
            volume::pool::give(agg.data);
            row
        }
        Plan::Streamed { block_rows } => stream::aggregated_row(src, gray, params, y, block_rows),
    }
}

/// The unguided matcher on a raw cost as its plan holds it.
pub fn match_raw(raw: &RawCost, gray: &[u8], params: &StereoParams) -> StereoResult {
    match raw {
        RawCost::Volume(v) => match_volume(v, gray, params),
        RawCost::Census { cost, block_rows } => {
            let (left, right) =
                stream::aggregate_wta(&**cost, gray, params, params.uniqueness, false, *block_rows);
            finish(left, &right, params, None)
        }
    }
}
