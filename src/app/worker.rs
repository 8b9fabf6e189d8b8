//! The background worker: loads scenes, runs the matcher, expansions and guidance, and slices,
//! off the UI thread. The UI sends [`Request`]s and polls [`Response`]s; the frame never waits.

use std::collections::VecDeque;
use std::sync::mpsc::{channel, Receiver, Sender, TryRecvError};
use std::sync::{Arc, Mutex};

use crate::control::Control;
use crate::error::guarded;
use crate::expand::explain::Explanation;
use crate::expand::{ExpandConfig, ExpansionId};
use crate::guide::GuidanceId;
use crate::metrics::Regions;
use crate::pipeline::{
    describe_for_people, BaseRecord, Evaluator, PipelineConfig, RunOutput, SceneInfo, Slices,
};
use crate::scene::{load_scene, Scene, SceneSpec};
use crate::signal::{build_signal, SampleSpec, SignalInfo, SparseSignal};
use crate::sweep::{SweepRow, SweepSpec};

/// The activity id of a running density sweep (cancelled like a run).
pub const SWEEP_ID: &str = "sweep";
/// The activity id of a running *fit S³ to this scene* (cancelled like a run).
pub const FIT_ID: &str = "fit";
use crate::Map;

/// What to load: the scene, how to draw its signal, and the whole pipeline configuration
/// (its evaluation, matcher and guidance settings apply to the loaded scene; each run takes
/// the expansion settings of its [`RunKey`]).
#[derive(Clone, Debug, PartialEq)]
pub struct LoadSpec {
    pub scene: SceneSpec,
    pub sample: Option<SampleSpec>,
    pub seed: u64,
    pub config: PipelineConfig,
}

/// One run's identity (for the cache).
#[derive(Clone, Debug, PartialEq)]
pub struct RunKey {
    pub expansion: ExpansionId,
    pub guidance: GuidanceId,
    pub params: ExpandConfig,
}

impl RunKey {
    /// A string key of what the run depends on: its method, guidance and the settings that
    /// method reads (parameters hold floats, which do not hash).
    pub fn id(&self) -> String {
        format!(
            "{}|{}",
            self.guidance.as_str(),
            self.params.identity(self.expansion)
        )
    }
}

/// A loaded scene as the UI shows it.
pub struct Loaded {
    /// Increments with every load, so stale responses can be told apart.
    pub generation: u64,
    pub scene: Arc<Scene>,
    pub signal: Arc<SparseSignal>,
    pub sparse_map: Map,
    pub info: SceneInfo,
    pub signal_info: SignalInfo,
    pub base: Option<(Map, BaseRecord)>,
    pub regions: Option<Regions>,
    pub display_range: (f32, f32),
    pub guidances: Vec<GuidanceId>,
    /// What was loaded (so the app can reload it with another signal).
    pub spec: LoadSpec,
}

pub enum Request {
    Load(Box<LoadSpec>),
    /// The runs the UI wants, computed in this order; a later set replaces an earlier one
    /// (runs of the old set not started yet are dropped).
    Runs(Vec<RunKey>),
    Slice {
        key: RunKey,
        row: usize,
        x: usize,
    },
    /// The contribution inspector at pixel (x, y) for each of these expansions (their
    /// settings in `keys`; the guidance is not read).
    Explain {
        keys: Vec<RunKey>,
        x: usize,
        y: usize,
    },
    /// A density sweep of the shown scene (its matcher and evaluation settings).
    Sweep {
        densities: Vec<f64>,
        expansions: Vec<ExpansionId>,
        guidance: GuidanceId,
        params: ExpandConfig,
    },
    /// Fit S³ (`model`; `None`: the built-in one) to the shown scene's signal, without its GT,
    /// and write the fitted model to `out`.
    #[cfg(feature = "train")]
    Fit {
        out: std::path::PathBuf,
        model: Option<std::path::PathBuf>,
        steps: usize,
    },
}

pub enum Response {
    Loaded(Box<Loaded>),
    /// A load or run failed; the previous state stays.
    Failed(String),
    Run {
        generation: u64,
        key: RunKey,
        output: Box<RunOutput>,
    },
    /// A run stopped by its cancel flag.
    Cancelled {
        generation: u64,
        key: RunKey,
    },
    /// A run failed (e.g. a model file that does not load); the UI does not ask for it again.
    RunFailed {
        generation: u64,
        key: RunKey,
        error: String,
    },
    Slice {
        generation: u64,
        slices: Box<Slices>,
    },
    Sweep {
        generation: u64,
        rows: Vec<SweepRow>,
    },
    /// A fit finished: the model file and the before / after table on the held-out points.
    #[cfg(feature = "train")]
    Fitted {
        generation: u64,
        path: std::path::PathBuf,
        report: String,
    },
    /// The inspector's explanations at (x, y), one per key (or why it has none).
    Explain {
        generation: u64,
        x: usize,
        y: usize,
        items: Vec<(RunKey, Result<Explanation, String>)>,
    },
}

/// What the worker is doing now: shown with a spinner, or a progress bar where the stage
/// counts its work; the UI cancels a run through its control.
#[derive(Clone)]
pub struct Activity {
    pub what: String,
    /// The run being computed ([`RunKey::id`]), if it is a run.
    pub run: Option<String>,
    /// What the control's progress counts ("patches", "runs").
    pub unit: &'static str,
    pub control: Control,
}

pub type Status = Arc<Mutex<Option<Activity>>>;

pub struct Worker {
    tx: Sender<Request>,
    pub rx: Receiver<Response>,
    pub status: Status,
    /// Why the thread could not start (then nothing is ever computed; the app says so).
    pub failed: Option<String>,
}

impl Worker {
    /// Starts the worker thread; `wake` is called whenever a response is ready.
    pub fn spawn(wake: impl Fn() + Send + 'static) -> Worker {
        let (tx, rx_req) = channel::<Request>();
        let (tx_resp, rx) = channel::<Response>();
        let status: Status = Arc::new(Mutex::new(None));
        let st = status.clone();
        let failed = std::thread::Builder::new()
            .name("superdense-worker".into())
            .spawn(move || serve(rx_req, tx_resp, st, wake))
            .err()
            .map(|e| {
                crate::Error::internal("the app", format!("the worker thread did not start: {e}"))
                    .to_string()
            });
        Worker {
            tx,
            rx,
            status,
            failed,
        }
    }

    pub fn send(&self, r: Request) {
        let _ = self.tx.send(r);
    }
}

fn set(status: &Status, s: Option<&str>) {
    if let Ok(mut g) = status.lock() {
        *g = s.map(|what| Activity {
            what: what.into(),
            run: None,
            unit: "",
            control: Control::default(),
        });
    }
}

/// Publishes a cancellable activity (a run, or the sweep under [`SWEEP_ID`]) and returns its
/// fresh control.
fn start(status: &Status, what: String, id: String, unit: &'static str) -> Control {
    let control = Control::new();
    if let Ok(mut g) = status.lock() {
        *g = Some(Activity {
            what,
            run: Some(id),
            unit,
            control: control.clone(),
        });
    }
    control
}

/// Loads a scene and its signal, showing "loading scene" meanwhile.
fn load(status: &Status, spec: &LoadSpec) -> Result<(Scene, SparseSignal), String> {
    set(status, Some("loading scene"));
    let r = guarded("loading a scene", || {
        let scene = load_scene(&spec.scene)?;
        // A pair the matcher cannot take within its memory budget is refused here, before the
        // current scene's evaluator is given up.
        crate::pipeline::stereo_plan(&scene, &spec.config)?;
        let signal = build_signal(&scene, spec.sample, spec.seed)?;
        Ok((scene, signal))
    });
    set(status, None);
    r.map_err(|e| describe_for_people(&e))
}

/// A fit of S³ to the served scene: where to write it, the model to start from, the steps.
#[cfg(feature = "train")]
type FitJob = (std::path::PathBuf, Option<std::path::PathBuf>, usize);

/// What the worker still has to do for the scene it serves, latest request first.
#[derive(Default)]
struct Pending {
    load: Option<Box<LoadSpec>>,
    runs: VecDeque<RunKey>,
    slice: Option<(RunKey, usize, usize)>,
    explain: Option<(Vec<RunKey>, usize, usize)>,
    sweep: Option<SweepSpec>,
    #[cfg(feature = "train")]
    fit: Option<FitJob>,
}

impl Pending {
    fn idle(&self) -> bool {
        #[cfg(feature = "train")]
        let fit = self.fit.is_some();
        #[cfg(not(feature = "train"))]
        let fit = false;
        self.runs.is_empty()
            && self.slice.is_none()
            && self.sweep.is_none()
            && self.explain.is_none()
            && !fit
    }

    /// Files request `r` for the scene loaded with `spec`; a newer request of a kind replaces
    /// the older one.
    fn take(&mut self, r: Request, spec: &LoadSpec) {
        match r {
            Request::Load(spec) => self.load = Some(spec),
            Request::Runs(keys) => self.runs = keys.into(),
            Request::Slice { key, row, x } => self.slice = Some((key, row, x)),
            Request::Explain { keys, x, y } => self.explain = Some((keys, x, y)),
            Request::Sweep {
                densities,
                expansions,
                guidance,
                params,
            } => {
                self.sweep = Some(SweepSpec {
                    densities,
                    seed: spec.seed,
                    expansions,
                    guidance: vec![guidance],
                    config: PipelineConfig {
                        expand: params,
                        ..spec.config.clone()
                    },
                })
            }
            #[cfg(feature = "train")]
            Request::Fit { out, model, steps } => self.fit = Some((out, model, steps)),
        }
    }
}

/// A loaded scene that the worker serves until another one loads.
struct Served<'a> {
    ev: Evaluator,
    scene: Arc<Scene>,
    signal: Arc<SparseSignal>,
    spec: LoadSpec,
    generation: u64,
    status: &'a Status,
    send: &'a dyn Fn(Response),
}

/// Why serving a scene ended.
enum Ended {
    /// Another scene loaded.
    Next(Box<(Scene, SparseSignal, LoadSpec)>),
    /// The app hung up.
    Quit,
}

fn serve(rx: Receiver<Request>, tx: Sender<Response>, status: Status, wake: impl Fn()) {
    let send = |r: Response| {
        let _ = tx.send(r);
        wake();
    };
    let mut generation = 0u64;
    let mut next: Option<Box<(Scene, SparseSignal, LoadSpec)>> = None;
    loop {
        // Wait for a scene that loads.
        let (scene, signal, spec) = match next.take() {
            Some(n) => *n,
            None => match rx.recv() {
                Ok(Request::Load(spec)) => match load(&status, &spec) {
                    Ok((sc, sg)) => (sc, sg, *spec),
                    Err(e) => {
                        send(Response::Failed(e));
                        continue;
                    }
                },
                Ok(_) => continue,
                Err(_) => return,
            },
        };
        let Some(served) = open(scene, signal, spec, &mut generation, &status, &send) else {
            continue;
        };
        match served.serve(&rx) {
            Ended::Next(n) => next = Some(n),
            Ended::Quit => return,
        }
    }
}

/// Prepares a loaded scene (the matcher runs here) and tells the app; `None` if that failed
/// (the app was told why).
fn open<'a>(
    scene: Scene,
    signal: SparseSignal,
    spec: LoadSpec,
    generation: &mut u64,
    status: &'a Status,
    send: &'a dyn Fn(Response),
) -> Option<Served<'a>> {
    set(status, Some("stereo matching"));
    let (scene, signal) = (Arc::new(scene), Arc::new(signal));
    let ev = guarded("preparing the scene", || {
        Evaluator::new(scene.clone(), signal.clone(), &spec.config)
    });
    set(status, None);
    let ev = match ev {
        Ok(ev) => ev,
        Err(e) => {
            send(Response::Failed(describe_for_people(&e)));
            return None;
        }
    };
    *generation += 1;
    let report = ev.report(&spec.config.expand, Vec::new());
    send(Response::Loaded(Box::new(Loaded {
        generation: *generation,
        sparse_map: signal.to_map(),
        info: ev.scene_info(),
        signal_info: report.sparse.clone(),
        base: ev.base().cloned().zip(report.base.clone()),
        regions: ev.regions().cloned(),
        display_range: ev.display_range(),
        guidances: ev.available_guidance(),
        spec: spec.clone(),
        scene: scene.clone(),
        signal: signal.clone(),
    })));
    Some(Served {
        ev,
        scene,
        signal,
        spec,
        generation: *generation,
        status,
        send,
    })
}

impl Served<'_> {
    /// Serves this scene until another one loads: a clicked pixel's explanation and slices
    /// first, then a fit or a sweep, then the wanted runs in order; requests that arrive
    /// meanwhile update them.
    fn serve(&self, rx: &Receiver<Request>) -> Ended {
        let mut todo = Pending::default();
        loop {
            if todo.idle() {
                match rx.recv() {
                    Ok(r) => todo.take(r, &self.spec),
                    Err(_) => return Ended::Quit,
                }
            }
            loop {
                match rx.try_recv() {
                    Ok(r) => todo.take(r, &self.spec),
                    Err(TryRecvError::Empty) => break,
                    Err(TryRecvError::Disconnected) => return Ended::Quit,
                }
            }
            if let Some(spec) = todo.load.take() {
                match load(self.status, &spec) {
                    Ok((sc, sg)) => return Ended::Next(Box::new((sc, sg, *spec))),
                    Err(e) => {
                        (self.send)(Response::Failed(e));
                        continue;
                    }
                }
            }
            if let Some((keys, x, y)) = todo.explain.take() {
                self.explain(keys, x, y);
            } else if let Some((key, row, x)) = todo.slice.take() {
                self.slice(key, row, x);
            } else if let Some(job) = self.take_fit(&mut todo) {
                self.fit(job);
            } else if let Some(sw) = todo.sweep.take() {
                self.sweep(&sw);
            } else if let Some(key) = todo.runs.pop_front() {
                self.run(key);
            }
        }
    }

    #[cfg(feature = "train")]
    fn take_fit(&self, todo: &mut Pending) -> Option<FitJob> {
        todo.fit.take()
    }
    #[cfg(not(feature = "train"))]
    fn take_fit(&self, _: &mut Pending) -> Option<()> {
        None
    }

    fn explain(&self, keys: Vec<RunKey>, x: usize, y: usize) {
        set(self.status, Some("inspecting the pixel"));
        let items = keys
            .into_iter()
            .map(|k| {
                let r = guarded("the contribution inspector", || {
                    self.ev.explain(k.expansion, &k.params, x, y)
                });
                (k, r.map_err(|e| describe_for_people(&e)))
            })
            .collect();
        set(self.status, None);
        (self.send)(Response::Explain {
            generation: self.generation,
            x,
            y,
            items,
        });
    }

    fn slice(&self, key: RunKey, row: usize, x: usize) {
        set(self.status, Some("cost-volume slices"));
        let r = guarded("the cost-volume slices", || {
            self.ev.slices(key.expansion, &key.params, row, x)
        });
        set(self.status, None);
        (self.send)(match r {
            Ok(s) => Response::Slice {
                generation: self.generation,
                slices: Box::new(s),
            },
            Err(e) => Response::Failed(describe_for_people(&e)),
        });
    }

    #[cfg(feature = "train")]
    fn fit(&self, (out, model, steps): FitJob) {
        let what = "fitting S³ to this scene".to_string();
        let control = start(self.status, what, FIT_ID.into(), "steps");
        let r = guarded("fitting S³", || {
            let fit = crate::learn::train::Fit {
                out: &out,
                model,
                steps,
                seed: self.spec.seed,
            };
            crate::learn::train::fit_scene(&self.scene, &self.signal, &fit, &control)
        });
        set(self.status, None);
        match r {
            Ok(report) => (self.send)(Response::Fitted {
                generation: self.generation,
                path: out,
                report,
            }),
            Err(crate::Error::Cancelled) => {}
            Err(e) => (self.send)(Response::Failed(format!(
                "fit S³: {}",
                describe_for_people(&e)
            ))),
        }
    }
    #[cfg(not(feature = "train"))]
    fn fit(&self, _: ()) {}

    fn sweep(&self, sw: &SweepSpec) {
        let control = start(self.status, "density sweep".into(), SWEEP_ID.into(), "runs");
        let r = guarded("the density sweep", || {
            crate::sweep::run(&self.scene, sw, &control, &mut |_| {})
        });
        set(self.status, None);
        match r {
            Ok(rows) => (self.send)(Response::Sweep {
                generation: self.generation,
                rows,
            }),
            Err(crate::Error::Cancelled) => {}
            Err(e) => (self.send)(Response::Failed(format!("sweep: {e}"))),
        }
    }

    fn run(&self, key: RunKey) {
        let what = format!("{} × {}", key.expansion.as_str(), key.guidance.as_str());
        let control = start(self.status, what, key.id(), "patches");
        let r = guarded("a run", || {
            self.ev
                .run_with(key.expansion, key.guidance, &key.params, &control)
        });
        set(self.status, None);
        let generation = self.generation;
        (self.send)(match r {
            Ok(output) => Response::Run {
                generation,
                key,
                output: Box::new(output),
            },
            Err(crate::Error::Cancelled) => Response::Cancelled { generation, key },
            Err(e) => Response::RunFailed {
                generation,
                key,
                error: describe_for_people(&e),
            },
        });
    }
}
