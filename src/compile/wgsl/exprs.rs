//! WGSL expressions per node kind, shared by straight-line and looped code: leaf values, fold
//! steps, finishes, point maps, colour steps and the library functions each needs.

use super::super::layout::*;
use super::super::{Op, Prim};
use crate::compile::{op_domain, op_folds, op_leaves, op_unary};
use crate::scene::{BlendMode, BlendOp, Falloff};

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
        format!(", {}", s.p(BLEND::DEGREE))
    } else {
        String::new()
    };
    let r = s.p(BLEND::R);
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
        op_leaves!() | op_unary!() | op_domain!() | Op::Displace { .. } => None,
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
        Op::Blend { .. } => format!("({v}) * {}", s.p(BLEND::INV_LIP)),
        Op::Complement => format!("op_complement({v})"),
        Op::Offset { .. } => format!("op_offset({v}, {})", s.p(OFFSET::D)),
        Op::Shell { .. } => format!("op_shell({v}, {})", s.p(SHELL::T)),
        Op::Transform { .. } | Op::Translate { .. } => format!("{v} * {}", s.p(TRANSFORM::S)),
        Op::Linear { .. } => format!("{v} * {}", s.p(LINEAR::INV_LIP)),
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
        op_leaves!() | op_folds!() | op_unary!() | Op::Displace { .. } => return None,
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
        op_leaves!() | op_folds!() | op_unary!() | Op::Displace { .. } => return None,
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
            s.at(BEZIER_TUBE::LEN),
            s.count(segments.len()),
            k(BEZIER_TUBE::R)
        ),
        Op::SoftObjects { keys, falloff, .. } => format!(
            "max(sd_soft_objects_raw({p}, {}, {}, {}, {}) * {}, length({p} - {}) - {})",
            s.at(SOFT_OBJECTS::LEN),
            s.count(keys.len()),
            k(SOFT_OBJECTS::THRESHOLD),
            *falloff == Falloff::Wyvill,
            k(SOFT_OBJECTS::INV_LIP),
            v(SOFT_OBJECTS::BOUND_CENTER),
            k(SOFT_OBJECTS::BOUND_RADIUS)
        ),
        // Interior nodes have no leaf value.
        op_folds!() | op_unary!() | op_domain!() | Op::Displace { .. } => "0.0".to_string(),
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
                s.p(BLEND::R),
                s.p(BLEND::DEGREE)
            )
        }
        // Nodes that do not fold several children keep their first child's colour.
        op_leaves!() | op_unary!() | op_domain!() | Op::Displace { .. } => String::new(),
    }
}
