//! The editor's document: the scene as JSON (`SCENE_FORMAT.md`), edited through operations
//! that keep its structure legal, re-validated by the strict parser after every edit, with
//! undo and redo. No egui here, so every operation is unit-tested.
//!
//! Nodes are addressed by [`NodePath`]s from the root. The parser numbers nodes in preorder,
//! so [`Document::paths`] (also preorder) maps a `NodeId` (from a viewport pick) to a path.

mod combine;
mod history;
mod placement;

pub use combine::{COMBINE, carrier};
pub use placement::{Placement, euler_of};

use history::{Snapshot, Stored};

use crate::scene::{self, LoadError, NodeId, Scene};
use serde_json::{Map, Value, json};
use std::path::{Path, PathBuf};

/// One step from a node to a child: `"child"` or `"children"[i]`.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub enum Step {
    Child,
    Children(usize),
}

pub type NodePath = Vec<Step>;

pub use crate::scene::Arity;

/// Node kinds by menu category: the format's own groups (the registry's order).
pub fn categories() -> Vec<(&'static str, Vec<&'static str>)> {
    scene::Group::ALL
        .iter()
        .map(|g| (g.title(), scene::types_in(*g).collect()))
        .collect()
}

/// A new node of `kind` with the registry's template values; operations get `children` (or
/// `child`), a sphere where none is given.
pub fn template(kind: &str, children: Vec<Value>) -> Value {
    let mut m = Map::new();
    m.insert("type".into(), json!(kind));
    let info = scene::kind_info(kind);
    for f in info.map(|k| k.fields).unwrap_or_default() {
        if let Some(t) = f.template {
            m.insert(f.name.into(), t());
        }
    }
    let mut kids = children;
    match arity(kind) {
        Arity::Many => {
            if kids.is_empty() {
                kids.push(template("sphere", vec![]));
            }
            m.insert("children".into(), Value::Array(kids));
        }
        Arity::One => {
            let kid = kids
                .into_iter()
                .next()
                .unwrap_or_else(|| template("sphere", vec![]));
            m.insert("child".into(), kid);
        }
        Arity::Leaf => {}
    }
    Value::Object(m)
}

pub fn arity(kind: &str) -> Arity {
    scene::kind_info(kind).map_or(Arity::Leaf, |k| k.arity)
}

/// Sets `key` in `m` to `value`, or removes it for `None`.
fn put(m: &mut Map<String, Value>, key: &str, value: Option<Value>) {
    match value {
        Some(v) => {
            m.insert(key.to_string(), v);
        }
        None => {
            m.remove(key);
        }
    }
}

fn kind_of(v: &Value) -> &str {
    v.get("type").and_then(Value::as_str).unwrap_or("")
}

/// The children of a node value, with the steps that reach them.
pub fn child_steps(v: &Value) -> Vec<(Step, &Value)> {
    if let Some(c) = v.get("child") {
        return vec![(Step::Child, c)];
    }
    match v.get("children").and_then(Value::as_array) {
        Some(a) => a
            .iter()
            .enumerate()
            .map(|(i, c)| (Step::Children(i), c))
            .collect(),
        None => vec![],
    }
}

/// The child of node `v` that step `st` leads to.
fn child_at<'v>(v: &'v Value, st: &Step) -> Option<&'v Value> {
    match st {
        Step::Child => v.get("child"),
        Step::Children(i) => v.get("children")?.get(*i),
    }
}

/// Nodes in the subtree of `v`, itself included.
fn subtree_len(v: &Value) -> usize {
    let (mut n, mut stack) = (0, vec![v]);
    while let Some(v) = stack.pop() {
        n += 1;
        stack.extend(child_steps(v).into_iter().map(|(_, k)| k));
    }
    n
}

/// JSON path of a node in the format's error notation (`root.children[2].child`).
pub fn json_path(path: &[Step]) -> String {
    let mut s = String::from("root");
    for st in path {
        match st {
            Step::Child => s.push_str(".child"),
            Step::Children(i) => s.push_str(&format!(".children[{i}]")),
        }
    }
    s
}

/// Node identities, a tree of the same shape as the document's node tree: a node keeps its
/// identity when it moves or its fields change, and a new node gets a new one, so the editor's
/// selection and expanded rows follow nodes rather than positions.
#[derive(Clone, Debug, PartialEq)]
pub struct Ids {
    pub id: u64,
    pub kids: Vec<Ids>,
}

fn fresh_id() -> u64 {
    static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);
    NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
}

impl Ids {
    /// New identities for every node of `v`.
    pub fn fresh(v: &Value) -> Ids {
        Ids {
            id: fresh_id(),
            kids: child_steps(v)
                .into_iter()
                .map(|(_, c)| Ids::fresh(c))
                .collect(),
        }
    }

    fn at_mut(&mut self, path: &[Step]) -> Option<&mut Ids> {
        let mut n = self;
        for st in path {
            n = match st {
                Step::Child => n.kids.get_mut(0)?,
                Step::Children(i) => n.kids.get_mut(*i)?,
            };
        }
        Some(n)
    }

    fn at(&self, path: &[Step]) -> Option<&Ids> {
        let mut n = self;
        for st in path {
            n = match st {
                Step::Child => n.kids.first()?,
                Step::Children(i) => n.kids.get(*i)?,
            };
        }
        Some(n)
    }

    /// Gives fresh identities wherever the shape differs from `v` (an edit that replaced a
    /// subtree without saying how), keeping the rest.
    fn conform(&mut self, v: &Value) {
        let kids = child_steps(v);
        if kids.len() != self.kids.len() {
            *self = Ids::fresh(v);
            return;
        }
        for (k, (_, c)) in self.kids.iter_mut().zip(kids) {
            k.conform(c);
        }
    }
}

/// The path to the node with identity `id` in `v` (whose identities are `ids`).
fn find_path(ids: &Ids, v: &Value, id: u64, path: &mut NodePath) -> bool {
    if ids.id == id {
        return true;
    }
    for ((st, c), k) in child_steps(v).into_iter().zip(&ids.kids) {
        path.push(st);
        if find_path(k, c, id, path) {
            return true;
        }
        path.pop();
    }
    false
}

pub struct Document {
    value: Value,
    ids: Ids,
    /// The last state that parsed, which the history holds; `value` differs from it only while
    /// an invalid edit is shown (a draft, never an undo step).
    committed: Snapshot,
    /// The last document that parsed (what the viewport shows).
    scene: Scene,
    /// Why the current document does not parse, with JSON paths.
    pub problem: Option<String>,
    pub path: Option<PathBuf>,
    /// Where the document came from when that is not a scene file to save over (a PNG zeno
    /// exported, a built-in template): the save dialog proposes a JSON file beside it.
    pub origin: Option<PathBuf>,
    pub dirty: bool,
    /// The document as last opened or saved: undoing back to it leaves it clean.
    clean: Value,
    undo: Vec<Stored>,
    redo: Vec<Stored>,
    /// The redo steps a continuous edit under way set aside: cancelling it brings them back.
    parked: Option<Vec<Stored>>,
    /// Continuous edits (a slider drag) with the same key coalesce into one undo step.
    last_key: Option<String>,
    /// Changes (to a value no other document had) whenever the parsed scene changes.
    pub revision: u64,
}

/// Revisions are unique across documents, so a new or reopened document never looks
/// unchanged to the viewport.
fn next_revision() -> u64 {
    static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);
    NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
}

impl Document {
    pub fn new(scene: Scene) -> Document {
        let value = scene::to_json_value(&scene);
        let ids = Ids::fresh(&value["root"]);
        Document {
            committed: Snapshot {
                value: value.clone(),
                ids: ids.clone(),
            },
            ids,
            scene,
            problem: None,
            path: None,
            origin: None,
            dirty: false,
            clean: value.clone(),
            value,
            undo: Vec::new(),
            redo: Vec::new(),
            parked: None,
            last_key: None,
            revision: next_revision(),
        }
    }

    /// Opens a scene file, or the scene embedded in a PNG zeno exported (which is then not
    /// the file that Save writes: the document has no path, and its origin is the PNG).
    pub fn open(path: &Path) -> Result<Document, LoadError> {
        let (scene, from_png) = crate::export::png::load_scene(path)?;
        let mut d = Document::new(scene);
        if from_png {
            d.origin = Some(path.to_path_buf());
        } else {
            d.path = Some(path.to_path_buf());
        }
        Ok(d)
    }

    /// The name the editor shows: the file's name, else "untitled".
    pub fn display_name(&self) -> String {
        self.path
            .as_ref()
            .or(self.origin.as_ref())
            .and_then(|p| p.file_name())
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "untitled".into())
    }

    /// A JSON path to save to that does not overwrite anything but the document's own file:
    /// its path, else a `.json` beside its origin, else `untitled.json` here.
    pub fn suggested_path(&self) -> PathBuf {
        if let Some(p) = &self.path {
            return p.clone();
        }
        match &self.origin {
            Some(o) => o.with_extension("json"),
            None => PathBuf::from("untitled.json"),
        }
    }

    /// Every node's identity, in the shape of the node tree.
    pub fn ids(&self) -> &Ids {
        &self.ids
    }

    /// The stable identity of the node at `path`.
    pub fn uid(&self, path: &[Step]) -> Option<u64> {
        self.ids.at(path).map(|n| n.id)
    }

    /// Where the node with identity `id` is now.
    pub fn path_of_uid(&self, id: u64) -> Option<NodePath> {
        let mut p = vec![];
        find_path(&self.ids, self.root(), id, &mut p).then_some(p)
    }

    /// Writes the document atomically (temp file, then rename).
    /// Writes the document to `path` (atomically). While an invalid edit is shown, the last
    /// valid state is written instead (a file zeno would refuse helps nobody) and the result
    /// is `Ok(true)`; the draft stays on screen, unsaved.
    pub fn save(&mut self, path: &Path) -> std::io::Result<bool> {
        let draft = self.is_draft();
        let value = if draft {
            &self.committed.value
        } else {
            &self.value
        };
        let text = crate::scene::pretty(value);
        crate::export::atomic::write(path, format!("{text}\n").as_bytes())?;
        self.path = Some(path.to_path_buf());
        self.dirty = draft;
        self.clean = value.clone();
        if draft {
            // The draft's message names the file it now belongs to.
            self.reparse();
        }
        Ok(draft)
    }

    pub fn value(&self) -> &Value {
        &self.value
    }

    /// The last valid scene.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    pub fn root(&self) -> &Value {
        &self.value["root"]
    }

    pub fn node(&self, path: &[Step]) -> Option<&Value> {
        let mut v = self.value.get("root")?;
        for st in path {
            v = child_at(v, st)?;
        }
        Some(v)
    }

    fn node_mut<'a>(root: &'a mut Value, path: &[Step]) -> Option<&'a mut Value> {
        let mut v = root.get_mut("root")?;
        for st in path {
            v = match st {
                Step::Child => v.get_mut("child")?,
                Step::Children(i) => v.get_mut("children")?.get_mut(*i)?,
            };
        }
        Some(v)
    }

    /// Every node's path in preorder (the order of `NodeId`s the parser assigns). Their total
    /// length grows with depth times nodes (a chain of a thousand blends): per-frame code
    /// asks `index_of` or `path_of` instead.
    pub fn paths(&self) -> Vec<NodePath> {
        let mut out = Vec::new();
        let mut stack: Vec<(NodePath, &Value)> = vec![(vec![], self.root())];
        while let Some((p, v)) = stack.pop() {
            for (st, kid) in child_steps(v).into_iter().rev() {
                let mut q = p.clone();
                q.push(st);
                stack.push((q, kid));
            }
            out.push(p);
        }
        out
    }

    /// The preorder index (the parser's `NodeId`) of the node at `path`: one walk down the
    /// path, counting the subtrees before each step.
    pub fn index_of(&self, path: &[Step]) -> Option<usize> {
        let mut v = self.root();
        let mut index = 0;
        for st in path {
            index += 1;
            let kids = child_steps(v);
            let at = kids.iter().position(|(s, _)| s == st)?;
            index += kids[..at]
                .iter()
                .map(|(_, k)| subtree_len(k))
                .sum::<usize>();
            v = kids[at].1;
        }
        Some(index)
    }

    /// Path of the node the parser numbered `id`: preorder up to it, keeping only the
    /// current path.
    pub fn path_of(&self, id: NodeId) -> Option<NodePath> {
        let mut path = Vec::new();
        let mut stack: Vec<(usize, Option<Step>, &Value)> = vec![(0, None, self.root())];
        let mut index = 0;
        while let Some((depth, step, v)) = stack.pop() {
            path.truncate(depth);
            path.extend(step);
            if index == id.0 as usize {
                return Some(path);
            }
            index += 1;
            for (st, kid) in child_steps(v).into_iter().rev() {
                stack.push((path.len(), Some(st), kid));
            }
        }
        None
    }

    /// Nodes in the subtree at `path` (itself included); 0 where there is none.
    pub fn subtree_len(&self, path: &[Step]) -> usize {
        self.node(path).map_or(0, subtree_len)
    }

    /// Re-validates the document; true when it parses (and the scene is updated).
    fn reparse(&mut self) -> bool {
        let name = self
            .path
            .as_ref()
            .map(|p| p.display().to_string())
            .unwrap_or_else(|| "document".into());
        match scene::from_json_value(&self.value, &name) {
            Ok(s) => {
                if s != self.scene {
                    self.scene = s;
                    self.revision = next_revision();
                }
                self.problem = None;
                true
            }
            Err(e) => {
                self.problem = Some(e.to_string());
                false
            }
        }
    }

    /// Replaces the node at `path` by `node` (all new nodes).
    pub fn replace(&mut self, path: &[Step], node: Value) -> bool {
        let ids = Ids::fresh(&node);
        self.replace_with(path, node, ids)
    }

    /// Replaces the node at `path` by `node` whose identities are `ids`.
    fn replace_with(&mut self, path: &[Step], node: Value, ids: Ids) -> bool {
        self.edit_tree(None, |doc, all| {
            match (Self::node_mut(doc, path), all.at_mut(path)) {
                (Some(v), Some(i)) => {
                    *v = node;
                    *i = ids;
                    true
                }
                _ => false,
            }
        })
    }

    /// Identities of the subtree at `path`.
    fn ids_at(&self, path: &[Step]) -> Option<Ids> {
        self.ids.at(path).cloned()
    }

    /// Edits the children list of the n-ary node at `parent` and its identities together.
    fn edit_children(
        &mut self,
        parent: &[Step],
        f: impl FnOnce(&mut Vec<Value>, &mut Vec<Ids>) -> bool,
    ) -> bool {
        self.edit_tree(None, |doc, all| {
            let kids = Self::node_mut(doc, parent)
                .and_then(|v| v.get_mut("children"))
                .and_then(Value::as_array_mut);
            match (kids, all.at_mut(parent)) {
                (Some(a), Some(i)) if a.len() == i.kids.len() => f(a, &mut i.kids),
                _ => false,
            }
        })
    }

    /// Sets one field of the node at `path` (`None` removes it).
    pub fn set_field(
        &mut self,
        path: &[Step],
        field: &str,
        value: Option<Value>,
        key: Option<&str>,
    ) -> bool {
        if field == "child" || field == "children" {
            return self.edit(key, |doc| {
                let Some(Value::Object(m)) = Self::node_mut(doc, path) else {
                    return false;
                };
                put(m, field, value);
                true
            });
        }
        self.edit_fields(Some(path), key, |m| {
            put(m, field, value);
            true
        })
    }

    /// Sets a top-level section (`camera`, `render`, `lights`, `background`).
    pub fn set_section(&mut self, section: &str, value: Option<Value>, key: Option<&str>) -> bool {
        if section == "root" {
            return self.edit(key, |doc| {
                let Some(m) = doc.as_object_mut() else {
                    return false;
                };
                put(m, section, value);
                true
            });
        }
        self.edit_fields(None, key, |m| {
            put(m, section, value);
            true
        })
    }

    /// Adds a new node of `kind` under the node at `path`: as a new last child of an n-ary
    /// node; next to a unary node or a leaf that is a child of a union, as its next sibling;
    /// under any other unary node or leaf, the node at `path` is combined with it in a union.
    /// Returns the new node's path.
    pub fn add(&mut self, path: &[Step], kind: &str) -> Option<NodePath> {
        self.insert(path, template(kind, vec![]))
    }

    /// Adds a node of `kind` under the node at `path` placed by `place`: a bounded primitive
    /// gets a transform (named after the kind) that moves its template's bounding sphere to
    /// touch the surface the view looks at and scales it to the view; other kinds are added
    /// as [`Document::add`] does. Returns the new node's path (the transform's).
    pub fn add_placed(
        &mut self,
        path: &[Step],
        kind: &str,
        place: impl FnOnce(crate::compile::Bound) -> Option<(glam::DVec3, f64)>,
    ) -> Option<NodePath> {
        let node = template(kind, vec![]);
        let bound = (arity(kind) == Arity::Leaf)
            .then(|| {
                let s = scene::from_json_value(&self.with_root(node.clone()), "template").ok()?;
                crate::compile::compile(&s.root, s.render.max_distance())
                    .root()
                    .info
                    .bound
            })
            .flatten();
        let Some((translate, scale)) = bound.and_then(place) else {
            return self.insert(path, node);
        };
        let mut t = template("transform", vec![node]);
        t["name"] = json!(kind);
        t["translate"] = json!([translate.x, translate.y, translate.z]);
        t["scale"] = json!(scale);
        self.insert(path, t)
    }

    /// This document with `root` as its root (to validate a node on its own).
    fn with_root(&self, root: Value) -> Value {
        let mut v = self.value.clone();
        v["root"] = root;
        v
    }

    /// Changes the node at `path` to `kind` (same arity), keeping what carries over: name,
    /// colour, extra, the children, and every field of the same name that stays valid in
    /// the new kind (radius, half_height, blend settings between blends); the rest are the
    /// new kind's template values. One undo step; identities of the children are kept.
    pub fn convert(&mut self, path: &[Step], kind: &str) -> Result<(), String> {
        let old = self.node(path).cloned().ok_or("convert: no such node")?;
        let from = kind_of(&old).to_string();
        if arity(&from) != arity(kind) {
            return Err(format!(
                "convert: {from} and {kind} take different children ({:?} and {:?})",
                arity(&from),
                arity(kind)
            ));
        }
        let ids = self.ids_at(path).ok_or("convert: no such node")?;
        let mut new = template(kind, vec![]);
        // Same arity: the template's placeholder children give way to the node's own.
        for key in ["name", "color", "extra", "child", "children"] {
            if let Some(v) = old.get(key) {
                new[key] = v.clone();
            }
        }
        // Same-named fields carry over one by one, where the node stays valid with them.
        let info = scene::kind_info(kind).ok_or_else(|| format!("convert: unknown kind {kind}"))?;
        for f in info.fields.iter().filter(|f| !f.children) {
            let Some(v) = old.get(f.name) else { continue };
            let mut trial = new.clone();
            trial[f.name] = v.clone();
            if scene::from_json_value(&self.with_root(trial.clone()), "convert").is_ok() {
                new = trial;
            }
        }
        if self.replace_with(path, new, ids) {
            Ok(())
        } else {
            Err(self
                .problem
                .clone()
                .unwrap_or_else(|| "convert: not valid".into()))
        }
    }

    /// The node at `path` as pretty-printed JSON (what Copy puts on the clipboard).
    pub fn node_text(&self, path: &[Step]) -> Option<String> {
        Some(crate::scene::pretty(self.node(path)?))
    }

    /// Pastes `text` (a node's JSON, or a whole scene document, whose root is taken) after
    /// the node at `path` when its parent has a list of children, else as [`Document::insert`]
    /// does. The node is validated first; the error is the parser's message.
    pub fn paste(&mut self, path: &[Step], text: &str) -> Result<NodePath, String> {
        let value: Value =
            serde_json::from_str(text.trim()).map_err(|e| format!("clipboard: not JSON: {e}"))?;
        let node = match value.get("format") {
            Some(_) => value.get("root").cloned().unwrap_or(Value::Null),
            None => value,
        };
        if !node.is_object() {
            return Err("clipboard: not a node (a JSON object with a \"type\")".into());
        }
        scene::from_json_value(&self.with_root(node.clone()), "clipboard")
            .map_err(|e| e.to_string().replace("clipboard: root", "clipboard: node"))?;
        if let Some((Step::Children(i), parent)) = path.split_last() {
            return self
                .insert_after(parent, *i, node)
                .ok_or_else(|| "paste: the document refused the node".into());
        }
        self.insert(path, node)
            .ok_or_else(|| "paste: the document refused the node".into())
    }

    /// Inserts `fresh` (new nodes) as child `i + 1` of the n-ary node at `parent`.
    fn insert_after(&mut self, parent: &[Step], i: usize, fresh: Value) -> Option<NodePath> {
        let fresh_ids = Ids::fresh(&fresh);
        let ok = self.edit_children(parent, |a, ids| {
            a.insert(i + 1, fresh);
            ids.insert(i + 1, fresh_ids);
            true
        });
        let mut p = parent.to_vec();
        p.push(Step::Children(i + 1));
        ok.then_some(p)
    }

    /// Adds `fresh` (new nodes) under the node at `path`, as [`Document::add`] does.
    pub fn insert(&mut self, path: &[Step], fresh: Value) -> Option<NodePath> {
        let target = self.node(path)?.clone();
        // A child of a union gets a sibling after it: a union of the two in its place would
        // mean the same, one level deeper for every node added in a row.
        if arity(kind_of(&target)) != Arity::Many
            && let Some((Step::Children(i), parent)) = path.split_last()
            && self.node(parent).is_some_and(|p| kind_of(p) == "union")
        {
            return self.insert_after(parent, *i, fresh);
        }
        let fresh_ids = Ids::fresh(&fresh);
        if arity(kind_of(&target)) == Arity::Many {
            let n = target.get("children")?.as_array()?.len();
            let ok = self.edit_children(path, |a, ids| {
                a.push(fresh);
                ids.push(fresh_ids);
                true
            });
            let mut p = path.to_vec();
            p.push(Step::Children(n));
            return ok.then_some(p);
        }
        let ids = Ids {
            id: fresh_id(),
            kids: vec![self.ids_at(path)?, fresh_ids],
        };
        let union = template("union", vec![target, fresh]);
        let mut p = path.to_vec();
        p.push(Step::Children(1));
        self.replace_with(path, union, ids).then_some(p)
    }

    /// Removes the node at `path` from its parent. The root, and the only child of a unary
    /// node, cannot be deleted (the format needs them); an n-ary node keeps at least one child.
    pub fn delete(&mut self, path: &[Step]) -> Result<(), String> {
        let Some((last, parent)) = path.split_last() else {
            return Err("the root cannot be deleted (replace it instead)".into());
        };
        match last {
            Step::Child => Err(
                "the only child of this node cannot be deleted; unwrap the parent instead".into(),
            ),
            Step::Children(i) => {
                let len = self
                    .node(parent)
                    .and_then(|v| v.get("children"))
                    .and_then(Value::as_array)
                    .map_or(0, Vec::len);
                if len <= 1 {
                    return Err(
                        "\"children\" must be a non-empty list: unwrap the parent instead".into(),
                    );
                }
                let i = *i;
                self.edit_children(parent, |a, ids| {
                    if i >= a.len() {
                        return false;
                    }
                    a.remove(i);
                    ids.remove(i);
                    true
                });
                Ok(())
            }
        }
    }

    /// Duplicates the node at `path` next to it (in an n-ary parent), or unions it with its
    /// copy. Returns the copy's path.
    pub fn duplicate(&mut self, path: &[Step]) -> Option<NodePath> {
        let node = self.node(path)?.clone();
        let copy_ids = Ids::fresh(&node);
        if let Some((Step::Children(i), parent)) = path.split_last() {
            let i = *i;
            let copy = node.clone();
            let ok = self.edit_children(parent, |a, ids| {
                a.insert(i + 1, copy);
                ids.insert(i + 1, copy_ids);
                true
            });
            let mut p = parent.to_vec();
            p.push(Step::Children(i + 1));
            return ok.then_some(p);
        }
        let ids = Ids {
            id: fresh_id(),
            kids: vec![self.ids_at(path)?, copy_ids],
        };
        let mut p = path.to_vec();
        p.push(Step::Children(1));
        self.replace_with(path, template("union", vec![node.clone(), node]), ids)
            .then_some(p)
    }

    /// Wraps the node at `path` in a new operation or transform of `kind`.
    pub fn wrap(&mut self, path: &[Step], kind: &str) -> bool {
        if arity(kind) == Arity::Leaf {
            return false;
        }
        let (Some(node), Some(old)) = (self.node(path).cloned(), self.ids_at(path)) else {
            return false;
        };
        let ids = Ids {
            id: fresh_id(),
            kids: vec![old],
        };
        self.replace_with(path, template(kind, vec![node]), ids)
    }

    /// Replaces an interior node with its only child (unwrapping a node of several children
    /// is refused).
    pub fn unwrap(&mut self, path: &[Step]) -> Result<(), String> {
        let node = self.node(path).ok_or("no such node")?;
        let kids = child_steps(node);
        match kids.len() {
            0 => Err("a primitive has nothing to unwrap".into()),
            1 => {
                let kid = kids[0].1.clone();
                let ids = self
                    .ids_at(path)
                    .and_then(|i| i.kids.into_iter().next())
                    .ok_or("no such node")?;
                self.replace_with(path, kid, ids);
                Ok(())
            }
            _ => Err("this node has several children: delete all but one first".into()),
        }
    }

    /// Moves the node at `from` to position `index` of the n-ary node at `to_parent`
    /// (reorder or reparent). Refused where it would leave an n-ary node empty, take a
    /// unary node's only child, or move a node into its own subtree.
    pub fn move_node(
        &mut self,
        from: &[Step],
        to_parent: &[Step],
        index: usize,
    ) -> Result<(), String> {
        if to_parent.starts_with(from) {
            return Err("a node cannot move into its own subtree".into());
        }
        let Some((Step::Children(i), from_parent)) = from.split_last() else {
            return Err(
                "only children of union, intersection, difference and blend can move".into(),
            );
        };
        let i = *i;
        let parent_len = self
            .node(from_parent)
            .and_then(|v| v.get("children"))
            .and_then(Value::as_array)
            .map_or(0, Vec::len);
        let same = from_parent == to_parent;
        if parent_len <= 1 && !same {
            return Err("\"children\" must stay non-empty".into());
        }
        if self
            .node(to_parent)
            .and_then(|v| v.get("children"))
            .and_then(Value::as_array)
            .is_none()
        {
            return Err("the target is not a union, intersection, difference or blend".into());
        }
        if same && (index == i || index == i + 1) {
            // Back where it was: nothing changes, nothing to undo.
            return Ok(());
        }
        let from_parent = from_parent.to_vec();
        let to_parent = to_parent.to_vec();
        self.edit_tree(None, |doc, all| {
            let Some(node) = Self::node_mut(doc, &from_parent)
                .and_then(|v| v.get_mut("children"))
                .and_then(Value::as_array_mut)
                .filter(|a| i < a.len())
                .map(|a| a.remove(i))
            else {
                return false;
            };
            let Some(node_ids) = all
                .at_mut(&from_parent)
                .filter(|p| i < p.kids.len())
                .map(|p| p.kids.remove(i))
            else {
                return false;
            };
            // Removing from an earlier sibling list can shift the target path.
            let mut target = to_parent.clone();
            if target.len() > from_parent.len()
                && target.starts_with(&from_parent)
                && let Step::Children(j) = &mut target[from_parent.len()]
                && *j > i
            {
                *j -= 1;
            }
            let mut index = index;
            if same && index > i {
                index -= 1;
            }
            match (
                Self::node_mut(doc, &target)
                    .and_then(|v| v.get_mut("children"))
                    .and_then(Value::as_array_mut),
                all.at_mut(&target),
            ) {
                (Some(a), Some(t)) => {
                    let at = index.min(a.len());
                    a.insert(at, node);
                    t.kids.insert(at.min(t.kids.len()), node_ids);
                    true
                }
                _ => false,
            }
        });
        Ok(())
    }

    /// The display name of a node: its `name`, else its type.
    pub fn label(v: &Value) -> String {
        let kind = kind_of(v);
        match v.get("name").and_then(Value::as_str) {
            Some(n) => format!("{n} ({kind})"),
            None => kind.to_string(),
        }
    }
}

/// Object fields of a node the inspector edits (everything but type and children).
pub fn editable_fields(v: &Value) -> Vec<(String, Value)> {
    let Some(m) = v.as_object() else {
        return vec![];
    };
    m.iter()
        .filter(|(k, _)| !matches!(k.as_str(), "type" | "child" | "children"))
        .map(|(k, v)| (k.clone(), v.clone()))
        .collect()
}

/// Optional fields of each kind (with the value to add) that a node may lack.
pub fn optional_fields(kind: &str) -> Vec<(&'static str, Value)> {
    let mut out: Vec<(&'static str, Value)> =
        vec![("name", json!("node")), ("color", json!([0.8, 0.8, 0.8]))];
    let fields = scene::kind_info(kind).map(|k| k.fields).unwrap_or_default();
    out.extend(
        fields
            .iter()
            .filter(|f| f.optional)
            .filter_map(|f| Some((f.name, (f.default?)()))),
    );
    out
}

/// The choices of a string field, if it is an enumeration (field names of enumerations are
/// unique across the registry).
pub fn choices(field: &str) -> Option<&'static [&'static str]> {
    // Only lights have a "type" the inspector shows (a node's type is not a field).
    if field == "type" {
        return Some(&["directional", "point"]);
    }
    scene::KINDS
        .iter()
        .filter_map(|k| k.field(field))
        .map(|f| f.choices)
        .find(|c| !c.is_empty())
}

/// An empty object for building sections.
pub fn object() -> Value {
    Value::Object(Map::new())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn doc() -> Document {
        Document::new(scene::default_scene())
    }

    #[test]
    fn every_template_is_a_valid_node() {
        for (_, kinds) in categories() {
            for kind in kinds {
                let mut d = doc();
                assert!(d.replace(&[], template(kind, vec![])));
                assert!(d.problem.is_none(), "{kind}: {:?}", d.problem);
            }
        }
        let all: Vec<&str> = categories().into_iter().flat_map(|(_, k)| k).collect();
        for ty in scene::all_types() {
            assert!(all.contains(&ty), "{ty} missing from the add menu");
        }
    }

    #[test]
    fn undoing_back_to_the_saved_state_leaves_the_document_clean() {
        let mut d = doc();
        d.replace(&[], template("sphere", vec![]));
        assert!(d.dirty);
        d.undo();
        assert!(!d.dirty, "back as opened");
        d.redo();
        assert!(d.dirty);
        let path = std::env::temp_dir().join(format!("zeno-clean-{}.json", std::process::id()));
        d.save(&path).unwrap();
        d.set_field(&[], "radius", Some(json!(0.7)), None);
        assert!(d.dirty);
        d.undo();
        assert!(!d.dirty, "back as saved");
        d.undo();
        assert!(d.dirty, "before the save");
        std::fs::remove_file(&path).ok();
    }

    #[test]
    fn saving_during_an_invalid_edit_writes_the_last_valid_state() {
        let mut d = doc();
        d.replace(&[], template("sphere", vec![]));
        d.set_field(&[], "radius", Some(json!(-1.0)), None);
        assert!(d.is_draft());
        let path = std::env::temp_dir().join(format!("zeno-draft-{}.json", std::process::id()));
        assert!(d.save(&path).unwrap(), "the draft was left out");
        let saved = Document::open(&path).expect("a valid file");
        assert_eq!(saved.root()["radius"], 0.5);
        assert_eq!(d.root()["radius"], -1.0, "the draft stays on screen");
        assert!(d.dirty, "and unsaved");
        let problem = d.problem.clone().unwrap();
        assert!(
            problem.starts_with(&path.display().to_string()),
            "{problem}"
        );
        std::fs::remove_file(&path).ok();
    }

    #[test]
    fn convert_keeps_what_carries_over() {
        let mut d = doc();
        let mut s = template("sphere", vec![]);
        s["name"] = json!("head");
        s["color"] = json!([1.0, 0.5, 0.0]);
        s["radius"] = json!(0.7);
        d.replace(&[], template("blend", vec![s, template("box", vec![])]));
        d.set_field(&[], "radius", Some(json!(0.3)), None);
        d.set_field(&[], "mode", Some(json!("exponential")), None);
        let head = vec![Step::Children(0)];
        let uid = d.uid(&head);
        // sphere -> cylinder keeps the radius (same name, valid) and name and colour.
        d.convert(&head, "cylinder").unwrap();
        let n = d.node(&head).unwrap();
        assert_eq!(
            (n["type"].clone(), n["radius"].clone()),
            (json!("cylinder"), json!(0.7))
        );
        assert_eq!(
            (n["name"].clone(), n["color"].clone()),
            (json!("head"), json!([1.0, 0.5, 0.0]))
        );
        assert_eq!(d.uid(&head), uid, "the node keeps its identity");
        // blend -> union keeps the children; union -> blend gets the template's radius.
        d.convert(&[], "union").unwrap();
        assert_eq!(d.root()["children"].as_array().unwrap().len(), 2);
        assert!(d.root().get("mode").is_none());
        d.convert(&[], "blend").unwrap();
        assert_eq!(d.root()["radius"], 0.2);
        assert!(
            d.convert(&head, "union").is_err(),
            "a leaf cannot become an operation"
        );
        assert!(d.problem.is_none());
        d.undo();
        assert_eq!(d.root()["type"], "union", "one undo step per conversion");
    }

    #[test]
    fn add_wrap_unwrap_delete_and_undo() {
        let mut d = doc();
        let before = d.value().clone();
        let n0 = d.paths().len();
        let p = d.add(&[], "torus").unwrap();
        assert_eq!(d.node(&p).unwrap()["type"], "torus");
        assert_eq!(
            d.paths().len(),
            n0 + 1 + usize::from(arity(kind_of(&before["root"])) != Arity::Many)
        );
        assert!(d.wrap(&p, "transform"));
        let mut inner = p.clone();
        inner.push(Step::Child);
        assert_eq!(d.node(&inner).unwrap()["type"], "torus");
        d.unwrap(&p).unwrap();
        assert_eq!(d.node(&p).unwrap()["type"], "torus");
        assert!(d.problem.is_none());
        // Undo all four edits: back to the start; redo replays them.
        for _ in 0..3 {
            assert!(d.undo());
        }
        assert_eq!(d.value(), &before);
        assert!(!d.undo());
        assert!(d.redo());
        assert_eq!(d.node(&p).unwrap()["type"], "torus");
        assert!(d.delete(&[]).is_err());
    }

    /// The history keeps its states as JSON text: undo and redo bring every number back to
    /// the bit, and the node identities with them.
    #[test]
    fn undo_and_redo_bring_states_back_exactly() {
        let mut d = Document::new(crate::scene::default_scene());
        let p = d.add(&[], "sphere").unwrap();
        let mut states = vec![(d.value().clone(), d.uid(&p))];
        for r in [
            0.1 + 0.2,
            1.0 / 3.0,
            1e-300,
            123456.789e-7,
            f64::MIN_POSITIVE,
        ] {
            assert!(d.set_field(&p, "radius", Some(serde_json::json!(r)), None));
            states.push((d.value().clone(), d.uid(&p)));
        }
        for (value, uid) in states.iter().rev().skip(1) {
            assert!(d.undo());
            assert_eq!(d.value(), value);
            assert_eq!(d.uid(&p), *uid);
        }
        for (value, uid) in states.iter().skip(1) {
            assert!(d.redo());
            assert_eq!(d.value(), value);
            assert_eq!(d.uid(&p), *uid);
        }
        let r = d.node(&p).unwrap()["radius"].as_f64().unwrap();
        assert_eq!(r.to_bits(), f64::MIN_POSITIVE.to_bits());
    }

    /// Adding next to a union's child, again and again, keeps the tree flat (one union), as
    /// a user adding shapes one after another expects; elsewhere a union is made.
    #[test]
    fn adds_next_to_a_union_child_are_siblings() {
        let mut d = Document::new(crate::scene::default_scene());
        let first = d.add(&[], "sphere").unwrap();
        let depth = first.len();
        let mut p = first.clone();
        for kind in ["box", "torus", "cone"] {
            let before = d.paths().len();
            p = d.add(&p, kind).unwrap();
            assert_eq!(p.len(), depth, "{kind} is a sibling, not nested");
            assert_eq!(d.node(&p).unwrap()["type"], kind);
            assert_eq!(d.paths().len(), before + 1, "no new union");
        }
        // Under a transform's child (not a union's), the two are combined in a union.
        let mut t = d.add(&[], "transform").unwrap();
        t.push(Step::Child);
        let inner = d.node(&t).unwrap()["type"].clone();
        let q = d.add(&t, "sphere").unwrap();
        assert_eq!(d.node(&t).unwrap()["type"], "union");
        assert_eq!(d.node(&q).unwrap()["type"], "sphere");
        let mut kept = t.clone();
        kept.push(Step::Children(0));
        assert_eq!(d.node(&kept).unwrap()["type"], inner);
        assert!(d.problem.is_none());
    }

    #[test]
    fn continuous_edits_are_one_undo_step() {
        let mut d = Document::new(scene::default_scene());
        d.replace(&[], template("sphere", vec![]));
        for r in [0.6, 0.7, 0.8] {
            d.set_field(&[], "radius", Some(json!(r)), Some("radius"));
        }
        d.end_continuous();
        assert_eq!(d.root()["radius"], 0.8);
        d.undo();
        assert_eq!(d.root()["radius"], 0.5);
    }

    #[test]
    fn invalid_values_keep_the_last_good_scene_and_name_the_path() {
        let mut d = Document::new(scene::default_scene());
        d.replace(&[], template("sphere", vec![]));
        let rev = d.revision;
        d.set_field(&[], "radius", Some(json!(-1)), None);
        let problem = d.problem.clone().unwrap();
        assert!(problem.contains("root.radius"), "{problem}");
        assert_eq!(d.revision, rev);
        assert!(matches!(d.scene().root.kind, scene::NodeKind::Sphere { radius } if radius == 0.5));
    }

    #[test]
    fn structures_the_format_forbids_are_refused() {
        let mut d = Document::new(scene::default_scene());
        d.replace(&[], template("transform", vec![]));
        assert!(d.delete(&[Step::Child]).is_err());
        d.replace(&[], template("union", vec![template("sphere", vec![])]));
        assert!(d.delete(&[Step::Children(0)]).is_err());
        assert!(!d.wrap(&[], "sphere"));
        assert!(d.move_node(&[], &[Step::Children(0)], 0).is_err());
    }

    #[test]
    fn moves_reorder_and_reparent() {
        let mut d = Document::new(scene::default_scene());
        let a = template("sphere", vec![]);
        let b = template("box", vec![]);
        let inner = template(
            "union",
            vec![template("torus", vec![]), template("cone", vec![])],
        );
        d.replace(&[], template("union", vec![a, b, inner]));
        d.move_node(&[Step::Children(0)], &[], 2).unwrap();
        assert_eq!(d.root()["children"][0]["type"], "box");
        assert_eq!(d.root()["children"][1]["type"], "sphere");
        // Into the inner union (index 2), from before it: its path shifts to 1.
        d.move_node(&[Step::Children(0)], &[Step::Children(2)], 0)
            .unwrap();
        assert_eq!(d.root()["children"][1]["children"][0]["type"], "box");
        assert!(d.problem.is_none());
    }

    /// `index_of`, `path_of` and `subtree_len` agree with `paths`, on the default scene and
    /// on a chain of blends nested 300 deep (whose paths' total length is why they exist).
    #[test]
    fn node_lookups_agree_with_the_preorder_of_paths() {
        let mut chain = r#"{"type": "sphere", "radius": 0.1}"#.to_string();
        for i in 0..300 {
            chain = format!(
                r#"{{"type": "blend", "mode": "polynomial", "op": "union", "radius": 0.01, "children": [{chain}, {{"type": "transform", "translate": [{}, 0, 0], "child": {{"type": "sphere", "radius": 0.1}}}}]}}"#,
                i as f64 * 0.05
            );
        }
        let doc = format!(
            r#"{{"format": "zeno-scene", "version": 1, "camera": {{"eye": [0, 0, 5], "target": [0, 0, 0], "up": [0, 1, 0], "fov_y": 40}}, "root": {chain}}}"#
        );
        let deep = Document::new(scene::from_json_str(&doc, "chain").expect("chain"));
        for d in [Document::new(scene::default_scene()), deep] {
            let paths = d.paths();
            for (i, p) in paths.iter().enumerate() {
                assert_eq!(d.index_of(p), Some(i), "{p:?}");
                assert_eq!(d.path_of(NodeId(i as u64)).as_ref(), Some(p), "{i}");
                let under = paths[i..].iter().take_while(|q| q.starts_with(p)).count();
                assert_eq!(d.subtree_len(p), under, "{p:?}");
            }
            assert_eq!(d.path_of(NodeId(paths.len() as u64)), None);
            assert_eq!(d.index_of(&[Step::Children(9)]), None);
        }
    }

    #[test]
    fn paths_follow_the_parsers_node_ids() {
        let d = Document::new(scene::default_scene());
        let prog = crate::compile::compile(&d.scene().root, 100.0);
        for (i, n) in prog.nodes.iter().enumerate() {
            let p = d.path_of(n.id).unwrap();
            assert_eq!(
                d.node(&p).unwrap()["type"],
                prog.nodes[i].type_name,
                "node {i}"
            );
        }
    }
}
