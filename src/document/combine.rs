//! Edits of several selected nodes at once, each one undo step: one-click CSG (they move
//! under a new operation) and deleting them together.

use super::{Document, Ids, NodePath, Step, fresh_id, template};
use serde_json::{Value, json};

/// The operations the editor offers on a multi-selection: the kind and, for the smooth
/// versions (blends), the blend's `op`.
pub const COMBINE: [(&str, &str, Option<&str>); 6] = [
    ("Union", "union", None),
    ("Subtract", "difference", None),
    ("Intersect", "intersection", None),
    ("Smooth union", "blend", Some("union")),
    ("Smooth subtract", "blend", Some("difference")),
    ("Smooth intersect", "blend", Some("intersection")),
];

/// Where a selected node can be taken from: the node itself, or, when it is the only child
/// of unary nodes (a transform, a twist), the outermost of them, which carries it along (a
/// sphere under its transform moves with its placement).
pub fn carrier(path: &[Step]) -> NodePath {
    let mut p = path.to_vec();
    while p.last() == Some(&Step::Child) {
        p.pop();
    }
    p
}

/// A path as a preorder sort key (`Child` counts as index 0).
fn key(path: &[Step]) -> Vec<usize> {
    path.iter()
        .map(|s| match s {
            Step::Child => 0,
            Step::Children(i) => *i,
        })
        .collect()
}

/// Removes the children at `paths` from their n-ary parents, last first in preorder, so
/// that each removal leaves the paths still to remove intact.
fn remove_children(doc: &mut Value, all: &mut Ids, paths: &[NodePath]) -> bool {
    let mut order = paths.to_vec();
    order.sort_by_key(|p| std::cmp::Reverse(key(p)));
    for p in &order {
        let Some((Step::Children(i), parent)) = p.split_last() else {
            return false;
        };
        let list = Document::node_mut(doc, parent)
            .and_then(|v| v.get_mut("children"))
            .and_then(Value::as_array_mut);
        match (list, all.at_mut(parent)) {
            (Some(a), Some(pi)) if *i < a.len() && *i < pi.kids.len() => {
                a.remove(*i);
                pi.kids.remove(*i);
            }
            _ => return false,
        }
    }
    true
}

impl Document {
    /// Puts the nodes at `paths` (in this order: for a difference, the first minus the rest)
    /// under a new node of `kind` (with blend `op` and `radius` for the smooth versions),
    /// which takes the first node's place; the others leave their parents. Refused, with the
    /// reason, for fewer than two nodes, the root, a node together with a part of itself, or
    /// a parent that would be left without children. Returns the new node's path.
    pub fn combine(
        &mut self,
        paths: &[NodePath],
        kind: &str,
        op: Option<&str>,
        radius: Option<f64>,
    ) -> Result<NodePath, String> {
        let mut carriers: Vec<NodePath> = Vec::new();
        for p in paths {
            let c = carrier(p);
            if !carriers.contains(&c) {
                carriers.push(c);
            }
        }
        if carriers.len() < 2 {
            return Err("select two or more nodes to combine (Ctrl-click adds one)".into());
        }
        if carriers.iter().any(Vec::is_empty) {
            return Err("the root cannot move under a new operation: select its parts".into());
        }
        for a in &carriers {
            if let Some(b) = carriers.iter().find(|b| *b != a && a.starts_with(b)) {
                return Err(format!(
                    "{} is part of {}: select one of them",
                    self.label_at(a),
                    self.label_at(b)
                ));
            }
        }
        // Every carrier is a child of an n-ary node; parents other than the first one's
        // (which keeps the new node) must keep at least one child.
        let first_parent = &carriers[0][..carriers[0].len() - 1];
        for c in &carriers[1..] {
            let parent = &c[..c.len() - 1];
            if parent == first_parent {
                continue;
            }
            if self.children_left(parent, &carriers) == 0 {
                return Err(format!(
                    "combining would leave {} without children: select it instead",
                    self.label_at(parent)
                ));
            }
        }
        let mut kids = Vec::new();
        let mut kid_ids = Vec::new();
        for c in &carriers {
            kids.push(self.node(c).cloned().ok_or("no such node")?);
            kid_ids.push(self.ids_at(c).ok_or("no such node")?);
        }
        let mut node = template(kind, kids);
        if let Some(o) = op {
            node["op"] = json!(o);
        }
        if let Some(r) = radius {
            node["radius"] = json!(r);
        }
        let uid = fresh_id();
        let ids = Ids {
            id: uid,
            kids: kid_ids,
        };
        // The new node replaces the first in place (no path shifts); the rest are removed
        // last first in preorder, so each removal leaves the paths still to remove intact.
        let rest: Vec<NodePath> = carriers[1..].to_vec();
        let first = carriers[0].clone();
        let ok = self.edit_tree(None, |doc, all| {
            match (Self::node_mut(doc, &first), all.at_mut(&first)) {
                (Some(v), Some(i)) => {
                    *v = node;
                    *i = ids;
                }
                _ => return false,
            }
            remove_children(doc, all, &rest)
        });
        if !ok {
            return Err("combine: the document refused the edit".into());
        }
        if let Some(e) = &self.problem {
            return Err(e.clone());
        }
        self.path_of_uid(uid)
            .ok_or_else(|| "combine: the new node was lost".into())
    }

    /// Deletes the nodes at `paths` together (those inside another selected node go with
    /// it). Refused, with the reason, where [`Document::delete`] would refuse one of them or
    /// a parent would be left without children.
    pub fn delete_all(&mut self, paths: &[NodePath]) -> Result<(), String> {
        let mut gone: Vec<NodePath> = paths
            .iter()
            .filter(|p| !paths.iter().any(|q| q != *p && p.starts_with(q)))
            .cloned()
            .collect();
        gone.dedup();
        if gone.len() <= 1 {
            return match gone.first() {
                Some(p) => self.delete(p),
                None => Ok(()),
            };
        }
        for p in &gone {
            let Some((Step::Children(_), parent)) = p.split_last() else {
                return Err(format!(
                    "{} cannot be deleted (the root, or the only child of its parent): \
                     unwrap the parent instead",
                    self.label_at(p)
                ));
            };
            if self.children_left(parent, &gone) == 0 {
                return Err(format!(
                    "deleting these would leave {} without children: delete it instead",
                    self.label_at(parent)
                ));
            }
        }
        if self.edit_tree(None, |doc, all| remove_children(doc, all, &gone)) {
            Ok(())
        } else {
            Err("delete: the document refused the edit".into())
        }
    }

    /// How many children the n-ary node at `parent` keeps when `removed` go (those of
    /// `removed` that are its children count).
    fn children_left(&self, parent: &[Step], removed: &[NodePath]) -> usize {
        let len = self
            .node(parent)
            .and_then(|v| v.get("children"))
            .and_then(Value::as_array)
            .map_or(0, Vec::len);
        let taken = removed
            .iter()
            .filter(|d| d.len() == parent.len() + 1 && d.starts_with(parent))
            .count();
        len.saturating_sub(taken)
    }

    fn label_at(&self, path: &[Step]) -> String {
        self.node(path).map(Document::label).unwrap_or_default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene;
    use Step::{Child, Children};

    /// A union of a sphere, a box under a transform and a torus.
    fn three() -> Document {
        let mut d = Document::new(scene::default_scene());
        let root = json!({"type": "union", "children": [
            {"type": "sphere", "radius": 0.5, "name": "ball"},
            {"type": "transform", "translate": [1, 0, 0],
             "child": {"type": "box", "half_extents": [0.3, 0.3, 0.3], "name": "crate"}},
            {"type": "torus", "major_radius": 0.5, "minor_radius": 0.1, "name": "ring"}
        ]});
        assert!(d.replace(&[], root));
        d
    }

    #[test]
    fn smooth_union_takes_the_first_place_and_carries_transforms() {
        let mut d = three();
        let ball = d.uid(&[Children(0)]).unwrap();
        let crate_uid = d.uid(&[Children(1), Child]).unwrap();
        let undo_before = d.undo.len();
        let p = d
            .combine(
                &[vec![Children(0)], vec![Children(1), Child]],
                "blend",
                Some("union"),
                Some(0.15),
            )
            .unwrap();
        assert_eq!(p, vec![Children(0)]);
        let b = d.node(&p).unwrap();
        assert_eq!(b["type"], "blend");
        assert_eq!(b["radius"], 0.15);
        assert_eq!(b["op"], "union");
        assert_eq!(b["children"][0]["name"], "ball");
        // The box came with its transform, so it stays where it was.
        assert_eq!(b["children"][1]["type"], "transform");
        assert_eq!(b["children"][1]["translate"], json!([1, 0, 0]));
        assert_eq!(d.root()["children"].as_array().unwrap().len(), 2);
        assert_eq!(d.root()["children"][1]["name"], "ring");
        // Identities moved with the nodes; one undo step restores the three.
        assert_eq!(d.path_of_uid(ball), Some(vec![Children(0), Children(0)]));
        assert_eq!(
            d.path_of_uid(crate_uid),
            Some(vec![Children(0), Children(1), Child])
        );
        assert_eq!(d.undo.len(), undo_before + 1);
        d.undo();
        assert_eq!(d.root()["children"].as_array().unwrap().len(), 3);
    }

    #[test]
    fn subtract_keeps_the_selection_order() {
        let mut d = three();
        let p = d
            .combine(
                &[vec![Children(2)], vec![Children(0)]],
                "difference",
                None,
                None,
            )
            .unwrap();
        // The ring was selected first: ring minus ball, in the ring's place.
        assert_eq!(p, vec![Children(1)]);
        let n = d.node(&p).unwrap();
        assert_eq!(n["type"], "difference");
        assert_eq!(n["children"][0]["name"], "ring");
        assert_eq!(n["children"][1]["name"], "ball");
    }

    #[test]
    fn combine_refuses_what_it_cannot_do() {
        let mut d = three();
        let before = d.value().clone();
        let one = d.combine(&[vec![Children(0)]], "union", None, None);
        assert!(one.unwrap_err().contains("two or more"));
        let root = d.combine(&[vec![], vec![Children(0)]], "union", None, None);
        assert!(root.unwrap_err().contains("root"));
        // The transform and its own box are one object: not two.
        let nested = d.combine(
            &[vec![Children(1)], vec![Children(1), Child]],
            "union",
            None,
            None,
        );
        assert!(nested.unwrap_err().contains("two or more"));
        assert_eq!(d.value(), &before, "nothing changed");
    }

    #[test]
    fn several_nodes_are_deleted_in_one_step() {
        let mut d = three();
        let undo = d.history_len();
        let ring = d.uid(&[Children(2)]).unwrap();
        // The box's transform and the box inside it: one object; the ball.
        d.delete_all(&[
            vec![Children(0)],
            vec![Children(1)],
            vec![Children(1), Child],
        ])
        .unwrap();
        assert_eq!(d.history_len(), undo + 1);
        let kids = d.root()["children"].as_array().unwrap();
        assert_eq!(kids.len(), 1);
        assert_eq!(d.path_of_uid(ring), Some(vec![Children(0)]));
        // All three would empty the union: refused, nothing changed.
        let before = d.value().clone();
        d.undo();
        let all = [vec![Children(0)], vec![Children(1)], vec![Children(2)]];
        assert!(d.delete_all(&all).unwrap_err().contains("without children"));
        let e = d.delete_all(&[vec![Children(0)], vec![Children(1), Child]]);
        assert!(e.unwrap_err().contains("cannot be deleted"));
        assert_ne!(d.value(), &before, "back to three objects");
        assert_eq!(d.root()["children"].as_array().unwrap().len(), 3);
    }

    #[test]
    fn combine_refuses_to_empty_a_parent() {
        let mut d = Document::new(scene::default_scene());
        let root = json!({"type": "union", "children": [
            {"type": "sphere", "radius": 0.5},
            {"type": "union", "children": [{"type": "sphere", "radius": 0.2}]}
        ]});
        assert!(d.replace(&[], root));
        let e = d
            .combine(
                &[vec![Children(0)], vec![Children(1), Children(0)]],
                "union",
                None,
                None,
            )
            .unwrap_err();
        assert!(e.contains("without children"), "{e}");
    }
}
