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

use super::prune::{Pruned, cost, prune};
use crate::compile::{Bound, Op, Program};
use glam::DVec3;
use rayon::prelude::*;
use std::collections::HashMap;
use std::sync::Arc;

/// A cell the surface is far from (see `Cells::far`).
pub const FAR: u32 = u32::MAX;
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
    /// Half the cube's side; the cube is centred on the sphere.
    pub half: f64,
    /// Cells per side.
    pub side: u32,
    /// Per cell (x + side * (y + side * z)), its index into `programs`, or [`FAR`].
    pub cell: Vec<u32>,
    /// Per far cell, a distance bound at its centre whose magnitude exceeds the cell's
    /// half-diagonal (negative inside): a point p of the cell is at least |value| − |p − c|
    /// from the surface, with no evaluation (Lipschitz 1; zero elsewhere).
    pub far: Vec<f64>,
    /// The distinct programs, with each node's index in the scene's program.
    pub programs: Vec<(Program, Vec<u32>)>,
    /// Outside the cube: the scene's unbounded part (its root's unbounded children) when it
    /// has one, with its scene program indices; otherwise the sphere's distance alone.
    pub outside: Option<(Program, Vec<u32>)>,
    /// Wall time of the pruning, in milliseconds.
    pub prune_ms: f64,
}

impl Cells {
    /// Node evaluations of the costliest cell program.
    pub fn max_cost(&self) -> usize {
        self.programs
            .iter()
            .map(|(p, _)| cost(p))
            .max()
            .unwrap_or(0)
    }

    /// Mean node evaluations of a cell's program, over the cells.
    pub fn mean_cost(&self) -> f64 {
        let costs: Vec<usize> = self.programs.iter().map(|(p, _)| cost(p)).collect();
        let sum: usize = self
            .cell
            .iter()
            .filter(|&&c| c != FAR)
            .map(|&c| costs[c as usize])
            .sum();
        sum as f64 / self.cell.len().max(1) as f64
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
    if !matches!(prog.code[0].op, Op::Union) {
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
    let start = std::time::Instant::now();
    let side = 1u32 << DEPTH;
    let half = bound.radius * CUBE;
    let g = Geometry {
        min: bound.center - DVec3::splat(half),
        cell_side: 2.0 * half / side as f64,
        side,
    };
    let root = Pruned {
        prog: prog.clone(),
        local: false,
        center_value: 0.0,
        origin: (0..prog.code.len() as u32).collect(),
    };
    // The top two levels in order, then their blocks in parallel, each interning its own
    // programs; the parts merge into one table.
    let mut top = Part::default();
    let mut tasks = Vec::new();
    g.refine(
        &Arc::new(root),
        [0, 0, 0],
        side,
        side / 4,
        &mut top,
        &mut tasks,
    );
    let parts: Vec<Part> = tasks
        .into_par_iter()
        .map(|(parent, at, size)| {
            let mut part = Part::default();
            g.refine(&parent, at, size, 0, &mut part, &mut Vec::new());
            part
        })
        .collect();
    let n = (side as usize).pow(3);
    let mut cell = vec![0u32; n];
    let mut far = vec![0.0; n];
    let mut programs = Vec::new();
    let mut index: HashMap<Vec<u32>, u32> = HashMap::new();
    for part in std::iter::once(top).chain(parts) {
        let ids: Vec<u32> = part
            .programs
            .into_iter()
            .map(|(key, prog, origin)| {
                *index.entry(key).or_insert_with(|| {
                    programs.push((prog, origin));
                    programs.len() as u32 - 1
                })
            })
            .collect();
        for (i, id) in part.cells {
            cell[i as usize] = ids[id as usize];
        }
        for (i, v) in part.far {
            cell[i as usize] = FAR;
            far[i as usize] = v;
        }
    }
    if !programs.iter().all(|(p, _)| fits(p)) {
        return None;
    }
    Some(Cells {
        bound,
        half,
        side,
        cell,
        far,
        programs,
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

/// The cells one block of the grid filled: (cell, program in `programs`), far cells
/// (cell, centre bound), and its distinct programs with their keys.
#[derive(Default)]
struct Part {
    cells: Vec<(u32, u32)>,
    far: Vec<(u32, f64)>,
    programs: Vec<(Vec<u32>, Program, Vec<u32>)>,
    index: HashMap<Vec<u32>, u32>,
}

impl Part {
    fn intern(&mut self, p: Pruned) -> u32 {
        let mut key = p.origin.clone();
        // Soft objects may have lost keys: their subset is part of the identity.
        for ins in &p.prog.code {
            if let Op::SoftObjects { keys, .. } = &ins.op {
                let h = crate::compile::wgsl::hash(&format!("{keys:?}"));
                key.extend([u32::MAX, h as u32, (h >> 32) as u32]);
            }
        }
        if let Some(&id) = self.index.get(&key) {
            return id;
        }
        let id = self.programs.len() as u32;
        self.index.insert(key.clone(), id);
        self.programs.push((key, p.prog, p.origin));
        id
    }
}

impl Geometry {
    fn cells(&self, at: [u32; 3], size: u32) -> impl Iterator<Item = ([u32; 3], u32)> + '_ {
        let s = self.side;
        (at[2]..at[2] + size).flat_map(move |z| {
            (at[1]..at[1] + size).flat_map(move |y| {
                (at[0]..at[0] + size).map(move |x| ([x, y, z], x + s * (y + s * z)))
            })
        })
    }

    /// Fills the block of `size`³ cells at `at` (cell coordinates) from `parent`, the program
    /// pruned for a ball around the enclosing block. Blocks of `split` cells are not
    /// refined here but handed to `tasks` (with their parent's program).
    fn refine(
        &self,
        parent: &Pruned,
        at: [u32; 3],
        size: u32,
        split: u32,
        part: &mut Part,
        tasks: &mut Vec<(Arc<Pruned>, [u32; 3], u32)>,
    ) {
        let extent = self.cell_side * size as f64;
        let center = self.min
            + DVec3::new(at[0] as f64, at[1] as f64, at[2] as f64) * self.cell_side
            + DVec3::splat(0.5 * extent);
        let ball = 0.5 * extent * 3f64.sqrt() * BALL;
        let mut pruned = prune(&parent.prog, center, ball, false);
        let v = pruned.center_value;
        if v.is_finite() && v.abs() > 2.0 * ball {
            // The surface is farther than the ball: every cell of the block gets the bound
            // at its own centre, through the block's (at least a ball more than its
            // half-diagonal, so never a hit).
            for ([x, y, z], i) in self.cells(at, size) {
                let c =
                    self.min + (DVec3::new(x as f64, y as f64, z as f64) + 0.5) * self.cell_side;
                part.far
                    .push((i, v.signum() * (v.abs() - (c - center).length())));
            }
            return;
        }
        // Indices in the scene's program, through the parent's.
        for o in &mut pruned.origin {
            *o = parent.origin[*o as usize];
        }
        if size == 1 || cost(&pruned.prog) <= LEAF_COST {
            let id = part.intern(pruned);
            part.cells
                .extend(self.cells(at, size).map(|(_, i)| (i, id)));
            return;
        }
        let h = size / 2;
        let pruned = Arc::new(pruned);
        for k in 0..8u32 {
            let sub = [
                at[0] + h * (k & 1),
                at[1] + h * ((k >> 1) & 1),
                at[2] + h * (k >> 2),
            ];
            if h == split {
                tasks.push((pruned.clone(), sub, h));
            } else {
                self.refine(&pruned, sub, h, split, part, tasks);
            }
        }
    }
}

/// The program of the root union's children `kids` of `prog` (their union, or the one child),
/// with each node's index in `prog`.
pub fn subprogram(prog: &Program, kids: &[u32]) -> (Program, Vec<u32>) {
    match kids {
        [k] => super::objects::subprogram_with(prog, *k as usize, prog.kids(*k as usize)),
        _ => super::objects::subprogram_with(prog, 0, kids),
    }
}
