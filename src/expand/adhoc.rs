//! `adhoc` (paper §3.1): from each point, grow a cross-based support window (Zhang et al. 2009):
//! a vertical arm up and down from the centre, then a horizontal arm left and right from every
//! pixel of it, each arm stopping where the colour difference (max over R, G, B) to the centre
//! pixel exceeds the threshold or the arm reaches L. Confidence falls with the distance to the
//! source (§5.4); patches merge by Eq. 1 / Eq. 2.

use image::RgbImage;

use super::aggregate::{aggregate, PatchSink};
use super::explain::{explain_patches, Explanation};
use serde::{Deserialize, Serialize};

use super::{check_sizes, Common, Expander, Expansion, ExpansionId, Method, MethodInfo, MethodParams, PatchConfidence};
use crate::control::Control;
use crate::signal::{SparsePoint, SparseSignal};
use crate::{Error, Result};

pub struct Adhoc {
    pub radius: usize,
    pub threshold: f32,
    pub falloff_px: f32,
}

/// `adhoc`'s id.
pub const ID: ExpansionId = ExpansionId::declare("adhoc");

/// Ad-hoc's own parameters.
#[derive(clap::Args, Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct AdhocParams {
    /// Ad-hoc: largest colour difference to the centre (max over R, G, B; 0–255).
    #[arg(id = "adhoc_threshold", long = "adhoc-threshold", default_value_t = 20.0)]
    pub threshold: f32,
}

impl Default for AdhocParams {
    fn default() -> Self {
        AdhocParams { threshold: 20.0 }
    }
}

impl MethodParams for AdhocParams {
    fn validate(&self) -> Result<()> {
        if !(self.threshold >= 0.0 && self.threshold.is_finite()) {
            return Err(Error::param(
                "adhoc_threshold",
                "must be a non-negative number",
            ));
        }
        Ok(())
    }
}

/// `adhoc`'s declaration.
pub struct AdhocMethod;
pub static METHOD: AdhocMethod = AdhocMethod;

impl Method for AdhocMethod {
    type Params = AdhocParams;
    fn info(&self) -> MethodInfo {
        MethodInfo {
            id: ID,
            label: "ad-hoc",
            help: "Colour-threshold growth, cross-based support windows (paper §3.1)",
            colour: [80, 150, 255],
            key: Some('3'),
            uses_image: true,
        }
    }
    fn expander(&self, c: &Common, p: &AdhocParams, _: &Control) -> Result<Box<dyn Expander>> {
        Ok(Box::new(Adhoc {
            radius: c.radius,
            threshold: p.threshold,
            falloff_px: c.falloff_px,
        }))
    }
    #[cfg(feature = "gui")]
    fn controls(&self, ui: &mut eframe::egui::Ui, p: &mut AdhocParams, _: &mut dyn super::method::ControlEnv) {
        ui.add(eframe::egui::Slider::new(&mut p.threshold, 0.0..=80.0).text("colour threshold"));
    }
}

#[inline]
fn max_diff(a: &[u8], b: &[u8]) -> u8 {
    a[0].abs_diff(b[0])
        .max(a[1].abs_diff(b[1]))
        .max(a[2].abs_diff(b[2]))
}

impl Adhoc {
    /// Point `p`'s patch: its cross-based support window, C by the distance.
    fn patch<S: PatchSink>(&self, px: &[u8], conf: &PatchConfidence, p: &SparsePoint, acc: &mut S) {
        let (w, h) = (acc.width(), acc.height());
        let rgb = |x: usize, y: usize| &px[(y * w + x) * 3..(y * w + x) * 3 + 3];
        let l = self.radius;
        // Differences are integers: "≤ threshold" on the floor of the threshold.
        let tau = self.threshold.floor().clamp(0.0, 255.0) as u8;
        let (cx, cy) = (p.x as usize, p.y as usize);
        let c0 = rgb(cx, cy);
        let ok = |x: usize, y: usize| max_diff(rgb(x, y), c0) <= tau;
        let mut top = cy;
        while top > 0 && cy - (top - 1) <= l && ok(cx, top - 1) {
            top -= 1;
        }
        let mut bottom = cy;
        while bottom + 1 < h && bottom + 1 - cy <= l && ok(cx, bottom + 1) {
            bottom += 1;
        }
        for y in top..=bottom {
            let mut left = cx;
            while left > 0 && cx - (left - 1) <= l && ok(left - 1, y) {
                left -= 1;
            }
            let mut right = cx;
            while right + 1 < w && right + 1 - cx <= l && ok(right + 1, y) {
                right += 1;
            }
            for x in left..=right {
                acc.add(y * w + x, p.value, conf.at(x, y, cx, cy));
            }
        }
    }
}

impl Expander for Adhoc {
    fn name(&self) -> &'static str {
        ID.as_str()
    }
    fn expand(&self, image: &RgbImage, signal: &SparseSignal) -> Result<Expansion> {
        check_sizes(image, signal)?;
        let conf = PatchConfidence::new(self.radius, self.falloff_px);
        Ok(aggregate(signal, |p, acc| self.patch(image.as_raw(), &conf, p, acc)))
    }
    fn explain(&self, image: &RgbImage, signal: &SparseSignal, x: usize, y: usize) -> Result<Explanation> {
        check_sizes(image, signal)?;
        let conf = PatchConfidence::new(self.radius, self.falloff_px);
        let all = 0..signal.points.len();
        Ok(explain_patches(self.name(), signal, all, (x, y), self.radius, |_, p, s| {
            self.patch(image.as_raw(), &conf, p, s)
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::signal::SparsePoint;

    /// Left half dark, right half bright: expansion must not cross the colour edge.
    #[test]
    fn stops_at_colour_edges_and_at_l() {
        let img = RgbImage::from_fn(30, 20, |x, _| {
            if x < 15 {
                image::Rgb([20, 20, 20])
            } else {
                image::Rgb([200, 200, 200])
            }
        });
        let s = SparseSignal {
            width: 30,
            height: 20,
            points: vec![SparsePoint {
                x: 12,
                y: 10,
                value: 3.0,
            }],
            source: "t".into(),
        };
        let e = Adhoc {
            radius: 5,
            threshold: 20.0,
            falloff_px: 2.0,
        }
        .expand(&img, &s)
        .unwrap();
        for y in 0..20usize {
            for x in 0..30usize {
                let inside = x < 15 && x.abs_diff(12) <= 5 && y.abs_diff(10) <= 5;
                assert_eq!(e.confidence.get(x, y) > 0.0, inside, "({x},{y})");
            }
        }
        assert_eq!(e.value.get(14, 12), 3.0);
        assert!(e.confidence.get(14, 10) < e.confidence.get(13, 10));
    }
}
