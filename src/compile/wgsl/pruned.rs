//! Pruned code for large scenes: the looped interpreter ([`super::looped`]) over a grid of
//! cells, each with the scene's program pruned for it (`accel::cells`, Barbier et al. 2025).
//! An evaluation finds its point's cell and interprets that cell's (small) program; outside
//! the grid's cube, the distance to the bounded part's sphere stands for it (with the
//! scene's unbounded part, a ground plane, evaluated beside). The shader's text depends only
//! on the scene's node kinds and the deepest cell program, so most edits rewrite the buffer.
//!
//! Parameter buffer: the grid header (cube minimum, cell side; cells per side, outside
//! program or -1; sphere centre and radius), the cell table (each cell's program's first
//! word, or -1 and its far bound), the scene's parameters (which the programs read), then
//! the programs' blocks ([`looped::block`]) and the outside program's. A value edit rebuilds
//! the grid from the one before and patches its buffer ([`rebuild`]).

use super::looped::{self, Looped};
use crate::accel::cells::{self, Cells, FAR, KEPT, Key, Node, Previous};
use crate::accel::prune::cost;
use crate::compile::{Bound, Program};
use crate::util::WordMap;

/// Words of the grid header.
const GRID_HEADER: usize = 12;

/// The most bytes the grid's parameter buffer may take: WebGPU's default storage binding
/// limit (128 MiB).
const MAX_BYTES: usize = 128 << 20;

/// A grid's parameter buffer, and where its programs lie in it.
pub struct Grid {
    pub params: Vec<f32>,
    pub layout: Layout,
    /// What a value edit's quick patch of this grid reads (`patch`).
    pub snapshot: std::sync::Arc<Snapshot>,
    /// The case numbering its blocks were written with, which its shader's switches are
    /// written from (made once per grid: the texts of every node's WGSL).
    pub switches: looped::Switches,
}

/// What [`patch`] reads of a grid: its cells (program ids being slots), each slot's key,
/// and what its shader was written for.
pub struct Snapshot {
    prev: Previous,
    keys: Vec<Key>,
    frames: usize,
    switches: u64,
    eval_cost: u32,
}

/// A value edit's quick grid: the buffer, the most nodes one evaluation costs, cells pruned
/// again, milliseconds.
pub struct Patched {
    pub params: Vec<f32>,
    pub eval_cost: u32,
    pub pruned: usize,
    pub ms: f64,
}

/// After a value edit from `before_prog` (the program of the grid `snap`, whose buffer is
/// `params`) to `prog`: the grid's buffer made exact for `prog` at once, the scene's
/// parameters patched and only the cells near the edited objects pruned again
/// (`cells::patch`), for the same shader. `None` where that does not apply; the rebuild
/// (`rebuild`) then is the only way.
pub fn patch(
    prog: &Program,
    before_prog: &Program,
    params: &[f32],
    snap: &Snapshot,
) -> Option<Patched> {
    use rayon::prelude::*;
    let start = std::time::Instant::now();
    let changed = changed_nodes(before_prog, prog)?;
    let n = snap.prev.cell.len();
    let table = GRID_HEADER + 2 * n;
    // The cells beside the buffer: its copy with the scene's parameters, and the case
    // numbering (the same as the grid's, or no patch).
    // The buffer is copied only for a patch (the molecule's edits get none: 30 MB).
    let ((sw, offsets, scene), p) = rayon::join(
        || {
            let (offsets, scene) = scene_table(prog);
            (looped::switches(prog), offsets, scene)
        },
        || cells::patch((prog, before_prog), &snap.prev, &snap.keys, &changed),
    );
    let p = p?;
    if table + scene.len() > params.len() {
        return None;
    }
    let mut out = params.to_vec();
    out[table..table + scene.len()].copy_from_slice(&scene);
    if sw.fingerprint() != snap.switches {
        return None;
    }
    // The new programs' blocks, appended.
    let events: Vec<looped::Events> = (p.programs.par_iter())
        .map(|(q, _)| looped::Events::of(q))
        .collect();
    let mut starts = Vec::with_capacity(events.len());
    let mut eval_cost = snap.eval_cost;
    let mut at = out.len();
    for ((q, _), e) in p.programs.iter().zip(&events) {
        // The shader's frame stack must hold it.
        if e.depth() > snap.frames || !looped::fits(q) {
            return None;
        }
        eval_cost = eval_cost.max(super::eval_cost_of(q, e.loop_cost()));
        starts.push(at);
        at += block_len(q, e);
    }
    if at * 4 > MAX_BYTES {
        return None;
    }
    let shared = Some((table, offsets.as_slice()));
    let blocks: Vec<Vec<f32>> = (p.programs.par_iter().zip(&events).zip(&starts))
        .map(|(((q, origin), e), &s)| looped::block_of(q, e, &sw, origin, s, shared))
        .collect();
    out.resize(at, 0.0);
    for (b, &s) in blocks.iter().zip(&starts) {
        out[s..s + b.len()].copy_from_slice(b);
    }
    for &(i, id) in &p.cells {
        put_cell(&mut out, i as usize, Ok(starts[id as usize]));
    }
    for &(i, v) in &p.far {
        put_cell(&mut out, i as usize, Err(v));
    }
    out[8..12].copy_from_slice(&sphere_words(&p.bound));
    Some(Patched {
        params: out,
        eval_cost,
        pruned: p.pruned,
        ms: start.elapsed().as_secs_f64() * 1e3,
    })
}

/// One program's block in a grid's parameter buffer.
#[derive(Clone)]
struct Slot {
    start: usize,
    /// Words the slot spans (a rewritten slot keeps its span, its new block may be shorter).
    words: usize,
    key: Key,
    /// Node evaluations (`prune::cost`), interpreter cost (`super::eval_cost`), frames.
    cost: usize,
    eval: u32,
    frames: usize,
}

/// Where a grid's programs lie in its parameter buffer, and what a rebuild after a value
/// edit needs of the grid (`rebuild`): a rebuild writes only the programs it pruned anew,
/// into blocks no cell uses any more or at the end, and points the other cells at the
/// blocks already there.
#[derive(Clone)]
pub struct Layout {
    slots: Vec<Slot>,
    /// Per slot, whether a cell or the outside uses it.
    live: Vec<bool>,
    /// The grid's cube and cells, program ids being slots.
    prev: Previous,
    tree: Option<Node>,
    /// The case numbering the blocks were written with (`looped::Switches::fingerprint`).
    switches: u64,
    /// Wall time of the pruning, and the blocks it pruned and kept.
    pub prune_ms: f64,
    pub blocks_pruned: usize,
    pub blocks_kept: usize,
}

impl Layout {
    fn live_slots(&self) -> impl Iterator<Item = &Slot> {
        self.slots
            .iter()
            .zip(&self.live)
            .filter(|(_, l)| **l)
            .map(|(s, _)| s)
    }

    /// What a quick patch reads (ids are not needed: it keeps no program by key).
    fn snapshot(&self) -> Snapshot {
        let p = &self.prev;
        Snapshot {
            prev: Previous {
                center: p.center,
                half: p.half,
                cell: p.cell.clone(),
                far: p.far.clone(),
                upper: p.upper.clone(),
                slack: p.slack.clone(),
                ids: WordMap::default(),
            },
            keys: self.slots.iter().map(|s| s.key.clone()).collect(),
            frames: self.frames(),
            switches: self.switches,
            eval_cost: self.eval_cost(),
        }
    }

    /// The deepest frame nesting of a program in use (the shader's frame stack).
    pub fn frames(&self) -> usize {
        self.live_slots().map(|s| s.frames).max().unwrap_or(0)
    }

    /// Per cell, the key of its program, or its far bound: equal for grids that evaluate
    /// alike (a rebuild must give what a build afresh gives).
    pub fn cells(&self) -> Vec<Result<Key, f64>> {
        let p = &self.prev;
        (p.cell.iter().zip(&p.far))
            .map(|(&c, &far)| match c {
                FAR => Err(far),
                c => Ok(self.slots[c as usize].key.clone()),
            })
            .collect()
    }

    /// The most node evaluations (events and list entries) one evaluation costs.
    pub fn eval_cost(&self) -> u32 {
        self.live_slots().map(|s| s.eval).max().unwrap_or(1)
    }

    /// Cells, distinct programs in use, the costliest's node evaluations and the mean over
    /// the cells (far cells cost none).
    pub fn stats(&self) -> (usize, usize, usize, f64) {
        let cells = &self.prev.cell;
        let sum: usize = cells
            .iter()
            .filter(|&&c| c != FAR)
            .map(|&c| self.slots[c as usize].cost)
            .sum();
        (
            cells.len(),
            self.live_slots().count(),
            self.live_slots().map(|s| s.cost).max().unwrap_or(0),
            sum as f64 / cells.len().max(1) as f64,
        )
    }
}

/// The grid pruned code of `prog` needs: `None` for other code, see [`grid_of`].
pub fn grid_for(prog: &Program, code: super::Code) -> Option<Grid> {
    (code == super::Code::Pruned)
        .then(|| grid_of(prog))
        .flatten()
}

/// The grid of `prog` and its buffer, or `None` where the scene has no bounded part, a
/// cell's program nests too deep for the interpreter or the buffer would be too large.
pub fn grid_of(prog: &Program) -> Option<Grid> {
    let (bound, outside) = parts(prog)?;
    let c = cells::build(prog, bound, outside, looped::fits)?;
    write((prog, looped::switches(prog)), c, None)
}

/// A program with each node's index in the scene's program.
type Sub = (Program, Vec<u32>);

/// The bounded part's sphere and the program of what lies outside it.
fn parts(prog: &Program) -> Option<(Bound, Option<Sub>)> {
    let (bound, unbounded) = cells::split_unbounded(prog)?;
    let outside = (!unbounded.is_empty()).then(|| cells::subprogram(prog, &unbounded));
    if outside.as_ref().is_some_and(|(p, _)| !looped::fits(p)) {
        return None;
    }
    Some((bound, outside))
}

/// After a value edit from `before_prog` to `prog` (the same topology): the grid rebuilt
/// from `before`'s (`cells::rebuild`: only blocks whose program changed are pruned again)
/// and its buffer, `before`'s parameters patched. `None` where the edit changed the
/// topology, the case numbering or the cube, or the buffer would outgrow its limit: build
/// afresh then. The new buffer is written into `spare` (a buffer no longer used, or an
/// empty one): a fresh allocation of the molecule's 30 MB faults its pages in, 9 ms more
/// than the copy into pages already there (1.4 ms).
pub fn rebuild(
    prog: &Program,
    before_prog: &Program,
    before: (&[f32], Layout),
    (spare, drag): (Vec<f32>, bool),
) -> Option<Grid> {
    let (params, mut layout) = before;
    let changed = changed_nodes(before_prog, prog)?;
    let sw = looped::switches(prog);
    if sw.fingerprint() != layout.switches {
        return None;
    }
    // Programs read the scene's parameters from its table, but for soft objects, which hold
    // their own: a program holding a changed one is stale.
    let soft = |o: usize| matches!(*prog.code[o].op, crate::compile::Op::SoftObjects { .. });
    if (0..prog.len()).any(|o| changed[o] && soft(o)) {
        let stale = |k: &Key| cells::origin_of(k).any(|o| changed[o as usize] && soft(o as usize));
        layout.prev.ids.retain(|k, _| !stale(k));
    }
    let (bound, outside) = parts(prog)?;
    let tree = layout.tree.take()?;
    let c = cells::rebuild(
        (prog, before_prog),
        (bound, outside),
        looped::fits,
        (&layout.prev, tree),
        (&changed, drag),
    )?;
    write((prog, sw), c, Some((params, layout, spare)))
}

/// Proves `layout`'s blocks (the grid of `prog`, unchanged) for edits of the object that
/// holds node `node` by steps of `step`, or of the radius of the spine blend it is
/// (`cells::prepare`): its first edit then finds them proven. The buffer and the cells stay as they are; only the block tree changes. Returns
/// the blocks pruned again, or `None` where nothing was proven (the tree as before; where the
/// pruning found a program the grid lacks, the new tree, whose blocks of that program a
/// rebuild prunes again, as it does any block whose program the grid lacks).
pub fn prepare(
    prog: &Program,
    layout: &mut Layout,
    (node, step): (usize, f64),
    stop: &(dyn Fn() -> bool + Sync),
) -> Option<usize> {
    let (bound, outside) = parts(prog)?;
    let tree = layout.tree.take()?;
    let c = cells::prepare(
        prog,
        (bound, outside),
        looped::fits,
        (&layout.prev, tree),
        ((node, step), stop),
    );
    match c {
        Ok(c) => {
            layout.tree = Some(c.tree);
            c.programs.is_empty().then_some(c.blocks_pruned)
        }
        Err(tree) => {
            layout.tree = tree;
            None
        }
    }
}

/// Whether `a` and `b` differ in values only (an edit of one is a value edit).
pub fn same_topology(a: &Program, b: &Program) -> bool {
    a.code.len() == b.code.len()
        && a.children == b.children
        && a.n_points == b.n_points
        && a.code.iter().zip(&b.code).all(|(x, y)| {
            x.kids == y.kids
                && x.pt_in == y.pt_in
                && x.pt_out == y.pt_out
                && std::mem::discriminant(&*x.op) == std::mem::discriminant(&*y.op)
        })
}

/// Per node, whether the edit from `a` to `b` changed it; `None` where the topology differs.
fn changed_nodes(a: &Program, b: &Program) -> Option<Vec<bool>> {
    same_topology(a, b).then(|| {
        (a.code.iter().zip(&b.code))
            .map(|(x, y)| x.op != y.op || x.color != y.color || x.warned != y.warned)
            .collect()
    })
}

/// Words of a program's block (as `looped::block` writes it) in a grid's buffer.
fn block_len(p: &Program, events: &looped::Events) -> usize {
    let own: usize = (0..p.code.len())
        .filter(|&i| matches!(*p.code[i].op, crate::compile::Op::SoftObjects { .. }))
        .map(|i| super::param_count(&p.code[i].op, p.kids(i).is_empty()))
        .sum();
    (4 + 4 * events.entries() + own + p.code.len()).div_ceil(4) * 4
}

/// Each node's parameter offset, and the scene's parameter table the programs read (padded
/// to whole vec4s).
fn scene_table(prog: &Program) -> (Vec<u32>, Vec<f32>) {
    let (offsets, _) = super::param_offsets(prog);
    let mut scene = Vec::new();
    super::params::node_params(prog, &mut scene);
    scene.resize(scene.len().div_ceil(4) * 4, 0.0);
    (offsets, scene)
}

/// The header's words for the bounded part's sphere (outside the cube, its distance).
fn sphere_words(b: &Bound) -> [f32; 4] {
    let c = b.center;
    [c.x as f32, c.y as f32, c.z as f32, b.radius as f32]
}

/// Cell `i`'s entry in the cell table: its program's first word, or -1 and its far bound.
fn put_cell(out: &mut [f32], i: usize, entry: Result<usize, f64>) {
    let words = match entry {
        Ok(start) => [start as f32, 0.0],
        Err(far) => [-1.0, far as f32],
    };
    out[GRID_HEADER + 2 * i..GRID_HEADER + 2 * i + 2].copy_from_slice(&words);
}

/// Writes the buffer of `cells`: afresh, or (`before`) into a copy of the previous buffer
/// (made in the spare buffer given), each new program in the smallest block no cell uses
/// any more that holds it, or appended.
fn write(
    (prog, sw): (&Program, looped::Switches),
    cells: Cells,
    before: Option<(&[f32], Layout, Vec<f32>)>,
) -> Option<Grid> {
    let n = cells.cell.len();
    let table = GRID_HEADER + 2 * n;
    let (offsets, scene) = scene_table(prog);
    let (mut out, mut slots, mut ids) = match before {
        Some((params, layout, mut out)) => {
            out.clear();
            out.extend_from_slice(params);
            (out, layout.slots, layout.prev.ids)
        }
        None => (
            vec![0.0; table + scene.len()],
            Vec::new(),
            WordMap::default(),
        ),
    };
    out[table..table + scene.len()].copy_from_slice(&scene);
    let mut live = vec![false; slots.len()];
    for &c in &cells.cell {
        if c != FAR && c & KEPT != 0 {
            live[(c & !KEPT) as usize] = true;
        }
    }
    let mut free: Vec<usize> = (0..slots.len()).filter(|&s| !live[s]).collect();
    free.sort_by_key(|&s| slots[s].words);
    let shared = Some((table, offsets.as_slice()));
    let mut place = |p: &Program, origin: &[u32], key: Key, out: &mut Vec<f32>| -> u32 {
        let events = looped::Events::of(p);
        let len = block_len(p, &events);
        let slot = match free.iter().position(|&s| slots[s].words >= len) {
            Some(f) => {
                let s = free.remove(f);
                // The key may name a newer block by now.
                if ids.get(&slots[s].key) == Some(&(s as u32)) {
                    ids.remove(&slots[s].key);
                }
                s
            }
            None => {
                slots.push(Slot {
                    start: out.len(),
                    words: len,
                    key: key.clone(),
                    cost: 0,
                    eval: 0,
                    frames: 0,
                });
                out.resize(out.len() + len, 0.0);
                live.push(false);
                slots.len() - 1
            }
        };
        let start = slots[slot].start;
        let b = looped::block_of(p, &events, &sw, origin, start, shared);
        out[start..start + b.len()].copy_from_slice(&b);
        slots[slot] = Slot {
            start,
            words: slots[slot].words,
            key,
            cost: cost(p),
            eval: super::eval_cost_of(p, events.loop_cost()),
            frames: events.depth(),
        };
        live[slot] = true;
        slot as u32
    };
    let new_slot: Vec<u32> = cells
        .programs
        .iter()
        .zip(&cells.keys)
        .map(|((p, origin), key)| place(p, origin, key.clone(), &mut out))
        .collect();
    // Not a cell's program: no key finds it.
    let outside = cells
        .outside
        .as_ref()
        .map(|(p, origin)| place(p, origin, Key::from([u32::MAX]), &mut out));
    for (key, &s) in cells.keys.iter().zip(&new_slot) {
        ids.insert(key.clone(), s);
    }
    if out.len() * 4 > MAX_BYTES {
        return None;
    }
    let start = |s: u32| slots[s as usize].start as f32;
    let min = cells.center - glam::DVec3::splat(cells.half);
    out[..8].copy_from_slice(&[
        min.x as f32,
        min.y as f32,
        min.z as f32,
        (2.0 * cells.half / cells.side as f64) as f32,
        cells.side as f32,
        outside.map_or(-1.0, start),
        0.0,
        0.0,
    ]);
    out[8..GRID_HEADER].copy_from_slice(&sphere_words(&cells.bound));
    let mut cell_slots = Vec::with_capacity(n);
    for (i, (&id, &far)) in cells.cell.iter().zip(&cells.far).enumerate() {
        let slot = match id {
            FAR => FAR,
            id if id & KEPT != 0 => id & !KEPT,
            id => new_slot[id as usize],
        };
        cell_slots.push(slot);
        let entry = match slot {
            FAR => Err(far),
            s => Ok(slots[s as usize].start),
        };
        put_cell(&mut out, i, entry);
    }
    let layout = Layout {
        slots,
        live,
        prev: Previous {
            center: cells.center,
            half: cells.half,
            cell: cell_slots,
            far: cells.far,
            upper: cells.upper,
            slack: cells.slack,
            ids,
        },
        tree: Some(cells.tree),
        switches: sw.fingerprint(),
        prune_ms: cells.prune_ms,
        blocks_pruned: cells.blocks_pruned,
        blocks_kept: cells.blocks_kept,
    };
    let snapshot = std::sync::Arc::new(layout.snapshot());
    Some(Grid {
        params: out,
        layout,
        snapshot,
        switches: sw,
    })
}

/// The scene functions of `grid`: locate the cell, interpret its program.
pub fn functions(prog: &Program, grid: &Grid) -> Looped {
    let frames = grid.layout.frames();
    let mut l = looped::interpreter(prog, &grid.switches, frames);
    l.functions.push_str(&format!(
        "// The program for p: its cell's (x), or outside the cube the unbounded part's, or none
// (x < 0), with a bound that stands for the rest (y): +inf in a cell with a program, the
// far cell's centre bound less the distance to the centre, outside the cube the bounded
// part's sphere distance.
fn locate(p: vec3<f32>) -> vec2<f32> {{
    let g0 = pget4(0u);
    let g1 = pget4(4u);
    let q = (p - g0.xyz) / g0.w;
    let side = g1.x;
    if (all(q >= vec3<f32>(0.0)) && all(q < vec3<f32>(side))) {{
        let c = vec3<u32>(q);
        let s = u32(side);
        let k = {GRID_HEADER}u + 2u * (c.x + s * (c.y + s * c.z));
        let start = pget(k);
        if (start >= 0.0) {{
            return vec2<f32>(start, bitcast<f32>(0x7f800000u));
        }}
        let v = pget(k + 1u);
        let r = length(p - (g0.xyz + (vec3<f32>(c) + 0.5) * g0.w));
        return vec2<f32>(-1.0, sign(v) * (abs(v) - r));
    }}
    let g2 = pget4(8u);
    return vec2<f32>(g1.y, length(p - g2.xyz) - g2.w);
}}

fn sdf(p: vec3<f32>) -> f32 {{
    let at = locate(p);
    if (at.x < 0.0) {{
        return at.y;
    }}
    return min(scene_eval(p, false, u32(at.x)).w, at.y);
}}

fn sdf_color(p: vec3<f32>) -> vec3<f32> {{
    let at = locate(p);
    if (at.x < 0.0) {{
        HIT_LEAF = 0xffffffffu;
        return vec3<f32>(0.0);
    }}
    return scene_eval(p, true, u32(at.x)).xyz;
}}
"
    ));
    l
}
