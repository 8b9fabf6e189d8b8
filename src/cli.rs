//! Argument parsing and the subcommands. Errors are handled once, in `main`.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};

use superdense::expand::{ExpandParams, ExpansionKind};
use superdense::export::{table::Table, write_atomic};
use superdense::guide::GuidanceKind;
use superdense::metrics::{MetricSet, RegionParams};
use superdense::pipeline::{EvalParams, Evaluator, Report, RunRecord};
use superdense::scene::{load_scene, Representation, Scene, SceneSpec};
use superdense::signal::{build_signal, SampleSpec, SparseSignal};

#[derive(Parser, Debug)]
#[command(
    name = "superdense",
    version,
    about = "Sparse depth signal expansion (S³, CVPR 2021): expand, guide, evaluate, export"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// One expansion under one guidance: metrics.json, pictures and maps in --out.
    Run(RunArgs),
    /// Every expansion × every available guidance: metrics.json and table.md/.csv/.tex in --out.
    Compare(CompareArgs),
    /// Times each expansion on a scene (median of --repeat runs).
    Bench(BenchArgs),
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

/// Expansion parameters (defaults documented in the README).
#[derive(Args, Debug, Clone)]
pub struct ExpandArgs {
    /// L: patches are (2L+1)×(2L+1).
    #[arg(long, default_value_t = ExpandParams::default().radius)]
    pub radius: usize,
    /// Inverse-distance confidence C = 1 / (1 + d / falloff), px.
    #[arg(long, default_value_t = ExpandParams::default().falloff_px)]
    pub falloff: f32,
    /// Ad-hoc: largest colour difference to the centre (max over R, G, B; 0–255).
    #[arg(long, default_value_t = ExpandParams::default().adhoc_threshold)]
    pub adhoc_threshold: f32,
    /// SLIC: number of segments (0 = one per 20×20 px).
    #[arg(long, default_value_t = 0)]
    pub slic_segments: usize,
    /// SLIC: compactness m.
    #[arg(long, default_value_t = ExpandParams::default().slic_compactness)]
    pub slic_compactness: f32,
    /// SLIC: iterations.
    #[arg(long, default_value_t = ExpandParams::default().slic_iterations)]
    pub slic_iterations: usize,
}

impl ExpandArgs {
    fn params(&self) -> ExpandParams {
        ExpandParams {
            radius: self.radius,
            falloff_px: self.falloff,
            adhoc_threshold: self.adhoc_threshold,
            slic_segments: self.slic_segments,
            slic_compactness: self.slic_compactness,
            slic_iterations: self.slic_iterations,
        }
    }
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

#[derive(Args, Debug)]
pub struct RunArgs {
    #[command(flatten)]
    pub scene: SceneArgs,
    #[arg(long, value_enum, default_value_t = ExpansionKind::Adhoc)]
    pub expansion: ExpansionKind,
    #[arg(long, value_enum, default_value_t = GuidanceKind::None)]
    pub guidance: GuidanceKind,
    /// Output folder (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub expand: ExpandArgs,
    #[command(flatten)]
    pub eval: EvalArgs,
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
}

#[derive(Args, Debug)]
pub struct BenchArgs {
    #[command(flatten)]
    pub scene: SceneArgs,
    /// Timed runs per method (after one warm-up).
    #[arg(long, default_value_t = 10)]
    pub repeat: usize,
    #[command(flatten)]
    pub expand: ExpandArgs,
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
    fn load(&self) -> Result<(Scene, SparseSignal)> {
        let scene = load_scene(&self.spec())?;
        let signal = build_signal(&scene, self.sample, self.seed)?;
        Ok((scene, signal))
    }
}

pub fn dispatch(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Run(a) => run(a),
        Command::Compare(a) => compare(a),
        Command::Bench(a) => bench(a),
    }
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

fn create_dir(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir)
        .map_err(|e| superdense::Error::write(dir, e))
        .with_context(|| "cannot create the output folder".to_string())
}

fn write_report(dir: &Path, report: &Report) -> Result<()> {
    let json = serde_json::to_vec_pretty(report).context("cannot encode metrics.json")?;
    write_atomic(&dir.join("metrics.json"), &json)?;
    Ok(())
}

fn run(a: RunArgs) -> Result<()> {
    let (scene, signal) = a.scene.load()?;
    let params = a.expand.params();
    let ev = Evaluator::new(&scene, &signal, a.eval.params())?;
    describe(&scene, &signal);
    let out = ev.run(a.expansion, a.guidance, &params)?;
    create_dir(&a.out)?;
    let files = ev.write_run(&a.out, &out)?;
    let report = ev.report(&params, vec![out.record.clone()]);
    write_report(&a.out, &report)?;
    let t = comparison_table(&report);
    println!("{}", t.markdown());
    eprintln!(
        "wrote metrics.json, {} into {}",
        files.join(", "),
        a.out.display()
    );
    Ok(())
}

fn compare(a: CompareArgs) -> Result<()> {
    let (scene, signal) = a.scene.load()?;
    let params = a.expand.params();
    params.validate()?;
    let ev = Evaluator::new(&scene, &signal, a.eval.params())?;
    describe(&scene, &signal);
    let guidances = ev.available_guidance();
    let bar = ProgressBar::new((ExpansionKind::ALL.len() * guidances.len()) as u64);
    bar.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let mut runs = Vec::new();
    for kind in ExpansionKind::ALL {
        bar.set_message(format!("expanding: {}", kind.as_str()));
        let t0 = Instant::now();
        let expansion = ev.expand(kind, &params)?;
        let t_exp = t0.elapsed().as_secs_f64() * 1000.0;
        for &g in &guidances {
            bar.set_message(format!("{} × {}", kind.as_str(), g.as_str()));
            runs.push(ev.guide(kind, g, expansion.clone(), t_exp)?.record);
            bar.inc(1);
        }
    }
    bar.finish_and_clear();
    let report = ev.report(&params, runs);
    let table = comparison_table(&report);
    create_dir(&a.out)?;
    write_report(&a.out, &report)?;
    write_atomic(&a.out.join("table.md"), table.markdown().as_bytes())?;
    write_atomic(&a.out.join("table.csv"), table.csv().as_bytes())?;
    write_atomic(&a.out.join("table.tex"), table.latex().as_bytes())?;
    println!("{}", table.markdown());
    eprintln!(
        "wrote metrics.json, table.md, table.csv, table.tex into {}",
        a.out.display()
    );
    Ok(())
}

fn f(v: Option<f64>, digits: usize) -> String {
    v.map(|v| format!("{v:.digits$}"))
        .unwrap_or_else(|| "–".into())
}

fn metric_cells(m: Option<&MetricSet>) -> Vec<String> {
    let Some(m) = m else {
        return vec!["–".into(); 9];
    };
    vec![
        format!("{:.1}", 100.0 * m.coverage),
        f(m.avg, 3),
        f(m.bad1, 2),
        f(m.bad2, 2),
        f(m.bad3, 2),
        f(m.bad4, 2),
        f(m.bad5, 2),
        f(m.d1, 2),
        f(m.rmse, 3),
    ]
}

/// The paper's Table 6 layout: a row per expansion (and guidance), error columns over `all`,
/// then the `edges` region and the expanded signal's own statistics.
pub fn comparison_table(report: &Report) -> Table {
    let unit = report.scene.unit;
    let header = [
        "Expansion",
        "Guidance",
        "Coverage (%)",
        "Avg",
        ">1 (%)",
        ">2 (%)",
        ">3 (%)",
        ">4 (%)",
        ">5 (%)",
        "D1 (%)",
        "RMSE (m)",
        "Avg edges",
        ">3 edges (%)",
        "Expanded density (%)",
        "Conf. density (%)",
        "Conf. err",
        "Expand ms",
    ];
    let mut rows = Vec::new();
    if let Some(base) = &report.base {
        let mut r = vec!["base D".into(), "(no correction)".into()];
        r.extend(metric_cells(base.metrics.as_ref().map(|m| &m.all)));
        r.push(f(base.metrics.as_ref().and_then(|m| m.edges.avg), 3));
        r.push(f(base.metrics.as_ref().and_then(|m| m.edges.bad3), 2));
        r.extend(["–".into(), "–".into(), "–".into(), "–".into()]);
        rows.push(r);
    }
    for run in &report.runs {
        rows.push(run_row(run));
    }
    let mut header: Vec<String> = header.iter().map(|s| s.to_string()).collect();
    header[3] = format!("Avg ({unit})");
    header[15] = format!("Conf. err ({unit})");
    Table { header, rows }
}

fn run_row(run: &RunRecord) -> Vec<String> {
    let m = run.metrics.as_ref();
    let mut r = vec![run.expansion.to_string(), run.guidance.to_string()];
    r.extend(metric_cells(m.map(|m| &m.all)));
    r.push(f(m.and_then(|m| m.edges.avg), 3));
    r.push(f(m.and_then(|m| m.edges.bad3), 2));
    r.push(format!("{:.2}", 100.0 * run.expanded.density));
    r.push(format!("{:.2}", 100.0 * run.expanded.confident_density));
    r.push(f(run.expanded.avg_error_confident, 3));
    r.push(format!("{:.1}", run.timings_ms.expansion));
    r
}

fn bench(a: BenchArgs) -> Result<()> {
    let (scene, signal) = a.scene.load()?;
    let params = a.expand.params();
    params.validate()?;
    let ev = Evaluator::new(&scene, &signal, EvalParams::default())?;
    describe(&scene, &signal);
    let repeat = a.repeat.max(1);
    let threads = rayon::current_num_threads();
    let mut table = Table {
        header: [
            "method",
            "image",
            "points",
            "threads",
            "median ms",
            "min ms",
            "max ms",
        ]
        .map(String::from)
        .to_vec(),
        rows: Vec::new(),
    };
    let mut time = |name: &str, f: &dyn Fn() -> Result<()>| -> Result<()> {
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
            format!("{}x{}", scene.width(), scene.height()),
            signal.points.len().to_string(),
            threads.to_string(),
            format!("{:.2}", ts[ts.len() / 2]),
            format!("{:.2}", ts[0]),
            format!("{:.2}", ts[ts.len() - 1]),
        ]);
        Ok(())
    };
    let slic_params = superdense::expand::slic::SlicParams {
        segments: params.slic_segments,
        compactness: params.slic_compactness,
        iterations: params.slic_iterations,
        enforce_connectivity: true,
    };
    let segments = superdense::expand::slic::slic(&scene.left, &slic_params).count;
    time(
        &format!("slic segmentation only ({segments} segments)"),
        &|| {
            std::hint::black_box(superdense::expand::slic::slic(&scene.left, &slic_params));
            Ok(())
        },
    )?;
    for kind in ExpansionKind::ALL {
        time(&format!("expand {}", kind.as_str()), &|| {
            std::hint::black_box(ev.expand(kind, &params)?);
            Ok(())
        })?;
    }
    println!("{}", table.markdown());
    Ok(())
}
