//! The command-line door: argument parsing and the subcommands. Errors are handled once, in
//! [`main`]: bad input exits 2, a failed write 1, an internal failure 3. Every setting goes
//! through one [`PipelineConfig`]; the expansion flags and choices come from the registry
//! ([`crate::expand::registry`]).

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};

use crate::expand::s3::S3Params;
use crate::expand::{ExpandArgs, ExpansionId};
use crate::export::table::{cell as f, Table};
use crate::export::{self, figure, write_atomic, Staging};
use crate::guide::gdc::GdcParams;
use crate::guide::GuidanceId;
use crate::pipeline::{EvalParams, Evaluator, PipelineConfig, Report, Slices};
use crate::scene::{load_scene, Representation, Scene};
use crate::signal::SparseSignal;
use crate::stereo::{self};

mod args;
mod bench;
mod compare;
pub mod eval;
mod explain;
mod gui;
mod slice;
mod sweep;
#[cfg(test)]
mod tests;
mod train;

pub use self::args::{EvalArgs, FrameArgs, PipelineArgs, RecordArgs, SceneArgs, StereoArgs};
pub use self::bench::{BenchArgs, BenchWhat};
pub use self::compare::{comparison_table, CompareArgs, RunArgs};
pub use self::explain::ExplainArgs;
#[cfg(feature = "gui")]
pub use self::gui::gui_launch_options;
pub use self::gui::GuiArgs;
pub use self::slice::SliceArgs;
pub use self::sweep::SweepArgs;
pub use self::train::TrainArgs;

use bench::bench;
use compare::{compare, run};
use explain::explain;
use gui::gui;
use slice::slice;
use sweep::sweep;
use train::train;

#[derive(Parser, Debug)]
#[command(
    name = "superdense",
    version,
    about = "Sparse depth signal expansion (S³, CVPR 2021): expand, guide, evaluate, export"
)]
pub struct Cli {
    /// No subcommand: the inspection app on the built-in sample.
    #[command(subcommand)]
    pub command: Option<Command>,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// One expansion under one guidance: metrics.json, pictures and maps in --out.
    Run(RunArgs),
    /// Every expansion × every available guidance: metrics.json and table.md/.csv/.tex in --out.
    Compare(CompareArgs),
    /// Cost-volume slices along a row and cost curves at a pixel (raw, GSM, S³; before and after aggregation).
    Slice(SliceArgs),
    /// The contribution inspector at one pixel: every patch that covers it, its C_k and weight
    /// share in Eq. 1, and whether the GT puts it on the pixel's surface (explain.json and a
    /// zoomed explain_<expansion>.png per expansion in --out).
    Explain(ExplainArgs),
    /// Times each expansion and the stereo matcher on a scene (median of --repeat runs).
    Bench(BenchArgs),
    /// The inspection app (the same scene options as the other commands).
    Gui(GuiArgs),
    /// Error vs sparse density for each expansion (paper Fig. 7): sweep.csv and sweep.png in --out.
    Sweep(SweepArgs),
    /// Whole datasets: every frame × seed × expansion × guidance, with bootstrap intervals and
    /// paired comparisons (frames.jsonl/.csv, summary.md/.csv/.tex, paired.md/.csv in --out);
    /// `eval merge` joins shards.
    Eval(eval::EvalCmd),
    /// Trains an S³ confidence model on synthetic scenes and writes it as ONNX (feature `train`).
    Train(TrainArgs),
}

/// The flag of a setting id (`gdc_k` → `--gdc-k`), as some subcommand defines it.
pub fn flag_of(id: &str) -> String {
    use clap::CommandFactory;
    let cmd = Cli::command();
    let long: Option<String> = cmd
        .get_subcommands()
        .flat_map(|c| c.get_arguments())
        .find(|a| a.get_id().as_str() == id)
        .and_then(|a| a.get_long())
        .map(str::to_string);
    long.map_or_else(
        || format!("--{}", id.replace('_', "-")),
        |l| format!("--{l}"),
    )
}

/// Exit codes: 0 done, 1 an output could not be written (or another failure), 2 bad input
/// (a file or a setting), 3 an internal failure (not the input's fault); `eval`: 10 + the
/// number of frames that failed (at most 110) when the others were evaluated.
pub fn exit_code(e: &anyhow::Error) -> u8 {
    if let Some(f) = e.downcast_ref::<eval::FramesFailed>() {
        return f.exit_code();
    }
    match e.downcast_ref::<crate::Error>() {
        Some(e) if e.is_internal() => 3,
        Some(e) if e.is_bad_input() => 2,
        _ => 1,
    }
}

/// The message of an error, a setting named by its flag.
pub fn message(e: &anyhow::Error) -> String {
    match e.downcast_ref::<crate::Error>() {
        // The core error itself, no context around it: its message already names its source
        // (a read error's I/O reason), which `{:#}` would print a second time.
        Some(core) if e.to_string() == core.to_string() => core.describe(flag_of),
        _ => format!("{e:#}"),
    }
}

/// The `superdense` binary.
pub fn main() -> std::process::ExitCode {
    use clap::{CommandFactory, FromArgMatches};
    // `--version` names the commit and the built-in model. clap takes a runtime version as a
    // `&'static str` (without its `string` feature): the one line is leaked, once per process.
    let version: &'static str = Box::leak(
        crate::build_info::BuildInfo::current()
            .line()
            .into_boxed_str(),
    );
    let matches = Cli::command().version(version).get_matches();
    let args = match Cli::from_arg_matches(&matches) {
        Ok(a) => a,
        Err(e) => e.exit(),
    };
    // A panic is a bug of ours: reported as an internal error (exit 3), after unwinding has
    // removed any staged output.
    let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| dispatch(args)))
        .unwrap_or_else(|p| {
            Err(crate::Error::internal("superdense", crate::error::panic_reason(p.as_ref())).into())
        });
    match r {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", message(&e));
            std::process::ExitCode::from(exit_code(&e))
        }
    }
}

pub fn dispatch(cli: Cli) -> Result<()> {
    match cli.command {
        Some(Command::Run(a)) => run(a),
        Some(Command::Compare(a)) => compare(a),
        Some(Command::Slice(a)) => slice(a),
        Some(Command::Explain(a)) => explain(a),
        Some(Command::Bench(a)) => bench(a),
        Some(Command::Gui(a)) => gui(a),
        Some(Command::Train(a)) => train(a),
        Some(Command::Sweep(a)) => sweep(a),
        Some(Command::Eval(a)) => eval::eval(a),
        None => {
            // The defaults of every option, as `superdense gui` with no arguments.
            #[derive(Parser)]
            struct Defaults {
                #[command(flatten)]
                gui: GuiArgs,
            }
            gui(Defaults::parse_from(["superdense"]).gui)
        }
    }
}

pub(crate) fn describe(scene: &Scene, signal: &SparseSignal) {
    eprintln!(
        "scene {} ({}x{}, {}), sparse: {} — {} points, density {:.3} %",
        scene.name,
        scene.width(),
        scene.height(),
        scene.representation.as_str(),
        signal.source,
        signal.points.len(),
        100.0 * signal.density()
    );
}

pub(crate) fn report_json(report: &Report) -> Result<Vec<u8>> {
    serde_json::to_vec_pretty(report).context("cannot encode metrics.json")
}

fn spinner(msg: &str) -> ProgressBar {
    let bar = ProgressBar::new_spinner();
    bar.set_message(msg.to_string());
    bar.enable_steady_tick(std::time::Duration::from_millis(120));
    bar
}

/// The evaluator with the matcher run once (a spinner on a terminal meanwhile).
pub(crate) fn evaluator(
    scene: &Arc<Scene>,
    signal: &Arc<SparseSignal>,
    config: &PipelineConfig,
) -> Result<Evaluator> {
    config.validate()?;
    if let (Some(stereo::Plan::Streamed { block_rows }), Some(sp)) =
        (crate::pipeline::stereo_plan(scene, config)?, &config.stereo)
    {
        eprintln!(
            "the whole cost volume is over --mem-budget {} MiB: the matcher streams in blocks of \
             {block_rows} rows (the same disparities, more time){}",
            sp.mem_budget_mib,
            if sp.paths == 5 {
                ""
            } else {
                "; --paths 5 (SGBM's path set) streams in one pass"
            }
        );
    }
    let bar = spinner("stereo matching");
    let ev = Evaluator::new(scene.clone(), signal.clone(), config);
    bar.finish_and_clear();
    Ok(ev?)
}
