//! One step's losses: a batch of expanded points, Eq. 1 / Eq. 2 merged as at inference, the
//! paper's L_sup + L_S3 (Eq. 3–5), the correctness and GSM terms, and C's temperature.

use candle_core::{DType, Device, Tensor};

use super::batch::Batch;
use super::config::TrainConfig;
use super::net::Model;
use super::samples::Window;
use crate::guide::gsm::GsmParams;
use crate::learn::sample::{tolerance, CostCurves, Sample};
use crate::model::InputSpec;
use crate::scene::Representation;
use crate::signal::SparseSignal;
use crate::stereo::cost::MAX_COST;
use crate::Map;

/// The loss of one step, and its parts for the log.
pub(crate) struct Losses {
    pub(crate) total: Tensor,
    /// L_sup (τ units), on steps whose scene has a D.
    pub(crate) sup: Option<f32>,
    /// The matcher's error on the same pixels.
    pub(crate) base_err: Option<f32>,
    /// Mean |G_exp − D*| (τ units) over the loss pixels.
    pub(crate) g_err: f32,
    /// The correctness term's BCE, when it is on.
    pub(crate) bce: Option<f32>,
    /// Mean C (Eq. 2) over the same pixels: near 0 means the net stopped trusting any patch.
    pub(crate) mean_c: f32,
    /// The GSM term's numbers, when it is on.
    pub(crate) gsm: Option<GsmLog>,
}

/// The GSM term of one step, for the log.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct GsmLog {
    /// Mean negative log-likelihood of D* (nats).
    pub(crate) nll: f32,
    /// Mean |soft-argmin − D*| of the modulated curves, and of the unmodulated ones (px).
    pub(crate) err: f32,
    pub(crate) err_unguided: f32,
}

/// The temperature grid [`fit_temperature`] searches (cost units).
pub(super) const TEMPERATURES: [f32; 7] = [1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0];

/// The temperature T of the GSM term's softmax over −cost/T: the one under which the matcher's
/// own per-path SGM costs give D* the highest mean log-likelihood on (at most 16 of) the
/// training scenes, over [`TEMPERATURES`]. The term then reads the aggregated costs as beliefs
/// as sharp as the matcher's errors warrant.
pub(crate) fn fit_temperature(samples: &[Sample]) -> candle_core::Result<f32> {
    let dev = Device::Cpu;
    let scenes: Vec<(&CostCurves, Vec<u32>, Vec<f32>)> = samples
        .iter()
        .take(16)
        .filter_map(|s| {
            let v = s.volumes.as_ref()?;
            let (pixels, dstar): (Vec<u32>, Vec<f32>) =
                s.gt.data
                    .iter()
                    .enumerate()
                    .filter(|(_, d)| d.is_finite())
                    .map(|(p, &d)| (p as u32, d))
                    .unzip();
            Some((v, pixels, dstar))
        })
        .filter(|(_, pixels, _)| !pixels.is_empty())
        .collect();
    let mut best = (f64::NEG_INFINITY, TEMPERATURES[0]);
    for &t in &TEMPERATURES {
        let (mut ll, mut n) = (0f64, 0usize);
        for (v, pixels, dstar) in &scenes {
            // C = 0: the term's own NLL on the unmodulated curves (G_exp then has no effect).
            let zeros = Tensor::zeros(pixels.len(), DType::F32, &dev)?;
            let (_, log) = gsm_terms(v, &zeros, &zeros, pixels, dstar, t, &GsmParams::default())?;
            ll -= log.nll as f64 * pixels.len() as f64;
            n += pixels.len();
        }
        let mean = ll / n.max(1) as f64;
        if mean > best.0 {
            best = (mean, t);
        }
    }
    Ok(best.1)
}

/// A disparity as its lower bin and the weight of the next (clamped to the volume).
fn bin(d: f32, ndisp: usize) -> (usize, f32) {
    let d = d.clamp(0.0, (ndisp - 1) as f32);
    let k = (d.floor() as usize).min(ndisp - 1);
    (k, d - k as f32)
}

/// The GSM term (recipe 4). GSM guides the matcher by modulating its cost volume (Eq. 7:
/// factor f = C·h·exp(−(d − G_exp)²/2w²) + 1 − C on the similarity 255 − c, as
/// [`crate::guide::gsm::s3`] does), so what C must mean there is "G_exp is within w of D*",
/// which the output loss (Eq. 3, a linear blend) does not teach. The matcher itself is not
/// differentiable (winner-takes-all, consistency check), so the term uses a per-pixel
/// stand-in: at each loss pixel the SGM total per path, with this pixel's own raw cost
/// modulated as Eq. 7 modulates it, read as a belief over disparities by a softmax over
/// −cost/T; the loss is the negative log-likelihood of D* (linear between the two bins
/// around it). The log-likelihood keeps its gradient where a confident wrong hint already
/// dominates the curve, where a soft-argmin error would saturate. Neighbours' modulation,
/// which SGM propagates, is left out.
#[allow(clippy::too_many_arguments)]
pub(super) fn gsm_terms(
    v: &CostCurves,
    g: &Tensor,
    c: &Tensor,
    pixels: &[u32],
    dstar: &[f32],
    temp: f32,
    params: &GsmParams,
) -> candle_core::Result<(Tensor, GsmLog)> {
    let dev = Device::Cpu;
    let (n, nd) = (pixels.len(), v.ndisp);
    let mut agg = Vec::with_capacity(n * nd);
    let mut sim = Vec::with_capacity(n * nd);
    let mut label = vec![0f32; n * nd];
    for (i, &p) in pixels.iter().enumerate() {
        let p = p as usize;
        let cost = &v.aggregated[p * nd..(p + 1) * nd];
        agg.extend(cost.iter().map(|&a| a as f32 / v.paths as f32));
        let raw = &v.raw[p * nd..(p + 1) * nd];
        sim.extend(raw.iter().map(|&r| (MAX_COST - r) as f32));
        let (k, f) = bin(dstar[i], nd);
        label[i * nd + k] += 1.0 - f;
        label[i * nd + (k + 1).min(nd - 1)] += f;
    }
    let agg = Tensor::from_vec(agg, (n, nd), &dev)?;
    let sim = Tensor::from_vec(sim, (n, nd), &dev)?;
    let label = Tensor::from_vec(label, (n, nd), &dev)?;
    let grid = Tensor::arange(0f32, nd as f32, &dev)?.reshape((1, nd))?;
    let diff = grid.broadcast_sub(&g.reshape((n, 1))?)?;
    let peak = (diff.sqr()? * (-1.0 / (2.0 * params.width as f64 * params.width as f64)))?.exp()?
        * params.height as f64;
    // f − 1 = C·(h·G − 1).
    let f_minus_1 = (peak? - 1.0)?.broadcast_mul(&c.reshape((n, 1))?)?;
    let guided = (&agg - (f_minus_1 * &sim)?)?;
    let logp = candle_nn::ops::log_softmax(&(guided * (-1.0 / temp as f64))?, 1)?;
    let nll = (&label * &logp)?.sum(1)?.mean_all()?.neg()?;
    // For the log: the soft-argmin's error with and without the modulation.
    let ds = Tensor::from_vec(dstar.to_vec(), n, &dev)?;
    let err_of = |logp: &Tensor| -> candle_core::Result<f32> {
        let est = logp.exp()?.broadcast_mul(&grid)?.sum(1)?;
        (est - &ds)?.abs()?.mean_all()?.to_scalar::<f32>()
    };
    let logp0 = candle_nn::ops::log_softmax(&(agg * (-1.0 / temp as f64))?, 1)?;
    let log = GsmLog {
        nll: nll.to_scalar::<f32>()?,
        err: err_of(&logp.detach())?,
        err_unguided: err_of(&logp0)?,
    };
    Ok((nll, log))
}

/// The loss of one step. Pixels: covered by a patch, not a source, with a finite D* in `gt`
/// (this step's targets) and inside `region`. Errors are in units of τ ([`tolerance`]).
/// - L_sup = |D_out − D*| with D_out from Eq. 3, on the pixels where the scene has a D;
/// - λ1·C_detached·|D* − G_exp| + λ2·C (Eq. 4–5) on all of them;
/// - with `--bce` μ: μ·BCE(C_k(p), [|d_k − D*(p)| ≤ τ]) over every patch pixel p of every
///   expanded point k: each patch's own confidence learns where its value holds, so a patch
///   that crosses a depth edge is taught to stop there (the edge bleeding of Eq. 1);
/// - with `--gsm-loss` μ: the GSM term on scenes that kept their cost volumes.
#[allow(clippy::too_many_arguments)]
pub(crate) fn losses(
    net: &Model,
    spec: &InputSpec,
    patch: usize,
    cfg: &TrainConfig,
    s: &Sample,
    gt: &Map,
    signal: &SparseSignal,
    batch: &Batch,
    region: Option<Window>,
    gsm_temp: f32,
) -> candle_core::Result<Option<Losses>> {
    let dev = Device::Cpu;
    let (w, h) = (signal.width, signal.height);
    let hw = w * h;
    let conf = net.confidences(spec, patch, &s.left, signal, batch, region)?;
    let conf_v = conf.to_vec1::<f32>()?;
    // Eq. 2 needs the arg-max per pixel: found on the values, then gathered with gradient.
    let mut best = vec![(f32::NEG_INFINITY, u32::MAX); hw];
    for (f, (&p, &c)) in batch.pix.iter().zip(&conf_v).enumerate() {
        let p = p as usize;
        if p < hw && c > best[p].0 {
            best[p] = (c, f as u32);
        }
    }
    let source = signal.mask();
    let inside = |p: usize| region.is_none_or(|r| r.contains(p % w, p / w));
    let (mut tp, mut ta, mut dstar, mut inv_tau) = (vec![], vec![], vec![], vec![]);
    // The pixels (indices into tp) with a D, and D there.
    let (mut with_d, mut d) = (vec![], vec![]);
    for p in 0..hw {
        let t = gt.data[p];
        if !(inside(p) && best[p].1 != u32::MAX && !source[p] && t.is_finite()) {
            continue;
        }
        // The matcher's fill can leave a pixel without a value; it has no D to blend with.
        if let Some(base) = s.base.as_ref().map(|b| b.data[p]).filter(|v| v.is_finite()) {
            with_d.push(tp.len() as u32);
            d.push(base);
        }
        tp.push(p as u32);
        ta.push(best[p].1);
        dstar.push(t);
        inv_tau.push(1.0 / tolerance(s.repr, t));
    }
    if tp.is_empty() {
        return Ok(None);
    }
    let n = tp.len();
    let pix = Tensor::from_vec(batch.pix.clone(), batch.pix.len(), &dev)?;
    let vals = Tensor::from_vec(batch.vals.clone(), batch.vals.len(), &dev)?;
    let zeros = Tensor::zeros(hw + 1, DType::F32, &dev)?;
    let num = zeros.index_add(&pix, &(&conf * &vals)?, 0)?;
    let den = zeros.index_add(&pix, &conf, 0)?;
    let pixels = tp.clone();
    let tp = Tensor::from_vec(tp, n, &dev)?;
    let ta = Tensor::from_vec(ta, n, &dev)?;
    let g = (num.index_select(&tp, 0)? / (den.index_select(&tp, 0)? + 1e-6)?)?;
    let c = conf.index_select(&ta, 0)?;
    let ds_t = Tensor::from_vec(dstar.clone(), n, &dev)?;
    let it_t = Tensor::from_vec(inv_tau.clone(), n, &dev)?;
    let zero = Tensor::new(0f32, &dev)?;
    // Eq. 3: D_out = G_exp·C + D·(1 − C), where the scene has a D.
    let (l_sup, base_err) = if with_d.is_empty() {
        (zero.clone(), None)
    } else {
        let m = with_d.len();
        let idx = Tensor::from_vec(with_d.clone(), m, &dev)?;
        let (gd, cd) = (g.index_select(&idx, 0)?, c.index_select(&idx, 0)?);
        let (dsd, itd) = (ds_t.index_select(&idx, 0)?, it_t.index_select(&idx, 0)?);
        let d_t = Tensor::from_vec(d.clone(), m, &dev)?;
        let out = ((&gd * &cd)? + (&d_t * (1.0 - &cd)?)?)?;
        let l = ((out - &dsd)?.abs()? * &itd)?.mean_all()?;
        let base = with_d
            .iter()
            .zip(&d)
            .map(|(&k, v)| ((v - dstar[k as usize]).abs() * inv_tau[k as usize]) as f64)
            .sum::<f64>()
            / m as f64;
        (l, Some(base as f32))
    };
    let l1 = ((c.detach() * (&ds_t - &g)?.abs()?)? * &it_t)?.mean_all()?;
    let l2 = c.mean_all()?;
    let mut total = ((&l_sup + (l1 * cfg.lambda1)?)? + (l2 * cfg.lambda2)?)?;
    let mut bce_value = None;
    if cfg.bce > 0.0 {
        let (idx, target) = correctness_targets(batch, gt, s.repr, &source, region);
        if !idx.is_empty() {
            let m = idx.len();
            let ck = conf
                .index_select(&Tensor::from_vec(idx, m, &dev)?, 0)?
                .clamp(1e-6f32, 1.0 - 1e-6)?;
            let y = Tensor::from_vec(target, m, &dev)?;
            let ll = ((&y * ck.log()?)? + ((1.0 - &y)? * (1.0 - &ck)?.log()?)?)?;
            let bce = ll.mean_all()?.neg()?;
            bce_value = Some(bce.to_scalar::<f32>()?);
            total = (total + (bce * cfg.bce)?)?;
        }
    }
    let mut gsm = None;
    if let (Some(v), true) = (&s.volumes, cfg.gsm_loss > 0.0) {
        let (nll, log) = gsm_terms(v, &g, &c, &pixels, &dstar, gsm_temp, &GsmParams::default())?;
        total = (total + (nll * cfg.gsm_loss)?)?;
        gsm = Some(log);
    }
    let g_err = ((&ds_t - &g)?.abs()? * &it_t)?
        .mean_all()?
        .to_scalar::<f32>()?;
    Ok(Some(Losses {
        sup: base_err.map(|_| l_sup.to_scalar::<f32>()).transpose()?,
        mean_c: c.mean_all()?.to_scalar::<f32>()?,
        total,
        base_err,
        g_err,
        bce: bce_value,
        gsm,
    }))
}

/// The correctness term's targets: for every patch pixel (index into the batch's patch
/// pixels) inside the image and `region`, not a source, with a finite D*: 1 if the patch's
/// value is within τ of D* there, else 0. A patch that crosses a depth edge gets 0 beyond it.
pub(super) fn correctness_targets(
    batch: &Batch,
    gt: &Map,
    repr: Representation,
    source: &[bool],
    region: Option<Window>,
) -> (Vec<u32>, Vec<f32>) {
    let hw = gt.len();
    let (mut idx, mut target) = (vec![], vec![]);
    for (f, &q) in batch.pix.iter().enumerate() {
        let q = q as usize;
        if q >= hw || source[q] || !region.is_none_or(|r| r.contains(q % gt.width, q / gt.width)) {
            continue;
        }
        let t = gt.data[q];
        if t.is_finite() {
            idx.push(f as u32);
            let right = (batch.vals[f] - t).abs() <= tolerance(repr, t);
            target.push(right as u8 as f32);
        }
    }
    (idx, target)
}
