//! What a trained model records about its training in its metadata (model contract keys in
//! `model::meta`): the data, the recipe, the loss, the command, the seed, the steps, the
//! validation and the split of the real frames.

use super::config::TrainConfig;
use super::step::percent;
use super::validate::ValRow;
use crate::guide::gsm::GsmParams;
use crate::learn::data::{OwnScene, RealSplit};
use crate::model::meta;

/// What the run did, beside its settings.
pub(super) struct Run<'a> {
    pub patch: usize,
    /// Steps run.
    pub done: usize,
    /// The GSM term's fitted softmax temperature.
    pub gsm_temp: f32,
    pub final_val: &'a [ValRow],
    pub validation_rate: f32,
    /// Whether synthetic scenes were drawn.
    pub synthetic: bool,
    pub real: &'a RealSplit,
    pub own: &'a [OwnScene],
    pub init_name: Option<String>,
}

/// The metadata record of a run.
pub(super) fn record(cfg: &TrainConfig, run: &Run) -> Vec<(&'static str, String)> {
    let mut record = vec![
        (meta::TRAINING_DATA, training_data(cfg, run)),
        (meta::RECIPE, recipe(cfg, run.patch)),
        (meta::LOSS, loss(cfg, run.gsm_temp)),
        (meta::COMMAND, cfg.command.clone()),
        (meta::SEED, cfg.seed.to_string()),
        (meta::STEPS, run.done.to_string()),
        (meta::VALIDATION, validation(cfg, run)),
    ];
    if !cfg.real.is_empty() {
        let (train, val) = (&run.real.train_names, &run.real.val_names);
        record.push((
            meta::SPLIT,
            format!(
                "train: {}; validation: {}",
                train.join(", "),
                if val.is_empty() {
                    "none".to_string()
                } else {
                    val.join(", ")
                }
            ),
        ));
    }
    if let Some(name) = &run.init_name {
        record.push((meta::FINE_TUNED_FROM, name.clone()));
    }
    record
}

/// The synthetic scenes and signals, and what beyond them trained the model.
fn training_data(cfg: &TrainConfig, run: &Run) -> String {
    let mut data = if run.synthetic {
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
        )
    } else {
        "no synthetic scenes".into()
    };
    if !run.real.train_names.is_empty() {
        data.push_str(&format!(
            "; real frames ({} % of the steps when mixed): {}, signals drawn from their GT \
             as above, D from the superdense matcher where a right image exists",
            percent(cfg.real_share),
            run.real.train_names.join(", ")
        ));
    }
    if !run.own.is_empty() {
        data.push_str(&format!(
            "; self-supervised scenes (no GT): {}; each step {} % of a scene's points held \
             out as the targets of the rest, 10 % kept apart for evaluation (seed {})",
            run.own
                .iter()
                .map(|o| o.name.clone())
                .collect::<Vec<_>>()
                .join(", "),
            percent(cfg.holdout),
            cfg.seed
        ));
    }
    data
}

/// The recipe, with its version: 1 whole-scene steps; 2 windowed steps; 3 with a ground
/// plane, LiDAR-like signals or clipping; 4 with the GSM term; 5 with the correctness term or
/// real / self-supervised data.
fn recipe(cfg: &TrainConfig, patch: usize) -> String {
    let clipped = if cfg.clip > 0.0 {
        format!(", global gradient norm clipped to {}", cfg.clip)
    } else {
        String::new()
    };
    if !cfg.window {
        return format!(
            "superdense-train/1: Adam lr {}, up to {} patches per step, sample rate U(0.1, 0.6), \
             P = {}, seeded init{}",
            cfg.lr, cfg.max_patches, patch, clipped
        );
    }
    let version = if cfg.bce > 0.0 || !cfg.real.is_empty() || !cfg.self_supervised.is_empty() {
        5
    } else if cfg.gsm_loss > 0.0 {
        4
    } else if cfg.ground > 0.0 || cfg.lidar > 0.0 || cfg.clip > 0.0 {
        3
    } else {
        2
    };
    format!(
        "superdense-train/{}: Adam lr {}{}, up to {} patches per step from one window of \
         the scene sized to inference's patch overlap, loss inside the window, sample \
         rate {}, P = {}, {}{}",
        version,
        cfg.lr,
        if cfg.cosine {
            " with cosine decay to 0"
        } else {
            ""
        },
        cfg.max_patches,
        cfg.step_rate
            .map_or("U(0.1, 1.0)".to_string(), |r| r.to_string()),
        patch,
        if cfg.init.is_some() {
            "weights of the fine-tuned model"
        } else {
            "seeded init"
        },
        clipped
    )
}

/// The loss: Eq. 3–5, the GSM term and the correctness term where they are on.
fn loss(cfg: &TrainConfig, gsm_temp: f32) -> String {
    let mut loss = format!(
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
    );
    if cfg.bce > 0.0 {
        loss.push_str(&format!(
            " + {}·BCE(C_k, |d_k - D*| <= tau) over every patch pixel (tau: 1 px, or 5 % of \
             depth; every error in units of tau)",
            cfg.bce
        ));
    }
    loss
}

/// The held-out validation and its final rows.
fn validation(cfg: &TrainConfig, run: &Run) -> String {
    format!(
        "{} held-out synthetic scenes{}, output guidance (G_exp alone without a D), sample \
         rate {} %: {}",
        cfg.val_scenes,
        if run.real.val_names.is_empty() {
            String::new()
        } else {
            format!(
                " and the real validation frames {}",
                run.real.val_names.join(", ")
            )
        },
        percent(run.validation_rate),
        run.final_val
            .iter()
            .map(|r| r.to_string())
            .collect::<Vec<_>>()
            .join("; ")
    )
}
