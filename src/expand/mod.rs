//! Expansion of a sparse signal into a denser map G_exp with a confidence C ∈ [0, 1].
//!
//! Every method implements [`Expander`]. Patch-based methods share [`aggregate`]: each point k
//! contributes a confidence patch C_k over its (2L+1)² window; patches merge by
//! confidence-weighted interpolation (paper Eq. 1) and max confidence (Eq. 2), and at a source
//! pixel G_exp = G and C = 1.

pub mod aggregate;
pub mod explain;
pub mod method;

use std::sync::LazyLock;

use image::RgbImage;
pub use method::{
    Common, Domain, ExpandArgs, ExpandConfig, ExpansionId, Method, MethodInfo, MethodParams,
};

use crate::control::Control;
use crate::signal::SparseSignal;
use crate::{Error, Map, Result};

/// An expanded signal.
#[derive(Clone, Debug)]
pub struct Expansion {
    /// G_exp, `NaN` where nothing expanded.
    pub value: Map,
    /// C ∈ [0, 1], 0 where nothing expanded, 1 at source pixels.
    pub confidence: Map,
    /// How many points were expanded into patches.
    pub patches: usize,
}

impl Expansion {
    /// Fraction of pixels with C > 0.
    pub fn density(&self) -> f64 {
        let n = self.confidence.data.iter().filter(|&&c| c > 0.0).count();
        n as f64 / self.confidence.len().max(1) as f64
    }
}

/// An expansion method: image + sparse signal → G_exp and C.
pub trait Expander: Send + Sync {
    /// The method's CLI name.
    fn name(&self) -> &'static str;
    fn expand(&self, image: &RgbImage, signal: &SparseSignal) -> Result<Expansion>;
    /// What made G_exp and C at pixel (x, y) (inside the image): the points whose patches
    /// cover it and their weights (the contribution inspector). A method that merges patches
    /// replays its own patches through [`explain::explain_patches`].
    fn explain(
        &self,
        image: &RgbImage,
        signal: &SparseSignal,
        x: usize,
        y: usize,
    ) -> Result<explain::Explanation> {
        // A method without an inspector of its own: its run's value and C at the pixel.
        let e = self.expand(image, signal)?;
        Ok(explain::explain_output(self.name(), signal, &e, (x, y)))
    }
}

/// The registry: one line per method (its module, declared here too). The order is the
/// order of every menu, table and plot.
macro_rules! methods {
    ($( $(#[$attr:meta])* $module:ident ),* $(,)?) => {
        $( $(#[$attr])* pub mod $module; )*
        // Statements, not a `vec![]`: an entry may carry `#[cfg(...)]`.
        #[allow(clippy::vec_init_then_push)]
        fn declared() -> Vec<&'static dyn method::DynMethod> {
            let mut v: Vec<&'static dyn method::DynMethod> = Vec::new();
            $( $(#[$attr])* v.push(&$module::METHOD); )*
            v
        }
    };
}

methods! {
    none,
    nearest,
    adhoc,
    slic,
    s3,
    ipbasic,
    fbs,
    #[cfg(test)] probe,
    #[cfg(test)] walkthrough,
}

static REGISTRY: LazyLock<Vec<&'static dyn method::DynMethod>> = LazyLock::new(declared);
static IDS: LazyLock<Vec<ExpansionId>> =
    LazyLock::new(|| REGISTRY.iter().map(|m| m.info().id).collect());

/// Every registered method, in registry order.
pub fn registry() -> &'static [&'static dyn method::DynMethod] {
    &REGISTRY
}

/// Every registered method's id, in registry order.
pub fn all() -> &'static [ExpansionId] {
    &IDS
}

/// Inverse-distance confidence of the baselines (paper §5.4): closer to the source, higher.
#[inline]
pub fn inverse_distance(d_px: f32, falloff_px: f32) -> f32 {
    1.0 / (1.0 + d_px / falloff_px)
}

/// Inverse-distance confidence for every offset of a (2L+1)² patch, computed once per run.
pub struct PatchConfidence {
    radius: usize,
    side: usize,
    table: Vec<f32>,
}

impl PatchConfidence {
    pub fn new(radius: usize, falloff_px: f32) -> Self {
        let side = 2 * radius + 1;
        let l = radius as f32;
        let table = (0..side * side)
            .map(|k| {
                let dx = (k % side) as f32 - l;
                let dy = (k / side) as f32 - l;
                inverse_distance((dx * dx + dy * dy).sqrt(), falloff_px)
            })
            .collect();
        PatchConfidence {
            radius,
            side,
            table,
        }
    }

    /// Confidence at pixel (x, y) of the patch centred on (cx, cy); |x − cx|, |y − cy| ≤ L.
    #[inline]
    pub fn at(&self, x: usize, y: usize, cx: usize, cy: usize) -> f32 {
        self.table[(y + self.radius - cy) * self.side + x + self.radius - cx]
    }
}

/// The expander of method `id` with `config`'s settings.
pub fn make_expander(id: ExpansionId, config: &ExpandConfig) -> Result<Box<dyn Expander>> {
    make_expander_with(id, config, &Control::default())
}

/// The expander of method `id`, reporting progress to and stopping on `control` where the
/// method runs long enough to need it (S³'s network).
pub fn make_expander_with(
    id: ExpansionId,
    config: &ExpandConfig,
    control: &Control,
) -> Result<Box<dyn Expander>> {
    make_expander_in(id, config, control, &Domain::default())
}

/// The expander of method `id` for a scene whose values are in `domain` (what the evaluator
/// calls: IP-Basic reads the representation and calibration).
pub fn make_expander_in(
    id: ExpansionId,
    config: &ExpandConfig,
    control: &Control,
    domain: &Domain,
) -> Result<Box<dyn Expander>> {
    id.method()?
        .expander(&config.common, &config.raw(id), control, domain)
}

pub(crate) fn check_sizes(image: &RgbImage, signal: &SparseSignal) -> Result<()> {
    if (image.width() as usize, image.height() as usize) != (signal.width, signal.height) {
        return Err(Error::input(
            "expansion",
            format!(
                "image is {}x{} but the sparse signal is {}x{}",
                image.width(),
                image.height(),
                signal.width,
                signal.height
            ),
        ));
    }
    Ok(())
}
