//! Raw LiDAR → sparse depth: project every velodyne point into the left image through the KITTI
//! calibration (z > 0, inside the image, nearest point wins per pixel).

use super::{SparsePoint, SparseSignal};
use crate::scene::{LidarCalib, Representation, Scene, VeloPoint};
use crate::{Error, Result};

/// A projected LiDAR return.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LidarHit {
    pub x: u32,
    pub y: u32,
    pub depth_m: f32,
    pub elevation_deg: f32,
}

/// Projects a scan into a `width × height` image; one hit per pixel, the nearest.
pub fn project(
    scan: &[VeloPoint],
    calib: &LidarCalib,
    width: usize,
    height: usize,
) -> Vec<LidarHit> {
    let mut best: Vec<Option<LidarHit>> = vec![None; width * height];
    for p in scan {
        let Some((u, v, z)) = calib.project([p.x as f64, p.y as f64, p.z as f64]) else {
            continue;
        };
        let (x, y) = (u.round(), v.round());
        if x < 0.0 || y < 0.0 || x >= width as f64 || y >= height as f64 {
            continue;
        }
        let i = y as usize * width + x as usize;
        let hit = LidarHit {
            x: x as u32,
            y: y as u32,
            depth_m: z as f32,
            elevation_deg: p.elevation_deg(),
        };
        if best[i].is_none_or(|b| hit.depth_m < b.depth_m) {
            best[i] = Some(hit);
        }
    }
    best.into_iter().flatten().collect()
}

/// Keeps `n` scan lines: elevation is binned in 0.4° steps from +2° downwards (the HDL-64E
/// spacing the Pseudo-LiDAR++ 4-beam protocol assumes, 64 bins) and the `n` bins
/// `floor(i·64/n)`, i = 0…n−1, are kept (n = 4: bins 0, 16, 32, 48).
pub fn slice_by_elevation(hits: &[LidarHit], n: u32) -> Vec<LidarHit> {
    const BINS: u32 = 64;
    const TOP_DEG: f32 = 2.0;
    const STEP_DEG: f32 = 0.4;
    let n = n.clamp(1, BINS);
    let mut keep = [false; BINS as usize];
    for i in 0..n {
        keep[(i * BINS / n) as usize] = true;
    }
    hits.iter()
        .copied()
        .filter(|h| {
            let b = ((TOP_DEG - h.elevation_deg) / STEP_DEG).floor();
            (0.0..BINS as f32).contains(&b) && keep[b as usize]
        })
        .collect()
}

/// Turns hits into a signal in the scene's representation (disparity needs a stereo calib).
pub fn hits_to_signal(scene: &Scene, hits: &[LidarHit], what: &str) -> Result<SparseSignal> {
    let calib = scene.calib.as_ref();
    let points = hits
        .iter()
        .map(|h| {
            let value = match scene.representation {
                Representation::Depth => Some(h.depth_m),
                Representation::Disparity => calib
                    .filter(|c| c.has_stereo())
                    .and_then(|c| c.disparity_from_depth(h.depth_m as f64))
                    .map(|d| d as f32),
            };
            value.map(|value| SparsePoint { x: h.x, y: h.y, value })
        })
        .collect::<Option<Vec<_>>>()
        .ok_or_else(|| {
            Error::input(
                "LiDAR",
                "depth → disparity needs a calibration with focal length and baseline: the calib file has no P3 (or give --focal/--baseline)",
            )
        })?;
    let name = scene.lidar_name.clone().unwrap_or_default();
    Ok(SparseSignal {
        width: scene.width(),
        height: scene.height(),
        points: points.into_iter().filter(|p| p.value > 0.0).collect(),
        source: format!("{what} {name}").trim().to_string(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn calib() -> LidarCalib {
        // Camera looking along velodyne x; image axes: u right (−y), v down (−z).
        LidarCalib {
            p2: [
                [100.0, 0.0, 50.0, 0.0],
                [0.0, 100.0, 40.0, 0.0],
                [0.0, 0.0, 1.0, 0.0],
            ],
            r0_rect: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            cam_from_velo: [
                [0.0, -1.0, 0.0, 0.0],
                [0.0, 0.0, -1.0, 0.0],
                [1.0, 0.0, 0.0, 0.0],
            ],
        }
    }

    #[test]
    fn projection_keeps_the_nearest_and_drops_points_behind() {
        let p = |x, y, z| VeloPoint {
            x,
            y,
            z,
            reflectance: 0.0,
        };
        let scan = [
            p(10.0, 0.0, 0.0),
            p(5.0, 0.0, 0.0),
            p(-3.0, 0.0, 0.0),
            p(10.0, 1.0, -0.5),
            p(1.0, 50.0, 0.0),
        ];
        let hits = project(&scan, &calib(), 100, 80);
        // (10,0,0) and (5,0,0) land on the principal point: the nearer wins.
        let centre: Vec<_> = hits.iter().filter(|h| (h.x, h.y) == (50, 40)).collect();
        assert_eq!(centre.len(), 1);
        assert_eq!(centre[0].depth_m, 5.0);
        // (10, 1, −0.5): u = 50 − 100·1/10 = 40, v = 40 + 100·0.5/10 = 45.
        assert!(hits
            .iter()
            .any(|h| (h.x, h.y) == (40, 45) && h.depth_m == 10.0));
        // Behind the camera and outside the image: gone.
        assert_eq!(hits.len(), 2);
    }

    #[test]
    fn elevation_slicing_keeps_exactly_n_lines() {
        let hits: Vec<LidarHit> = (0..64)
            .map(|b| LidarHit {
                x: 0,
                y: b,
                depth_m: 1.0,
                elevation_deg: 2.0 - 0.4 * b as f32 - 0.2,
            })
            .collect();
        for n in [1u32, 3, 4, 5, 16, 64] {
            assert_eq!(slice_by_elevation(&hits, n).len(), n as usize, "{n}");
        }
        let four: Vec<u32> = slice_by_elevation(&hits, 4).iter().map(|h| h.y).collect();
        assert_eq!(four, vec![0, 16, 32, 48]);
    }
}
