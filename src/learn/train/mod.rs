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
use super::conv::{ce, conv_weights, convs_from_weights, ConvLayer};
use super::onnx::Weights;
use super::synth::{render, SynthParams};
use crate::control::Control;
use crate::guide::gsm::GsmParams;
use crate::model::{extract_patches, meta, InputSpec, SparseLookup};
use crate::scene::Representation;
use crate::signal::{sample, SparsePoint, SparseSignal};
use crate::stereo::cost::MAX_COST;
use crate::stereo::{match_pair, match_pair_keeping_volumes, StereoParams};
use crate::{Error, Map, Result};
use image::RgbImage;

/// Every setting of a training run (all recorded in the model's metadata).
#[derive(Clone, Debug, PartialEq)]
pub struct TrainConfig {
    /// The U-Net's size (`base`); with `points`, the points model's feature channels k.
    pub arch: Arch,
    /// Train the points model ([`super::arch::EncHead`], contract 2: an encoder over the whole
    /// image and a per-point head) instead of the patch U-Net.
    pub points: bool,
    /// With `points`: the head's nearer-point term (`enchead-k…-rel`).
    pub relative: bool,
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
    /// Share of nearly textureless layers in the synthetic scenes.
    pub textureless: f32,
    /// Share of the synthetic scenes with a road-like ground plane (recipe 3).
    pub ground: f32,
    /// Clip the global gradient norm to this (0: no clipping, as recipes 1 and 2).
    pub clip: f64,
    /// Share of the steps whose signal is LiDAR-like: every k-th row (k in 2..=7), a
    /// log-uniform 5–60 % of each (recipe 3).
    pub lidar: f32,
    /// Cosine decay of the learning rate to 0 over the run (by steps, or by the time limit
    /// when that comes first).
    pub cosine: bool,
    pub out: PathBuf,
    /// The command line, for the record.
    pub command: String,
    /// Recipe 2 (the default): each step's patches come from one window of the scene, sized so
    /// that the patches overlap there as densely as at inference, and the loss is taken inside
    /// that window only. `false` is recipe 1: the chosen points come from the whole scene
    /// (at most `max_patches` of them, so dense signals overlapped far less than at inference).
    pub window: bool,
    /// Held-out synthetic scenes (their own seeds) scored every `val_every` steps and at the end.
    pub val_scenes: usize,
    pub val_every: usize,
    /// Weight μ of the GSM term (recipe 4; 0 = recipe 3): the negative log-likelihood of D*
    /// under the matcher's cost curve at each loss pixel, modulated by Eq. 7 with this step's
    /// C and G_exp ([`gsm_terms`]).
    pub gsm_loss: f64,
    /// Real frames to train on: dataset roots (any layout `superdense eval` reads) whose
    /// frames have a ground truth.
    pub real: Vec<PathBuf>,
    /// Ids of the `real` frames kept for validation (scored, never trained on).
    pub val_frames: Vec<String>,
    /// Share of the steps drawn from the real training frames (when there are synthetic ones
    /// too).
    pub real_share: f32,
    /// Scenes with only an image and sparse points (no GT): self-supervised fitting.
    pub self_supervised: Vec<PathBuf>,
    /// Share of a self-supervised scene's points held out each step as the targets.
    pub holdout: f32,
    /// The share of a step's points that are expanded; `None`: drawn from U(0.1, 1) each step
    /// (U(0.1, 0.6) without the window), as recipes 1–7 do. A points model runs at 1, and at a
    /// lower rate its channels (each pixel's nearest point, its distance) name points whose
    /// patches the step does not have.
    pub step_rate: Option<f64>,
    /// Weight of the correctness term: binary cross-entropy of each patch pixel's C_k against
    /// whether the patch's value is within τ of D* there (0: recipes 1–4).
    pub bce: f64,
    /// Start from this model's weights (fine-tuning) instead of the seeded initialisation.
    pub init: Option<Init>,
    /// The network's input channels (a fine-tuning run keeps its model's).
    pub channels: Vec<crate::model::Channel>,
}

/// Steps of the app's *fit to this scene* (and the CLI's usual self-supervised run).
pub const FIT_STEPS: usize = 300;

impl TrainConfig {
    /// A self-supervised fit of `init` to scenes given to [`train_on`], written to `out`: the
    /// defaults of `superdense train --self-supervised … --scenes 0 --steps 300 --val-scenes 0`,
    /// whose `--bce` is [`fit_bce`] (a test checks that the two agree).
    pub fn fit(out: PathBuf, init: Init, command: String) -> TrainConfig {
        let bce = fit_bce(&init);
        TrainConfig {
            arch: Arch {
                base: 4,
                in_channels: 0,
            },
            points: false,
            relative: false,
            patch: 16,
            steps: FIT_STEPS,
            max_minutes: 30.0,
            max_patches: 256,
            lr: 1e-3,
            lambda1: 5.0,
            lambda2: 0.0,
            seed: 0,
            scenes: 0,
            width: 192,
            height: 144,
            max_disp: 24.0,
            textureless: 0.1,
            ground: 0.5,
            clip: 5.0,
            lidar: 0.3,
            cosine: true,
            out,
            command,
            window: true,
            val_scenes: 0,
            val_every: 1000,
            gsm_loss: 0.0,
            real: Vec::new(),
            val_frames: Vec::new(),
            real_share: 0.5,
            self_supervised: Vec::new(),
            holdout: 0.2,
            step_rate: None,
            bce,
            init: Some(init),
            channels: InputSpec::default().channels,
        }
    }
}

/// The correctness term's weight in a self-supervised fit of `init`: 1 for a patch model
/// (without it a 100-step U-Net fit drove the mean C to 0.03, docs/TRAINING.md recipe 5), 0 for
/// a points model, whose bilateral head keeps C up on its own: on the training frames teddy and
/// cones its fit lowered the held-out error without the term and raised it with it (recipe 6).
/// A file that does not read gets 1 here; the fit then reports why it does not read.
pub fn fit_bce(init: &Init) -> f64 {
    let kind = init_bytes(init)
        .and_then(|(path, bytes)| super::onnx::read_weights(&path, &bytes))
        .map(|(network, ..)| network);
    match kind {
        Ok(super::onnx::Network::Points(_)) => 0.0,
        _ => 1.0,
    }
}

/// Where a fine-tuning run starts.
#[derive(Clone, Debug, PartialEq)]
pub enum Init {
    /// The model built into the binary.
    Builtin,
    File(PathBuf),
}

impl Init {
    /// The model file (`None`: the built-in model), as S³'s `model` setting names it.
    pub fn file(&self) -> Option<PathBuf> {
        match self {
            Init::Builtin => None,
            Init::File(p) => Some(p.clone()),
        }
    }
}

impl TrainConfig {
    pub fn validate(&self) -> Result<()> {
        crate::model::check_patch(self.patch, self.patch, 4)?;
        if self.arch.base == 0 || self.arch.base > 64 {
            return Err(Error::param("base", "must be in 1..=64"));
        }
        if self.steps == 0 || self.max_patches == 0 {
            return Err(Error::input(
                "train",
                "--steps and --max-patches must be at least 1",
            ));
        }
        if self.width < 32 || self.height < 32 || self.width > 4096 || self.height > 4096 {
            return Err(Error::param(
                "size",
                "scenes must be 32..=4096 px on each side",
            ));
        }
        if !(self.max_disp >= 2.0 && self.max_disp <= self.width as f32 / 2.0) {
            return Err(Error::param(
                "max_disp",
                format!(
                    "must be in 2..={} for {} px wide scenes",
                    self.width / 2,
                    self.width
                ),
            ));
        }
        for (id, v) in [
            ("textureless", self.textureless),
            ("ground", self.ground),
            ("lidar", self.lidar),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return Err(Error::param(id, "must be in [0, 1]"));
            }
        }
        if !(self.clip >= 0.0 && self.clip.is_finite()) {
            return Err(Error::param(
                "clip",
                "must be a finite number ≥ 0 (0: no clipping)",
            ));
        }
        if !(self.lr > 0.0 && self.lambda1 >= 0.0 && self.lambda2 >= 0.0) {
            return Err(Error::input("train", "need --lr > 0, λ1 ≥ 0, λ2 ≥ 0"));
        }
        if !(0.0..=1.0).contains(&self.real_share) {
            return Err(Error::param("real_share", "must be in [0, 1]"));
        }
        if let Some(r) = self.step_rate {
            if !(r > 0.0 && r <= 1.0) {
                return Err(Error::param(
                    "step_rate",
                    format!("must be in (0, 1]: the share of a step's points expanded, got {r}"),
                ));
            }
        }
        if !(self.holdout > 0.0 && self.holdout < 1.0) {
            return Err(Error::param(
                "holdout",
                "must be in (0, 1): the share of a scene's points held out as targets",
            ));
        }
        let mut seen = Vec::new();
        for c in &self.channels {
            if seen.contains(c) {
                return Err(Error::param(
                    "channels",
                    format!("{} is listed twice", c.name()),
                ));
            }
            seen.push(*c);
        }
        if self.channels.is_empty() {
            return Err(Error::param("channels", "needs at least one channel"));
        }
        let want = super::arch::EncHead {
            features: self.arch.base,
            relative: self.relative,
        }
        .channels();
        if self.points && self.init.is_none() && self.channels != want {
            return Err(Error::param(
                "channels",
                format!(
                    "the points model reads {} (got {})",
                    want.iter().map(|c| c.name()).collect::<Vec<_>>().join(","),
                    self.channels
                        .iter()
                        .map(|c| c.name())
                        .collect::<Vec<_>>()
                        .join(",")
                ),
            ));
        }
        if !self.points {
            if let Some(c) = self
                .channels
                .iter()
                .find(|c| crate::model::points_only(**c))
            {
                return Err(Error::param(
                    "channels",
                    format!("{} is a points-model channel (--arch enchead)", c.name()),
                ));
            }
        }
        if !(self.bce >= 0.0 && self.bce.is_finite()) {
            return Err(Error::param("bce", "must be a finite number ≥ 0 (0: off)"));
        }
        if !self.val_frames.is_empty() && self.real.is_empty() {
            return Err(Error::param(
                "val_frames",
                "needs --real datasets to pick them from",
            ));
        }
        if !(self.gsm_loss >= 0.0 && self.gsm_loss.is_finite()) {
            return Err(Error::param(
                "gsm_loss",
                "must be a finite number ≥ 0 (0: recipe 3, no GSM term)",
            ));
        }
        Ok(())
    }
}

/// The network of [`Arch`] in candle, channels-last (NHWC), its convolutions the custom op of
/// [`super::conv`].
pub struct Net {
    arch: Arch,
    convs: Vec<ConvLayer>,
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
        self.convs[i].forward(x)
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
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let convs = arch
        .convs()
        .into_iter()
        .map(|shape| ConvLayer::seeded(shape, &mut rng))
        .collect::<candle_core::Result<Vec<_>>>()
        .map_err(ce)?;
    Ok(Net { arch, convs })
}

/// The parameters as named ONNX tensors (`<conv>.weight` OIHW, `<conv>.bias`).
pub fn weights_of(net: &Net) -> Result<Weights> {
    conv_weights(&net.convs)
}

/// A network holding `weights` (as [`weights_of`] gives them, or a model file's).
pub fn net_from_weights(arch: Arch, weights: &Weights) -> Result<Net> {
    let convs = convs_from_weights(&arch.convs(), weights, &arch.name())?;
    Ok(Net { arch, convs })
}

/// The network being trained: the patch U-Net or the points model.
pub enum Model {
    Patches(Net),
    Points(super::points::PointsNet),
}

impl Model {
    fn vars(&self) -> Vec<Var> {
        match self {
            Model::Patches(n) => n.vars(),
            Model::Points(n) => n.vars(),
        }
    }

    pub fn network(&self) -> super::onnx::Network {
        match self {
            Model::Patches(n) => super::onnx::Network::Unet(n.arch()),
            Model::Points(n) => super::onnx::Network::Points(n.arch),
        }
    }

    /// A model holding a file's weights.
    fn from_weights(net: super::onnx::Network, weights: &Weights) -> Result<Model> {
        Ok(match net {
            super::onnx::Network::Unet(a) => Model::Patches(net_from_weights(a, weights)?),
            super::onnx::Network::Points(p) => {
                Model::Points(super::points::PointsNet::from_weights(p, weights)?)
            }
        })
    }

    /// Every patch pixel's C_k for a step ([N·P²], the batch's order), with gradients.
    fn confidences(
        &self,
        spec: &InputSpec,
        patch: usize,
        left: &RgbImage,
        signal: &SparseSignal,
        batch: &Batch,
        region: Option<Window>,
    ) -> candle_core::Result<Tensor> {
        match self {
            Model::Patches(n) => match &batch.x {
                Some(x) => n.forward(x)?.flatten_all(),
                None => candle_core::bail!("the patch model needs the batch's patches"),
            },
            Model::Points(n) => n.confidences(
                spec,
                patch,
                left,
                signal,
                &batch.centres,
                region.map(|r| crate::model::Rect {
                    x0: r.x0,
                    y0: r.y0,
                    w: r.x1 - r.x0,
                    h: r.y1 - r.y0,
                }),
            ),
        }
    }

    /// The confidence patches of `centres` on the whole scene, as plain numbers
    /// ([N·P²], point-major).
    pub fn values(
        &self,
        spec: &InputSpec,
        patch: usize,
        left: &RgbImage,
        signal: &SparseSignal,
        centres: &[SparsePoint],
    ) -> Result<Vec<f32>> {
        match self {
            Model::Patches(n) => {
                let (c, pp) = (spec.channels.len(), patch * patch);
                let mut input = vec![0f32; centres.len() * c * pp];
                extract_patches(
                    spec,
                    patch,
                    left,
                    &SparseLookup::new(signal),
                    centres,
                    &mut input,
                );
                forward_values(n, input, [centres.len(), c, patch, patch])
            }
            Model::Points(n) => n.values(spec, patch, left, signal, centres),
        }
    }

    /// The model file.
    fn bytes(&self, spec: &InputSpec, patch: usize, record: &[(&str, String)]) -> Result<Vec<u8>> {
        match self {
            Model::Patches(n) => {
                super::onnx::model_bytes(&n.arch(), &weights_of(n)?, spec, patch, record)
            }
            Model::Points(n) => {
                super::onnx::points_model_bytes(&n.arch, &n.weights()?, spec, patch, record)
            }
        }
    }
}

/// The file name and bytes a fine-tuning run starts from.
fn init_bytes(init: &Init) -> Result<(PathBuf, Vec<u8>)> {
    match init {
        Init::File(p) => Ok((p.clone(), std::fs::read(p).map_err(|e| Error::read(p, e))?)),
        Init::Builtin => {
            let bytes = crate::expand::s3::builtin_bytes().ok_or_else(|| {
                Error::param(
                    "init",
                    "this build has no built-in model; pass --init FILE.onnx",
                )
            })?;
            Ok((
                PathBuf::from(crate::expand::s3::BUILTIN_NAME),
                bytes.to_vec(),
            ))
        }
    }
}

/// A training scene: an image, its exact values D* and, where a right image exists, the
/// matcher's D. Synthetic pairs, real frames (`--real`) and self-supervised scenes
/// (`--self-supervised`) are all this.
pub struct Sample {
    /// Where it came from: `synthetic 12`, or the dataset and frame id.
    pub name: String,
    pub left: RgbImage,
    /// D*, `NaN` where unknown (dense for synthetic scenes; real GT has holes; empty for
    /// self-supervised scenes, whose targets are drawn each step from [`Sample::own`]).
    pub gt: Map,
    /// Disparity (px) or depth (m): sets the tolerance τ every error is measured in.
    pub repr: Representation,
    /// The matcher's D (stereo scenes in disparity); `None` for RGB-D frames and scenes without
    /// a right image, which train C through Eq. 1 and the correctness term only.
    pub base: Option<Map>,
    /// The matcher's cost volumes, kept only for the GSM term.
    pub volumes: Option<CostCurves>,
    /// Self-supervised: the scene's own sparse points (a LiDAR scan, a sparse map), less the
    /// evaluation points. Each step holds out a random share of them as the targets of the rest.
    pub own: Option<SparseSignal>,
}

/// The tolerance τ at a true value `t`: 1 px for disparity, 5 % of the depth for depth (the
/// reliability diagram's "within"). Every training error is measured in units of τ, so that
/// disparity and depth frames weigh alike and synthetic disparity losses stay in px.
pub fn tolerance(repr: Representation, t: f32) -> f32 {
    match repr {
        Representation::Disparity => 1.0,
        Representation::Depth => (0.05 * t.abs()).max(1e-3),
    }
}

/// The matcher's cost curves of a scene, pixel-major (`(y·w + x)·ndisp + d`): the raw
/// matching cost (which GSM modulates) and the SGM total over all paths.
pub struct CostCurves {
    pub ndisp: usize,
    pub raw: Vec<u8>,
    pub aggregated: Vec<u16>,
    pub paths: u8,
}

/// The training scenes of `cfg`.
pub fn make_samples(cfg: &TrainConfig) -> Result<Vec<Sample>> {
    make_samples_from(cfg, 0, cfg.scenes, cfg.gsm_loss > 0.0)
}

/// Held-out scenes: seeds no training scene of any `--scenes` count below 2⁴⁰ uses.
pub fn make_val_samples(cfg: &TrainConfig) -> Result<Vec<Sample>> {
    make_samples_from(cfg, 1 << 40, cfg.val_scenes, false)
}

fn make_samples_from(
    cfg: &TrainConfig,
    first: u64,
    count: usize,
    keep_volumes: bool,
) -> Result<Vec<Sample>> {
    use rayon::prelude::*;
    let ndisp = (cfg.max_disp.ceil() as usize + 8).min(cfg.width - 1);
    (0..count)
        .into_par_iter()
        .map(|i| {
            let stream = cfg.seed.wrapping_mul(1_000_003) + first + i as u64;
            let mut rng = ChaCha8Rng::seed_from_u64(stream);
            let params = SynthParams {
                max_disp: cfg.max_disp,
                textureless: cfg.textureless,
                ground: cfg.ground,
            };
            let scene = render(cfg.width, cfg.height, &params, &mut rng);
            let name = format!("synthetic {}", first + i as u64);
            let sp = StereoParams::default();
            let (base, volumes) = if !keep_volumes {
                let base = match_pair(&scene.left, &scene.right, ndisp, &sp)?.disparity;
                (base, None)
            } else {
                let (matched, cv, aggregated) =
                    match_pair_keeping_volumes(&scene.left, &scene.right, ndisp, &sp)?;
                debug_assert_eq!((cv.offset, aggregated.offset), (0, 0));
                let curves = CostCurves {
                    ndisp,
                    raw: cv.data,
                    aggregated: aggregated.data,
                    paths: sp.paths,
                };
                (matched.disparity, Some(curves))
            };
            Ok(Sample {
                name,
                left: scene.left,
                gt: scene.disparity,
                repr: Representation::Disparity,
                base: Some(base),
                volumes,
                own: None,
            })
        })
        .collect()
}

/// A random signal: with probability `lidar` LiDAR-like rows ([`lidar_rows`], every k-th
/// row, k in 2..=7, a log-uniform 5–60 % of each), else as the CLI draws them: uniform
/// (log-uniform density) or scan lines. `lidar` = 0 draws exactly as recipe 2.
fn draw_signal(gt: &Map, lidar: f32, rng: &mut ChaCha8Rng) -> Result<SparseSignal> {
    if lidar > 0.0 && rng.random::<f32>() < lidar {
        let every = rng.random_range(2..8);
        let offset = rng.random_range(0..every);
        let fraction = (rng.random_range(0.05f64.ln()..0.6f64.ln())).exp();
        return lidar_rows(gt, every, offset, fraction, rng);
    }
    if rng.random::<f32>() < 0.75 {
        let density = (rng.random_range(0.003f64.ln()..0.2f64.ln())).exp();
        sample::uniform(gt, density, rng, "synthetic GT", 0)
    } else {
        let n = rng.random_range(4..20);
        sample::row_lines(gt, n, "synthetic GT")
    }
}

/// A LiDAR-like signal: rows `offset`, `offset + every`, … of `gt`, a `fraction` of each row's
/// pixels drawn at random. KITTI's LiDAR GT (and any uniform draw from it) has this shape: dense
/// along the scan rows, nothing between them.
fn lidar_rows(
    gt: &Map,
    every: usize,
    offset: usize,
    fraction: f64,
    rng: &mut ChaCha8Rng,
) -> Result<SparseSignal> {
    let mut rows = gt.clone();
    for y in (0..gt.height).filter(|y| y % every != offset % every) {
        for x in 0..gt.width {
            rows.set(x, y, f32::NAN);
        }
    }
    sample::uniform(&rows, fraction, rng, "synthetic GT rows", 0)
}

/// A step's window of the scene, pixels `[x0, x1) × [y0, y1)` (recipe 2).
#[derive(Clone, Copy, Debug)]
struct Window {
    x0: usize,
    y0: usize,
    x1: usize,
    y1: usize,
}

impl Window {
    fn contains(&self, x: usize, y: usize) -> bool {
        (self.x0..self.x1).contains(&x) && (self.y0..self.y1).contains(&y)
    }

    /// Whether the patch centred on `p` reaches into the window, so that every window pixel
    /// gets all the patches it would get at inference.
    fn feeds(&self, p: &SparsePoint, patch: usize) -> bool {
        let half = patch / 2;
        let (x, y) = (p.x as usize, p.y as usize);
        x + patch > self.x0 + half
            && x < self.x1 + half
            && y + patch > self.y0 + half
            && y < self.y1 + half
    }
}

/// A square window (clipped to the scene) whose expected number of feeding patches at this
/// density and sample rate is about `max_patches`: dense signals train on a small window with
/// every patch of it, as inference merges them; sparse ones on the whole scene.
fn draw_window(
    signal: &SparseSignal,
    rate: f64,
    patch: usize,
    max_patches: usize,
    rng: &mut ChaCha8Rng,
) -> Window {
    let (w, h) = (signal.width, signal.height);
    let per_px = (signal.points.len() as f64 / (w * h) as f64 * rate).max(1e-9);
    let side = ((0.9 * max_patches as f64 / per_px).sqrt() - patch as f64).max(4.0) as usize;
    let (sw, sh) = (side.min(w), side.min(h));
    let x0 = rng.random_range(0..=w - sw);
    let y0 = rng.random_range(0..=h - sh);
    Window {
        x0,
        y0,
        x1: x0 + sw,
        y1: y0 + sh,
    }
}

/// One held-out score, averaged over a set of held-out scenes: output guidance (Eq. 3) over
/// every non-source pixel with a GT and a D; on scenes without a D, G_exp alone over the pixels
/// S³ covers (`nearest` on the same pixels). Errors in units of τ ([`tolerance`]: px on
/// disparity scenes), "bad" = error > 3τ (bad-3 in disparity).
#[derive(Clone, Debug)]
pub struct ValRow {
    /// `synthetic`, or the real frames' dataset.
    pub set: String,
    pub signal: ValSignal,
    /// "px" when every scene of the set is in disparity, else "τ".
    pub unit: &'static str,
    /// Mean error with S³ (at [`validation_rate`]) and `nearest`.
    pub s3: f64,
    pub nearest: f64,
    /// The matcher alone, where the scenes have a D.
    pub matcher: Option<f64>,
    /// Bad (%) of S³ and `nearest`.
    pub s3_bad3: f64,
    pub nearest_bad3: f64,
    /// Share of the scored pixels (GT, not a source) that S³ covers on the scenes without a D
    /// (1 where every scene has one).
    pub coverage: f64,
}

impl std::fmt::Display for ValRow {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let u = self.unit;
        write!(
            f,
            "{} {}: s3 {:.3} {u} / {:.2} %, nearest {:.3} {u} / {:.2} %",
            self.set, self.signal, self.s3, self.s3_bad3, self.nearest, self.nearest_bad3
        )?;
        if let Some(m) = self.matcher {
            write!(f, ", matcher {m:.3} {u}")?;
        }
        if self.coverage < 1.0 {
            write!(f, ", S³ covers {:.1} %", 100.0 * self.coverage)?;
        }
        Ok(())
    }
}

/// A signal the held-out scenes are scored with.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ValSignal {
    /// Uniform at this density.
    Uniform(f64),
    /// [`lidar_rows`]: every `every`-th row, a `fraction` of each.
    Rows { every: usize, fraction: f64 },
}

impl std::fmt::Display for ValSignal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            ValSignal::Uniform(d) => write!(f, "{:.1} %", 100.0 * d),
            ValSignal::Rows { every, fraction } => {
                write!(f, "rows every {every} px at {:.0} %", 100.0 * fraction)
            }
        }
    }
}

/// The signals the held-out scenes are scored with: uniform 15 % and 2 %, and LiDAR-like rows
/// (every 4th row at 40 %, 10 % of the pixels, about KITTI's layout).
pub const VAL_SIGNALS: [ValSignal; 3] = [
    ValSignal::Uniform(0.15),
    ValSignal::Uniform(0.02),
    ValSignal::Rows {
        every: 4,
        fraction: 0.4,
    },
];

/// The sample rate held-out scores use: points models are made to expand every point (1),
/// patch models at theirs (the defaults of models without `superdense.sample_rate`).
fn validation_rate(net: &Model) -> f32 {
    match net {
        Model::Points(_) => crate::model::POINTS_SAMPLE_RATE,
        Model::Patches(_) => crate::model::PATCH_SAMPLE_RATE,
    }
}

/// Scores `net` on held-out scenes (see [`ValRow`]), one row per set and signal: the same
/// patches, merge (Eq. 1/2, the inference code's accumulator) and fusion as
/// `superdense run --expansion s3 --guidance output` (or `none` without a D).
pub fn validate(
    net: &Model,
    patch: usize,
    spec: &InputSpec,
    val: &[Sample],
) -> Result<Vec<ValRow>> {
    use crate::expand::aggregate::Accumulator;
    use crate::expand::s3::{add_patch, S3Params};
    use crate::expand::{make_expander, nearest, ExpandConfig};
    use crate::guide::output::fuse;
    // The CLI's default seed 0 (the rate is the model kind's: validation_rate).
    let cli = S3Params::default();
    let nearest = make_expander(nearest::ID, &ExpandConfig::default())?;
    let rate = validation_rate(net);
    let pp = patch * patch;
    let set_of = |s: &Sample| match s.name.split_once('/') {
        Some((set, _)) => set.to_string(),
        None => "synthetic".to_string(),
    };
    let mut sets: Vec<String> = Vec::new();
    for s in val {
        if !sets.contains(&set_of(s)) {
            sets.push(set_of(s));
        }
    }
    let mut rows = Vec::new();
    for set in &sets {
        let members: Vec<&Sample> = val.iter().filter(|s| set_of(s) == *set).collect();
        let all_disparity = members.iter().all(|s| s.repr == Representation::Disparity);
        let all_with_d = members.iter().all(|s| s.base.is_some());
        for &kind in &VAL_SIGNALS {
            // Sums of: S³ error, nearest error, matcher error, S³ bad, nearest bad, n, and the
            // pixels scored on scenes without D and the ones of those S³ covered.
            let mut sum = [0f64; 8];
            for (i, s) in members.iter().enumerate() {
                let gt = &s.gt;
                let mut rng = ChaCha8Rng::seed_from_u64(i as u64);
                let signal = match kind {
                    ValSignal::Uniform(d) => sample::uniform(gt, d, &mut rng, "held-out GT", 0)?,
                    ValSignal::Rows { every, fraction } => {
                        lidar_rows(gt, every, i % every, fraction, &mut rng)?
                    }
                };
                let chosen = crate::model::sample_points(signal.points.len(), rate, cli.seed);
                let centres: Vec<SparsePoint> = chosen.iter().map(|&k| signal.points[k]).collect();
                let (w, h) = (signal.width, signal.height);
                let mut acc = Accumulator::new(w, h);
                if !centres.is_empty() {
                    let conf = net.values(spec, patch, &s.left, &signal, &centres)?;
                    // A diverged network (NaN) is an error, not a score.
                    crate::model::check_confidences(
                        std::path::Path::new("the network being trained"),
                        "confidence",
                        &conf,
                        patch,
                    )?;
                    for (pt, cp) in centres.iter().zip(conf.chunks(pp)) {
                        add_patch(&mut acc, pt, cp, patch);
                    }
                }
                let expanded = acc.finish(&signal, centres.len());
                let nn = nearest.expand(&s.left, &signal)?;
                let (s3, nn) = match &s.base {
                    Some(d) => (fuse(&expanded, d)?, fuse(&nn, d)?),
                    None => (expanded.value, nn.value),
                };
                let source = signal.mask();
                for p in 0..w * h {
                    let t = gt.data[p];
                    if source[p] || !t.is_finite() {
                        continue;
                    }
                    let d = match &s.base {
                        Some(b) if !b.data[p].is_finite() => continue,
                        Some(b) => Some(b.data[p]),
                        None => {
                            sum[6] += 1.0;
                            // Matched coverage: the pixels both cover (nearest stops at
                            // its largest distance).
                            if !(s3.data[p].is_finite() && nn.data[p].is_finite()) {
                                continue;
                            }
                            sum[7] += 1.0;
                            None
                        }
                    };
                    let tau = tolerance(s.repr, t);
                    let (e3, en) = ((s3.data[p] - t).abs() / tau, (nn.data[p] - t).abs() / tau);
                    sum[0] += e3 as f64;
                    sum[1] += en as f64;
                    sum[2] += d.map_or(0.0, |d| ((d - t).abs() / tau) as f64);
                    sum[3] += (e3 > 3.0) as u8 as f64;
                    sum[4] += (en > 3.0) as u8 as f64;
                    sum[5] += 1.0;
                }
            }
            let n = sum[5].max(1.0);
            let with_d_n = (sum[5] - sum[7]).max(1.0);
            rows.push(ValRow {
                set: set.clone(),
                signal: kind,
                unit: if all_disparity { "px" } else { "τ" },
                s3: sum[0] / n,
                nearest: sum[1] / n,
                matcher: all_with_d.then_some(sum[2] / with_d_n),
                s3_bad3: 100.0 * sum[3] / n,
                nearest_bad3: 100.0 * sum[4] / n,
                coverage: if sum[6] > 0.0 { sum[7] / sum[6] } else { 1.0 },
            });
        }
    }
    Ok(rows)
}

/// One step's tensors and the plain numbers behind them.
struct Batch {
    /// The patch model's input (None for the points model, which reads the scene itself).
    x: Option<Tensor>,
    /// The expanded points.
    centres: Vec<SparsePoint>,
    /// Per patch pixel: its image pixel (or `hw` outside the image).
    pix: Vec<u32>,
    /// Per patch pixel: the centre's value.
    vals: Vec<f32>,
    k: usize,
}

fn build_batch(
    spec: &InputSpec,
    patch: usize,
    left: &RgbImage,
    signal: &SparseSignal,
    chosen: &[SparsePoint],
    with_patches: bool,
) -> Result<Batch> {
    let (w, h) = (signal.width, signal.height);
    let c = spec.channels.len();
    let pp = patch * patch;
    let x = if with_patches {
        let mut input = vec![0f32; chosen.len() * c * pp];
        extract_patches(
            spec,
            patch,
            left,
            &SparseLookup::new(signal),
            chosen,
            &mut input,
        );
        Some(Tensor::from_vec(input, (chosen.len(), c, patch, patch), &Device::Cpu).map_err(ce)?)
    } else {
        None
    };
    let mut pix = Vec::with_capacity(chosen.len() * pp);
    let mut vals = Vec::with_capacity(chosen.len() * pp);
    for p in chosen {
        for i in 0..patch {
            for j in 0..patch {
                let q = crate::model::patch_pixel(p, i, j, patch, w, h).unwrap_or(w * h);
                pix.push(q as u32);
                vals.push(p.value);
            }
        }
    }
    Ok(Batch {
        x,
        centres: chosen.to_vec(),
        pix,
        vals,
        k: chosen.len(),
    })
}

/// The loss of one step, and its parts for the log.
struct Losses {
    total: Tensor,
    /// L_sup (τ units), on steps whose scene has a D.
    sup: Option<f32>,
    /// The matcher's error on the same pixels.
    base_err: Option<f32>,
    /// Mean |G_exp − D*| (τ units) over the loss pixels.
    g_err: f32,
    /// The correctness term's BCE, when it is on.
    bce: Option<f32>,
    /// Mean C (Eq. 2) over the same pixels: near 0 means the net stopped trusting any patch.
    mean_c: f32,
    /// The GSM term's numbers, when it is on.
    gsm: Option<GsmLog>,
}

/// The GSM term of one step, for the log.
#[derive(Clone, Copy, Debug, Default)]
struct GsmLog {
    /// Mean negative log-likelihood of D* (nats).
    nll: f32,
    /// Mean |soft-argmin − D*| of the modulated curves, and of the unmodulated ones (px).
    err: f32,
    err_unguided: f32,
}

/// The temperature grid [`fit_temperature`] searches (cost units).
const TEMPERATURES: [f32; 7] = [1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0];

/// The temperature T of the GSM term's softmax over −cost/T: the one under which the matcher's
/// own per-path SGM costs give D* the highest mean log-likelihood on (at most 16 of) the
/// training scenes, over [`TEMPERATURES`]. The term then reads the aggregated costs as beliefs
/// as sharp as the matcher's errors warrant.
fn fit_temperature(samples: &[Sample]) -> candle_core::Result<f32> {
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
fn gsm_terms(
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
fn losses(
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
fn correctness_targets(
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
struct Sums {
    steps: usize,
    with_d: usize,
    sup: f64,
    base: f64,
    g: f64,
    bce: f64,
    bce_steps: usize,
    c: f64,
    max_norm: f32,
    gsm: [f64; 3],
    gsm_steps: usize,
}

impl Sums {
    fn add(&mut self, l: &Losses, norm: f32) {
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

    fn means(&self) -> StepLoss {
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
fn percent(share: f32) -> String {
    let p = (share as f64 * 1e4).round() / 100.0;
    format!("{p}")
}

/// The global L2 norm of the gradients of `vars`.
fn grad_norm(grads: &candle_core::backprop::GradStore, vars: &[Var]) -> candle_core::Result<f32> {
    let mut sum = 0f32;
    for v in vars {
        if let Some(g) = grads.get(v.as_tensor()) {
            sum += g.sqr()?.sum_all()?.to_scalar::<f32>()?;
        }
    }
    Ok(sum.sqrt())
}

/// Trains, writes the ONNX model to `cfg.out` (atomically) and returns its bytes.
pub fn train(cfg: &TrainConfig, log: impl FnMut(&StepLog)) -> Result<Vec<u8>> {
    let own = super::data::own_scenes(&cfg.self_supervised, cfg.seed)?;
    train_on(cfg, &own, &Control::default(), log)
}

/// [`train`] with the self-supervised scenes already loaded (`cfg.self_supervised` is not
/// read; the app fits to the scene it shows), counting steps on `control` and stopping with
/// [`Error::Cancelled`] when it is cancelled (nothing is written then).
pub fn train_on(
    cfg: &TrainConfig,
    own: &[super::data::OwnScene],
    control: &Control,
    mut log: impl FnMut(&StepLog),
) -> Result<Vec<u8>> {
    cfg.validate()?;
    let t0 = Instant::now();
    // The start: seeded weights, or a model's (fine-tuning), which also fixes the size, P and
    // the inputs.
    let (net, patch, spec, init_name) = match &cfg.init {
        None => {
            let spec = InputSpec {
                channels: cfg.channels.clone(),
                ..InputSpec::default()
            };
            let net = if cfg.points {
                let arch = super::arch::EncHead {
                    features: cfg.arch.base,
                    relative: cfg.relative,
                };
                Model::Points(super::points::PointsNet::seeded(arch, cfg.seed)?)
            } else {
                let arch = Arch {
                    base: cfg.arch.base,
                    in_channels: spec.channels.len(),
                };
                Model::Patches(init_net(arch, cfg.seed)?)
            };
            (net, cfg.patch, spec, None)
        }
        Some(init) => {
            let (path, bytes) = init_bytes(init)?;
            let (arch, patch, spec, weights) = super::onnx::read_weights(&path, &bytes)?;
            let net = Model::from_weights(arch, &weights)?;
            (net, patch, spec, Some(path.display().to_string()))
        }
    };
    let with_patches = matches!(net, Model::Patches(_));
    let samples = make_samples(cfg)?;
    let val = make_val_samples(cfg)?;
    let real = super::data::real_samples(&cfg.real, &cfg.val_frames)?;
    let mut pool: Vec<Sample> = real.train;
    for o in own {
        pool.push(o.to_sample()?);
    }
    if samples.is_empty() && pool.is_empty() {
        return Err(Error::input(
            "train",
            "nothing to train on: --scenes 0 needs --real or --self-supervised scenes",
        ));
    }
    let gsm_temp = if cfg.gsm_loss > 0.0 {
        fit_temperature(&samples).map_err(ce)?
    } else {
        0.0
    };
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
    let mut sums = Sums::default();
    let vars = net.vars();
    let mut done = 0;
    // The schedule's clock starts after scene generation, so that a run which finishes its steps
    // inside the time limit follows the step count alone and repeats bit for bit (it used to
    // follow the clock for the first ~90 steps, while the generation time dominated it).
    let t_steps = Instant::now();
    let step_budget = (cfg.max_minutes * 60.0 - t0.elapsed().as_secs_f64()).max(1e-9);
    let scored = |net: &Model| -> Result<Vec<ValRow>> {
        let mut rows = validate(net, patch, &spec, &val)?;
        rows.extend(validate(net, patch, &spec, &real.val)?);
        Ok(rows)
    };
    control.set_total(cfg.steps);
    for step in 0..cfg.steps {
        if t0.elapsed().as_secs_f64() > cfg.max_minutes * 60.0 {
            break;
        }
        control.check()?;
        control.advance(1);
        // Without real frames no extra number is drawn, so synthetic-only runs repeat the
        // earlier recipes' streams.
        let s = if pool.is_empty() {
            &samples[rng.random_range(0..samples.len())]
        } else if samples.is_empty() || rng.random::<f32>() < cfg.real_share {
            &pool[rng.random_range(0..pool.len())]
        } else {
            &samples[rng.random_range(0..samples.len())]
        };
        let (signal, targets) = match &s.own {
            None => (draw_signal(&s.gt, cfg.lidar, &mut rng)?, None),
            Some(own) => {
                let (kept, held) = super::data::hold_out(own, cfg.holdout, &mut rng);
                (kept, Some(held))
            }
        };
        let gt = targets.as_ref().unwrap_or(&s.gt);
        if signal.points.is_empty() {
            continue;
        }
        // The sample rate: a random fraction of the points is expanded, at most max_patches.
        let rate: f64 = match cfg.step_rate {
            Some(r) => r,
            None if cfg.window => rng.random_range(0.1..1.0),
            None => rng.random_range(0.1..0.6),
        };
        let region = cfg
            .window
            .then(|| draw_window(&signal, rate, patch, cfg.max_patches, &mut rng));
        let mut chosen: Vec<SparsePoint> = signal
            .points
            .iter()
            .filter(|p| region.is_none_or(|r| r.feeds(p, patch)))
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
        let batch = build_batch(&spec, patch, &s.left, &signal, &chosen, with_patches)?;
        debug_assert_eq!(batch.k, chosen.len());
        let Some(l) = losses(
            &net, &spec, patch, cfg, s, gt, &signal, &batch, region, gsm_temp,
        )
        .map_err(ce)?
        else {
            continue;
        };
        let total = l.total.to_scalar::<f32>().map_err(ce)?;
        if !total.is_finite() {
            return Err(Error::input(
                "training",
                format!(
                    "the loss became {total} at step {} (scene {})",
                    step + 1,
                    s.name
                ),
            ));
        }
        if cfg.cosine {
            let progress = (step as f64 / cfg.steps as f64)
                .max(t_steps.elapsed().as_secs_f64() / step_budget)
                .min(1.0);
            opt.set_learning_rate(cfg.lr * 0.5 * (1.0 + (std::f64::consts::PI * progress).cos()));
        }
        let mut grads = l.total.backward().map_err(ce)?;
        let norm = grad_norm(&grads, &vars).map_err(ce)?;
        if cfg.clip > 0.0 && norm as f64 > cfg.clip {
            let scale = cfg.clip / norm as f64;
            for v in &vars {
                if let Some(g) = grads.remove(v.as_tensor()) {
                    grads.insert(v.as_tensor(), (g * scale).map_err(ce)?);
                }
            }
        }
        opt.step(&grads).map_err(ce)?;
        sums.add(&l, norm);
        done = step + 1;
        if sums.steps == 50 || done == cfg.steps {
            let score = cfg.val_every > 0 && done % cfg.val_every < 50 && done >= cfg.val_every;
            log(&StepLog {
                step: done,
                seconds: t0.elapsed().as_secs_f64(),
                loss: Some(sums.means()),
                val: if score && done != cfg.steps {
                    scored(&net)?
                } else {
                    Vec::new()
                },
            });
            sums = Sums::default();
        }
    }
    let final_val = scored(&net)?;
    log(&StepLog {
        step: done,
        seconds: t0.elapsed().as_secs_f64(),
        loss: None,
        val: final_val.clone(),
    });
    let clipped = if cfg.clip > 0.0 {
        format!(", global gradient norm clipped to {}", cfg.clip)
    } else {
        String::new()
    };
    let mut record = vec![
        (
            meta::TRAINING_DATA,
            format!(
                "{} synthetic layered stereo scenes {}x{} (superdense::learn::synth, max disparity {}, \
                 {} % nearly textureless layers, {} % with a ground plane), D from the superdense \
                 matcher; signals {}uniform 0.3-20 % or 4-19 scan lines of the exact GT",
                cfg.scenes,
                cfg.width,
                cfg.height,
                cfg.max_disp,
                percent(cfg.textureless),
                percent(cfg.ground),
                if cfg.lidar > 0.0 {
                    format!(
                        "{} % LiDAR-like (every 2nd-7th row, 5-60 % of each), else ",
                        percent(cfg.lidar)
                    )
                } else {
                    String::new()
                }
            ),
        ),
        (
            meta::RECIPE,
            if cfg.window {
                format!(
                    "superdense-train/{}: Adam lr {}{}, up to {} patches per step from one window of \
                     the scene sized to inference's patch overlap, loss inside the window, sample \
                     rate {}, P = {}, {}{}",
                    if cfg.bce > 0.0 || !cfg.real.is_empty() || !cfg.self_supervised.is_empty() {
                        5
                    } else if cfg.gsm_loss > 0.0 {
                        4
                    } else if cfg.ground > 0.0 || cfg.lidar > 0.0 || cfg.clip > 0.0 {
                        3
                    } else {
                        2
                    },
                    cfg.lr,
                    if cfg.cosine { " with cosine decay to 0" } else { "" },
                    cfg.max_patches,
                    cfg.step_rate.map_or("U(0.1, 1.0)".to_string(), |r| r.to_string()),
                    patch,
                    if cfg.init.is_some() { "weights of the fine-tuned model" } else { "seeded init" },
                    clipped
                )
            } else {
                format!(
                    "superdense-train/1: Adam lr {}, up to {} patches per step, sample rate U(0.1, 0.6), \
                     P = {}, seeded init{}",
                    cfg.lr, cfg.max_patches, patch, clipped
                )
            },
        ),
        (
            meta::LOSS,
            format!(
                "|D_out - D*| (Eq. 3) + {}·C_detached·|D* - G_exp| + {}·C (Eq. 4-5){}",
                cfg.lambda1,
                cfg.lambda2,
                if cfg.gsm_loss > 0.0 {
                    format!(
                        " + {}·NLL of D* under the per-path SGM cost curve with the pixel's raw \
                         cost modulated by Eq. 7 (h {}, w {}), softmax temperature {} (fitted)",
                        cfg.gsm_loss,
                        GsmParams::default().height,
                        GsmParams::default().width,
                        gsm_temp
                    )
                } else {
                    String::new()
                }
            ),
        ),
        (meta::COMMAND, cfg.command.clone()),
        (meta::SEED, cfg.seed.to_string()),
        (meta::STEPS, done.to_string()),
        (
            meta::VALIDATION,
            format!(
                "{} held-out synthetic scenes{}, output guidance (G_exp alone without a D), sample \
                 rate {} %: {}",
                cfg.val_scenes,
                if real.val_names.is_empty() {
                    String::new()
                } else {
                    format!(" and the real validation frames {}", real.val_names.join(", "))
                },
                percent(validation_rate(&net)),
                final_val
                    .iter()
                    .map(|r| r.to_string())
                    .collect::<Vec<_>>()
                    .join("; ")
            ),
        ),
    ];
    // What beyond the synthetic scenes trained it, and how the real frames were split.
    if let Some((_, data)) = record.iter_mut().find(|(k, _)| *k == meta::TRAINING_DATA) {
        if samples.is_empty() {
            *data = "no synthetic scenes".into();
        }
        if !real.train_names.is_empty() {
            data.push_str(&format!(
                "; real frames ({} % of the steps when mixed): {}, signals drawn from their GT \
                 as above, D from the superdense matcher where a right image exists",
                percent(cfg.real_share),
                real.train_names.join(", ")
            ));
        }
        if !own.is_empty() {
            data.push_str(&format!(
                "; self-supervised scenes (no GT): {}; each step {} % of a scene's points held \
                 out as the targets of the rest, 10 % kept apart for evaluation (seed {})",
                own.iter()
                    .map(|o| o.name.clone())
                    .collect::<Vec<_>>()
                    .join(", "),
                percent(cfg.holdout),
                cfg.seed
            ));
        }
    }
    if !cfg.real.is_empty() {
        record.push((
            meta::SPLIT,
            format!(
                "train: {}; validation: {}",
                real.train_names.join(", "),
                if real.val_names.is_empty() {
                    "none".to_string()
                } else {
                    real.val_names.join(", ")
                }
            ),
        ));
    }
    if let Some(name) = init_name {
        record.push((meta::FINE_TUNED_FROM, name));
    }
    if cfg.bce > 0.0 {
        if let Some((_, loss)) = record.iter_mut().find(|(k, _)| *k == meta::LOSS) {
            loss.push_str(&format!(
                " + {}·BCE(C_k, |d_k - D*| <= tau) over every patch pixel (tau: 1 px, or 5 % of \
                 depth; every error in units of tau)",
                cfg.bce
            ));
        }
    }
    let bytes = net.bytes(&spec, patch, &record)?;
    crate::io::write_atomic(&cfg.out, &bytes)?;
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

#[cfg(test)]
mod tests {
    use super::*;

    fn points(w: usize, h: usize, step: usize) -> SparseSignal {
        let mut m = Map::filled(w, h, f32::NAN);
        for y in (0..h).step_by(step) {
            for x in (0..w).step_by(step) {
                m.data[y * w + x] = 10.0;
            }
        }
        SparseSignal::from_map(&m, "test")
    }

    #[test]
    fn a_window_is_fed_by_exactly_the_patches_that_reach_into_it() {
        let signal = points(60, 40, 3);
        let patch = 16;
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for _ in 0..20 {
            let win = draw_window(&signal, 0.5, patch, 40, &mut rng);
            assert!(win.x1 <= 60 && win.y1 <= 40 && win.x0 < win.x1 && win.y0 < win.y1);
            for p in &signal.points {
                let reaches = (0..patch).any(|i| {
                    (0..patch).any(|j| {
                        crate::model::patch_pixel(p, i, j, patch, 60, 40)
                            .is_some_and(|q| win.contains(q % 60, q / 60))
                    })
                });
                assert_eq!(win.feeds(p, patch), reaches, "{p:?} {win:?}");
            }
        }
    }

    #[test]
    fn shares_print_as_plain_percentages() {
        assert_eq!(percent(0.3), "30");
        assert_eq!(percent(0.1), "10");
        assert_eq!(percent(0.125), "12.5");
        assert_eq!(percent(0.0), "0");
    }

    #[test]
    fn the_gradient_norm_is_global_over_every_variable() {
        let a = Var::from_slice(&[3f32, 4.0], 2, &Device::Cpu).unwrap();
        let b = Var::from_slice(&[1f32], 1, &Device::Cpu).unwrap();
        // d/da of 0.5·|a|² is a = (3, 4); d/db of 12·b is 12: norm √(9 + 16 + 144) = 13.
        let loss = ((a.as_tensor().sqr().unwrap().sum_all().unwrap() * 0.5).unwrap()
            + (b.as_tensor().sum_all().unwrap() * 12.0).unwrap())
        .unwrap();
        let grads = loss.backward().unwrap();
        let norm = grad_norm(&grads, &[a, b]).unwrap();
        assert!((norm - 13.0).abs() < 1e-5, "{norm}");
    }

    #[test]
    fn lidar_rows_keep_only_their_rows() {
        let gt = Map::filled(50, 30, 7.0);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let s = lidar_rows(&gt, 4, 1, 0.5, &mut rng).unwrap();
        assert!(s.points.iter().all(|p| p.y % 4 == 1 && p.value == 7.0));
        // Rows 1, 5, …, 29: 8 rows of 50 px, half of them.
        let n = s.points.len() as f64;
        assert!((n - 200.0).abs() < 40.0, "{n} points");
        let rows: std::collections::BTreeSet<u32> = s.points.iter().map(|p| p.y).collect();
        assert_eq!(rows.len(), 8);
    }

    #[test]
    fn the_window_shrinks_as_the_signal_gets_denser() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let dense = draw_window(&points(192, 144, 2), 1.0, 16, 256, &mut rng);
        let sparse = draw_window(&points(192, 144, 24), 1.0, 16, 256, &mut rng);
        let side = |w: Window| (w.x1 - w.x0).max(w.y1 - w.y0);
        // 25 % density at rate 1: √(0.9·256 / 0.25) − 16 ≈ 14 px; 0.17 %: the whole scene.
        assert!(side(dense) < 20, "{dense:?}");
        assert_eq!((sparse.x1 - sparse.x0, sparse.y1 - sparse.y0), (192, 144));
    }

    /// A small valid configuration.
    fn small_config() -> TrainConfig {
        TrainConfig {
            points: false,
            relative: false,
            arch: Arch {
                base: 4,
                in_channels: 6,
            },
            patch: 16,
            steps: 1,
            max_minutes: 1.0,
            max_patches: 16,
            lr: 1e-3,
            lambda1: 5.0,
            lambda2: 0.0,
            seed: 0,
            scenes: 1,
            width: 96,
            height: 64,
            max_disp: 16.0,
            textureless: 0.1,
            ground: 0.5,
            lidar: 0.3,
            clip: 0.0,
            cosine: true,
            out: PathBuf::from("unused.onnx"),
            command: String::new(),
            window: true,
            val_scenes: 2,
            val_every: 0,
            gsm_loss: 0.0,
            real: Vec::new(),
            val_frames: Vec::new(),
            real_share: 0.5,
            self_supervised: Vec::new(),
            holdout: 0.2,
            step_rate: None,
            bce: 0.0,
            init: None,
            channels: InputSpec::default().channels,
        }
    }

    #[test]
    fn bad_shares_and_clip_values_are_refused_by_flag() {
        assert!(small_config().validate().is_ok());
        for (flag, cfg) in [
            (
                "--ground",
                TrainConfig {
                    ground: 1.5,
                    ..small_config()
                },
            ),
            (
                "--lidar",
                TrainConfig {
                    lidar: -0.1,
                    ..small_config()
                },
            ),
            (
                "--clip",
                TrainConfig {
                    clip: -1.0,
                    ..small_config()
                },
            ),
            (
                "--clip",
                TrainConfig {
                    clip: f64::NAN,
                    ..small_config()
                },
            ),
            (
                "--gsm-loss",
                TrainConfig {
                    gsm_loss: -0.1,
                    ..small_config()
                },
            ),
            (
                "--holdout",
                TrainConfig {
                    holdout: 1.0,
                    ..small_config()
                },
            ),
            (
                "--step-rate",
                TrainConfig {
                    step_rate: Some(0.0),
                    ..small_config()
                },
            ),
            (
                "--real-share",
                TrainConfig {
                    real_share: 2.0,
                    ..small_config()
                },
            ),
            (
                "--bce",
                TrainConfig {
                    bce: f64::INFINITY,
                    ..small_config()
                },
            ),
            (
                "--channels",
                TrainConfig {
                    channels: vec![crate::model::Channel::R, crate::model::Channel::R],
                    ..small_config()
                },
            ),
            (
                "--val-frames",
                TrainConfig {
                    val_frames: vec!["teddy".into()],
                    ..small_config()
                },
            ),
        ] {
            // The core names the setting by its id; the CLI shows it as the flag.
            let e = cfg.validate().unwrap_err().to_string();
            let id = flag.trim_start_matches("--").replace('-', "_");
            assert!(e.starts_with(&format!("{id}:")), "{flag}: {e}");
        }
    }

    /// Two pixels of a 16-disparity volume with D* = 5: the matcher's curve is right at the
    /// first (minimum at 5) and wrong at the second (minimum at 11).
    fn two_pixel_curves() -> CostCurves {
        let nd = 16;
        let curve = |min: usize| -> Vec<u8> {
            (0..nd)
                .map(|d: usize| (60 + 12 * d.abs_diff(min)).min(250) as u8)
                .collect()
        };
        let raw: Vec<u8> = [curve(5), curve(11)].concat();
        CostCurves {
            ndisp: nd,
            aggregated: raw.iter().map(|&r| 8 * r as u16).collect(),
            raw,
            paths: 8,
        }
    }

    /// dNLL/dC per pixel, and the step's log, for hints `g` and confidences `c`.
    fn gsm_gradient(g: [f32; 2], c: [f32; 2]) -> (Vec<f32>, GsmLog) {
        let v = two_pixel_curves();
        let dev = Device::Cpu;
        let c = Var::from_vec(c.to_vec(), 2, &dev).unwrap();
        let g = Tensor::from_vec(g.to_vec(), 2, &dev).unwrap();
        let (nll, log) = gsm_terms(
            &v,
            &g,
            c.as_tensor(),
            &[0, 1],
            &[5.0, 5.0],
            8.0,
            &GsmParams::default(),
        )
        .unwrap();
        let grads = nll.backward().unwrap();
        let dc = grads.get(c.as_tensor()).unwrap().to_vec1::<f32>().unwrap();
        (dc, log)
    }

    #[test]
    fn the_gsm_term_wants_confidence_only_in_a_hint_near_the_truth() {
        // A right hint where the matcher is wrong: more C is better. A wrong hint where the
        // matcher is right: less C is better.
        let (dc, _) = gsm_gradient([5.0, 11.0], [0.1, 0.1]);
        assert!(dc[0] < 0.0 && dc[1] > 0.0, "{dc:?}");
        // Swapped hints: the first pixel's matcher is right and its hint 6 px off.
        let (dc, _) = gsm_gradient([11.0, 5.0], [0.1, 0.1]);
        assert!(dc[0] > 0.0 && dc[1] < 0.0, "{dc:?}");
        // At C = 0 nothing is modulated; a confident right hint moves the soft-argmin to it.
        let (_, log) = gsm_gradient([5.0, 5.0], [0.0, 0.0]);
        assert!((log.err - log.err_unguided).abs() < 1e-6, "{log:?}");
        assert!(log.err_unguided > 1.0, "{log:?}");
        let (_, log) = gsm_gradient([5.0, 5.0], [0.9, 0.9]);
        assert!(log.err < 0.05, "{log:?}");
    }

    #[test]
    fn kept_volumes_give_the_matchers_own_disparity_and_fit_a_temperature() {
        let cfg = TrainConfig {
            gsm_loss: 0.1,
            ..small_config()
        };
        let kept = make_samples(&cfg).unwrap();
        let plain = make_samples(&small_config()).unwrap();
        assert!(plain[0].volumes.is_none());
        let v = kept[0].volumes.as_ref().unwrap();
        let hw = cfg.width * cfg.height;
        assert_eq!(
            (v.raw.len(), v.aggregated.len()),
            (hw * v.ndisp, hw * v.ndisp)
        );
        let (a, b) = (
            &kept[0].base.as_ref().unwrap().data,
            &plain[0].base.as_ref().unwrap().data,
        );
        assert!(a
            .iter()
            .zip(b)
            .all(|(x, y)| x == y || (x.is_nan() && y.is_nan())));
        // The matcher errs on these scenes, so its curves are read as soft beliefs ...
        let t = fit_temperature(&kept).unwrap();
        assert!(t > TEMPERATURES[0], "{t}");
        // ... and as sharp ones where D* is exactly each curve's minimum.
        let mut perfect = kept;
        let s = &mut perfect[0];
        let v = s.volumes.as_ref().unwrap();
        for (p, d) in s.gt.data.iter_mut().enumerate() {
            let curve = &v.aggregated[p * v.ndisp..(p + 1) * v.ndisp];
            let k = (0..v.ndisp).min_by_key(|&k| curve[k]).unwrap();
            *d = k as f32;
        }
        assert_eq!(fit_temperature(&perfect).unwrap(), TEMPERATURES[0]);
    }

    #[test]
    fn held_out_scores_fall_back_to_the_matcher_when_nothing_is_trusted() {
        let cfg = small_config();
        let val = make_val_samples(&cfg).unwrap();
        let net = init_net(
            Arch {
                base: 4,
                in_channels: 6,
            },
            0,
        )
        .unwrap();
        // The head's bias at −40: C ≈ 0 everywhere, so D_out is the matcher's D.
        let head = net.convs.last().unwrap();
        head.b
            .set(&Tensor::full(-40f32, (1, 1), &Device::Cpu).unwrap())
            .unwrap();
        let net = Model::Patches(net);
        let rows = validate(&net, 16, &InputSpec::default(), &val).unwrap();
        assert_eq!(rows.len(), VAL_SIGNALS.len());
        for r in &rows {
            let m = r.matcher.unwrap();
            assert!(m > 0.0 && r.nearest.is_finite(), "{r}");
            assert!((r.s3 - m).abs() < 1e-4, "{r}");
            assert_eq!(
                (r.set.as_str(), r.unit, r.coverage),
                ("synthetic", "px", 1.0)
            );
        }
        // An untrusting S³ is not the nearest fill.
        assert!(rows.iter().any(|r| (r.s3 - r.nearest).abs() > 1e-3));
    }

    #[test]
    fn weights_round_trip_through_a_model_file() {
        let net = init_net(
            Arch {
                base: 4,
                in_channels: 6,
            },
            7,
        )
        .unwrap();
        let w = weights_of(&net).unwrap();
        let spec = InputSpec::default();
        let bytes = super::super::onnx::model_bytes(&net.arch(), &w, &spec, 16, &[]).unwrap();
        let path = std::path::Path::new("m.onnx");
        let (arch, patch, read_spec, read) =
            super::super::onnx::read_weights(path, &bytes).unwrap();
        assert_eq!(
            (arch, patch, read_spec),
            (super::super::onnx::Network::Unet(net.arch()), 16, spec)
        );
        let super::super::onnx::Network::Unet(arch) = arch else {
            unreachable!()
        };
        for (k, v) in &w {
            assert_eq!(read.get(k), Some(v), "{k}");
        }
        let again = net_from_weights(arch, &read).unwrap();
        let x: Vec<f32> = (0..2 * 6 * 16 * 16)
            .map(|i| ((i * 37 % 101) as f32) / 50.0 - 1.0)
            .collect();
        let (a, b) = (
            forward_values(&net, x.clone(), [2, 6, 16, 16]).unwrap(),
            forward_values(&again, x, [2, 6, 16, 16]).unwrap(),
        );
        assert_eq!(a, b);
    }

    #[test]
    fn the_builtin_model_is_a_start_and_a_cut_file_is_refused_by_name() {
        let (path, bytes) = init_bytes(&Init::Builtin).unwrap();
        let (arch, patch, _, w) = super::super::onnx::read_weights(&path, &bytes).unwrap();
        let super::super::onnx::Network::Points(head) = arch else {
            panic!("the built-in model is a points model")
        };
        assert_eq!((head.features, patch), (4, 16));
        super::super::points::PointsNet::from_weights(head, &w).unwrap();
        let cut = std::path::Path::new("cut.onnx");
        let err = super::super::onnx::read_weights(cut, &bytes[..bytes.len() / 2]).unwrap_err();
        assert!(err.to_string().contains("cut.onnx"), "{err}");
        let missing = init_bytes(&Init::File("no/such.onnx".into())).unwrap_err();
        assert!(missing.to_string().contains("no/such.onnx"), "{missing}");
    }

    #[test]
    fn correctness_targets_stop_at_a_depth_edge() {
        // 10 px left of x = 8, 20 px from there on; an 8×8 patch of value 10 centred on
        // (6, 8) covers x = 2..=9, so its last two columns cross the edge.
        let (w, h) = (16, 16);
        let mut gt = Map::filled(w, h, 10.0);
        for y in 0..h {
            for x in 8..w {
                gt.set(x, y, 20.0);
            }
        }
        let p = SparsePoint {
            x: 6,
            y: 8,
            value: 10.0,
        };
        let signal = SparseSignal {
            width: w,
            height: h,
            points: vec![p],
            source: "test".into(),
        };
        let left = RgbImage::new(w as u32, h as u32);
        let batch = build_batch(&InputSpec::default(), 8, &left, &signal, &[p], true).unwrap();
        let source = signal.mask();
        let (idx, t) = correctness_targets(&batch, &gt, Representation::Disparity, &source, None);
        // Every patch pixel but the source.
        assert_eq!(idx.len(), 63);
        for (&f, &y) in idx.iter().zip(&t) {
            let q = batch.pix[f as usize] as usize;
            assert_eq!(y, if q % w < 8 { 1.0 } else { 0.0 }, "pixel {q}");
        }
        assert_eq!(t.iter().filter(|&&y| y == 0.0).count(), 16);
        // A window keeps only its own pixels; depth is within 5 %: 10 vs 10.4 holds, 11 not.
        let r = Window {
            x0: 0,
            y0: 0,
            x1: 4,
            y1: 16,
        };
        let (idx, _) =
            correctness_targets(&batch, &gt, Representation::Disparity, &source, Some(r));
        assert_eq!(idx.len(), 2 * 8);
        let near = Map::filled(w, h, 10.4);
        let (_, t) = correctness_targets(&batch, &near, Representation::Depth, &source, None);
        assert!(t.iter().all(|&y| y == 1.0));
        let far = Map::filled(w, h, 11.0);
        let (_, t) = correctness_targets(&batch, &far, Representation::Depth, &source, None);
        assert!(t.iter().all(|&y| y == 0.0));
    }
}
