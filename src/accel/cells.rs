//! A uniform grid of pruned programs for the GPU preview (Barbier et al. 2025): the cube
//! around the scene's bounded part is cut into `side`³ cells, each holding the program
//! pruned (`prune.rs`, exact: no local constants) for a ball around it, so a ray's
//! evaluation in a cell costs only the nodes relevant there. Cells are refined top-down, each
//! from its parent's already small program, and a cell whose program is cheap enough gives
//! it to its whole block. Cells with equal programs share one (hash-consing).
//!
//! The grid is in world space, not per screen tile: it does not depend on the camera, so
//! orbiting re-prunes nothing, and the rays of a workgroup, being neighbours, mostly stand in
//! the same cell.

use super::prune::{Moves, Pruned, Shape, prune, prune_shape, prune_shape_robust};
use crate::compile::{Bound, Op, Program};
use crate::scene::{BlendMode, BlendOp};
use crate::util::WordMap;
use glam::DVec3;
use rayon::prelude::*;
use std::collections::HashMap;
use std::sync::Arc;

/// A cell the surface is far from (see `Cells::far`).
pub const FAR: u32 = u32::MAX;
/// Marks a cell entry of a rebuilt grid (`rebuild`) that names a program of the grid it
/// was rebuilt from, by that grid's id (`Previous::ids`), instead of one of `programs`.
pub const KEPT: u32 = 1 << 31;
/// Cells per side: 2^DEPTH.
pub const DEPTH: u32 = 5;
/// A block whose program costs at most this many node evaluations is not split further.
const LEAF_COST: usize = 4;
/// Pruning balls enclose their cell with this much room (relative to the half-diagonal): the
/// normals' samples around a point of the cell stay inside.
const BALL: f64 = 1.5;
/// The cube's half side over the bounding radius: outside the cube the bounding sphere lies
/// at least this much farther (less one) times its radius, so a ray outside never takes a
/// sphere distance for a hit.
const CUBE: f64 = 1.0625;

/// The grid: cube, cells and their distinct programs.
pub struct Cells {
    /// The bounded part's sphere (outside it, that part is farther than the sphere).
    pub bound: Bound,
    /// The cube's centre and half side (see `cube`).
    pub center: DVec3,
    pub half: f64,
    /// Cells per side.
    pub side: u32,
    /// Per cell (x + side * (y + side * z)), its index into `programs`, or [`FAR`], or (in
    /// a rebuilt grid) [`KEPT`] with the id of a program of the grid it was rebuilt from.
    pub cell: Vec<u32>,
    /// Per far cell, a distance bound at its centre whose magnitude exceeds the cell's
    /// half-diagonal (negative inside): a point p of the cell is at least |value| − |p − c|
    /// from the surface, with no evaluation (Lipschitz 1; zero elsewhere).
    pub far: Vec<f64>,
    /// Per program cell, an upper bound on the scene's value at its centre (+inf in far
    /// cells): a value edit's `patch` proves with it that the edited object stays behind.
    pub upper: Vec<f64>,
    /// Per program cell, how far a value edit may move node values with its program still
    /// exact there (`prune::Shape::slack`, the least over the cell's chain of blocks; 0 in
    /// far cells): `patch` keeps such cells.
    pub slack: Vec<f64>,
    /// The distinct programs, with each node's index in the scene's program (in a rebuilt
    /// grid, the new ones only).
    pub programs: Vec<(Program, Vec<u32>)>,
    /// Per program, its identity (`key`): a rebuild finds the programs it can keep by it.
    pub keys: Vec<Key>,
    /// How the blocks were refined, for the next rebuild.
    pub tree: Node,
    /// Blocks pruned, and blocks a rebuild kept whole (their cells from the grid before).
    pub blocks_pruned: usize,
    pub blocks_kept: usize,
    /// Outside the cube: the scene's unbounded part (its root's unbounded children) when it
    /// has one, with its scene program indices; otherwise the sphere's distance alone.
    pub outside: Option<(Program, Vec<u32>)>,
    /// Wall time of the pruning, in milliseconds.
    pub prune_ms: f64,
}

/// A pruned program's identity: the scene indices of its nodes, and the key subsets of its
/// soft objects (hashed). Programs pruned from one scene with equal keys are equal.
pub type Key = Arc<[u32]>;

/// A block of the grid as a build left it: what a rebuild compares against.
#[derive(Clone)]
pub enum Node {
    /// Farther from the surface than its ball: `v` bounds the scene's value at its centre.
    Far { v: f64 },
    /// One program, `key`, for the whole block.
    Leaf { key: Key, m: Margins },
    /// Refined into eight sub-blocks (in `Geometry::refine`'s order) from the program `key`.
    Split {
        key: Key,
        m: Margins,
        kids: Box<[Node]>,
    },
    /// A sub-block handed to a parallel task, replaced by its result.
    Task(usize),
}

/// What a block's own pruning tells of the edits that keep its program exact
/// (`prune::Shape::slack` and `Shape::clean`, less what edits since have used up; the
/// scene indices of `Shape::unclean`): a rebuild keeps a block without pruning it where its
/// parent's program is as before and the edit moves that program's values by less than the
/// slack, or moves only clean dropped children, by less than `clean` (`Geometry::keep`).
#[derive(Clone)]
pub struct Margins {
    pub slack: f64,
    pub kept_slack: f64,
    pub clean: f64,
    pub tight: Box<[(u32, f64)]>,
    pub unclean: Box<[u32]>,
    /// For a block a rebuild pruned again: edits of the objects edited then that stay
    /// within its reach of the values they had then keep its program exact. A user edits
    /// one object many times over (a drag, typed values, undo), and the slack of a block that
    /// holds it, the least over a thousand dropped spheres, is often below one step.
    pub hot: Option<Box<Hot>>,
}

/// A block's proof for edits of a few objects, or of the radii of a few blends of the spine
/// (`prune::prune_shape_robust`): relative to the scene's program when it was pruned, each
/// object's value may fall by less than `down + slack` and rise by less than `up + slack`,
/// and its inner nodes move by less than `down + slack`; or each blend's radius may move by
/// less than `grow`, and the values it moves by so (`radius_shift`) stay within those
/// bounds. Every other node as it was then. Measured from that program, so an edit and its
/// undo, or a drag back, cost nothing.
#[derive(Clone)]
pub struct Hot {
    pub reference: Arc<Program>,
    /// Objects, or (`grow` > 0) blends.
    pub objects: Box<[u32]>,
    pub down: f64,
    pub up: f64,
    pub slack: f64,
    pub grow: f64,
}

/// How far, in multiples of the edit's own bound, a rebuild proves the blocks it prunes
/// again (`Margins::hot`): the next edits of the same objects, and their undo, keep them.
/// (A second try at 1.5 kept almost none more, at the cost of a third pass.)
const HOT: f64 = 8.0;

/// As `HOT`, for the steps of a continuous edit (a drag): each of its re-pruned blocks gets
/// the widened program itself where the proof for the exact one fails
/// (`prune::Moves::wide`), so a drag re-prunes a block once every so many steps, not at
/// each. Dragging a molecule atom by quarters of its radius (editor bench): the first step
/// 665 ms, the next eleven 83-108 ms; with 8, 69-93 ms but 636 ms again at the tenth; with
/// 32, 80-125 ms and a first step of 930 ms; without wide programs 497 ms, then 140-230,
/// and 540 at the tenth.
const HOT_DRAG: f64 = 16.0;

impl Margins {
    /// After an edit (`edit`: its objects, or its blends; neither where it is not known)
    /// that moved the block's values by at most `d`: an edit of other nodes ends the hot
    /// proof, which knows only its own nodes' moves.
    fn used(self, d: f64, edit: &Edit<'_>) -> Margins {
        let hot = self.hot.filter(|h| d == 0.0 || h.covers(edit));
        Margins {
            slack: self.slack - d,
            kept_slack: self.kept_slack - d,
            clean: self.clean - d,
            tight: self.tight.iter().map(|&(u, m)| (u, m - d)).collect(),
            unclean: self.unclean,
            hot,
        }
    }
}

/// An edit as a hot proof sees it: its objects, or the blends of the spine whose radii it
/// changed (each with how far it moves).
pub struct Edit<'a> {
    objects: &'a [(u32, f64)],
    blends: &'a [(u32, f64)],
}

impl Hot {
    /// Whether the edit changes nothing but the proof's objects (or blends).
    fn covers(&self, edit: &Edit<'_>) -> bool {
        let of = |list: &[(u32, f64)]| {
            !list.is_empty() && list.iter().all(|(x, _)| self.objects.contains(x))
        };
        match self.grow > 0.0 {
            false => edit.blends.is_empty() && of(edit.objects),
            true => edit.objects.is_empty() && of(edit.blends),
        }
    }

    /// Whether the scene `now` (after `edit`) is within the proof's reach.
    fn holds(&self, now: &Program, edit: &Edit<'_>) -> bool {
        if !self.covers(edit) {
            return false;
        }
        if self.grow > 0.0 {
            let mut moved = Vec::with_capacity(self.objects.len());
            for &b in &self.objects {
                let b = b as usize;
                match radius_change(&self.reference.code[b], &now.code[b]) {
                    Some(dr) if dr < self.grow => moved.push((b as u32, dr)),
                    _ => return false,
                }
            }
            let v = radius_shift(now, &moved);
            return v < self.down + self.slack && v < self.up + self.slack;
        }
        self.objects.iter().all(|&x| {
            super::shift::value_shift(&self.reference, now, x as usize).is_some_and(|m| {
                let down = self.down + self.slack;
                m.down < down && m.up < self.up + self.slack && m.most < down
            })
        })
    }
}

impl Node {
    /// Puts the tasks' results in their places.
    fn fill(&mut self, done: &mut [Option<Node>]) {
        match self {
            Node::Task(i) => *self = done[*i].take().unwrap_or(Node::Far { v: f64::NAN }),
            Node::Split { kids, .. } => kids.iter_mut().for_each(|k| k.fill(done)),
            Node::Far { .. } | Node::Leaf { .. } => {}
        }
    }
}

/// What a rebuild reads of the grid before it: its cube and cells, with program ids in the
/// caller's numbering (`KEPT` cells of the rebuilt grid carry them).
#[derive(Clone)]
pub struct Previous {
    pub center: DVec3,
    pub half: f64,
    /// Per cell its program's id, or [`FAR`]; and per far cell its bound.
    pub cell: Vec<u32>,
    pub far: Vec<f64>,
    /// Per cell, `Cells::upper` and `Cells::slack`.
    pub upper: Vec<f64>,
    pub slack: Vec<f64>,
    /// The id of each program the caller still holds, by key.
    pub ids: WordMap<Key, u32>,
}

/// A rebuild's view of the grid before it: cells and programs to keep, which scene nodes
/// the edit changed, and how far it moves any node's value (`edit_shift`; +inf where it
/// cannot say).
struct Reuse<'a> {
    far: &'a [f64],
    upper: &'a [f64],
    ids: &'a WordMap<Key, u32>,
    changed: &'a [bool],
    shift: f64,
    /// How far a block pruned again is proven for further edits of the objects (`Hot`), in
    /// values, and in the edited blends' radii.
    reach: f64,
    grow: f64,
    /// A step of a continuous edit: a block pruned again takes the program widened for the
    /// reach where the exact one has no proof (`prune::Moves::wide`).
    wide: bool,
    /// Only proving (`prepare`): nothing changed, and nothing is used up.
    prepare: bool,
    /// Where it says so, proving stops: every block not reached yet is kept as it is.
    stop: Option<&'a (dyn Fn() -> bool + Sync)>,
    /// The edited blends of the spine, with their radii's change (`spine_radius_edits`),
    /// where the edit is theirs.
    blends: Vec<(u32, f64)>,
    /// The edited objects (`edited_objects`) and how far the edit moves each one's nodes.
    objects: Vec<(u32, f64)>,
    /// The edited scene and its subtrees' ends, to restrict kept programs from (`restrict`).
    scene: &'a Program,
    ends: Vec<u32>,
    /// The edited scene's program, shared by the hot proofs of the blocks pruned again for
    /// an edit of known objects (`Hot::reference`).
    reference: Option<Arc<Program>>,
    /// Whether no key holds soft-object hashes after its nodes.
    plain: bool,
}

impl Reuse<'_> {
    /// The edit as hot proofs see it.
    fn edit(&self) -> Edit<'_> {
        Edit {
            objects: &self.objects,
            blends: &self.blends,
        }
    }

    /// For a block pruned from `parent` for an edit of known objects (or blends) the parent
    /// holds (`prune::prune_shape_robust`): per node of the parent, whether it is an edited
    /// object's root or an ancestor of one (or of an edited blend, or one itself), whether
    /// it lies inside an edited object, and whether it is an edited blend; and the scene's
    /// program, which its hot proof is measured from.
    fn moved(&self, parent: &Pruned) -> Option<(Masks, Arc<Program>)> {
        let reference = self.reference.as_ref()?;
        if !(self.shift > 0.0 && self.shift.is_finite()) {
            return None;
        }
        let ends = &self.ends;
        let edited = match self.objects.is_empty() {
            true => &self.blends,
            false => &self.objects,
        };
        let inside = |o: u32| (self.objects.iter()).any(|&(x, _)| x < o && o < ends[x as usize]);
        let root_or_above = |o: u32| (edited.iter()).any(|&(x, _)| o <= x && x < ends[o as usize]);
        let blend = |o: u32| self.blends.iter().any(|&(b, _)| b == o);
        let map = |f: &dyn Fn(u32) -> bool| parent.origin.iter().map(|&o| f(o)).collect();
        let (moved, inside, blends) = (map(&root_or_above), map(&inside), map(&blend));
        let holds = |x: u32| parent.origin.binary_search(&x).is_ok();
        (edited.iter().any(|&(x, _)| holds(x)))
            .then(|| ((moved, inside, blends), reference.clone()))
    }

    fn unchanged(&self, mut origin: impl Iterator<Item = u32>) -> bool {
        !origin.any(|o| self.changed[o as usize])
    }

    /// Whether the program `key` holds a node of object `x` (keys list nodes in order).
    fn holds(&self, key: &Key, x: u32) -> bool {
        let nodes = match self.plain {
            true => &key[..],
            false => &key[..origin_of(key).count()],
        };
        let at = nodes.partition_point(|&o| o < x);
        at < nodes.len() && nodes[at] < self.ends[x as usize]
    }

    /// Whether a block (program `key`, margins `m`) whose parent's program `parent` (`None`:
    /// the scene's) is as before stays exact for the edit, where the parent's values move by
    /// at most `d` (0: it holds no changed node): by less than the block's slack; or where
    /// the block keeps every edited object the parent holds, by less than `kept_slack`; or
    /// where each lies in a clean dropped child and moves by less than its margin.
    fn keeps(&self, (parent, d): (Option<&Key>, f64), key: &Key, m: &Margins) -> bool {
        if d == 0.0 || d < m.slack || self.stop.is_some_and(|stop| stop()) {
            return true;
        }
        if m.hot
            .as_ref()
            .is_some_and(|h| h.holds(self.scene, &self.edit()))
        {
            return true;
        }
        let ends = &self.ends;
        let (mut kept, mut clean) = (0, 0);
        for &(x, dx) in &self.objects {
            if parent.is_some_and(|p| !self.holds(p, x)) {
                continue;
            }
            if self.holds(key, x) {
                kept += 1;
                continue;
            }
            if m.unclean.iter().any(|&u| u <= x && x < ends[u as usize]) {
                return false;
            }
            // The clean child that holds x: its own margin if named.
            let margin = (m.tight.iter())
                .find(|&&(u, _)| u <= x && x < ends[u as usize])
                .map_or(m.clean, |&(_, mu)| mu);
            if dx >= margin {
                return false;
            }
            clean += 1;
        }
        // An edit of no known objects (a node on the spine) is neither.
        match (kept, clean) {
            (0, 0) => false,
            (_, 0) => d < m.kept_slack,
            (0, _) => true,
            _ => false,
        }
    }
}

/// A block's parent as `refine` sees it: its program (pruned now, or, for a block a rebuild
/// kept without pruning, restricted from the scene by its key when a sub-block needs it),
/// the least slack over its chain of blocks, and for a rebuild whether its program is the
/// one the grid before had there and how far the edit moves that program's values (0 where
/// it holds no changed node).
#[derive(Clone)]
struct Up {
    pruned: std::cell::OnceCell<Arc<Pruned>>,
    /// Where it was pruned now: its shape and the program pruned from.
    shape: Option<Arc<(Shape, Arc<Pruned>)>>,
    /// The program's key (`None`: the scene's own program).
    key: Option<Key>,
    slack: f64,
    same: bool,
    shift: f64,
}

impl Up {
    fn of(pruned: Arc<Pruned>, key: Option<Key>, slack: f64, (same, shift): (bool, f64)) -> Up {
        Up {
            pruned: pruned.into(),
            shape: None,
            key,
            slack,
            same,
            shift,
        }
    }

    fn program(&self, reuse: Option<&Reuse<'_>>) -> &Arc<Pruned> {
        self.pruned.get_or_init(|| {
            if let Some((shape, parent)) = self.shape.as_deref() {
                // Nothing dropped (the top blocks of a large scene): the parent's program.
                if shape.len() == parent.prog.len() && !shape.altered() {
                    return parent.clone();
                }
                return Arc::new(materialize(shape, parent));
            }
            // Only kept blocks lack both, and only rebuilds keep blocks.
            let (r, key) = (reuse.expect("a rebuild"), self.key.as_ref().expect("a key"));
            let origin: Vec<u32> = origin_of(key).collect();
            let prog = super::prune::restrict(r.scene, &r.ends, &origin);
            Arc::new(Pruned::whole(prog, origin))
        })
    }
}

/// The program `shape` pruned from `parent`, its nodes named by their scene indices.
fn materialize(shape: &Shape, parent: &Pruned) -> Pruned {
    let origin = shape.origin.iter().map(|&o| parent.origin[o as usize]);
    Pruned {
        local: shape.local,
        center_value: shape.center_value,
        slack: shape.slack.min(parent.slack),
        ..Pruned::whole(shape.program(&parent.prog), origin.collect())
    }
}

/// The scene indices of a key's program (the soft-object hashes follow a `u32::MAX`).
pub fn origin_of(key: &Key) -> impl Iterator<Item = u32> + Clone + '_ {
    key.iter().copied().take_while(|&o| o != u32::MAX)
}

/// Far bound `v` after an edit that moves values by at most `d`: nearer the surface by `d`,
/// on the same side of it (NaN, no bound, where `d` reaches across).
fn shrink(v: f64, d: f64) -> f64 {
    if v.abs() > d {
        v - v.signum() * d
    } else {
        f64::NAN
    }
}

/// Where the bounded part is and what is outside it: the root's bound, or, for a root union
/// with unbounded children (a ground plane), the merged bound of the others and a program of
/// the unbounded ones (`outside`, compiled by the caller from their indices).
pub fn split_unbounded(prog: &Program) -> Option<(Bound, Vec<u32>)> {
    let finite = |i: usize| prog.nodes[i].info.bound.filter(|b| b.radius.is_finite());
    if let Some(b) = finite(0) {
        return Some((b, Vec::new()));
    }
    if !matches!(*prog.code[0].op, Op::Union) {
        return None;
    }
    let mut bound: Option<Bound> = None;
    let mut unbounded = Vec::new();
    for &k in prog.kids(0) {
        match finite(k as usize) {
            Some(b) => bound = Some(bound.map_or(b, |a| Bound::merge(a, b))),
            None => unbounded.push(k),
        }
    }
    bound.map(|b| (b, unbounded))
}

/// Builds the grid of `prog` over `bound`; `outside` is the program (and scene indices) of
/// what lies outside it. `None` where a cell's program cannot be interpreted (`fits`).
pub fn build(
    prog: &Program,
    bound: Bound,
    outside: Option<(Program, Vec<u32>)>,
    fits: impl Fn(&Program) -> bool,
) -> Option<Cells> {
    let (center, half) = cube(bound);
    grid(prog, (bound, center, half), outside, fits, None)
}

/// After a value edit from `before` to `prog` (`changed`: per scene node, whether the edit
/// changed it; the scene's topology is the same) from the grid `prev` left with its block
/// tree `tree`: the grid of `prog`, pruning again only the blocks it must.
///
/// Pruning is deterministic, so a block whose parent's program is as before gives the same
/// program where the values it was pruned with are the same (its parent holds no changed
/// node), and a program that stays exact where they moved by less than its pruning's slack
/// (`prune::Shape::slack`; the edit's bound is `edit_shift`). Such a block keeps its program
/// (or far bound, moved by the edit's bound) and its sub-blocks are looked at in turn; the
/// other blocks are pruned as in `build`. So the grid may keep a program a build afresh
/// would prune further, exact all the same. Cells whose program the grid before already had
/// name it (`KEPT`). `None` where `build` would give none, or would choose another cube.
pub fn rebuild(
    (prog, before): (&Program, &Program),
    (bound, outside): (Bound, Option<(Program, Vec<u32>)>),
    fits: impl Fn(&Program) -> bool,
    (prev, tree): (&Previous, Node),
    (changed, drag): (&[bool], bool),
) -> Option<Cells> {
    let (center, half) = cube(bound);
    if center != prev.center || half != prev.half || changed.len() != prog.code.len() {
        return None;
    }
    let (objects, blends, shift) = match edit_shifts((prog, before), changed) {
        Some(o) => {
            let most = o.iter().map(|&(_, d)| d).fold(0.0, f64::max);
            (o, Vec::new(), most)
        }
        None => match spine_radius_edits((prog, before), changed) {
            Some(b) => {
                let shift = radius_shift(prog, &b);
                (Vec::new(), b, shift)
            }
            None => (Vec::new(), Vec::new(), f64::INFINITY),
        },
    };
    let hot = if drag { HOT_DRAG } else { HOT };
    let grow = hot * blends.iter().map(|&(_, dr)| dr).fold(0.0, f64::max);
    let reuse = Reuse {
        far: &prev.far,
        upper: &prev.upper,
        ids: &prev.ids,
        changed,
        shift,
        reach: hot * shift,
        grow,
        wide: drag,
        prepare: false,
        stop: None,
        reference: (!objects.is_empty() || !blends.is_empty()).then(|| reference(prog)),
        blends,
        objects,
        scene: prog,
        ends: super::prune::subtree_ends(prog),
        plain: !(prog.code.iter()).any(|n| matches!(*n.op, Op::SoftObjects { .. })),
    };
    grid(
        prog,
        (bound, center, half),
        outside,
        fits,
        Some((tree, reuse)),
    )
}

/// The grid `prev` (its block tree `tree`) of `prog` as it is, its blocks proven for edits of
/// the object that holds node `node` (the selection) by up to `HOT` times `step`, or of the
/// radius of the blend of the spine it is by up to `HOT` hundredths (`Hot`), as far as
/// their slack does not cover that already: the blocks that hold the object are pruned
/// again, with the same programs, and nothing is used up. The editor does it when a node is
/// selected, so that its first edit finds the proofs there; `stop` ends it early (an edit is
/// waiting), the blocks not reached yet kept as they are. The tree back where the node is
/// neither in an object of the spine (`edited_objects`) nor such a blend, or the cube
/// differs (`None` where `grid` fails, which it does only for programs the grid lacks).
pub fn prepare(
    prog: &Program,
    (bound, outside): (Bound, Option<(Program, Vec<u32>)>),
    fits: impl Fn(&Program) -> bool,
    (prev, tree): (&Previous, Node),
    ((node, step), stop): ((usize, f64), &(dyn Fn() -> bool + Sync)),
) -> Result<Cells, Option<Node>> {
    let (center, half) = cube(bound);
    let step_ok = step.is_finite() && step > 0.0;
    if center != prev.center || half != prev.half || node >= prog.len() || !step_ok {
        return Err(Some(tree));
    }
    let mut changed = vec![false; prog.len()];
    changed[node] = true;
    let ends = super::prune::subtree_ends(prog);
    // An object of the spine, by steps of `step`; or a blend of the spine, by steps of a
    // hundredth of its radius.
    let (objects, blends, reach, grow) = match edited_objects(prog, &changed) {
        Some((objects, _)) => {
            for &x in &objects {
                changed[x..ends[x] as usize]
                    .iter_mut()
                    .for_each(|c| *c = true);
            }
            let reach = HOT * step;
            let objects = objects.iter().map(|&x| (x as u32, reach)).collect();
            (objects, Vec::new(), reach, 0.0)
        }
        None => match (
            spine_radius_edits((prog, prog), &changed),
            &*prog.code[node].op,
        ) {
            (Some(_), Op::Blend { r, .. }) if *r > 0.0 => {
                let grow = HOT * 0.01 * r;
                let blends = vec![(node as u32, grow)];
                (
                    Vec::new(),
                    blends.clone(),
                    radius_shift(prog, &blends),
                    grow,
                )
            }
            _ => return Err(Some(tree)),
        },
    };
    let reuse = Reuse {
        far: &prev.far,
        upper: &prev.upper,
        ids: &prev.ids,
        changed: &changed,
        shift: reach,
        reach,
        grow,
        wide: false,
        prepare: true,
        stop: Some(stop),
        reference: Some(reference(prog)),
        blends,
        objects,
        scene: prog,
        ends,
        plain: !(prog.code.iter()).any(|n| matches!(*n.op, Op::SoftObjects { .. })),
    };
    let cells = grid(
        prog,
        (bound, center, half),
        outside,
        fits,
        Some((tree, reuse)),
    );
    cells.ok_or(None)
}

/// `prog` as hot proofs keep it (`Hot::reference`): without the compiler's per-node facts,
/// about 45 bytes a node (the ops are shared).
fn reference(prog: &Program) -> Arc<Program> {
    Arc::new(Program {
        nodes: Vec::new(),
        code: prog.code.clone(),
        children: prog.children.clone(),
        n_points: prog.n_points,
        domain: prog.domain.clone(),
    })
}

/// For an edit of the radii of polynomial smooth unions on the spine alone (the molecule's
/// blends): each blend with its radius's change. `None` for any other edit.
fn spine_radius_edits(
    (prog, before): (&Program, &Program),
    changed: &[bool],
) -> Option<Vec<(u32, f64)>> {
    let mut parent = vec![usize::MAX; prog.len()];
    for i in 0..prog.len() {
        for &k in prog.kids(i) {
            parent[k as usize] = i;
        }
    }
    let mut edits = Vec::new();
    for i in (0..prog.len()).filter(|&i| changed[i]) {
        let dr = radius_change(&before.code[i], &prog.code[i])?;
        let mut up = i;
        while up != usize::MAX {
            if !super::prune::spine_union(&prog.code[up].op) {
                return None;
            }
            up = parent[up];
        }
        edits.push((i as u32, dr));
    }
    Some(edits)
}

/// How far a polynomial smooth union's radius moved from `a` to `b`, where nothing else of
/// it did (and it is nonexpansive: `inv_lip` 1); `None` otherwise.
fn radius_change(a: &crate::compile::Instr, b: &crate::compile::Instr) -> Option<f64> {
    let (
        Op::Blend {
            r: r0,
            mode: BlendMode::Polynomial,
            op: BlendOp::Union,
            degree: p0,
            inv_lip: l0,
        },
        Op::Blend {
            r: r1,
            mode: BlendMode::Polynomial,
            op: BlendOp::Union,
            degree: p1,
            inv_lip: l1,
        },
    ) = (&*a.op, &*b.op)
    else {
        return None;
    };
    let same = p0 == p1 && l0 == l1 && *l1 == 1.0 && a.color == b.color && a.warned == b.warned;
    same.then(|| (r1 - r0).abs())
}

/// A bound that covers an edit of blends' radii (`spine_radius_edits`) as a value edit's
/// would (`prune::Shape::slack`). A blend's value moves by at most a quarter of its radius's
/// change per fold step (the derivative of h²/4r in r, h <= r), which its ancestors pass
/// on, and its children's thresholds move by the change itself (their reach), as if the
/// siblings' bounds had moved that far; twice the larger, summed over the blends edited
/// (nested ones add up).
fn radius_shift(prog: &Program, edits: &[(u32, f64)]) -> f64 {
    (edits.iter())
        .map(|&(b, dr)| {
            let steps = prog.kids(b as usize).len().saturating_sub(1) as f64;
            2.0 * dr * (0.25 * steps).max(1.0)
        })
        .sum()
}

/// A value edit's objects (`edited_objects`) from `before` to `prog`, each with how far it
/// moves any node's value of its subtree, anywhere (`shift::value_shift`; the spine above
/// them is nonexpansive, so no node moves farther). `None` where it cannot say.
fn edit_shifts((prog, before): (&Program, &Program), changed: &[bool]) -> Option<Vec<(u32, f64)>> {
    let (objects, _) = edited_objects(prog, changed)?;
    (objects.iter())
        .map(|&x| Some((x as u32, super::shift::value_shift(before, prog, x)?.most)))
        .collect()
}

/// The grid's cube for the sphere `bound`: centre and half side on a lattice (1/16 and 1/8
/// of the sphere's radius rounded down to a power of two), so that a value edit that moves
/// the sphere a little keeps the cube, and its rebuild gives what a build afresh gives. The
/// cube holds the sphere grown by the centre's rounding, times `CUBE`.
fn cube(bound: Bound) -> (DVec3, f64) {
    let unit = 2f64.powi(bound.radius.max(1e-9).log2().floor() as i32);
    let q = unit / 16.0;
    let center = (bound.center / q).round() * q;
    let reach = (bound.center - center).length() + bound.radius;
    let step = unit / 8.0;
    (center, (reach * CUBE / step).ceil() * step)
}

fn grid(
    prog: &Program,
    (bound, center, half): (Bound, DVec3, f64),
    outside: Option<(Program, Vec<u32>)>,
    fits: impl Fn(&Program) -> bool,
    prev: Option<(Node, Reuse<'_>)>,
) -> Option<Cells> {
    let start = std::time::Instant::now();
    let g = Geometry::of(center, half);
    let side = g.side;
    let root = Pruned::whole(prog.clone(), (0..prog.code.len() as u32).collect());
    let (old, reuse) = match prev {
        Some((tree, r)) => (Some(tree), Some(r)),
        None => (None, None),
    };
    let reuse = reuse.as_ref();
    // The scene's program is as before but for the edit's values.
    let root = Up::of(
        Arc::new(root),
        None,
        f64::INFINITY,
        (reuse.is_some(), reuse.map_or(0.0, |r| r.shift)),
    );
    // The top two levels in order, then their blocks in parallel, each interning its own
    // programs; the parts merge into one table.
    let mut top = Part::default();
    let mut tasks = Vec::new();
    let mut tree = g.refine(
        (&root, old),
        ([0, 0, 0], side, side / 4),
        (&mut top, &mut tasks),
        reuse,
    );
    let done: Vec<(Part, Node)> = tasks
        .into_par_iter()
        .map(|(parent, at, size, old)| {
            let mut part = Part::default();
            let node = g.refine(
                (&parent, old),
                (at, size, 0),
                (&mut part, &mut Vec::new()),
                reuse,
            );
            (part, node)
        })
        .collect();
    let mut parts = vec![top];
    let mut nodes = Vec::with_capacity(done.len());
    for (part, node) in done {
        parts.push(part);
        nodes.push(Some(node));
    }
    tree.fill(&mut nodes);
    let n = (side as usize).pow(3);
    let mut cell = vec![0u32; n];
    let mut far = vec![0.0; n];
    let mut upper = vec![f64::INFINITY; n];
    let mut slack = vec![0.0; n];
    let mut programs = Vec::new();
    let mut keys: Vec<Key> = Vec::new();
    let mut index: WordMap<Key, u32> = WordMap::default();
    let (mut blocks_pruned, mut blocks_kept) = (0, 0);
    for part in parts {
        blocks_pruned += part.pruned;
        blocks_kept += part.kept_blocks;
        let ids: Vec<u32> = part
            .programs
            .into_iter()
            .map(|(key, prog, origin)| {
                let key: Key = key.into();
                *index.entry(key.clone()).or_insert_with(|| {
                    programs.push((prog, origin));
                    keys.push(key);
                    programs.len() as u32 - 1
                })
            })
            .collect();
        for (i, id) in part.cells {
            cell[i as usize] = ids[id as usize];
        }
        for (i, id) in part.kept {
            cell[i as usize] = KEPT | id;
        }
        for (i, v) in part.far {
            cell[i as usize] = FAR;
            far[i as usize] = v;
        }
        for (i, u, s) in part.upper {
            upper[i as usize] = u;
            slack[i as usize] = s;
        }
    }
    if !programs.iter().all(|(p, _)| fits(p)) {
        return None;
    }
    Some(Cells {
        bound,
        center,
        half,
        side,
        cell,
        far,
        upper,
        slack,
        programs,
        keys,
        tree,
        blocks_pruned,
        blocks_kept,
        outside,
        prune_ms: start.elapsed().as_secs_f64() * 1e3,
    })
}

/// Where the grid's cells are.
struct Geometry {
    min: DVec3,
    cell_side: f64,
    side: u32,
}

/// The cells one block of the grid filled: (cell, program in `programs`), cells that keep a
/// program of the grid before (cell, its id there), far cells (cell, centre bound), and its
/// distinct programs with their keys; and the blocks it pruned and kept.
#[derive(Default)]
struct Part {
    cells: Vec<(u32, u32)>,
    kept: Vec<(u32, u32)>,
    far: Vec<(u32, f64)>,
    /// Program cells: (cell, `Cells::upper`, `Cells::slack`).
    upper: Vec<(u32, f64, f64)>,
    programs: Vec<(Vec<u32>, Program, Vec<u32>)>,
    index: WordMap<Vec<u32>, u32>,
    pruned: usize,
    kept_blocks: usize,
}

impl Part {
    fn intern(&mut self, p: Pruned, key: Vec<u32>) -> u32 {
        if let Some(&id) = self.index.get(&key) {
            return id;
        }
        let id = self.programs.len() as u32;
        self.index.insert(key.clone(), id);
        self.programs.push((key, p.prog, p.origin));
        id
    }
}

/// Whether a block whose root value at the centre is `v` lies farther from the surface than
/// its ball (`ball`, the radius): then its cells need no program.
fn far_from(v: f64, ball: f64) -> bool {
    v.is_finite() && v.abs() > 2.0 * ball
}

impl Geometry {
    /// The cells of the cube of centre `center` and half side `half`.
    fn of(center: DVec3, half: f64) -> Geometry {
        let side = 1u32 << DEPTH;
        Geometry {
            min: center - DVec3::splat(half),
            cell_side: 2.0 * half / side as f64,
            side,
        }
    }

    /// The coordinates of cell `i` (x + side * (y + side * z)).
    fn coords(&self, i: u32) -> [u32; 3] {
        let s = self.side;
        [i % s, i / s % s, i / (s * s)]
    }

    /// The centre of the block of `size`³ cells at `at`, and the radius of its pruning ball
    /// (it encloses the block with room: `BALL`).
    fn block(&self, at: [u32; 3], size: u32) -> (DVec3, f64) {
        let extent = self.cell_side * size as f64;
        let center = self.min
            + DVec3::new(at[0] as f64, at[1] as f64, at[2] as f64) * self.cell_side
            + DVec3::splat(0.5 * extent);
        (center, 0.5 * extent * 3f64.sqrt() * BALL)
    }

    /// The surface is farther than the block's ball (its centre value `v`): each of `cells`
    /// gets the bound at its own centre, through the block's (at least a ball more than
    /// its half-diagonal, so never a hit).
    fn far_cells(
        &self,
        cells: impl Iterator<Item = u32>,
        (center, v): (DVec3, f64),
        part: &mut Part,
    ) {
        for i in cells {
            let c = self.center_of(self.coords(i));
            part.far
                .push((i, v.signum() * (v.abs() - (c - center).length())));
        }
    }

    /// The centre of cell `xyz`.
    fn center_of(&self, [x, y, z]: [u32; 3]) -> DVec3 {
        self.min + (DVec3::new(x as f64, y as f64, z as f64) + 0.5) * self.cell_side
    }

    fn cells(&self, at: [u32; 3], size: u32) -> impl Iterator<Item = ([u32; 3], u32)> + '_ {
        let s = self.side;
        (at[2]..at[2] + size).flat_map(move |z| {
            (at[1]..at[1] + size).flat_map(move |y| {
                (at[0]..at[0] + size).map(move |x| ([x, y, z], x + s * (y + s * z)))
            })
        })
    }

    /// Fills the block of `size`³ cells at `at` (cell coordinates) from `up`, its parent
    /// (the program pruned for a ball around the enclosing block), and returns how it was
    /// refined. Blocks of `split` cells are not refined here but handed to `tasks` (with
    /// their parent and old node). With `reuse`, `old` is the block as the grid before left
    /// it.
    fn refine(
        &self,
        (up, old): (&Up, Option<Node>),
        (at, size, split): ([u32; 3], u32, u32),
        (part, tasks): (&mut Part, &mut Vec<Task>),
        reuse: Option<&Reuse<'_>>,
    ) -> Node {
        let (center, ball) = self.block(at, size);
        let old = match (reuse, old) {
            (Some(r), Some(old)) if up.same => {
                match self.keep(up, old, (at, size, split), (part, tasks), r) {
                    Ok(node) => return node,
                    Err(old) => Some(old),
                }
            }
            (_, old) => old,
        };
        let parent = up.program(reuse);
        let (shape, hot) = match reuse.and_then(|r| Some((r, r.moved(parent)?))) {
            Some((r, ((moved, inside, blends), reference))) => {
                let moves = Moves {
                    moved: &moved,
                    inside: &inside,
                    blends: &blends,
                    s: r.reach,
                    grow: r.grow,
                    wide: r.wide,
                };
                let (shape, proof) = prune_shape_robust(&parent.prog, center, ball, &moves);
                let edited = if r.objects.is_empty() {
                    &r.blends
                } else {
                    &r.objects
                };
                let hot = proof.map(|(down, up, slack)| {
                    Box::new(Hot {
                        reference,
                        objects: edited.iter().map(|&(x, _)| x).collect(),
                        down,
                        up,
                        slack,
                        grow: r.grow,
                    })
                });
                (shape, hot)
            }
            None => (prune_shape(&parent.prog, center, ball, false), None),
        };
        let chain = shape.slack.min(up.slack);
        part.pruned += 1;
        let v = shape.center_value;
        if far_from(v, ball) {
            let cells = self.cells(at, size).map(|(_, i)| i);
            self.far_cells(cells, (center, v), part);
            return Node::Far { v };
        }
        // Indices in the scene's program, through the parent's.
        let scene = |u: u32| parent.origin[u as usize];
        let m = Margins {
            slack: shape.slack,
            kept_slack: shape.kept_slack,
            clean: shape.clean,
            tight: shape.tight.iter().map(|&(u, mu)| (scene(u), mu)).collect(),
            unclean: shape.unclean.iter().map(|&u| scene(u)).collect(),
            hot,
        };
        let key: Key = shape.key(&parent.prog, &parent.origin).into();
        if size == 1 || shape.cost(&parent.prog) <= LEAF_COST {
            // The scene's value at a cell's centre is at most the block's plus the distance
            // (Lipschitz 1).
            part.upper
                .extend(self.cells(at, size).map(|([x, y, z], i)| {
                    let c = self.center_of([x, y, z]);
                    (i, v + (c - center).length(), chain)
                }));
            // A program the grid before had is named, not copied.
            match reuse.and_then(|r| r.ids.get(&key)) {
                Some(&id) => part.kept.extend(self.cells(at, size).map(|(_, i)| (i, id))),
                None => {
                    let id = part.intern(materialize(&shape, parent), key.to_vec());
                    part.cells
                        .extend(self.cells(at, size).map(|(_, i)| (i, id)));
                }
            }
            return Node::Leaf { key, m };
        }
        // The sub-blocks are pruned from this program: where it is the one before, they may
        // keep theirs.
        let (old_kids, same) = match old {
            Some(Node::Split {
                key: old_key, kids, ..
            }) if old_key == key => (kids.into_vec(), true),
            Some(Node::Split { kids, .. }) => (kids.into_vec(), false),
            _ => (Vec::new(), false),
        };
        let shift = match reuse {
            Some(r) if !r.unchanged(origin_of(&key)) => r.shift,
            _ => 0.0,
        };
        // The program is copied out only where a sub-block is pruned from it.
        let me = Up {
            pruned: Default::default(),
            shape: Some(Arc::new((shape, parent.clone()))),
            key: Some(key.clone()),
            slack: chain,
            same,
            shift,
        };
        let kids = self.sub_blocks((&me, old_kids), (at, size, split), (part, tasks), reuse);
        Node::Split { key, m, kids }
    }

    /// The eight sub-blocks of the block `at` of `size` from its program `up`.
    fn sub_blocks(
        &self,
        (up, old_kids): (&Up, Vec<Node>),
        (at, size, split): ([u32; 3], u32, u32),
        (part, tasks): (&mut Part, &mut Vec<Task>),
        reuse: Option<&Reuse<'_>>,
    ) -> Box<[Node]> {
        let mut old_kids = old_kids.into_iter();
        let h = size / 2;
        let mut kids = Vec::with_capacity(8);
        for k in 0..8u32 {
            let sub = [
                at[0] + h * (k & 1),
                at[1] + h * ((k >> 1) & 1),
                at[2] + h * (k >> 2),
            ];
            let old = old_kids.next();
            kids.push(if h == split {
                tasks.push((up.clone(), sub, h, old));
                Node::Task(tasks.len() - 1)
            } else {
                self.refine((up, old), (sub, h, split), (part, tasks), reuse)
            });
        }
        kids.into_boxed_slice()
    }

    /// A rebuild's block whose parent's program `up` is the one before: the block as `old`
    /// left it, without pruning, where it stays exact for the edit (`Reuse::keeps`; far,
    /// where it stays far by the edit's bound); `old` back where it must be pruned.
    fn keep(
        &self,
        up: &Up,
        old: Node,
        (at, size, split): ([u32; 3], u32, u32),
        (part, tasks): (&mut Part, &mut Vec<Task>),
        r: &Reuse<'_>,
    ) -> Result<Node, Node> {
        // The bound the decisions are made for (the sub-blocks' too); what the edit uses up
        // (nothing, where it only prepares the proofs: `prepare`).
        let bound = up.shift;
        let d = if r.prepare { 0.0 } else { bound };
        let (_, ball) = self.block(at, size);
        let keeps = |key: &Key, m: &Margins| r.keeps((up.key.as_ref(), bound), key, m);
        // A leaf is kept only with its program in the grid (one lookup of its key).
        let slot = match &old {
            Node::Leaf { key, .. } => r.ids.get(key).copied(),
            _ => None,
        };
        match old {
            Node::Far { v } if far_from(shrink(v, d), ball) => {
                for (_, i) in self.cells(at, size) {
                    part.far.push((i, shrink(r.far[i as usize], d)));
                }
                Ok(Node::Far { v: shrink(v, d) })
            }
            Node::Leaf { key, m }
                if let Some(id) = slot
                    && keeps(&key, &m) =>
            {
                let chain = up.slack.min(m.slack - d);
                for (_, i) in self.cells(at, size) {
                    part.kept.push((i, id));
                    part.upper.push((i, r.upper[i as usize] + d, chain));
                }
                part.kept_blocks += 1;
                Ok(Node::Leaf {
                    key,
                    m: m.used(d, &r.edit()),
                })
            }
            Node::Split { key, m, kids } if keeps(&key, &m) => {
                part.kept_blocks += 1;
                let shift = if r.unchanged(origin_of(&key)) {
                    0.0
                } else {
                    bound
                };
                let me = Up {
                    pruned: Default::default(),
                    shape: None,
                    key: Some(key.clone()),
                    slack: up.slack.min(m.slack - d),
                    same: true,
                    shift,
                };
                let kids = self.sub_blocks(
                    (&me, kids.into_vec()),
                    (at, size, split),
                    (part, tasks),
                    Some(r),
                );
                Ok(Node::Split {
                    key,
                    m: m.used(d, &r.edit()),
                    kids,
                })
            }
            old => Err(old),
        }
    }
}

/// Per node of a program, whether an edit moves it, whether it lies inside an edited object,
/// and whether it is an edited blend (`prune::Moves`).
type Masks = (Vec<bool>, Vec<bool>, Vec<bool>);

/// A block for a parallel task: its parent, place, size and old node.
type Task = (Up, [u32; 3], u32, Option<Node>);

/// The program of the root union's children `kids` of `prog` (their union, or the one child),
/// with each node's index in `prog`.
pub fn subprogram(prog: &Program, kids: &[u32]) -> (Program, Vec<u32>) {
    match kids {
        [k] => super::objects::subprogram_with(prog, *k as usize, prog.kids(*k as usize)),
        _ => super::objects::subprogram_with(prog, 0, kids),
    }
}

/// A value edit's quick grid (`patch`): the cells whose program or far bound changes.
pub struct Patch {
    /// The edited scene's bounded part.
    pub bound: Bound,
    /// (cell, index into `programs`) and (cell, far bound).
    pub cells: Vec<(u32, u32)>,
    pub far: Vec<(u32, f64)>,
    pub programs: Vec<(Program, Vec<u32>)>,
    pub keys: Vec<Key>,
    /// Cells pruned again, and wall time in milliseconds.
    pub pruned: usize,
    pub ms: f64,
}

/// The blocks a patch prunes from the scene's program, in cells per side: the cells to
/// prune again are pruned from their block's program (on the city, blocks of 4 kept most of
/// the scene, and their cells pruned slower).
const PATCH_BLOCK: u32 = 2;

/// Cells a patch may prune again: past that, the grid's rebuild is the quicker way.
pub const PATCH_MOST: usize = 2048;

/// After a value edit (`changed`: per scene node) of objects X that hang from the root
/// through unions and smooth unions (the spine), the grid `prev` made exact for the new
/// scene `prog` without pruning it again: a quick picture while the rebuild (`rebuild`)
/// runs. The cells' programs read the edited parameters from the scene's table, so a cell
/// whose program stays exact needs nothing new.
///
/// - A program cell stays where no node's value moves farther than its pruning's slack
///   (`Previous::slack`, `prune::Shape::slack`), by the edit's bound (`shift::value_shift`).
/// - On a spine of hard unions, f = min(X, R) with R the rest. A program cell whose program
///   holds none of X has R there, and X_old >= R in its ball. If X_new's lower bound over
///   the ball is at least the value's upper bound (`Previous::upper` plus the radius),
///   f_new = R there: the program stays.
/// - On a hard spine, an edit that only lowers one object X (a sphere or a box grown, a
///   plane raised) keeps the programs that hold all of X: every threshold of pruning is
///   nondecreasing in the others' values there, so every child dropped stays dropped.
/// - A far cell of bound v has f_old(c) >= v (v > 0) or <= v (v < 0). The spine is
///   nonexpansive, so f moves at the centre by at most d, the largest change of an object
///   there: v - d and v + d bound it anew, and it stays far while that exceeds two balls.
///   On a hard spine also min(v, X_new(c)) (R >= f_old) and X_new(c) (f_new <= X_new), and
///   a cell of v < 0 where X_old lies above f_old in its ball keeps v (R carries the solid).
/// - Every other cell is pruned again from the new scene, through its block
///   (`PATCH_BLOCK`), as `build` would.
///
/// `keys`: per program id of `prev`, its key (the scene nodes it holds). `None` where the
/// edit is not of that form, the cube changes, or more than [`PATCH_MOST`] cells need
/// pruning.
pub fn patch(
    (prog, before): (&Program, &Program),
    prev: &Previous,
    keys: &[Key],
    changed: &[bool],
) -> Option<Patch> {
    let start = std::time::Instant::now();
    let (bound, _) = split_unbounded(prog)?;
    if cube(bound) != (prev.center, prev.half) || changed.len() != prog.len() {
        return None;
    }
    let (objects, hard) = edited_objects(prog, changed)?;
    // How far the edit moves any node's value, anywhere (`None`: unbounded).
    let shifts: Option<Vec<_>> = (objects.iter())
        .map(|&x| super::shift::value_shift(before, prog, x))
        .collect();
    let most = shifts
        .as_ref()
        .map(|s| s.iter().map(|s| s.most).fold(0.0, f64::max));
    if !hard && most.is_none() {
        return None;
    }
    let slack_holds = |i: usize| most.is_some_and(|d| d < prev.slack[i]);
    // Per program (the hard spine's rules only): whether it holds a changed node, and
    // whether it may stay for an edit that only lowers the one object it holds all of.
    let ends = super::prune::subtree_ends(prog);
    let lowers = objects.len() == 1 && shifts.as_ref().is_some_and(|s| s[0].up == 0.0);
    let keys = if hard { keys } else { &[] };
    let programs: Vec<(bool, bool)> = (keys.par_iter())
        .map(|key| {
            let origin = key.iter().take_while(|&&o| o != u32::MAX);
            let stale = origin.clone().any(|&o| changed[o as usize]);
            let whole = lowers && {
                let x = objects[0] as u32;
                let held = origin.filter(|&&o| o >= x && o < ends[x as usize]).count();
                held == (ends[x as usize] - x) as usize
            };
            (stale, whole)
        })
        .collect();
    let subs = |p: &Program| -> Vec<Program> {
        objects
            .iter()
            .map(|&x| super::objects::subprogram_with(p, x, p.kids(x)).0)
            .collect()
    };
    let (subs, subs_before) = (subs(prog), subs(before));
    let g = Geometry::of(prev.center, prev.half);
    let (_, ball) = g.block([0; 3], 1);
    // Per cell: Ok(None) to keep, Ok(Some(v)) a new far bound, Err(()) to prune again.
    let n = prev.cell.len();
    // Past PATCH_MOST cells to prune again there is no patch: the others need no verdict
    // (the molecule's edits, whose rebuild keeps the most).
    let failed = std::sync::atomic::AtomicUsize::new(0);
    let verdicts: Vec<Result<Option<f64>, ()>> = (0..n)
        .into_par_iter()
        .map_init(
            || (evaluators(&subs), evaluators(&subs_before)),
            |(evs, evs_before), i| {
                if prev.cell[i] != FAR && slack_holds(i) {
                    return Ok(None);
                }
                if failed.load(std::sync::atomic::Ordering::Relaxed) > PATCH_MOST {
                    return Err(());
                }
                let c = g.center_of(g.coords(i as u32));
                let (mut x_new, mut x_old, mut moved) = (f64::INFINITY, f64::INFINITY, 0.0f64);
                for (e, e_before) in evs.iter_mut().zip(evs_before.iter_mut()) {
                    let (a, b) = (e.eval(c), e_before.eval(c));
                    (x_new, x_old, moved) = (x_new.min(a), x_old.min(b), moved.max((a - b).abs()));
                }
                let v = prev.far[i];
                let far = |w: f64| {
                    if w.abs() > 2.0 * ball && w.signum() == v.signum() {
                        Ok((w != v).then_some(w))
                    } else {
                        Err(())
                    }
                };
                match prev.cell[i] {
                    FAR if v > 0.0 => far(if hard {
                        (v - moved).max(v.min(x_new))
                    } else {
                        v - moved
                    }),
                    // Inside; on a hard spine, where the old objects lie above the old value
                    // in the ball, the rest made the solid, and still does.
                    FAR if hard && x_old - ball > v + ball => Ok(None),
                    FAR => far(if hard {
                        (v + moved).min(x_new)
                    } else {
                        v + moved
                    }),
                    _ if !hard => Err(()),
                    id if programs[id as usize].1 => Ok(None),
                    id if programs[id as usize].0 => Err(()),
                    _ if x_new - ball >= prev.upper[i] + ball => Ok(None),
                    _ => Err(()),
                }
                .inspect_err(|_| {
                    failed.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                })
            },
        )
        .collect();
    let again: Vec<usize> = (0..n).filter(|&i| verdicts[i].is_err()).collect();
    if again.len() > PATCH_MOST {
        return None;
    }
    let far: Vec<(u32, f64)> = (0..n)
        .filter_map(|i| match verdicts[i] {
            Ok(Some(v)) => Some((i as u32, v)),
            _ => None,
        })
        .collect();
    // The cells to prune again, by their block of PATCH_BLOCK³.
    let mut blocks: HashMap<[u32; 3], Vec<u32>> = HashMap::new();
    for &i in &again {
        let at = g.coords(i as u32).map(|a| a / PATCH_BLOCK * PATCH_BLOCK);
        blocks.entry(at).or_default().push(i as u32);
    }
    let b = PATCH_BLOCK;
    let parts: Vec<Part> = blocks
        .into_par_iter()
        .map(|(at, cells)| {
            let mut part = Part::default();
            g.repatch((prog, None), (at, b), &cells, &mut part);
            part
        })
        .collect();
    let mut out = Patch {
        bound,
        cells: Vec::new(),
        far,
        programs: Vec::new(),
        keys: Vec::new(),
        pruned: again.len(),
        ms: 0.0,
    };
    let mut index: WordMap<Key, u32> = WordMap::default();
    for part in parts {
        let ids: Vec<u32> = part
            .programs
            .into_iter()
            .map(|(key, p, origin)| {
                let key: Key = key.into();
                *index.entry(key.clone()).or_insert_with(|| {
                    out.programs.push((p, origin));
                    out.keys.push(key);
                    out.programs.len() as u32 - 1
                })
            })
            .collect();
        out.cells
            .extend(part.cells.iter().map(|&(i, id)| (i, ids[id as usize])));
        out.far.extend(part.far);
    }
    out.ms = start.elapsed().as_secs_f64() * 1e3;
    Some(out)
}

fn evaluators(progs: &[Program]) -> Vec<crate::eval::Evaluator<'_>> {
    progs.iter().map(crate::eval::Evaluator::new).collect()
}

/// The edited objects of `changed`: for each changed node, its ancestor that hangs from the
/// root through unions and smooth unions (the spine, nonexpansive), and whether the spine
/// above them is of hard unions only. `None` where the root is no union, a changed node lies
/// on the spine, an object reads a moved point, or has nodes whose bounds hold only on a
/// domain.
fn edited_objects(prog: &Program, changed: &[bool]) -> Option<(Vec<usize>, bool)> {
    let mut parent = vec![usize::MAX; prog.len()];
    for i in 0..prog.len() {
        for &k in prog.kids(i) {
            parent[k as usize] = i;
        }
    }
    // Nonexpansive in their children's values, and pruned by `prune::thresholds`.
    let union = |i: usize| super::prune::spine_union(&prog.code[i].op);
    let mut hard = true;
    let mut objects: Vec<usize> = Vec::new();
    for i in (0..prog.len()).filter(|&i| changed[i]) {
        let mut chain = vec![i];
        while let Some(&top) = chain.last()
            && parent[top] != usize::MAX
        {
            chain.push(parent[top]);
        }
        // From the root down, the first node that is not a union.
        let x = *chain.iter().rev().find(|&&j| !union(j))?;
        hard &= chain
            .iter()
            .skip_while(|&&j| j != x)
            .skip(1)
            .all(|&j| matches!(*prog.code[j].op, Op::Union));
        if x == 0 || !objects.contains(&x) && objects.len() >= 8 {
            return None;
        }
        if !objects.contains(&x) {
            objects.push(x);
        }
    }
    let ends = super::prune::subtree_ends(prog);
    let ok = |x: usize| {
        prog.code[x].pt_in == prog.code[0].pt_in
            && (x..ends[x] as usize).all(|j| !prog.code[j].warned)
    };
    objects.iter().all(|&x| ok(x)).then_some((objects, hard))
}

impl Geometry {
    /// Prunes the cells `cells` of the `size`³ block at `at` again from `parent` (a program
    /// and, unless it is the scene's, each node's scene index), through the programs of the
    /// sub-blocks that hold them, into `part`: as `refine` prunes, for these cells only.
    fn repatch(
        &self,
        (parent, origin): (&Program, Option<&[u32]>),
        (at, size): ([u32; 3], u32),
        cells: &[u32],
        part: &mut Part,
    ) {
        let (center, ball) = self.block(at, size);
        let mut pruned = prune(parent, center, ball, false);
        let v = pruned.center_value;
        if far_from(v, ball) {
            self.far_cells(cells.iter().copied(), (center, v), part);
            return;
        }
        if let Some(origin) = origin {
            for o in &mut pruned.origin {
                *o = origin[*o as usize];
            }
        }
        if size == 1 {
            let key = pruned.key();
            let id = part.intern(pruned, key);
            part.cells.extend(cells.iter().map(|&i| (i, id)));
            return;
        }
        let h = size / 2;
        let mut kids: [Vec<u32>; 8] = Default::default();
        for &i in cells {
            let c = self.coords(i);
            let k = (0..3)
                .map(|a| (((c[a] - at[a]) >= h) as usize) << a)
                .sum::<usize>();
            kids[k].push(i);
        }
        for (k, sub) in kids.iter().enumerate().filter(|(_, s)| !s.is_empty()) {
            let k = k as u32;
            let sub_at = [
                at[0] + h * (k & 1),
                at[1] + h * ((k >> 1) & 1),
                at[2] + h * (k >> 2),
            ];
            self.repatch((&pruned.prog, Some(&pruned.origin)), (sub_at, h), sub, part);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::compile::compile;
    use crate::eval::Evaluator;

    /// A ground plane and a 7x7 block of boxes and spheres on it; `edit` changes object 24
    /// (the middle one): 0 none, 1 grow it, 2 shrink it, 3 move it by half a spacing; or the
    /// plane: 4 raise it by 0.03, 5 lower it by 0.002.
    fn town(edit: usize) -> Program {
        let mut kids = Vec::new();
        for i in 0..49 {
            let (x, z) = ((i % 7) as f64 * 0.5 - 1.5, (i / 7) as f64 * 0.5 - 1.5);
            let (mut r, mut dx) = (0.1 + 0.02 * (i % 3) as f64, 0.0);
            if i == 24 {
                match edit {
                    1 => r = 0.45,
                    2 => r = 0.02,
                    3 => dx = 0.25,
                    _ => {}
                }
            }
            let shape = if i % 2 == 0 {
                format!(r#"{{"type": "sphere", "radius": {r}}}"#)
            } else {
                format!(r#"{{"type": "box", "half_extents": [{r}, {r}, {r}]}}"#)
            };
            kids.push(format!(
                r#"{{"type": "transform", "translate": [{}, {r}, {z}], "child": {shape}}}"#,
                x + dx
            ));
        }
        let ground = [0.0, 0.0, 0.0, 0.0, 0.03, -0.002][edit];
        let doc = format!(
            r#"{{"format": "zeno-scene", "version": 1, "camera": {{"eye": [0, 2, 5], "target": [0, 0, 0], "up": [0, 1, 0], "fov_y": 40}},
            "root": {{"type": "union", "children": [{{"type": "plane", "normal": [0, 1, 0], "offset": {ground}}},
            {{"type": "union", "children": [{}]}}]}}}}"#,
            kids.join(", ")
        );
        program(&doc)
    }

    fn program(doc: &str) -> Program {
        let scene = crate::scene::from_json_str(doc, "cells").expect("scene");
        compile(&scene.root, scene.render.max_distance())
    }

    /// A left-deep chain of 60 polynomial smooth unions of spheres along a walk (the
    /// molecule's structure); sphere 30's radius times `grow`, the sphere moved by `dx`.
    fn chain(grow: f64, dx: f64) -> Program {
        chain_blended(grow, dx, [0.03; 2])
    }

    /// `chain` with blends of radius `k[0]`, the root's `k[1]`.
    fn chain_blended(grow: f64, dx: f64, k: [f64; 2]) -> Program {
        let mut rng = crate::util::SplitMix64::new(3);
        let mut p = DVec3::ZERO;
        let mut node = String::new();
        for i in 0..60 {
            p += DVec3::new(rng.signed(), rng.signed(), rng.signed()) * 0.12;
            let (r, x) = if i == 30 {
                (0.05 * grow, p.x + dx)
            } else {
                (0.05, p.x)
            };
            let sphere = format!(
                r#"{{"type": "transform", "translate": [{x}, {}, {}], "child": {{"type": "sphere", "radius": {r}}}}}"#,
                p.y, p.z
            );
            node = if i == 0 {
                sphere
            } else {
                format!(
                    r#"{{"type": "blend", "mode": "polynomial", "op": "union", "radius": {}, "children": [{node}, {sphere}]}}"#,
                    k[(i == 59) as usize]
                )
            };
        }
        program(&format!(
            r#"{{"format": "zeno-scene", "version": 1, "camera": {{"eye": [0, 2, 5], "target": [0, 0, 0], "up": [0, 1, 0], "fov_y": 40}}, "root": {node}}}"#
        ))
    }

    /// The grid of `before` patched for `after`: at 3 random points in each cell, a program
    /// cell gives the new scene's value within 1e-9, a far cell a distance bound that is
    /// never a hit. Returns the cells pruned again (`None`: no patch).
    fn check_patch(before: &Program, after: &Program, what: &str) -> Option<usize> {
        let (bound, _) = split_unbounded(before).expect("bounded");
        let c = build(before, bound, None, |_| true).expect("grid");
        let prev = Previous {
            center: c.center,
            half: c.half,
            cell: c.cell.clone(),
            far: c.far.clone(),
            upper: c.upper.clone(),
            slack: c.slack.clone(),
            ids: WordMap::default(),
        };
        let g = Geometry::of(c.center, c.half);
        let half_diag = 0.5 * g.cell_side * 3f64.sqrt();
        let changed: Vec<bool> = (before.code.iter().zip(&after.code))
            .map(|(a, b)| a.op != b.op)
            .collect();
        let p = patch((after, before), &prev, &c.keys, &changed)?;
        // The patched grid: per cell, a program (old or new) or a far bound. A kept program
        // reads the new scene's parameters, as the grid's programs read the scene's table.
        let ends = super::super::prune::subtree_ends(after);
        let kept: Vec<Program> = (c.programs.iter())
            .map(|(_, origin)| super::super::prune::restrict(after, &ends, origin))
            .collect();
        let mut cell: Vec<Result<&Program, f64>> = (0..c.cell.len())
            .map(|i| match c.cell[i] {
                FAR => Err(c.far[i]),
                id => Ok(&kept[id as usize]),
            })
            .collect();
        for &(i, id) in &p.cells {
            cell[i as usize] = Ok(&p.programs[id as usize].0);
        }
        for &(i, v) in &p.far {
            cell[i as usize] = Err(v);
        }
        let mut full = Evaluator::new(after);
        let mut rng = crate::util::SplitMix64::new(what.len() as u64);
        for (i, entry) in cell.iter().enumerate() {
            let centre = g.center_of(g.coords(i as u32));
            for _ in 0..3 {
                let off = DVec3::new(rng.unit(), rng.unit(), rng.unit());
                let q = centre + (off - 0.5) * g.cell_side;
                let f = full.eval(q);
                match entry {
                    Ok(cp) => {
                        let v = Evaluator::new(cp).eval(q);
                        assert!((v - f).abs() < 1e-9, "{what}: cell {i}: {v} != {f}");
                    }
                    Err(v) => {
                        // Never a hit, and a bound of the distance (Lipschitz 1).
                        let d = (q - centre).length();
                        assert!(v.abs() > half_diag, "{what}: cell {i}: far {v}");
                        assert!(
                            f * v.signum() >= v.abs() - d - 1e-9,
                            "{what}: cell {i}: {f} against far {v}"
                        );
                    }
                }
            }
        }
        Some(p.pruned)
    }

    #[test]
    fn a_patched_grid_is_exact_for_the_edited_scene() {
        let before = town(0);
        for edit in 1..=5 {
            let pruned = check_patch(&before, &town(edit), &format!("town {edit}"));
            let pruned = pruned.unwrap_or_else(|| panic!("{edit}: no patch"));
            // Only an edit that lowers the plane's values keeps every cell near it.
            assert_eq!(
                pruned == 0,
                edit == 4,
                "{edit}: {pruned} cells pruned again"
            );
        }
    }

    /// On a chain of smooth unions, a sphere's edit within the cells' slack keeps them, and
    /// the patch is exact either way.
    #[test]
    fn a_patched_chain_of_smooth_unions_is_exact() {
        let before = chain(1.0, 0.0);
        let (bound, _) = split_unbounded(&before).expect("bounded");
        let c = build(&before, bound, None, |_| true).expect("grid");
        let slack: Vec<f64> = (0..c.cell.len())
            .filter(|&i| c.cell[i] != FAR)
            .map(|i| c.slack[i])
            .collect();
        let least = slack.iter().copied().fold(f64::INFINITY, f64::min);
        assert!(least > 0.0, "no slack");
        // Within every cell's slack: nothing pruned again.
        let tiny = 1.0 + 0.5 * least / 0.05;
        assert_eq!(check_patch(&before, &chain(tiny, 0.0), "tiny"), Some(0));
        // Larger: some cells pruned again, and still exact (or no patch).
        let mut patched = 0;
        for (grow, dx) in [
            (1.002, 0.0),
            (0.99, 0.0),
            (1.3, 0.0),
            (1.0, 0.05),
            (1.0, 0.3),
        ] {
            let what = format!("grow {grow}, move {dx}");
            if let Some(pruned) = check_patch(&before, &chain(grow, dx), &what) {
                assert!(pruned > 0, "{what}");
                patched += 1;
            }
        }
        assert!(patched >= 2, "{patched} patches");
    }

    /// A grid's cells as a rebuild reads them, ids numbering the keys of `table` (which
    /// takes the grid's new programs).
    fn previous(c: &Cells, table: &mut Vec<Key>) -> Previous {
        let ids: Vec<u32> = (c.keys.iter())
            .map(|k| {
                table.push(k.clone());
                table.len() as u32 - 1
            })
            .collect();
        let cell = (c.cell.iter())
            .map(|&e| match e {
                FAR => FAR,
                e if e & KEPT != 0 => e & !KEPT,
                e => ids[e as usize],
            })
            .collect();
        Previous {
            center: c.center,
            half: c.half,
            cell,
            far: c.far.clone(),
            upper: c.upper.clone(),
            slack: c.slack.clone(),
            ids: (table.iter().enumerate())
                .map(|(i, k)| (k.clone(), i as u32))
                .collect(),
        }
    }

    /// At 3 random points of each cell of `prev` (a grid of `prog`): a program cell (its key
    /// in `table`, restricted from `prog`, as the GPU reads kept programs with the scene's
    /// parameters) gives the scene's value within 1e-9; a far cell a distance bound that is
    /// never a hit.
    fn check_cells(prog: &Program, prev: &Previous, table: &[Key], what: &str) {
        let g = Geometry::of(prev.center, prev.half);
        let half_diag = 0.5 * g.cell_side * 3f64.sqrt();
        let ends = super::super::prune::subtree_ends(prog);
        let mut full = Evaluator::new(prog);
        let mut rng = crate::util::SplitMix64::new(what.len() as u64);
        for (i, &e) in prev.cell.iter().enumerate() {
            let centre = g.center_of(g.coords(i as u32));
            let cp = (e != FAR).then(|| {
                let origin: Vec<u32> = origin_of(&table[e as usize]).collect();
                super::super::prune::restrict(prog, &ends, &origin)
            });
            for _ in 0..3 {
                let off = DVec3::new(rng.unit(), rng.unit(), rng.unit());
                let q = centre + (off - 0.5) * g.cell_side;
                let f = full.eval(q);
                match &cp {
                    Some(cp) => {
                        let v = Evaluator::new(cp).eval(q);
                        assert!((v - f).abs() < 1e-9, "{what}: cell {i}: {v} != {f}");
                    }
                    None => {
                        let (v, d) = (prev.far[i], (q - centre).length());
                        assert!(v.abs() > half_diag, "{what}: cell {i}: far {v}");
                        assert!(
                            f * v.signum() >= v.abs() - d - 1e-9,
                            "{what}: cell {i}: {f} against far {v}"
                        );
                    }
                }
            }
        }
    }

    /// The grid `prev` (its tree `tree`) of `before` rebuilt for `after`.
    fn rebuilt((before, after): (&Program, &Program), (prev, tree): (&Previous, Node)) -> Cells {
        rebuilt_as((before, after), (prev, tree), false)
    }

    /// As `rebuilt`; `drag`: the edit is a step of a continuous one.
    fn rebuilt_as(
        (before, after): (&Program, &Program),
        (prev, tree): (&Previous, Node),
        drag: bool,
    ) -> Cells {
        let changed: Vec<bool> = (before.code.iter().zip(&after.code))
            .map(|(a, b)| a.op != b.op)
            .collect();
        let (bound, _) = split_unbounded(after).expect("bounded");
        rebuild(
            (after, before),
            (bound, None),
            |_| true,
            (prev, tree),
            (&changed, drag),
        )
        .expect("the same cube")
    }

    /// A grid proven for edits of the selected sphere (`prepare`) keeps its programs, and
    /// its first edit prunes fewer blocks again than that edit of the grid unprepared; every
    /// grid is exact for its scene.
    #[test]
    fn a_grid_prepared_for_a_selection_keeps_its_blocks_for_its_first_edit() {
        let (a, b) = (chain(1.0, 0.0), chain(1.01, 0.0));
        let (bound, _) = split_unbounded(&a).expect("bounded");
        let changed: Vec<bool> = (a.code.iter().zip(&b.code))
            .map(|(x, y)| x.op != y.op)
            .collect();
        // The sphere that `chain` edits, as the editor's selection.
        let sphere = changed.iter().position(|&c| c).expect("an edit");
        assert!(
            matches!(*a.code[sphere].op, Op::Prim(_)),
            "the edit is the sphere's"
        );
        let mut pruned = Vec::new();
        for prepared in [false, true] {
            let c = build(&a, bound, None, |_| true).expect("grid");
            let mut table = Vec::new();
            let prev = previous(&c, &mut table);
            let c = match prepared {
                false => c,
                true => {
                    let prepared = |tree, stop: &(dyn Fn() -> bool + Sync)| {
                        prepare(
                            &a,
                            (bound, None),
                            |_| true,
                            (&prev, tree),
                            ((sphere, 5e-4), stop),
                        )
                        .ok()
                    };
                    let p = prepared(c.tree, &|| false).expect("prepared");
                    assert!(p.programs.is_empty(), "the programs as they were");
                    assert!(p.blocks_pruned > 0, "nothing proven");
                    // Stopped (an edit waits): it prunes nothing, and the grid stays exact.
                    let q = prepared(p.tree, &|| true).expect("stopped");
                    assert_eq!(q.blocks_pruned, 0, "stopped at once");
                    let p = Cells { tree: q.tree, ..p };
                    assert_eq!(previous(&p, &mut table).cell, prev.cell, "the same cells");
                    p
                }
            };
            let prev = previous(&c, &mut table);
            check_cells(&a, &prev, &table, "prepared");
            let r = rebuilt((&a, &b), (&prev, c.tree));
            check_cells(&b, &previous(&r, &mut table), &table, "edited");
            pruned.push(r.blocks_pruned);
        }
        assert!(pruned[1] * 2 < pruned[0], "{pruned:?}");
    }

    /// The root blend's radius of the chain edited back and forth, the grid prepared for it
    /// first or not: every grid exact; prepared, the first edit prunes fewer blocks again;
    /// unprepared, the edit's repeat does (`Hot` for blends).
    #[test]
    fn blend_radius_edits_keep_the_blocks_their_proofs_cover() {
        let radii = [0.03, 0.0303, 0.03, 0.0303];
        let edits: Vec<Program> = radii
            .iter()
            .map(|&k| chain_blended(1.0, 0.0, [0.03, k]))
            .collect();
        let (bound, _) = split_unbounded(&edits[0]).expect("bounded");
        let mut pruned = Vec::new();
        for prepared in [false, true] {
            let mut c = build(&edits[0], bound, None, |_| true).expect("grid");
            let mut table = Vec::new();
            let mut prev = previous(&c, &mut table);
            if prepared {
                c = prepare(
                    &edits[0],
                    (bound, None),
                    |_| true,
                    (&prev, c.tree),
                    ((0, 1e-3), &|| false),
                )
                .ok()
                .expect("prepared");
                assert!(
                    c.programs.is_empty() && c.blocks_pruned > 0,
                    "nothing proven"
                );
                prev = previous(&c, &mut table);
            }
            let mut counts = Vec::new();
            for (k, pair) in edits.windows(2).enumerate() {
                c = rebuilt((&pair[0], &pair[1]), (&prev, c.tree));
                prev = previous(&c, &mut table);
                check_cells(&pair[1], &prev, &table, &format!("root radius edit {k}"));
                counts.push(c.blocks_pruned);
            }
            pruned.push(counts);
        }
        let (plain, prepared) = (&pruned[0], &pruned[1]);
        assert!(plain[2] < plain[0], "{pruned:?}");
        assert!(prepared[0] * 2 < plain[0], "{pruned:?}");
    }

    /// Edits of one sphere of the chain back and forth, growing on, then a jump: every grid
    /// is exact for its scene, and the blocks an edit prunes again are proven for the next
    /// edits of the same sphere (`Hot`): its repeat prunes fewer blocks than its first time,
    /// and so does its undo, measured from the values the proof was made at.
    #[test]
    fn blocks_pruned_again_for_an_object_keep_for_its_next_edits() {
        let grows = [1.0, 1.01, 1.0, 1.01, 1.0, 1.02, 1.03, 1.04, 1.5, 1.0];
        let edits: Vec<Program> = grows.iter().map(|&g| chain(g, 0.0)).collect();
        let (bound, _) = split_unbounded(&edits[0]).expect("bounded");
        let mut c = build(&edits[0], bound, None, |_| true).expect("grid");
        let mut table = Vec::new();
        let mut prev = previous(&c, &mut table);
        let mut pruned = Vec::new();
        for (k, pair) in edits.windows(2).enumerate() {
            let (before, after) = (&pair[0], &pair[1]);
            let what = format!("grow {} to {}", grows[k], grows[k + 1]);
            c = rebuilt((before, after), (&prev, c.tree));
            prev = previous(&c, &mut table);
            check_cells(after, &prev, &table, &what);
            pruned.push(c.blocks_pruned);
        }
        // 1 -> 1.01 again, and back again: each the second time.
        assert!(pruned[2] < pruned[0], "{pruned:?}");
        assert!(pruned[3] < pruned[1], "{pruned:?}");
        // The jump to 1.5 lies beyond every proof: at least as many as the first edit.
        assert!(pruned[7] >= pruned[0], "{pruned:?}");
    }

    /// A drag of one sphere of the chain, step by step: every grid is exact for its scene,
    /// and as a continuous edit (the widened programs, `prune::Moves::wide`) its steps after
    /// the first prune fewer blocks again than the same steps as separate edits do.
    #[test]
    fn a_drags_steps_keep_the_blocks_its_first_step_pruned_again() {
        let steps: Vec<Program> = (0..7).map(|k| chain(1.0, 0.01 * k as f64)).collect();
        let (bound, _) = split_unbounded(&steps[0]).expect("bounded");
        let mut later = Vec::new();
        for drag in [false, true] {
            let mut c = build(&steps[0], bound, None, |_| true).expect("grid");
            let mut table = Vec::new();
            let mut prev = previous(&c, &mut table);
            let mut pruned = Vec::new();
            for (k, pair) in steps.windows(2).enumerate() {
                c = rebuilt_as((&pair[0], &pair[1]), (&prev, c.tree), drag);
                prev = previous(&c, &mut table);
                check_cells(&pair[1], &prev, &table, &format!("drag {drag}, step {k}"));
                pruned.push(c.blocks_pruned);
            }
            later.push(pruned[1..].iter().sum::<usize>());
        }
        // Here 5,246 against 7,140 (molecule drags in the editor bench: 83-108 ms a step
        // against 140-230 ms); the blocks kept by their margins at the first step are pruned
        // again as the margins run out, either way.
        assert!(later[1] < later[0], "{later:?}");
    }

    /// A sequence of value edits, each rebuilt from the grid before: every grid is exact for
    /// its scene, and edits within the blocks' slack prune few blocks again (the slack each
    /// used up is carried on, so going back and forth ends in pruning).
    #[test]
    fn rebuilt_grids_are_exact_and_keep_the_blocks_within_their_slack() {
        for (name, edits) in [
            (
                "chain",
                [
                    (1.0, 0.0, [0.03; 2]),
                    (1.002, 0.0, [0.03; 2]),
                    (1.0, 0.0, [0.03; 2]),
                    (0.99, 0.0, [0.03; 2]),
                    (1.0, 0.05, [0.03; 2]),
                    (1.3, 0.0, [0.03; 2]),
                    // The root blend's radius (`spine_radius_edits`).
                    (1.3, 0.0, [0.03, 0.0301]),
                    // Every blend's: nested, their bounds add up.
                    (1.3, 0.0, [0.034, 0.034]),
                ]
                .map(|(g, dx, k)| chain_blended(g, dx, k))
                .to_vec(),
            ),
            ("town", (0..6).map(town).collect()),
        ] {
            let (bound, _) = split_unbounded(&edits[0]).expect("bounded");
            let mut c = build(&edits[0], bound, None, |_| true).expect("grid");
            let fresh_blocks = c.blocks_pruned;
            let mut table = Vec::new();
            let mut prev = previous(&c, &mut table);
            check_cells(&edits[0], &prev, &table, name);
            let mut kept = 0;
            for (k, pair) in edits.windows(2).enumerate() {
                let (before, after) = (&pair[0], &pair[1]);
                let what = format!("{name} edit {k}");
                c = rebuilt((before, after), (&prev, c.tree));
                prev = previous(&c, &mut table);
                check_cells(after, &prev, &table, &what);
                // Every blend's radius: a bound 59 times the root's, which keeps only the
                // blocks that hold no blend.
                if name == "chain" && k == edits.len() - 2 {
                    assert!(
                        c.blocks_pruned * 10 > fresh_blocks * 9,
                        "{what}: {}",
                        c.blocks_pruned
                    );
                    continue;
                }
                assert!(
                    c.blocks_pruned < fresh_blocks,
                    "{what}: {}",
                    c.blocks_pruned
                );
                kept += c.blocks_kept;
            }
            assert!(kept > 0, "{name}: no block kept");
        }
        // The chain's smallest edit (a radius +0.2 %) keeps most blocks unpruned.
        let (a, b) = (chain(1.0, 0.0), chain(1.002, 0.0));
        let (bound, _) = split_unbounded(&a).expect("bounded");
        let c = build(&a, bound, None, |_| true).expect("grid");
        let fresh = c.blocks_pruned;
        let prev = previous(&c, &mut Vec::new());
        let r = rebuilt((&a, &b), (&prev, c.tree));
        assert!(
            r.blocks_pruned * 4 < fresh,
            "pruned {} of {fresh}",
            r.blocks_pruned
        );
    }
}
