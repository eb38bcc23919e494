//! The editor's files: New (empty or from a template), Open, Save, Save as, native dialogs
//! with path prompts as their fallback, the unsaved-changes prompt, autosave with recovery
//! (which keeps the document's own path), and reloading a file changed on disk.

use super::App;
use crate::document::Document;
use crate::scene;
use eframe::egui;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// A native file dialog running on its own thread (xdg-desktop-portal, or zenity).
pub(super) struct NativeDialog {
    pub save: bool,
    started: Instant,
    result: Arc<Mutex<Option<Option<PathBuf>>>>,
}

impl NativeDialog {
    fn spawn(save: bool, start: &Path) -> NativeDialog {
        let result = Arc::new(Mutex::new(None));
        let slot = result.clone();
        let dir = start
            .parent()
            .filter(|d| !d.as_os_str().is_empty())
            .map(PathBuf::from);
        let name = start
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "scene.json".into());
        std::thread::spawn(move || {
            let mut d = rfd::FileDialog::new()
                .add_filter("zeno scene", &["json", "png"])
                .set_title(if save { "Save scene as" } else { "Open scene" });
            if let Some(dir) = dir {
                d = d.set_directory(dir);
            }
            let picked = if save {
                d.set_file_name(name).save_file()
            } else {
                d.pick_file()
            };
            if let Ok(mut s) = slot.lock() {
                *s = Some(picked);
            }
        });
        NativeDialog {
            save,
            started: Instant::now(),
            result,
        }
    }
}

/// A dialog that answers "nothing" faster than this never showed (no portal, no zenity).
const NO_DIALOG_WITHIN: Duration = Duration::from_millis(700);

/// Which prompt is open.
#[derive(Clone, Debug, PartialEq)]
pub(super) enum Prompt {
    Open,
    SaveAs,
    /// Unsaved changes: save, discard or cancel before doing this.
    Unsaved(Box<Pending>),
}

/// What waits for the unsaved-changes prompt (or for a save to finish).
#[derive(Clone, Debug, PartialEq)]
pub(super) enum Pending {
    /// An empty scene (ground plane, key light, default camera).
    New,
    /// A built-in asset scene, by name.
    Template(String),
    Open(PathBuf),
    /// The autosaved document, as unsaved work of its own file.
    Recover(PathBuf),
    Quit,
}

impl App {
    /// Opens a path prompt filled with `text`, selected so that typing replaces it.
    pub(super) fn open_prompt(&mut self, prompt: Prompt) {
        self.prompt_text = match &prompt {
            Prompt::Open => self
                .doc
                .path
                .as_ref()
                .or(self.doc.origin.as_ref())
                .map(|p| p.display().to_string())
                .unwrap_or_default(),
            Prompt::SaveAs => self.doc.suggested_path().display().to_string(),
            Prompt::Unsaved(_) => String::new(),
        };
        self.prompt_fresh = true;
        self.prompt = Some(prompt);
    }

    /// Asks for a file: a native dialog where one is available, else a path prompt.
    pub(super) fn ask_path(&mut self, save: bool) {
        if self.native.is_some() {
            return;
        }
        let prompt = if save { Prompt::SaveAs } else { Prompt::Open };
        if self.prompts_only {
            self.open_prompt(prompt);
            return;
        }
        self.native = Some(NativeDialog::spawn(save, &self.doc.suggested_path()));
    }

    pub(super) fn poll_native(&mut self) {
        let Some(d) = &self.native else { return };
        let Some(picked) = d.result.lock().ok().and_then(|mut r| r.take()) else {
            return;
        };
        let (save, quick) = (d.save, d.started.elapsed() < NO_DIALOG_WITHIN);
        self.native = None;
        match picked {
            Some(path) if save => self.save(Some(path)),
            Some(path) => self.request(Pending::Open(path)),
            None if quick => {
                // No dialog could be shown: prompt for a path from now on.
                self.prompts_only = true;
                self.open_prompt(if save { Prompt::SaveAs } else { Prompt::Open });
            }
            None => self.after_save = None,
        }
    }

    pub(super) fn set_doc(&mut self, doc: Document) {
        if let Some(p) = &doc.path {
            self.prefs.remember(p);
        }
        let prefs = self.prefs.clone();
        let (gpu, prompts_only, watch) = (self.gpu, self.prompts_only, self.watch.take());
        *self = App::with_doc(doc, prefs, gpu, self.uploads.interprets());
        self.prompts_only = prompts_only;
        self.watch = watch;
    }

    fn open(&mut self, path: PathBuf) {
        match Document::open(&path) {
            Ok(d) => {
                let png = d.origin.is_some();
                self.set_doc(d);
                if png {
                    self.message = Some(format!(
                        "opened the scene embedded in {} (Save writes a JSON file)",
                        path.display()
                    ));
                }
            }
            Err(e) => self.message = Some(format!("cannot open: {e}")),
        }
    }

    /// Does `p` now, or asks first when there are unsaved edits.
    pub(super) fn request(&mut self, p: Pending) {
        if self.doc.dirty {
            self.prompt = Some(Prompt::Unsaved(Box::new(p)));
        } else {
            self.run_pending(p);
        }
    }

    /// Saves, then does `p` (from the unsaved-changes prompt); a document without a file
    /// asks for a path first.
    pub(super) fn save_then(&mut self, p: Pending) {
        self.after_save = Some(p);
        self.save(None);
    }

    pub(super) fn run_pending(&mut self, p: Pending) {
        match p {
            Pending::New => self.set_doc(Document::new(scene::empty_scene())),
            Pending::Template(name) => match scene::asset_scene(&name) {
                Some(s) => {
                    let mut d = Document::new(s);
                    d.origin = Some(PathBuf::from(format!("{name}.json")));
                    self.set_doc(d);
                    self.message = Some(format!("new document from the {name} template"));
                }
                None => self.message = Some(format!("no template named {name}")),
            },
            Pending::Open(path) => self.open(path),
            Pending::Recover(path) => match Document::open(&path) {
                Ok(mut d) => {
                    d.path = read_autosave_origin();
                    d.origin = None;
                    d.dirty = true;
                    let of = d
                        .path
                        .as_ref()
                        .map(|p| format!(" of {}", p.display()))
                        .unwrap_or_default();
                    self.set_doc(d);
                    self.message =
                        Some(format!("recovered the autosaved work{of} (not saved yet)"));
                }
                Err(e) => self.message = Some(format!("cannot recover: {e}")),
            },
            Pending::Quit => self.quit = true,
        }
    }

    /// Saves to `path`, or to the document's own file, or asks for one.
    pub(super) fn save(&mut self, path: Option<PathBuf>) {
        let Some(path) = path.or_else(|| self.doc.path.clone()) else {
            self.ask_path(true);
            return;
        };
        match self.doc.save(&path) {
            Ok(draft) => {
                self.message = Some(if draft {
                    format!(
                        "saved the last valid scene to {} (the invalid edit is not saved)",
                        path.display()
                    )
                } else {
                    format!("saved {}", path.display())
                });
                // An export path still derived from "untitled" follows the document's name.
                if Path::new(&self.export_settings.output) == Path::new("untitled.png") {
                    self.export_settings.output = path.with_extension("png").display().to_string();
                }
                if Path::new(&self.export_settings.mesh_output) == Path::new("untitled.stl") {
                    self.export_settings.mesh_output =
                        path.with_extension("stl").display().to_string();
                }
                self.doc.origin = None;
                self.file_stamp = modified(&path);
                self.prefs.remember(&path);
                remove_autosave();
                if let Some(p) = self.after_save.take() {
                    self.run_pending(p);
                }
            }
            Err(e) => {
                self.after_save = None;
                self.message = Some(format!("cannot save {}: {e}", path.display()));
            }
        }
    }

    /// Autosave every 10 s while there are unsaved edits; reload when another program changes
    /// the open file (asking first when there are unsaved edits).
    pub(super) fn background_file_work(&mut self) {
        if self.autosave_due() && self.last_autosave.elapsed() >= AUTOSAVE_EVERY {
            self.last_autosave = Instant::now();
            self.autosaved_revision = Some(self.doc.revision);
            write_autosave(&self.doc);
        }
        if !self.doc.dirty && self.autosaved_revision.take().is_some() {
            // Undone back to the file as saved: the autosave of this session's edits would
            // offer the next one work nobody wants.
            remove_autosave();
        }
        if self.last_file_check.elapsed() < WATCH_EVERY {
            return;
        }
        self.last_file_check = Instant::now();
        if let Some(path) = self.doc.path.clone() {
            let now = modified(&path);
            if now.is_some() && now != self.file_stamp {
                self.file_stamp = now;
                if self.doc.dirty {
                    self.message = Some(format!("{} changed on disk", path.display()));
                    self.prompt = Some(Prompt::Unsaved(Box::new(Pending::Open(path))));
                } else {
                    self.open(path);
                    self.message = Some("reloaded: the file changed on disk".into());
                }
            }
        }
    }

    /// Unsaved edits that the autosave has not written yet.
    pub(super) fn autosave_due(&self) -> bool {
        self.doc.dirty && self.autosaved_revision != Some(self.doc.revision)
    }

    /// Points the file watcher at the document's file (starting it on first use).
    pub(super) fn watch_file(&mut self, ctx: &egui::Context) {
        let w = self
            .watch
            .get_or_insert_with(|| FileWatch::start(ctx.clone()));
        if let Ok(mut p) = w.path.lock()
            && *p != self.doc.path
        {
            p.clone_from(&self.doc.path);
        }
    }
}

/// Autosave interval while there are unsaved edits.
pub(super) const AUTOSAVE_EVERY: Duration = Duration::from_secs(10);
/// How often the open file's modification time is checked.
const WATCH_EVERY: Duration = Duration::from_millis(500);

/// A thread that checks the open file's modification time and asks for a frame when it
/// changes, so the converged editor need not repaint to notice. It ends with the editor.
pub(super) struct FileWatch {
    path: Mutex<Option<PathBuf>>,
}

impl FileWatch {
    fn start(ctx: egui::Context) -> Arc<FileWatch> {
        let w = Arc::new(FileWatch {
            path: Mutex::new(None),
        });
        let weak = Arc::downgrade(&w);
        std::thread::spawn(move || {
            let mut last = None;
            while let Some(w) = weak.upgrade() {
                let path = w.path.lock().ok().and_then(|p| p.clone());
                drop(w);
                let now = path.as_deref().and_then(modified);
                if now != last {
                    last = now;
                    ctx.request_repaint();
                }
                std::thread::sleep(WATCH_EVERY);
            }
        });
        w
    }
}

pub(super) fn modified(p: &Path) -> Option<std::time::SystemTime> {
    std::fs::metadata(p).and_then(|m| m.modified()).ok()
}

/// Where unsaved work is kept for recovery after a crash.
pub fn autosave_path() -> Option<PathBuf> {
    let base = std::env::var_os("XDG_DATA_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".local/share")))?;
    Some(base.join("zeno").join("autosave.json"))
}

/// The file the autosaved work belongs to, kept beside it (one path, UTF-8).
fn origin_path() -> Option<PathBuf> {
    autosave_path().map(|p| p.with_extension("path"))
}

fn write_autosave(doc: &Document) {
    let Some(p) = autosave_path() else { return };
    let text = crate::scene::pretty(doc.value());
    let _ = std::fs::create_dir_all(p.parent().unwrap_or(&p));
    let _ = crate::export::atomic::write(&p, text.as_bytes());
    if let Some(o) = origin_path() {
        match &doc.path {
            Some(d) => {
                let abs = std::path::absolute(d).unwrap_or_else(|_| d.clone());
                let _ = crate::export::atomic::write(&o, abs.to_string_lossy().as_bytes());
            }
            None => {
                let _ = std::fs::remove_file(o);
            }
        }
    }
}

fn read_autosave_origin() -> Option<PathBuf> {
    let text = std::fs::read_to_string(origin_path()?).ok()?;
    let t = text.trim();
    (!t.is_empty()).then(|| PathBuf::from(t))
}

fn remove_autosave() {
    for p in [autosave_path(), origin_path()].into_iter().flatten() {
        let _ = std::fs::remove_file(p);
    }
}
