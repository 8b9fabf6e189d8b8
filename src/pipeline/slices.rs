//! The maps of a run as the views read them, and the cost-volume slices the app shows.

/// One volume's slice data.
pub struct SliceVolumes {
    pub name: &'static str,
    /// `width × ndisp` costs of the row, before and after aggregation.
    pub cost_row: Vec<u16>,
    pub agg_row: Vec<u16>,
    /// c(d) at the chosen pixel.
    pub curve: Vec<u16>,
    pub agg_curve: Vec<u16>,
}

impl SliceVolumes {
    /// A row's costs and aggregated costs (`w × n` each), and their curves at pixel `x`.
    pub(super) fn new(
        name: &'static str,
        cost_row: Vec<u16>,
        agg_row: Vec<u16>,
        n: usize,
        x: usize,
    ) -> Self {
        SliceVolumes {
            name,
            curve: cost_row[x * n..(x + 1) * n].to_vec(),
            agg_curve: agg_row[x * n..(x + 1) * n].to_vec(),
            cost_row,
            agg_row,
        }
    }
}

/// Everything `superdense slice` writes.
pub struct Slices {
    pub row: usize,
    pub x: usize,
    pub ndisp: usize,
    pub expansion: &'static str,
    pub volumes: Vec<SliceVolumes>,
    /// GT disparity along the row (NaN = none).
    pub gt_row: Vec<f32>,
    /// The expansion's G_exp (disparity) and C along the row.
    pub hint_row: Vec<f32>,
    pub conf_row: Vec<f32>,
    /// The raw sparse signal (disparity) along the row: GSM's hints.
    pub sparse_row: Vec<f32>,
}
