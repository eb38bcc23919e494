//! The inspector: every field of the selected node with a fitting widget (numbers as drag
//! values, vectors as three, colours with a picker, choices as combo boxes, point and key
//! lists), the node's Lipschitz bound and exactness, and the scene's camera, lights,
//! background and render settings. Every edit goes through the document, which re-validates
//! it; a drag is one undo step.

use super::App;
use crate::document::{choices, editable_fields, optional_fields};
use eframe::egui;
use serde_json::{Value, json};

/// Fields the format defines as integers.
fn integer_field(field: &str) -> bool {
    matches!(
        field,
        "octaves" | "beta" | "seed" | "count" | "width" | "height" | "max_steps"
    )
}

/// Fields in degrees.
fn angle_field(field: &str) -> bool {
    matches!(field, "angle" | "rate" | "rotate" | "fov_y")
}

/// Fields without a length unit (factors, exponents, weights, colours).
fn unitless_field(field: &str) -> bool {
    matches!(
        field,
        "p" | "q"
            | "degree"
            | "weight"
            | "threshold"
            | "intensity"
            | "shadow_softness"
            | "start_scale"
            | "end_scale"
            | "scale"
            | "epsilon"
            | "normal"
            | "up"
            | "direction"
            | "color"
            | "background"
            | "matrix"
            | "frequency"
    )
}

/// Drag speed of a number (per pixel): lengths move by a fixed fraction of `length` (the
/// node's size, or the view's distance for the camera and lights), angles by half a degree,
/// factors by a percent of their value.
fn drag_speed(field: &str, value: f64, length: f64) -> f64 {
    if angle_field(field) {
        0.5
    } else if unitless_field(field) {
        (value.abs() * 0.01).max(0.001)
    } else {
        (length * 0.004).max(1e-6)
    }
}

/// Edits a JSON value in place with a widget chosen by its shape; returns (changed, dragging).
/// Typed numbers and text commit on Enter or when the field loses focus, never per key.
/// `label` names the widgets for accessibility (screen readers, kittest queries); `length`
/// scales drag speeds of lengths.
fn value_widget(
    ui: &mut egui::Ui,
    label: egui::Id,
    field: &str,
    v: &mut Value,
    length: f64,
) -> (bool, bool) {
    let mut changed = false;
    let mut dragging = false;
    let mut num = |ui: &mut egui::Ui, x: &mut Value| {
        // Integer fields stay integers: the format refuses 3.0 for octaves.
        if let Some(mut i) = x.as_i64().filter(|_| integer_field(field)) {
            let r = ui
                .add(
                    egui::DragValue::new(&mut i)
                        .speed(0.05)
                        .update_while_editing(false),
                )
                .labelled_by(label);
            if r.changed() {
                *x = json!(i);
                changed = true;
            }
            dragging |= r.dragged();
            return;
        }
        let mut f = x.as_f64().unwrap_or(0.0);
        let speed = drag_speed(field, f, length);
        let r = ui
            .add(
                egui::DragValue::new(&mut f)
                    .speed(speed)
                    .max_decimals(6)
                    .update_while_editing(false),
            )
            .labelled_by(label);
        if r.changed() {
            *x = json!(f);
            changed = true;
        }
        dragging |= r.dragged();
    };
    match v {
        Value::Number(_) => num(ui, v),
        Value::Bool(b) => changed |= ui.checkbox(b, field).changed(),
        Value::String(s) => {
            if let Some(opts) = choices(field) {
                egui::ComboBox::from_id_salt((label, field))
                    .selected_text(s.clone())
                    .show_ui(ui, |ui| {
                        for o in opts {
                            changed |= ui.selectable_value(s, o.to_string(), *o).changed();
                        }
                    });
            } else {
                // The text being typed lives in egui's memory until it is committed.
                let id = label.with("text");
                let mut buf = ui
                    .data(|d| d.get_temp::<String>(id))
                    .unwrap_or_else(|| s.clone());
                // A grid cell offers only its column's last width, so a desired width
                // would shrink to the text: a minimum size overrides it.
                let r = ui
                    .add(
                        egui::TextEdit::singleline(&mut buf)
                            .id(id)
                            .min_size(egui::vec2(150.0, 0.0)),
                    )
                    .labelled_by(label);
                if r.lost_focus() {
                    if buf != *s {
                        *s = buf;
                        changed = true;
                    }
                    ui.data_mut(|d| d.remove::<String>(id));
                } else if r.has_focus() {
                    ui.data_mut(|d| d.insert_temp(id, buf));
                } else {
                    ui.data_mut(|d| d.remove::<String>(id));
                }
            }
        }
        Value::Array(a) if field == "color" && a.len() == 3 => {
            let mut rgb = [0f32; 3];
            for (c, x) in rgb.iter_mut().zip(a.iter()) {
                *c = x.as_f64().unwrap_or(0.0) as f32;
            }
            // The picker's popup, as egui names it (`color_edit_button_hsva`): a press held in
            // it is one continuous edit, one undo step (each move across its hue bar was one).
            let popup = ui.auto_id_with("popup");
            let before = rgb;
            let r = egui::color_picker::color_edit_button_rgb(ui, &mut rgb).labelled_by(label);
            // Opening the picker reports a change of the last bits (its round trip through
            // HSV in f32): an invisible undo step and a dirty document, so not a change.
            let moved = rgb.iter().zip(before).any(|(a, b)| (a - b).abs() > 1e-4);
            if r.changed() && moved {
                *v = json!(rgb.map(|c| c as f64));
                changed = true;
            }
            dragging =
                egui::Popup::is_id_open(ui.ctx(), popup) && ui.input(|i| i.pointer.primary_down());
        }
        Value::Array(a) if a.iter().all(Value::is_number) => {
            ui.horizontal(|ui| {
                for x in a.iter_mut() {
                    num(ui, x);
                }
            });
        }
        Value::Array(a) => {
            // Lists: Bezier control points, soft-object keys, matrix rows, mirror axes.
            let mut remove = None;
            ui.vertical(|ui| {
                for (i, x) in a.iter_mut().enumerate() {
                    ui.horizontal(|ui| {
                        let (c, d) = value_widget(ui, label.with(i), field, x, length);
                        changed |= c;
                        dragging |= d;
                        if ui.small_button("-").on_hover_text("remove").clicked() {
                            remove = Some(i);
                        }
                    });
                }
                if ui
                    .small_button("+")
                    .on_hover_text("add one like the last")
                    .clicked()
                    && let Some(last) = a.last().cloned()
                {
                    a.push(last);
                    changed = true;
                }
            });
            if let Some(i) = remove {
                a.remove(i);
                changed = true;
            }
        }
        Value::Object(m) => {
            let before = m.get("type").cloned();
            egui::Grid::new(("obj", label, m.len())).show(ui, |ui| {
                for (k, x) in m.iter_mut() {
                    let id = ui.label(k.as_str()).id;
                    let (c, d) = value_widget(ui, id, k, x, length);
                    changed |= c;
                    dragging |= d;
                    ui.end_row();
                }
            });
            if before != m.get("type").cloned() {
                convert_light(m, length);
            }
        }
        Value::Null => {}
    }
    (changed, dragging)
}

/// A light whose type changed keeps its colour and intensity; a point light is placed
/// `distance` back along the direction the directional light travelled, and the reverse.
fn convert_light(m: &mut serde_json::Map<String, Value>, distance: f64) {
    let vec = |v: Option<&Value>| -> Option<[f64; 3]> {
        let a = v?.as_array()?;
        Some([
            a.first()?.as_f64()?,
            a.get(1)?.as_f64()?,
            a.get(2)?.as_f64()?,
        ])
    };
    match m.get("type").and_then(Value::as_str) {
        Some("point") => {
            let d = vec(m.get("direction")).unwrap_or([-0.4, -1.0, -0.3]);
            let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt().max(1e-9);
            let p = d.map(|c| -c / n * distance);
            m.remove("direction");
            m.insert("position".into(), json!(p));
        }
        Some("directional") => {
            let p = vec(m.get("position")).unwrap_or([4.0, 10.0, 3.0]);
            m.remove("position");
            m.insert("direction".into(), json!(p.map(|c| -c)));
        }
        _ => {}
    }
}

pub fn show(app: &mut App, ui: &mut egui::Ui) {
    ui.heading("Node");
    if !app.also.is_empty() {
        ui.label(format!(
            "{} nodes selected (Combine puts them under one operation); this one was selected last",
            app.also.len() + 1
        ));
    }
    let path = app.selected.clone();
    let Some(node) = app.doc.node(&path).cloned() else {
        ui.label("nothing selected");
        return;
    };
    let kind = node
        .get("type")
        .and_then(Value::as_str)
        .unwrap_or("")
        .to_string();
    ui.label(format!("{kind} at {}", short_path(&path)));
    // What the compiler proved about this node.
    let prog = app.program();
    let info = (app.doc.index_of(&path))
        .and_then(|i| prog.nodes.get(i))
        .map(|n| &n.info);
    if let Some(i) = info {
        ui.label(format!(
            "Lipschitz bound {:.4} · distance {}",
            i.lipschitz,
            if i.exact { "exact outside" } else { "a bound" }
        ));
        if let Some(w) = &i.warning {
            ui.colored_label(egui::Color32::YELLOW, w);
        }
    }
    // Lengths drag by a fraction of the node's size (its bounding radius, else the view's).
    let node_size = info
        .and_then(|i| i.bound)
        .map_or(app.orbit.distance * 0.25, |b| b.radius);
    let view_size = app.orbit.distance;
    let mut any_drag = false;
    egui::Grid::new(("fields", &path))
        .num_columns(3)
        .show(ui, |ui| {
            for (field, mut value) in editable_fields(&node) {
                let id = ui.label(&field).id;
                let (changed, dragging) = value_widget(ui, id, &field, &mut value, node_size);
                any_drag |= dragging;
                let required = !optional_fields(&kind).iter().any(|(f, _)| *f == field);
                if !required
                    && ui
                        .small_button("x")
                        .on_hover_text("remove (use the default)")
                        .clicked()
                {
                    app.doc.set_field(&path, &field, None, None);
                } else if changed {
                    let key = format!("{path:?}.{field}");
                    app.doc
                        .set_field(&path, &field, Some(value), dragging.then_some(key.as_str()));
                }
                ui.end_row();
            }
        });
    let missing: Vec<(&str, Value)> = optional_fields(&kind)
        .into_iter()
        .filter(|(f, _)| node.get(*f).is_none())
        .collect();
    if !missing.is_empty() {
        ui.menu_button("Add field", |ui| {
            for (f, default) in missing {
                if ui.button(f).clicked() {
                    app.doc.set_field(&path, f, Some(default), None);
                }
            }
        });
    }
    if let Some(p) = &app.doc.problem {
        ui.colored_label(egui::Color32::LIGHT_RED, p);
        ui.label("(the viewport shows the last valid scene)");
    }
    ui.separator();
    ui.heading("Scene");
    for section in ["camera", "render", "background", "lights"] {
        let value = app.doc.value().get(section).cloned();
        egui::CollapsingHeader::new(section).show(ui, |ui| match value {
            Some(mut v) => {
                let id = ui.label(section).id;
                let (changed, dragging) = value_widget(ui, id, section, &mut v, view_size);
                any_drag |= dragging;
                if changed {
                    let key = format!("section.{section}");
                    app.doc
                        .set_section(section, Some(v), dragging.then_some(key.as_str()));
                }
                if section != "camera" && ui.small_button("remove (defaults)").clicked() {
                    app.doc.set_section(section, None, None);
                }
            }
            None => {
                let default = match section {
                    "render" => json!({"width": 640, "height": 480}),
                    "background" => json!([0.0, 0.0, 0.0]),
                    _ => json!([{"type": "directional", "direction": [-0.4, -1, -0.3]}]),
                };
                if ui.button("add").clicked() {
                    app.doc.set_section(section, Some(default), None);
                }
            }
        });
    }
    if ui.button("Set scene camera from the view").clicked() {
        let c = app.orbit.camera();
        let mut cam =
            json!({"eye": c.eye.to_array(), "target": c.target.to_array(), "up": c.up.to_array()});
        if let Some(f) = c.fov_y {
            cam["fov_y"] = json!(f);
        }
        app.doc.set_section("camera", Some(cam), None);
    }
    ui.separator();
    ui.heading("Heatmap");
    ui.add(egui::Slider::new(&mut app.prefs.heat_opacity, 0.0..=1.0).text("opacity"));
    ui.add(
        egui::Slider::new(&mut app.prefs.heat_scale, 0.1..=10.0)
            .logarithmic(true)
            .text("scale"),
    );
    // A gizmo drag is a continuous edit too: only the gizmo ends it.
    if !any_drag && app.drag.is_none() {
        app.doc.end_continuous();
    }
}

/// The node's JSON path as the inspector shows it: in full up to `SHOWN_STEPS` steps, else
/// its depth and last steps (a molecule sphere's full path is 12 KB, which filled the
/// inspector and pushed its fields out of the window).
fn short_path(path: &[crate::document::Step]) -> String {
    const SHOWN_STEPS: usize = 6;
    if path.len() <= SHOWN_STEPS {
        return crate::document::json_path(path);
    }
    let tail = crate::document::json_path(&path[path.len() - SHOWN_STEPS..]);
    let tail = tail.strip_prefix("root").unwrap_or(&tail);
    format!("depth {}: root…{tail}", path.len())
}

#[cfg(test)]
mod tests {
    use super::short_path;
    use crate::document::{Step, json_path};

    /// Short paths are shown whole; deep ones by their depth and last six steps.
    #[test]
    fn deep_paths_show_their_depth_and_last_steps() {
        let short = vec![Step::Children(1), Step::Child];
        assert_eq!(short_path(&short), json_path(&short));
        let mut deep = vec![Step::Children(0); 994];
        deep.extend([
            Step::Children(1),
            Step::Child,
            Step::Children(1),
            Step::Child,
        ]);
        deep.extend([Step::Children(0), Step::Children(1)]);
        let shown = short_path(&deep);
        assert_eq!(
            shown,
            "depth 1000: root….children[1].child.children[1].child.children[0].children[1]"
        );
    }
}
