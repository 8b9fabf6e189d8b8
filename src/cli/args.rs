//! The flags that several commands share: where the scene and the signal come from, the
//! evaluation, the matcher and guidance, and what a run records.

use std::path::PathBuf;
use std::sync::Arc;

use anyhow::Result;
use clap::Args;

use crate::expand::ExpandArgs;
use crate::guide::GuideArgs;
use crate::metrics::RegionParams;
use crate::pipeline::{EvalParams, Evaluator, PipelineConfig, RunOutput};
use crate::scene::{load_scene, Representation, Scene, SceneSpec};
use crate::signal::{build_signal, SampleSpec, SparseSignal};
use crate::stereo::{CostKind, StereoParams};

pub(crate) fn parse_pixel(s: &str) -> Result<(usize, usize), String> {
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
    /// Draw the signal: uniform:FRACTION | lines:N | radar:N.
    #[arg(long)]
    pub sample: Option<SampleSpec>,
    /// Seed of the drawn signal.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Base estimate D for output guidance (same formats as --gt).
    #[arg(long)]
    pub base: Option<PathBuf>,
    /// KITTI stereo folder: the frame's file name in image_2/ (default: the first).
    #[arg(long)]
    pub frame: Option<String>,
    #[command(flatten)]
    pub frame_args: FrameArgs,
}

/// How to read a frame beyond its files, the same flags for every scene command and for `eval`
/// (where they apply to every frame, overriding what each frame's layout says).
#[derive(Args, Debug, Clone, Default, PartialEq)]
pub struct FrameArgs {
    /// PNG GT scale: value = raw / scale (overriding the layout's).
    #[arg(long)]
    pub gt_scale: Option<f32>,
    /// Calibration: Middlebury calib.txt, KITTI calib, or a 3×3 K.
    #[arg(long)]
    pub calib: Option<PathBuf>,
    /// Focal length, px (with --baseline, or overriding the calib's).
    #[arg(long)]
    pub focal: Option<f64>,
    /// Stereo baseline, m.
    #[arg(long)]
    pub baseline: Option<f64>,
    /// Resize the scene by this factor.
    #[arg(long)]
    pub scale: Option<f64>,
    /// Largest disparity (default: the calib's ndisp, else the GT's maximum + 1).
    #[arg(long)]
    pub max_disp: Option<u32>,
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
    pub(crate) fn params(&self) -> EvalParams {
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

pub(crate) fn parse_window(s: &str) -> Result<(usize, usize), String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("'{s}': expected WxH, e.g. 9x7"))?;
    let w = w.parse().map_err(|_| format!("'{w}' is not a width"))?;
    let h = h.parse().map_err(|_| format!("'{h}' is not a height"))?;
    Ok((w, h))
}

/// The whole pipeline's flags, the one set that every command running it (run, compare,
/// sweep, gui, eval) flattens: the expansions', the evaluation's, the matcher's and every
/// guidance's.
#[derive(Args, Debug, Clone)]
pub struct PipelineArgs {
    #[command(flatten)]
    pub expand: ExpandArgs,
    #[command(flatten)]
    pub eval: EvalArgs,
    #[command(flatten)]
    pub stereo: StereoArgs,
    /// Every guidance's own flags (GSM's --gsm-*, GDC's --gdc-*), from the registry.
    #[command(flatten)]
    pub guide: GuideArgs,
}

impl PipelineArgs {
    /// The one configuration of these flags.
    pub fn config(&self) -> PipelineConfig {
        PipelineConfig {
            expand: self.expand.config.clone(),
            guide: self.guide.config.clone(),
            eval: self.eval.params(),
            stereo: self.stereo.params(),
        }
    }
}

impl StereoArgs {
    pub(crate) fn params(&self) -> Option<StereoParams> {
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
    pub(crate) fn wanted(&self) -> bool {
        self.rrd.is_some() || self.rerun
    }

    /// Fails before any compute when a recording cannot be made.
    pub(crate) fn check(&self, ev: &Evaluator) -> Result<()> {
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
    pub(crate) fn record(&self, ev: &Evaluator, runs: &[&RunOutput], notes: String) -> Result<()> {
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
    pub(crate) fn record(&self, _: &Evaluator, _: &[&RunOutput], _: String) -> Result<()> {
        Ok(())
    }
}

impl SceneArgs {
    pub(crate) fn spec(&self) -> SceneSpec {
        SceneSpec {
            path: self.path.clone(),
            left: self.left.clone(),
            right: self.right.clone(),
            gt: self.gt.clone(),
            gt_scale: self.frame_args.gt_scale,
            gt_kind: self.gt_kind,
            sparse: self.sparse.clone(),
            sparse_scale: self.sparse_scale,
            lidar: self.lidar.clone(),
            calib: self.frame_args.calib.clone(),
            focal: self.frame_args.focal,
            baseline: self.frame_args.baseline,
            scale: self.frame_args.scale,
            max_disp: self.frame_args.max_disp,
            base: self.base.clone(),
            frame: self.frame.clone(),
        }
    }

    /// Loads the scene and builds its signal; nothing is written before this succeeds.
    pub(crate) fn load(&self) -> Result<(Arc<Scene>, Arc<SparseSignal>)> {
        let scene = load_scene(&self.spec())?;
        let signal = build_signal(&scene, self.sample, self.seed)?;
        Ok((Arc::new(scene), Arc::new(signal)))
    }
}
