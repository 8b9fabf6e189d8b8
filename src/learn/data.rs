//! Training data beyond the synthetic scenes (feature `train`): real frames with a ground
//! truth (`superdense train --real`, split into training and validation frames by
//! `--val-frames`) and scenes with only an image and sparse points (`--self-supervised`).

use std::path::PathBuf;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::sample::Sample;
use crate::dataset::{self, Overrides};
use crate::expand::Expander;
use crate::scene::{load_scene, Representation, Scene, SceneSpec};
use crate::signal::{build_signal, SparsePoint, SparseSignal};
use crate::stereo::{match_pair, StereoParams};
use crate::{Error, Map, Result};

/// The real frames of `--real`, split.
#[derive(Default)]
pub struct RealSplit {
    pub train: Vec<Sample>,
    pub val: Vec<Sample>,
    /// `dataset/id` of each, for the record.
    pub train_names: Vec<String>,
    pub val_names: Vec<String>,
}

/// The matcher's D of a stereo scene in disparity (`None` without a right image or in depth),
/// with the synthetic scenes' range convention (largest disparity + 8), not `run`'s
/// (`Scene::max_disp`, largest GT disparity + 1): the shipped `s3-b4-real` was trained so, and
/// its recorded command must keep reproducing it.
fn matcher_base(scene: &Scene) -> Result<Option<Map>> {
    let Some(right) = &scene.right else {
        return Ok(None);
    };
    if scene.representation != Representation::Disparity {
        return Ok(None);
    }
    let w = scene.width();
    let from_gt = scene.gt.as_ref().map(|g| {
        g.data
            .iter()
            .filter(|v| v.is_finite())
            .fold(0f32, |a, &b| a.max(b))
    });
    let max = scene
        .max_disp
        .map(|d| d as f32)
        .or(from_gt)
        .unwrap_or(w as f32 / 4.0);
    let ndisp = ((max.ceil() as usize) + 8).clamp(16, w.saturating_sub(1).max(2));
    Ok(Some(
        match_pair(&scene.left, right, ndisp, &StereoParams::default())?.disparity,
    ))
}

/// Every frame of the datasets at `roots`; the ones whose id (or `dataset/id`) is in `val_ids`
/// are validation frames. Each frame needs a ground truth. An id in `val_ids` that names no
/// frame is refused, so a typo cannot turn a validation frame into a training one.
pub fn real_samples(roots: &[PathBuf], val_ids: &[String]) -> Result<RealSplit> {
    use rayon::prelude::*;
    let mut frames = Vec::new();
    for root in roots {
        let ds = dataset::open(root, None, &Overrides::default())?;
        for f in ds.frames {
            let name = format!("{}/{}", ds.name, f.id);
            let val = val_ids.iter().any(|v| *v == f.id || *v == name);
            frames.push((name, f.spec, val));
        }
    }
    if let Some(missing) = val_ids.iter().find(|v| {
        !frames
            .iter()
            .any(|(n, _, _)| n == *v || n.ends_with(&format!("/{v}")))
    }) {
        return Err(Error::param(
            "val_frames",
            format!("no frame '{missing}' in the --real datasets"),
        ));
    }
    let loaded: Vec<(String, bool, Sample)> = frames
        .into_par_iter()
        .map(|(name, spec, val)| {
            let scene = load_scene(&spec)?;
            let gt = scene.gt.clone().ok_or_else(|| {
                Error::input(
                    "train --real",
                    format!("frame {name} has no ground truth to train on"),
                )
            })?;
            let base = matcher_base(&scene)?;
            Ok((
                name.clone(),
                val,
                Sample {
                    name,
                    left: scene.left,
                    gt,
                    repr: scene.representation,
                    base,
                    volumes: None,
                    own: None,
                },
            ))
        })
        .collect::<Result<_>>()?;
    let mut split = RealSplit::default();
    for (name, val, s) in loaded {
        if val {
            split.val_names.push(name);
            split.val.push(s);
        } else {
            split.train_names.push(name);
            split.train.push(s);
        }
    }
    Ok(split)
}

/// A scene of `--self-supervised`: its own sparse points, split once into the points training
/// may use and the evaluation points it never sees.
pub struct OwnScene {
    pub name: String,
    pub scene: Scene,
    /// The points training draws from (and the signal the evaluation expands).
    pub own: SparseSignal,
    /// About 10 % of the scene's points, never used in training: the held-out error is measured
    /// on them.
    pub eval: Vec<SparsePoint>,
}

/// Share of a self-supervised scene's points kept apart for evaluation.
pub const EVAL_SHARE: f64 = 0.1;

/// Loads every `--self-supervised` scene (any scene `superdense run` reads) with its own sparse
/// signal (a sparse file, a LiDAR scan, else the CLI's default draw) and splits off the
/// evaluation points (seeded).
pub fn own_scenes(paths: &[PathBuf], seed: u64) -> Result<Vec<OwnScene>> {
    let mut out = Vec::new();
    for (i, path) in paths.iter().enumerate() {
        let spec = SceneSpec {
            path: Some(path.clone()),
            ..Default::default()
        };
        let scene = load_scene(&spec)?;
        let all = build_signal(&scene, None, seed)?;
        out.push(
            OwnScene::new(scene, &all, seed ^ i as u64).map_err(|e| match e {
                Error::Input { reason, .. } => Error::input(
                    "train --self-supervised",
                    format!("{}: {reason}", path.display()),
                ),
                e => e,
            })?,
        );
    }
    Ok(out)
}

impl OwnScene {
    /// `scene` with the sparse points `all`, of which about [`EVAL_SHARE`] are kept apart
    /// (drawn with `seed`).
    pub fn new(scene: Scene, all: &SparseSignal, seed: u64) -> Result<OwnScene> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xE7A1);
        let (mut kept, mut eval) = (Vec::new(), Vec::new());
        for p in &all.points {
            if rng.random::<f64>() < EVAL_SHARE {
                eval.push(*p);
            } else {
                kept.push(*p);
            }
        }
        if kept.len() < 10 || eval.is_empty() {
            return Err(Error::input(
                "self-supervised fitting",
                format!(
                    "only {} sparse points, too few to hold any out",
                    all.points.len()
                ),
            ));
        }
        let own = SparseSignal {
            width: all.width,
            height: all.height,
            points: kept,
            source: format!("{} less {} evaluation points", all.source, eval.len()),
        };
        Ok(OwnScene {
            name: scene.name.clone(),
            scene,
            own,
            eval,
        })
    }
}

impl OwnScene {
    /// The training sample: no GT (the targets are drawn each step), the matcher's D where the
    /// scene has a right image.
    pub fn to_sample(&self) -> Result<Sample> {
        Ok(Sample {
            name: format!("self-supervised/{}", self.name),
            left: self.scene.left.clone(),
            gt: Map::invalid(self.own.width, self.own.height),
            repr: self.scene.representation,
            base: matcher_base(&self.scene)?,
            volumes: None,
            own: Some(self.own.clone()),
        })
    }
}

/// One step's split of a scene's own points: the signal (the points kept) and the targets (a
/// `share` of them, as a map of their values, `NaN` elsewhere).
pub fn hold_out(own: &SparseSignal, share: f32, rng: &mut ChaCha8Rng) -> (SparseSignal, Map) {
    let mut targets = Map::invalid(own.width, own.height);
    let mut kept = Vec::with_capacity(own.points.len());
    for p in &own.points {
        if rng.random::<f32>() < share {
            targets.set(p.x as usize, p.y as usize, p.value);
        } else {
            kept.push(*p);
        }
    }
    let signal = SparseSignal {
        width: own.width,
        height: own.height,
        points: kept,
        source: own.source.clone(),
    };
    (signal, targets)
}

/// The error of one method on a scene's evaluation points.
#[derive(Clone, Debug)]
pub struct HeldOut {
    pub method: String,
    /// Mean and root-mean-square |G_exp − value| over the covered evaluation points (the
    /// scene's unit).
    pub mae: f64,
    pub rmse: f64,
    /// Share of the evaluation points within 5 % (depth) or 1 px (disparity).
    pub within: f64,
    pub covered: usize,
    pub total: usize,
}

/// Expands the scene's training points with `expander` (G_exp alone, guidance none) and
/// scores it on the evaluation points.
pub fn held_out(o: &OwnScene, method: &str, expander: &dyn Expander) -> Result<HeldOut> {
    let e = expander.expand(&o.scene.left, &o.own)?;
    let (mut sum, mut sq, mut within, mut n) = (0f64, 0f64, 0usize, 0usize);
    for p in &o.eval {
        let g = e.value.get(p.x as usize, p.y as usize);
        if !g.is_finite() {
            continue;
        }
        let err = (g - p.value).abs();
        sum += err as f64;
        sq += (err as f64).powi(2);
        within += (err <= super::sample::tolerance(o.scene.representation, p.value)) as usize;
        n += 1;
    }
    let m = n.max(1) as f64;
    Ok(HeldOut {
        method: method.to_string(),
        mae: sum / m,
        rmse: (sq / m).sqrt(),
        within: within as f64 / m,
        covered: n,
        total: o.eval.len(),
    })
}

/// Per scene: `nearest`, `adhoc` and S³ with `model` (`None`: the built-in one) at its own
/// sample rate and, when that is not 1, at 1, on its evaluation points, in that order.
pub fn held_out_table(own: &[OwnScene], model: Option<PathBuf>) -> Result<Vec<Vec<HeldOut>>> {
    use crate::expand::s3::{S3Expander, S3Params};
    use crate::expand::{adhoc, make_expander, nearest, ExpandConfig};
    let cfg = ExpandConfig::default();
    let nn = make_expander(nearest::ID, &cfg)?;
    let ah = make_expander(adhoc::ID, &cfg)?;
    let s3 = |sample_rate: Option<f32>| {
        // Every expanded pixel (no floor): the held-out points are compared at the coverage
        // the fits were recorded at (docs/TRAINING.md, recipe 5).
        S3Expander::new(&S3Params {
            model: model.clone(),
            sample_rate,
            min_confidence: 0.0,
            ..Default::default()
        })
    };
    let own_rate = s3(None)?;
    let mut s3s = vec![(format!("s3 (rate {})", own_rate.sample_rate), own_rate)];
    if s3s[0].1.sample_rate != 1.0 {
        s3s.push(("s3 (rate 1)".into(), s3(Some(1.0))?));
    }
    own.iter()
        .map(|o| {
            let mut rows = vec![
                held_out(o, "nearest", nn.as_ref())?,
                held_out(o, "adhoc", ah.as_ref())?,
            ];
            for (label, e) in &s3s {
                rows.push(held_out(o, label, e)?);
            }
            Ok(rows)
        })
        .collect()
}

/// The before / after tables of a fitting run, as Markdown: the baselines and S³ before from
/// `before`, S³ fitted from `after` (both from [`held_out_table`]).
pub fn held_out_markdown(
    own: &[OwnScene],
    before: &[Vec<HeldOut>],
    after: &[Vec<HeldOut>],
) -> String {
    let mut out = String::new();
    for (o, (b, a)) in own.iter().zip(before.iter().zip(after)) {
        let unit = o.scene.representation.unit();
        out.push_str(&format!(
            "{}: {} evaluation points never trained on (G_exp alone, guidance none)\n",
            o.name,
            o.eval.len()
        ));
        out.push_str(&format!(
            "| method | MAE ({unit}) | RMSE ({unit}) | within τ | covered |\n|---|---|---|---|---|\n"
        ));
        let mut row = |label: &str, h: &HeldOut| {
            out.push_str(&format!(
                "| {label} | {:.3} | {:.3} | {:.1} % | {} of {} |\n",
                h.mae,
                h.rmse,
                100.0 * h.within,
                h.covered,
                h.total
            ))
        };
        for h in b.iter().take(2) {
            row(&h.method, h);
        }
        for (when, hs) in [("before fitting", b), ("fitted", a)] {
            for h in hs.iter().skip(2) {
                let rate = h.method.trim_start_matches("s3 ");
                row(&format!("s3 {when} {rate}"), h);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(w: usize, h: usize) -> SparseSignal {
        let points = (0..h)
            .flat_map(|y| {
                (0..w).map(move |x| SparsePoint {
                    x: x as u32,
                    y: y as u32,
                    value: (x + y) as f32,
                })
            })
            .collect();
        SparseSignal {
            width: w,
            height: h,
            points,
            source: "test".into(),
        }
    }

    #[test]
    fn a_hold_out_splits_the_points_without_overlap() {
        let own = grid(20, 20);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let (kept, targets) = hold_out(&own, 0.25, &mut rng);
        let held = targets.data.iter().filter(|v| v.is_finite()).count();
        assert_eq!(kept.points.len() + held, 400);
        assert!((60..140).contains(&held), "{held} of 400 held out at 25 %");
        for p in &kept.points {
            assert!(targets.get(p.x as usize, p.y as usize).is_nan());
        }
        // The held-out values are the points' own.
        for (i, v) in targets.data.iter().enumerate() {
            if v.is_finite() {
                assert_eq!(*v, ((i % 20) + i / 20) as f32);
            }
        }
    }
}
