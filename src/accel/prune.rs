//! Lipschitz pruning (Barbier et al. 2025): the program that equals a scene's program
//! everywhere inside a ball, without the nodes the ball proves irrelevant.
//!
//! Every node's value is 1-Lipschitz in its own input point, and the input point moves at
//! most `M` times as far as the world point (`M` is the product of the point maps' Lipschitz
//! constants above the node). So one evaluation at the ball's centre `c` gives each node an
//! interval `v(c) ± M r` over the ball of radius `r`. A child of a union whose interval lies
//! above another child's never attains the minimum there; a child of a smooth union lying
//! more than the blend radius above the running minimum never changes the blend. Such
//! children go, and n-ary nodes left with one child collapse into it. The result equals the
//! original exactly in the ball (the exponential blend to within e^-30 of its radius).
//!
//! With `local` set, soft objects on the hard-CSG spine (reached from the root through
//! unions, intersections, differences, complements and similarity transforms, where scaling
//! a child's value by a positive factor changes no zero set) also take the Lipschitz constant
//! of the keys that reach the ball (Hart Sect. 2.5.4's local constants). Their values are
//! then bounds only inside the ball, which the evaluator enforces (`eval::Local::valid_in`).

use crate::compile::{Bound, Op, Program, SoftKeyData};
use crate::eval::Evaluator;
use crate::eval::prims::{CUBIC_LIP_TIMES_R, WYVILL_LIP_TIMES_R};
use crate::scene::{BlendMode, BlendOp, Falloff};
use glam::DVec3;
use std::sync::Arc;

/// A pruned program and whether its values are only locally valid bounds.
#[derive(Clone, Debug)]
pub struct Pruned {
    pub prog: Program,
    pub local: bool,
    /// The root's value at the ball's centre.
    pub center_value: f64,
    /// Per node of `prog`, its index in the program pruned from.
    pub origin: Vec<u32>,
    /// How far node values may move with the program still exact in the ball
    /// (`Shape::slack`); a grid's blocks hold the least over their chain of parents.
    pub slack: f64,
    /// `Shape::clean`, `Shape::tight`, `Shape::unclean` and `Shape::kept_slack`.
    pub clean: f64,
    pub tight: Vec<(u32, f64)>,
    pub unclean: Vec<u32>,
    pub kept_slack: f64,
}

impl Pruned {
    /// `prog` used as it is, its nodes being `origin`: nothing pruned for a ball, so nothing
    /// proven about edits (no slack or margins to use up).
    pub fn whole(prog: Program, origin: Vec<u32>) -> Pruned {
        Pruned {
            prog,
            local: false,
            center_value: f64::NAN,
            origin,
            slack: f64::INFINITY,
            clean: f64::INFINITY,
            tight: Vec::new(),
            unclean: Vec::new(),
            kept_slack: f64::INFINITY,
        }
    }

    /// The program's identity among programs pruned from one scene, once `origin` holds
    /// scene indices: the kept nodes name the tree (each node's parent is its nearest kept
    /// ancestor, its ops are the scene's), and soft objects may have lost keys, so their
    /// subsets are part of it.
    pub fn key(&self) -> Vec<u32> {
        key_of(&self.origin, self.prog.code.iter().map(|ins| &*ins.op))
    }
}

/// `Pruned::key` of the nodes `origin` (scene indices) with these ops.
fn key_of<'a>(origin: &[u32], ops: impl Iterator<Item = &'a Op>) -> Vec<u32> {
    let mut key = origin.to_vec();
    for op in ops {
        if let Op::SoftObjects { keys, .. } = op {
            let h = crate::compile::wgsl::hash(&format!("{keys:?}"));
            key.extend([u32::MAX, h as u32, (h >> 32) as u32]);
        }
    }
    key
}

/// Where each node's subtree ends in `prog` (preorder): node `i`'s descendants are the
/// nodes `i + 1 .. ends[i]`.
pub fn subtree_ends(prog: &Program) -> Vec<u32> {
    let mut ends: Vec<u32> = (1..=prog.len() as u32).collect();
    for i in (0..prog.len()).rev() {
        if let Some(&last) = prog.kids(i).last() {
            ends[i] = ends[last as usize];
        }
    }
    ends
}

/// The program that `Pruned::key` names: `scene` restricted to the nodes `kept` (scene
/// indices in preorder, as `Pruned::origin` holds them), each node's parent its nearest kept
/// ancestor, with the scene's ops. It equals the pruned program wherever pruning changed no
/// op (it does so only for soft objects that lost keys), so cells need not hold their
/// programs: the octree rebuilds one when a cell's children are built.
pub fn restrict(scene: &Program, ends: &[u32], kept: &[u32]) -> Program {
    let n = kept.len();
    let mut parent = vec![u32::MAX; n];
    let mut count = vec![0u32; n];
    let mut open: Vec<u32> = Vec::new();
    for (j, &s) in kept.iter().enumerate() {
        while let Some(&top) = open.last() {
            if s < ends[kept[top as usize] as usize] {
                break;
            }
            open.pop();
        }
        if let Some(&top) = open.last() {
            parent[j] = top;
            count[top as usize] += 1;
        }
        open.push(j as u32);
    }
    let mut start = Vec::with_capacity(n);
    let mut total = 0u32;
    for &c in &count {
        start.push(total);
        total += c;
    }
    let mut children = vec![0u32; total as usize];
    let mut fill = start.clone();
    for (j, &p) in parent.iter().enumerate() {
        if p != u32::MAX {
            children[fill[p as usize] as usize] = j as u32;
            fill[p as usize] += 1;
        }
    }
    let code = kept
        .iter()
        .enumerate()
        .map(|(j, &s)| {
            let mut ins = scene.code[s as usize].clone();
            ins.kids = (start[j], start[j] + count[j]);
            ins
        })
        .collect();
    assemble(code, children, scene.n_points)
}

/// A pruned program of these nodes (preorder) and children: the domain operations are the
/// nodes whose children see another point.
fn assemble(code: Vec<crate::compile::Instr>, children: Vec<u32>, n_points: usize) -> Program {
    let domain = (0..code.len() as u32)
        .filter(|&i| code[i as usize].pt_in != code[i as usize].pt_out)
        .collect();
    Program {
        nodes: Vec::new(),
        code,
        children,
        n_points,
        domain,
    }
}

/// The work one evaluation of `prog` costs, in node evaluations (soft-object keys count one
/// each): what pruning is trying to shrink.
pub fn cost(prog: &Program) -> usize {
    prog.code.iter().map(|n| op_cost(&n.op)).sum()
}

fn op_cost(op: &Op) -> usize {
    match op {
        Op::SoftObjects { keys, .. } => keys.len().max(1),
        _ => 1,
    }
}

/// Lipschitz constant of the map from a node's input point to its children's input point;
/// infinite where the map has none usable here (bends, twists, tapers, repetitions).
fn point_lipschitz(op: &Op) -> f64 {
    match op {
        Op::Transform { inv_s, .. } => *inv_s,
        Op::Translate { .. } | Op::Mirror { .. } => 1.0,
        Op::Linear { inv, .. } => {
            // Frobenius norm >= spectral norm.
            (inv.x_axis.length_squared()
                + inv.y_axis.length_squared()
                + inv.z_axis.length_squared())
            .sqrt()
        }
        Op::Taper { .. } | Op::Twist { .. } | Op::Bend { .. } | Op::Repeat { .. } => f64::INFINITY,
        _ => 1.0,
    }
}

/// A union or smooth union whose value moves no farther than its children's: the spine
/// of a value edit's objects (`cells::edited_objects`) is made of these.
pub fn spine_union(op: &Op) -> bool {
    match op {
        Op::Union => true,
        Op::Blend {
            op: BlendOp::Union,
            mode: BlendMode::Polynomial | BlendMode::Exponential,
            inv_lip,
            ..
        } => *inv_lip > 0.0 && *inv_lip <= 1.0,
        _ => false,
    }
}

/// Clean dropped children a pruning names with their margins (`Shape::tight`): an edit
/// inside one of them may use its own margin, not the least of all.
pub const TIGHT: usize = 4;

/// Where scaling a child's value by a positive factor changes neither the zero set nor the
/// validity of the parent's bound.
fn passes_scale(op: &Op) -> bool {
    matches!(
        op,
        Op::Union
            | Op::Intersection
            | Op::Difference
            | Op::Complement
            | Op::Transform { .. }
            | Op::Translate { .. }
    )
}

/// How far above the running minimum a smooth union's operand must lie to leave it unchanged
/// (`None`: pseudonorm, whose operand must also lie above the radius).
fn blend_reach(mode: BlendMode, r: f64) -> f64 {
    match mode {
        BlendMode::Polynomial => r,
        BlendMode::Exponential => 30.0 * r,
        BlendMode::Pseudonorm => 0.0,
    }
}

#[derive(Copy, Clone)]
struct Iv {
    lo: f64,
    hi: f64,
}

impl Iv {
    fn neg(self) -> Iv {
        Iv {
            lo: -self.hi,
            hi: -self.lo,
        }
    }
}

/// A pruned program before its nodes are copied out of the program it was pruned from: the
/// octree builds a tape from it, and most of its cells never need the program itself
/// (copying it meant an atomic reference count per node, which both threads contended for).
pub struct Shape {
    /// Per node (preorder), its index in the program pruned from.
    pub origin: Vec<u32>,
    /// Per node, its range of `children`.
    pub kids: Vec<(u32, u32)>,
    /// Indices of nodes of the shape.
    pub children: Vec<u32>,
    /// Soft-object nodes whose keys were pruned: (node of the shape, its new op).
    pub soft: Vec<(u32, Arc<Op>)>,
    pub local: bool,
    /// The root's value at the ball's centre.
    pub center_value: f64,
    /// A value edit that moves no node's value by more than this anywhere (and leaves the
    /// tree and the union-like nodes' ops as they are) leaves the pruned program exact in
    /// the ball: every dropped child stays above its threshold, every threshold moves at
    /// most its sensitivity times as far (`kid_sensitivity`), and no condition that lowered
    /// one fails. 0 where it cannot say (soft objects that lost keys, intersections and
    /// differences that dropped children).
    pub slack: f64,
    /// A value edit inside a dropped child of a union-like node that is *clean* (`unclean`
    /// does not name it) and moves its values by less than its margin leaves the program
    /// exact in the ball, whatever the slack: the node's value is that of its other children
    /// on the whole ball, and no threshold is set by a bound of the child's, while it moves
    /// by less (`thresholds`); nothing outside the child changes. `tight`: the [`TIGHT`]
    /// clean children of least margin (program nodes of the program pruned from) with their
    /// margins; `clean`: the least margin of the others. `unclean`: the dropped children
    /// that are not clean.
    pub clean: f64,
    pub tight: Vec<(u32, f64)>,
    pub unclean: Vec<u32>,
    /// As `slack`, for value edits that move only kept nodes (every edited object is kept
    /// whole): a dropped child's bound then stays, and only its threshold moves.
    pub kept_slack: f64,
}

impl Shape {
    pub fn len(&self) -> usize {
        self.origin.len()
    }

    pub fn is_empty(&self) -> bool {
        self.origin.is_empty()
    }

    pub fn kids(&self, i: usize) -> &[u32] {
        let (a, b) = self.kids[i];
        &self.children[a as usize..b as usize]
    }

    /// The op of node `i`, `src` being the program pruned from.
    pub fn op<'a>(&'a self, src: &'a Program, i: usize) -> &'a Arc<Op> {
        self.soft
            .iter()
            .find(|(j, _)| *j as usize == i)
            .map_or(&src.code[self.origin[i] as usize].op, |(_, op)| op)
    }

    /// What one evaluation costs (see `cost`).
    pub fn cost(&self, src: &Program) -> usize {
        (0..self.len()).map(|i| op_cost(self.op(src, i))).sum()
    }

    /// `Pruned::key` of the program, its `origin` mapped to the scene's indices by
    /// `scene_index` (the program pruned from's own `origin`).
    pub fn key(&self, src: &Program, scene_index: &[u32]) -> Vec<u32> {
        let origin: Vec<u32> = self
            .origin
            .iter()
            .map(|&o| scene_index[o as usize])
            .collect();
        key_of(&origin, (0..self.len()).map(|i| &**self.op(src, i)))
    }

    /// Whether pruning replaced an op (soft objects that lost keys): then `restrict` does
    /// not rebuild the program.
    pub fn altered(&self) -> bool {
        !self.soft.is_empty()
    }

    /// The program, its nodes copied out of `src`.
    pub fn program(&self, src: &Program) -> Program {
        let code = (0..self.len())
            .map(|i| {
                let mut ins = src.code[self.origin[i] as usize].clone();
                ins.kids = self.kids[i];
                ins.op = self.op(src, i).clone();
                ins
            })
            .collect();
        assemble(code, self.children.clone(), src.n_points)
    }
}

/// Prunes `prog` for the ball (`center`, `radius`).
pub fn prune(prog: &Program, center: DVec3, radius: f64, local: bool) -> Pruned {
    let shape = prune_shape(prog, center, radius, local);
    Pruned {
        prog: shape.program(prog),
        local: shape.local,
        center_value: shape.center_value,
        origin: shape.origin,
        slack: shape.slack,
        clean: shape.clean,
        tight: shape.tight,
        unclean: shape.unclean,
        kept_slack: shape.kept_slack,
    }
}

/// As `prune_shape`, without the margins (`prune_for_lookups`).
pub fn prune_shape_for_lookups(prog: &Program, center: DVec3, radius: f64, local: bool) -> Shape {
    at_centre(prog, center, |values| {
        prune_for_lookups(prog, values, radius, local)
    })
}

/// As `prune`, without copying the program out.
pub fn prune_shape(prog: &Program, center: DVec3, radius: f64, local: bool) -> Shape {
    at_centre(prog, center, |values| {
        prune_valued(prog, values, radius, local)
    })
}

/// `f` of every node's value at `center` and the point slots there, evaluated with this
/// thread's working vectors.
fn at_centre<R>(
    prog: &Program,
    center: DVec3,
    f: impl FnOnce((&[f64], &dyn Fn(u32) -> DVec3)) -> R,
) -> R {
    thread_local! {
        static SCRATCH: std::cell::Cell<(Vec<DVec3>, Vec<f64>)> = Default::default();
    }
    let mut ev = Evaluator::with_scratch(prog, SCRATCH.take());
    ev.eval(center);
    let out = f((ev.node_values(), &|k| ev.point(k)));
    SCRATCH.set(ev.into_scratch());
    out
}

/// What an edit may move, for `prune_shape_robust`: per node of the program pruned, whether
/// it is an edited object's root or an ancestor of one (or of an edited blend, or one
/// itself), whether it lies inside an edited object, and whether it is an edited blend; how
/// far their values move down (and, tried first, as far up), and how far the blends'
/// radii may grow or shrink.
pub struct Moves<'a> {
    pub moved: &'a [bool],
    pub inside: &'a [bool],
    pub blends: &'a [bool],
    pub s: f64,
    pub grow: f64,
    /// Where the proof for the exact pruning fails both ways: give the pruning widened both
    /// ways instead, exact for the values now as for any in its intervals, and proven for
    /// the same reach (a continuous edit's step, whose next steps then keep the block). On
    /// the molecule's drags, for split blocks too: restricted to leaves, the split blocks
    /// above them were pruned again at every step, and a step took twice as long.
    pub wide: bool,
}

/// As `prune_shape`, and whether the pruning stays the same for an edit of `moves`: the
/// values of its `moved` nodes lowered by up to `s` and raised by up to `up` anywhere in the
/// ball (a rise only as far up the tree as it reaches, `rise_reaches`), those `inside` moved
/// by up to `s` either way, and the blends' radii by up to `grow`, all other values as they
/// are. It does where pruning with those intervals widened, and the radii grown, drops the
/// same children: the rules are monotone (narrower intervals and smaller radii drop as much
/// or more, since thresholds only fall), and a pruning is exact for any values its
/// intervals hold. Then `Some` of (`s`, `up`) and the widened pruning's own slack, which any
/// edit may use on top (`cells::Hot`): `up` is `s` where that holds, else 0. With
/// `moves.wide`, where it fails both ways, the widened pruning itself comes back instead,
/// proven both ways (it is exact now too, the values now lying in its intervals).
///
/// A rise raises the thresholds of everything it bounds: on the molecule, 8 edits' worth of
/// raising, widened all the way up the tree, kept a fifth of the blocks; of lowering almost
/// all. Where the proof both ways fails, the one for lowering often holds.
pub fn prune_shape_robust(
    prog: &Program,
    center: DVec3,
    radius: f64,
    moves: &Moves<'_>,
) -> (Shape, Option<(f64, f64, f64)>) {
    let Moves {
        moved,
        inside,
        blends,
        s,
        grow,
        wide,
    } = *moves;
    at_centre(prog, center, |values| {
        let shape = prune_with(prog, values, radius, false, (None, None), false);
        let grown = |i: usize| if blends[i] { grow } else { 0.0 };
        let rising = rise_reaches(prog, values.0, (moved, &grown));
        let widened = |up: f64| {
            let widen = |i: usize| match (moved[i], inside[i]) {
                (_, true) => (s, s),
                (true, _) => (s, if rising[i] { up } else { 0.0 }),
                _ => (0.0, 0.0),
            };
            prune_with(
                prog,
                values,
                radius,
                false,
                (Some(&widen), Some(&grown)),
                false,
            )
        };
        if shape.altered() {
            return (shape, None);
        }
        // Either way, else (`wide`) the widened pruning itself, else lowered only (`up` 0).
        let both = widened(s);
        if !both.altered() && both.origin == shape.origin {
            let slack = both.slack;
            return (shape, Some((s, s, slack)));
        }
        if wide && !both.altered() {
            let slack = both.slack;
            return (both, Some((s, s, slack)));
        }
        let down = widened(0.0);
        let proof =
            (!down.altered() && down.origin == shape.origin).then_some((s, 0.0, down.slack));
        (shape, proof)
    })
}

/// Per node of `moved` (edited objects' roots and their ancestors, all nonexpansive unions
/// on the spine), whether raising the objects' values can change its value at the ball's
/// centre, `vals` being the values there. A smooth union's operand at least the blend's
/// reach above the running minimum leaves it unchanged however far it rises (a hard union's
/// at or above another operand), and then so are the nodes above: their intervals (the
/// centre's value, widened by the Lipschitz bound) stay as they are.
fn rise_reaches(
    prog: &Program,
    vals: &[f64],
    (moved, grow): (&[bool], &dyn Fn(usize) -> f64),
) -> Vec<bool> {
    let mut rises = vec![false; prog.len()];
    for i in (0..prog.len()).rev() {
        if !moved[i] {
            continue;
        }
        let kids = prog.kids(i);
        if !kids.iter().any(|&k| moved[k as usize]) {
            rises[i] = true;
            continue;
        }
        let reach = match &*prog.code[i].op {
            Op::Union => 0.0,
            Op::Blend {
                r,
                mode: mode @ (BlendMode::Polynomial | BlendMode::Exponential),
                op: BlendOp::Union,
                ..
            } => blend_reach(*mode, *r + grow(i)),
            // No rule: as if it reached.
            _ => f64::NEG_INFINITY,
        };
        let v = |j: usize| vals[kids[j] as usize];
        rises[i] = (0..kids.len()).any(|j| {
            if !rises[kids[j] as usize] {
                return false;
            }
            // The least operand before it (the first: the second's, acc_1 = smin(c_0, c_1)).
            let below = match j {
                0 if kids.len() > 1 => v(1),
                0 => f64::INFINITY,
                _ => (0..j).map(v).fold(f64::INFINITY, f64::min),
            };
            let below = match &*prog.code[i].op {
                // Commutative: every other operand.
                Op::Union => (0..kids.len())
                    .filter(|&o| o != j)
                    .map(v)
                    .fold(f64::INFINITY, f64::min),
                _ => below,
            };
            v(j) < below + reach || v(j).is_nan()
        });
    }
    rises
}

/// As `prune_shape`, given every node's value at the ball's centre and the point slots there
/// (a soft-object node's point is read): the octree has them from the parent's tape.
pub fn prune_valued(
    prog: &Program,
    (vals, point): (&[f64], &dyn Fn(u32) -> DVec3),
    radius: f64,
    local: bool,
) -> Shape {
    prune_with(prog, (vals, point), radius, local, (None, None), false)
}

/// As `prune_valued`, for a program that only serves lookups: the same nodes, without the
/// margins a value edit reads (`Shape::slack`, `kept_slack` and `clean` are 0, `tight` and
/// `unclean` empty). The render octree prunes thousands of cells and needs nothing else;
/// the margins were a fifth of its pruning.
pub fn prune_for_lookups(
    prog: &Program,
    (vals, point): (&[f64], &dyn Fn(u32) -> DVec3),
    radius: f64,
    local: bool,
) -> Shape {
    prune_with(prog, (vals, point), radius, local, (None, None), true)
}

/// Per node, how far its interval is widened (down, up).
type Widen<'a> = &'a dyn Fn(usize) -> (f64, f64);
/// Per node, how far a blend's radius is grown.
type Grow<'a> = &'a dyn Fn(usize) -> f64;

/// `prune_valued`, each node's interval widened by `widen` (down, up), and each blend's
/// radius grown by `grow` where given; `lean`: without the edit margins
/// (`prune_for_lookups`).
fn prune_with(
    prog: &Program,
    (vals, point): (&[f64], &dyn Fn(u32) -> DVec3),
    radius: f64,
    local: bool,
    (widen, grow): (Option<Widen<'_>>, Option<Grow<'_>>),
    lean: bool,
) -> Shape {
    let grown = |i: usize| grow.map_or(0.0, |g| g(i));
    thread_local! {
        static SCRATCH: std::cell::Cell<Scratch> = Default::default();
    }
    let mut sc = SCRATCH.take();
    let n = prog.code.len();
    // Point-map Lipschitz factor and spine flag, set top-down for the children of each node
    // visited (preorder: parents first), so a pruned subtree costs nothing.
    let mut m = reset(&mut sc.m, n, 1.0f64);
    let mut spine = reset(&mut sc.spine, n, false);
    spine[0] = true;
    if prog.code[0].warned {
        m[0] = f64::INFINITY;
    }
    let interval = |m: &[f64], i: usize| {
        let w = m[i] * radius;
        let (down, up) = widen.map_or((0.0, 0.0), |f| f(i));
        let v = vals[i];
        if w.is_finite() && v.is_finite() {
            Iv {
                lo: v - w - down,
                hi: v + w + up,
            }
        } else {
            Iv {
                lo: f64::NEG_INFINITY,
                hi: f64::INFINITY,
            }
        }
    };
    let mut b = Builder {
        src: prog,
        out: Shape {
            origin: reset(&mut sc.origin, 0, 0),
            kids: reset(&mut sc.kids, 0, (0, 0)),
            children: reset(&mut sc.children, 0, 0),
            soft: Vec::new(),
            local: false,
            center_value: vals[0],
            slack: f64::INFINITY,
            clean: f64::INFINITY,
            tight: Vec::new(),
            unclean: Vec::new(),
            kept_slack: f64::INFINITY,
        },
        kept: reset(&mut sc.kept, n, (0, 0)),
        kept_flat: reset(&mut sc.kept_flat, 0, 0),
        soft: Vec::new(),
    };
    // Scratch for `thresholds`, reused across nodes.
    let (mut scratch, mut clean) = (
        std::mem::take(&mut sc.min_hi),
        std::mem::take(&mut sc.clean),
    );
    // The clean dropped children, with their margins.
    let mut cleans = reset(&mut sc.cleans, 0, (0, 0.0));
    // Relevance thresholds (top-down): a node's value matters to the root only where it is
    // below t[i]; a child whose interval lies above its threshold is replaced by +inf, which
    // every union-like operation ignores.
    let mut t = reset(&mut sc.t, n, f64::INFINITY);
    // Per node, how far its threshold moves per unit that node values move (`slack`).
    let mut g = reset(&mut sc.g, n, 0.0f64);
    let (mut slack, mut kept_slack) = (f64::INFINITY, f64::INFINITY);
    // Only nodes under kept children are visited: a pruned subtree costs nothing more.
    let mut live = reset(&mut sc.live, n, false);
    live[0] = true;
    // Nodes reached from the root through nonexpansive unions only (`spine_union`).
    let mut spine_u = reset(&mut sc.spine_u, n, false);
    spine_u[0] = true;
    for i in 0..n {
        if !live[i] {
            continue;
        }
        let kids = prog.kids(i);
        let op = &prog.code[i].op;
        let f = m[i] * point_lipschitz(op);
        let s = spine[i] && passes_scale(op);
        for &k in kids {
            let k = k as usize;
            m[k] = if prog.code[k].warned {
                f64::INFINITY
            } else {
                f
            };
            spine[k] = s;
        }
        let iv = |i: usize| interval(&m, i);
        let (union_like, taken) = thresholds(
            (op, grown(i)),
            kids,
            (t[i], &iv),
            &mut t,
            (&mut scratch, (!lean).then_some(&mut clean)),
        );
        let mut gk = 0.0;
        if !lean {
            gk = kid_sensitivity(op, g[i]);
            let su = spine_u[i] && spine_union(op);
            for &k in kids {
                g[k as usize] = gk;
                spine_u[k as usize] = su;
            }
            // A child's bound moves one unit, its threshold `gk`.
            slack = slack.min(taken / (1.0 + gk));
            kept_slack = kept_slack.min(taken / (1.0 + gk));
        }
        if kids.len() > 1 {
            let start = b.kept_flat.len();
            if union_like {
                for (j, &k) in kids.iter().enumerate() {
                    let lo = iv(k as usize).lo;
                    if lo <= t[k as usize] {
                        b.kept_flat.push(k);
                    } else if !lean {
                        slack = slack.min((lo - t[k as usize]) / (1.0 + gk));
                        // A child of the spine dropped stays where the edited objects are
                        // kept: its own values stay, only its threshold moves.
                        let moves = if spine_u[i] { gk } else { 1.0 + gk };
                        kept_slack = kept_slack.min((lo - t[k as usize]) / moves);
                        // Dropped: clean, or an edit inside it needs the slack.
                        match clean[j].min(lo - t[k as usize]) {
                            m if m > 0.0 => cleans.push((k, m)),
                            _ => b.out.unclean.push(k),
                        }
                    }
                }
                if b.kept_flat.len() == start {
                    // Irrelevant everywhere in the ball: any one child is as good.
                    b.kept_flat.push(kids[0]);
                    b.out.unclean.retain(|&u| u != kids[0]);
                    cleans.retain(|&(u, _)| u != kids[0]);
                }
            } else {
                let kept = keep_children(op, kids, &iv);
                if kept.len() < kids.len() {
                    (slack, kept_slack) = (0.0, 0.0);
                    b.out
                        .unclean
                        .extend(kids.iter().filter(|k| !kept.contains(k)));
                }
                b.kept_flat.extend(kept);
            }
            b.kept[i] = (start as u32, b.kept_flat.len() as u32);
            for &k in &b.kept_flat[start..] {
                live[k as usize] = true;
            }
        } else {
            for &k in kids {
                live[k as usize] = true;
            }
        }
        if let Op::SoftObjects { .. } = &*prog.code[i].op {
            let q = point(prog.code[i].pt_in);
            if let Some(op) = prune_keys(&prog.code[i].op, q, m[i] * radius, local && spine[i]) {
                b.soft.push((i, op));
                (slack, kept_slack) = (0.0, 0.0);
            }
        }
    }
    b.build(0);
    (b.out.slack, b.out.kept_slack) = (slack, kept_slack);
    if lean {
        // Margins not worked out promise nothing (`slack` and `kept_slack` never left +inf).
        (b.out.slack, b.out.kept_slack, b.out.clean) = (0.0, 0.0, 0.0);
    }
    // The tightest clean children by name, the others by their least margin.
    if cleans.len() > TIGHT {
        cleans.select_nth_unstable_by(TIGHT, |a, b| a.1.total_cmp(&b.1));
        b.out.clean = cleans[TIGHT..]
            .iter()
            .map(|c| c.1)
            .fold(f64::INFINITY, f64::min);
        cleans.truncate(TIGHT);
    }
    b.out.tight = cleans.clone();
    // The shape in vectors of its size; the scratch back for the next pruning.
    let mut out = b.out;
    let (origin, kids, children) = (
        out.origin.to_vec(),
        out.kids.to_vec(),
        out.children.to_vec(),
    );
    sc.origin = std::mem::replace(&mut out.origin, origin);
    sc.kids = std::mem::replace(&mut out.kids, kids);
    sc.children = std::mem::replace(&mut out.children, children);
    (sc.kept, sc.kept_flat) = (b.kept, b.kept_flat);
    (sc.m, sc.spine, sc.t, sc.g, sc.live, sc.spine_u) = (m, spine, t, g, live, spine_u);
    (sc.min_hi, sc.clean, sc.cleans) = (scratch, clean, cleans);
    SCRATCH.set(sc);
    out
}

/// `prune_valued`'s working vectors, kept per thread: a grid's thousands of prunings
/// allocated (and faulted in) their own before.
#[derive(Default)]
struct Scratch {
    m: Vec<f64>,
    spine: Vec<bool>,
    t: Vec<f64>,
    g: Vec<f64>,
    live: Vec<bool>,
    spine_u: Vec<bool>,
    kept: Vec<(u32, u32)>,
    kept_flat: Vec<u32>,
    origin: Vec<u32>,
    kids: Vec<(u32, u32)>,
    children: Vec<u32>,
    min_hi: Vec<f64>,
    clean: Vec<f64>,
    cleans: Vec<(u32, f64)>,
}

/// `v` emptied, then `n` times `x`: taken out of the scratch.
fn reset<T: Clone>(v: &mut Vec<T>, n: usize, x: T) -> Vec<T> {
    let mut out = std::mem::take(v);
    out.clear();
    out.resize(n, x);
    out
}

/// How far the children's thresholds (`thresholds`) move per unit that node values move,
/// given that node `op`'s moves `gi` per unit: a union-like node's children take the least
/// of its threshold (over its scale) and bounds of siblings' values (which move at most one
/// unit); a similarity's, its threshold over the scale; an offset's or a translation's, its
/// own. Other nodes set none (their children keep +inf).
fn kid_sensitivity(op: &Op, gi: f64) -> f64 {
    match op {
        Op::Union => gi.max(1.0),
        Op::Blend { inv_lip, .. } if *inv_lip > 0.0 => (gi / inv_lip).max(1.0),
        Op::Transform { s, .. } => gi / s,
        _ => gi,
    }
}

/// Sets the children's relevance thresholds from node `i`'s (`ti`); true where the node is
/// a union or a polynomial or exponential smooth union, whose children go when their
/// intervals lie above their thresholds.
///
/// For a smooth union N = smin(a, b) of reach R (N = b where a >= b + R; smin is monotone
/// in both operands), raising `a` only where a >= T_a leaves N unchanged or at least T_N
/// (so the root unchanged) for T_a = b's upper bound + R, or T_N + R (where b > a - R,
/// N >= smin(a, a - R) = a - R), or T_N itself where b >= T_N + R or b >= a + R in the
/// whole ball (there N = a exactly). Each argument holds pointwise, so the least applies. A
/// hard union is the case R = 0.
///
/// Also returns the least slack of the conditions that lowered a threshold (how far their
/// sides may move before one fails; +inf if none did): a value edit must keep them, or the
/// thresholds below would jump (`Shape::slack`).
fn thresholds(
    (op, grow): (&Op, f64),
    kids: &[u32],
    (ti, iv): (f64, &impl Fn(usize) -> Iv),
    t: &mut [f64],
    (min_hi_before, mut clean): (&mut Vec<f64>, Option<&mut Vec<f64>>),
) -> (bool, f64) {
    if let Some(c) = clean.as_deref_mut() {
        c.clear();
        c.resize(kids.len(), f64::NEG_INFINITY);
    }
    let (reach, scale) = match op {
        Op::Union => (0.0, 1.0),
        Op::Blend {
            r,
            mode: mode @ (BlendMode::Polynomial | BlendMode::Exponential),
            op: BlendOp::Union,
            inv_lip,
            ..
        } if *inv_lip > 0.0 => (blend_reach(*mode, *r + grow), *inv_lip),
        Op::Transform { s, .. } => {
            set_all(kids, ti / s, t);
            return (false, f64::INFINITY);
        }
        Op::Translate { .. } | Op::Mirror { .. } => {
            set_all(kids, ti, t);
            return (false, f64::INFINITY);
        }
        Op::Offset { d } => {
            set_all(kids, ti + d, t);
            return (false, f64::INFINITY);
        }
        _ => return (false, f64::INFINITY),
    };
    let tn = ti / scale;
    if matches!(op, Op::Union) {
        // Commutative: every other child bounds the minimum.
        let (mut h, mut arg) = ([f64::INFINITY; 3], [usize::MAX; 2]);
        for (j, &k) in kids.iter().enumerate() {
            let x = iv(k as usize).hi;
            if x < h[0] {
                (h, arg) = ([x, h[0], h[1]], [j, arg[0]]);
            } else if x < h[1] {
                (h, arg) = ([h[0], x, h[1]], [arg[0], j]);
            } else if x < h[2] {
                h[2] = x;
            }
        }
        for (j, &k) in kids.iter().enumerate() {
            let other = if j == arg[0] { h[1] } else { h[0] };
            t[k as usize] = tn.min(other);
            // Clean (`Shape::clean`): above the others' least upper bound (g1) on the whole
            // ball, the child never gives the minimum; and its upper bound is no other
            // child's `other` while it stays above the second least of theirs (g2).
            let (g1, g2) = match j {
                _ if j == arg[0] => (h[1], h[2]),
                _ if j == arg[1] => (h[0], h[2]),
                _ => (h[0], h[1]),
            };
            let x = iv(k as usize);
            if let Some(c) = clean.as_deref_mut() {
                c[j] = (x.lo - g1).min(x.hi - tn.min(g2));
            }
        }
        return (true, f64::INFINITY);
    }
    // A left fold acc_k = smin(acc_{k-1}, c_k); acc_0 = c_0, acc_{n-1} = N / scale.
    let far = reach;
    let mut t_acc = tn;
    let mut taken = f64::INFINITY;
    min_hi_before.clear();
    let mut m = f64::INFINITY;
    for &k in kids {
        min_hi_before.push(m);
        m = m.min(iv(k as usize).hi);
    }
    for j in (1..kids.len()).rev() {
        let c = iv(kids[j] as usize);
        let first = iv(kids[0] as usize);
        let mut tc = (min_hi_before[j] + reach).min(t_acc + far);
        if j == 1 {
            // Clean (`Shape::clean`) for the first child: acc_1 = c exactly on the whole
            // ball, and its upper bound (min_hi_before[1]) sets no threshold: the one below
            // passes through.
            if let Some(cl) = clean.as_deref_mut() {
                cl[0] = (first.lo - c.hi - reach).min(tc - t_acc);
            }
        }
        // acc_{j-1} >= c + R on the whole ball: acc_j = c exactly.
        if j == 1 && (first.lo >= t_acc + far || first.lo >= c.hi + reach) && t_acc < tc {
            tc = t_acc;
            taken = taken.min((first.lo - t_acc - far).max(first.lo - c.hi - reach));
        }
        t[kids[j] as usize] = tc;
        let mut next = (c.hi + reach).min(t_acc + far);
        // Clean for c: acc_j = acc_{j-1} exactly on the whole ball, and the threshold below
        // passes through, set by no bound of c's. Its upper bound is then no least one
        // before a later child (it lies above min_hi_before[j]).
        if let Some(cl) = clean.as_deref_mut() {
            cl[j] = (c.lo - min_hi_before[j] - reach).min(next - t_acc);
        }
        // c >= acc_{j-1} + R on the whole ball (acc_{j-1} <= the least upper bound before
        // it): acc_j = acc_{j-1} exactly, so its threshold passes through unchanged. Without
        // this a chain of blends raised the threshold by R per level (the molecule).
        if (c.lo >= t_acc + far || c.lo >= min_hi_before[j] + reach) && t_acc < next {
            next = t_acc;
            taken = taken.min((c.lo - t_acc - far).max(c.lo - min_hi_before[j] - reach));
        }
        t_acc = next;
    }
    t[kids[0] as usize] = t_acc;
    (true, taken)
}

fn set_all(kids: &[u32], v: f64, t: &mut [f64]) {
    for &k in kids {
        t[k as usize] = v;
    }
}

/// The children of an n-ary node that may change its value somewhere in the ball, for the
/// operations `thresholds` does not cover (intersections, differences, pseudonorm blends and
/// smooth intersections and differences): sibling comparisons only.
fn keep_children(op: &Op, kids: &[u32], iv: &impl Fn(usize) -> Iv) -> Vec<u32> {
    // Everything is a (smooth) union of signed operands: intersection = −union(−a, −b),
    // difference = −union(−a, b). `reach`: how far above the running minimum an operand
    // must lie to be irrelevant; `floor`: the pseudonorm's extra condition.
    let (first_sign, rest_sign, reach, floor, commutes) = match op {
        Op::Intersection => (-1.0, -1.0, 0.0, f64::NEG_INFINITY, true),
        Op::Difference => (-1.0, 1.0, 0.0, f64::NEG_INFINITY, false),
        Op::Blend { r, mode, op, .. } => {
            let floor = if *mode == BlendMode::Pseudonorm {
                *r
            } else {
                f64::NEG_INFINITY
            };
            let reach = blend_reach(*mode, *r);
            match op {
                BlendOp::Union => (1.0, 1.0, reach, floor, false),
                BlendOp::Intersection => (-1.0, -1.0, reach, floor, false),
                BlendOp::Difference => (-1.0, 1.0, reach, floor, false),
            }
        }
        _ => return kids.to_vec(),
    };
    let signed = |k: usize, s: f64| {
        let v = iv(k);
        if s < 0.0 { v.neg() } else { v }
    };
    let irrelevant = |x: Iv, min_hi: f64| x.lo > min_hi + reach && x.lo >= floor;
    if commutes {
        // Hard intersection: any child below the greatest lower bound goes.
        let s = first_sign;
        let min_hi = kids
            .iter()
            .map(|&k| signed(k as usize, s).hi)
            .fold(f64::INFINITY, f64::min);
        let kept: Vec<u32> = kids
            .iter()
            .copied()
            .filter(|&k| !irrelevant(signed(k as usize, s), min_hi))
            .collect();
        return if kept.is_empty() { kids.to_vec() } else { kept };
    }
    // Folds left to right: the running value never exceeds the least upper bound so far.
    let mut kept = vec![kids[0]];
    let mut min_hi = signed(kids[0] as usize, first_sign).hi;
    for &k in &kids[1..] {
        let x = signed(k as usize, rest_sign);
        if irrelevant(x, min_hi) {
            continue;
        }
        // A blend of exactly two operands where the first is irrelevant is the second.
        let first = signed(kept[0] as usize, first_sign);
        if kept.len() == 1 && first_sign == rest_sign && irrelevant(first, x.hi) {
            kept[0] = k;
            min_hi = x.hi;
            continue;
        }
        kept.push(k);
        min_hi = min_hi.min(x.hi);
    }
    kept
}

/// The soft-object keys whose support reaches the ball (centre `q`, radius `w` in the node's
/// space), with the Lipschitz constant and bound of those keys when `local`.
fn prune_keys(op: &Op, q: DVec3, w: f64, local: bool) -> Option<(Op, bool)> {
    let Op::SoftObjects {
        keys,
        threshold,
        falloff,
        inv_lip,
        bound,
    } = op
    else {
        return None;
    };
    if !w.is_finite() {
        return None;
    }
    let near: Vec<SoftKeyData> = keys
        .iter()
        .filter(|k| (k.center - q).length() < k.radius + w)
        .cloned()
        .collect();
    if near.len() == keys.len() && !local {
        return None;
    }
    let (inv_lip, bound) = if local {
        let per_r = match falloff {
            Falloff::Cubic => CUBIC_LIP_TIMES_R,
            Falloff::Wyvill => WYVILL_LIP_TIMES_R,
        };
        let lip: f64 = near.iter().map(|k| k.weight.abs() * per_r / k.radius).sum();
        let b = near
            .iter()
            .filter(|k| k.weight > 0.0)
            .map(|k| Bound {
                center: k.center,
                radius: k.radius,
            })
            .reduce(Bound::merge)
            .unwrap_or(Bound {
                center: q,
                radius: 0.0,
            });
        (if lip > 0.0 { 1.0 / lip } else { 1.0 }, b)
    } else {
        (*inv_lip, *bound)
    };
    let op = Op::SoftObjects {
        keys: Arc::from(near),
        threshold: *threshold,
        falloff: *falloff,
        inv_lip,
        bound,
    };
    Some((op, local))
}

struct Builder<'a> {
    src: &'a Program,
    out: Shape,
    /// Per node, its range of `kept_flat`: the children it keeps (n-ary nodes only).
    kept: Vec<(u32, u32)>,
    kept_flat: Vec<u32>,
    /// Soft-object nodes with pruned keys: (node, replacement op, local constants).
    soft: Vec<(usize, (Op, bool))>,
}

impl Builder<'_> {
    /// Copies node `i` (or the one child it collapses into) and its kept subtree, in
    /// preorder, and returns its new index. Iterative: a chain of a thousand blends nests as
    /// deep.
    fn build(&mut self, i: usize) -> u32 {
        let (root, n, src) = self.emit(i);
        // Per open node: its new index, children so far, children in all, source node.
        let mut open = vec![(root, 0usize, n, src)];
        while let Some(top) = open.last_mut() {
            let (idx, j, n, src) = *top;
            if j == n {
                open.pop();
                continue;
            }
            top.1 += 1;
            let k = self.kid(src, j) as usize;
            let (built, kn, ks) = self.emit(k);
            let a = self.out.kids[idx as usize].0 as usize;
            self.out.children[a + j] = built;
            open.push((built, 0, kn, ks));
        }
        root
    }

    /// Child `j` of node `i` among those it keeps (n-ary nodes keep a range of `kept_flat`,
    /// others all of theirs).
    fn kid(&self, i: usize, j: usize) -> u32 {
        let all = self.src.kids(i);
        if all.len() > 1 {
            self.kept_flat[self.kept[i].0 as usize + j]
        } else {
            all[j]
        }
    }

    /// How many children node `i` keeps.
    fn kept_kids(&self, i: usize) -> usize {
        let all = self.src.kids(i);
        let (from, to) = self.kept[i];
        if all.len() > 1 {
            (to - from) as usize
        } else {
            all.len()
        }
    }

    /// The node `i` is copied as: itself, or the one child an n-ary node that passes its
    /// child's value on collapses into, in turn.
    fn resolve(&self, mut i: usize) -> usize {
        loop {
            let passes = match &*self.src.code[i].op {
                Op::Union | Op::Intersection | Op::Difference => true,
                Op::Blend { inv_lip, .. } => *inv_lip == 1.0,
                _ => false,
            };
            if !(self.src.kids(i).len() > 1 && self.kept_kids(i) == 1 && passes) {
                return i;
            }
            i = self.kid(i, 0) as usize;
        }
    }

    /// Appends the node `i` resolves to, with consecutive slots for its children (filled as
    /// their subtrees are built, which append their own after them): its new index, how
    /// many children it keeps, and the node it resolved to.
    fn emit(&mut self, i: usize) -> (u32, usize, usize) {
        let i = self.resolve(i);
        let idx = self.out.origin.len() as u32;
        if !self.soft.is_empty()
            && let Some(at) = self.soft.iter().position(|(j, _)| *j == i)
        {
            let (op, local) = self.soft.swap_remove(at).1;
            self.out.local |= local;
            self.out.soft.push((idx, Arc::new(op)));
        }
        let n = self.kept_kids(i);
        let a = self.out.children.len();
        self.out.origin.push(i as u32);
        self.out.kids.push((a as u32, (a + n) as u32));
        self.out.children.resize(a + n, 0);
        (idx, n, i)
    }
}

/// A shape with the program it was pruned from: what a tape is built from without copying.
pub struct ShapeOf<'a> {
    pub shape: &'a Shape,
    pub src: &'a Program,
}

impl crate::eval::tape::Source for ShapeOf<'_> {
    fn len(&self) -> usize {
        self.shape.len()
    }
    fn instr(&self, i: usize) -> &crate::compile::Instr {
        &self.src.code[self.shape.origin[i] as usize]
    }
    fn op(&self, i: usize) -> &Arc<Op> {
        self.shape.op(self.src, i)
    }
    fn kids(&self, i: usize) -> &[u32] {
        self.shape.kids(i)
    }
    fn n_points(&self) -> usize {
        self.src.n_points
    }
}
