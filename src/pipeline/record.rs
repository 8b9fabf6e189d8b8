//! What a run records (the `metrics.json` schema): the scene, the signal, each expansion and
//! guidance with its metrics, timings and confidence analysis, and the base.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::config::EvalParams;
use crate::expand::{self, ExpandConfig, Expansion, ExpansionId};
use crate::guide::{self, GuidanceId, GuideConfig};
use crate::metrics::{ConfidenceAnalysis, CoverageCurve, RegionMetrics};
use crate::scene::Representation;
use crate::signal::SignalInfo;
use crate::stereo::StereoParams;
use crate::Map;

/// Thresholds n of "% of pixels improved by > n" (the supplementary's table), in the scene's unit.
pub const IMPROVED_THRESHOLDS: [f32; 4] = [2.0, 1.0, 0.5, 0.0];

#[derive(Clone, Debug, Serialize)]
pub struct SceneInfo {
    pub name: String,
    pub width: usize,
    pub height: usize,
    pub representation: &'static str,
    pub unit: &'static str,
    /// `representation`, typed (not written: the name above is).
    #[serde(skip)]
    pub repr: Representation,
    pub has_right: bool,
    pub has_gt: bool,
    pub has_calib: bool,
    pub has_base: bool,
    pub max_disp: Option<u32>,
}

/// The expanded signal on its own.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct ExpandedStats {
    /// Fraction of pixels with C > 0 (source points included).
    pub density: f64,
    /// Points expanded into patches.
    pub patches: usize,
    /// Fraction of pixels with C > τ.
    pub confident_density: f64,
    /// Mean |G_exp − GT| over expanded pixels (not source points) with C > τ and valid GT.
    pub avg_error_confident: Option<f64>,
    /// Mean |G_exp − GT| over all expanded pixels (not source points) with valid GT.
    pub avg_error_expanded: Option<f64>,
    pub conf_threshold: f32,
    /// Confidence near edges at matched density: mean |G_exp − GT| of the most confident
    /// expanded pixels in the `edges` band, as many as a quarter of the band's pixels (valid GT,
    /// not source points) — the same count for every method. `None` without GT, or when the
    /// method expands fewer pixels than that in the band.
    pub edge_top_quarter_error: Option<f64>,
}

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Timings {
    pub expansion: f64,
    pub guidance: f64,
    pub total: f64,
}

/// One expansion × guidance, as `metrics.json` records it.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RunRecord {
    pub expansion: ExpansionId,
    pub guidance: GuidanceId,
    /// `null` without ground truth.
    pub metrics: Option<RegionMetrics>,
    pub expanded: ExpandedStats,
    /// How good the expansion's C is: sparsification curves and AUSE, calibration, error by
    /// distance to the GT edge (`metrics::confidence`); `null` without GT.
    #[serde(default)]
    pub confidence_analysis: Option<ConfidenceAnalysis>,
    /// Guidance `none` only: the metrics (over every valid-GT pixel) of the expansion's most
    /// confident pixels at every 2 % of coverage up to its own (`metrics::coverage`), for
    /// comparisons at matched coverage (`eval --region matched`); absent for the other
    /// guidances and without GT.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub coverage_curve: Option<CoverageCurve>,
    /// % of pixels whose error against the GT dropped by more than n versus the base D
    /// (keys ">2", ">1", ">0.5", ">0", in the scene's unit); `null` without base or GT, or for
    /// guidance `none`.
    pub improved_vs_base: Option<BTreeMap<String, f64>>,
    /// The guidance's own statistics, its fields at this level (`gsm`: `stereo_raw_density`,
    /// the fraction of pixels the matcher kept after the consistency check; `gdc`: `gdc`, what
    /// the correction did).
    #[serde(flatten)]
    pub stats: BTreeMap<String, serde_json::Value>,
    pub timings_ms: Timings,
}

impl RunRecord {
    /// Where the run sorts in a table: by guidance, then method, in registry order (the paper's
    /// Table 6 layout).
    pub fn table_order(&self) -> (Option<usize>, Option<usize>) {
        (
            guide::all().iter().position(|g| *g == self.guidance),
            expand::all().iter().position(|e| *e == self.expansion),
        )
    }
}

/// A run with its maps.
pub struct RunOutput {
    pub record: RunRecord,
    pub expansion: Expansion,
    /// The guided result (guidance `none`: G_exp itself, invalid where C = 0).
    pub output: Map,
}

/// The base estimate D alone ("no correction").
#[derive(Clone, Debug, Serialize)]
pub struct BaseRecord {
    /// `file` (from --base) or `stereo` (the built-in matcher).
    pub source: &'static str,
    pub metrics: Option<RegionMetrics>,
    /// The matcher: fraction of pixels kept after the consistency check.
    pub raw_density: Option<f64>,
    pub time_ms: f64,
}

/// `metrics.json`.
#[derive(Clone, Debug, Serialize)]
pub struct Report {
    /// The build that made it (version, commit, built-in model).
    pub superdense: crate::build_info::BuildInfo,
    pub scene: SceneInfo,
    pub sparse: SignalInfo,
    pub base: Option<BaseRecord>,
    pub expand_params: ExpandConfig,
    pub eval_params: EvalParams,
    pub stereo_params: Option<StereoParams>,
    pub guide_params: GuideConfig,
    /// What each method that ran records beyond its parameters, under its own key (S³:
    /// `s3_model`, the model with its training record; absent without `s3` runs).
    #[serde(flatten)]
    pub provenance: BTreeMap<String, serde_json::Value>,
    pub runs: Vec<RunRecord>,
}

pub use crate::expand::s3::S3ModelRecord;
