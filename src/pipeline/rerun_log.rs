//! A scene's rerun recording (feature `rerun`): GT, base and every run as depth maps and point
//! clouds.

use super::record::RunOutput;
use crate::expand::{self};
use crate::export;
use crate::scene::geometry::{calib_3d, depth_of};
use crate::scene::Scene;
use crate::signal::SparseSignal;
use crate::{Error, Map, Result};

/// A rerun recording of a scene: GT, base and every run as depth maps and point clouds, the raw
/// and expanded points, `notes` as text. `error_colors`: colour the clouds by their error
/// against the GT instead of the image.
#[cfg(feature = "rerun")]
pub fn scene_log<'s>(
    scene: &'s Scene,
    signal: &SparseSignal,
    base: Option<&Map>,
    runs: &[&RunOutput],
    notes: String,
    error_colors: bool,
) -> Result<export::recording::SceneLog<'s>> {
    use export::recording::{Cloud, ExpandedPoints, SceneLog};
    let what = "3D recording";
    let calib = calib_3d(scene).ok_or_else(|| {
        Error::input(
            what,
            "needs a calibration to back-project (calib file, or --focal and --baseline)",
        )
    })?;
    let depth =
        |m: &Map| depth_of(scene, m).ok_or_else(|| Error::input(what, "no stereo calibration"));
    let gt = scene.gt.as_ref();
    let colors = |m: &Map| -> Option<Vec<[u8; 3]>> {
        let gt = gt.filter(|_| error_colors)?;
        Some(
            (0..m.len())
                .map(|i| {
                    let (g, v) = (gt.data[i], m.data[i]);
                    if g.is_nan() || v.is_nan() {
                        [128, 128, 128]
                    } else {
                        export::colormap::kitti_error((v - g).abs(), g)
                    }
                })
                .collect(),
        )
    };
    let mut clouds = Vec::new();
    if let Some(g) = gt {
        clouds.push(Cloud {
            path: "gt".into(),
            depth: depth(g)?,
            colors: None,
        });
    }
    if let Some(b) = base {
        clouds.push(Cloud {
            path: "base".into(),
            depth: depth(b)?,
            colors: colors(b),
        });
    }
    let mut expansions: Vec<ExpandedPoints> = Vec::new();
    for r in runs {
        clouds.push(Cloud {
            path: format!("{}/{}", r.record.guidance.as_str(), r.record.expansion),
            depth: depth(&r.output)?,
            colors: colors(&r.output),
        });
        let name = r.record.expansion.as_str();
        if r.record.expansion != expand::none::ID && !expansions.iter().any(|e| e.expansion == name)
        {
            expansions.push(ExpandedPoints {
                expansion: name.to_string(),
                depth: depth(&r.expansion.value)?,
                confidence: r.expansion.confidence.clone(),
            });
        }
    }
    let sparse_depth = depth(&signal.to_map())?;
    let sparse = signal
        .points
        .iter()
        .map(|p| (p.x, p.y, sparse_depth.get(p.x as usize, p.y as usize)))
        .filter(|p| p.2.is_finite())
        .collect();
    let depth_range = clouds
        .first()
        .and_then(|c| c.depth.valid_range())
        .unwrap_or((0.0, 1.0));
    Ok(SceneLog {
        scene_name: scene.name.clone(),
        calib,
        image: &scene.left,
        sparse,
        clouds,
        expansions,
        depth_range,
        notes,
        sparse_first: scene.lidar.is_some(),
    })
}
