//! Edge-collapse simplification of a closed, manifold mesh, each collapse checked against
//! the scene: marching tetrahedra cut every cell into six tetrahedra, so a flat face of a
//! box or a gently curved patch comes out as hundreds of slivers where a few triangles
//! would lie as close to the surface.
//!
//! An edge collapses into one vertex on the surface (the edge's midpoint or an end, pulled
//! onto f = 0 by Newton steps along the gradient) only if the mesh stays what the mesher
//! promises and the checks measure:
//! - manifold and closed: the link condition (the ends share exactly the two neighbours of
//!   the edge's triangles), so no edge gains a third face and no fold closes up;
//! - the new vertex within the tolerance, |f| <= T (the f64 evaluator, exact for exact
//!   scenes);
//! - every changed triangle within the tolerance at its centre, its edges' midpoints and
//!   halfway from the centre to each corner, or, where its centre was already farther (a
//!   chamfer across a crease), no farther than it was; and its normal within
//!   `MAX_TURN` (`CREASE_TURN` at a crease) of the surface's gradient at its centre, or no
//!   farther off than it was (so no triangle comes to span a crease: at a box edge the
//!   gradient turns by the dihedral angle, and a triangle across it would face between);
//! - no triangle turned over or degenerate: each keeps its side (its normal within 60
//!   degrees of its old one) and a quality of at least `MIN_QUALITY`, or no lower than it
//!   was (the mesher's slivers).
//!
//! Collapses are planned in batches on every core against the mesh as it stands, then
//! applied in order. A batch's edges are far enough apart that no collapse changes what
//! another's plan read (their ends and rings are disjoint), so every plan holds when it is
//! applied and the result does not depend on the threads' timing.

use super::Mesh;
use super::geometry::{quality, raw_normal};
use crate::eval::Evaluator;
use glam::DVec3;

/// The largest angle between a changed triangle's normal and the surface's gradient at its
/// centre (cosine): 20 degrees.
const MAX_TURN: f64 = 0.9397;
/// The same for a triangle with a corner on a crease or a corner (`sharpen`), whose face is
/// flat: 5 degrees, so that the creases stay as sharp as the issue asks. One the mesher left
/// farther off may still go to `MAX_TURN` (two cubes at 1e-3 of their size, vertices placed
/// to T/2: 0.89 % of the area more than 5 degrees off with `MAX_TURN` alone, 0.18 % this
/// way, for 9 % more triangles; a rotated box 0.30 % and 0.33 %).
pub(super) const CREASE_TURN: f64 = 0.99619;
/// The least triangle quality 4√3 A / Σ l² (1 for equilateral) a collapse may leave.
const MIN_QUALITY: f64 = 0.15;
/// Passes over the edges, shortest first; later passes see the longer edges the earlier
/// collapses made.
const PASSES: usize = 8;

/// The scene's values through an evaluator whose octree (`accel::grid`, without local
/// constants) gives small cell programs, equal to the scene's in their cells; where it
/// would answer a far cell's bound, the scene's own program does (`Evaluator::eval_value`),
/// so every value the checks compare with a tolerance is the scene's.
pub struct Field<'a, 'p> {
    pub ev: &'a mut Evaluator<'p>,
}

impl Field<'_, '_> {
    pub fn value(&mut self, p: DVec3) -> f64 {
        self.ev.eval_value(p)
    }

    /// The central-difference gradient (`eval::gradient`: the samples take the program at
    /// `p`, which near the surface is a cell's, exact there).
    pub(super) fn gradient(&mut self, p: DVec3, h: f64) -> DVec3 {
        crate::eval::gradient(self.ev, p, h)
    }

    /// The forward-difference gradient at `p`, whose value `f` is known: three evaluations
    /// where the central difference takes six (for a triangle's facing, which tolerates
    /// an error of the step times the curvature).
    pub(super) fn forward_gradient(&mut self, p: DVec3, f: f64, h: f64) -> DVec3 {
        // The program at `p` serves the steps (as `eval::gradient` pins it).
        self.ev.pin(p);
        let g = DVec3::new(
            self.ev.eval(p + DVec3::X * h) - f,
            self.ev.eval(p + DVec3::Y * h) - f,
            self.ev.eval(p + DVec3::Z * h) - f,
        ) / h;
        self.ev.unpin();
        g
    }
}

/// Simplifies `mesh` in place (see the module's documentation): every new vertex within
/// `tolerance` of the surface of the scene `make`'s evaluators see, and every changed
/// triangle's samples within it or, for a triangle whose centre was already off, no farther
/// than the triangle's were (the mesher's chamfers across creases lie farther; a bound of the
/// whole mesh's farthest triangle let the default scene's carved cube coarsen everything,
/// 121,396 triangles to 2,250 and 6 % of its volume). `crease`: per vertex, whether
/// sharpening put it on a crease or a corner; `centre_f`: |f| at each triangle's centre, as
/// the mesher measured it. `stop`: told the fraction done between collapses; true ends the
/// work early, leaving a valid mesh. Returns, for the simplified mesh, whether each vertex
/// is on a crease and |f| at each triangle's centre (NaN where not measured).
pub fn simplify<'p, F>(
    mesh: &mut Mesh,
    make: F,
    tolerance: f64,
    (crease, centre_f): (&[bool], &[f64]),
    stop: &dyn Fn(f64) -> bool,
) -> (Vec<bool>, Vec<f64>)
where
    F: Fn() -> Evaluator<'p> + Sync,
{
    use rayon::prelude::*;
    let mut s = State::new(mesh, (crease, centre_f));
    for pass in 0..PASSES {
        let edges = s.edges_in_order();
        // An edge that failed in the last pass fails again unless a collapse since changed
        // a triangle it would move (all of them have a corner in its rings). A crease's or
        // corner's vertex (`sharpen`) stays on the crease: an edge from one collapses into
        // it, an edge between two into one of its ends (along a straight crease, the
        // checks pass; across a corner, they fail).
        let recent = |w: u32| s.touched[w as usize] + 1 >= pass as u32;
        let tries: Vec<Try> = edges
            .iter()
            .filter(|&&(_, u, v)| pass == 0 || recent(u) || recent(v))
            .map(
                |&(_, u, v)| match (s.crease[u as usize], s.crease[v as usize]) {
                    (false, false) => (u, v, Ends::Free),
                    (true, false) => (u, v, Ends::KeepU),
                    (false, true) => (v, u, Ends::KeepU),
                    (true, true) => (u, v, Ends::Either),
                },
            )
            .collect();
        let mut done = 0;
        let mut stopped = false;
        // Batches of edges whose plans read disjoint vertices (`Batches`): no collapse of
        // a batch changes what another of its plans read, so every plan holds when it is
        // applied, and the batch still comes from one stretch of the Z-order.
        let mut batches = Batches::new(&tries);
        let mut claimed = vec![0u32; s.pos.len()];
        while let Some(batch) = batches.next(&s, &mut claimed) {
            // Each pass about half the work of the one before.
            let at = batches.taken as f64 / tries.len().max(1) as f64;
            if stop(1.0 - 0.5f64.powf(pass as f64 + at)) {
                stopped = true;
                break;
            }
            let plans: Vec<Plan> = batch
                .par_iter()
                .map_init(&make, |ev, &edge| {
                    s.plan(edge, &mut Field { ev }, tolerance)
                })
                .collect();
            for plan in plans {
                if s.commit(plan, pass as u32) {
                    done += 1;
                }
            }
        }
        if done == 0 || stopped {
            break;
        }
    }
    s.finish(mesh)
}

/// A pass's tries in batches: each edge in its order, except that an edge whose ends or
/// rings meet those of an edge already in the batch waits for a later batch (ahead of the
/// edges not yet taken). At most `BATCH` edges, and the search for them ends after
/// `BATCH` edges have been made to wait.
struct Batches<'a> {
    tries: &'a [Try],
    /// Tries taken from `tries` so far.
    taken: usize,
    waiting: Vec<Try>,
    /// The batch being gathered (the stamp of `claimed`).
    number: u32,
}

type Try = (u32, u32, Ends);

impl<'a> Batches<'a> {
    fn new(tries: &'a [Try]) -> Self {
        Batches {
            tries,
            taken: 0,
            waiting: Vec::new(),
            number: 0,
        }
    }

    /// The next batch; `claimed`: per vertex, the batch that reads it.
    fn next(&mut self, s: &State, claimed: &mut [u32]) -> Option<Vec<Try>> {
        self.number += 1;
        let number = self.number;
        let mut batch = Vec::new();
        let mut wait = Vec::new();
        let mut claim = |e: Try| -> bool {
            let (u, v, _) = e;
            if s.reads(u, v).any(|w| claimed[w as usize] == number) {
                return false;
            }
            s.reads(u, v).for_each(|w| claimed[w as usize] = number);
            true
        };
        for e in std::mem::take(&mut self.waiting) {
            if batch.len() < BATCH && claim(e) {
                batch.push(e);
            } else {
                wait.push(e);
            }
        }
        while batch.len() < BATCH && wait.len() < BATCH && self.taken < self.tries.len() {
            let e = self.tries[self.taken];
            self.taken += 1;
            if claim(e) {
                batch.push(e);
            } else {
                wait.push(e);
            }
        }
        self.waiting = wait;
        (!batch.is_empty()).then_some(batch)
    }
}

/// Where an edge may collapse to: anywhere on the surface near it, only its end u (v is
/// free, u on a crease), or either end (both on a crease).
#[derive(Clone, Copy)]
enum Ends {
    Free,
    KeepU,
    Either,
}

/// Collapses planned together before any is applied: enough to keep every core busy, and
/// gathered from a short stretch of the Z-order, so that nearby samples share cells.
const BATCH: usize = 256;

/// Edge (u, v) collapsed into u at the new vertex, with the triangles removed (the two on
/// the edge) and those changed (the rest around its ends).
struct Collapse {
    uv: (u32, u32),
    at: DVec3,
    shared: Vec<u32>,
    changed: Vec<u32>,
    /// |f| at each changed triangle's new centre (its first sample).
    centres: Vec<f64>,
}

/// What a plan measured of a triangle as it stands (NaN: not measured): its samples'
/// largest |f|, its facing and |f| at its centre.
#[derive(Clone, Copy)]
pub(super) struct Measured {
    t: u32,
    farthest: f64,
    facing: f64,
    centre: f64,
}

/// A collapse planned on the mesh as it stood, and what planning it measured.
struct Plan {
    /// Where the checks passed, the collapse.
    collapse: Option<Collapse>,
    /// What the checks measured of triangles as they stand, kept for later collapses'.
    measured: Vec<Measured>,
}

/// The mesh under simplification: triangles by vertex, dead ones marked.
pub(super) struct State {
    pub(super) pos: Vec<DVec3>,
    pub(super) colors: Vec<DVec3>,
    pub(super) tris: Vec<[u32; 3]>,
    pub(super) tri_alive: Vec<bool>,
    /// Per vertex, its live triangles.
    pub(super) around: Vec<Vec<u32>>,
    pub(super) vert_alive: Vec<bool>,
    /// Per vertex, the last pass in which a collapse moved it or one of its neighbours.
    pub(super) touched: Vec<u32>,
    /// Per triangle as it stands, its samples' largest |f| and how it faces the gradient
    /// (NaN until measured; a collapse that changes it forgets them): the checks compare
    /// each changed triangle with what it was, and most collapses tried fail.
    pub(super) farthest: Vec<f64>,
    pub(super) facing: Vec<f64>,
    /// Per triangle, |f| at its centre (NaN until measured): a triangle whose centre is
    /// within the tolerance must stay within it, so a sample over it ends the check.
    pub(super) centre: Vec<f64>,
    /// Per vertex, whether sharpening put it on a crease or a corner.
    pub(super) crease: Vec<bool>,
}

impl State {
    pub(super) fn new(mesh: &Mesh, (crease, centre_f): (&[bool], &[f64])) -> State {
        let mut around = vec![Vec::new(); mesh.vertices.len()];
        for (i, t) in mesh.triangles.iter().enumerate() {
            for &v in t {
                around[v as usize].push(i as u32);
            }
        }
        State {
            pos: mesh.vertices.clone(),
            colors: mesh.colors.clone(),
            tris: mesh.triangles.clone(),
            tri_alive: vec![true; mesh.triangles.len()],
            vert_alive: around.iter().map(|a| !a.is_empty()).collect(),
            touched: vec![0; around.len()],
            farthest: vec![f64::NAN; mesh.triangles.len()],
            facing: vec![f64::NAN; mesh.triangles.len()],
            centre: (0..mesh.triangles.len())
                .map(|t| centre_f.get(t).copied().unwrap_or(f64::NAN))
                .collect(),
            crease: (0..mesh.vertices.len())
                .map(|w| crease.get(w).copied().unwrap_or(false))
                .collect(),
            around,
        }
    }

    /// Every live edge once (u < v), with its length.
    fn edges(&self) -> Vec<(f64, u32, u32)> {
        let mut out = Vec::new();
        for (t, alive) in self.tris.iter().zip(&self.tri_alive) {
            if !alive {
                continue;
            }
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                if a < b {
                    let l = (self.pos[a as usize] - self.pos[b as usize]).length();
                    out.push((l, a, b));
                }
            }
        }
        out
    }

    /// Every live edge once, shortest first by classes of lengths a factor 2^(1/4) apart,
    /// and within a class along a Z-order curve of their midpoints: consecutive tries then
    /// sample nearby points, which the evaluator's cached cells serve. In plain length
    /// order they jumped across the mesh, and walking the octree from its root at each
    /// sample was a fifth of the molecule's simplification.
    fn edges_in_order(&self) -> Vec<(f64, u32, u32)> {
        let edges = self.edges();
        let (mut lo, mut hi) = (DVec3::INFINITY, DVec3::NEG_INFINITY);
        for (p, alive) in self.pos.iter().zip(&self.vert_alive) {
            if *alive {
                lo = lo.min(*p);
                hi = hi.max(*p);
            }
        }
        let scale = (1u64 << 20) as f64 / (hi - lo).max_element().max(1e-300);
        let mut keyed: Vec<(i64, u64, (f64, u32, u32))> = edges
            .into_iter()
            .map(|e| {
                let m = 0.5 * (self.pos[e.1 as usize] + self.pos[e.2 as usize]);
                let q = ((m - lo) * scale).max(DVec3::ZERO);
                let class = (4.0 * e.0.max(1e-300).log2()).floor() as i64;
                (class, morton(q.x as u64, q.y as u64, q.z as u64), e)
            })
            .collect();
        keyed.sort_unstable_by_key(|&(class, z, _)| (class, z));
        keyed.into_iter().map(|(_, _, e)| e).collect()
    }

    /// What a plan of edge (u, v) reads: its ends and their rings (the corners of their
    /// triangles, some more than once).
    fn reads(&self, u: u32, v: u32) -> impl Iterator<Item = u32> + '_ {
        (self.around[u as usize].iter())
            .chain(&self.around[v as usize])
            .flat_map(|&t| self.tris[t as usize])
            .chain([u, v])
    }

    /// The vertices sharing a live triangle with `v`, sorted, without `v`.
    pub(super) fn ring(&self, v: u32) -> Vec<u32> {
        let mut r: Vec<u32> = self.around[v as usize]
            .iter()
            .flat_map(|&t| self.tris[t as usize])
            .filter(|&w| w != v)
            .collect();
        r.sort_unstable();
        r.dedup();
        r
    }

    /// Plans the collapse of edge (u, v) into u, moved onto the surface, where every check
    /// holds. `ends`: where the merged vertex may go.
    fn plan(&self, (u, v, ends): (u32, u32, Ends), field: &mut Field, tol: f64) -> Plan {
        let mut plan = Plan {
            collapse: None,
            measured: Vec::new(),
        };
        if !(self.vert_alive[u as usize] && self.vert_alive[v as usize]) {
            return plan;
        }
        let (ru, rv) = (self.ring(u), self.ring(v));
        let (tu, tv) = (&self.around[u as usize], &self.around[v as usize]);
        let shared: Vec<u32> = tu.iter().copied().filter(|t| tv.contains(t)).collect();
        if shared.len() != 2 {
            return plan;
        }
        // The link condition: the ends' common neighbours are the shared triangles' third
        // corners alone.
        let opposite: Vec<u32> = shared
            .iter()
            .map(|&t| {
                let tri = self.tris[t as usize];
                tri.into_iter().find(|&w| w != u && w != v).unwrap_or(u)
            })
            .collect();
        let common = ru.iter().filter(|w| rv.binary_search(w).is_ok()).count();
        if common != 2 || opposite[0] == opposite[1] || ru.len() + rv.len() <= 6 {
            return plan;
        }
        // The triangles that stay, with u or v replaced by the new vertex.
        let changed: Vec<u32> = tu
            .iter()
            .chain(tv.iter())
            .copied()
            .filter(|t| !shared.contains(t))
            .collect();
        let (pu, pv) = (self.pos[u as usize], self.pos[v as usize]);
        // Where the new vertex may go: an end that stays on its crease, else the edge's
        // midpoint or an end, pulled onto the surface.
        let starts = match ends {
            Ends::KeepU => &[pu][..],
            Ends::Either => &[pu, pv][..],
            Ends::Free => &[0.5 * (pu + pv), pu, pv][..],
        };
        for &start in starts {
            let p = match ends {
                Ends::KeepU | Ends::Either => start,
                Ends::Free => match onto_surface(field, start, tol) {
                    Some(p) => p,
                    None => continue,
                },
            };
            // The geometric checks first: they cost no evaluation.
            if !changed.iter().all(|&t| self.keeps_shape(t, (u, v), p)) {
                continue;
            }
            let measured = (&mut *field, &mut plan.measured);
            if let Some(centres) = self.keeps_surface(&changed, (u, v), p, measured, tol) {
                plan.collapse = Some(Collapse {
                    uv: (u, v),
                    at: p,
                    shared,
                    changed,
                    centres,
                });
                return plan;
            }
        }
        plan
    }

    /// Applies `plan` where it found a collapse, and keeps what it measured.
    fn commit(&mut self, plan: Plan, pass: u32) -> bool {
        for m in &plan.measured {
            let k = m.t as usize;
            let keep = |known: &mut f64, new: f64| {
                if new.is_finite() && known.is_nan() {
                    *known = new;
                }
            };
            keep(&mut self.farthest[k], m.farthest);
            keep(&mut self.facing[k], m.facing);
            keep(&mut self.centre[k], m.centre);
        }
        let Some(c) = plan.collapse else {
            return false;
        };
        self.apply(c.uv, c.at, &c.shared, &c.changed);
        for (&t, &f) in c.changed.iter().zip(&c.centres) {
            self.centre[t as usize] = f;
        }
        // The merged vertex's ring is the two ends' rings of before.
        let (u, v) = c.uv;
        for w in self.reads(u, v).collect::<Vec<_>>() {
            self.touched[w as usize] = pass;
        }
        true
    }

    /// Triangle `t` before and with u or v moved to `p`.
    pub(super) fn moved(&self, t: u32, (u, v): (u32, u32), p: DVec3) -> ([DVec3; 3], [DVec3; 3]) {
        let tri = self.tris[t as usize];
        let old = tri.map(|w| self.pos[w as usize]);
        let new = tri.map(|w| {
            if w == u || w == v {
                p
            } else {
                self.pos[w as usize]
            }
        });
        (old, new)
    }

    /// Whether triangle `t`, with u or v moved to `p`, keeps its side and its shape: a
    /// sliver the mesher left may stay one, but no triangle becomes one.
    pub(super) fn keeps_shape(&self, t: u32, uv: (u32, u32), p: DVec3) -> bool {
        let (old, new) = self.moved(t, uv, p);
        let (n_old, n_new) = (raw_normal(old), raw_normal(new));
        n_new.length() > 0.0
            && n_new.normalize().dot(n_old.normalize_or_zero()) >= 0.5
            && quality(new) >= MIN_QUALITY.min(quality(old))
    }

    /// Whether the triangles `changed`, with u or v moved to `p`, stay within the tolerance
    /// of the surface and face as they do: |f| at their new centres where they do. A
    /// triangle the mesher left outside the tolerance (a chamfer across a crease) may change
    /// as long as it gets no worse. The fan is checked in stages, the test that fails most
    /// often per evaluation first: every centre (a flat triangle's farthest point from a
    /// curved surface), then every facing, then the other samples; the outcome is each
    /// triangle's checks in any order. What it measures of triangles as they stand goes
    /// into `measured` (the triangles' own fields are the mesh's, shared by the batch's
    /// plans).
    pub(super) fn keeps_surface(
        &self,
        changed: &[u32],
        uv: (u32, u32),
        p: DVec3,
        (field, measured): (&mut Field, &mut Vec<Measured>),
        tol: f64,
    ) -> Option<Vec<f64>> {
        let fan: Vec<(usize, [DVec3; 3], [DVec3; 3])> = (changed.iter())
            .map(|&t| {
                let (old, new) = self.moved(t, uv, p);
                (self.slot(t, measured), old, new)
            })
            .collect();
        // Only a triangle already off at its centre may stay off: elsewhere every centre
        // stays within the tolerance, as the mesher left it. Known for most triangles.
        let was_off = |field: &mut Field, m: &mut Measured, old: [DVec3; 3]| {
            if m.centre.is_nan() {
                m.centre = field.value(centroid(old)).abs();
            }
            m.centre > tol
        };
        let mut centres = Vec::with_capacity(fan.len());
        for &(slot, old, new) in &fan {
            let f = field.value(centroid(new));
            if f.abs() > tol && !was_off(field, &mut measured[slot], old) {
                return None;
            }
            centres.push(f);
        }
        // The facing: within `MAX_TURN` of the gradient, or no farther off than it was.
        let turn =
            |field: &mut Field, tri: [DVec3; 3], f: f64| facing_of(field, tri, f, 0.25 * tol);
        for ((&(slot, old, new), &f), &t) in fan.iter().zip(&centres).zip(changed) {
            let t_new = turn(field, new, f);
            let at_crease = self.tris[t as usize]
                .iter()
                .any(|&w| self.crease[w as usize]);
            if t_new >= if at_crease { CREASE_TURN } else { MAX_TURN } {
                continue;
            }
            let m = &mut measured[slot];
            if m.facing.is_nan() {
                let f = field.value(centroid(old));
                m.centre = f.abs();
                m.facing = turn(field, old, f);
            }
            // A crease's triangle already more than `CREASE_TURN` off may go to `MAX_TURN`.
            let was_sharp = m.facing >= CREASE_TURN;
            if t_new < m.facing && (was_sharp || !at_crease || t_new < MAX_TURN) {
                return None;
            }
        }
        // The other samples, until one is over the tolerance; then, for a triangle that
        // may stay off, all of them against the old triangle's farthest.
        for (&(slot, old, new), &f) in fan.iter().zip(&centres) {
            let samples = triangle_samples(new);
            let mut over = f.abs() > tol;
            let mut most = f.abs();
            for &q in &samples[1..] {
                let v = field.value(q).abs();
                most = most.max(v);
                if v > tol && !over {
                    if !was_off(field, &mut measured[slot], old) {
                        return None;
                    }
                    over = true;
                }
            }
            if over {
                let m = &mut measured[slot];
                if m.farthest.is_nan() {
                    m.farthest = largest_sample(field, old, f64::INFINITY);
                }
                if most > m.farthest {
                    return None;
                }
            }
        }
        Some(centres.iter().map(|f| f.abs()).collect())
    }

    /// The entry of `measured` for triangle `t`, added with what the mesh knows of it.
    fn slot(&self, t: u32, measured: &mut Vec<Measured>) -> usize {
        if let Some(i) = measured.iter().position(|m| m.t == t) {
            return i;
        }
        let k = t as usize;
        measured.push(Measured {
            t,
            farthest: self.farthest[k],
            facing: self.facing[k],
            centre: self.centre[k],
        });
        measured.len() - 1
    }

    fn apply(&mut self, (u, v): (u32, u32), p: DVec3, shared: &[u32], changed: &[u32]) {
        self.pos[u as usize] = p;
        for &t in shared {
            self.tri_alive[t as usize] = false;
            for w in self.tris[t as usize] {
                self.around[w as usize].retain(|&x| x != t);
            }
        }
        for &t in changed {
            for w in &mut self.tris[t as usize] {
                if *w == v {
                    *w = u;
                }
            }
            self.farthest[t as usize] = f64::NAN;
            self.facing[t as usize] = f64::NAN;
        }
        let mut kept: Vec<u32> = changed.to_vec();
        kept.sort_unstable();
        kept.dedup();
        self.around[u as usize] = kept;
        self.around[v as usize].clear();
        self.vert_alive[v as usize] = false;
    }

    /// Writes the live vertices and triangles back, renumbered.
    /// Returns, renumbered as the mesh, whether each vertex is on a crease and |f| at each
    /// triangle's centre (NaN where not measured).
    pub(super) fn finish(self, mesh: &mut Mesh) -> (Vec<bool>, Vec<f64>) {
        let mut index = vec![u32::MAX; self.pos.len()];
        mesh.vertices.clear();
        mesh.colors.clear();
        let mut crease = Vec::new();
        for (i, alive) in self.vert_alive.iter().enumerate() {
            if *alive {
                index[i] = mesh.vertices.len() as u32;
                mesh.vertices.push(self.pos[i]);
                mesh.colors.push(self.colors[i]);
                crease.push(self.crease[i]);
            }
        }
        let live = || (0..self.tris.len()).filter(|&t| self.tri_alive[t]);
        mesh.triangles = live()
            .map(|t| self.tris[t].map(|w| index[w as usize]))
            .collect();
        (crease, live().map(|t| self.centre[t]).collect())
    }
}

pub(super) fn centroid(t: [DVec3; 3]) -> DVec3 {
    (t[0] + t[1] + t[2]) / 3.0
}

/// Interleaves the low 21 bits of x, y and z (a Z-order curve's index).
fn morton(x: u64, y: u64, z: u64) -> u64 {
    let spread = |mut v: u64| {
        v &= (1 << 21) - 1;
        v = (v | v << 32) & 0x1f00000000ffff;
        v = (v | v << 16) & 0x1f0000ff0000ff;
        v = (v | v << 8) & 0x100f00f00f00f00f;
        v = (v | v << 4) & 0x10c30c30c30c30c3;
        (v | v << 2) & 0x1249249249249249
    };
    spread(x) | spread(y) << 1 | spread(z) << 2
}

/// The points of a triangle the checks sample: its centre, its edges' midpoints and
/// halfway from the centre to each corner.
pub fn triangle_samples(t: [DVec3; 3]) -> [DVec3; 7] {
    let c = (t[0] + t[1] + t[2]) / 3.0;
    [
        c,
        0.5 * (t[0] + t[1]),
        0.5 * (t[1] + t[2]),
        0.5 * (t[2] + t[0]),
        0.5 * (c + t[0]),
        0.5 * (c + t[1]),
        0.5 * (c + t[2]),
    ]
}

/// The largest |f| at the triangle's samples (`triangle_samples`); the first over `stop`
/// ends the search.
pub(super) fn largest_sample(field: &mut Field, t: [DVec3; 3], stop: f64) -> f64 {
    let mut most = 0.0f64;
    for q in triangle_samples(t) {
        most = most.max(field.value(q).abs());
        if most > stop {
            break;
        }
    }
    most
}

/// `p` moved onto the surface by Newton steps along the gradient, or `None` where they do
/// not bring |f| within `tol` / 4 (a quarter, so the triangles around it have room).
fn onto_surface(field: &mut Field, p: DVec3, tol: f64) -> Option<DVec3> {
    newton(field, p, 0.25 * tol, (0.25 * tol, 0.25 * tol))
}

/// Up to four Newton steps along the gradient (central differences of spacing `h`) from
/// `p`, until |f| <= `aim`; the point reached where |f| <= `accept` there.
pub(super) fn newton(
    field: &mut Field,
    mut p: DVec3,
    h: f64,
    (aim, accept): (f64, f64),
) -> Option<DVec3> {
    for _ in 0..4 {
        let f = field.value(p);
        if !f.is_finite() {
            return None;
        }
        if f.abs() <= aim {
            return (f.abs() <= accept).then_some(p);
        }
        let g = field.gradient(p, h);
        let g2 = g.length_squared();
        if g2.is_nan() || g2 <= 1e-12 {
            return None;
        }
        p -= g * (f / g2);
    }
    (field.value(p).abs() <= accept).then_some(p)
}

/// The cosine between triangle `tri`'s normal and the gradient at its centre, where the
/// value is `f` (forward differences of spacing `h`).
pub(super) fn facing_of(field: &mut Field, tri: [DVec3; 3], f: f64, h: f64) -> f64 {
    let g = field
        .forward_gradient(centroid(tri), f, h)
        .normalize_or_zero();
    raw_normal(tri).normalize_or_zero().dot(g)
}
