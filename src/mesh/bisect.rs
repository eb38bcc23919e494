//! Adaptive marching tetrahedra on a conforming bisection hierarchy: fine tetrahedra only
//! where the flat triangles would leave the surface by more than the tolerance.
//!
//! - **The hierarchy.** The grid's cube is cut into six tetrahedra around its main
//!   diagonal; a tetrahedron is split at the midpoint of its longest edge (which is unique:
//!   a cube's diagonal, then a face's diagonal, then a cube's edge, after which the halves
//!   are the six tetrahedra of the cube's eighths). All tetrahedra that share a longest edge
//!   (a *diamond*, named by the edge's midpoint) are split together, and a diamond is split
//!   only after the diamonds whose splits make its tetrahedra (`parents`, computed from the
//!   midpoint's coordinates alone). The leaves are then a conforming mesh: two leaves meet
//!   in a whole face, edge or corner or not at all (Maubach 1995; Gregorski et al. 2002).
//! - **Closed and manifold.** Marching tetrahedra on a conforming mesh give the zero set of
//!   one piecewise-linear field, as on the uniform grid (`tets`), so the same guarantees
//!   hold: closed, manifold, oriented, no degenerate or crossing triangles.
//! - **What is split.** A tetrahedron whose corners and centre the Lipschitz bound proves
//!   empty or full (a ball about a point of value |f| holds no zero) is never split. Every
//!   other one is split down to the coarsest level (`coarsest` cells per side, which sets
//!   the smallest feature that is always caught). Below it, one the surface crosses is
//!   split while its flat triangles' centres lie more than the tolerance off the surface,
//!   or its longest edge's midpoint lies on the other side than the line between its ends
//!   puts it; one the surface passes beside, while its centre's value dips below its
//!   corners' mean by more than the tolerance (a thin part between the corners); down to
//!   the grid's cells. A leaf is also split where an edge between corners of one sign
//!   crosses a part of the other sign at least the tolerance thick, which sampling the edge
//!   finds wherever the ends' balls leave room for it (`thin_between`): flat triangles
//!   would perforate such a sheet there, or miss it. After the vertices are placed, the
//!   leaves of triangles whose centres still lie too far off are split again (`CHECKS`).

use super::Progress;
use super::tets::{Grid, Surface, place};
use crate::eval::Evaluator;
use glam::DVec3;
use rayon::prelude::*;
use rustc_hash::{FxHashMap as HashMap, FxHashSet as HashSet};

/// A tetrahedron by its corners' lattice points (grid corners, 0..=n per axis), positively
/// oriented; splits keep the orientation.
type Tet = [[u32; 3]; 4];

/// A lattice point's key: 21 bits per axis.
fn key(c: [u32; 3]) -> u64 {
    (c[0] as u64) | (c[1] as u64) << 21 | (c[2] as u64) << 42
}

fn unkey(k: u64) -> [u32; 3] {
    [0, 21, 42].map(|s| ((k >> s) & ((1 << 21) - 1)) as u32)
}

/// The longest edge's ends (indices into the tetrahedron).
fn longest(t: &Tet) -> (usize, usize) {
    let len = |i: usize, j: usize| {
        (0..3)
            .map(|a| (t[i][a] as i64 - t[j][a] as i64).pow(2))
            .sum::<i64>()
    };
    let mut best = (0, 1);
    for (i, j) in [(0, 2), (0, 3), (1, 2), (1, 3), (2, 3)] {
        if len(i, j) > len(best.0, best.1) {
            best = (i, j);
        }
    }
    best
}

/// The midpoint of the longest edge, `None` where it is not a lattice point (the
/// tetrahedron lies in one grid cell: the finest there is).
fn midpoint(t: &Tet) -> Option<[u32; 3]> {
    let (i, j) = longest(t);
    let s = [0, 1, 2].map(|a| t[i][a] + t[j][a]);
    s.iter().all(|x| x % 2 == 0).then(|| s.map(|x| x / 2))
}

/// The two halves of `t` at the midpoint `m` of its longest edge (each end replaced by `m`
/// in place, which keeps the orientation).
fn children(t: &Tet, m: [u32; 3]) -> [Tet; 2] {
    let (i, j) = longest(t);
    let (mut a, mut b) = (*t, *t);
    a[j] = m;
    b[i] = m;
    [a, b]
}

/// The diamonds that must be split before the diamond at `m` (its tetrahedra are their
/// halves), in a grid of `n` cells per side. With t/2 the least power of two among m's
/// nonzero coordinates and k the number of coordinates that are odd multiples of it: k = 3,
/// m is a t-cube's centre, made by splitting the three edges of the 2t-cube at its corner
/// that is a multiple of 2t; k = 2, a t-cube face's centre, made by splitting the two cubes
/// beside it; k = 1, a t-cube edge's midpoint, made by splitting the four faces around it.
fn parents(m: [u32; 3], n: u32) -> Vec<[u32; 3]> {
    let low = |x: u32| {
        if x == 0 {
            u32::MAX
        } else {
            x & x.wrapping_neg()
        }
    };
    let b = m.iter().map(|&x| low(x)).min().unwrap_or(u32::MAX);
    let odd = m.map(|x| low(x) == b);
    let mut out = Vec::with_capacity(4);
    let mut push = |p: [u32; 3], a: usize, d: i64| {
        let x = p[a] as i64 + d;
        if (0..=n as i64).contains(&x) {
            let mut q = p;
            q[a] = x as u32;
            out.push(q);
        }
    };
    match odd.iter().filter(|&&o| o).count() {
        3 if 2 * b < n => {
            let t = 2 * b;
            let p = m.map(|x| {
                if (x - b).is_multiple_of(2 * t) {
                    x - b
                } else {
                    x + b
                }
            });
            for a in 0..3 {
                push(p, a, 2 * m[a] as i64 - 2 * p[a] as i64);
            }
        }
        2 => {
            let a = (0..3).find(|&a| !odd[a]).expect("an even axis");
            push(m, a, -(b as i64));
            push(m, a, b as i64);
        }
        1 => {
            let a = (0..3).find(|&a| odd[a]).expect("an odd axis");
            for c in (0..3).filter(|&c| c != a) {
                push(m, c, -(b as i64));
                push(m, c, b as i64);
            }
        }
        _ => {}
    }
    out
}

/// Marks the diamond at `m` split, after the diamonds it needs (`parents`).
fn split(m: [u32; 3], n: u32, done: &mut HashSet<u64>) {
    let mut stack = vec![m];
    while let Some(&d) = stack.last() {
        if done.contains(&key(d)) {
            stack.pop();
            continue;
        }
        let todo: Vec<[u32; 3]> = (parents(d, n).into_iter())
            .filter(|p| !done.contains(&key(*p)))
            .collect();
        if todo.is_empty() {
            done.insert(key(d));
            stack.pop();
        } else {
            stack.extend(todo);
        }
    }
}

/// The six tetrahedra of the cube of `n` cells around its diagonal from the origin,
/// positively oriented.
fn roots(n: u32) -> Vec<Tet> {
    let corner = |b: usize| [0, 1, 2].map(|a| n * (b >> a & 1) as u32);
    // The uniform grid's six Kuhn tetrahedra of a cell, on the whole cube.
    super::tets::TETS
        .iter()
        .map(|p| {
            let mut t: Tet = p.map(corner);
            if volume6(&t) < 0 {
                t.swap(1, 2);
            }
            t
        })
        .collect()
}

/// Six times the signed volume.
fn volume6(t: &Tet) -> i64 {
    let d = |i: usize| [0, 1, 2].map(|a| t[i][a] as i64 - t[0][a] as i64);
    let (a, b, c) = (d(1), d(2), d(3));
    a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0])
        + a[2] * (b[0] * c[1] - b[1] * c[0])
}

/// The cube side of the level `t` is on (its longest edge is that cube's diagonal, a face's
/// diagonal or an edge).
fn scale(t: &Tet) -> u32 {
    let (i, j) = longest(t);
    (0..3).map(|a| t[i][a].abs_diff(t[j][a])).max().unwrap_or(0)
}

/// The refinement so far: the split diamonds, the leaves, the corners' values, and how
/// many leaves the bound proved empty or full.
struct Hierarchy {
    n: u32,
    done: HashSet<u64>,
    leaves: Vec<Tet>,
    values: HashMap<u64, f64>,
    proved: usize,
    /// Same-signed edges the ends' bound does not clear of a thin part, by whether one
    /// crosses them (`thin_between`).
    thin: HashMap<u128, bool>,
}

impl Hierarchy {
    fn new(n: u32) -> Hierarchy {
        Hierarchy {
            n,
            done: HashSet::default(),
            leaves: Vec::new(),
            values: HashMap::default(),
            proved: 0,
            thin: HashMap::default(),
        }
    }

    /// Splits the diamonds at `mids` (with the diamonds they need) and replaces every leaf
    /// so split by the leaves under it, which are returned for examining.
    fn split_all(&mut self, mids: impl IntoIterator<Item = [u32; 3]>) -> Vec<Tet> {
        for m in mids {
            split(m, self.n, &mut self.done);
        }
        let mut next = Vec::new();
        let mut kept = Vec::with_capacity(self.leaves.len());
        for t in self.leaves.drain(..) {
            if is_split(&t, &self.done) {
                descend(t, &self.done, &mut next);
            } else {
                kept.push(t);
            }
        }
        self.leaves = kept;
        next
    }

    /// Examines `work` and what its splits make, until every tetrahedron is a leaf: no
    /// coarser than `coarsest` cells per side where the surface may pass, finer where the
    /// flat triangles would leave the surface by more than `tol` (`verdict`).
    fn refine<'p>(
        &mut self,
        mut work: Vec<Tet>,
        grid: Grid,
        (coarsest, tol): (u32, f64),
        make: &(impl Fn() -> Evaluator<'p> + Sync),
        progress: &Progress,
    ) -> Option<()> {
        let n = self.n;
        let base = (n / coarsest.clamp(1, n).next_power_of_two()).max(1);
        let world = |c: [u32; 3]| grid.point(c);
        while !work.is_empty() {
            if progress.cancelled() {
                return None;
            }
            // The corners' values, new ones evaluated together.
            let mut fresh: Vec<u64> = (work.iter().flatten().map(|&c| key(c)))
                .filter(|k| !self.values.contains_key(k))
                .collect();
            fresh.par_sort_unstable();
            fresh.dedup();
            let got: Vec<f64> = (fresh.par_iter())
                .map_init(make, |ev, &k| ev.eval(world(unkey(k))))
                .collect();
            self.values.extend(fresh.into_iter().zip(got));
            let vals = &self.values;
            let mut verdicts: Vec<u8> = (work.par_iter())
                .map_init(make, |ev, t| verdict(ev, t, (vals, world), (base, tol)))
                .collect();
            self.split_thin(&work, &mut verdicts, (grid, tol), make);
            let mids = (work.iter().zip(&verdicts))
                .filter(|(_, v)| **v == SPLIT)
                .map(|(t, _)| midpoint(t).expect("a split has a midpoint"));
            // Every tetrahedron whose diamond is now split (its own or through a
            // neighbour's closure) is replaced by its halves, which the next round examines.
            let mut next = self.split_all(mids.collect::<Vec<_>>());
            for (t, v) in work.into_iter().zip(verdicts) {
                if is_split(&t, &self.done) {
                    descend(t, &self.done, &mut next);
                } else {
                    self.proved += (v == PROVED) as usize;
                    self.leaves.push(t);
                }
            }
            work = next;
        }
        Some(())
    }

    /// Turns to `SPLIT` the verdict on each leaf of `work` that a part of the other sign
    /// crosses between the ends of one of its edges (`thin_between`): a sheet thinner than
    /// the leaf's corners are apart, which flat triangles would perforate or miss.
    fn split_thin<'p>(
        &mut self,
        work: &[Tet],
        verdicts: &mut [u8],
        (grid, tol): (Grid, f64),
        make: &(impl Fn() -> Evaluator<'p> + Sync),
    ) {
        let (vals, known) = (&self.values, &self.thin);
        let splittable = |t: &Tet, v: u8| v == LEAF && midpoint(t).is_some();
        // The edges whose ends share a sign and whose balls leave room for a part that thick.
        let doubtful = |t: Tet| {
            let f = t.map(|c| vals[&key(c)]);
            EDGES.into_iter().filter_map(move |(i, j)| {
                let room = grid.point(t[i]).distance(grid.point(t[j]));
                ((f[i] < 0.0) == (f[j] < 0.0) && f[i].abs() + f[j].abs() + tol <= room)
                    .then(|| edge_key(key(t[i]), key(t[j])))
            })
        };
        let mut fresh: Vec<u128> = (work.par_iter().zip(verdicts.par_iter()))
            .filter(|(t, v)| splittable(t, **v))
            .flat_map_iter(|(t, _)| doubtful(*t))
            .filter(|e| !known.contains_key(e))
            .collect();
        fresh.par_sort_unstable();
        fresh.dedup();
        let end = |k: u64| (grid.point(unkey(k)), vals[&k]);
        let found: Vec<bool> = (fresh.par_iter())
            .map_init(make, |ev, &e| {
                thin_between(ev, end((e >> 64) as u64), end(e as u64), tol)
            })
            .collect();
        self.thin.extend(fresh.into_iter().zip(found));
        let thin = &self.thin;
        (verdicts.par_iter_mut().zip(work.par_iter())).for_each(|(v, t)| {
            let crossed =
                |(i, j): (usize, usize)| thin.get(&edge_key(key(t[i]), key(t[j]))) == Some(&true);
            if splittable(t, *v) && EDGES.into_iter().any(crossed) {
                *v = SPLIT;
            }
        });
    }
}

/// How deep a sample of a thin part must lie, in tolerances (`thin_between`): at a quarter,
/// a shell 0.6 T thick (under a cell) drove the refinement to the finest cells everywhere,
/// 7.8 M triangles in 98 s, and stayed in 24,181 pieces.
const DEEP: f64 = 0.45;

/// A tetrahedron's six edges, by their ends' indices.
const EDGES: [(usize, usize); 6] = [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)];

/// Whether the segment between `a` and `b`, of values of one sign, passes through a part of
/// the other sign at least `tol` thick. With g the value times the ends' sign, such a part
/// holds a point where g <= -tol/2 (its core), which the ends' balls (Lipschitz 1) keep off
/// a segment when g(a) + g(b) + tol exceeds its length; otherwise the midpoint is sampled
/// and each half checked in turn (a segment through the core never clears), until a sample
/// lies `DEEP` x tol deep on the other side, as one within a twentieth of tol of the core
/// does. So a part that thick is found wherever it crosses, and one thinner than
/// 2 `DEEP` x tol never is (refining for it to the finest cells would be wasted where they
/// cannot hold it).
fn thin_between(ev: &mut Evaluator, a: (DVec3, f64), b: (DVec3, f64), tol: f64) -> bool {
    let sign = if a.1 < 0.0 { -1.0 } else { 1.0 };
    let mut stack = vec![((a.0, a.1 * sign), (b.0, b.1 * sign))];
    while let Some(((pa, ga), (pb, gb))) = stack.pop() {
        // A segment shorter than a twentieth of tol through the core would have an end
        // sampled within a fortieth of it, deep enough: no need to look inside.
        let length = pa.distance(pb);
        if ga + gb + tol > length || length < 0.05 * tol {
            continue;
        }
        let m = pa.midpoint(pb);
        let gm = ev.eval(m) * sign;
        if gm <= -DEEP * tol {
            return true;
        }
        if gm.is_nan() {
            continue;
        }
        stack.push(((pa, ga), (m, gm)));
        stack.push(((m, gm), (pb, gb)));
    }
    false
}

/// A verdict on a tetrahedron: a leaf, a leaf the bound proved empty or full, or split.
const LEAF: u8 = 0;
const PROVED: u8 = 1;
const SPLIT: u8 = 2;

fn is_split(t: &Tet, done: &HashSet<u64>) -> bool {
    midpoint(t).is_some_and(|m| done.contains(&key(m)))
}

/// Pushes the leaves under `t` (through the diamonds split in `done`) onto `out`.
fn descend(t: Tet, done: &HashSet<u64>, out: &mut Vec<Tet>) {
    let mut stack = vec![t];
    while let Some(t) = stack.pop() {
        match midpoint(&t) {
            Some(m) if done.contains(&key(m)) => stack.extend(children(&t, m)),
            _ => out.push(t),
        }
    }
}

/// Whether `t` is split: see the module's doc. `base` is the coarsest level's cube side in
/// cells.
fn verdict(
    ev: &mut Evaluator,
    t: &Tet,
    (values, world): (&HashMap<u64, f64>, impl Fn([u32; 3]) -> DVec3),
    (base, tol): (u32, f64),
) -> u8 {
    let Some(m) = midpoint(t) else {
        return LEAF;
    };
    let f: [f64; 4] = std::array::from_fn(|i| values[&key(t[i])]);
    let p: [DVec3; 4] = std::array::from_fn(|i| world(t[i]));
    let inside = f.map(|v| v < 0.0);
    let coarse = scale(t) > base;
    if inside.iter().all(|&i| i) || inside.iter().all(|&i| !i) {
        // A ball about a corner or the centre, of radius its |f|, that holds the whole
        // tetrahedron holds no zero (Lipschitz 1).
        let reach = |q: DVec3| p.iter().map(|c| c.distance(q)).fold(0.0, f64::max);
        if (0..4).any(|i| f[i].abs() > reach(p[i])) {
            return PROVED;
        }
        let c = p.iter().sum::<DVec3>() / 4.0;
        let fc = ev.eval(c);
        if fc.abs() > reach(c) {
            return PROVED;
        }
        // Below the coarsest level, a tetrahedron the surface passes beside is left whole
        // while its centre's value follows its corners' (a surface's distance is nearly
        // linear beside it); a dip toward zero by more than the tolerance is a thin part
        // or a fold passing through it between the corners.
        let mean = f.iter().sum::<f64>() / 4.0;
        return if coarse || fc.abs() < mean.abs() - tol {
            SPLIT
        } else {
            LEAF
        };
    }
    if coarse {
        return SPLIT;
    }
    // The longest edge's midpoint on the other side than the straight line between its
    // ends puts it, by more than the tolerance: the surface there is not what the corners
    // show (a bump or a fold crosses the edge).
    let (i, j) = longest(t);
    let (fm, line) = (ev.eval(world(m)), 0.5 * (f[i] + f[j]));
    if (fm < 0.0) != (line < 0.0) && (fm - line).abs() > tol {
        return SPLIT;
    }
    // The flat triangles' centres, their corners where the straight lines cross zero.
    let cross = |a: usize, b: usize| p[a].lerp(p[b], f[a] / (f[a] - f[b]));
    let ins: Vec<usize> = (0..4).filter(|&k| inside[k]).collect();
    let outs: Vec<usize> = (0..4).filter(|&k| !inside[k]).collect();
    let centres: Vec<DVec3> = match (ins.as_slice(), outs.as_slice()) {
        (&[a], o) | (o, &[a]) if o.len() == 3 => {
            vec![(cross(a, o[0]) + cross(a, o[1]) + cross(a, o[2])) / 3.0]
        }
        (&[a, b], &[c, d]) => {
            let q = [cross(a, c), cross(a, d), cross(b, d), cross(b, c)];
            vec![(q[0] + q[1] + q[2]) / 3.0, (q[0] + q[2] + q[3]) / 3.0]
        }
        _ => Vec::new(),
    };
    if centres.iter().any(|&c| ev.eval(c).abs() > tol) {
        SPLIT
    } else {
        LEAF
    }
}

/// Whether the permutation `p` of 0..4 is even: the tetrahedron with its corners in that
/// order is positively oriented as the leaf is.
fn even(p: [usize; 4]) -> bool {
    let mut inversions = 0;
    for i in 0..4 {
        for j in i + 1..4 {
            inversions += (p[i] > p[j]) as u32;
        }
    }
    inversions % 2 == 0
}

/// An edge's key: its ends' keys, the lesser first.
fn edge_key(a: u64, b: u64) -> u128 {
    let (lo, hi) = if a < b { (a, b) } else { (b, a) };
    (lo as u128) << 64 | hi as u128
}

/// One leaf's triangles (0, 1 or 2), outward, as edge keys; as `tets::tet_triangles` but
/// for a positively oriented tetrahedron of any shape.
fn leaf_triangles(t: &Tet, values: &HashMap<u64, f64>, out: &mut Vec<[u128; 3]>) {
    let k = t.map(key);
    let inside = k.map(|c| values[&c] < 0.0);
    let e = |i: usize, o: usize| edge_key(k[i], k[o]);
    let ins: Vec<usize> = (0..4).filter(|&i| inside[i]).collect();
    let outs: Vec<usize> = (0..4).filter(|&i| !inside[i]).collect();
    match (ins.as_slice(), outs.as_slice()) {
        (&[i], &[mut a, mut b, c]) => {
            if !even([i, a, b, c]) {
                std::mem::swap(&mut a, &mut b);
            }
            out.push([e(i, a), e(i, b), e(i, c)]);
        }
        (&[mut a, mut b, c], &[o]) => {
            if !even([o, a, b, c]) {
                std::mem::swap(&mut a, &mut b);
            }
            out.push([e(a, o), e(c, o), e(b, o)]);
        }
        (&[i1, i2], &[mut o1, mut o2]) => {
            if !even([i1, i2, o1, o2]) {
                std::mem::swap(&mut o1, &mut o2);
            }
            let q = [e(i1, o1), e(i1, o2), e(i2, o2), e(i2, o1)];
            out.push([q[0], q[1], q[2]]);
            out.push([q[0], q[2], q[3]]);
        }
        _ => {}
    }
}

/// Rounds of meshing, finding the triangles whose centres lie farther than the tolerance
/// off the surface (where the straight lines of `verdict`'s estimate misplaced their
/// corners) and splitting their leaves.
const CHECKS: usize = 4;

/// A placed vertex: where, its colour, and its |f|.
type Placed = (DVec3, DVec3, f64);

/// The surface of the scene that `make` evaluates, inside `grid` (which must hold the
/// solid with room to spare), on the bisection hierarchy refined for `tol` from
/// `coarsest` cells per side down to the grid's; `None` once `progress` is cancelled.
pub fn extract<'p>(
    grid: Grid,
    (coarsest, tol): (u32, f64),
    make: &(impl Fn() -> Evaluator<'p> + Sync),
    progress: &Progress,
) -> Option<Surface> {
    let mut h = Hierarchy::new(grid.n);
    h.refine(roots(grid.n), grid, (coarsest, tol), make, progress)?;
    let mut placed: HashMap<u128, Placed> = HashMap::default();
    for check in 1..=CHECKS {
        progress.set(0.2 * check as f64);
        // Triangles as edge keys, with their leaves.
        let values = &h.values;
        let keyed: Vec<(u32, [u128; 3])> = (h.leaves.par_iter().enumerate())
            .fold(Vec::new, |mut out, (i, t)| {
                let mut tris = Vec::new();
                leaf_triangles(t, values, &mut tris);
                out.extend(tris.into_iter().map(|k| (i as u32, k)));
                out
            })
            .flatten()
            .collect();
        let mut edges: Vec<u128> = keyed.iter().flat_map(|(_, t)| *t).collect();
        edges.par_sort_unstable();
        edges.dedup();
        let fresh: Vec<u128> = (edges.iter().copied())
            .filter(|e| !placed.contains_key(e))
            .collect();
        let got: Vec<Placed> = (fresh.par_iter())
            .map_init(make, |ev, &e| place_edge(ev, e, (grid, tol), values))
            .collect();
        placed.extend(fresh.into_iter().zip(got));
        if progress.cancelled() {
            return None;
        }
        // (Every centre again each round: keeping the last round's by triangle took the
        // molecule's peak from 224 to 253 MB and saved no time.)
        let at = |e: &u128| placed[e].0;
        let centre_f: Vec<f64> = (keyed.par_iter())
            .map_init(make, |ev, (_, t)| {
                ev.eval_value(t.iter().map(at).sum::<DVec3>() / 3.0).abs()
            })
            .collect();
        let mut far: Vec<[u32; 3]> = (keyed.iter().zip(&centre_f))
            .filter(|(_, f)| **f > tol)
            .filter_map(|((leaf, _), _)| midpoint(&h.leaves[*leaf as usize]))
            .collect();
        far.sort_unstable();
        far.dedup();
        if far.is_empty() || check == CHECKS {
            let triangles: Vec<[u32; 3]> = (keyed.par_iter())
                .map(|(_, t)| t.map(|e| edges.binary_search(&e).expect("an edge") as u32))
                .collect();
            let crossed = (keyed.iter().map(|(l, _)| *l))
                .collect::<HashSet<u32>>()
                .len();
            let placed: Vec<Placed> = edges.iter().map(|e| placed[e]).collect();
            return Some(Surface {
                vertices: placed.iter().map(|p| p.0).collect(),
                colors: placed.iter().map(|p| p.1).collect(),
                cubes_triangles: None,
                vertex_f: placed.iter().map(|p| p.2).collect(),
                centre_f,
                triangles,
                blocks: crossed,
                skipped: h.proved,
            });
        }
        let work = h.split_all(far);
        h.refine(work, grid, (coarsest, tol), make, progress)?;
    }
    None
}

/// The vertex on the edge `e` (its ends' keys), by false position (`tets::place`).
fn place_edge(
    ev: &mut Evaluator,
    e: u128,
    (grid, tol): (Grid, f64),
    values: &HashMap<u64, f64>,
) -> Placed {
    let (k0, k1) = ((e >> 64) as u64, e as u64);
    let (v0, v1) = (values[&k0], values[&k1]);
    let (p0, p1) = (grid.point(unkey(k0)), grid.point(unkey(k1)));
    let ((a, fa), (o, fo)) = if v0 < 0.0 {
        ((p0, v0), (p1, v1))
    } else {
        ((p1, v1), (p0, v0))
    };
    let v = place(ev, (a, fa), (o, fo), (a.distance(o), tol));
    let (f, color) = ev.eval_color(v);
    (v, color, f.abs())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The hierarchy of an `n`-cell cube with every tetrahedron that `want`s it split (and
    /// whatever the closure needs), down to the cells.
    fn refined_where(n: u32, want: impl Fn(&Tet) -> bool) -> Hierarchy {
        let mut h = Hierarchy::new(n);
        let mut work = roots(n);
        while !work.is_empty() {
            let mids: Vec<[u32; 3]> = work
                .iter()
                .filter(|t| want(t))
                .filter_map(midpoint)
                .collect();
            let mut next = h.split_all(mids);
            for t in work {
                if is_split(&t, &h.done) {
                    descend(t, &h.done, &mut next);
                } else {
                    h.leaves.push(t);
                }
            }
            work = next;
        }
        h
    }

    /// Every face of a leaf is another leaf's, reversed, or on the cube's boundary; the
    /// leaves are positively oriented and fill the cube.
    fn assert_conforming(n: u32, leaves: &[Tet]) {
        let mut faces: HashMap<[u64; 3], usize> = HashMap::default();
        let mut volume = 0;
        for t in leaves {
            let v = volume6(t);
            assert!(v > 0, "{t:?} is not positively oriented");
            volume += v;
            for skip in 0..4 {
                let mut f: Vec<u64> = (0..4).filter(|&i| i != skip).map(|i| key(t[i])).collect();
                f.sort_unstable();
                *faces.entry([f[0], f[1], f[2]]).or_default() += 1;
            }
        }
        assert_eq!(volume, 6 * (n as i64).pow(3), "the leaves fill the cube");
        for (f, count) in faces {
            let c = f.map(unkey);
            let on_boundary = (0..3).any(|a| {
                let x = c[0][a];
                (x == 0 || x == n) && c.iter().all(|p| p[a] == x)
            });
            let expected = if on_boundary { 1 } else { 2 };
            assert_eq!(count, expected, "face {c:?}: a hanging vertex");
        }
    }

    #[test]
    fn refining_one_point_anywhere_keeps_the_mesh_conforming() {
        let n = 8;
        // Split every tetrahedron holding a lattice point down to the cells around it:
        // the closure must split whatever its neighbours need.
        let mut rng = 12345u64;
        for _ in 0..40 {
            rng = rng
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let p = [0, 1, 2].map(|a| ((rng >> (20 + 8 * a)) % (n as u64 + 1)) as u32);
            let h = refined_where(n, |t| {
                let lo = [0, 1, 2].map(|a| t.iter().map(|c| c[a]).min().unwrap_or(0));
                let hi = [0, 1, 2].map(|a| t.iter().map(|c| c[a]).max().unwrap_or(0));
                (0..3).all(|a| lo[a] <= p[a] && p[a] <= hi[a])
            });
            assert_conforming(n, &h.leaves);
            // Graded: the finest leaves are at p, the coarsest far from it.
            let finest = h.leaves.iter().filter(|t| midpoint(t).is_none()).count();
            assert!(finest >= 6, "{p:?}: {finest} leaves in single cells");
            assert!(h.leaves.len() < 6 * 8 * 8 * 8, "{p:?}: refined everywhere");
        }
    }

    #[test]
    fn uniform_refinement_makes_six_tetrahedra_per_cell() {
        let n = 4;
        // Every diamond down to the cells: each leaf lies in one cell, six to a cell.
        let h = refined_where(n, |_| true);
        assert_eq!(h.leaves.len(), 6 * 64);
        assert!(h.leaves.iter().all(|t| midpoint(t).is_none()));
        assert!(h.leaves.iter().all(|t| scale(t) == 1));
        assert_conforming(n, &h.leaves);
    }

    #[test]
    fn a_diamonds_parents_are_the_splits_that_make_its_tetrahedra() {
        // Through the levels of an 8-cell cube: every half's diamond lists its parent's.
        let n = 8;
        let mut stack = roots(n);
        let mut checked = 0;
        while let Some(t) = stack.pop() {
            let Some(m) = midpoint(&t) else { continue };
            for c in children(&t, m) {
                if let Some(cm) = midpoint(&c) {
                    assert!(
                        parents(cm, n).contains(&m),
                        "{c:?} (diamond {cm:?}) is a half of {m:?}, not in {:?}",
                        parents(cm, n)
                    );
                    checked += 1;
                }
                stack.push(c);
            }
        }
        assert!(checked > 1000);
        // The root has none; a cube's centre three, a face's two, an edge's four.
        assert!(parents([4, 4, 4], 8).is_empty());
        assert_eq!(parents([2, 2, 2], 8).len(), 3);
        assert_eq!(parents([4, 2, 2], 8).len(), 2);
        assert_eq!(parents([4, 4, 2], 8).len(), 4);
        // An edge on the cube's face x = 0 has three faces around it.
        assert_eq!(parents([0, 4, 2], 8).len(), 3);
    }

    #[test]
    fn leaf_triangles_face_out_of_the_solid() {
        // One corner inside: the triangle's normal points away from it, whatever the
        // order of the corners.
        let t: Tet = [[0, 0, 0], [2, 0, 0], [2, 2, 0], [2, 2, 2]];
        assert!(volume6(&t) > 0);
        for inside in 0..4 {
            let values: HashMap<u64, f64> = (0..4)
                .map(|i| (key(t[i]), if i == inside { -1.0 } else { 1.0 }))
                .collect();
            let mut out = Vec::new();
            leaf_triangles(&t, &values, &mut out);
            assert_eq!(out.len(), 1);
            let mid = |e: u128| {
                let (a, b) = (unkey((e >> 64) as u64), unkey(e as u64));
                DVec3::new(
                    (a[0] + b[0]) as f64,
                    (a[1] + b[1]) as f64,
                    (a[2] + b[2]) as f64,
                ) / 2.0
            };
            let [a, b, c] = out[0].map(mid);
            let normal = (b - a).cross(c - a);
            let from = t[inside].map(|x| x as f64);
            let away = (a - DVec3::new(from[0], from[1], from[2])).dot(normal);
            assert!(away > 0.0, "corner {inside}: the triangle faces the inside");
        }
    }
}
