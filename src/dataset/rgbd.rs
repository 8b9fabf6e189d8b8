//! RGB-D folders: NYU-style numbered pairs, and TUM RGB-D's timestamped lists.

use std::path::{Path, PathBuf};

use super::{stem, Frame};
use crate::scene::layout::{self, file_name, sorted_entries};
use crate::scene::{Representation, SceneSpec};
use crate::{Error, Result};

/// NYU depth PNGs hold millimetres.
const NYU_SCALE: f32 = 1000.0;
/// TUM depth PNGs hold 1/5000 m.
const TUM_SCALE: f32 = 5000.0;
/// TUM's `associate.py` default: an RGB and a depth frame pair up within 20 ms.
const TUM_MAX_DT: f64 = 0.02;

/// (image, depth) pairs of a folder: `image_N.*` or `rgb_N.*` beside `depth_N.png`.
pub fn pairs(entries: &[PathBuf]) -> Vec<(PathBuf, PathBuf)> {
    entries
        .iter()
        .filter(|p| p.is_file() && layout::is_image_name(&file_name(p)))
        .filter_map(|p| {
            let s = stem(p);
            let n = s
                .strip_prefix("image_")
                .or_else(|| s.strip_prefix("rgb_"))?;
            let depth = p.with_file_name(format!("depth_{n}.png"));
            depth.is_file().then(|| (p.clone(), depth))
        })
        .collect()
}

/// Every NYU-style pair: GT depth in metres (uint16 mm), no calibration.
pub fn nyu_frames(root: &Path) -> Result<Vec<Frame>> {
    Ok(pairs(&sorted_entries(root)?)
        .into_iter()
        .map(|(image, depth)| Frame {
            id: stem(&image),
            spec: SceneSpec {
                left: Some(image),
                gt: Some(depth),
                gt_scale: Some(NYU_SCALE),
                gt_kind: Representation::Depth,
                ..Default::default()
            },
        })
        .collect())
}

/// A TUM list file: `timestamp path` lines, `#` comments.
fn read_list(path: &Path) -> Result<Vec<(f64, String)>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::read(path, e))?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let mut parts = line.split_whitespace();
        let (Some(t), Some(file)) = (parts.next(), parts.next()) else {
            return Err(Error::format(
                path,
                format!("line {}: expected 'timestamp file'", i + 1),
            ));
        };
        let t: f64 = t
            .parse()
            .ok()
            .filter(|t: &f64| t.is_finite())
            .ok_or_else(|| {
                Error::format(path, format!("line {}: '{t}' is not a timestamp", i + 1))
            })?;
        out.push((t, file.to_string()));
    }
    Ok(out)
}

/// Every RGB frame of a TUM sequence with a depth frame within 20 ms (each depth frame used
/// once, closest pairs first, as TUM's `associate.py`); depth / 5000 m.
pub fn tum_frames(root: &Path) -> Result<Vec<Frame>> {
    let rgb = read_list(&root.join("rgb.txt"))?;
    let depth = read_list(&root.join("depth.txt"))?;
    let mut candidates: Vec<(f64, usize, usize)> = Vec::new();
    for (i, (tr, _)) in rgb.iter().enumerate() {
        // depth.txt is sorted by time: look near the insertion point only.
        let k = depth.partition_point(|(td, _)| *td < tr - TUM_MAX_DT);
        for (j, (td, _)) in depth.iter().enumerate().skip(k) {
            if *td > tr + TUM_MAX_DT {
                break;
            }
            candidates.push(((tr - td).abs(), i, j));
        }
    }
    candidates.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let (mut used_rgb, mut used_depth) = (vec![false; rgb.len()], vec![false; depth.len()]);
    let mut frames = Vec::new();
    for (_, i, j) in candidates {
        if used_rgb[i] || used_depth[j] {
            continue;
        }
        used_rgb[i] = true;
        used_depth[j] = true;
        frames.push(Frame {
            id: format!("{:.6}", rgb[i].0),
            spec: SceneSpec {
                left: Some(root.join(&rgb[i].1)),
                gt: Some(root.join(&depth[j].1)),
                gt_scale: Some(TUM_SCALE),
                gt_kind: Representation::Depth,
                ..Default::default()
            },
        });
    }
    Ok(frames)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::{open, shared, Kind, Overrides};

    #[test]
    fn nyu_depth_is_read_in_metres() {
        let Some(root) = shared("nyu_depth_v2_mini") else {
            return;
        };
        let d = open(&root, None, &Overrides::default()).unwrap();
        assert_eq!(d.kind, Kind::Rgbd);
        let s = crate::scene::load_scene(&d.frames[0].spec).unwrap();
        assert_eq!(s.representation, Representation::Depth);
        let (lo, hi) = s.gt.as_ref().unwrap().valid_range().unwrap();
        // Indoor rooms: tenths of a metre to about ten metres.
        assert!(lo > 0.1 && hi < 12.0 && hi > 1.0, "{lo} {hi}");
    }

    #[test]
    fn tum_pairs_the_closest_timestamps_once() {
        let d = tempfile::tempdir().unwrap();
        std::fs::create_dir(d.path().join("rgb")).unwrap();
        std::fs::create_dir(d.path().join("depth")).unwrap();
        std::fs::write(
            d.path().join("rgb.txt"),
            "# color images\n1.000 rgb/1.000.png\n1.033 rgb/1.033.png\n2.000 rgb/2.000.png\n",
        )
        .unwrap();
        std::fs::write(
            d.path().join("depth.txt"),
            "# depth maps\n1.010 depth/1.010.png\n1.040 depth/1.040.png\n2.500 depth/2.500.png\n",
        )
        .unwrap();
        for f in ["rgb/1.000.png", "rgb/1.033.png", "rgb/2.000.png"] {
            image::RgbImage::new(8, 8).save(d.path().join(f)).unwrap();
        }
        for f in ["depth/1.010.png", "depth/1.040.png"] {
            image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_pixel(8, 8, image::Luma([5000]))
                .save(d.path().join(f))
                .unwrap();
        }
        let ds = open(d.path(), None, &Overrides::default()).unwrap();
        assert_eq!(ds.kind, Kind::Tum);
        let pairs: Vec<(String, String)> = ds
            .frames
            .iter()
            .map(|f| (f.id.clone(), file_name(f.spec.gt.as_ref().unwrap())))
            .collect();
        assert_eq!(
            pairs,
            [
                ("1.000000".to_string(), "1.010.png".to_string()),
                ("1.033000".to_string(), "1.040.png".to_string())
            ]
        );
        let s = crate::scene::load_scene(&ds.frames[0].spec).unwrap();
        assert_eq!(s.gt.as_ref().unwrap().get(0, 0), 1.0);
        std::fs::write(d.path().join("depth.txt"), "1.0\n").unwrap();
        let e = open(d.path(), None, &Overrides::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("depth.txt") && e.contains("line 1"), "{e}");
    }
}
