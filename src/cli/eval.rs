//! `superdense eval`: whole datasets, every frame × seed × expansion × guidance, with
//! bootstrap intervals, paired comparisons, `--resume`, `--shard K/N` and `eval merge`.

use std::path::PathBuf;

use anyhow::Result;
use clap::{Args, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};

use super::{FrameArgs, PipelineArgs};
use crate::control::Control;
use crate::dataset::{self, FrameFilter, Kind, Overrides};
use crate::evaluate::store::{self, DatasetEntry, Manifest, Store};
use crate::evaluate::summary::{metrics_of, Method, Region};
use crate::evaluate::{self, FrameResult, Plan, Shard};
use crate::expand::ExpansionId;
use crate::guide::GuidanceId;
use crate::scene::Representation;
use crate::signal::SampleSpec;

#[derive(Args, Debug)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct EvalCmd {
    #[command(subcommand)]
    pub sub: Option<EvalSub>,
    #[command(flatten)]
    pub run: EvalRunArgs,
}

#[derive(Subcommand, Debug)]
pub enum EvalSub {
    /// Merges evaluation folders of one plan (the shards of an array job) into --out and
    /// recomputes the summary.
    Merge(MergeArgs),
}

#[derive(Args, Debug)]
pub struct MergeArgs {
    /// The evaluation folders (each with eval.json and frames/).
    #[arg(required = true)]
    pub dirs: Vec<PathBuf>,
    /// Output folder (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// The region the summary is computed over.
    #[arg(long, value_enum, default_value_t = Region::All)]
    pub region: Region,
}

#[derive(Args, Debug)]
pub struct EvalRunArgs {
    /// Dataset folders (KITTI stereo / depth completion, Middlebury, NYU-style, TUM, a scene
    /// folder, a folder of scene folders) or manifests (.csv / .json).
    #[arg(required = true)]
    pub roots: Vec<PathBuf>,
    /// Output folder (created if missing).
    #[arg(long, required = true)]
    pub out: Option<PathBuf>,
    /// The dataset layout (default: detected from each folder).
    #[arg(long, value_enum)]
    pub kind: Option<Kind>,
    /// Expansions, comma-separated (default: all).
    #[arg(long, value_enum, value_delimiter = ',')]
    pub expansions: Vec<ExpansionId>,
    /// Guidances, comma-separated (default: every one a frame supports).
    #[arg(long, value_enum, value_delimiter = ',')]
    pub guidance: Vec<GuidanceId>,
    /// Draw the signal: uniform:FRACTION | lines:N | radar:N (default: a frame's own sparse
    /// file or LiDAR scan, else 15 % of its GT).
    #[arg(long)]
    pub sample: Option<SampleSpec>,
    /// Seeds of the drawn signal, comma-separated: every frame is evaluated once per seed.
    #[arg(long, value_delimiter = ',', default_value = "0,1,2")]
    pub seeds: Vec<u64>,
    /// Which frames: a glob over frame ids (`0000*_10`, `t*`) or a file of ids, one per line.
    #[arg(long)]
    pub frames: Option<String>,
    /// Frames evaluated at once (each holds one frame in memory).
    #[arg(long, default_value_t = 1)]
    pub jobs: usize,
    /// Go on with an evaluation in --out: frames already there are skipped (failed ones are
    /// tried again). Needs the same settings.
    #[arg(long)]
    pub resume: bool,
    /// Evaluate only the K-th of N deterministic subsets of the frames (1/4 … 4/4; frame i
    /// goes to shard i mod N + 1); `eval merge` joins the shards' folders.
    #[arg(long)]
    pub shard: Option<Shard>,
    /// The region the summary is computed over.
    #[arg(long, value_enum, default_value_t = Region::All)]
    pub region: Region,
    /// What every frame's GT holds, overriding the layout's.
    #[arg(long, value_enum)]
    pub gt_kind: Option<Representation>,
    #[command(flatten)]
    pub frame_args: FrameArgs,
    /// A folder of base estimates D for output guidance, one per frame named by its id
    /// (`<id>.pfm`, `.npy`, `.npz` or `.png`): how RGB-D sets get a D.
    #[arg(long)]
    pub base_dir: Option<PathBuf>,
    #[command(flatten)]
    pub pipeline: PipelineArgs,
}

/// Some frames could not be evaluated: the others were, and every output was written. Exit
/// code 10 + the number failed (at most 110).
#[derive(Debug, thiserror::Error)]
#[error("{failed} of {total} frames failed (their errors are in {})", summary.display())]
pub struct FramesFailed {
    pub failed: usize,
    pub total: usize,
    pub summary: PathBuf,
}

impl FramesFailed {
    pub fn exit_code(&self) -> u8 {
        10 + self.failed.min(100) as u8
    }
}

pub fn eval(cmd: EvalCmd) -> Result<()> {
    match cmd.sub {
        Some(EvalSub::Merge(m)) => merge(m),
        None => run(cmd.run),
    }
}

fn merge(m: MergeArgs) -> Result<()> {
    let results = store::merge(&m.dirs, &m.out, m.region)?;
    let failed = results.iter().filter(|r| r.error.is_some()).count();
    eprintln!(
        "merged {} frames ({failed} failed) from {} folders into {}",
        results.len(),
        m.dirs.len(),
        m.out.display()
    );
    print_summary(&m.out);
    Ok(())
}

fn print_summary(dir: &std::path::Path) {
    if let Ok(s) = std::fs::read_to_string(dir.join("summary.md")) {
        println!("{s}");
    }
}

/// The runs `a` asks for: expansions and guidances in the registries' order, seeds once each.
fn plan_of(a: &EvalRunArgs) -> Result<Plan> {
    let config = a.pipeline.config();
    let mut expansions = if a.expansions.is_empty() {
        crate::expand::all().to_vec()
    } else {
        a.expansions.clone()
    };
    let order = |e: &ExpansionId| crate::expand::all().iter().position(|x| x == e);
    expansions.sort_by_key(order);
    expansions.dedup();
    let mut guidances = a.guidance.clone();
    guidances.sort_by_key(|g| crate::guide::all().iter().position(|x| x == g));
    guidances.dedup();
    let mut seeds: Vec<u64> = Vec::new();
    for s in &a.seeds {
        if !seeds.contains(s) {
            seeds.push(*s);
        }
    }
    let plan = Plan {
        config,
        expansions,
        guidances,
        sample: a.sample,
        seeds,
    };
    plan.validate()?;
    Ok(plan)
}

/// The datasets of `a`'s roots (two roots of the same folder name stay apart), their frames
/// filtered by `--frames`.
fn datasets_of(a: &EvalRunArgs, overrides: &Overrides) -> Result<Vec<dataset::Dataset>> {
    let mut datasets: Vec<dataset::Dataset> = Vec::new();
    for root in &a.roots {
        let mut d = dataset::open(root, a.kind, overrides)?;
        let taken = |n: &str, ds: &[dataset::Dataset]| ds.iter().any(|x| x.name == n);
        if taken(&d.name, &datasets) {
            let mut i = 2;
            while taken(&format!("{}-{i}", d.name), &datasets) {
                i += 1;
            }
            d.name = format!("{}-{i}", d.name);
        }
        datasets.push(d);
    }
    if let Some(f) = &a.frames {
        FrameFilter::parse(f)?.select(&mut datasets)?;
    }
    Ok(datasets)
}

/// What `--resume` and `merge` compare: every setting of the runs and of the frames, and the
/// frames themselves.
fn manifest_of(
    plan: &Plan,
    overrides: &Overrides,
    datasets: &[dataset::Dataset],
    jobs: &[evaluate::Job],
    shard: Option<Shard>,
) -> Manifest {
    Manifest::new(
        serde_json::json!({"runs": plan.record(), "frames": overrides}),
        datasets
            .iter()
            .map(|d| {
                DatasetEntry::new(
                    d.name.clone(),
                    // Absolute, so the app opens the frames from anywhere.
                    d.root.canonicalize().unwrap_or_else(|_| d.root.clone()),
                    d.kind.as_str().into(),
                    jobs.iter()
                        .filter(|j| j.dataset == d.name)
                        .map(|j| j.frame.id.clone())
                        .collect(),
                )
            })
            .collect(),
        shard,
    )
}

fn run(a: EvalRunArgs) -> Result<()> {
    let out = a
        .out
        .clone()
        .ok_or_else(|| crate::Error::param("out", "give the output folder"))?;
    if a.jobs == 0 || a.jobs > 256 {
        return Err(crate::Error::param("jobs", "must be in 1..=256").into());
    }
    // Wrong for every frame: said once, before any is loaded.
    if a.frame_args.max_disp == Some(0) {
        return Err(crate::Error::param("max_disp", "must be at least 1").into());
    }
    let plan = plan_of(&a)?;
    let overrides = Overrides {
        gt_scale: a.frame_args.gt_scale,
        gt_kind: a.gt_kind,
        calib: a.frame_args.calib.clone(),
        focal: a.frame_args.focal,
        baseline: a.frame_args.baseline,
        scale: a.frame_args.scale,
        max_disp: a.frame_args.max_disp,
        base_dir: a.base_dir.clone(),
    };
    let datasets = datasets_of(&a, &overrides)?;
    let all = evaluate::jobs(&datasets);
    if all.is_empty() {
        return Err(crate::Error::param("frames", "no frame of the datasets matches").into());
    }
    let jobs = match a.shard {
        Some(s) => s.take(all),
        None => all,
    };
    let manifest = manifest_of(&plan, &overrides, &datasets, &jobs, a.shard);
    let store = Store::open(&out, manifest, a.resume)?;
    let done = if a.resume {
        store.done()?
    } else {
        Default::default()
    };
    let todo: Vec<evaluate::Job> = jobs
        .iter()
        .filter(|j| !done.contains(&j.key()))
        .cloned()
        .collect();
    for d in &datasets {
        eprintln!(
            "dataset {} ({}, {}): {} frames",
            d.name,
            d.kind.as_str(),
            d.root.display(),
            d.frames.len()
        );
    }
    eprintln!(
        "{} frames to evaluate{}{} × {} seeds × {} expansions, {} jobs",
        todo.len(),
        a.shard.map(|s| format!(" (shard {s})")).unwrap_or_default(),
        if done.is_empty() {
            String::new()
        } else {
            format!(", {} already done", done.len())
        },
        plan.seeds.len(),
        plan.expansions.len(),
        a.jobs
    );

    let bar = ProgressBar::new(jobs.len() as u64);
    bar.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} frames, ETA {eta} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.set_position((jobs.len() - todo.len()) as u64);
    let mut running = RunningMean::new(&plan);
    let mut failed_now = 0usize;
    let control = Control::new();
    evaluate::run_jobs(&todo, &plan, a.jobs, &control, |r: FrameResult| {
        store.write_frame(&r)?;
        if let Some(e) = &r.error {
            failed_now += 1;
            bar.println(format!("frame {} failed: {e}", r.key()));
        }
        running.add(&r);
        bar.set_message(running.message());
        bar.inc(1);
        Ok(())
    })?;
    bar.finish_and_clear();
    let results = store.write_aggregates(a.region)?;
    print_summary(&out);
    let keys: std::collections::BTreeSet<String> = jobs.iter().map(|j| j.key()).collect();
    let failed = results
        .iter()
        .filter(|r| r.error.is_some() && keys.contains(&r.key()))
        .count();
    eprintln!(
        "wrote eval.json, frames/, frames.jsonl, frames.csv, summary.md/.csv/.tex, paired.md/.csv \
         into {} ({} frames, {failed} failed{})",
        out.display(),
        keys.len(),
        if failed_now > 0 {
            format!(", {failed_now} in this run")
        } else {
            String::new()
        }
    );
    if failed > 0 {
        return Err(FramesFailed {
            failed,
            total: keys.len(),
            summary: out.join("summary.md"),
        }
        .into());
    }
    Ok(())
}

/// The running mean of the first method's primary metric, for the progress bar.
struct RunningMean {
    guidance: Option<GuidanceId>,
    expansion: ExpansionId,
    sum: f64,
    n: usize,
    label: &'static str,
}

impl RunningMean {
    fn new(plan: &Plan) -> RunningMean {
        RunningMean {
            guidance: plan.guidances.first().copied(),
            expansion: plan
                .expansions
                .first()
                .copied()
                .unwrap_or(crate::expand::none::ID),
            sum: 0.0,
            n: 0,
            label: "",
        }
    }

    fn add(&mut self, r: &FrameResult) {
        let Some(rep) = &r.representation else { return };
        let Some(metric) = metrics_of(rep).first() else {
            return;
        };
        let g = *self.guidance.get_or_insert_with(|| {
            r.runs
                .first()
                .map_or(crate::guide::none::ID, |s| s.run.guidance)
        });
        let method = Method {
            guidance: Some(g),
            expansion: Some(self.expansion),
        };
        if let Some(m) = method.frame_value(r, metric, Region::All) {
            self.sum += m;
            self.n += 1;
            self.label = metric.label;
        }
    }

    fn message(&self) -> String {
        match (self.n, self.guidance) {
            (0, _) | (_, None) => String::new(),
            (n, Some(g)) => format!(
                "— {} × {}: mean {} {:.3} over {n} frames",
                self.expansion,
                g,
                self.label,
                self.sum / n as f64
            ),
        }
    }
}
