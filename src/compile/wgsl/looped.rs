//! Looped code for large scenes: the program's tree becomes data (an event list in the
//! parameter buffer) that one loop interprets, so the shader's size no longer grows with the
//! node count. Straight-line code compiles superlinearly on lavapipe (a 601-node union took
//! ~150 s); the loop's text depends only on the *set* of node kinds and choices in the scene,
//! so it compiles in about the time of a small scene, and most structural edits of a large
//! scene rewrite the buffer without a rebuild.
//!
//! Events walk the tree depth first: `Enter` an interior node, `Leaf` (a value at the current
//! point), `Exit` (finish the value). The current point, value and colour live in registers.
//! Only two kinds of node push a *frame* (saved point, accumulator, fold step): n-ary nodes,
//! whose children each start from the node's point and fold into one accumulator, and
//! deformations whose finishing step reads their input point after they or their subtree
//! moved it.
//! Chains of unary nodes (transforms, offsets) push nothing, so a 1000-deep chain runs with
//! the smallest stack; an n-ary node whose first child gives the point back pushes its frame
//! after that child (a *late* enter), so a left-deep chain of unions nests one frame deep. Stacks are private arrays; lavapipe compiles dynamic indexing into them
//! in time superlinear in their length (a 256-deep stack took minutes), so programs whose
//! frames nest deeper than [`MAX_FRAMES`] are not given looped code.
//!
//! Primitive leaves (under at most one transform) go through *runs*: one event followed by a
//! record per member, interpreted by an inner loop whose body holds only the leaf, fold and
//! chain-finish cases. Lavapipe executes every branch of a loop body for every lane, taken or
//! not (it has no uniform branches), so an event costs the sum of all the body's cases; a
//! union's child under a transform took three such events (enter, leaf, exit) and now takes
//! one cheap iteration. A run's members are the children of one n-ary node, folded into its
//! frame, or a *chain*: left-deep two-child nodes (`blend(blend(a, b), c)`, as generators
//! write long folds), each folding the run so far with its second child.

use super::super::layout::TRANSFORM;
use super::exprs::{
    Site, color_step, finish_expr, finish_reads_point, fold_expr, fold_step, leaf_expr, needs_of,
    point_expr,
};
use crate::compile::{Op, Program};
use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write;

/// Scenes with at least this many nodes get looped code (measured on lavapipe; see
/// `cargo bench --bench gpu`).
pub const LOOPED_MIN_NODES: usize = 128;

/// Deepest nesting of frames looped code supports.
pub const MAX_FRAMES: usize = 64;

/// Words per event: flags | kind << 16 | case, parameter offset, count, extra.
pub const EVENT_WORDS: usize = 4;
/// Words before the first event: the event count, then padding to a vec4.
pub const HEADER_WORDS: usize = 4;

const LEAF: u32 = 0;
const ENTER: u32 = 1;
const EXIT: u32 = 2;
/// A run of primitive leaves ([`Ev::Run`]): its member records follow it in the list.
const RUN: u32 = 3;
/// Flags in word 0, above the kind.
const SAVES: u32 = 1 << 18;
const DOMAIN: u32 = 1 << 19;
const TO_FRAME: u32 = 1 << 20;
const LATE: u32 = 1 << 21;
/// Flags of a run: its members fold into the frame on top, or chain.
const INTO_FRAME: u32 = 1 << 22;
const CHAIN: u32 = 1 << 23;
/// Flag of a member record (above its leaf case): its leaf sits under a transform.
const MOVED: u32 = 1 << 16;

/// Does this program get looped code by default?
pub fn wanted(prog: &Program) -> bool {
    prog.code.len() >= LOOPED_MIN_NODES && fits(prog)
}

/// The distinct WGSL texts of one kind of switch, numbered in sorted order so the shader
/// depends on the set of texts only.
#[derive(Default)]
struct Cases {
    texts: BTreeMap<String, u32>,
}

impl Cases {
    fn add(&mut self, text: String) {
        self.texts.entry(text).or_insert(0);
    }

    fn number(&mut self, first: u32) {
        for (i, v) in self.texts.values_mut().enumerate() {
            *v = first + i as u32;
        }
    }

    fn id(&self, text: &str) -> Option<u32> {
        self.texts.get(text).copied()
    }

    fn switch(&self, out: &mut String, indent: &str, body: impl Fn(&str) -> String) {
        self.switch_of(out, indent, |t| Some(body(t)));
    }

    /// A switch over the cases for which `body` gives code.
    fn switch_of(&self, out: &mut String, indent: &str, body: impl Fn(&str) -> Option<String>) {
        let _ = writeln!(out, "{indent}switch cs {{");
        for (text, id) in &self.texts {
            if let Some(b) = body(text) {
                let _ = writeln!(out, "{indent}    case {id}u: {{ {b} }}");
            }
        }
        let _ = writeln!(out, "{indent}    default: {{}}\n{indent}}}");
    }
}

/// Per node: the texts of its leaf value, its point map, its finish and its fold step.
#[derive(Clone)]
struct NodeTexts {
    leaf: Option<String>,
    point: Option<String>,
    finish: Option<String>,
    fold: Option<String>,
    /// A primitive leaf's colour, at this offset in its parameters: it can be a run's member.
    member: Option<u32>,
}

fn texts(prog: &Program, i: usize) -> NodeTexts {
    node_texts(&prog.code[i].op, prog.kids(i).is_empty())
}

/// Where a leaf's colour lies in its parameters: the last three.
fn color_at(op: &Op) -> u32 {
    super::param_count(op, true) as u32 - 3
}

/// The texts of a node with this op, a leaf or not.
fn node_texts(op: &Op, leaf: bool) -> NodeTexts {
    let s = Site::Looped;
    if leaf {
        return NodeTexts {
            leaf: Some(leaf_expr(op, "p", s)),
            point: None,
            finish: None,
            fold: None,
            member: matches!(op, Op::Prim(_)).then(|| color_at(op)),
        };
    }
    let fold = fold_step(op).map(|_| {
        format!(
            "if (want_color) {{ {} }} r = {};",
            color_step(op, "a", "acol", "v", "c", s),
            fold_expr(op, "a", "v", s)
        )
    });
    NodeTexts {
        leaf: None,
        point: point_expr(op, "p", s),
        finish: Some(finish_expr(op, "p", "v", s)),
        fold,
        member: None,
    }
}

/// The looped shader's scene functions and the library blocks they need.
pub struct Looped {
    pub functions: String,
    pub needs: BTreeSet<&'static str>,
    /// Words the event list takes before the nodes' parameters.
    pub code_words: usize,
}

/// The switches' texts, numbered: the shader is generated from them, and every program it
/// interprets (the scene's, or the cells' pruned from it) numbers its events by them.
pub struct Switches {
    leaf: Cases,
    point: Cases,
    finish: Cases,
    fold: Cases,
    /// The leaf texts of primitives (the members of runs), with their colours' offsets.
    members: BTreeMap<String, u32>,
    /// The finish texts of n-ary nodes (a chain's).
    chained: BTreeSet<String>,
    /// Per node of the program they were made from: its leaf (or point) case, finish case
    /// and fold case. The programs pruned from it copy its nodes, so their events look
    /// their cases up here by scene index instead of writing every node's WGSL text again.
    ids: Vec<[u32; 3]>,
}

/// Per node: whether it pushes a frame, whether that push is late (see [`walk`]), and the
/// deepest nesting of frames.
struct Frames {
    saves: Vec<bool>,
    late: Vec<bool>,
    depth: usize,
    parent: Vec<usize>,
    /// Whether the node's value folds into its parent's frame (its events' `TO_FRAME`): the
    /// first child of a late node hands its value to the frame its parent pushes next.
    to_frame: Vec<bool>,
}

fn is_domain(prog: &Program, i: usize) -> bool {
    prog.code[i].pt_out != prog.code[i].pt_in
}

impl Switches {
    /// The switches of these texts, numbered; no node ids yet.
    fn of_texts<'a>(all: impl IntoIterator<Item = &'a NodeTexts>) -> Switches {
        let mut l = Switches {
            leaf: Cases::default(),
            point: Cases::default(),
            finish: Cases::default(),
            fold: Cases::default(),
            members: BTreeMap::new(),
            chained: BTreeSet::new(),
            ids: Vec::new(),
        };
        for t in all {
            let add = |c: &mut Cases, x: &Option<String>| {
                if let Some(x) = x {
                    c.add(x.clone());
                }
            };
            if let (Some(leaf), Some(at)) = (&t.leaf, t.member) {
                l.members.insert(leaf.clone(), at);
            }
            if let (Some(finish), Some(_)) = (&t.finish, &t.fold) {
                l.chained.insert(finish.clone());
            }
            add(&mut l.leaf, &t.leaf);
            add(&mut l.point, &t.point);
            add(&mut l.finish, &t.finish);
            add(&mut l.fold, &t.fold);
        }
        // Case 0 of the point and fold switches means "none".
        l.leaf.number(0);
        l.point.number(1);
        l.finish.number(0);
        l.fold.number(1);
        l
    }

    /// A node's leaf (or point) case, finish case and fold case; `None` if one of its texts
    /// has no case here.
    fn ids_of(&self, t: &NodeTexts) -> Option<[u32; 3]> {
        let id = |c: &Cases, x: &Option<String>| match x {
            Some(x) => c.id(x),
            None => Some(0),
        };
        let first = match &t.leaf {
            Some(x) => self.leaf.id(x)?,
            None => id(&self.point, &t.point)?,
        };
        Some([
            first,
            id(&self.finish, &t.finish)?,
            id(&self.fold, &t.fold)?,
        ])
    }

    /// These switches with the ids of `prog`'s nodes, if every node has its cases here.
    pub(super) fn with_ids(mut self, prog: &Program) -> Option<Switches> {
        self.ids = (0..prog.code.len())
            .map(|i| self.ids_of(&texts(prog, i)))
            .collect::<Option<_>>()?;
        Some(self)
    }
}

/// The switches of `prog`'s node kinds and choices.
impl Switches {
    /// Identifies the case numbering: blocks written with equal fingerprints read the same
    /// cases for the same scene nodes.
    pub fn fingerprint(&self) -> u64 {
        let mut text = String::new();
        for cases in [&self.leaf, &self.point, &self.finish, &self.fold] {
            for t in cases.texts.keys() {
                text.push_str(t);
                text.push('\u{1}');
            }
            text.push('\u{2}');
        }
        for id in &self.ids {
            text.push_str(&format!("{id:?}"));
        }
        super::hash(&text)
    }
}

pub fn switches(prog: &Program) -> Switches {
    let all: Vec<NodeTexts> = (0..prog.code.len()).map(|i| texts(prog, i)).collect();
    let mut sw = Switches::of_texts(&all);
    sw.ids = (all.iter().map(|t| sw.ids_of(t)))
        .collect::<Option<_>>()
        .expect("a program's own switches have every case it uses");
    sw
}

/// The switches of a catalogue of ops (leaf or not), without node ids (see
/// [`Switches::with_ids`]).
pub(super) fn switches_over(catalogue: &[(Op, bool)]) -> Switches {
    let all: Vec<NodeTexts> = catalogue
        .iter()
        .map(|(op, leaf)| node_texts(op, *leaf))
        .collect();
    Switches::of_texts(&all)
}

fn frames(prog: &Program) -> Frames {
    let n = prog.code.len();
    let mut f = Frames {
        saves: vec![false; n],
        late: vec![false; n],
        depth: 0,
        parent: vec![usize::MAX; n],
        to_frame: vec![false; n],
    };
    // Preorder: children follow their parent, so a reverse sweep sees them first.
    let mut moves = vec![false; n];
    // Whether the point is the node's input point again after its subtree's events.
    let mut restores = vec![false; n];
    for i in (0..n).rev() {
        let kids = prog.kids(i);
        let below = kids.iter().any(|&k| moves[k as usize]);
        moves[i] = is_domain(prog, i) || below;
        f.saves[i] = kids.len() > 1 || (finish_reads_point(&prog.code[i].op) && moves[i]);
        restores[i] = match kids {
            [] => true,
            _ if f.saves[i] => true,
            [k] => !is_domain(prog, i) && restores[*k as usize],
            _ => false,
        };
        // An n-ary node that keeps its point, whose first child gives the point back, can
        // push its frame after that child, holding its value: a left-deep chain of unions
        // (a fold, as generators write them) then nests one frame deep, not its length.
        f.late[i] = kids.len() > 1 && !is_domain(prog, i) && restores[kids[0] as usize];
    }
    for i in 0..n {
        for &k in prog.kids(i) {
            f.parent[k as usize] = i;
        }
    }
    for i in 1..n {
        let q = f.parent[i];
        f.to_frame[i] = prog.kids(q).len() > 1 && !(f.late[q] && prog.kids(q)[0] as usize == i);
    }
    let mut depth = 0usize;
    walk(prog, &f.late, |kind, i| match kind {
        ENTER if f.saves[i] => {
            depth += 1;
            f.depth = f.depth.max(depth);
        }
        EXIT if f.saves[i] => depth -= 1,
        _ => {}
    });
    f
}

/// Visits the events in order: `f(kind, node)`, depth first; a `late` node's `Enter` comes
/// after its first child's events. Iterative, for trees thousands deep.
fn walk(prog: &Program, late: &[bool], mut f: impl FnMut(u32, usize)) {
    let mut stack: Vec<(usize, usize)> = vec![(0, 0)];
    while let Some(&(i, next)) = stack.last() {
        let kids = prog.kids(i);
        if kids.is_empty() {
            stack.pop();
            f(LEAF, i);
            continue;
        }
        if next == usize::from(late[i]) {
            f(ENTER, i);
        }
        if next < kids.len() {
            if let Some(top) = stack.last_mut() {
                top.1 += 1;
            }
            stack.push((kids[next] as usize, 0));
        } else {
            stack.pop();
            f(EXIT, i);
        }
    }
}

/// One entry of the event list: a node's enter, leaf or exit event, or a run.
enum Ev {
    Node(u32, usize),
    Run(Run),
}

/// Primitive leaves interpreted by one inner loop: `mode` is 0 (one member, whose value is
/// the value), [`INTO_FRAME`] or [`CHAIN`]. `to_frame`: the chain's value then goes to the
/// frame on top, as its last node's did.
struct Run {
    mode: u32,
    to_frame: bool,
    members: Vec<Member>,
}

/// A primitive leaf, the transform above it if any, and in a chain the two-child node of
/// which it is the second child.
#[derive(Clone, Copy)]
struct Member {
    leaf: usize,
    moved: Option<usize>,
    chain: Option<usize>,
}

/// The event list of `prog` (frames `f`): [`walk`]'s events, with the primitive leaves and
/// the transforms right above them gathered into runs. Every primitive leaf is some run's
/// member, so the loop body's own leaf case serves only the leaves with lists.
fn stream(prog: &Program, f: &Frames) -> Vec<Ev> {
    let n = prog.code.len();
    let (parent, to_frame) = (&f.parent, |i: usize| f.to_frame[i]);
    let prim = |i: usize| matches!(*prog.code[i].op, Op::Prim(_));
    let mut flat = Vec::with_capacity(2 * n);
    walk(prog, &f.late, |kind, i| flat.push((kind, i)));
    // The member whose events start at flat[j]: it, the node whose value it gives, and the
    // number of its events.
    let member_at = |j: usize| -> Option<(Member, usize, usize)> {
        let one = |leaf, moved| Member {
            leaf,
            moved,
            chain: None,
        };
        match *flat.get(j)? {
            (LEAF, l) if prim(l) => Some((one(l, None), l, 1)),
            (ENTER, t)
                if matches!(
                    *prog.code[t].op,
                    Op::Transform { .. } | Op::Translate { .. }
                ) && is_domain(prog, t)
                    && !f.saves[t] =>
            {
                let &[l] = prog.kids(t) else { return None };
                let l = l as usize;
                let events = flat.get(j + 1..j + 3)?;
                (prim(l) && events == [(LEAF, l), (EXIT, t)]).then_some((one(l, Some(t)), t, 3))
            }
            _ => None,
        }
    };
    // The chain link at flat[j]: a late two-child n-ary node whose second child is a member.
    let link_at = |j: usize| -> Option<(Member, usize, usize)> {
        let (ENTER, b) = *flat.get(j)? else {
            return None;
        };
        let kids = prog.kids(b);
        if kids.len() != 2 || !f.late[b] || fold_step(&prog.code[b].op).is_none() {
            return None;
        }
        let (m, root, len) = member_at(j + 1)?;
        let link = Member {
            chain: Some(b),
            ..m
        };
        (root == kids[1] as usize && flat.get(j + 1 + len) == Some(&(EXIT, b))).then_some((
            link,
            b,
            len + 2,
        ))
    };
    let mut out = Vec::with_capacity(flat.len());
    let mut j = 0;
    while j < flat.len() {
        if let Some((first, mut b, len)) = link_at(j) {
            // Links of one fold step: the run's fold and finish cases are its own.
            let step = fold_step(&prog.code[b].op);
            let mut members = vec![first];
            j += len;
            while let Some((m, next, len)) = link_at(j) {
                if fold_step(&prog.code[next].op) != step || prog.kids(next)[0] as usize != b {
                    break;
                }
                members.push(m);
                b = next;
                j += len;
            }
            out.push(Ev::Run(Run {
                mode: CHAIN,
                to_frame: to_frame(b),
                members,
            }));
        } else if let Some((first, root, len)) = member_at(j) {
            j += len;
            let mut members = vec![first];
            let mode = if to_frame(root) {
                while let Some((m, next, len)) = member_at(j) {
                    if !to_frame(next) || parent[next] != parent[root] {
                        break;
                    }
                    members.push(m);
                    j += len;
                }
                INTO_FRAME
            } else {
                0
            };
            out.push(Ev::Run(Run {
                mode,
                to_frame: false,
                members,
            }));
        } else {
            let (kind, i) = flat[j];
            out.push(Ev::Node(kind, i));
            j += 1;
        }
    }
    out
}

/// Entries of the list: events and member records.
fn entries(evs: &[Ev]) -> usize {
    evs.iter()
        .map(|e| match e {
            Ev::Node(..) => 1,
            Ev::Run(r) => 1 + r.members.len(),
        })
        .sum()
}

/// Can this program be given looped code (its frames nest at most [`MAX_FRAMES`] deep)?
pub fn fits(prog: &Program) -> bool {
    frames(prog).depth <= MAX_FRAMES
}

/// Deepest nesting of frames of `prog`.
pub fn frame_depth(prog: &Program) -> usize {
    frames(prog).depth
}

/// A program's frames and event list, made once for everything that reads them (a grid
/// sizes, writes and costs thousands of cell programs).
pub struct Events {
    f: Frames,
    evs: Vec<Ev>,
}

impl Events {
    pub fn of(prog: &Program) -> Events {
        let f = frames(prog);
        let evs = stream(prog, &f);
        Events { f, evs }
    }

    /// Entries of the event list: events and member records ([`Ev`]).
    pub fn entries(&self) -> usize {
        entries(&self.evs)
    }

    /// Loop iterations of one evaluation: an iteration per event, one per member, and one
    /// more per event that is not a run (lavapipe runs the masked inner loop once there).
    pub fn loop_cost(&self) -> usize {
        let plain = self
            .evs
            .iter()
            .filter(|e| matches!(e, Ev::Node(..)))
            .count();
        self.entries() + plain
    }

    /// Deepest nesting of frames.
    pub fn depth(&self) -> usize {
        self.f.depth
    }
}

/// Entries of `prog`'s event list ([`Events::entries`]).
pub fn event_count(prog: &Program) -> usize {
    Events::of(prog).entries()
}

/// Loop iterations of one evaluation of `prog` ([`Events::loop_cost`]).
pub fn loop_cost(prog: &Program) -> usize {
    Events::of(prog).loop_cost()
}

/// `prog` as the interpreter reads it at word `start` of the parameter buffer (a multiple of
/// 4): the header (event count, where the scene indices are), the events numbered by `sw`
/// (made from the program `origin` indexes, of which `prog` is `prog` itself or a pruning),
/// the nodes' parameters, then per node its index in the scene's program (`origin`; the
/// leaf ids the preview reports), padded to whole vec4s. With `shared` (where the scene's
/// parameters start, and each scene node's offset there), nodes read the scene's parameters
/// instead of a copy, except soft objects, whose pruned key lists are their own.
pub fn block(
    prog: &Program,
    sw: &Switches,
    origin: &[u32],
    start: usize,
    shared: Option<(usize, &[u32])>,
) -> Vec<f32> {
    block_of(prog, &Events::of(prog), sw, origin, start, shared)
}

/// [`block`], with `prog`'s events made already.
pub fn block_of(
    prog: &Program,
    events: &Events,
    sw: &Switches,
    origin: &[u32],
    start: usize,
    shared: Option<(usize, &[u32])>,
) -> Vec<f32> {
    let own = |i: usize| {
        shared.is_none() || matches!(*prog.code[i].op, crate::compile::Op::SoftObjects { .. })
    };
    let mut offsets = vec![0u32; prog.code.len()];
    let mut node_params = 0usize;
    for (i, o) in offsets.iter_mut().enumerate() {
        if own(i) {
            *o = node_params as u32;
            node_params += super::param_count(&prog.code[i].op, prog.kids(i).is_empty());
        }
    }
    let (f, evs) = (&events.f, &events.evs);
    let n = events.entries();
    let base = (start + HEADER_WORDS + EVENT_WORDS * n) as u32;
    let origin_at = base as usize + node_params;
    let mut out = Vec::with_capacity(origin_at - start + prog.code.len() + 4);
    out.extend([n as f32, origin_at as f32, 0.0, 0.0]);
    let ids = |i: usize| sw.ids[origin[i] as usize];
    // Where node i's parameters are.
    let at = |i: usize| match shared {
        Some((at, scene)) if !own(i) => (at as u32) + scene[origin[i] as usize],
        _ => base + offsets[i],
    };
    let mut push = |w: [u32; 4]| out.extend(w.map(|x| x as f32));
    // Nodes in the order of their enter and leaf events (the interpreter's counter).
    let mut order = Vec::with_capacity(prog.code.len());
    for ev in evs {
        let (kind, i) = match ev {
            Ev::Node(kind, i) => (*kind, *i),
            Ev::Run(r) => {
                let mut flags = r.mode;
                if r.to_frame {
                    flags |= TO_FRAME;
                }
                // A chain's fold and finish cases (its links share them).
                let [_, finish, fold] = r.members[0].chain.map_or([0; 3], ids);
                push([flags | RUN << 16 | fold, 0, r.members.len() as u32, finish]);
                for m in &r.members {
                    order.extend(m.chain.iter().chain(&m.moved).chain([&m.leaf]));
                    let moved = if m.moved.is_some() { MOVED } else { 0 };
                    push([
                        moved | ids(m.leaf)[0],
                        at(m.leaf),
                        m.moved.map_or(0, at),
                        m.chain.map_or(0, at),
                    ]);
                }
                continue;
            }
        };
        let ins = &prog.code[i];
        let k = at(i);
        let mut flags = 0;
        if f.saves[i] {
            flags |= SAVES;
        }
        if is_domain(prog, i) {
            flags |= DOMAIN;
        }
        if f.to_frame[i] && kind != ENTER {
            flags |= TO_FRAME;
        }
        if f.late[i] {
            flags |= LATE;
        }
        if kind != EXIT {
            order.push(i);
        }
        let w = match kind {
            LEAF => {
                let color = k + color_at(&ins.op);
                [ids(i)[0], k, list_len(&ins.op), color]
            }
            ENTER => [ids(i)[0], k, 0, ids(i)[2]],
            _ => [ids(i)[1], k, 0, 0],
        };
        push([flags | kind << 16 | w[0], w[1], w[2], w[3]]);
    }
    for i in (0..prog.code.len()).filter(|&i| own(i)) {
        super::params::one_node_params(prog, i, &mut out);
    }
    debug_assert_eq!(out.len() + start, origin_at);
    out.extend(order.iter().map(|&i| origin[i] as f32));
    out.resize(out.len().div_ceil(4) * 4, 0.0);
    out
}

fn list_len(op: &crate::compile::Op) -> u32 {
    match op {
        crate::compile::Op::BezierTube { segments, .. } => segments.len() as u32,
        crate::compile::Op::SoftObjects { keys, .. } => keys.len() as u32,
        _ => 0,
    }
}

/// The scene functions `sdf` and `sdf_color` as one interpreter loop over the program at
/// word 0 of the parameter buffer.
pub fn functions(prog: &Program) -> Looped {
    let mut l = interpreter(prog, &switches(prog), frame_depth(prog));
    l.functions.push_str(SCENE_FUNCTIONS);
    l
}

/// `scene_eval(p, want_color, ps)`: the interpreter of the program whose block
/// ([`block`]) starts at word `ps`, with the cases of `sw` (`prog`'s) and a frame stack
/// for `frames` nested frames.
pub fn interpreter(prog: &Program, l: &Switches, frames: usize) -> Looped {
    // Runs move their members' points by transforms.
    let mut needs = BTreeSet::from(["map_transform"]);
    for ins in &prog.code {
        needs.extend(needs_of(&ins.op));
    }
    Looped {
        functions: interpreter_text(l, frames),
        needs,
        code_words: HEADER_WORDS + EVENT_WORDS * event_count(prog),
    }
}

/// The text of `scene_eval` (see [`interpreter`]).
pub(super) fn interpreter_text(l: &Switches, frames: usize) -> String {
    let fd = (frames + 1).next_power_of_two().max(4);
    let mut s = String::new();
    let _ = write!(
        s,
        "// The scene's tree as data: events in P (see src/compile/wgsl/looped.rs).
struct EvalFrame {{
    p: vec3<f32>,
    v: f32,
    c: vec3<f32>,
    n: u32,
    fold: u32,
    k: u32,
}}

fn scene_eval(p0: vec3<f32>, want_color: bool, ps: u32) -> vec4<f32> {{
    var fr: array<EvalFrame, {fd}>;
    var fp = 0u;
    var p = p0;
    var v = 0.0;
    var c = vec3<f32>(0.0);
    // Enter and leaf events so far: at a leaf, its row in the block's table of scene indices,
    // for HIT_LEAF (the least |value|, first on ties).
    var ni = 0u;
    var hb = 0.0;
    if (want_color) {{
        HIT_LEAF = 0xffffffffu;
    }}
    let head = vec2<u32>(pget4(ps).xy);
    let n = head.x;
    for (var e = 0u; e < n; e = e + 1u) {{
        let ev = vec4<u32>(pget4(ps + {HEADER_WORDS}u + {EVENT_WORDS}u * e));
        let kind = (ev.x >> 16u) & 3u;
        let cs = ev.x & 0xffffu;
        let k = ev.y;
        let cnt = ev.z;
        if (kind == {RUN}u) {{
            // A run: its members' records follow. `a`, `acol`, `an`: the value, colour and
            // children folded so far; `fk`, `fc`: the folding node's parameters and case.
            let chain = (ev.x & {CHAIN}u) != 0u;
            let into = (ev.x & {INTO_FRAME}u) != 0u;
            var a = v;
            var acol = c;
            var an = 1u;
            var fk = 0u;
            var fc = cs;
            if (into) {{
                a = fr[fp].v;
                acol = fr[fp].c;
                an = fr[fp].n;
                fk = fr[fp].k;
                fc = fr[fp].fold;
            }} else if (!chain) {{
                an = 0u;
            }}
            for (var j = 1u; j <= cnt; j = j + 1u) {{
                let mb = vec4<u32>(pget4(ps + {HEADER_WORDS}u + {EVENT_WORDS}u * (e + j)));
                if (chain) {{
                    fk = mb.w;
                    ni = ni + 1u;
                }}
                var q = p;
                var sc = 1.0;
                if ((mb.x & {MOVED}u) != 0u) {{
                    q = map_transform(p, mb.z);
                    sc = P[mb.z + {TS}u];
                    ni = ni + 1u;
                }}
                var x = 0.0;
                var co = 0u;
                {{
                    let p = q;
                    let k = mb.y;
                    let cs = mb.x & 0xffffu;
",
        TS = TRANSFORM::S,
    );
    l.leaf.switch_of(&mut s, "                    ", |t| {
        l.members
            .get(t)
            .map(|at| format!("x = {t}; co = k + {at}u;"))
    });
    let _ = write!(
        s,
        "                }}
                var cx = vec3<f32>(0.0);
                if (want_color) {{
                    cx = pv3(co);
                    if (HIT_LEAF == 0xffffffffu || abs(x) < hb) {{
                        hb = abs(x);
                        HIT_LEAF = ni;
                    }}
                }}
                ni = ni + 1u;
                x = x * sc;
                if (an == 0u) {{
                    a = x;
                    acol = cx;
                }} else {{
                    let k = fk;
                    let cs = fc;
                    let v = x;
                    let c = cx;
                    var r = x;
"
    );
    l.fold
        .switch(&mut s, "                    ", |t| t.to_string());
    s.push_str(
        "                    a = r;
                }
                an = an + 1u;
                if (chain) {
                    let k = fk;
                    let cs = ev.w;
                    let v = a;
                    var r = a;
",
    );
    l.finish.switch_of(&mut s, "                    ", |t| {
        l.chained.contains(t).then(|| format!("r = {t};"))
    });
    let _ = write!(
        s,
        "                    a = r;
                }}
            }}
            if (into) {{
                fr[fp].v = a;
                fr[fp].c = acol;
                fr[fp].n = an;
            }} else {{
                v = a;
                c = acol;
            }}
            e = e + cnt;
        }} else if (kind == {ENTER}u) {{
            if ((ev.x & {SAVES}u) != 0u) {{
                fp = fp + 1u;
                if ((ev.x & {LATE}u) != 0u) {{
                    fr[fp] = EvalFrame(p, v, c, 1u, ev.w, k);
                }} else {{
                    fr[fp] = EvalFrame(p, 0.0, vec3<f32>(0.0), 0u, ev.w, k);
                }}
            }}
            if ((ev.x & {DOMAIN}u) != 0u) {{
"
    );
    l.point
        .switch(&mut s, "                ", |t| format!("p = {t};"));
    s.push_str(
        "            }
            ni = ni + 1u;
            continue;
",
    );
    // Leaf events: leaves with lists (the others are runs' members), where there are any.
    if l.leaf.texts.keys().any(|t| !l.members.contains_key(t)) {
        s.push_str("        } else if (kind == 0u) {\n");
        l.leaf.switch_of(&mut s, "            ", |t| {
            (!l.members.contains_key(t)).then(|| format!("v = {t};"))
        });
        s.push_str(
            "            if (want_color) {
                c = pv3(ev.w);
                if (HIT_LEAF == 0xffffffffu || abs(v) < hb) {
                    hb = abs(v);
                    HIT_LEAF = ni;
                }
            }
            ni = ni + 1u;
",
        );
    }
    let _ = write!(
        s,
        "        }} else if (kind == {EXIT}u) {{
            if ((ev.x & {SAVES}u) != 0u) {{
                if (fr[fp].n > 0u) {{
                    v = fr[fp].v;
                    c = fr[fp].c;
                }}
                p = fr[fp].p;
                fp = fp - 1u;
            }}
"
    );
    l.finish
        .switch(&mut s, "            ", |t| format!("v = {t};"));
    let _ = write!(
        s,
        "        }}
        if ((ev.x & {TO_FRAME}u) != 0u) {{
            if (fr[fp].n == 0u) {{
                fr[fp].v = v;
                fr[fp].c = c;
            }} else {{
                let k = fr[fp].k;
                let a = fr[fp].v;
                var acol = fr[fp].c;
                var r = v;
                let cs = fr[fp].fold;
"
    );
    l.fold.switch(&mut s, "                ", |t| t.to_string());
    s.push_str(
        "                fr[fp].v = r;
                fr[fp].c = acol;
            }
            fr[fp].n = fr[fp].n + 1u;
            p = fr[fp].p;
        }
    }
    if (want_color && HIT_LEAF != 0xffffffffu) {
        // The scene's index of the leaf (this program may be a cell's, pruned from it).
        HIT_LEAF = u32(pget(head.y + HIT_LEAF));
    }
    return vec4<f32>(c, v);
}
",
    );
    s
}

/// `sdf` and `sdf_color` over the program at word 0, for the interpreter's `scene_eval`.
pub(super) const SCENE_FUNCTIONS: &str = "fn sdf(p: vec3<f32>) -> f32 {
    return scene_eval(p, false, 0u).w;
}

fn sdf_color(p: vec3<f32>) -> vec3<f32> {
    return scene_eval(p, true, 0u).xyz;
}
";
