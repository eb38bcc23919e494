//! Random valid nodes and trees, for property tests, benchmarks and stress scenes: every node
//! kind with parameters drawn across their valid ranges.

use super::*;
use crate::util::SplitMix64;

fn v3(rng: &mut SplitMix64, lo: f64, hi: f64) -> DVec3 {
    DVec3::new(rng.range(lo, hi), rng.range(lo, hi), rng.range(lo, hi))
}

fn pick<T: Copy>(rng: &mut SplitMix64, items: &[T]) -> T {
    items[(rng.next_u64() % items.len() as u64) as usize]
}

/// Hands out ids in creation order.
pub struct Ids(pub u64);

impl Ids {
    fn next(&mut self) -> NodeId {
        self.0 += 1;
        NodeId(self.0 - 1)
    }
}

/// A random bounded primitive near the origin (radius about 0.3 to 1).
pub fn random_primitive(rng: &mut SplitMix64, ids: &mut Ids) -> Node {
    let ty = pick(
        rng,
        &[
            "sphere",
            "box",
            "cylinder",
            "capsule",
            "torus",
            "cone",
            "ellipsoid",
        ],
    );
    random_node(ty, rng, ids)
}

/// A node of type `ty` with random valid parameters; operations get random primitive children.
pub fn random_node(ty: &str, rng: &mut SplitMix64, ids: &mut Ids) -> Node {
    let id = ids.next();
    let kind = random_kind(ty, rng, ids, &mut |rng, ids| random_primitive(rng, ids));
    let mut n = Node::new(id, kind);
    if rng.unit() < 0.3 {
        n.color = Some(v3(rng, 0.0, 1.0));
    }
    n
}

/// A random tree of about `size` nodes mixing every kind (depth grows with the size).
pub fn random_tree(size: usize, rng: &mut SplitMix64, ids: &mut Ids) -> Node {
    if size <= 1 {
        return random_primitive(rng, ids);
    }
    let ty = pick(
        rng,
        &[
            "union",
            "intersection",
            "difference",
            "blend",
            "offset",
            "shell",
            "transform",
            "linear",
            "taper",
            "twist",
            "bend",
            "repeat",
            "mirror",
            "displace",
            "complement",
        ],
    );
    let id = ids.next();
    let budget = std::cell::Cell::new(size - 1);
    let kind = random_kind(ty, rng, ids, &mut |rng, ids| {
        let take = (budget.get() / 2).max(1);
        budget.set(budget.get().saturating_sub(take));
        random_tree(take, rng, ids)
    });
    Node::new(id, kind)
}

type ChildFn<'a> = dyn FnMut(&mut SplitMix64, &mut Ids) -> Node + 'a;

/// What a field's `random` spec draws from: the generator, the ids, and where children come
/// from.
pub struct Gen<'a, 'b> {
    pub rng: &'a mut SplitMix64,
    ids: &'a mut Ids,
    child: &'a mut ChildFn<'b>,
}

/// A `random` spec of the registry (`kinds::node_kinds!`): draws a valid value of type `T`.
pub trait Draw<T> {
    fn draw(&self, g: &mut Gen) -> T;
}

/// Uniform in [lo, hi).
impl Draw<f64> for (f64, f64) {
    fn draw(&self, g: &mut Gen) -> f64 {
        g.rng.range(self.0, self.1)
    }
}

/// Each component uniform in [lo, hi).
impl Draw<DVec3> for (f64, f64) {
    fn draw(&self, g: &mut Gen) -> DVec3 {
        v3(g.rng, self.0, self.1)
    }
}

/// Uniform in [lo, hi] (integers).
impl Draw<u32> for (u32, u32) {
    fn draw(&self, g: &mut Gen) -> u32 {
        self.0 + (g.rng.next_u64() % (self.1 - self.0 + 1) as u64) as u32
    }
}

impl Draw<i64> for (i64, i64) {
    fn draw(&self, g: &mut Gen) -> i64 {
        self.0 + (g.rng.next_u64() % (self.1 - self.0 + 1) as u64) as i64
    }
}

/// An optional field that is always present.
pub struct Always<S>(pub S);

impl<T, S: Draw<T>> Draw<Option<T>> for Always<S> {
    fn draw(&self, g: &mut Gen) -> Option<T> {
        Some(self.0.draw(g))
    }
}

/// An optional field present with probability `p`.
pub struct Maybe<S>(pub f64, pub S);

impl<T, S: Draw<T>> Draw<Option<T>> for Maybe<S> {
    fn draw(&self, g: &mut Gen) -> Option<T> {
        (g.rng.unit() < self.0).then(|| self.1.draw(g))
    }
}

/// A value drawn by a function (values with rules between their parts).
pub struct With<T>(pub fn(&mut SplitMix64) -> T);

impl<T> Draw<T> for With<T> {
    fn draw(&self, g: &mut Gen) -> T {
        (self.0)(g.rng)
    }
}

/// Any value of an enumeration.
pub struct AnyChoice;

impl<T: Choice> Draw<T> for AnyChoice {
    fn draw(&self, g: &mut Gen) -> T {
        pick(g.rng, T::ALL)
    }
}

/// Children from the tree's generator: one, or one to three.
pub struct Kids;

impl Draw<Box<Node>> for Kids {
    fn draw(&self, g: &mut Gen) -> Box<Node> {
        Box::new((g.child)(g.rng, g.ids))
    }
}

impl Draw<Vec<Node>> for Kids {
    fn draw(&self, g: &mut Gen) -> Vec<Node> {
        let n = 1 + (g.rng.next_u64() % 3) as usize;
        (0..n).map(|_| (g.child)(g.rng, g.ids)).collect()
    }
}

pub fn unit_vector(rng: &mut SplitMix64) -> DVec3 {
    v3(rng, -1.0, 1.0).normalize_or(DVec3::Y)
}

pub fn bezier_points(rng: &mut SplitMix64) -> Vec<DVec3> {
    let n = 1 + (rng.next_u64() % 3) as usize;
    (0..3 * n + 1).map(|_| v3(rng, -1.0, 1.0)).collect()
}

pub fn soft_keys(rng: &mut SplitMix64) -> Vec<SoftKey> {
    let n = 1 + (rng.next_u64() % 6) as usize;
    (0..n)
        .map(|i| SoftKey {
            center: v3(rng, -0.8, 0.8),
            radius: rng.range(0.4, 1.2),
            weight: if i > 0 && rng.unit() < 0.25 {
                -rng.range(0.2, 1.0)
            } else {
                rng.range(0.5, 1.5)
            },
        })
        .collect()
}

/// Rows of a matrix whose condition number is at most 5.
pub fn well_conditioned_matrix(rng: &mut SplitMix64) -> [DVec3; 3] {
    loop {
        let m = [v3(rng, -1.5, 1.5), v3(rng, -1.5, 1.5), v3(rng, -1.5, 1.5)];
        let sv = crate::linalg::singular_values(crate::linalg::from_rows(&m));
        if sv[2] > 0.2 * sv[0] {
            return m;
        }
    }
}

pub fn repeat_period(rng: &mut SplitMix64) -> DVec3 {
    DVec3::new(
        pick(rng, &[0.0, 3.0, 4.0]),
        pick(rng, &[0.0, 3.0, 4.0]),
        pick(rng, &[0.0, 3.0, 4.0]),
    )
}

pub fn repeat_count(rng: &mut SplitMix64) -> RepeatCount {
    RepeatCount::All(1 + (rng.next_u64() % 4) as u32)
}

pub fn mirror_axes(rng: &mut SplitMix64) -> Vec<Axis> {
    match rng.next_u64() % 3 {
        0 => vec![Axis::X],
        1 => vec![Axis::X, Axis::Z],
        _ => vec![Axis::Y, Axis::Z, Axis::X],
    }
}

/// A kind of type `ty` with fields drawn by the registry's `random` specs. Panics on a name
/// that is not a node type (callers pass names from `all_types`).
fn random_kind(ty: &str, rng: &mut SplitMix64, ids: &mut Ids, child: &mut ChildFn) -> NodeKind {
    let mut g = Gen { rng, ids, child };
    NodeKind::random_fields(ty, &mut g)
        .unwrap_or_else(|| panic!("random_kind: \"{ty}\" is not a node type"))
}
