//! Sparse signals: from a file, from LiDAR, or drawn from the ground truth with a seed.

pub mod lidar;
pub mod sample;

use rand::SeedableRng;
use serde::Serialize;

pub use sample::SampleSpec;

use crate::scene::{Representation, Scene};
use crate::{Error, Map, Result};

/// One sparse measurement at an integer pixel, in the scene's representation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SparsePoint {
    pub x: u32,
    pub y: u32,
    pub value: f32,
}

/// A sparse signal G: points plus where they came from.
#[derive(Clone, Debug)]
pub struct SparseSignal {
    pub width: usize,
    pub height: usize,
    pub points: Vec<SparsePoint>,
    /// Human-readable origin, e.g. `uniform:0.15 of GT (seed 0)`.
    pub source: String,
}

/// What a report says about the signal.
#[derive(Clone, Debug, Serialize)]
pub struct SignalInfo {
    pub source: String,
    pub points: usize,
    /// Points as a fraction of all pixels.
    pub density: f64,
    /// Points as a fraction of valid ground-truth pixels (null without GT).
    pub density_of_valid_gt: Option<f64>,
}

impl SparseSignal {
    /// Every valid pixel of `map` becomes a point (row-major order).
    pub fn from_map(map: &Map, source: impl Into<String>) -> Self {
        let points = (0..map.height)
            .flat_map(|y| (0..map.width).map(move |x| (x, y)))
            .filter_map(|(x, y)| {
                let v = map.get(x, y);
                (!v.is_nan()).then_some(SparsePoint {
                    x: x as u32,
                    y: y as u32,
                    value: v,
                })
            })
            .collect();
        SparseSignal {
            width: map.width,
            height: map.height,
            points,
            source: source.into(),
        }
    }

    pub fn to_map(&self) -> Map {
        let mut m = Map::invalid(self.width, self.height);
        for p in &self.points {
            m.set(p.x as usize, p.y as usize, p.value);
        }
        m
    }

    /// `true` at every pixel that holds a point.
    pub fn mask(&self) -> Vec<bool> {
        let mut m = vec![false; self.width * self.height];
        for p in &self.points {
            m[p.y as usize * self.width + p.x as usize] = true;
        }
        m
    }

    pub fn density(&self) -> f64 {
        self.points.len() as f64 / (self.width * self.height).max(1) as f64
    }

    pub fn info(&self, gt: Option<&Map>) -> SignalInfo {
        SignalInfo {
            source: self.source.clone(),
            points: self.points.len(),
            density: self.density(),
            density_of_valid_gt: gt
                .map(|g| self.points.len() as f64 / g.count_valid().max(1) as f64),
        }
    }
}

/// Builds the scene's sparse signal.
///
/// * no `--sample`: the sparse file, else the projected LiDAR, else `uniform:0.15` of the GT;
/// * `--sample`: drawn from the GT, or (without GT) from the file/LiDAR signal; `lines:N` on a
///   scene with a LiDAR scan slices the scan by elevation instead.
pub fn build_signal(scene: &Scene, sample: Option<SampleSpec>, seed: u64) -> Result<SparseSignal> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let lidar_hits = lidar_hits(scene)?;
    let raw = if let Some(m) = &scene.sparse {
        let name = scene.sparse_name.clone().unwrap_or_else(|| "file".into());
        Some(SparseSignal::from_map(m, format!("file {name}")))
    } else if let Some(hits) = &lidar_hits {
        Some(lidar::hits_to_signal(scene, hits, "LiDAR")?)
    } else {
        None
    };
    let signal = match (sample, &scene.gt, raw) {
        (None, _, Some(raw)) => raw,
        (None, Some(gt), None) => sample::uniform(gt, 0.15, &mut rng, "GT", seed)?,
        (None, None, None) => {
            return Err(Error::input(
                "sparse signal",
                "none available: give --sparse FILE, --lidar FILE.bin, or a ground truth to sample from",
            ))
        }
        (Some(SampleSpec::Lines(n)), _, _) if lidar_hits.is_some() => {
            let hits = lidar_hits.as_deref().unwrap_or(&[]);
            let kept = lidar::slice_by_elevation(hits, n);
            lidar::hits_to_signal(scene, &kept, &format!("lines:{n} (LiDAR elevation slicing, 0.4° bins)"))?
        }
        (Some(spec), gt, raw) => {
            let (pool, pool_name) = match (gt, &raw) {
                (Some(gt), _) => (gt.clone(), "GT".to_string()),
                (None, Some(r)) => (r.to_map(), r.source.clone()),
                (None, None) => {
                    return Err(Error::param(
                        "sample",
                        "needs a ground truth (or a sparse file / LiDAR scan) to draw from",
                    ))
                }
            };
            match spec {
                SampleSpec::Uniform(f) => sample::uniform(&pool, f, &mut rng, &pool_name, seed)?,
                SampleSpec::Lines(n) => sample::row_lines(&pool, n, &pool_name)?,
                SampleSpec::Radar(n) => {
                    let horizon = scene.calib.as_ref().map(|c| c.cy);
                    sample::radar(&pool, n, horizon, &mut rng, &pool_name, seed)?
                }
            }
        }
    };
    if signal.points.is_empty() {
        return Err(Error::input(
            "sparse signal",
            format!("{} has zero points", signal.source),
        ));
    }
    if scene.representation == Representation::Depth && signal.points.iter().any(|p| p.value <= 0.0)
    {
        return Err(Error::input(
            "sparse signal",
            "depth values must be positive",
        ));
    }
    Ok(signal)
}

fn lidar_hits(scene: &Scene) -> Result<Option<Vec<lidar::LidarHit>>> {
    let (Some(scan), Some(calib)) = (&scene.lidar, &scene.calib) else {
        return Ok(None);
    };
    let Some(lc) = &calib.lidar else {
        return Ok(None);
    };
    Ok(Some(lidar::project(
        scan,
        lc,
        scene.width(),
        scene.height(),
    )))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{load_scene, SceneSpec};

    #[test]
    fn a_sparse_file_wins_over_the_default_sample_and_sampling_draws_from_the_gt() {
        let mut scene = load_scene(&SceneSpec::default()).unwrap();
        // Default: 15 % of the GT.
        let s = build_signal(&scene, None, 0).unwrap();
        assert!(s.source.starts_with("uniform:0.15 of GT"), "{}", s.source);
        // A sparse file is used as it is …
        let mut m = Map::invalid(scene.width(), scene.height());
        m.set(3, 4, 20.0);
        scene.sparse = Some(m);
        scene.sparse_name = Some("pts.png".into());
        let s = build_signal(&scene, None, 0).unwrap();
        assert_eq!(
            s.points,
            vec![SparsePoint {
                x: 3,
                y: 4,
                value: 20.0
            }]
        );
        assert_eq!(s.source, "file pts.png");
        // … unless --sample asks to draw from the GT.
        let s = build_signal(&scene, Some(SampleSpec::Lines(2)), 0).unwrap();
        assert!(
            s.points.len() > 1000 && s.source.contains("row bands of GT"),
            "{}",
            s.source
        );
        // Without GT, sampling draws from the file's points.
        scene.gt = None;
        let s = build_signal(&scene, Some(SampleSpec::Uniform(1.0)), 0).unwrap();
        assert_eq!(s.points.len(), 1);
    }

    #[test]
    fn no_source_and_zero_points_are_errors() {
        let mut scene = load_scene(&SceneSpec::default()).unwrap();
        scene.gt = None;
        let e = build_signal(&scene, None, 0).unwrap_err().to_string();
        assert!(e.contains("--sparse"), "{e}");
        scene.sparse = Some(Map::invalid(scene.width(), scene.height()));
        let e = build_signal(&scene, None, 0).unwrap_err().to_string();
        assert!(e.contains("zero points"), "{e}");
    }
}
