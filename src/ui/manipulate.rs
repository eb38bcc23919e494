//! The viewport's direct manipulation: the gizmo of the selected node (hover, drag, snap,
//! Esc), its toolbar, and the edits it makes (one undo step per drag).

use super::App;
use super::gizmo::{self, Drag, Edit, Frame, Handle, Mode, Space, View};
use crate::document::{NodePath, Step};
use eframe::egui;
use glam::DVec3;
use serde_json::{Value, json};

/// Per-axis size fields a Stretch handle edits (in the node's own frame).
const SIZE_FIELDS: [&str; 2] = ["half_extents", "radii"];

/// The node whose per-axis size the gizmo's scale handles set: the selection, or the child
/// of a selected transform; its path, field and value.
fn sized(app: &App) -> Option<(NodePath, &'static str, DVec3)> {
    let sel = app.selected.clone();
    let mut child = sel.clone();
    child.push(Step::Child);
    for p in [sel, child] {
        let Some(v) = app.doc.node(&p) else { continue };
        for f in SIZE_FIELDS {
            if let Some(a) = v.get(f).and_then(Value::as_array).filter(|a| a.len() == 3) {
                let c: Option<Vec<f64>> = a.iter().map(Value::as_f64).collect();
                if let Some(c) = c {
                    return Some((p, f, DVec3::new(c[0], c[1], c[2])));
                }
            }
        }
    }
    None
}

impl App {
    /// The gizmo's frame for the selection (none for a root group: the whole scene, floor
    /// and all; a root that is one object has one).
    pub(super) fn gizmo_frame(&self, view: &View) -> Option<Frame> {
        let group = self
            .doc
            .node(&self.selected)
            .is_some_and(|v| v.get("children").is_some());
        if self.selected.is_empty() && group {
            return None;
        }
        let (own, world) = self.doc.placement(&self.selected);
        // Per-axis sizes are in the node's own frame: stretch handles use local axes.
        let space = if self.gizmo_mode == Mode::Scale && sized(self).is_some() {
            Space::Local
        } else {
            self.gizmo_space
        };
        Some(Frame::new(view, &own, &world, self.pivot(), space))
    }

    /// Where rotation and scale turn about, in the placed node's space: the centre of its
    /// bounding sphere (primitives are centred on their origin; a group need not be).
    fn pivot(&self) -> DVec3 {
        let placed = match self.doc.placing_transform(&self.selected) {
            Some(mut t) => {
                t.push(Step::Child);
                t
            }
            None => self.selected.clone(),
        };
        (self.doc.index_of(&placed))
            .and_then(|i| self.program.nodes.get(i))
            .and_then(|n| n.info.bound)
            .map_or(DVec3::ZERO, |b| b.center)
    }

    /// Handles the gizmo's hover and drags for this frame. Returns whether the pointer
    /// belongs to the gizmo (the view must not orbit, a click must not pick) and the handle
    /// to highlight.
    pub(super) fn gizmo(
        &mut self,
        ui: &egui::Ui,
        response: &egui::Response,
        view: &View,
    ) -> (bool, Option<Handle>) {
        let stretch = self.gizmo_mode == Mode::Scale && sized(self).is_some();
        let frame = self.gizmo_frame(view);
        let esc = ui.input(|i| i.key_pressed(egui::Key::Escape));
        if self.drag.is_some() && esc {
            self.doc.revert_continuous();
            self.drag = None;
            self.drag_cancelled = true;
            self.message = Some("drag cancelled".into());
        }
        if !ui.input(|i| i.pointer.primary_down()) && !response.dragged() {
            if let Some(d) = self.drag.take()
                && d.moved
            {
                self.doc.end_continuous();
            }
            self.drag_cancelled = false;
        }
        let press = ui.input(|i| i.pointer.press_origin());
        let grabbed = frame.and_then(|f| {
            press
                .filter(|p| response.rect.contains(*p))
                .and_then(|p| gizmo::hit(view, &f, self.gizmo_mode, stretch, p))
        });
        if self.drag.is_none()
            && !self.drag_cancelled
            && response.drag_started_by(egui::PointerButton::Primary)
            && let (Some(handle), Some(f), Some(start_pos)) = (grabbed, frame, press)
        {
            let (own, world) = self.doc.placement(&self.selected);
            self.doc.end_continuous();
            self.drags += 1;
            self.drag = Some(Drag {
                handle,
                start: own,
                world,
                pivot: self.pivot(),
                frame: f,
                start_pos,
                start_size: sized(self).map(|(_, _, s)| s),
                key: format!("gizmo drag {}", self.drags),
                moved: false,
            });
        }
        if let Some(d) = &mut self.drag
            && let Some(pos) = response.interact_pointer_pos()
            && pos != d.start_pos
        {
            let snapping = ui.input(|i| i.modifiers.command || i.modifiers.ctrl);
            let edit = d.apply(view, pos, snapping);
            d.moved = true;
            let key = d.key.clone();
            match edit {
                Some(Edit::Place(p)) => {
                    let sel = self.selected.clone();
                    self.doc.set_placement(&sel, p, Some(&key));
                }
                Some(Edit::Size(s)) => {
                    if let Some((path, field, _)) = sized(self) {
                        self.doc
                            .set_field(&path, field, Some(json!([s.x, s.y, s.z])), Some(&key));
                    }
                }
                None => {}
            }
        }
        let hover = ui
            .input(|i| i.pointer.hover_pos())
            .filter(|p| response.rect.contains(*p));
        let hot = self.drag.as_ref().map(|d| d.handle).or_else(|| {
            frame
                .and_then(|f| hover.and_then(|p| gizmo::hit(view, &f, self.gizmo_mode, stretch, p)))
        });
        if hot.is_some() && self.drag.is_none() {
            ui.ctx().set_cursor_icon(egui::CursorIcon::Grab);
        }
        let owns =
            self.drag.is_some() || self.drag_cancelled || (response.clicked() && grabbed.is_some());
        (owns, hot)
    }

    /// Draws the gizmo over the preview, where the node is now (a drag's maths keep the
    /// frame it started in).
    pub(super) fn draw_gizmo(&self, ui: &egui::Ui, view: &View, hot: Option<Handle>) {
        let stretch = self.gizmo_mode == Mode::Scale && sized(self).is_some();
        if let Some(f) = self.gizmo_frame(view) {
            gizmo::draw(
                &ui.painter_at(view.rect),
                view,
                &f,
                self.gizmo_mode,
                stretch,
                hot,
            );
        }
    }

    /// The gizmo's mode and space, above the viewport.
    pub(super) fn gizmo_toolbar(&mut self, ui: &mut egui::Ui) {
        // Wrapped: a narrow viewport keeps every button.
        ui.horizontal_wrapped(|ui| {
            for (mode, label, tip) in [
                (
                    Mode::Translate,
                    "Move",
                    "W: arrows move along an axis, squares in a plane",
                ),
                (Mode::Rotate, "Rotate", "E: rings turn about an axis"),
                (
                    Mode::Scale,
                    "Scale",
                    "R: the centre scales uniformly, the axes per axis where the node allows it",
                ),
            ] {
                ui.selectable_value(&mut self.gizmo_mode, mode, label)
                    .on_hover_text(format!(
                        "{tip}. Ctrl snaps (0.1 units, 15°, 10 %), Esc cancels a drag; one undo \
                         step per drag"
                    ));
            }
            ui.separator();
            ui.selectable_value(&mut self.gizmo_space, Space::World, "World")
                .on_hover_text("the gizmo's axes are the world's");
            ui.selectable_value(&mut self.gizmo_space, Space::Local, "Local")
                .on_hover_text("the gizmo's axes are the node's own");
            ui.separator();
            ui.toggle_value(&mut self.prefs.grid, "Grid")
                .on_hover_text("lines on the ground plane y = 0, a power of ten apart");
            ui.toggle_value(&mut self.prefs.axes, "Axes")
                .on_hover_text("the world axes: x red, y green, z blue");
        });
    }
}
