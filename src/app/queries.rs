//! What the panels, the exports and the tests read off the state: the readout, the metrics
//! table, the grid's cells, pictures and figures (no egui type here either).

use crate::scene::Representation;
use std::path::Path;

use image::RgbImage;

use super::state::AppState;
use super::worker::Loaded;
use crate::export::composite::{Figure, FigurePanel};
use crate::export::{write_atomic, write_png};
use crate::pipeline::{RunOutput, RunRecord};
use crate::report::ReportTable;
use crate::signal::SparseSignal;
use crate::views::{self, MapRef, ViewId};
use crate::Map;

impl AppState {
    /// Every map's value at a pixel, for the readout: the scene's maps, then each shown run's.
    pub fn readout(&self, x: usize, y: usize) -> Readout {
        let Some(l) = &self.loaded else {
            return Readout::default();
        };
        let at = |m: Option<&Map>| m.map(|m| m.get(x, y)).filter(|v| !v.is_nan());
        let gt = at(l.scene.gt.as_ref());
        let runs = self
            .shown_keys()
            .into_iter()
            .map(|k| {
                let run = self.cache.get(&k.id());
                let output = at(run.map(|r| &r.output));
                RunReadout {
                    expansion: k.expansion,
                    g_exp: at(run.map(|r| &r.expansion.value)),
                    confidence: run.map(|r| r.expansion.confidence.get(x, y)),
                    output,
                    error: gt.zip(output).map(|(g, o)| (o - g).abs()),
                }
            })
            .collect();
        Readout {
            gt,
            sparse: at(Some(&l.sparse_map)),
            base: at(l.base.as_ref().map(|(b, _)| b)),
            runs,
        }
    }

    /// The comparison table (the CLI's Table 6 layout) of every cached run of the scene, the
    /// base D first, runs ordered by guidance and method as in the registries.
    pub fn metrics_table(&self) -> ReportTable {
        let mut records: Vec<_> = self.cache.values().map(|r| r.record.clone()).collect();
        records.sort_by_key(RunRecord::table_order);
        let l = self.loaded.as_ref();
        ReportTable::comparison(
            l.and_then(|l| l.base.as_ref().map(|(_, b)| b)),
            &records,
            l.map_or(Representation::Disparity, |l| l.scene.representation),
        )
    }

    /// The cells of the grid: (view, run id, title), and the number of columns.
    pub fn cells(&self) -> (Vec<(ViewId, String, String)>, usize) {
        if self.settings.columns && !self.settings.column_methods.is_empty() {
            let keys = self.shown_keys();
            let cells = self
                .settings
                .column_views
                .iter()
                .flat_map(|v| {
                    keys.iter().map(move |k| {
                        (
                            *v,
                            k.id(),
                            format!("{} · {}", v.title(), k.expansion.as_str()),
                        )
                    })
                })
                .collect();
            (cells, keys.len())
        } else {
            let id = self.key().id();
            let n = self.settings.views.len().max(1);
            let cols = if n <= 3 { n } else { n.div_ceil(2) };
            let cells = self
                .settings
                .views
                .iter()
                .map(|v| (*v, id.clone(), v.title().to_string()))
                .collect();
            (cells, cols)
        }
    }

    /// One view at native resolution, coloured as on screen (scene views ignore `id`); `None`
    /// until its run is computed.
    pub fn render_cell(&self, v: ViewId, id: &str) -> Option<RgbImage> {
        let l = self.loaded.as_ref()?;
        let (lo, hi) = self.range.unwrap_or(l.display_range);
        let maps = ShownMaps {
            loaded: l,
            run: self.cache.get(id).map(|r| r.as_ref()),
        };
        views::render(v.info()?, &maps, lo, hi)
    }

    /// The current grid as a figure at native resolution: the same cells and titles as the
    /// window (method columns included), a colour bar per colouring shown, the scene as caption.
    pub fn figure(&self) -> crate::Result<Figure> {
        let Some(l) = &self.loaded else {
            return Err(crate::Error::input("export", "no scene loaded"));
        };
        let (lo, hi) = self.range.unwrap_or(l.display_range);
        let (cells, cols) = self.cells();
        let mut panels = Vec::new();
        let mut legends = Vec::new();
        let values = format!("{} ({})", l.info.representation, l.info.unit);
        for (v, id, title) in cells {
            if let Some(image) = self.render_cell(v, &id) {
                panels.push(FigurePanel { title, image });
                if let Some(info) = v.info() {
                    let legend = info.colouring.legend(&values, lo, hi);
                    if !legends.contains(&legend) {
                        legends.push(legend);
                    }
                }
            }
        }
        if panels.is_empty() {
            return Err(crate::Error::input("export", "no computed view to export"));
        }
        let k = self.key();
        let caption = format!(
            "{} · sparse {} ({:.2} %) · guidance {}{}",
            l.info.name,
            l.signal_info.source,
            100.0 * l.signal_info.density,
            k.guidance.as_str(),
            if self.settings.columns {
                String::new()
            } else {
                format!(" · expansion {}", k.expansion.as_str())
            }
        );
        Ok(Figure {
            caption,
            panels,
            cols,
            legends,
        })
    }

    /// Writes one view at native resolution as PNG.
    pub fn export_view(&self, v: ViewId, id: &str, path: &Path) -> crate::Result<()> {
        self.view_writer(v, id, path)?()
    }

    /// [`Self::export_view`]'s picture, and the write of it (to run off the UI thread).
    pub fn view_writer(&self, v: ViewId, id: &str, path: &Path) -> crate::Result<Writer> {
        let img = self.render_cell(v, id).ok_or_else(|| {
            crate::Error::input("export", format!("{} is not computed", v.title()))
        })?;
        let path = path.to_path_buf();
        Ok(Box::new(move || write_png(&path, &img)))
    }

    /// Writes [`Self::figure`] as PNG or SVG (by extension), atomically.
    pub fn export_figure(&self, path: &Path) -> crate::Result<()> {
        self.figure_writer(path)?()
    }

    /// [`Self::export_figure`]'s figure, and the write of it.
    pub fn figure_writer(&self, path: &Path) -> crate::Result<Writer> {
        let figure = self.figure()?;
        let path = path.to_path_buf();
        Ok(Box::new(move || figure.write(&path)))
    }

    /// The metrics of the cached runs as a table; the format follows the extension.
    /// The shown runs that carry a confidence analysis (computed in the worker with the run),
    /// each with its name and method colour: what the confidence panel draws and exports.
    pub fn confidence_curves(&self) -> Vec<crate::export::confidence::Curves<'_>> {
        curves(
            self.confidence_runs()
                .into_iter()
                .map(|(name, colour, run)| (name, colour, &**run)),
        )
    }

    /// The shown runs that carry a confidence analysis: name, method colour, run.
    fn confidence_runs(&self) -> Vec<(String, [u8; 3], &std::sync::Arc<RunOutput>)> {
        self.shown_keys()
            .iter()
            .filter_map(|k| {
                let run = self.cache.get(&k.id())?;
                run.record.confidence_analysis.as_ref()?;
                let info = k.expansion.info();
                Some((info.label.to_string(), info.colour, run))
            })
            .collect()
    }

    /// The confidence panel as a figure (`.svg` or PNG).
    pub fn export_confidence_figure(&self, path: &Path) -> crate::Result<()> {
        self.confidence_figure_writer(path)?()
    }

    /// [`Self::export_confidence_figure`] to run off the UI thread: the shown runs' analyses
    /// (shared, not copied) go with the writer, which draws and writes the figure.
    pub fn confidence_figure_writer(&self, path: &Path) -> crate::Result<Writer> {
        let runs: Vec<(String, [u8; 3], std::sync::Arc<RunOutput>)> = self
            .confidence_runs()
            .into_iter()
            .map(|(name, colour, run)| (name, colour, run.clone()))
            .collect();
        if runs.is_empty() {
            return Err(no_analysis());
        }
        let path = path.to_path_buf();
        Ok(Box::new(move || {
            let curves = curves(runs.iter().map(|(n, c, r)| (n.clone(), *c, &**r)));
            crate::export::confidence::write_figure(&path, &curves)
        }))
    }

    /// The confidence panel's curves and scores as CSV.
    pub fn export_confidence_table(&self, path: &Path) -> crate::Result<()> {
        self.confidence_table_writer(path)?()
    }

    /// [`Self::export_confidence_table`]'s text, and the write of it.
    pub fn confidence_table_writer(&self, path: &Path) -> crate::Result<Writer> {
        let curves = self.confidence_curves();
        if curves.is_empty() {
            return Err(no_analysis());
        }
        text_writer(path, crate::export::confidence::table(&curves).csv())
    }

    /// The inspector's state (its pixel and explanations), if a pixel was clicked.
    pub fn inspection(&self) -> Option<&super::state::Inspection> {
        self.inspection.as_deref()
    }
    pub fn inspector_shown(&self) -> bool {
        self.show_inspector && self.inspection.is_some()
    }
    pub fn confidence_shown(&self) -> bool {
        self.show_confidence
    }

    /// The metrics table as Markdown, CSV or LaTeX (by extension).
    pub fn export_table(&self, path: &Path) -> crate::Result<()> {
        self.table_writer(path)?()
    }

    /// [`Self::export_table`]'s text, and the write of it.
    pub fn table_writer(&self, path: &Path) -> crate::Result<Writer> {
        let t = self.metrics_table().table();
        let text = match path.extension().and_then(|e| e.to_str()) {
            Some("csv") => t.csv(),
            Some("tex") => t.latex(),
            _ => t.markdown(),
        };
        text_writer(path, text)
    }
}

/// An export prepared on the UI thread (its picture, figure or text made, cheap next to the
/// encoding and the disk): the write that is left, for [`super::files::Files`] to run.
pub type Writer = Box<dyn FnOnce() -> crate::Result<()> + Send>;

/// The atomic write of `text` to `path`.
pub fn text_writer(path: &Path, text: String) -> crate::Result<Writer> {
    let path = path.to_path_buf();
    Ok(Box::new(move || write_atomic(&path, text.as_bytes())))
}

/// The confidence curves of `runs` (name, colour, run); a run without an analysis has none.
fn curves<'a>(
    runs: impl IntoIterator<Item = (String, [u8; 3], &'a RunOutput)>,
) -> Vec<crate::export::confidence::Curves<'a>> {
    runs.into_iter()
        .filter_map(|(name, colour, run)| {
            Some(crate::export::confidence::Curves {
                name,
                colour,
                analysis: run.record.confidence_analysis.as_ref()?,
            })
        })
        .collect()
}

fn no_analysis() -> crate::Error {
    crate::Error::input(
        "export",
        "no shown run has a confidence analysis (it needs GT)",
    )
}

/// The maps of the shown scene and one of its runs, as the views read them.
pub struct ShownMaps<'a> {
    pub loaded: &'a Loaded,
    pub run: Option<&'a RunOutput>,
}

impl views::Maps for ShownMaps<'_> {
    fn left(&self) -> &RgbImage {
        &self.loaded.scene.left
    }
    fn signal(&self) -> &SparseSignal {
        &self.loaded.signal
    }
    fn map(&self, r: MapRef) -> Option<&Map> {
        let l = self.loaded;
        match r {
            MapRef::Gt => l.scene.gt.as_ref(),
            MapRef::Base => l.base.as_ref().map(|(b, _)| b),
            MapRef::Sparse => Some(&l.sparse_map),
            MapRef::Expanded => self.run.map(|r| &r.expansion.value),
            MapRef::Confidence => self.run.map(|r| &r.expansion.confidence),
            MapRef::Output => self.run.map(|r| &r.output),
        }
    }
}

/// The maps' values at one pixel (`None`: no value there).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Readout {
    pub gt: Option<f32>,
    pub sparse: Option<f32>,
    /// The base D.
    pub base: Option<f32>,
    /// Each shown run's, in the order of the columns.
    pub runs: Vec<RunReadout>,
}

/// One shown run's values at the pixel.
#[derive(Clone, Debug, PartialEq)]
pub struct RunReadout {
    pub expansion: crate::expand::ExpansionId,
    pub g_exp: Option<f32>,
    /// C (Eq. 2).
    pub confidence: Option<f32>,
    /// D_out.
    pub output: Option<f32>,
    /// |D_out − GT|.
    pub error: Option<f32>,
}

impl RunReadout {
    /// The run's rows: (name, value), in the readout's order.
    pub fn rows(&self) -> [(&'static str, Option<f32>); 4] {
        [
            ("G_exp", self.g_exp),
            ("C", self.confidence),
            ("D_out", self.output),
            ("|error|", self.error),
        ]
    }
}

impl Readout {
    /// The scene's rows: (name, value).
    pub fn scene_rows(&self) -> [(&'static str, Option<f32>); 3] {
        [("GT", self.gt), ("sparse", self.sparse), ("D", self.base)]
    }

    /// Every row as one list, a run's rows named by its method where several runs show
    /// (`C s3`).
    pub fn rows(&self) -> Vec<(String, Option<f32>)> {
        let named = self.runs.len() > 1;
        let mut out: Vec<(String, Option<f32>)> = self
            .scene_rows()
            .iter()
            .map(|(n, v)| (n.to_string(), *v))
            .collect();
        for r in &self.runs {
            for (n, v) in r.rows() {
                let name = if named {
                    format!("{n} {}", r.expansion.as_str())
                } else {
                    n.to_string()
                };
                out.push((name, v));
            }
        }
        out
    }
}
