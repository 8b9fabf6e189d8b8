//! A training run's settings: the recipe switches, the model it starts from and the
//! presets (`TrainConfig::fit` and the defaults), all recorded in the model's metadata.

use std::path::PathBuf;

use crate::learn::arch::Arch;
use crate::model::InputSpec;
use crate::{Error, Result};

/// Every setting of a training run (all recorded in the model's metadata).
#[derive(Clone, Debug, PartialEq)]
pub struct TrainConfig {
    /// The U-Net's size (`base`); with `points`, the points model's feature channels k.
    pub arch: Arch,
    /// Train the points model ([`crate::learn::arch::EncHead`], contract 2: an encoder over the whole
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
        .and_then(|(path, bytes)| crate::learn::onnx::read_weights(&path, &bytes))
        .map(|(network, ..)| network);
    match kind {
        Ok(crate::learn::onnx::Network::Points(_)) => 0.0,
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
    /// Refuses a setting out of its range, naming the flag. One function, not several: a flat
    /// list of independent checks, one per setting.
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
        let want = crate::learn::arch::EncHead {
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

/// The file name and bytes a fine-tuning run starts from.
pub(crate) fn init_bytes(init: &Init) -> Result<(PathBuf, Vec<u8>)> {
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
