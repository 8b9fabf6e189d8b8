//! The S³ training recipe (feature `train`, candle on the CPU).
//!
//! - Data: [`super::synth`] pairs (never a real evaluation scene), D from this project's
//!   matcher, sparse signals drawn from the exact GT as the CLI draws them (uniform at a
//!   log-uniform density in [0.3 %, 20 %], or scan lines).
//! - Each step: one scene; a random subset of its points is expanded (the sample rate), the
//!   network predicts C_k for each, the patches merge by Eq. 1 (G_exp) and Eq. 2 (C) exactly as
//!   at inference, and the loss is the paper's: L_sup = |D_out − D*| with D_out from Eq. 3,
//!   plus L_S3 = λ1·C·|D* − G_exp| (C detached) + λ2·C (Eq. 4–5), averaged over the covered
//!   pixels that are not sources. Adam (lr 1e-3, as in the paper).
//! - Weights are initialised from the seed (PyTorch's default bounds), so a run is repeatable.

use std::path::PathBuf;
use std::time::Instant;

use candle_core::Var;
use candle_core::{DType, Device, Tensor};
use candle_nn::Optimizer;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::arch::Arch;
use super::onnx::Weights;
use super::synth::{render, SynthScene};
use super::{extract_patches, meta, InputSpec, SparseLookup};
use crate::signal::{sample, SparsePoint, SparseSignal};
use crate::stereo::{match_pair, StereoParams};
use crate::{Error, Map, Result};

/// Every setting of a training run (all recorded in the model's metadata).
#[derive(Clone, Debug)]
pub struct TrainConfig {
    pub arch: Arch,
    pub patch: usize,
    pub steps: usize,
    /// Stop early after this many minutes (the steps done are recorded).
    pub max_minutes: f64,
    /// At most this many expanded points per step.
    pub max_patches: usize,
    pub lr: f64,
    pub lambda1: f64,
    pub lambda2: f64,
    pub seed: u64,
    /// Synthetic scenes generated up front and drawn from.
    pub scenes: usize,
    pub width: usize,
    pub height: usize,
    pub max_disp: f32,
    pub out: PathBuf,
    /// The command line, for the record.
    pub command: String,
}

impl TrainConfig {
    pub fn validate(&self) -> Result<()> {
        super::check_patch(self.patch, self.patch, 4)?;
        if self.arch.base == 0 || self.arch.base > 64 {
            return Err(Error::input("--base", "must be in 1..=64"));
        }
        if self.steps == 0 || self.scenes == 0 || self.max_patches == 0 {
            return Err(Error::input(
                "train",
                "--steps, --scenes and --max-patches must be at least 1",
            ));
        }
        if self.width < 32 || self.height < 32 || self.width > 4096 || self.height > 4096 {
            return Err(Error::input(
                "--size",
                "scenes must be 32..=4096 px on each side",
            ));
        }
        if !(self.max_disp >= 2.0 && self.max_disp <= self.width as f32 / 2.0) {
            return Err(Error::input(
                "--max-disp",
                format!(
                    "must be in 2..={} for {} px wide scenes",
                    self.width / 2,
                    self.width
                ),
            ));
        }
        if !(self.lr > 0.0 && self.lambda1 >= 0.0 && self.lambda2 >= 0.0) {
            return Err(Error::input("train", "need --lr > 0, λ1 ≥ 0, λ2 ≥ 0"));
        }
        Ok(())
    }
}

fn ce(e: candle_core::Error) -> Error {
    Error::input("training (candle)", e.to_string())
}

/// One convolution's parameters: `w` is the im2col matrix [k·k·C_in, C_out] (row
/// (dy·k + dx)·C_in + c), `b` is [1, C_out].
struct ConvVars {
    shape: super::arch::ConvShape,
    w: Var,
    b: Var,
}

/// The network of [`Arch`] in candle, channels-last (NHWC), its convolutions the custom op of
/// [`super::conv`].
pub struct Net {
    arch: Arch,
    convs: Vec<ConvVars>,
}

impl Net {
    pub fn arch(&self) -> Arch {
        self.arch
    }

    fn vars(&self) -> Vec<Var> {
        self.convs
            .iter()
            .flat_map(|c| [c.w.clone(), c.b.clone()])
            .collect()
    }

    fn conv(&self, i: usize, x: &Tensor) -> candle_core::Result<Tensor> {
        let c = &self.convs[i];
        let (n, h, w, _) = x.dims4()?;
        let y = x
            .contiguous()?
            .apply_op2(c.w.as_tensor(), super::conv::Conv { k: c.shape.kernel })?;
        // The bias as a product with a column of ones: candle's broadcast add splits its work
        // in pieces of C_out values, which took a quarter of a step's time here.
        let ones = Tensor::ones((n * h * w, 1), DType::F32, x.device())?;
        let b = ones.matmul(c.b.as_tensor())?;
        y + b.reshape((n, h, w, c.shape.out_ch))?
    }

    /// `x`: [N, P, P, C] → confidence [N, P, P, 1].
    pub fn forward_nhwc(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        let pool = |t: &Tensor| -> candle_core::Result<Tensor> {
            let (n, h, w, c) = t.dims4()?;
            t.reshape((n, h / 2, 2, w / 2, 2, c))?.max(4)?.max(2)
        };
        let up = |t: &Tensor| -> candle_core::Result<Tensor> {
            let (n, h, w, c) = t.dims4()?;
            t.reshape((n, h, 1, w, 1, c))?
                .broadcast_as((n, h, 2, w, 2, c))?
                .contiguous()?
                .reshape((n, 2 * h, 2 * w, c))
        };
        let e0 = self.conv(1, &self.conv(0, x)?.relu()?)?.relu()?;
        let e1 = pool(&e0)?;
        let e1 = self.conv(3, &self.conv(2, &e1)?.relu()?)?.relu()?;
        let m = self.conv(4, &pool(&e1)?)?.relu()?;
        let d1 = self.conv(5, &Tensor::cat(&[&up(&m)?, &e1], 3)?)?.relu()?;
        let d0 = self.conv(6, &Tensor::cat(&[&up(&d1)?, &e0], 3)?)?.relu()?;
        candle_nn::ops::sigmoid(&self.conv(7, &d0)?)
    }

    /// `x`: [N, C, P, P] (the contract's layout) → confidence [N, 1, P, P].
    pub fn forward(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        self.forward_nhwc(&x.permute((0, 2, 3, 1))?.contiguous()?)?
            .permute((0, 3, 1, 2))
    }
}

/// A network with seeded weights (uniform in ±1/√fan_in, PyTorch's default for conv layers).
pub fn init_net(arch: Arch, seed: u64) -> Result<Net> {
    let dev = Device::Cpu;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut convs = Vec::new();
    for shape in arch.convs() {
        let fan_in = shape.in_ch * shape.kernel * shape.kernel;
        let bound = 1.0 / (fan_in as f32).sqrt();
        let mut draw = |n: usize, dims: (usize, usize)| -> Result<Var> {
            let vals: Vec<f32> = (0..n).map(|_| rng.random_range(-bound..bound)).collect();
            let t = Tensor::from_vec(vals, dims, &dev).map_err(ce)?;
            Var::from_tensor(&t).map_err(ce)
        };
        let w = draw(fan_in * shape.out_ch, (fan_in, shape.out_ch))?;
        let b = draw(shape.out_ch, (1, shape.out_ch))?;
        convs.push(ConvVars { shape, w, b });
    }
    Ok(Net { arch, convs })
}

/// The parameters as named ONNX tensors (`<conv>.weight` OIHW, `<conv>.bias`).
pub fn weights_of(net: &Net) -> Result<Weights> {
    let mut out = Weights::new();
    for c in &net.convs {
        let s = c.shape;
        let (k, cin, cout) = (s.kernel, s.in_ch, s.out_ch);
        let wm =
            c.w.as_tensor()
                .flatten_all()
                .and_then(|t| t.to_vec1::<f32>())
                .map_err(ce)?;
        let mut oihw = vec![0f32; cout * cin * k * k];
        for o in 0..cout {
            for ci in 0..cin {
                for dy in 0..k {
                    for dx in 0..k {
                        let r = (dy * k + dx) * cin + ci;
                        oihw[((o * cin + ci) * k + dy) * k + dx] = wm[r * cout + o];
                    }
                }
            }
        }
        let b =
            c.b.as_tensor()
                .flatten_all()
                .and_then(|t| t.to_vec1::<f32>())
                .map_err(ce)?;
        out.insert(format!("{}.weight", s.name), (vec![cout, cin, k, k], oihw));
        out.insert(format!("{}.bias", s.name), (vec![cout], b));
    }
    Ok(out)
}

/// A training scene: the pair, its exact disparity and the matcher's D.
pub struct Sample {
    pub scene: SynthScene,
    pub base: Map,
}

pub fn make_samples(cfg: &TrainConfig) -> Result<Vec<Sample>> {
    use rayon::prelude::*;
    let ndisp = (cfg.max_disp.ceil() as usize + 8).min(cfg.width - 1);
    (0..cfg.scenes)
        .into_par_iter()
        .map(|i| {
            let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed.wrapping_mul(1_000_003) + i as u64);
            let scene = render(cfg.width, cfg.height, cfg.max_disp, &mut rng);
            let base =
                match_pair(&scene.left, &scene.right, ndisp, &StereoParams::default())?.disparity;
            Ok(Sample { scene, base })
        })
        .collect()
}

/// A random signal as the CLI draws them: uniform (log-uniform density) or scan lines.
fn draw_signal(gt: &Map, rng: &mut ChaCha8Rng) -> Result<SparseSignal> {
    if rng.random::<f32>() < 0.75 {
        let density = (rng.random_range(0.003f64.ln()..0.2f64.ln())).exp();
        sample::uniform(gt, density, rng, "synthetic GT", 0)
    } else {
        let n = rng.random_range(4..20);
        sample::row_lines(gt, n, "synthetic GT")
    }
}

/// One step's tensors and the plain numbers behind them.
struct Batch {
    x: Tensor,
    /// Per patch pixel: its image pixel (or `hw` outside the image).
    pix: Vec<u32>,
    /// Per patch pixel: the centre's value.
    vals: Vec<f32>,
    k: usize,
}

fn build_batch(
    spec: &InputSpec,
    patch: usize,
    s: &Sample,
    signal: &SparseSignal,
    chosen: &[SparsePoint],
) -> Result<Batch> {
    let (w, h) = (signal.width, signal.height);
    let c = spec.channels.len();
    let pp = patch * patch;
    let mut input = vec![0f32; chosen.len() * c * pp];
    extract_patches(
        spec,
        patch,
        &s.scene.left,
        &SparseLookup::new(signal),
        chosen,
        &mut input,
    );
    let mut pix = Vec::with_capacity(chosen.len() * pp);
    let mut vals = Vec::with_capacity(chosen.len() * pp);
    for p in chosen {
        for i in 0..patch {
            for j in 0..patch {
                let q = super::patch_pixel(p, i, j, patch, w, h).unwrap_or(w * h);
                pix.push(q as u32);
                vals.push(p.value);
            }
        }
    }
    let x = Tensor::from_vec(input, (chosen.len(), c, patch, patch), &Device::Cpu).map_err(ce)?;
    Ok(Batch {
        x,
        pix,
        vals,
        k: chosen.len(),
    })
}

/// The loss terms of one scene (scalars): L_sup, λ1 term, λ2 term, and the mean
/// |D_out − D*| of the plain matcher on the same pixels, for the log.
struct Losses {
    total: Tensor,
    sup: f32,
    base_err: f32,
}

fn losses(
    net: &Net,
    cfg: &TrainConfig,
    s: &Sample,
    signal: &SparseSignal,
    batch: &Batch,
) -> candle_core::Result<Option<Losses>> {
    let dev = Device::Cpu;
    let (w, h) = (signal.width, signal.height);
    let hw = w * h;
    let conf = net.forward(&batch.x)?.flatten_all()?;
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
    let (mut tp, mut ta, mut d, mut dstar) = (vec![], vec![], vec![], vec![]);
    for p in 0..hw {
        // The matcher's fill can leave a pixel without a value; it has no D to blend with.
        if best[p].1 != u32::MAX && !source[p] && s.base.data[p].is_finite() {
            tp.push(p as u32);
            ta.push(best[p].1);
            d.push(s.base.data[p]);
            dstar.push(s.scene.disparity.data[p]);
        }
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
    let tp = Tensor::from_vec(tp, n, &dev)?;
    let ta = Tensor::from_vec(ta, n, &dev)?;
    let g = (num.index_select(&tp, 0)? / (den.index_select(&tp, 0)? + 1e-6)?)?;
    let c = conf.index_select(&ta, 0)?;
    let d_t = Tensor::from_vec(d.clone(), n, &dev)?;
    let ds_t = Tensor::from_vec(dstar.clone(), n, &dev)?;
    // Eq. 3: D_out = G_exp·C + D·(1 − C).
    let out = ((&g * &c)? + (&d_t * (1.0 - &c)?)?)?;
    let l_sup = (out - &ds_t)?.abs()?.mean_all()?;
    let l1 = (c.detach() * (&ds_t - &g)?.abs()?)?.mean_all()?;
    let l2 = c.mean_all()?;
    let total = ((&l_sup + (l1 * cfg.lambda1)?)? + (l2 * cfg.lambda2)?)?;
    let base_err = d
        .iter()
        .zip(&dstar)
        .map(|(a, b)| (a - b).abs())
        .sum::<f32>()
        / n as f32;
    Ok(Some(Losses {
        sup: l_sup.to_scalar::<f32>()?,
        total,
        base_err,
    }))
}

/// Progress of a run, for the caller's log.
pub struct StepLog {
    pub step: usize,
    pub seconds: f64,
    /// Mean L_sup (px) over the last steps, and the matcher's error on the same pixels.
    pub sup: f32,
    pub base: f32,
}

/// Trains, writes the ONNX model to `cfg.out` (atomically) and returns its bytes.
pub fn train(cfg: &TrainConfig, mut log: impl FnMut(&StepLog)) -> Result<Vec<u8>> {
    cfg.validate()?;
    let spec = InputSpec::default();
    let arch = Arch {
        base: cfg.arch.base,
        in_channels: spec.channels.len(),
    };
    let t0 = Instant::now();
    let samples = make_samples(cfg)?;
    let net = init_net(arch, cfg.seed)?;
    let mut opt = candle_nn::AdamW::new(
        net.vars(),
        candle_nn::ParamsAdamW {
            lr: cfg.lr,
            weight_decay: 0.0,
            ..Default::default()
        },
    )
    .map_err(ce)?;
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ 0x5353);
    let (mut sum_sup, mut sum_base, mut count) = (0f64, 0f64, 0usize);
    let mut done = 0;
    for step in 0..cfg.steps {
        if t0.elapsed().as_secs_f64() > cfg.max_minutes * 60.0 {
            break;
        }
        let s = &samples[rng.random_range(0..samples.len())];
        let signal = draw_signal(&s.scene.disparity, &mut rng)?;
        if signal.points.is_empty() {
            continue;
        }
        // The sample rate: a random fraction of the points is expanded, at most max_patches.
        let rate: f64 = rng.random_range(0.1..0.6);
        let mut chosen: Vec<SparsePoint> = signal
            .points
            .iter()
            .filter(|_| rng.random::<f64>() < rate)
            .copied()
            .collect();
        while chosen.len() > cfg.max_patches {
            let i = rng.random_range(0..chosen.len());
            chosen.swap_remove(i);
        }
        if chosen.is_empty() {
            continue;
        }
        let batch = build_batch(&spec, cfg.patch, s, &signal, &chosen)?;
        debug_assert_eq!(batch.k, chosen.len());
        let Some(l) = losses(&net, cfg, s, &signal, &batch).map_err(ce)? else {
            continue;
        };
        if !l.sup.is_finite() {
            return Err(Error::input(
                "training",
                format!("the loss became {} at step {}", l.sup, step + 1),
            ));
        }
        opt.backward_step(&l.total).map_err(ce)?;
        sum_sup += l.sup as f64;
        sum_base += l.base_err as f64;
        count += 1;
        done = step + 1;
        if count == 50 || done == cfg.steps {
            log(&StepLog {
                step: done,
                seconds: t0.elapsed().as_secs_f64(),
                sup: (sum_sup / count.max(1) as f64) as f32,
                base: (sum_base / count.max(1) as f64) as f32,
            });
            (sum_sup, sum_base, count) = (0.0, 0.0, 0);
        }
    }
    let weights = weights_of(&net)?;
    let record = [
        (
            meta::TRAINING_DATA,
            format!(
                "{} synthetic layered stereo scenes {}x{} (superdense::learn::synth, max disparity {}), \
                 D from the superdense matcher; signals uniform 0.3-20 % or 4-19 scan lines of the exact GT",
                cfg.scenes, cfg.width, cfg.height, cfg.max_disp
            ),
        ),
        (
            meta::RECIPE,
            format!(
                "superdense-train/1: Adam lr {}, up to {} patches per step, sample rate U(0.1, 0.6), \
                 P = {}, seeded init",
                cfg.lr, cfg.max_patches, cfg.patch
            ),
        ),
        (
            meta::LOSS,
            format!(
                "|D_out - D*| (Eq. 3) + {}·C_detached·|D* - G_exp| + {}·C (Eq. 4-5)",
                cfg.lambda1, cfg.lambda2
            ),
        ),
        (meta::COMMAND, cfg.command.clone()),
        (meta::SEED, cfg.seed.to_string()),
        (meta::STEPS, done.to_string()),
    ];
    let bytes = super::onnx::model_bytes(&arch, &weights, &spec, cfg.patch, &record)?;
    crate::export::write_atomic(&cfg.out, &bytes)?;
    Ok(bytes)
}

/// The candle forward pass of `net` on an `[N, C, P, P]` input, as plain numbers (parity
/// checks against tract and onnxruntime).
pub fn forward_values(net: &Net, input: Vec<f32>, shape: [usize; 4]) -> Result<Vec<f32>> {
    let x = Tensor::from_vec(input, shape.to_vec(), &Device::Cpu).map_err(ce)?;
    net.forward(&x)
        .and_then(|y| y.flatten_all())
        .and_then(|y| y.to_vec1::<f32>())
        .map_err(ce)
}
