//! WGSL generation from a program's *topology*: node kinds, tree shape, list lengths and
//! choices (blend mode, axis, falloff). Every number lives in a parameter buffer read by slot,
//! so editing a value rewrites the buffer and never the shader; the hash of the generated text
//! is the topology hash that keys the pipeline cache. Only the WGSL functions the scene uses
//! are emitted (no noise without noise nodes, no shadow loop without lights).

pub mod looped;

use super::{Op, Prim, Program};
use crate::scene::{BlendMode, BlendOp, Falloff};
use bytemuck::{Pod, Zeroable};
use std::collections::{BTreeSet, HashMap};
use std::fmt::Write;

/// The WGSL library: name → source file text.
pub const LIBRARY: &[(&str, &str)] = &[
    ("prims.wgsl", include_str!("../../shaders/prims.wgsl")),
    ("blend.wgsl", include_str!("../../shaders/blend.wgsl")),
    ("deform.wgsl", include_str!("../../shaders/deform.wgsl")),
    ("noise.wgsl", include_str!("../../shaders/noise.wgsl")),
    ("trace.wgsl", include_str!("../../shaders/trace.wgsl")),
];

/// Per-frame uniforms shared with WGSL's `Frame` (keep in sync with [`FRAME_WGSL`]; a test
/// checks the sizes with naga's layouter).
#[repr(C)]
#[derive(Copy, Clone, Debug, Default, Pod, Zeroable)]
pub struct FrameUniforms {
    pub eye: [f32; 4],
    pub forward: [f32; 4],
    pub right: [f32; 4],
    pub up: [f32; 4],
    /// rgb, unused.
    pub background: [f32; 4],
    /// width, height, max_steps, light count.
    pub size: [u32; 4],
    /// max_distance, epsilon, pixel angle, tan(fov_y / 2).
    pub march: [f32; 4],
    /// block size, sample index (0: overwrite), present mode (0 shaded, 1 heat, 2 overlay), 0.
    pub progressive: [u32; 4],
    /// jitter x, jitter y (pixels), heat scale, overlay opacity.
    pub jitter: [f32; 4],
    /// first block x, first block y, blocks wide, blocks high (the dispatched tile); for the
    /// present pass, the pixel region x0, y0, width, height it converts.
    pub tile: [u32; 4],
}

/// WGSL twin of [`FrameUniforms`].
pub const FRAME_WGSL: &str = "struct Frame {
    eye: vec4<f32>,
    forward: vec4<f32>,
    right: vec4<f32>,
    up: vec4<f32>,
    background: vec4<f32>,
    size: vec4<u32>,
    march: vec4<f32>,
    progressive: vec4<u32>,
    jitter: vec4<f32>,
    tile: vec4<u32>,
}
";

/// Most parameters held in a uniform buffer (64 KiB, WebGPU's default binding limit); larger
/// scenes read them from a storage buffer. Uniform reads are several times faster on lavapipe.
pub const UNIFORM_PARAMS_MAX: usize = 16384;

const STORAGE_PARAMS: &str = "@group(0) @binding(1) var<storage, read> PS: array<f32>;
fn pget(i: u32) -> f32 {
    return PS[i];
}
fn pget4(i: u32) -> vec4<f32> {
    return vec4<f32>(PS[i], PS[i + 1u], PS[i + 2u], PS[i + 3u]);
}
";

// The frame is a storage buffer, not a uniform one: llvmpipe compiles a shader variant for
// each new set of uniform values that branches or loops read (inlined uniforms), and the
// frame's tile, sample and block change every dispatch: as a uniform it made lavapipe
// compile and keep a new variant per pass (memory grew without bound).
const BINDINGS: &str = "@group(0) @binding(0) var<storage, read> F: Frame;
@group(0) @binding(2) var<storage, read> L: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> ACC: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read_write> DEPTH: array<f32>;
@group(0) @binding(5) var<storage, read_write> STEPS: array<u32>;
@group(0) @binding(6) var<storage, read_write> IMAGE: array<u32>;

fn pv3(k: u32) -> vec3<f32> {
    return vec3<f32>(pget(k), pget(k + 1u), pget(k + 2u));
}
";

/// Rewrites every `P[expr]` as `pget(expr)`, so one library serves both parameter bindings.
fn route_params(src: &str) -> String {
    let mut out = String::with_capacity(src.len());
    let b = src.as_bytes();
    let mut i = 0;
    while i < b.len() {
        let boundary = i == 0 || !(b[i - 1].is_ascii_alphanumeric() || b[i - 1] == b'_');
        if boundary && b[i] == b'P' && b.get(i + 1) == Some(&b'[') {
            let mut depth = 0;
            let mut j = i + 1;
            while j < b.len() {
                match b[j] {
                    b'[' => depth += 1,
                    b']' => {
                        depth -= 1;
                        if depth == 0 {
                            break;
                        }
                    }
                    _ => {}
                }
                j += 1;
            }
            out.push_str("pget(");
            out.push_str(&route_params(&src[i + 2..j]));
            out.push(')');
            i = j + 1;
        } else {
            let ch = src[i..].chars().next().unwrap_or(' ');
            out.push(ch);
            i += ch.len_utf8();
        }
    }
    out
}

/// A generated shader.
#[derive(Clone, Debug)]
pub struct Shader {
    pub source: String,
    /// Hash of `source`: equal hashes mean equal pipelines.
    pub topology_hash: u64,
    /// Length of the parameter buffer the shader reads (looped code: its uniform array, which
    /// may be longer than `params`; pad with zeros).
    pub param_len: usize,
    /// Parameters come from a uniform buffer of `param_len` rounded up to whole vec4s.
    pub uniform_params: bool,
    /// The library blocks emitted (for tests: a scene gets only what it needs).
    pub blocks: Vec<String>,
}

/// One function of the library: its name, the blocks it calls and its text.
#[derive(Clone, Debug)]
pub struct Block {
    pub name: String,
    pub needs: Vec<String>,
    pub text: String,
}

/// Splits WGSL source into blocks: optional comment lines, an optional attribute line,
/// `fn name(` or `struct Name {` at column 0, up to `}` at column 0. Other lines are dropped.
pub fn blocks(src: &str) -> Vec<Block> {
    let mut out = Vec::new();
    let mut pending: Vec<&str> = Vec::new();
    let mut current: Option<(String, Vec<&str>)> = None;
    for line in src.lines() {
        if let Some((name, lines)) = current.as_mut() {
            lines.push(line);
            if line == "}" {
                let needs = lines
                    .iter()
                    .filter_map(|l| l.strip_prefix("// needs:"))
                    .flat_map(|l| l.split(','))
                    .map(|s| s.trim().to_string())
                    .filter(|s| !s.is_empty())
                    .collect();
                out.push(Block {
                    name: std::mem::take(name),
                    needs,
                    text: lines.join("\n") + "\n",
                });
                current = None;
            }
            continue;
        }
        if line.starts_with("//") || line.starts_with('@') {
            pending.push(line);
        } else if let Some(rest) = line
            .strip_prefix("fn ")
            .or_else(|| line.strip_prefix("struct "))
        {
            let name = rest
                .split(['(', ' ', '{'])
                .next()
                .unwrap_or("")
                .trim()
                .to_string();
            let mut lines = std::mem::take(&mut pending);
            lines.push(line);
            current = Some((name, lines));
        } else {
            pending.clear();
        }
    }
    out
}

fn library() -> &'static HashMap<String, Block> {
    static LIB: std::sync::OnceLock<HashMap<String, Block>> = std::sync::OnceLock::new();
    LIB.get_or_init(|| {
        LIBRARY
            .iter()
            .flat_map(|(_, src)| blocks(src))
            .map(|b| (b.name.clone(), b))
            .collect()
    })
}

/// Number of parameters of a node (depends on topology only).
pub fn param_count(op: &Op, leaf: bool) -> usize {
    let color = if leaf { 3 } else { 0 };
    color
        + match op {
            Op::Prim(pr) => pr.param_count(),
            Op::BezierTube { segments, .. } => 1 + 17 * segments.len(),
            Op::SoftObjects { keys, .. } => 6 + 5 * keys.len(),
            Op::Union | Op::Intersection | Op::Difference | Op::Complement | Op::Mirror { .. } => 0,
            Op::Blend { .. } => 3,
            Op::Offset { .. } | Op::Shell { .. } => 1,
            Op::Transform { .. } | Op::Translate { .. } => 14,
            Op::Linear { .. } => 10,
            Op::Taper { .. } => 5,
            Op::Twist { .. } => 3,
            Op::Bend { .. } => 4,
            Op::Repeat { .. } => 7,
            Op::Displace { .. } => 5 + 256 + 3 * 256,
        }
}

/// Offset of each node's parameters in the buffer, and the buffer length.
pub fn param_offsets(prog: &Program) -> (Vec<u32>, usize) {
    let mut offsets = Vec::with_capacity(prog.code.len());
    let mut at = 0usize;
    for (i, ins) in prog.code.iter().enumerate() {
        offsets.push(at as u32);
        at += param_count(&ins.op, prog.kids(i).is_empty());
    }
    (offsets, at)
}

fn mat_cols(m: &glam::DMat3, out: &mut Vec<f32>) {
    for c in m.to_cols_array() {
        out.push(c as f32);
    }
}

fn v3(v: glam::DVec3, out: &mut Vec<f32>) {
    out.extend([v.x as f32, v.y as f32, v.z as f32]);
}

/// The parameter buffer of a program: every number the shader reads, laid out by
/// [`param_offsets`]. Values only: rewriting it never needs a new pipeline.
pub fn params(prog: &Program) -> Vec<f32> {
    params_as(prog, Code::for_program(prog))
}

/// Straight-line code (one statement per node), the same with bounding-sphere culling in
/// unions, or looped code (an interpreter of the tree held as data, [`looped`]).
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum Code {
    Straight,
    /// Straight-line code whose unions evaluate a child only where its bounding sphere is
    /// nearer than the children evaluated so far (Hart Sect. 2.5.2, Fig. 4 without the
    /// ordering): `sdf` only; colours (at hits) evaluate everything.
    Culled,
    Looped,
}

impl Code {
    /// Looped code from `looped::LOOPED_MIN_NODES` nodes on; below, culled where a union has
    /// several children (`bounds`, the GPU's part of `auto`).
    pub fn for_program(prog: &Program) -> Code {
        Code::with_bounds(prog, true)
    }

    /// As `for_program`, with culling only if `bounds`.
    pub fn with_bounds(prog: &Program, bounds: bool) -> Code {
        if looped::wanted(prog) {
            Code::Looped
        } else if bounds && (!culled_children(prog).is_empty() || root_culled(prog)) {
            Code::Culled
        } else {
            Code::Straight
        }
    }
}

/// The parameter buffer of `prog` for code of the given kind.
pub fn params_as(prog: &Program, code: Code) -> Vec<f32> {
    let mut out = Vec::new();
    if code == Code::Looped {
        out = looped::events(prog, &param_offsets(prog).0);
    }
    for (i, ins) in prog.code.iter().enumerate() {
        let start = out.len();
        let o = &mut out;
        match &ins.op {
            Op::Prim(pr) => pr.write_params(o),
            Op::BezierTube { segments, r } => {
                o.push(*r as f32);
                for s in segments.iter() {
                    for p in s.p {
                        v3(p, o);
                    }
                    v3(s.hull.center, o);
                    o.push(s.hull.radius as f32);
                    o.push(s.chord_error as f32);
                }
            }
            Op::SoftObjects {
                keys,
                threshold,
                inv_lip,
                bound,
                ..
            } => {
                o.extend([*threshold as f32, *inv_lip as f32]);
                v3(bound.center, o);
                o.push(bound.radius as f32);
                for k in keys.iter() {
                    v3(k.center, o);
                    o.extend([k.radius as f32, k.weight as f32]);
                }
            }
            Op::Union | Op::Intersection | Op::Difference | Op::Complement | Op::Mirror { .. } => {}
            Op::Blend {
                r, degree, inv_lip, ..
            } => o.extend([*r as f32, *degree as f32, *inv_lip as f32]),
            Op::Offset { d } => o.push(*d as f32),
            Op::Shell { t } => o.push(*t as f32),
            Op::Transform {
                rot_inv,
                t,
                s,
                inv_s,
            } => {
                mat_cols(rot_inv, o);
                v3(*t, o);
                o.extend([*s as f32, *inv_s as f32]);
            }
            Op::Translate { t } => {
                mat_cols(&glam::DMat3::IDENTITY, o);
                v3(*t, o);
                o.extend([1.0, 1.0]);
            }
            Op::Linear { inv, inv_lip } => {
                mat_cols(inv, o);
                o.push(*inv_lip as f32);
            }
            Op::Taper {
                start,
                end,
                length,
                rho,
                inv_lip,
                ..
            } => o.extend([*start, *end, *length, *rho, *inv_lip].map(|x| x as f32)),
            Op::Twist { rate, rho, inv_lip } => o.extend([*rate, *rho, *inv_lip].map(|x| x as f32)),
            Op::Bend {
                k,
                r_in,
                r_out,
                inv_lip,
            } => o.extend([*k, *r_in, *r_out, *inv_lip].map(|x| x as f32)),
            Op::Repeat { period, count, gap } => {
                v3(*period, o);
                o.extend(count.map(|c| c as f32));
                o.push(gap.map(|g| g as f32).unwrap_or(-1.0));
            }
            Op::Displace {
                amp,
                freq,
                octaves,
                beta,
                lattice,
                inv_lip,
            } => {
                o.extend([*amp as f32, *freq as f32, *inv_lip as f32]);
                o.extend([*octaves as f32, *beta as f32]);
                o.extend(lattice.permutation().iter().map(|&x| x as f32));
                for g in lattice.gradients() {
                    v3(*g, o);
                }
            }
        }
        if prog.kids(i).is_empty() {
            v3(prog.nodes[i].color, o);
        }
        debug_assert_eq!(
            out.len() - start,
            param_count(&ins.op, prog.kids(i).is_empty())
        );
    }
    if code == Code::Culled {
        // The culled children's spheres, then the root's.
        for kid in culled_children(prog).into_iter().map(|(_, k)| k).chain([0]) {
            match prog.nodes[kid].info.bound {
                Some(b) if b.radius.is_finite() => {
                    v3(b.center, &mut out);
                    out.push(b.radius as f32);
                }
                // An unbounded node is always evaluated: its "sphere" is everything.
                _ => out.extend([0.0, 0.0, 0.0, f32::MAX]),
            }
        }
    }
    out
}

/// Scene cost (see `node_cost`) from which culled code also tests the root's bounding sphere
/// first: far outside it the distance to the sphere is returned with no evaluation (Hart
/// Sect. 2.5.2; lava, muscle, rock).
/// Only for a bounded root (a heuristic: if an edit unbounds it, its parameters make the
/// test always fail, so the code stays correct until the next structural change).
fn root_culled(prog: &Program) -> bool {
    prog.root().info.bound.is_some()
        && prog
            .code
            .iter()
            .map(|ins| node_cost(&ins.op))
            .sum::<usize>()
            >= CULL_MIN_COST
}

/// A ray farther than this fraction of the root's radius from its sphere steps by the
/// sphere's distance; nearer, the scene is evaluated (a ray heading for the sphere would
/// otherwise creep up to it).
pub const ROOT_CULL_MARGIN: f32 = 0.25;

/// Children cheaper than this (in node evaluations, see `node_cost`) are evaluated
/// unconditionally: on lavapipe the test and the divergent branch cost more than a
/// translated sphere (nine spheres: 45 % slower with every child culled; the default scene
/// 2x faster with its noise-displaced rock culled).
const CULL_MIN_COST: usize = 10;

/// Rough cost of evaluating one node: noise octaves, Bezier segments and soft-object keys
/// each count as one.
fn node_cost(op: &Op) -> usize {
    match op {
        Op::Displace { octaves, .. } => 4 * *octaves as usize,
        Op::BezierTube { segments, .. } => segments.len(),
        Op::SoftObjects { keys, .. } => keys.len(),
        _ => 1,
    }
}

/// The (union, child) pairs whose bounding spheres culled code tests, in preorder: the
/// children costing at least `CULL_MIN_COST` of every union with several children
/// (topology only, so edits keep the pipeline). Their spheres follow the nodes' parameters,
/// one vec4 each.
pub fn culled_children(prog: &Program) -> Vec<(usize, usize)> {
    let mut size: Vec<usize> = prog.code.iter().map(|ins| node_cost(&ins.op)).collect();
    for i in (0..prog.code.len()).rev() {
        size[i] += prog
            .kids(i)
            .iter()
            .map(|&k| size[k as usize])
            .sum::<usize>();
    }
    let mut out = Vec::new();
    for (i, ins) in prog.code.iter().enumerate() {
        if matches!(ins.op, Op::Union) && prog.kids(i).len() > 1 {
            out.extend(
                prog.kids(i)
                    .iter()
                    .filter(|&&k| size[k as usize] >= CULL_MIN_COST)
                    .map(|&k| (i, k as usize)),
            );
        }
    }
    out
}

fn smin_fn(mode: BlendMode) -> &'static str {
    match mode {
        BlendMode::Polynomial => "smin_polynomial",
        BlendMode::Exponential => "smin_exponential",
        BlendMode::Pseudonorm => "smin_pseudonorm",
    }
}

/// How generated code addresses a node's parameters: at a literal offset (straight-line code)
/// or through the interpreter's runtime `k` and `cnt` (looped code, [`looped`]). One mapping
/// from node kinds to WGSL serves both.
#[derive(Copy, Clone, Debug)]
pub(crate) enum Site {
    Fixed(u32),
    Looped,
}

impl Site {
    /// Parameter `j` of the node: `P[..]`.
    fn p(self, j: u32) -> String {
        match self {
            Site::Fixed(k) => format!("P[{}u]", k + j),
            Site::Looped if j == 0 => "P[k]".to_string(),
            Site::Looped => format!("P[k + {j}u]"),
        }
    }

    /// Index of parameter `j` as a `u32` expression.
    fn at(self, j: u32) -> String {
        match self {
            Site::Fixed(k) => format!("{}u", k + j),
            Site::Looped if j == 0 => "k".to_string(),
            Site::Looped => format!("k + {j}u"),
        }
    }

    /// A list length (Bezier segments, soft-object keys).
    fn count(self, n: usize) -> String {
        match self {
            Site::Fixed(_) => format!("{n}u"),
            Site::Looped => "cnt".to_string(),
        }
    }
}

/// WGSL of one smooth CSG step between expressions `a` and `b` of a blend.
pub(crate) fn blend2(mode: BlendMode, op: BlendOp, a: &str, b: &str, s: Site) -> String {
    let f = smin_fn(mode);
    let extra = if mode == BlendMode::Pseudonorm {
        format!(", {}", s.p(1))
    } else {
        String::new()
    };
    let r = s.p(0);
    match op {
        BlendOp::Union => format!("{f}({a}, {b}, {r}{extra})"),
        BlendOp::Intersection => format!("-{f}(-({a}), -({b}), {r}{extra})"),
        BlendOp::Difference => format!("-{f}(-({a}), {b}, {r}{extra})"),
    }
}

/// The binary step and library function of an n-ary node (union, intersection, difference,
/// blend), if it is one.
pub(crate) fn fold_step(op: &Op) -> Option<(&'static str, Option<(BlendMode, BlendOp)>)> {
    match op {
        Op::Union => Some(("op_union", None)),
        Op::Intersection => Some(("op_intersection", None)),
        Op::Difference => Some(("op_difference", None)),
        Op::Blend { mode, op, .. } => Some((smin_fn(*mode), Some((*mode, *op)))),
        _ => None,
    }
}

/// One fold step `acc ∘ v` of an n-ary node.
pub(crate) fn fold_expr(op: &Op, acc: &str, v: &str, s: Site) -> String {
    match fold_step(op) {
        Some((_, Some((mode, bop)))) => blend2(mode, bop, acc, v, s),
        Some((f, None)) => format!("{f}({acc}, {v})"),
        None => v.to_string(),
    }
}

/// What a node does to its folded children's value (`v`): scaling by 1/λ, offsets, the
/// deformations' outside-the-domain extension. `p` is the node's input point.
pub(crate) fn finish_expr(op: &Op, p: &str, v: &str, s: Site) -> String {
    match op {
        Op::Union | Op::Intersection | Op::Difference | Op::Mirror { .. } => v.to_string(),
        Op::Blend { .. } => format!("({v}) * {}", s.p(2)),
        Op::Complement => format!("op_complement({v})"),
        Op::Offset { .. } => format!("op_offset({v}, {})", s.p(0)),
        Op::Shell { .. } => format!("op_shell({v}, {})", s.p(0)),
        Op::Transform { .. } | Op::Translate { .. } => format!("{v} * {}", s.p(12)),
        Op::Linear { .. } => format!("{v} * {}", s.p(9)),
        Op::Taper { axis, .. } => format!("value_taper({p}, {axis}u, {}, {v})", s.at(0)),
        Op::Twist { .. } => format!("value_twist({p}, {}, {v})", s.at(0)),
        Op::Bend { .. } => format!("value_bend({p}, {}, {v})", s.at(0)),
        Op::Repeat { .. } => format!("value_repeat({p}, {}, {v})", s.at(0)),
        Op::Displace { .. } => format!("value_displace({p}, {}, {v})", s.at(0)),
        // Leaves have no children to finish.
        Op::Prim(_) | Op::BezierTube { .. } | Op::SoftObjects { .. } => v.to_string(),
    }
}

/// Does [`finish_expr`] read the node's input point?
pub(crate) fn finish_reads_point(op: &Op) -> bool {
    matches!(
        op,
        Op::Taper { .. }
            | Op::Twist { .. }
            | Op::Bend { .. }
            | Op::Repeat { .. }
            | Op::Displace { .. }
    )
}

/// The library function a node's leaf or finish code calls (not its fold step or point map).
pub(crate) fn node_need(op: &Op) -> Option<&'static str> {
    Some(match op {
        Op::Prim(pr) => pr.function(),
        Op::BezierTube { .. } => "sd_bezier_tube",
        Op::SoftObjects { .. } => "sd_soft_objects_raw",
        Op::Complement => "op_complement",
        Op::Offset { .. } => "op_offset",
        Op::Shell { .. } => "op_shell",
        Op::Taper { .. } => "value_taper",
        Op::Twist { .. } => "value_twist",
        Op::Bend { .. } => "value_bend",
        Op::Repeat { .. } => "value_repeat",
        Op::Displace { .. } => "value_displace",
        // Their value is a scale or nothing; the point map is `point_need`'s.
        Op::Transform { .. } | Op::Translate { .. } | Op::Linear { .. } | Op::Mirror { .. } => {
            return None;
        }
        Op::Union | Op::Intersection | Op::Difference | Op::Blend { .. } => return None,
    })
}

/// The point a domain operation hands its children, from its input point `p`.
pub(crate) fn point_expr(op: &Op, p: &str, s: Site) -> Option<String> {
    let k = s.at(0);
    Some(match op {
        Op::Transform { .. } | Op::Translate { .. } => format!("map_transform({p}, {k})"),
        Op::Linear { .. } => format!("map_linear({p}, {k})"),
        Op::Taper { axis, .. } => format!("map_taper({p}, {axis}u, {k})"),
        Op::Twist { .. } => format!("map_twist({p}, {k})"),
        Op::Bend { .. } => format!("map_bend({p}, {k})"),
        Op::Repeat { .. } => format!("map_repeat({p}, {k})"),
        Op::Mirror { mask } => format!(
            "map_mirror({p}, vec3<bool>({}, {}, {}))",
            mask[0], mask[1], mask[2]
        ),
        _ => return None,
    })
}

/// Library functions a domain operation's point code calls.
fn point_need(op: &Op) -> Option<&'static str> {
    Some(match op {
        Op::Transform { .. } | Op::Translate { .. } => "map_transform",
        Op::Linear { .. } => "map_linear",
        Op::Taper { .. } => "map_taper",
        Op::Twist { .. } => "map_twist",
        Op::Bend { .. } => "map_bend",
        Op::Repeat { .. } => "map_repeat",
        Op::Mirror { .. } => "map_mirror",
        _ => return None,
    })
}

/// Every library function a node's code needs (point, value and fold).
pub(crate) fn needs_of(op: &Op) -> impl Iterator<Item = &'static str> {
    let fold = fold_step(op).map(|(f, _)| f);
    let blend = matches!(op, Op::Blend { .. }).then_some("union_weight");
    [point_need(op), node_need(op), fold, blend]
        .into_iter()
        .flatten()
}

/// The value of a leaf at point `p`.
pub(crate) fn leaf_expr(op: &Op, p: &str, s: Site) -> String {
    let k = |j| s.p(j);
    let v = |j| format!("pv3({})", s.at(j));
    match op {
        Op::Prim(pr) => prim_call(pr, p, s),
        Op::BezierTube { segments, .. } => format!(
            "sd_bezier_tube({p}, {}, {}, {})",
            s.at(1),
            s.count(segments.len()),
            k(0)
        ),
        Op::SoftObjects { keys, falloff, .. } => format!(
            "max(sd_soft_objects_raw({p}, {}, {}, {}, {}) * {}, length({p} - {}) - {})",
            s.at(6),
            s.count(keys.len()),
            k(0),
            *falloff == Falloff::Wyvill,
            k(1),
            v(2),
            k(5)
        ),
        // Interior nodes have no leaf value.
        Op::Union
        | Op::Intersection
        | Op::Difference
        | Op::Complement
        | Op::Blend { .. }
        | Op::Offset { .. }
        | Op::Shell { .. }
        | Op::Transform { .. }
        | Op::Translate { .. }
        | Op::Linear { .. }
        | Op::Taper { .. }
        | Op::Twist { .. }
        | Op::Bend { .. }
        | Op::Repeat { .. }
        | Op::Mirror { .. }
        | Op::Displace { .. } => "0.0".to_string(),
    }
}

/// A primitive's call: its distance function with each parameter of its named layout read
/// from the buffer (`P[..]` for a float, `pv3(..)` for a vector).
fn prim_call(pr: &Prim, p: &str, s: Site) -> String {
    let mut at = 0;
    let mut args = vec![p.to_string()];
    for (_, floats) in pr.layout() {
        args.push(match floats {
            1 => s.p(at),
            _ => format!("pv3({})", s.at(at)),
        });
        at += floats;
    }
    format!("{}({})", pr.function(), args.join(", "))
}

struct Gen<'a> {
    prog: &'a Program,
    offsets: Vec<u32>,
    needs: BTreeSet<&'static str>,
}

impl Gen<'_> {
    fn point_code(&mut self, out: &mut String) {
        let prog = self.prog;
        for &i in &prog.domain {
            let i = i as usize;
            let ins = &prog.code[i];
            let p = format!("p{}", ins.pt_in);
            let site = Site::Fixed(self.offsets[i]);
            let e = point_expr(&ins.op, &p, site).unwrap_or(p);
            let _ = writeln!(out, "    let p{} = {e};", ins.pt_out);
        }
    }

    /// `let v{i} = …;` for every node, children first. N-ary folds accumulate in a `var`, so
    /// expressions stay shallow however many children a node has (naga recurses per level).
    fn value_code(&mut self, out: &mut String) {
        let prog = self.prog;
        for i in (0..prog.code.len()).rev() {
            let ins = &prog.code[i];
            let kids = prog.kids(i);
            let site = Site::Fixed(self.offsets[i]);
            self.needs.extend(needs_of(&ins.op));
            let p = format!("p{}", ins.pt_in);
            let e = if kids.is_empty() {
                leaf_expr(&ins.op, &p, site)
            } else if kids.len() > 2 {
                let _ = writeln!(out, "    var a{i} = v{};", kids[0]);
                for &kid in &kids[1..] {
                    let step = fold_expr(&ins.op, &format!("a{i}"), &format!("v{kid}"), site);
                    let _ = writeln!(out, "    a{i} = {step};");
                }
                finish_expr(&ins.op, &p, &format!("a{i}"), site)
            } else {
                let folded = kids[1..].iter().fold(format!("v{}", kids[0]), |acc, k| {
                    fold_expr(&ins.op, &acc, &format!("v{k}"), site)
                });
                finish_expr(&ins.op, &p, &folded, site)
            };
            let _ = writeln!(out, "    let v{i} = {e};");
        }
    }

    /// Culled code for the subtree of `i`, nested in blocks: each point and value computed
    /// where it is needed, and each child of a union in a block entered only where its
    /// bounding sphere (vec4 `base + 4 j` for the j-th pair of `pairs`) is nearer than the
    /// union's running minimum. A skipped child's sphere distance is at least that minimum,
    /// so the union's value stays a lower bound of the distance.
    fn culled_code(
        &mut self,
        i: usize,
        pairs: &[(usize, usize)],
        base: usize,
        ind: &str,
        out: &mut String,
    ) {
        let prog = self.prog;
        let ins = &prog.code[i];
        let kids = prog.kids(i);
        self.needs.extend(needs_of(&ins.op));
        let site = Site::Fixed(self.offsets[i]);
        let p = format!("p{}", ins.pt_in);
        if matches!(ins.op, Op::Union) && kids.len() > 1 {
            // Cheap children first, so the minimum the culled ones are tested against is
            // as small as it gets.
            let culled = |k: &u32| pairs.iter().position(|&pair| pair == (i, *k as usize));
            let order = kids
                .iter()
                .filter(|k| culled(k).is_none())
                .chain(kids.iter().filter(|k| culled(k).is_some()));
            let _ = writeln!(out, "{ind}var v{i} = 3.4e38;");
            for k in order {
                let inner = match culled(k) {
                    Some(j) => {
                        let o = base + 4 * j;
                        let _ = writeln!(
                            out,
                            "{ind}if (length({p} - pv3({o}u)) - pget({}u) < v{i}) {{",
                            o + 3
                        );
                        format!("{ind}    ")
                    }
                    None => ind.to_string(),
                };
                self.culled_code(*k as usize, pairs, base, &inner, out);
                let step = fold_expr(&ins.op, &format!("v{i}"), &format!("v{k}"), site);
                let _ = writeln!(out, "{inner}v{i} = {step};");
                if culled(k).is_some() {
                    let _ = writeln!(out, "{ind}}}");
                }
            }
            return;
        }
        if ins.pt_in != ins.pt_out {
            let e = point_expr(&ins.op, &p, site).unwrap_or_else(|| p.clone());
            let _ = writeln!(out, "{ind}let p{} = {e};", ins.pt_out);
        }
        for &k in kids {
            self.culled_code(k as usize, pairs, base, ind, out);
        }
        let e = if kids.is_empty() {
            leaf_expr(&ins.op, &p, site)
        } else {
            let folded = kids[1..].iter().fold(format!("v{}", kids[0]), |acc, k| {
                fold_expr(&ins.op, &acc, &format!("v{k}"), site)
            });
            finish_expr(&ins.op, &p, &folded, site)
        };
        let _ = writeln!(out, "{ind}let v{i} = {e};");
    }

    /// Colour statements (after `value_code`): `c{i}` for every node.
    fn color_code(&mut self, out: &mut String) {
        let prog = self.prog;
        for i in (0..prog.code.len()).rev() {
            let ins = &prog.code[i];
            let kids = prog.kids(i);
            let k = self.offsets[i];
            if kids.is_empty() {
                let at = k as usize + param_count(&ins.op, true) - 3;
                let _ = writeln!(out, "    let c{i} = pv3({at}u);");
                continue;
            }
            let k0 = kids[0];
            if fold_step(&ins.op).is_none() || kids.len() == 1 {
                let _ = writeln!(out, "    let c{i} = c{k0};");
                continue;
            }
            let site = Site::Fixed(k);
            let (a, ac) = (format!("ba{i}"), format!("bc{i}"));
            let _ = writeln!(out, "    var {a} = v{k0};\n    var {ac} = c{k0};");
            for &kk in &kids[1..] {
                let (v, cv) = (format!("v{kk}"), format!("c{kk}"));
                let mix = color_step(&ins.op, &a, &ac, &v, &cv, site);
                let step = fold_expr(&ins.op, &a, &v, site);
                let _ = writeln!(out, "    {mix} {a} = {step};");
            }
            let _ = writeln!(out, "    let c{i} = {ac};");
        }
    }
}

/// The colour update of one fold step of an n-ary node, before the value `a` takes child `v`:
/// the nearer child's colour for hard CSG (the first wins ties), a weighted mix for blends
/// (`eval::blend::union_weight`).
pub(crate) fn color_step(op: &Op, a: &str, ac: &str, v: &str, cv: &str, s: Site) -> String {
    let pick = |cond: String| format!("if ({cond}) {{ {ac} = {cv}; }}");
    match op {
        Op::Union => pick(format!("{v} < {a}")),
        Op::Intersection => pick(format!("{v} > {a}")),
        Op::Difference => pick(format!("-{v} > {a}")),
        Op::Blend { mode, op, .. } => {
            let (sa, sb) = match op {
                BlendOp::Union => (a.to_string(), v.to_string()),
                BlendOp::Intersection => (format!("-{a}"), format!("-{v}")),
                BlendOp::Difference => (format!("-{a}"), v.to_string()),
            };
            format!(
                "{{ let w = union_weight({}u, {sa}, {sb}, {}, {}); {ac} = {ac} * w + {cv} * (1.0 - w); }}",
                *mode as u32,
                s.p(0),
                s.p(1)
            )
        }
        _ => String::new(),
    }
}

/// Generates the preview shader of `prog` for a scene with `light_count` lights.
pub fn generate(prog: &Program, light_count: usize) -> Shader {
    generate_as(prog, light_count, Code::for_program(prog))
}

/// As [`generate`], with the kind of code chosen by the caller (tests compare both).
pub fn generate_as(prog: &Program, light_count: usize, code: Code) -> Shader {
    let (offsets, node_params) = param_offsets(prog);
    let (functions, needs, param_len, uniform_params) = if code == Code::Looped {
        let l = looped::functions(prog);
        // Round the uniform array up to a power of two so that most edits keep the text.
        let len = (l.code_words + node_params).next_power_of_two();
        let uniform = len <= UNIFORM_PARAMS_MAX;
        let len = if uniform {
            len
        } else {
            l.code_words + node_params
        };
        (l.functions, l.needs, len, uniform)
    } else {
        let mut g = Gen {
            prog,
            offsets,
            needs: BTreeSet::new(),
        };
        let mut points = String::new();
        g.point_code(&mut points);
        let mut values = String::new();
        g.value_code(&mut values);
        let mut colors = String::new();
        g.color_code(&mut colors);
        let (sdf_body, len) = if code == Code::Culled {
            let pairs = culled_children(prog);
            let mut body = String::new();
            let o = node_params + 4 * pairs.len();
            let _ = writeln!(
                body,
                "    let root_gap = length(p0 - pv3({o}u)) - pget({}u);\n    \
                 if (root_gap > {ROOT_CULL_MARGIN:?} * pget({}u)) {{\n        return root_gap;\n    }}",
                o + 3,
                o + 3
            );
            g.culled_code(0, &pairs, node_params, "    ", &mut body);
            (body, o + 4)
        } else {
            (format!("{points}{values}"), node_params)
        };
        let f = format!(
            "fn sdf(p0: vec3<f32>) -> f32 {{\n{sdf_body}    return v0;\n}}\n\n\
             fn sdf_color(p0: vec3<f32>) -> vec3<f32> {{\n{points}{values}{colors}    return c0;\n}}\n"
        );
        (f, g.needs, len, len <= UNIFORM_PARAMS_MAX)
    };

    let mut src = String::new();
    src.push_str("// Generated by zeno from the scene's topology; parameters live in P.\n");
    src.push_str(FRAME_WGSL);
    src.push_str(BINDINGS);
    if uniform_params {
        let vec4s = param_len.div_ceil(4).max(1);
        let _ = write!(
            src,
            "@group(0) @binding(1) var<uniform> PU: array<vec4<f32>, {vec4s}>;\nfn pget(i: u32) -> f32 {{\n    return PU[i >> 2u][i & 3u];\n}}\n// i a multiple of 4\nfn pget4(i: u32) -> vec4<f32> {{\n    return PU[i >> 2u];\n}}\n"
        );
    } else {
        src.push_str(STORAGE_PARAMS);
    }
    src.push('\n');
    src.push_str(&functions);
    src.push('\n');

    let mut wanted: Vec<&str> = needs.iter().copied().collect();
    wanted.extend(["trace_main", "present_main", "eval_main", "threshold"]);
    if light_count > 0 {
        wanted.push("shadow");
    }
    let lib = library();
    let mut emitted: BTreeSet<String> = BTreeSet::new();
    while let Some(name) = wanted.pop() {
        if emitted.contains(name) {
            continue;
        }
        if let Some(b) = lib.get(name) {
            emitted.insert(name.to_string());
            wanted.extend(b.needs.iter().map(String::as_str));
        }
    }
    // Emit in library order, so the text (and its hash) depends only on the set.
    let mut names = Vec::new();
    for (_, file) in LIBRARY {
        for b in blocks(file) {
            if emitted.contains(&b.name) {
                let mut text = b.text;
                if b.name == "shade" && light_count == 0 {
                    text = strip_lights(&text);
                }
                src.push_str(&text);
                src.push('\n');
                names.push(b.name);
            }
        }
    }
    let src = route_params(&src);
    Shader {
        topology_hash: hash(&src),
        source: src,
        param_len,
        uniform_params,
        blocks: names,
    }
}

/// Removes the light loop of `shade` (between the LIGHTS markers).
fn strip_lights(text: &str) -> String {
    let mut out = String::new();
    let mut skipping = false;
    for line in text.lines() {
        if line.trim() == "//LIGHTS_BEGIN" {
            skipping = true;
        } else if line.trim() == "//LIGHTS_END" {
            skipping = false;
        } else if !skipping {
            out.push_str(line);
            out.push('\n');
        }
    }
    out
}

/// FNV-1a, 64 bits: stable across runs and platforms (unlike `DefaultHasher`).
pub fn hash(s: &str) -> u64 {
    s.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ b as u64).wrapping_mul(0x0100_0000_01b3)
    })
}

/// Parses and validates WGSL with naga; the error names the generated source line.
pub fn validate(source: &str) -> Result<naga::Module, String> {
    let module = naga::front::wgsl::parse_str(source).map_err(|e| e.emit_to_string(source))?;
    naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::empty(),
    )
    .validate(&module)
    .map_err(|e| e.emit_to_string(source))?;
    Ok(module)
}
