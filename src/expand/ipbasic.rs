//! `ipbasic`: IP-Basic (Ku, Harakeh, Waslander, "In Defense of Classical Image Processing: Fast
//! Depth Completion on the CPU", CRV 2018), the depth-completion field's classical reference.
//! Both published fills of the reference code (`ip_basic/depth_map_utils.py`, `fill_in_fast`
//! and `fill_in_multiscale`), with their kernels, the 0.1 m "empty" threshold, the
//! `max_depth − z` inversion and their blurs. No image is used.
//!
//! **Domain.** IP-Basic is defined on depth (m). On a depth scene it runs on the points as they
//! are. On a disparity scene with a stereo calibration the points are turned into depth
//! (z = f·B / (d + doffs)), filled, and turned back, so every threshold keeps its metric meaning
//! (the multiscale bins at 15 m and 30 m, the blurs' σ in metres). A disparity scene without a
//! calibration is filled on disparity itself with the inversion left out: disparity already
//! orders points as the inverted depth does (nearer is larger), so the dilations, the closing
//! and the medians — every stage that picks a value by order — pick the same point they would
//! on depth; the blur averages disparity (σ in px), and `multiscale` is refused there (its bins
//! are depths).
//!
//! **Confidence.** Every stage but the blur picks one value of its neighbourhood (a max, a min,
//! a median), so each filled pixel carries one sparse point — the one whose value the stages
//! moved there (the blur keeps the centre's). C = 1 / (1 + r / falloff) with r the distance
//! (px) from the pixel to that point and the shared falloff: 1 on a point that kept its value,
//! falling with how far the value travelled. The inspector shows the point and the stage that
//! first gave the pixel a value.
//!
//! The float morphology, median, bilateral and Gaussian filters below follow OpenCV's (the
//! reference's library) border rules and, for the bilateral, its look-up table, so the fill
//! equals the reference's within float rounding (`bench/ipbasic_parity.sh`, `tests/ipbasic.rs`).
//! They are written here because imageproc's morphology and median work on 8-bit images and no
//! crate offers OpenCV's float bilateral.

use image::RgbImage;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::explain::{explain_single, Explanation, Rule};
use super::{
    check_sizes, inverse_distance, Common, Domain, Expander, Expansion, ExpansionId, Method,
    MethodInfo, MethodParams,
};
use crate::control::Control;
use crate::scene::Representation;
use crate::signal::SparseSignal;
use crate::{Error, Map, Result};

/// `ipbasic`'s id.
pub const ID: ExpansionId = ExpansionId::declare("ipbasic");

/// Which of the reference's two fills.
#[derive(clap::ValueEnum, Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Fill {
    /// `fill_in_fast`: dilation, closing, 7×7 hole fill, median, blur.
    #[default]
    Fast,
    /// `fill_in_multiscale`: depth-binned dilations, outlier median, 9×9 and 5×5 hole fills.
    Multiscale,
}

/// The final blur.
#[derive(clap::ValueEnum, Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Blur {
    /// Bilateral (5 px; σ_colour 1.5 m fast, 0.5 m multiscale; σ_space 2 px): lowest MAE.
    #[default]
    Bilateral,
    /// 5×5 Gaussian on the filled pixels: lowest RMSE (the paper's test-server row, with
    /// extrapolation).
    Gaussian,
}

/// The shape of the fast fill's first dilation.
#[derive(clap::ValueEnum, Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Shape {
    /// |dx| + |dy| ≤ n / 2 (the reference's default).
    #[default]
    Diamond,
    /// The centre row and column.
    Cross,
    /// The whole n × n square.
    Full,
}

#[derive(clap::Args, Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct IpBasicParams {
    /// IP-Basic: which fill.
    #[arg(id = "ipbasic_fill", long = "ipbasic-fill", value_enum, default_value_t = Fill::Fast)]
    pub fill: Fill,
    /// IP-Basic: the final blur.
    #[arg(id = "ipbasic_blur", long = "ipbasic-blur", value_enum, default_value_t = Blur::Bilateral)]
    pub blur: Blur,
    /// IP-Basic: extend each column's top value to the image's top and fill with a 31×31
    /// dilation (fast) or let the hole fills reach the top (multiscale).
    #[arg(id = "ipbasic_extrapolate", long = "ipbasic-extrapolate")]
    pub extrapolate: bool,
    /// IP-Basic: the inversion's max depth (m): z ↦ max_depth − z; points beyond it are dropped.
    #[arg(
        id = "ipbasic_max_depth",
        long = "ipbasic-max-depth",
        default_value_t = 100.0
    )]
    pub max_depth: f32,
    /// IP-Basic: the fast fill's first dilation, size (odd, 3–15) …
    #[arg(id = "ipbasic_kernel", long = "ipbasic-kernel", default_value_t = 5)]
    pub kernel: usize,
    /// … and shape.
    #[arg(id = "ipbasic_kernel_shape", long = "ipbasic-kernel-shape", value_enum, default_value_t = Shape::Diamond)]
    pub kernel_shape: Shape,
}

impl Default for IpBasicParams {
    fn default() -> Self {
        IpBasicParams {
            fill: Fill::Fast,
            blur: Blur::Bilateral,
            extrapolate: false,
            max_depth: 100.0,
            kernel: 5,
            kernel_shape: Shape::Diamond,
        }
    }
}

impl MethodParams for IpBasicParams {
    fn validate(&self) -> Result<()> {
        if !(self.max_depth.is_finite() && self.max_depth > 2.0 * EMPTY) {
            return Err(Error::param(
                "ipbasic_max_depth",
                "must be a number above 0.2 (m)",
            ));
        }
        if !(3..=15).contains(&self.kernel) || self.kernel % 2 == 0 {
            return Err(Error::param(
                "ipbasic_kernel",
                format!("must be odd, in 3..=15, got {}", self.kernel),
            ));
        }
        Ok(())
    }
}

/// `ipbasic`'s declaration.
pub struct IpBasicMethod;
pub static METHOD: IpBasicMethod = IpBasicMethod;

impl Method for IpBasicMethod {
    type Params = IpBasicParams;
    fn info(&self) -> MethodInfo {
        MethodInfo {
            id: ID,
            label: "IP-Basic",
            help: "IP-Basic (CRV 2018): classical morphological depth completion (no image)",
            colour: [60, 200, 170],
            key: Some('6'),
            uses_image: false,
        }
    }
    fn expander(&self, c: &Common, p: &IpBasicParams, _: &Control) -> Result<Box<dyn Expander>> {
        self.expander_in(c, p, &Control::default(), &Domain::default())
    }
    fn expander_in(
        &self,
        c: &Common,
        p: &IpBasicParams,
        _: &Control,
        domain: &Domain,
    ) -> Result<Box<dyn Expander>> {
        Ok(Box::new(IpBasic {
            params: p.clone(),
            falloff_px: c.falloff_px,
            domain: domain.clone(),
        }))
    }
    #[cfg(feature = "gui")]
    fn controls(
        &self,
        ui: &mut eframe::egui::Ui,
        p: &mut IpBasicParams,
        _: &mut dyn super::method::ControlEnv,
    ) {
        use eframe::egui;
        ui.horizontal(|ui| {
            ui.label("fill");
            ui.selectable_value(&mut p.fill, Fill::Fast, "fast");
            ui.selectable_value(&mut p.fill, Fill::Multiscale, "multiscale");
        });
        ui.horizontal(|ui| {
            ui.label("blur");
            ui.selectable_value(&mut p.blur, Blur::Bilateral, "bilateral");
            ui.selectable_value(&mut p.blur, Blur::Gaussian, "gaussian");
        });
        ui.checkbox(&mut p.extrapolate, "extrapolate to the top");
        ui.add(egui::Slider::new(&mut p.max_depth, 1.0..=200.0).text("max depth (m)"));
        if p.fill == Fill::Fast {
            let mut k = p.kernel as u32;
            ui.add(
                egui::Slider::new(&mut k, 3..=15)
                    .step_by(2.0)
                    .text("dilation kernel"),
            );
            p.kernel = (k as usize) | 1;
            ui.horizontal(|ui| {
                ui.label("shape");
                ui.selectable_value(&mut p.kernel_shape, Shape::Diamond, "diamond");
                ui.selectable_value(&mut p.kernel_shape, Shape::Cross, "cross");
                ui.selectable_value(&mut p.kernel_shape, Shape::Full, "full");
            });
        }
    }
}

/// The reference's "no depth" threshold (m), before and after the inversion.
const EMPTY: f32 = 0.1;
/// No point carried (an empty pixel).
const NONE: u32 = u32::MAX;

/// The stage that first gave a pixel a value (the inspector's words, and the order of
/// `STAGES`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum Stage {
    Point = 0,
    Dilation,
    Closing,
    HoleFill,
    Extrapolation,
    LargeHoles,
    Median,
    Blur,
    Unfilled,
}

impl Stage {
    pub fn describe(self) -> &'static str {
        match self {
            Stage::Point => "a sparse point",
            Stage::Dilation => "the first dilation (fast: the kernel; multiscale: the depth bins)",
            Stage::Closing => "the 5×5 closing",
            Stage::HoleFill => "the hole fill (fast: 7×7; multiscale: 9×9)",
            Stage::Extrapolation => "the extrapolation (columns extended to the top, 31×31 fill)",
            Stage::LargeHoles => "the large-hole fill (multiscale: six 5×5 dilations)",
            Stage::Median => "the 5×5 median",
            Stage::Blur => "the blur",
            Stage::Unfilled => "no stage",
        }
    }
}

/// A working map: values in the fill's domain (inverted depth, or disparity) and the index of
/// the point each value came from.
#[derive(Clone)]
struct Plane {
    w: usize,
    h: usize,
    v: Vec<f32>,
    l: Vec<u32>,
}

impl Plane {
    fn zeros(w: usize, h: usize) -> Plane {
        Plane {
            w,
            h,
            v: vec![0.0; w * h],
            l: vec![NONE; w * h],
        }
    }
}

/// Offsets (dy, dx) of an n × n structuring element, row-major.
fn kernel(shape: Shape, n: usize) -> Vec<(isize, isize)> {
    let r = (n / 2) as isize;
    let mut out = Vec::new();
    for dy in -r..=r {
        for dx in -r..=r {
            let keep = match shape {
                Shape::Full => true,
                Shape::Cross => dx == 0 || dy == 0,
                Shape::Diamond => dx.abs() + dy.abs() <= r,
            };
            if keep {
                out.push((dy, dx));
            }
        }
    }
    out
}

/// Dilation (`max`) or erosion over the element's offsets that fall inside the image (OpenCV's
/// default border for both: pixels outside are ignored). The value's point comes along.
fn morph(p: &Plane, offs: &[(isize, isize)], max: bool) -> Plane {
    let (w, h) = (p.w, p.h);
    let mut out = Plane::zeros(w, h);
    out.v
        .par_chunks_mut(w)
        .zip(out.l.par_chunks_mut(w))
        .enumerate()
        .for_each(|(y, (vr, lr))| {
            for x in 0..w {
                let i = y * w + x;
                let (mut best, mut lab) = (p.v[i], p.l[i]);
                for &(dy, dx) in offs {
                    let (yy, xx) = (y as isize + dy, x as isize + dx);
                    if yy < 0 || xx < 0 || yy >= h as isize || xx >= w as isize {
                        continue;
                    }
                    let j = yy as usize * w + xx as usize;
                    let v = p.v[j];
                    if (max && v > best) || (!max && v < best) {
                        best = v;
                        lab = p.l[j];
                    }
                }
                vr[x] = best;
                lr[x] = lab;
            }
        });
    out
}

/// Dilation or erosion by the full n × n square, as a row pass then a column pass (the same
/// max, in O(n) per pixel instead of O(n²)).
fn morph_square(p: &Plane, n: usize, max: bool) -> Plane {
    let r = (n / 2) as isize;
    let row: Vec<(isize, isize)> = (-r..=r).map(|dx| (0, dx)).collect();
    let col: Vec<(isize, isize)> = (-r..=r).map(|dy| (dy, 0)).collect();
    morph(&morph(p, &row, max), &col, max)
}

fn dilate_square(p: &Plane, n: usize) -> Plane {
    morph_square(p, n, true)
}

/// Sets `d` to `grown` where `pick(i)`.
fn take_where(d: &mut Plane, grown: &Plane, pick: impl Fn(usize) -> bool + Sync) {
    d.v.par_iter_mut()
        .zip(d.l.par_iter_mut())
        .enumerate()
        .for_each(|(i, (v, l))| {
            if pick(i) {
                *v = grown.v[i];
                *l = grown.l[i];
            }
        });
}

/// The 5×5 median with replicated borders (OpenCV's `medianBlur`, ksize 5), the median's point
/// coming along (among equal values the centre's own, else the one of the lowest index).
fn median5(p: &Plane) -> Plane {
    let (w, h) = (p.w, p.h);
    let mut out = Plane::zeros(w, h);
    out.v
        .par_chunks_mut(w)
        .zip(out.l.par_chunks_mut(w))
        .enumerate()
        .for_each(|(y, (vr, lr))| {
            let rows: [usize; 5] = std::array::from_fn(|k| {
                (y as isize + k as isize - 2).clamp(0, h as isize - 1) as usize
            });
            let mut win = [(0f32, 0u32); 25];
            for x in 0..w {
                let mut n = 0;
                for &yy in &rows {
                    for dx in -2isize..=2 {
                        let xx = (x as isize + dx).clamp(0, w as isize - 1) as usize;
                        let j = yy * w + xx;
                        win[n] = (p.v[j], p.l[j]);
                        n += 1;
                    }
                }
                let (_, m, _) =
                    win.select_nth_unstable_by(12, |a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                vr[x] = m.0;
                // Among equal values the centre keeps its own point.
                let i = y * w + x;
                lr[x] = if p.v[i] == m.0 { p.l[i] } else { m.1 };
            }
        });
    out
}

/// OpenCV's BORDER_REFLECT_101: …, 2, 1 | 0, 1, 2, … n−1 | n−2, ….
fn reflect101(i: isize, n: usize) -> usize {
    if n == 1 {
        return 0;
    }
    let n = n as isize;
    let mut i = i;
    while i < 0 || i >= n {
        i = if i < 0 { -i } else { 2 * n - 2 - i };
    }
    i as usize
}

/// OpenCV's float bilateral filter (`bilateralFilter`, d = 5, border reflect-101): the space
/// weights over the disc of radius 2 without the centre, the colour weight from a 4096-bin
/// look-up table over the image's range, linearly interpolated, and the centre with weight 1.
/// A pixel that had no point takes the point of its heaviest neighbour.
fn bilateral(p: &Plane, sigma_color: f64, sigma_space: f64) -> Plane {
    let (w, h) = (p.w, p.h);
    let (lo, hi) =
        p.v.iter()
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &v| {
                (a.min(v), b.max(v))
            });
    if !(hi - lo).is_finite() || (hi - lo).abs() < f32::EPSILON {
        return p.clone();
    }
    let radius = 2isize;
    let gauss_color = -0.5 / (sigma_color * sigma_color);
    let gauss_space = -0.5 / (sigma_space * sigma_space);
    const BINS: usize = 1 << 12;
    let len = hi - lo;
    let scale_index = BINS as f32 / len;
    let mut lut = vec![0f32; BINS + 2];
    let mut last = 1f32;
    for (i, e) in lut.iter_mut().enumerate() {
        if last > 0.0 {
            let val = (i as f32 / scale_index) as f64;
            *e = (val * val * gauss_color).exp() as f32;
            last = *e;
        }
    }
    let mut space = Vec::new();
    for dy in -radius..=radius {
        for dx in -radius..=radius {
            let r = ((dy * dy + dx * dx) as f64).sqrt();
            if r > radius as f64 || (dy == 0 && dx == 0) {
                continue;
            }
            space.push((dy, dx, (r * r * gauss_space).exp() as f32));
        }
    }
    let mut out = Plane::zeros(w, h);
    out.v
        .par_chunks_mut(w)
        .zip(out.l.par_chunks_mut(w))
        .enumerate()
        .for_each(|(y, (vr, lr))| {
            for x in 0..w {
                let i = y * w + x;
                let centre = p.v[i];
                let (mut sum, mut wsum) = (0f32, 0f32);
                let (mut heaviest, mut lab) = (0f32, NONE);
                for &(dy, dx, ws) in &space {
                    let j = reflect101(y as isize + dy, h) * w + reflect101(x as isize + dx, w);
                    let val = p.v[j];
                    let mut alpha = (val - centre).abs() * scale_index;
                    let idx = (alpha.floor() as usize).min(BINS);
                    alpha -= idx as f32;
                    let wgt = ws * (lut[idx] + alpha * (lut[idx + 1] - lut[idx]));
                    wsum += wgt;
                    sum += val * wgt;
                    if p.l[j] != NONE && wgt > heaviest {
                        heaviest = wgt;
                        lab = p.l[j];
                    }
                }
                vr[x] = (sum + centre) / (wsum + 1.0);
                lr[x] = if p.l[i] != NONE { p.l[i] } else { lab };
            }
        });
    out
}

/// OpenCV's 5×5 Gaussian with σ = 0 (its fixed kernel 1, 4, 6, 4, 1 / 16), rows then columns,
/// border reflect-101. Points are unchanged.
fn gaussian5(p: &Plane) -> Vec<f32> {
    const K: [f32; 5] = [0.0625, 0.25, 0.375, 0.25, 0.0625];
    let (w, h) = (p.w, p.h);
    let mut rows = vec![0f32; w * h];
    rows.par_chunks_mut(w).enumerate().for_each(|(y, r)| {
        for (x, o) in r.iter_mut().enumerate() {
            let mut s = 0f32;
            for (k, kv) in K.iter().enumerate() {
                s += kv * p.v[y * w + reflect101(x as isize + k as isize - 2, w)];
            }
            *o = s;
        }
    });
    let mut out = vec![0f32; w * h];
    out.par_chunks_mut(w).enumerate().for_each(|(y, r)| {
        for (x, o) in r.iter_mut().enumerate() {
            let mut s = 0f32;
            for (k, kv) in K.iter().enumerate() {
                s += kv * rows[reflect101(y as isize + k as isize - 2, h) * w + x];
            }
            *o = s;
        }
    });
    out
}

/// Per column, the first row holding a value (0 for a column with none, as numpy's argmax).
fn first_valid_rows(p: &Plane) -> Vec<usize> {
    (0..p.w)
        .map(|x| (0..p.h).find(|&y| p.v[y * p.w + x] > EMPTY).unwrap_or(0))
        .collect()
}

/// Copies each column's first value up to row 0.
fn extend_to_top(p: &mut Plane) {
    let top = first_valid_rows(p);
    for (x, &t) in top.iter().enumerate() {
        let (v, l) = (p.v[t * p.w + x], p.l[t * p.w + x]);
        for y in 0..t {
            p.v[y * p.w + x] = v;
            p.l[y * p.w + x] = l;
        }
    }
}

/// True at and below each column's first valid row.
fn below_top(p: &Plane) -> Vec<bool> {
    let top = first_valid_rows(p);
    (0..p.w * p.h).map(|i| i / p.w >= top[i % p.w]).collect()
}

/// Records `stage` for every pixel that holds a value and had none yet.
fn mark(stages: &mut [u8], p: &Plane, stage: Stage) {
    for (s, &v) in stages.iter_mut().zip(&p.v) {
        if *s == Stage::Unfilled as u8 && v > EMPTY {
            *s = stage as u8;
        }
    }
}

/// IP-Basic's output in its working domain, with each pixel's point and first stage.
struct Filled {
    plane: Plane,
    stages: Vec<u8>,
}

/// `fill_in_fast` on `d` (inverted depth or disparity, 0 = empty).
fn fill_fast(mut d: Plane, p: &IpBasicParams) -> Filled {
    let mut stages = vec![Stage::Unfilled as u8; d.v.len()];
    mark(&mut stages, &d, Stage::Point);
    d = if p.kernel_shape == Shape::Full {
        dilate_square(&d, p.kernel)
    } else {
        morph(&d, &kernel(p.kernel_shape, p.kernel), true)
    };
    mark(&mut stages, &d, Stage::Dilation);
    d = morph_square(&dilate_square(&d, 5), 5, false);
    mark(&mut stages, &d, Stage::Closing);
    let grown = dilate_square(&d, 7);
    let gaps: Vec<bool> = d.v.iter().map(|&v| v < EMPTY).collect();
    take_where(&mut d, &grown, |i| gaps[i]);
    mark(&mut stages, &d, Stage::HoleFill);
    if p.extrapolate {
        extend_to_top(&mut d);
        let grown = dilate_square(&d, 31);
        let gaps: Vec<bool> = d.v.iter().map(|&v| v < EMPTY).collect();
        take_where(&mut d, &grown, |i| gaps[i]);
        mark(&mut stages, &d, Stage::Extrapolation);
    }
    d = median5(&d);
    mark(&mut stages, &d, Stage::Median);
    match p.blur {
        Blur::Bilateral => d = bilateral(&d, 1.5, 2.0),
        Blur::Gaussian => {
            let g = gaussian5(&d);
            for (v, g) in d.v.iter_mut().zip(g) {
                if *v > EMPTY {
                    *v = g;
                }
            }
        }
    }
    mark(&mut stages, &d, Stage::Blur);
    Filled { plane: d, stages }
}

/// `fill_in_multiscale` on the depths `z` (0 = empty).
fn fill_multiscale(z: &Plane, p: &IpBasicParams) -> Filled {
    let mut stages = vec![Stage::Unfilled as u8; z.v.len()];
    mark(&mut stages, z, Stage::Point);
    let mut inv = z.clone();
    invert(&mut inv, p.max_depth);
    let mut s = inv.clone();
    // Painted far first, near last, so nearer surfaces win.
    let bins: [(f32, f32, usize); 3] =
        [(30.0, f32::INFINITY, 3), (15.0, 30.0, 5), (EMPTY, 15.0, 7)];
    for (lo, hi, n) in bins {
        let mut sel = inv.clone();
        for (i, v) in sel.v.iter_mut().enumerate() {
            let zi = z.v[i];
            if !(zi > lo && zi <= hi) {
                *v = 0.0;
                sel.l[i] = NONE;
            }
        }
        let grown = morph(&sel, &kernel(Shape::Cross, n), true);
        take_where(&mut s, &grown, |i| grown.v[i] > EMPTY);
    }
    mark(&mut stages, &s, Stage::Dilation);
    s = morph_square(&dilate_square(&s, 5), 5, false);
    mark(&mut stages, &s, Stage::Closing);
    let med = median5(&s);
    let has: Vec<bool> = s.v.iter().map(|&v| v > EMPTY).collect();
    take_where(&mut s, &med, |i| has[i]);
    let below = below_top(&s);
    let grown = dilate_square(&s, 9);
    let gaps: Vec<bool> = (0..s.v.len())
        .map(|i| s.v[i] <= EMPTY && below[i])
        .collect();
    take_where(&mut s, &grown, |i| gaps[i]);
    mark(&mut stages, &s, Stage::HoleFill);
    let keep = if p.extrapolate {
        extend_to_top(&mut s);
        mark(&mut stages, &s, Stage::Extrapolation);
        vec![true; s.v.len()]
    } else {
        below_top(&s)
    };
    for _ in 0..6 {
        let grown = dilate_square(&s, 5);
        let gaps: Vec<bool> = (0..s.v.len()).map(|i| s.v[i] < EMPTY && keep[i]).collect();
        take_where(&mut s, &grown, |i| gaps[i]);
    }
    mark(&mut stages, &s, Stage::LargeHoles);
    let has: Vec<bool> = (0..s.v.len()).map(|i| s.v[i] > EMPTY && keep[i]).collect();
    let med = median5(&s);
    take_where(&mut s, &med, |i| has[i]);
    match p.blur {
        Blur::Gaussian => {
            let g = gaussian5(&s);
            for i in 0..s.v.len() {
                if s.v[i] > EMPTY && keep[i] {
                    s.v[i] = g[i];
                }
            }
        }
        Blur::Bilateral => {
            // The reference reuses the median step's mask here.
            let b = bilateral(&s, 0.5, 2.0);
            take_where(&mut s, &b, |i| has[i]);
        }
    }
    mark(&mut stages, &s, Stage::Blur);
    Filled { plane: s, stages }
}

/// z ↦ max_depth − z where z holds a value (> 0.1); empties stay (the reference's `_flip`).
fn invert(p: &mut Plane, max_depth: f32) {
    for v in &mut p.v {
        if *v > EMPTY {
            *v = max_depth - *v;
        }
    }
}

struct IpBasic {
    params: IpBasicParams,
    falloff_px: f32,
    domain: Domain,
}

/// How the signal's values map into IP-Basic's depth and back.
enum Values<'a> {
    Depth,
    /// Disparity turned into depth by the calibration.
    Calibrated(&'a crate::scene::Calib),
    /// Disparity filled as it is (no calibration): it stands for the inverted depth.
    RawDisparity,
}

impl IpBasic {
    fn values(&self) -> Values<'_> {
        match (self.domain.representation, self.domain.calib.as_ref()) {
            (Representation::Depth, _) => Values::Depth,
            (Representation::Disparity, Some(c)) if c.has_stereo() => Values::Calibrated(c),
            (Representation::Disparity, _) => Values::RawDisparity,
        }
    }

    /// The fill: each pixel's value (signal units, NaN = none), C, point and first stage.
    fn run(&self, signal: &SparseSignal) -> Result<(Expansion, Vec<u32>, Vec<u8>)> {
        let (w, h) = (signal.width, signal.height);
        let values = self.values();
        let mut z = Plane::zeros(w, h);
        for (k, pt) in signal.points.iter().enumerate() {
            let i = pt.y as usize * w + pt.x as usize;
            let v = match values {
                Values::Depth | Values::RawDisparity => pt.value,
                Values::Calibrated(c) => c
                    .depth_from_disparity(pt.value as f64)
                    .map_or(0.0, |z| z as f32),
            };
            z.v[i] = if v.is_finite() && v > 0.0 { v } else { 0.0 };
            z.l[i] = if z.v[i] > 0.0 { k as u32 } else { NONE };
        }
        let filled = match (self.params.fill, &values) {
            (Fill::Multiscale, Values::RawDisparity) => {
                return Err(Error::param(
                    "ipbasic_fill",
                    "multiscale bins points by depth (15 m, 30 m): a disparity scene needs a stereo \
                     calibration (--focal and --baseline, or a calib file) — or use --ipbasic-fill fast",
                ))
            }
            (Fill::Multiscale, _) => fill_multiscale(&z, &self.params),
            (Fill::Fast, Values::RawDisparity) => fill_fast(z, &self.params),
            (Fill::Fast, _) => {
                invert(&mut z, self.params.max_depth);
                fill_fast(z, &self.params)
            }
        };
        let Filled { mut plane, stages } = filled;
        if !matches!(values, Values::RawDisparity) {
            invert(&mut plane, self.params.max_depth);
        }
        let mut value = Map::invalid(w, h);
        let mut confidence = Map::filled(w, h, 0.0);
        for i in 0..w * h {
            let v = plane.v[i];
            if v <= EMPTY {
                continue;
            }
            let out = match values {
                Values::Depth | Values::RawDisparity => v,
                Values::Calibrated(c) => match c.disparity_from_depth(v as f64) {
                    Some(d) => d as f32,
                    None => continue,
                },
            };
            value.data[i] = out;
            let r = match signal.points.get(plane.l[i] as usize) {
                Some(pt) => {
                    let dx = pt.x as f32 - (i % w) as f32;
                    let dy = pt.y as f32 - (i / w) as f32;
                    (dx * dx + dy * dy).sqrt()
                }
                // A blur-made value next to no carried point: the blur's reach.
                None => 2.0,
            };
            confidence.data[i] = inverse_distance(r, self.falloff_px);
        }
        Ok((
            Expansion {
                value,
                confidence,
                patches: signal.points.len(),
            },
            plane.l,
            stages,
        ))
    }
}

impl Expander for IpBasic {
    fn name(&self) -> &'static str {
        ID.as_str()
    }
    fn expand(&self, image: &RgbImage, signal: &SparseSignal) -> Result<Expansion> {
        check_sizes(image, signal)?;
        Ok(self.run(signal)?.0)
    }
    fn explain(
        &self,
        image: &RgbImage,
        signal: &SparseSignal,
        x: usize,
        y: usize,
    ) -> Result<Explanation> {
        check_sizes(image, signal)?;
        let (e, labels, stages) = self.run(signal)?;
        let i = y * signal.width + x;
        let v = e.value.data[i];
        let stage = STAGES
            .get(stages[i] as usize)
            .copied()
            .unwrap_or(Stage::Unfilled);
        let chosen = (!v.is_nan())
            .then(|| labels[i] as usize)
            .filter(|&k| k < signal.points.len())
            .map(|k| (k, e.confidence.data[i]));
        let mut out = explain_single(self.name(), signal, (x, y), chosen);
        if !v.is_nan() {
            out.rule = Rule::Filled;
            out.value = Some(v);
            out.confidence = e.confidence.data[i];
            out.weighted_sum = out.confidence as f64 * v as f64;
            out.weight_sum = out.confidence as f64;
            if let Some(s) = out.sources.first_mut() {
                s.confidence = out.confidence;
            }
        }
        out.stage = Some(format!(
            "{}: first filled by {}; its value carried from the source listed",
            if self.params.fill == Fill::Fast {
                "fast"
            } else {
                "multiscale"
            },
            stage.describe()
        ));
        Ok(out)
    }
}

const STAGES: [Stage; 9] = [
    Stage::Point,
    Stage::Dilation,
    Stage::Closing,
    Stage::HoleFill,
    Stage::Extrapolation,
    Stage::LargeHoles,
    Stage::Median,
    Stage::Blur,
    Stage::Unfilled,
];

#[cfg(test)]
mod tests {
    use super::*;
    use crate::signal::SparsePoint;

    fn plane(w: usize, h: usize, pts: &[(usize, usize, f32)]) -> Plane {
        let mut p = Plane::zeros(w, h);
        for (k, &(x, y, v)) in pts.iter().enumerate() {
            p.v[y * w + x] = v;
            p.l[y * w + x] = k as u32;
        }
        p
    }

    #[test]
    fn kernels_have_the_references_shapes() {
        assert_eq!(kernel(Shape::Diamond, 5).len(), 13);
        assert_eq!(kernel(Shape::Cross, 7).len(), 13);
        assert_eq!(kernel(Shape::Full, 5).len(), 25);
    }

    #[test]
    fn square_dilation_equals_the_generic_one_and_carries_the_point() {
        let p = plane(9, 7, &[(1, 1, 3.0), (6, 4, 5.0), (8, 6, 1.0)]);
        let a = dilate_square(&p, 5);
        let b = morph(&p, &kernel(Shape::Full, 5), true);
        assert_eq!(a.v, b.v);
        assert_eq!(a.v[3 * 9 + 4], 5.0);
        assert_eq!(a.l[3 * 9 + 4], 1);
        assert_eq!(a.v[0], 3.0);
        assert_eq!(a.l[0], 0);
    }

    #[test]
    fn median_replicates_the_border_and_reflect101_mirrors() {
        // A constant image keeps its value; one outlier in a 5×5 block is removed.
        let mut p = plane(6, 6, &[]);
        p.v.iter_mut().for_each(|v| *v = 2.0);
        p.v[2 * 6 + 2] = 50.0;
        let m = median5(&p);
        assert!(m.v.iter().all(|&v| v == 2.0));
        assert_eq!(reflect101(-1, 5), 1);
        assert_eq!(reflect101(-2, 5), 2);
        assert_eq!(reflect101(5, 5), 3);
        assert_eq!(reflect101(6, 5), 2);
        assert_eq!(reflect101(3, 1), 0);
    }

    #[test]
    fn bilateral_keeps_a_constant_image_and_smooths_within_sigma() {
        let mut p = plane(8, 8, &[]);
        p.v.iter_mut().for_each(|v| *v = 4.0);
        assert_eq!(bilateral(&p, 1.5, 2.0).v, p.v);
        // A step of 10 across σ 1.5 is kept; a step of 0.2 is smoothed.
        let mut s = plane(8, 8, &[]);
        for (i, v) in s.v.iter_mut().enumerate() {
            *v = if i % 8 < 4 { 10.0 } else { 20.0 };
        }
        let b = bilateral(&s, 1.5, 2.0);
        assert!((b.v[3 * 8 + 3] - 10.0).abs() < 1e-3);
        for (i, v) in s.v.iter_mut().enumerate() {
            *v = if i % 8 < 4 { 10.0 } else { 10.2 };
        }
        let b = bilateral(&s, 1.5, 2.0);
        assert!(b.v[3 * 8 + 3] > 10.02 && b.v[3 * 8 + 3] < 10.18);
    }

    fn signal(w: usize, h: usize, pts: &[(u32, u32, f32)]) -> SparseSignal {
        SparseSignal {
            width: w,
            height: h,
            points: pts
                .iter()
                .map(|&(x, y, value)| SparsePoint { x, y, value })
                .collect(),
            source: "t".into(),
        }
    }

    fn expander(p: IpBasicParams, domain: Domain) -> IpBasic {
        IpBasic {
            params: p,
            falloff_px: 2.0,
            domain,
        }
    }

    #[test]
    fn fills_a_plane_of_points_with_their_depth_and_nearer_wins() {
        // A 3-px grid of points at 10 m with a 5 m block: holes take the grid's depth, and
        // where both reach, the nearer surface.
        let (w, h) = (30, 20);
        let mut pts = Vec::new();
        for y in (1..h as u32).step_by(3) {
            for x in (1..w as u32).step_by(3) {
                pts.push((x, y, if x >= 16 { 5.0 } else { 10.0 }));
            }
        }
        let s = signal(w, h, &pts);
        for fill in [Fill::Fast, Fill::Multiscale] {
            for blur in [Blur::Bilateral, Blur::Gaussian] {
                let p = IpBasicParams {
                    fill,
                    blur,
                    ..Default::default()
                };
                let e = expander(p, Domain::depth()).run(&s).unwrap().0;
                let v = e.value.get(5, 9);
                assert!((v - 10.0).abs() < 1e-3, "{fill:?} {blur:?}: {v}");
                assert!((e.value.get(20, 9) - 5.0).abs() < 1e-3);
                assert_eq!(
                    e.confidence.get(4, 4),
                    1.0,
                    "a point keeps its value, C = 1"
                );
                let c = e.confidence.get(5, 9);
                assert!(c > 0.0 && c < 1.0);
                // The boundary pixel goes to the nearer surface (5 m; the bilateral pulls it by a
                // few cm, the Gaussian, which blurs across edges, by more).
                let b = e.value.get(15, 9);
                let tol = if blur == Blur::Bilateral { 0.05 } else { 1.0 };
                assert!((b - 5.0).abs() < tol, "{fill:?} {blur:?}: {b}");
            }
        }
    }

    #[test]
    fn disparity_is_filled_through_the_calibration_or_as_it_is() {
        let (w, h) = (24, 12);
        let pts: Vec<(u32, u32, f32)> = (0..w as u32)
            .step_by(4)
            .flat_map(|x| [(x, 2, 40.0), (x, 8, 40.0)])
            .collect();
        let s = signal(w, h, &pts);
        let calib = crate::scene::Calib::from_focal_baseline(700.0, 0.5, w, h);
        let with = expander(IpBasicParams::default(), Domain::disparity(Some(calib)));
        let e = with.run(&s).unwrap().0;
        assert!((e.value.get(2, 5) - 40.0).abs() < 1e-2);
        let raw = expander(IpBasicParams::default(), Domain::disparity(None));
        let e = raw.run(&s).unwrap().0;
        assert!((e.value.get(2, 5) - 40.0).abs() < 1e-3);
        let multi = IpBasicParams {
            fill: Fill::Multiscale,
            ..Default::default()
        };
        let err = expander(multi, Domain::disparity(None))
            .run(&s)
            .unwrap_err();
        assert!(err.to_string().contains("ipbasic_fill"), "{err}");
    }

    #[test]
    fn bad_parameters_are_refused_by_name() {
        for p in [
            IpBasicParams {
                kernel: 4,
                ..Default::default()
            },
            IpBasicParams {
                kernel: 17,
                ..Default::default()
            },
            IpBasicParams {
                max_depth: f32::NAN,
                ..Default::default()
            },
        ] {
            let e = p.validate().unwrap_err().to_string();
            assert!(e.starts_with("ipbasic_"), "{e}");
        }
    }
}
