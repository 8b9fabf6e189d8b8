//! Finding a scene's files: folder layouts detected automatically, explicit files by flags,
//! and the built-in sample embedded in the binary.

use std::path::{Path, PathBuf};

use image::RgbImage;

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
    /// The GT PNG's scale (value = raw / scale) where the layout says it (Middlebury 2001–2006:
    /// `info.txt`'s first line).
    pub gt_scale: Option<f32>,
    /// The layout's GT needs a scale that no side file gave (then `--gt-scale` must).
    pub gt_scale_missing: bool,
}

const SAMPLE_LEFT: &[u8] = include_bytes!("../../assets/sample/motorcycle_left.png");
const SAMPLE_RIGHT: &[u8] = include_bytes!("../../assets/sample/motorcycle_right.png");
const SAMPLE_DISP: &[u8] = include_bytes!("../../assets/sample/motorcycle_disp.npz");
const SAMPLE_CALIB: &str = include_str!("../../assets/sample/calib.txt");

/// A folder's entries, sorted by name.
pub fn sorted_entries(dir: &Path) -> Result<Vec<PathBuf>> {
    let rd = std::fs::read_dir(dir).map_err(|e| Error::read(dir, e))?;
    let mut v: Vec<PathBuf> = rd.filter_map(|e| e.ok().map(|e| e.path())).collect();
    v.sort();
    Ok(v)
}

pub fn file_name(p: &Path) -> String {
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

/// Image files a layout may name.
pub fn is_image_name(n: &str) -> bool {
    let n = n.to_ascii_lowercase();
    n.ends_with(".png") || n.ends_with(".jpg") || n.ends_with(".jpeg")
}

/// KITTI stereo's (left, right, GT) folder names: 2015's colour pair, 2012's colour pair, then
/// 2012's gray pair; GT from `disp_occ_0` (2015) or `disp_occ` (2012).
const KITTI_PAIRS: [(&str, &str); 3] = [
    ("image_2", "image_3"),
    ("colored_0", "colored_1"),
    ("image_0", "image_1"),
];

/// The left-image folder of a KITTI stereo training folder and its right-image folder.
pub fn kitti_stereo_dirs(dir: &Path) -> Option<(PathBuf, PathBuf)> {
    KITTI_PAIRS
        .iter()
        .map(|(l, r)| (dir.join(l), dir.join(r)))
        .find(|(l, _)| l.is_dir())
}

/// The files of one KITTI stereo frame (`left` in the left-image folder): the right image and
/// GT of the same name, and `calib_cam_to_cam/<id>.txt` (2015) or `calib/<id>.txt` (2012)
/// where `<id>` is the name without its `_10` frame suffix.
pub fn kitti_stereo_files(dir: &Path, right_dir: &Path, left: PathBuf) -> SceneFiles {
    let name = file_name(&left);
    let stem = left
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let id = stem
        .rsplit_once('_')
        .map_or(stem.as_str(), |(id, _)| id)
        .to_string();
    let gt = ["disp_occ_0", "disp_occ"]
        .iter()
        .map(|g| dir.join(g).join(&name))
        .find(|p| p.is_file());
    let calib = ["calib_cam_to_cam", "calib"]
        .iter()
        .map(|c| dir.join(c).join(format!("{id}.txt")))
        .find(|p| p.is_file());
    SceneFiles {
        layout: "kitti-stereo",
        right: Some(right_dir.join(&name)).filter(|p| p.is_file()),
        gt,
        calib,
        left: Some(left),
        ..Default::default()
    }
}

/// The frames of a KITTI stereo folder: the reference frames (`*_10.png`), else every image.
pub fn kitti_stereo_frames(left_dir: &Path) -> Result<Vec<PathBuf>> {
    let lefts = sorted_entries(left_dir)?;
    let tens: Vec<PathBuf> = lefts
        .iter()
        .filter(|p| p.is_file() && file_name(p).ends_with("_10.png"))
        .cloned()
        .collect();
    Ok(if tens.is_empty() {
        lefts
            .into_iter()
            .filter(|p| p.is_file() && is_image_name(&file_name(p)))
            .collect()
    } else {
        tens
    })
}

/// The files of the flat KITTI frame `id` (`image_2_<id>.png`, `image_3_<id>.png`,
/// `disp_occ_0_<id>.png`, `calib_<id>.txt`, `velodyne_<id>.bin`), found among `entries`.
pub fn kitti_flat_files(entries: &[PathBuf], left: PathBuf) -> SceneFiles {
    let name = file_name(&left);
    let rest = name.strip_prefix("image_2_").unwrap_or(&name).to_string();
    let stem = Path::new(&rest)
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    // The object benchmark names calib and scan by the frame without the `_10` suffix.
    let short = stem.rsplit_once('_').map_or(stem.as_str(), |(a, _)| a);
    let named = |prefix: &str, ext: &str| {
        find(entries, |n| {
            n.starts_with(prefix)
                && n.to_ascii_lowercase().ends_with(ext)
                && (n[prefix.len()..].starts_with(&stem) || n[prefix.len()..].starts_with(short))
        })
    };
    SceneFiles {
        layout: "kitti-flat",
        right: find(entries, |n| n == format!("image_3_{rest}")),
        gt: named("disp_occ_0_", ".png"),
        calib: named("calib_", ".txt"),
        lidar: named("velodyne_", ".bin"),
        left: Some(left),
        ..Default::default()
    }
}

/// GT names of a one-frame KITTI folder, in the order taken: all pixels (what KITTI's D1-all
/// scores), then non-occluded only.
const KITTI_FRAME_GT: [&str; 4] = ["disp_occ_0", "disp_occ", "disp_noc_0", "disp_noc"];

/// A folder holding one KITTI frame by its bare names: `image_2.png` (left), `image_3.png`,
/// `disp_occ_0.png` / `disp_occ.png` / `disp_noc_0.png` / `disp_noc.png` (16-bit, value / 256),
/// `calib.txt` (or `calib_cam_to_cam.txt`), `velodyne.bin`; if it is one.
pub fn kitti_frame_files(entries: &[PathBuf]) -> Option<SceneFiles> {
    let stem_is = |n: &str, stem: &str| {
        Path::new(n).file_stem().is_some_and(|s| s == stem) && is_image_name(n)
    };
    let left = find(entries, |n| stem_is(n, "image_2"))?;
    Some(SceneFiles {
        layout: "kitti-frame",
        right: find(entries, |n| stem_is(n, "image_3")),
        gt: KITTI_FRAME_GT
            .iter()
            .find_map(|g| find(entries, |n| n == format!("{g}.png"))),
        calib: ["calib.txt", "calib_cam_to_cam.txt"]
            .iter()
            .find_map(|c| find(entries, |n| n == *c)),
        lidar: find(entries, |n| n == "velodyne.bin"),
        left: Some(left),
        ..Default::default()
    })
}

/// Middlebury 2001–2006 scene folders: (left, right, GT) names, then the scale from
/// `info.txt`'s first line (value = raw / scale).
const MIDDLEBURY_CLASSIC: [(&str, &str, &[&str]); 3] = [
    ("imL.png", "imR.png", &["groundtruth.png", "dispL.png"]),
    ("im2.png", "im6.png", &["disp2.png"]),
    ("view1.png", "view5.png", &["disp1.png"]),
];

/// The files of a Middlebury 2001–2006 scene folder (`imL`/`imR`/`groundtruth`, `im2`/`im6`/
/// `disp2`, or `view1`/`view5`/`disp1`; the GT scale from `info.txt`), if it is one.
pub fn middlebury_classic(dir: &Path) -> Result<Option<SceneFiles>> {
    let Some((l, r, gts)) = MIDDLEBURY_CLASSIC
        .iter()
        .find(|(l, _, _)| dir.join(l).is_file())
    else {
        return Ok(None);
    };
    let gt = gts.iter().map(|g| dir.join(g)).find(|p| p.is_file());
    let info = dir.join("info.txt");
    let gt_scale = if info.is_file() {
        let text = std::fs::read_to_string(&info).map_err(|e| Error::read(&info, e))?;
        let first = text.lines().next().unwrap_or("").trim();
        match first.parse::<f32>() {
            Ok(v) if v.is_finite() && v > 0.0 => Some(v),
            _ => {
                return Err(Error::format(
                    &info,
                    format!("line 1 must be the GT scale (a positive number), found '{first}'"),
                ))
            }
        }
    } else {
        None
    };
    Ok(Some(SceneFiles {
        layout: "middlebury-classic",
        left: Some(dir.join(l)),
        right: Some(dir.join(r)).filter(|p| p.is_file()),
        gt_scale_missing: gt.is_some() && gt_scale.is_none(),
        gt,
        gt_scale,
        calib: Some(dir.join("calib.txt")).filter(|p| p.is_file()),
        lidar: None,
    }))
}

/// Detects a folder layout: Middlebury 2014 (`im0.png`…), Middlebury 2001–2006 (`imL.png`…),
/// KITTI stereo (`image_2/`…), flat KITTI files (`image_2_*.png`, `velodyne_*.bin`,
/// `calib_*.txt`), one KITTI frame by bare names (`image_2.png`, `disp_occ.png`…) or the
/// sample's (`*_left.png`).
pub fn detect(dir: &Path, frame: Option<&str>) -> Result<SceneFiles> {
    let entries = sorted_entries(dir)?;
    if dir.join("im0.png").is_file() {
        return Ok(SceneFiles {
            layout: "middlebury",
            left: Some(dir.join("im0.png")),
            right: Some(dir.join("im1.png")).filter(|p| p.is_file()),
            gt: find(&entries, |n| n.starts_with("disp0") && n.ends_with(".pfm")),
            calib: Some(dir.join("calib.txt")).filter(|p| p.is_file()),
            ..Default::default()
        });
    }
    if let Some(files) = middlebury_classic(dir)? {
        return Ok(files);
    }
    if let Some((left_dir, right_dir)) = kitti_stereo_dirs(dir) {
        let left = match frame {
            Some(f) => {
                let p = left_dir.join(f);
                if !p.is_file() {
                    return Err(Error::param(
                        "frame",
                        format!("{} does not exist", p.display()),
                    ));
                }
                p
            }
            None => kitti_stereo_frames(&left_dir)?
                .into_iter()
                .next()
                .ok_or_else(|| Error::format(&left_dir, "holds no image"))?,
        };
        return Ok(kitti_stereo_files(dir, &right_dir, left));
    }
    if let Some(left) = find(&entries, |n| n.starts_with("image_2_") && is_image_name(n)) {
        return Ok(kitti_flat_files(&entries, left));
    }
    if let Some(files) = kitti_frame_files(&entries) {
        return Ok(files);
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
            ..Default::default()
        });
    }
    Err(Error::format(
        dir,
        "no known scene layout (Middlebury im0.png/im1.png/disp0*.pfm/calib.txt, Middlebury \
         2001-2006 imL.png/imR.png/groundtruth.png/info.txt, KITTI image_2/ image_3/ disp_occ_0/, \
         image_2_*.png files, image_2.png/image_3.png/disp_occ.png, or \
         *_left.png/*_right.png/*_disp.npz); name the files with --left/--right/--gt",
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

/// The files a spec names: explicit flags first, then what the folder's layout found.
struct Resolved {
    name: String,
    left: Option<PathBuf>,
    right: Option<PathBuf>,
    gt: Option<PathBuf>,
    gt_scale: Option<f32>,
    calib: Option<PathBuf>,
    lidar: Option<PathBuf>,
}

/// What `spec` names, its folder's layout detected.
fn resolve(spec: &SceneSpec) -> Result<Resolved> {
    let mut files = SceneFiles::default();
    let mut name = String::from("scene");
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
    if files.gt_scale_missing && spec.gt.is_none() && spec.gt_scale.is_none() {
        let dir = spec.path.as_deref().unwrap_or(Path::new("."));
        return Err(Error::format(
            &dir.join("info.txt"),
            "missing: its first line gives the GT's scale (value = raw / scale); give --gt-scale",
        ));
    }
    let pick =
        |explicit: &Option<PathBuf>, found: &Option<PathBuf>| explicit.clone().or(found.clone());
    Ok(Resolved {
        name,
        left: pick(&spec.left, &files.left),
        right: pick(&spec.right, &files.right),
        gt: pick(&spec.gt, &files.gt),
        gt_scale: if spec.gt.is_some() {
            spec.gt_scale
        } else {
            spec.gt_scale.or(files.gt_scale)
        },
        calib: pick(&spec.calib, &files.calib),
        lidar: pick(&spec.lidar, &files.lidar),
    })
}

/// A scene's left and right images, GT and calibration.
type Images = (RgbImage, Option<RgbImage>, Option<Map>, Option<Calib>);

/// The built-in sample's images, GT and calibration, each replaced by the spec's own file
/// where it names one.
fn read_sample(spec: &SceneSpec) -> Result<Images> {
    let left = formats::decode_image(SAMPLE_LEFT, Path::new("<sample>/motorcycle_left.png"))?;
    let right = match &spec.right {
        Some(p) => formats::read_image(p)?,
        None => formats::decode_image(SAMPLE_RIGHT, Path::new("<sample>/motorcycle_right.png"))?,
    };
    let gt = match &spec.gt {
        Some(g) => clean_gt(g, formats::read_map(g, spec.gt_scale)?)?,
        None => {
            let p = Path::new("<sample>/motorcycle_disp.npz");
            let m = formats::npy::decode_npz(std::io::Cursor::new(SAMPLE_DISP), p)?;
            clean_gt(p, m)?
        }
    };
    let calib = match &spec.calib {
        Some(c) => calib::read(c)?,
        None => calib::parse(SAMPLE_CALIB)
            .map_err(|r| Error::format(Path::new("<sample>/calib.txt"), r))?,
    };
    Ok((left, Some(right), Some(gt), Some(calib)))
}

/// The resolved files' images, GT and calibration (the name taken from the left image when
/// nothing else named the scene).
fn read_files(r: &mut Resolved) -> Result<Images> {
    let Some(lp) = r.left.as_ref() else {
        return Err(Error::input(
            "scene",
            "no left image: give a scene folder or --left FILE",
        ));
    };
    if r.name == "scene" {
        if let Some(stem) = lp.file_stem() {
            r.name = stem.to_string_lossy().into_owned();
        }
    }
    let left = formats::read_image(lp)?;
    let right = r.right.as_deref().map(formats::read_image).transpose()?;
    let gt = match &r.gt {
        Some(g) => Some(clean_gt(g, formats::read_map(g, r.gt_scale)?)?),
        None => None,
    };
    let calib = r.calib.as_deref().map(calib::read).transpose()?;
    Ok((left, right, gt, calib))
}

/// `--focal` / `--baseline` build a calibration or override the loaded one; the result is
/// checked.
fn calibrate(
    spec: &SceneSpec,
    mut calib: Option<Calib>,
    size: (usize, usize),
) -> Result<Option<Calib>> {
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
    Ok(calib)
}

/// The LiDAR scan at `path`, which needs a calibration that projects it.
fn read_lidar(
    path: &Path,
    calib: Option<&Calib>,
    calib_path: Option<&PathBuf>,
) -> Result<Vec<velodyne::VeloPoint>> {
    let pts = velodyne::read(path)?;
    if calib.and_then(|c| c.lidar.as_ref()).is_none() {
        let what = calib_path
            .map(|c| c.display().to_string())
            .unwrap_or("--calib".into());
        return Err(Error::input(
            what,
            format!(
                "projecting {} needs a KITTI calib with P2, R0_rect and Tr_velo_to_cam",
                path.display()
            ),
        ));
    }
    Ok(pts)
}

/// A base estimate from a file: depth must be positive; a disparity of 0 (infinitely far) is a
/// real estimate.
fn read_base(p: &Path, size: (usize, usize), representation: Representation) -> Result<Map> {
    let m = formats::read_map(p, None)?;
    check_size(p, m.width, m.height, size)?;
    let m = match representation {
        Representation::Depth => m.map_valid(|v| if v > 0.0 { v } else { f32::NAN }),
        Representation::Disparity => m,
    };
    if m.count_valid() == 0 {
        return Err(Error::format(p, "base estimate has no valid pixel"));
    }
    Ok(m)
}

/// Loads the scene a spec names; with no folder and no `--left`, the built-in sample.
pub fn load_scene(spec: &SceneSpec) -> Result<Scene> {
    let embedded = spec.path.is_none() && spec.left.is_none();
    let mut r = resolve(spec)?;
    let (left, right, gt, calib) = if embedded {
        r.name = "motorcycle (built-in sample)".into();
        read_sample(spec)?
    } else {
        read_files(&mut r)?
    };
    let size = (left.width() as usize, left.height() as usize);
    if let (Some(im), Some(p)) = (&right, r.right.as_ref().or(spec.right.as_ref())) {
        check_size(p, im.width() as usize, im.height() as usize, size)?;
    }
    if let (Some(g), Some(p)) = (&gt, r.gt.as_ref()) {
        check_size(p, g.width, g.height, size)?;
    }
    let calib = calibrate(spec, calib, size)?;
    let lidar = match &r.lidar {
        Some(p) => Some(read_lidar(p, calib.as_ref(), r.calib.as_ref())?),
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
            Some(m.map_valid(|v| if v > 0.0 { v } else { f32::NAN }))
        }
        None => None,
    };
    let base = match &spec.base {
        Some(p) => Some(read_base(p, size, representation)?),
        None => None,
    };
    if spec.max_disp == Some(0) {
        return Err(Error::param("max_disp", "must be at least 1"));
    }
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
    let mut scene = Scene {
        name: r.name,
        left,
        right,
        gt,
        representation,
        calib,
        lidar,
        lidar_name: r.lidar.as_ref().map(|p| file_name(p)),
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

    /// A folder of one KITTI frame by bare names: the pair, the all-pixels GT before the
    /// non-occluded one, the calibration and a scan.
    #[test]
    fn a_kitti_frame_folder_is_found_by_its_bare_names() {
        let d = tempfile::tempdir().unwrap();
        for n in [
            "image_2.png",
            "image_3.png",
            "disp_noc.png",
            "calib.txt",
            "velodyne.bin",
        ] {
            std::fs::write(d.path().join(n), b"x").unwrap();
        }
        let f = detect(d.path(), None).unwrap();
        assert_eq!(f.layout, "kitti-frame");
        let name = |p: Option<PathBuf>| p.map(|p| file_name(&p));
        assert_eq!(name(f.left).as_deref(), Some("image_2.png"));
        assert_eq!(name(f.right).as_deref(), Some("image_3.png"));
        assert_eq!(name(f.gt).as_deref(), Some("disp_noc.png"));
        assert_eq!(name(f.calib).as_deref(), Some("calib.txt"));
        assert_eq!(name(f.lidar).as_deref(), Some("velodyne.bin"));
        std::fs::write(d.path().join("disp_occ.png"), b"x").unwrap();
        assert_eq!(
            name(detect(d.path(), None).unwrap().gt).as_deref(),
            Some("disp_occ.png")
        );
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
