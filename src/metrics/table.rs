//! The metric columns of every table, one list per representation: the comparison table
//! (`compare`'s `table.md`, the app's metrics panel), `eval`'s summaries and paired tables, the
//! dataset browser. Disparity scenes report the stereo field's end-point error, bad-n and KITTI
//! D1; depth scenes the depth-completion field's MAE, RMSE (mm), iMAE, iRMSE (1/km), AbsRel and
//! δ < 1.25 (KITTI depth completion's units).

use std::sync::LazyLock;

use super::MetricSet;
use crate::scene::Representation;

/// A metric a table reports.
#[derive(Clone, Copy, Debug)]
pub struct Metric {
    /// Its key in CSV files and JSON summaries.
    pub key: &'static str,
    pub label: &'static str,
    /// The unit its values are shown in ("" for a ratio).
    pub unit: &'static str,
    pub lower_is_better: bool,
    pub digits: usize,
    /// Shown in the summaries and the app's panel (the rest only in the full comparison table).
    pub core: bool,
    /// Its value, in `unit`.
    pub get: fn(&MetricSet) -> Option<f64>,
}

impl Metric {
    /// The column header: the label and its unit.
    pub fn header(&self) -> String {
        if self.unit.is_empty() {
            self.label.to_string()
        } else {
            format!("{} ({})", self.label, self.unit)
        }
    }
}

/// The share of valid-GT pixels a method gives a value (under guidance `none` each expansion
/// is scored on its own pixels, so its errors only compare together with this).
pub const COVERAGE: Metric = Metric {
    key: "coverage",
    label: "coverage",
    unit: "",
    lower_is_better: false,
    digits: 3,
    core: true,
    get: |m| Some(m.coverage),
};

const fn m(
    key: &'static str,
    label: &'static str,
    unit: &'static str,
    digits: usize,
    core: bool,
    get: fn(&MetricSet) -> Option<f64>,
) -> Metric {
    Metric {
        key,
        label,
        unit,
        lower_is_better: true,
        digits,
        core,
        get,
    }
}

/// Disparity scenes. The first is the primary metric.
pub const DISPARITY: [Metric; 8] = [
    m("avg", "Avg", "px", 3, true, |m| m.avg),
    m("bad1", "bad-1", "%", 2, true, |m| m.bad1),
    m("bad2", "bad-2", "%", 2, false, |m| m.bad2),
    m("bad3", "bad-3", "%", 2, true, |m| m.bad3),
    m("bad4", "bad-4", "%", 2, false, |m| m.bad4),
    m("bad5", "bad-5", "%", 2, false, |m| m.bad5),
    m("d1", "D1", "%", 2, true, |m| m.d1),
    m("rmse", "RMSE", "m", 3, false, |m| m.rmse),
];

/// Depth scenes (KITTI depth completion's units). The first is the primary metric.
pub const DEPTH: [Metric; 6] = [
    m("mae", "MAE", "mm", 1, true, |m| m.mae.map(|v| 1000.0 * v)),
    m("rmse", "RMSE", "mm", 1, true, |m| {
        m.rmse.map(|v| 1000.0 * v)
    }),
    m("imae", "iMAE", "1/km", 3, true, |m| m.imae),
    m("irmse", "iRMSE", "1/km", 3, true, |m| m.irmse),
    m("abs_rel", "AbsRel", "", 4, true, |m| m.abs_rel),
    Metric {
        lower_is_better: false,
        ..m("delta1", "δ<1.25", "%", 2, true, |m| {
            m.delta1.map(|v| 100.0 * v)
        })
    },
];

/// Every metric of a representation, in table order.
pub fn all(repr: Representation) -> &'static [Metric] {
    match repr {
        Representation::Disparity => &DISPARITY,
        Representation::Depth => &DEPTH,
    }
}

static CORE_DISPARITY: LazyLock<Vec<Metric>> = LazyLock::new(|| core_of(&DISPARITY));
static CORE_DEPTH: LazyLock<Vec<Metric>> = LazyLock::new(|| core_of(&DEPTH));

fn core_of(list: &[Metric]) -> Vec<Metric> {
    list.iter()
        .copied()
        .filter(|m| m.core)
        .chain([COVERAGE])
        .collect()
}

/// The summaries' metrics of a representation: its core ones and the coverage.
pub fn core(repr: Representation) -> &'static [Metric] {
    match repr {
        Representation::Disparity => &CORE_DISPARITY,
        Representation::Depth => &CORE_DEPTH,
    }
}

/// The primary metric (the summaries' ranking, `Δ vs nearest`).
pub fn primary(repr: Representation) -> &'static Metric {
    &all(repr)[0]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn depth_columns_are_in_the_depth_completion_units() {
        let ms = MetricSet {
            mae: Some(0.3026),
            rmse: Some(1.2885),
            imae: Some(1.29),
            irmse: Some(3.78),
            delta1: Some(0.97),
            ..Default::default()
        };
        let h: Vec<String> = all(Representation::Depth)
            .iter()
            .map(Metric::header)
            .collect();
        assert_eq!(
            h,
            [
                "MAE (mm)",
                "RMSE (mm)",
                "iMAE (1/km)",
                "iRMSE (1/km)",
                "AbsRel",
                "δ<1.25 (%)"
            ]
        );
        let v: Vec<Option<f64>> = all(Representation::Depth)
            .iter()
            .map(|m| (m.get)(&ms))
            .collect();
        assert!((v[0].unwrap() - 302.6).abs() < 1e-9);
        assert!((v[5].unwrap() - 97.0).abs() < 1e-9);
        assert_eq!(v[4], None);
        assert_eq!(core(Representation::Disparity).len(), 5);
        assert_eq!(primary(Representation::Depth).key, "mae");
    }
}
