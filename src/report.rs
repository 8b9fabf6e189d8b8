//! The comparison table (the paper's Table 6 layout), built once for every door: the CLI writes
//! it as `table.md/.csv/.tex`, the app shows it (a column subset) and exports it. Cells keep
//! their numbers, so the best value of a column is found by number, never by parsing text.

use std::collections::HashSet;

use crate::expand::{self, ExpansionId};
use crate::export::table::{cell, Table};
use crate::guide::GuidanceId;
use crate::metrics::table::{self, Metric};
use crate::metrics::MetricSet;
use crate::pipeline::{BaseRecord, RunRecord};
use crate::scene::Representation;

/// Which way a column is better.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Better {
    Lower,
    Higher,
    /// Not ranked (coverage, densities, times, names).
    Unranked,
}

/// One cell: text, or a number with its decimals (`None`: could not be computed, "–").
#[derive(Clone, Debug, PartialEq)]
pub enum Cell {
    Text(String),
    Num {
        value: Option<f64>,
        digits: usize,
    },
    /// A signed difference (`+0.123`).
    Delta {
        value: Option<f64>,
        digits: usize,
    },
}

impl Cell {
    fn num(value: Option<f64>, digits: usize) -> Cell {
        Cell::Num { value, digits }
    }
    /// The cell's number, if it has one.
    pub fn value(&self) -> Option<f64> {
        match self {
            Cell::Text(_) => None,
            Cell::Num { value, .. } | Cell::Delta { value, .. } => *value,
        }
    }
    /// The cell as the tables print it.
    pub fn text(&self) -> String {
        match self {
            Cell::Text(s) => s.clone(),
            Cell::Num { value, digits } => cell(*value, *digits),
            Cell::Delta { value, digits } => value
                .map(|v| format!("{v:+.digits$}"))
                .unwrap_or_else(|| "–".into()),
        }
    }
}

/// A row: its run (none for the base D), and its cells.
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    pub expansion: Option<ExpansionId>,
    pub guidance: Option<GuidanceId>,
    pub cells: Vec<Cell>,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Column {
    pub name: String,
    pub better: Better,
    /// Shown in the app's metrics panel (the export and the CLI's table have every column).
    pub shown: bool,
}

/// A table of numbers and names.
#[derive(Clone, Debug, PartialEq)]
pub struct ReportTable {
    pub columns: Vec<Column>,
    pub rows: Vec<Row>,
}

fn metric_cells(m: Option<&MetricSet>, repr: Representation) -> Vec<Cell> {
    let mut c = vec![Cell::num(m.map(|m| 100.0 * m.coverage), 1)];
    c.extend(
        table::all(repr)
            .iter()
            .map(|t| Cell::num(m.and_then(|m| (t.get)(m)), t.digits)),
    );
    c
}

/// The two edge-band columns of a representation: the primary metric and bad-3 (disparity) or
/// RMSE (depth) over the `edges` region.
fn edge_metrics(repr: Representation) -> [&'static Metric; 2] {
    let all = table::all(repr);
    let second = match repr {
        Representation::Disparity => all.iter().find(|m| m.key == "bad3"),
        Representation::Depth => all.iter().find(|m| m.key == "rmse"),
    };
    [&all[0], second.unwrap_or(&all[0])]
}

impl ReportTable {
    /// The paper's Table 6 layout: a row per guidance × expansion with the representation's
    /// metric columns ([`crate::metrics::table`]) over `all`, two over the `edges` region, the
    /// primary metric against `nearest` under the same guidance, the % of pixels improved
    /// against the base, and the expanded signal's own statistics; the base D first.
    pub fn comparison(
        base: Option<&BaseRecord>,
        runs: &[RunRecord],
        repr: Representation,
    ) -> ReportTable {
        use Better::*;
        let unit = repr.unit();
        let col = |name: String, better, shown| Column {
            name,
            better,
            shown,
        };
        let rank = |m: &Metric| if m.lower_is_better { Lower } else { Higher };
        let primary = table::primary(repr);
        let edges = edge_metrics(repr);
        let mut columns = vec![
            col("Expansion".into(), Unranked, true),
            col("Guidance".into(), Unranked, true),
            col("Coverage (%)".into(), Unranked, true),
        ];
        columns.extend(
            table::all(repr)
                .iter()
                .map(|m| col(m.header(), rank(m), m.core)),
        );
        // "Avg edges" / "MAE edges" (the primary's unit is the first metric column's), then
        // "bad-3 edges (%)" / "RMSE edges (mm)".
        for (k, m) in edges.iter().enumerate() {
            let name = match (k, m.unit) {
                (0, _) | (_, "") => format!("{} edges", m.label),
                (_, u) => format!("{} edges ({u})", m.label),
            };
            columns.push(col(name, rank(m), true));
        }
        columns.extend([
            col(
                format!("Δ{} vs nearest ({})", primary.label, primary.unit),
                rank(primary),
                false,
            ),
            col(format!("Improved >1 {unit} (%)"), Higher, false),
            col("Expanded density (%)".into(), Unranked, false),
            col("Conf. density (%)".into(), Unranked, false),
            col(format!("Conf. err ({unit})"), Lower, false),
            col(format!("Edge top-¼ err ({unit})"), Lower, false),
            col("Expand ms".into(), Unranked, false),
            col("Guide ms".into(), Unranked, false),
        ]);
        let edge_cells = |m: Option<&crate::metrics::RegionMetrics>| {
            edges.map(|e| Cell::num(m.and_then(|m| (e.get)(&m.edges)), e.digits))
        };
        let mut rows = Vec::new();
        if let Some(base) = base {
            let m = base.metrics.as_ref();
            let mut c = vec![
                Cell::Text(format!("base D ({})", base.source)),
                Cell::Text("(no correction)".into()),
            ];
            c.extend(metric_cells(m.map(|m| &m.all), repr));
            c.extend(edge_cells(m));
            c.extend((0..7).map(|_| Cell::num(None, 0)));
            c.push(Cell::num(Some(base.time_ms), 1));
            rows.push(Row {
                expansion: None,
                guidance: None,
                cells: c,
            });
        }
        let head = |r: &RunRecord| r.metrics.as_ref().and_then(|m| (primary.get)(&m.all));
        for run in runs {
            let nearest = runs
                .iter()
                .find(|r| r.expansion == expand::nearest::ID && r.guidance == run.guidance)
                .and_then(head);
            let delta = match (head(run), nearest) {
                (Some(a), Some(n)) if run.expansion != expand::nearest::ID => Some(a - n),
                _ => None,
            };
            let m = run.metrics.as_ref();
            let mut c = vec![
                Cell::Text(run.expansion.to_string()),
                Cell::Text(run.guidance.to_string()),
            ];
            c.extend(metric_cells(m.map(|m| &m.all), repr));
            c.extend(edge_cells(m));
            c.push(Cell::Delta {
                value: delta,
                digits: primary.digits,
            });
            let improved = run
                .improved_vs_base
                .as_ref()
                .and_then(|i| i.get(">1").copied());
            c.push(Cell::num(improved, 2));
            c.push(Cell::num(Some(100.0 * run.expanded.density), 2));
            c.push(Cell::num(Some(100.0 * run.expanded.confident_density), 2));
            c.push(Cell::num(run.expanded.avg_error_confident, 3));
            c.push(Cell::num(run.expanded.edge_top_quarter_error, 3));
            c.push(Cell::num(Some(run.timings_ms.expansion), 1));
            c.push(Cell::num(Some(run.timings_ms.guidance), 1));
            rows.push(Row {
                expansion: Some(run.expansion),
                guidance: Some(run.guidance),
                cells: c,
            });
        }
        ReportTable { columns, rows }
    }

    /// The columns the app's metrics panel shows.
    pub fn shown(&self) -> ReportTable {
        let keep: Vec<usize> = (0..self.columns.len())
            .filter(|&j| self.columns[j].shown)
            .collect();
        self.keep(&keep)
    }

    fn keep(&self, keep: &[usize]) -> ReportTable {
        ReportTable {
            columns: keep.iter().map(|&j| self.columns[j].clone()).collect(),
            rows: self
                .rows
                .iter()
                .map(|r| Row {
                    cells: keep.iter().map(|&j| r.cells[j].clone()).collect(),
                    ..r.clone()
                })
                .collect(),
        }
    }

    /// The table as text (Markdown, CSV, LaTeX).
    pub fn table(&self) -> Table {
        Table {
            header: self.columns.iter().map(|c| c.name.clone()).collect(),
            rows: self
                .rows
                .iter()
                .map(|r| r.cells.iter().map(Cell::text).collect())
                .collect(),
        }
    }

    /// The columns whose names start with one of `prefixes`, in this table's order.
    pub fn select(&self, prefixes: &[&str]) -> ReportTable {
        let keep: Vec<usize> = (0..self.columns.len())
            .filter(|&j| prefixes.iter().any(|p| self.columns[j].name.starts_with(p)))
            .collect();
        self.keep(&keep)
    }

    /// The column named `name`'s index.
    pub fn column(&self, name: &str) -> Option<usize> {
        self.columns.iter().position(|c| c.name == name)
    }

    /// The value of `(expansion, guidance)`'s row in column `name`.
    pub fn value(&self, expansion: ExpansionId, guidance: GuidanceId, name: &str) -> Option<f64> {
        let j = self.column(name)?;
        self.rows
            .iter()
            .find(|r| r.expansion == Some(expansion) && r.guidance == Some(guidance))?
            .cells[j]
            .value()
    }

    /// The (row, column) of the best number of every ranked column among the runs of each
    /// guidance (ties all count; a column needs two numbers to rank).
    pub fn best(&self) -> HashSet<(usize, usize)> {
        let mut best = HashSet::new();
        let groups: HashSet<GuidanceId> = self.rows.iter().filter_map(|r| r.guidance).collect();
        for g in groups {
            for (j, col) in self.columns.iter().enumerate() {
                let sign = match col.better {
                    Better::Lower => 1.0,
                    Better::Higher => -1.0,
                    Better::Unranked => continue,
                };
                let vals: Vec<(usize, f64)> = self
                    .rows
                    .iter()
                    .enumerate()
                    .filter(|(_, r)| r.guidance == Some(g))
                    .filter_map(|(i, r)| Some((i, sign * r.cells[j].value()?)))
                    .filter(|(_, v)| v.is_finite())
                    .collect();
                if vals.len() < 2 {
                    continue;
                }
                let lo = vals.iter().map(|v| v.1).fold(f64::INFINITY, f64::min);
                best.extend(vals.iter().filter(|v| v.1 == lo).map(|v| (v.0, j)));
            }
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(e: ExpansionId, g: GuidanceId, avg: Option<f64>, improved: Option<f64>) -> Row {
        Row {
            expansion: Some(e),
            guidance: Some(g),
            cells: vec![
                Cell::Text(e.to_string()),
                Cell::num(avg, 3),
                Cell::num(improved, 2),
            ],
        }
    }

    #[test]
    fn the_best_cell_is_found_by_number_per_guidance_and_direction() {
        use crate::expand::{adhoc, nearest, slic};
        use crate::guide::{gsm, output};
        let t = ReportTable {
            columns: vec![
                Column {
                    name: "Expansion".into(),
                    better: Better::Unranked,
                    shown: true,
                },
                Column {
                    name: "Avg".into(),
                    better: Better::Lower,
                    shown: true,
                },
                Column {
                    name: "Improved".into(),
                    better: Better::Higher,
                    shown: true,
                },
            ],
            rows: vec![
                // 10.000 would beat 9.500 as text.
                row(adhoc::ID, output::ID, Some(10.0), Some(3.0)),
                row(slic::ID, output::ID, Some(9.5), Some(1.0)),
                row(nearest::ID, output::ID, None, Some(3.0)),
                // Another guidance ranks on its own: its 20.0 is its best.
                row(adhoc::ID, gsm::ID, Some(20.0), None),
                row(slic::ID, gsm::ID, Some(25.0), None),
            ],
        };
        let best = t.best();
        assert!(best.contains(&(1, 1)), "{best:?}");
        assert!(!best.contains(&(0, 1)));
        assert!(best.contains(&(3, 1)));
        // Higher is better; ties both count; a column with one number is not ranked.
        assert!(best.contains(&(0, 2)) && best.contains(&(2, 2)));
        assert!(!best.contains(&(3, 2)));
        assert!(!best.iter().any(|&(_, j)| j == 0));
        assert_eq!(t.value(slic::ID, output::ID, "Avg"), Some(9.5));
        assert_eq!(t.table().rows[1][1], "9.500");
        assert_eq!(t.select(&["Exp", "Imp"]).columns.len(), 2);
    }
}
