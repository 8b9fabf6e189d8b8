//! `superdense train`: the S³ recipe (feature `train`).

use super::*;

#[cfg(feature = "train")]
pub(super) fn train(a: TrainArgs) -> Result<()> {
    use crate::learn::arch::Arch;
    use crate::learn::train::{train, TrainConfig};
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
    let cfg = TrainConfig {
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
    };
    // Refuse bad flags before announcing a run (train() checks again).
    cfg.validate()?;
    eprintln!(
        "training {} (P = {}) for {} steps or {} min on {} synthetic scenes …",
        Arch {
            base: a.base,
            in_channels: 6
        }
        .name(),
        a.patch,
        a.steps,
        a.max_minutes,
        a.scenes
    );
    let bytes = train(&cfg, |l| {
        if let Some(m) = l.loss {
            eprintln!(
                "step {:>5}  {:>6.0} s  L_sup {:.3} px  (matcher alone {:.3} px)  mean C {:.3}  \
                 max |grad| {:.3}",
                l.step, l.seconds, m.sup, m.matcher, m.confidence, m.max_grad_norm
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
    Ok(())
}

#[cfg(not(feature = "train"))]
pub(super) fn train(_: TrainArgs) -> Result<()> {
    anyhow::bail!("this build has no training; rebuild with `--features train`")
}
