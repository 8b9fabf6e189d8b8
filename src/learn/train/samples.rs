//! The synthetic training and validation samples: scenes from `learn::synth`, the matcher's D
//! and cost curves, and sparse signals drawn from the exact GT as the CLI draws them.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::config::TrainConfig;
use crate::learn::sample::{CostCurves, Sample};
use crate::learn::synth::{render, SynthParams};
use crate::scene::Representation;
use crate::signal::{sample, SparsePoint, SparseSignal};
use crate::stereo::{match_pair, match_pair_keeping_volumes, StereoParams};
use crate::{Map, Result};

/// The training scenes of `cfg`.
pub fn make_samples(cfg: &TrainConfig) -> Result<Vec<Sample>> {
    make_samples_from(cfg, 0, cfg.scenes, cfg.gsm_loss > 0.0)
}

/// Held-out scenes: seeds no training scene of any `--scenes` count below 2⁴⁰ uses.
pub fn make_val_samples(cfg: &TrainConfig) -> Result<Vec<Sample>> {
    make_samples_from(cfg, 1 << 40, cfg.val_scenes, false)
}

fn make_samples_from(
    cfg: &TrainConfig,
    first: u64,
    count: usize,
    keep_volumes: bool,
) -> Result<Vec<Sample>> {
    use rayon::prelude::*;
    let ndisp = (cfg.max_disp.ceil() as usize + 8).min(cfg.width - 1);
    (0..count)
        .into_par_iter()
        .map(|i| {
            let stream = cfg.seed.wrapping_mul(1_000_003) + first + i as u64;
            let mut rng = ChaCha8Rng::seed_from_u64(stream);
            let params = SynthParams {
                max_disp: cfg.max_disp,
                textureless: cfg.textureless,
                ground: cfg.ground,
            };
            let scene = render(cfg.width, cfg.height, &params, &mut rng);
            let name = format!("synthetic {}", first + i as u64);
            let sp = StereoParams::default();
            let (base, volumes) = if !keep_volumes {
                let base = match_pair(&scene.left, &scene.right, ndisp, &sp)?.disparity;
                (base, None)
            } else {
                let (matched, cv, aggregated) =
                    match_pair_keeping_volumes(&scene.left, &scene.right, ndisp, &sp)?;
                debug_assert_eq!((cv.offset, aggregated.offset), (0, 0));
                let curves = CostCurves {
                    ndisp,
                    raw: cv.data,
                    aggregated: aggregated.data,
                    paths: sp.paths,
                };
                (matched.disparity, Some(curves))
            };
            Ok(Sample {
                name,
                left: scene.left,
                gt: scene.disparity,
                repr: Representation::Disparity,
                base: Some(base),
                volumes,
                own: None,
            })
        })
        .collect()
}

/// A random signal: with probability `lidar` LiDAR-like rows ([`lidar_rows`], every k-th
/// row, k in 2..=7, a log-uniform 5–60 % of each), else as the CLI draws them: uniform
/// (log-uniform density) or scan lines. `lidar` = 0 draws exactly as recipe 2.
pub(crate) fn draw_signal(gt: &Map, lidar: f32, rng: &mut ChaCha8Rng) -> Result<SparseSignal> {
    if lidar > 0.0 && rng.random::<f32>() < lidar {
        let every = rng.random_range(2..8);
        let offset = rng.random_range(0..every);
        let fraction = (rng.random_range(0.05f64.ln()..0.6f64.ln())).exp();
        return lidar_rows(gt, every, offset, fraction, rng);
    }
    if rng.random::<f32>() < 0.75 {
        let density = (rng.random_range(0.003f64.ln()..0.2f64.ln())).exp();
        sample::uniform(gt, density, rng, "synthetic GT", 0)
    } else {
        let n = rng.random_range(4..20);
        sample::row_lines(gt, n, "synthetic GT")
    }
}

/// A LiDAR-like signal: rows `offset`, `offset + every`, … of `gt`, a `fraction` of each row's
/// pixels drawn at random. KITTI's LiDAR GT (and any uniform draw from it) has this shape: dense
/// along the scan rows, nothing between them.
pub(crate) fn lidar_rows(
    gt: &Map,
    every: usize,
    offset: usize,
    fraction: f64,
    rng: &mut ChaCha8Rng,
) -> Result<SparseSignal> {
    let mut rows = gt.clone();
    for y in (0..gt.height).filter(|y| y % every != offset % every) {
        for x in 0..gt.width {
            rows.set(x, y, f32::NAN);
        }
    }
    sample::uniform(&rows, fraction, rng, "synthetic GT rows", 0)
}

/// A step's window of the scene, pixels `[x0, x1) × [y0, y1)` (recipe 2).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Window {
    pub(crate) x0: usize,
    pub(crate) y0: usize,
    pub(crate) x1: usize,
    pub(crate) y1: usize,
}

impl Window {
    pub(crate) fn contains(&self, x: usize, y: usize) -> bool {
        (self.x0..self.x1).contains(&x) && (self.y0..self.y1).contains(&y)
    }

    /// Whether the patch centred on `p` reaches into the window, so that every window pixel
    /// gets all the patches it would get at inference.
    pub(crate) fn feeds(&self, p: &SparsePoint, patch: usize) -> bool {
        let half = patch / 2;
        let (x, y) = (p.x as usize, p.y as usize);
        x + patch > self.x0 + half
            && x < self.x1 + half
            && y + patch > self.y0 + half
            && y < self.y1 + half
    }
}

/// A square window (clipped to the scene) whose expected number of feeding patches at this
/// density and sample rate is about `max_patches`: dense signals train on a small window with
/// every patch of it, as inference merges them; sparse ones on the whole scene.
pub(crate) fn draw_window(
    signal: &SparseSignal,
    rate: f64,
    patch: usize,
    max_patches: usize,
    rng: &mut ChaCha8Rng,
) -> Window {
    let (w, h) = (signal.width, signal.height);
    let per_px = (signal.points.len() as f64 / (w * h) as f64 * rate).max(1e-9);
    let side = ((0.9 * max_patches as f64 / per_px).sqrt() - patch as f64).max(4.0) as usize;
    let (sw, sh) = (side.min(w), side.min(h));
    let x0 = rng.random_range(0..=w - sw);
    let y0 = rng.random_range(0..=h - sh);
    Window {
        x0,
        y0,
        x1: x0 + sw,
        y1: y0 + sh,
    }
}

/// What one step trains on: the signal drawn from its sample (or the sample's own points less
/// the held-out targets), those targets, the window, and the points expanded.
pub(super) struct Draw {
    pub signal: SparseSignal,
    /// A self-supervised sample's held-out targets (`None`: the sample's GT).
    pub targets: Option<Map>,
    pub region: Option<Window>,
    pub chosen: Vec<SparsePoint>,
}

/// Draws one step's signal and expanded points from `s`: a random fraction of the points (the
/// sample rate), inside one window with `cfg.window`, at most `cfg.max_patches`. `None` when
/// there is nothing to expand.
pub(super) fn draw_step(
    cfg: &TrainConfig,
    s: &Sample,
    patch: usize,
    rng: &mut ChaCha8Rng,
) -> Result<Option<Draw>> {
    let (signal, targets) = match &s.own {
        None => (draw_signal(&s.gt, cfg.lidar, rng)?, None),
        Some(own) => {
            let (kept, held) = crate::learn::data::hold_out(own, cfg.holdout, rng);
            (kept, Some(held))
        }
    };
    if signal.points.is_empty() {
        return Ok(None);
    }
    let rate: f64 = match cfg.step_rate {
        Some(r) => r,
        None if cfg.window => rng.random_range(0.1..1.0),
        None => rng.random_range(0.1..0.6),
    };
    let region = cfg
        .window
        .then(|| draw_window(&signal, rate, patch, cfg.max_patches, rng));
    let mut chosen: Vec<SparsePoint> = signal
        .points
        .iter()
        .filter(|p| region.is_none_or(|r| r.feeds(p, patch)))
        .filter(|_| rng.random::<f64>() < rate)
        .copied()
        .collect();
    while chosen.len() > cfg.max_patches {
        let i = rng.random_range(0..chosen.len());
        chosen.swap_remove(i);
    }
    if chosen.is_empty() {
        return Ok(None);
    }
    Ok(Some(Draw {
        signal,
        targets,
        region,
        chosen,
    }))
}
