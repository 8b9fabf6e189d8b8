//! The worker's answers: how results, errors and progress enter the state, and which requests
//! the state keeps in flight.

use super::*;
use crate::app::files::Done;

impl AppState {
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
        for done in self.files.poll() {
            any = true;
            match done {
                Done::Dataset(b) => self.show_dataset(b),
                Done::Written(p, r) => self.report_export(r, &p),
            }
        }
        any
    }

    pub(super) fn take(&mut self, r: Response) {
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
    pub(super) fn inspect(&mut self, x: usize, y: usize) {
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

    pub(super) fn inspection_pixel(&self) -> Option<(usize, usize)> {
        self.inspection.as_ref().map(|i| (i.x, i.y))
    }

    pub(super) fn same_generation(&self, generation: u64) -> bool {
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
    pub(super) fn cancel(&mut self) {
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
}
