//! `superdense bench`: timings of the expansions, the matcher, GDC and the S³ network.

use super::args::{SceneArgs, StereoArgs};
use super::*;
use crate::guide::GuideArgs;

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
    /// Every guidance's own flags (GSM's --gsm-*, GDC's --gdc-*), from the registry.
    #[command(flatten)]
    pub guide: GuideArgs,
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
    use crate::learn::arch::{Arch, EncHead};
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
            .map(|x| x.parameters())
            .or_else(|| EncHead::parse(&arch).map(|x| x.parameters()))
            .map_or("?".to_string(), |n| n.to_string());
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

/// End-to-end S³ expansion (every chosen point's patch from the network, then Eq. 1 / Eq. 2;
/// no cache) of the built-in model and each --s3-models at each --s3-rates. The settings take
/// turns within each repeat, so that a slow minute of a noisy machine falls on all of them.
fn bench_s3_expand(
    a: &BenchArgs,
    ev: &Evaluator,
    signal: &SparseSignal,
    repeat: usize,
) -> Result<Table> {
    use crate::expand::s3::{self, S3Params};
    use crate::expand::MethodParams;
    let base = a.expand.config.get::<S3Params>(s3::ID)?;
    let mut models: Vec<Option<std::path::PathBuf>> = vec![None];
    models.extend(a.s3_models.iter().cloned().map(Some));
    let mut settings = Vec::new();
    for m in &models {
        for &rate in &a.s3_rates {
            let mut cfg = a.expand.config.clone();
            let p = S3Params {
                model: m.clone(),
                sample_rate: Some(rate),
                ..base.clone()
            };
            p.validate()?;
            cfg.set(s3::ID, &p);
            let name = m
                .as_ref()
                .map_or(s3::BUILTIN_LABEL.to_string(), |p| p.display().to_string());
            settings.push((name, rate, cfg));
        }
    }
    let mut times = vec![Vec::new(); settings.len()];
    let mut expanded = vec![0usize; settings.len()];
    for round in 0..=repeat {
        for (i, (_, _, cfg)) in settings.iter().enumerate() {
            s3::clear_cache();
            let t = Instant::now();
            let e = std::hint::black_box(ev.expand(s3::ID, cfg)?);
            // Round 0 warms up (model loading and tract's plans).
            if round > 0 {
                times[i].push(t.elapsed().as_secs_f64() * 1000.0);
            }
            expanded[i] = e.patches;
        }
    }
    let mut table = Table {
        header: [
            "S³ model",
            "sample rate",
            "points expanded",
            "of",
            "threads",
            "median ms",
            "min ms",
            "max ms",
        ]
        .map(String::from)
        .to_vec(),
        rows: Vec::new(),
    };
    for (i, (name, rate, _)) in settings.iter().enumerate() {
        let ts = &mut times[i];
        ts.sort_by(f64::total_cmp);
        table.rows.push(vec![
            name.clone(),
            rate.to_string(),
            expanded[i].to_string(),
            signal.points.len().to_string(),
            rayon::current_num_threads().to_string(),
            format!("{:.0}", ts[ts.len() / 2]),
            format!("{:.0}", ts[0]),
            format!("{:.0}", ts[ts.len() - 1]),
        ]);
    }
    Ok(table)
}

/// Times closures into one table: each runs once to warm up, then `repeat` times.
struct Timer {
    table: Table,
    size: String,
    threads: usize,
    repeat: usize,
}

impl Timer {
    fn new(scene: &Scene, repeat: usize) -> Timer {
        Timer {
            table: Table {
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
            },
            size: format!("{}x{}", scene.width(), scene.height()),
            threads: rayon::current_num_threads(),
            repeat,
        }
    }

    fn time(&mut self, name: &str, what: String, f: &dyn Fn() -> Result<()>) -> Result<()> {
        f()?;
        let mut ts: Vec<f64> = (0..self.repeat)
            .map(|_| {
                let t = Instant::now();
                f().map(|_| t.elapsed().as_secs_f64() * 1000.0)
            })
            .collect::<Result<_>>()?;
        ts.sort_by(f64::total_cmp);
        self.table.rows.push(vec![
            name.into(),
            self.size.clone(),
            what,
            self.threads.to_string(),
            format!("{:.2}", ts[ts.len() / 2]),
            format!("{:.2}", ts[0]),
            format!("{:.2}", ts[ts.len() - 1]),
        ]);
        Ok(())
    }
}

pub(super) fn bench(a: BenchArgs) -> Result<()> {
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
        guide: a.guide.config.clone(),
    };
    config.validate()?;
    let (scene, signal) = a.scene.load()?;
    let ev = Evaluator::new(scene.clone(), signal.clone(), &config)?;
    describe(&scene, &signal);
    let repeat = a.repeat.max(1);
    let mut timer = Timer::new(&scene, repeat);
    if matches!(a.what, BenchWhat::All | BenchWhat::Expand) {
        bench_expansions(&a, &mut timer, &ev, &config, &scene, &signal)?;
    }
    let mut notes = Vec::new();
    if matches!(a.what, BenchWhat::All | BenchWhat::Stereo) {
        notes.extend(bench_stereo(&a, &mut timer, &scene)?);
    }
    let calib = crate::scene::geometry::calib_3d(&scene);
    if a.what == BenchWhat::Gdc || (a.what == BenchWhat::All && calib.is_some()) {
        bench_gdc(&a, &mut timer, &config, &scene, &signal)?;
    }
    println!("{}", timer.table.markdown());
    for note in notes {
        println!("{note}");
    }
    if matches!(a.what, BenchWhat::All | BenchWhat::S3) {
        println!("{}", bench_s3(&a, &scene, &signal, repeat)?.markdown());
        println!("{}", bench_s3_expand(&a, &ev, &signal, repeat)?.markdown());
    }
    if let Some(mib) = peak_rss_mib() {
        println!("peak resident memory of this process: {mib:.0} MiB");
    }
    Ok(())
}

/// Each expansion's time (`--expansions`, default all), and SLIC's segmentation alone.
fn bench_expansions(
    a: &BenchArgs,
    timer: &mut Timer,
    ev: &Evaluator,
    config: &PipelineConfig,
    scene: &Scene,
    signal: &SparseSignal,
) -> Result<()> {
    let params = &config.expand;
    let points = signal.points.len().to_string();
    let timed = |id| a.expansions.is_empty() || a.expansions.contains(&id);
    if timed(crate::expand::slic::ID) {
        let slic_params = params
            .get::<crate::expand::slic::SlicExpandParams>(crate::expand::slic::ID)?
            .slic();
        let segments = crate::expand::slic::slic(&scene.left, &slic_params).count;
        timer.time(
            &format!("slic segmentation only ({segments} segments)"),
            points.clone(),
            &|| {
                std::hint::black_box(crate::expand::slic::slic(&scene.left, &slic_params));
                Ok(())
            },
        )?;
    }
    let kinds = if a.expansions.is_empty() {
        crate::expand::all().to_vec()
    } else {
        a.expansions.clone()
    };
    for kind in kinds {
        timer.time(
            &format!("expand {}", kind.as_str()),
            points.clone(),
            &|| {
                crate::expand::s3::clear_cache();
                std::hint::black_box(ev.expand(kind, params)?);
                Ok(())
            },
        )?;
    }
    Ok(())
}

/// The matcher's stages and the whole matcher, held in memory (where `--mem-budget` allows)
/// and streamed; returns the notes on rows skipped.
fn bench_stereo(a: &BenchArgs, timer: &mut Timer, scene: &Scene) -> Result<Vec<String>> {
    let mut notes = Vec::new();
    let sp = a.stereo.params().unwrap_or_default();
    sp.validate()?;
    let right = scene
        .right
        .as_ref()
        .ok_or_else(|| crate::Error::input("bench", "the stereo benchmark needs a right image"))?;
    let ndisp = scene
        .max_disp
        .ok_or_else(|| crate::Error::input("--max-disp", "needed for the stereo benchmark"))?
        as usize;
    stereo::check_pair(&scene.left, right, ndisp)?;
    // The whole-volume rows only where `run` would hold the whole volume: bench keeps to
    // --mem-budget like every other command.
    let plan = sp.plan(scene.width(), scene.height(), ndisp)?;
    let nd = ndisp.to_string();
    let gray = stereo::gray(&scene.left);
    if plan == stereo::Plan::Full {
        timer.time(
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
        timer.time(
            &format!("stereo SGM aggregation ({} paths)", sp.paths),
            nd.clone(),
            &|| {
                std::hint::black_box(stereo::sgm::aggregate(&cv, &gray, &sp));
                Ok(())
            },
        )?;
        drop(cv);
        timer.time(
            "stereo full matcher (cost + SGM + WTA + LR + fill)",
            nd.clone(),
            &|| {
                std::hint::black_box(stereo::match_pair(&scene.left, right, ndisp, &sp)?);
                Ok(())
            },
        )?;
    } else {
        stereo::volume::pool::clear();
        notes.push(format!(
            "whole-volume stereo rows skipped: a {}x{} pair with {ndisp} disparities is              over --mem-budget {} MiB (raise it to time them)",
            scene.width(),
            scene.height(),
            sp.mem_budget_mib
        ));
    }
    // The same matcher streamed (what a pair over --mem-budget gets): same disparities.
    let block_rows = std::env::var("SD_BLOCK")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| stereo::stream::block_rows(scene.height(), sp.paths));
    timer.time(
        &format!("stereo streamed matcher (census rows, blocks of {block_rows} rows)"),
        nd,
        &|| {
            let plan = stereo::Plan::Streamed { block_rows };
            let raw = stereo::RawCost::new(&scene.left, right, ndisp, &sp, plan);
            std::hint::black_box(stereo::match_raw(&raw, &gray, &sp));
            Ok(())
        },
    )?;
    Ok(notes)
}

/// GDC's correction of the matcher's D with the raw points, and its graph / solve split.
fn bench_gdc(
    a: &BenchArgs,
    timer: &mut Timer,
    config: &PipelineConfig,
    scene: &Scene,
    signal: &SparseSignal,
) -> Result<()> {
    let calib = crate::scene::geometry::calib_3d(scene).ok_or_else(|| {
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
        crate::scene::geometry::depth_of(scene, m)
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
    // Every run's statistics, warm-up included; the medians of the graph and solve split go
    // in the label.
    let runs = std::cell::RefCell::new(Vec::new());
    timer.time("gdc", String::new(), &|| {
        runs.borrow_mut().push(correct()?.1);
        Ok(())
    })?;
    let runs = runs.into_inner();
    let median = |f: fn(&crate::guide::gdc::GdcStats) -> f64| {
        crate::evaluate::stats::median(&runs.iter().map(f).collect::<Vec<_>>()).unwrap_or(f64::NAN)
    };
    if let (Some(st), Some(row)) = (runs.last(), timer.table.rows.last_mut()) {
        row[0] = format!(
            "gdc (k {}, {} anchors, {} CG iterations; medians: graph {:.0} ms, solve {:.0} ms)",
            gp.k,
            st.anchors,
            st.cg_iterations,
            median(|s| s.graph_ms),
            median(|s| s.solve_ms)
        );
        row[2] = format!("{} 3D points", st.points);
    }
    Ok(())
}
