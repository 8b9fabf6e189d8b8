//! What the app persists (its settings) and what a user can do to it (its commands).

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::expand::{self, ExpandConfig, ExpansionId};
use crate::guide::{self, GuidanceId};
use crate::views::{self, ViewId};

pub use super::dataset::SortKey;
use super::dialogs::{Ask, Then};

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

/// How many recently opened paths the app keeps.
pub const RECENT: usize = 8;

impl Settings {
    /// The settings with every value the app cannot use replaced by its default: what the app
    /// starts with from a stored file that another version, a crash or a hand edit left odd
    /// (a zoom of 0 or NaN, a volume index out of range, parameters that fail validation).
    pub fn sanitized(mut self) -> Settings {
        let d = Settings::default();
        let tf = &mut self.transform;
        if !(tf.zoom.is_finite() && (1.0..=64.0).contains(&tf.zoom)) {
            tf.zoom = d.transform.zoom;
        }
        for c in &mut tf.center {
            if !c.is_finite() {
                *c = f32::NAN;
            }
        }
        if self.slice_volume > 2 {
            self.slice_volume = d.slice_volume;
        }
        if self.params.validate().is_err() {
            self.params = d.params;
        }
        dedup(&mut self.views);
        dedup(&mut self.column_views);
        dedup(&mut self.column_methods);
        if self.views.is_empty() {
            self.views = d.views;
        }
        if self.column_views.is_empty() {
            self.column_views = d.column_views;
        }
        if self.column_methods.is_empty() {
            self.column_methods = d.column_methods;
        }
        self.recent.truncate(RECENT);
        self
    }
}

fn dedup<T: PartialEq>(v: &mut Vec<T>) {
    let mut i = 0;
    while i < v.len() {
        if v[..i].contains(&v[i]) {
            v.remove(i);
        } else {
            i += 1;
        }
    }
}

/// Fuzz target (`superdense::fuzz`): a stored settings value as eframe reads it (RON), then
/// sanitised; what comes out must be usable.
pub fn fuzz_settings(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(s) = ron::from_str::<Settings>(text) else {
        return;
    };
    let s = s.sanitized();
    assert!(s.params.validate().is_ok(), "sanitised parameters fail");
    assert!(s.transform.zoom.is_finite() && s.transform.zoom >= 1.0);
    assert!(s.slice_volume <= 2 && s.recent.len() <= RECENT);
    assert!(!s.views.is_empty() && !s.column_methods.is_empty());
    // Sanitising is idempotent: a second pass changes nothing.
    assert_eq!(s.clone().sanitized(), s);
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
    /// A guidance's parameters in the side panel's draft, and re-running with them (the
    /// scene's evaluator is rebuilt).
    GuideDraft(GuidanceId, serde_json::Value),
    ApplyGuide(GuidanceId),
    /// Stops the running computation and the shown runs not computed yet.
    Cancel,
    /// Asks again for the shown runs that were cancelled or failed.
    Retry,
    DismissError,
    SweepText(String),
    StartSweep,
    ShowSweep(bool),
    /// Fits S³ to the shown scene's signal without its GT (in the background, cancellable),
    /// writes the model here and switches S³ to it.
    FitS3(PathBuf),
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
    /// Forgets the file reads and writes in flight (a dataset being opened, an export).
    CancelFiles,
    ShowDataset(bool),
    /// The guidance the browser's table shows.
    DatasetGuidance(GuidanceId),
    SortDataset(SortKey),
    /// Opens a frame of the browser's dataset in the inspector, with the current settings.
    OpenFrame(String),
    /// The browser's strip plot (.png / .svg) or table (.csv / .md).
    ExportDatasetFigure(PathBuf),
    ExportDatasetTable(PathBuf),
    /// Asks the user for a path (the window opens the dialog; the answer comes back as the
    /// command [`Command::picked`] makes of it).
    Ask(Box<Ask>),
    /// A path chosen for a method's path parameter (S³'s `model`).
    MethodFile(ExpansionId, &'static str, PathBuf),
    /// Something the window tells the user (in the error line).
    Note(String),
}

impl Command {
    /// The command a dialog's chosen path stands for.
    pub fn picked(then: Then, p: PathBuf) -> Command {
        match then {
            Then::OpenPath => Command::OpenPath(p),
            Then::OpenDataset => Command::OpenDataset(p),
            Then::SparseFile => Command::SparseFile(p),
            Then::Lidar => Command::Lidar(p),
            Then::ExportFigure => Command::ExportFigure(p),
            Then::ExportTable => Command::ExportTable(p),
            Then::ExportView(v, id) => Command::ExportView(v, id, p),
            Then::Record3d => Command::Record3d(Some(p)),
            Then::ExportDatasetFigure => Command::ExportDatasetFigure(p),
            Then::ExportDatasetTable => Command::ExportDatasetTable(p),
            Then::ExportConfidenceFigure => Command::ExportConfidenceFigure(p),
            Then::ExportConfidenceTable => Command::ExportConfidenceTable(p),
            Then::MethodFile(id, field) => Command::MethodFile(id, field, p),
            Then::FitS3 => Command::FitS3(p),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A stored file with values the app cannot use starts with those values at their
    /// defaults and keeps the rest; sanitising twice changes nothing.
    #[test]
    fn odd_stored_settings_are_sanitised_and_the_rest_kept() {
        let mut s = Settings::default();
        s.transform.zoom = 0.0;
        s.transform.center = [f32::INFINITY, 3.0];
        s.slice_volume = 9;
        s.params.common.radius = 0;
        s.views = vec![views::ERROR, views::ERROR];
        s.column_methods.clear();
        s.recent = (0..20).map(|i| format!("scene{i}")).collect();
        s.guidance = guide::gsm::ID;
        let t = s.sanitized();
        assert_eq!(t.transform.zoom, 1.0);
        assert!(t.transform.center[0].is_nan() && t.transform.center[1] == 3.0);
        assert_eq!(t.slice_volume, 2);
        assert!(t.params.validate().is_ok());
        assert_eq!(t.views, [views::ERROR]);
        assert_eq!(t.column_methods, Settings::default().column_methods);
        assert_eq!(t.recent.len(), RECENT);
        assert_eq!(t.guidance, guide::gsm::ID, "a usable value is kept");
        assert_eq!(t.clone().sanitized(), t);
        // The fuzz target's seed: the stored file of a real session.
        let seed = std::fs::read(
            std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("fuzz/corpus/settings/stored.ron"),
        )
        .unwrap();
        let stored: Settings = ron::from_str(std::str::from_utf8(&seed).unwrap()).unwrap();
        assert_eq!(stored.expansion, expand::s3::ID);
        fuzz_settings(&seed);
    }
}
