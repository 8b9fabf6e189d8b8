//! `superdense gui`: the desktop app's flags and its launch.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;

use crate::expand::ExpansionId;
use crate::guide::GuidanceId;

use super::args::{parse_pixel, PipelineArgs, SceneArgs};

#[derive(Args, Debug, Clone)]
pub struct GuiArgs {
    #[command(flatten)]
    pub scene: SceneArgs,
    /// The expansion settings: any expansion flag given replaces the last session's settings
    /// with these (S³'s model is checked before the window opens).
    #[command(flatten)]
    pub pipeline: PipelineArgs,
    /// Save a screenshot of the window here once the first result shows, then quit.
    #[arg(long)]
    pub screenshot: Option<PathBuf>,
    /// Frame-time benchmark: once the results show, drive N frames (hover, pan at 4× zoom,
    /// range changes), print median / p95 / max frame times and quit.
    #[arg(long)]
    pub bench_frames: Option<usize>,
    /// Also write the benchmark's Markdown rows to this file.
    #[arg(long, requires = "bench_frames")]
    pub bench_out: Option<PathBuf>,
    /// Where the views are colour-mapped: auto = the GPU on a hardware adapter, the CPU on a
    /// software rasteriser.
    #[cfg(feature = "gui")]
    #[arg(long, value_enum, default_value_t = crate::app::Colours::Auto)]
    pub colours: crate::app::Colours,
    /// Show the methods in columns (ad-hoc | SLIC | S³) from the start.
    #[arg(long)]
    pub columns: bool,
    /// The methods of the columns, comma-separated (default: the last session's; first run
    /// ad-hoc, SLIC, S³).
    #[arg(long, value_enum, value_delimiter = ',')]
    pub column_methods: Vec<ExpansionId>,
    /// Once the results show, export the grid as a titled figure (.png or .svg), then quit.
    #[arg(long)]
    pub figure: Option<PathBuf>,
    /// Start with this expansion (default: the last session's).
    #[arg(long, value_enum)]
    pub expansion: Option<ExpansionId>,
    /// Start with this guidance (default: the last session's).
    #[arg(long, value_enum)]
    pub guidance: Option<GuidanceId>,
    /// Open this dataset in the browser (a dataset folder, a manifest, or an `eval` --out
    /// folder with its results).
    #[arg(long)]
    pub dataset: Option<PathBuf>,
    /// Open the contribution inspector at this pixel, X,Y, once the scene loads.
    #[arg(long, value_parser = parse_pixel)]
    pub inspect: Option<(usize, usize)>,
    /// Open the confidence-analysis panel.
    #[arg(long)]
    pub confidence: bool,
}

/// What `superdense gui` starts with: the whole configuration of its flags (nothing is
/// checked or loaded here).
#[cfg(feature = "gui")]
pub fn gui_launch_options(a: &GuiArgs) -> crate::app::LaunchOptions {
    let config = a.pipeline.config();
    let load = crate::app::worker::LoadSpec {
        scene: a.scene.spec(),
        sample: a.scene.sample,
        seed: a.scene.seed,
        config,
    };
    crate::app::LaunchOptions {
        load,
        screenshot: a.screenshot.clone(),
        bench: a.bench_frames.map(|n| (n, a.bench_out.clone())),
        colours: a.colours,
        columns: a.columns,
        column_methods: (!a.column_methods.is_empty()).then(|| a.column_methods.clone()),
        figure: a.figure.clone(),
        expansion: a.expansion,
        guidance: a.guidance,
        expand: a
            .pipeline
            .expand
            .explicit
            .then(|| a.pipeline.expand.config.clone()),
        dataset: a.dataset.clone(),
        inspect: a.inspect,
        confidence: a.confidence,
    }
}

#[cfg(feature = "gui")]
pub(crate) fn gui(a: GuiArgs) -> Result<()> {
    let opts = gui_launch_options(&a);
    opts.load.config.validate()?;
    if opts.expand.is_some() {
        // A bad file a method's flags name is refused here, naming it, rather than in the window.
        for m in crate::expand::registry() {
            m.preflight(&a.pipeline.expand.config.raw(m.info().id))?;
        }
    }
    crate::app::launch(opts).map_err(|e| anyhow::anyhow!("cannot open the window: {e}"))
}

#[cfg(not(feature = "gui"))]
pub(crate) fn gui(_: GuiArgs) -> Result<()> {
    anyhow::bail!(
        "this superdense was built without the `gui` feature; use run / compare / slice / bench"
    )
}
