//! Hart's bounding volumes (Sect. 2.5.2, Fig. 4) over a hierarchy (Kay and Kajiya 1986):
//! the root's hard unions flattened into objects ([`Objects`]), their bounding spheres
//! gathered into a binary tree of boxes, and the union's value found by visiting the tree
//! nearest box first, skipping every subtree whose box is no nearer than the least value
//! found so far. A union of n objects then costs about log n box tests and the few objects
//! near the point, where Fig. 4's flat heap orders all n at every step (the city asset:
//! 1,366 objects).
//!
//! **The value** is the least over the objects of g_i = max(f_i, s_i) where the point is
//! outside object i's bounding sphere (s_i its distance, > 0), and f_i inside. Outside the
//! sphere the point is outside the object, whose distance is at least both f_i (a distance
//! bound) and s_i, so g_i is a distance bound too, 1-Lipschitz and continuous (f_i ≥ 0 = s_i
//! on the sphere), and so is their least value. A subtree is skipped only where its box is
//! farther than zero and than the least value found: every g_i in it is at least the box's
//! distance, so the result does not depend on the order of the visits (nor on the hint).
//! Where the objects are exact, f_i ≥ s_i outside the spheres, so the value is the program's
//! union exactly; elsewhere it may exceed the program's (a loose f_i raised to s_i), never the
//! distance.

use super::objects::{Object, Objects};
use crate::compile::Program;
use glam::DVec3;

/// A node of the tree: a box and either two children (the first right after this node,
/// the second at `second`) or one object.
#[derive(Copy, Clone, Debug)]
struct Node {
    lo: DVec3,
    hi: DVec3,
    /// The second child's index, or `LEAF | object`.
    second: u32,
}

const LEAF: u32 = 1 << 31;

/// The deepest a tree of median splits gets is log2 of the objects plus one: 64 is far more
/// than any scene (2^31 objects).
const STACK: usize = 64;

/// The root's union as a tree of bounding boxes over its objects.
pub struct Hierarchy {
    objects: Vec<Object>,
    /// Objects without a bound (planes, infinite repetitions): evaluated at every point.
    unbounded: Vec<u32>,
    nodes: Vec<Node>,
}

/// What one evaluation found: the union's value, the object that gives it (`None` when
/// there is none: no objects reached), and the node evaluations it cost (box tests count
/// one each).
#[derive(Copy, Clone, Debug)]
struct Found {
    value: f64,
    object: Option<u32>,
    nodes: u64,
}

impl Hierarchy {
    /// The hierarchy of `prog`'s root union, or `None` where it has fewer than `min_objects`
    /// bounded objects (a tree would not pay for its box tests).
    pub fn of(prog: &Program, min_objects: usize) -> Option<Hierarchy> {
        let objects = Objects::of(prog)?.list;
        let (bounded, unbounded): (Vec<u32>, Vec<u32>) =
            (0..objects.len() as u32).partition(|&i| objects[i as usize].bound.is_some());
        if bounded.len() < min_objects.max(2) {
            return None;
        }
        let mut h = Hierarchy {
            objects,
            unbounded,
            nodes: Vec::with_capacity(2 * bounded.len()),
        };
        let mut items = bounded;
        h.build(&mut items);
        Some(h)
    }

    fn object_box(&self, i: u32) -> (DVec3, DVec3) {
        let b = self.objects[i as usize]
            .bound
            .expect("tree objects are bounded");
        let r = DVec3::splat(b.radius);
        (b.center - r, b.center + r)
    }

    /// Appends the subtree of `items` (bounded objects) in depth-first order: split at the
    /// median of the bounding spheres' centres along the longest side of their extent.
    fn build(&mut self, items: &mut [u32]) -> u32 {
        let at = self.nodes.len() as u32;
        let (mut lo, mut hi) = (DVec3::INFINITY, DVec3::NEG_INFINITY);
        let (mut clo, mut chi) = (DVec3::INFINITY, DVec3::NEG_INFINITY);
        for &i in items.iter() {
            let (a, b) = self.object_box(i);
            (lo, hi) = (lo.min(a), hi.max(b));
            let c = (a + b) * 0.5;
            (clo, chi) = (clo.min(c), chi.max(c));
        }
        if let [one] = items {
            self.nodes.push(Node {
                lo,
                hi,
                second: LEAF | *one,
            });
            return at;
        }
        self.nodes.push(Node { lo, hi, second: 0 });
        let ext = chi - clo;
        let axis = if ext.x >= ext.y && ext.x >= ext.z {
            0
        } else if ext.y >= ext.z {
            1
        } else {
            2
        };
        let mid = items.len() / 2;
        let key = |i: &u32| {
            let (a, b) = self.object_box(*i);
            (a[axis] + b[axis]) * 0.5
        };
        items.select_nth_unstable_by(mid, |x, y| key(x).total_cmp(&key(y)));
        let (first, second) = items.split_at_mut(mid);
        self.build(first);
        let s = self.build(second);
        self.nodes[at as usize].second = s;
        at
    }

    /// The union's value at `p` (see the module's documentation), each object evaluated by
    /// `eval(object, p)`; ties go to the object first in the union, as the program's
    /// colours do. Object `hint` (the last one found, where the caller has it: a ray's
    /// samples mostly have the same nearest object) is evaluated first, so that the tree
    /// is entered with a small value and skips most of itself.
    fn find(
        &self,
        p: DVec3,
        hint: Option<u32>,
        mut eval: impl FnMut(&Object, DVec3) -> f64,
    ) -> Found {
        let mut found = Found {
            value: f64::INFINITY,
            object: None,
            nodes: 0,
        };
        // Object `i`'s value, raised to its bounding sphere's distance `lb` outside it.
        let mut visit = |i: u32, lb: f64, found: &mut Found| {
            let o = &self.objects[i as usize];
            found.nodes += o.tape.nodes() as u64;
            let v = eval(o, p);
            let v = if lb > 0.0 { v.max(lb) } else { v };
            if v < found.value || (v == found.value && found.object.is_none_or(|o| i < o)) {
                found.value = v;
                found.object = Some(i);
            }
        };
        for &i in &self.unbounded {
            visit(i, 0.0, &mut found);
        }
        let sphere = |i: u32| Some(self.objects.get(i as usize)?.bound?.distance(p));
        let hint = hint.and_then(|h| Some((h, sphere(h)?)));
        if let Some((i, lb)) = hint {
            found.nodes += 1;
            visit(i, lb, &mut found);
        }
        // Squared box distances, compared with the least value squared: no roots in the
        // traversal.
        let lower2 = |n: &Node| (n.lo - p).max(p - n.hi).max(DVec3::ZERO).length_squared();
        // Strictly farther than the least value `d` (an object at exactly `d` is visited, for
        // the tie), and farther than zero.
        let skip = |lb2: f64, d: f64| lb2 > 0.0 && (d < 0.0 || lb2 > d * d);
        let mut stack = [(0u32, 0.0f64); STACK];
        let mut top = 0;
        found.nodes += 1;
        let root = lower2(&self.nodes[0]);
        if !skip(root, found.value) {
            stack[0] = (0, root);
            top = 1;
        }
        while top > 0 {
            top -= 1;
            let (n, lb2) = stack[top];
            if skip(lb2, found.value) {
                continue;
            }
            let node = &self.nodes[n as usize];
            if node.second & LEAF != 0 {
                let i = node.second & !LEAF;
                if hint.is_some_and(|(h, _)| h == i) {
                    continue;
                }
                // The sphere inside the leaf's box is the tighter bound.
                let lb = sphere(i).expect("tree objects are bounded");
                found.nodes += 1;
                if !(lb > 0.0 && lb > found.value) {
                    visit(i, lb, &mut found);
                }
                continue;
            }
            let (a, b) = (n + 1, node.second);
            let (la, lb) = (
                lower2(&self.nodes[a as usize]),
                lower2(&self.nodes[b as usize]),
            );
            found.nodes += 2;
            // The nearer child is visited first (pushed last).
            let (near, far) = if la <= lb {
                ((a, la), (b, lb))
            } else {
                ((b, lb), (a, la))
            };
            for (k, l) in [far, near] {
                if !skip(l, found.value) {
                    stack[top] = (k, l);
                    top += 1;
                }
            }
        }
        found
    }
}

impl crate::eval::Union for Hierarchy {
    fn value(
        &self,
        p: DVec3,
        hint: &mut u32,
        vals: &mut Vec<f64>,
        pts: &mut Vec<DVec3>,
    ) -> (f64, u64) {
        let found = self.find(p, Some(*hint), |o, q| o.tape.run(q, vals, pts));
        *hint = found.object.unwrap_or(*hint);
        (found.value, found.nodes)
    }

    /// Hard unions show the colour of the object that gives the value.
    fn value_color(
        &self,
        p: DVec3,
        (vals, pts, cols): (&mut Vec<f64>, &mut Vec<DVec3>, &mut Vec<DVec3>),
    ) -> Option<(f64, DVec3, u64)> {
        let found = self.find(p, None, |o, q| o.tape.run(q, vals, pts));
        let o = &self.objects[found.object? as usize];
        let (_, c) = o.tape.run_color(p, vals, pts, cols);
        Some((found.value, c, found.nodes + o.tape.nodes() as u64))
    }
}
