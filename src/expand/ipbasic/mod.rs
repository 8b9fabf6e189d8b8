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
use self::blur::{bilateral, gaussian5, median5};
use self::morph::{close5, dilate, take_where};

mod blur;
mod morph;
mod plane;

use self::plane::{EMPTY, NONE, Plane, Px, Tracked};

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
    use super::blur::reflect101;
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
            for &(a, b) in &plane::MEDIAN25 {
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
