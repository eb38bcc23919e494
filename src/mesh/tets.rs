//! Marching tetrahedra over a sparse grid: the surface's triangles, closed and manifold by
//! construction.
//!
//! - **Sparse.** Blocks of `BLOCK`³ cells are found top-down, each with the program pruned
//!   for its ball (`accel::prune`). A block whose centre value exceeds its ball's radius has
//!   no surface in it (Lipschitz 1), nor on its faces, and is never split.
//! - **Consistent.** Every grid corner has one value: a corner on faces that blocks share
//!   takes its owner's (`Owners::holder`), so neighbouring cells see the same signs. Each
//!   cell is split into the six Kuhn tetrahedra around its main diagonal, which triangulate
//!   shared faces alike.
//! - **Closed and manifold.** The triangles are the zero set of the piecewise-linear field
//!   of the signs (a value of exactly 0 counts as outside), whose level set is a closed
//!   2-manifold inside the grid. Vertices lie strictly inside their grid edges, so no
//!   triangle is degenerate, and each triangle stays inside its tetrahedron, so no two cross.
//! - **On the surface.** Each vertex is placed on its edge by false position on the scene's
//!   f64 value until |f| <= T/32, then kept at least a fraction of the edge from its ends
//!   (at most T/2 more): |f(v)| <= T.
//! - **Oriented.** Each triangle is ordered by its tetrahedron's orientation so that its
//!   normal points out of the solid.

use super::Progress;
use crate::accel::prune::prune;
use crate::compile::Program;
use crate::eval::Evaluator;
use glam::DVec3;
use rayon::prelude::*;
use rustc_hash::FxHashMap as HashMap;

/// Cells per block side: one pruned program per block.
const BLOCK: u32 = 4;

/// Blocks near the surface: (first cell, the program pruned for the block's ball).
type Blocks = Vec<([u32; 3], Program)>;

/// The grid: `n` cells per side of `h` from `min`.
#[derive(Copy, Clone, Debug)]
pub struct Grid {
    pub min: DVec3,
    pub h: f64,
    pub n: u32,
}

impl Grid {
    pub(super) fn point(&self, c: [u32; 3]) -> DVec3 {
        self.min + DVec3::new(c[0] as f64, c[1] as f64, c[2] as f64) * self.h
    }

    /// A block's sort key: its coordinates packed.
    fn key(c: [u32; 3]) -> u64 {
        (c[0] as u64) | (c[1] as u64) << 21 | (c[2] as u64) << 42
    }
}

/// The extracted surface: vertices, triangles (outward), and each vertex's colour.
pub struct Surface {
    pub vertices: Vec<DVec3>,
    pub colors: Vec<DVec3>,
    pub triangles: Vec<[u32; 3]>,
    /// Triangles uniform marching cubes would make from the same corner values.
    pub cubes_triangles: Option<usize>,
    /// |f| at each vertex (the block's program is the scene's in its ball), and at each
    /// triangle's centre.
    pub vertex_f: Vec<f64>,
    pub centre_f: Vec<f64>,
    /// Blocks that held surface, and blocks proved empty or full.
    pub blocks: usize,
    pub skipped: usize,
}

/// The surface of `prog` inside `grid` (which must hold the solid with room to spare),
/// vertices within `tol` of the zero set; `None` once `progress` is cancelled.
pub fn extract(prog: &Program, grid: Grid, tol: f64, progress: &Progress) -> Option<Surface> {
    // Blocks near the surface, with their programs, in order.
    let mut blocks = Vec::new();
    let mut skipped = 0;
    find_blocks(
        prog,
        (grid, progress),
        ([0; 3], grid.n),
        (&mut blocks, &mut skipped),
    );
    blocks.sort_by_key(|(at, _)| Grid::key(*at));
    // Progress: a tenth for finding the blocks, then corners, triangles and vertices.
    progress.set(0.1);
    let done = std::sync::atomic::AtomicUsize::new(0);
    let tick = |share: (f64, f64), of: usize| {
        let d = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
        if d.is_multiple_of(64) {
            progress.set(share.0 + share.1 * d as f64 / of.max(1) as f64);
        }
    };
    if progress.cancelled() {
        return None;
    }
    // Corner values per block, as f32 with their signs kept. A corner on faces that blocks
    // share takes its owner's value (`Owners`), so every cell sees one sign.
    let lattices: Vec<Vec<f32>> = (blocks.par_iter())
        .map(|(at, p)| {
            tick((0.1, 0.4), blocks.len());
            if progress.cancelled() {
                return Vec::new();
            }
            let mut ev = Evaluator::new(p);
            let mut out = Vec::with_capacity(LATTICE);
            for z in 0..=BLOCK {
                for y in 0..=BLOCK {
                    for x in 0..=BLOCK {
                        let v = ev.eval(grid.point([at[0] + x, at[1] + y, at[2] + z]));
                        out.push(signed_f32(v));
                    }
                }
            }
            out
        })
        .collect();
    if progress.cancelled() {
        return None;
    }
    let owners = Owners::new(&blocks);
    let value = |c: [u32; 3]| -> f32 {
        let (b, at) = owners.holder([2 * c[0], 2 * c[1], 2 * c[2]]);
        lattices[b][local(c, at)]
    };
    done.store(0, std::sync::atomic::Ordering::Relaxed);
    let cubes_triangles = (blocks.par_iter())
        .map(|(at, _)| block_cubes_triangles(*at, &value))
        .sum();
    // Triangles, as edge keys (`edge_key`), block by block.
    let keyed: Vec<[u64; 3]> = (blocks.par_iter())
        .flat_map_iter(|(at, _)| {
            tick((0.5, 0.1), blocks.len());
            block_triangles(*at, &value)
        })
        .collect();
    if progress.cancelled() {
        return None;
    }
    // One vertex per edge: the sorted distinct keys, triangles by their places there.
    // (Serially: rayon's flatten of arrays collected through a list of tiny vectors, 2.5 GB
    // for 25 M keys.)
    let mut edges: Vec<u64> = Vec::with_capacity(3 * keyed.len());
    for t in &keyed {
        edges.extend_from_slice(t);
    }
    edges.par_sort_unstable();
    edges.dedup();
    let triangles: Vec<[u32; 3]> = (keyed.par_iter())
        .map(|t| t.map(|e| edges.binary_search(&e).expect("an edge") as u32))
        .collect();
    drop(keyed);
    done.store(0, std::sync::atomic::Ordering::Relaxed);
    let placed: Vec<(DVec3, DVec3, f64)> = (edges.par_iter())
        .map_init(
            || None::<(usize, Evaluator<'_>)>,
            |ev, &key| {
                tick((0.6, 0.3), edges.len());
                if progress.cancelled() {
                    return (DVec3::ZERO, DVec3::ZERO, 0.0);
                }
                let (c0, c1) = edge_ends(key);
                // The program of a block that holds the edge (its midpoint) is exact on it.
                let (b, _) = owners.holder([c0[0] + c1[0], c0[1] + c1[1], c0[2] + c1[2]]);
                if ev.as_ref().is_none_or(|(at, _)| *at != b) {
                    *ev = Some((b, Evaluator::new(&blocks[b].1)));
                }
                let e = &mut ev.as_mut().expect("an evaluator").1;
                let (v0, v1) = (value(c0) as f64, value(c1) as f64);
                let (p0, p1) = (grid.point(c0), grid.point(c1));
                let ((a, fa), (o, fo)) = if v0 < 0.0 {
                    ((p0, v0), (p1, v1))
                } else {
                    ((p1, v1), (p0, v0))
                };
                let v = place(e, (a, fa), (o, fo), (grid.h, tol));
                let (f, color) = e.eval_color(v);
                (v, color, f.abs())
            },
        )
        .collect();
    if progress.cancelled() {
        return None;
    }
    // How far the flat triangles leave the surface at their centres (each in its cell's
    // block, whose program is the scene's there).
    let centre_f: Vec<f64> = (triangles.par_iter())
        .map_init(
            || None::<(usize, Evaluator<'_>)>,
            |ev, t| {
                let c = t.iter().map(|&i| placed[i as usize].0).sum::<DVec3>() / 3.0;
                let q = ((c - grid.min) / grid.h).floor().max(DVec3::ZERO);
                let cell = [q.x as u32, q.y as u32, q.z as u32].map(|a| a.min(grid.n - 1));
                let Some((b, _)) = owners.find(cell.map(|a| 2 * a + 1)) else {
                    return 0.0;
                };
                if ev.as_ref().is_none_or(|(at, _)| *at != b) {
                    *ev = Some((b, Evaluator::new(&blocks[b].1)));
                }
                ev.as_mut().expect("an evaluator").1.eval(c).abs()
            },
        )
        .collect();
    Some(Surface {
        vertices: placed.iter().map(|p| p.0).collect(),
        colors: placed.iter().map(|p| p.1).collect(),
        cubes_triangles: Some(cubes_triangles),
        vertex_f: placed.iter().map(|p| p.2).collect(),
        centre_f,
        triangles,
        blocks: blocks.len(),
        skipped,
    })
}

/// Collects the blocks of `BLOCK`³ cells under (at, size) that may hold surface, each with
/// its pruned program; counts the blocks proved to hold none.
fn find_blocks(
    parent: &Program,
    (grid, progress): (Grid, &Progress),
    (at, size): ([u32; 3], u32),
    (out, skipped): (&mut Blocks, &mut usize),
) {
    if progress.cancelled() {
        return;
    }
    let half = 0.5 * size as f64 * grid.h;
    let centre = grid.point(at) + DVec3::splat(half);
    let ball = half * 3f64.sqrt();
    let p = prune(parent, centre, ball, false);
    // No zero within the ball, faces included.
    if p.center_value.abs() > ball * (1.0 + 1e-9) + 1e-12 {
        *skipped += 1;
        return;
    }
    if size <= BLOCK {
        out.push((at, p.prog));
        return;
    }
    let h = size / 2;
    let kids: Vec<[u32; 3]> = (0..8u32)
        .map(|k| {
            [
                at[0] + h * (k & 1),
                at[1] + h * (k >> 1 & 1),
                at[2] + h * (k >> 2),
            ]
        })
        .collect();
    if size >= 8 * BLOCK {
        let parts: Vec<(Blocks, usize)> = (kids.par_iter())
            .map(|&k| {
                let (mut o, mut s) = (Vec::new(), 0);
                find_blocks(&p.prog, (grid, progress), (k, h), (&mut o, &mut s));
                (o, s)
            })
            .collect();
        for (o, s) in parts {
            out.extend(o);
            *skipped += s;
        }
    } else {
        for k in kids {
            find_blocks(&p.prog, (grid, progress), (k, h), (out, skipped));
        }
    }
}

/// The six Kuhn tetrahedra of a cell, as corner bit indices (x 1, y 2, z 4): each follows
/// one monotone path from corner 0 to corner 7.
pub(super) const TETS: [[usize; 4]; 6] = [
    [0, 1, 3, 7],
    [0, 1, 5, 7],
    [0, 2, 3, 7],
    [0, 2, 6, 7],
    [0, 4, 5, 7],
    [0, 4, 6, 7],
];

/// Corners per block lattice.
const LATTICE: usize = ((BLOCK + 1) * (BLOCK + 1) * (BLOCK + 1)) as usize;

/// `v` as f32 with its sign: a negative value too small for f32 stays negative (-0 would
/// count as outside).
fn signed_f32(v: f64) -> f32 {
    let f = v as f32;
    if v < 0.0 && f >= 0.0 {
        -f32::MIN_POSITIVE
    } else {
        f
    }
}

/// A corner's place in the lattice of the block at `at`.
fn local(c: [u32; 3], at: [u32; 3]) -> usize {
    let d = [c[0] - at[0], c[1] - at[1], c[2] - at[2]];
    let s = (BLOCK + 1) as usize;
    d[0] as usize + s * (d[1] as usize + s * d[2] as usize)
}

/// The blocks by their first cell: which one holds a point of the grid.
struct Owners(HashMap<[u32; 3], usize>);

impl Owners {
    fn new(blocks: &Blocks) -> Owners {
        Owners(
            blocks
                .iter()
                .enumerate()
                .map(|(i, (at, _))| (*at, i))
                .collect(),
        )
    }

    /// The block (index, first cell) that holds the point at half-cell coordinates `c2`:
    /// of the blocks whose closed cube holds it, the one with the least coordinates there is.
    fn holder(&self, c2: [u32; 3]) -> (usize, [u32; 3]) {
        self.find(c2)
            .expect("a point of a meshed cell lies in its block")
    }

    /// As `holder`, `None` where no meshed block holds the point.
    fn find(&self, c2: [u32; 3]) -> Option<(usize, [u32; 3])> {
        let b2 = 2 * BLOCK;
        let choices = |a: usize| {
            let q = c2[a] / b2;
            if c2[a].is_multiple_of(b2) && q > 0 {
                [Some((q - 1) * BLOCK), Some(q * BLOCK)]
            } else {
                [Some(q * BLOCK), None]
            }
        };
        let (xs, ys, zs) = (choices(0), choices(1), choices(2));
        for z in zs.iter().flatten() {
            for y in ys.iter().flatten() {
                for x in xs.iter().flatten() {
                    if let Some(&i) = self.0.get(&[*x, *y, *z]) {
                        return Some((i, [*x, *y, *z]));
                    }
                }
            }
        }
        None
    }
}

/// An edge of the Kuhn triangulation joins a corner c to c + d for d a nonzero 0/1 vector:
/// its key is c's (20 bits an axis) and d's 3 bits.
fn edge_key(c: [u32; 3], d: usize) -> u64 {
    ((c[0] as u64) | (c[1] as u64) << 20 | (c[2] as u64) << 40) << 3 | d as u64
}

fn edge_ends(key: u64) -> ([u32; 3], [u32; 3]) {
    let (d, k) = ((key & 7) as usize, key >> 3);
    let m = (1u64 << 20) - 1;
    let c = [(k & m) as u32, (k >> 20 & m) as u32, (k >> 40 & m) as u32];
    let e = [
        c[0] + (d & 1) as u32,
        c[1] + (d >> 1 & 1) as u32,
        c[2] + (d >> 2) as u32,
    ];
    (c, e)
}

/// Calls `f` with each cell of the block at `at` that the surface crosses: a function of
/// its corners' grid points (bit index `b`: x, y, z in bits 0, 1, 2) and which are inside.
fn crossed_cells(
    at: [u32; 3],
    value: &(impl Fn([u32; 3]) -> f32 + Sync),
    mut f: impl FnMut(&dyn Fn(usize) -> [u32; 3], [bool; 8]),
) {
    for z in 0..BLOCK {
        for y in 0..BLOCK {
            for x in 0..BLOCK {
                let base = [at[0] + x, at[1] + y, at[2] + z];
                let corner = |b: usize| {
                    [
                        base[0] + (b & 1) as u32,
                        base[1] + (b >> 1 & 1) as u32,
                        base[2] + (b >> 2) as u32,
                    ]
                };
                let inside: [bool; 8] = std::array::from_fn(|b| value(corner(b)) < 0.0);
                if inside.iter().any(|&i| i) && inside.iter().any(|&i| !i) {
                    f(&corner, inside);
                }
            }
        }
    }
}

/// The triangles of one block's cells, each as three edge keys, ordered outward.
fn block_triangles(at: [u32; 3], value: &(impl Fn([u32; 3]) -> f32 + Sync)) -> Vec<[u64; 3]> {
    let mut out = Vec::new();
    crossed_cells(at, value, |corner, inside| {
        // Corners on one tetrahedron's edge: one's bits hold the other's.
        let e = |i: usize, o: usize| edge_key(corner(i & o), i ^ o);
        for tet in TETS {
            tet_triangles(tet, &e, &inside, &mut out);
        }
    });
    out
}

/// The triangles uniform marching cubes (Lorensen and Cline's table) would make in one
/// block's cells, for comparison.
fn block_cubes_triangles(at: [u32; 3], value: &(impl Fn([u32; 3]) -> f32 + Sync)) -> usize {
    let mut n = 0;
    crossed_cells(at, value, |_, inside| n += cube_triangles(inside));
    n
}

/// Marching cubes' triangles in a cell whose corners `inside` are: one polygon for each
/// group of the four or fewer corners on one side (the inside, or the outside where more
/// are inside) joined by cube edges, with a vertex on each cube edge leaving the group,
/// fanned into that many less two triangles. That is the table's count in all fifteen of
/// its cases, corners of a face that meet only diagonally kept apart as the table keeps
/// them.
pub fn cube_triangles(inside: [bool; 8]) -> usize {
    let count = inside.iter().filter(|&&i| i).count();
    let side: [bool; 8] = std::array::from_fn(|b| inside[b] == (count <= 4));
    let mut seen = [false; 8];
    let mut triangles = 0;
    for start in 0..8 {
        if !side[start] || seen[start] {
            continue;
        }
        let (mut stack, mut cut) = (vec![start], 0);
        seen[start] = true;
        while let Some(b) = stack.pop() {
            for axis in 0..3 {
                let o = b ^ (1 << axis);
                if !side[o] {
                    cut += 1;
                } else if !seen[o] {
                    seen[o] = true;
                    stack.push(o);
                }
            }
        }
        triangles += cut - 2;
    }
    triangles
}

/// The offset of corner bit index `b` in a unit cell.
fn offset(b: usize) -> DVec3 {
    DVec3::new((b & 1) as f64, (b >> 1 & 1) as f64, (b >> 2) as f64)
}

/// Whether the tetrahedron (a, b, c, d) of cell corners is positively oriented.
fn positive(a: usize, b: usize, c: usize, d: usize) -> bool {
    let (pa, pb, pc, pd) = (offset(a), offset(b), offset(c), offset(d));
    (pb - pa).dot((pc - pa).cross(pd - pa)) > 0.0
}

/// One tetrahedron's triangles (0, 1 or 2), outward, their edges keyed by `e`.
fn tet_triangles(
    tet: [usize; 4],
    e: &impl Fn(usize, usize) -> u64,
    inside: &[bool; 8],
    out: &mut Vec<[u64; 3]>,
) {
    let ins: Vec<usize> = tet.iter().copied().filter(|&b| inside[b]).collect();
    let outs: Vec<usize> = tet.iter().copied().filter(|&b| !inside[b]).collect();
    match (ins.as_slice(), outs.as_slice()) {
        // With (i, a, b, c) positive, (e_ia, e_ib, e_ic) faces away from i: out of the solid.
        (&[i], &[mut a, mut b, c]) => {
            if !positive(i, a, b, c) {
                std::mem::swap(&mut a, &mut b);
            }
            out.push([e(i, a), e(i, b), e(i, c)]);
        }
        // Away from the one outside corner is into the solid: reversed.
        (&[mut a, mut b, c], &[o]) => {
            if !positive(o, a, b, c) {
                std::mem::swap(&mut a, &mut b);
            }
            out.push([e(a, o), e(c, o), e(b, o)]);
        }
        // With (i1, i2, o1, o2) positive, the quad (i1o1, i1o2, i2o2, i2o1) faces out.
        (&[i1, i2], &[mut o1, mut o2]) => {
            if !positive(i1, i2, o1, o2) {
                std::mem::swap(&mut o1, &mut o2);
            }
            let q = [e(i1, o1), e(i1, o2), e(i2, o2), e(i2, o1)];
            out.push([q[0], q[1], q[2]]);
            out.push([q[0], q[2], q[3]]);
        }
        _ => {}
    }
}

/// How near the surface false position places a vertex, as a share of the tolerance: a
/// thirty-second. At a half, a small triangle beside a crease could tilt by several degrees
/// between vertices on either side of its face (at 1e-3 of their size, simplified: two cubes
/// 0.18 % of the area more than 5 degrees off and 1,940 triangles at a half, 0.012 % and
/// 1,190 at a thirty-second; a rotated box 0.33 % and 2,052, 0.15 % and 1,116; the molecule
/// 49,718 and 43,742 triangles, in about 5 % more time). Near a plane one step lands there.
const PLACED: f64 = 1.0 / 32.0;

/// The point of the segment from `a` (inside, value `fa` < 0) to `o` (outside, `fo` >= 0,
/// `h` long) where |f| <= tol/32 (`PLACED`), by false position (Illinois: the end that stays is halved),
/// kept at least tol/(2h) of the segment (and at most 1e-3) from its ends.
pub(super) fn place(
    ev: &mut Evaluator<'_>,
    (a, fa): (DVec3, f64),
    (o, fo): (DVec3, f64),
    (h, tol): (f64, f64),
) -> DVec3 {
    let (mut lo, mut hi, mut flo, mut fhi) = (0.0f64, 1.0f64, fa, fo);
    let mut t = 0.5;
    let mut side = 0i8;
    for _ in 0..100 {
        t = if fhi - flo > 0.0 {
            (lo - flo * (hi - lo) / (fhi - flo)).clamp(lo, hi)
        } else {
            0.5 * (lo + hi)
        };
        let v = ev.eval(a.lerp(o, t));
        if v.abs() <= PLACED * tol || hi - lo < 1e-15 {
            break;
        }
        if v < 0.0 {
            (lo, flo) = (t, v);
            if side == -1 {
                fhi *= 0.5;
            }
            side = -1;
        } else {
            (hi, fhi) = (t, v);
            if side == 1 {
                flo *= 0.5;
            }
            side = 1;
        }
    }
    let margin = (0.5 * tol / h).min(1e-3);
    a.lerp(o, t.clamp(margin, 1.0 - margin))
}

#[cfg(test)]
mod tests {
    use super::cube_triangles;

    fn corners(of: &[usize]) -> [bool; 8] {
        std::array::from_fn(|b| of.contains(&b))
    }

    /// The fifteen cases of Lorensen and Cline's table (corner b at x, y, z = bits 0, 1, 2),
    /// and every configuration counted as its complement is.
    #[test]
    fn marching_cubes_counts_match_the_table() {
        for (case, of, n) in [
            (0, &[][..], 0),
            (1, &[0][..], 1),
            (2, &[0, 1][..], 2),
            (3, &[0, 3][..], 2),
            (4, &[0, 7][..], 2),
            (5, &[0, 1, 2][..], 3),
            (6, &[0, 1, 7][..], 3),
            (7, &[1, 2, 4][..], 3),
            (8, &[0, 1, 2, 3][..], 2),
            (9, &[0, 1, 2, 4][..], 4),
            (10, &[0, 1, 6, 7][..], 4),
            (11, &[0, 1, 3, 7][..], 4),
            (12, &[1, 2, 3, 4][..], 4),
            (13, &[0, 3, 5, 6][..], 4),
            (14, &[0, 1, 3, 6][..], 4),
        ] {
            assert_eq!(cube_triangles(corners(of)), n, "case {case}");
        }
        for mask in 0..256usize {
            let inside: [bool; 8] = std::array::from_fn(|b| mask >> b & 1 == 1);
            let outside = inside.map(|i| !i);
            assert_eq!(
                cube_triangles(inside),
                cube_triangles(outside),
                "mask {mask}"
            );
        }
    }
}
