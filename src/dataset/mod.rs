//! Datasets: many frames found from one folder (or a manifest), each frame a [`SceneSpec`] that
//! [`crate::scene::load_scene`] loads like any scene a user names.
//!
//! Detected from the folder ([`detect`]; `--kind` overrides): KITTI stereo 2015 / 2012
//! training folders, KITTI depth completion, NYU-style RGB-D folders, TUM RGB-D, a folder of
//! flat KITTI files, a single scene folder, and a folder of scene folders (Middlebury 2014 /
//! MiddEval3 / 2001–2006). Anything else: a manifest ([`manifest`]). One module per family,
//! tests beside each.

pub mod kitti;
pub mod manifest;
pub mod rgbd;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::scene::layout::{self, file_name, sorted_entries};
use crate::scene::{Representation, SceneSpec};
use crate::{Error, Result};

/// One frame of a dataset.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    /// Unique within its dataset: a file stem, a scene folder's name or a manifest's `id`.
    pub id: String,
    pub spec: SceneSpec,
}

/// The dataset families [`detect`] knows.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Kind {
    /// KITTI stereo 2015 / 2012 training folder: image_2/ image_3/ disp_occ_0/ (or colored_0/
    /// colored_1/ disp_occ/), optional calib_cam_to_cam/.
    KittiStereo,
    /// KITTI depth completion (val_selection_cropped): image/ velodyne_raw/ groundtruth_depth/
    /// intrinsics/.
    KittiDepth,
    /// Flat KITTI files: image_2_<id>.png, image_3_<id>.png, disp_occ_0_<id>.png, calib_<id>.txt,
    /// velodyne_<id>.bin.
    KittiFlat,
    /// NYU-style RGB-D: image_N.png + depth_N.png (uint16, mm).
    Rgbd,
    /// TUM RGB-D: rgb.txt + depth.txt (timestamps associated within 20 ms; depth / 5000 m).
    Tum,
    /// One scene folder (any layout `superdense run` reads).
    Scene,
    /// A folder of scene folders (Middlebury 2014 / MiddEval3 / 2001–2006).
    Scenes,
    /// A CSV or JSON file, one row per frame.
    Manifest,
}

impl Kind {
    pub fn as_str(self) -> &'static str {
        match self {
            Kind::KittiStereo => "kitti-stereo",
            Kind::KittiDepth => "kitti-depth",
            Kind::KittiFlat => "kitti-flat",
            Kind::Rgbd => "rgbd",
            Kind::Tum => "tum",
            Kind::Scene => "scene",
            Kind::Scenes => "scenes",
            Kind::Manifest => "manifest",
        }
    }
}

/// A dataset: its frames, sorted by id (numbers in ids compare as numbers).
#[derive(Clone, Debug)]
pub struct Dataset {
    /// The root's folder name (or the manifest's stem): how outputs name the dataset.
    pub name: String,
    pub root: PathBuf,
    pub kind: Kind,
    pub frames: Vec<Frame>,
}

/// Settings given once for every frame of a dataset (explicit flags beat what a layout says).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Overrides {
    pub gt_scale: Option<f32>,
    pub gt_kind: Option<Representation>,
    pub calib: Option<PathBuf>,
    pub focal: Option<f64>,
    pub baseline: Option<f64>,
    pub scale: Option<f64>,
    pub max_disp: Option<u32>,
    /// A folder of base estimates D, one per frame: `<id>.pfm`, `.npy`, `.npz` or `.png`.
    pub base_dir: Option<PathBuf>,
}

impl Overrides {
    /// The base estimate of frame `id` in `--base-dir` (the `.pfm` name when none exists, so
    /// that the frame fails naming the file it looked for).
    fn base_of(&self, id: &str) -> Option<PathBuf> {
        let dir = self.base_dir.as_ref()?;
        let candidates: Vec<PathBuf> = ["pfm", "npy", "npz", "png"]
            .iter()
            .map(|e| dir.join(format!("{id}.{e}")))
            .collect();
        candidates
            .iter()
            .find(|p| p.is_file())
            .or(candidates.first())
            .cloned()
    }

    pub fn apply(&self, spec: &mut SceneSpec) {
        if self.gt_scale.is_some() {
            spec.gt_scale = self.gt_scale;
        }
        if let Some(k) = self.gt_kind {
            spec.gt_kind = k;
        }
        if self.calib.is_some() {
            spec.calib = self.calib.clone();
        }
        spec.focal = self.focal.or(spec.focal);
        spec.baseline = self.baseline.or(spec.baseline);
        spec.scale = self.scale.or(spec.scale);
        spec.max_disp = self.max_disp.or(spec.max_disp);
    }
}

/// Compares ids with their digit runs as numbers (`image_2` before `image_10`).
pub fn natural_cmp(a: &str, b: &str) -> std::cmp::Ordering {
    fn chunks(s: &str) -> Vec<(bool, &str)> {
        let mut out = Vec::new();
        let mut start = 0;
        let bytes = s.as_bytes();
        for i in 1..=bytes.len() {
            if i == bytes.len() || bytes[i].is_ascii_digit() != bytes[start].is_ascii_digit() {
                out.push((bytes[start].is_ascii_digit(), &s[start..i]));
                start = i;
            }
        }
        out
    }
    let (ca, cb) = (chunks(a), chunks(b));
    for (x, y) in ca.iter().zip(&cb) {
        let o = match (x.0, y.0) {
            (true, true) => {
                let (tx, ty) = (x.1.trim_start_matches('0'), y.1.trim_start_matches('0'));
                tx.len()
                    .cmp(&ty.len())
                    .then(tx.cmp(ty))
                    .then(x.1.len().cmp(&y.1.len()))
            }
            _ => x.1.cmp(y.1),
        };
        if o.is_ne() {
            return o;
        }
    }
    ca.len().cmp(&cb.len())
}

fn stem(p: &Path) -> String {
    p.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default()
}

/// What a root is, by its files alone.
pub fn detect_kind(root: &Path) -> Result<Kind> {
    if root.is_file() {
        let ext = root
            .extension()
            .map(|e| e.to_string_lossy().to_ascii_lowercase())
            .unwrap_or_default();
        return match ext.as_str() {
            "csv" | "json" => Ok(Kind::Manifest),
            _ if layout::is_image_name(&file_name(root)) => Ok(Kind::Scene),
            _ => Err(Error::format(
                root,
                "not a dataset: a file must be a manifest (.csv or .json) or a left image",
            )),
        };
    }
    if !root.is_dir() {
        return Err(Error::read(
            root,
            std::io::Error::new(std::io::ErrorKind::NotFound, "no such file or folder"),
        ));
    }
    if layout::kitti_stereo_dirs(root).is_some() {
        return Ok(Kind::KittiStereo);
    }
    if kitti::is_depth_completion(root) {
        return Ok(Kind::KittiDepth);
    }
    if root.join("rgb.txt").is_file() && root.join("depth.txt").is_file() {
        return Ok(Kind::Tum);
    }
    let entries = sorted_entries(root)?;
    if !rgbd::pairs(&entries).is_empty() {
        return Ok(Kind::Rgbd);
    }
    if entries.iter().any(|p| {
        p.is_file() && file_name(p).starts_with("image_2_") && layout::is_image_name(&file_name(p))
    }) {
        return Ok(Kind::KittiFlat);
    }
    if layout::detect(root, None).is_ok() {
        return Ok(Kind::Scene);
    }
    if entries
        .iter()
        .any(|p| p.is_dir() && layout::detect(p, None).is_ok())
    {
        return Ok(Kind::Scenes);
    }
    Err(Error::format(
        root,
        "no known dataset layout: KITTI stereo (image_2/ image_3/ disp_occ_0/), KITTI depth \
         completion (image/ velodyne_raw/ groundtruth_depth/), NYU-style (image_N.png + \
         depth_N.png), TUM (rgb.txt + depth.txt), flat KITTI files (image_2_*.png), a scene \
         folder, or a folder of scene folders (Middlebury); for anything else write a manifest \
         (CSV or JSON, one row per frame) and give its path",
    ))
}

/// Opens a dataset: its kind detected (or `kind`), its frames listed and `overrides` applied to
/// each. Nothing is decoded here; a frame with a bad file fails when it is loaded.
pub fn open(root: &Path, kind: Option<Kind>, overrides: &Overrides) -> Result<Dataset> {
    let kind = match kind {
        Some(k) => k,
        None => detect_kind(root)?,
    };
    let mut frames = match kind {
        Kind::KittiStereo => kitti::stereo_frames(root)?,
        Kind::KittiDepth => kitti::depth_frames(root)?,
        Kind::KittiFlat => kitti::flat_frames(root)?,
        Kind::Rgbd => rgbd::nyu_frames(root)?,
        Kind::Tum => rgbd::tum_frames(root)?,
        Kind::Manifest => manifest::read(root)?,
        Kind::Scene => vec![Frame {
            id: stem(root),
            spec: SceneSpec {
                path: Some(root.to_path_buf()),
                ..Default::default()
            },
        }],
        Kind::Scenes => sorted_entries(root)?
            .into_iter()
            .filter(|p| p.is_dir() && layout::detect(p, None).is_ok())
            .map(|p| Frame {
                id: file_name(&p),
                spec: SceneSpec {
                    path: Some(p),
                    ..Default::default()
                },
            })
            .collect(),
    };
    if frames.is_empty() {
        return Err(Error::format(
            root,
            format!("holds no frame of a {} dataset", kind.as_str()),
        ));
    }
    frames.sort_by(|a, b| natural_cmp(&a.id, &b.id));
    if let Some(w) = frames.windows(2).find(|w| w[0].id == w[1].id) {
        return Err(Error::format(
            root,
            format!("two frames have the id '{}'", w[0].id),
        ));
    }
    for f in &mut frames {
        overrides.apply(&mut f.spec);
        if let Some(b) = overrides.base_of(&f.id) {
            f.spec.base = Some(b);
        }
    }
    let name = if root.is_file() {
        stem(root)
    } else {
        root.canonicalize()
            .ok()
            .as_deref()
            .map(file_name)
            .filter(|n| !n.is_empty())
            .unwrap_or_else(|| file_name(root))
    };
    Ok(Dataset {
        name,
        root: root.to_path_buf(),
        kind,
        frames,
    })
}

/// Which frames to take: ids from a file (one per line, `#` comments), or a glob over ids.
#[derive(Clone, Debug, PartialEq)]
pub enum FrameFilter {
    Ids(PathBuf, Vec<String>),
    Glob(glob::Pattern),
}

impl FrameFilter {
    /// `arg` names a file of ids if one exists there, else it is a glob (`0000*_10`, `cones`).
    pub fn parse(arg: &str) -> Result<FrameFilter> {
        let p = Path::new(arg);
        if p.is_file() {
            let text = std::fs::read_to_string(p).map_err(|e| Error::read(p, e))?;
            let ids: Vec<String> = text
                .lines()
                .map(|l| l.split('#').next().unwrap_or("").trim().to_string())
                .filter(|l| !l.is_empty())
                .collect();
            if ids.is_empty() {
                return Err(Error::format(p, "lists no frame id"));
            }
            return Ok(FrameFilter::Ids(p.to_path_buf(), ids));
        }
        glob::Pattern::new(arg).map(FrameFilter::Glob).map_err(|e| {
            Error::param(
                "frames",
                format!("'{arg}' is neither a file nor a glob: {e}"),
            )
        })
    }

    /// The frames it keeps; a listed id that no dataset has is an error.
    pub fn select(&self, datasets: &mut [Dataset]) -> Result<()> {
        match self {
            FrameFilter::Glob(g) => {
                for d in datasets.iter_mut() {
                    d.frames.retain(|f| g.matches(&f.id));
                }
            }
            FrameFilter::Ids(path, ids) => {
                if let Some(missing) = ids.iter().find(|id| {
                    !datasets
                        .iter()
                        .any(|d| d.frames.iter().any(|f| &f.id == *id))
                }) {
                    return Err(Error::format(
                        path,
                        format!("lists the frame '{missing}', which no dataset has"),
                    ));
                }
                for d in datasets.iter_mut() {
                    d.frames.retain(|f| ids.contains(&f.id));
                }
            }
        }
        Ok(())
    }
}

/// The shared real data (`../shared/data` beside the clone) in tests, when present; required
/// (a missing folder fails) when `SUPERDENSE_REQUIRE_SHARED` is set, as .ci/run does.
#[cfg(test)]
pub(crate) fn shared(rel: &str) -> Option<PathBuf> {
    let root = match std::env::var_os("SUPERDENSE_SHARED_DATA") {
        Some(p) => PathBuf::from(p),
        None => Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data"),
    };
    let p = root.join(rel);
    if p.exists() {
        return Some(p);
    }
    crate::testing::skipped("superdense", &p);
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn natural_order_reads_numbers() {
        let mut v = vec!["image_10", "image_2", "image_1", "a", "image_02"];
        v.sort_by(|a, b| natural_cmp(a, b));
        assert_eq!(v, ["a", "image_1", "image_2", "image_02", "image_10"]);
        assert!(natural_cmp("000046_10", "000100_10").is_lt());
    }

    #[test]
    fn every_shared_set_opens_by_its_folder() {
        let sets = [
            ("middlebury_2001_2003", Kind::Scenes, 4, Some("cones")),
            ("nyu_depth_v2_mini", Kind::Rgbd, 10, Some("image_0")),
            ("kitti2015_000046", Kind::KittiFlat, 1, Some("000046_10")),
            ("kitti_object_000000", Kind::KittiFlat, 1, Some("000000")),
            (
                "middlebury2014_motorcycle_skimage",
                Kind::Scene,
                1,
                Some("middlebury2014_motorcycle_skimage"),
            ),
        ];
        for (rel, kind, n, first) in sets {
            let Some(root) = shared(rel) else {
                eprintln!("skipped: ../shared/data/{rel} not present");
                continue;
            };
            let d = open(&root, None, &Overrides::default()).unwrap();
            assert_eq!((d.kind, d.frames.len()), (kind, n), "{rel}");
            assert_eq!(d.frames.first().map(|f| f.id.as_str()), first, "{rel}");
            // Every frame loads as a scene.
            for f in &d.frames {
                let s = crate::scene::load_scene(&f.spec)
                    .unwrap_or_else(|e| panic!("{rel} {}: {e}", f.id));
                assert!(s.width() > 0);
            }
        }
    }

    #[test]
    fn the_classic_middlebury_scale_comes_from_info_txt() {
        let Some(root) = shared("middlebury_2001_2003") else {
            return;
        };
        let d = open(&root, None, &Overrides::default()).unwrap();
        let tsukuba = d.frames.iter().find(|f| f.id == "tsukuba").unwrap();
        let s = crate::scene::load_scene(&tsukuba.spec).unwrap();
        // Scale 16: tsukuba's disparities are at most 15 px.
        let (lo, hi) = s.gt.as_ref().unwrap().valid_range().unwrap();
        assert!(lo >= 1.0 && hi <= 15.0 && hi > 10.0, "{lo} {hi}");
        assert!(s.right.is_some());
        // Without info.txt the scale is asked for by name.
        let dir = tempfile::tempdir().unwrap();
        for f in ["imL.png", "imR.png", "groundtruth.png"] {
            std::fs::copy(root.join("tsukuba").join(f), dir.path().join(f)).unwrap();
        }
        let spec = SceneSpec {
            path: Some(dir.path().to_path_buf()),
            ..Default::default()
        };
        let e = crate::scene::load_scene(&spec).unwrap_err().to_string();
        assert!(e.contains("info.txt") && e.contains("--gt-scale"), "{e}");
        let with = SceneSpec {
            gt_scale: Some(16.0),
            ..spec
        };
        assert!(crate::scene::load_scene(&with).is_ok());
    }

    #[test]
    fn filters_by_glob_and_by_id_file() {
        let mk = |ids: &[&str]| Dataset {
            name: "d".into(),
            root: PathBuf::from("d"),
            kind: Kind::Scenes,
            frames: ids
                .iter()
                .map(|i| Frame {
                    id: i.to_string(),
                    spec: SceneSpec::default(),
                })
                .collect(),
        };
        let mut ds = [mk(&["cones", "teddy", "tsukuba"])];
        FrameFilter::parse("t*").unwrap().select(&mut ds).unwrap();
        assert_eq!(ds[0].frames.len(), 2);
        let dir = tempfile::tempdir().unwrap();
        let list = dir.path().join("ids.txt");
        std::fs::write(&list, "# validation\ncones\n").unwrap();
        let mut ds = [mk(&["cones", "teddy"])];
        let f = FrameFilter::parse(list.to_str().unwrap()).unwrap();
        f.select(&mut ds).unwrap();
        assert_eq!(ds[0].frames[0].id, "cones");
        std::fs::write(&list, "venus\n").unwrap();
        let f = FrameFilter::parse(list.to_str().unwrap()).unwrap();
        let e = f.select(&mut [mk(&["cones"])]).unwrap_err().to_string();
        assert!(e.contains("ids.txt") && e.contains("venus"), "{e}");
    }

    #[test]
    fn an_unknown_folder_names_the_layouts_and_the_manifest() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("notes.txt"), "x").unwrap();
        let e = open(dir.path(), None, &Overrides::default())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("no known dataset layout") && e.contains("manifest"),
            "{e}"
        );
        let e = open(&dir.path().join("nothing"), None, &Overrides::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("nothing") && e.contains("no such file"), "{e}");
    }
}
