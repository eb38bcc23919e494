//! The editor's panels other than the viewport and inspector: menu bar, node tree, status
//! bar, heatmap legend, and the dialogs (open, save as, unsaved changes, export).

use super::document::{CATEGORIES, Document, NodePath, Step, child_steps};
use super::{App, Pending, Prompt};
use eframe::egui;
use std::path::PathBuf;

pub fn menu_bar(app: &mut App, ui: &mut egui::Ui) {
    egui::Panel::top("menu").show(ui, |ui| {
        egui::MenuBar::new().ui(ui, |ui| {
            ui.menu_button("File", |ui| {
                if ui.button("New (Ctrl+N)").clicked() {
                    app.request(Pending::New);
                }
                if ui.button("Open... (Ctrl+O)").clicked() {
                    app.ask_path(false);
                }
                if ui.button("Open path...").clicked() {
                    app.prompt = Some(Prompt::Open);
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
                if let Some(p) = super::autosave_path().filter(|p| p.exists())
                    && ui.button("Recover autosave").clicked()
                {
                    app.request(Pending::Recover(p));
                }
                ui.separator();
                if ui.button("Export image...").clicked() {
                    app.export_open = true;
                }
            });
            ui.menu_button("Edit", |ui| {
                if ui
                    .add_enabled(app.doc.can_undo(), egui::Button::new("Undo (Ctrl+Z)"))
                    .clicked()
                {
                    app.doc.undo();
                }
                if ui
                    .add_enabled(app.doc.can_redo(), egui::Button::new("Redo (Ctrl+Shift+Z)"))
                    .clicked()
                {
                    app.doc.redo();
                }
            });
            ui.menu_button("View", |ui| {
                ui.checkbox(&mut app.prefs.heatmap, "Step heatmap (H)");
                ui.checkbox(&mut app.prefs.timings, "Timings in the status bar");
                if ui.button("Frame selection (F)").clicked() {
                    app.frame_selection();
                }
                for (name, yaw, pitch) in [
                    ("Front", 0.0, 0.0),
                    ("Back", std::f64::consts::PI, 0.0),
                    ("Left", -std::f64::consts::FRAC_PI_2, 0.0),
                    ("Right", std::f64::consts::FRAC_PI_2, 0.0),
                    ("Top", 0.0, 1.5),
                ] {
                    if ui.button(name).clicked() {
                        app.orbit.yaw = yaw;
                        app.orbit.pitch = pitch;
                    }
                }
                if ui.button("Scene camera").clicked() {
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

pub fn status_bar(app: &mut App, ui: &mut egui::Ui) {
    egui::Panel::bottom("status").show(ui, |ui| {
        ui.horizontal(|ui| {
            let s = app.preview_status();
            let level = if s.progress.level < crate::gpu::LEVEL_BLOCKS.len() {
                format!("1/{}", crate::gpu::LEVEL_BLOCKS[s.progress.level])
            } else {
                format!("full, {} samples", s.progress.samples)
            };
            if app.prefs.timings {
                ui.label(format!(
                    "frame {:.1} ms · level {level} · shader build {:.0} ms ({} built)",
                    s.frame_ms, s.build_ms, s.builds
                ));
                if let Some(t) = s.updated_after {
                    ui.label(format!("· edit to frame {:.0} ms", t.as_secs_f64() * 1e3));
                }
            } else {
                ui.label(format!("level {level}"));
            }
            if let Some(e) = &s.error {
                ui.colored_label(egui::Color32::LIGHT_RED, format!("shader error: {e}"));
            }
            if let Some(e) = &app.export {
                let (f, left) = e.progress();
                ui.add(
                    egui::ProgressBar::new(f)
                        .desired_width(120.0)
                        .show_percentage(),
                );
                if let Some(l) = left {
                    ui.label(format!("{:.0} s left", l.as_secs_f64()));
                }
                if ui.button("Cancel export").clicked() {
                    e.cancel.store(true, std::sync::atomic::Ordering::Relaxed);
                }
            }
            if let Some(m) = &app.message {
                ui.label(m);
            }
            let title = app
                .doc
                .path
                .as_ref()
                .map(|p| p.display().to_string())
                .unwrap_or_else(|| "untitled".into());
            ui.label(format!(
                "· {title}{}",
                if app.doc.dirty { " *" } else { "" }
            ));
        });
    });
}

/// Adds a categorised "add node" menu; returns the chosen kind.
pub fn kind_menu(ui: &mut egui::Ui, label: &str, filter: fn(&str) -> bool) -> Option<String> {
    let mut chosen = None;
    ui.menu_button(label, |ui| {
        for (cat, kinds) in CATEGORIES {
            let kinds: Vec<&str> = kinds.iter().copied().filter(|k| filter(k)).collect();
            if kinds.is_empty() {
                continue;
            }
            ui.menu_button(*cat, |ui| {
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
    egui::Panel::left("tree")
        .resizable(true)
        .default_size(240.0)
        .show(ui, |ui| {
            ui.horizontal_wrapped(|ui| {
                let sel = app.selected.clone();
                if let Some(k) = kind_menu(ui, "Add", |_| true)
                    && let Some(p) = app.doc.add(&sel, &k)
                {
                    app.selected = p;
                }
                if let Some(k) = kind_menu(ui, "Wrap", |k| {
                    super::document::arity(k) != super::document::Arity::Leaf
                }) {
                    app.doc.wrap(&sel, &k);
                }
                if ui.button("Unwrap").clicked()
                    && let Err(e) = app.doc.unwrap(&sel)
                {
                    app.message = Some(e);
                }
                if ui.button("Duplicate").clicked()
                    && let Some(p) = app.doc.duplicate(&sel)
                {
                    app.selected = p;
                }
                if ui.button("Delete").clicked() {
                    match app.doc.delete(&sel) {
                        Ok(()) => app.selected.clear(),
                        Err(e) => app.message = Some(e),
                    }
                }
                if ui.button("Up").on_hover_text("move up").clicked() {
                    move_by(app, -1);
                }
                if ui.button("Down").on_hover_text("move down").clicked() {
                    move_by(app, 1);
                }
            });
            ui.separator();
            egui::ScrollArea::vertical().show(ui, |ui| {
                let mut drop: Option<(NodePath, NodePath)> = None;
                node_row(&mut app.selected, ui, app.doc.root(), vec![], &mut drop);
                if let Some((from, onto)) = drop {
                    // Dropped onto an n-ary node: becomes its last child; onto any other
                    // node: placed right after it in its parent.
                    let target = app.doc.node(&onto).cloned();
                    let result = match target {
                        Some(t) if t.get("children").is_some() => {
                            let n = child_steps(&t).len();
                            app.doc.move_node(&from, &onto, n)
                        }
                        _ => match onto.split_last() {
                            Some((Step::Children(i), parent)) => {
                                app.doc.move_node(&from, parent, i + 1)
                            }
                            _ => Err("drop onto a union, intersection, difference or blend".into()),
                        },
                    };
                    if let Err(e) = result {
                        app.message = Some(e);
                    }
                }
            });
        });
}

fn move_by(app: &mut App, by: i64) {
    if let Some((Step::Children(i), parent)) = app.selected.clone().split_last() {
        let j = (*i as i64 + by).max(0) as usize;
        let idx = if by > 0 { j + 1 } else { j };
        if app.doc.move_node(&app.selected, parent, idx).is_ok() {
            let mut p = parent.to_vec();
            p.push(Step::Children(
                j.min(
                    app.doc
                        .node(parent)
                        .map_or(0, |v| child_steps(v).len().saturating_sub(1)),
                ),
            ));
            app.selected = p;
        }
    }
}

/// One row of the tree (and, open, its children's rows); reports a drop of a dragged row.
fn node_row(
    selected: &mut NodePath,
    ui: &mut egui::Ui,
    v: &serde_json::Value,
    path: NodePath,
    drop: &mut Option<(NodePath, NodePath)>,
) {
    let kids = child_steps(v);
    let label = Document::label(v);
    let id = ui.make_persistent_id(("node", &path));
    let row =
        |ui: &mut egui::Ui, selected: &mut NodePath, drop: &mut Option<(NodePath, NodePath)>| {
            let on = *selected == path;
            let r = ui.dnd_drag_source(ui.scope_id().with(("drag", &path)), path.clone(), |ui| {
                ui.selectable_label(on, &label)
            });
            if r.inner.clicked() {
                *selected = path.clone();
            }
            if let Some(from) = r.response.dnd_release_payload::<NodePath>() {
                *drop = Some(((*from).clone(), path.clone()));
            }
        };
    if kids.is_empty() {
        row(ui, selected, drop);
        return;
    }
    egui::collapsing_header::CollapsingState::load_with_default_open(ui.ctx(), id, path.len() < 6)
        .show_header(ui, |ui| row(ui, selected, drop))
        .body(|ui| {
            for (st, kid) in kids {
                let mut p = path.clone();
                p.push(st);
                node_row(selected, ui, kid, p, drop);
            }
        });
}

pub fn heat_legend(app: &App, ui: &mut egui::Ui, rect: egui::Rect) {
    let painter = ui.painter();
    let (w, h) = (160.0, 12.0);
    let origin = rect.left_bottom() + egui::vec2(10.0, -30.0);
    let n = 32;
    for i in 0..n {
        let steps = (i as f32 / (n - 1) as f32) * 100.0 * app.prefs.heat_scale;
        let c = crate::gpu::heat::heat_color(steps as u32, app.prefs.heat_scale);
        let color = egui::Color32::from_rgb(
            (c[0] * 255.0) as u8,
            (c[1] * 255.0) as u8,
            (c[2] * 255.0) as u8,
        );
        let x0 = origin.x + w * i as f32 / n as f32;
        painter.rect_filled(
            egui::Rect::from_min_size(egui::pos2(x0, origin.y), egui::vec2(w / n as f32 + 0.5, h)),
            0.0,
            color,
        );
    }
    let text = ui.visuals().strong_text_color();
    for (frac, label) in [(0.0, "0"), (0.5, "50"), (1.0, "100+")] {
        let steps = if label == "0" {
            "0".to_string()
        } else {
            format!("{:.0}", frac * 100.0 * app.prefs.heat_scale)
        };
        painter.text(
            egui::pos2(origin.x + w * frac, origin.y + h + 8.0),
            egui::Align2::CENTER_CENTER,
            steps,
            egui::FontId::proportional(11.0),
            text,
        );
    }
    painter.text(
        egui::pos2(origin.x + w + 8.0, origin.y + h * 0.5),
        egui::Align2::LEFT_CENTER,
        "evaluations per pixel",
        egui::FontId::proportional(11.0),
        text,
    );
}

pub fn dialogs(app: &mut App, ctx: &egui::Context) {
    if let Some(prompt) = app.prompt.clone() {
        let mut close = false;
        let title = match &prompt {
            Prompt::Open => "Open scene",
            Prompt::SaveAs => "Save scene as",
            Prompt::Discard(_) => "Unsaved changes",
        };
        egui::Window::new(title)
            .collapsible(false)
            .show(ctx, |ui| match &prompt {
                Prompt::Discard(p) => {
                    ui.label(match **p {
                        Pending::Open(_)
                            if app
                                .message
                                .as_deref()
                                .is_some_and(|m| m.ends_with("changed on disk")) =>
                        {
                            "The file changed on disk. Discard your unsaved edits and reload it?"
                        }
                        _ => "The document has unsaved changes. Discard them?",
                    });
                    ui.horizontal(|ui| {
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
                    ui.label("Path of the scene file (JSON):");
                    let r = ui.text_edit_singleline(&mut app.prompt_text);
                    let enter = r.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter));
                    ui.horizontal(|ui| {
                        if ui.button("OK").clicked() || enter {
                            let path = PathBuf::from(app.prompt_text.trim());
                            if prompt == Prompt::Open {
                                app.request(Pending::Open(path));
                            } else {
                                app.save(Some(path));
                            }
                            close = true;
                        }
                        if ui.button("Cancel").clicked() {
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
        egui::Window::new("Export image")
            .open(&mut open)
            .show(ctx, |ui| {
                let s = &mut app.export_settings;
                ui.horizontal(|ui| {
                    let l = ui.label("width").id;
                    ui.add(egui::DragValue::new(&mut s.width).range(1..=16384))
                        .labelled_by(l);
                    let l = ui.label("height").id;
                    ui.add(egui::DragValue::new(&mut s.height).range(1..=16384))
                        .labelled_by(l);
                });
                egui::ComboBox::from_label("antialiasing")
                    .selected_text(s.aa.clone())
                    .show_ui(ui, |ui| {
                        for m in ["none", "cone", "ss:2", "ss:4", "adaptive:4", "adaptive:8"] {
                            ui.selectable_value(&mut s.aa, m.to_string(), m);
                        }
                    });
                ui.horizontal(|ui| {
                    let l = ui.label("output").id;
                    ui.text_edit_singleline(&mut s.output).labelled_by(l);
                });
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
