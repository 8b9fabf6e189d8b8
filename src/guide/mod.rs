//! Guidance: how the expanded signal corrects a depth estimate.

pub mod gdc;
pub mod gsm;
pub mod output;

use serde::{Deserialize, Serialize};

/// Where guidance is applied.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum GuidanceKind {
    /// No fusion: the expanded signal G_exp itself, evaluated where C > 0.
    None,
    /// Output guidance, paper Eq. 3: D_out = G_exp·C + D·(1−C) on a base estimate D.
    Output,
    /// Cost-volume guidance before aggregation: GSM (Eq. 6) for the raw signal, the S³ form
    /// (Eq. 7) for an expansion; needs a stereo pair.
    Gsm,
    /// Graph-based depth correction in 3D (GDC, Eq. 8–9) for the raw signal, S³-GDC (Eq. 10)
    /// for an expansion; needs a base estimate and a calibration (focal length, baseline).
    Gdc,
}

impl GuidanceKind {
    pub fn as_str(self) -> &'static str {
        match self {
            GuidanceKind::None => "none",
            GuidanceKind::Output => "output",
            GuidanceKind::Gsm => "gsm",
            GuidanceKind::Gdc => "gdc",
        }
    }
}
