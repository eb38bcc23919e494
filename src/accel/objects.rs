//! The scene as Hart's collection of objects (Sect. 2.5.2-2.5.5): the root's hard unions
//! flattened into a list, each object with its own program, bounding sphere and, where it is
//! an exact convex primitive under a similarity, the analytic gradient that Theorem 4 and
//! Corollary 4.1 need. A Bezier tube of several segments is one object per segment, as in
//! Hart's logo (Table 2).

use crate::compile::{BezierSegment, Bound, Instr, Op, PNode, Prim, Program};
use glam::{DMat3, DVec3};
use std::sync::Arc;

/// One object of the collection.
pub struct Object {
    pub prog: Program,
    /// The program's tape, which the list march evaluates.
    pub tape: crate::eval::tape::Tape,
    /// Contains the object's surface (root space), if it is bounded.
    pub bound: Option<Bound>,
    /// For an exact convex object, its chain from the root down to the primitive,
    /// flattened once here rather than walked at every step that needs a gradient.
    convex: Option<Convex>,
    /// The object's colour where it is the same everywhere: a program of one leaf, whose
    /// colour every node above keeps (`blend::combine_color`).
    pub flat_color: Option<DVec3>,
    /// Where the object is one segment of a Bezier tube and nothing else: the segment and
    /// the radius, which the list march evaluates capped (`sd_bezier_segment_bound`).
    pub segment: Option<(BezierSegment, f64)>,
}

/// The objects whose union is the scene.
pub struct Objects {
    pub list: Vec<Object>,
}

impl Objects {
    /// The root's hard unions flattened, or `None` when the root is a single object that is
    /// not convex (nothing to gain). The objects' union equals the root's value everywhere.
    pub fn of(prog: &Program) -> Option<Objects> {
        let mut list = Vec::new();
        for i in roots(prog) {
            match &*prog.code[i].op {
                Op::BezierTube { segments, r } if segments.len() > 1 => {
                    for s in segments.iter() {
                        let mut one = subprogram(prog, i);
                        one.code[0].op = Arc::new(Op::BezierTube {
                            segments: Arc::from(vec![s.clone()]),
                            r: *r,
                        });
                        one.nodes[0].info.bound = Some(s.hull.grow(*r));
                        list.push(Object::new(one));
                    }
                }
                _ => list.push(Object::new(subprogram(prog, i))),
            }
        }
        (list.len() > 1 || list[0].convex()).then_some(Objects { list })
    }

    /// How many objects `of` makes of `prog` and how many of them are bounded, without
    /// making them (each object's program and tape: `auto` decides from the counts).
    pub fn count(prog: &Program) -> (usize, usize) {
        let (mut all, mut bounded) = (0, 0);
        for i in roots(prog) {
            let n = match &*prog.code[i].op {
                // One bounded object per segment.
                Op::BezierTube { segments, .. } if segments.len() > 1 => {
                    bounded += segments.len();
                    segments.len()
                }
                _ => {
                    bounded += usize::from(prog.nodes[i].info.bound.is_some());
                    1
                }
            };
            all += n;
        }
        (all, bounded)
    }

    /// Objects whose gradient Theorem 4 can use.
    pub fn convex_count(&self) -> usize {
        self.list.iter().filter(|o| o.convex()).count()
    }
}

impl Object {
    fn new(prog: Program) -> Object {
        let bound = prog.root().info.bound;
        let convex = convex_chain(&prog).and_then(|c| Convex::of(&prog, &c));
        let tape = crate::eval::tape::Tape::of(&prog);
        let segment = match &*prog.code[0].op {
            Op::BezierTube { segments, r } if prog.len() == 1 && segments.len() == 1 => {
                Some((segments[0].clone(), *r))
            }
            _ => None,
        };
        let mut leaves = (0..prog.len()).filter(|&i| prog.kids(i).is_empty());
        let flat_color = match (leaves.next(), leaves.next()) {
            (Some(i), None) => Some(prog.code[i].color.as_dvec3()),
            _ => None,
        };
        Object {
            prog,
            tape,
            bound,
            convex,
            flat_color,
            segment,
        }
    }

    /// The object is an exact convex distance whose gradient [`Object::gradient`] knows.
    pub fn convex(&self) -> bool {
        self.convex.is_some()
    }

    /// The value at `p` (the object's program's, to rounding) and a vector along the
    /// gradient there (not of unit length: a convex step folds the length into its one
    /// division), from one walk of the convex chain: what a convex step needs, without the
    /// interpreter's dispatch. `None` for objects that are not such chains.
    #[inline]
    pub fn value_gradient(&self, p: DVec3) -> Option<(f64, Option<DVec3>)> {
        let c = self.convex.as_ref()?;
        let mut q = p;
        for m in &c.maps {
            q = match m {
                Map::Translate(t) => q - *t,
                Map::Similarity { rot_inv, t, inv_s } => *rot_inv * (q - *t) * *inv_s,
            };
        }
        let v = c.scale * crate::eval::prim_value(&c.leaf, q) + c.shift;
        let g = leaf_gradient(&c.leaf, q).map(|g| c.back.map_or(g, |b| b * g));
        Some((v, g.filter(|g| g.length_squared() > 0.0 && g.is_finite())))
    }

    /// Unit gradient of the object's distance at `p` outside it (Theorem 4's ∇f), for
    /// `convex` objects; `None` otherwise or where it is undefined.
    pub fn gradient(&self, p: DVec3) -> Option<DVec3> {
        let g = self.value_gradient(p)?.1?;
        Some(g / g.length())
    }
}

/// An exact convex chain flattened: the point maps from the object's root down, the
/// primitive, its value's scale and shift back up (value = scale · leaf + shift), and the
/// rotation that brings the leaf's gradient up (none for a chain without rotations).
struct Convex {
    maps: Vec<Map>,
    leaf: Prim,
    scale: f64,
    shift: f64,
    back: Option<DMat3>,
}

enum Map {
    Translate(DVec3),
    Similarity {
        rot_inv: DMat3,
        t: DVec3,
        inv_s: f64,
    },
}

impl Convex {
    fn of(prog: &Program, chain: &[usize]) -> Option<Convex> {
        let (mut maps, mut scale, mut shift, mut back) = (Vec::new(), 1.0, 0.0, DMat3::IDENTITY);
        for &i in &chain[..chain.len() - 1] {
            match &*prog.code[i].op {
                Op::Translate { t } => maps.push(Map::Translate(*t)),
                Op::Transform {
                    rot_inv,
                    t,
                    s,
                    inv_s,
                } => {
                    maps.push(Map::Similarity {
                        rot_inv: *rot_inv,
                        t: *t,
                        inv_s: *inv_s,
                    });
                    back *= rot_inv.transpose();
                    scale *= s;
                }
                // The parent's value is the child's minus d.
                Op::Offset { d } => shift -= scale * d,
                _ => return None,
            }
        }
        let Op::Prim(leaf) = &*prog.code[*chain.last()?].op else {
            return None;
        };
        Some(Convex {
            maps,
            leaf: leaf.clone(),
            scale,
            shift,
            back: (back != DMat3::IDENTITY).then_some(back),
        })
    }
}

/// The (unnormalised) gradient of an exact convex primitive at `q` outside it.
fn leaf_gradient(leaf: &Prim, q: DVec3) -> Option<DVec3> {
    {
        let g = match leaf {
            Prim::Sphere { .. } => q,
            Prim::Plane { n, .. } => *n,
            Prim::Box { h, r } => {
                let core = *h - DVec3::splat(*r);
                (q.abs() - core).max(DVec3::ZERO) * q.signum()
            }
            Prim::Capsule { a, b, .. } => {
                let ab = *b - *a;
                let s = ((q - *a).dot(ab) / ab.length_squared()).clamp(0.0, 1.0);
                q - (*a + ab * s)
            }
            _ => return None,
        };
        Some(g)
    }
}

/// The roots of the objects: the root's hard unions flattened, in the union's order.
fn roots(prog: &Program) -> Vec<usize> {
    let mut roots = Vec::new();
    let mut stack = vec![0usize];
    while let Some(i) = stack.pop() {
        match &*prog.code[i].op {
            Op::Union => stack.extend(prog.kids(i).iter().rev().map(|&k| k as usize)),
            _ => roots.push(i),
        }
    }
    roots
}

/// The node indices from the object's root down to an exact convex primitive through
/// translations, similarities and non-negative offsets, or `None` if it is not such a chain.
fn convex_chain(prog: &Program) -> Option<Vec<usize>> {
    let mut chain = vec![0usize];
    loop {
        let i = *chain.last()?;
        let kids = prog.kids(i);
        match &*prog.code[i].op {
            Op::Translate { .. } | Op::Transform { .. } => {}
            Op::Offset { d } if *d >= 0.0 => {}
            Op::Prim(
                Prim::Sphere { .. } | Prim::Plane { .. } | Prim::Box { .. } | Prim::Capsule { .. },
            ) => {
                return kids.is_empty().then_some(chain);
            }
            _ => return None,
        }
        if kids.len() != 1 {
            return None;
        }
        chain.push(kids[0] as usize);
    }
}

/// The subtree of node `i` as a program of its own (same point slots).
pub fn subprogram(prog: &Program, i: usize) -> Program {
    subprogram_with(prog, i, prog.kids(i)).0
}

/// The subtree of node `i` with `kids` (some of its children) in place of its children, as
/// a program of its own, and per node its index in `prog`.
pub fn subprogram_with(prog: &Program, i: usize, kids: &[u32]) -> (Program, Vec<u32>) {
    let mut out = Program {
        nodes: Vec::new(),
        code: Vec::new(),
        children: Vec::new(),
        n_points: prog.n_points,
        domain: Vec::new(),
    };
    let kids_of = |j: usize| if j == i { kids } else { prog.kids(j) };
    // Preorder copy with an explicit stack: (source index, slot in the parent's kid list).
    let mut order = Vec::new();
    let mut stack = vec![i];
    while let Some(j) = stack.pop() {
        order.push(j);
        stack.extend(kids_of(j).iter().rev().map(|&k| k as usize));
    }
    let mut index = std::collections::HashMap::with_capacity(order.len());
    for (n, &j) in order.iter().enumerate() {
        index.insert(j, n as u32);
    }
    for &j in &order {
        let src: &Instr = &prog.code[j];
        let a = out.children.len() as u32;
        out.children
            .extend(kids_of(j).iter().map(|k| index[&(*k as usize)]));
        if src.pt_in != src.pt_out {
            out.domain.push(out.code.len() as u32);
        }
        out.code.push(Instr {
            kids: (a, out.children.len() as u32),
            ..src.clone()
        });
        let node: PNode = prog.nodes[j].clone();
        out.nodes.push(node);
    }
    (out, order.into_iter().map(|j| j as u32).collect())
}
