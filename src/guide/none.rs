//! Guidance `none`: no fusion; the expanded signal G_exp itself, evaluated where C > 0.

use super::{Guidance, GuidanceId, GuidanceInfo, Guided, Input, Requires};
use crate::registry::NoParams;
use crate::Result;

pub const ID: GuidanceId = GuidanceId::declare("none");

pub struct NoGuidance;
pub static GUIDANCE: NoGuidance = NoGuidance;

impl Guidance for NoGuidance {
    type Params = NoParams;
    fn info(&self) -> GuidanceInfo {
        GuidanceInfo {
            id: ID,
            label: "none",
            help: "No fusion: the expanded signal G_exp itself, evaluated where C > 0",
            requires: Requires::default(),
            corrects_base: false,
        }
    }
    fn apply(&self, input: &Input, _: &NoParams) -> Result<Guided> {
        Ok(Guided::plain(input.expanded.value.clone()))
    }
}
