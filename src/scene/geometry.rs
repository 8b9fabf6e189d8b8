//! Scene geometry: disparity ↔ depth through a calibration, and back-projection into 3D.
//! Shared by guidance (GSM works in disparity, GDC in depth), the evaluator and the 3D
//! recordings.

use super::{Calib, Representation, Scene};
use crate::Map;

/// Disparity → the scene's representation (depth needs a stereo calibration).
pub fn disparity_to_repr(d: &Map, repr: Representation, calib: Option<&Calib>) -> Option<Map> {
    match repr {
        Representation::Disparity => Some(d.clone()),
        Representation::Depth => {
            let c = calib.filter(|c| c.has_stereo())?;
            Some(d.map_valid(|v| {
                c.depth_from_disparity(v as f64)
                    .map(|z| z as f32)
                    .unwrap_or(f32::NAN)
            }))
        }
    }
}

/// The scene's representation → disparity (depth needs a stereo calibration).
pub fn repr_to_disparity(m: &Map, repr: Representation, calib: Option<&Calib>) -> Option<Map> {
    match repr {
        Representation::Disparity => Some(m.clone()),
        Representation::Depth => {
            let c = calib.filter(|c| c.has_stereo())?;
            Some(m.map_valid(|z| {
                c.disparity_from_depth(z as f64)
                    .map(|d| d as f32)
                    .unwrap_or(f32::NAN)
            }))
        }
    }
}

/// The calibration a scene is back-projected with (GDC, 3D recordings): a focal length, and a
/// baseline unless the scene is in depth already.
pub fn calib_3d(scene: &Scene) -> Option<&Calib> {
    let c = scene.calib.as_ref()?;
    let ok = match scene.representation {
        Representation::Disparity => c.has_stereo(),
        Representation::Depth => c.focal_px > 0.0,
    };
    ok.then_some(c)
}

/// A map of the scene's representation in depth (m); `None` without a calibration.
pub fn depth_of(scene: &Scene, m: &Map) -> Option<Map> {
    match scene.representation {
        Representation::Depth => Some(m.clone()),
        Representation::Disparity => {
            disparity_to_repr(m, Representation::Depth, scene.calib.as_ref())
        }
    }
}

/// The 3D point (camera frame, m) of pixel (u, v) at depth z.
#[inline]
pub fn back_project(calib: &Calib, u: f64, v: f64, z: f64) -> [f64; 3] {
    [
        (u - calib.cx) * z / calib.focal_px,
        (v - calib.cy) * z / calib.focal_px,
        z,
    ]
}
