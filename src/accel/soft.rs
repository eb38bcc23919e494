//! A flat grid of soft-object key lists, for segment tracing (Galin et al. 2020) of a scene
//! that is one soft-object node. Each cell lists the keys whose support meets its box grown by
//! a margin, so a segment that stays in that grown box needs those keys alone; a cell that no
//! key of positive weight reaches has a field of at most zero, below the (positive)
//! threshold, and knows how many cells around it are as empty (a chessboard distance
//! transform), so a ray crosses empty space in one step per empty cube. A lookup is a floor
//! and an index: the octree's walk from its root, and its lazily pruned programs, were half
//! of the particles' render.

use crate::compile::{Bound, Op, Program, SoftKeyData};
use crate::eval::soft_field;
use crate::scene::Falloff;
use glam::DVec3;

/// Most cells a grid may have (5 bytes each: the offset of their keys and their distance).
const MAX_CELLS: usize = 1 << 21;
/// Most key entries over all cells (4 bytes each): past this the grid's cells are coarsened.
const MAX_ENTRIES: usize = 1 << 24;
/// Cell side in units of the smallest key radius. Particles at 500x500 (in-process render,
/// best of 5): 0.137 s at 0.5, 0.118-0.122 s at 0.75, 0.115-0.123 s at 1.0 and 1.25 with
/// 33 and 42 node evaluations per pixel against 25 at 0.75.
const CELL_PER_RADIUS: f64 = 0.75;
/// Margin of a cell's key box, per cell side: a segment from anywhere in the cell may run at
/// least this far (times the side) before it needs the next cell's keys. Larger margins
/// list more keys per cell for fewer steps: 0.118 s at 0.25, 0.120 s at 0.5, 0.130 s at 1.0.
const MARGIN: f64 = 0.25;

/// What the grid says of the region around a point: the keys that matter within `lo..hi`,
/// a box that holds the point. No key (`keys` empty) means no surface in the box.
pub struct Region<'a> {
    pub keys: KeyList<'a>,
    pub lo: DVec3,
    pub hi: DVec3,
    /// The points this answer serves as well as the one asked about (the cell, or the cube
    /// of empty cells), a margin inside `lo..hi` so that a ray in it has room to step: a
    /// ray's consecutive steps mostly stay in it.
    pub same_lo: DVec3,
    pub same_hi: DVec3,
}

impl Region<'_> {
    #[inline]
    pub fn serves(&self, p: DVec3) -> bool {
        p.cmpge(self.same_lo).all() && p.cmplt(self.same_hi).all()
    }
}

/// A cell's keys: indices into the grid's copy of the scene's keys.
#[derive(Clone, Copy)]
pub struct KeyList<'a> {
    pub all: &'a [SoftKeyData],
    pub index: &'a [u32],
}

impl<'a> KeyList<'a> {
    pub fn is_empty(&self) -> bool {
        self.index.is_empty()
    }

    pub fn len(&self) -> usize {
        self.index.len()
    }

    pub fn iter(&self) -> impl Iterator<Item = &'a SoftKeyData> + 'a {
        let all = self.all;
        self.index.iter().map(move |&i| &all[i as usize])
    }
}

pub struct SoftGrid {
    /// The grid's minimum corner and cell side.
    min: DVec3,
    side: f64,
    inv_side: f64,
    margin: f64,
    dims: [usize; 3],
    /// Cell `c`'s keys are `index[starts[c]..starts[c + 1]]`.
    starts: Vec<u32>,
    index: Vec<u32>,
    keys: Vec<SoftKeyData>,
    /// 0 where a positive key reaches the cell's grown box; else k: every cell within
    /// chessboard distance k − 1 is empty too (capped at 255).
    empty: Vec<u8>,
    /// What lookups compare with, kept: the range of cell coordinates they accept (the
    /// grid grown by half a margin), the last cell's coordinates and the grid's top corner.
    look: (DVec3, DVec3),
    last: DVec3,
    top: DVec3,
    pub threshold: f64,
    pub falloff: Falloff,
    /// The node's scale of values (its global Lipschitz constant's inverse), bounding
    /// sphere and colour: what the scene's own evaluation of it gives.
    inv_lip: f64,
    bound: Bound,
    pub color: DVec3,
}

impl SoftGrid {
    /// The grid of `prog`'s root, where it is a soft-object node with a positive threshold
    /// and finite keys (a field of zero far away is outside, so empty cells hold no surface).
    pub fn of(prog: &Program) -> Option<SoftGrid> {
        let root = prog.code.first()?;
        let Op::SoftObjects {
            keys,
            threshold,
            falloff,
            inv_lip,
            bound,
        } = &*root.op
        else {
            return None;
        };
        let finite = |k: &SoftKeyData| {
            k.center.is_finite() && k.radius.is_finite() && k.radius > 0.0 && k.weight.is_finite()
        };
        if threshold.is_nan() || *threshold <= 0.0 || !keys.iter().all(finite) {
            return None;
        }
        let positive = keys.iter().filter(|k| k.weight > 0.0);
        let (mut lo, mut hi) = (DVec3::INFINITY, DVec3::NEG_INFINITY);
        let mut r_min = f64::INFINITY;
        for k in positive {
            lo = lo.min(k.center - DVec3::splat(k.radius));
            hi = hi.max(k.center + DVec3::splat(k.radius));
            r_min = r_min.min(k.radius);
        }
        if !r_min.is_finite() {
            return None;
        }
        let extent = hi - lo;
        // Keys so far apart that their box overflows have no grid (plain tracing serves).
        if !extent.max_element().is_finite() {
            return None;
        }
        let mut side = (r_min * CELL_PER_RADIUS).max(extent.max_element() / 1024.0);
        loop {
            let dims = extent / side;
            let n =
                (dims.x.ceil().max(1.0) * dims.y.ceil().max(1.0) * dims.z.ceil().max(1.0)) as usize;
            // Each key meets about (2R / side + 2 + 2 margin)^3 cells.
            let per_key = keys
                .iter()
                .map(|k| ((2.0 * k.radius / side + 2.0 + 2.0 * MARGIN).powi(3)) as usize)
                .sum::<usize>();
            if n <= MAX_CELLS && per_key <= MAX_ENTRIES {
                break;
            }
            side *= 1.25;
        }
        let mut grid = SoftGrid::build(keys, (lo, hi), side, *threshold, *falloff);
        (grid.inv_lip, grid.bound, grid.color) = (*inv_lip, *bound, root.color.as_dvec3());
        Some(grid)
    }

    fn build(
        keys: &[SoftKeyData],
        (lo, hi): (DVec3, DVec3),
        side: f64,
        threshold: f64,
        falloff: Falloff,
    ) -> SoftGrid {
        let margin = MARGIN * side;
        let ext = hi - lo;
        let dims = [
            ((ext.x / side).ceil() as usize).max(1),
            ((ext.y / side).ceil() as usize).max(1),
            ((ext.z / side).ceil() as usize).max(1),
        ];
        let n = dims[0] * dims[1] * dims[2];
        let cell = |[i, j, k]: [usize; 3]| i + dims[0] * (j + dims[1] * k);
        // Cells whose grown boxes a key's support may meet: those within its box.
        let range = |c: f64, r: f64, axis: usize| {
            let a = ((c - r - margin - lo[axis]) / side).floor().max(0.0) as usize;
            let b = ((c + r + margin - lo[axis]) / side).floor().max(0.0) as usize;
            (a.min(dims[axis] - 1), b.min(dims[axis] - 1))
        };
        let meets = |k: &SoftKeyData, c: [usize; 3]| {
            let bmin = lo + DVec3::new(c[0] as f64, c[1] as f64, c[2] as f64) * side
                - DVec3::splat(margin);
            let bmax = bmin + DVec3::splat(side + 2.0 * margin);
            let q = k.center.clamp(bmin, bmax);
            // A hair of slack: a key that grazes the box is listed rather than lost.
            (q - k.center).length_squared() <= k.radius2 * (1.0 + 1e-9)
        };
        let each_cell = |k: &SoftKeyData, f: &mut dyn FnMut(usize)| {
            let (x0, x1) = range(k.center.x, k.radius, 0);
            let (y0, y1) = range(k.center.y, k.radius, 1);
            let (z0, z1) = range(k.center.z, k.radius, 2);
            for z in z0..=z1 {
                for y in y0..=y1 {
                    for x in x0..=x1 {
                        if meets(k, [x, y, z]) {
                            f(cell([x, y, z]));
                        }
                    }
                }
            }
        };
        // Two passes: count, then fill (a counting sort by cell).
        let mut starts = vec![0u32; n + 1];
        let mut empty = vec![1u8; n];
        for k in keys {
            each_cell(k, &mut |c| {
                starts[c + 1] += 1;
                if k.weight > 0.0 {
                    empty[c] = 0;
                }
            });
        }
        for c in 0..n {
            starts[c + 1] += starts[c];
        }
        let mut fill = starts.clone();
        let mut index = vec![0u32; starts[n] as usize];
        for (i, k) in keys.iter().enumerate() {
            each_cell(k, &mut |c| {
                index[fill[c] as usize] = i as u32;
                fill[c] += 1;
            });
        }
        // Cells that only negative keys reach hold no surface either: they count as empty.
        chessboard_distance(&mut empty, dims);
        let cells = DVec3::new(dims[0] as f64, dims[1] as f64, dims[2] as f64);
        let slack = DVec3::splat(0.5 * MARGIN);
        SoftGrid {
            look: (-slack, cells + slack),
            last: cells - DVec3::ONE,
            top: lo + cells * side,
            min: lo,
            side,
            inv_side: 1.0 / side,
            margin,
            dims,
            starts,
            index,
            keys: keys.to_vec(),
            empty,
            threshold,
            falloff,
            inv_lip: 1.0,
            bound: Bound {
                center: DVec3::ZERO,
                radius: f64::INFINITY,
            },
            color: DVec3::ONE,
        }
    }

    /// The region around `p`, or `None` outside the grid (where no positive key reaches).
    #[inline]
    pub fn region(&self, p: DVec3) -> Option<Region<'_>> {
        let f = (p - self.min) * self.inv_side;
        // Points a hair outside (a step that ended on the grid's face) belong to its edge
        // cells, whose grown boxes reach past it. (NaN coordinates fail both tests.)
        if !(f.cmpge(self.look.0).all() && f.cmplt(self.look.1).all()) {
            return None;
        }
        let cell = f.floor().clamp(DVec3::ZERO, self.last);
        let (i, j, k) = (cell.x as usize, cell.y as usize, cell.z as usize);
        let c = i + self.dims[0] * (j + self.dims[1] * k);
        let corner = self.min + cell * self.side;
        let e = self.empty[c];
        if e > 0 {
            let cube = (e - 1) as f64 * self.side;
            let reach = cube + self.margin;
            return Some(Region {
                keys: KeyList {
                    all: &self.keys,
                    index: &[],
                },
                lo: corner - DVec3::splat(reach),
                hi: corner + DVec3::splat(self.side + reach),
                // The cube's cells past the grid's faces are empty too, but lookups there
                // answer `None`.
                same_lo: (corner - DVec3::splat(cube)).max(self.min),
                same_hi: (corner + DVec3::splat(self.side + cube)).min(self.top),
            });
        }
        let (a, b) = (self.starts[c] as usize, self.starts[c + 1] as usize);
        Some(Region {
            keys: KeyList {
                all: &self.keys,
                index: &self.index[a..b],
            },
            lo: corner - DVec3::splat(self.margin),
            hi: corner + DVec3::splat(self.side + self.margin),
            same_lo: corner,
            same_hi: corner + DVec3::splat(self.side),
        })
    }

    /// The scene's value at `p` from the keys of `region` (which must hold `p` within its
    /// grown box): the soft-object node's own, `max((T − F) / L, bound distance)`.
    pub fn value_in(&self, keys: KeyList, p: DVec3) -> f64 {
        let raw = self.threshold - soft_field(p, keys.iter(), self.falloff);
        (raw * self.inv_lip).max(self.bound.distance(p))
    }

    /// The scene's gradient at `p` by central differences of spacing `h`, as
    /// `eval::gradient` takes it, from the keys of `p`'s cell alone: `None` where a sample
    /// leaves the cell's grown box (whose keys are all that matter inside it). With the
    /// keys each sample evaluated.
    pub fn gradient(&self, p: DVec3, h: f64) -> Option<(DVec3, usize)> {
        let r = self.region(p)?;
        let reach = DVec3::splat(h);
        if r.keys.is_empty() || !((p - reach).cmpge(r.lo).all() && (p + reach).cmple(r.hi).all()) {
            return None;
        }
        let d = |o: DVec3| self.value_in(r.keys, p + o) - self.value_in(r.keys, p - o);
        let g = DVec3::new(d(DVec3::X * h), d(DVec3::Y * h), d(DVec3::Z * h)) / (2.0 * h);
        Some((g, r.keys.len()))
    }

    /// Where the ray `origin + t dir` is within the grid's box (grown by the lookup slack):
    /// `None` if it never is.
    pub fn span(&self, origin: DVec3, dir: DVec3) -> Option<(f64, f64)> {
        let grow = DVec3::splat(0.25 * self.margin);
        let (t0, t1) = slabs(origin, dir, self.min - grow, self.top + grow);
        (t0 <= t1).then_some((t0, t1))
    }

    /// The sphere that holds every positive key's support, hence the surface.
    pub fn bound(&self) -> Bound {
        self.bound
    }
}

/// The ray's parameters where it enters and leaves the box `lo..hi` (enter > leave: a miss).
#[inline]
pub fn slabs(origin: DVec3, dir: DVec3, lo: DVec3, hi: DVec3) -> (f64, f64) {
    let inv = dir.recip();
    let a = (lo - origin) * inv;
    let b = (hi - origin) * inv;
    // NaN (a zero direction on a face) loses to the other bounds in max/min.
    let near = a.min(b);
    let far = a.max(b);
    (near.x.max(near.y).max(near.z), far.x.min(far.y).min(far.z))
}

/// Replaces each nonzero entry by its chessboard distance (in cells) to the nearest zero,
/// capped at 255; cells beyond the grid count as nonzero (empty). Two raster passes over the
/// 26-neighbourhood are exact for this metric.
fn chessboard_distance(d: &mut [u8], [nx, ny, nz]: [usize; 3]) {
    const FAR: u8 = 255;
    for v in d.iter_mut() {
        if *v != 0 {
            *v = FAR;
        }
    }
    let at = |x: usize, y: usize, z: usize| x + nx * (y + ny * z);
    let pass = |d: &mut [u8], forward: bool| {
        for zz in 0..nz {
            for yy in 0..ny {
                for xx in 0..nx {
                    let (x, y, z) = if forward {
                        (xx, yy, zz)
                    } else {
                        (nx - 1 - xx, ny - 1 - yy, nz - 1 - zz)
                    };
                    let here = at(x, y, z);
                    if d[here] == 0 {
                        continue;
                    }
                    let mut best = d[here];
                    // The half of the neighbourhood already visited in this pass's order.
                    for dz in -1i64..=0 {
                        for dy in -1i64..=1 {
                            for dx in -1i64..=1 {
                                let before = (dz, dy, dx) < (0, 0, 0);
                                if !before {
                                    continue;
                                }
                                let s = if forward { 1 } else { -1 };
                                let (qx, qy, qz) =
                                    (x as i64 + s * dx, y as i64 + s * dy, z as i64 + s * dz);
                                if qx < 0
                                    || qy < 0
                                    || qz < 0
                                    || qx >= nx as i64
                                    || qy >= ny as i64
                                    || qz >= nz as i64
                                {
                                    continue;
                                }
                                let q = d[at(qx as usize, qy as usize, qz as usize)];
                                best = best.min(q.saturating_add(1));
                            }
                        }
                    }
                    d[here] = best;
                }
            }
        }
    };
    pass(d, true);
    pass(d, false);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chessboard_distances_match_brute_force() {
        let dims = [7, 5, 6];
        let n = dims[0] * dims[1] * dims[2];
        let mut d = vec![1u8; n];
        let zeros: [(i64, i64, i64); 3] = [(1, 1, 1), (5, 3, 4), (0, 4, 5)];
        for &(x, y, z) in &zeros {
            d[(x + 7 * (y + 5 * z)) as usize] = 0;
        }
        chessboard_distance(&mut d, dims);
        for z in 0..6i64 {
            for y in 0..5i64 {
                for x in 0..7i64 {
                    let want = zeros
                        .iter()
                        .map(|&(a, b, c)| (x - a).abs().max((y - b).abs()).max((z - c).abs()))
                        .min()
                        .unwrap();
                    assert_eq!(
                        d[(x + 7 * (y + 5 * z)) as usize] as i64,
                        want,
                        "{x},{y},{z}"
                    );
                }
            }
        }
    }
}
