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
use crate::guide::GuideArgs;
use crate::metrics::RegionParams;
use crate::pipeline::{EvalParams, Evaluator, PipelineConfig, Report, RunOutput, Slices};
use crate::scene::{load_scene, Representation, Scene, SceneSpec};
use crate::signal::{build_signal, SampleSpec, SparseSignal};
use crate::stereo::{self, CostKind, StereoParams};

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
    /// Times each expansion and the stereo matcher on a scene (median of --repeat runs).
    Bench(BenchArgs),
    /// The inspection app (the same scene options as the other commands).
    Gui(GuiArgs),
    /// Error vs sparse density for each expansion (paper Fig. 7): sweep.csv and sweep.png in --out.
    Sweep(SweepArgs),
    /// Trains an S³ confidence model on synthetic scenes and writes it as ONNX (feature `train`).
    Train(TrainArgs),
}

#[derive(Args, Debug, Clone)]
pub struct SweepArgs {
    #[command(flatten)]
    pub scene: SceneArgs,
    /// Uniform densities (fractions of the valid GT pixels), comma-separated.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "0.002,0.005,0.01,0.03,0.05,0.15"
    )]
    pub densities: Vec<f64>,
    /// Guidance, comma-separated.
    #[arg(long, value_enum, value_delimiter = ',', default_value = "gsm")]
    pub guidance: Vec<GuidanceId>,
    /// Expansions, comma-separated (default: all).
    #[arg(long, value_enum, value_delimiter = ',')]
    pub expansions: Vec<ExpansionId>,
    /// Output folder (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub expand: ExpandArgs,
    #[command(flatten)]
    pub eval: EvalArgs,
    #[command(flatten)]
    pub stereo: StereoArgs,
}

#[derive(Args, Debug, Clone)]
pub struct TrainArgs {
    /// The ONNX file to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Channels at full resolution (4: the built-in default model; 8 and 16: the larger ones).
    #[arg(long, default_value_t = 4)]
    pub base: usize,
    /// Patch side P (a multiple of 4).
    #[arg(long, default_value_t = 16)]
    pub patch: usize,
    #[arg(long, default_value_t = 3000)]
    pub steps: usize,
    /// Stop after this many minutes even if --steps are not done (the steps done are recorded).
    #[arg(long, default_value_t = 30.0)]
    pub max_minutes: f64,
    /// At most this many expanded points per step.
    #[arg(long, default_value_t = 256)]
    pub max_patches: usize,
    #[arg(long, default_value_t = 1e-3)]
    pub lr: f64,
    /// λ1 of L_S3 (Eq. 5): weight of G_exp's own error (trains the relative confidences).
    #[arg(long, default_value_t = 5.0)]
    pub lambda1: f64,
    /// λ2 of L_S3 (Eq. 5), px per unit of C: C stays high only where G_exp helps by more.
    /// 0 by default: the paper needs it against excessive confidence while its backbone is
    /// pretrained; here D is a fixed matcher, and any λ2 > 0 tipped the net into C ≡ 0.
    #[arg(long, default_value_t = 0.0)]
    pub lambda2: f64,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Synthetic scenes generated and drawn from.
    #[arg(long, default_value_t = 400)]
    pub scenes: usize,
    /// Synthetic scene size, WxH.
    #[arg(long, default_value = "192x144", value_parser = parse_window)]
    pub size: (usize, usize),
    /// Largest synthetic disparity, px.
    #[arg(long, default_value_t = 24.0)]
    pub max_disp: f32,
    /// Share of nearly textureless layers in the synthetic scenes.
    #[arg(long, default_value_t = 0.1)]
    pub textureless: f32,
    /// Share of the synthetic scenes with a road-like ground plane (recipe 2: --ground 0
    /// --lidar 0 --clip 0).
    #[arg(long, default_value_t = 0.5)]
    pub ground: f32,
    /// Share of the steps with a LiDAR-like signal: every k-th row (k in 2..=7), 5–60 % of each.
    #[arg(long, default_value_t = 0.3)]
    pub lidar: f32,
    /// Clip the global gradient norm to this (0: off, as recipes 1 and 2). The norm is 2–5 on
    /// most steps with spikes of 30–50; unclipped, one tipped recipe 3's first run to C ≡ 0.
    #[arg(long, default_value_t = 5.0)]
    pub clip: f64,
    /// Keep the learning rate constant (no cosine decay to 0 over the run).
    #[arg(long)]
    pub constant_lr: bool,
    /// Recipe 1: draw each step's patches from the whole scene (at most --max-patches), not
    /// from a window where they overlap as densely as at inference (recipe 2, the default).
    #[arg(long)]
    pub no_window: bool,
    /// Held-out synthetic scenes scored during and after training.
    #[arg(long, default_value_t = 8)]
    pub val_scenes: usize,
    /// Score the held-out scenes every this many steps (0: only at the end).
    #[arg(long, default_value_t = 1000)]
    pub val_every: usize,
    /// Weight of the GSM term (recipe 4; 0 = recipe 3): the log-likelihood of the true
    /// disparity under the matcher's cost curve modulated by Eq. 7 with the step's C and G_exp.
    #[arg(long, default_value_t = 0.0)]
    pub gsm_loss: f64,
}

#[derive(Args, Debug, Clone)]
pub struct GuiArgs {
    #[command(flatten)]
    pub scene: SceneArgs,
    /// The expansion settings: any expansion flag given replaces the last session's settings
    /// with these (S³'s model is checked before the window opens).
    #[command(flatten)]
    pub expand: ExpandArgs,
    #[command(flatten)]
    pub eval: EvalArgs,
    #[command(flatten)]
    pub stereo: StereoArgs,
    /// Save a screenshot of the window here once the first result shows, then quit.
    #[arg(long)]
    pub screenshot: Option<PathBuf>,
    /// Frame-time benchmark: once the results show, drive N frames (hover, pan at 4× zoom,
    /// range changes), print median / p95 / max frame times and quit.
    #[arg(long)]
    pub bench_frames: Option<usize>,
    /// Also write the benchmark's Markdown rows to this file.
    #[arg(long, requires = "bench_frames")]
    pub bench_out: Option<PathBuf>,
    /// Where the views are colour-mapped: auto = the GPU on a hardware adapter, the CPU on a
    /// software rasteriser.
    #[arg(long, value_enum, default_value_t = crate::app::Colours::Auto)]
    pub colours: crate::app::Colours,
    /// Show the methods in columns (ad-hoc | SLIC | S³) from the start.
    #[arg(long)]
    pub columns: bool,
    /// Once the results show, export the grid as a titled figure (.png or .svg), then quit.
    #[arg(long)]
    pub figure: Option<PathBuf>,
    /// Start with this expansion (default: the last session's).
    #[arg(long, value_enum)]
    pub expansion: Option<ExpansionId>,
    /// Start with this guidance (default: the last session's).
    #[arg(long, value_enum)]
    pub guidance: Option<GuidanceId>,
}

/// Where the scene and the sparse signal come from. With no PATH and no --left: the built-in sample.
#[derive(Args, Debug, Clone)]
pub struct SceneArgs {
    /// Scene folder (Middlebury, KITTI stereo, KITTI flat files, or the sample's layout) or a left image.
    pub path: Option<PathBuf>,
    /// Left image (PNG/JPEG).
    #[arg(long)]
    pub left: Option<PathBuf>,
    /// Right image (PNG/JPEG).
    #[arg(long)]
    pub right: Option<PathBuf>,
    /// Ground truth map (.pfm, .npy, .npz, .png).
    #[arg(long)]
    pub gt: Option<PathBuf>,
    /// PNG maps: value = raw / scale (default 256 for 16-bit, 1 for 8-bit).
    #[arg(long)]
    pub gt_scale: Option<f32>,
    /// What the GT (and a --sparse file) holds.
    #[arg(long, value_enum, default_value_t = Representation::Disparity)]
    pub gt_kind: Representation,
    /// Sparse signal map (same formats as --gt; invalid/0 = no point).
    #[arg(long)]
    pub sparse: Option<PathBuf>,
    /// PNG sparse map: value = raw / scale.
    #[arg(long)]
    pub sparse_scale: Option<f32>,
    /// Raw KITTI Velodyne scan (.bin), projected with a KITTI object calib.
    #[arg(long)]
    pub lidar: Option<PathBuf>,
    /// Calibration: Middlebury calib.txt or KITTI object calib.
    #[arg(long)]
    pub calib: Option<PathBuf>,
    /// Focal length, px (with --baseline, or overriding the calib's).
    #[arg(long)]
    pub focal: Option<f64>,
    /// Stereo baseline, m.
    #[arg(long)]
    pub baseline: Option<f64>,
    /// Draw the signal: uniform:FRACTION | lines:N | radar:N.
    #[arg(long)]
    pub sample: Option<SampleSpec>,
    /// Seed of the drawn signal.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Resize the whole scene by this factor.
    #[arg(long)]
    pub scale: Option<f64>,
    /// Largest disparity (default: the calib's ndisp, else the GT's maximum).
    #[arg(long)]
    pub max_disp: Option<u32>,
    /// Base estimate D for output guidance (same formats as --gt).
    #[arg(long)]
    pub base: Option<PathBuf>,
    /// KITTI stereo folder: the frame's file name in image_2/ (default: the first).
    #[arg(long)]
    pub frame: Option<String>,
}

/// Evaluation parameters.
#[derive(Args, Debug, Clone)]
pub struct EvalArgs {
    /// Half-width (px) of the `edges` band around GT discontinuities.
    #[arg(long, default_value_t = 2)]
    pub edge_width: usize,
    /// GT jump that makes a discontinuity (disparity: px, default 1; depth: relative, default 0.05).
    #[arg(long)]
    pub edge_threshold: Option<f32>,
    /// τ: expanded pixels with C > τ are "confident".
    #[arg(long, default_value_t = 0.5)]
    pub conf_threshold: f32,
}

impl EvalArgs {
    fn params(&self) -> EvalParams {
        EvalParams {
            regions: RegionParams {
                edge_width: self.edge_width,
                edge_threshold: self.edge_threshold,
            },
            conf_threshold: self.conf_threshold,
        }
    }
}

/// The stereo matcher (the default base estimate D and the volume GSM guides).
#[derive(Args, Debug, Clone)]
pub struct StereoArgs {
    /// Census window, WxH (odd × odd, at most 65 pixels).
    #[arg(long, default_value = "9x7", value_parser = parse_window)]
    pub census: (usize, usize),
    /// Matching cost.
    #[arg(long, value_enum, default_value_t = StereoParams::default().cost)]
    pub cost: CostKind,
    /// SGM aggregation paths: 4 or 8.
    #[arg(long, default_value_t = StereoParams::default().paths)]
    pub paths: u8,
    /// SGM penalty for ±1 px disparity changes (cost units, 0–255 scale).
    #[arg(long, default_value_t = StereoParams::default().p1)]
    pub p1: u16,
    /// SGM penalty for larger jumps (divided by 1 + |ΔI|/16 across intensity edges).
    #[arg(long, default_value_t = StereoParams::default().p2)]
    pub p2: u16,
    /// No parabolic sub-pixel refinement.
    #[arg(long)]
    pub no_subpixel: bool,
    /// No left–right consistency check.
    #[arg(long)]
    pub no_lr_check: bool,
    /// Largest |d_L − d_R| (px) that passes the consistency check.
    #[arg(long, default_value_t = StereoParams::default().lr_tolerance)]
    pub lr_tolerance: f32,
    /// Uniqueness ratio, % (0 = off).
    #[arg(long, default_value_t = StereoParams::default().uniqueness)]
    pub uniqueness: u8,
    /// Speckle filter: largest region removed, pixels (0 = off).
    #[arg(long, default_value_t = StereoParams::default().speckle_size)]
    pub speckle_size: usize,
    /// Speckle filter: largest disparity step inside a region, px.
    #[arg(long, default_value_t = StereoParams::default().speckle_range)]
    pub speckle_range: f32,
    /// Leave rejected pixels empty instead of filling them (KITTI background interpolation).
    #[arg(long)]
    pub no_fill: bool,
    /// Do not run the matcher (no default base D, no GSM guidance).
    #[arg(long)]
    pub no_stereo: bool,
    /// Every guidance's own flags (GSM's --gsm-*, GDC's --gdc-*), from the registry.
    #[command(flatten)]
    pub guide: GuideArgs,
}

fn parse_window(s: &str) -> Result<(usize, usize), String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("'{s}': expected WxH, e.g. 9x7"))?;
    let w = w.parse().map_err(|_| format!("'{w}' is not a width"))?;
    let h = h.parse().map_err(|_| format!("'{h}' is not a height"))?;
    Ok((w, h))
}

/// The one configuration of a command's flags.
fn pipeline_config(expand: &ExpandArgs, eval: &EvalArgs, st: &StereoArgs) -> PipelineConfig {
    PipelineConfig {
        expand: expand.config.clone(),
        guide: st.guide.config.clone(),
        eval: eval.params(),
        stereo: st.params(),
    }
}

impl StereoArgs {
    fn params(&self) -> Option<StereoParams> {
        (!self.no_stereo).then_some(StereoParams {
            census_w: self.census.0,
            census_h: self.census.1,
            cost: self.cost,
            paths: self.paths,
            p1: self.p1,
            p2: self.p2,
            subpixel: !self.no_subpixel,
            lr_check: !self.no_lr_check,
            lr_tolerance: self.lr_tolerance,
            uniqueness: self.uniqueness,
            speckle_size: self.speckle_size,
            speckle_range: self.speckle_range,
            fill: !self.no_fill,
        })
    }
}

/// Rerun recordings (3D views of every map and point cloud).
#[derive(Args, Debug, Default)]
pub struct RecordArgs {
    /// Save a rerun recording of the scene and the results (`rerun FILE` opens it).
    #[arg(long, value_name = "FILE")]
    pub rrd: Option<PathBuf>,
    /// Send the recording to a rerun viewer (spawned from PATH if none is running).
    #[arg(long)]
    pub rerun: bool,
    /// Colour the point clouds by their error against the GT (KITTI colours) instead of the
    /// image.
    #[arg(long)]
    pub rrd_error_colors: bool,
}

impl RecordArgs {
    fn wanted(&self) -> bool {
        self.rrd.is_some() || self.rerun
    }

    /// Fails before any compute when a recording cannot be made.
    fn check(&self, ev: &Evaluator) -> Result<()> {
        if !self.wanted() {
            return Ok(());
        }
        if !cfg!(feature = "rerun") {
            anyhow::bail!("--rrd / --rerun: this superdense was built without the `rerun` feature");
        }
        if !ev.has_3d() {
            return Err(crate::Error::input(
                "--rrd / --rerun",
                format!(
                    "scene {} has no calibration to back-project with (give a calib file, or --focal and --baseline)",
                    ev.scene.name
                ),
            )
            .into());
        }
        Ok(())
    }

    #[cfg(feature = "rerun")]
    fn record(&self, ev: &Evaluator, runs: &[&RunOutput], notes: String) -> Result<()> {
        if !self.wanted() {
            return Ok(());
        }
        let log = ev.scene_log(runs, notes, self.rrd_error_colors)?;
        if let Some(p) = &self.rrd {
            log.save(p)?;
            eprintln!("wrote the rerun recording {}", p.display());
        }
        if self.rerun {
            log.spawn()?;
        }
        Ok(())
    }

    #[cfg(not(feature = "rerun"))]
    fn record(&self, _: &Evaluator, _: &[&RunOutput], _: String) -> Result<()> {
        Ok(())
    }
}

#[derive(Args, Debug)]
pub struct RunArgs {
    #[command(flatten)]
    pub scene: SceneArgs,
    #[arg(long, value_enum, default_value_t = crate::expand::adhoc::ID)]
    pub expansion: ExpansionId,
    #[arg(long, value_enum, default_value_t = crate::guide::none::ID)]
    pub guidance: GuidanceId,
    /// Output folder (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub expand: ExpandArgs,
    #[command(flatten)]
    pub eval: EvalArgs,
    #[command(flatten)]
    pub stereo: StereoArgs,
    #[command(flatten)]
    pub record: RecordArgs,
}

#[derive(Args, Debug)]
pub struct CompareArgs {
    #[command(flatten)]
    pub scene: SceneArgs,
    /// Output folder (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub expand: ExpandArgs,
    #[command(flatten)]
    pub eval: EvalArgs,
    #[command(flatten)]
    pub stereo: StereoArgs,
    #[command(flatten)]
    pub record: RecordArgs,
}

#[derive(Args, Debug)]
pub struct SliceArgs {
    #[command(flatten)]
    pub scene: SceneArgs,
    /// Image row of the x–d slices.
    #[arg(long)]
    pub row: usize,
    /// Pixel of the cost curves (default: the middle of the row).
    #[arg(long)]
    pub x: Option<usize>,
    /// The expansion that drives the S³-guided volume.
    #[arg(long, value_enum, default_value_t = crate::expand::adhoc::ID)]
    pub expansion: ExpansionId,
    /// Output folder (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub expand: ExpandArgs,
    #[command(flatten)]
    pub stereo: StereoArgs,
}

#[derive(Args, Debug)]
pub struct BenchArgs {
    #[command(flatten)]
    pub scene: SceneArgs,
    /// Timed runs per method (after one warm-up).
    #[arg(long, default_value_t = 10)]
    pub repeat: usize,
    /// What to time.
    #[arg(long, value_enum, default_value_t = BenchWhat::All)]
    pub what: BenchWhat,
    #[command(flatten)]
    pub expand: ExpandArgs,
    #[command(flatten)]
    pub stereo: StereoArgs,
    /// More S³ models to time per patch (the built-in one is always timed).
    #[arg(long, value_delimiter = ',')]
    pub s3_models: Vec<PathBuf>,
    /// Batch sizes of the per-patch S³ timing (16: the default `--s3-batch`; 512: the paper's).
    #[arg(long, value_delimiter = ',', default_values_t = [16, 512])]
    pub s3_bench_batch: Vec<usize>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum BenchWhat {
    All,
    Expand,
    Stereo,
    /// GDC on the matcher's D with the raw signal as anchors (needs a calibration).
    Gdc,
    /// S³ network inference per patch (at each --s3-bench-batch) for the built-in model and --s3-models.
    S3,
}

impl SceneArgs {
    fn spec(&self) -> SceneSpec {
        SceneSpec {
            path: self.path.clone(),
            left: self.left.clone(),
            right: self.right.clone(),
            gt: self.gt.clone(),
            gt_scale: self.gt_scale,
            gt_kind: self.gt_kind,
            sparse: self.sparse.clone(),
            sparse_scale: self.sparse_scale,
            lidar: self.lidar.clone(),
            calib: self.calib.clone(),
            focal: self.focal,
            baseline: self.baseline,
            scale: self.scale,
            max_disp: self.max_disp,
            base: self.base.clone(),
            frame: self.frame.clone(),
        }
    }

    /// Loads the scene and builds its signal; nothing is written before this succeeds.
    fn load(&self) -> Result<(Arc<Scene>, Arc<SparseSignal>)> {
        let scene = load_scene(&self.spec())?;
        let signal = build_signal(&scene, self.sample, self.seed)?;
        Ok((Arc::new(scene), Arc::new(signal)))
    }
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
/// (a file or a setting), 3 an internal failure (not the input's fault).
pub fn exit_code(e: &anyhow::Error) -> u8 {
    match e.downcast_ref::<crate::Error>() {
        Some(e) if e.is_internal() => 3,
        Some(e) if e.is_bad_input() => 2,
        _ => 1,
    }
}

/// The message of an error, a setting named by its flag.
pub fn message(e: &anyhow::Error) -> String {
    match e.downcast_ref::<crate::Error>() {
        Some(core) if e.chain().count() == 1 => core.describe(flag_of),
        _ => format!("{e:#}"),
    }
}

/// The `superdense` binary.
pub fn main() -> std::process::ExitCode {
    let args = Cli::parse();
    match dispatch(args) {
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
        Some(Command::Bench(a)) => bench(a),
        Some(Command::Gui(a)) => gui(a),
        Some(Command::Train(a)) => train(a),
        Some(Command::Sweep(a)) => sweep(a),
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

/// What `superdense gui` starts with: the whole configuration of its flags (nothing is
/// checked or loaded here).
#[cfg(feature = "gui")]
pub fn gui_launch_options(a: &GuiArgs) -> crate::app::LaunchOptions {
    let config = pipeline_config(&a.expand, &a.eval, &a.stereo);
    let load = crate::app::worker::LoadSpec {
        scene: a.scene.spec(),
        sample: a.scene.sample,
        seed: a.scene.seed,
        config,
    };
    crate::app::LaunchOptions {
        load,
        screenshot: a.screenshot.clone(),
        bench: a.bench_frames.map(|n| (n, a.bench_out.clone())),
        colours: a.colours,
        columns: a.columns,
        figure: a.figure.clone(),
        expansion: a.expansion,
        guidance: a.guidance,
        expand: a.expand.explicit.then(|| a.expand.config.clone()),
    }
}

#[cfg(feature = "gui")]
fn gui(a: GuiArgs) -> Result<()> {
    let opts = gui_launch_options(&a);
    opts.load.config.validate()?;
    if opts.expand.is_some() {
        let p: S3Params = a.expand.config.get(crate::expand::s3::ID)?;
        if let Some(m) = &p.model {
            // A bad file is refused here, naming it, rather than in the window.
            crate::expand::s3::S3Model::load(Some(m))?;
        }
    }
    crate::app::launch(opts).map_err(|e| anyhow::anyhow!("cannot open the window: {e}"))
}

#[cfg(not(feature = "gui"))]
fn gui(_: GuiArgs) -> Result<()> {
    anyhow::bail!(
        "this superdense was built without the `gui` feature; use run / compare / slice / bench"
    )
}

#[cfg(feature = "train")]
fn train(a: TrainArgs) -> Result<()> {
    use crate::learn::arch::Arch;
    use crate::learn::train::{train, TrainConfig};
    // Fail before the training minutes, not after them.
    let parent = a.out.parent().filter(|p| !p.as_os_str().is_empty());
    if parent.is_some_and(|p| !p.is_dir()) {
        return Err(crate::Error::input(
            "--out",
            format!("{}: the folder does not exist", a.out.display()),
        )
        .into());
    }
    let command = std::iter::once("superdense".to_string())
        .chain(std::env::args().skip(1))
        .collect::<Vec<_>>()
        .join(" ");
    let cfg = TrainConfig {
        arch: Arch {
            base: a.base,
            in_channels: 0,
        },
        patch: a.patch,
        steps: a.steps,
        max_minutes: a.max_minutes,
        max_patches: a.max_patches,
        lr: a.lr,
        lambda1: a.lambda1,
        lambda2: a.lambda2,
        seed: a.seed,
        scenes: a.scenes,
        width: a.size.0,
        height: a.size.1,
        max_disp: a.max_disp,
        textureless: a.textureless,
        ground: a.ground,
        lidar: a.lidar,
        clip: a.clip,
        cosine: !a.constant_lr,
        out: a.out.clone(),
        command,
        window: !a.no_window,
        val_scenes: a.val_scenes,
        val_every: a.val_every,
        gsm_loss: a.gsm_loss,
    };
    // Refuse bad flags before announcing a run (train() checks again).
    cfg.validate()?;
    eprintln!(
        "training {} (P = {}) for {} steps or {} min on {} synthetic scenes …",
        Arch {
            base: a.base,
            in_channels: 6
        }
        .name(),
        a.patch,
        a.steps,
        a.max_minutes,
        a.scenes
    );
    let bytes = train(&cfg, |l| {
        if let Some(m) = l.loss {
            eprintln!(
                "step {:>5}  {:>6.0} s  L_sup {:.3} px  (matcher alone {:.3} px)  mean C {:.3}  \
                 max |grad| {:.3}",
                l.step, l.seconds, m.sup, m.matcher, m.confidence, m.max_grad_norm
            );
            if let Some([nll, err, base]) = m.gsm {
                eprintln!(
                    "             GSM term {nll:.3} nats  stand-in soft-argmin {err:.3} px \
                     (unguided {base:.3} px)"
                );
            }
        }
        for r in &l.val {
            eprintln!("  held-out after step {}: {r}", l.step);
        }
    })?;
    println!("wrote {} ({} bytes)", a.out.display(), bytes.len());
    Ok(())
}

#[cfg(not(feature = "train"))]
fn train(_: TrainArgs) -> Result<()> {
    anyhow::bail!("this build has no training; rebuild with `--features train`")
}

fn sweep(a: SweepArgs) -> Result<()> {
    use crate::export::plot::{panels_png, Panel, Series};
    if a.scene.sample.is_some() || a.scene.sparse.is_some() || a.scene.lidar.is_some() {
        anyhow::bail!("sweep draws its own uniform signals: drop --sample/--sparse/--lidar");
    }
    let spec = crate::sweep::SweepSpec {
        densities: a.densities.clone(),
        seed: a.scene.seed,
        expansions: if a.expansions.is_empty() {
            crate::expand::all().to_vec()
        } else {
            a.expansions.clone()
        },
        guidance: a.guidance.clone(),
        config: pipeline_config(&a.expand, &a.eval, &a.stereo),
    };
    spec.validate()?;
    let scene = Arc::new(load_scene(&a.scene.spec())?);
    let stage = Staging::new(&a.out)?;
    let mut table = Table {
        header: [
            "density",
            "points",
            "expansion",
            "guidance",
            "avg",
            "bad3",
            "avg_edges",
            "bad3_edges",
            "avg_noguide",
            "expanded_density",
            "expand_ms",
        ]
        .map(String::from)
        .to_vec(),
        rows: Vec::new(),
    };
    // (guidance, expansion) → (density, Avg, bad-3); the matcher alone as a reference line.
    type Line = ((String, String), Vec<(f64, f64, f64)>);
    let mut lines: Vec<Line> = Vec::new();
    let bar = ProgressBar::new(spec.runs() as u64);
    bar.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    crate::sweep::run(&scene, &spec, &Default::default(), &mut |r| {
        let m = r.metrics.as_ref();
        let key = match r.expansion {
            None => ("matcher D".to_string(), "no hints".to_string()),
            Some(k) => {
                table.rows.push(vec![
                    format!("{:.5}", r.density),
                    r.points.to_string(),
                    k.as_str().into(),
                    r.guidance.as_str().into(),
                    f(m.and_then(|m| m.all.avg), 4),
                    f(m.and_then(|m| m.all.bad3), 3),
                    f(m.and_then(|m| m.edges.avg), 4),
                    f(m.and_then(|m| m.edges.bad3), 3),
                    f(m.and_then(|m| m.noguide.avg), 4),
                    format!("{:.4}", r.expanded_density),
                    format!("{:.1}", r.expand_ms),
                ]);
                bar.set_message(format!(
                    "{:.1} % {} {}",
                    100.0 * r.density,
                    k.as_str(),
                    r.guidance.as_str()
                ));
                bar.inc(1);
                (r.guidance.as_str().to_string(), k.as_str().to_string())
            }
        };
        if let Some((avg, b3)) = m.and_then(|m| m.all.avg.zip(m.all.bad3)) {
            match lines.iter_mut().find(|(k, _)| *k == key) {
                Some((_, v)) => v.push((r.density, avg, b3)),
                None => lines.push((key, vec![(r.density, avg, b3)])),
            }
        }
    })?;
    bar.finish_and_clear();
    let series = |pick: fn(&(f64, f64, f64)) -> f64| -> Vec<Series> {
        lines
            .iter()
            .map(|((g, k), v)| Series {
                name: if g == "matcher D" {
                    "matcher D, no hints".into()
                } else if a.guidance.len() > 1 {
                    format!("{k} ({g})")
                } else {
                    k.clone()
                },
                points: v.iter().map(|p| (p.0, pick(p))).collect(),
            })
            .collect()
    };
    let guide: Vec<&str> = a.guidance.iter().map(|g| g.as_str()).collect();
    let unit = if scene.representation == Representation::Disparity {
        "px"
    } else {
        "m"
    };
    let panels = [
        Panel {
            title: format!(
                "{}: Avg error vs density ({})",
                scene.name,
                guide.join(", ")
            ),
            x_label: "sparse density (fraction of valid GT pixels, log)".into(),
            y_label: format!("Avg error, {unit}"),
            series: series(|p| p.1),
            log_x: true,
        },
        Panel {
            title: format!("bad-3 vs density ({})", guide.join(", ")),
            x_label: "sparse density (fraction of valid GT pixels, log)".into(),
            y_label: "bad-3, %".into(),
            series: series(|p| p.2),
            log_x: true,
        },
    ];
    panels_png(&stage.path("sweep.png"), &panels, 760, 520)?;
    write_atomic(&stage.path("sweep.csv"), table.csv().as_bytes())?;
    write_atomic(&stage.path("sweep.md"), table.markdown().as_bytes())?;
    stage.commit()?;
    println!("{}", table.markdown());
    eprintln!(
        "wrote sweep.csv, sweep.md, sweep.png into {}",
        a.out.display()
    );
    Ok(())
}

fn describe(scene: &Scene, signal: &SparseSignal) {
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

fn report_json(report: &Report) -> Result<Vec<u8>> {
    serde_json::to_vec_pretty(report).context("cannot encode metrics.json")
}

fn spinner(msg: &str) -> ProgressBar {
    let bar = ProgressBar::new_spinner();
    bar.set_message(msg.to_string());
    bar.enable_steady_tick(std::time::Duration::from_millis(120));
    bar
}

/// The evaluator with the matcher run once (a spinner on a terminal meanwhile).
fn evaluator(
    scene: &Arc<Scene>,
    signal: &Arc<SparseSignal>,
    config: &PipelineConfig,
) -> Result<Evaluator> {
    config.validate()?;
    let bar = spinner("stereo matching");
    let ev = Evaluator::new(scene.clone(), signal.clone(), config);
    bar.finish_and_clear();
    Ok(ev?)
}

fn run(a: RunArgs) -> Result<()> {
    let config = pipeline_config(&a.expand, &a.eval, &a.stereo);
    config.validate()?;
    let (scene, signal) = a.scene.load()?;
    let params = config.expand.clone();
    describe(&scene, &signal);
    let ev = evaluator(&scene, &signal, &config)?;
    a.record.check(&ev)?;
    let out = ev.run(a.expansion, a.guidance, &params)?;
    let report = ev.report(&params, vec![out.record.clone()]);
    let stage = Staging::new(&a.out)?;
    let files = ev.write_run(stage.folder(), &out)?;
    write_atomic(&stage.path("metrics.json"), &report_json(&report)?)?;
    stage.commit()?;
    let table = comparison_table(&report).markdown();
    println!("{table}");
    a.record.record(&ev, &[&out], table)?;
    eprintln!(
        "wrote metrics.json, {} into {}",
        files.join(", "),
        a.out.display()
    );
    Ok(())
}

fn compare(a: CompareArgs) -> Result<()> {
    let config = pipeline_config(&a.expand, &a.eval, &a.stereo);
    config.validate()?;
    let (scene, signal) = a.scene.load()?;
    let params = config.expand.clone();
    describe(&scene, &signal);
    let ev = evaluator(&scene, &signal, &config)?;
    a.record.check(&ev)?;
    let guidances = ev.available_guidance();
    let methods = crate::expand::all();
    let bar = ProgressBar::new((methods.len() * guidances.len()) as u64);
    bar.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let mut runs = Vec::new();
    let mut outputs = Vec::new();
    for &kind in methods {
        bar.set_message(format!("expanding: {}", kind.as_str()));
        let t0 = Instant::now();
        let expansion = ev.expand(kind, &params)?;
        let t_exp = t0.elapsed().as_secs_f64() * 1000.0;
        for &g in &guidances {
            bar.set_message(format!("{} × {}", kind.as_str(), g.as_str()));
            let out = ev.guide(kind, g, expansion.clone(), t_exp)?;
            runs.push(out.record.clone());
            if a.record.wanted() {
                outputs.push(out);
            }
            bar.inc(1);
        }
    }
    bar.finish_and_clear();
    // Table 6 layout: grouped by guidance, expansions in order within each group.
    runs.sort_by_key(|r| {
        (
            guidances.iter().position(|g| *g == r.guidance),
            methods.iter().position(|e| *e == r.expansion),
        )
    });
    let report = ev.report(&params, runs);
    let table = comparison_table(&report);
    let stage = Staging::new(&a.out)?;
    write_atomic(&stage.path("metrics.json"), &report_json(&report)?)?;
    write_atomic(&stage.path("table.md"), table.markdown().as_bytes())?;
    write_atomic(&stage.path("table.csv"), table.csv().as_bytes())?;
    write_atomic(&stage.path("table.tex"), table.latex().as_bytes())?;
    stage.commit()?;
    println!("{}", table.markdown());
    eprintln!(
        "wrote metrics.json, table.md, table.csv, table.tex into {}",
        a.out.display()
    );
    let refs: Vec<&RunOutput> = outputs.iter().collect();
    a.record.record(&ev, &refs, table.markdown())?;
    Ok(())
}

/// The paper's Table 6 layout of a report (one builder for the CLI and the app).
pub fn comparison_table(report: &Report) -> Table {
    crate::report::ReportTable::comparison(report.base.as_ref(), &report.runs, report.scene.unit)
        .table()
}

fn slice(a: SliceArgs) -> Result<()> {
    let config = PipelineConfig {
        expand: a.expand.config.clone(),
        eval: EvalParams::default(),
        stereo: Some(a.stereo.params().unwrap_or_default()),
        guide: a.stereo.guide.config.clone(),
    };
    config.validate()?;
    let (scene, signal) = a.scene.load()?;
    let params = config.expand.clone();
    describe(&scene, &signal);
    let ev = Evaluator::new(scene.clone(), signal.clone(), &config)?;
    let x = a.x.unwrap_or(scene.width() / 2);
    let bar = spinner("aggregating raw, GSM and S³ volumes");
    let s = ev.slices(a.expansion, &params, a.row, x);
    bar.finish_and_clear();
    let s = s?;
    let stage = Staging::new(&a.out)?;
    let mut files = Vec::new();
    let none = vec![f32::NAN; s.gt_row.len()];
    for v in &s.volumes {
        // Green marks what guided this volume: nothing, the raw signal (GSM), G_exp (S³).
        let hints = match v.name {
            "gsm" => &s.sparse_row,
            "s3" => &s.hint_row,
            _ => &none,
        };
        for (kind, row) in [("cost", &v.cost_row), ("aggregated", &v.agg_row)] {
            let name = format!("slice_{}_{}.png", v.name, kind);
            let img = figure::render_slice(row, s.ndisp, &s.gt_row, hints, x);
            export::write_png(&stage.path(&name), &img)?;
            files.push(name);
        }
    }
    write_atomic(&stage.path("curves.csv"), curves_csv(&s).as_bytes())?;
    stage.commit()?;
    eprintln!(
        "row {}, x {}: GT {}, {} hint {} (C {:.2}); wrote {} and curves.csv into {}",
        s.row,
        s.x,
        s.gt_row[x],
        s.expansion,
        s.hint_row[x],
        s.conf_row[x],
        files.join(", "),
        a.out.display()
    );
    Ok(())
}

/// Cost curves at the chosen pixel, one row per disparity.
fn curves_csv(s: &Slices) -> String {
    let mut t = Table {
        header: vec!["d".into()],
        rows: (0..s.ndisp).map(|d| vec![d.to_string()]).collect(),
    };
    for v in &s.volumes {
        t.header.push(v.name.to_string());
        t.header.push(format!("{}_aggregated", v.name));
        for (d, r) in t.rows.iter_mut().enumerate() {
            r.push(v.curve[d].to_string());
            r.push(v.agg_curve[d].to_string());
        }
    }
    format!(
        "# row {}, x {}, gt_disparity {}, {}_hint {}, confidence {}\n{}",
        s.row,
        s.x,
        s.gt_row[s.x],
        s.expansion,
        s.hint_row[s.x],
        s.conf_row[s.x],
        t.csv()
    )
}

/// Peak resident memory of this process (Linux `VmHWM`), MiB.
fn peak_rss_mib() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let kb: f64 = s
        .lines()
        .find(|l| l.starts_with("VmHWM:"))?
        .split_whitespace()
        .nth(1)?
        .parse()
        .ok()?;
    Some(kb / 1024.0)
}

/// Per-patch S³ inference at each batch size: at least 4 batches (so every core has work) and
/// at least 2 048 patches (so small batches are timed over as much work as large ones), median
/// of `repeat` runs.
fn bench_s3(a: &BenchArgs, scene: &Scene, signal: &SparseSignal, repeat: usize) -> Result<Table> {
    use crate::expand::s3::{Control, S3Model};
    use crate::learn::arch::Arch;
    use crate::model::meta;
    if signal.points.is_empty() {
        anyhow::bail!("bench --what s3 needs sparse points");
    }
    let mut models = vec![S3Model::load(None)?];
    for p in &a.s3_models {
        models.push(S3Model::load(Some(p))?);
    }
    let mut table = Table {
        header: [
            "S³ model",
            "network",
            "parameters",
            "P",
            "batch",
            "threads",
            "ms per patch (median)",
            "min",
            "patches / s",
        ]
        .map(String::from)
        .to_vec(),
        rows: Vec::new(),
    };
    for (m, &batch) in models
        .iter()
        .flat_map(|m| a.s3_bench_batch.iter().map(move |b| (m, b)))
    {
        let n = batch * 2048usize.div_ceil(batch).max(4);
        let centres: Vec<_> = (0..n)
            .map(|i| signal.points[i % signal.points.len()])
            .collect();
        let patch = m.patch(
            a.expand
                .config
                .get::<S3Params>(crate::expand::s3::ID)?
                .patch,
        )?;
        let arch = m.info.prop(meta::ARCH).unwrap_or("?").to_string();
        let params = Arch::parse(&arch, m.info.spec.channels.len())
            .map_or("?".to_string(), |x| x.parameters().to_string());
        let run = || {
            m.predict(
                &scene.left,
                signal,
                &centres,
                patch,
                batch,
                &Control::default(),
            )
        };
        run()?;
        let mut ts: Vec<f64> = (0..repeat)
            .map(|_| {
                let t = Instant::now();
                run().map(|_| t.elapsed().as_secs_f64() * 1000.0 / n as f64)
            })
            .collect::<crate::Result<_>>()?;
        ts.sort_by(f64::total_cmp);
        let med = ts[ts.len() / 2];
        table.rows.push(vec![
            m.name.clone(),
            arch,
            params,
            patch.to_string(),
            batch.to_string(),
            rayon::current_num_threads().to_string(),
            format!("{med:.4}"),
            format!("{:.4}", ts[0]),
            format!("{:.0}", 1000.0 / med),
        ]);
    }
    Ok(table)
}

fn bench(a: BenchArgs) -> Result<()> {
    // Checked before any timing, so a bad value does not cost the whole benchmark first.
    use crate::expand::s3::MAX_BATCH;
    if let Some(bad) = a.s3_bench_batch.iter().find(|&&b| b == 0 || b > MAX_BATCH) {
        return Err(crate::Error::input(
            "--s3-bench-batch",
            format!("{bad}: must be in 1..={MAX_BATCH}"),
        )
        .into());
    }
    let config = PipelineConfig {
        expand: a.expand.config.clone(),
        eval: EvalParams::default(),
        stereo: None,
        guide: a.stereo.guide.config.clone(),
    };
    config.validate()?;
    let (scene, signal) = a.scene.load()?;
    let params = config.expand.clone();
    let ev = Evaluator::new(scene.clone(), signal.clone(), &config)?;
    describe(&scene, &signal);
    let repeat = a.repeat.max(1);
    let threads = rayon::current_num_threads();
    let mut table = Table {
        header: [
            "method",
            "image",
            "points / disparities",
            "threads",
            "median ms",
            "min ms",
            "max ms",
        ]
        .map(String::from)
        .to_vec(),
        rows: Vec::new(),
    };
    let size = format!("{}x{}", scene.width(), scene.height());
    let mut time = |name: &str, what: String, f: &dyn Fn() -> Result<()>| -> Result<()> {
        f()?;
        let mut ts: Vec<f64> = (0..repeat)
            .map(|_| {
                let t = Instant::now();
                f().map(|_| t.elapsed().as_secs_f64() * 1000.0)
            })
            .collect::<Result<_>>()?;
        ts.sort_by(f64::total_cmp);
        table.rows.push(vec![
            name.into(),
            size.clone(),
            what,
            threads.to_string(),
            format!("{:.2}", ts[ts.len() / 2]),
            format!("{:.2}", ts[0]),
            format!("{:.2}", ts[ts.len() - 1]),
        ]);
        Ok(())
    };
    let points = signal.points.len().to_string();
    if matches!(a.what, BenchWhat::All | BenchWhat::Expand) {
        let slic_params = params
            .get::<crate::expand::slic::SlicExpandParams>(crate::expand::slic::ID)?
            .slic();
        let segments = crate::expand::slic::slic(&scene.left, &slic_params).count;
        time(
            &format!("slic segmentation only ({segments} segments)"),
            points.clone(),
            &|| {
                std::hint::black_box(crate::expand::slic::slic(&scene.left, &slic_params));
                Ok(())
            },
        )?;
        for &kind in crate::expand::all() {
            time(
                &format!("expand {}", kind.as_str()),
                points.clone(),
                &|| {
                    crate::expand::s3::clear_cache();
                    std::hint::black_box(ev.expand(kind, &params)?);
                    Ok(())
                },
            )?;
        }
    }
    if matches!(a.what, BenchWhat::All | BenchWhat::Stereo) {
        let sp = a.stereo.params().unwrap_or_default();
        sp.validate()?;
        let right = scene.right.as_ref().ok_or_else(|| {
            crate::Error::input("bench", "the stereo benchmark needs a right image")
        })?;
        let ndisp = scene
            .max_disp
            .ok_or_else(|| crate::Error::input("--max-disp", "needed for the stereo benchmark"))?
            as usize;
        stereo::check_pair(&scene.left, right, ndisp)?;
        let nd = ndisp.to_string();
        time(
            &format!(
                "stereo matching cost ({:?} {}x{})",
                sp.cost, sp.census_w, sp.census_h
            ),
            nd.clone(),
            &|| {
                std::hint::black_box(stereo::cost::matching_cost(&scene.left, right, ndisp, &sp));
                Ok(())
            },
        )?;
        let cv = stereo::cost::matching_cost(&scene.left, right, ndisp, &sp);
        let gray = stereo::gray(&scene.left);
        time(
            &format!("stereo SGM aggregation ({} paths)", sp.paths),
            nd.clone(),
            &|| {
                std::hint::black_box(stereo::sgm::aggregate(&cv, &gray, &sp));
                Ok(())
            },
        )?;
        drop(cv);
        time(
            "stereo full matcher (cost + SGM + WTA + LR + fill)",
            nd,
            &|| {
                std::hint::black_box(stereo::match_pair(&scene.left, right, ndisp, &sp)?);
                Ok(())
            },
        )?;
    }
    let calib = crate::scene::geometry::calib_3d(&scene);
    if a.what == BenchWhat::Gdc || (a.what == BenchWhat::All && calib.is_some()) {
        let calib = calib.ok_or_else(|| {
            crate::Error::input(
                "bench --what gdc",
                "needs a calibration (calib file, or --focal and --baseline)",
            )
        })?;
        let right = scene.right.as_ref().ok_or_else(|| {
            crate::Error::input("bench --what gdc", "needs a right image for the base D")
        })?;
        let ndisp = scene
            .max_disp
            .ok_or_else(|| crate::Error::input("--max-disp", "needed for the base D"))?
            as usize;
        let sp = a.stereo.params().unwrap_or_default();
        let gp: GdcParams = config.guide.get(crate::guide::gdc::ID)?;
        // The matcher gives disparity whatever the scene's representation.
        let base = stereo::match_pair(&scene.left, right, ndisp, &sp)?
            .disparity
            .map_valid(|v| {
                calib
                    .depth_from_disparity(v as f64)
                    .map_or(f32::NAN, |z| z as f32)
            });
        let to_depth = |m: &crate::Map| {
            crate::scene::geometry::depth_of(&scene, m)
                .ok_or_else(|| crate::Error::input("bench --what gdc", "no stereo calibration"))
        };
        let hints = to_depth(&signal.to_map())?;
        let conf = crate::Map::filled(hints.width, hints.height, 0.0);
        let raw = signal.mask();
        let correct = || {
            crate::guide::gdc::correct(
                &base,
                &crate::guide::gdc::Hints {
                    depth: &hints,
                    confidence: &conf,
                },
                &raw,
                calib,
                &gp,
            )
        };
        let (_, st) = correct()?;
        time(
            &format!(
                "gdc (k {}, {} anchors, {} CG iterations)",
                gp.k, st.anchors, st.cg_iterations
            ),
            format!("{} 3D points", st.points),
            &|| {
                std::hint::black_box(correct()?);
                Ok(())
            },
        )?;
    }
    println!("{}", table.markdown());
    if matches!(a.what, BenchWhat::All | BenchWhat::S3) {
        println!("{}", bench_s3(&a, &scene, &signal, repeat)?.markdown());
    }
    if let Some(mib) = peak_rss_mib() {
        println!("peak resident memory of this process: {mib:.0} MiB");
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    fn parse(args: &[&str]) -> Cli {
        let mut all = vec!["superdense"];
        all.extend_from_slice(args);
        Cli::try_parse_from(all).unwrap()
    }

    /// The test-only `probe` method (one file, one registry line) is a CLI choice with its
    /// own flag, without a line of the CLI naming it.
    #[test]
    fn a_registered_method_is_a_cli_choice_with_its_flags() {
        let cmd = Cli::command();
        let run = cmd.find_subcommand("run").unwrap();
        let choices: Vec<String> = run
            .get_arguments()
            .find(|a| a.get_id() == "expansion")
            .unwrap()
            .get_possible_values()
            .iter()
            .map(|v| v.get_name().to_string())
            .collect();
        assert_eq!(choices, ["none", "nearest", "adhoc", "slic", "s3", "probe"]);
        let Some(Command::Run(a)) = parse(&[
            "run",
            "--expansion",
            "probe",
            "--probe-confidence",
            "0.75",
            "--out",
            "x",
        ])
        .command
        else {
            panic!("not run");
        };
        assert_eq!(a.expansion, crate::expand::probe::ID);
        let p: crate::expand::probe::ProbeParams =
            a.expand.config.get(crate::expand::probe::ID).unwrap();
        assert_eq!(p.confidence, 0.75);
        assert!(a.expand.explicit);
        // A bad value is refused naming the flag.
        let e = anyhow::Error::from(crate::Error::param("probe_confidence", "must be in (0, 1]"));
        assert_eq!(message(&e), "--probe-confidence: must be in (0, 1]");
        assert_eq!(exit_code(&e), 2);
        let internal = anyhow::Error::from(crate::Error::internal("rerun", "gone"));
        assert_eq!(exit_code(&internal), 3);
    }

    /// `compare` runs every registered method: the probe has its row in the table.
    #[test]
    fn compare_has_a_row_for_every_registered_method() {
        let d = tempfile::tempdir().unwrap();
        let out = d.path().join("cmp");
        let Some(Command::Compare(a)) = parse(&[
            "compare",
            "--scale",
            "0.2",
            "--no-stereo",
            "--out",
            out.to_str().unwrap(),
        ])
        .command
        else {
            panic!("not compare");
        };
        compare(a).unwrap();
        let table = std::fs::read_to_string(out.join("table.md")).unwrap();
        for id in crate::expand::all() {
            assert!(
                table.lines().any(|l| l.starts_with(&format!("| {id} |"))),
                "no row for {id}:\n{table}"
            );
        }
        let j: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join("metrics.json")).unwrap()).unwrap();
        let probe = j["runs"]
            .as_array()
            .unwrap()
            .iter()
            .find(|r| r["expansion"] == "probe")
            .unwrap();
        assert!(probe["metrics"]["all"]["avg"].as_f64().unwrap() > 0.0);
        assert_eq!(j["expand_params"]["methods"]["probe"]["confidence"], 0.5);
    }

    /// Every flag of `gui` reaches what the app starts with: for each argument, some value
    /// makes the launch options differ from the defaults' (a flag dropped on the way never
    /// does).
    #[cfg(feature = "gui")]
    #[test]
    fn every_gui_flag_is_carried_into_the_app() {
        let gui_of = |args: &[&str]| -> Option<String> {
            let mut all = vec!["superdense", "gui"];
            all.extend_from_slice(args);
            let Ok(Cli {
                command: Some(Command::Gui(a)),
            }) = Cli::try_parse_from(all)
            else {
                return None;
            };
            let o = gui_launch_options(&a);
            Some(format!(
                "{:?}",
                (
                    &o.load,
                    &o.screenshot,
                    &o.bench,
                    o.colours,
                    o.columns,
                    &o.figure,
                    o.expansion,
                    o.guidance,
                    &o.expand,
                )
            ))
        };
        let default = gui_of(&[]).unwrap();
        let cmd = Cli::command();
        let gui = cmd.find_subcommand("gui").unwrap();
        let candidates = [
            "3",
            "0.37",
            "7x5",
            "uniform:0.3",
            "x.png",
            "1-c",
            "0.9",
            "21",
            "97",
        ];
        let mut checked = 0;
        for arg in gui.get_arguments() {
            let id = arg.get_id().as_str();
            if id == "help" || id == "version" {
                continue;
            }
            let flag = match (arg.get_long(), arg.is_positional()) {
                (Some(l), _) => Some(format!("--{l}")),
                (None, true) => None,
                (None, false) => continue,
            };
            let takes_value = arg.get_action().takes_values();
            let mut values: Vec<String> = arg
                .get_possible_values()
                .iter()
                .map(|v| v.get_name().to_string())
                .collect();
            values.extend(candidates.iter().map(|c| c.to_string()));
            let mut tries: Vec<Vec<String>> = Vec::new();
            if !takes_value && !arg.is_positional() {
                tries.push(vec![flag.clone().unwrap()]);
            } else {
                for v in &values {
                    tries.push(match &flag {
                        Some(f) => vec![f.clone(), v.clone()],
                        None => vec![v.clone()],
                    });
                }
            }
            // `--bench-out` needs `--bench-frames`.
            let extra: Vec<String> = if id == "bench_out" {
                vec!["--bench-frames".into(), "3".into()]
            } else {
                vec![]
            };
            let base = gui_of(&extra.iter().map(String::as_str).collect::<Vec<_>>());
            let carried = tries.iter().any(|t| {
                let mut args: Vec<&str> = extra.iter().map(String::as_str).collect();
                args.extend(t.iter().map(String::as_str));
                gui_of(&args).is_some_and(|o| Some(&o) != base.as_ref() && o != default)
            });
            assert!(carried, "gui {id} does not reach the app's launch options");
            checked += 1;
        }
        // The scene, expansion (every method's), evaluation, matcher, GSM and GDC flags.
        assert!(checked > 40, "only {checked} flags checked");
    }

    /// `gui --gdc-k 20`: the app's configuration carries the GDC settings (they were dropped
    /// once).
    #[cfg(feature = "gui")]
    #[test]
    fn gui_carries_the_gdc_settings() {
        let Some(Command::Gui(a)) = parse(&["gui", "--gdc-k", "20", "--guidance", "gdc"]).command
        else {
            panic!("not gui");
        };
        let o = gui_launch_options(&a);
        let gdc: GdcParams = o.load.config.guide.get(crate::guide::gdc::ID).unwrap();
        assert_eq!(gdc.k, 20);
        assert_eq!(o.guidance, Some(crate::guide::gdc::ID));
        assert!(o.expand.is_none(), "no expansion flag was given");
    }
}
