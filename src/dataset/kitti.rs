//! KITTI: stereo 2015 / 2012 training folders, depth completion, and flat files.

use std::path::{Path, PathBuf};

use super::{stem, Frame};
use crate::scene::layout::{self, file_name, sorted_entries};
use crate::scene::{Representation, SceneSpec};
use crate::{Error, Result};

fn spec_of(files: layout::SceneFiles) -> SceneSpec {
    SceneSpec {
        left: files.left,
        right: files.right,
        gt: files.gt,
        calib: files.calib,
        lidar: files.lidar,
        gt_scale: files.gt_scale,
        ..Default::default()
    }
}

/// Every reference frame (`*_10.png`) of a stereo training folder; GT is uint16 / 256.
pub fn stereo_frames(root: &Path) -> Result<Vec<Frame>> {
    let (left_dir, right_dir) = layout::kitti_stereo_dirs(root)
        .ok_or_else(|| Error::format(root, "no image_2/ (or colored_0/, image_0/) folder"))?;
    Ok(layout::kitti_stereo_frames(&left_dir)?
        .into_iter()
        .map(|left| Frame {
            id: stem(&left),
            spec: spec_of(layout::kitti_stereo_files(root, &right_dir, left)),
        })
        .collect())
}

/// Every `image_2_<id>` file of a flat folder.
pub fn flat_frames(root: &Path) -> Result<Vec<Frame>> {
    let entries = sorted_entries(root)?;
    Ok(entries
        .iter()
        .filter(|p| {
            let n = file_name(p);
            p.is_file() && n.starts_with("image_2_") && layout::is_image_name(&n)
        })
        .map(|left| {
            let id = stem(left).trim_start_matches("image_2_").to_string();
            Frame {
                id,
                spec: spec_of(layout::kitti_flat_files(&entries, left.clone())),
            }
        })
        .collect())
}

const DEPTH_GT: [&str; 2] = ["groundtruth_depth", "groundtruth"];

/// KITTI depth completion's selection folders: `image/` beside `velodyne_raw/` or a GT folder.
pub fn is_depth_completion(root: &Path) -> bool {
    root.join("image").is_dir()
        && (root.join("velodyne_raw").is_dir() || DEPTH_GT.iter().any(|g| root.join(g).is_dir()))
}

/// A file in `folder` for the image `name`: the same name, or the name with its first
/// `_image_` replaced by `_<folder>_` (`…_image_0000000005_image_02.png` →
/// `…_velodyne_raw_0000000005_image_02.png`), with extension `ext`.
fn companion(root: &Path, folder: &str, name: &str, ext: &str) -> Option<PathBuf> {
    let with_ext = |n: &str| -> String {
        let s = Path::new(n)
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        format!("{s}.{ext}")
    };
    let same = root.join(folder).join(with_ext(name));
    if same.is_file() {
        return Some(same);
    }
    let renamed = name.replacen("_image_", &format!("_{folder}_"), 1);
    Some(root.join(folder).join(with_ext(&renamed))).filter(|p| p.is_file())
}

/// Every image of a depth-completion folder: the projected scan (`velodyne_raw`, uint16 / 256
/// m) is the sparse signal, `groundtruth_depth` the GT (uint16 / 256 m), `intrinsics/*.txt`
/// the 3×3 K.
pub fn depth_frames(root: &Path) -> Result<Vec<Frame>> {
    let images = sorted_entries(&root.join("image"))?;
    Ok(images
        .into_iter()
        .filter(|p| p.is_file() && layout::is_image_name(&file_name(p)))
        .map(|left| {
            let name = file_name(&left);
            let sparse = companion(root, "velodyne_raw", &name, "png");
            let gt = DEPTH_GT
                .iter()
                .find_map(|g| companion(root, g, &name, "png"));
            Frame {
                id: stem(&left),
                spec: SceneSpec {
                    left: Some(left),
                    sparse_scale: sparse.as_ref().map(|_| 256.0),
                    sparse,
                    gt_scale: gt.as_ref().map(|_| 256.0),
                    gt,
                    gt_kind: Representation::Depth,
                    calib: companion(root, "intrinsics", &name, "txt"),
                    ..Default::default()
                },
            }
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::{open, Kind, Overrides};

    fn png16(path: &Path, w: u32, h: u32, v: u16) {
        image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_pixel(w, h, image::Luma([v]))
            .save(path)
            .unwrap();
    }

    #[test]
    fn a_stereo_training_folder_lists_its_reference_frames() {
        let d = tempfile::tempdir().unwrap();
        for f in ["image_2", "image_3", "disp_occ_0", "calib_cam_to_cam"] {
            std::fs::create_dir(d.path().join(f)).unwrap();
        }
        for id in ["000000", "000001"] {
            for f in ["image_2", "image_3"] {
                for t in ["10", "11"] {
                    image::RgbImage::new(16, 8)
                        .save(d.path().join(f).join(format!("{id}_{t}.png")))
                        .unwrap();
                }
            }
            png16(
                &d.path().join("disp_occ_0").join(format!("{id}_10.png")),
                16,
                8,
                2560,
            );
        }
        std::fs::write(
            d.path().join("calib_cam_to_cam/000001.txt"),
            "P_rect_02: 721.5 0 8 44.8 0 721.5 4 0.2 0 0 1 0.003\nP_rect_03: 721.5 0 8 -339.5 0 721.5 4 2.2 0 0 1 0.003\n",
        )
        .unwrap();
        let ds = open(d.path(), None, &Overrides::default()).unwrap();
        assert_eq!(ds.kind, Kind::KittiStereo);
        let ids: Vec<&str> = ds.frames.iter().map(|f| f.id.as_str()).collect();
        assert_eq!(ids, ["000000_10", "000001_10"]);
        assert!(ds.frames[0].spec.calib.is_none());
        let s = crate::scene::load_scene(&ds.frames[1].spec).unwrap();
        assert_eq!(s.gt.as_ref().unwrap().get(3, 3), 10.0);
        assert!((s.calib.as_ref().unwrap().baseline_m - 0.5327).abs() < 1e-3);
    }

    #[test]
    fn depth_completion_pairs_files_by_their_renamed_names() {
        let d = tempfile::tempdir().unwrap();
        for f in ["image", "velodyne_raw", "groundtruth_depth", "intrinsics"] {
            std::fs::create_dir(d.path().join(f)).unwrap();
        }
        let base = "2011_09_26_drive_0002_sync";
        image::RgbImage::new(12, 6)
            .save(
                d.path()
                    .join(format!("image/{base}_image_0000000005_image_02.png")),
            )
            .unwrap();
        png16(
            &d.path().join(format!(
                "velodyne_raw/{base}_velodyne_raw_0000000005_image_02.png"
            )),
            12,
            6,
            512,
        );
        png16(
            &d.path().join(format!(
                "groundtruth_depth/{base}_groundtruth_depth_0000000005_image_02.png"
            )),
            12,
            6,
            768,
        );
        std::fs::write(
            d.path()
                .join(format!("intrinsics/{base}_image_0000000005_image_02.txt")),
            "721.5377 0.0 596.5593 0.0 721.5377 149.854 0.0 0.0 1.0\n",
        )
        .unwrap();
        let ds = open(d.path(), None, &Overrides::default()).unwrap();
        assert_eq!((ds.kind, ds.frames.len()), (Kind::KittiDepth, 1));
        let s = crate::scene::load_scene(&ds.frames[0].spec).unwrap();
        assert_eq!(s.representation, Representation::Depth);
        assert_eq!(s.gt.as_ref().unwrap().get(0, 0), 3.0);
        assert_eq!(s.sparse.as_ref().unwrap().get(0, 0), 2.0);
        assert!((s.calib.as_ref().unwrap().focal_px - 721.5377).abs() < 1e-9);
    }
}
