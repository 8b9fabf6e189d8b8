//! The dataset browser's state (no egui types): a dataset's frames, their results per method —
//! evaluated here in the background, or loaded from an `eval` output folder — sorted, and the
//! frame a row opens.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::mpsc;
use std::sync::Arc;

use crate::control::Control;
use crate::dataset::{self, Dataset, Frame, Overrides};
use crate::evaluate::summary::{metrics_of, Method, Metric, Region};
use crate::evaluate::{self, store, FrameResult, Plan};
use crate::expand::{self, ExpansionId};
use crate::export::table::{cell, Table};
use crate::guide::GuidanceId;
use crate::{Error, Result};

/// What a table column holds for an expansion.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stat {
    /// The primary metric (Avg; depth: MAE).
    Primary,
    /// The second (bad-3; depth: AbsRel).
    Second,
    /// The primary metric minus `nearest`'s on the same frame.
    VsNearest,
}

/// What the table is sorted by.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SortKey {
    Frame,
    Column(ExpansionId, Stat),
}

/// A table column.
#[derive(Clone, Debug, PartialEq)]
pub struct Column {
    pub expansion: ExpansionId,
    pub stat: Stat,
    pub label: String,
}

/// A table row.
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    pub frame: String,
    pub cells: Vec<Option<f64>>,
    pub error: Option<String>,
}

struct Running {
    control: Control,
    rx: mpsc::Receiver<FrameResult>,
    total: usize,
    done: usize,
}

pub struct Browser {
    pub dataset: Dataset,
    /// Where the results came from ("evaluated here", "from DIR").
    pub source: String,
    /// By frame id.
    pub results: BTreeMap<String, FrameResult>,
    /// The guidance the table shows.
    pub guidance: Option<GuidanceId>,
    pub sort: SortKey,
    pub descending: bool,
    /// Opened from an `eval` output folder: that folder and the names of its datasets (the
    /// browser shows one at a time).
    pub eval_dir: Option<std::path::PathBuf>,
    pub eval_datasets: Vec<String>,
    running: Option<Running>,
}

impl Drop for Browser {
    fn drop(&mut self) {
        self.cancel();
    }
}

impl Browser {
    /// A dataset folder or manifest (frames listed, nothing evaluated yet), or an `eval`
    /// output folder (its first dataset's frames and results).
    pub fn open(path: &Path) -> Result<Browser> {
        if path.join("eval.json").is_file() {
            return Browser::open_eval(path, None);
        }
        let d = dataset::open(path, None, &Overrides::default())?;
        Ok(Browser::new(d, "not evaluated yet".into()))
    }

    /// One dataset of an `eval` output folder (`None`: the first), with its results.
    pub fn open_eval(path: &Path, name: Option<&str>) -> Result<Browser> {
        let m = store::read_manifest(path)?;
        let entry = match name {
            Some(n) => m.datasets.iter().find(|d| d.name == n).ok_or_else(|| {
                Error::format(&path.join("eval.json"), format!("has no dataset '{n}'"))
            })?,
            None => m
                .datasets
                .first()
                .ok_or_else(|| Error::format(&path.join("eval.json"), "names no dataset"))?,
        };
        let mut results: BTreeMap<String, FrameResult> = BTreeMap::new();
        for r in store::read_frames(path, &m)? {
            if r.dataset == entry.name {
                results.insert(r.frame.clone(), r);
            }
        }
        // The frames as the dataset lists them now (a moved dataset: only the results), with
        // the frame settings they were evaluated with (`--scale`, `--gt-scale`, …).
        let overrides: Overrides = m
            .plan
            .get("frames")
            .and_then(|f| serde_json::from_value(f.clone()).ok())
            .unwrap_or_default();
        let frames = dataset::open(&entry.root, None, &overrides)
            .map(|d| d.frames)
            .unwrap_or_default();
        let mut dataset = Dataset {
            name: entry.name.clone(),
            root: entry.root.clone(),
            kind: dataset::Kind::Scenes,
            frames,
        };
        if let Ok(k) = dataset::detect_kind(&entry.root) {
            dataset.kind = k;
        }
        let mut b = Browser::new(dataset, format!("from {}", path.display()));
        b.results = results;
        b.guidance = b.guidances().first().copied();
        b.eval_dir = Some(path.to_path_buf());
        b.eval_datasets = m.datasets.iter().map(|d| d.name.clone()).collect();
        Ok(b)
    }

    fn new(dataset: Dataset, source: String) -> Browser {
        Browser {
            dataset,
            source,
            results: BTreeMap::new(),
            guidance: None,
            sort: SortKey::Frame,
            descending: false,
            eval_dir: None,
            eval_datasets: Vec::new(),
            running: None,
        }
    }

    /// The frame of an id (from the dataset's listing).
    pub fn frame(&self, id: &str) -> Option<&Frame> {
        self.dataset.frames.iter().find(|f| f.id == id)
    }

    /// The frame ids: the dataset's, plus any that only have results.
    pub fn frame_ids(&self) -> Vec<String> {
        let mut ids: Vec<String> = self.dataset.frames.iter().map(|f| f.id.clone()).collect();
        for k in self.results.keys() {
            if !ids.contains(k) {
                ids.push(k.clone());
            }
        }
        ids
    }

    /// The guidances the results have, in registry order.
    pub fn guidances(&self) -> Vec<GuidanceId> {
        let mut g: Vec<GuidanceId> = crate::guide::all().to_vec();
        g.retain(|g| {
            self.results
                .values()
                .any(|r| r.runs.iter().any(|s| s.run.guidance == *g))
        });
        g
    }

    /// The expansions the results have, in registry order.
    pub fn expansions(&self) -> Vec<ExpansionId> {
        let mut e: Vec<ExpansionId> = expand::all().to_vec();
        e.retain(|e| {
            self.results
                .values()
                .any(|r| r.runs.iter().any(|s| s.run.expansion == *e))
        });
        e
    }

    /// The metrics of the results' representation (disparity until a frame says depth).
    pub fn metrics(&self) -> &'static [Metric] {
        let rep = self
            .results
            .values()
            .find_map(|r| r.representation.clone())
            .unwrap_or_default();
        metrics_of(&rep)
    }

    /// The metric a column of `stat` shows.
    pub fn metric(&self, stat: Stat) -> Metric {
        let m = self.metrics();
        match stat {
            Stat::Second => m[2],
            Stat::Primary | Stat::VsNearest => m[0],
        }
    }

    pub fn columns(&self) -> Vec<Column> {
        let has_nearest = self.expansions().contains(&expand::nearest::ID);
        let mut cols = Vec::new();
        for e in self.expansions() {
            for stat in [Stat::Primary, Stat::Second, Stat::VsNearest] {
                if stat == Stat::VsNearest && (!has_nearest || e == expand::nearest::ID) {
                    continue;
                }
                let m = self.metric(stat);
                let label = match stat {
                    Stat::VsNearest => format!("{e} Δ{} vs nearest", m.label),
                    _ => format!("{e} {}", m.label),
                };
                cols.push(Column {
                    expansion: e,
                    stat,
                    label,
                });
            }
        }
        cols
    }

    /// An expansion's metric on a frame under the table's guidance (the mean over seeds).
    fn metric_value(&self, frame: &str, e: ExpansionId, metric: &Metric) -> Option<f64> {
        let method = Method {
            guidance: Some(self.guidance?),
            expansion: Some(e),
        };
        method.frame_value(self.results.get(frame)?, metric, Region::All)
    }

    pub fn value(&self, frame: &str, e: ExpansionId, stat: Stat) -> Option<f64> {
        let m = self.metric(stat);
        let v = self.metric_value(frame, e, &m)?;
        match stat {
            Stat::VsNearest => Some(v - self.metric_value(frame, expand::nearest::ID, &m)?),
            _ => Some(v),
        }
    }

    /// The rows in the table's order (frames without a value last, whichever the direction).
    pub fn rows(&self) -> Vec<Row> {
        let cols = self.columns();
        let mut rows: Vec<Row> = self
            .frame_ids()
            .into_iter()
            .map(|f| Row {
                cells: cols
                    .iter()
                    .map(|c| self.value(&f, c.expansion, c.stat))
                    .collect(),
                error: self.results.get(&f).and_then(|r| r.error.clone()),
                frame: f,
            })
            .collect();
        match self.sort {
            SortKey::Frame => {
                rows.sort_by(|a, b| dataset::natural_cmp(&a.frame, &b.frame));
                if self.descending {
                    rows.reverse();
                }
            }
            SortKey::Column(e, stat) => {
                let Some(i) = cols.iter().position(|c| c.expansion == e && c.stat == stat) else {
                    return rows;
                };
                rows.sort_by(|a, b| match (a.cells[i], b.cells[i]) {
                    (Some(x), Some(y)) => {
                        let o = x.total_cmp(&y);
                        if self.descending {
                            o.reverse()
                        } else {
                            o
                        }
                    }
                    (Some(_), None) => std::cmp::Ordering::Less,
                    (None, Some(_)) => std::cmp::Ordering::Greater,
                    (None, None) => dataset::natural_cmp(&a.frame, &b.frame),
                });
            }
        }
        rows
    }

    /// Sorts by `key`: a new column worst first (largest error first; δ1 smallest first), the
    /// same column again the other way.
    pub fn sort_by(&mut self, key: SortKey) {
        if self.sort == key {
            self.descending = !self.descending;
        } else {
            self.descending = match key {
                SortKey::Frame => false,
                SortKey::Column(_, stat) => self.metric(stat).lower_is_better,
            };
            self.sort = key;
        }
    }

    /// Per expansion: (frame, primary metric) of every evaluated frame — the strip plot.
    pub fn strips(&self) -> Vec<(ExpansionId, Vec<(String, f64)>)> {
        let m = self.metric(Stat::Primary);
        self.expansions()
            .into_iter()
            .map(|e| {
                let v = self
                    .frame_ids()
                    .into_iter()
                    .filter_map(|f| Some((f.clone(), self.metric_value(&f, e, &m)?)))
                    .collect();
                (e, v)
            })
            .collect()
    }

    /// The table as it is shown (for CSV / Markdown export).
    pub fn table(&self) -> Table {
        let cols = self.columns();
        let mut header = vec!["frame".to_string()];
        header.extend(cols.iter().map(|c| c.label.clone()));
        header.push("error".into());
        let rows = self
            .rows()
            .into_iter()
            .map(|r| {
                let mut row = vec![r.frame.clone()];
                row.extend(
                    r.cells
                        .iter()
                        .zip(&cols)
                        .map(|(v, c)| cell(*v, self.metric(c.stat).digits)),
                );
                row.push(r.error.unwrap_or_default());
                row
            })
            .collect();
        Table { header, rows }
    }

    /// Evaluates every frame not evaluated yet on a background thread (one frame at a time);
    /// `wake` is called after each.
    pub fn start(&mut self, plan: Plan, wake: Arc<dyn Fn() + Send + Sync>) -> Result<()> {
        self.cancel();
        plan.validate()?;
        // Results of other settings do not mix with these.
        self.results.clear();
        self.guidance = plan.guidances.first().copied();
        let jobs: Vec<evaluate::Job> = self
            .dataset
            .frames
            .iter()
            .map(|f| evaluate::Job {
                dataset: self.dataset.name.clone(),
                frame: f.clone(),
            })
            .collect();
        let (tx, rx) = mpsc::channel();
        let control = Control::new();
        let c = control.clone();
        let total = jobs.len();
        std::thread::Builder::new()
            .name("dataset-eval".into())
            .spawn(move || {
                let _ = evaluate::run_jobs(&jobs, &plan, 1, &c, |r| {
                    let sent = tx.send(r);
                    wake();
                    sent.map_err(|_| Error::Cancelled)
                });
                wake();
            })
            .map_err(|e| Error::internal("dataset evaluation thread", e))?;
        self.source = "evaluated here with the current settings".into();
        self.running = Some(Running {
            control,
            rx,
            total,
            done: 0,
        });
        Ok(())
    }

    /// Takes the results that arrived; true when any did.
    pub fn poll(&mut self) -> bool {
        let Some(run) = &mut self.running else {
            return false;
        };
        let mut any = false;
        loop {
            match run.rx.try_recv() {
                Ok(r) => {
                    run.done += 1;
                    any = true;
                    self.results.insert(r.frame.clone(), r);
                }
                Err(mpsc::TryRecvError::Empty) => break,
                Err(mpsc::TryRecvError::Disconnected) => {
                    self.running = None;
                    break;
                }
            }
        }
        if self.guidance.is_none() {
            self.guidance = self.guidances().first().copied();
        }
        any
    }

    /// (done, total) while evaluating.
    pub fn progress(&self) -> Option<(usize, usize)> {
        self.running.as_ref().map(|r| (r.done, r.total))
    }

    pub fn cancel(&mut self) {
        if let Some(r) = self.running.take() {
            r.control.cancel();
        }
    }
}
