//! Expansion of a sparse signal into a denser map G_exp with a confidence C ∈ [0, 1].
//!
//! Every method implements [`Expander`]. Patch-based methods share [`aggregate`]: each point k
//! contributes a confidence patch C_k over its (2L+1)² window; patches merge by
//! confidence-weighted interpolation (paper Eq. 1) and max confidence (Eq. 2), and at a source
//! pixel G_exp = G and C = 1.

pub mod adhoc;
pub mod aggregate;
pub mod nearest;
pub mod none;
pub mod s3;
pub mod slic;

use image::RgbImage;
use serde::{Deserialize, Serialize};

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
}

/// The expansion methods the CLI knows.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum ExpansionKind {
    /// The raw signal.
    None,
    /// Each pixel within L takes the nearest point's value (no image).
    Nearest,
    /// Colour-threshold growth, cross-based support windows (paper §3.1).
    Adhoc,
    /// SLIC superpixels (Achanta et al. 2012).
    Slic,
    /// Learned S³ confidence patches (an ONNX model; paper §3.2).
    S3,
}

impl ExpansionKind {
    pub const ALL: [ExpansionKind; 5] = [
        ExpansionKind::None,
        ExpansionKind::Nearest,
        ExpansionKind::Adhoc,
        ExpansionKind::Slic,
        ExpansionKind::S3,
    ];
    pub fn as_str(self) -> &'static str {
        match self {
            ExpansionKind::None => "none",
            ExpansionKind::Nearest => "nearest",
            ExpansionKind::Adhoc => "adhoc",
            ExpansionKind::Slic => "slic",
            ExpansionKind::S3 => "s3",
        }
    }
}

/// Parameters of the baseline expansions, with the documented defaults.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ExpandParams {
    /// L: patch half-size; patches are (2L+1)².
    pub radius: usize,
    /// Inverse-distance confidence `C = 1 / (1 + d / falloff)` (d in px).
    pub falloff_px: f32,
    /// Ad-hoc: largest colour difference (max over R, G, B; 0–255) to the centre pixel.
    pub adhoc_threshold: f32,
    /// SLIC: number of segments (0 = one per 20×20 px).
    pub slic_segments: usize,
    pub slic_compactness: f32,
    pub slic_iterations: usize,
    /// The learned expansion.
    #[serde(default)]
    pub s3: s3::S3Params,
}

impl Default for ExpandParams {
    fn default() -> Self {
        ExpandParams {
            radius: 8,
            falloff_px: 2.0,
            adhoc_threshold: 20.0,
            slic_segments: 0,
            slic_compactness: 10.0,
            slic_iterations: 10,
            s3: s3::S3Params::default(),
        }
    }
}

impl ExpandParams {
    pub fn validate(&self) -> Result<()> {
        if self.radius == 0 || self.radius > 64 {
            return Err(Error::input(
                "--radius",
                format!("must be in 1..=64, got {}", self.radius),
            ));
        }
        if !(self.falloff_px > 0.0 && self.falloff_px.is_finite()) {
            return Err(Error::input("--falloff", "must be a positive number"));
        }
        if !(self.adhoc_threshold >= 0.0 && self.adhoc_threshold.is_finite()) {
            return Err(Error::input(
                "--adhoc-threshold",
                "must be a non-negative number",
            ));
        }
        if !(self.slic_compactness > 0.0 && self.slic_compactness.is_finite()) {
            return Err(Error::input(
                "--slic-compactness",
                "must be a positive number",
            ));
        }
        if self.slic_iterations == 0 {
            return Err(Error::input("--slic-iterations", "must be at least 1"));
        }
        self.s3.validate()
    }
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

/// The expander for a kind.
pub fn make_expander(kind: ExpansionKind, params: &ExpandParams) -> Result<Box<dyn Expander>> {
    make_expander_with(kind, params, &crate::control::Control::default())
}

/// The expander for a kind, reporting progress to and stopping on `control` where the method
/// runs long enough to need it (S³'s network).
pub fn make_expander_with(
    kind: ExpansionKind,
    params: &ExpandParams,
    control: &crate::control::Control,
) -> Result<Box<dyn Expander>> {
    params.validate()?;
    Ok(match kind {
        ExpansionKind::None => Box::new(none::NoExpansion),
        ExpansionKind::Nearest => Box::new(nearest::Nearest {
            radius: params.radius,
            falloff_px: params.falloff_px,
        }),
        ExpansionKind::Adhoc => Box::new(adhoc::Adhoc {
            radius: params.radius,
            threshold: params.adhoc_threshold,
            falloff_px: params.falloff_px,
        }),
        ExpansionKind::Slic => Box::new(slic::SlicExpander {
            radius: params.radius,
            falloff_px: params.falloff_px,
            slic: slic::SlicParams {
                segments: params.slic_segments,
                compactness: params.slic_compactness,
                iterations: params.slic_iterations,
                enforce_connectivity: true,
            },
        }),
        ExpansionKind::S3 => {
            let mut e = s3::S3Expander::new(&params.s3)?;
            e.control = control.clone();
            Box::new(e)
        }
    })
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
