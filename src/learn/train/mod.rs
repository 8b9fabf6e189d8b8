//! The S³ training recipe (feature `train`, candle on the CPU).
//!
//! - Data: [`super::synth`] pairs (never a real evaluation scene), D from this project's
//!   matcher, sparse signals drawn from the exact GT as the CLI draws them (uniform at a
//!   log-uniform density in [0.3 %, 20 %], or scan lines).
//! - Each step: one scene; a random subset of its points is expanded (the sample rate), the
//!   network predicts C_k for each, the patches merge by Eq. 1 (G_exp) and Eq. 2 (C) exactly as
//!   at inference, and the loss is the paper's: L_sup = |D_out − D*| with D_out from Eq. 3,
//!   plus L_S3 = λ1·C·|D* − G_exp| (C detached) + λ2·C (Eq. 4–5), averaged over the covered
//!   pixels that are not sources. Adam (lr 1e-3, as in the paper).
//! - Weights are initialised from the seed (PyTorch's default bounds), so a run is repeatable.

use std::time::Instant;

use candle_core::Var;
use candle_nn::Optimizer;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::conv::ce;
use crate::control::Control;
use crate::learn::sample::Sample;
use crate::{Error, Result};

mod batch;
mod config;
mod fit;
mod losses;
mod net;
mod record;
mod samples;
mod step;
mod validate;

pub use self::config::{fit_bce, Init, TrainConfig, FIT_STEPS};
pub use self::fit::{fit_scene, Fit};
pub use self::net::{forward_values, init_net, net_from_weights, weights_of, Model, Net};
pub use self::samples::{make_samples, make_val_samples};
pub use self::step::{StepLog, StepLoss};
pub use self::validate::{validate, ValRow, ValSignal, VAL_SIGNALS};

use self::batch::build_batch;
use self::losses::Losses;
use self::losses::{fit_temperature, losses};
use self::net::Start;
use self::samples::draw_step;
use self::step::{grad_norm, Sums};
use self::validate::validation_rate;
use super::data::OwnScene;

/// Trains, writes the ONNX model to `cfg.out` (atomically) and returns its bytes.
pub fn train(cfg: &TrainConfig, log: impl FnMut(&StepLog)) -> Result<Vec<u8>> {
    let own = super::data::own_scenes(&cfg.self_supervised, cfg.seed)?;
    train_on(cfg, &own, &Control::default(), log)
}

/// [`train`] with the self-supervised scenes already loaded (`cfg.self_supervised` is not
/// read; the app fits to the scene it shows), counting steps on `control` and stopping with
/// [`Error::Cancelled`] when it is cancelled (nothing is written then).
pub fn train_on(
    cfg: &TrainConfig,
    own: &[OwnScene],
    control: &Control,
    mut log: impl FnMut(&StepLog),
) -> Result<Vec<u8>> {
    cfg.validate()?;
    let t0 = Instant::now();
    let start = Model::start(cfg)?;
    let samples = make_samples(cfg)?;
    let val = make_val_samples(cfg)?;
    let real = super::data::real_samples(&cfg.real, &cfg.val_frames)?;
    let mut pool: Vec<Sample> = Vec::new();
    for o in own {
        pool.push(o.to_sample()?);
    }
    let data = Data {
        samples: &samples,
        pool: real.train.iter().chain(&pool).collect(),
    };
    if data.samples.is_empty() && data.pool.is_empty() {
        return Err(Error::input(
            "train",
            "nothing to train on: --scenes 0 needs --real or --self-supervised scenes",
        ));
    }
    let gsm_temp = if cfg.gsm_loss > 0.0 {
        fit_temperature(&samples).map_err(ce)?
    } else {
        0.0
    };
    let scored = |net: &Model| -> Result<Vec<ValRow>> {
        let mut rows = validate(net, start.patch, &start.spec, &val)?;
        rows.extend(validate(net, start.patch, &start.spec, &real.val)?);
        Ok(rows)
    };
    let run = Steps {
        cfg,
        start: &start,
        data: &data,
        gsm_temp,
        t0,
    };
    let done = run.all(control, &scored, &mut log)?;
    let net = &start.net;
    let final_val = scored(net)?;
    log(&StepLog {
        step: done,
        seconds: t0.elapsed().as_secs_f64(),
        loss: None,
        val: final_val.clone(),
    });
    let record = record::record(
        cfg,
        &record::Run {
            patch: start.patch,
            done,
            gsm_temp,
            final_val: &final_val,
            validation_rate: validation_rate(net),
            synthetic: !samples.is_empty(),
            real: &real,
            own,
            init_name: start.init_name.clone(),
        },
    );
    let bytes = net.bytes(&start.spec, start.patch, &record)?;
    crate::io::write_atomic(&cfg.out, &bytes)?;
    Ok(bytes)
}

/// What the steps draw from: the synthetic scenes and the pool of real and self-supervised
/// samples.
struct Data<'a> {
    pub(crate) samples: &'a [Sample],
    pub(crate) pool: Vec<&'a Sample>,
}

impl Data<'_> {
    /// The sample of one step. Without real frames no extra number is drawn, so synthetic-only
    /// runs repeat the earlier recipes' streams.
    fn pick(&self, real_share: f32, rng: &mut ChaCha8Rng) -> &Sample {
        let (samples, pool) = (self.samples, &self.pool);
        if pool.is_empty() {
            &samples[rng.random_range(0..samples.len())]
        } else if samples.is_empty() || rng.random::<f32>() < real_share {
            pool[rng.random_range(0..pool.len())]
        } else {
            &samples[rng.random_range(0..samples.len())]
        }
    }
}

/// The training steps of one run.
struct Steps<'a> {
    pub(crate) cfg: &'a TrainConfig,
    pub(crate) start: &'a Start,
    pub(crate) data: &'a Data<'a>,
    pub(crate) gsm_temp: f32,
    pub(crate) t0: Instant,
}

impl Steps<'_> {
    /// Runs the steps (until `cfg.steps` or the time limit), logging every 50 and scoring the
    /// validation sets every `cfg.val_every`; returns how many ran.
    fn all(
        &self,
        control: &Control,
        scored: &dyn Fn(&Model) -> Result<Vec<ValRow>>,
        log: &mut dyn FnMut(&StepLog),
    ) -> Result<usize> {
        let (cfg, net) = (self.cfg, &self.start.net);
        let mut opt = candle_nn::AdamW::new(
            net.vars(),
            candle_nn::ParamsAdamW {
                lr: cfg.lr,
                weight_decay: 0.0,
                ..Default::default()
            },
        )
        .map_err(ce)?;
        let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ 0x5353);
        let mut sums = Sums::default();
        let vars = net.vars();
        let mut done = 0;
        // The schedule's clock starts after scene generation, so that a run which finishes its
        // steps inside the time limit follows the step count alone and repeats bit for bit.
        let t_steps = Instant::now();
        let step_budget = (cfg.max_minutes * 60.0 - self.t0.elapsed().as_secs_f64()).max(1e-9);
        control.set_total(cfg.steps);
        for step in 0..cfg.steps {
            if self.t0.elapsed().as_secs_f64() > cfg.max_minutes * 60.0 {
                break;
            }
            control.check()?;
            control.advance(1);
            let Some(l) = self.losses_of_one(step, &mut rng)? else {
                continue;
            };
            if cfg.cosine {
                let progress = (step as f64 / cfg.steps as f64)
                    .max(t_steps.elapsed().as_secs_f64() / step_budget)
                    .min(1.0);
                opt.set_learning_rate(
                    cfg.lr * 0.5 * (1.0 + (std::f64::consts::PI * progress).cos()),
                );
            }
            let norm = self.descend(&mut opt, &l, &vars)?;
            sums.add(&l, norm);
            done = step + 1;
            if sums.steps == 50 || done == cfg.steps {
                let score = cfg.val_every > 0 && done % cfg.val_every < 50 && done >= cfg.val_every;
                log(&StepLog {
                    step: done,
                    seconds: self.t0.elapsed().as_secs_f64(),
                    loss: Some(sums.means()),
                    val: if score && done != cfg.steps {
                        scored(net)?
                    } else {
                        Vec::new()
                    },
                });
                sums = Sums::default();
            }
        }
        Ok(done)
    }

    /// Draws step `step`'s sample and points and computes its losses (`None`: nothing to train
    /// on this step). A loss that is not finite stops the run with an error naming the scene.
    fn losses_of_one(&self, step: usize, rng: &mut ChaCha8Rng) -> Result<Option<Losses>> {
        let (cfg, st) = (self.cfg, self.start);
        let s = self.data.pick(cfg.real_share, rng);
        let Some(draw) = draw_step(cfg, s, st.patch, rng)? else {
            return Ok(None);
        };
        let gt = draw.targets.as_ref().unwrap_or(&s.gt);
        let with_patches = matches!(st.net, Model::Patches(_));
        let batch = build_batch(
            &st.spec,
            st.patch,
            &s.left,
            &draw.signal,
            &draw.chosen,
            with_patches,
        )?;
        debug_assert_eq!(batch.k, draw.chosen.len());
        let l = losses(
            &st.net,
            &st.spec,
            st.patch,
            cfg,
            s,
            gt,
            &draw.signal,
            &batch,
            draw.region,
            self.gsm_temp,
        )
        .map_err(ce)?;
        if let Some(l) = &l {
            let total = l.total.to_scalar::<f32>().map_err(ce)?;
            if !total.is_finite() {
                return Err(Error::input(
                    "training",
                    format!(
                        "the loss became {total} at step {} (scene {})",
                        step + 1,
                        s.name
                    ),
                ));
            }
        }
        Ok(l)
    }

    /// One optimiser step on `l`'s gradients, their global norm clipped to `cfg.clip`; returns
    /// the norm before clipping.
    fn descend(&self, opt: &mut candle_nn::AdamW, l: &Losses, vars: &[Var]) -> Result<f32> {
        let cfg = self.cfg;
        let mut grads = l.total.backward().map_err(ce)?;
        let norm = grad_norm(&grads, vars).map_err(ce)?;
        if cfg.clip > 0.0 && norm as f64 > cfg.clip {
            let scale = cfg.clip / norm as f64;
            for v in vars {
                if let Some(g) = grads.remove(v.as_tensor()) {
                    grads.insert(v.as_tensor(), (g * scale).map_err(ce)?);
                }
            }
        }
        opt.step(&grads).map_err(ce)?;
        Ok(norm)
    }
}

#[cfg(test)]
mod tests {
    use super::losses::{correctness_targets, gsm_terms, GsmLog, TEMPERATURES};
    use super::*;
    use crate::guide::gsm::GsmParams;
    use crate::learn::arch::Arch;
    use crate::learn::sample::CostCurves;
    use crate::learn::train::config::init_bytes;
    use crate::learn::train::samples::draw_window;
    use crate::learn::train::samples::lidar_rows;
    use crate::learn::train::samples::Window;
    use crate::learn::train::step::percent;
    use crate::model::InputSpec;
    use crate::scene::Representation;
    use crate::signal::SparsePoint;
    use crate::signal::SparseSignal;
    use crate::Map;
    use candle_core::{Device, Tensor};
    use image::RgbImage;
    use std::path::PathBuf;

    fn points(w: usize, h: usize, step: usize) -> SparseSignal {
        let mut m = Map::filled(w, h, f32::NAN);
        for y in (0..h).step_by(step) {
            for x in (0..w).step_by(step) {
                m.data[y * w + x] = 10.0;
            }
        }
        SparseSignal::from_map(&m, "test")
    }

    #[test]
    fn a_window_is_fed_by_exactly_the_patches_that_reach_into_it() {
        let signal = points(60, 40, 3);
        let patch = 16;
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for _ in 0..20 {
            let win = draw_window(&signal, 0.5, patch, 40, &mut rng);
            assert!(win.x1 <= 60 && win.y1 <= 40 && win.x0 < win.x1 && win.y0 < win.y1);
            for p in &signal.points {
                let reaches = (0..patch).any(|i| {
                    (0..patch).any(|j| {
                        crate::model::patch_pixel(p, i, j, patch, 60, 40)
                            .is_some_and(|q| win.contains(q % 60, q / 60))
                    })
                });
                assert_eq!(win.feeds(p, patch), reaches, "{p:?} {win:?}");
            }
        }
    }

    #[test]
    fn shares_print_as_plain_percentages() {
        assert_eq!(percent(0.3), "30");
        assert_eq!(percent(0.1), "10");
        assert_eq!(percent(0.125), "12.5");
        assert_eq!(percent(0.0), "0");
    }

    #[test]
    fn the_gradient_norm_is_global_over_every_variable() {
        let a = Var::from_slice(&[3f32, 4.0], 2, &Device::Cpu).unwrap();
        let b = Var::from_slice(&[1f32], 1, &Device::Cpu).unwrap();
        // d/da of 0.5·|a|² is a = (3, 4); d/db of 12·b is 12: norm √(9 + 16 + 144) = 13.
        let loss = ((a.as_tensor().sqr().unwrap().sum_all().unwrap() * 0.5).unwrap()
            + (b.as_tensor().sum_all().unwrap() * 12.0).unwrap())
        .unwrap();
        let grads = loss.backward().unwrap();
        let norm = grad_norm(&grads, &[a, b]).unwrap();
        assert!((norm - 13.0).abs() < 1e-5, "{norm}");
    }

    #[test]
    fn lidar_rows_keep_only_their_rows() {
        let gt = Map::filled(50, 30, 7.0);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let s = lidar_rows(&gt, 4, 1, 0.5, &mut rng).unwrap();
        assert!(s.points.iter().all(|p| p.y % 4 == 1 && p.value == 7.0));
        // Rows 1, 5, …, 29: 8 rows of 50 px, half of them.
        let n = s.points.len() as f64;
        assert!((n - 200.0).abs() < 40.0, "{n} points");
        let rows: std::collections::BTreeSet<u32> = s.points.iter().map(|p| p.y).collect();
        assert_eq!(rows.len(), 8);
    }

    #[test]
    fn the_window_shrinks_as_the_signal_gets_denser() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let dense = draw_window(&points(192, 144, 2), 1.0, 16, 256, &mut rng);
        let sparse = draw_window(&points(192, 144, 24), 1.0, 16, 256, &mut rng);
        let side = |w: Window| (w.x1 - w.x0).max(w.y1 - w.y0);
        // 25 % density at rate 1: √(0.9·256 / 0.25) − 16 ≈ 14 px; 0.17 %: the whole scene.
        assert!(side(dense) < 20, "{dense:?}");
        assert_eq!((sparse.x1 - sparse.x0, sparse.y1 - sparse.y0), (192, 144));
    }

    /// A small valid configuration.
    fn small_config() -> TrainConfig {
        TrainConfig {
            points: false,
            relative: false,
            arch: Arch {
                base: 4,
                in_channels: 6,
            },
            patch: 16,
            steps: 1,
            max_minutes: 1.0,
            max_patches: 16,
            lr: 1e-3,
            lambda1: 5.0,
            lambda2: 0.0,
            seed: 0,
            scenes: 1,
            width: 96,
            height: 64,
            max_disp: 16.0,
            textureless: 0.1,
            ground: 0.5,
            lidar: 0.3,
            clip: 0.0,
            cosine: true,
            out: PathBuf::from("unused.onnx"),
            command: String::new(),
            window: true,
            val_scenes: 2,
            val_every: 0,
            gsm_loss: 0.0,
            real: Vec::new(),
            val_frames: Vec::new(),
            real_share: 0.5,
            self_supervised: Vec::new(),
            holdout: 0.2,
            step_rate: None,
            bce: 0.0,
            init: None,
            channels: InputSpec::default().channels,
        }
    }

    #[test]
    fn bad_shares_and_clip_values_are_refused_by_flag() {
        assert!(small_config().validate().is_ok());
        for (flag, cfg) in [
            (
                "--ground",
                TrainConfig {
                    ground: 1.5,
                    ..small_config()
                },
            ),
            (
                "--lidar",
                TrainConfig {
                    lidar: -0.1,
                    ..small_config()
                },
            ),
            (
                "--clip",
                TrainConfig {
                    clip: -1.0,
                    ..small_config()
                },
            ),
            (
                "--clip",
                TrainConfig {
                    clip: f64::NAN,
                    ..small_config()
                },
            ),
            (
                "--gsm-loss",
                TrainConfig {
                    gsm_loss: -0.1,
                    ..small_config()
                },
            ),
            (
                "--holdout",
                TrainConfig {
                    holdout: 1.0,
                    ..small_config()
                },
            ),
            (
                "--step-rate",
                TrainConfig {
                    step_rate: Some(0.0),
                    ..small_config()
                },
            ),
            (
                "--real-share",
                TrainConfig {
                    real_share: 2.0,
                    ..small_config()
                },
            ),
            (
                "--bce",
                TrainConfig {
                    bce: f64::INFINITY,
                    ..small_config()
                },
            ),
            (
                "--channels",
                TrainConfig {
                    channels: vec![crate::model::Channel::R, crate::model::Channel::R],
                    ..small_config()
                },
            ),
            (
                "--val-frames",
                TrainConfig {
                    val_frames: vec!["teddy".into()],
                    ..small_config()
                },
            ),
        ] {
            // The core names the setting by its id; the CLI shows it as the flag.
            let e = cfg.validate().unwrap_err().to_string();
            let id = flag.trim_start_matches("--").replace('-', "_");
            assert!(e.starts_with(&format!("{id}:")), "{flag}: {e}");
        }
    }

    /// Two pixels of a 16-disparity volume with D* = 5: the matcher's curve is right at the
    /// first (minimum at 5) and wrong at the second (minimum at 11).
    fn two_pixel_curves() -> CostCurves {
        let nd = 16;
        let curve = |min: usize| -> Vec<u8> {
            (0..nd)
                .map(|d: usize| (60 + 12 * d.abs_diff(min)).min(250) as u8)
                .collect()
        };
        let raw: Vec<u8> = [curve(5), curve(11)].concat();
        CostCurves {
            ndisp: nd,
            aggregated: raw.iter().map(|&r| 8 * r as u16).collect(),
            raw,
            paths: 8,
        }
    }

    /// dNLL/dC per pixel, and the step's log, for hints `g` and confidences `c`.
    fn gsm_gradient(g: [f32; 2], c: [f32; 2]) -> (Vec<f32>, GsmLog) {
        let v = two_pixel_curves();
        let dev = Device::Cpu;
        let c = Var::from_vec(c.to_vec(), 2, &dev).unwrap();
        let g = Tensor::from_vec(g.to_vec(), 2, &dev).unwrap();
        let (nll, log) = gsm_terms(
            &v,
            &g,
            c.as_tensor(),
            &[0, 1],
            &[5.0, 5.0],
            8.0,
            &GsmParams::default(),
        )
        .unwrap();
        let grads = nll.backward().unwrap();
        let dc = grads.get(c.as_tensor()).unwrap().to_vec1::<f32>().unwrap();
        (dc, log)
    }

    #[test]
    fn the_gsm_term_wants_confidence_only_in_a_hint_near_the_truth() {
        // A right hint where the matcher is wrong: more C is better. A wrong hint where the
        // matcher is right: less C is better.
        let (dc, _) = gsm_gradient([5.0, 11.0], [0.1, 0.1]);
        assert!(dc[0] < 0.0 && dc[1] > 0.0, "{dc:?}");
        // Swapped hints: the first pixel's matcher is right and its hint 6 px off.
        let (dc, _) = gsm_gradient([11.0, 5.0], [0.1, 0.1]);
        assert!(dc[0] > 0.0 && dc[1] < 0.0, "{dc:?}");
        // At C = 0 nothing is modulated; a confident right hint moves the soft-argmin to it.
        let (_, log) = gsm_gradient([5.0, 5.0], [0.0, 0.0]);
        assert!((log.err - log.err_unguided).abs() < 1e-6, "{log:?}");
        assert!(log.err_unguided > 1.0, "{log:?}");
        let (_, log) = gsm_gradient([5.0, 5.0], [0.9, 0.9]);
        assert!(log.err < 0.05, "{log:?}");
    }

    #[test]
    fn kept_volumes_give_the_matchers_own_disparity_and_fit_a_temperature() {
        let cfg = TrainConfig {
            gsm_loss: 0.1,
            ..small_config()
        };
        let kept = make_samples(&cfg).unwrap();
        let plain = make_samples(&small_config()).unwrap();
        assert!(plain[0].volumes.is_none());
        let v = kept[0].volumes.as_ref().unwrap();
        let hw = cfg.width * cfg.height;
        assert_eq!(
            (v.raw.len(), v.aggregated.len()),
            (hw * v.ndisp, hw * v.ndisp)
        );
        let (a, b) = (
            &kept[0].base.as_ref().unwrap().data,
            &plain[0].base.as_ref().unwrap().data,
        );
        assert!(a
            .iter()
            .zip(b)
            .all(|(x, y)| x == y || (x.is_nan() && y.is_nan())));
        // The matcher errs on these scenes, so its curves are read as soft beliefs ...
        let t = fit_temperature(&kept).unwrap();
        assert!(t > TEMPERATURES[0], "{t}");
        // ... and as sharp ones where D* is exactly each curve's minimum.
        let mut perfect = kept;
        let s = &mut perfect[0];
        let v = s.volumes.as_ref().unwrap();
        for (p, d) in s.gt.data.iter_mut().enumerate() {
            let curve = &v.aggregated[p * v.ndisp..(p + 1) * v.ndisp];
            let k = (0..v.ndisp).min_by_key(|&k| curve[k]).unwrap();
            *d = k as f32;
        }
        assert_eq!(fit_temperature(&perfect).unwrap(), TEMPERATURES[0]);
    }

    #[test]
    fn held_out_scores_fall_back_to_the_matcher_when_nothing_is_trusted() {
        let cfg = small_config();
        let val = make_val_samples(&cfg).unwrap();
        let net = init_net(
            Arch {
                base: 4,
                in_channels: 6,
            },
            0,
        )
        .unwrap();
        // The head's bias at −40: C ≈ 0 everywhere, so D_out is the matcher's D.
        let head = net.convs.last().unwrap();
        head.b
            .set(&Tensor::full(-40f32, (1, 1), &Device::Cpu).unwrap())
            .unwrap();
        let net = Model::Patches(net);
        let rows = validate(&net, 16, &InputSpec::default(), &val).unwrap();
        assert_eq!(rows.len(), VAL_SIGNALS.len());
        for r in &rows {
            let m = r.matcher.unwrap();
            assert!(m > 0.0 && r.nearest.is_finite(), "{r}");
            assert!((r.s3 - m).abs() < 1e-4, "{r}");
            assert_eq!(
                (r.set.as_str(), r.unit, r.coverage),
                ("synthetic", "px", 1.0)
            );
        }
        // An untrusting S³ is not the nearest fill.
        assert!(rows.iter().any(|r| (r.s3 - r.nearest).abs() > 1e-3));
    }

    #[test]
    fn weights_round_trip_through_a_model_file() {
        let net = init_net(
            Arch {
                base: 4,
                in_channels: 6,
            },
            7,
        )
        .unwrap();
        let w = weights_of(&net).unwrap();
        let spec = InputSpec::default();
        let bytes = super::super::onnx::model_bytes(&net.arch(), &w, &spec, 16, &[]).unwrap();
        let path = std::path::Path::new("m.onnx");
        let (arch, patch, read_spec, read) =
            super::super::onnx::read_weights(path, &bytes).unwrap();
        assert_eq!(
            (arch, patch, read_spec),
            (super::super::onnx::Network::Unet(net.arch()), 16, spec)
        );
        let super::super::onnx::Network::Unet(arch) = arch else {
            unreachable!()
        };
        for (k, v) in &w {
            assert_eq!(read.get(k), Some(v), "{k}");
        }
        let again = net_from_weights(arch, &read).unwrap();
        let x: Vec<f32> = (0..2 * 6 * 16 * 16)
            .map(|i| ((i * 37 % 101) as f32) / 50.0 - 1.0)
            .collect();
        let (a, b) = (
            forward_values(&net, x.clone(), [2, 6, 16, 16]).unwrap(),
            forward_values(&again, x, [2, 6, 16, 16]).unwrap(),
        );
        assert_eq!(a, b);
    }

    #[test]
    fn the_builtin_model_is_a_start_and_a_cut_file_is_refused_by_name() {
        let (path, bytes) = init_bytes(&Init::Builtin).unwrap();
        let (arch, patch, _, w) = super::super::onnx::read_weights(&path, &bytes).unwrap();
        let super::super::onnx::Network::Points(head) = arch else {
            panic!("the built-in model is a points model")
        };
        assert_eq!((head.features, patch), (4, 16));
        super::super::points::PointsNet::from_weights(head, &w).unwrap();
        let cut = std::path::Path::new("cut.onnx");
        let err = super::super::onnx::read_weights(cut, &bytes[..bytes.len() / 2]).unwrap_err();
        assert!(err.to_string().contains("cut.onnx"), "{err}");
        let missing = init_bytes(&Init::File("no/such.onnx".into())).unwrap_err();
        assert!(missing.to_string().contains("no/such.onnx"), "{missing}");
    }

    #[test]
    fn correctness_targets_stop_at_a_depth_edge() {
        // 10 px left of x = 8, 20 px from there on; an 8×8 patch of value 10 centred on
        // (6, 8) covers x = 2..=9, so its last two columns cross the edge.
        let (w, h) = (16, 16);
        let mut gt = Map::filled(w, h, 10.0);
        for y in 0..h {
            for x in 8..w {
                gt.set(x, y, 20.0);
            }
        }
        let p = SparsePoint {
            x: 6,
            y: 8,
            value: 10.0,
        };
        let signal = SparseSignal {
            width: w,
            height: h,
            points: vec![p],
            source: "test".into(),
        };
        let left = RgbImage::new(w as u32, h as u32);
        let batch = build_batch(&InputSpec::default(), 8, &left, &signal, &[p], true).unwrap();
        let source = signal.mask();
        let (idx, t) = correctness_targets(&batch, &gt, Representation::Disparity, &source, None);
        // Every patch pixel but the source.
        assert_eq!(idx.len(), 63);
        for (&f, &y) in idx.iter().zip(&t) {
            let q = batch.pix[f as usize] as usize;
            assert_eq!(y, if q % w < 8 { 1.0 } else { 0.0 }, "pixel {q}");
        }
        assert_eq!(t.iter().filter(|&&y| y == 0.0).count(), 16);
        // A window keeps only its own pixels; depth is within 5 %: 10 vs 10.4 holds, 11 not.
        let r = Window {
            x0: 0,
            y0: 0,
            x1: 4,
            y1: 16,
        };
        let (idx, _) =
            correctness_targets(&batch, &gt, Representation::Disparity, &source, Some(r));
        assert_eq!(idx.len(), 2 * 8);
        let near = Map::filled(w, h, 10.4);
        let (_, t) = correctness_targets(&batch, &near, Representation::Depth, &source, None);
        assert!(t.iter().all(|&y| y == 1.0));
        let far = Map::filled(w, h, 11.0);
        let (_, t) = correctness_targets(&batch, &far, Representation::Depth, &source, None);
        assert!(t.iter().all(|&y| y == 0.0));
    }
}
