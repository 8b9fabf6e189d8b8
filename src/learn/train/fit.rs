//! *Fit S³ to this scene* (the app's button): the self-supervised recipe on one scene's own
//! sparse points, with the before / after table of its held-out points.

use std::path::PathBuf;

use super::config::{Init, TrainConfig};
use super::train_on;
use crate::learn::data::{held_out_markdown, held_out_table, OwnScene};
use crate::scene::Scene;
use crate::signal::SparseSignal;
use crate::Result;

/// What *fit S³ to this scene* writes and starts from.
pub struct Fit<'a> {
    pub out: &'a std::path::Path,
    /// The model fine-tuned (`None`: the built-in one).
    pub model: Option<PathBuf>,
    /// [`FIT_STEPS`] in the app; fewer in tests.
    pub steps: usize,
    pub seed: u64,
}

/// Fits S³ to one scene without ground truth (the app's *fit to this scene*): its `signal`
/// splits into evaluation points and training points, the model is fine-tuned with the
/// self-supervised recipe ([`TrainConfig::fit`]) and written to `fit.out`, and
/// the before / after table (`data::held_out_markdown`) comes back. `control` counts the steps and
/// cancels (then nothing is written).
pub fn fit_scene(
    scene: &Scene,
    signal: &SparseSignal,
    fit: &Fit,
    control: &crate::control::Control,
) -> Result<String> {
    let own = vec![OwnScene::new(scene.clone(), signal, fit.seed)?];
    let init = fit.model.clone().map_or(Init::Builtin, Init::File);
    let command = format!("superdense gui: fit S³ to this scene ({})", scene.name);
    let cfg = TrainConfig {
        steps: fit.steps,
        seed: fit.seed,
        ..TrainConfig::fit(fit.out.to_path_buf(), init, command)
    };
    let before = held_out_table(&own, fit.model.clone())?;
    train_on(&cfg, &own, control, |_| {})?;
    let after = held_out_table(&own, Some(fit.out.to_path_buf()))?;
    Ok(held_out_markdown(&own, &before, &after))
}
