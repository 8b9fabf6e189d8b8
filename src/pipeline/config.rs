//! The pipeline's one configuration: the expansions, guidances, matcher and evaluation
//! settings of a run, and the help and error texts that name a setting.

use serde::Serialize;

use crate::expand::ExpandConfig;
use crate::guide::GuideConfig;
use crate::metrics::RegionParams;
use crate::stereo::StereoParams;
use crate::{Error, Result};

/// How results are evaluated.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EvalParams {
    pub regions: RegionParams,
    /// τ: an expanded pixel is "confident" when C > τ.
    pub conf_threshold: f32,
}

impl Default for EvalParams {
    fn default() -> Self {
        EvalParams {
            regions: RegionParams::default(),
            conf_threshold: 0.5,
        }
    }
}

impl EvalParams {
    pub fn validate(&self) -> Result<()> {
        if !(self.conf_threshold >= 0.0 && self.conf_threshold < 1.0) {
            return Err(Error::param("conf_threshold", "must be in [0, 1)"));
        }
        if let Some(t) = self.regions.edge_threshold {
            if !(t > 0.0 && t.is_finite()) {
                return Err(Error::param("edge_threshold", "must be a positive number"));
            }
        }
        if self.regions.edge_width > 1000 {
            return Err(Error::param("edge_width", "must be at most 1000 px"));
        }
        Ok(())
    }
}

/// Everything a run depends on beyond the scene and its signal: built once by a door (the CLI
/// from its flags, the app from its settings) and carried whole, so no setting is dropped on
/// the way.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PipelineConfig {
    pub expand: ExpandConfig,
    /// Every guidance's own parameters (GSM's h, w, s, trust; GDC's k, tolerance, gate, …).
    pub guide: GuideConfig,
    pub eval: EvalParams,
    /// The built-in matcher (`None`: not run).
    pub stereo: Option<StereoParams>,
}

impl Default for PipelineConfig {
    fn default() -> Self {
        PipelineConfig {
            expand: ExpandConfig::default(),
            guide: GuideConfig::default(),
            eval: EvalParams::default(),
            stereo: Some(StereoParams::default()),
        }
    }
}

impl PipelineConfig {
    /// Checks every part.
    pub fn validate(&self) -> Result<()> {
        self.expand.validate()?;
        self.guide.validate()?;
        self.eval.validate()?;
        if let Some(s) = &self.stereo {
            s.validate()?;
        }
        Ok(())
    }
}

/// What a setting id means, in words: the help of the registered flag that sets it (every
/// expansion method's and every guidance's), e.g. `adhoc_threshold` → "Ad-hoc: largest colour
/// difference to the centre …". The app names a bad setting with this instead of a CLI flag.
pub fn setting_help(id: &str) -> Option<String> {
    use clap::Args;
    let cmd = crate::guide::GuideArgs::augment_args(crate::expand::ExpandArgs::augment_args(
        clap::Command::new("settings"),
    ));
    let help = cmd
        .get_arguments()
        .find(|a| a.get_id().as_str() == id)?
        .get_help()?
        .to_string();
    Some(help)
}

/// An error as a window shows it: a bad setting named by what it means.
pub fn describe_for_people(e: &Error) -> String {
    e.describe(|id| setting_help(id).map_or_else(|| id.to_string(), |h| format!("{h} ({id})")))
}
