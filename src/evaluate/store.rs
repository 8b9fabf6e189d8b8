//! An evaluation's output folder:
//!
//! - `eval.json` — the plan (every setting), the datasets and the shard;
//! - `frames/<frame>.json` — one file per finished frame, each written whole (temporary file,
//!   then rename), so a run killed at any point loses at most the frames in flight;
//! - `frames.jsonl`, `frames.csv`, `summary.{md,csv,tex}`, `paired.{md,csv}` — rewritten whole
//!   from `frames/` at the end of a run, by `--resume` and by `merge`.

use std::collections::BTreeSet;
use std::hash::{Hash, Hasher};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::summary::{self, DatasetView, Region};
use super::{sort_results, FrameResult, Shard};
use crate::io::write_atomic;
use crate::{Error, Result};

/// `eval.json`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Manifest {
    /// The superdense version that made it.
    pub version: String,
    /// Every setting of the runs ([`super::Plan::record`]).
    pub plan: serde_json::Value,
    /// Dataset names in the order given (the outputs list them so).
    pub datasets: Vec<DatasetEntry>,
    pub shard: Option<Shard>,
}

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct DatasetEntry {
    pub name: String,
    pub root: PathBuf,
    pub kind: String,
    /// Frames of this dataset this folder is to hold (after `--frames` and `--shard`).
    pub frames: usize,
}

/// The output folder of one evaluation.
pub struct Store {
    pub dir: PathBuf,
    pub manifest: Manifest,
}

/// A frame's file name: its key made safe for any file system, plus a hash of the key so two
/// keys that read the same once made safe stay apart.
pub fn file_name(key: &str) -> String {
    let safe: String = key
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '.' || c == '-' {
                c
            } else {
                '_'
            }
        })
        .take(100)
        .collect();
    let mut h = std::collections::hash_map::DefaultHasher::new();
    key.hash(&mut h);
    format!("{safe}-{:08x}.json", h.finish() as u32)
}

impl Store {
    /// Opens `dir` for an evaluation. A folder that already holds one is refused unless
    /// `resume`, and resuming needs the same plan (settings, expansions, guidances, seeds).
    pub fn open(dir: &Path, manifest: Manifest, resume: bool) -> Result<Store> {
        let path = dir.join("eval.json");
        if path.is_file() {
            let old = read_manifest(dir)?;
            if !resume {
                return Err(Error::input(
                    dir.display().to_string(),
                    "already holds an evaluation (eval.json): give --resume to go on with it, \
                     or another --out",
                ));
            }
            if old.plan != manifest.plan {
                return Err(Error::input(
                    "--resume",
                    format!(
                        "{} was evaluated with other settings ({}); use the same flags, or \
                         another --out",
                        dir.display(),
                        plan_difference(&old.plan, &manifest.plan)
                    ),
                ));
            }
        }
        std::fs::create_dir_all(dir.join("frames")).map_err(|e| Error::write(dir, e))?;
        // A run killed mid-write leaves a hidden temporary file: never an output, removed here.
        for d in [dir.to_path_buf(), dir.join("frames")] {
            for e in std::fs::read_dir(&d)
                .map_err(|e| Error::read(&d, e))?
                .flatten()
            {
                let n = e.file_name().to_string_lossy().into_owned();
                if n.starts_with('.') && n.contains(".tmp-") {
                    let _ = std::fs::remove_file(e.path());
                }
            }
        }
        let bytes = serde_json::to_vec_pretty(&manifest)
            .map_err(|e| Error::internal("eval.json encoding", e))?;
        write_atomic(&path, &bytes)?;
        Ok(Store {
            dir: dir.to_path_buf(),
            manifest,
        })
    }

    /// The keys of the frames already evaluated here without an error (a failed frame is
    /// tried again by `--resume`).
    pub fn done(&self) -> Result<BTreeSet<String>> {
        Ok(read_frames(&self.dir)?
            .into_iter()
            .filter(|f| f.error.is_none())
            .map(|f| f.key())
            .collect())
    }

    /// Stores one frame's result, whole or not at all.
    pub fn write_frame(&self, r: &FrameResult) -> Result<()> {
        let bytes =
            serde_json::to_vec(r).map_err(|e| Error::internal("frame result encoding", e))?;
        write_atomic(&self.dir.join("frames").join(file_name(&r.key())), &bytes)
    }

    /// Rewrites every aggregate file from `frames/`; returns the results.
    pub fn write_aggregates(&self, region: Region) -> Result<Vec<FrameResult>> {
        let names: Vec<String> = self
            .manifest
            .datasets
            .iter()
            .map(|d| d.name.clone())
            .collect();
        let mut results = read_frames(&self.dir)?;
        sort_results(&mut results, &names);
        write_outputs(&self.dir, &results, region)?;
        Ok(results)
    }
}

/// What differs between two plans, for the message: the path of the first differing setting
/// (`runs.config.expand.methods.adhoc.threshold: 20.0 there, 40.0 now`).
fn plan_difference(a: &serde_json::Value, b: &serde_json::Value) -> String {
    fn walk(a: &serde_json::Value, b: &serde_json::Value, path: String) -> Option<String> {
        if a == b {
            return None;
        }
        if let (Some(x), Some(y)) = (a.as_object(), b.as_object()) {
            let keys: BTreeSet<&String> = x.keys().chain(y.keys()).collect();
            for k in keys {
                let null = serde_json::Value::Null;
                let p = if path.is_empty() {
                    k.clone()
                } else {
                    format!("{path}.{k}")
                };
                if let Some(d) = walk(x.get(k).unwrap_or(&null), y.get(k).unwrap_or(&null), p) {
                    return Some(d);
                }
            }
            return None;
        }
        let short = |v: &serde_json::Value| -> String {
            let t = v.to_string();
            if t.chars().count() > 120 {
                format!("{}…", t.chars().take(120).collect::<String>())
            } else {
                t
            }
        };
        Some(format!("{path}: {} there, {} now", short(a), short(b)))
    }
    walk(a, b, String::new()).unwrap_or_else(|| "a different plan".into())
}

pub fn read_manifest(dir: &Path) -> Result<Manifest> {
    let path = dir.join("eval.json");
    let bytes = std::fs::read(&path).map_err(|e| Error::read(&path, e))?;
    serde_json::from_slice(&bytes)
        .map_err(|e| Error::format(&path, format!("not an evaluation's eval.json: {e}")))
}

/// Every stored frame result of a folder (temporary files of writes in flight are ignored).
pub fn read_frames(dir: &Path) -> Result<Vec<FrameResult>> {
    let frames = dir.join("frames");
    if !frames.is_dir() {
        return Ok(Vec::new());
    }
    let mut out = Vec::new();
    for e in std::fs::read_dir(&frames).map_err(|e| Error::read(&frames, e))? {
        let p = e.map_err(|e| Error::read(&frames, e))?.path();
        let name = p
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        if name.starts_with('.') || !name.ends_with(".json") {
            continue;
        }
        let bytes = std::fs::read(&p).map_err(|e| Error::read(&p, e))?;
        let r: FrameResult = serde_json::from_slice(&bytes)
            .map_err(|e| Error::format(&p, format!("not a frame result: {e}")))?;
        out.push(r);
    }
    Ok(out)
}

/// Writes `frames.jsonl`, `frames.csv`, `summary.{md,csv,tex}` and `paired.{md,csv}`.
pub fn write_outputs(dir: &Path, results: &[FrameResult], region: Region) -> Result<()> {
    let views = DatasetView::split(results);
    let rows = summary::summary_rows(&views, region);
    let paired = summary::paired_rows(&views, region);
    let scores = super::confidence::score_rows(&views);
    let files: [(&str, String); 10] = [
        ("frames.jsonl", summary::frames_jsonl(results)),
        ("frames.csv", summary::frames_csv(results).csv()),
        (
            "summary.md",
            summary::summary_markdown(&views, &rows, region),
        ),
        ("summary.csv", summary::summary_csv(&rows, region).csv()),
        ("summary.tex", summary::summary_latex(&views, &rows, region)),
        (
            "paired.md",
            summary::paired_markdown(&views, &paired, region),
        ),
        ("paired.csv", summary::paired_csv(&paired, region).csv()),
        (
            "confidence.md",
            super::confidence::confidence_markdown(&views, &scores),
        ),
        (
            "confidence.csv",
            super::confidence::confidence_csv(&scores).csv(),
        ),
        (
            "confidence_curves.csv",
            super::confidence::curves_csv(&views).csv(),
        ),
    ];
    for (name, text) in files {
        write_atomic(&dir.join(name), text.as_bytes())?;
    }
    Ok(())
}

/// Merges the folders of shards (or of any evaluations with the same plan) into `out` and
/// recomputes the summary. A frame in two folders is taken once (a successful result over a
/// failed one).
pub fn merge(dirs: &[PathBuf], out: &Path, region: Region) -> Result<Vec<FrameResult>> {
    let Some(first) = dirs.first() else {
        return Err(Error::input("merge", "name at least one evaluation folder"));
    };
    let base = read_manifest(first)?;
    let mut datasets: Vec<DatasetEntry> = Vec::new();
    let mut results: Vec<FrameResult> = Vec::new();
    for d in dirs {
        let m = read_manifest(d)?;
        if m.plan != base.plan {
            return Err(Error::input(
                d.display().to_string(),
                format!(
                    "was evaluated with other settings than {} ({}): only evaluations of one \
                     plan merge",
                    first.display(),
                    plan_difference(&base.plan, &m.plan)
                ),
            ));
        }
        for e in m.datasets {
            match datasets.iter_mut().find(|x| x.name == e.name) {
                Some(x) => x.frames += e.frames,
                None => datasets.push(e),
            }
        }
        for r in read_frames(d)? {
            match results.iter_mut().find(|x| x.key() == r.key()) {
                Some(x) if x.error.is_some() && r.error.is_none() => *x = r,
                Some(_) => {}
                None => results.push(r),
            }
        }
    }
    let manifest = Manifest {
        shard: None,
        datasets,
        ..base
    };
    let store = Store::open(out, manifest, true)?;
    for r in &results {
        store.write_frame(r)?;
    }
    store.write_aggregates(region)
}
