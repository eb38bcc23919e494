//! Compact tapes: a program flattened for value evaluation alone, so that the octree's
//! thousands of cell programs cost little memory and evaluate without chasing pointers.
//!
//! A [`Tape`] is two arrays of 16-byte [`Step`]s: the point maps of the domain operations
//! (preorder), then the value steps, each after its operands (the last is the root). A step
//! names its operands by step index and its numbers by an offset into a [`Pool`] of
//! constants built once per scene and shared by every tape pruned from it, indexed by the
//! scene's node indices (a pruned program's `origin`). The common nodes get their own step
//! kinds (spheres, translations, hard CSG, polynomial smooth unions); a translated or
//! rigidly transformed sphere is one step, |p − c| − s r, since rotation keeps lengths. Every
//! other node runs the evaluator's own code through its `Op`, so a tape evaluates exactly as
//! its program does (to rounding in the fused spheres).

use super::{blend, deform, shapes};
use crate::compile::{Instr, Op, Prim, Program};
use crate::scene::{BlendMode, BlendOp};
use glam::DVec3;
use std::sync::Arc;

#[derive(Copy, Clone, Debug, PartialEq, Eq)]
#[repr(u8)]
enum Kind {
    /// `pts[b] = pts[a] − pool[c..c + 3]`.
    MapTranslate,
    /// `pts[b] = map_point(ops[c], pts[a])`.
    MapOp,
    /// `|pts[a] − pool[c..c + 3]| − pool[c + 3]`: a translated or transformed sphere.
    SphereAt,
    /// `|pts[a]| − pool[c]`.
    Sphere,
    /// `primitive(ops[c], pts[a])`.
    Leaf,
    Min,
    Max,
    /// `max(a, −b)`: hard difference.
    Difference,
    Negate,
    /// `a − pool[c]`.
    Offset,
    /// `|a| − pool[c]`.
    Shell,
    /// `a · pool[c]`.
    Scale,
    /// Polynomial smooth union of steps `a` and `b`, reach `pool[c]`, `pool[c + 1]` = 1/(4r).
    SminPoly,
    /// One step of the fold of the blend `ops[c]`.
    Blend,
    /// `a` times the Lipschitz normalisation of the blend `ops[c]`.
    BlendEnd,
    /// `deform::value(ops[c], pts[b], a)`: the other domain operations and displacements.
    Value,
    /// +∞: a fold of no children.
    Infinity,
}

/// Marks a slot of `Tape::with_slots` as a fused sphere's (the rest: its parent).
pub const FUSED: u32 = 1 << 31;

/// One instruction: 16 bytes.
#[derive(Copy, Clone, Debug)]
pub struct Step {
    kind: Kind,
    a: u32,
    b: u32,
    c: u32,
}

const _: () = assert!(std::mem::size_of::<Step>() == 16);

/// The constants of a scene's nodes, shared by every tape pruned from it.
#[derive(Debug, Default)]
pub struct Pool {
    consts: Vec<f64>,
    /// Per scene node, the offset of its constants (`u32::MAX`: none).
    at: Vec<u32>,
    /// Per scene node, its surface colour.
    colors: Vec<DVec3>,
}

/// A sphere under a translation or rigid transform (one child): its centre and the radius
/// in the parent's space.
fn fused_sphere(op: &Op, kid: &Op) -> Option<(DVec3, f64)> {
    let Op::Prim(Prim::Sphere { r }) = kid else {
        return None;
    };
    match op {
        Op::Translate { t } => Some((*t, *r)),
        Op::Transform { t, s, .. } => Some((*t, s * r)),
        _ => None,
    }
}

impl Pool {
    pub fn new(scene: &Program) -> Pool {
        let mut pool = Pool {
            consts: Vec::new(),
            at: vec![u32::MAX; scene.len()],
            colors: scene.code.iter().map(|ins| ins.color.as_dvec3()).collect(),
        };
        for i in 0..scene.len() {
            let op = &*scene.code[i].op;
            let kids = scene.kids(i);
            // Spheres carry their colour after their numbers (`Tape::run_color`).
            let rgb = |k: usize| {
                let c = scene.code[k].color.as_dvec3();
                [c.x, c.y, c.z]
            };
            let mut put = |vals: &[f64]| {
                pool.at[i] = pool.consts.len() as u32;
                pool.consts.extend_from_slice(vals);
            };
            let fused = match kids {
                [k] => fused_sphere(op, &scene.code[*k as usize].op),
                _ => None,
            };
            match (op, fused) {
                (_, Some((c, r))) => {
                    let [cr, cg, cb] = rgb(kids[0] as usize);
                    put(&[c.x, c.y, c.z, r, cr, cg, cb])
                }
                (Op::Translate { t }, None) => put(&[t.x, t.y, t.z]),
                (Op::Prim(Prim::Sphere { r }), _) => {
                    let [cr, cg, cb] = rgb(i);
                    put(&[*r, cr, cg, cb])
                }
                (
                    Op::Blend {
                        r,
                        mode: BlendMode::Polynomial,
                        op: BlendOp::Union,
                        inv_lip,
                        ..
                    },
                    _,
                ) => put(&[*r, 0.25 / r, *inv_lip]),
                (Op::Offset { d }, _) => put(&[*d]),
                (Op::Shell { t }, _) => put(&[*t]),
                _ => {}
            }
        }
        pool
    }

    /// Bytes held.
    pub fn bytes(&self) -> usize {
        (self.consts.len() * 8) + self.at.len() * 4 + self.colors.len() * 24
    }
}

/// What a tape is built from: a program, or a pruned program not yet copied out of the one
/// it was pruned from (`accel::prune::Shape`). Nodes are in preorder.
pub trait Source {
    fn len(&self) -> usize;
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Node `i`'s point slots (its op is `op(i)`).
    fn instr(&self, i: usize) -> &Instr;
    fn op(&self, i: usize) -> &Arc<Op>;
    fn kids(&self, i: usize) -> &[u32];
    fn n_points(&self) -> usize;
}

impl Source for Program {
    fn len(&self) -> usize {
        self.code.len()
    }
    fn instr(&self, i: usize) -> &Instr {
        &self.code[i]
    }
    fn op(&self, i: usize) -> &Arc<Op> {
        &self.code[i].op
    }
    fn kids(&self, i: usize) -> &[u32] {
        Program::kids(self, i)
    }
    fn n_points(&self) -> usize {
        self.n_points
    }
}

/// A program flattened for value evaluation (see the module's documentation).
#[derive(Debug)]
pub struct Tape {
    maps: Box<[Step]>,
    steps: Box<[Step]>,
    /// The ops of the nodes without a step kind of their own, with their scene indices.
    ops: Box<[(Arc<Op>, u32)]>,
    pool: Arc<Pool>,
    /// Point slots the program uses.
    n_points: u32,
    /// Nodes of the program: what one evaluation counts as node evaluations.
    nodes: u32,
    /// The step holding the root's value.
    root: u32,
}

impl Tape {
    /// The tape of `prog`, whose node `i` is the scene's node `origin[i]` (the scene `pool`
    /// was built from).
    pub fn new(prog: &impl Source, origin: &[u32], pool: &Arc<Pool>) -> Tape {
        Tape::with_slots(prog, origin, pool).0
    }

    /// As `new`, with the step holding each node's value (`FUSED | parent` for a sphere
    /// fused into its parent), for `node_values`.
    pub fn with_slots(prog: &impl Source, origin: &[u32], pool: &Arc<Pool>) -> (Tape, Vec<u32>) {
        let n = prog.len();
        let mut ops: Vec<(Arc<Op>, u32)> = Vec::new();
        let mut op_index = |op: &Arc<Op>, i: usize| {
            ops.push((op.clone(), origin[i]));
            (ops.len() - 1) as u32
        };
        let at = |i: usize| pool.at[origin[i] as usize];
        // A sphere fused into its parent: no step of its own, and its parent needs no map.
        let mut fused = vec![false; n];
        for i in 0..n {
            if let [k] = prog.kids(i)
                && fused_sphere(prog.op(i), prog.op(*k as usize)).is_some()
                && at(i) != u32::MAX
            {
                fused[i] = true;
                fused[*k as usize] = true;
            }
        }
        let mut maps = Vec::new();
        for (i, &fused) in fused.iter().enumerate() {
            let ins = prog.instr(i);
            if fused || ins.pt_in == ins.pt_out {
                continue;
            }
            let (kind, c) = match &**prog.op(i) {
                Op::Translate { .. } if at(i) != u32::MAX => (Kind::MapTranslate, at(i)),
                _ => (Kind::MapOp, op_index(prog.op(i), i)),
            };
            maps.push(Step {
                kind,
                a: ins.pt_in,
                b: ins.pt_out,
                c,
            });
        }
        let mut steps: Vec<Step> = Vec::with_capacity(n);
        // The step holding each node's value.
        let mut slot = vec![u32::MAX; n];
        for i in (0..n).rev() {
            let ins = prog.instr(i);
            let kids = prog.kids(i);
            let mut push = |kind, a, b, c| {
                steps.push(Step { kind, a, b, c });
                (steps.len() - 1) as u32
            };
            let op = &**prog.op(i);
            if fused[i] && kids.is_empty() {
                continue;
            }
            if fused[i] {
                slot[i] = push(Kind::SphereAt, ins.pt_in, 0, at(i));
                continue;
            }
            let v = |k: &u32| slot[*k as usize];
            slot[i] = match op {
                Op::Prim(Prim::Sphere { .. }) if at(i) != u32::MAX => {
                    push(Kind::Sphere, ins.pt_in, 0, at(i))
                }
                _ if kids.is_empty() => {
                    let c = op_index(prog.op(i), i);
                    push(Kind::Leaf, ins.pt_in, 0, c)
                }
                Op::Union | Op::Intersection | Op::Difference | Op::Blend { .. } => {
                    let (kind, c) = match op {
                        Op::Union => (Kind::Min, 0),
                        Op::Intersection => (Kind::Max, 0),
                        Op::Difference => (Kind::Difference, 0),
                        Op::Blend {
                            mode: BlendMode::Polynomial,
                            op: BlendOp::Union,
                            ..
                        } if at(i) != u32::MAX => (Kind::SminPoly, at(i)),
                        _ => (Kind::Blend, op_index(prog.op(i), i)),
                    };
                    let mut acc = v(&kids[0]);
                    for k in &kids[1..] {
                        acc = push(kind, acc, v(k), c);
                    }
                    match (kind, op) {
                        (Kind::SminPoly, Op::Blend { inv_lip, .. }) if *inv_lip != 1.0 => {
                            push(Kind::Scale, acc, 0, c + 2)
                        }
                        (Kind::Blend, Op::Blend { inv_lip, .. }) if *inv_lip != 1.0 => {
                            push(Kind::BlendEnd, acc, 0, c)
                        }
                        // A fold of one child is that child: the same step serves both.
                        _ => acc,
                    }
                }
                Op::Complement => push(Kind::Negate, v(&kids[0]), 0, 0),
                Op::Offset { .. } if at(i) != u32::MAX => push(Kind::Offset, v(&kids[0]), 0, at(i)),
                Op::Shell { .. } if at(i) != u32::MAX => push(Kind::Shell, v(&kids[0]), 0, at(i)),
                Op::Translate { .. } | Op::Mirror { .. } => v(&kids[0]),
                _ => {
                    let c = op_index(prog.op(i), i);
                    push(Kind::Value, v(&kids[0]), ins.pt_in, c)
                }
            };
        }
        let root = match slot.first() {
            Some(&r) if r != u32::MAX => r,
            _ => {
                steps.push(Step {
                    kind: Kind::Infinity,
                    a: 0,
                    b: 0,
                    c: 0,
                });
                (steps.len() - 1) as u32
            }
        };
        for (i, _) in fused.iter().enumerate().filter(|(_, f)| **f) {
            if let [k] = prog.kids(i) {
                slot[*k as usize] = FUSED | i as u32;
            }
        }
        let tape = Tape {
            maps: maps.into(),
            steps: steps.into(),
            ops: ops.into(),
            pool: pool.clone(),
            n_points: prog.n_points() as u32,
            nodes: n as u32,
            root,
        };
        (tape, slot)
    }

    /// Every node's value after `run` (whose step values are `steps`), by `with_slots`'s
    /// `slots` for the same `prog`: a fused sphere's value is its parent's divided by the
    /// parent's scale.
    pub fn node_values(prog: &impl Source, slots: &[u32], steps: &[f64], out: &mut Vec<f64>) {
        out.clear();
        for &s in slots {
            let v = if s & FUSED != 0 {
                let parent = (s & !FUSED) as usize;
                match &**prog.op(parent) {
                    Op::Transform { s, .. } => out[parent] / s,
                    _ => out[parent],
                }
            } else {
                steps[s as usize]
            };
            out.push(v);
        }
    }

    /// The tape of a whole scene's program, with a pool of its own.
    pub fn of(prog: &Program) -> Tape {
        let origin: Vec<u32> = (0..prog.len() as u32).collect();
        Tape::new(prog, &origin, &Arc::new(Pool::new(prog)))
    }

    /// Node evaluations one run counts (the program's nodes).
    pub fn nodes(&self) -> usize {
        self.nodes as usize
    }

    /// Bytes held by this tape (the pool is the scene's, shared).
    pub fn bytes(&self) -> usize {
        use std::mem::size_of;
        size_of::<Tape>()
            + (self.maps.len() + self.steps.len()) * size_of::<Step>()
            + self.ops.len() * size_of::<(Arc<Op>, u32)>()
    }

    /// The root's value at `p`, with `vals` and `pts` as scratch.
    pub fn run(&self, p: DVec3, vals: &mut Vec<f64>, pts: &mut Vec<DVec3>) -> f64 {
        if vals.len() < self.steps.len() {
            vals.resize(self.steps.len(), 0.0);
        }
        if pts.len() < self.n_points as usize {
            pts.resize(self.n_points as usize, DVec3::ZERO);
        }
        let k = &self.pool.consts[..];
        let c3 = |c: u32| {
            let c = c as usize;
            DVec3::new(k[c], k[c + 1], k[c + 2])
        };
        pts[0] = p;
        for s in self.maps.iter() {
            let q = pts[s.a as usize];
            pts[s.b as usize] = match s.kind {
                Kind::MapTranslate => q - c3(s.c),
                _ => deform::map_point(&self.ops[s.c as usize].0, q),
            };
        }
        let vals = &mut vals[..self.steps.len()];
        // The last value stays in a register: folds chain each step on the one before, and
        // reading it back from memory put a store-to-load delay on that chain.
        let mut last = 0.0;
        for i in 0..self.steps.len() {
            let s = self.steps[i];
            let a = || {
                if s.a as usize + 1 == i {
                    last
                } else {
                    vals[s.a as usize]
                }
            };
            let v = match s.kind {
                Kind::SphereAt => (pts[s.a as usize] - c3(s.c)).length() - k[s.c as usize + 3],
                Kind::Sphere => super::prims::sd_sphere(pts[s.a as usize], k[s.c as usize]),
                Kind::SminPoly => {
                    let c = s.c as usize;
                    blend::smin_polynomial_with(a(), vals[s.b as usize], k[c], k[c + 1])
                }
                Kind::Min => a().min(vals[s.b as usize]),
                Kind::Max => a().max(vals[s.b as usize]),
                Kind::Difference => a().max(-vals[s.b as usize]),
                Kind::Negate => -a(),
                Kind::Offset => a() - k[s.c as usize],
                Kind::Shell => a().abs() - k[s.c as usize],
                Kind::Scale => a() * k[s.c as usize],
                Kind::Leaf => shapes::primitive(&self.ops[s.c as usize].0, pts[s.a as usize]),
                Kind::Blend => match &*self.ops[s.c as usize].0 {
                    Op::Blend {
                        r,
                        mode,
                        degree,
                        op,
                        ..
                    } => blend::blend2(*mode, *op, a(), vals[s.b as usize], *r, *degree),
                    _ => f64::NAN,
                },
                Kind::BlendEnd => match &*self.ops[s.c as usize].0 {
                    Op::Blend { inv_lip, .. } => a() * inv_lip,
                    _ => f64::NAN,
                },
                Kind::Value => deform::value(&self.ops[s.c as usize].0, pts[s.b as usize], a()),
                Kind::Infinity => f64::INFINITY,
                Kind::MapTranslate | Kind::MapOp => f64::NAN,
            };
            vals[i] = v;
            last = v;
        }
        vals[self.root as usize]
    }
}

impl Tape {
    /// The root's value and surface colour at `p`, as `Evaluator::eval_color` finds them
    /// with no cone (hard CSG shows the colour of the child that determines the value, a
    /// blend mixes its operands' colours by their weight in it); `cols` is scratch.
    pub fn run_color(
        &self,
        p: DVec3,
        vals: &mut Vec<f64>,
        pts: &mut Vec<DVec3>,
        cols: &mut Vec<DVec3>,
    ) -> (f64, DVec3) {
        let v = self.run(p, vals, pts);
        let n = self.steps.len();
        if cols.len() < n {
            cols.resize(n, DVec3::ZERO);
        }
        let k = &self.pool.consts[..];
        let rgb = |c: usize| DVec3::new(k[c], k[c + 1], k[c + 2]);
        for i in 0..n {
            let s = self.steps[i];
            let (a, b) = (s.a as usize, s.b as usize);
            let pick = |second: bool| if second { cols[b] } else { cols[a] };
            let mix = |w: f64| cols[a] * w + cols[b] * (1.0 - w);
            cols[i] = match s.kind {
                Kind::SphereAt => rgb(s.c as usize + 4),
                Kind::Sphere => rgb(s.c as usize + 1),
                Kind::Leaf => self.pool.colors[self.ops[s.c as usize].1 as usize],
                Kind::Min => pick(vals[b] < vals[a]),
                Kind::Max => pick(vals[b] > vals[a]),
                Kind::Difference => pick(-vals[b] > vals[a]),
                Kind::SminPoly => {
                    let r = k[s.c as usize];
                    mix(blend::union_weight(
                        BlendMode::Polynomial,
                        vals[a],
                        vals[b],
                        r,
                        0.0,
                    ))
                }
                Kind::Blend => match &*self.ops[s.c as usize].0 {
                    Op::Blend {
                        r,
                        mode,
                        degree,
                        op,
                        ..
                    } => {
                        let (x, y) = (vals[a], vals[b]);
                        let (sa, sb) = match op {
                            BlendOp::Union => (x, y),
                            BlendOp::Intersection => (-x, -y),
                            BlendOp::Difference => (-x, y),
                        };
                        mix(blend::union_weight(*mode, sa, sb, *r, *degree))
                    }
                    _ => cols[a],
                },
                Kind::Infinity => crate::compile::DEFAULT_COLOR,
                _ => cols[a],
            };
        }
        (v, cols[self.root as usize])
    }
}

/// Points evaluated together by `Tape::run_batch`.
pub const LANES: usize = 8;

/// Scratch of `Tape::run_batch`: per step its lanes' values, per point slot its lanes'
/// coordinates (structure of arrays, so the lanes' arithmetic vectorises).
#[derive(Default)]
pub struct Batch {
    vals: Vec<[f64; LANES]>,
    pts: Vec<[[f64; LANES]; 3]>,
}

impl Tape {
    /// The root's value at each of `points` (at most `LANES`) into `out`: one pass over the
    /// steps for all of them, so the dispatch is paid once per step and the lanes' chains of
    /// dependent arithmetic overlap. Each lane's value is exactly `run`'s.
    pub fn run_batch(&self, points: &[DVec3], b: &mut Batch, out: &mut [f64]) {
        let n = points.len();
        debug_assert!(n <= LANES);
        if b.vals.len() < self.steps.len() {
            b.vals.resize(self.steps.len(), [0.0; LANES]);
        }
        if b.pts.len() < self.n_points as usize {
            b.pts.resize(self.n_points as usize, [[0.0; LANES]; 3]);
        }
        let k = &self.pool.consts[..];
        for (l, p) in points.iter().enumerate() {
            for a in 0..3 {
                b.pts[0][a][l] = p[a];
            }
        }
        let get = |pts: &[[[f64; LANES]; 3]], s: u32, l: usize| {
            let q = &pts[s as usize];
            DVec3::new(q[0][l], q[1][l], q[2][l])
        };
        for s in self.maps.iter() {
            let to = s.b as usize;
            for l in 0..n {
                let q = get(&b.pts, s.a, l);
                let m = match s.kind {
                    Kind::MapTranslate => {
                        q - DVec3::new(k[s.c as usize], k[s.c as usize + 1], k[s.c as usize + 2])
                    }
                    _ => deform::map_point(&self.ops[s.c as usize].0, q),
                };
                for a in 0..3 {
                    b.pts[to][a][l] = m[a];
                }
            }
        }
        let vals = &mut b.vals[..self.steps.len()];
        let pts = &b.pts;
        for i in 0..self.steps.len() {
            let s = self.steps[i];
            let (a, bb, c) = (s.a as usize, s.b as usize, s.c as usize);
            let mut v = [0.0; LANES];
            // The lanes' loop of each step kind, with `$l` the lane.
            macro_rules! lanes {
                ($l:ident => $e:expr) => {
                    for $l in 0..n {
                        v[$l] = $e;
                    }
                };
            }
            match s.kind {
                Kind::SphereAt => {
                    let q = &pts[a];
                    let (cx, cy, cz, r) = (k[c], k[c + 1], k[c + 2], k[c + 3]);
                    lanes!(l => {
                        let (x, y, z) = (q[0][l] - cx, q[1][l] - cy, q[2][l] - cz);
                        (x * x + y * y + z * z).sqrt() - r
                    });
                }
                Kind::Sphere => {
                    let q = &pts[a];
                    lanes!(l => {
                        let (x, y, z) = (q[0][l], q[1][l], q[2][l]);
                        (x * x + y * y + z * z).sqrt() - k[c]
                    });
                }
                Kind::SminPoly => {
                    let (r, q) = (k[c], k[c + 1]);
                    let (x, y) = (&vals[a], &vals[bb]);
                    lanes!(l => blend::smin_polynomial_with(x[l], y[l], r, q));
                }
                Kind::Min => lanes!(l => vals[a][l].min(vals[bb][l])),
                Kind::Max => lanes!(l => vals[a][l].max(vals[bb][l])),
                Kind::Difference => lanes!(l => vals[a][l].max(-vals[bb][l])),
                Kind::Negate => lanes!(l => -vals[a][l]),
                Kind::Offset => lanes!(l => vals[a][l] - k[c]),
                Kind::Shell => lanes!(l => vals[a][l].abs() - k[c]),
                Kind::Scale => lanes!(l => vals[a][l] * k[c]),
                Kind::Leaf => {
                    let op = &self.ops[c].0;
                    lanes!(l => shapes::primitive(op, get(pts, s.a, l)));
                }
                Kind::Blend => match &*self.ops[c].0 {
                    Op::Blend {
                        r,
                        mode,
                        degree,
                        op,
                        ..
                    } => {
                        lanes!(l => blend::blend2(*mode, *op, vals[a][l], vals[bb][l], *r, *degree))
                    }
                    _ => lanes!(_l => f64::NAN),
                },
                Kind::BlendEnd => match &*self.ops[c].0 {
                    Op::Blend { inv_lip, .. } => lanes!(l => vals[a][l] * inv_lip),
                    _ => lanes!(_l => f64::NAN),
                },
                Kind::Value => {
                    let op = &self.ops[c].0;
                    lanes!(l => deform::value(op, get(pts, s.b, l), vals[a][l]));
                }
                Kind::Infinity => lanes!(_l => f64::INFINITY),
                Kind::MapTranslate | Kind::MapOp => lanes!(_l => f64::NAN),
            }
            vals[i] = v;
        }
        out[..n].copy_from_slice(&vals[self.root as usize][..n]);
    }
}
