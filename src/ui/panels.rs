//! The editor's panels other than the viewport and inspector: menu bar, node tree, status
//! bar, heatmap legend, and the dialogs (open, save as, unsaved changes, export).

use super::export::AA_CHOICES;
use super::{App, Pending, Prompt};
use crate::document::{Document, Ids, NodePath, Step, categories, child_steps};
use eframe::egui;
use serde_json::Value;
use std::path::PathBuf;

pub fn menu_bar(app: &mut App, ui: &mut egui::Ui) {
    egui::Panel::top("menu").show(ui, |ui| {
        egui::MenuBar::new().ui(ui, |ui| {
            ui.menu_button("File", |ui| {
                if ui
                    .button("New (Ctrl+N)")
                    .on_hover_text("an empty scene: a ground plane under one key light")
                    .clicked()
                {
                    app.request(Pending::New);
                }
                ui.menu_button("New from template", |ui| {
                    for (name, _) in crate::scene::ASSET_SCENES {
                        if ui.button(name).clicked() {
                            app.request(Pending::Template(name.to_string()));
                        }
                    }
                });
                if ui.button("Open... (Ctrl+O)").clicked() {
                    app.ask_path(false);
                }
                if ui.button("Open path...").clicked() {
                    app.open_prompt(Prompt::Open);
                }
                ui.menu_button("Open recent", |ui| {
                    for p in app.prefs.recent.clone() {
                        if ui.button(p.display().to_string()).clicked() {
                            app.request(Pending::Open(p));
                        }
                    }
                });
                if ui.button("Save (Ctrl+S)").clicked() {
                    app.save(None);
                }
                if ui.button("Save as... (Ctrl+Shift+S)").clicked() {
                    app.ask_path(true);
                }
                // Always there (greyed out without an autosave), so the items below stay
                // put when saving removes the autosave.
                let autosave = super::autosave_path().filter(|p| p.exists());
                let recover =
                    ui.add_enabled(autosave.is_some(), egui::Button::new("Recover autosave"));
                if let Some(p) = autosave.filter(|_| recover.clicked()) {
                    app.request(Pending::Recover(p));
                }
                ui.separator();
                if ui.button("Export image...").clicked() {
                    app.export_open = true;
                    app.export_settings.mesh = false;
                }
                if ui.button("Export mesh...").clicked() {
                    app.export_open = true;
                    app.export_settings.mesh = true;
                }
            });
            ui.menu_button("Edit", |ui| {
                if ui
                    .add_enabled(app.doc.can_undo(), egui::Button::new("Undo (Ctrl+Z)"))
                    .clicked()
                {
                    app.doc.undo();
                    app.follow_selection();
                }
                if ui
                    .add_enabled(app.doc.can_redo(), egui::Button::new("Redo (Ctrl+Shift+Z)"))
                    .clicked()
                {
                    app.doc.redo();
                    app.follow_selection();
                }
                ui.separator();
                // The keys act on nodes when no text field has the focus.
                ui.label("Copy, cut, paste a node: Ctrl+C, X, V (as JSON)");
                if ui.button("Duplicate (Ctrl+D)").clicked() {
                    app.duplicate_selected();
                }
            });
            ui.menu_button("View", |ui| {
                ui.checkbox(&mut app.prefs.heatmap, "Step heatmap (H)");
                ui.checkbox(&mut app.prefs.timings, "Timings in the status bar");
                ui.checkbox(&mut app.prefs.export_frame, "Export frame guide");
                ui.checkbox(&mut app.prefs.grid, "Ground grid");
                ui.checkbox(&mut app.prefs.axes, "World axes");
                if ui.button("Frame selection (F)").clicked() {
                    app.frame_selection();
                }
                for v in &super::VIEW_PRESETS {
                    let key = format!("{}{}", if v.ctrl { "Ctrl+" } else { "" }, v.key.name());
                    if ui.button(format!("{} ({key})", v.name)).clicked() {
                        app.orbit.yaw = v.yaw;
                        app.orbit.pitch = v.pitch;
                    }
                }
                if ui.button("Scene camera (0)").clicked() {
                    app.orbit = super::Orbit::from_camera(&app.doc.scene().camera);
                }
                if ui.button("Reset panels and preferences").clicked() {
                    ui.ctx().memory_mut(|m| *m = Default::default());
                    app.prefs = Default::default();
                }
            });
        });
    });
}

/// Seconds as the status bar says them: "850 ms", "12 s", "3 min 5 s".
fn duration_words(d: std::time::Duration) -> String {
    let s = d.as_secs_f64();
    if s < 1.0 {
        format!("{:.0} ms", s * 1e3)
    } else if s < 60.0 {
        format!("{s:.0} s")
    } else {
        format!("{} min {} s", (s / 60.0) as u64, (s % 60.0) as u64)
    }
}

/// The status bar: the export's progress and the last message, where the preview stands
/// (level or samples of the cap, the last pass's time, the time left to converge), and the
/// document.
pub fn status_bar(app: &mut App, ui: &mut egui::Ui) {
    // Its height only grows at a given width (`App::status_height`): on the city, the "CPU
    // preview after" label wrapped the bar to two lines and left with the first pass, and
    // each change of height resized the viewport, which restarted the preview and put up
    // the stand-in again, so the preview never got past its first level.
    let width = ui.max_rect().width();
    if app.status_height.0 != width {
        app.status_height = (width, 0.0);
    }
    let shown = egui::Panel::bottom("status")
        .min_size(app.status_height.1)
        .show(ui, |ui| {
            // Wrapped, with the export and the last message first: on a long line (the
            // molecule's grid and timings) they ran past the window's edge.
            ui.horizontal_wrapped(|ui| {
                if let Some(e) = &app.export {
                    let (f, left) = e.progress();
                    ui.add(
                        egui::ProgressBar::new(f)
                            .desired_width(120.0)
                            .show_percentage(),
                    );
                    if let Some(l) = left {
                        ui.label(format!("{} left", duration_words(l)));
                    }
                    if ui.button("Cancel export").clicked() {
                        e.cancel.store(true, std::sync::atomic::Ordering::Relaxed);
                    }
                }
                if let Some(m) = &app.message {
                    ui.label(format!("{m} ·"));
                }
                let s = app.preview_status();
                let p = s.progress;
                let times = app.prefs.timings;
                let stage = if p.finished() {
                    let took = s
                        .converged_after
                        .filter(|_| times)
                        .map(|d| format!(" in {}", duration_words(d)))
                        .unwrap_or_default();
                    format!("converged: {} samples{took}", p.samples)
                } else if p.level + 1 == crate::gpu::LEVEL_BLOCKS.len() {
                    "full resolution, first pass".to_string()
                } else if p.level < crate::gpu::LEVEL_BLOCKS.len() {
                    format!(
                        "level 1/{} of full resolution",
                        crate::gpu::LEVEL_BLOCKS[p.level]
                    )
                } else {
                    format!(
                        "full resolution, {} of {} samples",
                        p.samples,
                        crate::gpu::MAX_SAMPLES
                    )
                };
                ui.label(stage);
                if !p.finished() && times {
                    if let Some(ms) = s.pass_ms {
                        ui.label(format!(
                            "· pass {}",
                            duration_words(std::time::Duration::from_secs_f64(ms / 1e3))
                        ));
                    }
                    if let Some(eta) = s.eta {
                        ui.label(format!("· converges in about {}", duration_words(eta)));
                    }
                }
                if times {
                    ui.label(format!(
                        "· preview {:.0} ms a frame · shader build {:.0} ms ({} built)",
                        s.frame_ms, s.build_ms, s.builds
                    ));
                    if let Some(t) = s.updated_after {
                        ui.label(format!("· edit to frame {:.0} ms", t.as_secs_f64() * 1e3));
                    }
                }
                let up = &app.uploads.current;
                if app.uploads.building() {
                    ui.label("· pruning the scene's grid for the edit");
                } else if times && let (Some(ms), Some(c)) = (up.prune_ms, &up.cells) {
                    // A build afresh keeps nothing: "0 kept" read as if work were lost.
                    ui.label(match c.blocks_kept {
                        0 => format!("· grid pruned in {ms:.0} ms ({} blocks)", c.blocks_pruned),
                        kept => format!(
                            "· grid rebuilt in {ms:.0} ms ({} blocks pruned again, {kept} kept)",
                            c.blocks_pruned
                        ),
                    });
                }
                if s.compiling {
                    ui.label(match s.stand_in_after {
                        Some(t) => format!(
                            "· compiling the shader; CPU preview after {:.0} ms",
                            t.as_secs_f64() * 1e3
                        ),
                        None => "· compiling the scene's shader in the background".to_string(),
                    });
                } else if let Some(t) = s.stand_in_after {
                    // Until the preview's first pass has drawn over it.
                    ui.label(format!(
                        "· CPU preview after {:.0} ms",
                        t.as_secs_f64() * 1e3
                    ));
                }
                if let Some(e) = &s.error {
                    ui.colored_label(egui::Color32::LIGHT_RED, format!("shader error: {e}"));
                }
                ui.label(format!(
                    "· {}{}",
                    app.doc.display_name(),
                    if app.doc.dirty { " *" } else { "" }
                ));
            });
        });
    app.status_height.1 = app.status_height.1.max(shown.response.rect.height());
}

/// Adds a categorised "add node" menu; returns the chosen kind.
pub fn kind_menu(ui: &mut egui::Ui, label: &str, filter: impl Fn(&str) -> bool) -> Option<String> {
    let mut chosen = None;
    ui.menu_button(label, |ui| {
        for (cat, kinds) in categories() {
            let kinds: Vec<&str> = kinds.into_iter().filter(|k| filter(k)).collect();
            if kinds.is_empty() {
                continue;
            }
            ui.menu_button(cat, |ui| {
                for k in kinds {
                    if ui.button(k).clicked() {
                        chosen = Some(k.to_string());
                    }
                }
            });
        }
    });
    chosen
}

pub fn tree_panel(app: &mut App, ui: &mut egui::Ui) {
    // At most under half the window: a deep node revealed (the molecule's spheres nest a
    // thousand blends deep) widened the panel with its indentation until it covered the
    // viewport and pushed the inspector off the window, a layout the next session restored.
    let most = (0.45 * ui.available_width()).max(240.0);
    egui::Panel::left("tree")
        .resizable(true)
        .default_size(240.0)
        .max_size(most)
        .show(ui, |ui| {
            ui.horizontal_wrapped(|ui| {
                let sel = app.selected.clone();
                if let Some(k) = kind_menu(ui, "Add", |_| true)
                    && let Some(p) = app.add_in_view(&sel, &k)
                {
                    app.select(p);
                }
                if let Some(k) = kind_menu(ui, "Wrap", |k| {
                    crate::document::arity(k) != crate::document::Arity::Leaf
                }) {
                    // The new wrapper takes the node's place: select it, to edit it at once.
                    if app.doc.wrap(&sel, &k) {
                        app.select(sel.clone());
                    }
                }
                let from = app.doc.node(&sel).map(Document::label).unwrap_or_default();
                let arity = app
                    .doc
                    .node(&sel)
                    .and_then(|v| v.get("type"))
                    .and_then(serde_json::Value::as_str)
                    .map(crate::document::arity);
                if let Some(k) =
                    kind_menu(ui, "Convert", |k| arity == Some(crate::document::arity(k)))
                    && let Err(e) = app.doc.convert(&sel, &k)
                {
                    app.message = Some(format!("{from}: {e}"));
                }
                let many = !app.also.is_empty();
                ui.menu_button("Combine", |ui| {
                    if !many {
                        ui.label("select two or more nodes: Ctrl- or Shift-click");
                    }
                    for (label, kind, op) in crate::document::COMBINE {
                        if ui.add_enabled(many, egui::Button::new(label)).clicked() {
                            app.combine(kind, op);
                        }
                    }
                })
                .response
                .on_hover_text("the selected nodes under a new operation");
                if ui.button("Unwrap").clicked()
                    && let Err(e) = app.doc.unwrap(&sel)
                {
                    app.message = Some(e);
                }
                if ui.button("Duplicate").clicked()
                    && let Some(p) = app.doc.duplicate(&sel)
                {
                    app.select(p);
                }
                if ui.button("Delete").on_hover_text("Delete key").clicked() {
                    app.delete_selected();
                }
                if ui
                    .button("Rename")
                    .on_hover_text("F2 or double-click")
                    .clicked()
                {
                    app.start_rename();
                }
                if ui.button("Up").on_hover_text("move up").clicked() {
                    move_by(app, -1);
                }
                if ui.button("Down").on_hover_text("move down").clicked() {
                    move_by(app, 1);
                }
            });
            ui.separator();
            let mut cx = TreeCx {
                selected: app.selected.clone(),
                also: app.selection(),
                reveal: std::mem::take(&mut app.reveal),
                renaming: app.renaming.take(),
                clicked: None,
                hovered: None,
                drop: None,
                rename_start: None,
                rename_done: None,
            };
            // Rows deeper than the panel is wide scroll sideways.
            egui::ScrollArea::both()
                .auto_shrink([false, true])
                .show(ui, |ui| {
                    node_row(&mut cx, ui, app.doc.root(), app.doc.ids(), vec![]);
                });
            app.hovered_uid = cx.hovered.and_then(|p| app.doc.uid(&p));
            if let Some((p, m)) = cx.clicked {
                if m.shift {
                    app.extend_select(p);
                } else if m.command || m.ctrl {
                    app.toggle_select(p);
                } else {
                    app.select(p);
                }
            }
            if let Some(p) = cx.rename_start {
                app.select(p);
                app.start_rename();
                cx.renaming = app.renaming.take();
            }
            app.renaming = cx.renaming;
            if let Some((path, name)) = cx.rename_done {
                rename(app, &path, &name);
            }
            if let Some((from, onto)) = cx.drop {
                drop_node(app, &from, &onto);
            }
            // The panels drawn after this one see the selection where its node now is.
            app.follow_selection();
        });
}

/// Renames the node at `path` (an empty name removes the field) in one undo step.
fn rename(app: &mut App, path: &NodePath, name: &str) {
    let name = name.trim();
    let old = app.doc.node(path).and_then(|v| v.get("name")).cloned();
    let new = (!name.is_empty()).then(|| serde_json::Value::String(name.to_string()));
    if old != new {
        app.doc.set_field(path, "name", new, None);
    }
}

/// A dragged row dropped onto another: onto an n-ary node it becomes its last child; onto
/// any other node it is placed right after it in its parent. A drop onto the node itself or
/// into its own subtree does nothing.
fn drop_node(app: &mut App, from: &NodePath, onto: &NodePath) {
    if onto.starts_with(from) {
        return;
    }
    let target = app.doc.node(onto).cloned();
    let result = match target {
        Some(t) if t.get("children").is_some() => {
            let n = child_steps(&t).len();
            app.doc.move_node(from, onto, n)
        }
        _ => match onto.split_last() {
            Some((Step::Children(i), parent)) => app.doc.move_node(from, parent, i + 1),
            _ => Err("drop onto a union, intersection, difference or blend".into()),
        },
    };
    if let Err(e) = result {
        app.message = Some(e);
    }
}

/// An inline rename in the tree: the node's identity and the text typed so far.
#[derive(Clone, Debug)]
pub struct Renaming {
    uid: u64,
    text: String,
    focused: bool,
}

impl Renaming {
    pub fn new(uid: u64, text: String) -> Renaming {
        Renaming {
            uid,
            text,
            focused: false,
        }
    }
}

/// What the rows of one frame report back to the panel.
struct TreeCx {
    selected: NodePath,
    /// The whole selection (the primary included).
    also: Vec<NodePath>,
    /// Open the selected node's ancestors and scroll its row into view (after a pick).
    reveal: bool,
    renaming: Option<Renaming>,
    /// A row clicked, with the click's modifiers (Ctrl and Shift add to the selection).
    clicked: Option<(NodePath, egui::Modifiers)>,
    /// The row under the pointer.
    hovered: Option<NodePath>,
    drop: Option<(NodePath, NodePath)>,
    rename_start: Option<NodePath>,
    rename_done: Option<(NodePath, String)>,
}

/// Moves the selected node up or down among its siblings (the selection follows it).
fn move_by(app: &mut App, by: i64) {
    if let Some((Step::Children(i), parent)) = app.selected.clone().split_last() {
        let j = (*i as i64 + by).max(0) as usize;
        let idx = if by > 0 { j + 1 } else { j };
        let sel = app.selected.clone();
        if let Err(e) = app.doc.move_node(&sel, parent, idx) {
            app.message = Some(e);
        }
        app.follow_selection();
    }
}

/// One row of the tree (and, open, its children's rows). A click selects; a drag starts
/// only once the pointer has moved past egui's click distance, so a click never moves a
/// node; double-click (or F2) renames. Rows are identified by node identity, so expanded
/// state follows a node when it moves and never carries over to another document.
fn node_row(cx: &mut TreeCx, ui: &mut egui::Ui, v: &Value, ids: &Ids, path: NodePath) {
    let kids = child_steps(v);
    let id = ui.make_persistent_id(("node", ids.id));
    let row = |ui: &mut egui::Ui, cx: &mut TreeCx| {
        if let Some(r) = cx.renaming.as_mut().filter(|r| r.uid == ids.id) {
            let edit = ui.add(
                egui::TextEdit::singleline(&mut r.text)
                    .desired_width(140.0)
                    .id(id.with("rename")),
            );
            if !r.focused {
                edit.request_focus();
                r.focused = true;
            }
            let esc = ui.input(|i| i.key_pressed(egui::Key::Escape));
            if esc {
                cx.renaming = None;
            } else if edit.lost_focus() {
                let text = r.text.clone();
                cx.renaming = None;
                cx.rename_done = Some((path.clone(), text));
            }
            return;
        }
        let on = cx.also.contains(&path);
        let r = ui
            .selectable_label(on, Document::label(v))
            .interact(egui::Sense::click_and_drag());
        if r.hovered() {
            cx.hovered = Some(path.clone());
        }
        if r.double_clicked() {
            cx.rename_start = Some(path.clone());
        } else if r.clicked() {
            cx.clicked = Some((path.clone(), click_modifiers(ui)));
        }
        // The row under the press starts the drag (egui hit-tests at the latest pointer
        // position, which a slow frame may already have carried to the next row).
        let (origin, dragging, down) = ui.input(|i| {
            (
                i.pointer.press_origin(),
                i.pointer.is_decidedly_dragging(),
                i.pointer.primary_down(),
            )
        });
        if dragging
            && down
            && origin.is_some_and(|o| r.rect.contains(o))
            && !egui::DragAndDrop::has_any_payload(ui.ctx())
        {
            egui::DragAndDrop::set_payload(ui.ctx(), path.clone());
        }
        let carrying = egui::DragAndDrop::payload::<NodePath>(ui.ctx()).is_some_and(|p| *p == path);
        if carrying {
            ui.ctx().set_cursor_icon(egui::CursorIcon::Grabbing);
            if let Some(pos) = ui.ctx().pointer_latest_pos() {
                egui::Area::new(id.with("dragged"))
                    .order(egui::Order::Tooltip)
                    .fixed_pos(pos + egui::vec2(12.0, 4.0))
                    .interactable(false)
                    .show(ui.ctx(), |ui| {
                        egui::Frame::popup(ui.style()).show(ui, |ui| {
                            ui.label(Document::label(v));
                        });
                    });
            }
        }
        let dragging_other = egui::DragAndDrop::payload::<NodePath>(ui.ctx())
            .is_some_and(|from| !path.starts_with(&from));
        if dragging_other && r.contains_pointer() {
            ui.painter().rect_stroke(
                r.rect,
                2.0,
                ui.visuals().selection.stroke,
                egui::StrokeKind::Inside,
            );
        }
        if r.contains_pointer()
            && ui.input(|i| i.pointer.primary_released())
            && let Some(from) = egui::DragAndDrop::take_payload::<NodePath>(ui.ctx())
        {
            if *from == path {
                // Pressed and released on the same row, only held long: a click.
                cx.clicked = Some((path.clone(), click_modifiers(ui)));
            } else {
                cx.drop = Some(((*from).clone(), path.clone()));
            }
        }
        if on && cx.reveal {
            r.scroll_to_me(Some(egui::Align::Center));
        }
    };
    if kids.is_empty() {
        row(ui, cx);
        return;
    }
    let mut state = egui::collapsing_header::CollapsingState::load_with_default_open(
        ui.ctx(),
        id,
        path.len() < 6,
    );
    if cx.reveal && cx.selected.len() > path.len() && cx.selected.starts_with(&path) {
        state.set_open(true);
    }
    state.show_header(ui, |ui| row(ui, cx)).body(|ui| {
        for ((st, kid), kid_ids) in kids.into_iter().zip(&ids.kids) {
            let mut p = path.clone();
            p.push(st);
            node_row(cx, ui, kid, kid_ids, p);
        }
    });
}

/// The modifiers of this frame's click: the keyboard's state or the pointer event's own
/// (a fast click can come with its modifiers before the key events are seen).
pub fn click_modifiers(ui: &egui::Ui) -> egui::Modifiers {
    ui.input(|i| {
        let mut m = i.modifiers;
        for e in &i.events {
            if let egui::Event::PointerButton { modifiers, .. } = e {
                m = m.plus(*modifiers);
            }
        }
        m
    })
}

/// The heatmap's legend on an opaque backing: the ramp with its scale, and the colour of
/// rays stopped by the step limit.
pub fn heat_legend(app: &App, ui: &mut egui::Ui, rect: egui::Rect) {
    let painter = ui.painter();
    let (w, h) = (160.0, 12.0);
    let backing = egui::Rect::from_min_size(
        rect.left_bottom() + egui::vec2(4.0, -74.0),
        egui::vec2(w + 150.0, 68.0),
    );
    painter.rect_filled(
        backing,
        4.0,
        egui::Color32::from_rgba_unmultiplied(20, 22, 26, 235),
    );
    let origin = backing.min + egui::vec2(8.0, 8.0);
    let text = egui::Color32::from_gray(235);
    let font = egui::FontId::proportional(11.0);
    let n = 32;
    // The ramp is linear RGB, as the GPU's present pass encodes it.
    let to32 = |c: [f32; 3]| {
        let e = |v: f32| (crate::export::png::srgb_encode(v) * 255.0 + 0.5) as u8;
        egui::Color32::from_rgb(e(c[0]), e(c[1]), e(c[2]))
    };
    for i in 0..n {
        let steps = (i as f32 / (n - 1) as f32) * 100.0 * app.prefs.heat_scale;
        let c = crate::gpu::heat::heat_color(steps as u32, app.prefs.heat_scale);
        let x0 = origin.x + w * i as f32 / n as f32;
        painter.rect_filled(
            egui::Rect::from_min_size(egui::pos2(x0, origin.y), egui::vec2(w / n as f32 + 0.5, h)),
            0.0,
            to32(c),
        );
    }
    for frac in [0.0, 0.5, 1.0] {
        let v = frac * 100.0 * app.prefs.heat_scale;
        let label = if frac == 1.0 {
            format!("{v:.0}+")
        } else {
            format!("{v:.0}")
        };
        painter.text(
            egui::pos2(origin.x + w * frac, origin.y + h + 8.0),
            egui::Align2::CENTER_CENTER,
            label,
            font.clone(),
            text,
        );
    }
    painter.text(
        egui::pos2(origin.x + w + 10.0, origin.y + h * 0.5),
        egui::Align2::LEFT_CENTER,
        "evaluations per pixel",
        font.clone(),
        text,
    );
    let y = origin.y + h + 22.0;
    painter.rect_filled(
        egui::Rect::from_min_size(egui::pos2(origin.x, y), egui::vec2(h, h)),
        0.0,
        to32(crate::gpu::heat::STEP_LIMIT_COLOR),
    );
    painter.text(
        egui::pos2(origin.x + h + 6.0, y + h * 0.5),
        egui::Align2::LEFT_CENTER,
        "stopped by the step limit",
        font,
        text,
    );
}

/// Darkens the viewport outside the export's frame and outlines it.
pub fn export_frame(app: &App, ui: &egui::Ui, rect: egui::Rect) {
    let s = &app.export_settings;
    let g = super::export::frame_guide(rect.size().into(), [s.width, s.height]);
    let frame =
        egui::Rect::from_min_size(rect.min + egui::vec2(g[0], g[1]), egui::vec2(g[2], g[3]));
    let shade = egui::Color32::from_black_alpha(110);
    let painter = ui.painter();
    for r in [
        egui::Rect::from_min_max(rect.min, egui::pos2(rect.max.x, frame.min.y)),
        egui::Rect::from_min_max(egui::pos2(rect.min.x, frame.max.y), rect.max),
        egui::Rect::from_min_max(
            egui::pos2(rect.min.x, frame.min.y),
            egui::pos2(frame.min.x, frame.max.y),
        ),
        egui::Rect::from_min_max(
            egui::pos2(frame.max.x, frame.min.y),
            egui::pos2(rect.max.x, frame.max.y),
        ),
    ] {
        painter.rect_filled(r, 0.0, shade);
    }
    painter.rect_stroke(
        frame,
        0.0,
        egui::Stroke::new(1.0, egui::Color32::from_gray(220)),
        egui::StrokeKind::Outside,
    );
    // The label sits inside the frame, over the picture: on a dark backing, so that it
    // reads over a light floor as well as over the sky.
    let galley = painter.layout_no_wrap(
        format!("export {} x {}", s.width, s.height),
        egui::FontId::proportional(11.0),
        egui::Color32::from_gray(230),
    );
    let at = frame.left_bottom() + egui::vec2(6.0, -6.0 - galley.size().y);
    let backing = egui::Rect::from_min_size(at, galley.size()).expand(3.0);
    painter.rect_filled(backing, 3.0, egui::Color32::from_black_alpha(170));
    painter.galley(at, galley, egui::Color32::from_gray(230));
}

/// A one-line path prompt: focused, with its text selected when it opens.
fn path_field(app: &mut App, ui: &mut egui::Ui) -> egui::Response {
    let id = ui.make_persistent_id("path prompt");
    let r = ui.add(
        egui::TextEdit::singleline(&mut app.prompt_text)
            .id(id)
            .desired_width(420.0),
    );
    if std::mem::take(&mut app.prompt_fresh) {
        r.request_focus();
        let mut state = egui::text_edit::TextEditState::load(ui.ctx(), id).unwrap_or_default();
        let n = app.prompt_text.chars().count();
        state
            .cursor
            .set_char_range(Some(egui::text::CCursorRange::two(
                egui::text::CCursor::new(0),
                egui::text::CCursor::new(n),
            )));
        state.store(ui.ctx(), id);
    }
    r
}

pub fn dialogs(app: &mut App, ctx: &egui::Context) {
    if let Some(prompt) = app.prompt.clone() {
        let mut close = false;
        let title = match &prompt {
            Prompt::Open => "Open scene",
            Prompt::SaveAs => "Save scene as",
            Prompt::Unsaved(_) => "Unsaved changes",
        };
        egui::Window::new(title)
            .collapsible(false)
            .resizable(false)
            .anchor(egui::Align2::CENTER_CENTER, egui::vec2(0.0, 0.0))
            .show(ctx, |ui| match &prompt {
                Prompt::Unsaved(p) => {
                    let name = app.doc.display_name();
                    ui.label(match **p {
                        Pending::Open(_)
                            if app
                                .message
                                .as_deref()
                                .is_some_and(|m| m.ends_with("changed on disk")) =>
                        {
                            format!("{name} changed on disk. Save your edits first, discard them and reload, or cancel?")
                        }
                        _ => format!("{name} has unsaved changes. Save them first?"),
                    });
                    ui.horizontal(|ui| {
                        if ui.button("Save").clicked() {
                            close = true;
                            app.save_then((**p).clone());
                        }
                        if ui.button("Discard").clicked() {
                            app.doc.dirty = false;
                            app.run_pending((**p).clone());
                            close = true;
                        }
                        if ui.button("Cancel").clicked() {
                            close = true;
                        }
                    });
                }
                _ => {
                    ui.label(if prompt == Prompt::Open {
                        "Path of the scene file (JSON, or a PNG zeno exported):"
                    } else {
                        "Path of the scene file to write (JSON):"
                    });
                    let r = path_field(app, ui);
                    let enter = r.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter));
                    ui.horizontal(|ui| {
                        if ui.button("OK").clicked() || enter {
                            let path = PathBuf::from(app.prompt_text.trim());
                            close = true;
                            if prompt == Prompt::Open {
                                app.request(Pending::Open(path));
                            } else {
                                app.save(Some(path));
                            }
                        }
                        if ui.button("Cancel").clicked()
                            || ui.input(|i| i.key_pressed(egui::Key::Escape))
                        {
                            app.after_save = None;
                            close = true;
                        }
                    });
                }
            });
        if close && app.prompt.as_ref() == Some(&prompt) {
            app.prompt = None;
        }
    }
    if app.export_open {
        let mut open = true;
        // Clear of the menu bar and the tree's buttons, which a window at the top left covers.
        egui::Window::new("Export")
            .open(&mut open)
            .default_pos(ctx.content_rect().center() - egui::vec2(160.0, 120.0))
            .show(ctx, |ui| {
                let s = &mut app.export_settings;
                ui.horizontal(|ui| {
                    ui.selectable_value(&mut s.mesh, false, "Image");
                    ui.selectable_value(&mut s.mesh, true, "Mesh");
                });
                ui.separator();
                if s.mesh {
                    mesh_tab(ui, app);
                    return;
                }
                ui.horizontal(|ui| {
                    let l = ui.label("width").id;
                    ui.add(egui::DragValue::new(&mut s.width).range(1..=16384))
                        .labelled_by(l);
                    let l = ui.label("height").id;
                    ui.add(egui::DragValue::new(&mut s.height).range(1..=16384))
                        .labelled_by(l);
                });
                let current = AA_CHOICES
                    .iter()
                    .find(|(m, _)| *m == s.aa)
                    .map_or("", |(_, t)| *t);
                egui::ComboBox::from_label("antialiasing")
                    .selected_text(s.aa.clone())
                    .show_ui(ui, |ui| {
                        for (m, tip) in AA_CHOICES {
                            ui.selectable_value(&mut s.aa, m.to_string(), m)
                                .on_hover_text(tip);
                        }
                    })
                    .response
                    .on_hover_text(current);
                ui.horizontal(|ui| {
                    let l = ui.label("output").id;
                    ui.add(egui::TextEdit::singleline(&mut s.output).desired_width(320.0))
                        .labelled_by(l);
                });
                ui.label("The export renders what the frame in the viewport shows.");
                let busy = app.export.is_some();
                if ui
                    .add_enabled(
                        !busy,
                        egui::Button::new("Export with the CPU reference tracer"),
                    )
                    .clicked()
                {
                    app.start_export();
                }
            });
        app.export_open = open;
    }
}

/// The export dialog's mesh tab: file, resolution, adaptivity, ground planes,
/// simplification, and the button.
fn mesh_tab(ui: &mut egui::Ui, app: &mut App) {
    let s = &mut app.export_settings;
    ui.horizontal(|ui| {
        let l = ui.label("cells per side").id;
        ui.add(egui::DragValue::new(&mut s.resolution).range(8..=1024))
            .labelled_by(l)
            .on_hover_text(
                "Cells across the solid's bounding cube (the finest, when adaptive): the \
                 triangle count grows with its square where the surface needs them, and \
                 features smaller than a cell (adaptive: of an eighth as many) may be missed.",
            );
    });
    ui.checkbox(&mut s.adaptive, "adaptive (fine cells only where needed)")
        .on_hover_text(
            "From an eighth as many cells per side, split finer only where the flat \
             triangles would leave the surface by more than the tolerance: far fewer \
             triangles on flat and gently curved parts, the same guarantees.",
        );
    ui.checkbox(&mut s.bounded_only, "leave out ground planes")
        .on_hover_text(
            "A root union's unbounded children (planes) reach to infinity and have no mesh.",
        );
    ui.checkbox(&mut s.simplify, "fewer triangles (simplify)")
        .on_hover_text(
            "Collapses edges wherever the mesh stays closed and manifold, within the \
             tolerance of the surface and off its creases: several times fewer triangles on \
             smooth and flat parts. Unticked: marching tetrahedra's triangles, a few times \
             faster.",
        );
    ui.horizontal(|ui| {
        let l = ui.label("mesh file").id;
        ui.add(egui::TextEdit::singleline(&mut s.mesh_output).desired_width(320.0))
            .labelled_by(l)
            .on_hover_text(
                ".stl, .obj (colours in an MTL beside it), .ply, .glb or .3mf (vertex colours)",
            );
    });
    ui.label(
        "Closed and manifold, every vertex within a 64th of a cell of the surface (adaptive: \
         every triangle's centre too, where the finest cells allow); edges and corners kept \
         sharp.",
    );
    let busy = app.export.is_some();
    if ui
        .add_enabled(!busy, egui::Button::new("Export the mesh"))
        .clicked()
    {
        app.start_export();
    }
}
