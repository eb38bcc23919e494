//! How far a value edit moves an object's values: a bound, over all space, on how much any
//! node of the object's subtree changes as a function of the world point. A grid's `patch`
//! keeps every cell whose pruning had more slack than that (`prune::Shape::slack`).
//!
//! Every node's value is 1-Lipschitz in its own input point (`prune`), so a node whose input
//! point moves by at most `dp` and whose own parameters move its value by at most `dv`
//! changes by at most `dp + dv`; the point moves where a translation or similarity above
//! it changed. Union-like nodes, offsets, shells and complements pass the largest change of
//! their children through (each is nonexpansive in its children's values).

use crate::compile::{Op, Prim, Program};

/// How a value edit moves an object's values, anywhere.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct Shift {
    /// The object's own value moves within [−down, up].
    pub down: f64,
    pub up: f64,
    /// The most any node of its subtree moves.
    pub most: f64,
}

impl Shift {
    fn flip(self) -> Shift {
        Shift {
            down: self.up,
            up: self.down,
            ..self
        }
    }
}

/// The bound for node `x`'s subtree, the same in `before` and `after` but for parameters;
/// `None` where an op changed in a way this does not bound (a scale, a rotation, a blend's
/// radius, a deformation), or an unchanged op could amplify a change below it.
pub fn value_shift(before: &Program, after: &Program, x: usize) -> Option<Shift> {
    subtree(before, after, x, 0.0)
}

/// The shift of node `i`, its input point having moved at most `dp`.
fn subtree(before: &Program, after: &Program, i: usize, dp: f64) -> Option<Shift> {
    let (a, b) = (&*before.code[i].op, &*after.code[i].op);
    let kids = after.kids(i);
    // The children's input point's move, and how the node scales its children's change.
    let (kid_dp, scale) = match (a, b) {
        (Op::Translate { t: t0 }, Op::Translate { t: t1 }) => (dp + (*t1 - *t0).length(), 1.0),
        (
            Op::Transform {
                rot_inv: r0,
                t: t0,
                s: s0,
                ..
            },
            Op::Transform {
                rot_inv: r1,
                t: t1,
                s: s1,
                ..
            },
        ) if r0 == r1 && s0 == s1 => ((dp + (*t1 - *t0).length()) / s1, *s1),
        _ if kids.is_empty() => {
            let (down, up) = leaf(a, b)?;
            let (down, up) = (down + dp, up + dp);
            return Some(Shift {
                down,
                up,
                most: down.max(up),
            });
        }
        _ if a != b => return None,
        (
            Op::Union
            | Op::Intersection
            | Op::Difference
            | Op::Complement
            | Op::Offset { .. }
            | Op::Shell { .. }
            | Op::Mirror { .. },
            _,
        ) => (dp, 1.0),
        (Op::Blend { inv_lip, .. }, _) if *inv_lip <= 1.0 => (dp, 1.0),
        _ => return None,
    };
    let mut own = Shift {
        down: 0.0,
        up: 0.0,
        most: 0.0,
    };
    for (j, &k) in kids.iter().enumerate() {
        let mut s = subtree(before, after, k as usize, kid_dp)?;
        own.most = own.most.max(s.most);
        // Each op is nondecreasing in its children but for a difference's subtrahends and
        // a complement; a shell moves either way.
        if matches!(a, Op::Complement) || matches!(a, Op::Difference) && j > 0 {
            s = s.flip();
        }
        if matches!(a, Op::Shell { .. }) {
            s.down = s.down.max(s.up);
            s.up = s.down;
        }
        own.down = own.down.max(s.down);
        own.up = own.up.max(s.up);
    }
    let (down, up) = (own.down * scale, own.up * scale);
    Some(Shift {
        down,
        up,
        most: own.most.max(down).max(up),
    })
}

/// How far a leaf's own parameters move its value, anywhere: (down, up).
fn leaf(a: &Op, b: &Op) -> Option<(f64, f64)> {
    // Up by `d` (down where negative).
    let by = |d: f64| (d.min(0.0).abs(), d.max(0.0));
    if a == b {
        return Some((0.0, 0.0));
    }
    match (a, b) {
        (Op::Prim(Prim::Sphere { r: r0 }), Op::Prim(Prim::Sphere { r: r1 })) => Some(by(r0 - r1)),
        (
            Op::Prim(Prim::Plane { n: n0, offset: o0 }),
            Op::Prim(Prim::Plane { n: n1, offset: o1 }),
        ) if n0 == n1 => Some(by(o0 - o1)),
        // q = |p| − h + r, value = (distance of q to the negative octant) − r: 1-Lipschitz
        // in q and nonincreasing in h, so |Δh| + √3 |Δr| + |Δr| either way, only down where
        // h grows and r stays.
        (Op::Prim(Prim::Box { h: h0, r: r0 }), Op::Prim(Prim::Box { h: h1, r: r1 })) => {
            let m = (*h1 - *h0).length() + (1.0 + 3f64.sqrt()) * (r1 - r0).abs();
            Some(if r0 == r1 && h1.cmpge(*h0).all() {
                (m, 0.0)
            } else {
                (m, m)
            })
        }
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::compile::compile;
    use crate::eval::Evaluator;
    use crate::util::SplitMix64;
    use glam::DVec3;

    fn program(root: &str) -> Program {
        let doc = format!(
            r#"{{"format": "zeno-scene", "version": 1, "camera": {{"eye": [0, 0, 5], "target": [0, 0, 0], "up": [0, 1, 0], "fov_y": 40}}, "root": {root}}}"#
        );
        let scene = crate::scene::from_json_str(&doc, "shift").expect("scene");
        compile(&scene.root, scene.render.max_distance())
    }

    /// Objects before and after an edit of a radius, an extent, a rounding, an offset or a
    /// translation, some under a similarity: every node's value changes by at most the bound
    /// at random points, the root's within its signed bounds, and the bound is not far above
    /// the largest change seen.
    #[test]
    fn the_bound_holds_for_every_node() {
        let shapes = |r: f64, h: f64, t: f64, o: f64| {
            format!(
                r#"{{"type": "union", "children": [
                {{"type": "transform", "translate": [{t}, 0, 0], "scale": 0.5, "child":
                  {{"type": "union", "children": [{{"type": "sphere", "radius": {r}}},
                   {{"type": "transform", "translate": [0.3, {t}, 0], "child": {{"type": "box", "half_extents": [{h}, 0.2, 0.3], "rounding": {o}}}}}]}}}},
                {{"type": "plane", "normal": [0, 1, 0], "offset": {o}}}]}}"#
            )
        };
        let base = program(&shapes(0.5, 0.3, 0.1, 0.05));
        let edits = [
            (0.6, 0.3, 0.1, 0.05),
            (0.5, 0.45, 0.1, 0.05),
            (0.5, 0.3, 0.4, 0.05),
            (0.5, 0.3, 0.1, 0.12),
            (0.4, 0.2, -0.2, 0.0),
        ];
        let mut rng = SplitMix64::new(5);
        for (n, &(r, h, t, o)) in edits.iter().enumerate() {
            let after = program(&shapes(r, h, t, o));
            let shift = value_shift(&base, &after, 0).expect("a bound");
            let bound = shift.most;
            let (mut e0, mut e1) = (Evaluator::new(&base), Evaluator::new(&after));
            let mut seen = 0.0f64;
            for _ in 0..2000 {
                let p = DVec3::new(rng.signed(), rng.signed(), rng.signed()) * 2.0;
                e0.eval(p);
                e1.eval(p);
                let root = e1.node_values()[0] - e0.node_values()[0];
                assert!(
                    -shift.down - 1e-12 <= root && root <= shift.up + 1e-12,
                    "edit {n}: {root} outside {shift:?}"
                );
                for (a, b) in e0.node_values().iter().zip(e1.node_values()) {
                    let d = (a - b).abs();
                    assert!(d <= bound + 1e-12, "edit {n}: {d} > {bound}");
                    seen = seen.max(d);
                }
            }
            assert!(seen > 0.3 * bound, "edit {n}: bound {bound}, seen {seen}");
            // A sphere or a box that grew only lowers the values.
            assert_eq!(shift.up == 0.0, n < 2, "edit {n}: {shift:?}");
        }
        // A rotation or a scale changed: no bound.
        let turned =
            program(&shapes(0.5, 0.3, 0.1, 0.05).replace("\"scale\": 0.5", "\"scale\": 0.6"));
        assert_eq!(value_shift(&base, &turned, 0), None);
    }
}
