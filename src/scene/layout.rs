//! Finding a scene's files: folder layouts detected automatically, explicit files by flags,
//! and the built-in sample embedded in the binary.

use std::path::{Path, PathBuf};

use super::formats::{self, calib, velodyne};
use super::{Calib, Representation, Scene};
use crate::{Error, Map, Result};

/// What the user named: a folder or files, plus options. Explicit files override detected ones.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SceneSpec {
    /// A scene folder (or a left image).
    pub path: Option<PathBuf>,
    pub left: Option<PathBuf>,
    pub right: Option<PathBuf>,
    pub gt: Option<PathBuf>,
    /// For PNG maps: value = raw / scale (default 256 for 16-bit, 1 for 8-bit).
    pub gt_scale: Option<f32>,
    pub gt_kind: Representation,
    pub sparse: Option<PathBuf>,
    pub sparse_scale: Option<f32>,
    pub lidar: Option<PathBuf>,
    pub calib: Option<PathBuf>,
    pub focal: Option<f64>,
    pub baseline: Option<f64>,
    pub scale: Option<f64>,
    pub max_disp: Option<u32>,
    pub base: Option<PathBuf>,
    /// KITTI stereo folder: which frame (file name in `image_2/`); default the first.
    pub frame: Option<String>,
}

/// The files of a scene, as found in a folder.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SceneFiles {
    pub layout: &'static str,
    pub left: Option<PathBuf>,
    pub right: Option<PathBuf>,
    pub gt: Option<PathBuf>,
    pub calib: Option<PathBuf>,
    pub lidar: Option<PathBuf>,
}

const SAMPLE_LEFT: &[u8] = include_bytes!("../../assets/sample/motorcycle_left.png");
const SAMPLE_RIGHT: &[u8] = include_bytes!("../../assets/sample/motorcycle_right.png");
const SAMPLE_DISP: &[u8] = include_bytes!("../../assets/sample/motorcycle_disp.npz");
const SAMPLE_CALIB: &str = include_str!("../../assets/sample/calib.txt");

fn sorted_entries(dir: &Path) -> Result<Vec<PathBuf>> {
    let rd = std::fs::read_dir(dir).map_err(|e| Error::read(dir, e))?;
    let mut v: Vec<PathBuf> = rd.filter_map(|e| e.ok().map(|e| e.path())).collect();
    v.sort();
    Ok(v)
}

fn file_name(p: &Path) -> String {
    p.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default()
}

fn find(entries: &[PathBuf], pred: impl Fn(&str) -> bool) -> Option<PathBuf> {
    entries
        .iter()
        .find(|p| p.is_file() && pred(&file_name(p)))
        .cloned()
}

/// Detects a folder layout: Middlebury, KITTI stereo (`image_2/`…), flat KITTI files
/// (`image_2_*.png`, `velodyne_*.bin`, `calib_*.txt`) or the sample's (`*_left.png`).
pub fn detect(dir: &Path, frame: Option<&str>) -> Result<SceneFiles> {
    let entries = sorted_entries(dir)?;
    let is_img = |n: &str| n.ends_with(".png") || n.ends_with(".jpg") || n.ends_with(".jpeg");
    if dir.join("im0.png").is_file() {
        return Ok(SceneFiles {
            layout: "middlebury",
            left: Some(dir.join("im0.png")),
            right: Some(dir.join("im1.png")).filter(|p| p.is_file()),
            gt: find(&entries, |n| n.starts_with("disp0") && n.ends_with(".pfm")),
            calib: Some(dir.join("calib.txt")).filter(|p| p.is_file()),
            lidar: None,
        });
    }
    if dir.join("image_2").is_dir() {
        let lefts = sorted_entries(&dir.join("image_2"))?;
        let left = match frame {
            Some(f) => {
                let p = dir.join("image_2").join(f);
                if !p.is_file() {
                    return Err(Error::param(
                        "frame",
                        format!("{} does not exist", p.display()),
                    ));
                }
                p
            }
            None => find(&lefts, |n| n.ends_with("_10.png"))
                .or_else(|| find(&lefts, is_img))
                .ok_or_else(|| Error::format(&dir.join("image_2"), "holds no image"))?,
        };
        let name = file_name(&left);
        return Ok(SceneFiles {
            layout: "kitti-stereo",
            right: Some(dir.join("image_3").join(&name)).filter(|p| p.is_file()),
            gt: Some(dir.join("disp_occ_0").join(&name)).filter(|p| p.is_file()),
            calib: None,
            lidar: None,
            left: Some(left),
        });
    }
    if let Some(left) = find(&entries, |n| n.starts_with("image_2_") && is_img(n)) {
        return Ok(SceneFiles {
            layout: "kitti-flat",
            left: Some(left),
            right: find(&entries, |n| n.starts_with("image_3_") && is_img(n)),
            gt: find(&entries, |n| {
                n.starts_with("disp_occ_0_") && n.ends_with(".png")
            }),
            calib: find(&entries, |n| n.starts_with("calib") && n.ends_with(".txt")),
            lidar: find(&entries, |n| {
                n.starts_with("velodyne") && n.ends_with(".bin")
            }),
        });
    }
    if let Some(left) = find(&entries, |n| n.ends_with("_left.png")) {
        let gt = ["_disp.npz", "_disp.npy", "_disp.pfm", "_disp.png"]
            .iter()
            .find_map(|suffix| find(&entries, |n| n.ends_with(suffix)));
        return Ok(SceneFiles {
            layout: "sample",
            left: Some(left),
            right: find(&entries, |n| n.ends_with("_right.png")),
            gt,
            calib: Some(dir.join("calib.txt")).filter(|p| p.is_file()),
            lidar: None,
        });
    }
    Err(Error::format(
        dir,
        "no known scene layout (Middlebury im0.png/im1.png/disp0*.pfm/calib.txt, KITTI image_2/ \
         image_3/ disp_occ_0/, image_2_*.png files, or *_left.png/*_right.png/*_disp.npz); \
         name the files with --left/--right/--gt",
    ))
}

fn check_size(path: &Path, w: usize, h: usize, left: (usize, usize)) -> Result<()> {
    if (w, h) != left {
        return Err(Error::format(
            path,
            format!(
                "size {w}x{h} does not match the left image's {}x{}",
                left.0, left.1
            ),
        ));
    }
    Ok(())
}

/// Ground truth must have at least one valid pixel; non-positive values are invalid.
fn clean_gt(path: &Path, m: Map) -> Result<Map> {
    let m = m.map_valid(|v| if v > 0.0 { v } else { f32::NAN });
    if m.count_valid() == 0 {
        return Err(Error::format(path, "ground truth has no valid pixel"));
    }
    Ok(m)
}

/// Loads the scene a spec names; with no folder and no `--left`, the built-in sample.
pub fn load_scene(spec: &SceneSpec) -> Result<Scene> {
    let mut files = SceneFiles::default();
    let mut name = String::from("scene");
    let embedded = spec.path.is_none() && spec.left.is_none();
    if let Some(path) = &spec.path {
        if path.is_dir() {
            files = detect(path, spec.frame.as_deref())?;
        } else if path.is_file() {
            files.layout = "files";
            files.left = Some(path.clone());
        } else {
            return Err(Error::read(
                path,
                std::io::Error::new(std::io::ErrorKind::NotFound, "no such file or folder"),
            ));
        }
        name = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "scene".into());
    }
    let pick =
        |explicit: &Option<PathBuf>, found: &Option<PathBuf>| explicit.clone().or(found.clone());
    let left_path = pick(&spec.left, &files.left);
    let right_path = pick(&spec.right, &files.right);
    let gt_path = pick(&spec.gt, &files.gt);
    let calib_path = pick(&spec.calib, &files.calib);
    let lidar_path = pick(&spec.lidar, &files.lidar);

    let (left, right, gt, mut calib);
    if embedded {
        name = "motorcycle (built-in sample)".into();
        left = formats::decode_image(SAMPLE_LEFT, Path::new("<sample>/motorcycle_left.png"))?;
        right = match &spec.right {
            Some(p) => Some(formats::read_image(p)?),
            None => Some(formats::decode_image(
                SAMPLE_RIGHT,
                Path::new("<sample>/motorcycle_right.png"),
            )?),
        };
        gt = match &spec.gt {
            Some(g) => Some(clean_gt(g, formats::read_map(g, spec.gt_scale)?)?),
            None => {
                let p = Path::new("<sample>/motorcycle_disp.npz");
                let m = formats::npy::decode_npz(std::io::Cursor::new(SAMPLE_DISP), p)?;
                Some(clean_gt(p, m)?)
            }
        };
        calib = match &spec.calib {
            Some(c) => Some(calib::read(c)?),
            None => Some(
                calib::parse(SAMPLE_CALIB)
                    .map_err(|r| Error::format(Path::new("<sample>/calib.txt"), r))?,
            ),
        };
    } else {
        let Some(lp) = left_path.as_ref() else {
            return Err(Error::input(
                "scene",
                "no left image: give a scene folder or --left FILE",
            ));
        };
        if name == "scene" {
            name = lp
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or(name);
        }
        left = formats::read_image(lp)?;
        right = right_path.as_deref().map(formats::read_image).transpose()?;
        gt = match &gt_path {
            Some(g) => Some(clean_gt(g, formats::read_map(g, spec.gt_scale)?)?),
            None => None,
        };
        calib = calib_path.as_deref().map(calib::read).transpose()?;
    }
    let size = (left.width() as usize, left.height() as usize);
    if let (Some(r), Some(p)) = (&right, right_path.as_ref().or(spec.right.as_ref())) {
        check_size(p, r.width() as usize, r.height() as usize, size)?;
    }
    if let (Some(g), Some(p)) = (&gt, gt_path.as_ref()) {
        check_size(p, g.width, g.height, size)?;
    }
    // --focal/--baseline build a calibration or override the loaded one.
    match (spec.focal, spec.baseline, calib.as_mut()) {
        (None, None, _) => {}
        (f, b, Some(c)) => {
            if let Some(f) = f {
                c.focal_px = f;
            }
            if let Some(b) = b {
                c.baseline_m = b;
            }
        }
        (Some(f), Some(b), None) => calib = Some(Calib::from_focal_baseline(f, b, size.0, size.1)),
        _ => {
            return Err(Error::param(
                "focal",
                "give both --focal and --baseline (or a --calib file)",
            ))
        }
    }
    if let Some(c) = &calib {
        if !(c.focal_px > 0.0
            && c.focal_px.is_finite()
            && c.baseline_m >= 0.0
            && c.baseline_m.is_finite())
        {
            return Err(Error::input(
                "calibration",
                "focal length must be positive and baseline non-negative",
            ));
        }
    }
    let lidar = match &lidar_path {
        Some(p) => {
            let pts = velodyne::read(p)?;
            let cal = calib.as_ref().and_then(|c| c.lidar.as_ref());
            if cal.is_none() {
                let what = calib_path
                    .as_ref()
                    .map(|c| c.display().to_string())
                    .unwrap_or("--calib".into());
                return Err(Error::input(
                    what,
                    format!(
                        "projecting {} needs a KITTI calib with P2, R0_rect and Tr_velo_to_cam",
                        p.display()
                    ),
                ));
            }
            Some(pts)
        }
        None => None,
    };
    let representation = if gt.is_some() || spec.sparse.is_some() {
        spec.gt_kind
    } else if lidar.is_some() {
        Representation::Depth
    } else {
        spec.gt_kind
    };
    let sparse = match &spec.sparse {
        Some(p) => {
            let m = formats::read_map(p, spec.sparse_scale)?;
            check_size(p, m.width, m.height, size)?;
            let m = m.map_valid(|v| if v > 0.0 { v } else { f32::NAN });
            Some(m)
        }
        None => None,
    };
    let base = match &spec.base {
        Some(p) => {
            let m = formats::read_map(p, None)?;
            check_size(p, m.width, m.height, size)?;
            // Depth must be positive; a disparity of 0 (infinitely far) is a real estimate.
            let m = match representation {
                Representation::Depth => m.map_valid(|v| if v > 0.0 { v } else { f32::NAN }),
                Representation::Disparity => m,
            };
            if m.count_valid() == 0 {
                return Err(Error::format(p, "base estimate has no valid pixel"));
            }
            Some(m)
        }
        None => None,
    };
    let max_disp = spec
        .max_disp
        .or(calib.as_ref().and_then(|c| c.ndisp))
        .or_else(|| {
            (representation == Representation::Disparity)
                .then(|| {
                    gt.as_ref()
                        .and_then(|g| g.valid_range())
                        .map(|(_, hi)| (hi.ceil() as u32).saturating_add(1).min(1024))
                })
                .flatten()
        });
    if spec.max_disp == Some(0) {
        return Err(Error::param("max_disp", "must be at least 1"));
    }
    let mut scene = Scene {
        name,
        left,
        right,
        gt,
        representation,
        calib,
        lidar,
        lidar_name: lidar_path.as_ref().map(|p| file_name(p)),
        sparse,
        sparse_name: spec.sparse.as_ref().map(|p| file_name(p)),
        base,
        max_disp,
    };
    if let Some(f) = spec.scale {
        scene.rescale(f)?;
    }
    Ok(scene)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_sample_loads() {
        let s = load_scene(&SceneSpec::default()).unwrap();
        assert_eq!((s.width(), s.height()), (741, 500));
        let gt = s.gt.as_ref().unwrap();
        let (lo, hi) = gt.valid_range().unwrap();
        assert!(
            (lo - 7.19).abs() < 0.01 && (hi - 59.91).abs() < 0.01,
            "{lo} {hi}"
        );
        let invalid = 1.0 - gt.count_valid() as f64 / gt.len() as f64;
        assert!((invalid - 0.0735).abs() < 0.001, "{invalid}");
        assert_eq!(s.max_disp, Some(64));
    }

    #[test]
    fn scale_halves_everything() {
        let spec = SceneSpec {
            scale: Some(0.5),
            ..Default::default()
        };
        let s = load_scene(&spec).unwrap();
        assert_eq!((s.width(), s.height()), (371, 250));
        let (_, hi) = s.gt.as_ref().unwrap().valid_range().unwrap();
        assert!((hi - 59.91 / 2.0).abs() < 0.1, "{hi}");
        assert!((s.calib.as_ref().unwrap().focal_px - 994.978 / 2.0).abs() < 1e-6);
    }

    #[test]
    fn unknown_folder_layout_is_named() {
        let d = tempfile::tempdir().unwrap();
        let spec = SceneSpec {
            path: Some(d.path().to_path_buf()),
            ..Default::default()
        };
        let e = load_scene(&spec).unwrap_err().to_string();
        assert!(e.contains("no known scene layout"), "{e}");
    }
}
