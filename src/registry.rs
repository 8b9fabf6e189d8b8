//! What the extension registries share: typed ids of registered entries, and parameter sets
//! that carry each entry's own parameter struct as JSON (typed inside the entry). The
//! registries themselves are `expand::registry` (expansion methods), `guide::registry`
//! (guidances) and `views::registry` (views), which import this module.

use std::collections::BTreeMap;
use std::fmt;

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::{Error, Result};

/// An entry's own parameters: settings (serde), CLI flags (clap; give every argument an `id`
/// and a `long` unique across all entries, e.g. `adhoc_threshold` / `--adhoc-threshold`:
/// errors name a parameter by that id, the CLI maps it to the flag), and their check.
pub trait Params:
    clap::Args
    + Serialize
    + DeserializeOwned
    + Default
    + Clone
    + PartialEq
    + fmt::Debug
    + Send
    + Sync
    + 'static
{
    fn validate(&self) -> Result<()> {
        Ok(())
    }
}

/// No parameters of its own.
#[derive(clap::Args, Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct NoParams {}

impl Params for NoParams {}

/// A typed id of a registry's entries: `Copy`, compared by value, (de)serialised and parsed
/// by its name, and a clap value whose choices are the registry's entries.
pub trait Id: Copy + Ord + fmt::Display + 'static {
    /// What the registry holds ("expansion", "guidance"): names the id in errors.
    const WHAT: &'static str;
    fn as_str(self) -> &'static str;
    /// Every registered id, in registry order.
    fn all() -> &'static [Self];
    /// The registered entry of this name.
    fn parse(name: &str) -> Option<Self> {
        Self::all().iter().copied().find(|id| id.as_str() == name)
    }
}

/// Declares a registry's id type (a newtype over the entry's name) with its serde, clap and
/// formatting impls; `$all` returns the registered ids, `$help` an id's one-line help.
macro_rules! registry_id {
    ($(#[$doc:meta])* $name:ident, $what:literal, $all:path, $help:path) => {
        $(#[$doc])*
        #[derive(Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
        pub struct $name(&'static str);

        impl $name {
            /// The id an entry's module declares for itself (its `ID` constant).
            pub const fn declare(name: &'static str) -> $name {
                $name(name)
            }
            pub fn as_str(self) -> &'static str {
                self.0
            }
            /// The registered entry of this name.
            pub fn parse(name: &str) -> Option<$name> {
                <$name as $crate::registry::Id>::parse(name)
            }
        }

        impl $crate::registry::Id for $name {
            const WHAT: &'static str = $what;
            fn as_str(self) -> &'static str {
                self.0
            }
            fn all() -> &'static [Self] {
                $all()
            }
        }

        impl std::fmt::Debug for $name {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(self.0)
            }
        }

        impl std::fmt::Display for $name {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(self.0)
            }
        }

        impl serde::Serialize for $name {
            fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
                s.serialize_str(self.0)
            }
        }

        impl<'de> serde::Deserialize<'de> for $name {
            fn deserialize<D: serde::Deserializer<'de>>(
                d: D,
            ) -> std::result::Result<Self, D::Error> {
                let name = <String as serde::Deserialize>::deserialize(d)?;
                $name::parse(&name).ok_or_else(|| {
                    serde::de::Error::custom(format!("unknown {} '{name}'", $what))
                })
            }
        }

        impl clap::ValueEnum for $name {
            fn value_variants<'a>() -> &'a [Self] {
                $all()
            }
            fn to_possible_value(&self) -> Option<clap::builder::PossibleValue> {
                Some(clap::builder::PossibleValue::new(self.0).help($help(*self)))
            }
        }
    };
}
pub(crate) use registry_id;

/// Every registered entry's parameters, as JSON values keyed by id (missing ones take their
/// defaults; unknown ids are dropped when a saved set is read back).
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(transparent)]
pub struct ParamSet<I: Id + Serialize>(pub BTreeMap<I, serde_json::Value>);

impl<I: Id + Serialize> Default for ParamSet<I> {
    fn default() -> Self {
        ParamSet(BTreeMap::new())
    }
}

impl<'de, I: Id + Serialize> Deserialize<'de> for ParamSet<I> {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        let raw = BTreeMap::<String, serde_json::Value>::deserialize(d)?;
        Ok(ParamSet(
            raw.into_iter()
                .filter_map(|(k, v)| I::parse(&k).map(|id| (id, v)))
                .collect(),
        ))
    }
}

impl<I: Id + Serialize> ParamSet<I> {
    /// `id`'s parameters, typed (`P` must be the entry's parameter struct; its defaults when
    /// not set).
    pub fn get<P: Params>(&self, id: I) -> Result<P> {
        match self.0.get(&id) {
            Some(v) => typed(id, v),
            None => Ok(P::default()),
        }
    }
    /// `id`'s parameters as JSON, if set.
    pub fn raw(&self, id: I) -> Option<&serde_json::Value> {
        self.0.get(&id)
    }
    /// `id`'s parameters as JSON, else `default`'s (the entry's defaults), else null.
    pub fn raw_or(
        &self,
        id: I,
        default: impl FnOnce() -> Option<serde_json::Value>,
    ) -> serde_json::Value {
        self.0
            .get(&id)
            .cloned()
            .or_else(default)
            .unwrap_or(serde_json::Value::Null)
    }
    /// Sets `id`'s parameters.
    pub fn set<P: Params>(&mut self, id: I, p: &P) {
        self.0.insert(id, to_value(p));
    }
    pub fn set_raw(&mut self, id: I, v: serde_json::Value) {
        self.0.insert(id, v);
    }
}

/// `v` as `id`'s parameter struct.
pub fn typed<I: Id, P: Params>(id: I, v: &serde_json::Value) -> Result<P> {
    serde_json::from_value(v.clone())
        .map_err(|e| Error::param(I::WHAT, format!("{id} settings: {e}")))
}

/// A parameter struct as JSON.
pub fn to_value<P: Params>(p: &P) -> serde_json::Value {
    // Parameter structs are plain data (numbers, strings, paths, options): always encodable.
    serde_json::to_value(p).unwrap_or(serde_json::Value::Null)
}

/// Adds `P`'s flags to a CLI command under a help heading (nothing for a struct without
/// flags: several entries share [`NoParams`], whose argument group may be added only once).
pub fn augment<P: Params>(cmd: clap::Command, heading: &'static str) -> clap::Command {
    let has_flags = P::augment_args(clap::Command::new("flags"))
        .get_arguments()
        .next()
        .is_some();
    if !has_flags {
        return cmd;
    }
    P::augment_args(cmd.next_help_heading(heading)).next_help_heading(None::<&str>)
}

/// `P` from parsed flags, as JSON.
pub fn from_args<P: Params>(
    m: &clap::ArgMatches,
) -> std::result::Result<serde_json::Value, clap::Error> {
    let p = <P as clap::FromArgMatches>::from_arg_matches(m)?;
    Ok(to_value(&p))
}

/// True when a flag of `cmd`'s (an `augment_args` result) was given on the command line.
pub fn any_given(cmd: &clap::Command, m: &clap::ArgMatches) -> bool {
    cmd.get_arguments().any(|a| {
        let id = a.get_id().as_str();
        matches!(m.try_get_raw(id), Ok(Some(_)))
            && m.value_source(id) == Some(clap::parser::ValueSource::CommandLine)
    })
}
