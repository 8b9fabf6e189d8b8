//! The commands: how each one changes the state (the only place a user's action does).

use std::path::{Path, PathBuf};

use super::*;
use crate::app::files::Done;
use crate::app::queries::{text_writer, Writer};

impl AppState {
    // ---- changes ----

    /// Applies one command: the only place the state changes on a user's behalf. One
    /// function, not several: a flat dispatch with one short arm per `Command`; the arms that
    /// do more call a method of their own.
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
                let w = self.confidence_figure_writer(&p);
                self.write_in_background(w, p);
            }
            Command::ExportConfidenceTable(p) => {
                let w = self.confidence_table_writer(&p);
                self.write_in_background(w, p);
            }
            Command::ExportFigure(p) => {
                let w = self.figure_writer(&p);
                self.write_in_background(w, p);
            }
            Command::ExportTable(p) => {
                let w = self.table_writer(&p);
                self.write_in_background(w, p);
            }
            Command::ExportView(v, id, p) => {
                let w = self.view_writer(v, &id, &p);
                self.write_in_background(w, p);
            }
            Command::Record3d(target) => self.record_3d(target),
            Command::OpenDataset(p) => {
                let what = format!("opening {}", p.display());
                self.files
                    .start(what, move || Done::Dataset(Browser::open(&p)));
            }
            Command::PickDataset(name) => {
                if let Some(dir) = self.browser.as_ref().and_then(|b| b.eval_dir.clone()) {
                    let what = format!("opening {name} of {}", dir.display());
                    self.files.start(what, move || {
                        Done::Dataset(Browser::open_eval(&dir, Some(&name)))
                    });
                }
            }
            Command::CancelFiles => self.files.cancel(),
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
                let w = self.dataset_figure_writer(&p);
                self.write_in_background(w, p);
            }
            Command::ExportDatasetTable(p) => {
                let w = self.dataset_table_writer(&p);
                self.write_in_background(w, p);
            }
        }
    }

    /// Shows a dataset in the browser (an error keeps the one shown).
    pub(super) fn show_dataset(&mut self, b: crate::Result<Browser>) {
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
    pub(super) fn open_frame(&mut self, id: &str) {
        let Some(frame) = self.browser.as_ref().and_then(|b| b.frame(id)).cloned() else {
            self.error = Some(format!("frame {id}: not in the open dataset's listing"));
            return;
        };
        self.reload_with(|l| l.scene = frame.spec);
    }

    pub(super) fn dataset_table_writer(&self, p: &Path) -> crate::Result<Writer> {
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
        text_writer(p, text)
    }

    pub(super) fn dataset_figure_writer(&self, p: &Path) -> crate::Result<Writer> {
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
        let (path, label) = (p.to_path_buf(), format!("{} ({unit})", metric.label));
        Ok(Box::new(move || {
            crate::export::plot::strip_plot(&path, &title, &label, &groups)
        }))
    }

    /// Runs a prepared export's write on a file thread (a preparation that failed is reported
    /// at once, and nothing is written).
    pub(super) fn write_in_background(&mut self, w: crate::Result<Writer>, p: PathBuf) {
        match w {
            Ok(write) => {
                let what = format!("writing {}", p.display());
                self.files.start(what, move || {
                    let r = write();
                    Done::Written(p, r)
                });
            }
            Err(e) => self.report_export(Err(e), &p),
        }
    }

    pub(super) fn report_export(&mut self, r: crate::Result<()>, p: &Path) {
        match r {
            Ok(()) => self.status_line = format!("exported {}", p.display()),
            Err(e) => self.error = Some(crate::pipeline::describe_for_people(&e)),
        }
    }
}
