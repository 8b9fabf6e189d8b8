//! A training sample: an image, its exact values D* and the matcher's D, whatever made it
//! (synthetic scenes, real frames, a scene's own sparse points), and the tolerance every
//! training error is measured in.

use crate::scene::Representation;
use crate::signal::SparseSignal;
use crate::Map;
use image::RgbImage;

/// A training scene: an image, its exact values D* and, where a right image exists, the
/// matcher's D. Synthetic pairs, real frames (`--real`) and self-supervised scenes
/// (`--self-supervised`) are all this.
pub struct Sample {
    /// Where it came from: `synthetic 12`, or the dataset and frame id.
    pub name: String,
    pub left: RgbImage,
    /// D*, `NaN` where unknown (dense for synthetic scenes; real GT has holes; empty for
    /// self-supervised scenes, whose targets are drawn each step from [`Sample::own`]).
    pub gt: Map,
    /// Disparity (px) or depth (m): sets the tolerance τ every error is measured in.
    pub repr: Representation,
    /// The matcher's D (stereo scenes in disparity); `None` for RGB-D frames and scenes without
    /// a right image, which train C through Eq. 1 and the correctness term only.
    pub base: Option<Map>,
    /// The matcher's cost volumes, kept only for the GSM term.
    pub volumes: Option<CostCurves>,
    /// Self-supervised: the scene's own sparse points (a LiDAR scan, a sparse map), less the
    /// evaluation points. Each step holds out a random share of them as the targets of the rest.
    pub own: Option<SparseSignal>,
}

/// The tolerance τ at a true value `t`: 1 px for disparity, 5 % of the depth for depth (the
/// reliability diagram's "within"). Every training error is measured in units of τ, so that
/// disparity and depth frames weigh alike and synthetic disparity losses stay in px.
pub fn tolerance(repr: Representation, t: f32) -> f32 {
    match repr {
        Representation::Disparity => 1.0,
        Representation::Depth => (0.05 * t.abs()).max(1e-3),
    }
}

/// The matcher's cost curves of a scene, pixel-major (`(y·w + x)·ndisp + d`): the raw
/// matching cost (which GSM modulates) and the SGM total over all paths.
pub struct CostCurves {
    pub ndisp: usize,
    pub raw: Vec<u8>,
    pub aggregated: Vec<u16>,
    pub paths: u8,
}
