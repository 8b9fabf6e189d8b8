//! Rerun recordings of a scene (feature `rerun`): the camera, the left image, every depth map,
//! back-projected point clouds per method, the raw sparse points and the expanded points
//! coloured by confidence, with a blueprint that opens in a useful layout.
//!
//! Entity paths (one per method, so they can be toggled and compared):
//! - `world` (RDF, the left camera at the origin), `world/camera` (Pinhole),
//!   `world/camera/image` (left image);
//! - `world/sparse` raw points (turbo by depth), `world/expanded/<expansion>` expanded points
//!   (viridis by C);
//! - `world/gt`, `world/base`, `world/<guidance>/<expansion>` clouds (image colours, or the KITTI
//!   error colours when asked);
//! - `maps/gt`, `maps/base`, `maps/<guidance>/<expansion>` depth images,
//!   `maps/confidence/<expansion>` confidence pictures; `info` the metrics table.

use std::path::{Path, PathBuf};

use image::RgbImage;
use rerun::blueprint::{
    Blueprint, ContainerLike, Horizontal, Spatial2DView, Spatial3DView, Tabs, TextDocumentView,
    Vertical,
};
use rerun::{RecordingStream, RecordingStreamBuilder};

use crate::export::colormap;
use crate::scene::Calib;
use crate::{Error, Map, Result};

/// A point cloud of one depth map.
pub struct Cloud {
    /// Entity path under `world/` (and `maps/`), e.g. `gdc/adhoc`.
    pub path: String,
    /// Depth in metres, `NaN` = no point.
    pub depth: Map,
    /// Per-pixel colours (e.g. error colours); `None`: the left image's.
    pub colors: Option<Vec<[u8; 3]>>,
}

/// An expansion: G_exp in metres and its confidence.
pub struct ExpandedPoints {
    pub expansion: String,
    pub depth: Map,
    pub confidence: Map,
}

/// Everything one recording shows.
pub struct SceneLog<'a> {
    pub scene_name: String,
    pub calib: &'a Calib,
    pub image: &'a RgbImage,
    /// The raw sparse points (x, y, depth m).
    pub sparse: Vec<(u32, u32, f32)>,
    /// GT, base and guided clouds, in that order.
    pub clouds: Vec<Cloud>,
    pub expansions: Vec<ExpandedPoints>,
    /// Depth range shared by every depth picture, m.
    pub depth_range: (f32, f32),
    /// Markdown shown in the `info` view.
    pub notes: String,
    /// Open on the 3D view of the sparse signal alone (a LiDAR scan: its scan lines) instead of
    /// every cloud.
    pub sparse_first: bool,
}

const APP_ID: &str = "superdense";

fn rr(e: impl std::fmt::Display) -> String {
    format!("rerun: {e}")
}

impl SceneLog<'_> {
    /// Saves the recording to `path` (written beside it, then renamed: never a partial file).
    pub fn save(&self, path: &Path) -> Result<()> {
        let name = path
            .file_name()
            .ok_or_else(|| Error::write(path, "not a file path"))?;
        let tmp: PathBuf = path.with_file_name(format!(
            ".{}.partial-{}",
            name.to_string_lossy(),
            std::process::id()
        ));
        let result = (|| -> Result<()> {
            let rec = RecordingStreamBuilder::new(APP_ID)
                .with_blueprint(self.blueprint())
                .save(&tmp)
                .map_err(|e| Error::write(path, rr(e)))?;
            self.log(&rec).map_err(|e| Error::write(path, e))?;
            rec.flush_blocking()
                .map_err(|e| Error::write(path, rr(e)))?;
            // The footer is written when the last handle goes.
            drop(rec);
            std::fs::rename(&tmp, path).map_err(|e| Error::write(path, e))
        })();
        if result.is_err() {
            let _ = std::fs::remove_file(&tmp);
        }
        result
    }

    /// Sends the recording to a running viewer, or spawns `rerun` (from PATH) first.
    pub fn spawn(&self) -> Result<()> {
        let rec = RecordingStreamBuilder::new(APP_ID)
            .with_blueprint(self.blueprint())
            .spawn()
            .map_err(|e| {
                Error::internal(
                    "rerun",
                    format!(
                        "{} (the viewer comes with `pip install rerun-sdk==0.36.3`)",
                        rr(e)
                    ),
                )
            })?;
        self.log(&rec).map_err(|e| Error::internal("rerun", e))?;
        rec.flush_blocking()
            .map_err(|e| Error::internal("rerun", rr(e)))?;
        Ok(())
    }

    /// Entity paths of the 2D maps, in the order of the map tabs.
    fn map_paths(&self) -> Vec<String> {
        let mut v: Vec<String> = self
            .clouds
            .iter()
            .map(|c| format!("maps/{}", c.path))
            .collect();
        v.extend(
            self.expansions
                .iter()
                .map(|e| format!("maps/confidence/{}", e.expansion)),
        );
        v
    }

    fn blueprint(&self) -> Blueprint {
        let tabs: Vec<ContainerLike> = self
            .map_paths()
            .into_iter()
            .map(|p| {
                let title = p.trim_start_matches("maps/").to_string();
                Spatial2DView::new(title).with_origin(p).into()
            })
            .collect();
        let all: ContainerLike = Spatial3DView::new("3D: every cloud")
            .with_origin("/world")
            .into();
        let sparse: ContainerLike = Spatial3DView::new("3D: sparse signal")
            .with_origin("/world")
            .with_contents(["+ /world/sparse", "+ /world/camera/**"])
            .into();
        let views = if self.sparse_first {
            [sparse, all]
        } else {
            [all, sparse]
        };
        Blueprint::new(
            Horizontal::new([
                Tabs::new(views).into(),
                Vertical::new([
                    Spatial2DView::new("left image")
                        .with_origin("/world/camera")
                        .into(),
                    Tabs::new(tabs).into(),
                    TextDocumentView::new("metrics").with_origin("/info").into(),
                ])
                .with_row_shares([0.35, 0.45, 0.2])
                .into(),
            ])
            .with_column_shares([0.6, 0.4]),
        )
    }

    fn log(&self, rec: &RecordingStream) -> std::result::Result<(), String> {
        let c = self.calib;
        let (w, h) = (self.image.width(), self.image.height());
        rec.log_static("world", &rerun::ViewCoordinates::RDF())
            .map_err(rr)?;
        let pinhole = rerun::Pinhole::new(
            rerun::components::PinholeProjection::from_focal_length_and_principal_point(
                [c.focal_px as f32, c.focal_px as f32],
                [c.cx as f32, c.cy as f32],
            ),
        )
        .with_resolution([w as f32, h as f32])
        .with_image_plane_distance(0.5);
        rec.log_static("world/camera", &pinhole).map_err(rr)?;
        rec.log_static(
            "world/camera/image",
            &rerun::Image::from_rgb24(self.image.as_raw().clone(), [w, h]),
        )
        .map_err(rr)?;
        let info = format!("# {}\n\n{}", self.scene_name, self.notes);
        rec.log_static("info", &rerun::TextDocument::from_markdown(info))
            .map_err(rr)?;

        let (lo, hi) = self.depth_range;
        // Raw sparse points: turbo by depth, a little larger than the clouds' points.
        let (pos, col): (Vec<[f32; 3]>, Vec<[u8; 3]>) = self
            .sparse
            .iter()
            .map(|&(x, y, z)| {
                (
                    point(c, x as usize, y as usize, z),
                    colormap::turbo(z, lo, hi),
                )
            })
            .unzip();
        rec.log_static(
            "world/sparse",
            &rerun::Points3D::new(pos)
                .with_colors(col)
                .with_radii([rerun::Radius::new_ui_points(3.0)]),
        )
        .map_err(rr)?;

        for cloud in &self.clouds {
            let (pos, col) = self.points_of(&cloud.depth, cloud.colors.as_deref(), |_| true);
            rec.log_static(
                format!("world/{}", cloud.path),
                &rerun::Points3D::new(pos)
                    .with_colors(col)
                    .with_radii([rerun::Radius::new_ui_points(1.0)]),
            )
            .map_err(rr)?;
            rec.log_static(
                format!("maps/{}", cloud.path),
                &depth_image(&cloud.depth, lo, hi),
            )
            .map_err(rr)?;
        }
        for e in &self.expansions {
            let colors: Vec<[u8; 3]> = e
                .confidence
                .data
                .iter()
                .map(|&v| colormap::confidence(v))
                .collect();
            let (pos, col) = self.points_of(&e.depth, Some(&colors), |i| {
                let v = e.confidence.data[i];
                v > 0.0 && v < 1.0
            });
            rec.log_static(
                format!("world/expanded/{}", e.expansion),
                &rerun::Points3D::new(pos)
                    .with_colors(col)
                    .with_radii([rerun::Radius::new_ui_points(1.5)]),
            )
            .map_err(rr)?;
            let pic = crate::export::figure::render_confidence(&e.confidence);
            rec.log_static(
                format!("maps/confidence/{}", e.expansion),
                &rerun::Image::from_rgb24(pic.into_raw(), [w, h]),
            )
            .map_err(rr)?;
        }
        Ok(())
    }

    /// Back-projected points of `depth` where `keep(i)`, with their colours.
    fn points_of(
        &self,
        depth: &Map,
        colors: Option<&[[u8; 3]]>,
        keep: impl Fn(usize) -> bool,
    ) -> (Vec<[f32; 3]>, Vec<[u8; 3]>) {
        let w = depth.width;
        let img = self.image.as_raw();
        let mut pos = Vec::new();
        let mut col = Vec::new();
        for (i, &z) in depth.data.iter().enumerate() {
            if !(z.is_finite() && z > 0.0 && keep(i)) {
                continue;
            }
            pos.push(point(self.calib, i % w, i / w, z));
            col.push(match colors {
                Some(cs) => cs[i],
                None => [img[3 * i], img[3 * i + 1], img[3 * i + 2]],
            });
        }
        (pos, col)
    }
}

fn point(c: &Calib, x: usize, y: usize, z: f32) -> [f32; 3] {
    let p = crate::scene::geometry::back_project(c, x as f64, y as f64, z as f64);
    [p[0] as f32, p[1] as f32, p[2] as f32]
}

/// A depth map as a rerun DepthImage (metres, turbo over the shared range, 0 = no value).
fn depth_image(depth: &Map, lo: f32, hi: f32) -> rerun::DepthImage {
    let vals: Vec<f32> = depth
        .data
        .iter()
        .map(|&z| if z.is_finite() && z > 0.0 { z } else { 0.0 })
        .collect();
    let bytes: Vec<u8> = vals.iter().flat_map(|v| v.to_le_bytes()).collect();
    rerun::DepthImage::from_data_type_and_bytes(
        bytes,
        [depth.width as u32, depth.height as u32],
        rerun::ChannelDatatype::F32,
    )
    .with_meter(1.0_f32)
    .with_colormap(rerun::components::Colormap::Turbo)
    .with_depth_range(rerun::components::ValueRange::new(lo as f64, hi as f64))
}
