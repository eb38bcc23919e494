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
/// Flags in word 0, above the kind.
const SAVES: u32 = 1 << 18;
const DOMAIN: u32 = 1 << 19;
const TO_FRAME: u32 = 1 << 20;
const LATE: u32 = 1 << 21;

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
        let _ = writeln!(out, "{indent}switch cs {{");
        for (text, id) in &self.texts {
            let _ = writeln!(out, "{indent}    case {id}u: {{ {} }}", body(text));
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
}

fn texts(prog: &Program, i: usize) -> NodeTexts {
    node_texts(&prog.code[i].op, prog.kids(i).is_empty())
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
            ids: Vec::new(),
        };
        for t in all {
            let add = |c: &mut Cases, x: &Option<String>| {
                if let Some(x) = x {
                    c.add(x.clone());
                }
            };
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
    Switches::of_texts(&all)
        .with_ids(prog)
        .expect("a program's own switches have every case it uses")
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

/// Can this program be given looped code (its frames nest at most [`MAX_FRAMES`] deep)?
pub fn fits(prog: &Program) -> bool {
    frames(prog).depth <= MAX_FRAMES
}

/// Deepest nesting of frames of `prog`.
pub fn frame_depth(prog: &Program) -> usize {
    frames(prog).depth
}

/// Number of events (twice the interior nodes plus the leaves).
pub fn event_count(prog: &Program) -> usize {
    (0..prog.code.len())
        .map(|i| if prog.kids(i).is_empty() { 1 } else { 2 })
        .sum()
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
    let f = frames(prog);
    let n = event_count(prog);
    let base = (start + HEADER_WORDS + EVENT_WORDS * n) as u32;
    let origin_at = base as usize + node_params;
    let mut parent = vec![usize::MAX; prog.code.len()];
    for i in 0..prog.code.len() {
        for &k in prog.kids(i) {
            parent[k as usize] = i;
        }
    }
    let mut out = Vec::with_capacity(origin_at - start + prog.code.len() + 4);
    out.extend([n as f32, origin_at as f32, 0.0, 0.0]);
    // Nodes in the order of their enter and leaf events (the interpreter's counter).
    let mut order = Vec::with_capacity(prog.code.len());
    walk(prog, &f.late, |kind, i| {
        let ids = sw.ids[origin[i] as usize];
        let ins = &prog.code[i];
        let k = match shared {
            Some((at, scene)) if !own(i) => (at as u32) + scene[origin[i] as usize],
            _ => base + offsets[i],
        };
        let mut flags = 0;
        if f.saves[i] {
            flags |= SAVES;
        }
        if is_domain(prog, i) {
            flags |= DOMAIN;
        }
        // The first child of a late node hands its value to the frame its parent pushes
        // next.
        let to_frame = parent[i] != usize::MAX
            && prog.kids(parent[i]).len() > 1
            && !(f.late[parent[i]] && prog.kids(parent[i])[0] as usize == i);
        if to_frame && kind != ENTER {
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
                let color = k + super::param_count(&ins.op, true) as u32 - 3;
                [ids[0], k, list_len(&ins.op), color]
            }
            ENTER => [ids[0], k, 0, ids[2]],
            _ => [ids[1], k, 0, 0],
        };
        out.extend([
            (flags | kind << 16 | w[0]) as f32,
            w[1] as f32,
            w[2] as f32,
            w[3] as f32,
        ]);
    });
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
    let mut needs = BTreeSet::new();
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
        if (kind == {ENTER}u) {{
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
        }
        if (kind == 0u) {
",
    );
    l.leaf
        .switch(&mut s, "            ", |t| format!("v = {t};"));
    let _ = write!(
        s,
        "            if (want_color) {{
                c = pv3(ev.w);
                if (HIT_LEAF == 0xffffffffu || abs(v) < hb) {{
                    hb = abs(v);
                    HIT_LEAF = ni;
                }}
            }}
            ni = ni + 1u;
        }} else {{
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
