//! A lazily refined octree of pruned programs over the scene's bounding cube (Hart Sect.
//! 2.5.4, with Barbier et al.'s hierarchical pruning): each cell holds the program pruned for
//! a ball around it, built from its parent's on the first lookup that reaches it, so a cell
//! costs one evaluation of its parent's (already small) program. Outside the cube no surface
//! lies within the distance to the root's bounding sphere, which is returned without
//! evaluating anything (Hart Sect. 2.5.2).

use super::Accel;
use super::frustum::Frustum;
use super::prune::{Shape, ShapeOf, cost, prune_for_lookups, restrict, subtree_ends};
use crate::compile::{Bound, Op, Program};
use crate::eval::tape::{Pool, Tape};
use crate::eval::{CellBox, Local, Locate, Located};
use crate::scene::Camera;
use glam::DVec3;
use std::collections::HashMap;
use std::collections::hash_map::Entry;
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, OnceLock};

/// Cells whose program costs at most this many node evaluations are not split further.
const LEAF_COST: usize = 6;
/// Deepest level of a bounded scene's cube: 2^10 cells along each side.
const MAX_DEPTH: u32 = 10;
/// Pruning balls of a grid with local constants enclose their cell with this much room
/// (relative to the half-diagonal), so a locally valid program's cap never drops below a
/// third of the cell's size.
const BALL: f64 = 1.5;
/// Other grids' balls are the cells' own circumscribed spheres (to rounding): a cell's
/// program serves only points in its box, and every kept child costs pruning work at each
/// level below. The molecule at 160x120 pruned 16.5 M nodes in 9,055 cells with 1.5 and 8.1 M
/// in 7,856 with this (0.47 s against 0.31 s).
const BALL_EXACT: f64 = 1.0 + 1e-9;
/// Bytes that all cells may hold together, their programs included: past this, rays use the
/// deepest cell already built until the renderer's next pause, where `Grid::evict` drops the
/// cells used longest ago. Bounds memory and build time on scenes whose pruning saturates
/// (the molecule, framed as Fidget's, stays below it even at 2048x2048: `--octree-mb`
/// lowers it).
pub const BYTE_BUDGET: usize = 256 << 20;
/// What an eviction brings the cells down to, as a fraction of the budget: room for the
/// next rows' cells without evicting again at every pause.
const EVICT_TO: (usize, usize) = (5, 8);
/// The bytes each of a render's octrees may hold, of `total` for all: `tiles` has two (the
/// view's and the world's), which share it.
pub fn budget(accel: Accel, total: usize) -> usize {
    if accel.tiles { total / 2 } else { total }
}

/// Programs of at least this many nodes are shared by the cells that do not prune them to a
/// half; smaller ones by the cells that prune nothing. Small programs cost little memory
/// and their nodes may be expensive (noise counts one node): the default scene took 1.3 s
/// against 0.8 s at 320x240 when its cells shared at a quarter.
const SHARE_FROM: usize = 64;
/// Lookups a cell serves with its own program before lookups descend into its children (while
/// the budget is mostly free; see `Grid::split_after`).
/// Building a child costs a few evaluations of the cell's program through the evaluator (one
/// at its centre, the thresholds, the shape) and a tape; lookups evaluate tapes, several
/// times faster. Refining only cells used this often keeps the building within a small
/// factor of the evaluating it saves, where refining on the first lookup built 10 M nodes
/// (2 GB) for a 160x120 picture of the molecule whose rays then made 59 M node evaluations.
/// With tapes, 32 against 16: molecule 160x120 1.05 s against 1.19 s, 512x512 the same
/// (4.5 s), logo 320x240 0.67 s against 0.82 s, the city, trees and default scene the same.
pub const SPLIT_AFTER: u32 = 32;

/// Cells this shallow keep their programs, which the deeper cells' colours are taken from
/// (a cell's program equals the scene's in its ball, so in its descendants' too): at most
/// 585 programs, while the many deeper cells hold only their tapes.
const PROGRAM_DEPTH: u32 = 3;

/// A cell's program as it is held: its tape for values and its identity, the program itself
/// only where it cannot be rebuilt from the identity or colours are taken from it.
struct CellProgram {
    tape: Tape,
    /// `Pruned::key`: the scene indices of the nodes kept (the first `tape.nodes()`), and
    /// the key subsets of soft objects.
    key: Arc<[u32]>,
    local: bool,
    /// The program, where `restrict` would not rebuild it (soft objects that lost keys;
    /// locally valid values), or for `PROGRAM_DEPTH`.
    prog: Option<Program>,
    /// What building children needs, made when the first child is pruned from it, for its
    /// siblings (up to eight cells, more where cells share it): rebuilding it for each took
    /// longer than evaluating.
    rebuilt: OnceLock<Rebuilt>,
}

struct Rebuilt {
    /// The program, where `CellProgram::prog` holds none.
    prog: Option<Program>,
    /// `Tape::with_slots`'s: every node's value from the tape's steps, for pruning.
    slots: Vec<u32>,
}

impl CellProgram {
    /// The program `shape` pruned from `src`, named by `key` (whose first entries are its
    /// nodes' scene indices); it holds the program itself where `keep`.
    fn new(shape: &Shape, src: &Program, key: Arc<[u32]>, keep: bool, scene: &Scene) -> Self {
        let tape = Tape::new(&ShapeOf { shape, src }, &key[..shape.len()], &scene.pool);
        let held = keep || shape.local || shape.altered();
        CellProgram {
            tape,
            key,
            local: shape.local,
            prog: held.then(|| shape.program(src)),
            rebuilt: OnceLock::new(),
        }
    }

    /// The scene's own program.
    fn whole(scene: &Scene) -> Self {
        let origin: Vec<u32> = (0..scene.prog.len() as u32).collect();
        CellProgram {
            tape: Tape::new(&scene.prog, &origin, &scene.pool),
            key: origin.into(),
            local: false,
            prog: Some(scene.prog.clone()),
            rebuilt: OnceLock::new(),
        }
    }

    /// The scene indices of the nodes kept.
    fn origin(&self) -> &[u32] {
        &self.key[..self.tape.nodes()]
    }

    /// The program, rebuilt from the scene where it is not held, its tape's node slots, and
    /// the bytes that making them took.
    fn for_children(&self, scene: &Scene) -> (&Program, &[u32], usize) {
        let mut made = 0;
        let r = self.rebuilt.get_or_init(|| {
            let prog = match &self.prog {
                Some(_) => None,
                None => Some(restrict(&scene.prog, &scene.ends, self.origin())),
            };
            let of = prog
                .as_ref()
                .or(self.prog.as_ref())
                .expect("one of the two");
            let slots = Tape::with_slots(of, self.origin(), &scene.pool).1;
            made = prog.as_ref().map_or(0, program_bytes) + slots.len() * 4;
            Rebuilt { prog, slots }
        });
        let prog = r
            .prog
            .as_ref()
            .or(self.prog.as_ref())
            .expect("one of the two");
        (prog, &r.slots, made)
    }

    /// The bytes `for_children` made, once it has run.
    fn rebuilt_bytes(&self) -> usize {
        self.rebuilt.get().map_or(0, |r| {
            r.prog.as_ref().map_or(0, program_bytes) + r.slots.len() * 4
        })
    }

    fn bytes(&self) -> usize {
        use std::mem::size_of;
        size_of::<CellProgram>()
            + self.tape.bytes()
            + self.key.len() * size_of::<u32>()
            + self.prog.as_ref().map_or(0, program_bytes)
    }
}

fn program_bytes(prog: &Program) -> usize {
    use std::mem::size_of;
    prog.code.len() * size_of::<crate::compile::Instr>()
        + (prog.children.len() + prog.domain.len()) * size_of::<u32>()
}

/// What every cell reads of the scene.
struct Scene {
    prog: Program,
    pool: Arc<Pool>,
    /// `subtree_ends(&prog)`, for `restrict`.
    ends: Vec<u32>,
}

struct Cell {
    /// Shared with the parent where pruning did not halve it (see `Cell::new`), so memory
    /// follows the number of programs that pay for it.
    pruned: Arc<CellProgram>,
    /// `cost(&pruned.prog)`, kept for the children's sharing and saturation tests.
    cost: usize,
    center: DVec3,
    ball: f64,
    leaf: bool,
    /// The cell's program is its parent's: no memory of its own.
    shared: bool,
    /// A leaf the surface is far from, whose centre value is a distance bound valid
    /// everywhere (the parent's program was not a local one): lookups return
    /// `value − |p − centre|` without evaluating anything (Lipschitz 1).
    far: Option<f64>,
    /// Lookups served so far, counted up to `SPLIT_AFTER`.
    uses: AtomicU32,
    /// `Grid::clock` at the latest lookup this cell served (at the latest in its subtree,
    /// after an eviction): what `Grid::evict` keeps the most recent of.
    last: AtomicU32,
    kids: [OnceLock<Box<Cell>>; 8],
}

impl Cell {
    /// The cell at `at` (the centre and radius of a ball around it), pruned from `parent`'s
    /// program of cost `parent_cost`.
    /// Adds to `charge` the bytes of the parent's program if it had to be rebuilt.
    fn new(
        (parent, parent_cost): (&Arc<CellProgram>, usize),
        (scene, programs): (&Scene, &Programs),
        at: (DVec3, f64),
        (depth, max_depth): (u32, u32),
        (local, charge): (bool, &mut usize),
    ) -> Cell {
        let (center, radius) = at;
        let ball = radius * if local { BALL } else { BALL_EXACT };
        let up = parent;
        thread_local! {
            static SCRATCH: std::cell::Cell<(Vec<f64>, Vec<DVec3>, Vec<f64>)> =
                Default::default();
        }
        let (mut steps, mut pts, mut vals) = SCRATCH.take();
        // The parent's values at the centre, which pruning starts from.
        let v = up.tape.run(center, &mut steps, &mut pts);
        if !local && !up.local {
            // Where the surface is farther than twice the ball, lookups answer from the
            // centre value alone: no program is built or held.
            if v.is_finite() && v.abs() > 2.0 * ball {
                SCRATCH.set((steps, pts, vals));
                return Cell {
                    pruned: parent.clone(),
                    cost: parent_cost,
                    center,
                    ball,
                    leaf: true,
                    shared: true,
                    far: Some(v),
                    uses: AtomicU32::new(0),
                    last: AtomicU32::new(0),
                    kids: Default::default(),
                };
            }
        }
        let (from, slots, rebuilt) = up.for_children(scene);
        *charge += rebuilt;
        Tape::node_values(from, slots, &steps, &mut vals);
        let shape = prune_for_lookups(from, (&vals, &|k| pts[k as usize]), ball, local);
        SCRATCH.set((steps, pts, vals));
        let clear = empty_soft_clearance(&scene.prog, shape.op(from, 0), center);
        let c = shape.cost(from);
        let center_value = shape.center_value;
        // A cell whose pruning did not cut its parent's program to a half shares the
        // parent's, where that program is large (`SHARE_FROM`): memory goes to the programs
        // that pay for it, and the children prune from the smaller program. The molecule's
        // cells shrink by less than half per level until deep down. Sharing until a quarter
        // kept its octree within 256 MB when refinement was eager; since refinement waits
        // for `SPLIT_AFTER` lookups, sharing until a half prunes less from the large
        // programs: molecule 160x120 0.29-0.33 s against 0.33-0.40 s, 512x512 (framed as
        // Fidget's) 1.18-1.35 s against 1.34-1.51 s, peak 176 MB against 136 MB; until
        // three quarters, no faster and 215 MB.
        let shared = shape.local == up.local
            && if parent_cost >= SHARE_FROM {
                2 * c > parent_cost
            } else {
                c == parent_cost
            };
        let (pruned, shared) = if shared {
            (parent.clone(), true)
        } else {
            // The scene's indices of the nodes kept name the program (see `Programs`).
            // Locally valid programs are never shared: their nodes alone, without the
            // soft-object key sets that naming needs (formatting 1,000 keys per cell cost
            // the particles 20 %).
            let key = if shape.local {
                let origin = up.origin();
                shape.origin.iter().map(|&o| origin[o as usize]).collect()
            } else {
                shape.key(from, up.origin())
            };
            let from = (&shape, from);
            let (held, new) = programs.intern(from, key, depth <= PROGRAM_DEPTH, scene);
            (held, !new)
        };
        // Where the surface is farther than the ball, a ray crosses the cell in a step or two:
        // smaller cells would not be used enough to pay for their pruning.
        let far = center_value.abs() > 2.0 * ball;
        // Where halving the cell no longer shrinks the program much, deeper cells would cost
        // more to build than they save.
        let saturated = depth + MAX_DEPTH >= 6 + max_depth && 4 * c > 3 * parent_cost;
        let leaf = depth >= max_depth || c <= LEAF_COST || far || saturated || clear.is_some();
        let far = (far && !up.local && center_value.is_finite())
            .then_some(center_value)
            .or(clear);
        Cell {
            pruned,
            cost: if shared { parent_cost } else { c },
            center,
            ball,
            leaf,
            shared,
            far,
            uses: AtomicU32::new(0),
            last: AtomicU32::new(0),
            kids: Default::default(),
        }
    }

    /// What lookups in this cell use: its tape for values, and for colours its program or,
    /// where it holds none, `colours` (the deepest ancestor's that does).
    fn local<'a>(&'a self, colours: &'a Program) -> Local<'a> {
        Local {
            prog: self.pruned.prog.as_ref().unwrap_or(colours),
            tape: Some(&self.pruned.tape),
            valid_in: self.pruned.local.then_some((self.center, self.ball)),
        }
    }
}

/// The space a grid's octree divides, as a unit cube.
enum Space {
    /// A cube of the world (minimum corner, side).
    Cube { min: DVec3, side: f64 },
    /// The camera's view frustum: cells are tiles of the picture and slabs of depth.
    View(Frustum),
}

impl Space {
    /// The unit cubes the space is made of (the roots of the octrees).
    fn roots(&self) -> usize {
        match self {
            Space::Cube { .. } => 1,
            Space::View(f) => f.slabs(),
        }
    }

    /// `p` as its root and its coordinates in that root's unit cube, or `None` outside.
    #[inline]
    fn unit(&self, p: DVec3) -> Option<(usize, DVec3)> {
        match self {
            Space::Cube { min, side } => {
                let rel = (p - *min) / *side;
                (rel.min_element() >= 0.0 && rel.max_element() < 1.0).then_some((0, rel))
            }
            Space::View(f) => {
                let q = f.unit(p)?;
                let slab = (q.z as usize).min(f.slabs() - 1);
                Some((slab, q - DVec3::Z * slab as f64))
            }
        }
    }

    /// The centre and radius of a ball around the cell `lo .. lo + side` of root `root`.
    fn ball(&self, root: usize, lo: DVec3, side: f64) -> (DVec3, f64) {
        match self {
            Space::Cube { min, side: s } => (
                *min + (lo + DVec3::splat(0.5 * side)) * *s,
                side * s * 0.5 * 3f64.sqrt(),
            ),
            Space::View(f) => f.ball(lo + DVec3::Z * root as f64, side),
        }
    }

    /// A box of the world (minimum corner, side) where the cell's answer holds: the cell
    /// itself in a cube, and for a piece of the frustum (not a box) the cube inscribed in
    /// the ball its program was pruned for, which that program serves as well.
    fn answer_box(&self, lo: DVec3, side: f64, cell: &Cell) -> (DVec3, f64) {
        match self {
            Space::Cube { min, side: s } => (*min + lo * *s, side * s),
            Space::View(_) => {
                let half = cell.ball / 3f64.sqrt() * (1.0 - 1e-9);
                (cell.center - DVec3::splat(half), 2.0 * half)
            }
        }
    }
}

pub struct Grid {
    space: Space,
    /// One octree per unit cube of the space.
    roots: Vec<Cell>,
    bound: Option<Bound>,
    local: bool,
    max_depth: u32,
    scene: Scene,
    /// Every program a cell holds, by the nodes it keeps.
    programs: Programs,
    /// Bytes the cells built so far hold, at most `bytes`; `full` once a cell did not fit.
    held: AtomicUsize,
    bytes: usize,
    full: AtomicBool,
    /// Advanced by the renderer as each band of rows starts (`Grid::next_band`); cells keep
    /// its value at their latest lookup (`Cell::last`).
    clock: AtomicU32,
    /// Cells `evict` dropped so far.
    evicted: usize,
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
        bytes: usize,
    ) -> Option<Grid> {
        (accel.prune || accel.segment || accel.tiles).then(|| {
            let near = 2.0 * (camera.eye - camera.target).length();
            let reach = max_distance.clamp(near, 1e6);
            let fallback = ((camera.eye, reach), near);
            Grid::with_budget(prog, fallback, accel.segment, bytes)
        })
    }

    /// The octree over the root's bounding sphere or, for an unbounded scene, over a cube of
    /// half-size `fallback.1` around `fallback.0` with cells down to `fine / 2^10` there.
    /// `local`: use local Lipschitz constants.
    pub fn new(prog: &Program, fallback: (DVec3, f64), fine: f64, local: bool) -> Grid {
        Grid::with_budget(prog, (fallback, fine), local, BYTE_BUDGET)
    }

    /// As `new`, holding at most `bytes` in cells.
    pub fn with_budget(
        prog: &Program,
        (fallback, fine): ((DVec3, f64), f64),
        local: bool,
        bytes: usize,
    ) -> Grid {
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
        let space = Space::Cube {
            min: center - DVec3::splat(half),
            side: 2.0 * half,
        };
        Grid::over(prog, space, (local, max_depth), bytes)
    }

    /// The octree over the view frustum `f` (tiles of the picture, slabs of depth), holding
    /// at most `bytes` in cells. Points outside the frustum are not its (see `Grid::holds`).
    pub fn for_view(prog: &Program, f: Frustum, bytes: usize) -> Grid {
        Grid::over(prog, Space::View(f), (false, MAX_DEPTH), bytes)
    }

    fn over(prog: &Program, space: Space, (local, max_depth): (bool, u32), bytes: usize) -> Grid {
        let bound = prog.root().info.bound.filter(|b| b.radius.is_finite());
        let programs = Programs::default();
        let scene = Scene {
            prog: prog.clone(),
            pool: Arc::new(Pool::new(prog)),
            ends: subtree_ends(prog),
        };
        let whole = Arc::new(CellProgram::whole(&scene));
        let roots = (0..space.roots())
            .map(|i| {
                Cell::new(
                    (&whole, cost(prog)),
                    (&scene, &programs),
                    space.ball(i, DVec3::ZERO, 1.0),
                    (0, max_depth),
                    (local, &mut 0),
                )
            })
            .collect();
        Grid {
            space,
            roots,
            bound,
            local,
            max_depth,
            scene,
            programs,
            held: AtomicUsize::new(0),
            bytes,
            full: AtomicBool::new(false),
            clock: AtomicU32::new(0),
            evicted: 0,
        }
    }

    /// Whether `p` lies in the space the cells divide.
    pub fn holds(&self, p: DVec3) -> bool {
        self.space.unit(p).is_some()
    }

    /// Lookups a cell serves before it is refined: `SPLIT_AFTER` while a quarter of the
    /// budget is spent, doubling with each eighth spent past that (up to 16x), so that the
    /// last of the memory goes to the cells used most. Molecule at 512x512: 34.5 s with 16
    /// throughout, 17.3 s with 64 (but the city at 320x240 2.8-3.1 s against 1.9-2.6 s),
    /// 18.4 s this way (the city as with 16).
    fn split_after(&self) -> u32 {
        let spent = 8 * self.held.load(Ordering::Relaxed) / self.bytes.max(1);
        SPLIT_AFTER << spent.saturating_sub(2).min(4)
    }

    /// Bytes the cells built so far hold (the roots and their programs not counted).
    pub fn bytes_held(&self) -> usize {
        self.held.load(Ordering::Relaxed)
    }

    /// Cells `evict` has dropped so far.
    pub fn evicted(&self) -> usize {
        self.evicted
    }

    /// Whether the budget is full or nearly (past 7/8): what `evict` acts on.
    pub fn wants_eviction(&self) -> bool {
        self.full.load(Ordering::Relaxed) || 8 * self.bytes_held() >= 7 * self.bytes
    }

    /// Starts a new band of rows: the lookups from now on are the most recent.
    pub fn next_band(&self) {
        self.clock.fetch_add(1, Ordering::Relaxed);
    }

    /// Where the budget is full (or nearly), drops the subtrees whose latest lookup is the
    /// oldest until the cells hold at most `EVICT_TO` of it (or only the latest band's are
    /// left, where those fit), and lets refinement go on where the rays are now. It takes the grid
    /// exclusively, so no lookup holds a cell: the renderer calls it between waves of
    /// bands, which makes the octree's memory a budget with eviction rather than a cap on
    /// refinement. Returns the cells dropped.
    pub fn evict(&mut self) -> usize {
        if !self.wants_eviction() {
            return 0;
        }
        let held = *self.held.get_mut();
        // Each cell's stamp becomes the latest in its subtree (a cell is kept while any of
        // its descendants is); `freed[s]`: the bytes of the cells whose subtree's is `s`.
        let mut freed = vec![0usize; *self.clock.get_mut() as usize + 1];
        for root in &mut self.roots {
            latest_in_subtree(root, &mut freed);
        }
        // The latest band's cells are dropped last, only where they alone would keep the
        // octree past 7/8 of its budget: the next rows need them most, but keeping them
        // then would stop refinement for the rest of the picture (molecule 512x512 with
        // 16 MB: 5.4-5.5 s keeping them, 3.4-3.7 s dropping them; with 32 MB, where they
        // fit, 2.1-2.3 s keeping them, 2.5-2.8 s dropping them).
        let target = self.bytes / EVICT_TO.1 * EVICT_TO.0;
        let (mut left, mut oldest_kept) = (held, 0);
        for (s, &b) in freed[..freed.len() - 1].iter().enumerate() {
            if left <= target {
                break;
            }
            left = left.saturating_sub(b);
            oldest_kept = s as u32 + 1;
        }
        if 8 * left >= 7 * self.bytes {
            oldest_kept = freed.len() as u32;
        }
        let mut dropped = 0;
        if oldest_kept > 0 {
            for root in &mut self.roots {
                dropped += drop_older(root, oldest_kept);
            }
        }
        // Programs no cell holds any more leave the table of shared ones, and the bytes
        // are counted again exactly (the estimate above charged shared programs once each).
        self.programs
            .by_key
            .get_mut()
            .unwrap_or_else(|e| e.into_inner())
            .retain(|_, p| Arc::strong_count(p) > 1);
        let now = self.count_bytes();
        *self.held.get_mut() = now;
        *self.full.get_mut() = now >= self.bytes;
        self.evicted += dropped;
        dropped
    }

    /// The bytes of every cell below the roots and of every program they hold (each once),
    /// with the parents' programs rebuilt for their children, as `lookup` charges them.
    fn count_bytes(&self) -> usize {
        let mut seen = std::collections::HashSet::new();
        let mut total = 0;
        // The roots and their programs are not charged, but what was rebuilt from those is.
        for root in &self.roots {
            if seen.insert(Arc::as_ptr(&root.pruned)) {
                total += root.pruned.rebuilt_bytes();
            }
        }
        for root in &self.roots {
            for kid in root.kids.iter().filter_map(OnceLock::get) {
                total += subtree_bytes(kid, &mut seen);
            }
        }
        total
    }
}

/// Sets every cell's `last` below and at `cell` to the latest in its subtree, adding each
/// cell's own bytes (its programs' where it holds its own) under that stamp in `freed`, the
/// roots' excepted. Returns `cell`'s.
fn latest_in_subtree(cell: &mut Cell, freed: &mut [usize]) -> u32 {
    let mut latest = *cell.last.get_mut();
    for kid in cell.kids.iter_mut().filter_map(OnceLock::get_mut) {
        let s = latest_in_subtree(kid, freed);
        let own = std::mem::size_of::<Cell>() + if kid.shared { 0 } else { kid.pruned.bytes() };
        freed[(s as usize).min(freed.len() - 1)] += own;
        latest = latest.max(s);
    }
    *cell.last.get_mut() = latest;
    latest
}

/// Drops every subtree below `cell` whose latest lookup came before `oldest_kept`; returns
/// the cells dropped.
fn drop_older(cell: &mut Cell, oldest_kept: u32) -> usize {
    let mut dropped = 0;
    for slot in &mut cell.kids {
        let Some(kid) = slot.get_mut() else { continue };
        if *kid.last.get_mut() < oldest_kept {
            dropped += cells_in(kid);
            slot.take();
        } else {
            dropped += drop_older(kid, oldest_kept);
        }
    }
    dropped
}

fn cells_in(cell: &Cell) -> usize {
    1 + cell
        .kids
        .iter()
        .filter_map(OnceLock::get)
        .map(|k| cells_in(k))
        .sum::<usize>()
}

/// The bytes of `cell` and its subtree, counting each program not yet `seen` once.
fn subtree_bytes(cell: &Cell, seen: &mut std::collections::HashSet<*const CellProgram>) -> usize {
    let mut total = std::mem::size_of::<Cell>();
    if seen.insert(Arc::as_ptr(&cell.pruned)) {
        total += cell.pruned.bytes() + cell.pruned.rebuilt_bytes();
    }
    for kid in cell.kids.iter().filter_map(OnceLock::get) {
        total += subtree_bytes(kid, seen);
    }
    total
}

/// The view's octree for the points it holds, the world's for the rest (shadow rays leave
/// the view), or the bounding sphere's distance where there is none.
pub struct ViewFirst<'a> {
    pub view: &'a Grid,
    pub rest: Option<&'a Grid>,
}

impl Locate for ViewFirst<'_> {
    fn locate(&self, p: DVec3) -> Result<Option<Local<'_>>, f64> {
        self.locate_in_box(p).0
    }

    fn bound(&self) -> Option<Bound> {
        self.view.bound
    }

    fn locate_in_box(&self, p: DVec3) -> (Located<'_>, Option<CellBox>) {
        self.view.lookup(p).unwrap_or_else(|| match self.rest {
            Some(rest) => rest.locate_in_box(p),
            None => (self.view.outside(p), None),
        })
    }
}

/// For a cell whose soft-object root kept no key of positive weight: the radius around
/// `center` free of the support of every positive key of the scene (a soft-object node at
/// its root). The field is at most zero there, below the threshold, so no surface lies
/// within it, and rays skip the whole stretch, across cells.
fn empty_soft_clearance(scene: &Program, cell_root: &Op, center: DVec3) -> Option<f64> {
    let (
        Op::SoftObjects {
            keys, threshold, ..
        },
        Op::SoftObjects { keys: all, .. },
    ) = (cell_root, &*scene.code[0].op)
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

/// The cells' programs by their identity (`Pruned::key`), so that cells whose pruning keeps
/// the same nodes share one program (neighbouring cells of the molecule keep the same few
/// spheres). Locally valid programs hold only in their own ball and are never shared.
#[derive(Default)]
struct Programs {
    by_key: Mutex<HashMap<Arc<[u32]>, Arc<CellProgram>>>,
}

impl Programs {
    /// The program equal to `p` that a cell already holds, or `p` itself with its tape
    /// (holding the program too where `keep`), and whether it is new.
    fn intern(
        &self,
        (shape, src): (&Shape, &Program),
        key: Vec<u32>,
        keep: bool,
        scene: &Scene,
    ) -> (Arc<CellProgram>, bool) {
        let key: Arc<[u32]> = key.into();
        let make = |key| Arc::new(CellProgram::new(shape, src, key, keep, scene));
        if shape.local {
            return (make(key), true);
        }
        if let Some(held) = self.lock().get(&key) {
            return (held.clone(), false);
        }
        // The tape is built outside the lock; a duplicate built meanwhile by another thread
        // gives way to the first.
        let made = make(key.clone());
        match self.lock().entry(key) {
            Entry::Occupied(held) => (held.get().clone(), false),
            Entry::Vacant(slot) => (slot.insert(made).clone(), true),
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, HashMap<Arc<[u32]>, Arc<CellProgram>>> {
        self.by_key.lock().unwrap_or_else(|e| e.into_inner())
    }
}

impl Locate for Grid {
    fn locate(&self, p: DVec3) -> Result<Option<Local<'_>>, f64> {
        self.locate_in_box(p).0
    }

    /// The root's bounding sphere, where the scene has one (the whole surface is inside).
    fn bound(&self) -> Option<Bound> {
        self.bound
    }

    /// As `Grid::lookup`; outside the grid's space, the root's bounding sphere's distance.
    fn locate_in_box(&self, p: DVec3) -> (Located<'_>, Option<CellBox>) {
        self.lookup(p).unwrap_or_else(|| (self.outside(p), None))
    }
}

impl Grid {
    /// The cell at `p` (built on the way down where it is due), or `None` outside the
    /// grid's space. A leaf cell's program serves its whole box for good (leaves are never
    /// split), and so does every cell once the budget is spent (nothing is split any more),
    /// so its box is returned (for a far cell, with its centre value); cells still serving
    /// lookups before their split return none.
    pub fn lookup(&self, p: DVec3) -> Option<(Located<'_>, Option<CellBox>)> {
        let (root, rel) = self.space.unit(p)?;
        let split_after = self.split_after();
        let mut cell = &self.roots[root];
        // The deepest program held on the way down: colours of cells that hold none.
        let mut colours = &self.scene.prog;
        // The cell's corner and side in unit coordinates.
        let mut lo = DVec3::ZERO;
        let mut side = 1.0;
        let mut depth = 0;
        while !cell.leaf {
            if let Some(prog) = &cell.pruned.prog {
                colours = prog;
            }
            // A cell serves its first lookups itself (its program is valid in its ball,
            // which holds the whole cell), and is refined once they would pay for it.
            if cell.uses.load(Ordering::Relaxed) < split_after {
                cell.uses.fetch_add(1, Ordering::Relaxed);
                break;
            }
            side *= 0.5;
            depth += 1;
            let mid = lo + DVec3::splat(side);
            let (bx, by, bz) = (rel.x >= mid.x, rel.y >= mid.y, rel.z >= mid.z);
            let o = bx as usize | (by as usize) << 1 | (bz as usize) << 2;
            lo = DVec3::new(
                if bx { mid.x } else { lo.x },
                if by { mid.y } else { lo.y },
                if bz { mid.z } else { lo.z },
            );
            let parent = cell;
            let local = self.local;
            // New cells are built while the budget lasts; each charges its own bytes and
            // those of its program (one that shares its parent's program holds none). The
            // first that does not fit is dropped and ends the building.
            if let Some(kid) = parent.kids[o].get() {
                cell = kid;
                continue;
            }
            if self.full.load(Ordering::Relaxed) {
                break;
            }
            // The parent's program, if rebuilt for this child, is charged with it (if the
            // child does not fit, it stays with the parent uncharged: one per thread).
            let mut rebuilt = 0;
            let kid = Cell::new(
                (&parent.pruned, parent.cost),
                (&self.scene, &self.programs),
                self.space.ball(root, lo, side),
                (depth, self.max_depth),
                (local, &mut rebuilt),
            );
            let bytes = std::mem::size_of::<Cell>()
                + rebuilt
                + if kid.shared { 0 } else { kid.pruned.bytes() };
            let charged = self
                .held
                .fetch_update(Ordering::Relaxed, Ordering::Relaxed, |held| {
                    (held + bytes <= self.bytes).then_some(held + bytes)
                });
            if charged.is_err() {
                self.full.store(true, Ordering::Relaxed);
                break;
            }
            if parent.kids[o].set(Box::new(kid)).is_err() {
                // Another thread built it meanwhile: its copy stands.
                self.held.fetch_sub(bytes, Ordering::Relaxed);
            }
            cell = parent.kids[o].get().expect("set above");
        }
        // The clock is read and the stamp written only when it moved: lookups share the
        // upper cells, and a store to each at every lookup would bounce their cache lines
        // between cores.
        let now = self.clock.load(Ordering::Relaxed);
        if cell.last.load(Ordering::Relaxed) != now {
            cell.last.store(now, Ordering::Relaxed);
        }
        if let Some(v) = cell.far {
            // |v| > 2 ball > |p − centre|: the bound keeps the centre's sign, in all the
            // cell (a leaf).
            let r = (p - cell.center).length();
            let (lo, side) = self.space.answer_box(lo, side, cell);
            return Some((
                Err(crate::eval::far_bound(v, r)),
                Some((lo, side, Some((cell.center, v)))),
            ));
        }
        // Once the budget is spent no cell is refined again: every cell's answer is final,
        // and the evaluator may keep its box too (the molecule's mesh, whose octree fills
        // the budget, walked from the root at every sample).
        let settled = cell.leaf || self.full.load(Ordering::Relaxed);
        let (lo, side) = self.space.answer_box(lo, side, cell);
        Some((
            Ok(Some(cell.local(colours))),
            settled.then_some((lo, side, None)),
        ))
    }

    /// What a lookup outside the grid's space answers: the root's bounding sphere's
    /// distance, or the scene's own program.
    fn outside(&self, p: DVec3) -> Located<'_> {
        match self.bound {
            Some(b) => Err(b.distance(p)),
            None => Ok(None),
        }
    }
}
