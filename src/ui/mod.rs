//! The interactive editor (eframe + egui, wgpu renderer): node tree on the left, the live
//! GPU viewport in the centre, the inspector on the right, a status bar at the bottom.
//! The document model lives in [`crate::document`] (no egui); the viewport's GPU objects live in
//! egui-wgpu callback resources ([`viewport`]); this file holds plain UI state only.

pub mod export;
mod files;
pub mod gizmo;
mod grid;
mod inspector;
mod manipulate;
pub mod orbit;
mod panels;
pub mod standin;
pub mod uploads;
pub mod viewport;

use crate::compile::compile;
use crate::document::{Document, NodePath, Step};
use crate::gpu::PresentMode;
use crate::scene;
use eframe::egui;
use export::{Export, ExportSettings};
pub use files::autosave_path;
use files::{NativeDialog, Pending, Prompt};
pub use orbit::Orbit;
use std::path::PathBuf;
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
    /// Show the export's frame in the viewport even while the export dialog is closed.
    #[serde(default)]
    pub export_frame: bool,
    /// The ground grid (y = 0) and the world axes over the preview.
    #[serde(default = "yes")]
    pub grid: bool,
    #[serde(default = "yes")]
    pub axes: bool,
}

fn yes() -> bool {
    true
}

impl Prefs {
    /// Puts `path` first in File > Open recent (at most ten).
    pub fn remember(&mut self, path: &std::path::Path) {
        let path = path.canonicalize().unwrap_or_else(|_| path.to_path_buf());
        self.recent.retain(|q| *q != path);
        self.recent.insert(0, path);
        self.recent.truncate(10);
    }
}

impl Default for Prefs {
    fn default() -> Prefs {
        Prefs {
            heatmap: false,
            heat_opacity: 0.6,
            heat_scale: 1.0,
            recent: Vec::new(),
            timings: true,
            export_frame: false,
            grid: true,
            axes: true,
        }
    }
}

const PREFS_KEY: &str = "zeno-prefs";

/// What the preview's highlight depends on: the scene's revision, the selected and the
/// hovered node's identities.
type HighlightKey = (u64, Option<u64>, Option<u64>);

/// What the other selected nodes' ranges depend on: the revision and their identities.
type MoreSelectedKey = (u64, Vec<u64>);

/// A view along an axis, on a number-row key (Blender's numpad keys), Ctrl for the opposite.
pub struct ViewPreset {
    pub name: &'static str,
    pub key: egui::Key,
    pub ctrl: bool,
    pub yaw: f64,
    pub pitch: f64,
}

pub const VIEW_PRESETS: [ViewPreset; 6] = {
    use egui::Key::{Num1, Num3, Num7};
    use std::f64::consts::{FRAC_PI_2, PI};
    const fn v(name: &'static str, key: egui::Key, ctrl: bool, yaw: f64, pitch: f64) -> ViewPreset {
        ViewPreset {
            name,
            key,
            ctrl,
            yaw,
            pitch,
        }
    }
    [
        v("Front", Num1, false, 0.0, 0.0),
        v("Back", Num1, true, PI, 0.0),
        v("Right", Num3, false, FRAC_PI_2, 0.0),
        v("Left", Num3, true, -FRAC_PI_2, 0.0),
        v("Top", Num7, false, 0.0, 1.55),
        v("Bottom", Num7, true, 0.0, -1.55),
    ]
};

pub struct App {
    pub doc: Document,
    /// The selected node's path, kept on the node (by identity) through edits.
    selected: NodePath,
    selected_uid: Option<u64>,
    /// The other selected nodes (Ctrl- or Shift-click), in the order they were selected,
    /// all before the primary selection.
    also: Vec<u64>,
    /// Open the tree at the selection and scroll to it (after a pick in the viewport).
    reveal: bool,
    renaming: Option<panels::Renaming>,
    pub orbit: Orbit,
    pub prefs: Prefs,
    uploads: uploads::Uploads,
    /// The CPU stand-in of a structural edit on a software adapter.
    stand_in: standin::StandIn,
    /// The compiled program of the last valid scene (revision `upload_revision`).
    program: Arc<crate::compile::Program>,
    upload_revision: u64,
    /// Structural edits so far, and the selection (with that count) whose edits the grid
    /// was last proven for (`Uploads::selected`).
    structure: u64,
    prepared: Option<(NodePath, u64)>,
    status: Arc<Mutex<PreviewStatus>>,
    changed_at: Instant,
    gpu: bool,
    message: Option<String>,
    prompt: Option<Prompt>,
    prompt_text: String,
    /// The prompt was just opened: focus its text and select it all.
    prompt_fresh: bool,
    /// What to do once the save that the unsaved-changes prompt asked for succeeds.
    after_save: Option<Pending>,
    export_open: bool,
    export: Option<Export>,
    export_settings: ExportSettings,
    last_autosave: Instant,
    /// The document revision the last autosave wrote (nothing new: no write, no wake-up).
    autosaved_revision: Option<u64>,
    last_file_check: Instant,
    file_stamp: Option<std::time::SystemTime>,
    native: Option<NativeDialog>,
    /// Wakes the UI when the open file changes on disk (no polling frames).
    watch: Option<Arc<files::FileWatch>>,
    /// Use path prompts instead of native dialogs (none is available, or in tests).
    pub prompts_only: bool,
    /// Closing was confirmed (unsaved edits discarded or saved).
    quit: bool,
    /// The window title last sent.
    title: String,
    /// The viewport's rectangle in points at the last frame, and its size in pixels.
    pub viewport_rect: Option<(egui::Rect, [u32; 2])>,
    /// The scene as opened is to get a stand-in in the viewport's second frame (a software
    /// adapter and a quick stand-in), and has not yet (`viewport`).
    opening: bool,
    /// The status bar's tallest height at the window's width: the bar never shrinks back,
    /// so a line of text that comes and goes cannot resize (and so restart) the preview.
    status_height: (f32, f32),
    pub gizmo_mode: gizmo::Mode,
    pub gizmo_space: gizmo::Space,
    /// The gizmo drag under way, and whether Esc cancelled it (the button is still down).
    drag: Option<gizmo::Drag>,
    drag_cancelled: bool,
    drags: u64,
    /// The tree row under the pointer this frame (its node is outlined in the viewport).
    hovered_uid: Option<u64>,
    /// The view the viewport showed at the last frame.
    last_orbit: Option<Orbit>,
    /// When the window last had input (events, a button or key held).
    last_input: Instant,
    /// The preview's highlight ranges and what they were computed from (revision, selected
    /// and hovered identities): recomputed only when one changes.
    highlight: Option<(HighlightKey, [u32; 4])>,
    /// The other selected nodes' ranges and what they were computed from (revision and
    /// their identities), likewise.
    more_selected_cache: Option<(MoreSelectedKey, Vec<[u32; 2]>)>,
}

/// How far Frame selection (F) backs off beyond the distance at which the selection's
/// bounding sphere just fills the view's height (at 1.1 a sphere filled the viewport and
/// was clipped at its top).
pub const FRAME_MARGIN: f64 = 1.5;

impl App {
    /// The editor on `doc`; `cc` brings the wgpu render state and stored preferences.
    pub fn new(cc: &eframe::CreationContext<'_>, doc: Document) -> App {
        install_fallback_fonts(&cc.egui_ctx);
        let mut unusable = None;
        // See `Uploads::interpret`.
        let interpret = cc
            .wgpu_render_state
            .as_ref()
            .is_some_and(|rs| rs.adapter.get_info().device_type != wgpu::DeviceType::Cpu);
        let gpu = match &cc.wgpu_render_state {
            Some(rs) => {
                // GPU errors are reported, never a panic of the whole editor.
                rs.device
                    .on_uncaptured_error(Arc::new(|e| eprintln!("zeno: GPU error: {e}")));
                match ViewportResources::new(rs) {
                    Ok(res) => {
                        rs.renderer.write().callback_resources.insert(res);
                        true
                    }
                    Err(e) => {
                        unusable = Some(e);
                        false
                    }
                }
            }
            None => false,
        };
        let mut prefs: Prefs = cc
            .storage
            .and_then(|s| eframe::get_value(s, PREFS_KEY))
            .unwrap_or_default();
        // A file opened from the command line is as recent as one opened here.
        if let Some(p) = &doc.path {
            prefs.remember(p);
        }
        let mut app = App::with_doc(doc, prefs, gpu, interpret);
        if autosave_path().is_some_and(|p| p.exists()) {
            app.message =
                Some("unsaved work from an earlier session: File > Recover autosave".into());
        }
        if let Some(e) = unusable {
            eprintln!("zeno: {e}");
            app.message = Some(e);
        }
        app
    }

    fn with_doc(doc: Document, prefs: Prefs, gpu: bool, interpret: bool) -> App {
        let scene = doc.scene().clone();
        let prog = compile(&scene.root, scene.render.max_distance());
        let file_stamp = doc.path.as_ref().and_then(|p| files::modified(p));
        let root_uid = doc.uid(&[]);
        let stand_in = standin::StandIn::default();
        let opening = gpu && !interpret && standin::quick(&prog);
        App {
            orbit: Orbit::from_camera(&scene.camera),
            uploads: uploads::Uploads::new(&scene, &prog, interpret, stand_in.gate()),
            stand_in,
            program: Arc::new(prog),
            upload_revision: doc.revision,
            structure: 0,
            prepared: None,
            export_settings: ExportSettings::for_document(&scene, &doc.suggested_path()),
            doc,
            selected: vec![],
            selected_uid: root_uid,
            also: Vec::new(),
            reveal: false,
            renaming: None,
            prefs,
            status: Arc::new(Mutex::new(PreviewStatus::default())),
            changed_at: Instant::now(),
            gpu,
            message: None,
            prompt: None,
            prompt_text: String::new(),
            prompt_fresh: false,
            after_save: None,
            export_open: false,
            export: None,
            last_autosave: Instant::now(),
            autosaved_revision: None,
            last_file_check: Instant::now(),
            file_stamp,
            native: None,
            watch: None,
            prompts_only: std::env::var_os("ZENO_NO_NATIVE_DIALOGS").is_some(),
            quit: false,
            title: String::new(),
            viewport_rect: None,
            opening,
            status_height: (0.0, 0.0),
            gizmo_mode: gizmo::Mode::default(),
            gizmo_space: gizmo::Space::default(),
            drag: None,
            drag_cancelled: false,
            drags: 0,
            hovered_uid: None,
            last_orbit: None,
            last_input: Instant::now(),
            highlight: None,
            more_selected_cache: None,
        }
    }

    /// The selected node's path.
    pub fn selected(&self) -> &NodePath {
        &self.selected
    }

    /// Selects the node at `path` alone (and remembers it by identity).
    pub fn select(&mut self, path: NodePath) {
        self.also.clear();
        self.selected_uid = self.doc.uid(&path);
        self.selected = path;
    }

    /// Every selected node, in the order selected (the primary last).
    pub fn selection(&self) -> Vec<NodePath> {
        let mut out: Vec<NodePath> = self
            .also
            .iter()
            .filter_map(|u| self.doc.path_of_uid(*u))
            .collect();
        out.push(self.selected.clone());
        out
    }

    /// Ctrl-click: adds the node at `path` to the selection as its primary, or takes it out
    /// when it is selected (the one selected before it becomes the primary).
    pub fn toggle_select(&mut self, path: NodePath) {
        let Some(uid) = self.doc.uid(&path) else {
            return;
        };
        if self.selected_uid == Some(uid) {
            if let Some(prev) = self.also.pop() {
                self.selected_uid = Some(prev);
                self.follow_selection();
            }
        } else if let Some(i) = self.also.iter().position(|u| *u == uid) {
            self.also.remove(i);
        } else {
            if let Some(u) = self.selected_uid {
                self.also.push(u);
            }
            self.selected_uid = Some(uid);
            self.selected = path;
        }
    }

    /// Shift-click: selects the siblings from the primary selection to `path` when they share
    /// a parent (in the tree's order), else adds `path` as Ctrl-click does.
    pub fn extend_select(&mut self, path: NodePath) {
        let sel = self.selected.clone();
        match (sel.split_last(), path.split_last()) {
            (Some((Step::Children(a), pa)), Some((Step::Children(b), pb))) if pa == pb => {
                let (a, b) = (*a, *b);
                let step = if b >= a { 1 } else { -1 };
                let mut i = a as i64;
                while i != b as i64 {
                    i += step;
                    let mut p = pa.to_vec();
                    p.push(Step::Children(i as usize));
                    if !self.selection().contains(&p) {
                        self.toggle_select(p);
                    }
                }
                // The clicked row ends up primary even when it was already selected.
                if self.selected != path {
                    self.toggle_select(path.clone());
                    self.toggle_select(path);
                }
            }
            _ => {
                if !self.selection().contains(&path) {
                    self.toggle_select(path);
                }
            }
        }
    }

    /// One-click CSG: the selected nodes move under a new operation (see
    /// [`crate::document::COMBINE`]), which becomes the selection; a smooth one gets a blend
    /// radius of half the smallest selected object's bounding radius (a fillet that shows).
    pub fn combine(&mut self, kind: &str, op: Option<&str>) {
        let sel = self.selection();
        let radius = op.map(|_| {
            let smallest = sel
                .iter()
                .filter_map(|p| {
                    let i = self.doc.index_of(&crate::document::carrier(p))?;
                    self.program.nodes.get(i)?.info.bound.map(|b| b.radius)
                })
                .fold(f64::INFINITY, f64::min);
            if smallest.is_finite() {
                round2(0.5 * smallest)
            } else {
                0.1
            }
        });
        match self.doc.combine(&sel, kind, op, radius) {
            Ok(p) => self.select(p),
            Err(e) => self.message = Some(e),
        }
    }

    /// Puts the selection back on its node after edits moved it; a deleted node leaves the
    /// root selected.
    fn follow_selection(&mut self) {
        let doc = &self.doc;
        self.also.retain(|u| doc.path_of_uid(*u).is_some());
        let now = self.selected_uid.and_then(|u| self.doc.path_of_uid(u));
        match now {
            Some(p) => self.selected = p,
            None => self.select(vec![]),
        }
    }

    /// Deletes the selected nodes (in one step) and selects the primary's parent.
    fn delete_selected(&mut self) {
        let sel = self.selected.clone();
        // By identity: removing the other nodes can shift the parent's path.
        let parent = self.doc.uid(&sel[..sel.len().saturating_sub(1)]);
        match self.doc.delete_all(&self.selection()) {
            Ok(()) => {
                let p = parent
                    .and_then(|u| self.doc.path_of_uid(u))
                    .unwrap_or_default();
                self.select(p);
            }
            Err(e) => self.message = Some(e),
        }
    }

    /// Puts the selected node's JSON on the system clipboard (Ctrl+C).
    fn copy_selected(&mut self, ctx: &egui::Context) {
        if let Some(text) = self.doc.node_text(&self.selected) {
            ctx.copy_text(text);
            self.message = Some("copied the node's JSON".into());
        }
    }

    /// Pastes a node's JSON after the selection (Ctrl+V), or says why it is not a node.
    fn paste(&mut self, text: &str) {
        let sel = self.selected.clone();
        match self.doc.paste(&sel, text) {
            Ok(p) => self.select(p),
            Err(e) => self.message = Some(e),
        }
    }

    /// Duplicates the selection beside itself (Ctrl+D).
    pub fn duplicate_selected(&mut self) {
        let sel = self.selected.clone();
        if let Some(p) = self.doc.duplicate(&sel) {
            self.select(p);
        }
    }

    /// Starts renaming the selected node in the tree.
    fn start_rename(&mut self) {
        let name = self
            .doc
            .node(&self.selected)
            .and_then(|v| v.get("name"))
            .and_then(serde_json::Value::as_str)
            .unwrap_or("")
            .to_string();
        self.renaming = self
            .doc
            .uid(&self.selected)
            .map(|u| panels::Renaming::new(u, name));
    }

    /// The compiled program of the scene the viewport shows.
    pub fn program(&self) -> Arc<crate::compile::Program> {
        self.program.clone()
    }

    /// Whether structural edits get a CPU stand-in while their pipeline compiles (a
    /// software adapter; hardware ones show the universal interpreter instead).
    pub fn stands_in(&self) -> bool {
        self.gpu && !self.uploads.interprets()
    }

    pub fn preview_status(&self) -> PreviewStatus {
        self.status.lock().map(|s| s.clone()).unwrap_or_default()
    }

    fn sync_upload(&mut self) {
        self.uploads.poll();
        if self.upload_revision != self.doc.revision {
            // The edit-to-frame clock counts the compile and the upload too.
            let edited = Instant::now();
            let scene = self.doc.scene();
            let prog = compile(&scene.root, scene.render.max_distance());
            let before = self.uploads.current.shader.topology_hash;
            // A CPU stand-in is traced for an edit on a software adapter that makes a new
            // pipeline, or restructures a large scene whose looped code's first pass takes
            // lavapipe 250-650 ms (the city), at the viewport's size of the last frame, where
            // it is quick (`standin::quick`). The grid thread, which the update may start,
            // waits for it.
            let structural = !crate::compile::wgsl::pruned::same_topology(&self.program, &prog);
            let viewport = self.viewport_rect.map(|(_, size)| size);
            // (`quick` costs a few milliseconds on the city: not for value edits.)
            let may = viewport.is_some() && self.stands_in();
            let held = may && structural && standin::quick(&prog);
            if held {
                self.stand_in.hold();
            }
            self.uploads.update(scene, &prog, self.doc.continuing());
            let prog = Arc::new(prog);
            let new_pipeline = self.uploads.current.shader.topology_hash != before;
            let slow_first_pass = matches!(
                self.uploads.current.shader_code,
                crate::compile::wgsl::Code::Looped | crate::compile::wgsl::Code::Pruned
            ) && structural;
            match viewport {
                Some(size)
                    if may
                        && (slow_first_pass || new_pipeline)
                        && (held || standin::quick(&prog)) =>
                {
                    self.stand_in.request(
                        self.doc.revision,
                        scene,
                        prog.clone(),
                        self.orbit.camera(),
                        size,
                    );
                }
                _ => self.stand_in.release(),
            }
            self.program = prog;
            self.upload_revision = self.doc.revision;
            self.changed_at = edited;
            self.structure += structural as u64;
            self.follow_selection();
        }
        // A new selection: the grid thread proves the grid for its edits meanwhile, so that
        // the first one is as quick as the next.
        let want = (self.selected.clone(), self.structure);
        if self.prepared.as_ref() != Some(&want) {
            let id = self.doc.index_of(&self.selected).map(|i| i as u64);
            let nodes = &self.program.nodes;
            if let Some(node) = id.and_then(|id| nodes.iter().position(|n| n.id.0 == id)) {
                self.uploads.selected(node);
            }
            self.prepared = Some(want);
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
            // Text fields take their own clipboard events; elsewhere they act on nodes.
            for e in ctx.input(|i| i.events.clone()) {
                match e {
                    egui::Event::Copy => self.copy_selected(ctx),
                    egui::Event::Cut => {
                        self.copy_selected(ctx);
                        self.delete_selected();
                    }
                    egui::Event::Paste(text) => self.paste(&text),
                    _ => {}
                }
            }
            if hit(cmd, Key::D) {
                self.duplicate_selected();
            }
            let plain = ctx.input(|i| !i.modifiers.command && !i.modifiers.alt);
            for (key, mode) in [
                (Key::W, gizmo::Mode::Translate),
                (Key::E, gizmo::Mode::Rotate),
                (Key::R, gizmo::Mode::Scale),
            ] {
                if plain && ctx.input(|i| i.key_pressed(key)) {
                    self.gizmo_mode = mode;
                }
            }
            for v in &VIEW_PRESETS {
                if ctx.input(|i| i.key_pressed(v.key) && i.modifiers.command == v.ctrl) {
                    self.orbit.yaw = v.yaw;
                    self.orbit.pitch = v.pitch;
                }
            }
            if ctx.input(|i| i.key_pressed(Key::Num0)) {
                self.orbit = Orbit::from_camera(&self.doc.scene().camera);
            }
            if ctx.input(|i| i.key_pressed(Key::H)) {
                self.prefs.heatmap = !self.prefs.heatmap;
            }
            if ctx.input(|i| i.key_pressed(Key::F)) {
                self.frame_selection();
            }
            if ctx.input(|i| i.key_pressed(Key::Delete)) {
                self.delete_selected();
            }
            if ctx.input(|i| i.key_pressed(Key::F2)) {
                self.start_rename();
            }
        }
        self.follow_selection();
    }

    /// Points the view at the selected node's bounding sphere (F).
    pub fn frame_selection(&mut self) {
        let prog = self.program.clone();
        let idx = self.doc.index_of(&self.selected).unwrap_or(0);
        // Bounds are in the node's own space: the transforms above it place it in the world
        // (the largest axis scale for the radius).
        let world = self.doc.world_of(&self.selected);
        let own = prog.nodes.get(idx).and_then(|n| n.info.bound);
        let bound = own.map(|b| {
            let m = world.matrix3;
            let scale = (m.x_axis.length())
                .max(m.y_axis.length())
                .max(m.z_axis.length());
            (world.transform_point3(b.center), b.radius * scale)
        });
        let bound = bound.or(prog.root().info.bound.map(|b| (b.center, b.radius)));
        if let Some((center, radius)) = bound {
            self.orbit.target = center;
            let half = (self.orbit.fov_y.unwrap_or(40.0).to_radians() * 0.5).sin();
            // The bound fills two thirds of the view's height: room around it.
            self.orbit.distance = (radius / half.max(0.05)).max(1e-3) * FRAME_MARGIN;
            self.changed_at = Instant::now();
        }
    }

    /// Adds a node of `kind` under `path` where the view looks: a bounded primitive touches
    /// the surface under the view's centre from the viewer's side (or sits at the orbit's
    /// focus when the centre sees background), about a tenth of the view high.
    pub fn add_in_view(&mut self, path: &[Step], kind: &str) -> Option<NodePath> {
        let cam = self.orbit.camera();
        let eye = cam.eye;
        let dir = (cam.target - cam.eye).normalize_or(glam::DVec3::NEG_Z);
        let hit = self.march_ray(eye, dir, 1e-3).map(|(_, t)| t);
        let tan = (cam.fov_y_deg().to_radians() * 0.5).tan();
        self.doc.add_placed(path, kind, |b| {
            let t = hit.unwrap_or(self.orbit.distance);
            let radius = 0.1 * 2.0 * t * tan;
            let scale = round2(radius / b.radius.max(1e-9));
            let r = b.radius * scale;
            // Keep the new node between the viewer and what it looks at.
            let at = match hit {
                Some(t) => eye + dir * (t - r).max(0.5 * t),
                None => self.orbit.target,
            };
            // Millimetres of a unit are plenty for a starting place, and read well in files.
            let at = ((at - b.center * scale) * 1000.0).round() / 1000.0;
            Some((at, scale))
        })
    }

    /// The program indices of the subtree of the node with identity `uid` (a half-open
    /// range; empty when it is not in the compiled scene).
    fn program_range(&self, uid: Option<u64>) -> [u32; 2] {
        let Some(path) = uid.and_then(|u| self.doc.path_of_uid(u)) else {
            return [0, 0];
        };
        let Some(first) = self.doc.index_of(&path) else {
            return [0, 0];
        };
        // Preorder: the subtree is the run of nodes from it.
        let end = first + self.doc.subtree_len(&path);
        let inside = |i: &usize| (first..end).contains(&(self.program.nodes[*i].id.0 as usize));
        let n = self.program.nodes.len();
        match ((0..n).find(inside), (0..n).rev().find(inside)) {
            (Some(lo), Some(hi)) => [lo as u32, hi as u32 + 1],
            _ => [0, 0],
        }
    }

    /// The preview's highlight: the selection's subtree (tinted and outlined) and the
    /// hovered tree row's (outlined), as program index ranges.
    pub fn highlight(&mut self) -> [u32; 4] {
        let key = (self.upload_revision, self.selected_uid, self.hovered_uid);
        if let Some((k, h)) = self.highlight
            && k == key
        {
            return h;
        }
        // The whole scene selected tints everything: say nothing instead.
        let sel = if self.selected.is_empty() {
            [0, 0]
        } else {
            self.program_range(self.selected_uid)
        };
        let hov = self.program_range(self.hovered_uid);
        let h = [sel[0], sel[1], hov[0], hov[1]];
        self.highlight = Some((key, h));
        h
    }

    /// The other selected nodes' subtrees (besides the primary's in [`App::highlight`]), as
    /// program index ranges, in the order selected.
    pub fn more_selected(&mut self) -> Vec<[u32; 2]> {
        if let Some(((rev, also), ranges)) = &self.more_selected_cache
            && *rev == self.upload_revision
            && *also == self.also
        {
            return ranges.clone();
        }
        let ranges: Vec<[u32; 2]> = self
            .also
            .iter()
            .map(|u| self.program_range(Some(*u)))
            .filter(|[lo, hi]| lo < hi)
            .collect();
        let key = (self.upload_revision, self.also.clone());
        self.more_selected_cache = Some((key, ranges.clone()));
        ranges
    }

    /// Marches a ray through the scene with its render settings: the evaluator and the
    /// distance to the hit, if it hits (picking and placement).
    fn march_ray(
        &self,
        eye: glam::DVec3,
        dir: glam::DVec3,
        pixel_angle: f64,
    ) -> Option<(crate::eval::Evaluator<'_>, f64)> {
        let scene = self.doc.scene();
        let mp = crate::trace::march::MarchParams {
            max_steps: scene.render.max_steps(),
            max_distance: scene.render.max_distance(),
            epsilon: scene.render.epsilon(),
            pixel_angle,
            relax: 1.0,
        };
        let mut ev = crate::eval::Evaluator::new(&self.program);
        let m = crate::trace::march::march(&mut ev, eye, dir, &mp);
        (m.outcome == crate::trace::march::Outcome::Hit).then_some((ev, m.t))
    }

    /// The node under viewport pixel (x, y) of a w x h view: a CPU ray through the scene's
    /// evaluator; the leaf whose value is nearest zero at the hit is the node hit.
    pub fn pick(&self, x: u32, y: u32, w: u32, h: u32) -> Option<NodePath> {
        let prog = &*self.program;
        let cam = crate::trace::RayCamera::new(&self.orbit.camera(), w.max(1), h.max(1));
        let dir = cam.ray(x, y);
        let (mut ev, t) = self.march_ray(cam.eye, dir, cam.pixel_angle)?;
        ev.eval(cam.eye + dir * t);
        let vals = ev.node_values();
        let leaf = (0..prog.nodes.len())
            .filter(|&i| prog.kids(i).is_empty())
            .min_by(|&a, &b| vals[a].abs().total_cmp(&vals[b].abs()))?;
        self.doc.path_of(prog.nodes[leaf].id)
    }

    fn poll_export(&mut self) {
        if let Some(r) = self.export.as_ref().and_then(Export::poll) {
            self.message = Some(match r {
                Ok(m) | Err(m) => m,
            });
            self.export = None;
        }
    }

    /// The export renders what the frame guide shows: the view's camera, narrowed to the
    /// guide, at the export's size.
    fn start_export(&mut self) {
        let s = self.export_settings.clone();
        let mut scene = self.doc.scene().clone();
        if let Some((rect, _)) = self.viewport_rect {
            scene.camera = export::export_camera(
                &self.orbit.camera(),
                rect.size().into(),
                [s.width, s.height],
            );
        }
        let started = if s.mesh {
            Export::spawn_mesh(scene, &s)
        } else {
            Export::spawn(scene, &s)
        };
        match started {
            Ok(e) => self.export = Some(e),
            Err(m) => self.message = Some(m),
        }
    }

    /// The window title: the document's name, marked while unsaved.
    fn update_title(&mut self, ctx: &egui::Context) {
        let t = format!(
            "{}{} - zeno",
            self.doc.display_name(),
            if self.doc.dirty { " *" } else { "" }
        );
        if t != self.title {
            ctx.send_viewport_cmd(egui::ViewportCommand::Title(t.clone()));
            self.title = t;
        }
    }
}

impl eframe::App for App {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        let ctx = ui.ctx().clone();
        if ctx.input(|i| i.viewport().close_requested()) && self.doc.dirty && !self.quit {
            ctx.send_viewport_cmd(egui::ViewportCommand::CancelClose);
            self.prompt = Some(Prompt::Unsaved(Box::new(Pending::Quit)));
        }
        if self.quit {
            ctx.send_viewport_cmd(egui::ViewportCommand::Close);
        }
        if ctx.input(|i| !i.events.is_empty() || i.pointer.any_down() || !i.keys_down.is_empty()) {
            self.last_input = Instant::now();
        }
        self.shortcuts(&ctx);
        self.poll_export();
        self.poll_native();
        self.background_file_work();
        self.watch_file(&ctx);
        self.uploads.wake_with(&ctx);
        self.sync_upload();
        panels::menu_bar(self, ui);
        panels::status_bar(self, ui);
        panels::tree_panel(self, ui);
        egui::Panel::right("inspector")
            .resizable(true)
            .default_size(300.0)
            .min_size(200.0)
            .show(ui, |ui| {
                // Rows wider than the panel scroll: a box's rows (its path, three numbers and
                // a remove button) widened the panel, and the viewport's resize restarted
                // the preview. The user's own resizing still widens it.
                egui::ScrollArea::both()
                    .auto_shrink([false, true])
                    .show(ui, |ui| inspector::show(self, ui));
            });
        // Edits made above this frame (menus, tree, inspector) reach the viewport now, not
        // a frame later.
        self.sync_upload();
        egui::CentralPanel::default().show(ui, |ui| self.viewport(ui));
        panels::dialogs(self, &ctx);
        self.follow_selection();
        self.update_title(&ctx);
        // Refine while the progressive sequence runs; once it has converged, frames come
        // only from input (and the file watcher, the export's progress, a pending autosave).
        let s = self.preview_status();
        // While the last grid is held for a rebuild, the grid thread wakes the window.
        let held = self.uploads.holds();
        if (!s.progress.finished() || s.compiling) && !held {
            ctx.request_repaint();
        }
        if self.uploads.building() {
            let poll = if held { 100 } else { 30 };
            ctx.request_repaint_after(Duration::from_millis(poll));
        }
        if self.export.is_some() || self.native.is_some() {
            ctx.request_repaint_after(Duration::from_millis(100));
        }
        if self.autosave_due() {
            ctx.request_repaint_after(
                files::AUTOSAVE_EVERY.saturating_sub(self.last_autosave.elapsed()),
            );
        }
    }

    fn save(&mut self, storage: &mut dyn eframe::Storage) {
        eframe::set_value(storage, PREFS_KEY, &self.prefs);
    }
}

impl App {
    fn viewport(&mut self, ui: &mut egui::Ui) {
        self.gizmo_toolbar(ui);
        let rect = ui.available_rect_before_wrap();
        let response = ui.allocate_rect(rect, egui::Sense::click_and_drag());
        let ppp = ui.ctx().pixels_per_point();
        let size = [
            (rect.width() * ppp).round().max(1.0) as u32,
            (rect.height() * ppp).round().max(1.0) as u32,
        ];
        // The scene as opened gets a stand-in while its pipeline compiles (the city's coarse
        // pass alone takes lavapipe 20-40 s), traced in the second frame, once the panels
        // have settled (a later resize stretches it: `Renderer::show_image`).
        let second = self.viewport_rect.is_some();
        self.viewport_rect = Some((rect, size));
        if second && self.opening {
            self.opening = false;
            self.stand_in.request(
                self.doc.revision,
                self.doc.scene(),
                self.program.clone(),
                self.orbit.camera(),
                size,
            );
        }
        let view = gizmo::View {
            cam: crate::trace::RayCamera::new(&self.orbit.camera(), size[0], size[1]),
            rect,
        };
        let (gizmo_owns, hot) = self.gizmo(ui, &response, &view);
        let before = self.orbit.clone();
        let d = response.drag_delta();
        let shift = ui.input(|i| i.modifiers.shift);
        if gizmo_owns {
            // The pointer moves a handle, not the view.
        } else if response.dragged_by(egui::PointerButton::Primary) && !shift {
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
        if let Some(floor) = grid::floor_height(&self.doc.scene().root) {
            self.orbit.stay_above(&before, floor);
        }
        // Any change of view since the last frame (drags here, keys and menus elsewhere)
        // starts the edit-to-frame clock.
        if self.last_orbit.as_ref() != Some(&self.orbit) {
            self.changed_at = Instant::now();
            self.last_orbit = Some(self.orbit.clone());
        }
        if response.clicked()
            && !gizmo_owns
            && let Some(pos) = response.interact_pointer_pos()
        {
            let local = (pos - rect.min) * ppp;
            let m = panels::click_modifiers(ui);
            if let Some(hit) = self.pick(local.x as u32, local.y as u32, size[0], size[1]) {
                if m.command || m.ctrl || m.shift {
                    // Adds the object under the cursor, at the primary selection's level
                    // when it is a sibling there (Alt: the primitive itself).
                    let p = if m.alt {
                        hit
                    } else {
                        sibling_level(&hit, &self.selected)
                    };
                    self.toggle_select(p);
                } else {
                    // Alt reaches the primitive itself in one click; a click that stops
                    // above it says so (deep scenes take a click per level).
                    let p = if m.alt {
                        hit.clone()
                    } else {
                        click_level(&hit, &self.selected)
                    };
                    if p != hit {
                        self.message = Some("Alt+click selects the primitive itself".into());
                    }
                    self.select(p);
                }
                self.reveal = true;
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
            revision: self.uploads.generation,
            upload: self.uploads.current.clone(),
            quick: self.uploads.quick.clone(),
            stand_in: self
                .stand_in
                .image_for(self.doc.revision, Duration::from_millis(60)),
            stand_in_pending: self.stand_in.pending(self.doc.revision) || self.opening,
            camera: self.orbit.camera(),
            origin: [
                (rect.min.x * ppp).round().max(0.0) as u32,
                (rect.min.y * ppp).round().max(0.0) as u32,
            ],
            size,
            mode,
            heat_scale: self.prefs.heat_scale,
            grid: grid::GridUniforms::new(
                &view.cam,
                grid::spacing_for(self.orbit.distance),
                grid::ground_height(&self.doc.scene().root),
                (self.prefs.grid, self.prefs.axes),
                self.doc.scene().render.max_distance(),
            ),
            highlight: self.highlight(),
            more_selected: self.more_selected(),
            focus: (self.gizmo_frame(&view))
                .and_then(|f| view.project(f.center))
                .map(|p| [(p.x - rect.min.x) * ppp, (p.y - rect.min.y) * ppp]),
            budget: Duration::from_millis(25),
            idle: self.last_input.elapsed() > Duration::from_millis(500),
            hold: self.uploads.holds(),
            status: self.status.clone(),
            changed_at: self.changed_at,
        };
        ui.painter()
            .add(eframe::egui_wgpu::Callback::new_paint_callback(rect, frame));
        self.draw_gizmo(ui, &view, hot);
        if self.prefs.heatmap {
            panels::heat_legend(self, ui, rect);
        }
        if self.export_open && !self.export_settings.mesh || self.prefs.export_frame {
            panels::export_frame(self, ui, rect);
        }
    }
}

/// egui's own widgets draw symbols the default font lacks (the colour picker's copy button):
/// the emoji fonts egui ships serve as fallbacks, so no glyph shows as a box.
fn install_fallback_fonts(ctx: &egui::Context) {
    use egui::epaint::text::{FontInsert, FontPriority, InsertFontFamily};
    for (name, data) in [
        ("noto-emoji", epaint_default_fonts::NOTO_EMOJI_REGULAR),
        ("emoji-icons", epaint_default_fonts::EMOJI_ICON),
    ] {
        ctx.add_font(FontInsert::new(
            name,
            egui::FontData::from_static(data),
            vec![InsertFontFamily {
                family: egui::FontFamily::Proportional,
                priority: FontPriority::Lowest,
            }],
        ));
    }
}

/// Starts the editor window on `path` (or the built-in default scene).
pub fn run(path: Option<PathBuf>) -> Result<(), String> {
    let doc = match &path {
        Some(p) => Document::open(p).map_err(|e| e.to_string())?,
        None => Document::new(scene::default_scene()),
    };
    // The preview needs the adapter's own limits (storage buffers, large images): eframe's
    // default device on GL has WebGL 2's, which allow no storage buffers at all.
    let mut setup = eframe::egui_wgpu::WgpuSetupCreateNew::without_display_handle();
    setup.device_descriptor = Arc::new(|adapter| wgpu::DeviceDescriptor {
        label: Some("zeno editor"),
        required_limits: adapter.limits(),
        ..Default::default()
    });
    let wgpu_options = eframe::egui_wgpu::WgpuConfiguration {
        wgpu_setup: eframe::egui_wgpu::WgpuSetup::CreateNew(setup),
        ..Default::default()
    };
    let options = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_title("zeno")
            .with_inner_size([1280.0, 800.0]),
        renderer: eframe::Renderer::Wgpu,
        wgpu_options,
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
    .map_err(|e| {
        format!(
            "the editor window failed: {e}. The editor needs a window and a GPU adapter (on a \
             machine without a GPU, Mesa's lavapipe: apt-get install mesa-vulkan-drivers); \
             headless, `zeno render` does the same job"
        )
    })
}

/// `x` to two significant digits (placements keep files readable).
fn round2(x: f64) -> f64 {
    if !(x.is_finite() && x > 0.0) {
        return 1.0;
    }
    let e = 10f64.powf(x.log10().floor() - 1.0);
    (x / e).round() * e
}

/// The node a viewport click selects when its ray hits the leaf at `hit`: one level below
/// the selection when the selection contains the hit (so clicking again goes deeper), else
/// the top-level object (the root's child on the way to the hit; the root if it is the leaf).
pub fn click_level(hit: &[Step], selected: &[Step]) -> NodePath {
    if selected.len() < hit.len() && hit.starts_with(selected) {
        hit[..selected.len() + 1].to_vec()
    } else {
        hit[..hit.len().min(1)].to_vec()
    }
}

/// The node a Ctrl-click on the leaf at `hit` adds: the node at the selection's depth when
/// the hit lies under the selection's parent (a sibling object in the same group), else the
/// top-level object.
pub fn sibling_level(hit: &[Step], selected: &[Step]) -> NodePath {
    let depth = selected.len();
    if depth > 0 && hit.len() >= depth && hit[..depth - 1] == selected[..depth - 1] {
        hit[..depth].to_vec()
    } else {
        hit[..hit.len().min(1)].to_vec()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clicks_select_the_object_then_go_one_level_deeper() {
        use Step::{Child, Children};
        let hit = vec![Children(1), Children(1), Child];
        let mut sel = vec![];
        let mut seen = vec![];
        for _ in 0..4 {
            sel = click_level(&hit, &sel);
            seen.push(sel.clone());
        }
        assert_eq!(
            seen,
            vec![
                hit[..1].to_vec(),
                hit[..2].to_vec(),
                hit.clone(),
                hit[..1].to_vec()
            ],
            "object, then each level down to the primitive, then back to the object"
        );
        // A click on another object selects that object, not a level inside it.
        assert_eq!(
            click_level(&[Children(2), Child], &hit[..2]),
            vec![Children(2)]
        );
        assert_eq!(click_level(&[], &[]), Vec::<Step>::new(), "a leaf root");
    }

    #[test]
    fn ctrl_clicks_add_siblings_at_the_selections_level() {
        use Step::{Child, Children};
        // Inside group 1, a sibling object of the selected child 0 is added at that level.
        let sel = vec![Children(1), Children(0)];
        let hit = vec![Children(1), Children(3), Child];
        assert_eq!(sibling_level(&hit, &sel), vec![Children(1), Children(3)]);
        // Outside the selection's group: the top-level object.
        assert_eq!(
            sibling_level(&[Children(2), Child], &sel),
            vec![Children(2)]
        );
        // With the root selected: the top-level object.
        assert_eq!(sibling_level(&hit, &[]), vec![Children(1)]);
    }
}
