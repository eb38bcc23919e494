//! Sharp creases and corners on the marching-tetrahedra mesh (after Kobbelt et al. 2001,
//! "Feature sensitive surface extraction from volume data"): a grid cell whose surface
//! bends through a crease gets one vertex on it, and edges between such vertices are
//! flipped to run along it.
//!
//! - **Where.** Marching tetrahedra cut a crease off by a flat chamfer: a cell whose
//!   farthest triangle centre lies more than T off the surface and faces more than
//!   `SMOOTH` off it is examined (every other cell costs no evaluation), and holds a
//!   feature where its triangles form one disk whose vertices' normals (the scene's
//!   gradients) spread by more than `FEATURE`. Cells across the rim of a cell just fanned,
//!   which a crease leaving it enters, are examined without the chamfer test (`ROUNDS`).
//! - **The vertex.** The point the vertices' tangent planes agree on best (a QEF solved
//!   with small eigenvalues dropped, Ju et al. 2002, about the vertices' mean): on a crease
//!   line or at a corner; or that point slid along the crease into the cell. It must lie
//!   within a cell of the cell and within the tolerance of the surface, |f| <= T.
//! - **The fan.** The disk's triangles become a fan from that vertex to the disk's boundary
//!   loop. The loop and its orientation stay, so the mesh stays closed, manifold and
//!   oriented; each fan triangle must be proper, face out, and meet no other triangle but
//!   in what it shares (`overlap`, against the triangles within two cells).
//! - **The flips.** Two triangles whose third corners are features of two cells span the
//!   crease between them; the edge between those features replaces their shared edge where
//!   both new triangles face the gradient within `FACING`, better than the old pair, and
//!   meet no other triangle. From one feature, a flip is taken where it makes the pair face
//!   clearly better.
//! - **The splits.** A fan triangle still across the crease (its neighbour could not be
//!   fanned, or the flip failed) has its far edge split at the crease
//!   (`split_across_creases`).
//!
//! Feature vertices are returned marked, so that simplification keeps them in place.

use super::Mesh;
use super::geometry::{facing, overlap, qef, raw_normal};
use super::tets::Grid;
use crate::compile::{Op, Prim, Program};
use crate::eval::{Evaluator, gradient};
use crate::scene::BlendMode;
use glam::DVec3;
use rayon::prelude::*;
use rustc_hash::FxHashMap as HashMap;

/// Normals (cosine) this far apart mark a feature: 20 degrees. Flat and gently curved
/// cells stay as they are.
const FEATURE: f64 = 0.94;
/// A flip between two crease vertices leaves triangles facing the gradient at their centres
/// within this (cosine): 30 degrees. On either side of the crease they lie in their face.
const FACING: f64 = 0.866;
/// Rounds of fans: the first where the chamfers show, then across the last round's rims.
const ROUNDS: usize = 4;
/// A cell's farthest triangle facing within this of the surface (cosine; 5 degrees) lies on
/// a curved patch, not across a crease (where 10 degrees let two cubes at 64 cells keep 137
/// chamfered cells of 614).
const SMOOTH: f64 = 0.996;

/// What sharpening did: which vertices are features, cells fanned, edges flipped, and the
/// largest |f| at a vertex and at a triangle's centre of the mesh it leaves.
pub struct Sharpened {
    pub features: Vec<bool>,
    pub cells: usize,
    pub flips: usize,
    pub max_abs_f: f64,
    pub max_centre_f: f64,
    /// |f| at each vertex and at each triangle's centre of the sharpened mesh (for another
    /// pass at a coarser scale).
    pub vertex_f: Vec<f64>,
    pub centre_f: Vec<f64>,
}

/// The scene's normal at a mesh vertex.
type VertexNormal<'a> = dyn Fn(u32) -> DVec3 + 'a;

/// A cell's fan: its old triangles, the boundary loop's directed edges, the new vertex.
struct Fan {
    key: u64,
    old: Vec<u32>,
    rim: Vec<(u32, u32)>,
    at: DVec3,
    color: DVec3,
    /// |f| at `at`.
    f: f64,
}

/// Whether `prog`'s surface can have a crease or a corner: some node makes one (hard CSG, a
/// shape with edges, a pseudonorm blend, a repetition's folds). Smooth shapes under
/// smooth blends, offsets, shells and maps have none, and meshes of them are not examined
/// (at 128 cells the necks of the molecule's 1,000 smooth unions bend sharply enough to
/// pass the tests, and examining them cost 6 s where the mesh took 3).
pub fn may_crease(prog: &Program) -> bool {
    prog.code.iter().enumerate().any(|(i, n)| match &*n.op {
        Op::Prim(p) => !matches!(
            p,
            Prim::Sphere { .. }
                | Prim::Torus { .. }
                | Prim::Capsule { .. }
                | Prim::Ellipsoid { .. }
                | Prim::Plane { .. }
                | Prim::CylinderInf { .. }
        ),
        Op::Union | Op::Intersection | Op::Difference => prog.kids(i).len() > 1,
        Op::Blend { mode, .. } => *mode == BlendMode::Pseudonorm,
        Op::Repeat { .. } | Op::Mirror { .. } => true,
        _ => false,
    })
}

/// What `sharpen` returns for a mesh it leaves as it is.
pub fn unchanged(mesh: &Mesh, (vertex_f, centre_f): (Vec<f64>, Vec<f64>)) -> Sharpened {
    Sharpened {
        features: vec![false; mesh.vertices.len()],
        cells: 0,
        flips: 0,
        max_abs_f: vertex_f.iter().fold(0.0f64, |m, f| m.max(*f)),
        max_centre_f: centre_f.iter().fold(0.0f64, |m, f| m.max(*f)),
        vertex_f,
        centre_f,
    }
}

/// Sharpens an adaptive mesh (`bisect`) whose cells range from `grid`'s to `levels`
/// doublings coarser: a crease's triangles are as fine as its chamfer needed, so each
/// scale's pass fans the cells of its size (`sharpen`), leaving the features earlier
/// passes made where they are.
pub fn sharpen_levels<'p, F>(
    mesh: &mut Mesh,
    (grid, levels): (Grid, u32),
    tol: f64,
    make: F,
    known: (Vec<f64>, Vec<f64>),
) -> Sharpened
where
    F: Fn() -> Evaluator<'p> + Sync,
{
    let mut done = unchanged(mesh, known);
    for k in 0..=levels {
        let g = Grid {
            min: grid.min,
            h: grid.h * (1u64 << k) as f64,
            n: (grid.n >> k).max(1),
        };
        let fixed = std::mem::take(&mut done.features);
        let known = (
            std::mem::take(&mut done.vertex_f),
            std::mem::take(&mut done.centre_f),
        );
        let next = sharpen_from(mesh, g, (tol, true), &make, known, fixed);
        done = Sharpened {
            cells: done.cells + next.cells,
            flips: done.flips + next.flips,
            ..next
        };
    }
    done
}

/// Sharpens `mesh` (the marching-tetrahedra mesh of `grid`, with |f| at each vertex and
/// at each triangle's centre in `vertex_f` and `centre_f`) in place; `make` gives an
/// evaluator of the scene per thread, `tol` the largest |f| a new vertex may have.
pub fn sharpen<'p, F>(
    mesh: &mut Mesh,
    grid: Grid,
    tol: f64,
    make: F,
    known: (Vec<f64>, Vec<f64>),
) -> Sharpened
where
    F: Fn() -> Evaluator<'p> + Sync,
{
    let fixed = vec![false; mesh.vertices.len()];
    sharpen_from(mesh, grid, (tol, false), &make, known, fixed)
}

/// As `sharpen`, with the vertices `fixed` already features (of a finer pass): cells that
/// hold one are left alone. `strict`: splits too leave no centre farther off than the
/// tolerance, a sixteenth of a cell or what they replace (for adaptive meshes, refined
/// until their centres met the tolerance).
fn sharpen_from<'p, F>(
    mesh: &mut Mesh,
    grid: Grid,
    (tol, strict): (f64, bool),
    make: &F,
    (mut vertex_f, mut centre_f): (Vec<f64>, Vec<f64>),
    fixed: Vec<bool>,
) -> Sharpened
where
    F: Fn() -> Evaluator<'p> + Sync,
{
    // The vertices from here on are this pass's.
    let fresh = mesh.vertices.len() as u32;
    let cell_of = |t: &[u32; 3]| cell_key(grid, centroid(&mesh.vertices, t));
    let mut order: Vec<(u64, u32)> = (mesh.triangles.par_iter().enumerate())
        .map(|(i, t)| (cell_of(t), i as u32))
        .collect();
    order.par_sort_unstable();
    let mut groups = Vec::new();
    let mut s = 0;
    for i in 1..=order.len() {
        if i == order.len() || order[i].0 != order[s].0 {
            groups.push(s..i);
            s = i;
        }
    }
    let hg = 0.25 * tol;
    let big = Big::new(mesh, grid);
    let fans: Vec<Fan> = (groups.par_iter())
        .map_init(&make, |ev, g| {
            let tris: Vec<u32> = order[g.clone()].iter().map(|&(_, t)| t).collect();
            let held = |t: &u32| {
                mesh.triangles[*t as usize]
                    .iter()
                    .any(|&w| fixed[w as usize])
            };
            if tris.iter().any(|&t| big.is(t as usize)) || tris.iter().any(held) {
                return None;
            }
            // A crease that a chamfer cuts off shows in how far the chamfer's centres lie
            // from the surface, and in how its normal leaves the surface's there (the
            // chamfer's triangles' normals agree with each other). A cell whose farthest
            // centre is within the tolerance and a sixteenth of a cell (a chamfer's centre
            // lies about a quarter of a cell off: on an adaptive mesh refined for a loose
            // tolerance, the creases' cells may be so fine that their chamfers lie within
            // it, yet face 45 degrees off), or whose farthest triangle faces as the surface
            // does (a curved patch), is left alone.
            let worst = *tris
                .iter()
                .max_by(|a, b| centre_f[**a as usize].total_cmp(&centre_f[**b as usize]))?;
            if centre_f[worst as usize] <= tol.min(grid.h / 16.0) {
                return None;
            }
            let p = mesh.triangles[worst as usize].map(|i| mesh.vertices[i as usize]);
            if facing(ev, p, hg, grid.h).is_some_and(|f| f >= SMOOTH) {
                return None;
            }
            let limit = centre_limit(&centre_f, &tris, (tol, grid.h));
            fan_of(
                ev,
                mesh,
                (grid, order[g.start].0),
                (&tris, limit),
                (tol, hg),
            )
        })
        .flatten()
        .collect();
    if fans.is_empty() {
        return Sharpened {
            features: fixed,
            ..unchanged(mesh, (vertex_f, centre_f))
        };
    }
    // Triangles per cell, for the neighbours' overlap tests, and each triangle's cell.
    let mut by_cell: HashMap<u64, Vec<u32>> = HashMap::default();
    let mut cell_of_tri = vec![0u64; mesh.triangles.len()];
    for &(k, t) in &order {
        by_cell.entry(k).or_default().push(t);
        cell_of_tri[t as usize] = k;
    }
    let mut alive = vec![true; mesh.triangles.len()];
    let mut features = fixed;
    // Each directed edge's triangle, for the cells across the fans' rims.
    let mut edge: HashMap<(u32, u32), u32> = HashMap::default();
    let mut indexed = 0;
    let mut examined: rustc_hash::FxHashSet<u64> = fans.iter().map(|f| f.key).collect();
    let mut cells = 0;
    let mut round = fans;
    for _ in 0..ROUNDS {
        let mut made = Vec::new();
        for fan in round {
            let x = mesh.vertices.len() as u32;
            let new: Vec<[u32; 3]> = fan.rim.iter().map(|&(a, b)| [x, a, b]).collect();
            let pos = |t: &[u32; 3]| {
                t.map(|i| {
                    if i == x {
                        fan.at
                    } else {
                        mesh.vertices[i as usize]
                    }
                })
            };
            let placed: Vec<[DVec3; 3]> = new.iter().map(pos).collect();
            let region = bounds(&placed);
            let clear = (neighbours(&by_cell, fan.key, big.reach)
                .chain(big.near(fan.key, big.reach)))
            .all(|t| {
                let other = pos(&mesh.triangles[t as usize]);
                !alive[t as usize]
                    || !meets(region, bounds(&[other]))
                    || fan.old.contains(&t)
                    || placed.iter().all(|n| !overlap(*n, other))
            });
            if !clear {
                continue;
            }
            mesh.vertices.push(fan.at);
            mesh.colors.push(fan.color);
            vertex_f.push(fan.f);
            features.push(true);
            for &t in &fan.old {
                alive[t as usize] = false;
            }
            let list = by_cell.entry(fan.key).or_default();
            list.clear();
            for n in new {
                list.push(mesh.triangles.len() as u32);
                mesh.triangles.push(n);
                cell_of_tri.push(fan.key);
                centre_f.push(f64::NAN);
                alive.push(true);
            }
            cells += 1;
            made.push(fan.rim);
        }
        if made.is_empty() {
            break;
        }
        // A crease leaving a fanned cell enters a cell across its rim, whose chamfer may
        // be too small for the first test: those cells are examined without it.
        // (Dead triangles' edges stay in the map; the lookups skip them.)
        for (i, t) in mesh.triangles.iter().enumerate().skip(indexed) {
            for k in 0..3 {
                edge.insert((t[k], t[(k + 1) % 3]), i as u32);
            }
        }
        indexed = mesh.triangles.len();
        let next: Vec<u64> = (made.iter().flatten())
            .filter_map(|&(a, b)| {
                let &t = edge.get(&(b, a))?;
                let key = cell_of_tri[t as usize];
                (alive[t as usize] && examined.insert(key)).then_some(key)
            })
            .collect();
        round = (next.par_iter())
            .map_init(&make, |ev, &key| {
                let tris: Vec<u32> = (by_cell[&key].iter().copied())
                    .filter(|&t| alive[t as usize])
                    .collect();
                let held =
                    |t: &u32| (mesh.triangles[*t as usize].iter()).any(|&w| features[w as usize]);
                if tris.iter().any(|&t| big.is(t as usize)) || tris.iter().any(held) {
                    return None;
                }
                let limit = centre_limit(&centre_f, &tris, (tol, grid.h));
                fan_of(ev, mesh, (grid, key), (&tris, limit), (tol, hg))
            })
            .flatten()
            .collect();
    }
    let flips = flip_along_creases(
        mesh,
        (&mut alive, &features, &mut centre_f),
        (&mut by_cell, &big),
        (grid, hg, tol, fresh),
        &make,
    );
    let splits = split_across_creases(
        mesh,
        (&mut alive, &mut features, &mut centre_f, &mut vertex_f),
        (&mut by_cell, &big),
        (grid, (hg, tol, strict), 2 * cells, fresh),
        &make,
    );
    // The new triangles' centres (NaN so far) are evaluated; every other value stands.
    let todo: Vec<usize> = (0..mesh.triangles.len())
        .filter(|&t| alive[t] && centre_f[t].is_nan())
        .collect();
    let values: Vec<f64> = (todo.par_iter())
        .map_init(&make, |ev, &t| {
            ev.eval_value(centroid(&mesh.vertices, &mesh.triangles[t]))
                .abs()
        })
        .collect();
    for (&t, v) in todo.iter().zip(values) {
        centre_f[t] = v;
    }
    let max_centre_f = (centre_f.iter().zip(&alive))
        .filter(|(_, a)| **a)
        .fold(0.0f64, |m, (f, _)| m.max(*f));
    // The fanned disks' inner vertices are gone: keep only the vertices still used.
    let mut used = vec![u32::MAX; mesh.vertices.len()];
    let mut tris = Vec::with_capacity(mesh.triangles.len());
    let (mut vertices, mut colors, mut feats) = (Vec::new(), Vec::new(), Vec::new());
    for (t, _) in mesh.triangles.iter().zip(&alive).filter(|(_, a)| **a) {
        tris.push(t.map(|v| {
            if used[v as usize] == u32::MAX {
                used[v as usize] = vertices.len() as u32;
                vertices.push(mesh.vertices[v as usize]);
                colors.push(mesh.colors[v as usize]);
                feats.push(features[v as usize]);
            }
            used[v as usize]
        }));
    }
    let max_abs_f = (used.iter().zip(&vertex_f))
        .filter(|(u, _)| **u != u32::MAX)
        .fold(0.0f64, |m, (_, f)| m.max(*f));
    let mut kept_f = vec![0.0; vertices.len()];
    for (&u, &f) in used.iter().zip(&vertex_f) {
        if u != u32::MAX {
            kept_f[u as usize] = f;
        }
    }
    let kept_centre: Vec<f64> = (centre_f.iter().zip(&alive))
        .filter(|(_, a)| **a)
        .map(|(f, _)| *f)
        .collect();
    *mesh = Mesh {
        vertices,
        colors,
        triangles: tris,
    };
    Sharpened {
        features: feats,
        cells,
        flips: flips + splits,
        max_abs_f,
        max_centre_f,
        vertex_f: kept_f,
        centre_f: kept_centre,
    }
}

/// The fan of one cell's triangles `tris`, where they hold a feature and a fan is valid.
fn fan_of(
    ev: &mut Evaluator,
    mesh: &Mesh,
    (grid, key): (Grid, u64),
    (tris, limit): (&[u32], f64),
    (tol, hg): (f64, f64),
) -> Option<Fan> {
    if tris.len() < 2 {
        return None;
    }
    let v = &mesh.vertices;
    let corners = |t: u32| mesh.triangles[t as usize];
    // One disk: every directed edge used once, the unpaired ones (the rim) one loop, and
    // V − E + F = 1.
    let mut directed: HashMap<(u32, u32), u32> = HashMap::default();
    for &t in tris {
        let c = corners(t);
        for k in 0..3 {
            if directed.insert((c[k], c[(k + 1) % 3]), t).is_some() {
                return None;
            }
        }
    }
    let mut next: HashMap<u32, u32> = HashMap::default();
    for &(a, b) in directed.keys() {
        if !directed.contains_key(&(b, a)) && next.insert(a, b).is_some() {
            return None;
        }
    }
    let first = *next.keys().min()?;
    let mut rim = Vec::with_capacity(next.len());
    let mut a = first;
    loop {
        let b = next[&a];
        rim.push((a, b));
        a = b;
        if a == first || rim.len() > next.len() {
            break;
        }
    }
    let mut verts: Vec<u32> = tris.iter().flat_map(|&t| corners(t)).collect();
    verts.sort_unstable();
    verts.dedup();
    let edges = (3 * tris.len() + rim.len()) / 2;
    if a != first
        || rim.len() != next.len()
        || verts.len() + tris.len() != edges + 1
        || !connected(tris, &directed, corners)
    {
        return None;
    }
    // The feature test, by the scene's normals at the vertices.
    let normals: Vec<DVec3> = (verts.iter())
        .map(|&i| gradient(ev, v[i as usize], hg).normalize_or_zero())
        .collect();
    let spread = normals
        .iter()
        .enumerate()
        .any(|(i, n)| normals[i + 1..].iter().any(|m| n.dot(*m) < FEATURE));
    if !spread {
        return None;
    }
    let points: Vec<DVec3> = verts.iter().map(|&i| v[i as usize]).collect();
    let (at, along) = qef(&points, &normals)?;
    let (lo, side) = cell_box(grid, key);
    // On a crease (one direction dropped), the crease's point nearest the vertices' mean
    // may lie beyond the cell while the crease passes through it: slid along the crease
    // into the cell, the fan's triangles stay on their sides.
    let slid = along.and_then(|d| {
        let (t0, t1) = (0..3).fold((f64::NEG_INFINITY, f64::INFINITY), |(t0, t1), a| {
            if d[a].abs() < 1e-12 {
                return (t0, t1);
            }
            let (p, q) = ((lo[a] - at[a]) / d[a], (lo[a] + side - at[a]) / d[a]);
            (t0.max(p.min(q)), t1.min(p.max(q)))
        });
        if t0 >= t1 || t0.is_nan() || (t0 <= 0.0 && 0.0 <= t1) {
            return None;
        }
        // Just inside the cell, by a hundredth of the crease's stretch in it.
        let s = if t1 < 0.0 { t1 } else { t0 };
        Some(at + d * (s + 0.01 * (t1 - t0) * s.signum()))
    });
    let fan = [Some(at), slid].into_iter().flatten().find_map(|at| {
        let normal = |i: u32| normals[verts.binary_search(&i).expect("a vertex of the cell")];
        fan_at(ev, (v, &rim, &normal), (lo, side), at, (tol, hg, limit))
    })?;
    Some(Fan {
        key,
        old: tris.to_vec(),
        rim,
        at: fan.0,
        color: fan.1,
        f: fan.2,
    })
}

/// The fan's vertex `at` and its colour, where the fan from it to `rim` is valid: `at`
/// within a cell of the cell (`lo`, `side`) and within `tol` of the surface, every fan
/// triangle proper and facing out (the gradient at its centre, or where its rim edge
/// crosses the crease and the gradient there is one side's, its rim ends' mean normal
/// `normal`), and no two overlapping.
fn fan_at(
    ev: &mut Evaluator,
    (v, rim, normal): (&[DVec3], &[(u32, u32)], &VertexNormal),
    (lo, side): (DVec3, f64),
    at: DVec3,
    (tol, hg, limit): (f64, f64, f64),
) -> Option<(DVec3, DVec3, f64)> {
    // The crease may pass just outside the cell whose chamfer cuts it off: the vertex may
    // lie as far as the neighbouring cells (the overlap tests then reach two cells out).
    let (lo, hi) = (lo - DVec3::splat(side), lo + DVec3::splat(2.0 * side));
    let margin = 1e-6 * side;
    if (at - lo).min_element() <= margin || (hi - at).min_element() <= margin {
        return None;
    }
    let (f, color) = ev.eval_color(at);
    if f.abs().is_nan() || f.abs() > tol {
        return None;
    }
    let fan: Vec<[DVec3; 3]> = rim
        .iter()
        .map(|&(a, b)| [at, v[a as usize], v[b as usize]])
        .collect();
    for (t, &(a, b)) in fan.iter().zip(rim) {
        if facing(ev, *t, hg, side)? <= 0.0 && raw_normal(*t).dot(normal(a) + normal(b)) <= 0.0 {
            return None;
        }
    }
    for i in 0..fan.len() {
        for j in i + 1..fan.len() {
            if overlap(fan[i], fan[j]) {
                return None;
            }
        }
    }
    // A fan triangle whose rim edge crosses a crease (its ends' normals apart) spans it
    // as the chamfer did, until the flips along the crease: its centre may lie as far off
    // as a chamfer's, a quarter of a cell. (With vertices placed loosely, the old
    // triangles' own centres lay off by as much and let such fans pass; at T/32 the
    // corners of an axis-aligned box kept their chamfers.)
    let spans = |(a, b): (u32, u32)| normal(a).dot(normal(b)) < FEATURE;
    let within = fan.iter().zip(rim).all(|(t, &e)| {
        let most = if spans(e) {
            limit.max(0.25 * side)
        } else {
            limit
        };
        ev.eval_value((t[0] + t[1] + t[2]) / 3.0).abs() <= most
    });
    if !within {
        return None;
    }
    Some((at, color, f.abs()))
}

/// Whether the triangles are one piece through their shared edges.
fn connected(
    tris: &[u32],
    directed: &HashMap<(u32, u32), u32>,
    corners: impl Fn(u32) -> [u32; 3],
) -> bool {
    let mut seen = vec![tris[0]];
    let mut stack = vec![tris[0]];
    while let Some(t) = stack.pop() {
        let c = corners(t);
        for k in 0..3 {
            if let Some(&o) = directed.get(&(c[(k + 1) % 3], c[k]))
                && !seen.contains(&o)
            {
                seen.push(o);
                stack.push(o);
            }
        }
    }
    seen.len() == tris.len()
}

/// Flips edges whose two triangles' third corners are features of different cells, where
/// both new triangles face the gradient better than the old pair and meet nothing else.
fn flip_along_creases<'p, F>(
    mesh: &mut Mesh,
    (alive, features, centre_f): (&mut [bool], &[bool], &mut [f64]),
    (by_cell, big): (&mut HashMap<u64, Vec<u32>>, &Big),
    (grid, hg, tol, fresh): (Grid, f64, f64, u32),
    make: &F,
) -> usize
where
    F: Fn() -> Evaluator<'p> + Sync,
{
    // Both triangles of a flip hold a feature, and so does any edge between features:
    // the triangles with a feature corner are all that the flips look up (one of this
    // pass's: an adaptive mesh's coarser passes leave the finer ones' flips alone).
    let featured = |t: &[u32; 3]| t.iter().any(|&w| features[w as usize] && w >= fresh);
    let candidates: Vec<usize> = (0..mesh.triangles.len())
        .filter(|&i| alive[i] && featured(&mesh.triangles[i]))
        .collect();
    let mut edge: HashMap<(u32, u32), u32> = HashMap::default();
    for (i, t) in mesh.triangles.iter().enumerate() {
        if alive[i] {
            for k in 0..3 {
                edge.insert((t[k], t[(k + 1) % 3]), i as u32);
            }
        }
    }
    let third = |t: [u32; 3], a: u32, b: u32| t.into_iter().find(|&w| w != a && w != b);
    let mut ev = make();
    let mut flips = 0;
    for &i in &candidates {
        for k in 0..3 {
            if !alive[i] {
                break;
            }
            let t = mesh.triangles[i];
            let (a, b) = (t[k], t[(k + 1) % 3]);
            let Some(&j) = edge.get(&(b, a)) else {
                continue;
            };
            if big.is(i) || big.is(j as usize) {
                continue;
            }
            let (Some(f1), Some(f2)) = (third(t, a, b), third(mesh.triangles[j as usize], a, b))
            else {
                continue;
            };
            let both = features[f1 as usize] && features[f2 as usize];
            if !(features[f1 as usize] || features[f2 as usize])
                || f1 == f2
                || edge.contains_key(&(f1, f2))
                || edge.contains_key(&(f2, f1))
            {
                continue;
            }
            let v = &mesh.vertices;
            let p = |t: [u32; 3]| t.map(|w| v[w as usize]);
            let new = [[a, f2, f1], [f2, b, f1]];
            let old = [t, mesh.triangles[j as usize]];
            let facing = |ev: &mut Evaluator, t| facing(ev, t, hg, grid.h).unwrap_or(-1.0);
            // Between two crease vertices the new edge runs along the crease: both sides
            // must face well. From one, a flip is taken only where the pair lies across
            // the crease (faces worse than `FACING`) and the flip makes it face better (a
            // crease vertex whose neighbour across the crease could not be fanned): on the
            // smooth necks of the molecule's blends, flipping wherever facing improved
            // made 39,045 flips at 128 cells and took 14.5 s against 3 s.
            let worst_old = facing(&mut ev, p(old[0])).min(facing(&mut ev, p(old[1])));
            if !both && worst_old >= FACING {
                continue;
            }
            let worst_new = facing(&mut ev, p(new[0])).min(facing(&mut ev, p(new[1])));
            let good = if both {
                worst_new >= FACING && worst_new > worst_old
            } else {
                worst_new > 0.0 && worst_new > worst_old + 0.05
            };
            let limit = centre_limit(centre_f, &[i as u32, j], (tol, grid.h));
            if !good || !centres_within(&mut ev, &new.map(p), limit) {
                continue;
            }
            if !clear_of(
                mesh,
                (by_cell, big, alive),
                grid,
                (i, j as usize),
                &new.map(p),
            ) {
                continue;
            }
            for old in old {
                unindex(&mut edge, old);
            }
            for (slot, n) in [(i, new[0]), (j as usize, new[1])] {
                mesh.triangles[slot] = n;
                centre_f[slot] = f64::NAN;
                index(mesh, (&mut edge, &mut *by_cell), grid, slot);
            }
            flips += 1;
        }
    }
    flips
}

/// Splits the edge that a fan triangle (x, a, b) keeps across a crease where no flip took
/// it away (the cell across could not be fanned, or the flip failed): a vertex m on the
/// crease between a and b (where their tangent planes meet, nearest the edge's middle and
/// within a cell of it; |f| <= T) joins x, a, b and the third corner c of the triangle
/// across, so that x–m runs along the crease. The
/// two triangles become four (the edge split keeps the mesh closed, manifold and
/// oriented); x's two must face the gradient within `FACING`, all four must be proper,
/// face out and meet no other triangle. At most `most` splits (a fan has two triangles
/// across its crease): on smooth but sharply bent surfaces, splits may chain (the
/// molecule's blend necks at 128 cells chained 18,000 from 1,927 fans). Returns the edges
/// split.
fn split_across_creases<'p, F>(
    mesh: &mut Mesh,
    (alive, features, centre_f, vertex_f): (
        &mut Vec<bool>,
        &mut Vec<bool>,
        &mut Vec<f64>,
        &mut Vec<f64>,
    ),
    (by_cell, big): (&mut HashMap<u64, Vec<u32>>, &Big),
    (grid, (hg, tol, strict), most, fresh): (Grid, (f64, f64, bool), usize, u32),
    make: &F,
) -> usize
where
    F: Fn() -> Evaluator<'p> + Sync,
{
    let mut edge: HashMap<(u32, u32), u32> = HashMap::default();
    for (i, t) in mesh.triangles.iter().enumerate() {
        if alive[i] {
            for k in 0..3 {
                edge.insert((t[k], t[(k + 1) % 3]), i as u32);
            }
        }
    }
    let mut ev = make();
    let side = grid.h;
    let mut splits = 0;
    // A split's triangles on the far side may lie across the crease in turn: they are
    // examined again, so that the splits follow the crease.
    let mut queue: Vec<usize> = (0..mesh.triangles.len()).rev().collect();
    while let Some(i) = queue.pop() {
        if splits >= most {
            break;
        }
        let t = mesh.triangles[i];
        let feats: Vec<usize> = (0..3).filter(|&k| features[t[k] as usize]).collect();
        if !alive[i] || feats.len() != 1 || t[feats[0]] < fresh {
            continue;
        }
        let k = feats[0];
        let (x, a, b) = (t[k], t[(k + 1) % 3], t[(k + 2) % 3]);
        let v = &mesh.vertices;
        let (pa, pb) = (v[a as usize], v[b as usize]);
        let na = gradient(&mut ev, pa, hg).normalize_or_zero();
        let nb = gradient(&mut ev, pb, hg).normalize_or_zero();
        if na.dot(nb) >= FEATURE {
            continue;
        }
        let Some(&j) = edge.get(&(b, a)) else {
            continue;
        };
        if big.is(i) || big.is(j as usize) {
            continue;
        }
        let o = mesh.triangles[j as usize];
        let Some(c) = o.into_iter().find(|&w| w != a && w != b) else {
            continue;
        };
        let Some((m, _)) = qef(&[pa, pb], &[na, nb]) else {
            continue;
        };
        if (m - 0.5 * (pa + pb)).length() > side {
            continue;
        }
        let (f, color) = ev.eval_color(m);
        if f.is_nan() || f.abs() > tol {
            continue;
        }
        let mi = mesh.vertices.len() as u32;
        let new = [[x, a, mi], [x, mi, b], [mi, a, c], [b, mi, c]];
        let pos = |w: u32| if w == mi { m } else { v[w as usize] };
        let tri = |t: [u32; 3]| t.map(pos);
        let good = new.iter().enumerate().all(|(n, t)| {
            facing(&mut ev, tri(*t), hg, side).is_some_and(|f| f > 0.0 && (n >= 2 || f >= FACING))
        });
        // On a uniform mesh, no centre limit: a split's far-side triangles reach to the
        // crease from a corner beyond it, and limiting them left the rotated box at 48
        // cells with 0.53 % of its area more than 5 degrees off, against 0.26 %.
        let limit = || centre_limit(centre_f, &[i as u32, j], (tol, side));
        if !good || (strict && !centres_within(&mut ev, &new.map(tri), limit())) {
            continue;
        }
        if !clear_of(
            mesh,
            (by_cell, big, alive),
            grid,
            (i, j as usize),
            &new.map(tri),
        ) {
            continue;
        }
        mesh.vertices.push(m);
        mesh.colors.push(color);
        vertex_f.push(f.abs());
        features.push(true);
        for old in [t, o] {
            unindex(&mut edge, old);
        }
        let slots = [
            i,
            j as usize,
            mesh.triangles.len(),
            mesh.triangles.len() + 1,
        ];
        for (slot, n) in slots.into_iter().zip(new) {
            if slot < mesh.triangles.len() {
                mesh.triangles[slot] = n;
                centre_f[slot] = f64::NAN;
            } else {
                mesh.triangles.push(n);
                centre_f.push(f64::NAN);
                alive.push(true);
            }
            index(mesh, (&mut edge, &mut *by_cell), grid, slot);
            queue.push(slot);
        }
        splits += 1;
    }
    splits
}

/// Whether the triangles `new` (positions), which replace the pair in slots `i` and `j`,
/// meet neither each other nor any live triangle near that pair's cells but in what they
/// share.
fn clear_of(
    mesh: &Mesh,
    (by_cell, big, alive): (&HashMap<u64, Vec<u32>>, &Big, &[bool]),
    grid: Grid,
    (i, j): (usize, usize),
    new: &[[DVec3; 3]],
) -> bool {
    let v = &mesh.vertices;
    // Nor one another (folded onto each other across a shared edge).
    for (a, n) in new.iter().enumerate() {
        if new[a + 1..].iter().any(|m| overlap(*n, *m)) {
            return false;
        }
    }
    let region = bounds(new);
    let keys = [i, j].map(|s| cell_key(grid, centroid(v, &mesh.triangles[s])));
    keys.iter().all(|&key| {
        (neighbours(by_cell, key, big.reach).chain(big.near(key, big.reach))).all(|q| {
            let q = q as usize;
            let other = mesh.triangles[q].map(|w| v[w as usize]);
            !alive[q]
                || q == i
                || q == j
                || !meets(region, bounds(&[other]))
                || new.iter().all(|n| !overlap(*n, other))
        })
    })
}

/// Each directed edge's triangle.
type EdgeMap = HashMap<(u32, u32), u32>;

/// Drops triangle `t`'s directed edges from `edge`.
fn unindex(edge: &mut EdgeMap, t: [u32; 3]) {
    for k in 0..3 {
        edge.remove(&(t[k], t[(k + 1) % 3]));
    }
}

/// Enters the triangle in `slot` (changed or new) in `edge` and in its cell's list.
fn index(
    mesh: &Mesh,
    (edge, by_cell): (&mut EdgeMap, &mut HashMap<u64, Vec<u32>>),
    grid: Grid,
    slot: usize,
) {
    let n = mesh.triangles[slot];
    for k in 0..3 {
        edge.insert((n[k], n[(k + 1) % 3]), slot as u32);
    }
    let list = by_cell
        .entry(cell_key(grid, centroid(&mesh.vertices, &n)))
        .or_default();
    if !list.contains(&(slot as u32)) {
        list.push(slot as u32);
    }
}

/// The triangles listed in the cells within `reach` cells of `key` (along each axis): a
/// triangle lies within one cell of the cell it is listed in (fans whose vertex is in a
/// neighbour, flips across a face), so two cells out holds all that could meet one of the
/// cell's own (a triangle may be listed more than once after flips).
fn neighbours(
    by_cell: &HashMap<u64, Vec<u32>>,
    key: u64,
    reach: i64,
) -> impl Iterator<Item = u32> + '_ {
    let c = unpack(key);
    let w = 2 * reach + 1;
    (0..w * w * w).flat_map(move |n| {
        let d = [n % w, n / w % w, n / (w * w)].map(|x| x - reach);
        let q = [0, 1, 2].map(|a| c[a] as i64 + d[a]);
        let list = (q.iter().all(|&x| (0..1 << 21).contains(&x)))
            .then(|| by_cell.get(&pack(q.map(|x| x as u32))))
            .flatten();
        list.into_iter().flatten().copied()
    })
}

/// How far off a fan, flip or split may leave a centre that replaces the triangles `old`
/// (|f| at their centres in `centre_f`, NaN where not yet known): the tolerance, a
/// sixteenth of a cell of side `h`, or their farthest.
fn centre_limit(centre_f: &[f64], old: &[u32], (tol, h): (f64, f64)) -> f64 {
    (old.iter().map(|&t| centre_f[t as usize]))
        .filter(|f| !f.is_nan())
        .fold(tol.max(h / 16.0), f64::max)
}

/// Whether every triangle's centre lies within `limit` of the surface: a fan or flip
/// leaves no centre farther off than the triangles it replaces, the tolerance, or a
/// sixteenth of a cell (a chamfer's centres lie about a quarter of a cell off): a mesh
/// refined for its tolerance keeps every centre within it.
fn centres_within(ev: &mut Evaluator, tris: &[[DVec3; 3]], limit: f64) -> bool {
    tris.iter()
        .all(|t| ev.eval_value((t[0] + t[1] + t[2]) / 3.0).abs() <= limit)
}

/// The box of some triangles: the overlap tests' cheap first cut.
fn bounds(tris: &[[DVec3; 3]]) -> (DVec3, DVec3) {
    (tris.iter().flatten()).fold(
        (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
        |(lo, hi), p| (lo.min(*p), hi.max(*p)),
    )
}

fn meets((lo, hi): (DVec3, DVec3), (lo2, hi2): (DVec3, DVec3)) -> bool {
    !(lo.cmpgt(hi2) | lo2.cmpgt(hi)).any()
}

fn centroid(v: &[DVec3], t: &[u32; 3]) -> DVec3 {
    (v[t[0] as usize] + v[t[1] as usize] + v[t[2] as usize]) / 3.0
}

/// The cell holding `p`: a triangle of marching tetrahedra lies inside its tetrahedron,
/// so its centre lies inside its cell.
fn cell_key(grid: Grid, p: DVec3) -> u64 {
    let q = ((p - grid.min) / grid.h).floor().max(DVec3::ZERO);
    pack([q.x as u32, q.y as u32, q.z as u32].map(|a| a.min(grid.n - 1)))
}

fn pack(c: [u32; 3]) -> u64 {
    (c[0] as u64) | (c[1] as u64) << 21 | (c[2] as u64) << 42
}

fn unpack(k: u64) -> [u32; 3] {
    [0, 21, 42].map(|s| ((k >> s) & ((1 << 21) - 1)) as u32)
}

/// A cell's min corner and side.
fn cell_box(grid: Grid, key: u64) -> (DVec3, f64) {
    let c = unpack(key);
    let lo = grid.min + DVec3::new(c[0] as f64, c[1] as f64, c[2] as f64) * grid.h;
    (lo, grid.h)
}

/// The triangles larger than a cell (of an adaptive mesh's coarser leaves, `bisect`): never
/// fanned, flipped or split, and found for the overlap tests through the cells their boxes
/// meet, at a scale of their own size (a power of two of grid cells at least their box's
/// side, so each meets at most eight): a coarse triangle's centre may lie far from where it
/// passes a fan, and one scale for all let the city's walls crowd every lookup.
struct Big {
    /// How many cells out the overlap tests look: two where every triangle lies in its
    /// centre's cell (the uniform grid's), three where some reach a cell beyond.
    reach: i64,
    /// Per scale (cells per side of its cells), the large triangles by cell.
    scales: Vec<(u32, HashMap<u64, Vec<u32>>)>,
    of: Vec<bool>,
}

impl Big {
    fn new(mesh: &Mesh, grid: Grid) -> Big {
        let v = &mesh.vertices;
        let boxes: Vec<(DVec3, DVec3)> = (mesh.triangles.iter())
            .map(|t| {
                let p = t.map(|i| v[i as usize]);
                (p[0].min(p[1]).min(p[2]), p[0].max(p[1]).max(p[2]))
            })
            .collect();
        let of: Vec<bool> = (boxes.iter())
            .map(|(lo, hi)| (*hi - *lo).max_element() > grid.h * (1.0 + 1e-9))
            .collect();
        let mut scales: Vec<(u32, HashMap<u64, Vec<u32>>)> = Vec::new();
        for (t, ((lo, hi), _)) in boxes.iter().zip(&of).enumerate().filter(|(_, (_, b))| **b) {
            let side = (((*hi - *lo).max_element() / grid.h).ceil() as u32).next_power_of_two();
            let slot = match scales.iter().position(|(s, _)| *s == side) {
                Some(i) => i,
                None => {
                    scales.push((side, HashMap::default()));
                    scales.len() - 1
                }
            };
            let cells = &mut scales[slot].1;
            let [a, b] = [lo, hi].map(|p| unpack(cell_key(grid, *p)).map(|c| c / side));
            for z in a[2]..=b[2] {
                for y in a[1]..=b[1] {
                    for x in a[0]..=b[0] {
                        cells.entry(pack([x, y, z])).or_default().push(t as u32);
                    }
                }
            }
        }
        let inside = (mesh.triangles.iter().zip(&boxes)).all(|(t, (lo, hi))| {
            let (cell, _) = cell_box(grid, cell_key(grid, centroid(v, t)));
            let slack = 1e-9 * grid.h;
            (*lo - cell).min_element() >= -slack
                && (cell + DVec3::splat(grid.h) - *hi).min_element() >= -slack
        });
        let reach = if inside { 2 } else { 3 };
        Big { reach, scales, of }
    }

    fn is(&self, t: usize) -> bool {
        self.of.get(t).copied().unwrap_or(false)
    }

    /// The large triangles whose boxes may meet the cells within `reach` of `key`.
    fn near(&self, key: u64, reach: i64) -> impl Iterator<Item = u32> + '_ {
        let c = unpack(key);
        let reach = reach as u32;
        self.scales.iter().flat_map(move |(side, cells)| {
            let lo = c.map(|a| a.saturating_sub(reach) / side);
            let hi = c.map(|a| (a + reach) / side);
            (lo[2]..=hi[2])
                .flat_map(move |z| {
                    (lo[1]..=hi[1]).flat_map(move |y| (lo[0]..=hi[0]).map(move |x| [x, y, z]))
                })
                .flat_map(move |q| cells.get(&pack(q)).into_iter().flatten().copied())
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_scenes_that_can_crease_are_examined() {
        let prog = |root: &str| {
            let doc = format!(
                r#"{{"format": "zeno-scene", "version": 1, "camera": {{"eye": [0, 0, 5], "target": [0, 0, 0], "up": [0, 1, 0], "fov_y": 40}}, "root": {root}}}"#
            );
            let scene = crate::scene::from_json_str(&doc, "t.json").expect("scene");
            crate::compile::compile(&scene.root, 100.0)
        };
        let sphere = r#"{"type": "sphere", "radius": 0.5}"#;
        let moved = r#"{"type": "transform", "translate": [0.6, 0, 0], "child": {"type": "sphere", "radius": 0.5}}"#;
        let smooth = format!(
            r#"{{"type": "blend", "mode": "polynomial", "radius": 0.1, "children": [{sphere}, {moved}]}}"#
        );
        assert!(!may_crease(&prog(&smooth)));
        assert!(!may_crease(&prog(sphere)));
        // Two spheres' hard union meets in a circle; a box has edges.
        assert!(may_crease(&prog(&format!(
            r#"{{"type": "union", "children": [{sphere}, {moved}]}}"#
        ))));
        assert!(may_crease(&prog(
            r#"{"type": "box", "half_extents": [0.5, 0.3, 0.2]}"#
        )));
    }
}
