//! The background worker: loads scenes, runs the matcher, expansions and guidance, and slices,
//! off the UI thread. The UI sends [`Request`]s and polls [`Response`]s; the frame never waits.

use std::sync::mpsc::{channel, Receiver, Sender, TryRecvError};
use std::sync::{Arc, Mutex};

use crate::expand::{ExpandParams, ExpansionKind};
use crate::guide::gsm::GsmParams;
use crate::guide::GuidanceKind;
use crate::metrics::Regions;
use crate::pipeline::{BaseRecord, EvalParams, Evaluator, RunOutput, SceneInfo, Slices};
use crate::scene::{load_scene, Scene, SceneSpec};
use crate::signal::{build_signal, SampleSpec, SignalInfo, SparseSignal};
use crate::stereo::StereoParams;
use crate::Map;

/// What to load: the scene, how to draw its signal, and the evaluation/matcher settings.
#[derive(Clone, Debug)]
pub struct LoadSpec {
    pub scene: SceneSpec,
    pub sample: Option<SampleSpec>,
    pub seed: u64,
    pub eval: EvalParams,
    pub stereo: Option<StereoParams>,
    pub gsm: GsmParams,
}

/// One run's identity (for the cache).
#[derive(Clone, Debug, PartialEq)]
pub struct RunKey {
    pub expansion: ExpansionKind,
    pub guidance: GuidanceKind,
    pub params: ExpandParams,
}

impl RunKey {
    /// A string key: parameters hold floats, which do not hash.
    pub fn id(&self) -> String {
        format!(
            "{}|{}|{:?}",
            self.expansion.as_str(),
            self.guidance.as_str(),
            self.params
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
    pub guidances: Vec<GuidanceKind>,
    /// What was loaded (so the app can reload it with another signal).
    pub spec: LoadSpec,
}

pub enum Request {
    Load(Box<LoadSpec>),
    Run(RunKey),
    Slice { key: RunKey, row: usize, x: usize },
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
    Slice {
        generation: u64,
        slices: Box<Slices>,
    },
}

/// What the worker is doing now (shown with a progress spinner).
pub type Status = Arc<Mutex<Option<String>>>;

pub struct Worker {
    tx: Sender<Request>,
    pub rx: Receiver<Response>,
    pub status: Status,
}

impl Worker {
    /// Starts the worker thread; `wake` is called whenever a response is ready.
    pub fn spawn(wake: impl Fn() + Send + 'static) -> Worker {
        let (tx, rx_req) = channel::<Request>();
        let (tx_resp, rx) = channel::<Response>();
        let status: Status = Arc::new(Mutex::new(None));
        let st = status.clone();
        std::thread::Builder::new()
            .name("superdense-worker".into())
            .spawn(move || serve(rx_req, tx_resp, st, wake))
            .ok();
        Worker { tx, rx, status }
    }

    pub fn send(&self, r: Request) {
        let _ = self.tx.send(r);
    }
}

fn set(status: &Status, s: Option<&str>) {
    if let Ok(mut g) = status.lock() {
        *g = s.map(String::from);
    }
}

fn load(spec: &LoadSpec) -> Result<(Scene, SparseSignal), String> {
    let scene = load_scene(&spec.scene).map_err(|e| e.to_string())?;
    let signal = build_signal(&scene, spec.sample, spec.seed).map_err(|e| e.to_string())?;
    Ok((scene, signal))
}

/// Takes the newest request of a burst: runs superseded by a later run are dropped (the UI
/// only wants the latest), loads are never dropped.
fn next_request(rx: &Receiver<Request>, first: Request) -> Option<Request> {
    let mut latest = first;
    loop {
        match rx.try_recv() {
            Ok(r @ Request::Load(_)) => return Some(r),
            Ok(r) => latest = r,
            Err(TryRecvError::Empty) => return Some(latest),
            Err(TryRecvError::Disconnected) => return None,
        }
    }
}

fn serve(rx: Receiver<Request>, tx: Sender<Response>, status: Status, wake: impl Fn()) {
    let send = |r: Response| {
        let _ = tx.send(r);
        wake();
    };
    let mut generation = 0u64;
    let mut next: Option<(Scene, SparseSignal, LoadSpec)> = None;
    loop {
        // Wait for a scene that loads.
        let (scene, signal, spec) = match next.take() {
            Some(n) => n,
            None => match rx.recv() {
                Ok(Request::Load(spec)) => {
                    set(&status, Some("loading scene"));
                    let r = load(&spec);
                    set(&status, None);
                    match r {
                        Ok((sc, sg)) => (sc, sg, *spec),
                        Err(e) => {
                            send(Response::Failed(e));
                            continue;
                        }
                    }
                }
                Ok(_) => continue,
                Err(_) => return,
            },
        };
        set(&status, Some("stereo matching"));
        let ev = Evaluator::new(
            &scene,
            &signal,
            spec.eval.clone(),
            spec.stereo.clone(),
            spec.gsm.clone(),
        );
        set(&status, None);
        let ev = match ev {
            Ok(ev) => ev,
            Err(e) => {
                send(Response::Failed(e.to_string()));
                continue;
            }
        };
        generation += 1;
        let shared_scene = Arc::new(scene.clone());
        let shared_signal = Arc::new(signal.clone());
        let regions = ev.regions().cloned();
        let report = ev.report(&ExpandParams::default(), Vec::new());
        send(Response::Loaded(Box::new(Loaded {
            generation,
            sparse_map: signal.to_map(),
            info: ev.scene_info(),
            signal_info: report.sparse.clone(),
            base: ev.base().cloned().zip(report.base.clone()),
            regions,
            display_range: ev.display_range(),
            guidances: ev.available_guidance(),
            spec: spec.clone(),
            scene: shared_scene,
            signal: shared_signal,
        })));
        // Serve this scene until another one loads.
        loop {
            let Ok(first) = rx.recv() else { return };
            let Some(req) = next_request(&rx, first) else {
                return;
            };
            match req {
                Request::Load(spec) => {
                    set(&status, Some("loading scene"));
                    let r = load(&spec);
                    set(&status, None);
                    match r {
                        Ok((sc, sg)) => {
                            next = Some((sc, sg, *spec));
                            break;
                        }
                        Err(e) => send(Response::Failed(e)),
                    }
                }
                Request::Run(key) => {
                    set(
                        &status,
                        Some(&format!(
                            "{} × {}",
                            key.expansion.as_str(),
                            key.guidance.as_str()
                        )),
                    );
                    let r = ev.run(key.expansion, key.guidance, &key.params);
                    set(&status, None);
                    match r {
                        Ok(output) => send(Response::Run {
                            generation,
                            key,
                            output: Box::new(output),
                        }),
                        Err(e) => send(Response::Failed(e.to_string())),
                    }
                }
                Request::Slice { key, row, x } => {
                    set(&status, Some("cost-volume slices"));
                    let r = ev.slices(key.expansion, &key.params, row, x);
                    set(&status, None);
                    match r {
                        Ok(s) => send(Response::Slice {
                            generation,
                            slices: Box::new(s),
                        }),
                        Err(e) => send(Response::Failed(e.to_string())),
                    }
                }
            }
        }
    }
}
