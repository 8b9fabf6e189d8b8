//! The state's longer jobs: opening a path, (re)loading a scene, sweeps, fitting S³ to the
//! scene, 3D recordings and the benchmark's inputs.

use std::path::PathBuf;

use super::*;

impl AppState {
    /// Loads a folder or a left image (errors show in the window; the current scene stays).
    pub(super) fn open_path(&mut self, p: PathBuf) {
        let s = p.display().to_string();
        self.settings.recent.retain(|r| r != &s);
        self.settings.recent.insert(0, s);
        self.settings.recent.truncate(crate::app::settings::RECENT);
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
    pub(super) fn restart_worker(&mut self) {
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
    pub(super) fn send_load(&mut self, load: LoadSpec) {
        if let Some(a) = self.activity() {
            if a.run.is_some() {
                a.control.cancel();
            }
        }
        self.worker.send(Request::Load(Box::new(load)));
    }

    /// Reloads the shown scene with its load spec changed by `f` (errors show in the window;
    /// the current scene stays until the new one has loaded).
    pub(super) fn reload_with(&mut self, f: impl FnOnce(&mut LoadSpec)) {
        let mut load = self
            .loaded
            .as_ref()
            .map(|l| l.spec.clone())
            .unwrap_or_else(|| self.load.clone());
        f(&mut load);
        self.send_load(load);
    }

    /// Redraws the sparse signal of the current scene (the scene stays if the text is wrong).
    pub(super) fn apply_sample(&mut self) {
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
    pub(super) fn start_sweep(&mut self) {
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
    pub(super) fn start_fit(&mut self, out: PathBuf) {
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
    pub(super) fn record_3d(&mut self, target: Option<PathBuf>) {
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
    pub(super) fn receive_recording(&mut self) {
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
