//! An evaluation's output folder:
//!
//! - `eval.json` — the plan (every setting), the datasets and the shard;
//! - `frames/<frame>.json` — one file per finished frame, each written whole (temporary file,
//!   then rename), so a run killed at any point loses at most the frames in flight; each
//!   carries the settings hash of the folder's plan and its dataset;
//! - `frames.jsonl`, `frames.csv`, `summary.{md,csv,tex}`, `paired.{md,csv}` — rewritten whole
//!   from `frames/` at the end of a run, by `--resume` and by `merge`.
//!
//! A folder knows exactly what it holds: `eval.json` lists every dataset with its root and
//! frame ids, the shard, the plan and its hash, and the version; every record carries the
//! hash of the plan and of its dataset's root. `--resume` goes on only with
//! the same of all of them ([`Store::open`]), and every record is checked against `eval.json`
//! before it is read into anything ([`read_frames`]): a record of another dataset, frame or
//! plan, or under another frame's file name, is refused by its file name.

use std::collections::{BTreeSet, HashMap, HashSet};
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
    /// The build that made it (commit, built-in model); `--resume` and `merge` compare the
    /// version only.
    #[serde(default = "crate::build_info::BuildInfo::current")]
    pub build: crate::build_info::BuildInfo,
    /// Every setting of the runs ([`super::Plan::record`]).
    pub plan: serde_json::Value,
    /// [`plan_hash`] of `plan`; every frame record carries the hash of it and of its dataset
    /// ([`Manifest::settings_hash`]).
    pub plan_hash: String,
    /// Dataset names in the order given (the outputs list them so).
    pub datasets: Vec<DatasetEntry>,
    pub shard: Option<Shard>,
}

impl Manifest {
    /// A manifest for `plan` over `datasets`, its hash computed here.
    pub fn new(plan: serde_json::Value, datasets: Vec<DatasetEntry>, shard: Option<Shard>) -> Self {
        Manifest {
            version: env!("CARGO_PKG_VERSION").into(),
            build: crate::build_info::BuildInfo::current(),
            plan_hash: plan_hash(&plan),
            plan,
            datasets,
            shard,
        }
    }

    fn dataset(&self, name: &str) -> Option<&DatasetEntry> {
        self.datasets.iter().find(|d| d.name == name)
    }

    /// What it holds, indexed for checking records ([`foreign`]).
    pub fn holdings(&self) -> Holdings<'_> {
        Holdings {
            manifest: self,
            keys: self
                .datasets
                .iter()
                .flat_map(|d| d.frame_ids.iter().map(|f| super::key(&d.name, f)))
                .collect(),
            hashes: self
                .datasets
                .iter()
                .map(|d| (d.name.as_str(), self.settings_hash(d)))
                .collect(),
        }
    }

    /// The hash a record of a frame of `d` carries: the plan's and the dataset's (name, root,
    /// kind), so a record of another dataset behind the same name is told apart.
    pub fn settings_hash(&self, d: &DatasetEntry) -> String {
        plan_hash(&serde_json::json!({
            "plan": self.plan_hash,
            "dataset": [d.name, d.root, d.kind],
        }))
    }
}

/// A manifest with every `dataset/frame` key and every dataset's settings hash at hand, so
/// that checking a folder's records takes time linear in their number.
pub struct Holdings<'a> {
    pub manifest: &'a Manifest,
    keys: HashSet<String>,
    hashes: HashMap<&'a str, String>,
}

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct DatasetEntry {
    pub name: String,
    pub root: PathBuf,
    pub kind: String,
    /// Frames of this dataset this folder is to hold (after `--frames` and `--shard`): the
    /// length of `frame_ids`.
    pub frames: usize,
    /// Their ids, in the order evaluated.
    pub frame_ids: Vec<String>,
}

impl DatasetEntry {
    pub fn new(name: String, root: PathBuf, kind: String, frame_ids: Vec<String>) -> Self {
        DatasetEntry {
            name,
            root,
            kind,
            frames: frame_ids.len(),
            frame_ids,
        }
    }
}

/// The settings hash of a plan: FNV-1a (64 bit, [`crate::io::fnv1a64`]) over its JSON text
/// with object keys sorted, in hex.
pub fn plan_hash(plan: &serde_json::Value) -> String {
    fn canonical(v: &serde_json::Value, out: &mut String) {
        match v {
            serde_json::Value::Object(m) => {
                let mut keys: Vec<&String> = m.keys().collect();
                keys.sort();
                out.push('{');
                for (i, k) in keys.into_iter().enumerate() {
                    if i > 0 {
                        out.push(',');
                    }
                    out.push_str(&serde_json::Value::String(k.clone()).to_string());
                    out.push(':');
                    canonical(&m[k], out);
                }
                out.push('}');
            }
            serde_json::Value::Array(a) => {
                out.push('[');
                for (i, x) in a.iter().enumerate() {
                    if i > 0 {
                        out.push(',');
                    }
                    canonical(x, out);
                }
                out.push(']');
            }
            other => out.push_str(&other.to_string()),
        }
    }
    let mut text = String::new();
    canonical(plan, &mut text);
    format!("{:016x}", crate::io::fnv1a64(text.as_bytes()))
}

/// The output folder of one evaluation.
pub struct Store {
    pub dir: PathBuf,
    pub manifest: Manifest,
    /// Every `dataset/frame` key the folder is to hold.
    keys: HashSet<String>,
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
    /// `resume`, and resuming needs the same of everything `eval.json` records: version,
    /// plan (settings, expansions, guidances, seeds), datasets (names, roots, kinds, frame
    /// ids) and shard.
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
            if let Some(what) = manifest_difference(&old, &manifest) {
                return Err(Error::input(
                    "--resume",
                    format!(
                        "{} holds another evaluation: {what}; use the same datasets, shard and \
                         flags, or another --out",
                        dir.display(),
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
        let keys = manifest.holdings().keys;
        Ok(Store {
            dir: dir.to_path_buf(),
            manifest,
            keys,
        })
    }

    /// The keys of the frames already evaluated here without an error (a failed frame is
    /// tried again by `--resume`).
    pub fn done(&self) -> Result<BTreeSet<String>> {
        Ok(read_frames(&self.dir, &self.manifest)?
            .into_iter()
            .filter(|f| f.error.is_none())
            .map(|f| f.key())
            .collect())
    }

    /// Stores one frame's result, whole or not at all, with the folder's settings hash. A
    /// frame this folder is not to hold is refused.
    pub fn write_frame(&self, r: &FrameResult) -> Result<()> {
        let Some(d) = self
            .manifest
            .dataset(&r.dataset)
            .filter(|_| self.keys.contains(&r.key()))
        else {
            return Err(Error::internal(
                "eval store",
                format!("frame {} is not in eval.json", r.key()),
            ));
        };
        let mut r = r.clone();
        r.settings_hash = self.manifest.settings_hash(d);
        let bytes =
            serde_json::to_vec(&r).map_err(|e| Error::internal("frame result encoding", e))?;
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
        let mut results = read_frames(&self.dir, &self.manifest)?;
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

/// What differs between the manifest of a folder (`old`) and the one of a run that would go on
/// with it (`new`), for the message; `None` when they are the same evaluation.
pub fn manifest_difference(old: &Manifest, new: &Manifest) -> Option<String> {
    if old.version != new.version {
        return Some(format!(
            "it was made by superdense {}, this is {}",
            old.version, new.version
        ));
    }
    if old.plan != new.plan || old.plan_hash != new.plan_hash {
        return Some(format!(
            "it was evaluated with other settings ({})",
            plan_difference(&old.plan, &new.plan)
        ));
    }
    if old.shard != new.shard {
        let show = |s: Option<Shard>| s.map_or("no shard".to_string(), |s| format!("shard {s}"));
        return Some(format!(
            "{} there, {} now",
            show(old.shard),
            show(new.shard)
        ));
    }
    let names = |m: &Manifest| {
        m.datasets
            .iter()
            .map(|d| d.name.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    };
    if old.datasets.len() != new.datasets.len()
        || old
            .datasets
            .iter()
            .zip(&new.datasets)
            .any(|(a, b)| a.name != b.name)
    {
        return Some(format!(
            "it holds the datasets {} there, {} now",
            names(old),
            names(new)
        ));
    }
    for (a, b) in old.datasets.iter().zip(&new.datasets) {
        if a.root != b.root || a.kind != b.kind {
            return Some(format!(
                "dataset {} is {} ({}) there, {} ({}) now",
                a.name,
                a.root.display(),
                a.kind,
                b.root.display(),
                b.kind
            ));
        }
        if a.frame_ids != b.frame_ids {
            let first = |x: &DatasetEntry, y: &DatasetEntry| {
                x.frame_ids
                    .iter()
                    .find(|f| !y.frame_ids.contains(f))
                    .cloned()
            };
            let detail = match (first(a, b), first(b, a)) {
                (Some(f), _) => format!("frame {f} there, not now"),
                (None, Some(f)) => format!("frame {f} now, not there"),
                (None, None) => "the same frames in another order".into(),
            };
            return Some(format!(
                "dataset {} has {} frames there, {} now ({detail})",
                a.name,
                a.frame_ids.len(),
                b.frame_ids.len()
            ));
        }
    }
    None
}

pub fn read_manifest(dir: &Path) -> Result<Manifest> {
    let path = dir.join("eval.json");
    let bytes = std::fs::read(&path).map_err(|e| Error::read(&path, e))?;
    parse_manifest(&path, &bytes)
}

/// An `eval.json`'s bytes (`path` names it in errors), checked: its hash matches its plan,
/// no dataset or frame is listed twice, every count matches its list.
pub fn parse_manifest(path: &Path, bytes: &[u8]) -> Result<Manifest> {
    let m: Manifest = serde_json::from_slice(bytes).map_err(|e| {
        let old = serde_json::from_slice::<serde_json::Value>(bytes)
            .ok()
            .filter(|v| v.get("plan").is_some() && v.get("plan_hash").is_none());
        match old
            .as_ref()
            .and_then(|v| v.get("version"))
            .and_then(|v| v.as_str())
        {
            Some(version) => Error::format(
                path,
                format!(
                    "was written by superdense {version}, whose folders do not say what they \
                     hold (no settings hash): evaluate again into another --out"
                ),
            ),
            None => Error::format(path, format!("not an evaluation's eval.json: {e}")),
        }
    })?;
    check_manifest(path, &m)?;
    Ok(m)
}

/// A frame record's bytes (`path` names it in errors), checked against what the folder's
/// `eval.json` holds (`h`) under its file name.
pub fn parse_record(path: &Path, bytes: &[u8], h: &Holdings) -> Result<FrameResult> {
    let r: FrameResult = serde_json::from_slice(bytes)
        .map_err(|e| Error::format(path, format!("not a frame result: {e}")))?;
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    if let Some(why) = foreign(h, &name, &r) {
        return Err(Error::format(
            path,
            format!(
                "{why}; it does not belong to this evaluation: remove it, or evaluate into \
                 another --out"
            ),
        ));
    }
    Ok(r)
}

/// What a read `eval.json` must hold for its records to be checked against it.
fn check_manifest(path: &Path, m: &Manifest) -> Result<()> {
    if m.plan_hash != plan_hash(&m.plan) {
        return Err(Error::format(
            path,
            "its settings hash does not match its plan (edited by hand?)",
        ));
    }
    let mut names = BTreeSet::new();
    for d in &m.datasets {
        if !names.insert(d.name.as_str()) {
            return Err(Error::format(
                path,
                format!("lists dataset {} twice", d.name),
            ));
        }
        if d.frames != d.frame_ids.len() {
            return Err(Error::format(
                path,
                format!(
                    "dataset {} counts {} frames but lists {}",
                    d.name,
                    d.frames,
                    d.frame_ids.len()
                ),
            ));
        }
        let mut ids = BTreeSet::new();
        if let Some(f) = d.frame_ids.iter().find(|f| !ids.insert(f.as_str())) {
            return Err(Error::format(
                path,
                format!("dataset {} lists frame {f} twice", d.name),
            ));
        }
    }
    Ok(())
}

/// Why a record stored under `name` does not belong to the folder of `h`, if it does not.
pub fn foreign(h: &Holdings, name: &str, r: &FrameResult) -> Option<String> {
    let m = h.manifest;
    let (Some(d), Some(expected)) = (m.dataset(&r.dataset), h.hashes.get(r.dataset.as_str()))
    else {
        return Some(format!(
            "holds a frame of dataset {:?}, which eval.json does not list (it lists {})",
            r.dataset,
            m.datasets
                .iter()
                .map(|d| d.name.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        ));
    };
    if !h.keys.contains(&r.key()) {
        return Some(format!(
            "holds frame {:?}, which is not among dataset {}'s {} frames in eval.json{}",
            r.frame,
            d.name,
            d.frame_ids.len(),
            m.shard.map(|s| format!(" (shard {s})")).unwrap_or_default()
        ));
    }
    if r.settings_hash != *expected {
        return Some(format!(
            "was evaluated with other settings or another dataset behind the name {} \
             (settings hash {:?}, eval.json's {expected}): a stale or foreign record",
            d.name, r.settings_hash
        ));
    }
    let expected = file_name(&r.key());
    if name != expected {
        return Some(format!(
            "holds frame {}, whose record is named {expected}",
            r.key()
        ));
    }
    None
}

/// Every stored frame result of a folder (temporary files of writes in flight are ignored),
/// each checked against the folder's `eval.json` (`m`): a record of a dataset, frame or plan
/// that `m` does not list, or under another frame's name, is an error naming the file.
pub fn read_frames(dir: &Path, m: &Manifest) -> Result<Vec<FrameResult>> {
    let frames = dir.join("frames");
    if !frames.is_dir() {
        return Ok(Vec::new());
    }
    let h = m.holdings();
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
        out.push(parse_record(&p, &bytes, &h)?);
    }
    Ok(out)
}

/// Writes `frames.jsonl`, `frames.csv`, `summary.{md,csv,tex}`, `paired.{md,csv}` and the
/// confidence files.
pub fn write_outputs(dir: &Path, results: &[FrameResult], region: Region) -> Result<()> {
    for (name, text) in render_outputs(results, region) {
        write_atomic(&dir.join(name), text.as_bytes())?;
    }
    Ok(())
}

/// The aggregate files of `results`: (file name, text).
pub fn render_outputs(results: &[FrameResult], region: Region) -> [(&'static str, String); 10] {
    let views = DatasetView::split(results);
    let rows = summary::summary_rows(&views, region);
    let paired = summary::paired_rows(&views, region);
    let scores = super::confidence::score_rows(&views);
    let files: [(&'static str, String); 10] = [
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
    files
}

/// A record with what may differ between two evaluations of the same frame removed (wall
/// times), for telling one result from another.
fn comparable(r: &FrameResult) -> serde_json::Value {
    fn strip(v: &mut serde_json::Value) {
        match v {
            serde_json::Value::Object(m) => {
                m.retain(|k, _| k != "time_ms" && k != "timings_ms");
                m.values_mut().for_each(strip);
            }
            serde_json::Value::Array(a) => a.iter_mut().for_each(strip),
            _ => {}
        }
    }
    let mut v = serde_json::to_value(r).unwrap_or(serde_json::Value::Null);
    strip(&mut v);
    v
}

/// Merges the folders of shards (or of any evaluations with the same plan) into `out` and
/// recomputes the summary. Each folder's records are checked against its own `eval.json`; a
/// folder named twice, a dataset name that means another root or kind in another folder, and
/// two different results for one frame are refused (the same result in two folders is taken
/// once; a successful one wins over a failed one). The merged `eval.json` lists exactly the
/// frames merged.
pub fn merge(dirs: &[PathBuf], out: &Path, region: Region) -> Result<Vec<FrameResult>> {
    let Some(first) = dirs.first() else {
        return Err(Error::input("merge", "name at least one evaluation folder"));
    };
    let mut seen: Vec<(PathBuf, &PathBuf)> = Vec::new();
    for d in dirs {
        let canonical = d.canonicalize().map_err(|e| Error::read(d, e))?;
        if let Some((_, earlier)) = seen.iter().find(|(c, _)| *c == canonical) {
            return Err(Error::input(
                d.display().to_string(),
                format!(
                    "is named twice (as {} too): each evaluation folder merges once",
                    earlier.display()
                ),
            ));
        }
        seen.push((canonical, d));
    }
    let base = read_manifest(first)?;
    // Each dataset with the folder it came from and its frame ids so far.
    let mut datasets: Vec<(DatasetEntry, PathBuf, HashSet<String>)> = Vec::new();
    // Each result with the file it came from, for the messages; and where each key is.
    let mut results: Vec<(FrameResult, PathBuf)> = Vec::new();
    let mut at: HashMap<String, usize> = HashMap::new();
    for d in dirs {
        let m = read_manifest(d)?;
        if m.plan != base.plan || m.plan_hash != base.plan_hash || m.version != base.version {
            return Err(Error::input(
                d.display().to_string(),
                format!(
                    "was evaluated with other settings than {} ({}): only evaluations of one \
                     plan merge",
                    first.display(),
                    if m.version != base.version {
                        format!("superdense {} there, {} here", base.version, m.version)
                    } else {
                        plan_difference(&base.plan, &m.plan)
                    }
                ),
            ));
        }
        for e in &m.datasets {
            match datasets.iter_mut().find(|(x, _, _)| x.name == e.name) {
                Some((x, from, ids)) => {
                    if x.root != e.root || x.kind != e.kind {
                        return Err(Error::input(
                            d.display().to_string(),
                            format!(
                                "its dataset {} is {} ({}), but in {} it is {} ({}): two \
                                 datasets of one name do not merge",
                                e.name,
                                e.root.display(),
                                e.kind,
                                from.display(),
                                x.root.display(),
                                x.kind
                            ),
                        ));
                    }
                    for f in &e.frame_ids {
                        if ids.insert(f.clone()) {
                            x.frame_ids.push(f.clone());
                        }
                    }
                }
                None => {
                    let ids = e.frame_ids.iter().cloned().collect();
                    datasets.push((e.clone(), d.clone(), ids));
                }
            }
        }
        for r in read_frames(d, &m)? {
            let file = d.join("frames").join(file_name(&r.key()));
            match at.get(&r.key()).map(|&i| &mut results[i]) {
                Some((x, from)) => match (x.error.is_some(), r.error.is_some()) {
                    (true, false) => *x = r,
                    (false, true) | (true, true) => {}
                    (false, false) => {
                        if comparable(x) != comparable(&r) {
                            return Err(Error::input(
                                file.display().to_string(),
                                format!(
                                    "holds another result for frame {} than {}: the folders \
                                     evaluated it differently (other files behind the same \
                                     name?); merge one of them",
                                    r.key(),
                                    from.display()
                                ),
                            ));
                        }
                    }
                },
                None => {
                    at.insert(r.key(), results.len());
                    results.push((r, file));
                }
            }
        }
    }
    let mut results: Vec<FrameResult> = results.into_iter().map(|(r, _)| r).collect();
    let datasets: Vec<DatasetEntry> = datasets
        .into_iter()
        .map(|(mut e, _, _)| {
            e.frame_ids
                .sort_by(|a, b| crate::dataset::natural_cmp(a, b));
            e.frames = e.frame_ids.len();
            e
        })
        .collect();
    let manifest = Manifest::new(base.plan, datasets, None);
    let names: Vec<String> = manifest.datasets.iter().map(|d| d.name.clone()).collect();
    sort_results(&mut results, &names);
    let store = Store::open(out, manifest, true)?;
    for r in &results {
        store.write_frame(r)?;
    }
    store.write_aggregates(region)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeMap;

    fn record(dataset: &str, frame: &str, width: usize, failed: bool) -> FrameResult {
        FrameResult {
            dataset: dataset.into(),
            frame: frame.into(),
            representation: Some("disparity".into()),
            unit: Some("px".into()),
            width,
            height: 1,
            error: failed.then(|| "broken".to_string()),
            skipped: Vec::new(),
            base: Vec::new(),
            runs: Vec::new(),
            time_ms: width as f64 + 0.5,
            settings_hash: String::new(),
        }
    }

    fn manifest(plan: u32, datasets: &[(&str, &str, &[&str])], shard: Option<Shard>) -> Manifest {
        Manifest::new(
            serde_json::json!({ "plan": plan }),
            datasets
                .iter()
                .map(|(n, root, ids)| {
                    DatasetEntry::new(
                        n.to_string(),
                        PathBuf::from(root),
                        "scenes".into(),
                        ids.iter().map(|s| s.to_string()).collect(),
                    )
                })
                .collect(),
            shard,
        )
    }

    #[test]
    fn the_plan_hash_is_stable_and_ignores_key_order() {
        let a: serde_json::Value =
            serde_json::from_str(r#"{"x": 1, "y": [1, {"b": 2, "a": 3}]}"#).unwrap();
        let b: serde_json::Value =
            serde_json::from_str(r#"{"y": [1, {"a": 3, "b": 2}], "x": 1}"#).unwrap();
        assert_eq!(plan_hash(&a), plan_hash(&b));
        assert_ne!(plan_hash(&a), plan_hash(&serde_json::json!({"x": 2})));
        // Fixed across builds: FNV-1a of `{"x":1}`.
        assert_eq!(plan_hash(&serde_json::json!({"x": 1})), "bdd3d53c3a0b3fd6");
    }

    #[test]
    fn resume_needs_the_same_datasets_frames_and_shard() {
        let d = tempfile::tempdir().unwrap();
        let dir = d.path().join("e");
        let one = manifest(0, &[("a", "/r/a", &["0", "1"])], None);
        Store::open(&dir, one.clone(), false).unwrap();
        Store::open(&dir, one.clone(), true).unwrap();
        let refused = |m: Manifest, words: &[&str]| {
            let e = Store::open(&dir, m, true)
                .err()
                .expect("refused")
                .to_string();
            for w in words {
                assert!(e.contains(w), "{w:?} not in {e}");
            }
        };
        refused(
            manifest(0, &[("b", "/r/a", &["0", "1"])], None),
            &["datasets a there, b now"],
        );
        refused(
            manifest(0, &[("a", "/r/other", &["0", "1"])], None),
            &["/r/other"],
        );
        refused(
            manifest(0, &[("a", "/r/a", &["0", "2"])], None),
            &["frame 1 there"],
        );
        refused(
            manifest(0, &[("a", "/r/a", &["0", "1"])], Some(Shard { k: 1, n: 2 })),
            &["no shard there, shard 1/2 now"],
        );
        refused(
            manifest(1, &[("a", "/r/a", &["0", "1"])], None),
            &["other settings", "plan"],
        );
        let mut newer = one.clone();
        newer.version = "999.0.0".into();
        refused(newer, &["999.0.0"]);
        // The folder still holds the first evaluation.
        assert_eq!(read_manifest(&dir).unwrap(), one);
    }

    #[test]
    fn a_hand_edited_eval_json_is_refused() {
        let d = tempfile::tempdir().unwrap();
        let m = manifest(0, &[("a", "/r/a", &["0", "1"])], None);
        Store::open(d.path(), m.clone(), false).unwrap();
        let path = d.path().join("eval.json");
        let mut edited = m.clone();
        edited.plan = serde_json::json!({"plan": 5});
        std::fs::write(&path, serde_json::to_vec(&edited).unwrap()).unwrap();
        assert!(read_manifest(d.path())
            .unwrap_err()
            .to_string()
            .contains("settings hash"));
        let mut edited = m;
        edited.datasets[0].frames = 7;
        std::fs::write(&path, serde_json::to_vec(&edited).unwrap()).unwrap();
        assert!(read_manifest(d.path())
            .unwrap_err()
            .to_string()
            .contains("counts 7"));
        // A folder of a version before the hashes.
        let old = r#"{"version": "0.1.0", "plan": {}, "datasets": [], "shard": null}"#;
        std::fs::write(&path, old).unwrap();
        let e = read_manifest(d.path()).unwrap_err().to_string();
        assert!(
            e.contains("superdense 0.1.0") && e.contains("another --out"),
            "{e}"
        );
    }

    /// A record is one of: (dataset index, 3 = a dataset no folder lists; frame id; whether
    /// it carries the folder's hash; whether it is stored under its own name).
    type Rec = (usize, usize, bool, bool);

    fn write_raw(dir: &Path, m: &Manifest, recs: &[Rec]) -> BTreeMap<String, (FrameResult, bool)> {
        let names = ["a", "b", "c", "zz"];
        let mut files = BTreeMap::new();
        for (i, &(ds, frame, hash_ok, name_ok)) in recs.iter().enumerate() {
            let mut r = record(names[ds], &frame.to_string(), i, false);
            r.settings_hash = match m.dataset(&r.dataset) {
                Some(d) if hash_ok => m.settings_hash(d),
                _ => "0".into(),
            };
            let name = if name_ok {
                file_name(&r.key())
            } else {
                format!("moved-{i}.json")
            };
            std::fs::write(
                dir.join("frames").join(&name),
                serde_json::to_vec(&r).unwrap(),
            )
            .unwrap();
            let belongs = hash_ok
                && name_ok
                && m.dataset(&r.dataset)
                    .is_some_and(|d| d.frame_ids.contains(&r.frame));
            files.insert(name, (r, belongs));
        }
        files
    }

    /// No summary is written from a record that does not belong to the folder: random folders
    /// (datasets, frame lists, shards) and random records, some of other datasets, frames or
    /// plans or under other names.
    #[test]
    fn no_summary_is_written_from_records_that_do_not_belong() {
        use proptest::prelude::*;
        let mut runner = proptest::test_runner::TestRunner::new(ProptestConfig {
            cases: 64,
            failure_persistence: None,
            ..ProptestConfig::default()
        });
        let ids = ["0", "1", "2", "3", "4", "5"];
        let case = (
            proptest::collection::vec(proptest::collection::btree_set(0usize..6, 1..5), 1..4),
            proptest::option::of((1usize..3, 2usize..4)),
            proptest::collection::vec(
                (
                    0usize..4,
                    0usize..8,
                    proptest::bool::weighted(0.85),
                    proptest::bool::weighted(0.9),
                ),
                0..7,
            ),
        );
        runner
            .run(&case, |(sets, shard, recs)| {
                let names = ["a", "b", "c"];
                let lists: Vec<Vec<&str>> = sets
                    .iter()
                    .map(|s| s.iter().map(|&i| ids[i]).collect())
                    .collect();
                let entries: Vec<(&str, &str, &[&str])> = lists
                    .iter()
                    .enumerate()
                    .map(|(i, l)| (names[i], "/r", l.as_slice()))
                    .collect();
                let shard = shard.map(|(k, n)| Shard { k: k.min(n), n });
                let m = manifest(0, &entries, shard);
                let d = tempfile::tempdir().unwrap();
                let store = Store::open(d.path(), m.clone(), false).unwrap();
                let files = write_raw(d.path(), &m, &recs);
                let all_belong = files.values().all(|(_, b)| *b);
                match store.write_aggregates(Region::All) {
                    Ok(results) => {
                        prop_assert!(all_belong, "{:?}", files);
                        prop_assert_eq!(results.len(), files.len());
                        for r in &results {
                            prop_assert!(foreign(&m.holdings(), &file_name(&r.key()), r).is_none());
                        }
                    }
                    Err(e) => {
                        prop_assert!(!all_belong, "{e}");
                        let e = e.to_string();
                        prop_assert!(
                            files
                                .iter()
                                .any(|(name, (_, b))| !b && e.contains(name.as_str())),
                            "{e} names no foreign file"
                        );
                        prop_assert!(!d.path().join("summary.md").exists());
                    }
                }
                Ok(())
            })
            .unwrap();
    }

    /// Merging random folders: it succeeds exactly when the plans agree, a dataset name means
    /// one root and no frame has two different results; then the merged folder lists exactly
    /// the frames merged, each once.
    #[test]
    fn merge_refuses_mixed_folders_and_counts_what_it_merged() {
        use proptest::prelude::*;
        let mut runner = proptest::test_runner::TestRunner::new(ProptestConfig {
            cases: 48,
            failure_persistence: None,
            ..ProptestConfig::default()
        });
        // Per folder: plan (0 mostly), whether dataset "a" has another root, frames of "a"
        // (id, which of two results, failed).
        let folder = (
            proptest::bool::weighted(0.15),
            proptest::bool::weighted(0.15),
            proptest::collection::vec((0usize..5, 0usize..2, proptest::bool::weighted(0.2)), 1..4),
        );
        runner
            .run(&proptest::collection::vec(folder, 1..4), |folders| {
                let d = tempfile::tempdir().unwrap();
                let mut dirs = Vec::new();
                // key → the successful results' variants seen.
                let mut variants: BTreeMap<String, BTreeSet<usize>> = BTreeMap::new();
                let mut union: BTreeSet<String> = BTreeSet::new();
                for (i, (other_plan, other_root, frames)) in folders.iter().enumerate() {
                    // One record per frame id: the last draw of an id wins.
                    let mut last: BTreeMap<usize, (usize, bool)> = BTreeMap::new();
                    for &(id, variant, failed) in frames {
                        last.insert(id, (variant, failed));
                    }
                    let ids: Vec<String> = last.keys().map(|f| f.to_string()).collect();
                    let id_refs: Vec<&str> = ids.iter().map(String::as_str).collect();
                    let root = if *other_root { "/r/a2" } else { "/r/a" };
                    let m = manifest(u32::from(*other_plan), &[("a", root, &id_refs)], None);
                    let dir = d.path().join(format!("f{i}"));
                    let store = Store::open(&dir, m, false).unwrap();
                    for (id, (variant, failed)) in last {
                        store
                            .write_frame(&record("a", &id.to_string(), variant, failed))
                            .unwrap();
                        union.insert(id.to_string());
                        if !failed {
                            variants
                                .entry(format!("a/{id}"))
                                .or_default()
                                .insert(variant);
                        }
                    }
                    dirs.push(dir);
                }
                let ok_expected = folders.iter().all(|f| f.0 == folders[0].0)
                    && folders.iter().all(|f| f.1 == folders[0].1)
                    && variants.values().all(|v| v.len() == 1);
                let out = d.path().join("merged");
                match merge(&dirs, &out, Region::All) {
                    Ok(results) => {
                        prop_assert!(ok_expected);
                        let m = read_manifest(&out).unwrap();
                        let listed: BTreeSet<String> =
                            m.datasets[0].frame_ids.iter().cloned().collect();
                        prop_assert_eq!(&listed, &union);
                        prop_assert_eq!(m.datasets[0].frames, union.len());
                        prop_assert_eq!(results.len(), union.len());
                        let keys: BTreeSet<String> = results.iter().map(|r| r.key()).collect();
                        prop_assert_eq!(keys.len(), results.len());
                        prop_assert_eq!(read_frames(&out, &m).unwrap().len(), union.len());
                        for r in &results {
                            // A frame that succeeded anywhere is a success in the merge.
                            prop_assert_eq!(r.error.is_none(), variants.contains_key(&r.key()));
                        }
                    }
                    Err(e) => prop_assert!(!ok_expected, "{e}"),
                }
                // A folder named twice is refused.
                let twice = vec![dirs[0].clone(), dirs[0].clone()];
                let e = merge(&twice, &d.path().join("twice"), Region::All).unwrap_err();
                prop_assert!(e.to_string().contains("named twice"), "{e}");
                Ok(())
            })
            .unwrap();
    }
}
