//! A lazily refined octree of pruned programs over the scene's bounding cube (Hart Sect.
//! 2.5.4, with Barbier et al.'s hierarchical pruning): each cell holds the program pruned for
//! a ball around it, built from its parent's on the first lookup that reaches it, so a cell
//! costs one evaluation of its parent's (already small) program. Outside the cube no surface
//! lies within the distance to the root's bounding sphere, which is returned without
//! evaluating anything (Hart Sect. 2.5.2).

use super::Accel;
use super::prune::{Pruned, cost, prune};
use crate::compile::{Bound, Op, Program};
use crate::eval::{Local, Locate};
use crate::scene::Camera;
use glam::DVec3;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, OnceLock};

/// Cells whose program costs at most this many node evaluations are not split further.
const LEAF_COST: usize = 6;
/// Deepest level of a bounded scene's cube: 2^10 cells along each side.
const MAX_DEPTH: u32 = 10;
/// Pruning balls enclose their cell with this much room (relative to the half-diagonal), so
/// a locally valid program's cap never drops below a third of the cell's size.
const BALL: f64 = 1.5;
/// Nodes that all cells' programs may hold together (about 200 bytes each, so 2 GB at most):
/// past this, rays use the deepest cell already built. Bounds memory and build time on scenes
/// whose pruning saturates (the molecule reaches it: 3,030 node evaluations per pixel against
/// 12,816 with 4 M; the city takes 740 MB and the assets far less).
const NODE_BUDGET: usize = 10_000_000;

struct Cell {
    /// Shared with the parent where pruning removed nothing more (the top levels of big
    /// scenes), so memory follows the number of distinct programs.
    pruned: Arc<Pruned>,
    /// `cost(&pruned.prog)`, kept for the budget and the children's saturation test.
    cost: usize,
    center: DVec3,
    ball: f64,
    leaf: bool,
    /// The leaf's program is its parent's (nothing more was pruned): no memory of its own.
    shared: bool,
    /// A leaf the surface is far from, whose centre value is a distance bound valid
    /// everywhere (the parent's program was not a local one): lookups return
    /// `value − |p − centre|` without evaluating anything (Lipschitz 1).
    far: Option<f64>,
    kids: [OnceLock<Box<Cell>>; 8],
}

impl Cell {
    /// The cell at `at` (centre, side), pruned from `parent`'s program of cost `parent_cost`.
    fn new(
        (parent, parent_cost): (&Arc<Pruned>, usize),
        scene: &Program,
        at: (DVec3, f64),
        (depth, max_depth): (u32, u32),
        local: bool,
    ) -> Cell {
        let (center, side) = at;
        let ball = side * 0.5 * 3f64.sqrt() * BALL;
        if !local && !parent.local {
            // Where the surface is farther than twice the ball, lookups answer from the
            // centre value alone: no program is built or held.
            let v = crate::eval::Evaluator::new(&parent.prog).eval(center);
            if v.is_finite() && v.abs() > 2.0 * ball {
                return Cell {
                    pruned: parent.clone(),
                    cost: parent_cost,
                    center,
                    ball,
                    leaf: true,
                    shared: true,
                    far: Some(v),
                    kids: Default::default(),
                };
            }
        }
        let mut pruned = Arc::new(prune(&parent.prog, center, ball, local));
        let clear = empty_soft_clearance(scene, &pruned.prog, center);
        let c = cost(&pruned.prog);
        let center_value = pruned.center_value;
        // A cell that pruned nothing more shares its parent's program. (Sharing until pruning
        // halves the program fits more cells in the budget, but on the molecule it made
        // building slower than the node evaluations it saved: 3.66 s against 3.26 s.)
        let shared = c == parent_cost && pruned.local == parent.local;
        if shared {
            pruned = parent.clone();
        }
        // Where the surface is farther than the ball, a ray crosses the cell in a step or two:
        // smaller cells would not be used enough to pay for their pruning.
        let far = center_value.abs() > 2.0 * ball;
        // Where halving the cell no longer shrinks the program much, deeper cells would cost
        // more to build than they save.
        let saturated = depth + MAX_DEPTH >= 6 + max_depth && 4 * c > 3 * parent_cost;
        let leaf = depth >= max_depth || c <= LEAF_COST || far || saturated || clear.is_some();
        let far = (far && !parent.local && center_value.is_finite())
            .then_some(center_value)
            .or(clear);
        Cell {
            pruned,
            cost: c,
            center,
            ball,
            leaf,
            shared,
            far,
            kids: Default::default(),
        }
    }

    fn local(&self) -> Local<'_> {
        Local {
            prog: &self.pruned.prog,
            valid_in: self.pruned.local.then_some((self.center, self.ball)),
        }
    }
}

pub struct Grid {
    min: DVec3,
    side: f64,
    root: Cell,
    bound: Option<Bound>,
    local: bool,
    max_depth: u32,
    /// The scene's program (for the clearance of empty soft-object cells).
    scene: Program,
    /// Nodes left of `NODE_BUDGET`.
    budget: AtomicUsize,
}

impl Grid {
    /// The grid a render with `accel` uses, if any. An unbounded scene (a ground plane) gets a
    /// cube around the eye that every ray stays in until it leaves the yonder sphere
    /// (`max_distance`), refined deep enough that cells near the target are as fine as in a
    /// cube of twice the camera's distance: far cells skip evaluation (their centre value
    /// bounds them), so the sky costs nothing.
    pub fn for_render(
        prog: &Program,
        camera: &Camera,
        max_distance: f64,
        accel: Accel,
    ) -> Option<Grid> {
        (accel.prune || accel.segment).then(|| {
            let near = 2.0 * (camera.eye - camera.target).length();
            let reach = max_distance.clamp(near, 1e6);
            Grid::new(prog, (camera.eye, reach), near, accel.segment)
        })
    }

    /// The octree over the root's bounding sphere or, for an unbounded scene, over a cube of
    /// half-size `fallback.1` around `fallback.0` with cells down to `fine / 2^10` there.
    /// `local`: use local Lipschitz constants.
    pub fn new(prog: &Program, fallback: (DVec3, f64), fine: f64, local: bool) -> Grid {
        let bound = prog.root().info.bound.filter(|b| b.radius.is_finite());
        let (center, half, max_depth) = match bound {
            // A quarter of the radius to spare, so outside the cube the sphere is far enough
            // away for a long step.
            Some(b) => (b.center, 1.25 * b.radius.max(1e-6), MAX_DEPTH),
            None => {
                let half = fallback.1.max(1e-6);
                let extra = (half / fine.max(1e-6)).log2().ceil().clamp(0.0, 8.0) as u32;
                (fallback.0, half, MAX_DEPTH + extra)
            }
        };
        let side = 2.0 * half;
        Grid {
            min: center - DVec3::splat(half),
            side,
            root: Cell::new(
                (
                    &Arc::new(Pruned {
                        prog: prog.clone(),
                        local: false,
                        center_value: f64::INFINITY,
                        origin: (0..prog.code.len() as u32).collect(),
                    }),
                    cost(prog),
                ),
                prog,
                (center, side),
                (0, max_depth),
                local,
            ),
            bound,
            local,
            max_depth,
            scene: prog.clone(),
            budget: AtomicUsize::new(NODE_BUDGET),
        }
    }
}

/// For a cell whose soft-object root kept no key of positive weight: the radius around
/// `center` free of the support of every positive key of the scene (a soft-object node at
/// its root). The field is at most zero there, below the threshold, so no surface lies
/// within it, and rays skip the whole stretch, across cells.
fn empty_soft_clearance(scene: &Program, cell: &Program, center: DVec3) -> Option<f64> {
    let (
        Op::SoftObjects {
            keys, threshold, ..
        },
        Op::SoftObjects { keys: all, .. },
    ) = (&cell.code[0].op, &scene.code[0].op)
    else {
        return None;
    };
    if *threshold <= 0.0 || keys.iter().any(|k| k.weight > 0.0) {
        return None;
    }
    let clearance = all
        .iter()
        .filter(|k| k.weight > 0.0)
        .map(|k| (k.center - center).length() - k.radius)
        .fold(f64::INFINITY, f64::min);
    clearance.is_finite().then_some(clearance)
}

impl Locate for Grid {
    fn locate(&self, p: DVec3) -> Result<Option<Local<'_>>, f64> {
        let rel = (p - self.min) / self.side;
        if !(rel.min_element() >= 0.0 && rel.max_element() < 1.0) {
            return match self.bound {
                Some(b) => Err(b.distance(p)),
                None => Ok(None),
            };
        }
        let mut cell = &self.root;
        let mut lo = self.min;
        let mut side = self.side;
        let mut depth = 0;
        while !cell.leaf {
            side *= 0.5;
            depth += 1;
            let mid = lo + DVec3::splat(side);
            let (bx, by, bz) = (p.x >= mid.x, p.y >= mid.y, p.z >= mid.z);
            let o = bx as usize | (by as usize) << 1 | (bz as usize) << 2;
            lo = DVec3::new(
                if bx { mid.x } else { lo.x },
                if by { mid.y } else { lo.y },
                if bz { mid.z } else { lo.z },
            );
            let parent = cell;
            let local = self.local;
            // New cells are built while the budget lasts; each charges the nodes it holds of
            // its own (one that shares its parent's program holds none).
            if parent.kids[o].get().is_none() && self.budget.load(Ordering::Relaxed) == 0 {
                break;
            }
            cell = parent.kids[o].get_or_init(|| {
                let c = lo + DVec3::splat(side * 0.5);
                let cell = Cell::new(
                    (&parent.pruned, parent.cost),
                    &self.scene,
                    (c, side),
                    (depth, self.max_depth),
                    local,
                );
                let held = if cell.shared {
                    0
                } else {
                    cell.pruned.prog.len()
                };
                let _ = self
                    .budget
                    .fetch_update(Ordering::Relaxed, Ordering::Relaxed, |left| {
                        Some(left.saturating_sub(held))
                    });
                Box::new(cell)
            });
        }
        if let Some(v) = cell.far {
            // |v| > 2 ball > |p − centre|: the bound keeps the centre's sign.
            let r = (p - cell.center).length();
            return Err(if v > 0.0 { v - r } else { v + r });
        }
        Ok(Some(cell.local()))
    }
}
