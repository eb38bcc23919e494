//! WGSL generation from a program's *topology*: node kinds, tree shape, list lengths and
//! choices (blend mode, axis, falloff). Every number lives in a parameter buffer read by slot,
//! so editing a value rewrites the buffer and never the shader; the hash of the generated text
//! is the topology hash that keys the pipeline cache. Only the WGSL functions the scene uses
//! are emitted (no noise without noise nodes, no shadow loop without lights).

use super::{Op, Program};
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
    /// first block x, first block y, blocks wide, blocks high (the dispatched tile).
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
";

const BINDINGS: &str = "@group(0) @binding(0) var<uniform> F: Frame;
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
    /// Length of the parameter buffer the shader reads.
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
            Op::Sphere { .. } | Op::CylinderInf { .. } => 1,
            Op::Plane { .. } | Op::Box { .. } | Op::Ellipsoid { .. } => 4,
            Op::Cylinder { .. } | Op::ConeInf { .. } | Op::Cone { .. } | Op::Torus { .. } => 2,
            Op::Capsule { .. } => 7,
            Op::Superquadric { .. } => 6,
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
    let mut out = Vec::new();
    for (i, ins) in prog.code.iter().enumerate() {
        let start = out.len();
        let o = &mut out;
        match &ins.op {
            Op::Sphere { r } | Op::CylinderInf { r } => o.push(*r as f32),
            Op::Plane { n, offset } => {
                v3(*n, o);
                o.push(*offset as f32);
            }
            Op::Box { h, r } => {
                v3(*h, o);
                o.push(*r as f32);
            }
            Op::Cylinder { r, hh } => o.extend([*r as f32, *hh as f32]),
            Op::ConeInf { sin_a, cos_a } => o.extend([*sin_a as f32, *cos_a as f32]),
            Op::Cone { tan_a, height } => o.extend([*tan_a as f32, *height as f32]),
            Op::Torus { major, minor } => o.extend([*major as f32, *minor as f32]),
            Op::Capsule { a, b, r } => {
                v3(*a, o);
                v3(*b, o);
                o.push(*r as f32);
            }
            Op::Ellipsoid { inv_radii, scale } => {
                v3(*inv_radii, o);
                o.push(*scale as f32);
            }
            Op::Superquadric {
                inv_radii,
                p,
                q,
                scale,
            } => {
                v3(*inv_radii, o);
                o.extend([*p as f32, *q as f32, *scale as f32]);
            }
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
    out
}

fn smin_fn(mode: BlendMode) -> &'static str {
    match mode {
        BlendMode::Polynomial => "smin_polynomial",
        BlendMode::Exponential => "smin_exponential",
        BlendMode::Pseudonorm => "smin_pseudonorm",
    }
}

/// WGSL of one smooth CSG step between expressions `a` and `b` of a blend at offset `k`.
fn blend2(mode: BlendMode, op: BlendOp, a: &str, b: &str, k: u32) -> String {
    let f = smin_fn(mode);
    let extra = if mode == BlendMode::Pseudonorm {
        format!(", P[{}u]", k + 1)
    } else {
        String::new()
    };
    let r = format!("P[{k}u]");
    match op {
        BlendOp::Union => format!("{f}({a}, {b}, {r}{extra})"),
        BlendOp::Intersection => format!("-{f}(-({a}), -({b}), {r}{extra})"),
        BlendOp::Difference => format!("-{f}(-({a}), {b}, {r}{extra})"),
    }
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
            let k = self.offsets[i];
            let p = format!("p{}", ins.pt_in);
            let e = match &ins.op {
                Op::Transform { .. } | Op::Translate { .. } => {
                    self.needs.insert("map_transform");
                    format!("map_transform({p}, {k}u)")
                }
                Op::Linear { .. } => {
                    self.needs.insert("map_linear");
                    format!("map_linear({p}, {k}u)")
                }
                Op::Taper { axis, .. } => {
                    self.needs.insert("map_taper");
                    format!("map_taper({p}, {axis}u, {k}u)")
                }
                Op::Twist { .. } => {
                    self.needs.insert("map_twist");
                    format!("map_twist({p}, {k}u)")
                }
                Op::Bend { .. } => {
                    self.needs.insert("map_bend");
                    format!("map_bend({p}, {k}u)")
                }
                Op::Repeat { .. } => {
                    self.needs.insert("map_repeat");
                    format!("map_repeat({p}, {k}u)")
                }
                Op::Mirror { mask } => {
                    self.needs.insert("map_mirror");
                    format!(
                        "map_mirror({p}, vec3<bool>({}, {}, {}))",
                        mask[0], mask[1], mask[2]
                    )
                }
                _ => p,
            };
            let _ = writeln!(out, "    let p{} = {e};", ins.pt_out);
        }
    }

    /// `let v{i} = …;` for every node, children first. N-ary folds accumulate in a `var`, so
    /// expressions stay shallow however many children a node has (naga recurses per level).
    fn value_code(&mut self, out: &mut String) {
        let prog = self.prog;
        for i in (0..prog.code.len()).rev() {
            let kids = prog.kids(i);
            let k = self.offsets[i];
            let step = match &prog.code[i].op {
                Op::Union => Some(("op_union", None)),
                Op::Intersection => Some(("op_intersection", None)),
                Op::Difference => Some(("op_difference", None)),
                Op::Blend { mode, op, .. } => Some((smin_fn(*mode), Some((*mode, *op)))),
                _ => None,
            };
            match step {
                Some((f, blend)) if kids.len() > 2 => {
                    self.needs.insert(f);
                    let _ = writeln!(out, "    var a{i} = v{};", kids[0]);
                    for &kid in &kids[1..] {
                        let e = match blend {
                            Some((mode, op)) => {
                                blend2(mode, op, &format!("a{i}"), &format!("v{kid}"), k)
                            }
                            None => format!("{f}(a{i}, v{kid})"),
                        };
                        let _ = writeln!(out, "    a{i} = {e};");
                    }
                    let e = match blend {
                        Some(_) => format!("a{i} * P[{}u]", k + 2),
                        None => format!("a{i}"),
                    };
                    let _ = writeln!(out, "    let v{i} = {e};");
                }
                _ => {
                    let e = self.value_expr(i);
                    let _ = writeln!(out, "    let v{i} = {e};");
                }
            }
        }
    }

    fn value_expr(&mut self, i: usize) -> String {
        let prog = self.prog;
        let ins = &prog.code[i];
        let kids: Vec<String> = prog.kids(i).iter().map(|k| format!("v{k}")).collect();
        let k = self.offsets[i];
        let p = format!("p{}", ins.pt_in);
        let fold = |f: &str, kids: &[String]| {
            kids[1..]
                .iter()
                .fold(kids[0].clone(), |acc, b| format!("{f}({acc}, {b})"))
        };
        let mut need = |n: &'static str| {
            self.needs.insert(n);
        };
        match &ins.op {
            Op::Sphere { .. } => {
                need("sd_sphere");
                format!("sd_sphere({p}, P[{k}u])")
            }
            Op::Plane { .. } => {
                need("sd_plane");
                format!("sd_plane({p}, pv3({k}u), P[{}u])", k + 3)
            }
            Op::Box { .. } => {
                need("sd_box");
                format!("sd_box({p}, pv3({k}u), P[{}u])", k + 3)
            }
            Op::CylinderInf { .. } => {
                need("sd_cylinder_inf");
                format!("sd_cylinder_inf({p}, P[{k}u])")
            }
            Op::Cylinder { .. } => {
                need("sd_cylinder");
                format!("sd_cylinder({p}, P[{k}u], P[{}u])", k + 1)
            }
            Op::ConeInf { .. } => {
                need("sd_cone_inf");
                format!("sd_cone_inf({p}, P[{k}u], P[{}u])", k + 1)
            }
            Op::Cone { .. } => {
                need("sd_cone");
                format!("sd_cone({p}, P[{k}u], P[{}u])", k + 1)
            }
            Op::Torus { .. } => {
                need("sd_torus");
                format!("sd_torus({p}, P[{k}u], P[{}u])", k + 1)
            }
            Op::Capsule { .. } => {
                need("sd_capsule");
                format!("sd_capsule({p}, pv3({k}u), pv3({}u), P[{}u])", k + 3, k + 6)
            }
            Op::Ellipsoid { .. } => {
                need("sd_ellipsoid_raw");
                format!("sd_ellipsoid_raw({p}, pv3({k}u)) * P[{}u]", k + 3)
            }
            Op::Superquadric { .. } => {
                need("sd_superquadric_raw");
                format!(
                    "sd_superquadric_raw({p}, pv3({k}u), P[{}u], P[{}u]) * P[{}u]",
                    k + 3,
                    k + 4,
                    k + 5
                )
            }
            Op::BezierTube { segments, .. } => {
                need("sd_bezier_tube");
                format!(
                    "sd_bezier_tube({p}, {}u, {}u, P[{k}u])",
                    k + 1,
                    segments.len()
                )
            }
            Op::SoftObjects { keys, falloff, .. } => {
                need("sd_soft_objects_raw");
                format!(
                    "max(sd_soft_objects_raw({p}, {}u, {}u, P[{k}u], {}) * P[{}u], length({p} - pv3({}u)) - P[{}u])",
                    k + 6,
                    keys.len(),
                    *falloff == Falloff::Wyvill,
                    k + 1,
                    k + 2,
                    k + 5
                )
            }
            Op::Union => {
                need("op_union");
                fold("op_union", &kids)
            }
            Op::Intersection => {
                need("op_intersection");
                fold("op_intersection", &kids)
            }
            Op::Difference => {
                need("op_difference");
                fold("op_difference", &kids)
            }
            Op::Complement => {
                need("op_complement");
                format!("op_complement({})", kids[0])
            }
            Op::Blend { mode, op, .. } => {
                need(smin_fn(*mode));
                let e = kids[1..]
                    .iter()
                    .fold(kids[0].clone(), |acc, b| blend2(*mode, *op, &acc, b, k));
                format!("({e}) * P[{}u]", k + 2)
            }
            Op::Offset { .. } => {
                need("op_offset");
                format!("op_offset({}, P[{k}u])", kids[0])
            }
            Op::Shell { .. } => {
                need("op_shell");
                format!("op_shell({}, P[{k}u])", kids[0])
            }
            Op::Transform { .. } | Op::Translate { .. } => format!("{} * P[{}u]", kids[0], k + 12),
            Op::Linear { .. } => format!("{} * P[{}u]", kids[0], k + 9),
            Op::Taper { axis, .. } => {
                need("value_taper");
                format!("value_taper({p}, {axis}u, {k}u, {})", kids[0])
            }
            Op::Twist { .. } => {
                need("value_twist");
                format!("value_twist({p}, {k}u, {})", kids[0])
            }
            Op::Bend { .. } => {
                need("value_bend");
                format!("value_bend({p}, {k}u, {})", kids[0])
            }
            Op::Repeat { .. } => {
                need("value_repeat");
                format!("value_repeat({p}, {k}u, {})", kids[0])
            }
            Op::Mirror { .. } => kids[0].clone(),
            Op::Displace { .. } => {
                need("value_displace");
                format!("value_displace({p}, {k}u, {})", kids[0])
            }
        }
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
            match &ins.op {
                Op::Union | Op::Intersection | Op::Difference => {
                    let (cmp, sign) = match ins.op {
                        Op::Union => ("<", ""),
                        Op::Intersection => (">", ""),
                        _ => (">", "-"),
                    };
                    let _ = writeln!(out, "    var bv{i} = v{k0};\n    var bc{i} = c{k0};");
                    for &kk in &kids[1..] {
                        let _ = writeln!(
                            out,
                            "    if ({sign}v{kk} {cmp} bv{i}) {{ bv{i} = {sign}v{kk}; bc{i} = c{kk}; }}"
                        );
                    }
                    let _ = writeln!(out, "    let c{i} = bc{i};");
                }
                Op::Blend { mode, op, .. } => {
                    self.needs.insert("union_weight");
                    let m = *mode as u32;
                    let _ = writeln!(out, "    var ba{i} = v{k0};\n    var bc{i} = c{k0};");
                    for &kk in &kids[1..] {
                        let (sa, sb) = match op {
                            BlendOp::Union => (format!("ba{i}"), format!("v{kk}")),
                            BlendOp::Intersection => (format!("-ba{i}"), format!("-v{kk}")),
                            BlendOp::Difference => (format!("-ba{i}"), format!("v{kk}")),
                        };
                        let step = blend2(*mode, *op, &format!("ba{i}"), &format!("v{kk}"), k);
                        let _ = writeln!(
                            out,
                            "    {{ let w = union_weight({m}u, {sa}, {sb}, P[{k}u], P[{}u]); bc{i} = bc{i} * w + c{kk} * (1.0 - w); ba{i} = {step}; }}",
                            k + 1
                        );
                    }
                    let _ = writeln!(out, "    let c{i} = bc{i};");
                }
                _ => {
                    let _ = writeln!(out, "    let c{i} = c{k0};");
                }
            }
        }
    }
}

/// Generates the preview shader of `prog` for a scene with `light_count` lights.
pub fn generate(prog: &Program, light_count: usize) -> Shader {
    let (offsets, param_len) = param_offsets(prog);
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

    let mut src = String::new();
    src.push_str("// Generated by zeno from the scene's topology; parameters live in P.\n");
    src.push_str(FRAME_WGSL);
    src.push_str(BINDINGS);
    let uniform_params = param_len <= UNIFORM_PARAMS_MAX;
    if uniform_params {
        let vec4s = param_len.div_ceil(4).max(1);
        let _ = write!(
            src,
            "@group(0) @binding(1) var<uniform> PU: array<vec4<f32>, {vec4s}>;\nfn pget(i: u32) -> f32 {{\n    return PU[i >> 2u][i & 3u];\n}}\n"
        );
    } else {
        src.push_str(STORAGE_PARAMS);
    }
    let _ = write!(
        src,
        "\nfn sdf(p0: vec3<f32>) -> f32 {{\n{points}{values}    return v0;\n}}\n\n"
    );
    let _ = write!(
        src,
        "fn sdf_color(p0: vec3<f32>) -> vec3<f32> {{\n{points}{values}{colors}    return c0;\n}}\n\n"
    );

    let mut wanted: Vec<&str> = g.needs.iter().copied().collect();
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
