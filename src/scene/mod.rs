//! What a user loads: a left image, optionally a right image, ground truth, calibration,
//! a raw LiDAR scan, a sparse map from a file and a base estimate.

pub mod formats;
pub mod geometry;
pub mod layout;

use image::RgbImage;
use serde::{Deserialize, Serialize};

pub use formats::calib::{Calib, LidarCalib};
pub use formats::velodyne::VeloPoint;
pub use layout::{load_scene, SceneSpec};

use crate::{Error, Map, Result};

/// What the values of the scene's maps mean.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
#[derive(clap::ValueEnum)]
pub enum Representation {
    /// Disparity of the left image, px.
    #[default]
    Disparity,
    /// Depth along the optical axis, m.
    Depth,
}

impl Representation {
    pub fn as_str(self) -> &'static str {
        match self {
            Representation::Disparity => "disparity",
            Representation::Depth => "depth",
        }
    }
    /// Unit of the values.
    pub fn unit(self) -> &'static str {
        match self {
            Representation::Disparity => "px",
            Representation::Depth => "m",
        }
    }
}

/// A loaded scene. Every map has the left image's size.
#[derive(Clone, Debug)]
pub struct Scene {
    pub name: String,
    pub left: RgbImage,
    pub right: Option<RgbImage>,
    /// Ground truth in `representation`, `NaN` = invalid.
    pub gt: Option<Map>,
    pub representation: Representation,
    pub calib: Option<Calib>,
    /// Raw LiDAR scan (velodyne frame); projected with `calib.lidar`.
    pub lidar: Option<Vec<VeloPoint>>,
    /// Where the LiDAR scan came from (for reports).
    pub lidar_name: Option<String>,
    /// A sparse signal read from a file, in `representation`.
    pub sparse: Option<Map>,
    pub sparse_name: Option<String>,
    /// A base estimate D for output guidance, in `representation`.
    pub base: Option<Map>,
    /// Largest disparity to consider (from `--max-disp`, the calib's `ndisp`, or the GT).
    pub max_disp: Option<u32>,
}

impl Scene {
    pub fn width(&self) -> usize {
        self.left.width() as usize
    }
    pub fn height(&self) -> usize {
        self.left.height() as usize
    }

    /// Resizes the whole scene by `f`: images (bilinear), maps (nearest; sparse maps keep every
    /// point), disparity values, and the calibration.
    pub fn rescale(&mut self, f: f64) -> Result<()> {
        if !(f.is_finite() && f > 0.0) {
            return Err(Error::param(
                "scale",
                format!("must be a positive number, got {f}"),
            ));
        }
        if (f - 1.0).abs() < 1e-12 {
            return Ok(());
        }
        let w = ((self.width() as f64) * f).round() as usize;
        let h = ((self.height() as f64) * f).round() as usize;
        if w > 20_000 || h > 20_000 {
            return Err(Error::param(
                "scale",
                format!("{f} makes a {w}x{h} scene (at most 20000 px a side)"),
            ));
        }
        if w < 8 || h < 8 {
            return Err(Error::param(
                "scale",
                format!("{f} leaves only {w}x{h} pixels"),
            ));
        }
        let filter = image::imageops::FilterType::Triangle;
        self.left = image::imageops::resize(&self.left, w as u32, h as u32, filter);
        if let Some(r) = &self.right {
            self.right = Some(image::imageops::resize(r, w as u32, h as u32, filter));
        }
        let value_scale = match self.representation {
            Representation::Disparity => f as f32,
            Representation::Depth => 1.0,
        };
        let fix = |m: Map| m.map_valid(|v| v * value_scale);
        self.gt = self.gt.take().map(|m| fix(m.resize_nearest(w, h)));
        self.base = self.base.take().map(|m| fix(m.resize_nearest(w, h)));
        self.sparse = self.sparse.take().map(|m| fix(m.resize_sparse(w, h)));
        self.calib = self.calib.as_ref().map(|c| c.scaled(f));
        self.max_disp = self.max_disp.map(|d| ((d as f64) * f).ceil() as u32);
        Ok(())
    }
}
