//! `superdense train`: the S³ recipe (feature `train`).

use super::*;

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
