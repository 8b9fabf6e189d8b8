//! Cost-volume guidance: GSM (Poggi et al. 2019, paper Eq. 6) and its S³ form (Eq. 7).
//!
//! GSM multiplies matching *similarities* by a factor f(p, d): 1 at unguided pixels and
//! `h·exp(−(d − G)² / 2w²)` at guided ones. S³ uses `f = C·h·exp(−(d − G_exp)² / 2w²) + s`.
//! Our volume holds *costs* c ∈ [0, 255] (lower is better), so the factor is applied through the
//! similarity `σ = 255 − c`:
//!
//! `c' = 255 − f·σ + O_p = c − (f − 1)·σ + O_p`
//!
//! which is invertible (σ = 255 − c) and leaves c unchanged where f = 1. `O = 255·(max f − 1)`,
//! the largest factor of the whole volume, keeps c' ≥ 0 for the `u16` volume; it is one constant
//! for every cell (and 0 when nothing is guided, so C ≡ 0 gives the unguided volume exactly). A
//! constant added to every cost changes no disparity: SGM's recurrence subtracts min_k L(p − r, k),
//! and both views' winner-takes-all compare costs that carry the same offset. (A per-pixel
//! offset would also leave the left view alone, but it biases the right view's WTA, which compares
//! different left pixels, and so the consistency check.) Guidance is applied before aggregation,
//! so SGM propagates it.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::{Guidance, GuidanceId, GuidanceInfo, Guided, Input, Requires};
use crate::expand::{self, Expansion, ExpansionId};
use crate::registry::Params;
use crate::scene::geometry::{disparity_to_repr, repr_to_disparity};
use crate::scene::Scene;
use crate::stereo::cost::MAX_COST;
use crate::stereo::rows::{materialise, RightView};
use crate::stereo::{self, CostRows, RawCost, StereoParams, StereoResult, Volume};
use crate::{Error, Map, Result};

pub const ID: GuidanceId = GuidanceId::declare("gsm");

/// The shift s of Eq. 7.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Shift {
    /// s = 1 − C: unguided pixels keep their costs, and the raw signal gives GSM exactly.
    OneMinusC,
    /// A constant s.
    Constant(f32),
}

/// `--gsm-s`: a number in [0, 1], or `1-c`.
pub fn parse_shift(s: &str) -> std::result::Result<Shift, String> {
    if s.eq_ignore_ascii_case("1-c") {
        return Ok(Shift::OneMinusC);
    }
    s.parse::<f32>()
        .map(Shift::Constant)
        .map_err(|_| format!("'{s}': expected a number or 1-c"))
}

/// GSM / S³ modulation parameters (defaults from the official GSM code: h = 10, w = 1).
#[derive(clap::Args, Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GsmParams {
    /// GSM / S³ Gaussian height h.
    #[arg(id = "gsm_h", long = "gsm-h", default_value_t = 10.0)]
    pub height: f32,
    /// GSM / S³ Gaussian width w (px of disparity).
    #[arg(id = "gsm_w", long = "gsm-w", default_value_t = 1.0)]
    pub width: f32,
    /// S³ shift s: a number in [0, 1], or `1-c` (s = 1 − C; equals GSM for the raw signal).
    #[arg(id = "gsm_s", long = "gsm-s", default_value = "1-c", value_parser = parse_shift)]
    pub shift: Shift,
    /// GSM / S³: guided pixels with C ≥ this (and > 0) that agree with their hint (within
    /// 1 px) skip the consistency check and speckle removal. 0 (the default, chosen on
    /// held-out synthetic scenes): every guided pixel; 1: only the sparse points.
    #[serde(default = "default_trust")]
    #[arg(id = "gsm_trust", long = "gsm-trust", default_value_t = 0.0)]
    pub trust: f32,
}

fn default_trust() -> f32 {
    0.0
}

impl Default for GsmParams {
    fn default() -> Self {
        GsmParams {
            height: 10.0,
            width: 1.0,
            shift: Shift::OneMinusC,
            trust: default_trust(),
        }
    }
}

impl Params for GsmParams {
    fn validate(&self) -> Result<()> {
        if !(self.height > 0.0 && self.height <= 19.0) {
            return Err(Error::param(
                "gsm_h",
                "must be in (0, 19] (the u16 volume bounds it)",
            ));
        }
        if !(self.width > 0.0 && self.width.is_finite()) {
            return Err(Error::param("gsm_w", "must be a positive number"));
        }
        if !(0.0..=1.0).contains(&self.trust) {
            return Err(Error::param("gsm_trust", "must be in [0, 1]"));
        }
        if let Shift::Constant(s) = self.shift {
            if !(0.0..=1.0).contains(&s) {
                return Err(Error::param("gsm_s", "a constant shift must be in [0, 1]"));
            }
        }
        Ok(())
    }
}

/// Below this exponent `f32::exp` gives exactly 0 (e^−104 is under half the smallest
/// subnormal, 2^−150; `tests::exp_is_zero_below_the_cutoff`).
const EXP_ZERO_BELOW: f32 = -104.0;

impl GsmParams {
    #[inline]
    fn gauss(&self, d: f32, hint: f32) -> f32 {
        let t = d - hint;
        self.height * (-(t * t) / (2.0 * self.width * self.width)).exp()
    }

    /// `f[d] = map(h·G(d − hint))` for every disparity d. Only the disparities within the
    /// Gaussian's reach are computed: beyond it the exponent is below [`EXP_ZERO_BELOW`], so
    /// G is exactly 0 there and `map(0)` is the value the full loop would give (at 240
    /// disparities most of them; the exponentials, many in libm's slow underflow path, took
    /// over a third of a streamed GSM run).
    #[inline]
    fn gauss_curve(&self, hint: f32, f: &mut [f32], map: impl Fn(f32) -> f32) {
        // |t| beyond this gives −t²/2w² < −104 whatever the rounding (2 px of margin).
        let reach = (-2.0 * EXP_ZERO_BELOW as f64).sqrt() * self.width as f64 + 2.0;
        let n = f.len();
        let (h, lo, hi) = (hint as f64, 0.0, n as f64);
        let from = (h - reach).floor().clamp(lo, hi) as usize;
        let to = ((h + reach).ceil() + 1.0).clamp(lo, hi) as usize;
        let zero = map(0.0);
        let (from, to) = (from.min(n), to.clamp(from.min(n), n));
        f[..from].fill(zero);
        f[to..].fill(zero);
        for (d, v) in f.iter_mut().enumerate().take(to).skip(from) {
            *v = map(self.gauss(d as f32, hint));
        }
    }
}

/// `x.round()` (half away from zero) for |x| < 2³¹ without libm's `roundf`, which `f32::round`
/// calls on the baseline target (9 % of a streamed GSM run): the truncation through `i32` is
/// exact there, and so are `x − t` and `t ± 1`. NaN gives 0 and ±∞ saturate, which map to the
/// same `u16` as `f32::round` does (`tests::rounding_equals_f32_round`).
#[inline(always)]
fn round_half_away(x: f32) -> f32 {
    let t = x as i32 as f32;
    let r = x - t;
    if r >= 0.5 {
        t + 1.0
    } else if r <= -0.5 {
        t - 1.0
    } else {
        t
    }
}

/// A raw cost volume under a per-pixel factor curve `f(p, ·)` (`factor` fills it and returns
/// false where f ≡ 1), row by row. Making it takes one pass over the factors: the largest
/// factor of the volume fixes the offset O; each row is then mapped as it is asked for.
pub struct GuidedCost<R, F> {
    raw: R,
    factor: F,
    offset: f32,
}

impl<R, F> GuidedCost<R, F>
where
    R: CostRows<T = u8>,
    F: Fn(usize, &mut [f32]) -> bool + Sync,
{
    pub fn new(raw: R, factor: F) -> Self {
        let (w, h, n) = raw.dims();
        let fmax = (0..w * h)
            .into_par_iter()
            .fold(
                || (vec![1.0f32; n], 1.0f32),
                |(mut f, m), i| {
                    let m = if factor(i, &mut f) {
                        f.iter().copied().fold(m, f32::max)
                    } else {
                        m
                    };
                    (f, m)
                },
            )
            .map(|(_, m)| m)
            .reduce(|| 1.0, f32::max);
        let offset = (MAX_COST as f32 * (fmax - 1.0)).round();
        GuidedCost {
            raw,
            factor,
            offset,
        }
    }
}

impl<R, F> CostRows for GuidedCost<R, F>
where
    R: CostRows<T = u8>,
    F: Fn(usize, &mut [f32]) -> bool + Sync,
{
    type T = u16;
    fn dims(&self) -> (usize, usize, usize) {
        self.raw.dims()
    }
    fn offset(&self) -> u32 {
        self.offset.round() as u32
    }
    fn fill_row(&self, y: usize, orow: &mut [u16]) {
        let (w, _, n) = self.raw.dims();
        let offset = self.offset;
        let mut rrow = vec![0u8; w * n];
        self.raw.fill_row(y, &mut rrow);
        let mut f = vec![1.0f32; n];
        for x in 0..w {
            let (o, r) = (&mut orow[x * n..(x + 1) * n], &rrow[x * n..(x + 1) * n]);
            if !(self.factor)(y * w + x, &mut f) {
                for (o, &r) in o.iter_mut().zip(r) {
                    *o = round_half_away(r as f32 + offset) as u16;
                }
                continue;
            }
            for ((o, &r), &f) in o.iter_mut().zip(r).zip(&f) {
                let c = r as f32;
                let sim = MAX_COST as f32 - c;
                *o = round_half_away(c - (f - 1.0) * sim + offset).max(0.0) as u16;
            }
        }
    }
}

fn check(raw: &impl CostRows, m: &Map, what: &str) -> Result<()> {
    let (w, h, _) = raw.dims();
    if (m.width, m.height) != (w, h) {
        return Err(Error::input(what, "size does not match the cost volume"));
    }
    Ok(())
}

/// GSM's factor (Eq. 6) for a sparse disparity signal: `f = (1 − V) + V·h·G(d − hint)`.
fn gsm_factor(hints: Map, params: GsmParams) -> impl Fn(usize, &mut [f32]) -> bool + Sync {
    move |i, f| {
        let g = hints.data[i];
        if g.is_nan() {
            return false;
        }
        params.gauss_curve(g, f, |v| v);
        true
    }
}

/// The S³ factor (Eq. 7): `f = C·h·G(d − G_exp) + s`.
fn s3_factor(
    g_exp: Map,
    confidence: Map,
    params: GsmParams,
) -> impl Fn(usize, &mut [f32]) -> bool + Sync {
    move |i, f| {
        let (g, c) = (g_exp.data[i], confidence.data[i].clamp(0.0, 1.0));
        let s = match params.shift {
            Shift::OneMinusC => 1.0 - c,
            Shift::Constant(s) => s,
        };
        if (c <= 0.0 || g.is_nan()) && s == 1.0 {
            return false;
        }
        if c > 0.0 && !g.is_nan() {
            params.gauss_curve(g, f, |v| c * v + s);
        } else {
            f.fill(s);
        }
        true
    }
}

/// GSM (Eq. 6) with a sparse disparity signal, as a volume.
pub fn gsm(raw: &Volume<u8>, hints: &Map, params: &GsmParams) -> Result<Volume<u16>> {
    params.validate()?;
    check(raw, hints, "GSM hints")?;
    Ok(materialise(&GuidedCost::new(
        raw,
        gsm_factor(hints.clone(), params.clone()),
    )))
}

/// The S³ form (Eq. 7), as a volume.
pub fn s3(
    raw: &Volume<u8>,
    g_exp: &Map,
    confidence: &Map,
    params: &GsmParams,
) -> Result<Volume<u16>> {
    params.validate()?;
    check(raw, g_exp, "S³ guidance")?;
    check(raw, confidence, "S³ confidence")?;
    Ok(materialise(&GuidedCost::new(
        raw,
        s3_factor(g_exp.clone(), confidence.clone(), params.clone()),
    )))
}

/// The right-reference view of a left-reference raw volume: `R(x_r, d) = L(x_r + d, d)`
/// (MAX_COST where x_r + d leaves the image). Guiding both views keeps the left–right
/// consistency check meaningful: guidance lowers the costs of guided pixels only, so a right
/// view taken from the guided *left* volume (which compares different left pixels) would be
/// drawn to the guided pixels and reject their unguided neighbours.
pub fn right_view(raw: &Volume<u8>) -> Volume<u8> {
    materialise(&RightView(raw))
}

/// Guidance moved into the right image: a left pixel x with value g (disparity) and confidence
/// C guides right pixel round(x − g) with the same g and C (the most confident wins).
pub fn warp_to_right(hints: &Map, confidence: &Map) -> (Map, Map) {
    let (w, h) = (hints.width, hints.height);
    let mut g = Map::invalid(w, h);
    let mut c = Map::filled(w, h, 0.0);
    for y in 0..h {
        for x in 0..w {
            let (v, conf) = (hints.get(x, y), confidence.get(x, y));
            if v.is_nan() || conf <= 0.0 {
                continue;
            }
            let xr = (x as f32 - v).round();
            if xr < 0.0 || xr >= w as f32 {
                continue;
            }
            let xr = xr as usize;
            if conf > c.get(xr, y) {
                c.set(xr, y, conf);
                g.set(xr, y, v);
            }
        }
    }
    (g, c)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_is_zero_below_the_cutoff() {
        let mut x = EXP_ZERO_BELOW;
        while x > -400.0 {
            assert_eq!(x.exp().to_bits(), 0, "{x}");
            x = f32::from_bits(x.to_bits() + 997);
        }
        assert_eq!(f32::NEG_INFINITY.exp(), 0.0);
    }

    #[test]
    fn rounding_equals_f32_round() {
        let as_u16 = |v: f32| v.max(0.0) as u16;
        let mut values: Vec<f32> = vec![
            0.5,
            -0.5,
            1.5,
            2.5,
            0.499_999_97,
            -0.499_999_97,
            8_388_607.5,
            16_777_216.0,
            1e9,
            -1e9,
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            0.0,
            -0.0,
        ];
        // Every bit pattern step through ±70 000 (the guided costs' range and beyond).
        let mut bits = 0u32;
        while bits < 0x4790_0000 {
            let v = f32::from_bits(bits);
            values.extend([v, -v]);
            bits += 4093;
        }
        for v in values {
            let (a, b) = (round_half_away(v), v.round());
            assert!(
                a.to_bits() == b.to_bits()
                    || (v.is_nan() && a == 0.0)
                    || (a == 0.0 && b == 0.0)
                    || v.is_infinite(),
                "{v}: {a} against {b}"
            );
            assert_eq!(as_u16(a), as_u16(b), "{v}");
            assert_eq!(a as u16, b as u16, "{v}");
        }
    }

    /// The curve computed within the Gaussian's reach only equals the curve over every
    /// disparity, bit for bit.
    #[test]
    fn the_gaussian_curve_equals_the_full_loop() {
        for width in [0.05f32, 0.3, 1.0, 2.5, 40.0] {
            let p = GsmParams {
                width,
                ..Default::default()
            };
            for n in [1usize, 7, 64, 240] {
                let mut f = vec![0.0f32; n];
                for hint in [
                    -1e30f32,
                    -30.0,
                    -0.2,
                    0.0,
                    3.3,
                    17.75,
                    63.5,
                    200.01,
                    239.9,
                    1e30,
                    f32::INFINITY,
                ] {
                    for (c, s) in [(1.0f32, 0.0f32), (0.37, 0.63), (0.9, 0.25)] {
                        let map = |v: f32| c * v + s;
                        p.gauss_curve(hint, &mut f, map);
                        for (d, &v) in f.iter().enumerate() {
                            let want = map(p.gauss(d as f32, hint));
                            assert_eq!(
                                v.to_bits(),
                                want.to_bits(),
                                "w {width} n {n} hint {hint} d {d}"
                            );
                        }
                    }
                }
            }
        }
    }

    fn raw() -> Volume<u8> {
        let (w, h, n) = (7, 5, 12);
        Volume {
            width: w,
            height: h,
            ndisp: n,
            offset: 0,
            data: (0..w * h * n)
                .map(|i| ((i * 131 + 7) % 256) as u8)
                .collect(),
        }
    }

    /// The paper: GSM is a special case of the S³ form — with the raw signal (C = 1 at points,
    /// 0 elsewhere) and s = 1 − C both give the same volume, and C ≡ 0 gives the unguided one.
    #[test]
    fn gsm_is_a_special_case_of_s3() {
        let v = raw();
        let mut hints = Map::invalid(7, 5);
        hints.set(2, 1, 4.0);
        hints.set(5, 3, 9.5);
        let conf = hints.map_valid(|_| 1.0);
        let conf = Map::from_values(
            7,
            5,
            conf.data
                .iter()
                .map(|c| if c.is_nan() { 0.0 } else { *c })
                .collect(),
        );
        let p = GsmParams::default();
        assert_eq!(
            gsm(&v, &hints, &p).unwrap(),
            s3(&v, &hints, &conf, &p).unwrap()
        );
        let none = s3(&v, &hints, &Map::filled(7, 5, 0.0), &p).unwrap();
        assert!(none.data.iter().zip(&v.data).all(|(&a, &b)| a == b as u16));
    }

    #[test]
    fn right_view_reindexes_and_warps() {
        let v = raw();
        let r = right_view(&v);
        assert_eq!(r.at(2, 1)[3], v.at(5, 1)[3]);
        assert_eq!(r.at(5, 1)[3], MAX_COST);
        let mut hints = Map::invalid(7, 5);
        hints.set(5, 2, 2.2);
        let (g, c) = warp_to_right(&hints, &hints.map_valid(|_| 0.5));
        assert_eq!((g.get(3, 2), c.get(3, 2)), (2.2, 0.5));
        assert_eq!(g.count_valid(), 1);
    }

    /// At a guided pixel the cost minimum moves to the hint.
    #[test]
    fn hint_becomes_the_minimum() {
        let v = raw();
        let mut hints = Map::invalid(7, 5);
        hints.set(3, 2, 6.0);
        let g = gsm(&v, &hints, &GsmParams::default()).unwrap();
        let c = g.at(3, 2);
        let best = (0..12).min_by_key(|&d| c[d]).unwrap() as i32;
        // w = 1: a neighbour with a much lower raw cost may still win by one step.
        assert!((best - 6).abs() <= 1, "{c:?}");
        // Unguided pixels keep their costs, lifted by the volume's one offset.
        assert!(g.offset > 0);
        assert!(g
            .at(0, 0)
            .iter()
            .zip(v.at(0, 0))
            .all(|(&a, &b)| a as u32 == b as u32 + g.offset));
        let flat = Volume {
            width: 7,
            height: 5,
            ndisp: 12,
            offset: 0,
            data: vec![128u8; 7 * 5 * 12],
        };
        let g = gsm(&flat, &hints, &GsmParams::default()).unwrap();
        assert_eq!((0..12).min_by_key(|&d| g.at(3, 2)[d]), Some(6));
    }
}

/// `gsm`'s declaration: cost-volume guidance before aggregation, GSM (Eq. 6) for the raw signal,
/// the S³ form (Eq. 7) for an expansion.
pub struct GsmGuidance;
pub static GUIDANCE: GsmGuidance = GsmGuidance;

/// What a GSM run reports.
#[derive(Serialize)]
struct GsmStats {
    /// Fraction of pixels the matcher kept after the consistency check (the evaluated map is
    /// hole-filled).
    stereo_raw_density: f64,
}

impl Guidance for GsmGuidance {
    type Params = GsmParams;
    fn info(&self) -> GuidanceInfo {
        GuidanceInfo {
            id: ID,
            label: "GSM",
            help: "Cost-volume guidance before aggregation: GSM (Eq. 6) for the raw signal, the \
                   S³ form (Eq. 7) for an expansion; needs a stereo pair",
            requires: Requires {
                stereo: true,
                ..Requires::default()
            },
            corrects_base: true,
        }
    }
    #[cfg(feature = "gui")]
    fn controls(&self, ui: &mut eframe::egui::Ui, p: &mut GsmParams) {
        use eframe::egui::{DragValue, Slider};
        ui.add(Slider::new(&mut p.height, 0.5..=40.0).text("GSM h (peak)"));
        ui.add(Slider::new(&mut p.width, 0.25..=8.0).text("GSM w (px)"));
        ui.add(
            DragValue::new(&mut p.trust)
                .range(0.0..=1.0)
                .speed(0.01)
                .prefix("GSM trust C ≥ "),
        )
        .on_hover_text(
            "Guided pixels with C > 0 and C ≥ this whose guided disparity is within 1 px of \
             their hint skip the left–right check (0: every guided pixel; 1: only the sparse \
             points)",
        );
    }
    fn apply(&self, input: &Input, p: &GsmParams) -> Result<Guided> {
        let st = input
            .stereo
            .ok_or_else(|| Error::input("guidance gsm", "no stereo pair"))?;
        let res = st.match_guided(input.scene, input.expansion, input.expanded, p)?;
        let out = disparity_to_repr(
            &res.disparity,
            input.scene.representation,
            input.scene.calib.as_ref(),
        )
        .ok_or_else(|| Error::input("guidance gsm", "depth output needs a stereo calibration"))?;
        Ok(Guided::with_stats(
            out,
            &GsmStats {
                stereo_raw_density: res.raw_density,
            },
        ))
    }
}

/// The stereo pair's matcher state, kept so that guided runs reuse the raw cost (the whole
/// volume, or under a streamed [`stereo::Plan`] the census descriptors).
pub struct StereoState {
    pub raw: RawCost,
    pub gray: Vec<u8>,
    pub gray_right: Vec<u8>,
    pub params: StereoParams,
}

/// A guided cost volume, row by row.
pub type GuidedRows<'a> = Box<dyn CostRows<T = u16> + Send + 'a>;

impl StereoState {
    /// The guided cost volume of an expansion, row by row: GSM (Eq. 6) for the raw signal, the
    /// S³ form (Eq. 7) for every other expansion. `right`: the right-reference view, guided by
    /// the expansion warped into the right image.
    pub fn guided_rows(
        &self,
        scene: &Scene,
        kind: ExpansionId,
        expansion: &Expansion,
        right: bool,
        p: &GsmParams,
    ) -> Result<GuidedRows<'_>> {
        p.validate()?;
        let (repr, calib) = (scene.representation, scene.calib.as_ref());
        let hints = repr_to_disparity(&expansion.value, repr, calib)
            .ok_or_else(|| Error::input("guidance gsm", "depth hints need a stereo calibration"))?;
        check(&self.raw, &hints, "S³ guidance")?;
        check(&self.raw, &expansion.confidence, "S³ confidence")?;
        let (hints, conf) = if right {
            warp_to_right(&hints, &expansion.confidence)
        } else {
            (hints, expansion.confidence.clone())
        };
        let p = p.clone();
        let gsm = kind == expand::none::ID;
        Ok(match (right, gsm) {
            (false, true) => Box::new(GuidedCost::new(&self.raw, gsm_factor(hints, p))),
            (false, false) => Box::new(GuidedCost::new(&self.raw, s3_factor(hints, conf, p))),
            (true, true) => Box::new(GuidedCost::new(RightView(&self.raw), gsm_factor(hints, p))),
            (true, false) => Box::new(GuidedCost::new(
                RightView(&self.raw),
                s3_factor(hints, conf, p),
            )),
        })
    }

    /// The guided cost volume, whole (see [`StereoState::guided_rows`]).
    pub fn guided_volume(
        &self,
        scene: &Scene,
        kind: ExpansionId,
        expansion: &Expansion,
        right: bool,
        p: &GsmParams,
    ) -> Result<Volume<u16>> {
        Ok(materialise(
            &*self.guided_rows(scene, kind, expansion, right, p)?,
        ))
    }

    /// Aggregates a volume and takes its winner-takes-all disparity (the left-style view of
    /// whatever image the volume is referenced to), under the raw cost's plan.
    fn wta_of(&self, vol: GuidedRows<'_>, gray: &[u8], right_reference: bool) -> Map {
        let plan = self.raw.plan();
        stereo::aggregate_wta_planned(&*vol, gray, &self.params, 0, right_reference, plan).0
    }

    /// The matcher under cost-volume guidance: both views guided, then the usual consistency
    /// check, speckle removal and fill.
    pub fn match_guided(
        &self,
        scene: &Scene,
        kind: ExpansionId,
        expansion: &Expansion,
        p: &GsmParams,
    ) -> Result<StereoResult> {
        // The uniqueness ratio compares the costs of one pixel, which guidance rescales by f(p, d):
        // under guidance it would reject pixels for how strongly they are guided, so it is off.
        let params = StereoParams {
            uniqueness: 0,
            ..self.params.clone()
        };
        let left = self.wta_of(
            self.guided_rows(scene, kind, expansion, false, p)?,
            &self.gray,
            false,
        );
        let right = if self.params.lr_check {
            // Integer right-view disparities, as the unguided matcher's.
            self.wta_of(
                self.guided_rows(scene, kind, expansion, true, p)?,
                &self.gray_right,
                true,
            )
            .map_valid(f32::round)
        } else {
            Map::invalid(left.width, left.height)
        };
        // Guided pixels (C > 0, and C ≥ `trust`) where the guided matcher agrees with the hint
        // (within 1 px) keep their disparity through the consistency check and speckle removal:
        // the agreement of two sources stands in for the check. With `trust` = 1 only the sparse
        // points themselves (C = 1) are kept, which leaves every expanded pixel to the check and
        // to the fill (docs/BENCHMARKS.md, "GSM: which guided pixels pass the consistency check").
        let hints = repr_to_disparity(&expansion.value, scene.representation, scene.calib.as_ref())
            .unwrap_or_else(|| Map::invalid(left.width, left.height));
        let trusted: Vec<bool> = (0..left.len())
            .map(|i| {
                let c = expansion.confidence.data[i];
                c > 0.0 && c >= p.trust && (left.data[i] - hints.data[i]).abs() <= 1.0
            })
            .collect();
        Ok(stereo::finish(left, &right, &params, Some(&trusted)))
    }
}
