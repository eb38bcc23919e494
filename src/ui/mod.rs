//! The interactive editor (eframe + egui, wgpu renderer): node tree on the left, the live
//! GPU viewport in the centre, the inspector on the right, a status bar at the bottom.
//! The document model lives in [`document`] (no egui); the viewport's GPU objects live in
//! egui-wgpu callback resources ([`viewport`]); this file holds plain UI state only.

pub mod document;
mod inspector;
mod panels;
pub mod viewport;

use crate::compile::compile;
use crate::gpu::{PresentMode, SceneUpload};
use crate::scene::{self, Camera};
use crate::trace::{AaMode, RenderOptions};
use document::{Document, NodePath};
use eframe::egui;
use glam::DVec3;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use viewport::{PreviewStatus, ViewportFrame, ViewportResources};

/// Preferences kept between runs (eframe storage).
#[derive(serde::Serialize, serde::Deserialize, Clone, Debug)]
pub struct Prefs {
    pub heatmap: bool,
    pub heat_opacity: f32,
    pub heat_scale: f32,
    pub recent: Vec<PathBuf>,
    /// Frame, build and edit timings in the status bar.
    #[serde(default = "yes")]
    pub timings: bool,
}

fn yes() -> bool {
    true
}

impl Default for Prefs {
    fn default() -> Prefs {
        Prefs {
            heatmap: false,
            heat_opacity: 0.6,
            heat_scale: 1.0,
            recent: Vec::new(),
            timings: true,
        }
    }
}

const PREFS_KEY: &str = "zeno-prefs";

/// An orbit camera around a target (the viewport's view; the document's camera is separate
/// and set from it on request).
#[derive(Clone, Debug, PartialEq)]
pub struct Orbit {
    pub target: DVec3,
    pub distance: f64,
    pub yaw: f64,
    pub pitch: f64,
    pub up: DVec3,
    pub fov_y: Option<f64>,
}

impl Orbit {
    pub fn from_camera(c: &Camera) -> Orbit {
        let d = c.eye - c.target;
        let distance = d.length().max(1e-6);
        Orbit {
            target: c.target,
            distance,
            yaw: d.x.atan2(d.z),
            pitch: (d.y / distance).clamp(-1.0, 1.0).asin(),
            up: DVec3::Y,
            fov_y: c.fov_y,
        }
    }

    pub fn camera(&self) -> Camera {
        let dir = DVec3::new(
            self.pitch.cos() * self.yaw.sin(),
            self.pitch.sin(),
            self.pitch.cos() * self.yaw.cos(),
        );
        Camera {
            eye: self.target + dir * self.distance,
            target: self.target,
            up: self.up,
            fov_y: self.fov_y,
        }
    }

    fn orbit(&mut self, dx: f64, dy: f64) {
        self.yaw -= dx * 0.01;
        self.pitch = (self.pitch + dy * 0.01).clamp(-1.55, 1.55);
    }

    fn pan(&mut self, dx: f64, dy: f64) {
        let c = self.camera();
        let f = (c.target - c.eye).normalize();
        let r = f.cross(self.up).normalize_or_zero();
        let u = r.cross(f);
        let s = self.distance * 0.002;
        self.target += (-r * dx + u * dy) * s;
    }

    fn zoom(&mut self, amount: f64) {
        self.distance = (self.distance * (-amount * 0.002).exp()).clamp(1e-4, 1e6);
    }
}

/// A CPU export running off the UI thread.
struct Export {
    cancel: Arc<AtomicBool>,
    rows: Arc<AtomicU64>,
    height: u32,
    started: Instant,
    result: Arc<Mutex<Option<Result<String, String>>>>,
}

/// Export dialog settings.
#[derive(Clone, Debug)]
struct ExportSettings {
    width: u32,
    height: u32,
    aa: String,
    output: String,
}

/// A native file dialog running on its own thread (xdg-desktop-portal, or zenity).
struct NativeDialog {
    save: bool,
    started: Instant,
    result: Arc<Mutex<Option<Option<PathBuf>>>>,
}

impl NativeDialog {
    fn spawn(save: bool, start_dir: Option<PathBuf>) -> NativeDialog {
        let result = Arc::new(Mutex::new(None));
        let slot = result.clone();
        std::thread::spawn(move || {
            let mut d = rfd::FileDialog::new()
                .add_filter("zeno scene", &["json", "png"])
                .set_title(if save { "Save scene as" } else { "Open scene" });
            if let Some(dir) = start_dir {
                d = d.set_directory(dir);
            }
            let picked = if save {
                d.set_file_name("scene.json").save_file()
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

/// Which path prompt is open.
#[derive(Clone, Debug, PartialEq)]
enum Prompt {
    Open,
    SaveAs,
    /// Confirm discarding unsaved changes before doing this.
    Discard(Box<Pending>),
}

#[derive(Clone, Debug, PartialEq)]
enum Pending {
    New,
    Open(PathBuf),
    /// The autosaved document, as unsaved work without a file.
    Recover(PathBuf),
    Quit,
}

pub struct App {
    pub doc: Document,
    pub selected: NodePath,
    pub orbit: Orbit,
    pub prefs: Prefs,
    upload: Arc<SceneUpload>,
    /// The compiled program of the last valid scene (revision `upload_revision`).
    program: Arc<crate::compile::Program>,
    upload_revision: u64,
    status: Arc<Mutex<PreviewStatus>>,
    changed_at: Instant,
    gpu: bool,
    message: Option<String>,
    prompt: Option<Prompt>,
    prompt_text: String,
    export_open: bool,
    export: Option<Export>,
    export_settings: ExportSettings,
    last_autosave: Instant,
    file_stamp: Option<std::time::SystemTime>,
    native: Option<NativeDialog>,
    /// Use path prompts instead of native dialogs (none is available, or in tests).
    pub prompts_only: bool,
    /// Closing was confirmed (unsaved edits discarded).
    quit: bool,
    /// The viewport's rectangle in points at the last frame, and its size in pixels.
    pub viewport_rect: Option<(egui::Rect, [u32; 2])>,
}

impl App {
    /// The editor on `doc`; `cc` brings the wgpu render state and stored preferences.
    pub fn new(cc: &eframe::CreationContext<'_>, doc: Document) -> App {
        let gpu = match &cc.wgpu_render_state {
            Some(rs) => {
                let res = ViewportResources::new(rs);
                rs.renderer.write().callback_resources.insert(res);
                true
            }
            None => false,
        };
        let prefs: Prefs = cc
            .storage
            .and_then(|s| eframe::get_value(s, PREFS_KEY))
            .unwrap_or_default();
        let mut app = App::with_doc(doc, prefs, gpu);
        if autosave_path().is_some_and(|p| p.exists()) {
            app.message =
                Some("unsaved work from an earlier session: File > Recover autosave".into());
        }
        app
    }

    fn with_doc(doc: Document, prefs: Prefs, gpu: bool) -> App {
        let scene = doc.scene().clone();
        let prog = compile(&scene.root, scene.render.max_distance());
        let file_stamp = doc.path.as_ref().and_then(|p| modified(p));
        App {
            orbit: Orbit::from_camera(&scene.camera),
            upload: Arc::new(SceneUpload::new(&scene, &prog)),
            program: Arc::new(prog),
            upload_revision: doc.revision,
            export_settings: ExportSettings {
                width: scene.render.width(),
                height: scene.render.height(),
                aa: "cone".into(),
                output: "render.png".into(),
            },
            doc,
            selected: vec![],
            prefs,
            status: Arc::new(Mutex::new(PreviewStatus::default())),
            changed_at: Instant::now(),
            gpu,
            message: None,
            prompt: None,
            prompt_text: String::new(),
            export_open: false,
            export: None,
            last_autosave: Instant::now(),
            file_stamp,
            native: None,
            prompts_only: std::env::var_os("ZENO_NO_NATIVE_DIALOGS").is_some(),
            quit: false,
            viewport_rect: None,
        }
    }

    /// The compiled program of the scene the viewport shows.
    pub fn program(&self) -> Arc<crate::compile::Program> {
        self.program.clone()
    }

    pub fn preview_status(&self) -> PreviewStatus {
        self.status.lock().map(|s| s.clone()).unwrap_or_default()
    }

    fn sync_upload(&mut self) {
        if self.upload_revision != self.doc.revision {
            let scene = self.doc.scene();
            let prog = compile(&scene.root, scene.render.max_distance());
            self.upload = Arc::new(SceneUpload::new(scene, &prog));
            self.program = Arc::new(prog);
            self.upload_revision = self.doc.revision;
            self.changed_at = Instant::now();
            if self.doc.node(&self.selected).is_none() {
                self.selected.clear();
            }
        }
    }

    /// Asks for a file: a native dialog where one is available, else a path prompt.
    fn ask_path(&mut self, save: bool) {
        if self.native.is_some() {
            return;
        }
        if self.prompts_only {
            self.prompt = Some(if save { Prompt::SaveAs } else { Prompt::Open });
            return;
        }
        let dir = self
            .doc
            .path
            .as_ref()
            .and_then(|p| p.parent().map(PathBuf::from));
        self.native = Some(NativeDialog::spawn(save, dir));
    }

    fn poll_native(&mut self) {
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
                self.prompt = Some(if save { Prompt::SaveAs } else { Prompt::Open });
            }
            None => {}
        }
    }

    fn set_doc(&mut self, doc: Document) {
        if let Some(p) = &doc.path {
            self.prefs.recent.retain(|q| q != p);
            self.prefs.recent.insert(0, p.clone());
            self.prefs.recent.truncate(10);
        }
        let prefs = self.prefs.clone();
        let (gpu, prompts_only) = (self.gpu, self.prompts_only);
        *self = App::with_doc(doc, prefs, gpu);
        self.prompts_only = prompts_only;
    }

    fn open(&mut self, path: PathBuf) {
        match Document::open(&path) {
            Ok(d) => self.set_doc(d),
            Err(e) => self.message = Some(format!("cannot open: {e}")),
        }
    }

    fn request(&mut self, p: Pending) {
        if self.doc.dirty {
            self.prompt = Some(Prompt::Discard(Box::new(p)));
        } else {
            self.run_pending(p);
        }
    }

    fn run_pending(&mut self, p: Pending) {
        match p {
            Pending::New => self.set_doc(Document::new(scene::default_scene())),
            Pending::Open(path) => self.open(path),
            Pending::Recover(path) => match Document::open(&path) {
                Ok(mut d) => {
                    d.path = None;
                    d.dirty = true;
                    self.set_doc(d);
                    self.message = Some("recovered the autosaved work (not saved yet)".into());
                }
                Err(e) => self.message = Some(format!("cannot recover: {e}")),
            },
            Pending::Quit => self.quit = true,
        }
    }

    fn save(&mut self, path: Option<PathBuf>) {
        let Some(path) = path.or_else(|| self.doc.path.clone()) else {
            self.ask_path(true);
            return;
        };
        match self.doc.save(&path) {
            Ok(()) => {
                self.message = Some(format!("saved {}", path.display()));
                self.file_stamp = modified(&path);
                self.prefs.recent.retain(|q| q != &path);
                self.prefs.recent.insert(0, path);
                remove_autosave();
            }
            Err(e) => self.message = Some(format!("cannot save {}: {e}", path.display())),
        }
    }

    /// Keyboard shortcuts of the whole window.
    fn shortcuts(&mut self, ctx: &egui::Context) {
        use egui::{Key, KeyboardShortcut, Modifiers};
        let cmd = Modifiers::COMMAND;
        let shift = Modifiers::COMMAND | Modifiers::SHIFT;
        let hit = |m, k| ctx.input_mut(|i| i.consume_shortcut(&KeyboardShortcut::new(m, k)));
        if hit(shift, Key::Z) || hit(cmd, Key::Y) {
            self.doc.redo();
        } else if hit(cmd, Key::Z) {
            self.doc.undo();
        }
        if hit(shift, Key::S) {
            self.ask_path(true);
        } else if hit(cmd, Key::S) {
            self.save(None);
        }
        if hit(cmd, Key::O) {
            self.ask_path(false);
        }
        if hit(cmd, Key::N) {
            self.request(Pending::New);
        }
        if ctx.memory(|m| m.focused().is_none()) {
            if ctx.input(|i| i.key_pressed(Key::H)) {
                self.prefs.heatmap = !self.prefs.heatmap;
            }
            if ctx.input(|i| i.key_pressed(Key::F)) {
                self.frame_selection();
            }
            if ctx.input(|i| i.key_pressed(Key::Delete)) {
                let sel = self.selected.clone();
                match self.doc.delete(&sel) {
                    Ok(()) => self.selected.clear(),
                    Err(e) => self.message = Some(e),
                }
            }
        }
    }

    /// Points the view at the selected node's bounding sphere (F).
    pub fn frame_selection(&mut self) {
        let prog = self.program.clone();
        let paths = self.doc.paths();
        let idx = paths.iter().position(|p| *p == self.selected).unwrap_or(0);
        let bound = prog.nodes.get(idx).and_then(|n| n.info.bound);
        // Bounds are in the node's own space; ancestors' transforms are approximated by the
        // root's bound when the node is transformed.
        let bound = bound.or(prog.root().info.bound);
        if let Some(b) = bound {
            self.orbit.target = b.center;
            let half = (self.orbit.fov_y.unwrap_or(40.0).to_radians() * 0.5).sin();
            self.orbit.distance = (b.radius / half.max(0.05)).max(1e-3) * 1.1;
            self.changed_at = Instant::now();
        }
    }

    /// The node under viewport pixel (x, y) of a w x h view: a CPU ray through the scene's
    /// evaluator; the leaf whose value is nearest zero at the hit is the node hit.
    pub fn pick(&self, x: u32, y: u32, w: u32, h: u32) -> Option<NodePath> {
        let scene = self.doc.scene();
        let prog = &*self.program;
        let cam = crate::trace::RayCamera::new(&self.orbit.camera(), w.max(1), h.max(1));
        let mp = crate::trace::march::MarchParams {
            max_steps: scene.render.max_steps(),
            max_distance: scene.render.max_distance(),
            epsilon: scene.render.epsilon(),
            pixel_angle: cam.pixel_angle,
            relax: 1.0,
        };
        let mut ev = crate::eval::Evaluator::new(prog);
        let dir = cam.ray(x, y);
        let m = crate::trace::march::march(&mut ev, cam.eye, dir, &mp);
        if m.outcome != crate::trace::march::Outcome::Hit {
            return None;
        }
        ev.eval(cam.eye + dir * m.t);
        let vals = ev.node_values();
        let leaf = (0..prog.nodes.len())
            .filter(|&i| prog.kids(i).is_empty())
            .min_by(|&a, &b| vals[a].abs().total_cmp(&vals[b].abs()))?;
        self.doc.path_of(prog.nodes[leaf].id)
    }

    fn poll_export(&mut self) {
        let done = self
            .export
            .as_ref()
            .and_then(|e| e.result.lock().ok().and_then(|mut r| r.take()));
        if let Some(r) = done {
            self.message = Some(match r {
                Ok(m) | Err(m) => m,
            });
            self.export = None;
        }
    }

    fn start_export(&mut self) {
        let s = self.export_settings.clone();
        let aa = match s.aa.parse::<AaMode>() {
            Ok(a) => a,
            Err(e) => {
                self.message = Some(format!("antialiasing: {e}"));
                return;
            }
        };
        let scene = self.doc.scene().clone();
        let mut opts = RenderOptions::from_scene(&scene);
        opts.width = s.width.clamp(1, scene::MAX_IMAGE_SIDE);
        opts.height = s.height.clamp(1, scene::MAX_IMAGE_SIDE);
        opts.aa = aa;
        let rows = Arc::new(AtomicU64::new(0));
        opts.rows_done = Some(rows.clone());
        let cancel = Arc::new(AtomicBool::new(false));
        let result = Arc::new(Mutex::new(None));
        let (c, r) = (cancel.clone(), result.clone());
        let out = PathBuf::from(&s.output);
        let height = opts.height;
        std::thread::spawn(move || {
            let prog = compile(&scene.root, scene.render.max_distance());
            // What `zeno render` does by default: the accelerations that pay off here.
            let opts = RenderOptions {
                accel: crate::accel::Accel::auto(&prog),
                ..opts
            };
            let res = match crate::trace::render(&scene, &prog, &opts, &c) {
                Err(_) => Err("export cancelled".to_string()),
                Ok(frame) => {
                    let bg = scene.background();
                    let png_opts = crate::export::png::PngOptions {
                        bit_depth: 8,
                        transparent: false,
                        scene_json: Some(scene::to_json_string(&scene)),
                    };
                    crate::export::png::encode_frame(
                        frame.width,
                        frame.height,
                        &frame.color,
                        &frame.alpha,
                        [bg.x as f32, bg.y as f32, bg.z as f32],
                        &png_opts,
                    )
                    .and_then(|bytes| {
                        crate::export::atomic::write(&out, &bytes).map_err(|e| e.to_string())
                    })
                    .map(|()| format!("exported {} ({:.1} s)", out.display(), frame.stats.seconds))
                    .map_err(|e| format!("export failed: {e}"))
                }
            };
            if let Ok(mut slot) = r.lock() {
                *slot = Some(res);
            }
        });
        self.export = Some(Export {
            cancel,
            rows,
            height,
            started: Instant::now(),
            result,
        });
    }

    /// Autosave every 10 s while there are unsaved edits; reload when another program changes
    /// the open file (asking first when there are unsaved edits).
    fn background_file_work(&mut self) {
        if self.doc.dirty && self.last_autosave.elapsed() > Duration::from_secs(10) {
            self.last_autosave = Instant::now();
            if let Some(p) = autosave_path()
                && let Ok(text) = serde_json::to_string_pretty(self.doc.value())
            {
                let _ = std::fs::create_dir_all(p.parent().unwrap_or(&p));
                let _ = crate::export::atomic::write(&p, text.as_bytes());
            }
        }
        if let Some(path) = self.doc.path.clone() {
            let now = modified(&path);
            if now.is_some() && now != self.file_stamp {
                self.file_stamp = now;
                if self.doc.dirty {
                    self.message = Some(format!("{} changed on disk", path.display()));
                    self.prompt = Some(Prompt::Discard(Box::new(Pending::Open(path))));
                } else {
                    self.open(path);
                    self.message = Some("reloaded: the file changed on disk".into());
                }
            }
        }
    }
}

fn modified(p: &std::path::Path) -> Option<std::time::SystemTime> {
    std::fs::metadata(p).and_then(|m| m.modified()).ok()
}

/// Where unsaved work is kept for recovery after a crash.
pub fn autosave_path() -> Option<PathBuf> {
    let base = std::env::var_os("XDG_DATA_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".local/share")))?;
    Some(base.join("zeno").join("autosave.json"))
}

fn remove_autosave() {
    if let Some(p) = autosave_path() {
        let _ = std::fs::remove_file(p);
    }
}

impl eframe::App for App {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        let ctx = ui.ctx().clone();
        if ctx.input(|i| i.viewport().close_requested()) && self.doc.dirty && !self.quit {
            ctx.send_viewport_cmd(egui::ViewportCommand::CancelClose);
            self.prompt = Some(Prompt::Discard(Box::new(Pending::Quit)));
        }
        if self.quit {
            ctx.send_viewport_cmd(egui::ViewportCommand::Close);
        }
        self.shortcuts(&ctx);
        self.poll_export();
        self.poll_native();
        self.background_file_work();
        self.sync_upload();
        panels::menu_bar(self, ui);
        panels::status_bar(self, ui);
        panels::tree_panel(self, ui);
        egui::Panel::right("inspector")
            .resizable(true)
            .default_size(300.0)
            .show(ui, |ui| {
                egui::ScrollArea::vertical().show(ui, |ui| inspector::show(self, ui));
            });
        egui::CentralPanel::default().show(ui, |ui| self.viewport(ui));
        panels::dialogs(self, &ctx);
        // Keep refining while the progressive sequence runs.
        if !self.preview_status().progress.finished()
            || self.export.is_some()
            || self.native.is_some()
        {
            ctx.request_repaint();
        }
    }

    fn save(&mut self, storage: &mut dyn eframe::Storage) {
        eframe::set_value(storage, PREFS_KEY, &self.prefs);
    }
}

impl App {
    fn viewport(&mut self, ui: &mut egui::Ui) {
        let rect = ui.available_rect_before_wrap();
        let response = ui.allocate_rect(rect, egui::Sense::click_and_drag());
        let ppp = ui.ctx().pixels_per_point();
        let size = [
            (rect.width() * ppp).round().max(1.0) as u32,
            (rect.height() * ppp).round().max(1.0) as u32,
        ];
        self.viewport_rect = Some((rect, size));
        let before = self.orbit.clone();
        let d = response.drag_delta();
        let shift = ui.input(|i| i.modifiers.shift);
        if response.dragged_by(egui::PointerButton::Primary) && !shift {
            self.orbit.orbit(d.x as f64, d.y as f64);
        } else if response.dragged_by(egui::PointerButton::Middle)
            || response.dragged_by(egui::PointerButton::Secondary)
            || (response.dragged_by(egui::PointerButton::Primary) && shift)
        {
            self.orbit.pan(d.x as f64, d.y as f64);
        }
        if response.hovered() {
            let scroll = ui.input(|i| i.smooth_scroll_delta.y);
            if scroll != 0.0 {
                self.orbit.zoom(scroll as f64);
            }
        }
        if ui.memory(|m| m.focused().is_none()) {
            let (l, r, u, dn, zi, zo) = ui.input(|i| {
                use egui::Key;
                (
                    i.key_down(Key::ArrowLeft),
                    i.key_down(Key::ArrowRight),
                    i.key_down(Key::ArrowUp),
                    i.key_down(Key::ArrowDown),
                    i.key_down(Key::Plus) || i.key_down(Key::Equals),
                    i.key_down(Key::Minus),
                )
            });
            let step = 6.0;
            if l || r {
                self.orbit.orbit(if l { -step } else { step }, 0.0);
            }
            if u || dn {
                self.orbit.orbit(0.0, if u { step } else { -step });
            }
            if zi || zo {
                self.orbit.zoom(if zi { 40.0 } else { -40.0 });
            }
        }
        if self.orbit != before {
            self.changed_at = Instant::now();
        }
        if response.clicked()
            && let Some(pos) = response.interact_pointer_pos()
        {
            let local = (pos - rect.min) * ppp;
            if let Some(p) = self.pick(local.x as u32, local.y as u32, size[0], size[1]) {
                self.selected = p;
            }
        }
        if !self.gpu {
            ui.painter().text(
                rect.center(),
                egui::Align2::CENTER_CENTER,
                "no wgpu renderer: the preview needs a GPU (or Mesa's lavapipe)",
                egui::FontId::proportional(14.0),
                ui.visuals().text_color(),
            );
            return;
        }
        let mode = if self.prefs.heatmap {
            PresentMode::Overlay(self.prefs.heat_opacity)
        } else {
            PresentMode::Shaded
        };
        let frame = ViewportFrame {
            revision: self.upload_revision,
            upload: self.upload.clone(),
            camera: self.orbit.camera(),
            origin: [
                (rect.min.x * ppp).round().max(0.0) as u32,
                (rect.min.y * ppp).round().max(0.0) as u32,
            ],
            size,
            mode,
            heat_scale: self.prefs.heat_scale,
            budget: Duration::from_millis(25),
            status: self.status.clone(),
            changed_at: self.changed_at,
        };
        ui.painter()
            .add(eframe::egui_wgpu::Callback::new_paint_callback(rect, frame));
        if self.prefs.heatmap {
            panels::heat_legend(self, ui, rect);
        }
    }
}

/// Starts the editor window on `path` (or the built-in default scene).
pub fn run(path: Option<PathBuf>) -> Result<(), String> {
    let doc = match &path {
        Some(p) => Document::open(p).map_err(|e| e.to_string())?,
        None => Document::new(scene::default_scene()),
    };
    let options = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_title("zeno")
            .with_inner_size([1280.0, 800.0]),
        renderer: eframe::Renderer::Wgpu,
        ..Default::default()
    };
    let doc = Mutex::new(Some(doc));
    eframe::run_native(
        "zeno",
        options,
        Box::new(move |cc| {
            let doc = doc
                .lock()
                .ok()
                .and_then(|mut d| d.take())
                .unwrap_or_else(|| Document::new(scene::default_scene()));
            Ok(Box::new(App::new(cc, doc)))
        }),
    )
    .map_err(|e| format!("the editor window failed: {e}"))
}

impl Export {
    /// Fraction of rows done, and the estimated time left.
    fn progress(&self) -> (f32, Option<Duration>) {
        let f = self.rows.load(Ordering::Relaxed) as f32 / self.height.max(1) as f32;
        let left = (f > 0.01).then(|| self.started.elapsed().mul_f32((1.0 - f).max(0.0) / f));
        (f.clamp(0.0, 1.0), left)
    }
}
