//! File dialogs: one helper for every open and save action, never blocking the frame.
//!
//! A panel asks ([`Ask`], through `Command::Ask`); the window opens the dialog and, frames
//! later, hands back the chosen path with what to do with it ([`Then`]). The desktop's native
//! dialog (rfd, through the XDG portal on Linux) runs on a thread of its own; where there is
//! none — no D-Bus session, or a portal that answers "cancelled" at once, as under a bare X
//! server — the in-window browser (egui_file) is used, and the user is told why.
//! `SUPERDENSE_FILE_DIALOG=native|window` forces either.

use std::path::{Path, PathBuf};
use std::sync::mpsc::{channel, Receiver, TryRecvError};
use std::time::{Duration, Instant};

use eframe::egui;

use crate::expand::ExpansionId;
use crate::views::ViewId;

/// What kind of dialog.
#[derive(Clone, Debug, PartialEq)]
pub enum Kind {
    Folder,
    Open,
    /// Save, proposing this file name.
    Save(String),
}

/// What the chosen path is for (turned into the matching command by the state).
#[derive(Clone, Debug, PartialEq)]
pub enum Then {
    OpenPath,
    OpenDataset,
    SparseFile,
    Lidar,
    ExportFigure,
    ExportTable,
    ExportView(ViewId, String),
    Record3d,
    ExportDatasetFigure,
    ExportDatasetTable,
    ExportConfidenceFigure,
    ExportConfidenceTable,
    /// A path parameter (`field`) of a method's settings, e.g. S³'s `model`.
    MethodFile(ExpansionId, &'static str),
    /// Where *fit S³ to this scene* writes its model.
    FitS3,
}

/// One request for a path.
#[derive(Clone, Debug, PartialEq)]
pub struct Ask {
    pub kind: Kind,
    /// Names the filter ("image", "ONNX model").
    pub what: String,
    /// Accepted extensions without the dot (empty: any file).
    pub extensions: Vec<String>,
    pub then: Then,
}

impl Ask {
    pub fn folder(then: Then) -> Ask {
        Ask {
            kind: Kind::Folder,
            what: "folder".into(),
            extensions: Vec::new(),
            then,
        }
    }
    pub fn open(what: &str, extensions: &[&str], then: Then) -> Ask {
        Ask {
            kind: Kind::Open,
            what: what.into(),
            extensions: extensions.iter().map(|e| e.to_string()).collect(),
            then,
        }
    }
    pub fn save(what: &str, extensions: &[&str], name: &str, then: Then) -> Ask {
        Ask {
            kind: Kind::Save(name.into()),
            what: what.into(),
            extensions: extensions.iter().map(|e| e.to_string()).collect(),
            then,
        }
    }

    fn title(&self) -> String {
        let ext = if self.extensions.is_empty() {
            String::new()
        } else {
            format!(" (.{})", self.extensions.join(", ."))
        };
        match &self.kind {
            Kind::Folder => "Open a folder".to_string(),
            Kind::Open => format!("Open {}{ext}", self.what),
            Kind::Save(_) => format!("Save {}{ext}", self.what),
        }
    }

    fn accepts(&self, p: &Path) -> bool {
        self.extensions.is_empty()
            || p.extension().is_some_and(|e| {
                let e = e.to_string_lossy().to_ascii_lowercase();
                self.extensions.contains(&e)
            })
    }

    /// The native dialog, blocking its thread.
    fn native(&self) -> Option<PathBuf> {
        let exts: Vec<&str> = self.extensions.iter().map(String::as_str).collect();
        let mut d = rfd::FileDialog::new().set_title(self.title());
        if !exts.is_empty() {
            d = d.add_filter(&self.what, &exts);
        }
        match &self.kind {
            Kind::Folder => d.pick_folder(),
            Kind::Open => d.pick_file(),
            Kind::Save(name) => d.set_file_name(name).save_file(),
        }
    }
}

/// Which dialogs this session uses.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Backend {
    Native,
    InWindow,
}

/// A native dialog that answers this fast did not ask anyone: no portal is there.
const TOO_FAST: Duration = Duration::from_millis(300);

/// The dialog now open, if any.
enum Open {
    Native {
        ask: Ask,
        started: Instant,
        rx: Receiver<Option<PathBuf>>,
    },
    InWindow {
        ask: Ask,
        dialog: Box<egui_file::FileDialog>,
    },
}

/// The window's dialogs.
pub struct Dialogs {
    backend: Backend,
    open: Option<Open>,
    /// Where the in-window browser starts: the folder of the last chosen path.
    dir: PathBuf,
}

/// What a frame's dialogs produced.
#[derive(Debug, Default)]
pub struct Outcome {
    pub picked: Vec<(Then, PathBuf)>,
    /// Something to tell the user (why the in-window browser is used, a thread that did not
    /// start).
    pub note: Option<String>,
}

impl Default for Dialogs {
    fn default() -> Self {
        Dialogs::new(choose_backend())
    }
}

/// The backend this machine can use: forced by `SUPERDENSE_FILE_DIALOG`, else native where a
/// D-Bus session exists (the XDG portal's way in; other platforms always have theirs).
pub fn choose_backend() -> Backend {
    match std::env::var("SUPERDENSE_FILE_DIALOG").as_deref() {
        Ok("native") => return Backend::Native,
        Ok("window") => return Backend::InWindow,
        _ => {}
    }
    if cfg!(target_os = "linux") && !has_dbus_session() {
        Backend::InWindow
    } else {
        Backend::Native
    }
}

fn has_dbus_session() -> bool {
    if std::env::var_os("DBUS_SESSION_BUS_ADDRESS").is_some_and(|a| !a.is_empty()) {
        return true;
    }
    // systemd's per-user bus, used when the variable is not exported.
    // SAFETY: getuid has no preconditions and cannot fail.
    let uid = unsafe { libc::getuid() };
    Path::new(&format!("/run/user/{uid}/bus")).exists()
}

impl Dialogs {
    pub fn new(backend: Backend) -> Dialogs {
        Dialogs {
            backend,
            open: None,
            dir: std::env::current_dir().unwrap_or_default(),
        }
    }

    pub fn backend(&self) -> Backend {
        self.backend
    }

    /// True while a dialog is open.
    pub fn is_open(&self) -> bool {
        self.open.is_some()
    }

    /// The in-window browser, when one is open (tests point it at a folder).
    pub fn in_window(&mut self) -> Option<&mut egui_file::FileDialog> {
        match &mut self.open {
            Some(Open::InWindow { dialog, .. }) => Some(dialog),
            _ => None,
        }
    }

    /// Opens a dialog for `ask` (replacing an in-window one still open; a native one keeps
    /// its thread, and the new request waits for the user to close it).
    pub fn ask(&mut self, ask: Ask, wake: impl Fn() + Send + 'static) -> Option<String> {
        if matches!(self.open, Some(Open::Native { .. })) {
            return Some("a file dialog is already open".into());
        }
        match self.backend {
            Backend::InWindow => {
                self.open_in_window(ask);
                None
            }
            Backend::Native => {
                let (tx, rx) = channel();
                let a = ask.clone();
                let spawned = std::thread::Builder::new()
                    .name("file-dialog".into())
                    .spawn(move || {
                        let _ = tx.send(a.native());
                        wake();
                    });
                match spawned {
                    Ok(_) => {
                        self.open = Some(Open::Native {
                            ask,
                            started: Instant::now(),
                            rx,
                        });
                        None
                    }
                    Err(e) => {
                        // No thread for the native dialog: the in-window one needs none.
                        self.backend = Backend::InWindow;
                        self.open_in_window(ask);
                        Some(
                            crate::Error::internal(
                                "the file dialog",
                                format!(
                                    "its thread did not start ({e}); using the in-window browser"
                                ),
                            )
                            .to_string(),
                        )
                    }
                }
            }
        }
    }

    fn open_in_window(&mut self, ask: Ask) {
        let mut d = match &ask.kind {
            Kind::Folder => egui_file::FileDialog::select_folder(),
            Kind::Open => egui_file::FileDialog::open_file(),
            Kind::Save(name) => egui_file::FileDialog::save_file().default_filename(name.clone()),
        }
        .initial_path(self.dir.clone())
        .title(&ask.title());
        if matches!(ask.kind, Kind::Open) && !ask.extensions.is_empty() {
            let a = ask.clone();
            d = d.show_files_filter(Box::new(move |p: &Path| p.is_dir() || a.accepts(p)));
        }
        d.open();
        self.open = Some(Open::InWindow {
            ask,
            dialog: Box::new(d),
        });
    }

    /// Draws the in-window dialog and collects what any dialog produced this frame.
    pub fn show(&mut self, ctx: &egui::Context) -> Outcome {
        let mut out = Outcome::default();
        let Some(open) = self.open.take() else {
            return out;
        };
        match open {
            Open::Native { ask, started, rx } => match rx.try_recv() {
                Ok(Some(p)) => self.chose(&mut out, ask.then, p),
                Ok(None) if started.elapsed() < TOO_FAST => {
                    // Nobody was asked: no portal answered. The in-window browser from now on.
                    self.backend = Backend::InWindow;
                    out.note = Some(
                        "file dialog: the desktop's dialog did not open (no XDG desktop portal \
                         answered); using the in-window browser"
                            .into(),
                    );
                    self.open_in_window(ask);
                }
                Ok(None) => {}
                Err(TryRecvError::Empty) => {
                    self.open = Some(Open::Native { ask, started, rx });
                }
                Err(TryRecvError::Disconnected) => {
                    out.note = Some(
                        crate::Error::internal(
                            "the file dialog",
                            "its thread ended without an answer",
                        )
                        .to_string(),
                    );
                }
            },
            Open::InWindow { ask, mut dialog } => {
                dialog.show(ctx);
                if dialog.selected() {
                    if let Some(p) = dialog.path().map(Path::to_path_buf) {
                        self.chose(&mut out, ask.then, p);
                    }
                } else if dialog.visible() {
                    self.open = Some(Open::InWindow { ask, dialog });
                }
            }
        }
        out
    }

    fn chose(&mut self, out: &mut Outcome, then: Then, p: PathBuf) {
        if let Some(dir) = if p.is_dir() {
            Some(p.as_path())
        } else {
            p.parent()
        } {
            if !dir.as_os_str().is_empty() {
                self.dir = dir.to_path_buf();
            }
        }
        out.picked.push((then, p));
    }
}
