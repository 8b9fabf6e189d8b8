//! What the app persists (its settings) and what a user can do to it (its commands).

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::expand::{self, ExpandConfig, ExpansionId};
use crate::guide::{self, GuidanceId};
use crate::views::{self, ViewId};

pub use super::dataset::SortKey;

/// Shared zoom/pan of the views: `center` in image pixels, `zoom` in screen points per image
/// pixel relative to fitting the whole image.
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
pub struct Transform {
    pub zoom: f32,
    /// NaN: the image's centre.
    pub center: [f32; 2],
}

/// Bit-wise, so that the default's NaN centre equals itself (a panel that compares its copy of
/// the settings with the state's must not see a change where there is none).
impl PartialEq for Transform {
    fn eq(&self, o: &Self) -> bool {
        self.zoom.to_bits() == o.zoom.to_bits()
            && self.center[0].to_bits() == o.center[0].to_bits()
            && self.center[1].to_bits() == o.center[1].to_bits()
    }
}

impl Default for Transform {
    fn default() -> Self {
        Transform {
            zoom: 1.0,
            center: [f32::NAN, f32::NAN],
        }
    }
}

/// Settings that persist between runs (eframe storage).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Settings {
    pub expansion: ExpansionId,
    pub guidance: GuidanceId,
    pub params: ExpandConfig,
    pub views: Vec<ViewId>,
    pub show_edges: bool,
    pub transform: Transform,
    pub recent: Vec<String>,
    pub slice_aggregated: bool,
    /// Which volume the x–d slice image shows: 0 raw, 1 GSM, 2 S³.
    pub slice_volume: usize,
    /// Overlay the left image's intensity edges (gradient magnitude above a threshold).
    pub show_image_edges: bool,
    /// Compare mode: the same views for several methods, one column per method.
    pub columns: bool,
    pub column_methods: Vec<ExpansionId>,
    pub column_views: Vec<ViewId>,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            expansion: expand::adhoc::ID,
            guidance: guide::output::ID,
            params: ExpandConfig::default(),
            views: vec![
                views::SPARSE,
                views::EXPANDED,
                views::CONFIDENCE,
                views::BASE,
                views::OUTPUT,
                views::ERROR,
            ],
            show_edges: false,
            transform: Transform::default(),
            recent: Vec::new(),
            slice_aggregated: true,
            slice_volume: 2,
            show_image_edges: false,
            columns: false,
            column_methods: vec![expand::adhoc::ID, expand::slic::ID, expand::s3::ID],
            column_views: vec![views::EXPANDED, views::CONFIDENCE, views::ERROR],
        }
    }
}

/// Everything a user can do to the state. Panels, shortcuts and tests all go through
/// [`AppState::apply`].
#[derive(Clone, Debug)]
pub enum Command {
    /// New settings (a panel edited a copy): method, guidance, parameters, views, display.
    Settings(Box<Settings>),
    /// Opens a folder or a left image (the current scene stays if it fails).
    OpenPath(PathBuf),
    /// Reloads the scene with another memory budget for the matcher, MiB (the current scene
    /// stays if the pair does not fit).
    MemBudget(u64),
    /// Uses a sparse map file as the shown scene's signal.
    SparseFile(PathBuf),
    /// Uses a raw Velodyne scan as the shown scene's signal.
    Lidar(PathBuf),
    /// Back to the signal the scene provides.
    SceneSignal,
    /// The signal picker's text and seed, and applying them.
    SampleText(String),
    Seed(u64),
    ApplySample,
    /// The edge band's half-width, and re-evaluating with it.
    EdgeWidth(usize),
    ApplyEdgeWidth,
    /// GSM's trust threshold, and re-running GSM with it.
    GsmTrust(f32),
    ApplyGsmTrust,
    /// Stops the running computation and the shown runs not computed yet.
    Cancel,
    /// Asks again for the shown runs that were cancelled or failed.
    Retry,
    DismissError,
    SweepText(String),
    StartSweep,
    ShowSweep(bool),
    /// The shared value range of the value maps.
    Range(f32, f32),
    ResetRange,
    /// The pixel under the pointer.
    Hover(Option<(usize, usize)>),
    /// A clicked pixel: the contribution inspector there, and its cost-volume slices (with a
    /// stereo pair).
    Click(usize, usize),
    /// The inspector's source shown in detail for a run (its id; the source's index).
    InspectSource(String, usize),
    ShowInspector(bool),
    /// The confidence-analysis panel.
    ShowConfidence(bool),
    /// The panel's curves as a figure (.png / .svg) or a table (.csv).
    ExportConfidenceFigure(PathBuf),
    ExportConfidenceTable(PathBuf),
    ExportFigure(PathBuf),
    ExportTable(PathBuf),
    /// One view of one run (its id) as PNG.
    ExportView(ViewId, String, PathBuf),
    /// The scene and every cached run to rerun: a viewer (`None`) or an `.rrd` file.
    Record3d(Option<PathBuf>),
    /// Opens a dataset folder, a manifest or an `eval` output folder in the dataset browser.
    OpenDataset(PathBuf),
    /// Shows another dataset of the `eval` folder the browser has open.
    PickDataset(String),
    /// Evaluates the browser's frames in the background with the current settings.
    EvaluateDataset,
    CancelDataset,
    ShowDataset(bool),
    /// The guidance the browser's table shows.
    DatasetGuidance(GuidanceId),
    SortDataset(SortKey),
    /// Opens a frame of the browser's dataset in the inspector, with the current settings.
    OpenFrame(String),
    /// The browser's strip plot (.png / .svg) or table (.csv / .md).
    ExportDatasetFigure(PathBuf),
    ExportDatasetTable(PathBuf),
}
