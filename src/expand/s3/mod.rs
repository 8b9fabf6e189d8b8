//! `s3`: the learned expansion (paper §3.2). A sampled fraction of the points (the sample
//! rate, supplementary §1; the rest stay raw) is expanded into P×P patches whose confidence
//! the ONNX model predicts from the image crop (and the sparse points) around each one; the
//! patches merge by Eq. 1 / Eq. 2 in [`super::aggregate`], G_exp taking the centre's value.
//!
//! Inference runs on tract: one optimised plan per (batch, P), shared by the rayon workers, each
//! with its own state, so both cores work. Predicted patches are cached per (model, image,
//! signal, P) and point: changing the sample rate, or coming back to a setting, reruns the
//! network only for points not seen yet. A point set whose patches would not fit the cache
//! holds none: each network call's patches are merged as they come (`S3Model::predict_runs`).

use std::collections::HashMap;
use std::hash::{Hash, Hasher};
use std::path::PathBuf;
use std::sync::{Arc, Mutex, OnceLock};

use image::RgbImage;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::aggregate::{Accumulator, PatchSink};
use super::explain::{explain_patches, Explanation, Rule};
use super::{
    check_sizes, Common, Expander, Expansion, ExpansionId, Method, MethodInfo, MethodParams,
};
pub use crate::control::Control;
#[cfg(feature = "gui")]
use crate::model::POINTS_SAMPLE_RATE;
use crate::model::{
    patch_pixel, sample_points,
};
use crate::signal::{SparsePoint, SparseSignal};
use crate::{Error, Result};

mod model;

pub use self::model::{run_len, S3Model, POINTS_MIN_BATCH};
use self::model::digest;

/// The stem of the model shipped in `assets/models/` and built into the binary (see
/// docs/TRAINING.md): the one place that names it.
macro_rules! builtin_stem {
    () => {
        "s3-pts-rel"
    };
}

/// The built-in model as the app labels it.
pub const BUILTIN_LABEL: &str = concat!("built-in ", builtin_stem!());
/// The built-in model as reports and metrics.json name it.
pub const BUILTIN_NAME: &str = concat!(
    "built-in ",
    builtin_stem!(),
    " (assets/models/",
    builtin_stem!(),
    ".onnx)"
);

/// The largest `--s3-batch` (and `bench --s3-bench-batch`) accepted.
pub const MAX_BATCH: usize = 4096;

pub fn builtin_bytes() -> Option<&'static [u8]> {
    Some(include_bytes!(concat!(
        "../../../assets/models/",
        builtin_stem!(),
        ".onnx"
    )))
}

/// S³ settings.
#[derive(clap::Args, Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct S3Params {
    /// S³: the ONNX confidence model (default: the built-in one; see the README's model contract).
    #[arg(id = "s3_model", long = "s3-model", alias = "model")]
    pub model: Option<PathBuf>,
    /// S³: fraction of the points expanded; the rest stay raw (supplementary §1). Default: the
    /// model's (1 for the built-in points model, 0.25 for patch models; README's model contract).
    #[arg(id = "s3_sample_rate", long = "s3-sample-rate", alias = "sample-rate")]
    pub sample_rate: Option<f32>,
    /// S³: patch side P (default: the model's; a multiple of 4 for the models trained here).
    #[arg(id = "s3_patch", long = "s3-patch", alias = "patch")]
    pub patch: Option<usize>,
    /// S³: patches per network call (16: fastest per patch here, docs/BENCHMARKS.md). tract's
    /// time per patch grows with the batch once its im2col buffers outgrow the cache.
    #[arg(id = "s3_batch", long = "s3-batch", default_value_t = 16)]
    pub batch: usize,
    /// S³: expanded pixels whose C (Eq. 2) is below this are left unexpanded (G_exp NaN,
    /// C 0); the sparse points stay. 0: every expanded pixel (the paper's S³).
    #[serde(default = "default_min_confidence")]
    #[arg(id = "s3_min_c", long = "s3-min-c", default_value_t = DEFAULT_MIN_CONFIDENCE)]
    pub min_confidence: f32,
    /// Seed of the sample-rate draw.
    #[arg(skip)]
    pub seed: u64,
}

/// See [`S3Params::min_confidence`]. Chosen on the training scenes only (Middlebury 2001–2003,
/// seed 0, uniform 15 % and 2 % and `lines:32`, under output guidance, GSM and GDC: 36 cases;
/// grid 0, 0.3, 0.5, 0.6, 0.7, 0.8; `bench/results/s3_min_c_training.txt`): the value with the
/// lowest mean ratio of Avg to that with no floor (0.978; bad-3 0.932). S³'s low-C pixels steer
/// GSM's Eq. 7 as firmly as confident ones (h = 10): the floor mostly helps GSM (2 %: 0.446 →
/// 0.415 px), leaves output guidance and GDC within ±0.002 px.
pub const DEFAULT_MIN_CONFIDENCE: f32 = 0.6;

fn default_min_confidence() -> f32 {
    DEFAULT_MIN_CONFIDENCE
}

impl Default for S3Params {
    fn default() -> Self {
        S3Params {
            model: None,
            sample_rate: None,
            patch: None,
            batch: 16,
            min_confidence: DEFAULT_MIN_CONFIDENCE,
            seed: 0,
        }
    }
}

impl MethodParams for S3Params {
    fn validate(&self) -> Result<()> {
        if let Some(r) = self.sample_rate.filter(|r| !(*r > 0.0 && *r <= 1.0)) {
            return Err(Error::param(
                "s3_sample_rate",
                format!("must be in (0, 1], got {r}"),
            ));
        }
        if !(0.0..=1.0).contains(&self.min_confidence) {
            return Err(Error::param(
                "s3_min_c",
                format!("must be in [0, 1], got {}", self.min_confidence),
            ));
        }
        if self.batch == 0 || self.batch > MAX_BATCH {
            return Err(Error::param(
                "s3_batch",
                format!("must be in 1..={MAX_BATCH}"),
            ));
        }
        Ok(())
    }
}

/// Cached patches of one (model, image, signal, P): point index → P² confidences.
struct CacheEntry {
    key: (u64, u64, u64, usize),
    patches: HashMap<usize, Arc<[f32]>>,
}

/// At most this many cached confidence values (4 B each): 256 MiB.
pub const CACHE_VALUES: usize = 64 << 20;

fn cache() -> &'static Mutex<Vec<CacheEntry>> {
    static CACHE: OnceLock<Mutex<Vec<CacheEntry>>> = OnceLock::new();
    CACHE.get_or_init(Default::default)
}

/// Forgets every cached patch (benchmarks time the network, not the cache).
pub fn clear_cache() {
    if let Ok(mut c) = cache().lock() {
        c.clear();
    }
}

fn signal_digest(image: &RgbImage, signal: &SparseSignal) -> (u64, u64) {
    let img = digest(image.as_raw());
    let mut h = std::collections::hash_map::DefaultHasher::new();
    for p in &signal.points {
        (p.x, p.y, p.value.to_bits()).hash(&mut h);
    }
    (img, h.finish())
}

/// Adds the P×P confidence patch `conf` of point `pt` (row-major, the contract's placement) to
/// the Eq. 1 / Eq. 2 accumulator; pixels outside the image are dropped.
pub fn add_patch<S: PatchSink>(acc: &mut S, pt: &SparsePoint, conf: &[f32], patch: usize) {
    let (w, h) = (acc.width(), acc.height());
    for r in 0..patch {
        for q in 0..patch {
            if let Some(k) = patch_pixel(pt, r, q, patch, w, h) {
                acc.add(k, pt.value, conf[r * patch + q]);
            }
        }
    }
}

/// `s3`'s id.
pub const ID: ExpansionId = ExpansionId::declare("s3");

/// `s3`'s declaration.
pub struct S3Method;
pub static METHOD: S3Method = S3Method;

impl Method for S3Method {
    type Params = S3Params;
    fn info(&self) -> MethodInfo {
        MethodInfo {
            id: ID,
            label: "S³",
            help: "Learned S³ confidence patches (an ONNX model; paper §3.2)",
            colour: [240, 70, 90],
            key: Some('5'),
            uses_image: true,
        }
    }
    fn expander(&self, _: &Common, p: &S3Params, control: &Control) -> Result<Box<dyn Expander>> {
        let mut e = S3Expander::new(p)?;
        e.control = control.clone();
        Ok(Box::new(e))
    }
    fn uses_common(&self) -> bool {
        false
    }
    fn preflight(&self, p: &S3Params) -> Result<()> {
        if let Some(m) = &p.model {
            // A bad file is refused here, naming it, rather than in the window.
            S3Model::load(Some(m))?;
        }
        Ok(())
    }
    fn provenance(&self, p: &S3Params) -> Option<(&'static str, serde_json::Value)> {
        // Loaded (and cached) already by the runs that used it.
        let m = S3Model::load(p.model.as_deref()).ok()?;
        serde_json::to_value(S3ModelRecord::of(&m))
            .ok()
            .map(|v| ("s3_model", v))
    }
    #[cfg(feature = "gui")]
    fn controls(
        &self,
        ui: &mut eframe::egui::Ui,
        p: &mut S3Params,
        env: &mut dyn super::method::ControlEnv,
    ) {
        use eframe::egui::{self, Slider};
        ui.horizontal(|ui| match p.sample_rate {
            Some(mut rate) => {
                if ui
                    .add(Slider::new(&mut rate, 0.05..=1.0).text("sample rate"))
                    .changed()
                {
                    p.sample_rate = Some(rate);
                }
                if ui
                    .small_button("model's")
                    .on_hover_text("run at the rate the model is made for")
                    .clicked()
                {
                    p.sample_rate = None;
                }
            }
            None => {
                ui.label("sample rate: the model's");
                if ui
                    .small_button("set…")
                    .on_hover_text("choose the fraction of points expanded")
                    .clicked()
                {
                    // Loaded (and cached) by the run already; the slider starts at its rate.
                    let own = S3Model::load(p.model.as_deref()).map(|m| m.info.sample_rate);
                    p.sample_rate = Some(own.unwrap_or(POINTS_SAMPLE_RATE));
                }
            }
        });
        let mut patch = p.patch.unwrap_or(16);
        let slider = Slider::new(&mut patch, 8..=32).step_by(4.0).text("patch P");
        if ui.add(slider).changed() {
            p.patch = Some(patch);
        }
        ui.add(Slider::new(&mut p.min_confidence, 0.0..=1.0).text("C floor"))
            .on_hover_text(
                "merged pixels whose C is below this are left unexpanded \
                 (--s3-min-c; 0: the paper's S³, every pixel)",
            );
        ui.horizontal(|ui| {
            let name = p.model.as_ref().map_or(BUILTIN_LABEL.to_string(), |m| {
                m.file_name()
                    .map_or(m.display().to_string(), |f| f.to_string_lossy().into())
            });
            ui.label(format!("model: {name}"))
                .on_hover_ui(|ui| model_record_ui(ui, p.model.as_deref()));
            if ui.small_button("model…").clicked() {
                env.ask_file("model", "ONNX model", &["onnx"]);
            }
            if p.model.is_some() && ui.small_button("built-in").clicked() {
                p.model = None;
            }
        });
        fn model_record_ui(ui: &mut egui::Ui, model: Option<&std::path::Path>) {
            ui.set_max_width(560.0);
            match S3Model::load(model) {
                Ok(m) => {
                    ui.strong(&m.name);
                    let record = S3ModelRecord::of(&m);
                    egui::Grid::new("s3-model-record")
                        .num_columns(2)
                        .show(ui, |ui| {
                            ui.label("sample rate");
                            ui.label(format!("{} (the default)", record.sample_rate));
                            ui.end_row();
                            for (k, v) in &record.metadata {
                                ui.label(k.trim_start_matches("superdense."));
                                ui.add(egui::Label::new(v).wrap());
                                ui.end_row();
                            }
                        });
                }
                Err(e) => {
                    ui.colored_label(egui::Color32::from_rgb(230, 80, 80), e.to_string());
                }
            }
        }
    }
}

/// Which S³ model a report's `s3` runs used: its name and every `superdense.*` key of its
/// `metadata_props` (contract, channels, arch, training data, recipe, command, steps, held-out
/// scores).
#[derive(Clone, Debug, Serialize)]
pub struct S3ModelRecord {
    pub name: String,
    /// The rate its runs expand at unless `--s3-sample-rate` says otherwise.
    pub sample_rate: f32,
    pub metadata: std::collections::BTreeMap<String, String>,
}

impl S3ModelRecord {
    pub fn of(model: &S3Model) -> S3ModelRecord {
        S3ModelRecord {
            name: model.name.clone(),
            sample_rate: model.info.sample_rate,
            metadata: model
                .info
                .props
                .iter()
                .filter(|(k, _)| k.starts_with("superdense."))
                .cloned()
                .collect(),
        }
    }
}

/// The confidence patches of the chosen points, in their order, each shared with the cache.
struct Patches(Vec<Arc<[f32]>>);

impl Patches {
    /// The patch of the `k`-th chosen point.
    fn get(&self, k: usize) -> Option<&[f32]> {
        self.0.get(k).map(|c| &c[..])
    }
}

/// The S³ expander.
pub struct S3Expander {
    pub model: Arc<S3Model>,
    pub patch: usize,
    /// `params.sample_rate`, or the model's own.
    pub sample_rate: f32,
    pub params: S3Params,
    pub control: Control,
    /// Above this many confidence values (chosen points × P²) the patches are merged as the
    /// network gives them instead of being held and cached ([`CACHE_VALUES`]).
    pub stream_above: usize,
}

impl S3Expander {
    pub fn new(params: &S3Params) -> Result<S3Expander> {
        params.validate()?;
        let model = S3Model::load(params.model.as_deref())?;
        let patch = model.patch(params.patch)?;
        Ok(S3Expander {
            sample_rate: params.sample_rate.unwrap_or(model.info.sample_rate),
            model,
            patch,
            params: params.clone(),
            control: Control::default(),
            stream_above: CACHE_VALUES,
        })
    }

    /// The confidence patch of every chosen point, from the cache or the network.
    fn patches(
        &self,
        image: &RgbImage,
        signal: &SparseSignal,
        chosen: &[usize],
    ) -> Result<Patches> {
        let (img, sig) = signal_digest(image, signal);
        let key = (self.model.digest, img, sig, self.patch);
        let cached: HashMap<usize, Arc<[f32]>> = cache()
            .lock()
            .ok()
            .and_then(|c| c.iter().find(|e| e.key == key).map(|e| e.patches.clone()))
            .unwrap_or_default();
        let missing: Vec<usize> = chosen
            .iter()
            .copied()
            .filter(|i| !cached.contains_key(i))
            .collect();
        self.control.set_total(missing.len());
        let centres: Vec<SparsePoint> = missing.iter().map(|&i| signal.points[i]).collect();
        let pp = self.patch * self.patch;
        let conf = self.model.predict(
            image,
            signal,
            &centres,
            self.patch,
            self.params.batch,
            &self.control,
        )?;
        let mut all = cached;
        for (k, &i) in missing.iter().enumerate() {
            all.insert(i, Arc::from(&conf[k * pp..(k + 1) * pp]));
        }
        drop(conf);
        let out = Patches(chosen.iter().filter_map(|i| all.get(i).cloned()).collect());
        if let Ok(mut c) = cache().lock() {
            c.retain(|e| e.key != key);
            c.insert(0, CacheEntry { key, patches: all });
            // Keep the newest entries within the budget.
            let mut used = 0;
            c.retain(|e| {
                used += e.patches.len() * pp;
                used <= CACHE_VALUES
            });
        }
        Ok(out)
    }

    /// [`S3Params::min_confidence`] applied to an expansion.
    fn floor(&self, mut e: Expansion, signal: &SparseSignal) -> Expansion {
        let tau = self.params.min_confidence;
        if tau > 0.0 {
            let source = signal.mask();
            for ((v, c), &raw) in e.value.data.iter_mut().zip(&mut e.confidence.data).zip(&source) {
                if !raw && *c < tau {
                    *v = f32::NAN;
                    *c = 0.0;
                }
            }
        }
        e
    }
}

impl Expander for S3Expander {
    fn name(&self) -> &'static str {
        ID.as_str()
    }

    fn expand(&self, image: &RgbImage, signal: &SparseSignal) -> Result<Expansion> {
        check_sizes(image, signal)?;
        let chosen = sample_points(
            signal.points.len(),
            self.sample_rate,
            self.params.seed,
        );
        let (w, h) = (signal.width, signal.height);
        let p = self.patch;
        // One run of points per thread, each merged into its own accumulator in order, then the
        // accumulators in order: the same sums whether the patches were held or streamed.
        let len = run_len(chosen.len(), rayon::current_num_threads());
        let runs = chosen.len().div_ceil(len);
        if chosen.len() * p * p > self.stream_above {
            // Too many to hold (at full size, 823 k points would be 0.8 GB of patches): each
            // network call's patches are merged as they come, and the cache is left alone.
            self.control.set_total(chosen.len());
            let centres: Vec<SparsePoint> = chosen.iter().map(|&i| signal.points[i]).collect();
            let states = (0..runs).map(|r| (Accumulator::new(w, h), r * len)).collect();
            let accs = self.model.predict_runs(
                image,
                signal,
                &centres,
                p,
                self.params.batch,
                &self.control,
                states,
                |(acc, start), k, conf| {
                    for (q, c) in centres[*start + k..].iter().zip(conf.chunks_exact(p * p)) {
                        add_patch(acc, q, c, p);
                    }
                },
            )?;
            let acc = accs
                .into_iter()
                .map(|(acc, _)| acc)
                .reduce(Accumulator::merge)
                .unwrap_or_else(|| Accumulator::new(w, h));
            return Ok(self.floor(acc.finish(signal, chosen.len()), signal));
        }
        let patches = self.patches(image, signal, &chosen)?;
        let acc = chosen
            .par_chunks(len)
            .enumerate()
            .map(|(part, idx)| {
                let mut acc = Accumulator::new(w, h);
                for (k, &i) in (part * len..).zip(idx) {
                    if let Some(c) = patches.get(k) {
                        add_patch(&mut acc, &signal.points[i], c, p);
                    }
                }
                acc
            })
            .collect::<Vec<_>>();
        let acc = acc
            .into_iter()
            .reduce(Accumulator::merge)
            .unwrap_or_else(|| Accumulator::new(w, h));
        Ok(self.floor(acc.finish(signal, chosen.len()), signal))
    }

    fn explain(&self, image: &RgbImage, signal: &SparseSignal, x: usize, y: usize) -> Result<Explanation> {
        check_sizes(image, signal)?;
        let chosen = sample_points(
            signal.points.len(),
            self.sample_rate,
            self.params.seed,
        );
        // A patch reaches P/2 px from its point (the contract's placement); only the sampled
        // points that near are run (or read from the cache the run left).
        let reach = self.patch / 2;
        let near: Vec<usize> = chosen
            .into_iter()
            .filter(|&i| {
                let p = &signal.points[i];
                (p.x as usize).abs_diff(x) <= reach && (p.y as usize).abs_diff(y) <= reach
            })
            .collect();
        let patches = self.patches(image, signal, &near)?;
        let by_point: HashMap<usize, &[f32]> = near
            .iter()
            .enumerate()
            .filter_map(|(k, &i)| Some((i, patches.get(k)?)))
            .collect();
        let p = self.patch;
        let mut e = explain_patches(self.name(), signal, near.iter().copied(), (x, y), reach, |k, pt, s| {
            if let Some(c) = by_point.get(&k) {
                add_patch(s, pt, c, p);
            }
        });
        if e.rule == Rule::Eq1 && e.confidence < self.params.min_confidence {
            e.rule = Rule::BelowFloor;
            (e.value, e.confidence, e.error) = (None, 0.0, None);
        }
        Ok(e)
    }
}
