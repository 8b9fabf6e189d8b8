//! Calibration: Middlebury `calib.txt`, KITTI object calib (P2, P3, R0_rect, Tr_velo_to_cam),
//! KITTI stereo / raw `calib_cam_to_cam` (P_rect_02, P_rect_03), a bare 3×3 intrinsic matrix
//! (KITTI depth completion's `intrinsics/*.txt`: no baseline), or focal length and baseline
//! given directly.
//!
//! Depth ⇄ disparity: `Z = f·B / (d + doffs)`.

use std::path::Path;

use crate::{Error, Result};

/// What the KITTI object calib adds: the chain that projects velodyne points into image 2.
#[derive(Clone, Debug, PartialEq)]
pub struct LidarCalib {
    /// Projection of rectified camera coordinates into the left colour image (3×4).
    pub p2: [[f64; 4]; 3],
    /// Rectifying rotation (3×3).
    pub r0_rect: [[f64; 3]; 3],
    /// Velodyne → camera 0 rigid transform (3×4).
    pub cam_from_velo: [[f64; 4]; 3],
}

impl LidarCalib {
    /// Projects a velodyne point: returns (u, v, depth_m) in image 2, or `None` behind the camera.
    pub fn project(&self, p: [f64; 3]) -> Option<(f64, f64, f64)> {
        let t = &self.cam_from_velo;
        let cam: [f64; 3] =
            std::array::from_fn(|r| t[r][0] * p[0] + t[r][1] * p[1] + t[r][2] * p[2] + t[r][3]);
        let r = &self.r0_rect;
        let rect: [f64; 3] =
            std::array::from_fn(|i| r[i][0] * cam[0] + r[i][1] * cam[1] + r[i][2] * cam[2]);
        let q = &self.p2;
        let img: [f64; 3] = std::array::from_fn(|i| {
            q[i][0] * rect[0] + q[i][1] * rect[1] + q[i][2] * rect[2] + q[i][3]
        });
        if rect[2] <= 0.0 || img[2] <= 0.0 {
            return None;
        }
        Some((img[0] / img[2], img[1] / img[2], rect[2]))
    }
}

/// Pinhole stereo calibration of the left image.
#[derive(Clone, Debug, PartialEq)]
pub struct Calib {
    pub focal_px: f64,
    pub cx: f64,
    pub cy: f64,
    /// Stereo baseline in metres (0 when unknown: then no depth ⇄ disparity conversion).
    pub baseline_m: f64,
    /// Difference of the principal points (Middlebury `doffs`), px.
    pub doffs_px: f64,
    /// Disparity levels suggested by the dataset (Middlebury `ndisp`).
    pub ndisp: Option<u32>,
    pub lidar: Option<LidarCalib>,
}

impl Calib {
    /// True when depth and disparity can be converted into each other.
    pub fn has_stereo(&self) -> bool {
        self.focal_px > 0.0 && self.baseline_m > 0.0
    }

    /// Depth (m) of a disparity (px); `None` when `d + doffs ≤ 0`.
    pub fn depth_from_disparity(&self, d: f64) -> Option<f64> {
        let den = d + self.doffs_px;
        (den > 0.0).then(|| self.focal_px * self.baseline_m / den)
    }

    /// Disparity (px) of a depth (m).
    pub fn disparity_from_depth(&self, z: f64) -> Option<f64> {
        (z > 0.0).then(|| self.focal_px * self.baseline_m / z - self.doffs_px)
    }

    /// The calibration of the same camera with images resized by `f`.
    pub fn scaled(&self, f: f64) -> Calib {
        let mut c = self.clone();
        c.focal_px *= f;
        c.cx *= f;
        c.cy *= f;
        c.doffs_px *= f;
        c.ndisp = self.ndisp.map(|n| ((n as f64) * f).ceil() as u32);
        if let Some(l) = &mut c.lidar {
            for row in l.p2.iter_mut().take(2) {
                for v in row.iter_mut() {
                    *v *= f;
                }
            }
        }
        c
    }

    /// A calibration from focal length and baseline alone (principal point at the centre).
    pub fn from_focal_baseline(
        focal_px: f64,
        baseline_m: f64,
        width: usize,
        height: usize,
    ) -> Calib {
        Calib {
            focal_px,
            cx: width as f64 / 2.0,
            cy: height as f64 / 2.0,
            baseline_m,
            doffs_px: 0.0,
            ndisp: None,
            lidar: None,
        }
    }
}

pub fn read(path: &Path) -> Result<Calib> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::read(path, e))?;
    parse(&text).map_err(|r| Error::format(path, r))
}

/// Parses either format, told apart by their keys.
pub fn parse(text: &str) -> Result<Calib, String> {
    if text.lines().any(|l| l.trim_start().starts_with("cam0")) {
        parse_middlebury(text)
    } else if text.lines().any(|l| {
        let l = l.trim_start();
        l.starts_with("P2:") || l.starts_with("P_rect_02:")
    }) {
        parse_kitti(text)
    } else if let Some(k) = bare_intrinsics(text) {
        k
    } else {
        Err(
            "not a calibration file: neither Middlebury (cam0=…) nor KITTI (P2: … / P_rect_02: …) \
             keys found, nor a bare 3x3 intrinsic matrix"
                .into(),
        )
    }
}

/// A file of exactly nine numbers, a 3×3 intrinsic matrix K (focal, principal point; no
/// baseline). `None` when the text is not nine numbers.
fn bare_intrinsics(text: &str) -> Option<Result<Calib, String>> {
    let k = numbers(text).ok().filter(|k| k.len() == 9)?;
    Some(if k[0] > 0.0 && k[4] > 0.0 {
        Ok(Calib {
            focal_px: k[0],
            cx: k[2],
            cy: k[5],
            baseline_m: 0.0,
            doffs_px: 0.0,
            ndisp: None,
            lidar: None,
        })
    } else {
        Err("the 3x3 intrinsic matrix has a non-positive focal length".into())
    })
}

fn numbers(s: &str) -> Result<Vec<f64>, String> {
    s.split(|c: char| c.is_whitespace() || c == ';' || c == '[' || c == ']' || c == ',')
        .filter(|t| !t.is_empty())
        .map(|t| match t.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            _ => Err(format!("'{t}' is not a finite number")),
        })
        .collect()
}

fn parse_middlebury(text: &str) -> Result<Calib, String> {
    let get = |key: &str| -> Option<&str> {
        text.lines().find_map(|l| {
            let (k, v) = l.split_once('=')?;
            (k.trim() == key).then_some(v.trim())
        })
    };
    let cam0 = numbers(get("cam0").ok_or("missing 'cam0'")?)?;
    if cam0.len() != 9 {
        return Err(format!(
            "'cam0' must be a 3x3 matrix, found {} numbers",
            cam0.len()
        ));
    }
    let baseline_mm = numbers(get("baseline").ok_or("missing 'baseline' (mm)")?)?
        .first()
        .copied()
        .ok_or("'baseline' is empty")?;
    let doffs = match get("doffs") {
        Some(v) => numbers(v)?.first().copied().ok_or("'doffs' is empty")?,
        None => 0.0,
    };
    let ndisp = match get("ndisp") {
        Some(v) => numbers(v)?.first().map(|n| *n as u32),
        None => None,
    };
    if !(cam0[0] > 0.0) || !(baseline_mm > 0.0) {
        return Err("focal length and baseline must be positive".into());
    }
    Ok(Calib {
        focal_px: cam0[0],
        cx: cam0[2],
        cy: cam0[5],
        baseline_m: baseline_mm / 1000.0,
        doffs_px: doffs,
        ndisp,
        lidar: None,
    })
}

fn parse_kitti(text: &str) -> Result<Calib, String> {
    // The object benchmark's key, or KITTI stereo/raw cam_to_cam's rectified one.
    fn alias(key: &str) -> &str {
        match key {
            "P2" => "P_rect_02",
            "P3" => "P_rect_03",
            "R0_rect" => "R_rect_00",
            other => other,
        }
    }
    let get = |key: &str, n: usize| -> Result<Option<Vec<f64>>, String> {
        let find = |want: &str| {
            text.lines().find_map(|l| {
                let (k, v) = l.split_once(':')?;
                (k.trim() == want).then_some(v)
            })
        };
        let Some(line) = find(key).or_else(|| find(alias(key))) else {
            return Ok(None);
        };
        let v = numbers(line).map_err(|e| format!("'{key}': {e}"))?;
        if v.len() != n {
            return Err(format!("'{key}' must have {n} numbers, found {}", v.len()));
        }
        Ok(Some(v))
    };
    let p2 = get("P2", 12)?.ok_or("missing 'P2'")?;
    let mat34 = |v: &[f64]| -> [[f64; 4]; 3] {
        std::array::from_fn(|r| std::array::from_fn(|c| v[r * 4 + c]))
    };
    let fx = p2[0];
    if !(fx > 0.0) {
        return Err("'P2' has a non-positive focal length".into());
    }
    let baseline_m = match get("P3", 12)? {
        Some(p3) => (p2[3] - p3[3]) / fx,
        None => 0.0,
    };
    let r0 = get("R0_rect", 9)?;
    let tr = get("Tr_velo_to_cam", 12)?;
    let lidar = match (r0, tr) {
        (Some(r0), Some(tr)) => Some(LidarCalib {
            p2: mat34(&p2),
            r0_rect: std::array::from_fn(|r| std::array::from_fn(|c| r0[r * 3 + c])),
            cam_from_velo: mat34(&tr),
        }),
        _ => None,
    };
    Ok(Calib {
        focal_px: fx,
        cx: p2[2],
        cy: p2[6],
        baseline_m,
        doffs_px: 0.0,
        ndisp: None,
        lidar,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const MB: &str = "cam0=[994.978 0 311.193; 0 994.978 254.877; 0 0 1]\ncam1=[994.978 0 342.279; 0 994.978 254.877; 0 0 1]\ndoffs=31.086\nbaseline=193.001\nwidth=741\nheight=500\nndisp=64\n";

    #[test]
    fn middlebury_depth_disparity() {
        let c = parse(MB).unwrap();
        assert_eq!(c.ndisp, Some(64));
        assert!((c.baseline_m - 0.193001).abs() < 1e-9);
        // The data README: 7.19 .. 59.91 px ⇒ 5.02 m .. 2.11 m.
        let z = c.depth_from_disparity(7.19).unwrap();
        assert!((z - 5.02).abs() < 0.01, "{z}");
        let d = c.disparity_from_depth(z).unwrap();
        assert!((d - 7.19).abs() < 1e-9);
        let half = c.scaled(0.5);
        assert!((half.depth_from_disparity(7.19 / 2.0).unwrap() - z).abs() < 1e-9);
    }

    #[test]
    fn kitti_baseline_from_p2_p3() {
        let t = "P2: 721.5 0 609.5 44.85 0 721.5 172.8 0.2163 0 0 1 0.002745\nP3: 721.5 0 609.5 -339.5 0 721.5 172.8 2.199 0 0 1 0.002729\n";
        let c = parse(t).unwrap();
        assert!((c.baseline_m - 0.5327).abs() < 1e-3, "{}", c.baseline_m);
        assert!(c.lidar.is_none());
    }

    #[test]
    fn kitti_cam_to_cam_and_bare_intrinsics() {
        // KITTI 2015 calib_cam_to_cam keys (the object format's P2 / P3 under other names).
        let t = "calib_time: 09-Jan-2012 13:57:47\nS_rect_02: 1.242000e+03 3.750000e+02\nP_rect_02: 7.215377e+02 0 6.095593e+02 4.485728e+01 0 7.215377e+02 1.728540e+02 2.163791e-01 0 0 1 2.745884e-03\nP_rect_03: 7.215377e+02 0 6.095593e+02 -3.395242e+02 0 7.215377e+02 1.728540e+02 2.199936e+00 0 0 1 2.729905e-03\n";
        let c = parse(t).unwrap();
        assert!((c.focal_px - 721.5377).abs() < 1e-3);
        assert!((c.baseline_m - 0.5327).abs() < 1e-3, "{}", c.baseline_m);
        let k = parse("721.5377 0.0 596.5593\n0.0 721.5377 149.854\n0.0 0.0 1.0\n").unwrap();
        assert!((k.cy - 149.854).abs() < 1e-9 && k.baseline_m == 0.0 && !k.has_stereo());
        assert!(parse("0 0 1\n0 1 1\n0 0 1\n")
            .unwrap_err()
            .contains("focal"));
        assert!(parse("1 2 3 4").is_err());
    }

    #[test]
    fn missing_keys_are_named() {
        assert!(parse("cam0=[1 0 0; 0 1 0; 0 0 1]\n")
            .unwrap_err()
            .contains("baseline"));
        assert!(parse("P2: 1 2 3\n").unwrap_err().contains("12"));
        assert!(parse("hello").is_err());
    }
}
