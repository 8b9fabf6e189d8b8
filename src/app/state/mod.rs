//! The app's state, apart from its drawing: no egui type lives here. It changes only through
//! [`AppState::apply`] (a [`Command`] from a panel, a shortcut or a test) and
//! [`AppState::receive`] (the worker's results); the panels read it and emit commands.

use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use super::dataset::Browser;
pub use super::settings::{Command, Settings, Transform};
use super::worker::{self, LoadSpec, Loaded, Request, Response, RunKey, Worker};
use crate::evaluate::Plan;
use crate::expand::explain::Explanation;
use crate::expand::ExpansionId;
use crate::guide::gsm::GsmParams;
use crate::guide::{self, GuidanceId};
use crate::pipeline::{PipelineConfig, RunOutput, Slices};
use crate::Map;

/// The app's state.
pub struct AppState {
    pub settings: Settings,
    pub(super) worker: Worker,
    pub(super) wake: Arc<dyn Fn() + Send + Sync>,
    pub(super) load: LoadSpec,
    pub(super) loaded: Option<Box<Loaded>>,
    pub(super) error: Option<String>,
    /// A result to read that is not an error (the report of *fit S³ to this scene*).
    pub(super) notice: Option<String>,
    pub(super) cache: HashMap<String, Arc<RunOutput>>,
    /// The run ids last sent to the worker (it computes them in this order).
    pub(super) sent: Vec<String>,
    /// Runs the user cancelled, or that failed: not asked for again until the selection changes.
    pub(super) stopped: HashSet<String>,
    /// The shown runs' ids when `stopped` was last cleared.
    pub(super) selection: Vec<String>,
    /// The last density sweep of this scene, and whether its window is open.
    pub(super) sweep: Option<Vec<crate::sweep::SweepRow>>,
    pub(super) show_sweep: bool,
    pub(super) sweep_text: String,
    /// The edge-band half-width the side panel shows (applied by reloading).
    pub(super) edge_width: usize,
    /// GSM's consistency-check trust threshold the side panel shows (applied by reloading).
    /// The side panel's draft of the guidances' parameters (applied by reloading).
    pub(super) guide_draft: crate::guide::GuideConfig,
    pub(super) range: Option<(f32, f32)>,
    pub(super) hover: Option<(usize, usize)>,
    pub(super) slices: Option<Box<Slices>>,
    pub(super) sample_text: String,
    pub(super) status_line: String,
    /// A rerun recording being built or sent: its outcome arrives here.
    pub(super) recording: Option<std::sync::mpsc::Receiver<Result<String, String>>>,
    /// Runs received since the app last looked (screenshots wait for results to settle).
    pub(super) results: u64,
    /// The dataset browser (a dataset and its per-frame results), and whether it shows.
    pub(super) browser: Option<Box<Browser>>,
    pub(super) show_browser: bool,
    /// The contribution inspector's pixel and its explanations, and whether it shows.
    pub(super) inspection: Option<Box<Inspection>>,
    pub(super) show_inspector: bool,
    /// The confidence-analysis panel (sparsification, calibration, edge profile).
    pub(super) show_confidence: bool,
    /// Paths asked for and not yet handed to the window's dialogs.
    pub(super) asks: Vec<super::dialogs::Ask>,
    /// Steps of *fit S³ to this scene* (the CLI's self-supervised default; tests take fewer).
    pub(super) fit_steps: usize,
}

/// The inspector at one pixel: one explanation per shown run (its id), or why there is none.
#[derive(Clone, Debug)]
pub struct Inspection {
    pub x: usize,
    pub y: usize,
    /// Run ids asked for (the shown runs when the pixel was clicked or the selection changed).
    pub asked: Vec<String>,
    pub items: Vec<InspectionItem>,
    /// The source (its index in the signal) whose crop and patch the inspector shows, per
    /// run id; the largest share by default.
    pub selected: HashMap<String, usize>,
}

#[derive(Clone, Debug)]
pub struct InspectionItem {
    pub id: String,
    pub expansion: ExpansionId,
    pub result: Result<Explanation, String>,
}

impl Inspection {
    /// The explanation of a run, if it has one.
    pub fn of(&self, id: &str) -> Option<&Explanation> {
        self.items
            .iter()
            .find(|i| i.id == id)
            .and_then(|i| i.result.as_ref().ok())
    }
    /// The source shown in detail for a run.
    pub fn selected_source(&self, id: &str) -> Option<usize> {
        let e = self.of(id)?;
        self.selected
            .get(id)
            .copied()
            .filter(|k| e.sources.iter().any(|s| s.index == *k))
            .or(e.sources.first().map(|s| s.index))
    }
}

/// GSM's settings in a configuration (its defaults if they do not read).
pub fn gsm_params(c: &PipelineConfig) -> GsmParams {
    c.guide.get(guide::gsm::ID).unwrap_or_default()
}

impl AppState {
    /// The state of an app launched with `load` and `settings`; the worker starts loading at
    /// once and calls `wake` whenever a result is ready.
    pub fn new(settings: Settings, load: LoadSpec, wake: Arc<dyn Fn() + Send + Sync>) -> AppState {
        let w = wake.clone();
        let worker = Worker::spawn(move || w());
        worker.send(Request::Load(Box::new(load.clone())));
        let sample_text = load.sample.map(sample_text).unwrap_or_default();
        let error = worker.failed.clone();
        AppState {
            settings,
            worker,
            wake,
            edge_width: load.config.eval.regions.edge_width,
            guide_draft: load.config.guide.clone(),
            load,
            loaded: None,
            error,
            notice: None,
            cache: HashMap::new(),
            sent: Vec::new(),
            stopped: HashSet::new(),
            selection: Vec::new(),
            sweep: None,
            show_sweep: false,
            sweep_text: crate::sweep::SweepSpec::FIG7
                .iter()
                .map(|d| d.to_string())
                .collect::<Vec<_>>()
                .join(","),
            range: None,
            hover: None,
            slices: None,
            sample_text,
            status_line: String::new(),
            recording: None,
            results: 0,
            browser: None,
            show_browser: false,
            inspection: None,
            show_inspector: false,
            show_confidence: false,
            asks: Vec::new(),
            fit_steps: 300,
        }
    }

    /// The paths asked for since the last call (the window opens their dialogs).
    pub fn take_asks(&mut self) -> Vec<super::dialogs::Ask> {
        std::mem::take(&mut self.asks)
    }

    /// Sets a method's path parameter `field` (as its controls named it) to `p`; a value the
    /// method refuses is reported and the settings stay.
    fn set_method_file(&mut self, id: ExpansionId, field: &'static str, p: PathBuf) {
        let mut raw = self.settings.params.raw(id);
        if let Some(o) = raw.as_object_mut() {
            o.insert(field.into(), serde_json::json!(p));
        }
        let mut s = self.settings.clone();
        s.params.methods.set_raw(id, raw);
        match s.params.validate() {
            Ok(()) => self.apply(Command::Settings(Box::new(s))),
            Err(e) => self.error = Some(crate::pipeline::describe_for_people(&e)),
        }
    }

    // ---- queries ----

    pub(super) fn key(&self) -> RunKey {
        RunKey {
            expansion: self.settings.expansion,
            guidance: self.settings.guidance,
            params: self.settings.params.clone(),
        }
    }

    /// The runs the grid shows: the current method, or one per column in compare mode.
    pub fn shown_keys(&self) -> Vec<RunKey> {
        if self.settings.columns && !self.settings.column_methods.is_empty() {
            self.settings
                .column_methods
                .iter()
                .map(|&m| RunKey {
                    expansion: m,
                    ..self.key()
                })
                .collect()
        } else {
            vec![self.key()]
        }
    }

    /// Shown runs that are neither computed nor stopped.
    pub fn wanted(&self) -> Vec<RunKey> {
        if self.loaded.is_none() {
            return Vec::new();
        }
        self.shown_keys()
            .into_iter()
            .filter(|k| {
                let id = k.id();
                !self.cache.contains_key(&id) && !self.stopped.contains(&id)
            })
            .collect()
    }

    /// True once the scene is loaded and every shown run has arrived.
    pub fn has_result(&self) -> bool {
        self.loaded.is_some()
            && self
                .shown_keys()
                .iter()
                .all(|k| self.cache.contains_key(&k.id()))
    }

    /// The computed run of the current settings (compare mode: the first column's).
    pub fn shown_run(&self) -> Option<&RunOutput> {
        let k = self.shown_keys().into_iter().next()?;
        self.cache.get(&k.id()).map(|r| r.as_ref())
    }

    /// The loaded scene (as the worker prepared it).
    pub fn loaded(&self) -> Option<&Loaded> {
        self.loaded.as_deref()
    }

    /// A computed run by its id.
    pub fn run(&self, id: &str) -> Option<&Arc<RunOutput>> {
        self.cache.get(id)
    }

    /// The computed run of `expansion` under the current guidance and parameters.
    pub fn run_of(&self, expansion: ExpansionId) -> Option<&RunOutput> {
        let key = RunKey {
            expansion,
            ..self.key()
        };
        self.cache.get(&key.id()).map(|r| r.as_ref())
    }

    /// How many runs are cached (switching back to any of them is instant).
    pub fn cached_runs(&self) -> usize {
        self.cache.len()
    }

    /// Runs received so far.
    pub fn results(&self) -> u64 {
        self.results
    }

    /// The edge-band half-width: the one the side panel holds, and the shown scene's.
    pub fn edge_width(&self) -> (usize, Option<usize>) {
        (
            self.edge_width,
            self.loaded
                .as_ref()
                .map(|l| l.spec.config.eval.regions.edge_width),
        )
    }

    /// A guidance's parameters: the side panel's draft, and the shown scene's.
    pub fn guide_params(&self, id: GuidanceId) -> (serde_json::Value, Option<serde_json::Value>) {
        (
            self.guide_draft.raw(id),
            self.loaded.as_ref().map(|l| l.spec.config.guide.raw(id)),
        )
    }

    /// GSM's trust threshold: the one the side panel holds, and the shown scene's.
    pub fn gsm_trust(&self) -> (f32, Option<f32>) {
        let trust = |c: &crate::guide::GuideConfig| {
            c.get::<GsmParams>(guide::gsm::ID).unwrap_or_default().trust
        };
        (
            trust(&self.guide_draft),
            self.loaded.as_ref().map(|l| trust(&l.spec.config.guide)),
        )
    }

    /// The shown scene's ground truth.
    pub fn gt(&self) -> Option<&Map> {
        self.loaded.as_ref().and_then(|l| l.scene.gt.as_ref())
    }

    /// The worker's current activity (what, which run, its control).
    pub fn activity(&self) -> Option<worker::Activity> {
        self.worker.status.lock().ok().and_then(|g| g.clone())
    }

    /// True when the shown run `expansion` was cancelled (or failed) and is not asked for again.
    pub fn is_stopped(&self, expansion: ExpansionId) -> bool {
        let key = RunKey {
            expansion,
            ..self.key()
        };
        self.stopped.contains(&key.id())
    }

    /// True when the run `id` was cancelled or failed.
    pub fn is_stopped_id(&self, id: &str) -> bool {
        self.stopped.contains(id)
    }

    /// True when a shown run is stopped.
    pub fn any_shown_stopped(&self) -> bool {
        self.shown_keys()
            .iter()
            .any(|k| self.stopped.contains(&k.id()))
    }

    pub fn hovered(&self) -> Option<(usize, usize)> {
        self.hover
    }
    pub fn slices(&self) -> Option<&Slices> {
        self.slices.as_deref()
    }
    pub fn sample_text(&self) -> &str {
        &self.sample_text
    }
    pub fn seed(&self) -> u64 {
        self.load.seed
    }
    pub fn sweep_text(&self) -> &str {
        &self.sweep_text
    }
    pub fn sweep_rows(&self) -> Option<&[crate::sweep::SweepRow]> {
        self.sweep.as_deref()
    }
    pub fn sweep_shown(&self) -> bool {
        self.show_sweep
    }
    pub fn status_line(&self) -> &str {
        &self.status_line
    }
    pub fn range(&self) -> Option<(f32, f32)> {
        self.range
    }
    /// Where the shown sparse signal came from.
    pub fn signal_source(&self) -> Option<&str> {
        self.loaded.as_ref().map(|l| l.signal_info.source.as_str())
    }
    /// The last error shown in the window.
    pub fn error(&self) -> Option<&str> {
        self.error.as_deref()
    }
    /// A result shown until dismissed (not an error).
    pub fn notice(&self) -> Option<&str> {
        self.notice.as_deref()
    }
    /// True while a 3D recording is being built or sent.
    pub fn recording_busy(&self) -> bool {
        self.recording.is_some()
    }
    /// True when the loaded scene can be shown in 3D (it has a calibration).
    pub fn has_3d(&self) -> bool {
        self.loaded
            .as_ref()
            .is_some_and(|l| crate::scene::geometry::calib_3d(&l.scene).is_some())
    }

    /// The dataset browser, when a dataset is open.
    pub fn browser(&self) -> Option<&Browser> {
        self.browser.as_deref()
    }
    pub fn browser_shown(&self) -> bool {
        self.show_browser && self.browser.is_some()
    }

    /// What the browser's evaluation runs: every expansion under the current guidance, with the
    /// current settings, signal and seed.
    pub fn dataset_plan(&self) -> Plan {
        let mut config = self
            .loaded
            .as_ref()
            .map(|l| l.spec.config.clone())
            .unwrap_or_else(|| self.load.config.clone());
        config.expand = self.settings.params.clone();
        Plan {
            config,
            expansions: crate::expand::all().to_vec(),
            guidances: vec![self.settings.guidance],
            sample: self
                .loaded
                .as_ref()
                .map_or(self.load.sample, |l| l.spec.sample),
            seeds: vec![self.load.seed],
        }
    }

    /// The guidances the loaded scene supports.
    pub fn guidances(&self) -> Vec<GuidanceId> {
        self.loaded
            .as_ref()
            .map(|l| l.guidances.clone())
            .unwrap_or_else(|| vec![guide::none::ID])
    }

    // ---- changes ----

    /// Applies one command: the only place the state changes on a user's behalf.
    pub fn apply(&mut self, c: Command) {
        match c {
            Command::Settings(s) => self.settings = *s,
            Command::OpenPath(p) => self.open_path(p),
            Command::SparseFile(p) => {
                self.sample_text.clear();
                self.reload_with(|l| {
                    l.scene.sparse = Some(p);
                    l.scene.lidar = None;
                    l.sample = None;
                });
            }
            Command::Lidar(p) => {
                self.sample_text.clear();
                self.reload_with(|l| {
                    l.scene.lidar = Some(p);
                    l.scene.sparse = None;
                    l.sample = None;
                });
            }
            Command::SceneSignal => {
                self.sample_text.clear();
                self.reload_with(|l| {
                    l.scene.sparse = None;
                    l.scene.lidar = None;
                    l.sample = None;
                });
            }
            Command::SampleText(t) => self.sample_text = t,
            Command::Seed(s) => self.load.seed = s,
            Command::ApplySample => self.apply_sample(),
            Command::EdgeWidth(w) => self.edge_width = w.clamp(1, 32),
            Command::ApplyEdgeWidth => {
                let w = self.edge_width;
                self.reload_with(|l| l.config.eval.regions.edge_width = w);
            }
            Command::GuideDraft(id, v) => self.guide_draft.0.set_raw(id, v),
            Command::ApplyGuide(id) => {
                let v = self.guide_draft.raw(id);
                match id.guidance().and_then(|g| g.validate(&v)) {
                    Ok(()) => self.reload_with(|l| l.config.guide.0.set_raw(id, v)),
                    Err(e) => self.error = Some(format!("{id}: {e}")),
                }
            }
            Command::Cancel => self.cancel(),
            Command::Retry => self.stopped.clear(),
            Command::DismissError => {
                self.error = None;
                self.notice = None;
            }
            Command::Ask(a) => self.asks.push(*a),
            Command::Note(n) => self.error = Some(n),
            Command::MethodFile(id, field, p) => self.set_method_file(id, field, p),
            Command::SweepText(t) => self.sweep_text = t,
            Command::StartSweep => self.start_sweep(),
            Command::FitS3(p) => self.start_fit(p),
            Command::ShowSweep(on) => self.show_sweep = on && self.sweep.is_some(),
            Command::Range(lo, hi) => self.range = Some((lo, hi)),
            Command::ResetRange => {
                if let Some(l) = &self.loaded {
                    self.range = Some(l.display_range);
                }
            }
            Command::Hover(p) => self.hover = p,
            Command::Click(x, y) => {
                self.inspect(x, y);
                if self.loaded.as_ref().is_some_and(|l| l.info.has_right) {
                    self.worker.send(Request::Slice {
                        key: self.key(),
                        row: y,
                        x,
                    });
                }
            }
            Command::InspectSource(id, k) => {
                if let Some(i) = self.inspection.as_mut() {
                    i.selected.insert(id, k);
                }
            }
            Command::ShowInspector(on) => self.show_inspector = on && self.inspection.is_some(),
            Command::ShowConfidence(on) => self.show_confidence = on,
            Command::MemBudget(mib) => self.reload_with(|l| {
                if let Some(st) = l.config.stereo.as_mut() {
                    st.mem_budget_mib = mib;
                }
            }),
            Command::ExportConfidenceFigure(p) => {
                let r = self.export_confidence_figure(&p);
                self.report_export(r, &p);
            }
            Command::ExportConfidenceTable(p) => {
                let r = self.export_confidence_table(&p);
                self.report_export(r, &p);
            }
            Command::ExportFigure(p) => {
                let r = self.export_figure(&p);
                self.report_export(r, &p);
            }
            Command::ExportTable(p) => {
                let r = self.export_table(&p);
                self.report_export(r, &p);
            }
            Command::ExportView(v, id, p) => {
                let r = self.export_view(v, &id, &p);
                self.report_export(r, &p);
            }
            Command::Record3d(target) => self.record_3d(target),
            Command::OpenDataset(p) => self.show_dataset(Browser::open(&p)),
            Command::PickDataset(name) => {
                if let Some(dir) = self.browser.as_ref().and_then(|b| b.eval_dir.clone()) {
                    self.show_dataset(Browser::open_eval(&dir, Some(&name)));
                }
            }
            Command::EvaluateDataset => {
                let plan = self.dataset_plan();
                let wake = self.wake.clone();
                if let Some(b) = self.browser.as_mut() {
                    if let Err(e) = b.start(plan, wake) {
                        self.error = Some(crate::pipeline::describe_for_people(&e));
                    }
                }
            }
            Command::CancelDataset => {
                if let Some(b) = self.browser.as_mut() {
                    b.cancel();
                }
            }
            Command::ShowDataset(on) => self.show_browser = on,
            Command::DatasetGuidance(g) => {
                if let Some(b) = self.browser.as_mut() {
                    b.guidance = Some(g);
                }
            }
            Command::SortDataset(k) => {
                if let Some(b) = self.browser.as_mut() {
                    b.sort_by(k);
                }
            }
            Command::OpenFrame(id) => self.open_frame(&id),
            Command::ExportDatasetFigure(p) => {
                let r = self.export_dataset_figure(&p);
                self.report_export(r, &p);
            }
            Command::ExportDatasetTable(p) => {
                let r = self.export_dataset_table(&p);
                self.report_export(r, &p);
            }
        }
    }

    /// Shows a dataset in the browser (an error keeps the one shown).
    fn show_dataset(&mut self, b: crate::Result<Browser>) {
        match b {
            Ok(mut b) => {
                // An eval folder's table shows the app's guidance where it has it.
                if b.guidances().contains(&self.settings.guidance) {
                    b.guidance = Some(self.settings.guidance);
                }
                self.status_line = format!(
                    "dataset {} — {} frames ({}, {})",
                    b.dataset.name,
                    b.dataset.frames.len(),
                    b.dataset.kind.as_str(),
                    b.source
                );
                self.browser = Some(Box::new(b));
                self.show_browser = true;
            }
            Err(e) => self.error = Some(crate::pipeline::describe_for_people(&e)),
        }
    }

    /// Loads a frame of the browser's dataset with the current settings, signal and seed (the
    /// shown scene stays if it fails).
    fn open_frame(&mut self, id: &str) {
        let Some(frame) = self.browser.as_ref().and_then(|b| b.frame(id)).cloned() else {
            self.error = Some(format!("frame {id}: not in the open dataset's listing"));
            return;
        };
        self.reload_with(|l| l.scene = frame.spec);
    }

    fn export_dataset_table(&self, p: &Path) -> crate::Result<()> {
        let b = self
            .browser
            .as_ref()
            .ok_or_else(|| crate::Error::input("export", "no dataset is open"))?;
        let t = b.table();
        let text = match p.extension().and_then(|e| e.to_str()) {
            Some("md") => t.markdown(),
            Some("tex") => t.latex(),
            _ => t.csv(),
        };
        crate::io::write_atomic(p, text.as_bytes())
    }

    fn export_dataset_figure(&self, p: &Path) -> crate::Result<()> {
        let b = self
            .browser
            .as_ref()
            .ok_or_else(|| crate::Error::input("export", "no dataset is open"))?;
        let metric = b.metrics()[0];
        let unit = b
            .results
            .values()
            .find_map(|r| r.unit.clone())
            .unwrap_or_default();
        let groups: Vec<(String, Vec<f64>)> = b
            .strips()
            .into_iter()
            .map(|(e, v)| (e.to_string(), v.into_iter().map(|x| x.1).collect()))
            .collect();
        let title = format!(
            "{} — {} per frame, guidance {}",
            b.dataset.name,
            metric.label,
            b.guidance.map_or("–", |g| g.as_str())
        );
        crate::export::plot::strip_plot(p, &title, &format!("{} ({unit})", metric.label), &groups)
    }

    fn report_export(&mut self, r: crate::Result<()>, p: &Path) {
        match r {
            Ok(()) => self.status_line = format!("exported {}", p.display()),
            Err(e) => self.error = Some(crate::pipeline::describe_for_people(&e)),
        }
    }

    /// Takes the worker's results; true when anything arrived.
    pub fn receive(&mut self) -> bool {
        let mut any = self.browser.as_mut().is_some_and(|b| b.poll());
        loop {
            match self.worker.rx.try_recv() {
                Ok(r) => {
                    any = true;
                    self.take(r);
                }
                Err(std::sync::mpsc::TryRecvError::Empty) => break,
                Err(std::sync::mpsc::TryRecvError::Disconnected) => {
                    self.restart_worker();
                    any = true;
                    break;
                }
            }
        }
        self.receive_recording();
        any
    }

    fn take(&mut self, r: Response) {
        match r {
            Response::Loaded(l) => {
                self.status_line = format!(
                    "{} — {}×{} {} · sparse: {} ({} points, {:.2} %)",
                    l.info.name,
                    l.info.width,
                    l.info.height,
                    l.info.representation,
                    l.signal_info.source,
                    l.signal_info.points,
                    100.0 * l.signal_info.density
                );
                if !l.guidances.contains(&self.settings.guidance) {
                    self.settings.guidance = guide::none::ID;
                }
                self.range = Some(l.display_range);
                self.load.seed = l.spec.seed;
                self.loaded = Some(l);
                self.cache.clear();
                self.slices = None;
                self.inspection = None;
                self.sweep = None;
                self.sent.clear();
                self.stopped.clear();
                self.error = None;
                self.notice = None;
            }
            Response::Failed(e) => self.error = Some(e),
            Response::RunFailed {
                generation,
                key,
                error,
            } => {
                if self.same_generation(generation) {
                    self.error = Some(error);
                    self.stopped.insert(key.id());
                    self.sent.retain(|s| s != &key.id());
                }
            }
            Response::Cancelled { generation, key } => {
                if self.same_generation(generation) {
                    self.sent.retain(|s| s != &key.id());
                }
            }
            Response::Run {
                generation,
                key,
                output,
            } => {
                if self.same_generation(generation) {
                    self.cache.insert(key.id(), Arc::new(*output));
                    self.results += 1;
                }
            }
            Response::Sweep { generation, rows } => {
                if self.same_generation(generation) {
                    self.sweep = Some(rows);
                    self.show_sweep = true;
                }
            }
            #[cfg(feature = "train")]
            Response::Fitted {
                generation,
                path,
                report,
            } => {
                if self.same_generation(generation) {
                    let id = crate::expand::s3::ID;
                    let mut p: crate::expand::s3::S3Params =
                        self.settings.params.get(id).unwrap_or_default();
                    p.model = Some(path.clone());
                    self.settings.params.set(id, &p);
                    // A model written again at the same path gives the same run ids.
                    self.cache.retain(|_, r| r.record.expansion != id);
                    self.sent.clear();
                    self.stopped.clear();
                    self.notice = Some(format!(
                        "S³ fitted to this scene; S³ now uses {}\n\n{report}",
                        path.display()
                    ));
                }
            }
            Response::Slice { generation, slices } => {
                if self.same_generation(generation) {
                    self.slices = Some(slices);
                }
            }
            Response::Explain {
                generation,
                x,
                y,
                items,
            } => {
                let current = self.inspection.as_ref().map(|i| (i.x, i.y));
                if self.same_generation(generation) && current == Some((x, y)) {
                    if let Some(i) = self.inspection.as_mut() {
                        i.items = items
                            .into_iter()
                            .map(|(k, result)| InspectionItem {
                                id: k.id(),
                                expansion: k.expansion,
                                result,
                            })
                            .collect();
                    }
                }
            }
        }
    }

    /// Opens the inspector at pixel (x, y) for the shown runs.
    fn inspect(&mut self, x: usize, y: usize) {
        if self.loaded.is_none() {
            return;
        }
        let keys = self.shown_keys();
        // The chosen sources stay while the pixel does (a method switch re-asks).
        let selected = match self.inspection.take() {
            Some(i) if (i.x, i.y) == (x, y) => i.selected,
            _ => HashMap::new(),
        };
        self.inspection = Some(Box::new(Inspection {
            x,
            y,
            asked: keys.iter().map(RunKey::id).collect(),
            items: Vec::new(),
            selected,
        }));
        self.show_inspector = true;
        self.worker.send(Request::Explain { keys, x, y });
    }

    fn inspection_pixel(&self) -> Option<(usize, usize)> {
        self.inspection.as_ref().map(|i| (i.x, i.y))
    }

    fn same_generation(&self, generation: u64) -> bool {
        self.loaded
            .as_ref()
            .is_some_and(|l| l.generation == generation)
    }

    /// Tells the worker which runs are wanted now, when that changed; a running computation
    /// that is no longer wanted is cancelled (a slider drag does not queue every value).
    pub fn sync_requests(&mut self) {
        if self.loaded.is_none() {
            return;
        }
        let shown: Vec<String> = self.shown_keys().iter().map(RunKey::id).collect();
        if shown != self.selection {
            self.stopped.clear();
            self.selection = shown.clone();
        }
        // The inspector follows the shown runs (another method, other settings).
        if let Some((x, y)) = self.inspection_pixel() {
            if self.inspection.as_ref().is_some_and(|i| i.asked != shown) {
                self.inspect(x, y);
            }
        }
        let wanted = self.wanted();
        let ids: Vec<String> = wanted.iter().map(RunKey::id).collect();
        if ids == self.sent {
            return;
        }
        if let Some(a) = self.activity() {
            if a.run
                .as_ref()
                .is_some_and(|r| r != worker::SWEEP_ID && r != worker::FIT_ID && !ids.contains(r))
            {
                a.control.cancel();
            }
        }
        self.worker.send(Request::Runs(wanted));
        self.sent = ids;
    }

    /// Cancels the running computation and every shown run not computed yet: the network
    /// stops at its next batch, other stages at their next boundary.
    fn cancel(&mut self) {
        if let Some(a) = self.activity() {
            if let Some(r) = a.run {
                a.control.cancel();
                self.stopped.insert(r);
            }
        }
        for k in self.wanted() {
            self.stopped.insert(k.id());
        }
        self.worker.send(Request::Runs(Vec::new()));
        self.sent.clear();
    }

    /// Loads a folder or a left image (errors show in the window; the current scene stays).
    fn open_path(&mut self, p: PathBuf) {
        let s = p.display().to_string();
        self.settings.recent.retain(|r| r != &s);
        self.settings.recent.insert(0, s);
        self.settings.recent.truncate(super::settings::RECENT);
        let mut load = self.load.clone();
        load.scene = crate::scene::SceneSpec {
            path: Some(p),
            ..Default::default()
        };
        self.send_load(load);
    }

    /// The worker thread ended (a failure outside every guarded computation, which is a bug):
    /// says so as an internal error, starts a new worker and reloads the shown scene, so the
    /// window is never left waiting for a thread that is gone.
    fn restart_worker(&mut self) {
        if self.worker.failed.is_some() {
            return;
        }
        let w = self.wake.clone();
        self.worker = Worker::spawn(move || w());
        let e = crate::Error::internal("the app's worker", "the thread stopped; restarted it");
        self.error = Some(self.worker.failed.clone().unwrap_or_else(|| e.to_string()));
        let load = self
            .loaded
            .take()
            .map(|l| l.spec.clone())
            .unwrap_or_else(|| self.load.clone());
        self.sent.clear();
        self.worker.send(Request::Load(Box::new(load)));
    }

    /// Asks for a scene; a run in progress is cancelled first (its result would belong to the
    /// scene being replaced). If the load fails, the shown scene's runs are asked for again.
    fn send_load(&mut self, load: LoadSpec) {
        if let Some(a) = self.activity() {
            if a.run.is_some() {
                a.control.cancel();
            }
        }
        self.worker.send(Request::Load(Box::new(load)));
    }

    /// Reloads the shown scene with its load spec changed by `f` (errors show in the window;
    /// the current scene stays until the new one has loaded).
    fn reload_with(&mut self, f: impl FnOnce(&mut LoadSpec)) {
        let mut load = self
            .loaded
            .as_ref()
            .map(|l| l.spec.clone())
            .unwrap_or_else(|| self.load.clone());
        f(&mut load);
        self.send_load(load);
    }

    /// Redraws the sparse signal of the current scene (the scene stays if the text is wrong).
    fn apply_sample(&mut self) {
        let text = self.sample_text.trim();
        let sample = if text.is_empty() {
            None
        } else {
            match text.parse::<crate::signal::SampleSpec>() {
                Ok(s) => Some(s),
                Err(e) => {
                    self.error = Some(format!("--sample: {e}"));
                    return;
                }
            }
        };
        let seed = self.load.seed;
        self.reload_with(|l| {
            l.sample = sample;
            l.seed = seed;
        });
    }

    /// Starts a density sweep of the shown scene: the shown methods under the current guidance
    /// at the densities typed in the side panel (the plot opens when it is done).
    fn start_sweep(&mut self) {
        let parsed: Result<Vec<f64>, _> = self
            .sweep_text
            .split(',')
            .map(|t| t.trim().parse::<f64>())
            .collect();
        let densities = match parsed {
            Ok(d) if !d.is_empty() && d.iter().all(|d| *d > 0.0 && *d <= 1.0) => d,
            _ => {
                self.error = Some(format!(
                    "sweep: densities {:?} are not comma-separated fractions in (0, 1]",
                    self.sweep_text
                ));
                return;
            }
        };
        let mut expansions: Vec<ExpansionId> =
            self.shown_keys().iter().map(|k| k.expansion).collect();
        expansions.dedup();
        self.worker.send(Request::Sweep {
            densities,
            expansions,
            guidance: self.settings.guidance,
            params: self.settings.params.clone(),
        });
    }

    /// Asks the worker to fit S³ (its current model) to the shown scene's signal.
    fn start_fit(&mut self, out: PathBuf) {
        #[cfg(feature = "train")]
        {
            if self.loaded.is_none() {
                self.error = Some("fit S³: no scene loaded".into());
                return;
            }
            let model = self
                .settings
                .params
                .get::<crate::expand::s3::S3Params>(crate::expand::s3::ID)
                .ok()
                .and_then(|p| p.model);
            let steps = self.fit_steps;
            self.worker.send(Request::Fit { out, model, steps });
        }
        #[cfg(not(feature = "train"))]
        {
            let _ = out;
            self.error = Some("fit S³: this build has no training (feature `train`)".into());
        }
    }

    /// Hands the scene, the base and every cached run to rerun on a thread of its own.
    fn record_3d(&mut self, target: Option<PathBuf>) {
        #[cfg(feature = "rerun")]
        {
            let Some(l) = &self.loaded else {
                self.error = Some("3D: no scene loaded".into());
                return;
            };
            let (scene, signal) = (l.scene.clone(), l.signal.clone());
            let base = l.base.as_ref().map(|b| b.0.clone());
            let mut runs: Vec<Arc<RunOutput>> = self.cache.values().cloned().collect();
            runs.sort_by_key(|r| (r.record.guidance.as_str(), r.record.expansion.as_str()));
            let notes = self.metrics_table().table().markdown();
            let (tx, rx) = std::sync::mpsc::channel();
            let wake = self.wake.clone();
            let spawned = std::thread::Builder::new()
                .name("superdense-rerun".into())
                .spawn(move || {
                    let refs: Vec<&RunOutput> = runs.iter().map(|r| r.as_ref()).collect();
                    let r = crate::pipeline::scene_log(
                        &scene,
                        &signal,
                        base.as_ref(),
                        &refs,
                        notes,
                        false,
                    )
                    .and_then(|log| match &target {
                        Some(p) => log.save(p).map(|_| format!("saved {}", p.display())),
                        None => log
                            .spawn()
                            .map(|_| format!("sent {} runs to the rerun viewer", refs.len())),
                    });
                    let _ = tx.send(r.map_err(|e| crate::pipeline::describe_for_people(&e)));
                    wake();
                });
            match spawned {
                Ok(_) => self.recording = Some(rx),
                Err(e) => {
                    self.error = Some(format!(
                        "3D: could not start the recording thread ({e}; not caused by the input)"
                    ))
                }
            }
        }
        #[cfg(not(feature = "rerun"))]
        {
            let _ = target;
            self.error = Some("3D: built without the `rerun` feature".into());
        }
    }

    /// Picks up the outcome of a 3D recording.
    fn receive_recording(&mut self) {
        let Some(rx) = &self.recording else { return };
        match rx.try_recv() {
            Ok(Ok(msg)) => {
                self.status_line = msg;
                self.recording = None;
            }
            Ok(Err(e)) => {
                self.error = Some(e);
                self.recording = None;
            }
            Err(std::sync::mpsc::TryRecvError::Empty) => {}
            Err(std::sync::mpsc::TryRecvError::Disconnected) => {
                self.error = Some("3D: the recording thread stopped".into());
                self.recording = None;
            }
        }
    }

    /// For the frame benchmark: a zoom and a range set as if by the user.
    pub fn bench_input(&mut self, zoom: Option<f32>, range: Option<(f32, f32)>) {
        if let Some(z) = zoom {
            if self.settings.transform.zoom < z {
                self.settings.transform.zoom = z;
            }
        }
        if range.is_some() {
            self.range = range;
        }
    }
}

/// The signal picker's text of a sample spec.
pub fn sample_text(s: crate::signal::SampleSpec) -> String {
    match s {
        crate::signal::SampleSpec::Uniform(f) => format!("uniform:{f}"),
        crate::signal::SampleSpec::Lines(n) => format!("lines:{n}"),
        crate::signal::SampleSpec::Radar(n) => format!("radar:{n}"),
    }
}

/// The built-in sample at a quarter of its size (the unit tests' scene).
#[cfg(test)]
pub fn small_load() -> LoadSpec {
    LoadSpec {
        scene: crate::scene::SceneSpec {
            scale: Some(0.25),
            ..Default::default()
        },
        sample: None,
        seed: 0,
        config: PipelineConfig::default(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::expand;
    use std::time::{Duration, Instant};

    fn state() -> AppState {
        AppState::new(Settings::default(), small_load(), Arc::new(|| {}))
    }

    fn settle(s: &mut AppState, what: &str, done: impl Fn(&AppState) -> bool) {
        let start = Instant::now();
        while !done(s) {
            assert!(
                start.elapsed() < Duration::from_secs(120),
                "timed out: {what}"
            );
            s.receive();
            s.sync_requests();
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// The logic without a window: commands change the state, the worker's results arrive,
    /// a bad command leaves the shown scene and reports why.
    #[test]
    fn commands_drive_the_state_without_a_window() {
        let mut s = state();
        settle(&mut s, "the first result", AppState::has_result);
        let first = s.cached_runs();
        assert_eq!(first, 1);
        // Compare mode: three columns, three runs.
        let mut set = s.settings.clone();
        set.columns = true;
        s.apply(Command::Settings(Box::new(set)));
        assert_eq!(s.shown_keys().len(), 3);
        assert_eq!(s.cells().1, 3);
        settle(&mut s, "the columns", AppState::has_result);
        // The table ranks by number: one best Avg among the output runs.
        let t = s.metrics_table();
        let avg = t.column("Avg (px)").unwrap();
        assert!(t.best().iter().any(|&(_, j)| j == avg));
        // A bad signal text keeps the scene and says why.
        s.apply(Command::SampleText("uniform:nope".into()));
        s.apply(Command::ApplySample);
        assert!(s.error().is_some_and(|e| e.contains("--sample")));
        assert!(s.loaded().is_some());
        s.apply(Command::DismissError);
        assert!(s.error().is_none());
        // A bad sweep text too.
        s.apply(Command::SweepText("0,2".into()));
        s.apply(Command::StartSweep);
        assert!(s.error().is_some_and(|e| e.contains("sweep")));
        // Every view of a computed run renders; the figure has a legend per colouring.
        let (cells, _) = s.cells();
        for (v, id, _) in &cells {
            assert!(s.render_cell(*v, id).is_some(), "{v} of {id}");
        }
        let f = s.figure().unwrap();
        assert_eq!(f.legends.len(), 3);
        // The edge band re-evaluates by reloading with the new width.
        s.apply(Command::EdgeWidth(5));
        s.apply(Command::ApplyEdgeWidth);
        settle(&mut s, "the wider band", |s| s.edge_width().1 == Some(5));
        // A guidance's own settings (GDC's k here, through the guidance registry's controls)
        // re-run by reloading with them; a bad one is refused naming it, the scene kept.
        let k = |v: serde_json::Value| v["k"].as_u64();
        let (mut draft, _) = s.guide_params(guide::gdc::ID);
        draft["k"] = 20.into();
        s.apply(Command::GuideDraft(guide::gdc::ID, draft.clone()));
        assert_eq!(k(s.guide_params(guide::gdc::ID).0), Some(20));
        s.apply(Command::ApplyGuide(guide::gdc::ID));
        settle(&mut s, "GDC with k 20", |s| {
            s.guide_params(guide::gdc::ID).1.and_then(k) == Some(20)
        });
        draft["k"] = 0.into();
        s.apply(Command::GuideDraft(guide::gdc::ID, draft));
        s.apply(Command::ApplyGuide(guide::gdc::ID));
        assert!(
            s.error().is_some_and(|e| e.contains("gdc")),
            "{:?}",
            s.error()
        );
        assert_eq!(s.guide_params(guide::gdc::ID).1.and_then(k), Some(20));
        s.apply(Command::DismissError);
        // A bad setting is named by what it means, not by a CLI flag.
        let mut set = s.settings.clone();
        set.params.set(
            expand::adhoc::ID,
            &expand::adhoc::AdhocParams { threshold: -1.0 },
        );
        set.columns = false;
        s.apply(Command::Settings(Box::new(set)));
        settle(&mut s, "the refused run", |s| s.error().is_some());
        let e = s.error().unwrap_or_default();
        assert!(e.starts_with("Ad-hoc: largest colour difference"), "{e}");
        assert!(!e.contains("--"), "{e}");
    }

    /// *Fit S³ to this scene* writes a model, reports it beside the baselines and switches S³
    /// to it; a fit cancelled midway writes nothing and leaves the app idle.
    #[cfg(feature = "train")]
    #[test]
    fn fit_s3_to_the_shown_scene_writes_a_model_and_switches_to_it() {
        use crate::expand::s3::{S3Params, ID};
        let mut s = state();
        settle(&mut s, "the first result", AppState::has_result);
        s.fit_steps = 20;
        let d = tempfile::tempdir().unwrap();
        let out = d.path().join("fitted.onnx");
        s.apply(Command::FitS3(out.clone()));
        settle(&mut s, "the fit", |s| {
            s.error().is_some() || s.notice().is_some()
        });
        assert!(s.error().is_none(), "{:?}", s.error());
        let note = s.notice().unwrap_or_default().to_string();
        for row in [
            "| nearest |",
            "| adhoc |",
            "| s3 before fitting (rate 1) |",
            "| s3 fitted (rate 1) |",
        ] {
            assert!(note.contains(row), "{note}");
        }
        assert!(out.is_file());
        let p: S3Params = s.settings.params.get(ID).unwrap();
        assert_eq!(p.model.as_deref(), Some(out.as_path()));
        // Cancelled: nothing written, the scene still shown.
        s.apply(Command::DismissError);
        s.fit_steps = 1_000_000;
        let never = d.path().join("cancelled.onnx");
        s.apply(Command::FitS3(never.clone()));
        settle(&mut s, "the fit to start", |s| {
            s.activity().is_some_and(|a| a.what.starts_with("fitting"))
        });
        s.apply(Command::Cancel);
        settle(&mut s, "the fit to stop", |s| s.activity().is_none());
        assert!(!never.exists());
        assert!(
            s.loaded().is_some() && s.error().is_none(),
            "{:?}",
            s.error()
        );
    }

    /// A density sweep stops on Cancel like a run: no rows arrive and the app is idle, its
    /// scene still shown.
    #[test]
    fn a_sweep_is_cancelled() {
        let mut s = state();
        settle(&mut s, "the first result", AppState::has_result);
        // Many densities: seconds of work, so the sweep is still running when Cancel comes.
        let densities: Vec<String> = (1..=40).map(|i| format!("{}", i as f64 / 100.0)).collect();
        s.apply(Command::SweepText(densities.join(",")));
        s.apply(Command::StartSweep);
        settle(&mut s, "the sweep to start", |s| {
            s.activity().is_some_and(|a| a.what == "density sweep")
        });
        s.apply(Command::Cancel);
        settle(&mut s, "the sweep to stop", |s| s.activity().is_none());
        for _ in 0..20 {
            s.receive();
            std::thread::sleep(Duration::from_millis(10));
        }
        assert!(s.sweep_rows().is_none(), "a cancelled sweep shows no rows");
        assert!(
            s.loaded().is_some() && s.error().is_none(),
            "{:?}",
            s.error()
        );
    }

    /// A response of a scene that has been replaced (an older generation) is dropped: its
    /// error, its sweep and its cancellation do not reach the shown scene.
    #[test]
    fn responses_of_a_replaced_scene_are_dropped() {
        let mut s = state();
        settle(&mut s, "the first result", AppState::has_result);
        let now = s.loaded().map(|l| l.generation).unwrap_or_default();
        let key = s.key();
        let stale = now.wrapping_sub(1);
        s.take(Response::RunFailed {
            generation: stale,
            key: key.clone(),
            error: "a stale failure".into(),
        });
        s.take(Response::Sweep {
            generation: stale,
            rows: Vec::new(),
        });
        assert!(s.error().is_none() && s.sweep_rows().is_none());
        assert!(!s.is_stopped_id(&key.id()));
        // The same responses of the shown scene's generation land.
        s.take(Response::RunFailed {
            generation: now,
            key: key.clone(),
            error: "a failure".into(),
        });
        assert_eq!(s.error(), Some("a failure"));
        assert!(s.is_stopped_id(&key.id()));
    }

    /// A bug in a computation (the test-only probe panics) is shown as an internal error, not
    /// as bad input; the worker lives on, and the next run computes.
    #[test]
    fn a_panic_in_a_run_is_an_internal_error_and_the_worker_goes_on() {
        let mut s = state();
        settle(&mut s, "the first result", AppState::has_result);
        let mut set = s.settings.clone();
        set.expansion = expand::probe::ID;
        set.params.set(
            expand::probe::ID,
            &expand::probe::ProbeParams {
                panic: true,
                ..Default::default()
            },
        );
        s.apply(Command::Settings(Box::new(set)));
        settle(&mut s, "the failed run", |s| {
            s.error().is_some() && s.activity().is_none()
        });
        let e = s.error().unwrap_or_default().to_string();
        assert!(
            e.contains("internal error") && e.contains("please report"),
            "{e}"
        );
        assert!(e.contains("asked to panic"), "{e}");
        assert!(s.is_stopped(expand::probe::ID));
        let mut set = s.settings.clone();
        set.expansion = expand::nearest::ID;
        s.apply(Command::Settings(Box::new(set)));
        settle(&mut s, "the next run", AppState::has_result);
        assert_eq!(
            s.shown_run().map(|r| r.record.expansion),
            Some(expand::nearest::ID)
        );
    }
}
