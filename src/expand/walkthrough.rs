//! `mine` (registered only in the library's unit tests): the method of the walk-through in
//! `docs/ARCHITECTURE.md`, written exactly as it says (a unit test compares this file with the
//! document's code). Registered by one line, it runs through every unit test that iterates the
//! registry — the CLI's choices and flags, `compare`, the app's menu and columns, and the
//! contribution inspector's property test — without any other change.

// walk-through begins
use image::RgbImage;
use serde::{Deserialize, Serialize};

use super::aggregate::{aggregate, PatchSink};
use super::{check_sizes, Common, Expander, Expansion, ExpansionId, Method, MethodInfo};
use super::{inverse_distance, MethodParams};
use crate::control::Control;
use crate::signal::SparseSignal;
use crate::Result;

pub const ID: ExpansionId = ExpansionId::declare("mine");

#[derive(clap::Args, Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct MineParams {
    /// Mine: how far it reaches (px).
    #[arg(id = "mine_reach", long = "mine-reach", default_value_t = 3)]
    pub reach: usize,
}
impl Default for MineParams {
    fn default() -> Self {
        MineParams { reach: 3 }
    }
}
impl MethodParams for MineParams {}

pub struct MineMethod;
pub static METHOD: MineMethod = MineMethod;

impl Method for MineMethod {
    type Params = MineParams;
    fn info(&self) -> MethodInfo {
        MethodInfo {
            id: ID,
            label: "mine",
            help: "A square of reach px around each point",
            colour: [200, 120, 255],
            key: Some('8'),
            uses_image: false,
        }
    }
    fn expander(&self, c: &Common, p: &MineParams, _: &Control) -> Result<Box<dyn Expander>> {
        Ok(Box::new(Mine {
            reach: p.reach.min(c.radius),
            falloff: c.falloff_px,
        }))
    }
}

struct Mine {
    reach: usize,
    falloff: f32,
}

impl Expander for Mine {
    fn name(&self) -> &'static str {
        ID.as_str()
    }
    fn expand(&self, image: &RgbImage, signal: &SparseSignal) -> Result<Expansion> {
        check_sizes(image, signal)?;
        let (w, h, r) = (signal.width, signal.height, self.reach);
        Ok(aggregate(signal, |p, acc| {
            let (cx, cy) = (p.x as usize, p.y as usize);
            for y in cy.saturating_sub(r)..(cy + r + 1).min(h) {
                for x in cx.saturating_sub(r)..(cx + r + 1).min(w) {
                    let d = (x.abs_diff(cx).pow(2) + y.abs_diff(cy).pow(2)) as f32;
                    acc.add(y * w + x, p.value, inverse_distance(d.sqrt(), self.falloff));
                }
            }
        }))
    }
}
// walk-through ends

#[cfg(test)]
mod tests {
    /// The document's walk-through is this file's code, line for line.
    #[test]
    fn the_architecture_walk_through_is_this_file() {
        let root = env!("CARGO_MANIFEST_DIR");
        let src = std::fs::read_to_string(format!("{root}/src/expand/walkthrough.rs")).unwrap();
        let doc = std::fs::read_to_string(format!("{root}/docs/ARCHITECTURE.md")).unwrap();
        let code = src
            .split("// walk-through begins\n")
            .nth(1)
            .and_then(|s| s.split("// walk-through ends").next())
            .unwrap();
        let block = doc
            .split("```rust\n")
            .find(|b| b.contains("declare(\"mine\")"))
            .and_then(|b| b.split("```").next())
            .expect("docs/ARCHITECTURE.md has the walk-through's code");
        let lines = |s: &str| {
            s.lines()
                .map(str::trim_end)
                .filter(|l| !l.is_empty())
                .map(String::from)
                .collect::<Vec<_>>()
        };
        assert_eq!(lines(block), lines(code));
    }

    #[test]
    fn the_walk_through_method_is_everywhere_the_registry_reaches() {
        assert!(crate::expand::all().contains(&super::ID));
        let cmd = <crate::expand::ExpandArgs as clap::Args>::augment_args(clap::Command::new("t"));
        assert!(cmd
            .get_arguments()
            .any(|a| a.get_long() == Some("mine-reach")));
    }
}
