//! Sparse signals drawn from a dense (or denser) map with a seed.

use rand::Rng;
use rand_distr::{Distribution, Normal};

use super::{SparsePoint, SparseSignal};
use crate::{Error, Map, Result};

/// `--sample` values.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SampleSpec {
    /// Each valid pixel kept with this probability (the GSM protocol uses 0.15).
    Uniform(f64),
    /// Keep N scan lines.
    Lines(u32),
    /// N noisy points in a horizontal band (radar emulation).
    Radar(u32),
}

/// The `--sample` text that parses back to the same spec.
impl std::fmt::Display for SampleSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SampleSpec::Uniform(x) => write!(f, "uniform:{x}"),
            SampleSpec::Lines(n) => write!(f, "lines:{n}"),
            SampleSpec::Radar(n) => write!(f, "radar:{n}"),
        }
    }
}

impl std::str::FromStr for SampleSpec {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let (kind, arg) = s
            .split_once(':')
            .ok_or_else(|| format!("'{s}': expected uniform:FRACTION, lines:N or radar:N"))?;
        match kind {
            "uniform" => {
                let f: f64 = arg
                    .parse()
                    .map_err(|_| format!("'{arg}' is not a fraction"))?;
                if !(f > 0.0 && f <= 1.0) {
                    return Err(format!("uniform fraction must be in (0, 1], got {f}"));
                }
                Ok(SampleSpec::Uniform(f))
            }
            "lines" | "radar" => {
                let n: u32 = arg.parse().map_err(|_| format!("'{arg}' is not a count"))?;
                if n == 0 {
                    return Err(format!("{kind} count must be at least 1"));
                }
                Ok(if kind == "lines" {
                    SampleSpec::Lines(n)
                } else {
                    SampleSpec::Radar(n)
                })
            }
            _ => Err(format!(
                "unknown sampling '{kind}' (uniform, lines or radar)"
            )),
        }
    }
}

/// Keeps each valid pixel of `pool` with probability `fraction`.
pub fn uniform(
    pool: &Map,
    fraction: f64,
    rng: &mut impl Rng,
    pool_name: &str,
    seed: u64,
) -> Result<SparseSignal> {
    if !(fraction > 0.0 && fraction <= 1.0) {
        return Err(Error::param(
            "sample",
            format!("uniform fraction must be in (0, 1], got {fraction}"),
        ));
    }
    let mut points = Vec::new();
    for y in 0..pool.height {
        for x in 0..pool.width {
            let v = pool.get(x, y);
            if !v.is_nan() && rng.random::<f64>() < fraction {
                points.push(SparsePoint {
                    x: x as u32,
                    y: y as u32,
                    value: v,
                });
            }
        }
    }
    Ok(SparseSignal {
        width: pool.width,
        height: pool.height,
        points,
        source: format!("uniform:{fraction} of {pool_name} (seed {seed})"),
    })
}

/// Keeps every valid pixel on `n` image rows spread evenly over the rows that hold valid values
/// (scan-line emulation when no 3-D points exist).
pub fn row_lines(pool: &Map, n: u32, pool_name: &str) -> Result<SparseSignal> {
    let rows: Vec<usize> = (0..pool.height)
        .filter(|&y| (0..pool.width).any(|x| !pool.get(x, y).is_nan()))
        .collect();
    let (Some(&first), Some(&last)) = (rows.first(), rows.last()) else {
        return Err(Error::param(
            "sample",
            format!("lines: {pool_name} has no valid pixel"),
        ));
    };
    let span = (last - first + 1) as f64;
    let mut chosen: Vec<usize> = (0..n)
        .map(|i| first + (((i as f64 + 0.5) * span / n as f64) as usize).min(last - first))
        .collect();
    chosen.dedup();
    let mut points = Vec::new();
    for &y in &chosen {
        for x in 0..pool.width {
            let v = pool.get(x, y);
            if !v.is_nan() {
                points.push(SparsePoint {
                    x: x as u32,
                    y: y as u32,
                    value: v,
                });
            }
        }
    }
    Ok(SparseSignal {
        width: pool.width,
        height: pool.height,
        points,
        source: format!("lines:{n} (row bands of {pool_name})"),
    })
}

/// Radar emulation: `n` points drawn from the valid pixels in a horizontal band around the
/// horizon row (the calibration's `cy`, else the image centre; band = ±10 % of the height), each
/// moved by lateral noise (σ = 2 px in x, 1 px in y) and given 3 % relative value noise.
pub fn radar(
    pool: &Map,
    n: u32,
    horizon: Option<f64>,
    rng: &mut impl Rng,
    pool_name: &str,
    seed: u64,
) -> Result<SparseSignal> {
    let h = pool.height as f64;
    let centre = horizon.unwrap_or(h / 2.0).clamp(0.0, h - 1.0);
    let half = (0.1 * h).max(1.0);
    let y0 = (centre - half).max(0.0) as usize;
    let y1 = ((centre + half) as usize).min(pool.height - 1);
    let mut candidates: Vec<(usize, usize)> = (y0..=y1)
        .flat_map(|y| (0..pool.width).map(move |x| (x, y)))
        .filter(|&(x, y)| !pool.get(x, y).is_nan())
        .collect();
    if candidates.is_empty() {
        return Err(Error::param(
            "sample",
            format!("radar: {pool_name} has no valid pixel in rows {y0}..{y1}"),
        ));
    }
    let jitter_x = Normal::new(0.0, 2.0).map_err(|e| Error::input("radar", e.to_string()))?;
    let jitter_y = Normal::new(0.0, 1.0).map_err(|e| Error::input("radar", e.to_string()))?;
    let rel = Normal::new(0.0, 0.03).map_err(|e| Error::input("radar", e.to_string()))?;
    let mut taken = vec![false; pool.width * pool.height];
    let mut points = Vec::new();
    let k = (n as usize).min(candidates.len());
    for i in 0..k {
        let j = rng.random_range(i..candidates.len());
        candidates.swap(i, j);
        let (x, y) = candidates[i];
        let v = pool.get(x, y) * (1.0 + rel.sample(rng) as f32);
        let nx = (x as f64 + jitter_x.sample(rng))
            .round()
            .clamp(0.0, pool.width as f64 - 1.0) as usize;
        let ny = (y as f64 + jitter_y.sample(rng))
            .round()
            .clamp(0.0, h - 1.0) as usize;
        if v > 0.0 && !taken[ny * pool.width + nx] {
            taken[ny * pool.width + nx] = true;
            points.push(SparsePoint {
                x: nx as u32,
                y: ny as u32,
                value: v,
            });
        }
    }
    Ok(SparseSignal {
        width: pool.width,
        height: pool.height,
        points,
        source: format!("radar:{n} from {pool_name} (seed {seed})"),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn ramp() -> Map {
        Map::from_values(100, 80, (0..8000).map(|i| 1.0 + (i % 100) as f32).collect())
    }

    #[test]
    fn parse_specs() {
        assert_eq!("uniform:0.15".parse(), Ok(SampleSpec::Uniform(0.15)));
        assert_eq!("lines:4".parse(), Ok(SampleSpec::Lines(4)));
        assert_eq!("radar:40".parse(), Ok(SampleSpec::Radar(40)));
        assert!("uniform:2".parse::<SampleSpec>().is_err());
        assert!("lines:0".parse::<SampleSpec>().is_err());
        assert!("grid:3".parse::<SampleSpec>().is_err());
    }

    #[test]
    fn uniform_is_seeded_and_near_the_fraction() {
        let m = ramp();
        let mut a = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut b = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let s1 = uniform(&m, 0.15, &mut a, "GT", 3).unwrap();
        let s2 = uniform(&m, 0.15, &mut b, "GT", 3).unwrap();
        assert_eq!(s1.points, s2.points);
        let frac = s1.points.len() as f64 / 8000.0;
        assert!((frac - 0.15).abs() < 0.015, "{frac}");
        assert!(s1
            .points
            .iter()
            .all(|p| p.value == m.get(p.x as usize, p.y as usize)));
    }

    #[test]
    fn lines_keep_n_rows() {
        let s = row_lines(&ramp(), 4, "GT").unwrap();
        let mut rows: Vec<u32> = s.points.iter().map(|p| p.y).collect();
        rows.dedup();
        assert_eq!(rows, vec![10, 30, 50, 70]);
        assert_eq!(s.points.len(), 400);
    }

    #[test]
    fn radar_stays_in_band() {
        let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let s = radar(&ramp(), 30, None, &mut r, "GT", 1).unwrap();
        assert!(s.points.len() >= 25 && s.points.len() <= 30);
        assert!(
            s.points.iter().all(|p| (28..=52).contains(&p.y)),
            "{:?}",
            s.points
        );
    }
}
