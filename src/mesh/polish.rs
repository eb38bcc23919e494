//! Creases made sharp after meshing and after simplification: an edge whose ends lie on
//! two faces of a crease is split where the faces meet, and a crease vertex a little off a
//! face is settled onto it.
//!
//! Marching tetrahedra leave vertices a fraction of a cell beside a crease, and
//! sharpening's vertices (where tangent planes agree, within T) a little off a face;
//! simplification keeps both. The triangles between such a vertex and the crease span it
//! and face between its faces: on a rotated box at 1e-3 of its size, 0.19 % of the area
//! more than 5 degrees off. Every change is checked as a collapse is (`simplify`): the
//! triangles it makes face the surface, keep their samples within the tolerance (or no
//! farther than before), fold onto none of their neighbours, and face more than 5 degrees
//! off over at most half the area their predecessors did.

use super::Mesh;
use super::geometry::{quality, raw_normal};
use super::simplify::{CREASE_TURN, Field, State, centroid, facing_of, largest_sample, newton};
use crate::eval::Evaluator;
use glam::DVec3;

/// Splits `mesh`'s edges across creases at them and settles crease vertices off a face
/// onto it (`State::polish`). `crease`: per vertex, whether it is on a crease or a corner;
/// `centre_f`: |f| at each triangle's centre, NaN where not known. Returns both for the
/// mesh as it leaves, with the new vertices on creases.
pub fn polish<'p, F>(
    mesh: &mut Mesh,
    make: F,
    tolerance: f64,
    (crease, centre_f): (&[bool], &[f64]),
) -> (Vec<bool>, Vec<f64>)
where
    F: Fn() -> Evaluator<'p> + Sync,
{
    let mut s = State::new(mesh, (crease, centre_f));
    s.polish(&make, tolerance);
    s.finish(mesh)
}

/// Rounds of splits: a split's child between the new vertex and an end may still lie
/// across the crease.
const POLISH_ROUNDS: usize = 6;

/// Ends whose gradients are closer than this (cosine: 20 degrees) lie on one face.
const SPLIT_BEND: f64 = 0.94;

/// The least quality of a triangle a crease split makes (`quality`).
const SPLIT_QUALITY: f64 = 0.01;

/// A split `State::polish` planned: the edge's two triangles, the four that replace them
/// (`u32::MAX` for the new vertex), and the new vertex's position and colour.
struct Split {
    parents: [u32; 2],
    children: Vec<[u32; 3]>,
    at: DVec3,
    color: DVec3,
}

/// The cosine between triangle `tri`'s normal and the gradient at its centre (forward
/// differences of spacing `h`).
fn turn_at(field: &mut Field, tri: [DVec3; 3], h: f64) -> f64 {
    let f = field.value(centroid(tri));
    facing_of(field, tri, f, h)
}

/// Triangle `tri`'s area where it faces more than `CREASE_TURN` off (cosine `cos`).
fn off(tri: [DVec3; 3], cos: f64) -> f64 {
    if cos < CREASE_TURN {
        0.5 * raw_normal(tri).length()
    } else {
        0.0
    }
}

impl State {
    /// Settles crease vertices onto their faces (`settle`), then splits each edge of a
    /// triangle facing more than `CREASE_TURN` off the surface that runs across a crease,
    /// at the crease (`sharpen` does so on the mesher's fans; simplification leaves more: a
    /// vertex a fraction of a cell beside a crease, whose triangles to the far face span
    /// it). See `plan_split` for where and when. The new vertex is on the crease: a
    /// triangle between it and an end still across the crease is split again in the next
    /// round. Splits are planned in parallel, then applied unless an earlier one of the
    /// round changed a triangle the plan read.
    fn polish<'p>(&mut self, make: &(impl Fn() -> Evaluator<'p> + Sync), tol: f64) {
        use rayon::prelude::*;
        let h = tol / 64.0;
        self.settle(make, (tol, h));
        let mut facing = vec![f64::NAN; self.tris.len()];
        let mut dirty: Vec<u32> = (0..self.tris.len() as u32)
            .filter(|&t| self.tri_alive[t as usize])
            .collect();
        for _ in 0..POLISH_ROUNDS {
            facing.resize(self.tris.len(), f64::NAN);
            let got: Vec<f64> = (dirty.par_iter())
                .map_init(make, |ev, &t| {
                    turn_at(&mut Field { ev }, self.corners(t), h)
                })
                .collect();
            for (&t, f) in dirty.iter().zip(got) {
                facing[t as usize] = f;
            }
            let mut edges: Vec<(u32, u32)> = (dirty.iter())
                .filter(|&&t| self.tri_alive[t as usize] && facing[t as usize] < CREASE_TURN)
                .flat_map(|&t| {
                    let [a, b, c] = self.tris[t as usize];
                    [(a, b), (b, c), (c, a)].map(|(u, v)| (u.min(v), u.max(v)))
                })
                .collect();
            edges.sort_unstable();
            edges.dedup();
            let facing = &facing;
            let splits: Vec<Split> = (edges.par_iter())
                .map_init(make, |ev, &(u, v)| {
                    self.plan_split((u, v), &mut Field { ev }, (tol, h), &|t| facing[t as usize])
                })
                .flatten()
                .collect();
            let mut claimed = vec![false; self.pos.len()];
            dirty.clear();
            for split in splits {
                let corners = split.parents.iter().flat_map(|&t| self.tris[t as usize]);
                if corners.clone().any(|w| claimed[w as usize]) {
                    continue;
                }
                corners.for_each(|w| claimed[w as usize] = true);
                claimed.push(true);
                dirty.extend(self.apply_split(split));
            }
            if dirty.is_empty() {
                break;
            }
        }
    }

    /// Moves each vertex farther than T/16 off the surface (sharpening's, placed where the
    /// tangent planes agree, within T) onto it along the gradient, where the triangles
    /// around it then face more than `CREASE_TURN` off over at most half the area they did
    /// and every check of a collapse holds: a crease vertex a little outside a face tilts
    /// the small triangles beside it by degrees.
    fn settle<'p>(&mut self, make: &(impl Fn() -> Evaluator<'p> + Sync), (tol, h): (f64, f64)) {
        use rayon::prelude::*;
        let candidates: Vec<u32> = (0..self.pos.len() as u32)
            .filter(|&v| self.vert_alive[v as usize] && self.crease[v as usize])
            .collect();
        let moves: Vec<(u32, DVec3, Vec<f64>)> = (candidates.par_iter())
            .map_init(make, |ev, &v| {
                let field = &mut Field { ev };
                let from = self.pos[v as usize];
                if field.value(from).abs() <= tol / 16.0 {
                    return None;
                }
                let p = newton(field, from, h, (tol / 64.0, tol / 16.0))?;
                let around = &self.around[v as usize];
                if !around.iter().all(|&t| self.keeps_shape(t, (v, v), p)) {
                    return None;
                }
                let offs = |field: &mut Field, at: DVec3| -> f64 {
                    (around.iter())
                        .map(|&t| {
                            let tri = self.moved(t, (v, v), at).1;
                            off(tri, turn_at(field, tri, h))
                        })
                        .sum()
                };
                let before = offs(field, self.pos[v as usize]);
                if offs(field, p) > 0.5 * before {
                    return None;
                }
                let mut measured = Vec::new();
                let centres = self.keeps_surface(around, (v, v), p, (field, &mut measured), tol)?;
                Some((v, p, centres))
            })
            .flatten()
            .collect();
        let mut claimed = vec![false; self.pos.len()];
        for (v, p, centres) in moves {
            let ring = self.ring(v);
            if claimed[v as usize] || ring.iter().any(|&w| claimed[w as usize]) {
                continue;
            }
            claimed[v as usize] = true;
            ring.iter().for_each(|&w| claimed[w as usize] = true);
            self.pos[v as usize] = p;
            for (&t, c) in self.around[v as usize].iter().zip(centres) {
                let k = t as usize;
                (self.farthest[k], self.facing[k], self.centre[k]) = (f64::NAN, f64::NAN, c);
            }
        }
    }

    /// Triangle `t`'s corners.
    fn corners(&self, t: u32) -> [DVec3; 3] {
        self.tris[t as usize].map(|w| self.pos[w as usize])
    }

    /// The split of edge (u, v) at the crease its ends' faces meet in: the ends lie on two
    /// faces (gradients more than 20 degrees apart); the new vertex is where their tangent
    /// planes meet nearest the edge's midpoint (else nearest where the edge passes from one
    /// plane to the other), within T/4 of the surface; the edge's two triangles become
    /// four, kept where `split_holds`. `facing`: the cosine each triangle as it stands
    /// faces the gradient.
    fn plan_split(
        &self,
        (u, v): (u32, u32),
        field: &mut Field,
        (tol, h): (f64, f64),
        facing: &dyn Fn(u32) -> f64,
    ) -> Option<Split> {
        let (tu, tv) = (&self.around[u as usize], &self.around[v as usize]);
        let parents: Vec<u32> = tu.iter().copied().filter(|t| tv.contains(t)).collect();
        let &[t1, t2] = parents.as_slice() else {
            return None;
        };
        let (pu, pv) = (self.pos[u as usize], self.pos[v as usize]);
        let (gu, gv) = (field.gradient(pu, h), field.gradient(pv, h));
        // An end on a crease has no face of its own: sharpening's vertices, unless the
        // gradient there has the unit length of a distance field's on a face (at a crease
        // central differences average the faces' normals to a shorter one; where the field
        // is not a distance, its crease vertices are left alone).
        let on_face =
            |w: u32, g: DVec3| !self.crease[w as usize] || (g.length() - 1.0).abs() < 5e-3;
        if !(on_face(u, gu) && on_face(v, gv)) {
            return None;
        }
        let (nu, nv) = (gu.normalize_or_zero(), gv.normalize_or_zero());
        if nu.dot(nv) >= SPLIT_BEND {
            return None;
        }
        // The crease point nearest the edge's midpoint, else nearest where the edge passes
        // from one end's tangent plane to the other's (their heights above each other equal).
        let (a, b) = (nu.dot(pv - pu), nv.dot(pv - pu));
        let cross = b / (b - a);
        let bases = [Some(0.5), (0.05..=0.95).contains(&cross).then_some(cross)];
        let before = off(self.corners(t1), facing(t1)) + off(self.corners(t2), facing(t2));
        let parents = [t1, t2];
        (bases.into_iter().flatten()).find_map(|s| {
            let base = pu.lerp(pv, s);
            let (m, _) = super::geometry::qef_about(&[pu, pv], &[nu, nv], base)?;
            let along = (m - pu).dot(pv - pu) / (pv - pu).length_squared();
            if !(0.05..=0.95).contains(&along) || m.distance(base) > 0.5 * pu.distance(pv) {
                return None;
            }
            let (f, color) = field.ev.eval_color(m);
            if f.is_nan() || f.abs() > 0.25 * tol || field.value(m).abs() > 0.25 * tol {
                return None;
            }
            // Each parent's two halves: u or v replaced by the new vertex, in place (which
            // keeps the orientation).
            let children: Vec<[u32; 3]> = (parents.iter())
                .flat_map(|&t| {
                    let tri = self.tris[t as usize];
                    [u, v].map(|end| tri.map(|w| if w == end { u32::MAX } else { w }))
                })
                .collect();
            let at = |w: u32| {
                if w == u32::MAX {
                    m
                } else {
                    self.pos[w as usize]
                }
            };
            let shapes: Vec<[DVec3; 3]> = children.iter().map(|c| c.map(at)).collect();
            self.split_holds(&shapes, parents, (field, (tol, h)), before)
                .then_some(Split {
                    parents,
                    children,
                    at: m,
                    color,
                })
        })
    }

    /// Whether a split's children (`shapes`, two per parent) pass `polish`'s checks:
    /// each faces the surface's own gradient within 60 degrees (across a crease a child
    /// faces another face than its parent) and is no sliver finer than `SPLIT_QUALITY`,
    /// together they face more than `CREASE_TURN` off over at most half the area the
    /// parents did (`before`), none folds onto another, and each one's samples lie within
    /// the tolerance or no farther than its parent's.
    fn split_holds(
        &self,
        shapes: &[[DVec3; 3]],
        parents: [u32; 2],
        (field, (tol, h)): (&mut Field, (f64, f64)),
        before: f64,
    ) -> bool {
        let mut after = 0.0;
        for shape in shapes {
            let cos = turn_at(field, *shape, h);
            if cos < 0.5 || quality(*shape) < SPLIT_QUALITY {
                return false;
            }
            after += off(*shape, cos);
        }
        if after > 0.5 * before {
            return false;
        }
        for (k, a) in shapes.iter().enumerate() {
            if shapes[k + 1..]
                .iter()
                .any(|b| super::geometry::overlap(*a, *b))
            {
                return false;
            }
        }
        shapes.iter().enumerate().all(|(k, shape)| {
            let most = largest_sample(field, *shape, tol);
            most <= tol
                || most <= largest_sample(field, self.corners(parents[k / 2]), f64::INFINITY)
        })
    }

    /// Applies `split`: the new vertex (on a crease), the parents replaced by the
    /// children; returns the children.
    fn apply_split(&mut self, split: Split) -> Vec<u32> {
        let m = self.pos.len() as u32;
        self.pos.push(split.at);
        self.colors.push(split.color);
        self.around.push(Vec::new());
        self.vert_alive.push(true);
        self.touched.push(0);
        self.crease.push(true);
        for t in split.parents {
            self.tri_alive[t as usize] = false;
            for w in self.tris[t as usize] {
                self.around[w as usize].retain(|&x| x != t);
            }
        }
        let mut out = Vec::new();
        for c in split.children {
            let t = self.tris.len() as u32;
            let c = c.map(|w| if w == u32::MAX { m } else { w });
            self.tris.push(c);
            self.tri_alive.push(true);
            self.farthest.push(f64::NAN);
            self.facing.push(f64::NAN);
            self.centre.push(f64::NAN);
            for w in c {
                self.around[w as usize].push(t);
            }
            out.push(t);
        }
        out
    }
}
