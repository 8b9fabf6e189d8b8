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
//! **Confidence.** C = 1 / (1 + r / falloff) with r the distance (px) from the pixel to its
//! nearest sparse point (the labelled distance transform of `nearest`) and the shared falloff:
//! 1 on a point, falling with how far the fill had to reach. Every stage but the blur picks one
//! value of its neighbourhood (a max, a min, a median), so each filled pixel also carries one
//! sparse point — the one whose value the stages moved there (the blur keeps the centre's);
//! the inspector shows that point and the stage that first gave the pixel a value.
//!
//! The float morphology, median, bilateral and Gaussian filters below follow OpenCV's (the
//! reference's library) border rules and, for the bilateral, its look-up table, so the fill
//! equals the reference's within float rounding (`bench/ipbasic_parity.py`, `tests/ipbasic.rs`).
//! They are written here because imageproc's morphology and median work on 8-bit images and no
//! crate offers OpenCV's float bilateral. For speed each filter runs along whole rows (one pass
//! per offset, so the compiler vectorises it), the median network is unrolled over eight pixels
//! per AVX2 register and the bilateral's rows are compiled for AVX2 too, both chosen at run time
//! when the CPU has it (the same operations, so the same values; a test compares the median with
//! the plain path).

use image::RgbImage;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::explain::{explain_single, Explanation};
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

/// A pixel of a working map: its value in the fill's domain (inverted depth, or disparity)
/// and, on the inspector's path, the point the value came from. A run fills plain `f32`s (the
/// min / max of the median network vectorise); the inspector replays the same stages on
/// [`Tracked`] pixels, so both give the same values.
trait Px: Copy + Send + Sync + 'static {
    /// Carries points and stages (the inspector's path).
    const TRACK: bool;
    fn v(self) -> f32;
    fn label(self) -> u32;
    fn make(v: f32, label: u32) -> Self;
    /// (lower, higher) by value; on a tie the order stays.
    fn sort2(a: Self, b: Self) -> (Self, Self);
    /// One row of the 5×5 median: `rows` holds the five padded rows around it (`wp` wide).
    fn median_row(rows: &[Self], wp: usize, out: &mut [Self]) {
        median_row_plain(rows, wp, out);
    }
}

impl Px for f32 {
    const TRACK: bool = false;
    #[inline(always)]
    fn v(self) -> f32 {
        self
    }
    #[inline(always)]
    fn label(self) -> u32 {
        NONE
    }
    #[inline(always)]
    fn make(v: f32, _: u32) -> f32 {
        v
    }
    #[inline(always)]
    fn sort2(a: f32, b: f32) -> (f32, f32) {
        // Written as compares (not f32::min / max, whose NaN rule costs extra instructions)
        // so they compile to the CPU's min / max; the maps hold no NaN.
        if b < a {
            (b, a)
        } else {
            (a, b)
        }
    }
    fn median_row(rows: &[f32], wp: usize, out: &mut [f32]) {
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2 (checked on the line above).
            unsafe { median_row_avx2(rows, wp, out) };
            return;
        }
        median_row_plain(rows, wp, out);
    }
}

/// A value and the index of the point it came from.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Tracked {
    v: f32,
    l: u32,
}

impl Px for Tracked {
    const TRACK: bool = true;
    fn v(self) -> f32 {
        self.v
    }
    fn label(self) -> u32 {
        self.l
    }
    fn make(v: f32, l: u32) -> Tracked {
        Tracked { v, l }
    }
    fn sort2(a: Tracked, b: Tracked) -> (Tracked, Tracked) {
        if b.v < a.v {
            (b, a)
        } else {
            (a, b)
        }
    }
}

/// A working map.
#[derive(Clone)]
struct Plane<P: Px> {
    w: usize,
    h: usize,
    d: Vec<P>,
}

impl<P: Px> Plane<P> {
    fn empty(w: usize, h: usize) -> Plane<P> {
        Plane {
            w,
            h,
            d: vec![P::make(0.0, NONE); w * h],
        }
    }
}

#[inline(always)]
fn better<P: Px, const MAX: bool>(q: P, best: P) -> bool {
    if MAX {
        q.v() > best.v()
    } else {
        q.v() < best.v()
    }
}

/// Max (`MAX`) or min over a line of 2r + 1 pixels along a row (`H`) or a column, the pixels
/// outside the image ignored (OpenCV's default border for dilation and erosion). The window is
/// scanned in order (−r … −1, +1 … +r) from the centre, replacing only on a strictly better
/// value: the first maximum wins, the centre on a tie, so a value's point comes along. Each
/// offset is one pass over the row (contiguous, so it vectorises).
fn line<P: Px, const H: bool, const MAX: bool>(p: &Plane<P>, r: usize) -> Plane<P> {
    let (w, h) = (p.w, p.h);
    let mut out = p.d.clone();
    out.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        if H {
            let src = &p.d[y * w..(y + 1) * w];
            for k in (1..=r.min(w.saturating_sub(1))).rev() {
                take_better::<P, MAX>(&mut row[k..], &src[..w - k]);
            }
            for k in 1..=r.min(w.saturating_sub(1)) {
                take_better::<P, MAX>(&mut row[..w - k], &src[k..]);
            }
        } else {
            for k in y.saturating_sub(r)..(y + r + 1).min(h) {
                if k != y {
                    take_better::<P, MAX>(row, &p.d[k * w..(k + 1) * w]);
                }
            }
        }
    });
    Plane { w, h, d: out }
}

/// `o[i] = q[i]` where `q[i]` is strictly better (written as a select, not a conditional
/// store, so that it vectorises).
#[inline(always)]
fn take_better<P: Px, const MAX: bool>(o: &mut [P], q: &[P]) {
    for (o, &q) in o.iter_mut().zip(q) {
        *o = if better::<P, MAX>(q, *o) { q } else { *o };
    }
}

/// One dilation (`MAX`) or erosion by the 3-cross in one pass: the centre, then left, right,
/// up, down, a strictly better value replacing (the same pixel and point as the larger of the
/// row and column lines of 3, the row's on a tie).
fn cross3<P: Px, const MAX: bool>(p: &Plane<P>) -> Plane<P> {
    let (w, h) = (p.w, p.h);
    let mut out = p.d.clone();
    out.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        let src = &p.d[y * w..(y + 1) * w];
        if w > 1 {
            take_better::<P, MAX>(&mut row[1..], &src[..w - 1]);
            take_better::<P, MAX>(&mut row[..w - 1], &src[1..]);
        }
        if y > 0 {
            take_better::<P, MAX>(row, &p.d[(y - 1) * w..y * w]);
        }
        if y + 1 < h {
            take_better::<P, MAX>(row, &p.d[(y + 1) * w..(y + 2) * w]);
        }
    });
    Plane { w, h, d: out }
}

/// The larger (`MAX`) of two maps pixel by pixel (the first on a tie).
fn pick<P: Px, const MAX: bool>(mut a: Plane<P>, b: &Plane<P>) -> Plane<P> {
    a.d.par_iter_mut().zip(&b.d).for_each(|(x, &y)| {
        if better::<P, MAX>(y, *x) {
            *x = y;
        }
    });
    a
}

/// Dilation (`MAX`) or erosion by an n × n element: the square as a row then a column pass,
/// the cross as the larger of the two lines, the diamond as n / 2 dilations by the 3-cross
/// (its Minkowski sum; inside a rectangle each offset is reached without leaving it).
fn morph<P: Px, const MAX: bool>(p: &Plane<P>, shape: Shape, n: usize) -> Plane<P> {
    let r = n / 2;
    match shape {
        Shape::Full => line::<P, false, MAX>(&line::<P, true, MAX>(p, r), r),
        Shape::Cross => pick::<P, MAX>(line::<P, true, MAX>(p, r), &line::<P, false, MAX>(p, r)),
        Shape::Diamond => {
            let mut d = p.clone();
            for _ in 0..r {
                d = cross3::<P, MAX>(&d);
            }
            d
        }
    }
}

fn dilate<P: Px>(p: &Plane<P>, shape: Shape, n: usize) -> Plane<P> {
    morph::<P, true>(p, shape, n)
}

/// The 5×5 closing (dilation, then erosion).
fn close5<P: Px>(p: &Plane<P>) -> Plane<P> {
    morph::<P, false>(&dilate(p, Shape::Full, 5), Shape::Full, 5)
}

/// Sets `d` to `grown` where `pick(i)`.
fn take_where<P: Px>(d: &mut Plane<P>, grown: &Plane<P>, pick: impl Fn(usize) -> bool + Sync) {
    d.d.par_iter_mut().enumerate().for_each(|(i, v)| {
        if pick(i) {
            *v = grown.d[i];
        }
    });
}

/// Declares the median network once: the comparator list (`MEDIAN25`, which the tests check)
/// and the same comparators unrolled over L pixels at once (`median25_lanes`), so that the 25
/// wires live in registers rather than in memory.
macro_rules! median_network {
    ($(($a:literal, $b:literal)),* $(,)?) => {
        /// A selection network for the median of 25 (the published 99-comparator one of
        /// N. Devillard's `opt_med25`; its correctness on every input is checked exhaustively
        /// by the 0-1 principle in the tests): after it, wire 12 holds the median.
        #[cfg_attr(not(test), allow(dead_code))]
        const MEDIAN25: [(u8, u8); 99] = [$(($a, $b)),*];

        /// Runs `MEDIAN25` on the wires `$v` (an array of 25) with the compare-exchange
        /// `$pair` of `$x`, `$y` giving (lower, higher), unrolled, so that the wires can live
        /// in registers.
        macro_rules! median25 {
            ($v:ident, |$x:ident, $y:ident| $pair:expr) => {
                $({
                    let $x = $v[$a];
                    let $y = $v[$b];
                    let (lo, hi) = $pair;
                    $v[$a] = lo;
                    $v[$b] = hi;
                })*
            };
        }
    };
}

median_network!(
    (0, 1), (3, 4), (2, 4), (2, 3), (6, 7), (5, 7), (5, 6), (9, 10), (8, 10), (8, 9), (12, 13),
    (11, 13), (11, 12), (15, 16), (14, 16), (14, 15), (18, 19), (17, 19), (17, 18), (21, 22),
    (20, 22), (20, 21), (23, 24), (2, 5), (3, 6), (0, 6), (0, 3), (4, 7), (1, 7), (1, 4),
    (11, 14), (8, 14), (8, 11), (12, 15), (9, 15), (9, 12), (13, 16), (10, 16), (10, 13),
    (20, 23), (17, 23), (17, 20), (21, 24), (18, 24), (18, 21), (19, 22), (8, 17), (9, 18),
    (0, 18), (0, 9), (10, 19), (1, 19), (1, 10), (11, 20), (2, 20), (2, 11), (12, 21), (3, 21),
    (3, 12), (13, 22), (4, 22), (4, 13), (14, 23), (5, 23), (5, 14), (15, 24), (6, 24), (6, 15),
    (7, 16), (7, 19), (13, 21), (15, 23), (7, 13), (7, 15), (1, 9), (3, 11), (5, 17), (11, 17),
    (9, 17), (4, 10), (6, 12), (7, 14), (4, 6), (4, 7), (12, 14), (10, 14), (6, 7), (10, 12),
    (6, 10), (6, 17), (12, 17), (7, 17), (7, 10), (12, 18), (7, 12), (10, 18), (12, 20),
    (10, 20), (10, 12),
);

/// One row of the median, pixel by pixel: wire k of pixel x is its padded neighbour
/// (x + k mod 5, k / 5).
fn median_row_plain<P: Px>(rows: &[P], wp: usize, out: &mut [P]) {
    for (x, o) in out.iter_mut().enumerate() {
        let mut v: [P; 25] = std::array::from_fn(|k| rows[(k / 5) * wp + x + k % 5]);
        median25!(v, |a, b| P::sort2(a, b));
        *o = v[12];
    }
}

/// One row of the f32 median with AVX2, eight pixels per register (`rows` has at least
/// 7 + 4 columns past the row's last pixel). The same comparisons as [`Px::sort2`].
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn median_row_avx2(rows: &[f32], wp: usize, out: &mut [f32]) {
    use std::arch::x86_64::{__m256, _mm256_loadu_ps, _mm256_max_ps, _mm256_min_ps, _mm256_storeu_ps};
    let w = out.len();
    for x0 in (0..w).step_by(8) {
        macro_rules! ld {
            ($k:expr) => {{
                let s = ($k / 5) * wp + x0 + $k % 5;
                let c: &[f32] = &rows[s..s + 8];
                // SAFETY: `c` holds 8 floats (an unaligned load).
                unsafe { _mm256_loadu_ps(c.as_ptr()) }
            }};
        }
        let mut v: [__m256; 25] = [
            ld!(0), ld!(1), ld!(2), ld!(3), ld!(4), ld!(5), ld!(6), ld!(7), ld!(8), ld!(9),
            ld!(10), ld!(11), ld!(12), ld!(13), ld!(14), ld!(15), ld!(16), ld!(17), ld!(18),
            ld!(19), ld!(20), ld!(21), ld!(22), ld!(23), ld!(24),
        ];
        // min_ps(b, a) = b < a ? b : a and max_ps(a, b) = a > b ? a : b: sort2's pair.
        median25!(v, |a, b| (_mm256_min_ps(b, a), _mm256_max_ps(a, b)));
        let mut m = [0f32; 8];
        // SAFETY: `m` holds 8 floats (an unaligned store).
        unsafe { _mm256_storeu_ps(m.as_mut_ptr(), v[12]) };
        let n = 8.min(w - x0);
        out[x0..x0 + n].copy_from_slice(&m[..n]);
    }
}

/// The 5×5 median with replicated borders (OpenCV's `medianBlur`, ksize 5), row by row on a
/// padded copy whose width is rounded up to whole chunks of lanes. On the inspector's path the
/// centre keeps its own point where its value is the median.
fn median5<P: Px>(p: &Plane<P>) -> Plane<P> {
    const CHUNK: usize = 8;
    let (w, h) = (p.w, p.h);
    let mut out = Plane::<P>::empty(w, h);
    if w == 0 || h == 0 {
        return out;
    }
    let wp = w.div_ceil(CHUNK) * CHUNK + 4;
    let mut pad = vec![P::make(0.0, NONE); wp * (h + 4)];
    pad.par_chunks_mut(wp).enumerate().for_each(|(yy, row)| {
        let y = (yy as isize - 2).clamp(0, h as isize - 1) as usize;
        let src = &p.d[y * w..(y + 1) * w];
        row[2..2 + w].copy_from_slice(src);
        row[..2].fill(src[0]);
        row[2 + w..].fill(src[w - 1]);
    });
    out.d.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        P::median_row(&pad[y * wp..(y + 5) * wp], wp, row);
        if P::TRACK {
            for (x, o) in row.iter_mut().enumerate() {
                let c = p.d[y * w + x];
                if c.v() == o.v() {
                    *o = c;
                }
            }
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

/// `p`'s values with a border of `r` pixels on every side, reflect-101.
fn padded<P: Px>(p: &Plane<P>, r: usize) -> (Vec<f32>, usize) {
    let pw = p.w + 2 * r;
    let mut out = vec![0f32; pw * (p.h + 2 * r)];
    out.par_chunks_mut(pw).enumerate().for_each(|(yy, row)| {
        let y = reflect101(yy as isize - r as isize, p.h);
        let src = &p.d[y * p.w..(y + 1) * p.w];
        for (o, q) in row[r..r + p.w].iter_mut().zip(src) {
            *o = q.v();
        }
        for xx in (0..r).chain(r + p.w..pw) {
            row[xx] = src[reflect101(xx as isize - r as isize, p.w)].v();
        }
    });
    (out, pw)
}

/// OpenCV's float bilateral filter (`bilateralFilter`, d = 5, border reflect-101): the space
/// weights over the disc of radius 2 without the centre, the colour weight from a 4096-bin
/// look-up table over the image's range, linearly interpolated, and the centre with weight 1.
/// On the inspector's path a pixel that had no point takes the point of its heaviest neighbour.
fn bilateral<P: Px>(p: &Plane<P>, sigma_color: f64, sigma_space: f64) -> Plane<P> {
    let (w, h) = (p.w, p.h);
    let (lo, hi) = p
        .d
        .par_iter()
        .map(|q| (q.v(), q.v()))
        .reduce(
            || (f32::INFINITY, f32::NEG_INFINITY),
            |a, b| (a.0.min(b.0), a.1.max(b.1)),
        );
    if !(hi - lo).is_finite() || (hi - lo).abs() < f32::EPSILON {
        return p.clone();
    }
    let radius = 2isize;
    let gauss_color = -0.5 / (sigma_color * sigma_color);
    let gauss_space = -0.5 / (sigma_space * sigma_space);
    let scale_index = BINS as f32 / (hi - lo);
    let mut lut = Box::new([0f32; BINS + 2]);
    let mut last = 1f32;
    for (i, e) in lut.iter_mut().enumerate() {
        if last > 0.0 {
            let val = (i as f32 / scale_index) as f64;
            *e = (val * val * gauss_color).exp() as f32;
            last = *e;
        }
    }
    let (pad, pw) = padded(p, radius as usize);
    let mut space = Vec::new();
    for dy in -radius..=radius {
        for dx in -radius..=radius {
            let r = ((dy * dy + dx * dx) as f64).sqrt();
            if r > radius as f64 || (dy == 0 && dx == 0) {
                continue;
            }
            space.push(Tap {
                dy,
                dx,
                off: dy * pw as isize + dx,
                ws: (r * r * gauss_space).exp() as f32,
            });
        }
    }
    let f = Bilateral {
        pad: &pad,
        pw,
        space: &space,
        lut: &lut,
        scale_index,
    };
    let mut out = Plane::<P>::empty(w, h);
    out.d.par_chunks_mut(w).enumerate().for_each_init(
        || vec![0f32; 2 * w],
        |acc, (y, row)| {
            f.row(y, w, acc);
            for (x, o) in row.iter_mut().enumerate() {
                let centre = pad[(y + 2) * pw + x + 2];
                let v = (acc[x] + centre) / (acc[w + x] + 1.0);
                let own = p.d[y * w + x].label();
                *o = P::make(v, if !P::TRACK || own != NONE { own } else { f.heaviest(p, x, y) });
            }
        },
    );
    out
}

/// The bilateral's colour look-up table's bins.
const BINS: usize = 1 << 12;

/// One neighbour of the bilateral's disc: its offset and space weight.
struct Tap {
    dy: isize,
    dx: isize,
    /// The offset in the padded map.
    off: isize,
    ws: f32,
}

/// The bilateral's padded input and weights.
struct Bilateral<'a> {
    pad: &'a [f32],
    pw: usize,
    space: &'a [Tap],
    lut: &'a [f32; BINS + 2],
    scale_index: f32,
}

impl Bilateral<'_> {
    /// A neighbour's weight: the space weight times the interpolated colour weight.
    #[inline(always)]
    fn weight(&self, val: f32, centre: f32, ws: f32) -> f32 {
        let alpha = (val - centre).abs() * self.scale_index;
        // The bin: alpha's integer part, at most BINS (alpha ≥ 0, so floor is the truncation).
        // Read from the bits of floor + 2^23, which holds the integer in its mantissa: the
        // same number as a cast, without the cast's saturation checks, which keep the loop
        // from vectorising.
        let whole = alpha.floor().min(BINS as f32);
        // (wrapping: whole ≥ 0, so the bits never fall below 2^23's; no overflow branch.)
        let idx = (whole + 8_388_608.0)
            .to_bits()
            .wrapping_sub(8_388_608f32.to_bits())
            .min(BINS as u32) as usize;
        let frac = alpha - whole;
        ws * (self.lut[idx] + frac * (self.lut[idx + 1] - self.lut[idx]))
    }

    /// Row y's weighted sums over the neighbours: `acc[..w]` Σ v·wgt, `acc[w..]` Σ wgt, each
    /// pixel's terms added in the taps' order (one pass per tap, so it vectorises).
    fn row(&self, y: usize, w: usize, acc: &mut [f32]) {
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2 (checked on the line above).
            unsafe { self.row_avx2(y, w, acc) };
            return;
        }
        self.row_plain(y, w, acc);
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn row_avx2(&self, y: usize, w: usize, acc: &mut [f32]) {
        self.row_plain(y, w, acc);
    }

    #[inline(always)]
    fn row_plain(&self, y: usize, w: usize, acc: &mut [f32]) {
        let (sum, wsum) = acc.split_at_mut(w);
        sum.fill(0.0);
        wsum.fill(0.0);
        let base = (y + 2) * self.pw + 2;
        let centre = &self.pad[base..base + w];
        for t in self.space {
            let s = (base as isize + t.off) as usize;
            let vals = &self.pad[s..s + w];
            for (((s, ws), &v), &c) in sum.iter_mut().zip(wsum.iter_mut()).zip(vals).zip(centre) {
                let wgt = self.weight(v, c, t.ws);
                *ws += wgt;
                *s += v * wgt;
            }
        }
    }

    /// The point of pixel (x, y)'s heaviest neighbour that has one (the inspector's path).
    fn heaviest<P: Px>(&self, p: &Plane<P>, x: usize, y: usize) -> u32 {
        let (w, h) = (p.w, p.h);
        let c = ((y + 2) * self.pw + x + 2) as isize;
        let centre = self.pad[c as usize];
        let (mut heaviest, mut lab) = (0f32, NONE);
        for t in self.space {
            let wgt = self.weight(self.pad[(c + t.off) as usize], centre, t.ws);
            if wgt > heaviest {
                let j = reflect101(y as isize + t.dy, h) * w + reflect101(x as isize + t.dx, w);
                if p.d[j].label() != NONE {
                    heaviest = wgt;
                    lab = p.d[j].label();
                }
            }
        }
        lab
    }
}

/// OpenCV's 5×5 Gaussian with σ = 0 (its fixed kernel 1, 4, 6, 4, 1 / 16), rows then columns,
/// border reflect-101: the blurred values.
fn gaussian5<P: Px>(p: &Plane<P>) -> Vec<f32> {
    const K: [f32; 5] = [0.0625, 0.25, 0.375, 0.25, 0.0625];
    let (w, h) = (p.w, p.h);
    let (pad, pw) = padded(p, 2);
    // Rows (every padded row, so the column pass reads its border from them).
    let mut rows = vec![0f32; pw * (h + 4)];
    rows.par_chunks_mut(pw).enumerate().for_each(|(yy, r)| {
        let src = &pad[yy * pw..(yy + 1) * pw];
        for x in 0..w {
            let mut s = 0f32;
            for (k, kv) in K.iter().enumerate() {
                s += kv * src[x + k];
            }
            r[x + 2] = s;
        }
    });
    let mut out = vec![0f32; w * h];
    out.par_chunks_mut(w).enumerate().for_each(|(y, r)| {
        for (x, o) in r.iter_mut().enumerate() {
            let mut s = 0f32;
            for (k, kv) in K.iter().enumerate() {
                s += kv * rows[(y + k) * pw + x + 2];
            }
            *o = s;
        }
    });
    out
}

/// Per column, the first row holding a value (0 for a column with none, as numpy's argmax).
fn first_valid_rows<P: Px>(p: &Plane<P>) -> Vec<usize> {
    let mut top = vec![usize::MAX; p.w];
    for y in 0..p.h {
        for (x, t) in top.iter_mut().enumerate() {
            if *t == usize::MAX && p.d[y * p.w + x].v() > EMPTY {
                *t = y;
            }
        }
    }
    top.iter().map(|&t| if t == usize::MAX { 0 } else { t }).collect()
}

/// Copies each column's first value up to row 0.
fn extend_to_top<P: Px>(p: &mut Plane<P>) {
    let top = first_valid_rows(p);
    for (x, &t) in top.iter().enumerate() {
        let v = p.d[t * p.w + x];
        for y in 0..t {
            p.d[y * p.w + x] = v;
        }
    }
}

/// True at and below each column's first valid row.
fn below_top<P: Px>(p: &Plane<P>) -> Vec<bool> {
    let top = first_valid_rows(p);
    (0..p.w * p.h).map(|i| i / p.w >= top[i % p.w]).collect()
}

/// Records `stage` for every pixel that holds a value and had none yet (the inspector's path).
fn mark<P: Px>(stages: &mut [u8], p: &Plane<P>, stage: Stage) {
    if !P::TRACK {
        return;
    }
    for (s, q) in stages.iter_mut().zip(&p.d) {
        if *s == Stage::Unfilled as u8 && q.v() > EMPTY {
            *s = stage as u8;
        }
    }
}

/// IP-Basic's output in its working domain, with each pixel's first stage (inspector only).
struct Filled<P: Px> {
    plane: Plane<P>,
    stages: Vec<u8>,
}

fn stages_for<P: Px>(n: usize) -> Vec<u8> {
    vec![Stage::Unfilled as u8; if P::TRACK { n } else { 0 }]
}

/// `fill_in_fast` on `d` (inverted depth or disparity, 0 = empty).
fn fill_fast<P: Px>(mut d: Plane<P>, p: &IpBasicParams) -> Filled<P> {
    let mut stages = stages_for::<P>(d.d.len());
    mark(&mut stages, &d, Stage::Point);
    d = dilate(&d, p.kernel_shape, p.kernel);
    mark(&mut stages, &d, Stage::Dilation);
    d = close5(&d);
    mark(&mut stages, &d, Stage::Closing);
    let grown = dilate(&d, Shape::Full, 7);
    let gaps: Vec<bool> = d.d.iter().map(|q| q.v() < EMPTY).collect();
    take_where(&mut d, &grown, |i| gaps[i]);
    mark(&mut stages, &d, Stage::HoleFill);
    if p.extrapolate {
        extend_to_top(&mut d);
        let grown = dilate(&d, Shape::Full, 31);
        let gaps: Vec<bool> = d.d.iter().map(|q| q.v() < EMPTY).collect();
        take_where(&mut d, &grown, |i| gaps[i]);
        mark(&mut stages, &d, Stage::Extrapolation);
    }
    d = median5(&d);
    mark(&mut stages, &d, Stage::Median);
    match p.blur {
        Blur::Bilateral => d = bilateral(&d, 1.5, 2.0),
        Blur::Gaussian => {
            let g = gaussian5(&d);
            for (q, g) in d.d.iter_mut().zip(g) {
                if q.v() > EMPTY {
                    *q = P::make(g, q.label());
                }
            }
        }
    }
    mark(&mut stages, &d, Stage::Blur);
    Filled { plane: d, stages }
}

/// `fill_in_multiscale` on the depths `z` (0 = empty).
fn fill_multiscale<P: Px>(z: &Plane<P>, p: &IpBasicParams) -> Filled<P> {
    let mut stages = stages_for::<P>(z.d.len());
    mark(&mut stages, z, Stage::Point);
    let mut inv = z.clone();
    invert(&mut inv, p.max_depth);
    let mut s = inv.clone();
    // Painted far first, near last, so nearer surfaces win.
    let bins: [(f32, f32, usize); 3] = [
        (30.0, f32::INFINITY, 3),
        (15.0, 30.0, 5),
        (EMPTY, 15.0, 7),
    ];
    for (lo, hi, n) in bins {
        let mut sel = inv.clone();
        for (q, zq) in sel.d.iter_mut().zip(&z.d) {
            if !(zq.v() > lo && zq.v() <= hi) {
                *q = P::make(0.0, NONE);
            }
        }
        let grown = dilate(&sel, Shape::Cross, n);
        take_where(&mut s, &grown, |i| grown.d[i].v() > EMPTY);
    }
    mark(&mut stages, &s, Stage::Dilation);
    s = close5(&s);
    mark(&mut stages, &s, Stage::Closing);
    let med = median5(&s);
    let has: Vec<bool> = s.d.iter().map(|q| q.v() > EMPTY).collect();
    take_where(&mut s, &med, |i| has[i]);
    let below = below_top(&s);
    let grown = dilate(&s, Shape::Full, 9);
    let gaps: Vec<bool> = (0..s.d.len()).map(|i| s.d[i].v() <= EMPTY && below[i]).collect();
    take_where(&mut s, &grown, |i| gaps[i]);
    mark(&mut stages, &s, Stage::HoleFill);
    let keep = if p.extrapolate {
        extend_to_top(&mut s);
        mark(&mut stages, &s, Stage::Extrapolation);
        vec![true; s.d.len()]
    } else {
        below_top(&s)
    };
    for _ in 0..6 {
        let grown = dilate(&s, Shape::Full, 5);
        let gaps: Vec<bool> = (0..s.d.len()).map(|i| s.d[i].v() < EMPTY && keep[i]).collect();
        take_where(&mut s, &grown, |i| gaps[i]);
    }
    mark(&mut stages, &s, Stage::LargeHoles);
    let has: Vec<bool> = (0..s.d.len()).map(|i| s.d[i].v() > EMPTY && keep[i]).collect();
    let med = median5(&s);
    take_where(&mut s, &med, |i| has[i]);
    match p.blur {
        Blur::Gaussian => {
            let g = gaussian5(&s);
            for (i, q) in s.d.iter_mut().enumerate() {
                if q.v() > EMPTY && keep[i] {
                    *q = P::make(g[i], q.label());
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
fn invert<P: Px>(p: &mut Plane<P>, max_depth: f32) {
    p.d.par_iter_mut().for_each(|q| {
        if q.v() > EMPTY {
            *q = P::make(max_depth - q.v(), q.label());
        }
    });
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

    /// The fill on `P` pixels: each pixel's value in the signal's units (NaN = none), and the
    /// final map with, on the inspector's path, each pixel's point and first stage.
    fn fill<P: Px>(&self, signal: &SparseSignal) -> Result<(Vec<f32>, Plane<P>, Vec<u8>)> {
        let (w, h) = (signal.width, signal.height);
        let values = self.values();
        let mut z = Plane::<P>::empty(w, h);
        for (k, pt) in signal.points.iter().enumerate() {
            let i = pt.y as usize * w + pt.x as usize;
            let v = match values {
                Values::Depth | Values::RawDisparity => pt.value,
                Values::Calibrated(c) => c
                    .depth_from_disparity(pt.value as f64)
                    .map_or(0.0, |z| z as f32),
            };
            z.d[i] = if v.is_finite() && v > 0.0 {
                P::make(v, k as u32)
            } else {
                P::make(0.0, NONE)
            };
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
        let out: Vec<f32> = plane
            .d
            .par_iter()
            .map(|q| {
                let v = q.v();
                if v <= EMPTY {
                    return f32::NAN;
                }
                match values {
                    Values::Depth | Values::RawDisparity => v,
                    Values::Calibrated(c) => c
                        .disparity_from_depth(v as f64)
                        .map_or(f32::NAN, |d| d as f32),
                }
            })
            .collect();
        Ok((out, plane, stages))
    }

    /// The expansion of filled values: C = 1 / (1 + d / falloff), d the distance (px) to the
    /// pixel's nearest point (the labelled distance transform of `nearest`).
    fn expansion(&self, signal: &SparseSignal, values: Vec<f32>) -> Expansion {
        let (w, h) = (signal.width, signal.height);
        let nearest = super::nearest::nearest_labels(signal);
        let confidence: Vec<f32> = values
            .par_iter()
            .zip(&nearest)
            .enumerate()
            .map(|(i, (v, &k))| match signal.points.get(k as usize) {
                Some(pt) if !v.is_nan() => {
                    let dx = pt.x as f32 - (i % w) as f32;
                    let dy = pt.y as f32 - (i / w) as f32;
                    inverse_distance((dx * dx + dy * dy).sqrt(), self.falloff_px)
                }
                _ => 0.0,
            })
            .collect();
        Expansion {
            value: Map::from_values(w, h, values),
            confidence: Map::from_values(w, h, confidence),
            patches: signal.points.len(),
        }
    }
}

impl Expander for IpBasic {
    fn name(&self) -> &'static str {
        ID.as_str()
    }
    fn expand(&self, image: &RgbImage, signal: &SparseSignal) -> Result<Expansion> {
        check_sizes(image, signal)?;
        let (values, _, _) = self.fill::<f32>(signal)?;
        Ok(self.expansion(signal, values))
    }
    fn explain(
        &self,
        image: &RgbImage,
        signal: &SparseSignal,
        x: usize,
        y: usize,
    ) -> Result<Explanation> {
        check_sizes(image, signal)?;
        // The same stages on tracked pixels: the values (and so C) are the run's.
        let (values, plane, stages) = self.fill::<Tracked>(signal)?;
        let e = self.expansion(signal, values);
        let i = y * signal.width + x;
        let v = e.value.data[i];
        let c = e.confidence.data[i];
        let stage = STAGES
            .get(stages[i] as usize)
            .copied()
            .unwrap_or(Stage::Unfilled);
        let carried = (!v.is_nan())
            .then(|| plane.d[i].l as usize)
            .filter(|&k| k < signal.points.len())
            .map(|k| (k, c));
        let mut out = explain_single(self.name(), signal, (x, y), carried);
        if !v.is_nan() {
            out.filled(v, c);
        }
        out.stage = Some(format!(
            "{}: first filled by {}; the value was carried from the source listed (the blur \
             averages around it); C by the distance to the nearest point",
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

    fn plane(w: usize, h: usize, pts: &[(usize, usize, f32)]) -> Plane<Tracked> {
        let mut p = Plane::<Tracked>::empty(w, h);
        for (k, &(x, y, v)) in pts.iter().enumerate() {
            p.d[y * w + x] = Tracked { v, l: k as u32 };
        }
        p
    }

    /// The reference's elements by their offsets, for the generic dilation below.
    fn offsets(shape: Shape, n: usize) -> Vec<(isize, isize)> {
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

    /// Max over the element's offsets inside the image (OpenCV's definition).
    fn dilate_by_offsets(p: &Plane<Tracked>, offs: &[(isize, isize)]) -> Vec<f32> {
        (0..p.w * p.h)
            .map(|i| {
                let (x, y) = ((i % p.w) as isize, (i / p.w) as isize);
                offs.iter()
                    .filter_map(|&(dy, dx)| {
                        let (xx, yy) = (x + dx, y + dy);
                        (xx >= 0 && yy >= 0 && xx < p.w as isize && yy < p.h as isize)
                            .then(|| p.d[yy as usize * p.w + xx as usize].v)
                    })
                    .fold(f32::NEG_INFINITY, f32::max)
            })
            .collect()
    }

    /// Every shape and size, decomposed (rows, columns, 3-crosses), equals the dilation by the
    /// element's offsets, and the max's point comes along.
    #[test]
    fn decomposed_dilations_equal_the_elements() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let pts: Vec<(usize, usize, f32)> = (0..40)
            .map(|_| (rng.random_range(0..23), rng.random_range(0..17), rng.random_range(1.0..50.0)))
            .collect();
        let p = plane(23, 17, &pts);
        for shape in [Shape::Full, Shape::Cross, Shape::Diamond] {
            for n in [3, 5, 7, 9, 15] {
                let got = dilate(&p, shape, n);
                let want = dilate_by_offsets(&p, &offsets(shape, n));
                let vals: Vec<f32> = got.d.iter().map(|q| q.v).collect();
                assert_eq!(vals, want, "{shape:?} {n}");
                for q in &got.d {
                    if q.l != NONE {
                        assert_eq!(pts[q.l as usize].2, q.v, "the point carried has the value");
                    }
                }
            }
        }
    }

    /// The median network selects the median of every 0/1 input of 25 (all 2^25, bit-sliced
    /// 64 at a time): by the 0-1 principle, of every input.
    #[test]
    fn the_median_network_is_exact_on_every_input() {
        let chunks = 1u64 << 19;
        // Lanes: the low 6 bits of the input index; want[c]: lanes whose 25 bits hold ≥ 13
        // ones when the chunk's 19 high bits hold c.
        let want: Vec<u64> = (0..=19)
            .map(|c: u32| {
                (0..64u64)
                    .filter(|j| j.count_ones() + c >= 13)
                    .fold(0u64, |m, j| m | 1 << j)
            })
            .collect();
        let lane: [u64; 6] = std::array::from_fn(|k| {
            (0..64u64).filter(|j| j >> k & 1 == 1).fold(0, |m, j| m | 1 << j)
        });
        for chunk in 0..chunks {
            let mut w = [0u64; 25];
            for (k, wk) in w.iter_mut().enumerate() {
                *wk = if k < 6 {
                    lane[k]
                } else if chunk >> (k - 6) & 1 == 1 {
                    u64::MAX
                } else {
                    0
                };
            }
            for &(a, b) in &MEDIAN25 {
                let (x, y) = (w[a as usize], w[b as usize]);
                w[a as usize] = x & y;
                w[b as usize] = x | y;
            }
            assert_eq!(w[12], want[chunk.count_ones() as usize], "chunk {chunk}");
        }
    }

    #[test]
    fn median_replicates_the_border_and_reflect101_mirrors() {
        // A constant image keeps its value; one outlier in a 5×5 block is removed.
        let mut p = plane(6, 6, &[]);
        p.d.iter_mut().for_each(|q| q.v = 2.0);
        p.d[2 * 6 + 2].v = 50.0;
        let m = median5(&p);
        assert!(m.d.iter().all(|q| q.v == 2.0));
        // Against a sort, with f32 pixels, on random values.
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let r = Plane::<f32> {
            w: 11,
            h: 7,
            d: (0..77).map(|_| rng.random_range(0.0..10.0)).collect(),
        };
        let m = median5(&r);
        for y in 0..7isize {
            for x in 0..11isize {
                let mut win: Vec<f32> = (-2..=2)
                    .flat_map(|dy| (-2..=2).map(move |dx| (dy, dx)))
                    .map(|(dy, dx)| r.d[((y + dy).clamp(0, 6) * 11 + (x + dx).clamp(0, 10)) as usize])
                    .collect();
                win.sort_by(f32::total_cmp);
                assert_eq!(m.d[(y * 11 + x) as usize], win[12]);
            }
        }
        assert_eq!(reflect101(-1, 5), 1);
        assert_eq!(reflect101(-2, 5), 2);
        assert_eq!(reflect101(5, 5), 3);
        assert_eq!(reflect101(6, 5), 2);
        assert_eq!(reflect101(3, 1), 0);
    }

    #[test]
    fn bilateral_keeps_a_constant_image_and_smooths_within_sigma() {
        let mut p = plane(8, 8, &[]);
        p.d.iter_mut().for_each(|q| q.v = 4.0);
        assert_eq!(bilateral(&p, 1.5, 2.0).d, p.d);
        // A step of 10 across σ 1.5 is kept; a step of 0.2 is smoothed.
        let mut s = Plane::<f32> { w: 8, h: 8, d: vec![0.0; 64] };
        for (i, v) in s.d.iter_mut().enumerate() {
            *v = if i % 8 < 4 { 10.0 } else { 20.0 };
        }
        let b = bilateral(&s, 1.5, 2.0);
        assert!((b.d[3 * 8 + 3] - 10.0).abs() < 1e-3);
        for (i, v) in s.d.iter_mut().enumerate() {
            *v = if i % 8 < 4 { 10.0 } else { 10.2 };
        }
        let b = bilateral(&s, 1.5, 2.0);
        assert!(b.d[3 * 8 + 3] > 10.02 && b.d[3 * 8 + 3] < 10.18);
    }

    /// The run's plain pixels and the inspector's tracked ones give the same values, every
    /// variant.
    #[test]
    fn tracked_and_plain_fills_agree() {
        let (w, h) = (40, 30);
        let pts: Vec<(u32, u32, f32)> = (0..w as u32 * h as u32)
            .filter(|i| i % 7 == 0)
            .map(|i| (i % w as u32, i / w as u32, 3.0 + (i % 37) as f32))
            .collect();
        let s = signal(w, h, &pts);
        for fill in [Fill::Fast, Fill::Multiscale] {
            for blur in [Blur::Bilateral, Blur::Gaussian] {
                for extrapolate in [false, true] {
                    let e = expander(
                        IpBasicParams { fill, blur, extrapolate, ..Default::default() },
                        Domain::depth(),
                    );
                    let a = e.fill::<f32>(&s).unwrap().0;
                    let b = e.fill::<Tracked>(&s).unwrap().0;
                    assert_eq!(
                        a.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                        b.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                        "{fill:?} {blur:?} {extrapolate}"
                    );
                }
            }
        }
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
                let e = expander(p, Domain::depth()).expand(&RgbImage::new(w as u32, h as u32), &s).unwrap();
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
        let e = with.expand(&RgbImage::new(w as u32, h as u32), &s).unwrap();
        assert!((e.value.get(2, 5) - 40.0).abs() < 1e-2);
        let raw = expander(IpBasicParams::default(), Domain::disparity(None));
        let e = raw.expand(&RgbImage::new(w as u32, h as u32), &s).unwrap();
        assert!((e.value.get(2, 5) - 40.0).abs() < 1e-3);
        let multi = IpBasicParams {
            fill: Fill::Multiscale,
            ..Default::default()
        };
        let err = expander(multi, Domain::disparity(None))
            .expand(&RgbImage::new(w as u32, h as u32), &s)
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
