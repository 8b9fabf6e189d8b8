//! The app's state, apart from its drawing: no egui type lives here. It changes only through
//! [`AppState::apply`] (a [`Command`] from a panel, a shortcut or a test) and
//! [`AppState::receive`] (the worker's results); the panels read it and emit commands.

use std::collections::{HashMap, HashSet};
use std::path::PathBuf;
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

mod apply;
mod jobs;
mod receive;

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
    /// File reads and writes in flight (dataset folders, exports), off the UI thread.
    pub(super) files: super::files::Files,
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
        let files = super::files::Files::new(wake.clone());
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
            files,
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

    /// What the file jobs in flight do (the oldest), if any: a dataset opening, an export.
    pub fn files_busy(&self) -> Option<&str> {
        self.files.busy()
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
