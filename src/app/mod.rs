//! The inspection app (feature `gui`): a thin door onto the library. The UI only holds view
//! state (zoom, pan, hovered pixel, ranges, selections); every computation runs on the
//! [`worker`] thread and arrives as a finished result, cached so switching back is instant.

pub mod view;
pub mod worker;

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::Arc;

use eframe::egui::{self, Color32, RichText, TextureHandle, Vec2};
use image::RgbImage;
use serde::{Deserialize, Serialize};

use crate::expand::{ExpandParams, ExpansionKind};
use crate::export::{colormap, figure, table::Table, write_atomic, write_png};
use crate::guide::GuidanceKind;
use crate::metrics::MetricSet;
use crate::pipeline::{RunOutput, Slices};
use crate::Map;
use view::{colorbar_ui, map_view_ui, texture, Transform, ViewKind};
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
        }
    }
}

/// How the app starts.
pub struct LaunchOptions {
    pub load: LoadSpec,
    /// Save a screenshot of the window here once the first result shows, then quit.
    pub screenshot: Option<PathBuf>,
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
    eframe::run_native(
        "superdense",
        native,
        Box::new(move |cc| Ok(Box::new(App::new(cc, opts)))),
    )
}

/// The pictures of one run, colour-mapped once per range.
struct RunTextures {
    range: (f32, f32),
    expanded: TextureHandle,
    confidence: TextureHandle,
    output: TextureHandle,
    error: Option<TextureHandle>,
    /// (C, |G_exp − GT|) of expanded pixels in the GT edge band (source points excluded),
    /// subsampled to at most 5000 points.
    scatter: Vec<[f64; 2]>,
}

struct SceneTextures {
    range: (f32, f32),
    sparse: TextureHandle,
    gt: Option<TextureHandle>,
    base: Option<TextureHandle>,
    edges: Option<TextureHandle>,
}

pub struct App {
    pub settings: Settings,
    worker: Worker,
    load: LoadSpec,
    loaded: Option<Box<Loaded>>,
    error: Option<String>,
    cache: HashMap<String, Arc<RunOutput>>,
    run_tex: HashMap<String, RunTextures>,
    scene_tex: Option<SceneTextures>,
    requested: Option<String>,
    /// A selection whose computation the user cancelled.
    cancelled: Option<String>,
    range: Option<(f32, f32)>,
    hover: Option<(usize, usize)>,
    slices: Option<Box<Slices>>,
    /// The x–d image of the clicked row: (volume index, aggregated, texture).
    slice_tex: Option<(usize, bool, TextureHandle)>,
    sample_text: String,
    screenshot: Option<PathBuf>,
    frames_since_result: u32,
    status_line: String,
    /// A rerun recording being built or sent (3D button): its outcome arrives here.
    recording: Option<std::sync::mpsc::Receiver<Result<String, String>>>,
}

impl App {
    pub fn new(cc: &eframe::CreationContext<'_>, opts: LaunchOptions) -> App {
        let settings: Settings = cc
            .storage
            .and_then(|s| eframe::get_value(s, eframe::APP_KEY))
            .unwrap_or_default();
        let ctx = cc.egui_ctx.clone();
        let worker = Worker::spawn(move || ctx.request_repaint());
        worker.send(Request::Load(Box::new(opts.load.clone())));
        let sample_text = opts.load.sample.map(sample_text).unwrap_or_default();
        App {
            settings,
            worker,
            load: opts.load,
            loaded: None,
            error: None,
            cache: HashMap::new(),
            run_tex: HashMap::new(),
            scene_tex: None,
            requested: None,
            cancelled: None,
            range: None,
            hover: None,
            slices: None,
            slice_tex: None,
            sample_text,
            screenshot: opts.screenshot,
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

    /// The run for the current selection, if computed.
    fn current(&self) -> Option<&Arc<RunOutput>> {
        self.cache.get(&self.key().id())
    }

    /// True once the scene is loaded and the current selection's result has arrived.
    pub fn has_result(&self) -> bool {
        self.loaded.is_some() && self.current().is_some()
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
                    self.run_tex.clear();
                    self.scene_tex = None;
                    self.slices = None;
                    self.requested = None;
                    self.error = None;
                }
                Response::Failed(e) => {
                    self.error = Some(e);
                    self.requested = None;
                }
                Response::Run {
                    generation,
                    key,
                    output,
                } => {
                    let cancelled = self.cancelled.as_deref() == Some(&key.id());
                    if !cancelled
                        && self
                            .loaded
                            .as_ref()
                            .is_some_and(|l| l.generation == generation)
                    {
                        self.cache.insert(key.id(), Arc::new(*output));
                        self.frames_since_result = 0;
                    }
                    if self.requested.as_deref() == Some(&key.id()) {
                        self.requested = None;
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

    /// Asks the worker for the current selection unless it is cached or already asked for.
    fn request_current(&mut self) {
        if self.loaded.is_none() {
            return;
        }
        let key = self.key();
        let id = key.id();
        if self.cache.contains_key(&id)
            || self.requested.as_deref() == Some(&id)
            || self.cancelled.as_deref() == Some(&id)
        {
            return;
        }
        self.cancelled = None;
        self.requested = Some(id);
        self.worker.send(Request::Run(key));
    }

    fn ensure_textures(&mut self, ctx: &egui::Context) {
        let (Some(l), Some(range)) = (&self.loaded, self.range) else {
            return;
        };
        let (lo, hi) = range;
        if self.scene_tex.as_ref().is_none_or(|t| t.range != range) {
            let edges = l.regions.as_ref().map(|r| {
                let img = RgbImage::from_fn(l.info.width as u32, l.info.height as u32, |x, y| {
                    let e = r.edges[y as usize * l.info.width + x as usize];
                    image::Rgb(if e { [255, 0, 255] } else { [0, 0, 0] })
                });
                overlay_texture(ctx, &img)
            });
            self.scene_tex = Some(SceneTextures {
                range,
                sparse: texture(
                    ctx,
                    "sparse",
                    &figure::render_sparse_over(&l.scene.left, &l.signal, lo, hi),
                ),
                gt: l
                    .scene
                    .gt
                    .as_ref()
                    .map(|g| texture(ctx, "gt", &figure::render_values(g, lo, hi))),
                base: l
                    .base
                    .as_ref()
                    .map(|(b, _)| texture(ctx, "base", &figure::render_values(b, lo, hi))),
                edges,
            });
        }
        let id = self.key().id();
        if let Some(run) = self.cache.get(&id) {
            if self.run_tex.get(&id).is_none_or(|t| t.range != range) {
                let t = RunTextures {
                    range,
                    expanded: texture(
                        ctx,
                        "expanded",
                        &figure::render_values(&run.expansion.value, lo, hi),
                    ),
                    confidence: texture(
                        ctx,
                        "confidence",
                        &figure::render_confidence(&run.expansion.confidence),
                    ),
                    output: texture(ctx, "output", &figure::render_values(&run.output, lo, hi)),
                    error: l
                        .scene
                        .gt
                        .as_ref()
                        .map(|g| texture(ctx, "error", &figure::render_error(&run.output, g))),
                    scatter: edge_scatter(l, run),
                };
                self.run_tex.insert(id, t);
            }
        }
    }

    fn view_texture(&self, kind: ViewKind) -> Option<&TextureHandle> {
        let st = self.scene_tex.as_ref()?;
        let rt = self.run_tex.get(&self.key().id());
        match kind {
            ViewKind::Sparse => Some(&st.sparse),
            ViewKind::Gt => st.gt.as_ref(),
            ViewKind::Base => st.base.as_ref(),
            ViewKind::Expanded => rt.map(|t| &t.expanded),
            ViewKind::Confidence => rt.map(|t| &t.confidence),
            ViewKind::Output => rt.map(|t| &t.output),
            ViewKind::Error => rt.and_then(|t| t.error.as_ref()),
        }
    }

    /// Every map's value at a pixel, for the readout.
    pub fn readout(&self, x: usize, y: usize) -> Vec<(&'static str, Option<f32>)> {
        let Some(l) = &self.loaded else {
            return Vec::new();
        };
        let at = |m: Option<&Map>| m.map(|m| m.get(x, y)).filter(|v| !v.is_nan());
        let run = self.current();
        let gt = at(l.scene.gt.as_ref());
        let out = at(run.map(|r| &r.output));
        vec![
            ("GT", gt),
            ("sparse", at(Some(&l.sparse_map))),
            ("G_exp", at(run.map(|r| &r.expansion.value))),
            ("C", run.map(|r| r.expansion.confidence.get(x, y))),
            ("D", at(l.base.as_ref().map(|(b, _)| b))),
            ("D_out", out),
            ("|error|", gt.zip(out).map(|(g, o)| (o - g).abs())),
        ]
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
            let status = self.worker.status.lock().ok().and_then(|g| g.clone());
            if let Some(s) = status {
                ui.separator();
                ui.spinner();
                ui.label(s);
                if ui
                    .button("Cancel")
                    .on_hover_text("Discard the running result")
                    .clicked()
                {
                    // The core cannot stop mid-computation: the result is dropped when it
                    // arrives, and this selection is not asked for again until it changes.
                    self.cancelled = self.requested.take();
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
                        .map_or("built-in s3-b8".to_string(), |m| {
                            m.file_name()
                                .map_or(m.display().to_string(), |f| f.to_string_lossy().into())
                        });
                ui.label(format!("model: {name}"));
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
                ui.add(egui::DragValue::new(lo).speed(0.1));
                ui.add(egui::DragValue::new(hi).speed(0.1));
            });
            if ui.small_button("reset range").clicked() {
                self.range = Some(l.display_range);
            }
        }
        if let Some((lo, hi)) = self.range {
            colorbar_ui(ui, "values", lo, hi, |v| colormap::turbo(v, lo, hi));
            colorbar_ui(ui, "C", 0.0, 1.0, colormap::confidence);
        }
        ui.checkbox(
            &mut self.settings.show_edges,
            "overlay GT depth edges (edges region)",
        );
        ui.collapsing("views", |ui| {
            for k in ViewKind::ALL {
                let mut on = self.settings.views.contains(&k);
                if ui.checkbox(&mut on, k.title()).changed() {
                    if on {
                        self.settings.views.push(k);
                    } else {
                        self.settings.views.retain(|v| *v != k);
                    }
                }
            }
        });
        if ui.button("reset zoom (R)").clicked() {
            self.settings.transform = Transform::default();
        }
        ui.separator();
        ui.heading("Export");
        if ui.button("grid as PNG… (Ctrl+S)").clicked() {
            if let Some(p) = rfd::FileDialog::new()
                .set_file_name("superdense_grid.png")
                .save_file()
            {
                self.report_export(self.export_grid(&p), &p);
            }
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
        let mut load = self
            .loaded
            .as_ref()
            .map(|l| l.spec.clone())
            .unwrap_or_else(|| self.load.clone());
        load.sample = sample;
        load.seed = self.load.seed;
        self.worker.send(Request::Load(Box::new(load)));
    }

    fn report_export(&mut self, r: crate::Result<()>, p: &std::path::Path) {
        match r {
            Ok(()) => self.status_line = format!("exported {}", p.display()),
            Err(e) => self.error = Some(e.to_string()),
        }
    }

    /// The current grid at native resolution, views side by side (3 per row).
    pub fn export_grid(&self, path: &std::path::Path) -> crate::Result<()> {
        let Some(l) = &self.loaded else {
            return Err(crate::Error::input("export", "no scene loaded"));
        };
        let (lo, hi) = self.range.unwrap_or(l.display_range);
        let run = self.current();
        let pictures: Vec<RgbImage> = self
            .settings
            .views
            .iter()
            .filter_map(|k| match k {
                ViewKind::Sparse => {
                    Some(figure::render_sparse_over(&l.scene.left, &l.signal, lo, hi))
                }
                ViewKind::Gt => l
                    .scene
                    .gt
                    .as_ref()
                    .map(|g| figure::render_values(g, lo, hi)),
                ViewKind::Base => l
                    .base
                    .as_ref()
                    .map(|(b, _)| figure::render_values(b, lo, hi)),
                ViewKind::Expanded => {
                    run.map(|r| figure::render_values(&r.expansion.value, lo, hi))
                }
                ViewKind::Confidence => {
                    run.map(|r| figure::render_confidence(&r.expansion.confidence))
                }
                ViewKind::Output => run.map(|r| figure::render_values(&r.output, lo, hi)),
                ViewKind::Error => run
                    .zip(l.scene.gt.as_ref())
                    .map(|(r, g)| figure::render_error(&r.output, g)),
            })
            .collect();
        if pictures.is_empty() {
            return Err(crate::Error::input("export", "no view to export"));
        }
        let (w, h) = (l.info.width as u32, l.info.height as u32);
        let cols = pictures.len().min(3) as u32;
        let rows = (pictures.len() as u32).div_ceil(cols);
        let mut out = RgbImage::from_pixel(
            cols * w + (cols - 1) * 8,
            rows * h + (rows - 1) * 8,
            image::Rgb([255, 255, 255]),
        );
        for (i, p) in pictures.iter().enumerate() {
            let (c, r) = (i as u32 % cols, i as u32 / cols);
            image::imageops::replace(&mut out, p, (c * (w + 8)) as i64, (r * (h + 8)) as i64);
        }
        write_png(path, &out)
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
                ui.set_width(200.0);
                ui.strong("readout");
                match self.hover.or(self.slices.as_ref().map(|s| (s.x, s.row))) {
                    Some((x, y)) => {
                        ui.monospace(format!("x {x:>5}  y {y:>5}"));
                        let unit = self.loaded.as_ref().map(|l| l.info.unit).unwrap_or("");
                        for (name, v) in self.readout(x, y) {
                            let v = v.map(|v| format!("{v:.3}")).unwrap_or_else(|| "–".into());
                            let u = if name == "C" { "" } else { unit };
                            ui.monospace(format!("{name:<8} {v:>9} {u}"));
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
                                for r in &t.rows {
                                    for c in r {
                                        ui.label(c);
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

    /// Confidence against error in the GT edge band: where the expansion is sure, is it right?
    fn scatter_ui(&mut self, ui: &mut egui::Ui) {
        ui.strong("confidence vs |error| (edge band)");
        let Some(t) = self.run_tex.get(&self.key().id()) else {
            ui.label("needs a computed run and a GT");
            return;
        };
        let unit = self.loaded.as_ref().map(|l| l.info.unit).unwrap_or("");
        ui.label(format!(
            "{} expanded pixels near GT depth edges",
            t.scatter.len()
        ));
        let pts = t.scatter.clone();
        egui_plot::Plot::new("scatter")
            .height(180.0)
            .x_axis_label("C")
            .y_axis_label(format!("|G_exp − GT| ({unit})"))
            .include_x(0.0)
            .include_x(1.0)
            .include_y(0.0)
            .show(ui, |p| {
                p.points(egui_plot::Points::new(self.settings.expansion.as_str(), pts).radius(1.0));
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

    fn grid_ui(&mut self, ui: &mut egui::Ui) {
        let Some(l) = &self.loaded else {
            ui.centered_and_justified(|ui| {
                ui.spinner();
            });
            return;
        };
        let (w, h) = (l.info.width, l.info.height);
        let views = self.settings.views.clone();
        let n = views.len().max(1);
        let cols = if n <= 3 { n } else { n.div_ceil(2) };
        let rows = n.div_ceil(cols);
        let avail = ui.available_size();
        let cell = Vec2::new(avail.x / cols as f32 - 6.0, avail.y / rows as f32 - 6.0);
        let mut tf = self.settings.transform;
        let cross = self.hover;
        let mut hovered = None;
        let mut clicked = None;
        let overlay = if self.settings.show_edges {
            self.scene_tex.as_ref().and_then(|t| t.edges.clone())
        } else {
            None
        };
        egui::Grid::new("views")
            .spacing(Vec2::splat(6.0))
            .show(ui, |ui| {
                for (i, k) in views.iter().enumerate() {
                    let ev = map_view_ui(
                        ui,
                        self.view_texture(*k),
                        overlay.as_ref(),
                        k.title(),
                        cell,
                        (w, h),
                        &mut tf,
                        cross,
                    );
                    hovered = hovered.or(ev.hovered);
                    clicked = clicked.or(ev.clicked);
                    if (i + 1) % cols == 0 {
                        ui.end_row();
                    }
                }
            });
        self.settings.transform = tf;
        self.hover = hovered;
        if let Some((x, y)) = clicked {
            if l.info.has_right {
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
        });
        let save = ctx.input(|i| i.modifiers.command && i.key_pressed(egui::Key::S));
        if save {
            if let Some(p) = rfd::FileDialog::new()
                .set_file_name("superdense_grid.png")
                .save_file()
            {
                self.report_export(self.export_grid(&p), &p);
            }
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

    fn maybe_screenshot(&mut self, ctx: &egui::Context) {
        let Some(path) = self.screenshot.clone() else {
            return;
        };
        if self.current().is_none() {
            ctx.request_repaint();
            return;
        }
        self.frames_since_result += 1;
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

fn overlay_texture(ctx: &egui::Context, mask: &RgbImage) -> TextureHandle {
    let pixels: Vec<Color32> = mask
        .pixels()
        .map(|p| {
            if p.0[0] > 0 {
                Color32::from_rgba_unmultiplied(255, 0, 255, 150)
            } else {
                Color32::TRANSPARENT
            }
        })
        .collect();
    let ci = egui::ColorImage::new([mask.width() as usize, mask.height() as usize], pixels);
    ctx.load_texture("edges", ci, egui::TextureOptions::NEAREST)
}

impl eframe::App for App {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        let ctx = ui.ctx().clone();
        self.receive();
        self.receive_recording();
        self.request_current();
        self.ensure_textures(&ctx);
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
        if self.requested.is_some() {
            ctx.request_repaint_after(std::time::Duration::from_millis(100));
        }
        self.maybe_screenshot(&ctx);
    }

    fn save(&mut self, storage: &mut dyn eframe::Storage) {
        eframe::set_value(storage, eframe::APP_KEY, &self.settings);
    }
}
