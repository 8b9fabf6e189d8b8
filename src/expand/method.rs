//! How an expansion method declares itself. A method is one module with a unit struct that
//! implements [`Method`] (its info, its own parameter struct, how it builds an [`Expander`]
//! and, behind `gui`, its controls) and one line in the registry of [`super`]. Everything else
//! — the CLI's `--expansion` choices and flags, the app's method menu, colours, shortcuts and
//! controls, the compare table's rows, the settings file — is derived from that list.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::Expander;
use crate::control::Control;
use crate::{Error, Result};

crate::registry::registry_id!(
    /// A registered expansion method's id: its CLI name. Only ids of registered methods are
    /// ever made from user input ([`ExpansionId::parse`]); below the doors methods are compared
    /// by id, never by string.
    ExpansionId,
    "expansion",
    super::all,
    help_of
);

fn help_of(id: ExpansionId) -> &'static str {
    id.info().help
}

impl ExpansionId {
    /// The method's declaration.
    pub fn method(self) -> Result<&'static dyn DynMethod> {
        super::registry()
            .iter()
            .copied()
            .find(|m| m.info().id == self)
            .ok_or_else(|| Error::param("expansion", format!("'{}' is not registered", self.0)))
    }
    /// The method's info (a fallback for an id that is not registered, which only a
    /// hand-made id can be).
    pub fn info(self) -> MethodInfo {
        self.method().map(|m| m.info()).unwrap_or(MethodInfo {
            id: self,
            label: self.0,
            help: "",
            colour: [128, 128, 128],
            key: None,
            uses_image: false,
        })
    }
}

/// What a method says about itself.
#[derive(Clone, Copy, Debug)]
pub struct MethodInfo {
    pub id: ExpansionId,
    /// Its name in the app's menus and in figures.
    pub label: &'static str,
    /// One line for `--help` and tooltips.
    pub help: &'static str,
    /// Its colour in compare mode (column headers, curves), sRGB.
    pub colour: [u8; 3],
    /// The app's shortcut that selects it (a digit or a letter), if any.
    pub key: Option<char>,
    /// It reads the image (not only the points).
    pub uses_image: bool,
}

/// Settings every patch method shares.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Common {
    /// L: patch half-size; patches are (2L+1)².
    pub radius: usize,
    /// Inverse-distance confidence `C = 1 / (1 + d / falloff)` (d in px).
    pub falloff_px: f32,
}

impl Default for Common {
    fn default() -> Self {
        Common {
            radius: 8,
            falloff_px: 2.0,
        }
    }
}

impl Common {
    pub fn validate(&self) -> Result<()> {
        if self.radius == 0 || self.radius > 64 {
            return Err(Error::param(
                "radius",
                format!("must be in 1..=64, got {}", self.radius),
            ));
        }
        if !(self.falloff_px > 0.0 && self.falloff_px.is_finite()) {
            return Err(Error::param("falloff", "must be a positive number"));
        }
        Ok(())
    }
}

pub use crate::registry::{NoParams, Params as MethodParams};

/// What a method may know of the signal's values beyond the values: the scene's representation
/// and its calibration (IP-Basic, defined on depth, turns disparity into depth with it). The
/// evaluator passes the scene's; a method built without one sees depth without calibration.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Domain {
    pub representation: crate::scene::Representation,
    pub calib: Option<crate::scene::Calib>,
}

impl Domain {
    pub fn depth() -> Domain {
        Domain {
            representation: crate::scene::Representation::Depth,
            calib: None,
        }
    }
    pub fn disparity(calib: Option<crate::scene::Calib>) -> Domain {
        Domain {
            representation: crate::scene::Representation::Disparity,
            calib,
        }
    }
}

/// An expansion method.
pub trait Method: Send + Sync + 'static {
    type Params: MethodParams;
    fn info(&self) -> MethodInfo;
    /// The expander for these settings; `control` carries progress and cancellation for
    /// methods that run long enough to need them.
    fn expander(
        &self,
        common: &Common,
        params: &Self::Params,
        control: &Control,
    ) -> Result<Box<dyn Expander>>;
    /// The expander for a scene whose values are in `domain`; a method that reads the domain
    /// overrides this (the rest are built by [`Method::expander`]).
    fn expander_in(
        &self,
        common: &Common,
        params: &Self::Params,
        control: &Control,
        domain: &Domain,
    ) -> Result<Box<dyn Expander>> {
        let _ = domain;
        self.expander(common, params, control)
    }
    /// The app's controls for the parameters (below the shared L and falloff); `env` opens
    /// the app's file dialogs.
    #[cfg(feature = "gui")]
    fn controls(
        &self,
        _ui: &mut eframe::egui::Ui,
        _params: &mut Self::Params,
        _env: &mut dyn ControlEnv,
    ) {
    }
    /// Does the method use the shared L and falloff?
    fn uses_common(&self) -> bool {
        true
    }
    /// Checks the files its parameters name (a model) before a door starts work with them, so
    /// a bad file is refused naming it. Default: nothing to check.
    fn preflight(&self, params: &Self::Params) -> Result<()> {
        let _ = params;
        Ok(())
    }
    /// What a report records of the method beyond its parameters, under a key of its own
    /// (S³: `s3_model`, the model's training record). Default: nothing.
    fn provenance(&self, params: &Self::Params) -> Option<(&'static str, serde_json::Value)> {
        let _ = params;
        None
    }
}

/// What a method's controls may ask of the app.
#[cfg(feature = "gui")]
pub trait ControlEnv {
    /// Asks the user for a file for the parameter `field` (a path) of the method whose
    /// controls are drawn (`what` names the filter, `extensions` without the dot). It does not
    /// wait: once the user has chosen, the app sets that parameter and reruns.
    fn ask_file(&mut self, field: &'static str, what: &str, extensions: &[&str]);
}

/// The object-safe face of every [`Method`] (implemented for all of them), through which the
/// registry is used: parameters travel as JSON values, typed inside each method.
pub trait DynMethod: Send + Sync {
    fn info(&self) -> MethodInfo;
    fn uses_common(&self) -> bool;
    fn default_params(&self) -> serde_json::Value;
    /// Adds the method's flags to a CLI command.
    fn augment_args(&self, cmd: clap::Command) -> clap::Command;
    /// The method's parameters from parsed flags.
    fn params_from_args(&self, m: &clap::ArgMatches) -> Result<serde_json::Value, clap::Error>;
    fn validate(&self, params: &serde_json::Value) -> Result<()>;
    fn preflight(&self, params: &serde_json::Value) -> Result<()>;
    fn provenance(&self, params: &serde_json::Value) -> Option<(&'static str, serde_json::Value)>;
    fn expander(
        &self,
        common: &Common,
        params: &serde_json::Value,
        control: &Control,
        domain: &Domain,
    ) -> Result<Box<dyn Expander>>;
    /// Draws the controls; true when a parameter changed.
    #[cfg(feature = "gui")]
    fn controls(
        &self,
        ui: &mut eframe::egui::Ui,
        params: &mut serde_json::Value,
        env: &mut dyn ControlEnv,
    ) -> bool;
}

use crate::registry::{to_value, typed, ParamSet};

impl<M: Method> DynMethod for M {
    fn info(&self) -> MethodInfo {
        Method::info(self)
    }
    fn uses_common(&self) -> bool {
        Method::uses_common(self)
    }
    fn default_params(&self) -> serde_json::Value {
        to_value(&M::Params::default())
    }
    fn augment_args(&self, cmd: clap::Command) -> clap::Command {
        crate::registry::augment::<M::Params>(cmd, Method::info(self).label)
    }
    fn params_from_args(&self, m: &clap::ArgMatches) -> Result<serde_json::Value, clap::Error> {
        crate::registry::from_args::<M::Params>(m)
    }
    fn validate(&self, params: &serde_json::Value) -> Result<()> {
        typed::<_, M::Params>(Method::info(self).id, params)?.validate()
    }
    fn preflight(&self, params: &serde_json::Value) -> Result<()> {
        Method::preflight(self, &typed::<_, M::Params>(Method::info(self).id, params)?)
    }
    fn provenance(&self, params: &serde_json::Value) -> Option<(&'static str, serde_json::Value)> {
        Method::provenance(
            self,
            &typed::<_, M::Params>(Method::info(self).id, params).ok()?,
        )
    }
    fn expander(
        &self,
        common: &Common,
        params: &serde_json::Value,
        control: &Control,
        domain: &Domain,
    ) -> Result<Box<dyn Expander>> {
        let p = typed::<_, M::Params>(Method::info(self).id, params)?;
        p.validate()?;
        if Method::uses_common(self) {
            common.validate()?;
        }
        Method::expander_in(self, common, &p, control, domain)
    }
    #[cfg(feature = "gui")]
    fn controls(
        &self,
        ui: &mut eframe::egui::Ui,
        params: &mut serde_json::Value,
        env: &mut dyn ControlEnv,
    ) -> bool {
        let Ok(mut p) = typed::<_, M::Params>(Method::info(self).id, params) else {
            *params = self.default_params();
            return true;
        };
        let before = p.clone();
        Method::controls(self, ui, &mut p, env);
        let changed = p != before;
        if changed {
            *params = to_value(&p);
        }
        changed
    }
}

/// Expansion settings: the shared L and falloff, and every registered method's own
/// parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ExpandConfig {
    #[serde(flatten)]
    pub common: Common,
    #[serde(default)]
    pub methods: ParamSet<ExpansionId>,
}

impl Default for ExpandConfig {
    fn default() -> Self {
        ExpandConfig {
            common: Common::default(),
            methods: ParamSet(
                super::registry()
                    .iter()
                    .map(|m| (m.info().id, m.default_params()))
                    .collect(),
            ),
        }
    }
}

impl ExpandConfig {
    /// `id`'s parameters as JSON (its defaults when not set).
    pub fn raw(&self, id: ExpansionId) -> serde_json::Value {
        self.methods
            .raw_or(id, || id.method().ok().map(|m| m.default_params()))
    }
    /// `id`'s parameters, typed (`P` must be the method's parameter struct).
    pub fn get<P: MethodParams>(&self, id: ExpansionId) -> Result<P> {
        self.methods.get(id)
    }
    /// Sets `id`'s parameters.
    pub fn set<P: MethodParams>(&mut self, id: ExpansionId, p: &P) {
        self.methods.set(id, p);
    }
    /// Checks the shared settings and every method's.
    pub fn validate(&self) -> Result<()> {
        self.common.validate()?;
        for m in super::registry() {
            m.validate(&self.raw(m.info().id))?;
        }
        Ok(())
    }
    /// What `id`'s runs depend on (its cache identity): the shared settings when it uses them,
    /// and its own parameters.
    pub fn identity(&self, id: ExpansionId) -> String {
        let common = id.method().map(|m| m.uses_common()).unwrap_or(true);
        let own = self.raw(id);
        if common {
            // The canonical JSON of the shared settings (fields in declaration order), as the
            // method's own are: a key, not a debug print.
            let common = serde_json::to_string(&self.common).unwrap_or_default();
            format!("{id}|{common}|{own}")
        } else {
            format!("{id}|{own}")
        }
    }
}

/// The CLI's expansion flags: the shared ones, then every registered method's.
#[derive(Clone, Debug, Default)]
pub struct ExpandArgs {
    pub config: ExpandConfig,
    /// At least one expansion flag was given on the command line.
    pub explicit: bool,
}

impl clap::FromArgMatches for ExpandArgs {
    fn from_arg_matches(m: &clap::ArgMatches) -> Result<Self, clap::Error> {
        use clap::Args;
        let explicit =
            crate::registry::any_given(&Self::augment_args(clap::Command::new("expand")), m);
        let common = Common {
            radius: m.get_one::<usize>("radius").copied().unwrap_or(8),
            falloff_px: m.get_one::<f32>("falloff").copied().unwrap_or(2.0),
        };
        let mut methods = ParamSet(BTreeMap::new());
        for method in super::registry() {
            methods.set_raw(method.info().id, method.params_from_args(m)?);
        }
        Ok(ExpandArgs {
            config: ExpandConfig { common, methods },
            explicit,
        })
    }
    fn update_from_arg_matches(&mut self, m: &clap::ArgMatches) -> Result<(), clap::Error> {
        *self = Self::from_arg_matches(m)?;
        Ok(())
    }
}

/// `Common::default()` as the flags' defaults (clap keeps `&'static str`s; a unit test checks
/// they agree).
const DEFAULT_RADIUS: &str = "8";
const DEFAULT_FALLOFF: &str = "2";

impl clap::Args for ExpandArgs {
    fn augment_args(cmd: clap::Command) -> clap::Command {
        let cmd = cmd
            .next_help_heading("Expansion")
            .arg(
                clap::Arg::new("radius")
                    .long("radius")
                    .help("L: patches are (2L+1)×(2L+1)")
                    .value_parser(clap::value_parser!(usize))
                    .default_value(DEFAULT_RADIUS),
            )
            .arg(
                clap::Arg::new("falloff")
                    .long("falloff")
                    .help("Inverse-distance confidence C = 1 / (1 + d / falloff), px")
                    .value_parser(clap::value_parser!(f32))
                    .default_value(DEFAULT_FALLOFF),
            )
            .next_help_heading(None::<&str>);
        super::registry()
            .iter()
            .fold(cmd, |cmd, m| m.augment_args(cmd))
    }
    fn augment_args_for_update(cmd: clap::Command) -> clap::Command {
        Self::augment_args(cmd)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::{Args, FromArgMatches};

    #[test]
    fn the_flags_defaults_are_the_configs_and_every_method_has_its_parameters() {
        let cmd = ExpandArgs::augment_args(clap::Command::new("t"));
        let m = cmd.clone().try_get_matches_from(["t"]).unwrap();
        let a = ExpandArgs::from_arg_matches(&m).unwrap();
        assert_eq!(a.config, ExpandConfig::default());
        assert!(!a.explicit);
        let m = cmd
            .try_get_matches_from(["t", "--radius", "5", "--adhoc-threshold", "7"])
            .unwrap();
        let a = ExpandArgs::from_arg_matches(&m).unwrap();
        assert!(a.explicit);
        assert_eq!(a.config.common.radius, 5);
        let p: crate::expand::adhoc::AdhocParams = a.config.get(crate::expand::adhoc::ID).unwrap();
        assert_eq!(p.threshold, 7.0);
        // Saved settings with an unknown method and a missing one read back.
        let json = r#"{"radius": 3, "falloff_px": 1.5, "methods": {"gone": {}, "adhoc": {"threshold": 9.0}}}"#;
        let c: ExpandConfig = serde_json::from_str(json).unwrap();
        assert_eq!(c.common.radius, 3);
        assert_eq!(
            c.get::<crate::expand::adhoc::AdhocParams>(crate::expand::adhoc::ID)
                .unwrap()
                .threshold,
            9.0
        );
        assert!(c.validate().is_ok());
        assert_eq!(
            c.raw(crate::expand::slic::ID),
            crate::expand::slic::METHOD.default_params()
        );
    }

    /// Every method's own flag carries the method's prefix (`--adhoc-threshold`, `--s3-model`),
    /// its id the same with underscores, so flags of two methods never meet; `--radius` and
    /// `--falloff` are the patch methods' common ones. Old spellings may stay as hidden aliases.
    #[test]
    fn every_flag_of_a_method_carries_its_prefix() {
        for m in super::super::registry() {
            let id = m.info().id.as_str();
            let cmd = m.augment_args(clap::Command::new("t"));
            for a in cmd.get_arguments() {
                let long = a.get_long().unwrap_or_default();
                assert!(
                    long.starts_with(&format!("{}-", id.replace('_', "-")))
                        && a.get_id().as_str().starts_with(&format!("{id}_")),
                    "{id}: --{long} (id {}) lacks the method's prefix",
                    a.get_id()
                );
            }
        }
    }
}
