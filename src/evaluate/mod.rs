//! Whole-dataset evaluation: every frame × seed × expansion × guidance, one record each;
//! per-frame results stored as they finish ([`store`]), then summarised with bootstrap
//! intervals over frames and paired comparisons ([`summary`], [`stats`]).
//!
//! The CLI (`superdense eval`) and the app's dataset browser both run frames through
//! [`evaluate_frame`] / [`run_jobs`].

pub mod confidence;
pub mod stats;
pub mod store;
pub mod summary;

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{mpsc, Arc};
use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::control::Control;
use crate::dataset::{natural_cmp, Dataset, Frame};
use crate::expand::ExpansionId;
use crate::guide::GuidanceId;
use crate::metrics::RegionMetrics;
use crate::pipeline::{Evaluator, PipelineConfig, RunRecord};
use crate::scene::load_scene;
use crate::signal::{build_signal, SampleSpec};
use crate::{Error, Result};

/// What every frame is evaluated with.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Plan {
    pub config: PipelineConfig,
    /// In registry order.
    pub expansions: Vec<ExpansionId>,
    /// Empty: every guidance a frame supports.
    pub guidances: Vec<GuidanceId>,
    /// How the signal is drawn (`None`: the frame's own sparse file or scan, else 15 % of
    /// the GT).
    #[serde(serialize_with = "sample_name")]
    pub sample: Option<SampleSpec>,
    pub seeds: Vec<u64>,
}

fn sample_name<S: serde::Serializer>(
    v: &Option<SampleSpec>,
    s: S,
) -> std::result::Result<S::Ok, S::Error> {
    match v {
        Some(spec) => s.serialize_some(&spec.to_string()),
        None => s.serialize_none(),
    }
}

impl Plan {
    pub fn validate(&self) -> Result<()> {
        self.config.validate()?;
        if self.expansions.is_empty() {
            return Err(Error::param("expansions", "name at least one expansion"));
        }
        if self.seeds.is_empty() {
            return Err(Error::param("seeds", "name at least one seed"));
        }
        Ok(())
    }

    /// The plan as stored in `eval.json` (what `--resume` and `merge` compare).
    pub fn record(&self) -> serde_json::Value {
        serde_json::to_value(self).unwrap_or(serde_json::Value::Null)
    }
}

/// The base estimate D of one seed (the matcher's or a file's), as the frame's baseline.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct BaseRun {
    pub seed: u64,
    /// `stereo` (the built-in matcher) or `file`.
    pub source: String,
    pub metrics: Option<RegionMetrics>,
}

/// One run of one seed.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SeedRun {
    pub seed: u64,
    /// Points in the drawn signal.
    pub points: usize,
    pub run: RunRecord,
}

/// Everything evaluated on one frame (or why it could not be).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct FrameResult {
    pub dataset: String,
    pub frame: String,
    /// `disparity` or `depth` (absent when the frame did not load).
    pub representation: Option<String>,
    pub unit: Option<String>,
    pub width: usize,
    pub height: usize,
    /// Why the frame has no runs (a bad file, no GT): the others go on.
    pub error: Option<String>,
    /// Guidances asked for that this frame cannot take (no right image for `gsm`, …).
    pub skipped: Vec<String>,
    pub base: Vec<BaseRun>,
    pub runs: Vec<SeedRun>,
    /// Wall time of the whole frame, ms.
    pub time_ms: f64,
    /// What it was evaluated with: the hash of the folder's plan and of the frame's dataset
    /// (name, root, kind) ([`store::Manifest::settings_hash`]; set by
    /// [`store::Store::write_frame`]).
    #[serde(default)]
    pub settings_hash: String,
}

impl FrameResult {
    /// `dataset/frame`: unique across an evaluation.
    pub fn key(&self) -> String {
        key(&self.dataset, &self.frame)
    }

    fn failed(dataset: &str, frame: &str, error: String, t0: Instant) -> FrameResult {
        FrameResult {
            dataset: dataset.to_string(),
            frame: frame.to_string(),
            representation: None,
            unit: None,
            width: 0,
            height: 0,
            error: Some(error),
            skipped: Vec::new(),
            base: Vec::new(),
            runs: Vec::new(),
            time_ms: t0.elapsed().as_secs_f64() * 1000.0,
            settings_hash: String::new(),
        }
    }
}

pub fn key(dataset: &str, frame: &str) -> String {
    format!("{dataset}/{frame}")
}

/// Orders results as every output lists them: by dataset (in the order given), then frame id.
pub fn sort_results(results: &mut [FrameResult], datasets: &[String]) {
    let pos = |d: &str| datasets.iter().position(|x| x == d).unwrap_or(usize::MAX);
    results.sort_by(|a, b| {
        pos(&a.dataset)
            .cmp(&pos(&b.dataset))
            .then_with(|| a.dataset.cmp(&b.dataset))
            .then_with(|| natural_cmp(&a.frame, &b.frame))
    });
}

/// Evaluates one frame: loads it, draws each seed's signal, runs the matcher once, every
/// expansion once per seed and every guidance on it. A failure is the frame's `error`.
pub fn evaluate_frame(dataset: &str, frame: &Frame, plan: &Plan, control: &Control) -> FrameResult {
    let t0 = Instant::now();
    match try_frame(dataset, frame, plan, control, t0) {
        Ok(r) => r,
        Err(e) => FrameResult::failed(
            dataset,
            &frame.id,
            crate::pipeline::describe_for_people(&e),
            t0,
        ),
    }
}

fn try_frame(
    dataset: &str,
    frame: &Frame,
    plan: &Plan,
    control: &Control,
    t0: Instant,
) -> Result<FrameResult> {
    control.check()?;
    let scene = Arc::new(load_scene(&frame.spec)?);
    if scene.gt.is_none() {
        return Err(Error::input(
            format!("frame {}", frame.id),
            "has no ground truth: nothing to evaluate against",
        ));
    }
    let mut result = FrameResult {
        dataset: dataset.to_string(),
        frame: frame.id.clone(),
        representation: Some(scene.representation.as_str().to_string()),
        unit: Some(scene.representation.unit().to_string()),
        width: scene.width(),
        height: scene.height(),
        error: None,
        skipped: Vec::new(),
        base: Vec::new(),
        runs: Vec::new(),
        time_ms: 0.0,
        settings_hash: String::new(),
    };
    let mut first: Option<Evaluator> = None;
    for &seed in &plan.seeds {
        control.check()?;
        let signal = Arc::new(build_signal(&scene, plan.sample, seed)?);
        let points = signal.points.len();
        let ev = match &first {
            None => Evaluator::new(scene.clone(), signal, &plan.config)?,
            Some(ev) => ev.for_signal(signal)?,
        };
        let available = ev.available_guidance();
        let guidances: Vec<GuidanceId> = if plan.guidances.is_empty() {
            available.clone()
        } else {
            plan.guidances
                .iter()
                .copied()
                .filter(|g| available.contains(g))
                .collect()
        };
        if first.is_none() {
            result.skipped = plan
                .guidances
                .iter()
                .filter(|g| !available.contains(g))
                .map(|g| g.as_str().to_string())
                .collect();
        }
        let report = ev.report(&plan.config.expand, Vec::new());
        if let Some(b) = report.base {
            result.base.push(BaseRun {
                seed,
                source: b.source.to_string(),
                metrics: b.metrics,
            });
        }
        for &kind in &plan.expansions {
            control.check()?;
            let t = Instant::now();
            let expansion = ev.expand_with(kind, &plan.config.expand, control)?;
            let t_exp = t.elapsed().as_secs_f64() * 1000.0;
            for &g in &guidances {
                control.check()?;
                let out = ev.guide(kind, g, expansion.clone(), t_exp)?;
                result.runs.push(SeedRun {
                    seed,
                    points,
                    run: out.record,
                });
            }
        }
        if first.is_none() {
            first = Some(ev);
        }
    }
    result.time_ms = t0.elapsed().as_secs_f64() * 1000.0;
    Ok(result)
}

/// One frame to evaluate.
#[derive(Clone, Debug)]
pub struct Job {
    pub dataset: String,
    pub frame: Frame,
}

impl Job {
    pub fn key(&self) -> String {
        key(&self.dataset, &self.frame.id)
    }
}

/// Every frame of the datasets, in order (datasets as given, frames by id).
pub fn jobs(datasets: &[Dataset]) -> Vec<Job> {
    datasets
        .iter()
        .flat_map(|d| {
            d.frames.iter().map(|f| Job {
                dataset: d.name.clone(),
                frame: f.clone(),
            })
        })
        .collect()
}

/// `K/N`: the K-th of N deterministic subsets (frame i of the ordered list goes to shard
/// `i mod N + 1`), so an array job's tasks split a dataset without talking to each other.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    pub k: usize,
    pub n: usize,
}

impl std::str::FromStr for Shard {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Shard, String> {
        let (k, n) = s
            .split_once('/')
            .ok_or_else(|| format!("'{s}': expected K/N, e.g. 1/4"))?;
        let k: usize = k
            .trim()
            .parse()
            .map_err(|_| format!("'{k}' is not a shard number"))?;
        let n: usize = n
            .trim()
            .parse()
            .map_err(|_| format!("'{n}' is not a shard count"))?;
        if n == 0 || k == 0 || k > n {
            return Err(format!("'{s}': K must be in 1..=N and N at least 1"));
        }
        Ok(Shard { k, n })
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.k, self.n)
    }
}

impl Shard {
    pub fn take(&self, jobs: Vec<Job>) -> Vec<Job> {
        jobs.into_iter()
            .enumerate()
            .filter(|(i, _)| i % self.n == self.k - 1)
            .map(|(_, j)| j)
            .collect()
    }
}

/// Evaluates `jobs` on `threads` worker threads (each holds one frame at a time, so memory is
/// bounded by the thread count) and hands every result to `done` on the calling thread, in
/// the order they finish. Stops taking frames once `control` is cancelled.
pub fn run_jobs(
    jobs: &[Job],
    plan: &Plan,
    threads: usize,
    control: &Control,
    mut done: impl FnMut(FrameResult) -> Result<()>,
) -> Result<()> {
    let next = AtomicUsize::new(0);
    // Set when `done` fails: the workers stop at their next frame.
    let stop = std::sync::atomic::AtomicBool::new(false);
    let threads = threads.clamp(1, jobs.len().max(1));
    std::thread::scope(|scope| -> Result<()> {
        let (tx, rx) = mpsc::channel::<FrameResult>();
        for i in 0..threads {
            let (tx, next, stop) = (tx.clone(), &next, &stop);
            std::thread::Builder::new()
                .name(format!("eval-{i}"))
                .spawn_scoped(scope, move || loop {
                    if control.cancelled() || stop.load(Ordering::SeqCst) {
                        break;
                    }
                    let j = next.fetch_add(1, Ordering::SeqCst);
                    let Some(job) = jobs.get(j) else { break };
                    // A panic is a bug of ours, not the frame's: recorded as an internal error
                    // of that frame, and the others go on.
                    let r = crate::error::guarded("frame evaluation", || {
                        Ok(evaluate_frame(&job.dataset, &job.frame, plan, control))
                    })
                    .unwrap_or_else(|e| {
                        FrameResult::failed(
                            &job.dataset,
                            &job.frame.id,
                            e.to_string(),
                            Instant::now(),
                        )
                    });
                    if tx.send(r).is_err() {
                        break;
                    }
                })
                .map_err(|e| Error::internal("evaluation worker thread", e))?;
        }
        drop(tx);
        let mut first_err = None;
        for r in rx {
            if first_err.is_some() {
                continue;
            }
            // A result of a frame that was cancelled mid-way is not a result.
            if control.cancelled() && r.error.as_deref() == Some("cancelled") {
                continue;
            }
            if let Err(e) = done(r) {
                // Stop the workers at their next frame; keep draining so they can exit.
                stop.store(true, Ordering::SeqCst);
                first_err = Some(e);
            }
        }
        first_err.map_or(Ok(()), Err)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::SceneSpec;

    fn sample_frame(id: &str, scale: f64) -> Frame {
        Frame {
            id: id.into(),
            spec: SceneSpec {
                scale: Some(scale),
                ..Default::default()
            },
        }
    }

    fn plan() -> Plan {
        Plan {
            config: PipelineConfig::default(),
            expansions: vec![crate::expand::none::ID, crate::expand::nearest::ID],
            guidances: vec![crate::guide::none::ID, crate::guide::output::ID],
            sample: Some(SampleSpec::Uniform(0.05)),
            seeds: vec![0, 1],
        }
    }

    #[test]
    fn a_frame_gives_one_run_per_seed_expansion_and_guidance() {
        let r = evaluate_frame(
            "sample",
            &sample_frame("s", 0.25),
            &plan(),
            &Control::default(),
        );
        assert!(r.error.is_none(), "{:?}", r.error);
        assert_eq!(r.runs.len(), 2 * 2 * 2);
        assert_eq!(r.base.len(), 2);
        // The matcher runs once; the base's metrics still differ between the seeds' regions
        // only in `noguide`, not in `all`.
        let all = |b: &BaseRun| b.metrics.as_ref().unwrap().all.avg;
        assert_eq!(all(&r.base[0]), all(&r.base[1]));
        // Two draws: nearest's G_exp differs between seeds.
        let nearest: Vec<f64> = r
            .runs
            .iter()
            .filter(|s| {
                s.run.expansion == crate::expand::nearest::ID
                    && s.run.guidance == crate::guide::none::ID
            })
            .map(|s| s.run.metrics.as_ref().unwrap().all.avg.unwrap())
            .collect();
        assert_eq!(nearest.len(), 2);
        assert_ne!(nearest[0], nearest[1]);
        // Guidance asked for but unavailable is listed, not run.
        let mut p = plan();
        p.config.stereo = None;
        p.guidances.push(crate::guide::gsm::ID);
        let r = evaluate_frame("sample", &sample_frame("s", 0.25), &p, &Control::default());
        assert!(
            r.skipped.contains(&"gsm".to_string()) && r.skipped.contains(&"output".to_string()),
            "{:?}",
            r.skipped
        );
    }

    #[test]
    fn for_signal_gives_what_a_fresh_evaluator_gives() {
        let scene = Arc::new(
            load_scene(&SceneSpec {
                scale: Some(0.25),
                ..Default::default()
            })
            .unwrap(),
        );
        let s0 = Arc::new(build_signal(&scene, Some(SampleSpec::Uniform(0.05)), 0).unwrap());
        let s1 = Arc::new(build_signal(&scene, Some(SampleSpec::Uniform(0.05)), 1).unwrap());
        let config = PipelineConfig::default();
        let reused = Evaluator::new(scene.clone(), s0, &config)
            .unwrap()
            .for_signal(s1.clone())
            .unwrap();
        let fresh = Evaluator::new(scene, s1, &config).unwrap();
        let p = &config.expand;
        for g in [crate::guide::output::ID, crate::guide::gsm::ID] {
            let a = reused.run(crate::expand::adhoc::ID, g, p).unwrap();
            let b = fresh.run(crate::expand::adhoc::ID, g, p).unwrap();
            assert_eq!(a.record.metrics, b.record.metrics, "{g}");
        }
        let (a, b) = (reused.report(p, vec![]), fresh.report(p, vec![]));
        assert_eq!(a.base.unwrap().metrics, b.base.unwrap().metrics);
    }

    #[test]
    fn a_bad_frame_is_recorded_and_shards_split_the_list() {
        let bad = Frame {
            id: "bad".into(),
            spec: SceneSpec {
                left: Some("/nonexistent/left.png".into()),
                ..Default::default()
            },
        };
        let r = evaluate_frame("d", &bad, &plan(), &Control::default());
        assert!(
            r.error
                .as_deref()
                .is_some_and(|e| e.contains("/nonexistent/left.png")),
            "{:?}",
            r.error
        );
        let jobs: Vec<Job> = (0..7)
            .map(|i| Job {
                dataset: "d".into(),
                frame: sample_frame(&i.to_string(), 1.0),
            })
            .collect();
        let mut seen: Vec<String> = Vec::new();
        for k in 1..=3 {
            let s: Shard = format!("{k}/3").parse().unwrap();
            seen.extend(s.take(jobs.clone()).iter().map(|j| j.frame.id.clone()));
        }
        seen.sort();
        assert_eq!(seen, ["0", "1", "2", "3", "4", "5", "6"]);
        assert!(
            "0/3".parse::<Shard>().is_err()
                && "4/3".parse::<Shard>().is_err()
                && "x".parse::<Shard>().is_err()
        );
    }
}
