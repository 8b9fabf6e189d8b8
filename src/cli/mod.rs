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
use crate::pipeline::{
    EvalParams, Evaluator, PipelineConfig, Report, RunOutput, RunRecord, Slices,
};
use crate::scene::{load_scene, Representation, Scene, SceneSpec};
use crate::signal::{build_signal, SampleSpec, SparseSignal};
use crate::stereo::{self, CostKind, StereoParams};

mod bench;
pub mod eval;
mod explain;
mod slice;
mod sweep;
#[cfg(test)]
mod tests;
mod train;

use bench::bench;
use explain::explain;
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
    /// The network: `unet2`, the patch U-Net (contract 1), or `enchead`, the points model
    /// (contract 2: an encoder once per image and a light per-point head, for sample rate 1),
    /// or `enchead-rel`, the points model whose head also weighs a patch down where another
    /// point is nearer than its centre (channel nearest_distance).
    #[arg(long, default_value = "unet2", value_parser = ["unet2", "enchead", "enchead-rel"])]
    pub arch: String,
    /// Channels at full resolution (4: the built-in default model; 8 and 16: the larger ones);
    /// with `--arch enchead`, the encoder's feature channels k.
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
    /// Real frames to train on beside the synthetic ones: a dataset root (any layout `eval`
    /// reads) whose frames have a ground truth; repeat for more. Never an evaluation scene.
    #[arg(long)]
    pub real: Vec<PathBuf>,
    /// Frames of the --real datasets kept for validation (ids or dataset/id, comma-separated):
    /// scored during and after training, never trained on. The split goes into the model.
    #[arg(long, value_delimiter = ',')]
    pub val_frames: Vec<String>,
    /// Share of the steps drawn from the real frames (and self-supervised scenes).
    #[arg(long, default_value_t = 0.5)]
    pub real_share: f32,
    /// Fit to scenes without ground truth (a LiDAR scan, a sparse map): each step a random part
    /// of a scene's own points is held out as the target of the rest. Starts from the built-in
    /// model unless --init says otherwise; reports the error on 10 % of the points that training
    /// never sees, before and after, beside nearest and ad-hoc.
    #[arg(long, num_args = 1..)]
    pub self_supervised: Vec<PathBuf>,
    /// Share of a self-supervised scene's points held out as targets on each step.
    #[arg(long, default_value_t = 0.2)]
    pub holdout: f32,
    /// The share of each step's points that are expanded, in (0, 1]; default: drawn from
    /// U(0.1, 1) every step. Points models run at 1, so `--step-rate 1` trains them as they run.
    #[arg(long)]
    pub step_rate: Option<f64>,
    /// Weight of the correctness term: binary cross-entropy of each patch pixel's confidence
    /// against whether the patch's value is within τ (1 px; depth 5 %) of the truth there.
    /// Default 0; with --self-supervised 1 from a patch model, 0 from a points model.
    #[arg(long)]
    pub bce: Option<f64>,
    /// Start from this model's weights: a file, or `builtin` (the default with
    /// --self-supervised). Its network size and P replace --base and --patch.
    #[arg(long)]
    pub init: Option<String>,
    /// The network's input channels, comma-separated: r, g, b, gray, sparse_logratio,
    /// sparse_mask, radius, color_distance (the model file lists them; S³ builds what it says).
    /// Default: r,g,b,sparse_logratio,sparse_mask,radius; with `--arch enchead`
    /// r,g,b,nearest_value (the only set it reads), with `enchead-rel`
    /// r,g,b,nearest_value,nearest_distance.
    #[arg(long, value_delimiter = ',')]
    pub channels: Vec<String>,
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
    #[cfg(feature = "gui")]
    #[arg(long, value_enum, default_value_t = crate::app::Colours::Auto)]
    pub colours: crate::app::Colours,
    /// Show the methods in columns (ad-hoc | SLIC | S³) from the start.
    #[arg(long)]
    pub columns: bool,
    /// The methods of the columns, comma-separated (default: the last session's; first run
    /// ad-hoc, SLIC, S³).
    #[arg(long, value_enum, value_delimiter = ',')]
    pub column_methods: Vec<ExpansionId>,
    /// Once the results show, export the grid as a titled figure (.png or .svg), then quit.
    #[arg(long)]
    pub figure: Option<PathBuf>,
    /// Start with this expansion (default: the last session's).
    #[arg(long, value_enum)]
    pub expansion: Option<ExpansionId>,
    /// Start with this guidance (default: the last session's).
    #[arg(long, value_enum)]
    pub guidance: Option<GuidanceId>,
    /// Open this dataset in the browser (a dataset folder, a manifest, or an `eval` --out
    /// folder with its results).
    #[arg(long)]
    pub dataset: Option<PathBuf>,
    /// Open the contribution inspector at this pixel, X,Y, once the scene loads.
    #[arg(long, value_parser = parse_pixel)]
    pub inspect: Option<(usize, usize)>,
    /// Open the confidence-analysis panel.
    #[arg(long)]
    pub confidence: bool,
}

fn parse_pixel(s: &str) -> Result<(usize, usize), String> {
    let (x, y) = s
        .split_once(',')
        .ok_or_else(|| format!("'{s}' is not X,Y (e.g. 412,160)"))?;
    let n = |v: &str| {
        v.trim()
            .parse::<usize>()
            .map_err(|_| format!("'{s}' is not X,Y of pixel indices"))
    };
    Ok((n(x)?, n(y)?))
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
    /// SGM aggregation paths: 4, 5 or 8. 5 is OpenCV StereoSGBM's set (left, right and the three
    /// from above): a pair too large for the whole volume then streams in one pass.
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
    /// Memory the matcher's volumes may take (MiB, or with a unit: 512M, 2G). Above it the
    /// matcher streams its rows (same disparities, slower); a pair that needs more even then is
    /// refused with exit code 2.
    #[arg(id = "mem_budget", long = "mem-budget", value_name = "SIZE", default_value = "2G", value_parser = parse_mib)]
    pub mem_budget: u64,
    /// Every guidance's own flags (GSM's --gsm-*, GDC's --gdc-*), from the registry.
    #[command(flatten)]
    pub guide: GuideArgs,
}

/// A size in MiB: a plain number, or with a K / M / G / T suffix (binary units).
fn parse_mib(s: &str) -> Result<u64, String> {
    let t = s.trim();
    let (num, scale) = match t.char_indices().last() {
        Some((i, c)) if c.is_ascii_alphabetic() => {
            let scale = match c.to_ascii_uppercase() {
                'K' => 1.0 / 1024.0,
                'M' => 1.0,
                'G' => 1024.0,
                'T' => 1024.0 * 1024.0,
                _ => return Err(format!("'{s}': unknown unit '{c}' (use K, M, G or T)")),
            };
            (&t[..i], scale)
        }
        _ => (t, 1.0),
    };
    let v: f64 = num
        .trim()
        .parse()
        .map_err(|_| format!("'{s}': expected a size such as 2048, 512M or 2G"))?;
    let mib = (v * scale).ceil();
    if mib.is_nan() || mib < 1.0 {
        return Err(format!("'{s}': must be at least 1M"));
    }
    if mib >= 1e12 {
        return Err(format!("'{s}': must be less than 1e12 MiB"));
    }
    Ok(mib as u64)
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
            mem_budget_mib: self.mem_budget,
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
pub struct ExplainArgs {
    #[command(flatten)]
    pub scene: SceneArgs,
    /// The pixel's column.
    #[arg(long)]
    pub x: usize,
    /// The pixel's row.
    #[arg(long)]
    pub y: usize,
    /// Expansions, comma-separated (default: all).
    #[arg(long, value_enum, value_delimiter = ',')]
    pub expansions: Vec<ExpansionId>,
    /// Output folder (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Half-size (px) of the neighbourhood the PNG shows (any size: cut at the image's
    /// borders).
    #[arg(long, default_value_t = 12)]
    pub window: usize,
    /// Screen pixels per image pixel in the PNG: clamped to 1..=64, and lowered (down to 1)
    /// to keep the PNG within 4096 px a side.
    #[arg(long, default_value_t = 16)]
    pub zoom: u32,
    #[command(flatten)]
    pub expand: ExpandArgs,
    #[command(flatten)]
    pub eval: EvalArgs,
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
    /// The expansions to time (default: every registered one).
    #[arg(long, value_enum, value_delimiter = ',')]
    pub expansions: Vec<ExpansionId>,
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
    /// Sample rates of the end-to-end S³ expansion timing (every model at each).
    #[arg(long, value_delimiter = ',', default_values_t = [0.25, 1.0])]
    pub s3_rates: Vec<f32>,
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
        column_methods: (!a.column_methods.is_empty()).then(|| a.column_methods.clone()),
        figure: a.figure.clone(),
        expansion: a.expansion,
        guidance: a.guidance,
        expand: a.expand.explicit.then(|| a.expand.config.clone()),
        dataset: a.dataset.clone(),
        inspect: a.inspect,
        confidence: a.confidence,
    }
}

#[cfg(feature = "gui")]
fn gui(a: GuiArgs) -> Result<()> {
    let opts = gui_launch_options(&a);
    opts.load.config.validate()?;
    if opts.expand.is_some() {
        // A bad file a method's flags name is refused here, naming it, rather than in the window.
        for m in crate::expand::registry() {
            m.preflight(&a.expand.config.raw(m.info().id))?;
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
    runs.sort_by_key(RunRecord::table_order);
    let report = ev.report(&params, runs);
    let table = comparison_table(&report);
    let stage = Staging::new(&a.out)?;
    write_atomic(&stage.path("metrics.json"), &report_json(&report)?)?;
    write_atomic(&stage.path("table.md"), table.markdown().as_bytes())?;
    write_atomic(&stage.path("table.csv"), table.csv().as_bytes())?;
    write_atomic(&stage.path("table.tex"), table.latex().as_bytes())?;
    // The confidence analysis belongs to the expansion: one curve set per method.
    let mut curves: Vec<crate::export::confidence::Curves> = Vec::new();
    for r in &report.runs {
        if let Some(an) = &r.confidence_analysis {
            if !curves.iter().any(|c| c.name == r.expansion.info().label) {
                curves.push(crate::export::confidence::Curves {
                    name: r.expansion.info().label.to_string(),
                    colour: r.expansion.info().colour,
                    analysis: an,
                });
            }
        }
    }
    let mut written = "metrics.json, table.md, table.csv, table.tex".to_string();
    if !curves.is_empty() {
        crate::export::confidence::write_figure(&stage.path("confidence.png"), &curves)?;
        let csv = crate::export::confidence::table(&curves).csv();
        write_atomic(&stage.path("confidence.csv"), csv.as_bytes())?;
        written.push_str(", confidence.png, confidence.csv");
    }
    stage.commit()?;
    println!("{}", table.markdown());
    eprintln!("wrote {written} into {}", a.out.display());
    let refs: Vec<&RunOutput> = outputs.iter().collect();
    a.record.record(&ev, &refs, table.markdown())?;
    Ok(())
}

/// The paper's Table 6 layout of a report (one builder for the CLI and the app).
pub fn comparison_table(report: &Report) -> Table {
    crate::report::ReportTable::comparison(report.base.as_ref(), &report.runs, report.scene.repr)
        .table()
}
