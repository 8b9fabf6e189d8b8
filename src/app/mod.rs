//! The inspection app (feature `gui`): a thin door onto the library.
//!
//! - [`state`] (with [`settings`] and [`queries`]): the app's state with no egui type, changed
//!   only through [`settings::Command`]s
//!   applied in one place; every computation runs on the [`worker`] thread and arrives as a
//!   finished result, cached so switching back is instant.
//! - [`panels`] (top bar, side panel, bottom panel), [`grid`] (the views) and [`plots`] draw
//!   the state and emit commands; [`view`] is one map view, [`gpu`] its colour mapping.
//! - This file: the window, its frame loop, shortcuts and the `--screenshot` / `--figure` /
//!   `--bench-frames` hooks.

pub mod bench;
pub mod browser;
pub mod dataset;
pub mod dialogs;
pub mod files;
pub mod gpu;
pub mod grid;
pub mod inspector;
pub mod marks;
pub mod panels;
pub mod plots;
pub mod queries;
pub mod settings;
pub mod state;
pub mod view;
pub mod worker;

use std::path::PathBuf;
use std::sync::Arc;

use eframe::egui::{self, Color32};
use image::RgbImage;

use crate::expand::{self, ExpandConfig, ExpansionId};
use crate::export::{write_atomic, write_png};
use crate::guide::GuidanceId;
pub use state::{AppState, Command, Settings, Transform};
use worker::LoadSpec;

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
#[derive(Debug)]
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
    /// The methods of the columns (`None`: the last session's).
    pub column_methods: Option<Vec<ExpansionId>>,
    /// Export the grid as a figure here once the results show, then quit.
    pub figure: Option<PathBuf>,
    /// Start with this expansion, guidance and expansion settings (each `None`: the last
    /// session's).
    pub expansion: Option<ExpansionId>,
    pub guidance: Option<GuidanceId>,
    pub expand: Option<ExpandConfig>,
    /// Open this dataset (folder, manifest or `eval` output) in the browser.
    pub dataset: Option<PathBuf>,
    /// Open the contribution inspector at this pixel once the scene loads.
    pub inspect: Option<(usize, usize)>,
    /// Open the confidence-analysis panel.
    pub confidence: bool,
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
            column_methods: None,
            figure: None,
            expansion: None,
            guidance: None,
            dataset: None,
            inspect: None,
            confidence: false,
            expand: None,
        }
    }

    /// The settings the app starts with: `stored` (the last session's) with what these
    /// options choose.
    pub fn settings(&self, stored: Option<Settings>) -> Settings {
        let mut s = stored.map(Settings::sanitized).unwrap_or_default();
        if self.columns {
            s.columns = true;
        }
        if let Some(m) = &self.column_methods {
            s.column_methods = m.clone();
        }
        if let Some(e) = self.expansion {
            s.expansion = e;
        }
        if let Some(g) = self.guidance {
            s.guidance = g;
        }
        if let Some(p) = &self.expand {
            s.params = p.clone();
        }
        s
    }
}

/// Opens the window.
pub fn launch(opts: LaunchOptions) -> eframe::Result<()> {
    let mut native = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_inner_size([1600.0, 1000.0])
            .with_title("superdense"),
        renderer: eframe::Renderer::Wgpu,
        ..Default::default()
    };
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

/// The window: the state, and what only drawing needs (textures, the GPU path, hooks).
pub struct App {
    state: AppState,
    grid: grid::Grid,
    thumbs: inspector::Thumbs,
    /// Maps are coloured on the GPU (a wgpu render state exists).
    gpu: bool,
    render_state: Option<eframe::egui_wgpu::RenderState>,
    bench: Option<bench::FrameBench>,
    /// The phase the benchmark drove this frame.
    bench_phase: Option<bench::Phase>,
    screenshot: Option<PathBuf>,
    figure_out: Option<PathBuf>,
    frames_since_result: u32,
    /// Commands emitted while drawing this frame, applied at its end.
    commands: Vec<Command>,
    /// `--inspect X,Y`: clicked once the scene loads.
    pending_inspect: Option<(usize, usize)>,
    dialogs: dialogs::Dialogs,
    /// Repaints the window (a native dialog's thread calls it when the user has chosen).
    wake: Arc<dyn Fn() + Send + Sync>,
}

impl App {
    pub fn new(cc: &eframe::CreationContext<'_>, opts: LaunchOptions) -> App {
        let stored: Option<Settings> = cc
            .storage
            .and_then(|s| eframe::get_value(s, eframe::APP_KEY));
        let settings = opts.settings(stored);
        add_symbol_font(&cc.egui_ctx);
        let ctx = cc.egui_ctx.clone();
        let rs = cc.wgpu_render_state.as_ref();
        let software =
            rs.is_some_and(|r| r.adapter.get_info().device_type == eframe::wgpu::DeviceType::Cpu);
        let gpu = match opts.colours {
            Colours::Gpu => gpu::install(rs),
            Colours::Auto if !software => gpu::install(rs),
            _ => false,
        };
        let mut state = AppState::new(
            settings,
            opts.load.clone(),
            Arc::new(move || ctx.request_repaint()),
        );
        if let Some(d) = &opts.dataset {
            state.apply(Command::OpenDataset(d.clone()));
        }
        if opts.confidence {
            state.apply(Command::ShowConfidence(true));
        }
        App {
            state,
            grid: grid::Grid::default(),
            thumbs: inspector::Thumbs::default(),
            gpu,
            render_state: cc.wgpu_render_state.clone(),
            bench: opts.bench.map(|(n, out)| bench::FrameBench::new(n, out)),
            bench_phase: None,
            screenshot: opts.screenshot,
            figure_out: opts.figure,
            frames_since_result: 0,
            commands: Vec::new(),
            pending_inspect: opts.inspect,
            dialogs: dialogs::Dialogs::default(),
            wake: {
                let c = cc.egui_ctx.clone();
                Arc::new(move || c.request_repaint())
            },
        }
    }

    /// The window's file dialogs (tests drive the in-window browser through it).
    pub fn dialogs(&mut self) -> &mut dialogs::Dialogs {
        &mut self.dialogs
    }

    /// Opens the dialogs asked for, draws the open one and applies what it produced.
    fn run_dialogs(&mut self, ctx: &egui::Context) {
        for a in self.state.take_asks() {
            let wake = self.wake.clone();
            if let Some(note) = self.dialogs.ask(a, move || wake()) {
                self.state.apply(Command::Note(note));
            }
        }
        let outcome = self.dialogs.show(ctx);
        if let Some(note) = outcome.note {
            self.state.apply(Command::Note(note));
        }
        for (then, p) in outcome.picked {
            self.state.apply(Command::picked(then, p));
        }
    }

    /// The state (what the window shows).
    pub fn state(&self) -> &AppState {
        &self.state
    }

    /// Applies a command as a user's action would.
    pub fn apply(&mut self, c: Command) {
        self.state.apply(c);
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

    /// Applies the commands emitted so far this frame, in order.
    fn flush(&mut self) {
        for c in std::mem::take(&mut self.commands) {
            self.state.apply(c);
        }
    }

    fn shortcuts(&mut self, ctx: &egui::Context) {
        if ctx.egui_wants_keyboard_input() {
            return;
        }
        let mut s = self.state.settings.clone();
        ctx.input(|i| {
            if i.key_pressed(egui::Key::R) {
                s.transform = Transform::default();
            }
            // Each method's own key, as it declares it.
            for &id in expand::all() {
                let key = id
                    .info()
                    .key
                    .and_then(|c| egui::Key::from_name(&c.to_string()));
                if key.is_some_and(|k| i.key_pressed(k)) {
                    s.expansion = id;
                }
            }
            if i.key_pressed(egui::Key::E) {
                s.show_edges = !s.show_edges;
            }
            if i.key_pressed(egui::Key::C) {
                s.columns = !s.columns;
            }
        });
        if s != self.state.settings {
            self.commands.push(Command::Settings(Box::new(s)));
        }
        let save = ctx.input(|i| i.modifiers.command && i.key_pressed(egui::Key::S));
        if save {
            self.commands.push(panels::ask_figure());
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
            self.commands.push(Command::OpenPath(p));
        }
    }

    /// Times the frame the benchmark drove; at the end prints the report and closes.
    fn bench_frame(&mut self, ctx: &egui::Context, cpu_s: Option<f32>) {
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
        let views = self.state.cells().0.len();
        let (w, h) = self
            .state
            .loaded()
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
        if !self.state.has_result() || self.frames_since_result < 2 {
            ctx.request_repaint();
            return;
        }
        if let Some(p) = self.figure_out.take() {
            match self.state.export_figure(&p) {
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
        let inspecting = self.pending_inspect.is_some()
            || self.state.inspection().is_some_and(|i| i.items.is_empty());
        if !self.state.has_result() || inspecting {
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

/// The few symbols egui 0.37's default fonts lack and the in-window file browser (egui_file)
/// draws: folder, file, floppy, up and refresh. A subset of Symbola (George Douros, "free for
/// any use"; assets/fonts/LICENSE-Symbola.txt), 3 KiB, as every family's last fallback.
fn add_symbol_font(ctx: &egui::Context) {
    use egui::epaint::text::{FontInsert, FontPriority, InsertFontFamily};
    let data = egui::FontData::from_static(include_bytes!("../../assets/fonts/symbola-subset.ttf"));
    let families = [egui::FontFamily::Proportional, egui::FontFamily::Monospace]
        .into_iter()
        .map(|family| InsertFontFamily {
            family,
            priority: FontPriority::Lowest,
        })
        .collect();
    ctx.add_font(FontInsert::new("symbola-subset", data, families));
}

/// One colour per method in every plot (the matcher alone: `None`), as the method declares it.
pub fn method_colour(k: Option<ExpansionId>) -> Color32 {
    match k {
        None => Color32::from_gray(200),
        Some(k) => {
            let [r, g, b] = k.info().colour;
            Color32::from_rgb(r, g, b)
        }
    }
}

impl eframe::App for App {
    fn ui(&mut self, ui: &mut egui::Ui, frame: &mut eframe::Frame) {
        let ctx = ui.ctx().clone();
        if self.state.receive() {
            self.frames_since_result = 0;
        }
        self.frames_since_result = self.frames_since_result.saturating_add(1);
        self.state.sync_requests();
        if self.state.has_result() {
            if let Some((x, y)) = self.pending_inspect.take() {
                self.state.apply(Command::Click(x, y));
            }
        }
        self.grid.prepare(&ctx, &self.state, self.gpu);
        self.shortcuts(&ctx);
        self.flush();
        // Each panel reads the state as the previous one left it: its commands are applied
        // before the next one draws.
        let mut out = Vec::new();
        egui::Panel::top("top").show(ui, |ui| panels::top_ui(ui, &self.state, &mut out));
        self.commands.append(&mut out);
        self.flush();
        egui::Panel::left("side")
            .resizable(true)
            .default_size(270.0)
            .show(ui, |ui| {
                egui::ScrollArea::vertical()
                    .show(ui, |ui| panels::side_ui(ui, &self.state, &mut out));
            });
        self.commands.append(&mut out);
        self.flush();
        let (st, grid) = (&self.state, &mut self.grid);
        egui::Panel::bottom("bottom")
            .resizable(true)
            .default_size(250.0)
            .show(ui, |ui| panels::bottom_ui(ui, st, grid, &mut out));
        self.commands.append(&mut out);
        self.flush();
        let (st, grid, gpu) = (&self.state, &mut self.grid, self.gpu);
        egui::CentralPanel::default().show(ui, |ui| grid.ui(ui, st, gpu, &mut out));
        plots::sweep_window(&ctx, &self.state, &mut out);
        plots::confidence_window(&ctx, &self.state, &mut out);
        inspector::window(&ctx, &self.state, &mut self.thumbs, &mut out);
        browser::window(&ctx, &self.state, &mut out);
        self.commands.append(&mut out);
        self.flush();
        self.run_dialogs(&ctx);
        if self.dialogs.is_open() {
            // A native dialog answers from its thread: look for it now and then.
            ctx.request_repaint_after(std::time::Duration::from_millis(200));
        }
        if !self.state.wanted().is_empty()
            || self.state.activity().is_some()
            || self.state.files_busy().is_some()
        {
            ctx.request_repaint_after(std::time::Duration::from_millis(100));
        }
        self.maybe_screenshot(&ctx);
        self.maybe_figure(&ctx);
        self.bench_frame(&ctx, frame.info().cpu_usage);
    }

    fn raw_input_hook(&mut self, _ctx: &egui::Context, raw: &mut egui::RawInput) {
        let ready = self.state.has_result() && self.frames_since_result >= 10;
        self.bench_phase = None;
        if let Some(b) = self.bench.as_mut().filter(|b| !b.done && ready) {
            let phase = b.drive(self.grid.rect, raw);
            let zoom = (phase == bench::Phase::Pan).then_some(4.0);
            let range = (phase == bench::Phase::Range)
                .then(|| self.state.loaded().map(|l| b.range_for(l.display_range)))
                .flatten();
            self.state.bench_input(zoom, range);
            self.bench_phase = Some(phase);
        }
    }

    fn save(&mut self, storage: &mut dyn eframe::Storage) {
        eframe::set_value(storage, eframe::APP_KEY, &self.state.settings);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use egui_kittest::kittest::Queryable;

    /// The test-only `probe` method (one file, one registry line) is in the method menu and
    /// the compare columns, and selectable by its declared shortcut.
    #[test]
    fn a_registered_method_is_in_the_menus() {
        let load = state::small_load();
        let mut h = egui_kittest::Harness::builder()
            .with_size([1600.0, 1000.0])
            .build_eframe(|cc| App::new(cc, LaunchOptions::new(load)));
        // The side panel is drawn first: its widgets come before a metrics table's cells.
        h.run_steps(2);
        h.get_all_by_role(egui::accesskit::Role::ComboBox)
            .next()
            .expect("the method menu")
            .click();
        h.run_steps(2);
        h.get_all_by_label("probe")
            .next()
            .expect("the menu item")
            .click();
        h.run_steps(2);
        assert_eq!(h.state().state().settings.expansion, expand::probe::ID);
        h.key_press(egui::Key::Num3);
        h.run_steps(2);
        assert_eq!(h.state().state().settings.expansion, expand::adhoc::ID);
        h.key_press(egui::Key::Num9);
        h.run_steps(2);
        assert_eq!(h.state().state().settings.expansion, expand::probe::ID);
        h.key_press(egui::Key::Num3);
        h.key_press(egui::Key::C);
        h.run_steps(2);
        assert!(h.state().state().settings.columns);
        // The column checkbox; a finished probe run also puts a "probe" cell in the metrics
        // table, so each node of that label is tried until the checkbox is hit.
        let labels = h.get_all_by_label("probe").count();
        assert!(labels > 0, "the column checkbox");
        for k in 0..labels {
            if let Some(node) = h.get_all_by_label("probe").nth(k) {
                node.click();
            }
            h.run_steps(2);
            if h.state()
                .state()
                .settings
                .column_methods
                .contains(&expand::probe::ID)
            {
                break;
            }
        }
        assert!(h
            .state()
            .state()
            .settings
            .column_methods
            .contains(&expand::probe::ID));
    }
}
