//! Held-out validation of a model during and after training: each validation signal's rows
//! (G_exp error, coverage, C's calibration) on the validation samples.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::net::Model;
use super::samples::lidar_rows;
use crate::learn::sample::{tolerance, Sample};
use crate::model::InputSpec;
use crate::scene::Representation;
use crate::signal::{sample, SparsePoint};
use crate::Result;

/// One held-out score, averaged over a set of held-out scenes: output guidance (Eq. 3) over
/// every non-source pixel with a GT and a D; on scenes without a D, G_exp alone over the pixels
/// S³ covers (`nearest` on the same pixels). Errors in units of τ ([`tolerance`]: px on
/// disparity scenes), "bad" = error > 3τ (bad-3 in disparity).
#[derive(Clone, Debug)]
pub struct ValRow {
    /// `synthetic`, or the real frames' dataset.
    pub set: String,
    pub signal: ValSignal,
    /// "px" when every scene of the set is in disparity, else "τ".
    pub unit: &'static str,
    /// Mean error with S³ (at [`validation_rate`]) and `nearest`.
    pub s3: f64,
    pub nearest: f64,
    /// The matcher alone, where the scenes have a D.
    pub matcher: Option<f64>,
    /// Bad (%) of S³ and `nearest`.
    pub s3_bad3: f64,
    pub nearest_bad3: f64,
    /// Share of the scored pixels (GT, not a source) that S³ covers on the scenes without a D
    /// (1 where every scene has one).
    pub coverage: f64,
}

impl std::fmt::Display for ValRow {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let u = self.unit;
        write!(
            f,
            "{} {}: s3 {:.3} {u} / {:.2} %, nearest {:.3} {u} / {:.2} %",
            self.set, self.signal, self.s3, self.s3_bad3, self.nearest, self.nearest_bad3
        )?;
        if let Some(m) = self.matcher {
            write!(f, ", matcher {m:.3} {u}")?;
        }
        if self.coverage < 1.0 {
            write!(f, ", S³ covers {:.1} %", 100.0 * self.coverage)?;
        }
        Ok(())
    }
}

/// A signal the held-out scenes are scored with.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ValSignal {
    /// Uniform at this density.
    Uniform(f64),
    /// [`lidar_rows`]: every `every`-th row, a `fraction` of each.
    Rows { every: usize, fraction: f64 },
}

impl std::fmt::Display for ValSignal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            ValSignal::Uniform(d) => write!(f, "{:.1} %", 100.0 * d),
            ValSignal::Rows { every, fraction } => {
                write!(f, "rows every {every} px at {:.0} %", 100.0 * fraction)
            }
        }
    }
}

/// The signals the held-out scenes are scored with: uniform 15 % and 2 %, and LiDAR-like rows
/// (every 4th row at 40 %, 10 % of the pixels, about KITTI's layout).
pub const VAL_SIGNALS: [ValSignal; 3] = [
    ValSignal::Uniform(0.15),
    ValSignal::Uniform(0.02),
    ValSignal::Rows {
        every: 4,
        fraction: 0.4,
    },
];

/// The sample rate held-out scores use: points models are made to expand every point (1),
/// patch models at theirs (the defaults of models without `superdense.sample_rate`).
pub(crate) fn validation_rate(net: &Model) -> f32 {
    match net {
        Model::Points(_) => crate::model::POINTS_SAMPLE_RATE,
        Model::Patches(_) => crate::model::PATCH_SAMPLE_RATE,
    }
}

/// Scores `net` on held-out scenes (see [`ValRow`]), one row per set and signal: the same
/// patches, merge (Eq. 1/2, the inference code's accumulator) and fusion as
/// `superdense run --expansion s3 --guidance output` (or `none` without a D).
pub fn validate(
    net: &Model,
    patch: usize,
    spec: &InputSpec,
    val: &[Sample],
) -> Result<Vec<ValRow>> {
    use crate::expand::aggregate::Accumulator;
    use crate::expand::s3::{add_patch, S3Params};
    use crate::expand::{make_expander, nearest, ExpandConfig};
    use crate::guide::output::fuse;
    // The CLI's default seed 0 (the rate is the model kind's: validation_rate).
    let cli = S3Params::default();
    let nearest = make_expander(nearest::ID, &ExpandConfig::default())?;
    let rate = validation_rate(net);
    let pp = patch * patch;
    let set_of = |s: &Sample| match s.name.split_once('/') {
        Some((set, _)) => set.to_string(),
        None => "synthetic".to_string(),
    };
    let mut sets: Vec<String> = Vec::new();
    for s in val {
        if !sets.contains(&set_of(s)) {
            sets.push(set_of(s));
        }
    }
    let mut rows = Vec::new();
    for set in &sets {
        let members: Vec<&Sample> = val.iter().filter(|s| set_of(s) == *set).collect();
        let all_disparity = members.iter().all(|s| s.repr == Representation::Disparity);
        let all_with_d = members.iter().all(|s| s.base.is_some());
        for &kind in &VAL_SIGNALS {
            // Sums of: S³ error, nearest error, matcher error, S³ bad, nearest bad, n, and the
            // pixels scored on scenes without D and the ones of those S³ covered.
            let mut sum = [0f64; 8];
            for (i, s) in members.iter().enumerate() {
                let gt = &s.gt;
                let mut rng = ChaCha8Rng::seed_from_u64(i as u64);
                let signal = match kind {
                    ValSignal::Uniform(d) => sample::uniform(gt, d, &mut rng, "held-out GT", 0)?,
                    ValSignal::Rows { every, fraction } => {
                        lidar_rows(gt, every, i % every, fraction, &mut rng)?
                    }
                };
                let chosen = crate::model::sample_points(signal.points.len(), rate, cli.seed);
                let centres: Vec<SparsePoint> = chosen.iter().map(|&k| signal.points[k]).collect();
                let (w, h) = (signal.width, signal.height);
                let mut acc = Accumulator::new(w, h);
                if !centres.is_empty() {
                    let conf = net.values(spec, patch, &s.left, &signal, &centres)?;
                    // A diverged network (NaN) is an error, not a score.
                    crate::model::check_confidences(
                        std::path::Path::new("the network being trained"),
                        "confidence",
                        &conf,
                        patch,
                    )?;
                    for (pt, cp) in centres.iter().zip(conf.chunks(pp)) {
                        add_patch(&mut acc, pt, cp, patch);
                    }
                }
                let expanded = acc.finish(&signal, centres.len());
                let nn = nearest.expand(&s.left, &signal)?;
                let (s3, nn) = match &s.base {
                    Some(d) => (fuse(&expanded, d)?, fuse(&nn, d)?),
                    None => (expanded.value, nn.value),
                };
                let source = signal.mask();
                for p in 0..w * h {
                    let t = gt.data[p];
                    if source[p] || !t.is_finite() {
                        continue;
                    }
                    let d = match &s.base {
                        Some(b) if !b.data[p].is_finite() => continue,
                        Some(b) => Some(b.data[p]),
                        None => {
                            sum[6] += 1.0;
                            // Matched coverage: the pixels both cover (nearest stops at
                            // its largest distance).
                            if !(s3.data[p].is_finite() && nn.data[p].is_finite()) {
                                continue;
                            }
                            sum[7] += 1.0;
                            None
                        }
                    };
                    let tau = tolerance(s.repr, t);
                    let (e3, en) = ((s3.data[p] - t).abs() / tau, (nn.data[p] - t).abs() / tau);
                    sum[0] += e3 as f64;
                    sum[1] += en as f64;
                    sum[2] += d.map_or(0.0, |d| ((d - t).abs() / tau) as f64);
                    sum[3] += (e3 > 3.0) as u8 as f64;
                    sum[4] += (en > 3.0) as u8 as f64;
                    sum[5] += 1.0;
                }
            }
            let n = sum[5].max(1.0);
            let with_d_n = (sum[5] - sum[7]).max(1.0);
            rows.push(ValRow {
                set: set.clone(),
                signal: kind,
                unit: if all_disparity { "px" } else { "τ" },
                s3: sum[0] / n,
                nearest: sum[1] / n,
                matcher: all_with_d.then_some(sum[2] / with_d_n),
                s3_bad3: 100.0 * sum[3] / n,
                nearest_bad3: 100.0 * sum[4] / n,
                coverage: if sum[6] > 0.0 { sum[7] / sum[6] } else { 1.0 },
            });
        }
    }
    Ok(rows)
}
