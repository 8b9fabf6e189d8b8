//! Output guidance (paper Eq. 3): D_out = G_exp·C + D·(1−C).

use super::{Guidance, GuidanceId, GuidanceInfo, Guided, Input, Requires};
use crate::expand::Expansion;
use crate::registry::NoParams;
use crate::{Error, Map, Result};

pub const ID: GuidanceId = GuidanceId::declare("output");

pub struct OutputGuidance;
pub static GUIDANCE: OutputGuidance = OutputGuidance;

impl Guidance for OutputGuidance {
    type Params = NoParams;
    fn info(&self) -> GuidanceInfo {
        GuidanceInfo {
            id: ID,
            label: "output",
            help: "Output guidance, paper Eq. 3: D_out = G_exp·C + D·(1−C) on a base estimate D",
            requires: Requires {
                base: true,
                ..Requires::default()
            },
            corrects_base: true,
        }
    }
    fn apply(&self, input: &Input, _: &NoParams) -> Result<Guided> {
        Ok(Guided::plain(fuse(input.expanded, input.base(ID)?)?))
    }
}

/// Fuses an expansion into a base estimate D. Where nothing expanded (C = 0) D is kept; where D
/// is invalid, D_out = G_exp if anything expanded there, else invalid.
pub fn fuse(expansion: &Expansion, base: &Map) -> Result<Map> {
    let (g, c) = (&expansion.value, &expansion.confidence);
    if !g.same_size(base) {
        return Err(Error::input(
            "output guidance",
            format!(
                "base estimate is {}x{} but the expansion is {}x{}",
                base.width, base.height, g.width, g.height
            ),
        ));
    }
    let data = (0..base.len())
        .map(|i| {
            let (gv, cv, dv) = (g.data[i], c.data[i], base.data[i]);
            if cv <= 0.0 || gv.is_nan() {
                dv
            } else if dv.is_nan() {
                gv
            } else {
                gv * cv + dv * (1.0 - cv)
            }
        })
        .collect();
    Ok(Map {
        width: base.width,
        height: base.height,
        data,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eq3_blends_by_confidence() {
        let e = Expansion {
            value: Map::from_values(3, 1, vec![10.0, 10.0, f32::NAN]),
            confidence: Map::from_values(3, 1, vec![1.0, 0.25, 0.0]),
            patches: 1,
        };
        let d = Map::from_values(3, 1, vec![2.0, 2.0, 2.0]);
        let out = fuse(&e, &d).unwrap();
        assert_eq!(out.data, vec![10.0, 4.0, 2.0]);
    }
}
