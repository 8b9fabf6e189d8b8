//! The inspection app (feature `gui`): a thin door onto the library. The UI only holds view
//! state (zoom, pan, hovered pixel, ranges, selections); every computation runs on the
//! [`worker`] thread and arrives as a finished result, cached so switching back is instant.

pub mod bench;
pub mod gpu;
pub mod view;
pub mod worker;

use std::collections::{HashMap, HashSet};
use std::path::PathBuf;
use std::sync::Arc;

use eframe::egui::{self, Color32, RichText, TextureHandle, Vec2};
use image::RgbImage;
use serde::{Deserialize, Serialize};

use crate::expand::{ExpandParams, ExpansionKind};
use crate::export::composite::{Figure, FigurePanel, Legend};
use crate::export::{colormap, figure, table::Table, write_atomic, write_png};
use crate::guide::GuidanceKind;
use crate::metrics::MetricSet;
use crate::pipeline::{RunOutput, Slices};
use crate::Map;
use view::{colorbar_ui, map_view_ui, texture, Transform, ViewImage, ViewKind};
use worker::{LoadSpec, Loaded, Request, Response, RunKey, Worker};

/// Settings that persist between runs (eframe storage).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default)]
pub struct Settings {
    pub expansion: ExpansionKind,
    pub guidance: GuidanceKind,
    pub params: ExpandParams,
    pub views: Vec<ViewKind>,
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
    pub column_methods: Vec<ExpansionKind>,
    pub column_views: Vec<ViewKind>,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            expansion: ExpansionKind::Adhoc,
            guidance: GuidanceKind::Output,
            params: ExpandParams::default(),
            views: vec![
                ViewKind::Sparse,
                ViewKind::Expanded,
                ViewKind::Confidence,
                ViewKind::Base,
                ViewKind::Output,
                ViewKind::Error,
            ],
            show_edges: false,
            transform: Transform::default(),
            recent: Vec::new(),
            slice_aggregated: true,
            slice_volume: 2,
            show_image_edges: false,
            columns: false,
            column_methods: vec![ExpansionKind::Adhoc, ExpansionKind::Slic, ExpansionKind::S3],
            column_views: vec![ViewKind::Expanded, ViewKind::Confidence, ViewKind::Error],
        }
    }
}

/// Where the views' maps are coloured.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum Colours {
    /// The GPU on a hardware adapter; the CPU on a software rasteriser (lavapipe/llvmpipe),
    /// where panning a zoomed GPU-coloured view measured 4× slower (docs/BENCHMARKS.md).
    #[default]
    Auto,
    /// A wgpu shader colours float textures: range changes cost no CPU work and no upload.
    Gpu,
    /// egui textures coloured on the CPU, redone on every range change.
    Cpu,
}

/// How the app starts.
pub struct LaunchOptions {
    pub load: LoadSpec,
    /// Save a screenshot of the window here once the first result shows, then quit.
    pub screenshot: Option<PathBuf>,
    /// Frame-time benchmark: frames to drive, and a file for its Markdown rows.
    pub bench: Option<(usize, Option<PathBuf>)>,
    /// Where the maps are coloured.
    pub colours: Colours,
    /// Start in compare mode (methods in columns).
    pub columns: bool,
    /// Export the grid as a figure here once the results show, then quit.
    pub figure: Option<PathBuf>,
    /// Start with this expansion, guidance, S³ model and sample rate (each `None`: the last
    /// session's).
    pub expansion: Option<ExpansionKind>,
    pub guidance: Option<GuidanceKind>,
    pub s3_model: Option<PathBuf>,
    pub s3_sample_rate: Option<f32>,
}

impl LaunchOptions {
    /// Opens `load`, nothing else.
    pub fn new(load: LoadSpec) -> LaunchOptions {
        LaunchOptions {
            load,
            screenshot: None,
            bench: None,
            colours: Colours::Auto,
            columns: false,
            figure: None,
            expansion: None,
            guidance: None,
            s3_model: None,
            s3_sample_rate: None,
        }
    }
}

/// Opens the window.
pub fn launch(opts: LaunchOptions) -> eframe::Result<()> {
    let native = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_inner_size([1600.0, 1000.0])
            .with_title("superdense"),
        renderer: eframe::Renderer::Wgpu,
        ..Default::default()
    };
    let mut native = native;
    if opts.bench.is_some() {
        // The benchmark times frames, not the display's refresh.
        native.wgpu_options.surface.present_mode = eframe::wgpu::PresentMode::AutoNoVsync;
    }
    eframe::run_native(
        "superdense",
        native,
        Box::new(move |cc| Ok(Box::new(App::new(cc, opts)))),
    )
}

/// One run's maps as the views show them (shared with the GPU path, which uploads each once),
/// with CPU-coloured textures where there is no GPU path.
struct RunViews {
    expanded: Arc<Map>,
    confidence: Arc<Map>,
    output: Arc<Map>,
    /// (C, |G_exp − GT|) of expanded pixels in the GT edge band (source points excluded),
    /// subsampled to at most 5000 points.
    scatter: Vec<[f64; 2]>,
    cpu: Option<((f32, f32), CpuRun)>,
}

struct CpuRun {
    expanded: TextureHandle,
    confidence: TextureHandle,
    output: TextureHandle,
    error: Option<TextureHandle>,
}

struct SceneViews {
    left: Arc<RgbImage>,
    sparse: Arc<Map>,
    gt: Option<Arc<Map>>,
    base: Option<Arc<Map>>,
    edges: Option<TextureHandle>,
    image_edges: Option<TextureHandle>,
    cpu: Option<((f32, f32), CpuScene)>,
}

struct CpuScene {
    sparse: TextureHandle,
    gt: Option<TextureHandle>,
    base: Option<TextureHandle>,
}

pub struct App {
    pub settings: Settings,
    worker: Worker,
    load: LoadSpec,
    loaded: Option<Box<Loaded>>,
    error: Option<String>,
    cache: HashMap<String, Arc<RunOutput>>,
    run_views: HashMap<String, RunViews>,
    scene_views: Option<SceneViews>,
    /// The run ids last sent to the worker (it computes them in this order).
    sent: Vec<String>,
    /// Runs the user cancelled, or that failed: not asked for again until the selection changes.
    stopped: HashSet<String>,
    /// The shown runs' ids when `stopped` was last cleared.
    selection: Vec<String>,
    /// Maps are coloured on the GPU (a wgpu render state exists).
    gpu: bool,
    render_state: Option<eframe::egui_wgpu::RenderState>,
    bench: Option<bench::FrameBench>,
    /// The last density sweep of this scene, and whether its window is open.
    sweep: Option<Vec<crate::sweep::SweepRow>>,
    show_sweep: bool,
    sweep_text: String,
    /// The edge-band half-width the side panel shows (applied by reloading).
    edge_width: usize,
    /// GSM's consistency-check trust threshold the side panel shows (applied by reloading).
    gsm_trust: f32,
    /// The phase the benchmark drove this frame.
    bench_phase: Option<bench::Phase>,
    /// Where the grid of views lies (the benchmark points there).
    grid_rect: egui::Rect,
    range: Option<(f32, f32)>,
    hover: Option<(usize, usize)>,
    slices: Option<Box<Slices>>,
    /// The x–d image of the clicked row: (volume index, aggregated, texture).
    slice_tex: Option<(usize, bool, TextureHandle)>,
    sample_text: String,
    screenshot: Option<PathBuf>,
    figure_out: Option<PathBuf>,
    frames_since_result: u32,
    status_line: String,
    /// A rerun recording being built or sent (3D button): its outcome arrives here.
    recording: Option<std::sync::mpsc::Receiver<Result<String, String>>>,
}

impl App {
    pub fn new(cc: &eframe::CreationContext<'_>, opts: LaunchOptions) -> App {
        let mut settings: Settings = cc
            .storage
            .and_then(|s| eframe::get_value(s, eframe::APP_KEY))
            .unwrap_or_default();
        let ctx = cc.egui_ctx.clone();
        let rs = cc.wgpu_render_state.as_ref();
        let software =
            rs.is_some_and(|r| r.adapter.get_info().device_type == eframe::wgpu::DeviceType::Cpu);
        let gpu = match opts.colours {
            Colours::Gpu => gpu::install(rs),
            Colours::Auto if !software => gpu::install(rs),
            _ => false,
        };
        if opts.columns {
            settings.columns = true;
        }
        if let Some(e) = opts.expansion {
            settings.expansion = e;
        }
        if let Some(g) = opts.guidance {
            settings.guidance = g;
        }
        if let Some(m) = &opts.s3_model {
            settings.params.s3.model = Some(m.clone());
            // The model's own patch side, not the last session's slider.
            settings.params.s3.patch = None;
        }
        if let Some(r) = opts.s3_sample_rate {
            settings.params.s3.sample_rate = r;
        }
        let worker = Worker::spawn(move || ctx.request_repaint());
        worker.send(Request::Load(Box::new(opts.load.clone())));
        let sample_text = opts.load.sample.map(sample_text).unwrap_or_default();
        let edge_width = opts.load.eval.regions.edge_width;
        let gsm_trust = opts.load.gsm.trust;
        App {
            settings,
            worker,
            load: opts.load,
            loaded: None,
            error: None,
            cache: HashMap::new(),
            run_views: HashMap::new(),
            scene_views: None,
            sent: Vec::new(),
            stopped: HashSet::new(),
            selection: Vec::new(),
            gpu,
            render_state: cc.wgpu_render_state.clone(),
            bench: opts.bench.map(|(n, out)| bench::FrameBench::new(n, out)),
            bench_phase: None,
            sweep: None,
            show_sweep: false,
            edge_width,
            gsm_trust,
            sweep_text: crate::sweep::SweepSpec::FIG7
                .iter()
                .map(|d| d.to_string())
                .collect::<Vec<_>>()
                .join(","),
            grid_rect: egui::Rect::NOTHING,
            range: None,
            hover: None,
            slices: None,
            slice_tex: None,
            sample_text,
            screenshot: opts.screenshot,
            figure_out: opts.figure,
            frames_since_result: 0,
            status_line: String::new(),
            recording: None,
        }
    }

    fn key(&self) -> RunKey {
        RunKey {
            expansion: self.settings.expansion,
            guidance: self.settings.guidance,
            params: self.settings.params.clone(),
        }
    }

    /// The runs the grid shows: the current method, or one per column in compare mode.
    pub fn shown_keys(&self) -> Vec<RunKey> {
        if self.settings.columns && !self.settings.column_methods.is_empty() {
            self.settings
                .column_methods
                .iter()
                .map(|&m| RunKey {
                    expansion: m,
                    ..self.key()
                })
                .collect()
        } else {
            vec![self.key()]
        }
    }

    /// Shown runs that are neither computed nor stopped.
    fn wanted(&self) -> Vec<RunKey> {
        if self.loaded.is_none() {
            return Vec::new();
        }
        self.shown_keys()
            .into_iter()
            .filter(|k| {
                let id = k.id();
                !self.cache.contains_key(&id) && !self.stopped.contains(&id)
            })
            .collect()
    }

    /// True once the scene is loaded and every shown run has arrived.
    pub fn has_result(&self) -> bool {
        self.loaded.is_some()
            && self
                .shown_keys()
                .iter()
                .all(|k| self.cache.contains_key(&k.id()))
    }

    /// True when the GPU colours the maps (a wgpu render state exists).
    pub fn gpu_colouring(&self) -> bool {
        self.gpu
    }

    /// Map texels the GPU path has uploaded so far (`None` without it): a range change, zoom
    /// or pan adds none.
    pub fn gpu_uploaded_texels(&self) -> Option<u64> {
        gpu::uploaded_texels(self.render_state.as_ref())
    }

    /// Sets the shared colour range of the value maps.
    pub fn set_range(&mut self, lo: f32, hi: f32) {
        self.range = Some((lo, hi));
    }

    /// The shared colour range of the value maps.
    pub fn range(&self) -> Option<(f32, f32)> {
        self.range
    }

    /// The computed run of `expansion` under the current guidance and parameters.
    pub fn run_of(&self, expansion: ExpansionKind) -> Option<&RunOutput> {
        let key = RunKey {
            expansion,
            ..self.key()
        };
        self.cache.get(&key.id()).map(|r| r.as_ref())
    }

    /// The edge-band half-width: the one the side panel holds, and the shown scene's.
    pub fn edge_width(&self) -> (usize, Option<usize>) {
        (
            self.edge_width,
            self.loaded.as_ref().map(|l| l.spec.eval.regions.edge_width),
        )
    }

    /// Sets the side panel's edge-band half-width (applied with its button).
    pub fn set_edge_width(&mut self, w: usize) {
        self.edge_width = w;
    }

    /// GSM's trust threshold (`--gsm-trust`): the one the side panel holds, and the shown
    /// scene's.
    pub fn gsm_trust(&self) -> (f32, Option<f32>) {
        (
            self.gsm_trust,
            self.loaded.as_ref().map(|l| l.spec.gsm.trust),
        )
    }

    /// Sets the side panel's GSM trust threshold (applied with its button).
    pub fn set_gsm_trust(&mut self, t: f32) {
        self.gsm_trust = t.clamp(0.0, 1.0);
    }

    /// The shown scene's ground truth.
    pub fn gt(&self) -> Option<&Map> {
        self.loaded.as_ref().and_then(|l| l.scene.gt.as_ref())
    }

    /// The worker's current activity (what, which run, its control).
    pub fn activity(&self) -> Option<worker::Activity> {
        self.worker.status.lock().ok().and_then(|g| g.clone())
    }

    /// True when the shown run `expansion` was cancelled (or failed) and is not asked for again.
    pub fn is_stopped(&self, expansion: ExpansionKind) -> bool {
        let key = RunKey {
            expansion,
            ..self.key()
        };
        self.stopped.contains(&key.id())
    }

    /// Cancels the running computation and every shown run not computed yet (the Cancel
    /// button): the network stops at its next batch, other stages at their next boundary.
    pub fn cancel(&mut self) {
        if let Some(a) = self.activity() {
            if let Some(r) = a.run {
                a.control.cancel();
                self.stopped.insert(r);
            }
        }
        for k in self.wanted() {
            self.stopped.insert(k.id());
        }
        self.worker.send(Request::Runs(Vec::new()));
        self.sent.clear();
    }

    /// Asks again for the shown runs that were cancelled or failed.
    pub fn retry(&mut self) {
        self.stopped.clear();
    }

    /// How many runs are cached (switching back to any of them is instant).
    pub fn cached_runs(&self) -> usize {
        self.cache.len()
    }

    /// The pixel under the pointer, if any view is hovered.
    pub fn hovered(&self) -> Option<(usize, usize)> {
        self.hover
    }

    /// The cost-volume slices of the last clicked pixel.
    pub fn slices(&self) -> Option<&Slices> {
        self.slices.as_deref()
    }

    /// The text of the signal picker.
    pub fn sample_text(&self) -> &str {
        &self.sample_text
    }

    /// Where the shown sparse signal came from.
    pub fn signal_source(&self) -> Option<&str> {
        self.loaded.as_ref().map(|l| l.signal_info.source.as_str())
    }

    /// The last error shown in the window.
    pub fn error(&self) -> Option<&str> {
        self.error.as_deref()
    }

    fn receive(&mut self) {
        while let Ok(r) = self.worker.rx.try_recv() {
            match r {
                Response::Loaded(l) => {
                    self.status_line = format!(
                        "{} — {}×{} {} · sparse: {} ({} points, {:.2} %)",
                        l.info.name,
                        l.info.width,
                        l.info.height,
                        l.info.representation,
                        l.signal_info.source,
                        l.signal_info.points,
                        100.0 * l.signal_info.density
                    );
                    if !l.guidances.contains(&self.settings.guidance) {
                        self.settings.guidance = GuidanceKind::None;
                    }
                    self.range = Some(l.display_range);
                    self.load.seed = l.spec.seed;
                    self.loaded = Some(l);
                    self.cache.clear();
                    self.run_views.clear();
                    self.scene_views = None;
                    self.slices = None;
                    self.sweep = None;
                    self.sent.clear();
                    self.stopped.clear();
                    self.error = None;
                }
                Response::Failed(e) => {
                    self.error = Some(e);
                }
                Response::RunFailed {
                    generation,
                    key,
                    error,
                } => {
                    if self.same_generation(generation) {
                        self.error = Some(error);
                        self.stopped.insert(key.id());
                        self.sent.retain(|s| s != &key.id());
                    }
                }
                Response::Cancelled { generation, key } => {
                    if self.same_generation(generation) {
                        self.sent.retain(|s| s != &key.id());
                    }
                }
                Response::Run {
                    generation,
                    key,
                    output,
                } => {
                    if self.same_generation(generation) {
                        self.cache.insert(key.id(), Arc::new(*output));
                        self.frames_since_result = 0;
                    }
                }
                Response::Sweep { generation, rows } => {
                    if self.same_generation(generation) {
                        self.sweep = Some(rows);
                        self.show_sweep = true;
                    }
                }
                Response::Slice { generation, slices } => {
                    if self
                        .loaded
                        .as_ref()
                        .is_some_and(|l| l.generation == generation)
                    {
                        self.slices = Some(slices);
                    }
                }
            }
        }
    }

    fn same_generation(&self, generation: u64) -> bool {
        self.loaded
            .as_ref()
            .is_some_and(|l| l.generation == generation)
    }

    /// Tells the worker which runs are wanted now, when that changed; a running computation
    /// that is no longer wanted is cancelled (a slider drag does not queue every value).
    fn sync_requests(&mut self) {
        if self.loaded.is_none() {
            return;
        }
        let shown: Vec<String> = self.shown_keys().iter().map(RunKey::id).collect();
        if shown != self.selection {
            self.stopped.clear();
            self.selection = shown;
        }
        let wanted = self.wanted();
        let ids: Vec<String> = wanted.iter().map(RunKey::id).collect();
        if ids == self.sent {
            return;
        }
        if let Some(a) = self.activity() {
            if a.run
                .as_ref()
                .is_some_and(|r| r != worker::SWEEP_ID && !ids.contains(r))
            {
                a.control.cancel();
            }
        }
        self.worker.send(Request::Runs(wanted));
        self.sent = ids;
    }

    /// Builds the views' maps for the scene and every shown run (and, without the GPU path,
    /// their CPU-coloured textures for the current range).
    fn ensure_views(&mut self, ctx: &egui::Context) {
        let (Some(l), Some(range)) = (&self.loaded, self.range) else {
            return;
        };
        let (lo, hi) = range;
        if self.scene_views.is_none() {
            let edges = l.regions.as_ref().map(|r| {
                let img = RgbImage::from_fn(l.info.width as u32, l.info.height as u32, |x, y| {
                    let e = r.edges[y as usize * l.info.width + x as usize];
                    image::Rgb(if e { [255, 0, 255] } else { [0, 0, 0] })
                });
                overlay_texture(ctx, &img, Color32::from_rgba_unmultiplied(255, 0, 255, 150))
            });
            self.scene_views = Some(SceneViews {
                left: Arc::new(l.scene.left.clone()),
                sparse: Arc::new(l.sparse_map.clone()),
                gt: l.scene.gt.clone().map(Arc::new),
                base: l.base.as_ref().map(|(b, _)| Arc::new(b.clone())),
                edges,
                image_edges: Some(overlay_texture(
                    ctx,
                    &image_edges(&l.scene.left),
                    Color32::from_rgba_unmultiplied(0, 255, 255, 140),
                )),
                cpu: None,
            });
        }
        if let Some(sv) = self.scene_views.as_mut() {
            if !self.gpu && sv.cpu.as_ref().is_none_or(|(r, _)| *r != range) {
                let cpu = CpuScene {
                    sparse: texture(
                        ctx,
                        "sparse",
                        &figure::render_sparse_over(&l.scene.left, &l.signal, lo, hi),
                    ),
                    gt: sv
                        .gt
                        .as_ref()
                        .map(|g| texture(ctx, "gt", &figure::render_values(g, lo, hi))),
                    base: sv
                        .base
                        .as_ref()
                        .map(|b| texture(ctx, "base", &figure::render_values(b, lo, hi))),
                };
                sv.cpu = Some((range, cpu));
            }
        }
        for key in self.shown_keys() {
            let id = key.id();
            let Some(run) = self.cache.get(&id) else {
                continue;
            };
            let rv = self.run_views.entry(id).or_insert_with(|| RunViews {
                expanded: Arc::new(run.expansion.value.clone()),
                confidence: Arc::new(run.expansion.confidence.clone()),
                output: Arc::new(run.output.clone()),
                scatter: edge_scatter(l, run),
                cpu: None,
            });
            if !self.gpu && rv.cpu.as_ref().is_none_or(|(r, _)| *r != range) {
                let error = match &rv.cpu {
                    Some((_, c)) => c.error.clone(),
                    None => l
                        .scene
                        .gt
                        .as_ref()
                        .map(|g| texture(ctx, "error", &figure::render_error(&rv.output, g))),
                };
                let cpu = CpuRun {
                    expanded: texture(
                        ctx,
                        "expanded",
                        &figure::render_values(&rv.expanded, lo, hi),
                    ),
                    confidence: match &rv.cpu {
                        Some((_, c)) => c.confidence.clone(),
                        None => texture(
                            ctx,
                            "confidence",
                            &figure::render_confidence(&rv.confidence),
                        ),
                    },
                    output: texture(ctx, "output", &figure::render_values(&rv.output, lo, hi)),
                    error,
                };
                rv.cpu = Some((range, cpu));
            }
        }
    }

    /// The picture of view `kind` for run `id` (method-independent views ignore it).
    fn view_image(&self, kind: ViewKind, id: &str) -> Option<ViewImage> {
        let sv = self.scene_views.as_ref()?;
        let rv = self.run_views.get(id);
        let (lo, hi) = self.range?;
        if self.gpu {
            use gpu::Source;
            let src = match kind {
                ViewKind::Sparse => Source::sparse(sv.left.clone(), sv.sparse.clone(), lo, hi),
                ViewKind::Gt => Source::values(sv.gt.clone()?, lo, hi),
                ViewKind::Base => Source::values(sv.base.clone()?, lo, hi),
                ViewKind::Expanded => Source::values(rv?.expanded.clone(), lo, hi),
                ViewKind::Confidence => Source::confidence(rv?.confidence.clone()),
                ViewKind::Output => Source::values(rv?.output.clone(), lo, hi),
                ViewKind::Error => Source::error(rv?.output.clone(), sv.gt.clone()?),
            };
            return Some(ViewImage::Gpu(src));
        }
        let (_, cs) = sv.cpu.as_ref()?;
        let cr = rv.and_then(|r| r.cpu.as_ref()).map(|(_, c)| c);
        let t = match kind {
            ViewKind::Sparse => Some(&cs.sparse),
            ViewKind::Gt => cs.gt.as_ref(),
            ViewKind::Base => cs.base.as_ref(),
            ViewKind::Expanded => cr.map(|c| &c.expanded),
            ViewKind::Confidence => cr.map(|c| &c.confidence),
            ViewKind::Output => cr.map(|c| &c.output),
            ViewKind::Error => cr.and_then(|c| c.error.as_ref()),
        };
        t.map(|t| ViewImage::Texture(t.id()))
    }

    /// Every map's value at a pixel, for the readout: the scene's maps, then each shown run's
    /// (named by method in compare mode).
    pub fn readout(&self, x: usize, y: usize) -> Vec<(String, Option<f32>)> {
        let Some(l) = &self.loaded else {
            return Vec::new();
        };
        let at = |m: Option<&Map>| m.map(|m| m.get(x, y)).filter(|v| !v.is_nan());
        let gt = at(l.scene.gt.as_ref());
        let mut out = vec![
            ("GT".to_string(), gt),
            ("sparse".to_string(), at(Some(&l.sparse_map))),
            ("D".to_string(), at(l.base.as_ref().map(|(b, _)| b))),
        ];
        let keys = self.shown_keys();
        let named = keys.len() > 1;
        for k in keys {
            let run = self.cache.get(&k.id());
            let suffix = if named {
                format!(" {}", k.expansion.as_str())
            } else {
                String::new()
            };
            let o = at(run.map(|r| &r.output));
            out.extend([
                (
                    format!("G_exp{suffix}"),
                    at(run.map(|r| &r.expansion.value)),
                ),
                (
                    format!("C{suffix}"),
                    run.map(|r| r.expansion.confidence.get(x, y)),
                ),
                (format!("D_out{suffix}"), o),
                (
                    format!("|error|{suffix}"),
                    gt.zip(o).map(|(g, o)| (o - g).abs()),
                ),
            ]);
        }
        out
    }

    fn open_dialog(&mut self, folder: bool) {
        let picked = if folder {
            rfd::FileDialog::new().pick_folder()
        } else {
            rfd::FileDialog::new()
                .add_filter("image", &["png", "jpg", "jpeg"])
                .pick_file()
        };
        if let Some(p) = picked {
            self.open_path(p);
        }
    }

    /// Loads a folder or a left image (errors show in the window; the current scene stays).
    pub fn open_path(&mut self, p: PathBuf) {
        let s = p.display().to_string();
        self.settings.recent.retain(|r| r != &s);
        self.settings.recent.insert(0, s);
        self.settings.recent.truncate(8);
        let mut load = self.load.clone();
        load.scene = crate::scene::SceneSpec {
            path: Some(p),
            ..Default::default()
        };
        self.send_load(load);
    }

    /// Asks for a scene; a run in progress is cancelled first (its result would belong to the
    /// scene being replaced). If the load fails, the shown scene's runs are asked for again.
    fn send_load(&mut self, load: LoadSpec) {
        if let Some(a) = self.activity() {
            if a.run.is_some() {
                a.control.cancel();
            }
        }
        self.worker.send(Request::Load(Box::new(load)));
    }

    fn top_ui(&mut self, ui: &mut egui::Ui) {
        ui.horizontal(|ui| {
            if ui.button("Open folder…").clicked() {
                self.open_dialog(true);
            }
            if ui.button("Open image…").clicked() {
                self.open_dialog(false);
            }
            ui.menu_button("Recent", |ui| {
                for r in self.settings.recent.clone() {
                    if ui.button(&r).clicked() {
                        self.open_path(PathBuf::from(r));
                        ui.close();
                    }
                }
            });
            ui.separator();
            ui.label(&self.status_line);
            if let Some(a) = self.activity() {
                ui.separator();
                match a.control.progress() {
                    Some((done, total)) => {
                        ui.add(
                            egui::ProgressBar::new(done as f32 / total as f32)
                                .desired_width(200.0)
                                .text(format!("{}: {done}/{total} {}", a.what, a.unit)),
                        );
                    }
                    None => {
                        ui.spinner();
                        ui.label(&a.what);
                    }
                }
                if a.run.is_some()
                    && ui
                        .button("Cancel")
                        .on_hover_text("Stop this run (and the other shown runs not computed yet)")
                        .clicked()
                {
                    self.cancel();
                }
            } else if !self.stopped.is_empty()
                && self
                    .shown_keys()
                    .iter()
                    .any(|k| self.stopped.contains(&k.id()))
            {
                ui.separator();
                ui.label("cancelled");
                if ui.button("Recompute").clicked() {
                    self.retry();
                }
            }
        });
        if let Some(e) = self.error.clone() {
            ui.horizontal(|ui| {
                ui.label(
                    RichText::new(format!("Error: {e}")).color(Color32::from_rgb(255, 120, 100)),
                );
                if ui.small_button("dismiss").clicked() {
                    self.error = None;
                }
            });
        }
    }

    fn side_ui(&mut self, ui: &mut egui::Ui) {
        ui.heading("Sparse signal");
        if let Some(src) = self.signal_source() {
            ui.label(RichText::new(format!("now: {src}")).weak());
        }
        ui.horizontal(|ui| {
            if ui
                .button("map file…")
                .on_hover_text("A sparse map (.pfm, .npy, .npz, .png; invalid or 0 = no point)")
                .clicked()
            {
                if let Some(f) = rfd::FileDialog::new()
                    .add_filter("sparse map", &["pfm", "npy", "npz", "png"])
                    .pick_file()
                {
                    self.load_sparse_file(f);
                }
            }
            if ui
                .button("LiDAR scan…")
                .on_hover_text("A raw KITTI Velodyne scan (.bin), projected with the scene's calib")
                .clicked()
            {
                if let Some(f) = rfd::FileDialog::new()
                    .add_filter("Velodyne scan", &["bin"])
                    .pick_file()
                {
                    self.load_lidar(f);
                }
            }
            if ui
                .button("scene's own")
                .on_hover_text("The signal the scene folder provides (or 15 % drawn from GT)")
                .clicked()
            {
                self.sample_text.clear();
                self.reload_with(|l| {
                    l.scene.sparse = None;
                    l.scene.lidar = None;
                    l.sample = None;
                });
            }
        });
        ui.horizontal(|ui| {
            ui.label("draw");
            ui.add(
                egui::TextEdit::singleline(&mut self.sample_text)
                    .desired_width(110.0)
                    .hint_text("uniform:0.15"),
            );
            ui.add(egui::DragValue::new(&mut self.load.seed).prefix("seed "));
        });
        ui.horizontal(|ui| {
            if ui
                .button("apply")
                .on_hover_text(
                    "uniform:FRACTION, lines:N or radar:N; empty = the scene's own signal",
                )
                .clicked()
            {
                self.apply_sample();
            }
            ui.label(RichText::new("uniform:F · lines:N · radar:N").weak());
        });
        ui.separator();
        ui.heading("Expansion");
        let guidances = self
            .loaded
            .as_ref()
            .map(|l| l.guidances.clone())
            .unwrap_or_else(|| vec![GuidanceKind::None]);
        egui::ComboBox::from_label("method")
            .selected_text(self.settings.expansion.as_str())
            .show_ui(ui, |ui| {
                for k in ExpansionKind::ALL {
                    ui.selectable_value(&mut self.settings.expansion, k, k.as_str());
                }
            });
        egui::ComboBox::from_label("guidance")
            .selected_text(self.settings.guidance.as_str())
            .show_ui(ui, |ui| {
                for g in &guidances {
                    ui.selectable_value(&mut self.settings.guidance, *g, g.as_str());
                }
            });
        if self.settings.guidance == GuidanceKind::Gsm {
            if let Some(l) = &self.loaded {
                let now = l.spec.gsm.trust;
                ui.horizontal(|ui| {
                    ui.add(
                        egui::DragValue::new(&mut self.gsm_trust)
                            .range(0.0..=1.0)
                            .speed(0.01)
                            .prefix("GSM trust C ≥ "),
                    )
                    .on_hover_text(
                        "Guided pixels with C > 0 and C ≥ this whose guided disparity is within \
                         1 px of their hint skip the left–right check (0: every guided pixel; \
                         1: only the sparse points)",
                    );
                    if ui
                        .add_enabled(self.gsm_trust != now, egui::Button::new("apply trust"))
                        .on_hover_text("Re-runs GSM with this rule (reloads the scene)")
                        .clicked()
                    {
                        let t = self.gsm_trust;
                        self.reload_with(|l| l.gsm.trust = t);
                    }
                });
            }
        }
        ui.checkbox(&mut self.settings.columns, "compare methods in columns (C)");
        if self.settings.columns {
            ui.horizontal_wrapped(|ui| {
                ui.label("columns:");
                for k in ExpansionKind::ALL {
                    let mut on = self.settings.column_methods.contains(&k);
                    if ui.checkbox(&mut on, k.as_str()).changed() {
                        self.settings.column_methods.retain(|m| *m != k);
                        if on {
                            self.settings.column_methods.push(k);
                            let order =
                                |m: &ExpansionKind| ExpansionKind::ALL.iter().position(|a| a == m);
                            self.settings.column_methods.sort_by_key(order);
                        }
                    }
                }
            });
            ui.label(RichText::new("parameters below apply to every column").weak());
        }
        let p = &mut self.settings.params;
        ui.add(egui::Slider::new(&mut p.radius, 1..=32).text("L (patch 2L+1)"));
        ui.add(egui::Slider::new(&mut p.falloff_px, 0.5..=16.0).text("falloff px"));
        if self.settings.expansion == ExpansionKind::Adhoc {
            ui.add(egui::Slider::new(&mut p.adhoc_threshold, 0.0..=80.0).text("colour threshold"));
        }
        if self.settings.expansion == ExpansionKind::Slic {
            ui.add(egui::Slider::new(&mut p.slic_segments, 0..=5000).text("segments (0 = auto)"));
            ui.add(egui::Slider::new(&mut p.slic_compactness, 1.0..=40.0).text("compactness"));
        }
        if self.settings.expansion == ExpansionKind::S3 {
            ui.add(egui::Slider::new(&mut p.s3.sample_rate, 0.05..=1.0).text("sample rate"));
            let mut patch = p.s3.patch.unwrap_or(16);
            let slider = egui::Slider::new(&mut patch, 8..=32)
                .step_by(4.0)
                .text("patch P");
            if ui.add(slider).changed() {
                p.s3.patch = Some(patch);
            }
            ui.horizontal(|ui| {
                let name =
                    p.s3.model
                        .as_ref()
                        .map_or(crate::expand::s3::BUILTIN_LABEL.to_string(), |m| {
                            m.file_name()
                                .map_or(m.display().to_string(), |f| f.to_string_lossy().into())
                        });
                ui.label(format!("model: {name}"))
                    .on_hover_ui(|ui| model_record_ui(ui, p.s3.model.as_deref()));
                if ui.small_button("model…").clicked() {
                    if let Some(f) = rfd::FileDialog::new()
                        .add_filter("ONNX", &["onnx"])
                        .pick_file()
                    {
                        p.s3.model = Some(f);
                    }
                }
                if p.s3.model.is_some() && ui.small_button("built-in").clicked() {
                    p.s3.model = None;
                }
            });
        }
        ui.separator();
        ui.heading("Display");
        if let (Some(l), Some((lo, hi))) = (&self.loaded, self.range.as_mut()) {
            let unit = l.info.unit;
            ui.horizontal(|ui| {
                ui.label(format!("range ({unit})"));
                ui.add(egui::DragValue::new(lo).speed(0.1).prefix("lo "));
                ui.add(egui::DragValue::new(hi).speed(0.1).prefix("hi "));
            });
            if ui.small_button("reset range").clicked() {
                self.range = Some(l.display_range);
            }
        }
        if let Some((lo, hi)) = self.range {
            colorbar_ui(ui, "values", lo, hi, |v| colormap::turbo(v, lo, hi));
            colorbar_ui(ui, "C", 0.0, 1.0, colormap::confidence);
            colorbar_ui(ui, "error", 0.0, 1.0, |t| {
                colormap::KITTI_BINS[((t * 10.0) as usize).min(9)].1
            });
            ui.label(
                RichText::new(
                    "error bins double from 1/16 of min(3 px, 5 %); the 5th/6th edge is D1",
                )
                .weak()
                .small(),
            );
        }
        ui.checkbox(
            &mut self.settings.show_edges,
            "overlay GT depth edges (edges region, E)",
        );
        ui.checkbox(
            &mut self.settings.show_image_edges,
            "overlay image edges (|grad I| > 40)",
        );
        if let Some(l) = &self.loaded {
            let now = l.spec.eval.regions.edge_width;
            ui.horizontal(|ui| {
                ui.add(
                    egui::DragValue::new(&mut self.edge_width)
                        .range(1..=32)
                        .prefix("edge band ±")
                        .suffix(" px"),
                );
                if ui
                    .add_enabled(self.edge_width != now, egui::Button::new("apply band"))
                    .on_hover_text("Re-evaluates every run with this band (reloads the scene)")
                    .clicked()
                {
                    let w = self.edge_width;
                    self.reload_with(|l| l.eval.regions.edge_width = w);
                }
            });
        }
        let columns = self.settings.columns;
        ui.collapsing(
            if columns {
                "views (rows of the columns)"
            } else {
                "views"
            },
            |ui| {
                let views = if columns {
                    &mut self.settings.column_views
                } else {
                    &mut self.settings.views
                };
                for k in ViewKind::ALL {
                    let mut on = views.contains(&k);
                    if ui.checkbox(&mut on, k.title()).changed() {
                        if on {
                            views.push(k);
                        } else {
                            views.retain(|v| *v != k);
                        }
                    }
                }
            },
        );
        if ui.button("reset zoom (R)").clicked() {
            self.settings.transform = Transform::default();
        }
        ui.separator();
        ui.heading("Density sweep");
        ui.horizontal(|ui| {
            ui.label("densities");
            ui.add(
                egui::TextEdit::singleline(&mut self.sweep_text)
                    .desired_width(150.0)
                    .hint_text("0.002,0.01,0.15"),
            );
        });
        ui.horizontal(|ui| {
            if ui
                .button("run sweep")
                .on_hover_text(
                    "Uniform signals at these densities; the shown methods under the current \
                     guidance (paper Fig. 7)",
                )
                .clicked()
            {
                self.start_sweep();
            }
            if self.sweep.is_some() && ui.button("show").clicked() {
                self.show_sweep = true;
            }
        });
        ui.separator();
        ui.heading("Export");
        if ui
            .button("figure… (.png/.svg, Ctrl+S)")
            .on_hover_text("The grid with titles and colour bars, at native resolution")
            .clicked()
        {
            self.save_figure_dialog();
        }
        if ui.button("metrics table… (.md/.csv/.tex)").clicked() {
            if let Some(p) = rfd::FileDialog::new()
                .set_file_name("metrics.md")
                .save_file()
            {
                self.report_export(self.export_table(&p), &p);
            }
        }
        ui.separator();
        ui.heading("3D (rerun)");
        let busy = self.recording.is_some();
        let enabled = cfg!(feature = "rerun") && !busy && self.has_3d();
        let why = if !cfg!(feature = "rerun") {
            "built without the `rerun` feature"
        } else if !self.has_3d() {
            "the scene has no calibration to back-project with"
        } else {
            "GT, base and every computed run as depth maps and point clouds"
        };
        ui.horizontal(|ui| {
            if ui
                .add_enabled(enabled, egui::Button::new("3D view"))
                .on_hover_text(why)
                .on_disabled_hover_text(why)
                .clicked()
            {
                self.record_3d(ui.ctx(), None);
            }
            if ui
                .add_enabled(enabled, egui::Button::new("save .rrd…"))
                .on_hover_text(why)
                .on_disabled_hover_text(why)
                .clicked()
            {
                if let Some(p) = rfd::FileDialog::new()
                    .set_file_name("superdense.rrd")
                    .save_file()
                {
                    self.record_3d(ui.ctx(), Some(p));
                }
            }
            if busy {
                ui.spinner();
            }
        });
    }

    /// True when the loaded scene can be shown in 3D (it has a calibration).
    pub fn has_3d(&self) -> bool {
        self.loaded
            .as_ref()
            .is_some_and(|l| crate::pipeline::calib_3d(&l.scene).is_some())
    }

    /// Hands the scene, the base and every cached run to rerun — a viewer (`target` none;
    /// spawned from PATH if none runs) or an `.rrd` file — on a thread of its own.
    pub fn record_3d(&mut self, ctx: &egui::Context, target: Option<PathBuf>) {
        #[cfg(feature = "rerun")]
        {
            let Some(l) = &self.loaded else {
                self.error = Some("3D: no scene loaded".into());
                return;
            };
            let (scene, signal) = (l.scene.clone(), l.signal.clone());
            let base = l.base.as_ref().map(|b| b.0.clone());
            let mut runs: Vec<Arc<RunOutput>> = self.cache.values().cloned().collect();
            runs.sort_by_key(|r| (r.record.guidance, r.record.expansion));
            let notes = self.metrics_table().markdown();
            let (tx, rx) = std::sync::mpsc::channel();
            self.recording = Some(rx);
            let ctx = ctx.clone();
            std::thread::spawn(move || {
                let refs: Vec<&RunOutput> = runs.iter().map(|r| r.as_ref()).collect();
                let r =
                    crate::pipeline::scene_log(&scene, &signal, base.as_ref(), &refs, notes, false)
                        .and_then(|log| match &target {
                            Some(p) => log.save(p).map(|_| format!("saved {}", p.display())),
                            None => log
                                .spawn()
                                .map(|_| format!("sent {} runs to the rerun viewer", refs.len())),
                        });
                let _ = tx.send(r.map_err(|e| e.to_string()));
                ctx.request_repaint();
            });
        }
        #[cfg(not(feature = "rerun"))]
        {
            let _ = (ctx, target);
            self.error = Some("3D: built without the `rerun` feature".into());
        }
    }

    /// Picks up the outcome of a 3D recording.
    fn receive_recording(&mut self) {
        let Some(rx) = &self.recording else { return };
        match rx.try_recv() {
            Ok(Ok(msg)) => {
                self.status_line = msg;
                self.recording = None;
            }
            Ok(Err(e)) => {
                self.error = Some(e);
                self.recording = None;
            }
            Err(std::sync::mpsc::TryRecvError::Empty) => {}
            Err(std::sync::mpsc::TryRecvError::Disconnected) => {
                self.error = Some("3D: the recording thread stopped".into());
                self.recording = None;
            }
        }
    }

    /// True while a 3D recording is being built or sent.
    pub fn recording_busy(&self) -> bool {
        self.recording.is_some()
    }

    /// Starts a density sweep of the shown scene: the shown methods under the current guidance
    /// at the densities typed in the side panel (the plot opens when it is done).
    pub fn start_sweep(&mut self) {
        let parsed: Result<Vec<f64>, _> = self
            .sweep_text
            .split(',')
            .map(|t| t.trim().parse::<f64>())
            .collect();
        let densities = match parsed {
            Ok(d) if !d.is_empty() && d.iter().all(|d| *d > 0.0 && *d <= 1.0) => d,
            _ => {
                self.error = Some(format!(
                    "sweep: densities {:?} are not comma-separated fractions in (0, 1]",
                    self.sweep_text
                ));
                return;
            }
        };
        let mut expansions: Vec<ExpansionKind> =
            self.shown_keys().iter().map(|k| k.expansion).collect();
        expansions.dedup();
        self.worker.send(Request::Sweep {
            densities,
            expansions,
            guidance: self.settings.guidance,
            params: self.settings.params.clone(),
        });
    }

    /// The last sweep's rows.
    pub fn sweep_rows(&self) -> Option<&[crate::sweep::SweepRow]> {
        self.sweep.as_deref()
    }

    /// Sets the densities the next sweep uses (the side panel's text).
    pub fn set_sweep_densities(&mut self, text: &str) {
        self.sweep_text = text.into();
    }

    /// The sweep's window: Avg and bad-3 against density (log), one line per method, the
    /// matcher alone as reference.
    fn sweep_window(&mut self, ctx: &egui::Context) {
        let Some(rows) = &self.sweep else { return };
        let mut open = self.show_sweep;
        let unit = self.loaded.as_ref().map(|l| l.info.unit).unwrap_or("");
        egui::Window::new("density sweep")
            .open(&mut open)
            .default_pos([560.0, 420.0])
            .default_size([760.0, 330.0])
            .show(ctx, |ui| {
                ui.label(format!(
                    "uniform signals drawn from GT · guidance {} · x: density of valid GT pixels (log)",
                    rows.iter()
                        .find(|r| r.expansion.is_some())
                        .map_or("–", |r| r.guidance.as_str())
                ));
                ui.columns(2, |cols| {
                    for (c, (title, pick)) in cols.iter_mut().zip([
                        (format!("Avg ({unit})"), 0usize),
                        ("bad-3 (%)".to_string(), 1usize),
                    ]) {
                        c.strong(&title);
                        egui_plot::Plot::new(format!("sweep_{pick}"))
                            .height(240.0)
                            .legend(egui_plot::Legend::default())
                            .x_axis_label("density")
                            .x_axis_formatter(|m, _| format!("{:.2}%", 100.0 * 10f64.powf(m.value)))
                            .show(c, |p| {
                                let mut names: Vec<Option<ExpansionKind>> = Vec::new();
                                for r in rows.iter() {
                                    if !names.contains(&r.expansion) {
                                        names.push(r.expansion);
                                    }
                                }
                                for n in names {
                                    let pts: Vec<[f64; 2]> = rows
                                        .iter()
                                        .filter(|r| r.expansion == n)
                                        .filter_map(|r| {
                                            let m = &r.metrics.as_ref()?.all;
                                            let v = if pick == 0 { m.avg } else { m.bad3 }?;
                                            Some([r.density.log10(), v])
                                        })
                                        .collect();
                                    let name = n.map_or("matcher D, no hints", |k| k.as_str());
                                    let c = method_colour(n);
                                    p.line(egui_plot::Line::new(name, pts.clone()).color(c));
                                    p.points(
                                        egui_plot::Points::new(name, pts).radius(3.0).color(c),
                                    );
                                }
                            });
                    }
                });
            });
        self.show_sweep = open;
    }

    /// Reloads the shown scene with its load spec changed by `f` (errors show in the window;
    /// the current scene stays until the new one has loaded).
    fn reload_with(&mut self, f: impl FnOnce(&mut LoadSpec)) {
        let mut load = self
            .loaded
            .as_ref()
            .map(|l| l.spec.clone())
            .unwrap_or_else(|| self.load.clone());
        f(&mut load);
        self.send_load(load);
    }

    /// Uses a sparse map file as the signal of the shown scene.
    pub fn load_sparse_file(&mut self, p: PathBuf) {
        self.sample_text.clear();
        self.reload_with(|l| {
            l.scene.sparse = Some(p);
            l.scene.lidar = None;
            l.sample = None;
        });
    }

    /// Uses a raw Velodyne scan as the signal of the shown scene (needs its KITTI calib).
    pub fn load_lidar(&mut self, p: PathBuf) {
        self.sample_text.clear();
        self.reload_with(|l| {
            l.scene.lidar = Some(p);
            l.scene.sparse = None;
            l.sample = None;
        });
    }

    /// Redraws the sparse signal of the current scene (the scene stays if the text is wrong).
    fn apply_sample(&mut self) {
        let text = self.sample_text.trim();
        let sample = if text.is_empty() {
            None
        } else {
            match text.parse::<crate::signal::SampleSpec>() {
                Ok(s) => Some(s),
                Err(e) => {
                    self.error = Some(format!("--sample: {e}"));
                    return;
                }
            }
        };
        // Reload the scene that is shown with the new signal.
        let seed = self.load.seed;
        self.reload_with(|l| {
            l.sample = sample;
            l.seed = seed;
        });
    }

    fn save_figure_dialog(&mut self) {
        if let Some(p) = rfd::FileDialog::new()
            .add_filter("PNG", &["png"])
            .add_filter("SVG", &["svg"])
            .set_file_name("superdense_figure.png")
            .save_file()
        {
            self.report_export(self.export_figure(&p), &p);
        }
    }

    fn report_export(&mut self, r: crate::Result<()>, p: &std::path::Path) {
        match r {
            Ok(()) => self.status_line = format!("exported {}", p.display()),
            Err(e) => self.error = Some(e.to_string()),
        }
    }

    /// The current grid as a figure at native resolution: the same cells and titles as the
    /// window (method columns included), a colour bar per map kind shown, the scene as caption.
    pub fn figure(&self) -> crate::Result<Figure> {
        let Some(l) = &self.loaded else {
            return Err(crate::Error::input("export", "no scene loaded"));
        };
        let (lo, hi) = self.range.unwrap_or(l.display_range);
        let (cells, cols) = self.cells();
        let mut panels = Vec::new();
        let mut kinds = Vec::new();
        for (k, id, title) in cells {
            let image = self.render_cell(k, &id);
            if let Some(image) = image {
                panels.push(FigurePanel { title, image });
                kinds.push(k);
            }
        }
        if panels.is_empty() {
            return Err(crate::Error::input("export", "no computed view to export"));
        }
        let mut legends = Vec::new();
        let values = [
            ViewKind::Sparse,
            ViewKind::Gt,
            ViewKind::Base,
            ViewKind::Expanded,
            ViewKind::Output,
        ];
        if kinds.iter().any(|k| values.contains(k)) {
            legends.push(Legend::Values {
                label: format!("{} ({})", l.info.representation, l.info.unit),
                lo,
                hi,
            });
        }
        if kinds.contains(&ViewKind::Confidence) {
            legends.push(Legend::Confidence);
        }
        if kinds.contains(&ViewKind::Error) {
            legends.push(Legend::Error);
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

    /// One view at native resolution, coloured as on screen (method-independent views ignore
    /// `id`); `None` until its run is computed.
    pub fn render_cell(&self, k: ViewKind, id: &str) -> Option<RgbImage> {
        let l = self.loaded.as_ref()?;
        let (lo, hi) = self.range.unwrap_or(l.display_range);
        let run = self.cache.get(id);
        match k {
            ViewKind::Sparse => Some(figure::render_sparse_over(&l.scene.left, &l.signal, lo, hi)),
            ViewKind::Gt => l
                .scene
                .gt
                .as_ref()
                .map(|g| figure::render_values(g, lo, hi)),
            ViewKind::Base => l
                .base
                .as_ref()
                .map(|(b, _)| figure::render_values(b, lo, hi)),
            ViewKind::Expanded => run.map(|r| figure::render_values(&r.expansion.value, lo, hi)),
            ViewKind::Confidence => run.map(|r| figure::render_confidence(&r.expansion.confidence)),
            ViewKind::Output => run.map(|r| figure::render_values(&r.output, lo, hi)),
            ViewKind::Error => run
                .zip(l.scene.gt.as_ref())
                .map(|(r, g)| figure::render_error(&r.output, g)),
        }
    }

    /// Writes one view at native resolution as PNG (a view's context menu).
    pub fn export_view(&self, k: ViewKind, id: &str, path: &std::path::Path) -> crate::Result<()> {
        let img = self.render_cell(k, id).ok_or_else(|| {
            crate::Error::input("export", format!("{} is not computed", k.title()))
        })?;
        write_png(path, &img)
    }

    /// Writes [`Self::figure`] as PNG or SVG (by extension), atomically.
    pub fn export_figure(&self, path: &std::path::Path) -> crate::Result<()> {
        self.figure()?.write(path)
    }

    /// The metrics of the cached runs as a table; the format follows the extension.
    pub fn export_table(&self, path: &std::path::Path) -> crate::Result<()> {
        let t = self.metrics_table();
        let text = match path.extension().and_then(|e| e.to_str()) {
            Some("csv") => t.csv(),
            Some("tex") => t.latex(),
            _ => t.markdown(),
        };
        write_atomic(path, text.as_bytes())
    }

    /// Methods × metrics for every cached run of the scene (and the base).
    pub fn metrics_table(&self) -> Table {
        let header = [
            "method",
            "guidance",
            "region",
            "coverage %",
            "Avg",
            ">1 %",
            ">3 %",
            "D1 %",
            "RMSE",
        ];
        let mut rows = Vec::new();
        let cells = |m: &MetricSet| {
            let f = crate::export::table::cell;
            vec![
                format!("{:.1}", 100.0 * m.coverage),
                f(m.avg, 3),
                f(m.bad1, 2),
                f(m.bad3, 2),
                f(m.d1, 2),
                f(m.rmse, 3),
            ]
        };
        if let Some((_, b)) = self.loaded.as_ref().and_then(|l| l.base.as_ref()) {
            if let Some(m) = &b.metrics {
                for (region, set) in [
                    ("all", &m.all),
                    ("edges", &m.edges),
                    ("noguide", &m.noguide),
                ] {
                    let mut r = vec![format!("base D ({})", b.source), "–".into(), region.into()];
                    r.extend(cells(set));
                    rows.push(r);
                }
            }
        }
        let mut runs: Vec<&Arc<RunOutput>> = self.cache.values().collect();
        runs.sort_by_key(|r| (r.record.guidance, r.record.expansion));
        for run in runs {
            if let Some(m) = &run.record.metrics {
                for (region, set) in [
                    ("all", &m.all),
                    ("edges", &m.edges),
                    ("noguide", &m.noguide),
                ] {
                    let mut r = vec![
                        run.record.expansion.to_string(),
                        run.record.guidance.to_string(),
                        region.into(),
                    ];
                    r.extend(cells(set));
                    rows.push(r);
                }
            }
        }
        Table {
            header: header.map(String::from).to_vec(),
            rows,
        }
    }

    fn bottom_ui(&mut self, ui: &mut egui::Ui) {
        ui.horizontal_top(|ui| {
            ui.vertical(|ui| {
                ui.set_width(220.0);
                ui.strong("readout");
                match self.hover.or(self.slices.as_ref().map(|s| (s.x, s.row))) {
                    Some((x, y)) => {
                        ui.monospace(format!("x {x:>5}  y {y:>5}"));
                        let unit = self.loaded.as_ref().map(|l| l.info.unit).unwrap_or("");
                        let fmt =
                            |v: Option<f32>| v.map(|v| format!("{v:.3}")).unwrap_or("–".into());
                        let values = self.readout(x, y);
                        let keys = self.shown_keys();
                        if keys.len() == 1 {
                            for (name, v) in values {
                                let u = if name == "C" { "" } else { unit };
                                ui.monospace(format!("{name:<8} {:>9} {u}", fmt(v)));
                            }
                        } else {
                            // Scene maps as lines, then one column per method.
                            for (name, v) in &values[..3] {
                                ui.monospace(format!("{name:<8} {:>9} {unit}", fmt(*v)));
                            }
                            egui::Grid::new("readout_grid").show(ui, |ui| {
                                ui.monospace(unit);
                                for k in &keys {
                                    ui.monospace(k.expansion.as_str());
                                }
                                ui.end_row();
                                for (r, name) in
                                    ["G_exp", "C", "D_out", "|error|"].iter().enumerate()
                                {
                                    ui.monospace(*name);
                                    for m in 0..keys.len() {
                                        ui.monospace(fmt(values[3 + 4 * m + r].1));
                                    }
                                    ui.end_row();
                                }
                            });
                        }
                    }
                    None => {
                        ui.label("hover a view");
                    }
                }
            });
            ui.separator();
            ui.vertical(|ui| {
                ui.set_width(430.0);
                ui.strong("metrics (computed runs)");
                let t = self.metrics_table();
                egui::ScrollArea::vertical()
                    .id_salt("metrics")
                    .max_height(200.0)
                    .show(ui, |ui| {
                        egui::Grid::new("metrics_grid")
                            .striped(true)
                            .show(ui, |ui| {
                                for h in &t.header {
                                    ui.strong(h);
                                }
                                ui.end_row();
                                let best = best_cells(&t);
                                for (i, r) in t.rows.iter().enumerate() {
                                    for (j, c) in r.iter().enumerate() {
                                        if best.contains(&(i, j)) {
                                            ui.label(
                                                RichText::new(c)
                                                    .strong()
                                                    .color(Color32::from_rgb(120, 230, 140)),
                                            );
                                        } else {
                                            ui.label(c);
                                        }
                                    }
                                    ui.end_row();
                                }
                            });
                    });
            });
            ui.separator();
            ui.vertical(|ui| {
                ui.set_width(250.0);
                self.scatter_ui(ui);
            });
            ui.separator();
            ui.vertical(|ui| self.slice_ui(ui));
        });
    }

    /// Confidence against error in the GT edge band, per shown method: where the expansion is
    /// sure, is it right?
    fn scatter_ui(&mut self, ui: &mut egui::Ui) {
        ui.strong("confidence vs |error| (edge band)");
        let series: Vec<(ExpansionKind, &'static str, Vec<[f64; 2]>)> = self
            .shown_keys()
            .iter()
            .filter_map(|k| {
                self.run_views
                    .get(&k.id())
                    .map(|r| (k.expansion, k.expansion.as_str(), r.scatter.clone()))
            })
            .collect();
        if series.iter().all(|(_, _, p)| p.is_empty()) {
            ui.label("needs a computed run and a GT");
            return;
        }
        let unit = self.loaded.as_ref().map(|l| l.info.unit).unwrap_or("");
        let n: usize = series.iter().map(|(_, _, p)| p.len()).sum();
        ui.label(format!("{n} expanded pixels near GT depth edges"));
        egui_plot::Plot::new("scatter")
            .height(180.0)
            .legend(egui_plot::Legend::default())
            .x_axis_label("C")
            .y_axis_label(format!("|G_exp − GT| ({unit})"))
            .include_x(0.0)
            .include_x(1.0)
            .include_y(0.0)
            .show(ui, |p| {
                for (kind, name, pts) in series {
                    p.points(
                        egui_plot::Points::new(name, pts)
                            .radius(1.0)
                            .color(method_colour(Some(kind))),
                    );
                }
            });
    }

    fn slice_ui(&mut self, ui: &mut egui::Ui) {
        ui.horizontal(|ui| {
            ui.strong("cost curves c(d)");
            ui.checkbox(&mut self.settings.slice_aggregated, "after aggregation");
        });
        let Some(s) = &self.slices else {
            ui.label("click a pixel (needs a stereo pair) for raw / GSM / S³ cost curves");
            return;
        };
        let agg = self.settings.slice_aggregated;
        ui.label(format!(
            "pixel ({}, {}) · S³ from {} · each curve min–max normalised",
            s.x, s.row, s.expansion
        ));
        let plot = egui_plot::Plot::new("slice_plot")
            .height(180.0)
            .legend(egui_plot::Legend::default())
            .x_axis_label("d (px)");
        let gt = s.gt_row[s.x];
        let hint = s.hint_row[s.x];
        plot.show(ui, |p| {
            for v in &s.volumes {
                let c = if agg { &v.agg_curve } else { &v.curve };
                let (lo, hi) = c
                    .iter()
                    .fold((u16::MAX, 0u16), |(l, h), &x| (l.min(x), h.max(x)));
                let span = (hi - lo).max(1) as f64;
                let pts: Vec<[f64; 2]> = c
                    .iter()
                    .enumerate()
                    .map(|(d, &x)| [d as f64, (x - lo) as f64 / span])
                    .collect();
                p.line(egui_plot::Line::new(v.name, pts));
            }
            if gt.is_finite() {
                p.vline(egui_plot::VLine::new("GT", gt as f64).color(Color32::RED));
            }
            if hint.is_finite() {
                p.vline(egui_plot::VLine::new("G_exp", hint as f64).color(Color32::GREEN));
            }
        });
        ui.horizontal(|ui| {
            ui.label(format!("x–d slice of row {}:", s.row));
            for (i, name) in ["raw", "gsm", "s3"].iter().enumerate() {
                ui.selectable_value(&mut self.settings.slice_volume, i, *name);
            }
        });
        let want = (
            self.settings
                .slice_volume
                .min(s.volumes.len().saturating_sub(1)),
            agg,
        );
        if self
            .slice_tex
            .as_ref()
            .is_none_or(|(v, a, _)| (*v, *a) != want)
        {
            let v = &s.volumes[want.0];
            let row = if agg { &v.agg_row } else { &v.cost_row };
            let none = vec![f32::NAN; s.gt_row.len()];
            let hints = match want.0 {
                1 => &s.sparse_row,
                2 => &s.hint_row,
                _ => &none,
            };
            let img = figure::render_slice(row, s.ndisp, &s.gt_row, hints, s.x);
            self.slice_tex = Some((want.0, want.1, texture(ui.ctx(), "slice", &img)));
        }
        if let Some((_, _, t)) = &self.slice_tex {
            let w = ui.available_width();
            ui.add(egui::Image::new((t.id(), Vec2::new(w, 96.0))));
        }
    }

    /// The cells of the grid: (view, run id, title), and the number of columns.
    fn cells(&self) -> (Vec<(ViewKind, String, String)>, usize) {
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

    fn grid_ui(&mut self, ui: &mut egui::Ui) {
        let Some(l) = &self.loaded else {
            ui.centered_and_justified(|ui| {
                ui.spinner();
            });
            return;
        };
        let (w, h) = (l.info.width, l.info.height);
        let has_right = l.info.has_right;
        let (cells, cols) = self.cells();
        let rows = cells.len().div_ceil(cols.max(1)).max(1);
        let avail = ui.available_size();
        self.grid_rect = ui.max_rect();
        let cell = Vec2::new(
            avail.x / cols.max(1) as f32 - 6.0,
            avail.y / rows as f32 - 6.0,
        );
        let mut tf = self.settings.transform;
        let cross = self.hover;
        let mut hovered = None;
        let mut clicked = None;
        let mut export = None;
        let sv = self.scene_views.as_ref();
        let overlays: Vec<TextureHandle> = [
            (self.settings.show_edges, sv.and_then(|t| t.edges.clone())),
            (
                self.settings.show_image_edges,
                sv.and_then(|t| t.image_edges.clone()),
            ),
        ]
        .into_iter()
        .filter_map(|(on, t)| t.filter(|_| on))
        .collect();
        egui::Grid::new("views")
            .spacing(Vec2::splat(6.0))
            .show(ui, |ui| {
                for (i, (k, id, title)) in cells.iter().enumerate() {
                    let title = if self.stopped.contains(id) {
                        format!("{title} (cancelled)")
                    } else {
                        title.clone()
                    };
                    let ev = map_view_ui(
                        ui,
                        self.view_image(*k, id),
                        &overlays,
                        &title,
                        cell,
                        (w, h),
                        &mut tf,
                        cross,
                        i as u64,
                    );
                    hovered = hovered.or(ev.hovered);
                    clicked = clicked.or(ev.clicked);
                    if ev.export {
                        export = Some((*k, id.clone(), title.clone()));
                    }
                    if (i + 1) % cols.max(1) == 0 {
                        ui.end_row();
                    }
                }
            });
        self.settings.transform = tf;
        self.hover = hovered;
        if let Some((k, id, title)) = export {
            let name = format!("{}.png", title.replace([' ', '·', '(', ')'], "_"));
            if let Some(p) = rfd::FileDialog::new()
                .add_filter("PNG", &["png"])
                .set_file_name(name)
                .save_file()
            {
                let r = self.export_view(k, &id, &p);
                self.report_export(r, &p);
            }
        }
        if let Some((x, y)) = clicked {
            if has_right {
                self.worker.send(Request::Slice {
                    key: self.key(),
                    row: y,
                    x,
                });
            }
        }
    }

    fn shortcuts(&mut self, ctx: &egui::Context) {
        if ctx.egui_wants_keyboard_input() {
            return;
        }
        ctx.input(|i| {
            if i.key_pressed(egui::Key::R) {
                self.settings.transform = Transform::default();
            }
            for (key, kind) in [
                (egui::Key::Num1, ExpansionKind::None),
                (egui::Key::Num2, ExpansionKind::Nearest),
                (egui::Key::Num3, ExpansionKind::Adhoc),
                (egui::Key::Num4, ExpansionKind::Slic),
                (egui::Key::Num5, ExpansionKind::S3),
            ] {
                if i.key_pressed(key) {
                    self.settings.expansion = kind;
                }
            }
            if i.key_pressed(egui::Key::E) {
                self.settings.show_edges = !self.settings.show_edges;
            }
            if i.key_pressed(egui::Key::C) {
                self.settings.columns = !self.settings.columns;
            }
        });
        let save = ctx.input(|i| i.modifiers.command && i.key_pressed(egui::Key::S));
        if save {
            self.save_figure_dialog();
        }
        // Files dropped onto the window open as a scene.
        let dropped: Vec<PathBuf> = ctx.input(|i| {
            i.raw
                .dropped_files
                .iter()
                .map(|f| f.path().to_path_buf())
                .filter(|p| !p.as_os_str().is_empty())
                .collect()
        });
        if let Some(p) = dropped.into_iter().next() {
            self.open_path(p);
        }
    }

    /// Times the frame the benchmark drove; at the end prints the report and closes.
    fn bench_frame(&mut self, ctx: &egui::Context, cpu_s: Option<f32>) {
        self.frames_since_result = self.frames_since_result.saturating_add(1);
        let Some(b) = self.bench.as_mut() else { return };
        if b.done {
            return;
        }
        ctx.request_repaint();
        let Some(phase) = self.bench_phase else {
            return;
        };
        if !b.tick(phase, cpu_s) {
            return;
        }
        b.done = true;
        let views = self.cells().0.len();
        let (w, h) = self
            .loaded
            .as_ref()
            .map_or((0, 0), |l| (l.info.width, l.info.height));
        let adapter = self
            .render_state
            .as_ref()
            .map_or("no wgpu".to_string(), |r| r.adapter.get_info().name);
        let what = format!(
            "{} colours ({}), {views} views of {w}×{h}",
            if self.gpu { "GPU" } else { "CPU" },
            adapter
        );
        let Some(b) = self.bench.as_ref() else { return };
        let rows = b.report(&what);
        println!(
            "| setting | phase | frames | median ms | p95 ms | max ms | fps (median) | app CPU ms (median) |"
        );
        println!("|---|---|---|---|---|---|---|---|");
        print!("{rows}");
        if let Some(p) = b.out() {
            if let Err(e) = write_atomic(p, rows.as_bytes()) {
                eprintln!("bench: {e}");
            }
        }
        ctx.send_viewport_cmd(egui::ViewportCommand::Close);
    }

    /// `--figure`: exports the grid once the results show, then closes the window.
    fn maybe_figure(&mut self, ctx: &egui::Context) {
        if self.figure_out.is_none() {
            return;
        }
        if !self.has_result() || self.frames_since_result < 2 {
            ctx.request_repaint();
            return;
        }
        if let Some(p) = self.figure_out.take() {
            match self.export_figure(&p) {
                Ok(()) => println!("wrote {}", p.display()),
                Err(e) => eprintln!("figure: {e}"),
            }
            ctx.send_viewport_cmd(egui::ViewportCommand::Close);
        }
    }

    fn maybe_screenshot(&mut self, ctx: &egui::Context) {
        let Some(path) = self.screenshot.clone() else {
            return;
        };
        if !self.has_result() {
            ctx.request_repaint();
            return;
        }
        if self.frames_since_result == 5 {
            let c = ctx.clone();
            ctx.request_screenshot(move |img| {
                let [w, h] = img.size;
                let rgb: Vec<u8> = img
                    .pixels
                    .iter()
                    .flat_map(|p| [p.r(), p.g(), p.b()])
                    .collect();
                if let Some(buf) = RgbImage::from_raw(w as u32, h as u32, rgb) {
                    if let Err(e) = write_png(&path, &buf) {
                        eprintln!("screenshot: {e}");
                    }
                }
                c.send_viewport_cmd(egui::ViewportCommand::Close);
            });
        }
        ctx.request_repaint();
    }
}

/// The (row, column) of the best value of each error metric column within each region (the
/// table's third column): the lowest Avg, >1 %, >3 %, D1 % and RMSE; coverage is not ranked.
pub fn best_cells(t: &Table) -> HashSet<(usize, usize)> {
    let mut best = HashSet::new();
    let regions: HashSet<&str> = t
        .rows
        .iter()
        .filter_map(|r| r.get(2))
        .map(|s| s.as_str())
        .collect();
    for region in regions {
        for j in 4..t.header.len() {
            let vals: Vec<(usize, f64)> = t
                .rows
                .iter()
                .enumerate()
                .filter(|(_, r)| r.get(2).map(|s| s.as_str()) == Some(region))
                .filter_map(|(i, r)| r.get(j)?.parse::<f64>().ok().map(|v| (i, v)))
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

/// One colour per method in every plot (the matcher alone: `None`).
fn method_colour(k: Option<ExpansionKind>) -> Color32 {
    match k {
        None => Color32::from_gray(200),
        Some(ExpansionKind::None) => Color32::from_rgb(150, 150, 150),
        Some(ExpansionKind::Nearest) => Color32::from_rgb(255, 160, 40),
        Some(ExpansionKind::Adhoc) => Color32::from_rgb(80, 150, 255),
        Some(ExpansionKind::Slic) => Color32::from_rgb(90, 210, 110),
        Some(ExpansionKind::S3) => Color32::from_rgb(240, 70, 90),
    }
}

fn sample_text(s: crate::signal::SampleSpec) -> String {
    match s {
        crate::signal::SampleSpec::Uniform(f) => format!("uniform:{f}"),
        crate::signal::SampleSpec::Lines(n) => format!("lines:{n}"),
        crate::signal::SampleSpec::Radar(n) => format!("radar:{n}"),
    }
}

/// (C, |G_exp − GT|) of the expanded pixels in the edge band, at most 5000 (every k-th).
fn edge_scatter(l: &Loaded, run: &RunOutput) -> Vec<[f64; 2]> {
    let (Some(gt), Some(r)) = (l.scene.gt.as_ref(), l.regions.as_ref()) else {
        return Vec::new();
    };
    let (v, c) = (&run.expansion.value, &run.expansion.confidence);
    let idx: Vec<usize> = (0..gt.len())
        .filter(|&i| {
            r.edges[i] && l.sparse_map.data[i].is_nan() && c.data[i] > 0.0 && !v.data[i].is_nan()
        })
        .collect();
    let step = idx.len().div_ceil(5000).max(1);
    idx.iter()
        .step_by(step)
        .map(|&i| [c.data[i] as f64, (v.data[i] - gt.data[i]).abs() as f64])
        .collect()
}

/// The left image's intensity edges: central-difference gradient magnitude of the luma above
/// 40 (of 255), as a mask (non-zero = edge).
fn image_edges(img: &RgbImage) -> RgbImage {
    let (w, h) = img.dimensions();
    let luma = |x: u32, y: u32| {
        let p = img.get_pixel(x.min(w - 1), y.min(h - 1)).0;
        0.299 * p[0] as f32 + 0.587 * p[1] as f32 + 0.114 * p[2] as f32
    };
    RgbImage::from_fn(w, h, |x, y| {
        let gx = luma(x + 1, y) - luma(x.saturating_sub(1), y);
        let gy = luma(x, y + 1) - luma(x, y.saturating_sub(1));
        let e = (gx * gx + gy * gy).sqrt() / 2.0 > 40.0;
        image::Rgb(if e { [255, 255, 255] } else { [0, 0, 0] })
    })
}

fn overlay_texture(ctx: &egui::Context, mask: &RgbImage, colour: Color32) -> TextureHandle {
    let pixels: Vec<Color32> = mask
        .pixels()
        .map(|p| {
            if p.0[0] > 0 {
                colour
            } else {
                Color32::TRANSPARENT
            }
        })
        .collect();
    let ci = egui::ColorImage::new([mask.width() as usize, mask.height() as usize], pixels);
    ctx.load_texture("edges", ci, egui::TextureOptions::NEAREST)
}

impl eframe::App for App {
    fn ui(&mut self, ui: &mut egui::Ui, frame: &mut eframe::Frame) {
        let ctx = ui.ctx().clone();
        self.receive();
        self.receive_recording();
        self.sync_requests();
        self.ensure_views(&ctx);
        self.shortcuts(&ctx);
        egui::Panel::top("top").show(ui, |ui| self.top_ui(ui));
        egui::Panel::left("side")
            .resizable(true)
            .default_size(270.0)
            .show(ui, |ui| {
                egui::ScrollArea::vertical().show(ui, |ui| self.side_ui(ui));
            });
        egui::Panel::bottom("bottom")
            .resizable(true)
            .default_size(250.0)
            .show(ui, |ui| self.bottom_ui(ui));
        egui::CentralPanel::default().show(ui, |ui| self.grid_ui(ui));
        self.sweep_window(&ctx);
        if !self.wanted().is_empty() || self.activity().is_some() {
            ctx.request_repaint_after(std::time::Duration::from_millis(100));
        }
        self.maybe_screenshot(&ctx);
        self.maybe_figure(&ctx);
        self.bench_frame(&ctx, frame.info().cpu_usage);
    }

    fn raw_input_hook(&mut self, _ctx: &egui::Context, raw: &mut egui::RawInput) {
        let ready = self.has_result() && self.frames_since_result >= 10;
        self.bench_phase = None;
        if let Some(b) = self.bench.as_mut().filter(|b| !b.done && ready) {
            let phase = b.drive(self.grid_rect, raw);
            if phase == bench::Phase::Pan && self.settings.transform.zoom < 4.0 {
                self.settings.transform.zoom = 4.0;
            }
            if phase == bench::Phase::Range {
                if let Some(l) = &self.loaded {
                    self.range = Some(b.range_for(l.display_range));
                }
            }
            self.bench_phase = Some(phase);
        }
    }

    fn save(&mut self, storage: &mut dyn eframe::Storage) {
        eframe::set_value(storage, eframe::APP_KEY, &self.settings);
    }
}

/// The training record of an S³ model (`None` = the built-in one), shown when the pointer
/// rests on its name: the same `superdense.*` keys `metrics.json` reports. The model is loaded
/// through the process-wide cache the runs use, so this parses a file once.
fn model_record_ui(ui: &mut egui::Ui, model: Option<&std::path::Path>) {
    ui.set_max_width(560.0);
    match crate::expand::s3::S3Model::load(model) {
        Ok(m) => {
            ui.strong(&m.name);
            let record = crate::pipeline::S3ModelRecord::of(&m);
            egui::Grid::new("s3-model-record")
                .num_columns(2)
                .show(ui, |ui| {
                    for (k, v) in &record.metadata {
                        ui.label(k.trim_start_matches("superdense."));
                        ui.add(egui::Label::new(v).wrap());
                        ui.end_row();
                    }
                });
        }
        Err(e) => {
            ui.colored_label(Color32::from_rgb(230, 80, 80), e.to_string());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_best_value_of_each_metric_is_found_per_region() {
        let row = |m: &str, region: &str, avg: &str, b3: &str| {
            [m, "output", region, "100.0", avg, b3]
                .map(String::from)
                .to_vec()
        };
        let t = Table {
            header: ["method", "guidance", "region", "coverage %", "Avg", ">3 %"]
                .map(String::from)
                .to_vec(),
            rows: vec![
                row("adhoc", "all", "0.55", "3.64"),
                row("s3", "all", "0.62", "2.73"),
                row("adhoc", "edges", "2.20", "–"),
                row("s3", "edges", "2.89", "15.86"),
            ],
        };
        let best = best_cells(&t);
        // all: adhoc's Avg, s3's bad-3; edges: adhoc's Avg only (one bad-3 value: not ranked).
        let want: HashSet<(usize, usize)> = [(0, 4), (1, 5), (2, 4)].into_iter().collect();
        assert_eq!(best, want);
    }

    #[test]
    fn image_edges_mark_a_step_and_not_a_flat_area() {
        let img = RgbImage::from_fn(20, 10, |x, _| {
            image::Rgb(if x < 10 { [0, 0, 0] } else { [200, 200, 200] })
        });
        let e = image_edges(&img);
        assert!(e.get_pixel(10, 5).0[0] > 0 && e.get_pixel(9, 5).0[0] > 0);
        assert_eq!(e.get_pixel(3, 5).0[0], 0);
        assert_eq!(e.get_pixel(16, 5).0[0], 0);
    }
}
