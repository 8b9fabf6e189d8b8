//! Guidance: how the expanded signal corrects a depth estimate.
//!
//! Every guidance implements [`Guidance`] — what it requires of the scene (a base D, a stereo
//! pair, a calibration), its own parameter struct, how it applies, its typed run statistics —
//! and has one line in the registry below. The CLI's `--guidance` choices and flags, the app's
//! guidance menu, the evaluator's checks and `metrics.json` are derived from that list.

pub mod gdc;
pub mod gsm;
pub mod none;
pub mod output;

use std::collections::BTreeMap;
use std::sync::LazyLock;

use serde::{Deserialize, Serialize};

use crate::expand::{Expansion, ExpansionId};
use crate::registry::{registry_id, typed, ParamSet, Params};
use crate::scene::Scene;
use crate::signal::SparseSignal;
use crate::{Error, Map, Result};

registry_id!(
    /// A registered guidance's id: its CLI name.
    GuidanceId,
    "guidance",
    all,
    help_of
);

fn help_of(id: GuidanceId) -> &'static str {
    id.guidance().map(|g| g.info().help).unwrap_or("")
}

impl GuidanceId {
    /// The guidance's declaration.
    pub fn guidance(self) -> Result<&'static dyn DynGuidance> {
        registry()
            .iter()
            .copied()
            .find(|g| g.info().id == self)
            .ok_or_else(|| Error::param("guidance", format!("'{}' is not registered", self.0)))
    }
}

/// The registry, in the order of every menu and table.
fn declared() -> Vec<&'static dyn DynGuidance> {
    vec![
        &none::GUIDANCE,
        &output::GUIDANCE,
        &gsm::GUIDANCE,
        &gdc::GUIDANCE,
    ]
}

static REGISTRY: LazyLock<Vec<&'static dyn DynGuidance>> = LazyLock::new(declared);
static IDS: LazyLock<Vec<GuidanceId>> =
    LazyLock::new(|| REGISTRY.iter().map(|g| g.info().id).collect());

/// Every registered guidance.
pub fn registry() -> &'static [&'static dyn DynGuidance] {
    &REGISTRY
}

/// Every registered guidance's id.
pub fn all() -> &'static [GuidanceId] {
    &IDS
}

/// What a guidance needs of the scene.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Requires {
    /// A base estimate D (from `--base` or the built-in matcher).
    pub base: bool,
    /// The matcher's cost volume (a stereo pair and a disparity range).
    pub stereo: bool,
    /// A calibration to back-project with (a focal length; a baseline for disparity scenes).
    pub calib_3d: bool,
}

/// What the scene offers, checked against [`Requires`].
#[derive(Clone, Copy, Debug, Default)]
pub struct Offers {
    pub base: bool,
    pub stereo: bool,
    pub calib_3d: bool,
}

impl Requires {
    /// Why `offers` does not meet this (`None`: it does).
    pub fn missing(self, offers: Offers) -> Option<&'static str> {
        if self.base && !offers.base {
            return Some(
                "needs a base estimate D: a right image (the built-in matcher) or --base FILE",
            );
        }
        if self.stereo && !offers.stereo {
            return Some("needs a stereo pair (a right image) and a disparity range");
        }
        if self.calib_3d && !offers.calib_3d {
            return Some(
                "needs a calibration to back-project D (calib file, or --focal and --baseline)",
            );
        }
        None
    }
}

/// What a guidance says about itself.
#[derive(Clone, Copy, Debug)]
pub struct GuidanceInfo {
    pub id: GuidanceId,
    pub label: &'static str,
    pub help: &'static str,
    pub requires: Requires,
    /// Its output corrects the base D (so `improved_vs_base` is reported).
    pub corrects_base: bool,
}

/// What a guidance reads: the scene, the signal, the base D, the matcher's state, and the
/// expansion to apply (`expansion` names its method: the raw signal's forms — GSM's Eq. 6,
/// GDC's Eq. 8–9 — differ from an expansion's).
pub struct Input<'a> {
    pub scene: &'a Scene,
    pub signal: &'a SparseSignal,
    pub base: Option<&'a Map>,
    pub stereo: Option<&'a gsm::StereoState>,
    pub expansion: ExpansionId,
    pub expanded: &'a Expansion,
}

impl Input<'_> {
    /// The base D, or the error of a guidance that needs it.
    pub fn base(&self, id: GuidanceId) -> Result<&Map> {
        self.base
            .ok_or_else(|| Error::input(format!("guidance {id}"), "no base estimate"))
    }
}

/// A guidance's result: the guided map and its typed statistics (flattened into the run's
/// record in `metrics.json`).
pub struct Guided {
    pub output: Map,
    pub stats: BTreeMap<String, serde_json::Value>,
}

impl Guided {
    /// A result without statistics.
    pub fn plain(output: Map) -> Guided {
        Guided {
            output,
            stats: BTreeMap::new(),
        }
    }
    /// A result with `stats` (a struct whose fields become the record's).
    pub fn with_stats(output: Map, stats: &impl Serialize) -> Guided {
        let stats = match serde_json::to_value(stats) {
            Ok(serde_json::Value::Object(m)) => m.into_iter().collect(),
            _ => BTreeMap::new(),
        };
        Guided { output, stats }
    }
}

/// A guidance.
pub trait Guidance: Send + Sync + 'static {
    type Params: Params;
    fn info(&self) -> GuidanceInfo;
    fn apply(&self, input: &Input, params: &Self::Params) -> Result<Guided>;
    /// The app's controls for the parameters (shown while the guidance is selected; the app
    /// applies a change by rebuilding the scene's evaluator).
    #[cfg(feature = "gui")]
    fn controls(&self, _ui: &mut eframe::egui::Ui, _params: &mut Self::Params) {}
}

/// The object-safe face of every [`Guidance`].
pub trait DynGuidance: Send + Sync {
    fn info(&self) -> GuidanceInfo;
    fn default_params(&self) -> serde_json::Value;
    fn augment_args(&self, cmd: clap::Command) -> clap::Command;
    fn params_from_args(&self, m: &clap::ArgMatches) -> Result<serde_json::Value, clap::Error>;
    fn validate(&self, params: &serde_json::Value) -> Result<()>;
    fn apply(&self, input: &Input, params: &serde_json::Value) -> Result<Guided>;
    /// Draws the controls; true when a parameter changed.
    #[cfg(feature = "gui")]
    fn controls(&self, ui: &mut eframe::egui::Ui, params: &mut serde_json::Value) -> bool;
}

impl<G: Guidance> DynGuidance for G {
    fn info(&self) -> GuidanceInfo {
        Guidance::info(self)
    }
    fn default_params(&self) -> serde_json::Value {
        crate::registry::to_value(&G::Params::default())
    }
    fn augment_args(&self, cmd: clap::Command) -> clap::Command {
        crate::registry::augment::<G::Params>(cmd, Guidance::info(self).label)
    }
    fn params_from_args(&self, m: &clap::ArgMatches) -> Result<serde_json::Value, clap::Error> {
        crate::registry::from_args::<G::Params>(m)
    }
    fn validate(&self, params: &serde_json::Value) -> Result<()> {
        typed::<_, G::Params>(Guidance::info(self).id, params)?.validate()
    }
    fn apply(&self, input: &Input, params: &serde_json::Value) -> Result<Guided> {
        let p = typed::<_, G::Params>(Guidance::info(self).id, params)?;
        p.validate()?;
        Guidance::apply(self, input, &p)
    }
    #[cfg(feature = "gui")]
    fn controls(&self, ui: &mut eframe::egui::Ui, params: &mut serde_json::Value) -> bool {
        let Ok(mut p) = typed::<_, G::Params>(Guidance::info(self).id, params) else {
            *params = self.default_params();
            return true;
        };
        let before = p.clone();
        Guidance::controls(self, ui, &mut p);
        let changed = p != before;
        if changed {
            *params = crate::registry::to_value(&p);
        }
        changed
    }
}

/// Every registered guidance's parameters (missing ones take their defaults).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct GuideConfig(pub ParamSet<GuidanceId>);

impl Default for GuideConfig {
    fn default() -> Self {
        GuideConfig(ParamSet(
            registry()
                .iter()
                .map(|g| (g.info().id, g.default_params()))
                .collect(),
        ))
    }
}

impl GuideConfig {
    /// `id`'s parameters as JSON (its defaults when not set).
    pub fn raw(&self, id: GuidanceId) -> serde_json::Value {
        self.0
            .raw_or(id, || id.guidance().ok().map(|g| g.default_params()))
    }
    /// `id`'s parameters, typed.
    pub fn get<P: Params>(&self, id: GuidanceId) -> Result<P> {
        self.0.get(id)
    }
    pub fn set<P: Params>(&mut self, id: GuidanceId, p: &P) {
        self.0.set(id, p);
    }
    pub fn validate(&self) -> Result<()> {
        for g in registry() {
            g.validate(&self.raw(g.info().id))?;
        }
        Ok(())
    }
}

/// The CLI's guidance flags: every registered guidance's.
#[derive(Clone, Debug, Default)]
pub struct GuideArgs {
    pub config: GuideConfig,
}

impl clap::FromArgMatches for GuideArgs {
    fn from_arg_matches(m: &clap::ArgMatches) -> Result<Self, clap::Error> {
        let mut set = ParamSet(BTreeMap::new());
        for g in registry() {
            set.set_raw(g.info().id, g.params_from_args(m)?);
        }
        Ok(GuideArgs {
            config: GuideConfig(set),
        })
    }
    fn update_from_arg_matches(&mut self, m: &clap::ArgMatches) -> Result<(), clap::Error> {
        *self = Self::from_arg_matches(m)?;
        Ok(())
    }
}

impl clap::Args for GuideArgs {
    fn augment_args(cmd: clap::Command) -> clap::Command {
        registry().iter().fold(cmd, |cmd, g| g.augment_args(cmd))
    }
    fn augment_args_for_update(cmd: clap::Command) -> clap::Command {
        Self::augment_args(cmd)
    }
}
