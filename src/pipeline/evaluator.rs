//! The evaluator of one scene and signal: it runs each expansion and guidance over the shared
//! stereo state and scores the outputs against the GT.

use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

use image::RgbImage;

use super::config::{EvalParams, PipelineConfig};
use super::record::{
    BaseRecord, ExpandedStats, Report, RunOutput, RunRecord, SceneInfo, Timings,
    IMPROVED_THRESHOLDS,
};
#[cfg(feature = "rerun")]
use super::rerun_log::scene_log;
use super::slices::{SliceVolumes, Slices};
use crate::control::Control;
use crate::expand::explain::Explanation;
use crate::expand::{self, make_expander_in, Domain, ExpandConfig, Expansion, ExpansionId};
use crate::export;
use crate::guide::gsm::{GsmParams, StereoState};
use crate::guide::{self, GuidanceId, GuideConfig, Input, Offers};
use crate::metrics::confidence::{analyse, Truth};
use crate::metrics::{
    evaluate_regions, improved_percent, ConfidenceAnalysis, CoverageCurve, RegionMetrics, Regions,
};
use crate::scene::geometry::{calib_3d, depth_of, disparity_to_repr, repr_to_disparity};
use crate::scene::{formats, Representation, Scene};
use crate::signal::SparseSignal;
use crate::stereo::{self, CostRows, StereoParams, Volume};
use crate::{Error, Map, Result};

/// Runs expansions and guidance on one scene and signal; regions, the base estimate and the raw
/// cost volume are computed once.
pub struct Evaluator {
    pub scene: Arc<Scene>,
    pub signal: Arc<SparseSignal>,
    pub eval: EvalParams,
    /// Every guidance's parameters.
    pub guide: GuideConfig,
    pub(crate) regions: Option<Regions>,
    pub(crate) base: Option<(Map, BaseRecord)>,
    /// Shared by the evaluators of every signal of one scene ([`Evaluator::for_signal`]).
    pub(crate) stereo: Option<Arc<StereoState>>,
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1000.0
}

impl Evaluator {
    /// `stereo`: run the built-in matcher when the scene has a right image (it becomes the base D
    /// unless `--base` gave one, and enables guidance `gsm`).
    pub fn new(
        scene: Arc<Scene>,
        signal: Arc<SparseSignal>,
        config: &PipelineConfig,
    ) -> Result<Self> {
        let stereo = config.stereo.clone();
        config.eval.validate()?;
        config.guide.validate()?;
        let mut ev = Evaluator::bare(scene.clone(), signal, &config.eval, &config.guide)?;
        if let Some(b) = &scene.base {
            let rec = BaseRecord {
                source: "file",
                metrics: ev.metrics(b),
                raw_density: None,
                time_ms: 0.0,
            };
            ev.base = Some((b.clone(), rec));
        }
        let usable = |p: &StereoParams| -> Result<Option<usize>> {
            p.validate()?;
            let Some(right) = &scene.right else {
                return Ok(None);
            };
            let ndisp = scene.max_disp.ok_or_else(|| {
                Error::param(
                    "max_disp",
                    "the stereo matcher needs a disparity range (no calib ndisp, no GT)",
                )
            })? as usize;
            stereo::check_pair(&scene.left, right, ndisp)?;
            // Depth scenes need the calibration to use disparities.
            let ok = scene.representation == Representation::Disparity
                || scene.calib.as_ref().is_some_and(|c| c.has_stereo());
            Ok(ok.then_some(ndisp))
        };
        if let (Some(p), Some(right)) = (stereo, &scene.right) {
            if let Some(ndisp) = usable(&p)? {
                // Refused here, before any volume is allocated, when even the streamed matcher
                // would exceed the memory budget.
                let plan = p.plan(scene.width(), scene.height(), ndisp)?;
                if plan != stereo::Plan::Full {
                    // Buffers kept from earlier (smaller) scenes would only add to the peak.
                    stereo::volume::pool::clear();
                }
                let t = Instant::now();
                let raw = stereo::RawCost::new(&scene.left, right, ndisp, &p, plan);
                let gray = stereo::gray(&scene.left);
                let res = stereo::match_raw(&raw, &gray, &p);
                let time_ms = ms(t);
                if ev.base.is_none() {
                    if let Some(d) = disparity_to_repr(
                        &res.disparity,
                        scene.representation,
                        scene.calib.as_ref(),
                    ) {
                        let rec = BaseRecord {
                            source: "stereo",
                            metrics: ev.metrics(&d),
                            raw_density: Some(res.raw_density),
                            time_ms,
                        };
                        ev.base = Some((d, rec));
                    }
                }
                ev.stereo = Some(Arc::new(StereoState {
                    raw,
                    gray,
                    gray_right: stereo::gray(right),
                    params: p,
                }));
            }
        }
        Ok(ev)
    }

    /// What depends on the signal alone: its size checked, the regions (`noguide` is where it
    /// has no point); no base and no matcher yet.
    fn bare(
        scene: Arc<Scene>,
        signal: Arc<SparseSignal>,
        eval: &EvalParams,
        guide: &GuideConfig,
    ) -> Result<Self> {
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
            eval: eval.clone(),
            guide: guide.clone(),
            regions,
            base: None,
            stereo: None,
        })
    }

    /// The evaluator of another signal on the same scene: the matcher's volume and base
    /// estimate are reused (not recomputed); the regions and the base's metrics follow the new
    /// signal (the `noguide` region depends on it).
    pub fn for_signal(&self, signal: Arc<SparseSignal>) -> Result<Self> {
        let mut ev = Evaluator::bare(self.scene.clone(), signal, &self.eval, &self.guide)?;
        ev.stereo = self.stereo.clone();
        if let Some((b, rec)) = &self.base {
            let rec = BaseRecord {
                metrics: ev.metrics(b),
                ..rec.clone()
            };
            ev.base = Some((b.clone(), rec));
        }
        Ok(ev)
    }

    pub fn scene_info(&self) -> SceneInfo {
        let s = &self.scene;
        SceneInfo {
            name: s.name.clone(),
            width: s.width(),
            height: s.height(),
            representation: s.representation.as_str(),
            unit: s.representation.unit(),
            repr: s.representation,
            has_right: s.right.is_some(),
            has_gt: s.gt.is_some(),
            has_calib: s.calib.is_some(),
            has_base: self.base.is_some(),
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

    /// The evaluation regions (with GT).
    pub fn regions(&self) -> Option<&Regions> {
        self.regions.as_ref()
    }

    /// The base estimate D (from `--base` or the matcher).
    pub fn base(&self) -> Option<&Map> {
        self.base.as_ref().map(|(m, _)| m)
    }

    /// What this scene offers the guidances.
    pub fn offers(&self) -> Offers {
        Offers {
            base: self.base.is_some(),
            stereo: self.stereo.is_some(),
            calib_3d: calib_3d(&self.scene).is_some(),
        }
    }

    /// The guidances this scene supports, in registry order.
    pub fn available_guidance(&self) -> Vec<GuidanceId> {
        let offers = self.offers();
        guide::registry()
            .iter()
            .map(|g| g.info())
            .filter(|i| i.requires.missing(offers).is_none())
            .map(|i| i.id)
            .collect()
    }

    /// The confidence analysis of an expansion (with GT).
    pub fn confidence_analysis(&self, e: &Expansion) -> Option<ConfidenceAnalysis> {
        let (gt, regions) = (self.scene.gt.as_ref()?, self.regions.as_ref()?);
        let source = self.signal.mask();
        let truth = Truth {
            gt,
            source: &source,
            edges: &regions.edges,
            distance: &regions.edge_distance,
            repr: self.scene.representation,
            unit: self.scene.representation.unit(),
        };
        Some(analyse(&e.value, &e.confidence, &truth))
    }

    /// The coverage curve of `value` with the expansion's C over every valid-GT pixel.
    fn coverage_curve(&self, value: &Map, e: &Expansion) -> Option<CoverageCurve> {
        let (gt, regions) = (self.scene.gt.as_ref()?, self.regions.as_ref()?);
        crate::metrics::coverage::curve(
            value,
            &e.confidence,
            &self.signal.mask(),
            gt,
            &regions.all,
            self.scene.representation,
            self.scene.calib.as_ref(),
        )
    }

    /// What made G_exp and C at pixel (x, y) for method `kind` (the contribution inspector),
    /// with the GT at the pixel when the scene has one.
    pub fn explain(
        &self,
        kind: ExpansionId,
        params: &ExpandConfig,
        x: usize,
        y: usize,
    ) -> Result<Explanation> {
        let (w, h) = (self.scene.width(), self.scene.height());
        if x >= w || y >= h {
            return Err(Error::param(
                "pixel",
                format!("({x}, {y}) is outside the {w}x{h} image"),
            ));
        }
        let e = make_expander_in(kind, params, &Control::default(), &self.domain())?.explain(
            &self.scene.left,
            &self.signal,
            x,
            y,
        )?;
        let gt = self.scene.gt.as_ref().map(|g| g.get(x, y));
        Ok(e.with_gt(gt, self.scene.representation))
    }

    fn expanded_stats(&self, e: &Expansion) -> ExpandedStats {
        let tau = self.eval.conf_threshold;
        let n = e.confidence.len().max(1) as f64;
        let confident = e.confidence.data.iter().filter(|&&c| c > tau).count() as f64 / n;
        let (mut errors_conf, mut errors_all) = (Vec::new(), Vec::new());
        // (C, error) of the expanded pixels in the edges band, and the band's size.
        let (mut band, mut band_pixels) = (Vec::new(), 0usize);
        if let Some(gt) = &self.scene.gt {
            let src = self.signal.mask();
            let edges = self.regions.as_ref().map(|r| &r.edges);
            for i in 0..gt.len() {
                let (g, v, c) = (gt.data[i], e.value.data[i], e.confidence.data[i]);
                let in_band = !src[i] && !g.is_nan() && edges.is_some_and(|m| m[i]);
                band_pixels += in_band as usize;
                if src[i] || g.is_nan() || v.is_nan() || c <= 0.0 {
                    continue;
                }
                let err = (v - g).abs() as f64;
                errors_all.push(err);
                if c > tau {
                    errors_conf.push(err);
                }
                if in_band {
                    band.push((c, err));
                }
            }
        }
        let mean = |v: &[f64]| (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64);
        let edge_top_quarter_error = top_quarter_error(&mut band, band_pixels);
        ExpandedStats {
            density: e.density(),
            patches: e.patches,
            confident_density: confident,
            avg_error_confident: mean(&errors_conf),
            avg_error_expanded: mean(&errors_all),
            conf_threshold: tau,
            edge_top_quarter_error,
        }
    }

    /// What the expansions know of the signal's values: the scene's representation and
    /// calibration.
    pub fn domain(&self) -> Domain {
        Domain {
            representation: self.scene.representation,
            calib: self.scene.calib.clone(),
        }
    }

    /// Expands only (no guidance, no metrics).
    pub fn expand(&self, kind: ExpansionId, params: &ExpandConfig) -> Result<Expansion> {
        self.expand_with(kind, params, &Control::default())
    }

    /// Expands with progress and cancellation (S³ reports its patches on `control`).
    pub fn expand_with(
        &self,
        kind: ExpansionId,
        params: &ExpandConfig,
        control: &Control,
    ) -> Result<Expansion> {
        control.check()?;
        make_expander_in(kind, params, control, &self.domain())?
            .expand(&self.scene.left, &self.signal)
    }

    /// One expansion under one guidance, evaluated.
    pub fn run(
        &self,
        kind: ExpansionId,
        guidance: GuidanceId,
        params: &ExpandConfig,
    ) -> Result<RunOutput> {
        self.run_with(kind, guidance, params, &Control::default())
    }

    /// [`Self::run`], stopping with `Error::Cancelled` between stages (and inside S³'s network)
    /// once `control` is cancelled.
    pub fn run_with(
        &self,
        kind: ExpansionId,
        guidance: GuidanceId,
        params: &ExpandConfig,
        control: &Control,
    ) -> Result<RunOutput> {
        self.check_guidance(guidance)?;
        let t0 = Instant::now();
        let expansion = self.expand_with(kind, params, control)?;
        let t_exp = ms(t0);
        control.check()?;
        self.guide(kind, guidance, expansion, t_exp)
    }

    fn check_guidance(&self, guidance: GuidanceId) -> Result<()> {
        let info = guidance.guidance()?.info();
        match info.requires.missing(self.offers()) {
            Some(why) => Err(Error::param("guidance", format!("{guidance} {why}"))),
            None => Ok(()),
        }
    }

    /// True when the scene can be back-projected (GDC, 3D recordings).
    pub fn has_3d(&self) -> bool {
        calib_3d(&self.scene).is_some()
    }

    /// A map of the scene's representation in depth (m); `None` without a calibration.
    pub fn depth_of(&self, m: &Map) -> Option<Map> {
        depth_of(&self.scene, m)
    }

    /// A rerun recording of the scene, the base and `runs` (see [`scene_log`]).
    #[cfg(feature = "rerun")]
    pub fn scene_log(
        &self,
        runs: &[&RunOutput],
        notes: String,
        error_colors: bool,
    ) -> Result<export::recording::SceneLog<'_>> {
        scene_log(
            &self.scene,
            &self.signal,
            self.base(),
            runs,
            notes,
            error_colors,
        )
    }

    /// The guided cost volume of an expansion (GSM's Eq. 6 for the raw signal, Eq. 7 for an
    /// expansion); `right`: the right-reference view.
    pub fn guided_volume(
        &self,
        kind: ExpansionId,
        expansion: &Expansion,
        right: bool,
    ) -> Result<Volume<u16>> {
        let st = self
            .stereo
            .as_ref()
            .ok_or_else(|| Error::param("guidance", "gsm needs a stereo pair"))?;
        let p: GsmParams = self.guide.get(guide::gsm::ID)?;
        st.guided_volume(&self.scene, kind, expansion, right, &p)
    }

    /// Guidance and evaluation of an expansion already computed (so `compare` expands once
    /// per method and reuses it for every guidance).
    pub fn guide(
        &self,
        kind: ExpansionId,
        guidance: GuidanceId,
        expansion: Expansion,
        t_exp: f64,
    ) -> Result<RunOutput> {
        self.check_guidance(guidance)?;
        let t1 = Instant::now();
        let input = Input {
            scene: &self.scene,
            signal: &self.signal,
            base: self.base(),
            stereo: self.stereo.as_deref(),
            expansion: kind,
            expanded: &expansion,
        };
        let g = guidance.guidance()?;
        let guided = g.apply(&input, &self.guide.raw(guidance))?;
        let (output, stats) = (guided.output, guided.stats);
        let t_guide = ms(t1);
        let corrects = g.info().corrects_base;
        let improved_vs_base = match (self.base(), &self.scene.gt, &self.regions) {
            (Some(base), Some(gt), Some(r)) if corrects => {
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
            expansion: kind,
            guidance,
            metrics: self.metrics(&output),
            expanded: self.expanded_stats(&expansion),
            confidence_analysis: self.confidence_analysis(&expansion),
            coverage_curve: (guidance == guide::none::ID)
                .then(|| self.coverage_curve(&output, &expansion))
                .flatten(),
            improved_vs_base,
            stats,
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
        let from_signal = || self.signal.to_map().valid_range();
        self.scene
            .gt
            .as_ref()
            .and_then(|g| g.valid_range())
            .or_else(from_signal)
            .unwrap_or((0.0, 1.0))
    }

    pub fn report(&self, expand_params: &ExpandConfig, runs: Vec<RunRecord>) -> Report {
        Report {
            superdense: crate::build_info::BuildInfo::current(),
            scene: self.scene_info(),
            sparse: self.signal.info(self.scene.gt.as_ref()),
            base: self.base.as_ref().map(|(_, r)| r.clone()),
            expand_params: expand_params.clone(),
            eval_params: self.eval.clone(),
            stereo_params: self.stereo.as_ref().map(|s| s.params.clone()),
            guide_params: self.guide.clone(),
            provenance: expand::all()
                .iter()
                .filter(|&&id| runs.iter().any(|r| r.expansion == id))
                .filter_map(|&id| id.method().ok()?.provenance(&expand_params.raw(id)))
                .map(|(k, v)| (k.to_string(), v))
                .collect(),
            runs,
        }
    }

    /// Writes a run's pictures (PNG, every view of [`crate::views`] that has its maps) and
    /// maps (`.npy`, NaN = invalid) into `dir`.
    pub fn write_run(&self, dir: &Path, run: &RunOutput) -> Result<Vec<String>> {
        let (lo, hi) = self.display_range();
        let mut written = Vec::new();
        let maps = RunMaps { ev: self, run };
        for v in crate::views::registry() {
            if let Some(img) = crate::views::render(v, &maps, lo, hi) {
                let name = format!("{}.png", v.file);
                export::write_png(&dir.join(&name), &img)?;
                written.push(name);
            }
        }
        let mut maps = vec![
            ("expanded.npy", &run.expansion.value),
            ("confidence.npy", &run.expansion.confidence),
            ("output.npy", &run.output),
        ];
        if let Some(base) = self.base() {
            maps.push(("base.npy", base));
        }
        for (name, map) in maps {
            formats::write_map(&dir.join(name), map)?;
            written.push(name.to_string());
        }
        Ok(written)
    }

    /// Cost-volume slices along `row` and cost curves at `x` (paper Fig. 6): raw, GSM-guided by
    /// the raw signal, and S³-guided by `kind`'s expansion, each before and after aggregation.
    pub fn slices(
        &self,
        kind: ExpansionId,
        params: &ExpandConfig,
        row: usize,
        x: usize,
    ) -> Result<Slices> {
        let st = self
            .stereo
            .as_ref()
            .ok_or_else(|| Error::input("slice", "needs a stereo pair (a right image)"))?;
        let (w, h) = (self.scene.width(), self.scene.height());
        if row >= h || x >= w {
            return Err(Error::param(
                if row >= h { "row" } else { "x" },
                format!("({x}, {row}) is outside the {w}x{h} image"),
            ));
        }
        let none = self.expand(expand::none::ID, params)?;
        let exp = self.expand(kind, params)?;
        let p: GsmParams = self.guide.get(guide::gsm::ID)?;
        let plan = st.raw.plan();
        let mut out = Vec::new();
        // The raw volume, widened to the guided volumes' u16 (aggregation is the same for both).
        {
            let (w, _, n) = st.raw.dims();
            let mut cost_row = vec![0u8; w * n];
            st.raw.fill_row(row, &mut cost_row);
            let agg_row = stereo::aggregated_row(&st.raw, &st.gray, &st.params, row, plan);
            let cost_row = cost_row.into_iter().map(u16::from).collect();
            out.push(SliceVolumes::new("raw", cost_row, agg_row, n, x));
        }
        for (name, k, e) in [("gsm", expand::none::ID, &none), ("s3", kind, &exp)] {
            let rows = st.guided_rows(&self.scene, k, e, false, &p)?;
            let (w, _, n) = rows.dims();
            let mut cost_row = vec![0u16; w * n];
            rows.fill_row(row, &mut cost_row);
            let agg_row = stereo::aggregated_row(&*rows, &st.gray, &st.params, row, plan);
            out.push(SliceVolumes::new(name, cost_row, agg_row, n, x));
        }
        let (repr, calib) = (self.scene.representation, self.scene.calib.as_ref());
        let row_of = |m: Option<Map>| -> Vec<f32> {
            (0..w)
                .map(|i| m.as_ref().map(|g| g.get(i, row)).unwrap_or(f32::NAN))
                .collect()
        };
        let gt_row = row_of(
            self.scene
                .gt
                .as_ref()
                .and_then(|g| repr_to_disparity(g, repr, calib)),
        );
        let hint_row = row_of(repr_to_disparity(&exp.value, repr, calib));
        let sparse_row = row_of(repr_to_disparity(&none.value, repr, calib));
        let conf_row = row_of(Some(exp.confidence.clone()));
        Ok(Slices {
            row,
            x,
            ndisp: st.raw.dims().2,
            expansion: kind.as_str(),
            volumes: out,
            gt_row,
            hint_row,
            conf_row,
            sparse_row,
        })
    }
}

/// The mean error of the `band_pixels / 4` most confident of `band`'s (C, |error|) pairs: the
/// edge error at matched density (every method ranked on the same number of pixels). `None`
/// when the expansion covers fewer pixels of the band than that.
pub(super) fn top_quarter_error(band: &mut [(f32, f64)], band_pixels: usize) -> Option<f64> {
    let k = band_pixels / 4;
    (k > 0 && band.len() >= k).then(|| {
        // Most confident first; ties keep pixel order, so the pick is deterministic.
        band.sort_by(|a, b| b.0.total_cmp(&a.0));
        band[..k].iter().map(|p| p.1).sum::<f64>() / k as f64
    })
}

/// A run's maps with its scene's, as the views read them.
pub struct RunMaps<'a> {
    pub ev: &'a Evaluator,
    pub run: &'a RunOutput,
}

impl crate::views::Maps for RunMaps<'_> {
    fn left(&self) -> &RgbImage {
        &self.ev.scene.left
    }
    fn signal(&self) -> &SparseSignal {
        &self.ev.signal
    }
    fn map(&self, r: crate::views::MapRef) -> Option<&Map> {
        use crate::views::MapRef;
        match r {
            MapRef::Gt => self.ev.scene.gt.as_ref(),
            MapRef::Base => self.ev.base(),
            MapRef::Sparse => None,
            MapRef::Expanded => Some(&self.run.expansion.value),
            MapRef::Confidence => Some(&self.run.expansion.confidence),
            MapRef::Output => Some(&self.run.output),
        }
    }
}
