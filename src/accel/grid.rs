//! A lazily refined octree of pruned programs over the scene's bounding cube (Hart Sect.
//! 2.5.4, with Barbier et al.'s hierarchical pruning): each cell holds the program pruned for
//! a ball around it, built from its parent's on the first lookup that reaches it, so a cell
//! costs one evaluation of its parent's (already small) program. Outside the cube no surface
//! lies within the distance to the root's bounding sphere, which is returned without
//! evaluating anything (Hart Sect. 2.5.2).

use super::Accel;
use super::prune::{Pruned, cost, prune};
use crate::compile::{Bound, Program};
use crate::eval::{Local, Locate};
use crate::scene::Camera;
use glam::DVec3;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, OnceLock};

/// Cells whose program costs at most this many node evaluations are not split further.
const LEAF_COST: usize = 6;
/// Deepest level: 2^10 cells along each side of the cube.
const MAX_DEPTH: u32 = 10;
/// Pruning balls enclose their cell with this much room (relative to the half-diagonal), so
/// a locally valid program's cap never drops below a third of the cell's size.
const BALL: f64 = 1.5;
/// Nodes that all cells' programs may hold together (about 300 bytes each): past this, rays
/// use the deepest cell already built. Bounds memory and build time on scenes whose pruning
/// saturates (long chains of smooth unions keep many near-equidistant operands relevant).
const NODE_BUDGET: usize = 4_000_000;

struct Cell {
    /// Shared with the parent where pruning removed nothing more (the top levels of big
    /// scenes), so memory follows the number of distinct programs.
    pruned: Arc<Pruned>,
    /// `cost(&pruned.prog)`, kept for the budget and the children's saturation test.
    cost: usize,
    center: DVec3,
    ball: f64,
    leaf: bool,
    kids: [OnceLock<Box<Cell>>; 8],
}

impl Cell {
    /// The cell at `at` (centre, side), pruned from `parent`'s program of cost `parent_cost`.
    fn new(
        (parent, parent_cost): (&Arc<Pruned>, usize),
        at: (DVec3, f64),
        depth: u32,
        local: bool,
    ) -> Cell {
        let (center, side) = at;
        let ball = side * 0.5 * 3f64.sqrt() * BALL;
        let mut pruned = Arc::new(prune(&parent.prog, center, ball, local));
        let c = cost(&pruned.prog);
        let center_value = pruned.center_value;
        if c == parent_cost && pruned.local == parent.local {
            pruned = parent.clone();
        }
        // Where the surface is farther than the ball, a ray crosses the cell in a step or two:
        // smaller cells would not be used enough to pay for their pruning.
        let far = center_value.abs() > 2.0 * ball;
        // Where halving the cell no longer shrinks the program much, deeper cells would cost
        // more to build than they save.
        let saturated = depth >= 6 && 4 * c > 3 * parent_cost;
        let leaf = depth >= MAX_DEPTH || c <= LEAF_COST || far || saturated;
        Cell {
            pruned,
            cost: c,
            center,
            ball,
            leaf,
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
    /// Nodes left of `NODE_BUDGET`.
    budget: AtomicUsize,
}

impl Grid {
    /// The grid a render with `accel` uses, if any: unbounded scenes get a cube reaching twice
    /// the camera's distance around its target, where most steps happen.
    pub fn for_render(prog: &Program, camera: &Camera, accel: Accel) -> Option<Grid> {
        (accel.prune || accel.segment).then(|| {
            let reach = 2.0 * (camera.eye - camera.target).length();
            Grid::new(prog, (camera.target, reach), accel.segment)
        })
    }

    /// The octree over the root's bounding sphere (or, for an unbounded scene, over a cube of
    /// half-size `fallback.1` around `fallback.0`). `local`: use local Lipschitz constants.
    pub fn new(prog: &Program, fallback: (DVec3, f64), local: bool) -> Grid {
        let bound = prog.root().info.bound.filter(|b| b.radius.is_finite());
        let (center, half) = match bound {
            // A quarter of the radius to spare, so outside the cube the sphere is far enough
            // away for a long step.
            Some(b) => (b.center, 1.25 * b.radius.max(1e-6)),
            None => (fallback.0, fallback.1.max(1e-6)),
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
                    }),
                    cost(prog),
                ),
                (center, side),
                0,
                local,
            ),
            bound,
            local,
            budget: AtomicUsize::new(NODE_BUDGET),
        }
    }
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
            // A new cell holds at most its parent's nodes: charge those before building it.
            if parent.kids[o].get().is_none()
                && self
                    .budget
                    .fetch_update(Ordering::Relaxed, Ordering::Relaxed, |left| {
                        left.checked_sub(parent.cost)
                    })
                    .is_err()
            {
                break;
            }
            cell = parent.kids[o].get_or_init(|| {
                let c = lo + DVec3::splat(side * 0.5);
                Box::new(Cell::new(
                    (&parent.pruned, parent.cost),
                    (c, side),
                    depth,
                    local,
                ))
            });
        }
        Ok(Some(cell.local()))
    }
}
