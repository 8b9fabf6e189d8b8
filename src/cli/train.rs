//! `superdense train`: the S³ recipe (feature `train`).

use super::args::parse_window;
use super::*;

#[derive(Args, Debug, Clone)]
pub struct TrainArgs {
    /// The ONNX file to write.
    #[arg(long)]
    pub out: PathBuf,
    /// The network: `unet2`, the patch U-Net (contract 1), or `enchead`, the points model
    /// (contract 2: an encoder once per image and a light per-point head, for sample rate 1),
    /// or `enchead-rel`, the points model whose head also weighs a patch down where another
    /// point is nearer than its centre (channel nearest_distance).
    #[arg(long, default_value = "unet2", value_parser = ["unet2", "enchead", "enchead-rel"])]
    pub arch: String,
    /// Channels at full resolution (4: the built-in default model; 8 and 16: the larger ones);
    /// with `--arch enchead`, the encoder's feature channels k.
    #[arg(long, default_value_t = 4)]
    pub base: usize,
    /// Patch side P (a multiple of 4).
    #[arg(long, default_value_t = 16)]
    pub patch: usize,
    #[arg(long, default_value_t = 3000)]
    pub steps: usize,
    /// Stop after this many minutes even if --steps are not done (the steps done are recorded).
    #[arg(long, default_value_t = 30.0)]
    pub max_minutes: f64,
    /// At most this many expanded points per step.
    #[arg(long, default_value_t = 256)]
    pub max_patches: usize,
    #[arg(long, default_value_t = 1e-3)]
    pub lr: f64,
    /// λ1 of L_S3 (Eq. 5): weight of G_exp's own error (trains the relative confidences).
    #[arg(long, default_value_t = 5.0)]
    pub lambda1: f64,
    /// λ2 of L_S3 (Eq. 5), px per unit of C: C stays high only where G_exp helps by more.
    /// 0 by default: the paper needs it against excessive confidence while its backbone is
    /// pretrained; here D is a fixed matcher, and any λ2 > 0 tipped the net into C ≡ 0.
    #[arg(long, default_value_t = 0.0)]
    pub lambda2: f64,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Synthetic scenes generated and drawn from.
    #[arg(long, default_value_t = 400)]
    pub scenes: usize,
    /// Synthetic scene size, WxH.
    #[arg(long, default_value = "192x144", value_parser = parse_window)]
    pub size: (usize, usize),
    /// Largest synthetic disparity, px.
    #[arg(long, default_value_t = 24.0)]
    pub max_disp: f32,
    /// Share of nearly textureless layers in the synthetic scenes.
    #[arg(long, default_value_t = 0.1)]
    pub textureless: f32,
    /// Share of the synthetic scenes with a road-like ground plane (recipe 2: --ground 0
    /// --lidar 0 --clip 0).
    #[arg(long, default_value_t = 0.5)]
    pub ground: f32,
    /// Share of the steps with a LiDAR-like signal: every k-th row (k in 2..=7), 5–60 % of each.
    #[arg(long, default_value_t = 0.3)]
    pub lidar: f32,
    /// Clip the global gradient norm to this (0: off, as recipes 1 and 2). The norm is 2–5 on
    /// most steps with spikes of 30–50; unclipped, one tipped recipe 3's first run to C ≡ 0.
    #[arg(long, default_value_t = 5.0)]
    pub clip: f64,
    /// Keep the learning rate constant (no cosine decay to 0 over the run).
    #[arg(long)]
    pub constant_lr: bool,
    /// Recipe 1: draw each step's patches from the whole scene (at most --max-patches), not
    /// from a window where they overlap as densely as at inference (recipe 2, the default).
    #[arg(long)]
    pub no_window: bool,
    /// Held-out synthetic scenes scored during and after training.
    #[arg(long, default_value_t = 8)]
    pub val_scenes: usize,
    /// Score the held-out scenes every this many steps (0: only at the end).
    #[arg(long, default_value_t = 1000)]
    pub val_every: usize,
    /// Weight of the GSM term (recipe 4; 0 = recipe 3): the log-likelihood of the true
    /// disparity under the matcher's cost curve modulated by Eq. 7 with the step's C and G_exp.
    #[arg(long, default_value_t = 0.0)]
    pub gsm_loss: f64,
    /// Real frames to train on beside the synthetic ones: a dataset root (any layout `eval`
    /// reads) whose frames have a ground truth; repeat for more. Never an evaluation scene.
    #[arg(long)]
    pub real: Vec<PathBuf>,
    /// Frames of the --real datasets kept for validation (ids or dataset/id, comma-separated):
    /// scored during and after training, never trained on. The split goes into the model.
    #[arg(long, value_delimiter = ',')]
    pub val_frames: Vec<String>,
    /// Share of the steps drawn from the real frames (and self-supervised scenes).
    #[arg(long, default_value_t = 0.5)]
    pub real_share: f32,
    /// Fit to scenes without ground truth (a LiDAR scan, a sparse map): each step a random part
    /// of a scene's own points is held out as the target of the rest. Starts from the built-in
    /// model unless --init says otherwise; reports the error on 10 % of the points that training
    /// never sees, before and after, beside nearest and ad-hoc.
    #[arg(long, num_args = 1..)]
    pub self_supervised: Vec<PathBuf>,
    /// Share of a self-supervised scene's points held out as targets on each step.
    #[arg(long, default_value_t = 0.2)]
    pub holdout: f32,
    /// The share of each step's points that are expanded, in (0, 1]; default: drawn from
    /// U(0.1, 1) every step. Points models run at 1, so `--step-rate 1` trains them as they run.
    #[arg(long)]
    pub step_rate: Option<f64>,
    /// Weight of the correctness term: binary cross-entropy of each patch pixel's confidence
    /// against whether the patch's value is within τ (1 px; depth 5 %) of the truth there.
    /// Default 0; with --self-supervised 1 from a patch model, 0 from a points model.
    #[arg(long)]
    pub bce: Option<f64>,
    /// Start from this model's weights: a file, or `builtin` (the default with
    /// --self-supervised). Its network size and P replace --base and --patch.
    #[arg(long)]
    pub init: Option<String>,
    /// The network's input channels, comma-separated: r, g, b, gray, sparse_logratio,
    /// sparse_mask, radius, color_distance (the model file lists them; S³ builds what it says).
    /// Default: r,g,b,sparse_logratio,sparse_mask,radius; with `--arch enchead`
    /// r,g,b,nearest_value (the only set it reads), with `enchead-rel`
    /// r,g,b,nearest_value,nearest_distance.
    #[arg(long, value_delimiter = ',')]
    pub channels: Vec<String>,
}

/// A build without the training code says so (exit 2) rather than not building.
#[cfg(not(feature = "train"))]
pub(super) fn train(_: TrainArgs) -> Result<()> {
    Err(crate::Error::input(
        "train",
        "this build has no training code: build with `--features train` (on by default)",
    )
    .into())
}

#[cfg(feature = "train")]
pub(super) fn train(a: TrainArgs) -> Result<()> {
    use crate::learn::arch::Arch;
    use crate::learn::data::{held_out_markdown, held_out_table};
    use crate::learn::train::{train_on, Init};
    // Fail before the training minutes, not after them.
    let parent = a.out.parent().filter(|p| !p.as_os_str().is_empty());
    if parent.is_some_and(|p| !p.is_dir()) {
        return Err(crate::Error::input(
            "--out",
            format!("{}: the folder does not exist", a.out.display()),
        )
        .into());
    }
    let command = std::iter::once("superdense".to_string())
        .chain(std::env::args().skip(1))
        .collect::<Vec<_>>()
        .join(" ");
    let cfg = config_of(&a, command)?;
    // Refuse bad flags before announcing a run (train() checks again).
    cfg.validate()?;
    let start = match &cfg.init {
        Some(Init::Builtin) => "the built-in model".to_string(),
        Some(Init::File(p)) => p.display().to_string(),
        None if cfg.points => format!(
            "{} (P = {})",
            crate::learn::arch::EncHead {
                features: a.base,
                relative: cfg.relative
            }
            .name(),
            a.patch
        ),
        None => format!(
            "{} (P = {})",
            Arch {
                base: a.base,
                in_channels: 6
            }
            .name(),
            a.patch
        ),
    };
    let mut data = vec![format!("{} synthetic scenes", a.scenes)];
    data.extend(a.real.iter().map(|r| r.display().to_string()));
    if !a.self_supervised.is_empty() {
        data.push(format!(
            "{} self-supervised scene(s)",
            a.self_supervised.len()
        ));
    }
    eprintln!(
        "training {start} for {} steps or {} min on {} …",
        a.steps,
        a.max_minutes,
        data.join(", ")
    );
    // Self-supervised: the held-out error before training.
    let own = crate::learn::data::own_scenes(&a.self_supervised, a.seed)?;
    let before = held_out_table(&own, cfg.init.as_ref().and_then(Init::file))?;
    let bytes = train_on(&cfg, &own, &crate::control::Control::default(), |l| {
        if let Some(m) = l.loss {
            let sup = match (m.sup, m.matcher) {
                (Some(s), Some(b)) => format!("L_sup {s:.3} (matcher alone {b:.3})  "),
                _ => String::new(),
            };
            let bce = m.bce.map(|b| format!("  BCE {b:.3}")).unwrap_or_default();
            eprintln!(
                "step {:>5}  {:>6.0} s  {sup}|G_exp − D*| {:.3}{bce}  mean C {:.3}  \
                 max |grad| {:.3}   (errors in τ: px, depth 5 %)",
                l.step, l.seconds, m.expansion, m.confidence, m.max_grad_norm
            );
            if let Some([nll, err, base]) = m.gsm {
                eprintln!(
                    "             GSM term {nll:.3} nats  stand-in soft-argmin {err:.3} px \
                     (unguided {base:.3} px)"
                );
            }
        }
        for r in &l.val {
            eprintln!("  held-out after step {}: {r}", l.step);
        }
    })?;
    println!("wrote {} ({} bytes)", a.out.display(), bytes.len());
    if !own.is_empty() {
        let after = held_out_table(&own, Some(a.out.clone()))?;
        print!("{}", held_out_markdown(&own, &before, &after));
    }
    Ok(())
}

/// The training configuration `superdense train` flags say.
#[cfg(feature = "train")]
pub(super) fn config_of(
    a: &TrainArgs,
    command: String,
) -> crate::Result<crate::learn::train::TrainConfig> {
    use crate::learn::arch::Arch;
    use crate::learn::train::{Init, TrainConfig};
    let points = a.arch.starts_with("enchead");
    let relative = a.arch == "enchead-rel";
    let default_channels: Vec<String> = if points {
        crate::learn::arch::EncHead {
            features: a.base,
            relative,
        }
        .channels()
        .iter()
        .map(|c| c.name().to_string())
        .collect()
    } else {
        ["r", "g", "b", "sparse_logratio", "sparse_mask", "radius"]
            .map(String::from)
            .to_vec()
    };
    let given = if a.channels.is_empty() {
        &default_channels
    } else {
        &a.channels
    };
    let channels = given
        .iter()
        .map(|c| {
            crate::model::Channel::parse(c).ok_or_else(|| {
                crate::Error::param(
                    "channels",
                    format!(
                        "'{c}' is not a channel ({})",
                        crate::model::Channel::ALL.map(|c| c.name()).join(", ")
                    ),
                )
            })
        })
        .collect::<crate::Result<Vec<_>>>()?;
    let init = match a.init.as_deref() {
        Some("builtin") => Some(Init::Builtin),
        Some(p) => Some(Init::File(p.into())),
        None if !a.self_supervised.is_empty() => Some(Init::Builtin),
        None => None,
    };
    Ok(TrainConfig {
        channels,
        points,
        relative,
        arch: Arch {
            base: a.base,
            in_channels: 0,
        },
        patch: a.patch,
        steps: a.steps,
        max_minutes: a.max_minutes,
        max_patches: a.max_patches,
        lr: a.lr,
        lambda1: a.lambda1,
        lambda2: a.lambda2,
        seed: a.seed,
        scenes: a.scenes,
        width: a.size.0,
        height: a.size.1,
        max_disp: a.max_disp,
        textureless: a.textureless,
        ground: a.ground,
        lidar: a.lidar,
        clip: a.clip,
        cosine: !a.constant_lr,
        out: a.out.clone(),
        command,
        window: !a.no_window,
        val_scenes: a.val_scenes,
        val_every: a.val_every,
        gsm_loss: a.gsm_loss,
        real: a.real.clone(),
        val_frames: a.val_frames.clone(),
        real_share: a.real_share,
        self_supervised: a.self_supervised.clone(),
        holdout: a.holdout,
        step_rate: a.step_rate,
        bce: match (a.bce, &init) {
            (Some(b), _) => b,
            (None, Some(i)) if !a.self_supervised.is_empty() => crate::learn::train::fit_bce(i),
            (None, _) => 0.0,
        },
        init,
    })
}
