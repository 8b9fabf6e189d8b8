//! Scene → sparse signal → expansion → guidance → metrics, and the report that records it.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Instant;

use serde::Serialize;

use crate::expand::{make_expander, ExpandParams, Expansion, ExpansionKind};
use crate::export::{self, figure};
use crate::guide::{output, GuidanceKind};
use crate::metrics::{evaluate_regions, improved_percent, RegionMetrics, RegionParams, Regions};
use crate::scene::{formats, Scene};
use crate::signal::{SignalInfo, SparseSignal};
use crate::{Error, Map, Result};

/// How results are evaluated.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EvalParams {
    pub regions: RegionParams,
    /// τ: an expanded pixel is "confident" when C > τ.
    pub conf_threshold: f32,
}

impl Default for EvalParams {
    fn default() -> Self {
        EvalParams {
            regions: RegionParams::default(),
            conf_threshold: 0.5,
        }
    }
}

/// Thresholds n of "% of pixels improved by > n" (the supplementary's table).
pub const IMPROVED_THRESHOLDS: [f32; 4] = [2.0, 1.0, 0.5, 0.0];

#[derive(Clone, Debug, Serialize)]
pub struct SceneInfo {
    pub name: String,
    pub width: usize,
    pub height: usize,
    pub representation: &'static str,
    pub unit: &'static str,
    pub has_right: bool,
    pub has_gt: bool,
    pub has_calib: bool,
    pub has_base: bool,
    pub max_disp: Option<u32>,
}

/// The expanded signal on its own.
#[derive(Clone, Debug, Serialize, PartialEq)]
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
}

#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Timings {
    pub expansion: f64,
    pub guidance: f64,
    pub total: f64,
}

/// One expansion × guidance, as `metrics.json` records it.
#[derive(Clone, Debug, Serialize)]
pub struct RunRecord {
    pub expansion: &'static str,
    pub guidance: &'static str,
    /// `null` without ground truth.
    pub metrics: Option<RegionMetrics>,
    pub expanded: ExpandedStats,
    /// % of pixels whose error against the GT dropped by more than n versus the base D
    /// (keys ">2", ">1", ">0.5", ">0"); `null` without base or GT, or for guidance `none`.
    pub improved_vs_base: Option<BTreeMap<String, f64>>,
    pub timings_ms: Timings,
}

/// A run with its maps.
pub struct RunOutput {
    pub record: RunRecord,
    pub expansion: Expansion,
    /// The guided result (guidance `none`: G_exp itself, invalid where C = 0).
    pub output: Map,
}

#[derive(Clone, Debug, Serialize)]
pub struct BaseRecord {
    pub metrics: Option<RegionMetrics>,
}

/// `metrics.json`.
#[derive(Clone, Debug, Serialize)]
pub struct Report {
    pub scene: SceneInfo,
    pub sparse: SignalInfo,
    /// The base estimate D alone ("no correction"), when one is given.
    pub base: Option<BaseRecord>,
    pub expand_params: ExpandParams,
    pub eval_params: EvalParams,
    pub runs: Vec<RunRecord>,
}

/// Runs expansions and guidance on one scene and signal; regions are computed once.
pub struct Evaluator<'a> {
    pub scene: &'a Scene,
    pub signal: &'a SparseSignal,
    pub eval: EvalParams,
    regions: Option<Regions>,
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1000.0
}

impl<'a> Evaluator<'a> {
    pub fn new(scene: &'a Scene, signal: &'a SparseSignal, eval: EvalParams) -> Result<Self> {
        if !(eval.conf_threshold >= 0.0 && eval.conf_threshold < 1.0) {
            return Err(Error::input("--conf-threshold", "must be in [0, 1)"));
        }
        if (signal.width, signal.height) != (scene.width(), scene.height()) {
            return Err(Error::input(
                "sparse signal",
                "size does not match the scene",
            ));
        }
        let regions = scene
            .gt
            .as_ref()
            .map(|gt| Regions::new(gt, &signal.mask(), scene.representation, &eval.regions));
        Ok(Evaluator {
            scene,
            signal,
            eval,
            regions,
        })
    }

    pub fn scene_info(&self) -> SceneInfo {
        let s = self.scene;
        SceneInfo {
            name: s.name.clone(),
            width: s.width(),
            height: s.height(),
            representation: s.representation.as_str(),
            unit: s.representation.unit(),
            has_right: s.right.is_some(),
            has_gt: s.gt.is_some(),
            has_calib: s.calib.is_some(),
            has_base: s.base.is_some(),
            max_disp: s.max_disp,
        }
    }

    fn metrics(&self, pred: &Map) -> Option<RegionMetrics> {
        let (gt, regions) = (self.scene.gt.as_ref()?, self.regions.as_ref()?);
        Some(evaluate_regions(
            pred,
            gt,
            regions,
            self.scene.representation,
            self.scene.calib.as_ref(),
        ))
    }

    /// The base estimate's own metrics.
    pub fn base_record(&self) -> Option<BaseRecord> {
        self.scene.base.as_ref().map(|b| BaseRecord {
            metrics: self.metrics(b),
        })
    }

    /// Guidance kinds this scene supports.
    pub fn available_guidance(&self) -> Vec<GuidanceKind> {
        let mut g = vec![GuidanceKind::None];
        if self.scene.base.is_some() {
            g.push(GuidanceKind::Output);
        }
        g
    }

    fn expanded_stats(&self, e: &Expansion) -> ExpandedStats {
        let tau = self.eval.conf_threshold;
        let n = e.confidence.len().max(1) as f64;
        let confident = e.confidence.data.iter().filter(|&&c| c > tau).count() as f64 / n;
        let (mut errors_conf, mut errors_all) = (Vec::new(), Vec::new());
        if let Some(gt) = &self.scene.gt {
            let src = self.signal.mask();
            for i in 0..gt.len() {
                let (g, v, c) = (gt.data[i], e.value.data[i], e.confidence.data[i]);
                if src[i] || g.is_nan() || v.is_nan() || c <= 0.0 {
                    continue;
                }
                let err = (v - g).abs() as f64;
                errors_all.push(err);
                if c > tau {
                    errors_conf.push(err);
                }
            }
        }
        let mean = |v: &[f64]| {
            (!v.is_empty() && self.scene.gt.is_some())
                .then(|| v.iter().sum::<f64>() / v.len() as f64)
        };
        ExpandedStats {
            density: e.density(),
            patches: e.patches,
            confident_density: confident,
            avg_error_confident: mean(&errors_conf),
            avg_error_expanded: mean(&errors_all),
            conf_threshold: tau,
        }
    }

    /// Expands only (no guidance, no metrics).
    pub fn expand(&self, kind: ExpansionKind, params: &ExpandParams) -> Result<Expansion> {
        make_expander(kind, params)?.expand(&self.scene.left, self.signal)
    }

    /// One expansion under one guidance, evaluated.
    pub fn run(
        &self,
        kind: ExpansionKind,
        guidance: GuidanceKind,
        params: &ExpandParams,
    ) -> Result<RunOutput> {
        let t0 = Instant::now();
        let expansion = self.expand(kind, params)?;
        let t_exp = ms(t0);
        self.guide(kind, guidance, expansion, t_exp)
    }

    /// Guidance and evaluation of an expansion already computed (so `compare` expands once
    /// per method and reuses it for every guidance).
    pub fn guide(
        &self,
        kind: ExpansionKind,
        guidance: GuidanceKind,
        expansion: Expansion,
        t_exp: f64,
    ) -> Result<RunOutput> {
        let t1 = Instant::now();
        let output = match guidance {
            GuidanceKind::None => expansion.value.clone(),
            GuidanceKind::Output => {
                let base = self.scene.base.as_ref().ok_or_else(|| {
                    Error::input(
                        "--guidance output",
                        "needs a base estimate D: give --base FILE",
                    )
                })?;
                output::fuse(&expansion, base)?
            }
        };
        let t_guide = ms(t1);
        let improved_vs_base = match (guidance, &self.scene.base, &self.scene.gt, &self.regions) {
            (GuidanceKind::Output, Some(base), Some(gt), Some(r)) => {
                let p = improved_percent(base, &output, gt, &r.all, &IMPROVED_THRESHOLDS);
                Some(
                    IMPROVED_THRESHOLDS
                        .iter()
                        .zip(p)
                        .map(|(t, v)| (format!(">{t}"), v))
                        .collect(),
                )
            }
            _ => None,
        };
        let record = RunRecord {
            expansion: kind.as_str(),
            guidance: guidance.as_str(),
            metrics: self.metrics(&output),
            expanded: self.expanded_stats(&expansion),
            improved_vs_base,
            timings_ms: Timings {
                expansion: t_exp,
                guidance: t_guide,
                total: t_exp + t_guide,
            },
        };
        Ok(RunOutput {
            record,
            expansion,
            output,
        })
    }

    /// The value range shared by every picture of this scene: the GT's, else the signal's.
    pub fn display_range(&self) -> (f32, f32) {
        let from_signal = || {
            let m = self.signal.to_map();
            m.valid_range()
        };
        self.scene
            .gt
            .as_ref()
            .and_then(|g| g.valid_range())
            .or_else(from_signal)
            .unwrap_or((0.0, 1.0))
    }

    pub fn report(&self, expand_params: &ExpandParams, runs: Vec<RunRecord>) -> Report {
        Report {
            scene: self.scene_info(),
            sparse: self.signal.info(self.scene.gt.as_ref()),
            base: self.base_record(),
            expand_params: expand_params.clone(),
            eval_params: self.eval.clone(),
            runs,
        }
    }

    /// Writes a run's pictures (PNG) and maps (`.npy`, NaN = invalid) into `dir`.
    pub fn write_run(&self, dir: &Path, run: &RunOutput) -> Result<Vec<String>> {
        let (lo, hi) = self.display_range();
        let mut written = Vec::new();
        let mut png = |name: &str, img: image::RgbImage| -> Result<()> {
            export::write_png(&dir.join(name), &img)?;
            written.push(name.to_string());
            Ok(())
        };
        png(
            "sparse_over_left.png",
            figure::render_sparse_over(&self.scene.left, self.signal, lo, hi),
        )?;
        png(
            "expanded.png",
            figure::render_values(&run.expansion.value, lo, hi),
        )?;
        png(
            "confidence.png",
            figure::render_confidence(&run.expansion.confidence),
        )?;
        png("output.png", figure::render_values(&run.output, lo, hi))?;
        if let Some(gt) = &self.scene.gt {
            png("gt.png", figure::render_values(gt, lo, hi))?;
            png("error.png", figure::render_error(&run.output, gt))?;
        }
        if let Some(base) = &self.scene.base {
            png("base.png", figure::render_values(base, lo, hi))?;
        }
        for (name, map) in [
            ("expanded.npy", &run.expansion.value),
            ("confidence.npy", &run.expansion.confidence),
            ("output.npy", &run.output),
        ] {
            formats::write_map(&dir.join(name), map)?;
            written.push(name.to_string());
        }
        Ok(written)
    }
}
