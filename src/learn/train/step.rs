//! What a training step reports: its losses, running sums over a logging window, and the
//! gradient norm.

use candle_core::Var;

use super::losses::Losses;
use super::validate::ValRow;

/// Means over the steps since the previous log entry.
#[derive(Clone, Copy, Debug)]
pub struct StepLoss {
    /// L_sup (τ units: px on disparity scenes), over the steps whose scene has a D.
    pub sup: Option<f32>,
    /// The matcher's error on the same pixels.
    pub matcher: Option<f32>,
    /// Mean |G_exp − D*| (τ units) over the loss pixels.
    pub expansion: f32,
    /// The correctness term's BCE, when it is on.
    pub bce: Option<f32>,
    /// Mean C over the same pixels.
    pub confidence: f32,
    /// The largest global gradient norm, before clipping.
    pub max_grad_norm: f32,
    /// With the GSM term: its mean NLL (nats), and the soft-argmin error of the modulated and
    /// of the unmodulated cost curves (px), on the same pixels.
    pub gsm: Option<[f32; 3]>,
}

/// Running sums of the log's means.
#[derive(Default)]
pub(crate) struct Sums {
    pub(crate) steps: usize,
    pub(crate) with_d: usize,
    pub(crate) sup: f64,
    pub(crate) base: f64,
    pub(crate) g: f64,
    pub(crate) bce: f64,
    pub(crate) bce_steps: usize,
    pub(crate) c: f64,
    pub(crate) max_norm: f32,
    pub(crate) gsm: [f64; 3],
    pub(crate) gsm_steps: usize,
}

impl Sums {
    pub(crate) fn add(&mut self, l: &Losses, norm: f32) {
        self.steps += 1;
        if let (Some(sup), Some(base)) = (l.sup, l.base_err) {
            self.with_d += 1;
            self.sup += sup as f64;
            self.base += base as f64;
        }
        self.g += l.g_err as f64;
        if let Some(b) = l.bce {
            self.bce_steps += 1;
            self.bce += b as f64;
        }
        self.c += l.mean_c as f64;
        self.max_norm = self.max_norm.max(norm);
        if let Some(g) = l.gsm {
            self.gsm_steps += 1;
            for (a, b) in self.gsm.iter_mut().zip([g.nll, g.err, g.err_unguided]) {
                *a += b as f64;
            }
        }
    }

    pub(crate) fn means(&self) -> StepLoss {
        let mean = |v: f64, n: usize| (n > 0).then(|| (v / n as f64) as f32);
        StepLoss {
            sup: mean(self.sup, self.with_d),
            matcher: mean(self.base, self.with_d),
            expansion: mean(self.g, self.steps).unwrap_or(f32::NAN),
            bce: mean(self.bce, self.bce_steps),
            confidence: mean(self.c, self.steps).unwrap_or(f32::NAN),
            max_grad_norm: self.max_norm,
            gsm: (self.gsm_steps > 0).then(|| self.gsm.map(|v| (v / self.gsm_steps as f64) as f32)),
        }
    }
}

/// Progress of a run, for the caller's log.
pub struct StepLog {
    pub step: usize,
    pub seconds: f64,
    /// The last steps' means; `None` on the entry after the last step, which carries only the
    /// final held-out scores.
    pub loss: Option<StepLoss>,
    /// Held-out scores, on the steps they were taken.
    pub val: Vec<ValRow>,
}

/// A share as a percentage for the record, without f32 noise (0.3 → "30", not "30.000002").
pub(crate) fn percent(share: f32) -> String {
    let p = (share as f64 * 1e4).round() / 100.0;
    format!("{p}")
}

/// The global L2 norm of the gradients of `vars`.
pub(crate) fn grad_norm(
    grads: &candle_core::backprop::GradStore,
    vars: &[Var],
) -> candle_core::Result<f32> {
    let mut sum = 0f32;
    for v in vars {
        if let Some(g) = grads.get(v.as_tensor()) {
            sum += g.sqr()?.sum_all()?.to_scalar::<f32>()?;
        }
    }
    Ok(sum.sqrt())
}
