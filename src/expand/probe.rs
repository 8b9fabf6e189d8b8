//! `probe` (registered only in the library's unit tests): a square patch of constant
//! confidence around every point. It exists to prove that one file and one registry line add a
//! method everywhere: the CLI's `--expansion` choices and its `--probe-confidence` flag, the
//! app's method menu, the compare table (see the unit tests of the
//! CLI and of the app).

use image::RgbImage;
use serde::{Deserialize, Serialize};

use super::aggregate::{aggregate, PatchSink};
use super::explain::{explain_patches, Explanation};
use super::{
    check_sizes, Common, Expander, Expansion, ExpansionId, Method, MethodInfo, MethodParams,
};
use crate::control::Control;
use crate::signal::{SparsePoint, SparseSignal};
use crate::{Error, Result};

pub const ID: ExpansionId = ExpansionId::declare("probe");

#[derive(clap::Args, Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ProbeParams {
    /// Probe: the confidence of every patch pixel.
    #[arg(id = "probe_confidence", long = "probe-confidence", default_value_t = 0.5)]
    pub confidence: f32,
    /// Probe: panic while expanding (a stand-in for a bug, for the tests of how one is
    /// reported).
    #[arg(id = "probe_panic", long = "probe-panic")]
    pub panic: bool,
}

impl Default for ProbeParams {
    fn default() -> Self {
        ProbeParams {
            confidence: 0.5,
            panic: false,
        }
    }
}

impl MethodParams for ProbeParams {
    fn validate(&self) -> Result<()> {
        if !(self.confidence > 0.0 && self.confidence <= 1.0) {
            return Err(Error::param("probe_confidence", "must be in (0, 1]"));
        }
        Ok(())
    }
}

pub struct ProbeMethod;
pub static METHOD: ProbeMethod = ProbeMethod;

impl Method for ProbeMethod {
    type Params = ProbeParams;
    fn info(&self) -> MethodInfo {
        MethodInfo {
            id: ID,
            label: "probe",
            help: "Test-only: constant-confidence square patches",
            colour: [200, 120, 255],
            key: Some('9'),
            uses_image: false,
        }
    }
    fn expander(&self, c: &Common, p: &ProbeParams, _: &Control) -> Result<Box<dyn Expander>> {
        Ok(Box::new(Probe {
            radius: c.radius,
            confidence: p.confidence,
            panic: p.panic,
        }))
    }
}

struct Probe {
    radius: usize,
    confidence: f32,
    panic: bool,
}

impl Probe {
    fn patch<S: PatchSink>(&self, p: &SparsePoint, acc: &mut S) {
        let (w, h, l) = (acc.width(), acc.height(), self.radius);
        let (cx, cy) = (p.x as usize, p.y as usize);
        for y in cy.saturating_sub(l)..(cy + l + 1).min(h) {
            for x in cx.saturating_sub(l)..(cx + l + 1).min(w) {
                acc.add(y * w + x, p.value, self.confidence);
            }
        }
    }
}

impl Expander for Probe {
    fn name(&self) -> &'static str {
        ID.as_str()
    }
    fn expand(&self, image: &RgbImage, signal: &SparseSignal) -> Result<Expansion> {
        check_sizes(image, signal)?;
        assert!(!self.panic, "probe: asked to panic (a stand-in for a bug)");
        Ok(aggregate(signal, |p, acc| self.patch(p, acc)))
    }
    fn explain(&self, image: &RgbImage, signal: &SparseSignal, x: usize, y: usize) -> Result<Explanation> {
        check_sizes(image, signal)?;
        let all = 0..signal.points.len();
        Ok(explain_patches(self.name(), signal, all, (x, y), self.radius, |_, p, s| {
            self.patch(p, s)
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::expand::{all, make_expander, ExpandConfig};

    #[test]
    fn the_probe_is_registered_and_expands() {
        assert!(all().contains(&ID));
        let mut cfg = ExpandConfig::default();
        cfg.set(
            ID,
            &ProbeParams {
                confidence: 0.25,
                ..Default::default()
            },
        );
        let mut m = crate::Map::invalid(8, 8);
        m.data[4 * 8 + 4] = 10.0;
        let signal = SparseSignal::from_map(&m, "test");
        let image = RgbImage::new(8, 8);
        let e = make_expander(ID, &cfg).unwrap().expand(&image, &signal).unwrap();
        assert_eq!(e.confidence.get(4, 4), 1.0);
        assert_eq!(e.confidence.get(5, 4), 0.25);
        assert_eq!(e.value.get(5, 4), 10.0);
    }
}
