//! The document's history: undo and redo steps, continuous edits (a drag) merged into one
//! step, and drafts (an invalid edit is shown, never kept).
//!
//! A step keeps the least that brings its state back. For an edit of one object's own
//! fields (a node's values, or a section of the document), that is the object's own fields
//! as they were; for any other edit, the whole document as compact JSON. Field edits are
//! most edits, and every step of a slider or gizmo drag: they copy nothing of the tree, so
//! their cost does not grow with the scene (on the molecule's 2,000 nodes, two copies of
//! the document and its serialisation were most of an edit's 10 ms).

use super::{Document, Ids, NodePath, Step};
use serde_json::{Map, Value};

/// Most undo steps kept.
const UNDO_LIMIT: usize = 500;

/// One state of the history: the document and its node identities.
#[derive(Clone, Debug)]
pub(super) struct Snapshot {
    pub(super) value: Value,
    pub(super) ids: Ids,
}

/// Where an object lies whose own fields an edit changes: a node (its path), or the
/// document's top level (`None`: the sections).
type Place = Option<NodePath>;

/// An object's entries in order: own fields with their values, and the keys that hold
/// children (`None`), whose values stay where they are.
type OwnFields = Vec<(String, Option<Value>)>;

/// A step as the undo and redo stacks keep it.
pub(super) enum Stored {
    /// A whole state: the document as compact JSON (the city's 2,767 nodes take 0.24 MB
    /// so, and 2.9 MB as a `Value`: 500 undo steps held 1.45 GB), and its identities.
    Whole { json: Box<str>, ids: Ids },
    /// The own fields of the object at `place` as they were; the rest of the document, and
    /// every node's identity, as in the state it is applied to.
    Fields { place: Place, fields: OwnFields },
}

impl Stored {
    pub(super) fn of(s: Snapshot) -> Stored {
        Stored::Whole {
            json: serde_json::to_string(&s.value)
                .expect("a JSON value serialises")
                .into(),
            ids: s.ids,
        }
    }
}

/// The state a whole step keeps (numbers round-trip exactly: `float_roundtrip`).
fn snapshot_of(json: &str, ids: Ids) -> Snapshot {
    Snapshot {
        value: crate::scene::json_value(json).expect("the history's own JSON parses"),
        ids,
    }
}

/// Whether `key` holds children in the object at `place` (the root, at the top level).
fn holds_children(place: &Place, key: &str) -> bool {
    match place {
        None => key == "root",
        Some(_) => key == "child" || key == "children",
    }
}

fn object_at<'a>(doc: &'a mut Value, place: &Place) -> Option<&'a mut Map<String, Value>> {
    match place {
        None => doc.as_object_mut(),
        Some(p) => Document::node_mut(doc, p)?.as_object_mut(),
    }
}

/// The own fields of `m`, in order (copies of the values; none of the children).
fn own_fields(place: &Place, m: &Map<String, Value>) -> OwnFields {
    m.iter()
        .map(|(k, v)| (k.clone(), (!holds_children(place, k)).then(|| v.clone())))
        .collect()
}

/// Gives `m` the entries `fields` in their order, its children staying; returns its own
/// fields as they were (the inverse step's). Exact to the entries' order, which a save
/// writes.
fn swap_own_fields(place: &Place, m: &mut Map<String, Value>, fields: OwnFields) -> OwnFields {
    let mut kids = Vec::new();
    let mut old = Vec::with_capacity(m.len());
    for (k, v) in std::mem::take(m) {
        if holds_children(place, &k) {
            kids.push((k.clone(), v));
            old.push((k, None));
        } else {
            old.push((k, Some(v)));
        }
    }
    for (k, v) in fields {
        let v = v.or_else(|| {
            let at = kids.iter().position(|(c, _)| *c == k)?;
            Some(kids.swap_remove(at).1)
        });
        if let Some(v) = v {
            m.insert(k, v);
        }
    }
    // Children the step did not place (none, where the shape is the step's).
    for (k, v) in kids {
        m.insert(k, v);
    }
    old
}

impl Document {
    pub fn can_undo(&self) -> bool {
        !self.undo.is_empty()
    }

    /// Steps that undo can take back.
    pub fn history_len(&self) -> usize {
        self.undo.len()
    }

    pub fn can_redo(&self) -> bool {
        !self.redo.is_empty()
    }

    /// Applies `f` to a copy of the whole document; keeps it and re-parses. Returns false
    /// when `f` declined (returned false). See [`Document::edit_tree`].
    pub fn edit(&mut self, key: Option<&str>, f: impl FnOnce(&mut Value) -> bool) -> bool {
        self.edit_tree(key, |v, _| f(v))
    }

    /// Applies `f` to a copy of the document and its node identities (so structural edits say
    /// where each node went). A result that parses becomes one undo step, or merges into the
    /// last one when `key` repeats the previous continuous edit (a drag); one that does not is
    /// shown as a draft with the parser's message and never enters the history: undo discards
    /// it, and the viewport keeps the last valid scene.
    pub fn edit_tree(
        &mut self,
        key: Option<&str>,
        f: impl FnOnce(&mut Value, &mut Ids) -> bool,
    ) -> bool {
        let mut next = self.value.clone();
        let mut ids = self.ids.clone();
        if !f(&mut next, &mut ids) {
            return false;
        }
        if let Some(root) = next.get("root") {
            ids.conform(root);
        }
        self.value = next;
        self.ids = ids;
        self.drop_redo(key);
        self.dirty = true;
        if self.reparse() {
            // A whole step merges into a whole step only: a field step would not undo it.
            let merge =
                self.continues(key) && matches!(self.undo.last(), Some(Stored::Whole { .. }));
            let now = self.snapshot();
            let before = std::mem::replace(&mut self.committed, now);
            if !merge {
                self.push_undo(Stored::of(before));
            }
            self.last_key = key.map(String::from);
        }
        true
    }

    /// Applies `f` to the own fields of the object at `place` (a node, or with `None` the
    /// document's sections), in place: `f` must not touch the keys that hold children. As
    /// [`Document::edit_tree`] does otherwise, but the undo step keeps only that object's
    /// fields, and nothing of the tree is copied. An edit that changes nothing is no step.
    pub(super) fn edit_fields(
        &mut self,
        place: Option<&[Step]>,
        key: Option<&str>,
        f: impl FnOnce(&mut Map<String, Value>) -> bool,
    ) -> bool {
        let place: Place = place.map(<[Step]>::to_vec);
        if self.is_draft() {
            // A draft may differ from the last valid state anywhere: the whole way.
            return self.edit_tree(key, |doc, _| object_at(doc, &place).is_some_and(f));
        }
        let Some(m) = object_at(&mut self.value, &place) else {
            return false;
        };
        let before = own_fields(&place, m);
        if !f(m) {
            swap_own_fields(&place, m, before);
            return false;
        }
        let after = own_fields(&place, m);
        if after == before {
            return true;
        }
        self.drop_redo(key);
        self.dirty = true;
        if self.reparse() {
            if let Some(c) = object_at(&mut self.committed.value, &place) {
                swap_own_fields(&place, c, after);
            }
            let merge = self.continues(key)
                && match self.undo.last() {
                    Some(Stored::Whole { .. }) => true,
                    Some(Stored::Fields { place: p, .. }) => *p == place,
                    None => false,
                };
            if !merge {
                self.push_undo(Stored::Fields {
                    place,
                    fields: before,
                });
            }
            self.last_key = key.map(String::from);
        }
        true
    }

    /// Whether an edit with `key` continues the last one (the same drag).
    fn continues(&self, key: Option<&str>) -> bool {
        key.is_some() && key == self.last_key.as_deref()
    }

    /// An edit ends the redo history; the first step of a continuous one (`key`) sets it
    /// aside instead, until the edit ends, so that cancelling it (Esc) leaves redo as it was.
    fn drop_redo(&mut self, key: Option<&str>) {
        match key {
            Some(_) if self.parked.is_none() && !self.continues(key) => {
                self.parked = Some(std::mem::take(&mut self.redo));
            }
            Some(_) => self.redo.clear(),
            None => {
                self.redo.clear();
                self.parked = None;
            }
        }
    }

    fn push_undo(&mut self, s: Stored) {
        self.undo.push(s);
        if self.undo.len() > UNDO_LIMIT {
            self.undo.remove(0);
        }
    }

    fn snapshot(&self) -> Snapshot {
        Snapshot {
            value: self.value.clone(),
            ids: self.ids.clone(),
        }
    }

    /// Whether an invalid edit is being shown (the history holds the state before it).
    pub fn is_draft(&self) -> bool {
        self.problem.is_some()
    }

    /// Whether the last edit is a step of a continuous one under way (a drag).
    pub fn continuing(&self) -> bool {
        self.last_key.is_some()
    }

    /// Ends a continuous edit, so the next one starts a new undo step.
    pub fn end_continuous(&mut self) {
        self.last_key = None;
        self.parked = None;
    }

    /// Cancels the continuous edit under way (a drag, Esc): back to the state before its
    /// first step, which leaves the history (no redo). Returns false when none is under way.
    pub fn revert_continuous(&mut self) -> bool {
        let under_way = self.last_key.take().is_some();
        let parked = self.parked.take();
        let draft = self.is_draft();
        if draft {
            self.restore(self.committed.clone());
        }
        let reverted = match under_way {
            false => draft,
            true => self.undo.pop().map(|s| self.apply(s)).is_some(),
        };
        if let Some(redo) = parked {
            self.redo = redo;
        }
        reverted
    }

    /// Back to the state before the last committed edit; an invalid draft is discarded first,
    /// as the one step it is.
    pub fn undo(&mut self) -> bool {
        if self.is_draft() {
            self.restore(self.committed.clone());
            return true;
        }
        match self.undo.pop() {
            Some(s) => {
                let inverse = self.apply(s);
                self.redo.push(inverse);
                true
            }
            None => false,
        }
    }

    pub fn redo(&mut self) -> bool {
        match self.redo.pop() {
            Some(s) => {
                if self.is_draft() {
                    self.restore(self.committed.clone());
                }
                let inverse = self.apply(s);
                self.undo.push(inverse);
                true
            }
            None => false,
        }
    }

    /// Takes the state step `s` keeps (no draft being shown); returns the step back to the
    /// state before.
    fn apply(&mut self, s: Stored) -> Stored {
        let inverse = match s {
            Stored::Whole { json, ids } => {
                let s = snapshot_of(&json, ids);
                let now = std::mem::replace(&mut self.committed, s.clone());
                self.value = s.value;
                self.ids = s.ids;
                Stored::of(now)
            }
            Stored::Fields { place, fields } => {
                if let Some(m) = object_at(&mut self.value, &place) {
                    swap_own_fields(&place, m, fields.clone());
                }
                let old = object_at(&mut self.committed.value, &place)
                    .map(|m| swap_own_fields(&place, m, fields))
                    .unwrap_or_default();
                Stored::Fields { place, fields: old }
            }
        };
        self.last_key = None;
        self.parked = None;
        self.dirty = self.value != self.clean;
        self.reparse();
        inverse
    }

    /// Shows state `s` (the last valid one, when a draft is discarded).
    fn restore(&mut self, s: Snapshot) {
        self.value = s.value;
        self.ids = s.ids;
        self.last_key = None;
        self.dirty = self.value != self.clean;
        self.reparse();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::document::Placement;
    use crate::scene::{self, pretty};
    use glam::DVec3;
    use serde_json::json;

    fn text(d: &Document) -> String {
        pretty(d.value())
    }

    /// Field steps (values, sections, a drag's placements) and whole steps (a new node, a
    /// transform a drag inserts) in one history: undo brings every state back to the byte
    /// (the order of a node's fields, which a save writes, included), and redo every one.
    #[test]
    fn a_mixed_history_brings_every_state_back_to_the_byte() {
        let mut d = Document::new(scene::default_scene());
        let mut states = vec![text(&d)];
        let p = d.add(&[], "sphere").unwrap();
        states.push(text(&d));
        // "name" goes after the fields the template has; removed and set again, it goes
        // after "radius": the order is part of each state.
        assert!(d.set_field(&p, "name", Some(json!("ball")), None));
        states.push(text(&d));
        assert!(d.set_field(&p, "radius", Some(json!(0.25)), None));
        states.push(text(&d));
        assert!(d.set_field(&p, "name", None, None));
        states.push(text(&d));
        assert!(d.set_field(&p, "name", Some(json!("ball")), None));
        states.push(text(&d));
        assert!(d.set_section("background", Some(json!([0.1, 0.2, 0.3])), None));
        states.push(text(&d));
        // A drag: its first step inserts a transform, the next ones move it.
        for x in [0.1, 0.2, 0.3] {
            let place = Placement {
                translate: DVec3::new(x, 0.0, 0.0),
                ..Placement::default()
            };
            assert!(d.set_placement(&p, place, Some("drag")));
        }
        d.end_continuous();
        states.push(text(&d));
        let t = d.placing_transform(&p).unwrap();
        // A second drag, of the transform now there: field steps only.
        for s in [1.5, 2.0] {
            let place = Placement {
                scale: s,
                ..d.placement(&t).0
            };
            assert!(d.set_placement(&t, place, Some("drag")));
        }
        d.end_continuous();
        states.push(text(&d));
        assert_eq!(
            d.history_len(),
            states.len() - 1,
            "one step per edit, a drag one"
        );
        for s in states.iter().rev().skip(1) {
            assert!(d.undo());
            assert_eq!(text(&d), *s);
            assert!(d.problem.is_none());
        }
        assert!(!d.undo());
        assert!(!d.dirty, "back to the state opened");
        for s in states.iter().skip(1) {
            assert!(d.redo());
            assert_eq!(text(&d), *s);
        }
        assert!(!d.redo());
    }

    /// Esc during a drag leaves redo as it was before the drag; a drag that ends, or any
    /// other edit, ends it.
    #[test]
    fn a_cancelled_drag_keeps_the_redo_steps() {
        let mut d = Document::new(scene::default_scene());
        let p = d.add(&[], "sphere").unwrap();
        assert!(d.set_field(&p, "radius", Some(json!(0.3)), None));
        assert!(d.undo());
        let before = text(&d);
        for r in [0.6, 0.7] {
            assert!(d.set_field(&p, "radius", Some(json!(r)), Some("r")));
        }
        assert!(!d.can_redo(), "a drag under way has no redo");
        assert!(d.revert_continuous());
        assert_eq!(text(&d), before);
        assert!(d.redo(), "the redo step is back");
        assert_eq!(d.node(&p).unwrap()["radius"], 0.3);
        assert!(d.undo());
        assert!(d.set_field(&p, "radius", Some(json!(0.6)), Some("r")));
        d.end_continuous();
        assert!(!d.revert_continuous());
        assert!(!d.can_redo(), "a finished drag ends redo");
    }

    /// Esc during a drag of field steps puts the fields back, with no redo; a field edit
    /// that changes nothing is no step; one shown as a draft (invalid) goes the whole way
    /// and is discarded by one undo.
    #[test]
    fn field_steps_revert_skip_no_ops_and_keep_drafts_out() {
        let mut d = Document::new(scene::default_scene());
        let p = d.add(&[], "sphere").unwrap();
        let before = text(&d);
        let steps = d.history_len();
        for r in [0.6, 0.7] {
            assert!(d.set_field(&p, "radius", Some(json!(r)), Some("r")));
        }
        assert!(d.revert_continuous());
        assert_eq!(text(&d), before);
        assert_eq!(d.history_len(), steps);
        assert!(!d.can_redo());
        let r = d.node(&p).unwrap()["radius"].clone();
        assert!(d.set_field(&p, "radius", Some(r), None));
        assert_eq!(d.history_len(), steps, "no step for no change");
        assert!(d.set_field(&p, "radius", Some(json!(-1.0)), None));
        assert!(d.is_draft());
        assert!(d.set_field(&p, "name", Some(json!("still a draft")), None));
        assert!(d.is_draft());
        assert_eq!(d.history_len(), steps);
        assert!(d.undo());
        assert_eq!(text(&d), before);
        assert!(d.problem.is_none());
    }
}
