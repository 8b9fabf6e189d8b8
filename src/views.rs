//! The views: every picture of a scene and its runs, declared once. A view names the map it
//! shows and how that map is coloured; the app's textures (CPU and GPU), its PNG exports and
//! figure legends, and the pictures `superdense run` writes are all derived from this list.
//!
//! Adding a view of an existing map is one entry in [`declared`]; a view of a new map adds a
//! [`MapRef`] (and where each door finds it).

use std::sync::LazyLock;

use image::RgbImage;

use crate::export::composite::Legend;
use crate::export::figure;
use crate::registry::registry_id;
use crate::signal::SparseSignal;
use crate::Map;

registry_id!(
    /// A registered view's id.
    ViewId,
    "view",
    all,
    help_of
);

fn help_of(id: ViewId) -> &'static str {
    id.info().map_or("", |v| v.title)
}

/// A map a view can show.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum MapRef {
    /// The scene's ground truth.
    Gt,
    /// The base estimate D.
    Base,
    /// The sparse signal as a map.
    Sparse,
    /// A run's G_exp.
    Expanded,
    /// A run's confidence C.
    Confidence,
    /// A run's guided output.
    Output,
}

impl MapRef {
    /// The map belongs to a run (not to the scene).
    pub fn per_run(self) -> bool {
        matches!(self, MapRef::Expanded | MapRef::Confidence | MapRef::Output)
    }
}

/// How a view colours its map.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Colouring {
    /// Turbo over the shared value range.
    Values(MapRef),
    /// Viridis over [0, 1].
    Confidence(MapRef),
    /// KITTI error colours of |map − GT|.
    Error(MapRef),
    /// The left image with the sparse points in value colours.
    SparseOver,
}

impl Colouring {
    /// The map coloured (the sparse map for [`Colouring::SparseOver`]).
    pub fn map(self) -> MapRef {
        match self {
            Colouring::Values(m) | Colouring::Confidence(m) | Colouring::Error(m) => m,
            Colouring::SparseOver => MapRef::Sparse,
        }
    }
    /// The picture changes with the value range.
    pub fn uses_range(self) -> bool {
        matches!(self, Colouring::Values(_) | Colouring::SparseOver)
    }
    /// The colour bar of a figure showing this view (`values`: the range's label).
    pub fn legend(self, values: &str, lo: f32, hi: f32) -> Legend {
        match self {
            Colouring::Values(_) | Colouring::SparseOver => Legend::Values {
                label: values.to_string(),
                lo,
                hi,
            },
            Colouring::Confidence(_) => Legend::Confidence,
            Colouring::Error(_) => Legend::Error,
        }
    }
}

/// A view.
#[derive(Clone, Copy, Debug)]
pub struct ViewInfo {
    pub id: ViewId,
    /// Its title over the view and in figures.
    pub title: &'static str,
    /// The stem of its PNG in `superdense run`'s output.
    pub file: &'static str,
    pub colouring: Colouring,
}

impl ViewInfo {
    /// The view shows a run's map (one per method in compare mode).
    pub fn per_run(&self) -> bool {
        self.colouring.map().per_run()
    }
}

/// Where a door keeps the maps a view reads.
pub trait Maps {
    fn left(&self) -> &RgbImage;
    fn signal(&self) -> &SparseSignal;
    fn map(&self, r: MapRef) -> Option<&Map>;
}

/// A view's picture at native resolution, coloured as on screen; `None` when a map it needs is
/// absent (no GT, no base, the run not computed).
pub fn render(view: &ViewInfo, maps: &impl Maps, lo: f32, hi: f32) -> Option<RgbImage> {
    Some(match view.colouring {
        Colouring::Values(m) => figure::render_values(maps.map(m)?, lo, hi),
        Colouring::Confidence(m) => figure::render_confidence(maps.map(m)?),
        Colouring::Error(m) => figure::render_error(maps.map(m)?, maps.map(MapRef::Gt)?),
        Colouring::SparseOver => figure::render_sparse_over(maps.left(), maps.signal(), lo, hi),
    })
}

pub const SPARSE: ViewId = ViewId::declare("sparse");
pub const GT: ViewId = ViewId::declare("gt");
pub const EXPANDED: ViewId = ViewId::declare("expanded");
pub const CONFIDENCE: ViewId = ViewId::declare("confidence");
pub const BASE: ViewId = ViewId::declare("base");
pub const OUTPUT: ViewId = ViewId::declare("output");
pub const ERROR: ViewId = ViewId::declare("error");

/// The registry, in menu order.
fn declared() -> Vec<ViewInfo> {
    let v = |id, title, file, colouring| ViewInfo {
        id,
        title,
        file,
        colouring,
    };
    vec![
        v(
            SPARSE,
            "left + sparse",
            "sparse_over_left",
            Colouring::SparseOver,
        ),
        v(GT, "ground truth", "gt", Colouring::Values(MapRef::Gt)),
        v(
            EXPANDED,
            "G_exp",
            "expanded",
            Colouring::Values(MapRef::Expanded),
        ),
        v(
            CONFIDENCE,
            "confidence C",
            "confidence",
            Colouring::Confidence(MapRef::Confidence),
        ),
        v(BASE, "base D", "base", Colouring::Values(MapRef::Base)),
        v(
            OUTPUT,
            "guided D_out",
            "output",
            Colouring::Values(MapRef::Output),
        ),
        v(
            ERROR,
            "error (KITTI colours)",
            "error",
            Colouring::Error(MapRef::Output),
        ),
    ]
}

static REGISTRY: LazyLock<Vec<ViewInfo>> = LazyLock::new(declared);
static IDS: LazyLock<Vec<ViewId>> = LazyLock::new(|| REGISTRY.iter().map(|v| v.id).collect());

/// Every registered view.
pub fn registry() -> &'static [ViewInfo] {
    &REGISTRY
}

/// Every registered view's id.
pub fn all() -> &'static [ViewId] {
    &IDS
}

impl ViewId {
    /// The view's declaration.
    pub fn info(self) -> Option<&'static ViewInfo> {
        registry().iter().find(|v| v.id == self)
    }
    /// Its title (its id for an id that is not registered).
    pub fn title(self) -> &'static str {
        self.info().map_or(self.0, |v| v.title)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_view_has_its_own_file_and_a_per_run_flag_that_matches_its_map() {
        let files: std::collections::HashSet<_> = registry().iter().map(|v| v.file).collect();
        assert_eq!(files.len(), registry().len());
        assert!(!SPARSE.info().unwrap().per_run());
        assert!(ERROR.info().unwrap().per_run());
        assert!(!CONFIDENCE.info().unwrap().colouring.uses_range());
        assert_eq!(ViewId::parse("error"), Some(ERROR));
        assert_eq!(ViewId::parse("nope"), None);
    }
}
