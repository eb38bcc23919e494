//! Accelerations may not change the picture: pruned programs equal the scene's program in
//! their ball, locally valid soft-object bounds are real distance bounds, and renders with
//! and without accelerations agree on every asset and on random trees.

use glam::DVec3;
use std::sync::atomic::AtomicBool;
use zeno::accel::Accel;
use zeno::accel::prune::{prune, prune_shape_for_lookups, restrict, subtree_ends};
use zeno::compile::{Program, compile};
use zeno::eval::Evaluator;
use zeno::scene::random::{Ids, random_tree};
use zeno::scene::{Scene, from_json_str, load_file};
use zeno::trace::march::MIN_EPSILON;
use zeno::trace::{RayCamera, RenderOptions, render};
use zeno::util::SplitMix64;

fn in_ball(rng: &mut SplitMix64, c: DVec3, r: f64) -> DVec3 {
    loop {
        let u = DVec3::new(rng.signed(), rng.signed(), rng.signed());
        if u.length_squared() <= 1.0 {
            return c + u * r;
        }
    }
}

/// `n` soft-object keys (JSON) with centres in a cube of half-side `spread`, radii in
/// `radius` and weights drawn by `weight` (after the radius, in that order).
fn soft_keys(
    rng: &mut SplitMix64,
    n: usize,
    spread: f64,
    radius: (f64, f64),
    weight: impl Fn(&mut SplitMix64) -> f64,
) -> Vec<String> {
    (0..n)
        .map(|_| {
            let c = DVec3::new(rng.signed(), rng.signed(), rng.signed()) * spread;
            let r = rng.range(radius.0, radius.1);
            format!(
                r#"{{"center": [{}, {}, {}], "radius": {r}, "weight": {}}}"#,
                c.x,
                c.y,
                c.z,
                weight(rng)
            )
        })
        .collect()
}

/// Key weights of which the fraction `negative` take away (-0.6 to -0.2), the rest add
/// (0.4 to 1.2).
fn some_negative(negative: f64) -> impl Fn(&mut SplitMix64) -> f64 {
    move |rng| {
        if rng.unit() < negative {
            -rng.range(0.2, 0.6)
        } else {
            rng.range(0.4, 1.2)
        }
    }
}

/// A scene that is one soft-object node (threshold 0.4; Wyvill falloff in even cases,
/// cubic in odd ones) seen from `eye` towards the origin.
fn soft_scene(keys: &[String], case: usize, eye: &str) -> Scene {
    let falloff = if case.is_multiple_of(2) {
        "wyvill"
    } else {
        "cubic"
    };
    let json = format!(
        r#"{{"format": "zeno-scene", "version": 1, "camera": {{"eye": {eye}, "target": [0, 0, 0], "up": [0, 1, 0], "fov_y": 40}},
           "root": {{"type": "soft_objects",
           "threshold": 0.4, "falloff": "{falloff}", "keys": [{}]}}}}"#,
        keys.join(",")
    );
    from_json_str(&json, "soft.json").expect("valid scene")
}

/// A scene of `root` (a node's JSON) seen from `eye` towards the origin.
fn scene_of(root: &str, eye: &str, file: &str) -> Scene {
    let json = format!(
        r#"{{"format": "zeno-scene", "version": 1, "root": {root},
           "camera": {{"eye": {eye}, "target": [0, 0, 0], "up": [0, 1, 0], "fov_y": 40}}}}"#
    );
    from_json_str(&json, file).expect("valid scene")
}

/// The union of `kids` (nodes' JSON) seen from `eye` towards the origin.
fn union_of(kids: &[String], eye: &str, file: &str) -> Scene {
    let root = format!(r#"{{"type": "union", "children": [{}]}}"#, kids.join(","));
    scene_of(&root, eye, file)
}

/// Pixel `k` of a `w` x `h` image has a 4-neighbour on the other side of `hit`.
fn at_silhouette(hit: impl Fn(usize) -> bool, k: usize, w: usize, h: usize) -> bool {
    let (i, j) = ((k % w) as i64, (k / w) as i64);
    [(-1i64, 0i64), (1, 0), (0, -1), (0, 1)]
        .iter()
        .any(|(di, dj)| {
            let (x, y) = (i + di, j + dj);
            x >= 0
                && y >= 0
                && (x as usize) < w
                && (y as usize) < h
                && hit(y as usize * w + x as usize) != hit(k)
        })
}

#[test]
fn pruned_programs_equal_the_program_in_their_ball() {
    let mut rng = SplitMix64::new(61);
    let (mut total, mut smaller) = (0, 0);
    for case in 0..300 {
        let size = 2 + case % 60;
        let root = random_tree(size, &mut rng, &mut Ids(1));
        let prog = compile(&root, 50.0);
        let mut full = Evaluator::new(&prog);
        for _ in 0..4 {
            let c = DVec3::new(rng.signed(), rng.signed(), rng.signed()) * 1.5;
            let r = rng.range(0.02, 1.0);
            let p = prune(&prog, c, r, false);
            assert!(!p.local);
            // The octree prunes without the edit margins: the same nodes.
            let lean = prune_shape_for_lookups(&prog, c, r, false);
            assert_eq!(lean.origin, p.origin, "case {case}");
            assert_eq!(lean.program(&prog).children, p.prog.children, "case {case}");
            assert_eq!((lean.slack, lean.kept_slack, lean.clean), (0.0, 0.0, 0.0));
            // The octree rebuilds cell programs from the nodes they keep.
            let rebuilt = restrict(&prog, &subtree_ends(&prog), &p.origin);
            assert_eq!(rebuilt.children, p.prog.children, "case {case}");
            assert_eq!(rebuilt.domain, p.prog.domain, "case {case}");
            for (x, y) in rebuilt.code.iter().zip(&p.prog.code) {
                assert!(std::sync::Arc::ptr_eq(&x.op, &y.op), "case {case}");
                assert_eq!((x.kids, x.pt_in, x.pt_out), (y.kids, y.pt_in, y.pt_out));
            }
            assert_eq!(rebuilt.code.len(), p.prog.code.len());
            total += 1;
            smaller += (p.prog.code.len() < prog.code.len()) as usize;
            let mut ev = Evaluator::new(&p.prog);
            for _ in 0..40 {
                let x = in_ball(&mut rng, c, r);
                let (a, b) = (full.eval(x), ev.eval(x));
                // Equal, up to the e^-30 tail of an exponential blend's influence.
                let tol = 1e-9 * (1.0 + a.abs());
                assert!(
                    (a - b).abs() <= tol || (a.is_nan() && b.is_nan()),
                    "case {case}: pruned {b} vs {a} at {x} (ball {c}, {r})"
                );
            }
        }
    }
    // The test must exercise pruning, not only programs it left alone.
    assert!(smaller * 10 > total, "only {smaller} of {total} pruned");
}

/// A random tree of depth up to `depth` over spheres: unions, smooth unions, intersections,
/// differences, translations and similarities.
fn csg_of_spheres(rng: &mut SplitMix64, depth: usize) -> String {
    let pick = rng.unit();
    if depth == 0 || pick < 0.2 {
        let c = DVec3::new(rng.signed(), rng.signed(), rng.signed()) * 0.8;
        return format!(
            r#"{{"type": "transform", "translate": [{}, {}, {}], "child": {{"type": "sphere", "radius": {}}}}}"#,
            c.x,
            c.y,
            c.z,
            rng.range(0.05, 0.3)
        );
    }
    if pick < 0.3 {
        let s = rng.range(0.5, 2.0);
        let child = csg_of_spheres(rng, depth - 1);
        return format!(
            r#"{{"type": "transform", "translate": [0.1, 0, 0], "scale": {s}, "child": {child}}}"#
        );
    }
    let n = 2 + (rng.unit() * 4.0) as usize;
    let kids: Vec<String> = (0..n).map(|_| csg_of_spheres(rng, depth - 1)).collect();
    let kids = kids.join(", ");
    match (pick * 10.0) as usize {
        3..=5 => format!(r#"{{"type": "union", "children": [{kids}]}}"#),
        6 | 7 => format!(
            r#"{{"type": "blend", "mode": "polynomial", "op": "union", "radius": {}, "children": [{kids}]}}"#,
            rng.range(0.02, 0.2)
        ),
        8 => format!(r#"{{"type": "intersection", "children": [{kids}]}}"#),
        _ => format!(r#"{{"type": "difference", "children": [{kids}]}}"#),
    }
}

/// A random tree of CSG over spheres (centred at the origin), or a chain of `n` polynomial
/// smooth unions along a random walk; with the places to prune at.
fn csg_or_chain(rng: &mut SplitMix64, csg: bool, n: usize) -> (Program, Vec<DVec3>) {
    if csg {
        let root = csg_of_spheres(rng, 4);
        let doc = format!(
            r#"{{"format": "zeno-scene", "version": 1, "camera": {{"eye": [0, 0, 5], "target": [0, 0, 0], "up": [0, 1, 0], "fov_y": 40}}, "root": {root}}}"#
        );
        let scene = from_json_str(&doc, "csg.json").expect("scene");
        (compile(&scene.root, 50.0), vec![DVec3::ZERO])
    } else {
        let k = rng.range(0.01, 0.05);
        blend_walk(rng, n, "polynomial", k)
    }
}

/// A value edit within a pruned program's slack (no node's value moving as far as
/// `Pruned::slack`) leaves the program exact in its ball, the edited parameters read from
/// the new scene: random trees of CSG over spheres and chains of smooth unions, every sphere's radius moved up
/// or down at random, scaled so that the largest change of any node is 0.9 of the slack.
#[test]
fn pruned_programs_stay_exact_for_edits_within_their_slack() {
    use std::sync::Arc;
    use zeno::compile::{Op, Prim};
    let mut rng = SplitMix64::new(63);
    let (mut tested, mut dropped) = (0, 0);
    for case in 0..300 {
        let (prog, centres) = csg_or_chain(&mut rng, case % 2 == 0, 80);
        let ends = subtree_ends(&prog);
        // Every sphere's radius moved by `scale` times a random number in [-1, 1].
        let signs: Vec<f64> = (0..prog.len()).map(|_| rng.signed()).collect();
        let edit = |scale: f64| {
            let mut p = prog.clone();
            for (ins, s) in p.code.iter_mut().zip(&signs) {
                if let Op::Prim(Prim::Sphere { r }) = *ins.op {
                    ins.op = Arc::new(Op::Prim(Prim::Sphere { r: r + s * scale }));
                }
            }
            p
        };
        let Some(unit) = zeno::accel::shift::value_shift(&prog, &edit(1.0), 0) else {
            continue;
        };
        for _ in 0..4 {
            let (c, r) = ball_near(&mut rng, &centres);
            let p = prune(&prog, c, r, false);
            if !(p.slack > 0.0 && p.slack.is_finite() && unit.most > 0.0) {
                continue;
            }
            tested += 1;
            dropped += (p.prog.len() < prog.len()) as usize;
            let after = edit(0.9 * p.slack / unit.most);
            let kept = restrict(&after, &ends, &p.origin);
            let (mut full, mut ev) = (Evaluator::new(&after), Evaluator::new(&kept));
            for _ in 0..40 {
                let x = in_ball(&mut rng, c, r);
                let (a, b) = (full.eval(x), ev.eval(x));
                assert!(
                    (a - b).abs() <= 1e-9 * (1.0 + a.abs()),
                    "case {case}: kept {b} vs {a} at {x} (ball {c}, {r}, slack {})",
                    p.slack
                );
            }
        }
    }
    assert!(
        tested > 100 && dropped * 2 > tested,
        "{tested} tested, {dropped} pruned"
    );
}

/// A value edit of one object of the spine (a child of nonexpansive unions from the root)
/// keeps the pruned program exact, with the edited values, where the object is kept whole
/// and moves by less than `kept_slack`, or lies in a clean dropped child and moves by less
/// than that child's margin (`tight`, else `clean`), whatever the slack. On random CSG
/// trees and blend chains, each object's spheres move by 0.9 of that bound, up or down
/// (at 3 times it fails in both cases).
#[test]
fn pruned_programs_stay_exact_for_edits_of_kept_or_cleanly_dropped_objects() {
    let mut rng = SplitMix64::new(64);
    let (mut kept, mut clean) = (0, 0);
    for case in 0..200 {
        let (prog, centres) = csg_or_chain(&mut rng, case % 2 == 0, 60);
        let ends = subtree_ends(&prog);
        let objects = spine_objects(&prog);
        let signs: Vec<f64> = (0..prog.len()).map(|_| rng.signed()).collect();
        // Object x's spheres moved by `scale` times a random number in [-1, 1].
        let edit = |x: usize, scale: f64| object_spheres_moved(&prog, (&ends, &signs), (x, scale));
        for _ in 0..3 {
            let (c, r) = ball_near(&mut rng, &centres);
            let p = prune(&prog, c, r, false);
            if p.origin.len() == prog.len() {
                continue;
            }
            for &x in &objects {
                let Some(unit) = zeno::accel::shift::value_shift(&prog, &edit(x, 1.0), x) else {
                    continue;
                };
                let inside = |u: u32| u as usize <= x && x < ends[u as usize] as usize;
                let held = p.origin.iter().any(|&o| o as usize >= x && o < ends[x]);
                let bound = if held {
                    p.kept_slack
                } else if p.unclean.iter().any(|&u| inside(u)) {
                    continue;
                } else {
                    (p.tight.iter().find(|t| inside(t.0))).map_or(p.clean, |t| t.1)
                };
                if !(bound > 0.0 && bound.is_finite() && unit.most > 0.0) {
                    continue;
                }
                if held {
                    kept += 1
                } else {
                    clean += 1
                }
                let after = edit(x, 0.9 * bound / unit.most);
                let program = restrict(&after, &ends, &p.origin);
                let (mut full, mut ev) = (Evaluator::new(&after), Evaluator::new(&program));
                for _ in 0..30 {
                    let q = in_ball(&mut rng, c, r);
                    let (a, b) = (full.eval(q), ev.eval(q));
                    assert!(
                        (a - b).abs() <= 1e-9 * (1.0 + a.abs()),
                        "case {case}: object {x} ({}): {b} vs {a} at {q} (ball {c}, {r}, bound {bound})",
                        if held { "kept" } else { "clean" }
                    );
                }
            }
        }
    }
    assert!(kept > 100 && clean > 100, "{kept} kept, {clean} clean");
}

/// `prog` with object `x`'s spheres' radii moved by `scale` times `signs` (per node, in
/// [-1, 1]), `ends` being its subtrees' ends.
fn object_spheres_moved(
    prog: &Program,
    (ends, signs): (&[u32], &[f64]),
    (x, scale): (usize, f64),
) -> Program {
    use std::sync::Arc;
    use zeno::compile::{Op, Prim};
    let mut p = prog.clone();
    let span = x..ends[x] as usize;
    for (ins, s) in p.code[span.clone()].iter_mut().zip(&signs[span]) {
        if let Op::Prim(Prim::Sphere { r }) = *ins.op {
            ins.op = Arc::new(Op::Prim(Prim::Sphere { r: r + s * scale }));
        }
    }
    p
}

/// A ball to prune for: near one of `centres`, of radius 0.02 to 0.3.
fn ball_near(rng: &mut SplitMix64, centres: &[DVec3]) -> (DVec3, f64) {
    let near = centres[(rng.unit() * centres.len() as f64) as usize];
    let c = near + DVec3::new(rng.signed(), rng.signed(), rng.signed()) * 0.5;
    (c, rng.range(0.02, 0.3))
}

/// The spine's objects: the first nodes below the root that are no nonexpansive union.
fn spine_objects(prog: &Program) -> Vec<usize> {
    use zeno::accel::prune::spine_union;
    let mut spine = vec![false; prog.len()];
    let mut objects = Vec::new();
    spine[0] = spine_union(&prog.code[0].op);
    for i in 0..prog.len() {
        for &k in prog.kids(i) {
            let k = k as usize;
            spine[k] = spine[i] && spine_union(&prog.code[k].op);
            if spine[i] && !spine[k] {
                objects.push(k);
            }
        }
    }
    objects
}

/// A pruning proven robust for an object (`prune_shape_robust`: its value lowered by up to a
/// reach and raised by up to another, on top of the widened pruning's slack either way)
/// stays exact for edits within that: on random CSG trees and blend chains, each object's
/// spheres grown or shrunk at random, scaled so that the object's moves reach 0.9 of what
/// the proof allows (at 3 times it, cases fail; without the rise's widening too). Half the
/// prunings are a drag's (`Moves::wide`), whose widened program is proven where the exact
/// one is not.
#[test]
fn pruned_programs_stay_exact_for_edits_within_their_hot_proof() {
    use zeno::accel::prune::{Moves, prune_shape_robust};
    let mut rng = SplitMix64::new(66);
    let (mut tested, mut beyond) = (0, 0);
    for case in 0..600 {
        // Chains of wide blends, a third of them: a rise within a blend's reach of the
        // others changes the blend, beyond it nothing (`rise_reaches`).
        let (prog, centres) = match case % 3 {
            2 => {
                let k = rng.range(0.05, 0.2);
                blend_walk(&mut rng, 60, "polynomial", k)
            }
            c => csg_or_chain(&mut rng, c == 0, 60),
        };
        let ends = subtree_ends(&prog);
        let objects = spine_objects(&prog);
        if objects.is_empty() {
            continue;
        }
        let signs: Vec<f64> = (0..prog.len()).map(|_| rng.signed()).collect();
        let edit = |x: usize, scale: f64| object_spheres_moved(&prog, (&ends, &signs), (x, scale));
        for _ in 0..3 {
            let (c, r) = ball_near(&mut rng, &centres);
            // Half the time an object the pruning keeps: raising it raises thresholds.
            let kept: Vec<usize> = match rng.unit() < 0.5 {
                true => (objects.iter().copied())
                    .filter(|&x| prune(&prog, c, r, false).origin.contains(&(x as u32)))
                    .collect(),
                false => objects.clone(),
            };
            let Some(&x) = kept.get((rng.unit() * kept.len() as f64) as usize) else {
                continue;
            };
            let moved: Vec<bool> = (0..prog.len())
                .map(|o| o <= x && x < ends[o] as usize)
                .collect();
            let inside: Vec<bool> = (0..prog.len())
                .map(|o| x < o && o < ends[x] as usize)
                .collect();
            let none = vec![false; prog.len()];
            let moves = Moves {
                moved: &moved,
                inside: &inside,
                blends: &none,
                s: rng.range(0.005, 0.2),
                grow: 0.0,
                // A drag's step half the time: the widened program where the exact one
                // has no proof.
                wide: rng.unit() < 0.5,
            };
            let (shape, proof) = prune_shape_robust(&prog, c, r, &moves);
            let Some((reach, up_reach, slack)) = proof else {
                continue;
            };
            let Some(unit) = zeno::accel::shift::value_shift(&prog, &edit(x, 1.0), x) else {
                continue;
            };
            if shape.origin.len() == prog.len() || unit.most == 0.0 {
                continue;
            }
            // The largest scale within the proof (`cells::Hot::holds`): the object falls by
            // less than reach + slack, rises by less than up_reach + slack, and its inner
            // nodes move by less than reach + slack; both signs of the edit.
            let within = |down: f64, up: f64| {
                let lim = |bound: f64, by: f64| if by > 0.0 { bound / by } else { f64::INFINITY };
                (lim(reach + slack, down).min(lim(up_reach + slack, up)))
                    .min(lim(reach + slack, unit.most))
            };
            for sign in [1.0, -1.0] {
                let (down, up) = match sign > 0.0 {
                    true => (unit.down, unit.up),
                    false => (unit.up, unit.down),
                };
                let scale = 0.9 * within(down, up);
                let most = down.max(up).max(unit.most);
                if !(scale > 0.0 && scale.is_finite()) {
                    continue;
                }
                tested += 1;
                beyond += (scale * most > slack) as usize;
                let after = edit(x, sign * scale);
                let kept = restrict(&after, &ends, &shape.origin);
                let (mut full, mut ev) = (Evaluator::new(&after), Evaluator::new(&kept));
                for _ in 0..30 {
                    let q = in_ball(&mut rng, c, r);
                    let (a, b) = (full.eval(q), ev.eval(q));
                    assert!(
                        (a - b).abs() <= 1e-9 * (1.0 + a.abs()),
                        "case {case}: object {x} by {}: {b} vs {a} at {q} (ball {c}, {r}, reach {reach}, slack {slack})",
                        sign * scale
                    );
                }
            }
        }
    }
    // The proof must be tested where it says more than the slack.
    assert!(
        tested > 100 && beyond > 50,
        "{tested} tested, {beyond} beyond the slack"
    );
}

/// `prog` with blend `b`'s radius moved by `dr`.
fn blend_radius_moved(prog: &Program, b: usize, dr: f64) -> Program {
    use zeno::compile::Op;
    let Op::Blend {
        r,
        mode,
        degree,
        op,
        inv_lip,
    } = *prog.code[b].op
    else {
        panic!("node {b} is no blend")
    };
    let mut after = prog.clone();
    after.code[b].op = std::sync::Arc::new(Op::Blend {
        r: r + dr,
        mode,
        degree,
        op,
        inv_lip,
    });
    after
}

/// `full` and `kept` agree at 30 random points of the ball (`c`, `r`), to 1e-9.
fn assert_equal_in_ball(
    rng: &mut SplitMix64,
    (full, kept): (&Program, &Program),
    (c, r): (DVec3, f64),
    what: &str,
) {
    let (mut full, mut ev) = (Evaluator::new(full), Evaluator::new(kept));
    for _ in 0..30 {
        let q = in_ball(rng, c, r);
        let (a, v) = (full.eval(q), ev.eval(q));
        assert!(
            (a - v).abs() <= 1e-9 * (1.0 + a.abs()),
            "{what}: {v} vs {a} at {q} (ball {c}, {r})"
        );
    }
}

/// A pruning of a blend chain proven robust for a blend's radius (`prune_shape_robust` with
/// the blend's radius grown: the radius moved by less than the growth, the values it moves
/// by so, 2 dr max(1, steps / 4), within the proof) stays exact for such edits: random
/// blends of random chains, their radii moved up or down by 0.9 of what the proof allows.
/// The bound is as conservative as the slack's for radii (which fails at 50 times): at 100
/// times it, cases fail.
#[test]
fn pruned_chains_stay_exact_for_blend_radius_edits_within_their_hot_proof() {
    use zeno::accel::prune::{Moves, prune_shape_robust};
    use zeno::compile::Op;
    let mut rng = SplitMix64::new(67);
    let mut tested = 0;
    for case in 0..300 {
        let k = rng.range(0.02, 0.2);
        let (prog, centres) = blend_walk(&mut rng, 60, "polynomial", k);
        let ends = subtree_ends(&prog);
        let blends: Vec<usize> = (0..prog.len())
            .filter(|&i| matches!(*prog.code[i].op, Op::Blend { .. }))
            .collect();
        let b = blends[(rng.unit() * blends.len() as f64) as usize];
        let (c, r) = ball_near(&mut rng, &centres);
        let grow = rng.range(0.01, 0.3) * k;
        let steps = prog.kids(b).len().saturating_sub(1) as f64;
        let per = 2.0 * (0.25 * steps).max(1.0);
        let moved: Vec<bool> = (0..prog.len())
            .map(|o| o <= b && b < ends[o] as usize)
            .collect();
        let none = vec![false; prog.len()];
        let only: Vec<bool> = (0..prog.len()).map(|o| o == b).collect();
        let moves = Moves {
            moved: &moved,
            inside: &none,
            blends: &only,
            s: per * grow,
            grow,
            wide: rng.unit() < 0.5,
        };
        let (shape, proof) = prune_shape_robust(&prog, c, r, &moves);
        let Some((down, up, slack)) = proof else {
            continue;
        };
        if shape.origin.len() == prog.len() {
            continue;
        }
        let Op::Blend { r: k0, .. } = *prog.code[b].op else {
            unreachable!()
        };
        for sign in [1.0, -1.0] {
            // `cells::Hot::holds`: dr < grow, and its value bound below both ways' reach.
            let dr = 0.9 * grow.min((down.min(up) + slack) / per);
            if dr.is_nan() || dr <= 0.0 || k0 - dr <= 0.0 {
                continue;
            }
            tested += 1;
            let after = blend_radius_moved(&prog, b, sign * dr);
            let kept = restrict(&after, &ends, &shape.origin);
            let what = format!("case {case}: blend {b} by {} (grow {grow})", sign * dr);
            assert_equal_in_ball(&mut rng, (&after, &kept), (c, r), &what);
        }
    }
    assert!(tested > 100, "{tested} tested");
}

/// A polynomial blend's radius moved by r on the spine moves values by at most r/4 and its
/// children's thresholds by r: within a pruned program's slack at twice that, the program
/// stays exact (the bound `cells::rebuild` keeps blocks by; it fails at 50 times).
#[test]
fn pruned_chains_stay_exact_for_blend_radius_edits_within_their_slack() {
    use zeno::compile::Op;
    let mut rng = SplitMix64::new(65);
    let mut tested = 0;
    for case in 0..80 {
        let k = rng.range(0.01, 0.05);
        let (prog, centres) = blend_walk(&mut rng, 60, "polynomial", k);
        let ends = subtree_ends(&prog);
        let blends: Vec<usize> = (0..prog.len())
            .filter(|&i| matches!(*prog.code[i].op, Op::Blend { .. }))
            .collect();
        for _ in 0..4 {
            let near = centres[(rng.unit() * centres.len() as f64) as usize];
            let c = near + DVec3::new(rng.signed(), rng.signed(), rng.signed()) * 0.1;
            let r = rng.range(0.02, 0.3);
            let p = prune(&prog, c, r, false);
            let b = blends[(rng.unit() * blends.len() as f64) as usize];
            if !(p.slack > 0.0 && p.slack.is_finite()) {
                continue;
            }
            tested += 1;
            let dr = 0.9 * p.slack / 2.0 * if rng.unit() < 0.5 { -1.0 } else { 1.0 };
            let after = blend_radius_moved(&prog, b, dr);
            let kept = restrict(&after, &ends, &p.origin);
            let what = format!("case {case}: blend {b} by {dr} (slack {})", p.slack);
            assert_equal_in_ball(&mut rng, (&after, &kept), (c, r), &what);
        }
    }
    assert!(tested > 100, "{tested} tested");
}

/// Chains of smooth unions over spheres along a random walk (the molecule's structure):
/// pruned programs equal the chain inside their ball, and small balls keep few spheres.
#[test]
fn pruned_smooth_union_chains_equal_the_chain_and_stay_small() {
    let mut rng = SplitMix64::new(62);
    for case in 0..12 {
        let mode = if case % 3 == 2 {
            "exponential"
        } else {
            "polynomial"
        };
        let k = rng.range(0.01, 0.03);
        let (prog, centres) = blend_walk(&mut rng, 120, mode, k);
        let mut full = Evaluator::new(&prog);
        for _ in 0..6 {
            let centre = centres[(rng.unit() * centres.len() as f64) as usize];
            let r = rng.range(0.01, 0.03);
            let p = prune(&prog, centre, r, false);
            let mut ev = Evaluator::new(&p.prog);
            for _ in 0..40 {
                let x = in_ball(&mut rng, centre, r);
                let (a, b) = (full.eval(x), ev.eval(x));
                assert!(
                    (a - b).abs() <= 1e-9 * (1.0 + a.abs()),
                    "case {case}: pruned {b} vs {a} at {x}"
                );
            }
            // Spheres 0.1 apart on average: a ball of radius <= 0.03 near the chain sees a
            // handful within reach, not the chain (120 spheres, 359 nodes).
            if mode == "polynomial" {
                assert!(
                    p.prog.len() < prog.len() / 4,
                    "case {case}: kept {} of {} nodes",
                    p.prog.len(),
                    prog.len()
                );
            }
        }
    }
}

/// Soft objects with Lipschitz constants of their nearby keys: inside the ball, a positive
/// value `d` must leave the segment of length `d` free of the surface in every direction.
#[test]
fn local_soft_object_bounds_are_distance_bounds() {
    let mut rng = SplitMix64::new(7);
    for case in 0..40 {
        let keys = soft_keys(&mut rng, 60, 3.0, (0.5, 1.5), |rng| rng.range(0.3, 1.2));
        let scene = soft_scene(&keys, case, "[0, 0, 9]");
        let prog = compile(&scene.root, 50.0);
        let mut full = Evaluator::new(&prog);
        let c = DVec3::new(rng.signed(), rng.signed(), rng.signed()) * 2.0;
        let r = rng.range(0.2, 1.0);
        let p = prune(&prog, c, r, true);
        let lean = prune_shape_for_lookups(&prog, c, r, true);
        assert_eq!(
            (&lean.origin, lean.local),
            (&p.origin, p.local),
            "case {case}"
        );
        assert_eq!(lean.program(&prog).code.len(), p.prog.code.len());
        let local = zeno::eval::Local {
            prog: &p.prog,
            tape: None,
            valid_in: p.local.then_some((c, r)),
        };
        struct One<'a>(zeno::eval::Local<'a>);
        impl zeno::eval::Locate for One<'_> {
            fn locate(&self, _: DVec3) -> Result<Option<zeno::eval::Local<'_>>, f64> {
                Ok(Some(self.0))
            }
        }
        let one = One(local);
        let mut ev = Evaluator::with_locate(&prog, Some(&one));
        for _ in 0..200 {
            let x = in_ball(&mut rng, c, r);
            let d = ev.eval(x);
            let f = full.eval(x);
            assert_eq!(d > 0.0, f > 0.0, "case {case}: sign differs at {x}");
            if d <= 0.0 {
                continue;
            }
            assert_free_segment(&mut full, &mut rng, x, d, case);
        }
    }
}

/// A positive bound `d` at `x` leaves the segment of length `d` from `x` in a random
/// direction free of the surface (`full`, the scene's program, positive all along it).
fn assert_free_segment(full: &mut Evaluator, rng: &mut SplitMix64, x: DVec3, d: f64, case: usize) {
    let u = DVec3::new(rng.signed(), rng.signed(), rng.signed()).normalize();
    for k in 1..=32 {
        let y = x + u * (d * k as f64 / 32.0 * (1.0 - 1e-9));
        assert!(
            full.eval(y) > 0.0,
            "case {case}: surface within the bound {d} of {x}"
        );
    }
}

const PRUNE: Accel = Accel {
    prune: true,
    ..Accel::NONE
};

fn frame(scene: &Scene, prog: &Program, accel: Accel, w: u32, h: u32) -> zeno::trace::Frame {
    let mut o = RenderOptions::from_scene(scene);
    o.width = w;
    o.height = h;
    o.accel = accel;
    render(scene, prog, &o, &AtomicBool::new(false)).expect("not cancelled")
}

/// Hit masks agree except at silhouettes (a disagreeing pixel has a neighbour of the other
/// kind in the reference) and where the reference ran out of steps; the 99th percentile of
/// the depth difference is within 0.01 of a pixel footprint or the two threshold shells'
/// depth along the ray; and no more rays fail to converge.
fn same_picture(name: &str, scene: &Scene, accel: Accel) {
    let prog = compile(&scene.root, scene.render.max_distance());
    // Thousands of nodes make the unaccelerated reference slow: a smaller image suffices.
    let (w, h) = if prog.len() > 1000 {
        (40, 30)
    } else {
        (96, 72)
    };
    let a = frame(scene, &prog, Accel::NONE, w, h);
    let b = frame(scene, &prog, accel, w, h);
    same_frames(&format!("{name} ({accel})"), scene, &a, &b);
}

/// `same_picture`'s test of frame `b` against the reference `a`.
fn same_frames(name: &str, scene: &Scene, a: &zeno::trace::Frame, b: &zeno::trace::Frame) {
    let (w, h) = (a.width, a.height);
    let cam = RayCamera::new(&scene.camera, w, h);
    let hit = |f: &zeno::trace::Frame, k: usize| f.depth[k].is_finite();
    let (w, h) = (w as usize, h as usize);
    let mut errs = Vec::new();
    for k in 0..w * h {
        // Where either ran out of steps (a ray grazing a horizon plane), the other may
        // converge, and a ray the step limit stopped is decided at its closest approach,
        // not where the surface is crossed (`trace::decide`): its depth is no converged one.
        let unconverged = a.steps[k].max(b.steps[k]) >= scene.render.max_steps();
        if unconverged {
            continue;
        }
        if hit(a, k) != hit(b, k) {
            let (i, j) = (k % w, k / w);
            let edge = at_silhouette(|q| hit(a, q), k, w, h);
            assert!(edge, "{name}: pixel {i},{j} flips away from a silhouette");
        } else if hit(a, k) && hit(b, k) {
            // Both hits lie in the shell where the bound is below the threshold: for exact
            // distances that shell is thr / |cos| deep along the ray, wherever the steps end.
            let (i, j) = ((k % w) as u32, (k / w) as u32);
            let t = a.depth[k] as f64;
            let footprint = t * cam.pixel_angle;
            let thr = (scene.render.epsilon() * footprint).max(MIN_EPSILON);
            let n = DVec3::from(a.normal[k].map(f64::from));
            let cos = cam.ray(i, j).dot(n).abs();
            let allowed = (0.01 * footprint).max(2.0 * thr / cos.max(1e-3));
            errs.push((a.depth[k] as f64 - b.depth[k] as f64).abs() / allowed);
        }
    }
    errs.sort_by(f64::total_cmp);
    if let Some(p99) = errs.get(errs.len() * 99 / 100) {
        assert!(
            *p99 <= 1.0,
            "{name}: p99 depth error {p99} of the allowance"
        );
    }
    assert!(
        b.stats.nonconverged_rays <= a.stats.nonconverged_rays + (w * h / 1000) as u64,
        "{name}: {} rays hit the step limit, {} without",
        b.stats.nonconverged_rays,
        a.stats.nonconverged_rays
    );
}

#[test]
fn accelerations_keep_every_asset_picture() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/scenes");
    let mut paths: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    paths.sort();
    for p in paths {
        let scene = load_file(&p).expect("asset loads");
        let name = p.file_name().unwrap().to_string_lossy().to_string();
        let prog = compile(&scene.root, scene.render.max_distance());
        // `auto` at the test's size and at a large one (the city: its tree alone, then the
        // tree and the pruned cells).
        let autos = [Accel::auto(&prog, 96 * 72), Accel::auto(&prog, 1 << 40)];
        // Hart's list enhancements order every object at every step: on the city's 1,700
        // objects only the pruned configurations (and auto, which prunes there) run.
        let all = configurations();
        let configs = if prog.len() > 1000 {
            all.into_iter().filter(|a| !a.list()).collect()
        } else {
            all
        };
        for accel in configs.into_iter().chain(autos) {
            same_picture(&name, &scene, accel);
        }
    }
}

/// Each acceleration alone, Hart's list enhancements together, and everything at once.
fn configurations() -> Vec<Accel> {
    let on = |f: fn(&mut Accel)| {
        let mut a = Accel::NONE;
        f(&mut a);
        a
    };
    vec![
        PRUNE,
        on(|a| (a.segment, a.prune) = (true, true)),
        on(|a| a.bounds = true),
        on(|a| a.hierarchy = true),
        on(|a| (a.hierarchy, a.prune) = (true, true)),
        on(|a| a.triangle = true),
        on(|a| a.convex = true),
        on(|a| a.relax = true),
        on(|a| (a.bounds, a.triangle, a.convex) = (true, true, true)),
        on(|a| a.tiles = true),
        on(|a| {
            (a.bounds, a.triangle, a.convex, a.relax) = (true, true, true, true);
            (a.segment, a.prune) = (true, true);
        }),
    ]
}

/// A random union of nested unions of translated spheres and boxes: an exact distance
/// outside, so a converged ray lies within the threshold of the surface whatever the step
/// sequence, and depths must agree. (With loose bounds `d < threshold` holds in a shell
/// whose thickness grows with the Lipschitz constants, and different step sequences may stop
/// at different depths inside it.)
fn random_exact_union(rng: &mut SplitMix64, n: usize) -> String {
    let leaf = |rng: &mut SplitMix64| {
        let t = DVec3::new(rng.signed(), rng.signed(), rng.signed()) * 1.5;
        let shape = if rng.unit() < 0.5 {
            format!(r#"{{"type": "sphere", "radius": {}}}"#, rng.range(0.1, 0.5))
        } else {
            let h = rng.range(0.1, 0.4);
            format!(
                r#"{{"type": "box", "half_extents": [{h}, {}, {h}]}}"#,
                h * 1.5
            )
        };
        format!(
            r#"{{"type": "transform", "translate": [{}, {}, {}], "child": {shape}}}"#,
            t.x, t.y, t.z
        )
    };
    let groups: Vec<String> = (0..n.div_ceil(4))
        .map(|_| {
            let kids: Vec<String> = (0..4).map(|_| leaf(rng)).collect();
            format!(r#"{{"type": "union", "children": [{}]}}"#, kids.join(","))
        })
        .collect();
    format!(r#"{{"type": "union", "children": [{}]}}"#, groups.join(","))
}

#[test]
fn accelerations_keep_random_tree_pictures() {
    let mut rng = SplitMix64::new(2026);
    for case in 0..10 {
        let root = random_exact_union(&mut rng, 8 + case * 12);
        let scene = from_json_str(
            &format!(
                r#"{{"format": "zeno-scene", "version": 1, "root": {root},
                "camera": {{"eye": [0, 1.5, 5], "target": [0, 0, 0], "up": [0, 1, 0], "fov_y": 40}}}}"#
            ),
            "random.json",
        )
        .unwrap();
        assert!(compile(&scene.root, 50.0).root().info.exact);
        for accel in configurations() {
            same_picture(&format!("random union {case}"), &scene, accel);
        }
    }
}

/// The soft-object grid of segment tracing: every region it gives holds the point asked
/// about and lists every key whose support meets the region's box, or, where it lists none,
/// no key of positive weight meets the box (the field is at most zero there, no surface);
/// the box a region says it serves lies inside its box with room to spare (for a cell,
/// every point of it gets the same region); and its normals' central differences over a
/// cell's keys are the scene's own.
#[test]
fn the_soft_grid_lists_every_key_that_reaches_a_region() {
    use zeno::accel::soft::SoftGrid;
    use zeno::compile::Op;
    let mut rng = SplitMix64::new(19);
    let (mut listed, mut empty, mut outside, mut normals) = (0, 0, 0, 0);
    for case in 0..12 {
        let keys = soft_keys(&mut rng, 50, 2.5, (0.4, 1.4), some_negative(0.2));
        let scene = soft_scene(&keys, case, "[1, 2, 9]");
        let prog = compile(&scene.root, 50.0);
        let grid = SoftGrid::of(&prog).expect("a soft-object root with a positive threshold");
        let Op::SoftObjects { keys: all, .. } = &*prog.code[0].op else {
            unreachable!("the root is the soft-object node")
        };
        let meets = |k: &zeno::compile::SoftKeyData, lo: DVec3, hi: DVec3| {
            (k.center.clamp(lo, hi) - k.center).length() < k.radius
        };
        let mut full = Evaluator::new(&prog);
        for _ in 0..3000 {
            let p = DVec3::new(rng.signed(), rng.signed(), rng.signed()) * 4.5;
            let Some(r) = grid.region(p) else {
                assert!(
                    all.iter()
                        .all(|k| k.weight <= 0.0 || (p - k.center).length() >= k.radius),
                    "case {case}: no region at {p}, inside a positive key"
                );
                outside += 1;
                continue;
            };
            assert!(
                p.cmpge(r.lo).all() && p.cmple(r.hi).all(),
                "case {case}: {p} outside its region's box"
            );
            for (i, k) in all.iter().enumerate() {
                if !meets(k, r.lo, r.hi) {
                    continue;
                }
                if r.keys.is_empty() {
                    assert!(
                        k.weight <= 0.0,
                        "case {case}: empty box at {p} meets key {i}"
                    );
                } else {
                    assert!(
                        r.keys.index.contains(&(i as u32)),
                        "case {case}: key {i} meets the box at {p} but is not listed"
                    );
                }
            }
            if r.keys.is_empty() {
                empty += 1;
            } else {
                listed += 1;
            }
            assert!(
                (r.same_lo - r.lo).min_element() > 0.0 && (r.hi - r.same_hi).min_element() > 0.0,
                "case {case}: the box {p}'s region serves reaches its faces"
            );
            if !r.keys.is_empty() {
                let size = r.same_hi - r.same_lo;
                let u = DVec3::new(rng.unit(), rng.unit(), rng.unit());
                let q = r.same_lo + size * u * 0.999_999;
                let again = grid.region(q).expect("a cell lies in the grid");
                assert_eq!(
                    (again.lo, again.hi, again.keys.index),
                    (r.lo, r.hi, r.keys.index),
                    "case {case}: {q} in the cell of {p}"
                );
            }
            // Normals: near the surface, the cell's central differences are the scene's.
            let v = full.eval(p);
            if !r.keys.is_empty() && v.abs() < 0.05 {
                let h = 1e-4;
                if let Some((g, _)) = grid.gradient(p, h) {
                    let want = zeno::eval::gradient(&mut full, p, h);
                    assert!(
                        (g - want).length() <= 1e-9 * want.length().max(1e-6),
                        "case {case}: gradient {g} against the scene's {want} at {p}"
                    );
                    normals += 1;
                }
            }
        }
    }
    assert!(
        listed > 5000 && empty > 500 && outside > 500 && normals > 50,
        "{listed} listed, {empty} empty, {outside} outside, {normals} normals"
    );
}

/// Segment tracing (a soft-object root under `segment`) against a converged plain trace
/// (epsilon / 100, 8x the steps). Soft-object values are bounds, not distances, so a ray
/// stops where the bound, divided by the Lipschitz constant it uses, falls below the
/// threshold: a shell whose depth grows with that constant over the field's slope. Segment
/// tracing uses a tighter constant, so it stops nearer the surface than plain tracing at the
/// same epsilon: within a tenth of a footprint of the converged depth (p99), never beyond it
/// by more than a hundredth (no tunnelling), hits agreeing except at silhouettes.
#[test]
fn segment_tracing_keeps_soft_object_pictures() {
    let mut rng = SplitMix64::new(11);
    let mut beside = 0;
    for case in 0..6 {
        let keys = soft_keys(&mut rng, 40, 2.5, (0.6, 1.4), some_negative(0.15));
        let scene = soft_scene(&keys, case, "[1, 2, 9]");
        let prog = compile(&scene.root, scene.render.max_distance());
        let (w, h) = (96, 72);
        let mut o = RenderOptions::from_scene(&scene);
        (o.width, o.height) = (w, h);
        o.epsilon /= 100.0;
        o.max_steps *= 8;
        let reference = render(&scene, &prog, &o, &AtomicBool::new(false)).unwrap();
        let mut segment = Accel::NONE;
        (segment.segment, segment.prune) = (true, true);
        let b = frame(&scene, &prog, segment, w, h);
        let cam = RayCamera::new(&scene.camera, w, h);
        let (w, h) = (w as usize, h as usize);
        let hit = |f: &zeno::trace::Frame, k: usize| f.depth[k].is_finite();
        let bound = prog.root().info.bound.expect("soft objects are bounded");
        let mut errs = Vec::new();
        for k in 0..w * h {
            let (i, j) = (k % w, k / w);
            // A ray that passes the sphere holding the surface (by more than the largest
            // threshold) meets nothing and is not stepped at all (Hart Sect. 2.5.1).
            let ray = cam.ray(i as u32, j as u32);
            let threshold = (o.max_distance * cam.pixel_angle * 100.0 * o.epsilon).max(MIN_EPSILON);
            if zeno::trace::march::ray_span(cam.eye, ray, bound.center, bound.radius + threshold)
                .is_none()
            {
                assert!(
                    !hit(&reference, k),
                    "soft objects {case}: {i},{j} hit beside the bound"
                );
                assert_eq!(
                    b.steps[k], 0,
                    "soft objects {case}: {i},{j} stepped beside the bound"
                );
                beside += 1;
            }
            // A reference ray that ran out of steps grazes the surface: either answer holds,
            // and its depth is its closest approach (`trace::decide`), not a crossing.
            let unconverged = reference.steps[k] >= o.max_steps;
            if unconverged {
                continue;
            }
            if hit(&reference, k) != hit(&b, k) {
                let edge = at_silhouette(|q| hit(&reference, q), k, w, h);
                assert!(
                    edge,
                    "soft objects {case}: pixel {i},{j} flips off a silhouette (reference {} in {} steps, segment {} in {})",
                    reference.depth[k], reference.steps[k], b.depth[k], b.steps[k]
                );
            } else if hit(&b, k) && hit(&reference, k) {
                let t = reference.depth[k] as f64;
                let footprint = t * cam.pixel_angle;
                let d = b.depth[k] as f64 - t;
                assert!(
                    d <= 0.01 * footprint,
                    "soft objects {case}: pixel {i},{j} hit {} footprints beyond the surface",
                    d / footprint
                );
                errs.push(d.abs() / footprint);
            }
        }
        errs.sort_by(f64::total_cmp);
        let p99 = errs.get(errs.len() * 99 / 100).copied().unwrap_or(0.0);
        assert!(
            p99 <= 0.1,
            "soft objects {case}: p99 depth error {p99} footprints"
        );
        assert!(b.stats.nonconverged_rays <= (w * h / 1000) as u64);
    }
    assert!(beside > 100, "{beside} rays beside the bounds");
}

/// A chain of `n` smooth unions (`mode`, radius `k`) of small spheres along a random walk
/// (the molecule's structure), with the sphere centres.
fn blend_walk(rng: &mut SplitMix64, n: usize, mode: &str, k: f64) -> (Program, Vec<DVec3>) {
    let (scene, centres) = blend_walk_scene(rng, n, mode, k);
    (compile(&scene.root, 50.0), centres)
}

/// As `blend_walk`, the scene itself (seen from +z at distance 5).
fn blend_walk_scene(rng: &mut SplitMix64, n: usize, mode: &str, k: f64) -> (Scene, Vec<DVec3>) {
    let mut c = DVec3::ZERO;
    let mut text = String::new();
    let mut centres = Vec::new();
    for i in 0..n {
        c += DVec3::new(rng.signed(), rng.signed(), rng.signed()) * 0.1;
        centres.push(c);
        let leaf = format!(
            r#"{{"type": "transform", "translate": [{}, {}, {}], "child": {{"type": "sphere", "radius": 0.03}}}}"#,
            c.x, c.y, c.z
        );
        text = if i == 0 {
            leaf
        } else {
            format!(
                r#"{{"type": "blend", "mode": "{mode}", "op": "union", "radius": {k}, "children": [{text}, {leaf}]}}"#
            )
        };
    }
    let scene = from_json_str(
        &format!(
            r#"{{"format": "zeno-scene", "version": 1, "camera": {{"eye": [0, 0, 5], "target": [0, 0, 0], "up": [0, 1, 0], "fov_y": 40}}, "root": {text}}}"#
        ),
        "walk.json",
    )
    .unwrap();
    (scene, centres)
}

/// The octree of pruned cells holds no more than its byte budget, refines a cell only after
/// it has served `SPLIT_AFTER` lookups, and whatever it has built, its values are the
/// scene's (cells' programs are exact in their balls) or bounds of the scene's distance with
/// its sign (far cells and the bounding sphere, Lipschitz 1).
#[test]
fn the_octree_keeps_its_byte_budget_and_its_values() {
    use zeno::accel::grid::{Grid, SPLIT_AFTER};
    use zeno::eval::Locate;
    let mut rng = SplitMix64::new(63);
    let (prog, centres) = blend_walk(&mut rng, 300, "polynomial", 0.02);
    let mut full = Evaluator::new(&prog);
    for budget in [0, 64 << 10, 4 << 20] {
        let grid = Grid::with_budget(&prog, ((DVec3::ZERO, 1.0), 1.0), false, budget);
        let at = centres[150];
        for k in 0..=SPLIT_AFTER {
            assert_eq!(
                grid.bytes_held(),
                0,
                "budget {budget}: built before lookup {k}"
            );
            let _ = grid.locate(at);
        }
        assert_eq!(
            grid.bytes_held() > 0,
            budget > 0,
            "budget {budget}: lookups past SPLIT_AFTER refine"
        );
        let mut ev = Evaluator::with_locate(&prog, Some(&grid));
        // Points evaluated together (`eval_many`, as batched marches do) give such values too.
        let mut batched = Evaluator::with_locate(&prog, Some(&grid));
        let (mut points, mut many) = (Vec::new(), Vec::new());
        let (mut exact, mut bounds) = (0, 0);
        for i in 0..20_000 {
            let c = centres[i % centres.len()];
            let x = c + DVec3::new(rng.signed(), rng.signed(), rng.signed()) * 0.15;
            if i % 8 == 0 {
                points = (0..8)
                    .map(|j| centres[(i + 37 * j) % centres.len()] + (x - c))
                    .collect();
                batched.eval_many(&points, &mut many);
            }
            let x = if i % 2 == 0 { x } else { points[i % 8] };
            let (a, b) = if i % 2 == 0 {
                (full.eval(x), ev.eval(x))
            } else {
                (full.eval(x), many[i % 8])
            };
            let tol = 1e-9 * (1.0 + a.abs());
            if (a - b).abs() <= tol {
                exact += 1;
            } else {
                // A bound: the same side of the surface, no farther from it.
                assert!(
                    a * b > 0.0 && b.abs() <= a.abs() + tol,
                    "budget {budget}: {b} at {x}, the scene's value {a}"
                );
                bounds += 1;
            }
        }
        assert!(
            exact > 10_000,
            "budget {budget}: {exact} exact, {bounds} bounds"
        );
        assert!(
            grid.bytes_held() <= budget,
            "budget {budget}: {} bytes held",
            grid.bytes_held()
        );
    }
}

/// Past its budget the octree evicts: `evict` drops the cells whose latest lookup is the
/// oldest (a band of rows earlier) down to 5/8 of the budget and keeps those of the latest,
/// refinement goes on afterwards, and values stay the scene's or bounds with its sign.
#[test]
fn the_octree_evicts_the_cells_used_longest_ago() {
    use zeno::accel::grid::Grid;
    let mut rng = SplitMix64::new(64);
    let (prog, centres) = blend_walk(&mut rng, 300, "polynomial", 0.02);
    let mut full = Evaluator::new(&prog);
    // Points near the first and the last hundred spheres: two regions of the walk.
    let mut near = |range: std::ops::Range<usize>, n: usize| -> Vec<DVec3> {
        (0..n)
            .map(|i| {
                let c = centres[range.start + i % range.len()];
                c + DVec3::new(rng.signed(), rng.signed(), rng.signed()) * 0.1
            })
            .collect()
    };
    let (a, b) = (near(0..100, 200), near(200..300, 200));
    // Looks `points` up until the octree built nothing for `QUIET` rounds, checking the
    // values; returns the rounds that built. A round looks each point up 32 times, so
    // that even a cell needing 512 lookups before its split (`Grid::split_after` at a
    // full budget) is split within those rounds.
    const QUIET: usize = 16;
    let saturate = |grid: &Grid, points: &[DVec3], full: &mut Evaluator| {
        let mut ev = Evaluator::with_locate(&prog, Some(grid));
        let (mut built, mut quiet) = (0, 0);
        while quiet < QUIET {
            let before = grid.bytes_held();
            for &x in points {
                let (want, got) = (full.eval(x), ev.eval(x));
                let tol = 1e-9 * (1.0 + want.abs());
                assert!(
                    (want - got).abs() <= tol
                        || (want * got > 0.0 && got.abs() <= want.abs() + tol),
                    "{got} at {x}, the scene's value {want}"
                );
                for _ in 1..32 {
                    ev.eval(x);
                }
            }
            if grid.bytes_held() == before {
                quiet += 1;
            } else {
                (built, quiet) = (built + 1, 0);
                assert!(built < 1000, "1,000 rounds of lookups kept refining");
            }
        }
        built
    };
    // What the two regions' cells hold together, with room to spare.
    let mut roomy = Grid::with_budget(&prog, ((DVec3::ZERO, 1.0), 1.0), false, 64 << 20);
    roomy.next_band();
    saturate(&roomy, &a, &mut full);
    roomy.next_band();
    saturate(&roomy, &b, &mut full);
    let both = roomy.bytes_held();
    assert_eq!(roomy.evict(), 0, "nothing to evict below the budget");
    let alone = Grid::with_budget(&prog, ((DVec3::ZERO, 1.0), 1.0), false, 64 << 20);
    saturate(&alone, &b, &mut full);
    let b_alone = alone.bytes_held();
    // A budget the two regions fill past 7/8 without overflowing it.
    let budget = both * 11 / 10;
    let mut grid = Grid::with_budget(&prog, ((DVec3::ZERO, 1.0), 1.0), false, budget);
    grid.next_band();
    assert!(saturate(&grid, &a, &mut full) > 0);
    let after_a = grid.bytes_held();
    assert!(
        after_a < budget * 7 / 8,
        "region a alone holds {after_a} of {budget}"
    );
    assert_eq!(
        grid.evict(),
        0,
        "{after_a} of {budget} bytes is no reason to evict"
    );
    grid.next_band();
    saturate(&grid, &b, &mut full);
    // The same cells as with room to spare; the bytes of a program rebuilt for its
    // children are charged to the child that needed it first, which the order of the
    // splits (later at a fuller budget, `Grid::split_after`) may change.
    let same = |held: usize| held.abs_diff(both) <= both / 100 && held <= budget;
    assert!(
        same(grid.bytes_held()),
        "{} bytes, {both} with room",
        grid.bytes_held()
    );
    let dropped = grid.evict();
    let kept = grid.bytes_held();
    assert!(dropped > 0, "an octree past 7/8 of its budget evicts");
    // Down to 5/8 of the budget, but never below the latest band's cells: region b's.
    assert!(
        kept <= (budget * 5 / 8).max(b_alone + b_alone / 100) && kept < both,
        "{kept} bytes kept of {budget} after dropping {dropped} cells (region b: {b_alone})"
    );
    // Region b's cells are the latest: looking its points up again builds nothing (every
    // cell on their paths is there), where region a's are built again, to the same cells.
    grid.next_band();
    assert_eq!(
        saturate(&grid, &b, &mut full),
        0,
        "region b's cells were kept"
    );
    assert!(saturate(&grid, &a, &mut full) > 0, "region a refined again");
    let again = grid.bytes_held();
    assert!(
        same(again),
        "{again} bytes after refining region a again, {both} the first time"
    );
    assert_eq!(grid.evicted(), dropped);
}

/// A render whose octree is far over its budget evicts between waves of bands and still
/// makes the picture of the unaccelerated tracer.
#[test]
fn a_render_over_its_octree_budget_keeps_its_picture() {
    let mut rng = SplitMix64::new(65);
    let (scene, _) = blend_walk_scene(&mut rng, 300, "polynomial", 0.02);
    let prog = compile(&scene.root, scene.render.max_distance());
    // Three waves of bands (16 of 8 rows each).
    let (w, h) = (48, 300);
    let reference = frame(&scene, &prog, Accel::NONE, w, h);
    let mut o = RenderOptions::from_scene(&scene);
    (o.width, o.height, o.accel, o.octree_bytes) = (w, h, PRUNE, 64 << 10);
    let small = render(&scene, &prog, &o, &AtomicBool::new(false)).expect("not cancelled");
    assert!(
        small.stats.evicted_cells > 0,
        "a 64 KiB octree evicted nothing"
    );
    same_frames("64 KiB octree", &scene, &reference, &small);
    let roomy = frame(&scene, &prog, PRUNE, w, h);
    assert_eq!(roomy.stats.evicted_cells, 0, "256 MiB is room enough here");
}

/// The octree over the view frustum (`--accel tiles`): along the camera's rays its cells'
/// programs give the scene's values, or bounds with their sign (far cells), alone and in
/// batches, and outside the frustum the world's octree answers.
#[test]
fn the_view_octree_gives_the_scene_s_values() {
    use zeno::accel::frustum::Frustum;
    use zeno::accel::grid::{BYTE_BUDGET, Grid, ViewFirst};
    let mut rng = SplitMix64::new(64);
    let (prog, centres) = blend_walk(&mut rng, 300, "polynomial", 0.02);
    let bound = prog.root().info.bound.expect("spheres are bounded");
    let mid = centres.iter().copied().sum::<DVec3>() / centres.len() as f64;
    let camera = zeno::scene::Camera {
        eye: mid + DVec3::new(0.4, 0.3, 1.2) * (3.0 * bound.radius),
        target: mid,
        up: DVec3::Y,
        // Narrow: the view holds part of the walk, the world's octree the rest.
        fov_y: Some(12.0),
    };
    let (w, h) = (64, 48);
    let f = Frustum::of(&camera, w as f64 / h as f64, Some(bound), 1e3).expect("a frustum");
    let view = Grid::for_view(&prog, f, BYTE_BUDGET);
    let world = Grid::new(&prog, (DVec3::ZERO, 1.0), 1.0, false);
    let both = ViewFirst {
        view: &view,
        rest: Some(&world),
    };
    let cam = RayCamera::new(&camera, w, h);
    let mut full = Evaluator::new(&prog);
    let mut ev = Evaluator::with_locate(&prog, Some(&both));
    let mut batched = Evaluator::with_locate(&prog, Some(&both));
    let (mut exact, mut bounds, mut outside) = (0, 0, 0);
    let mut many = Vec::new();
    for i in 0..20_000 {
        // Points near the walk seen through random pixels, and near the walk itself.
        let c = centres[i % centres.len()];
        let x = if i % 4 == 0 {
            c + DVec3::new(rng.signed(), rng.signed(), rng.signed()) * 0.05
        } else {
            let d = (c - cam.eye).normalize();
            let t = (c - cam.eye).length() + rng.signed() * 0.1;
            cam.eye + (d + DVec3::new(rng.signed(), rng.signed(), rng.signed()) * 0.01) * t
        };
        if !view.holds(x) {
            outside += 1;
        }
        let points = [x, x + DVec3::splat(0.01), x - DVec3::splat(0.01), c];
        batched.eval_many(&points, &mut many);
        for (k, &p) in points.iter().enumerate() {
            let a = full.eval(p);
            let tol = 1e-9 * (1.0 + a.abs());
            for b in [ev.eval(p), many[k]] {
                if (a - b).abs() <= tol {
                    exact += 1;
                } else {
                    assert!(
                        a * b > 0.0 && b.abs() <= a.abs() + tol,
                        "{b} at {p}, the scene's value {a}"
                    );
                    bounds += 1;
                }
            }
        }
    }
    assert!(view.bytes_held() > 0, "the view's cells were refined");
    assert!(
        world.bytes_held() > 0,
        "points beside the view refined the world's"
    );
    assert!(
        exact > 100_000 && outside >= 2_000,
        "{exact} exact, {bounds} bounds, {outside} outside the view"
    );
}

/// A tape (the octree cells' compact form of a program) evaluates as its program does, on
/// random trees of every node kind, on programs pruned from them and on every asset. The
/// fused spheres differ by rounding alone: |p − t| − s r against s (|R⁻¹ (p − t) / s| − r),
/// a few ulps of |p − t|.
#[test]
fn tapes_evaluate_as_their_programs_do() {
    use std::sync::Arc;
    use zeno::eval::tape::{Pool, Tape};
    let check = |what: &str, prog: &Program, tape: &Tape, x: DVec3| {
        let (a, colour) = Evaluator::new(prog).eval_color(x);
        let (b, tape_colour) = tape.run_color(x, &mut Vec::new(), &mut Vec::new(), &mut Vec::new());
        let tol = 1e-12 * (1.0 + a.abs() + x.length());
        assert!(
            (a - b).abs() <= tol || (a.is_nan() && b.is_nan()) || a == b,
            "{what}: tape {b} vs program {a} at {x}"
        );
        // Colours follow the values' comparisons, which rounding can flip only at a tie.
        if a.is_finite() {
            assert!(
                (colour - tape_colour).abs().max_element() < 1e-6,
                "{what}: tape colour {tape_colour} vs {colour} at {x}"
            );
        }
    };
    let mut rng = SplitMix64::new(63);
    for case in 0..300 {
        let root = random_tree(2 + case % 60, &mut rng, &mut Ids(1));
        let prog = compile(&root, 50.0);
        let pool = Arc::new(Pool::new(&prog));
        let whole: Vec<u32> = (0..prog.len() as u32).collect();
        let tape = Tape::new(&prog, &whole, &pool);
        assert_eq!(tape.nodes(), prog.len());
        for _ in 0..20 {
            let x = DVec3::new(rng.signed(), rng.signed(), rng.signed()) * 2.0;
            check(&format!("case {case}"), &prog, &tape, x);
        }
        let c = DVec3::new(rng.signed(), rng.signed(), rng.signed()) * 1.5;
        let r = rng.range(0.02, 1.0);
        let p = prune(&prog, c, r, false);
        let tape = Tape::new(&p.prog, &p.origin, &pool);
        for _ in 0..20 {
            let x = in_ball(&mut rng, c, r);
            check(&format!("case {case} pruned"), &p.prog, &tape, x);
        }
    }
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/scenes");
    for e in std::fs::read_dir(dir).unwrap() {
        let path = e.unwrap().path();
        let scene = load_file(&path).expect("asset loads");
        let prog = compile(&scene.root, scene.render.max_distance());
        let pool = Arc::new(Pool::new(&prog));
        let whole: Vec<u32> = (0..prog.len() as u32).collect();
        let tape = Tape::new(&prog, &whole, &pool);
        let (c, r) = prog
            .root()
            .info
            .bound
            .map_or((DVec3::ZERO, 5.0), |b| (b.center, 1.5 * b.radius));
        for _ in 0..200 {
            check(
                &path.display().to_string(),
                &prog,
                &tape,
                in_ball(&mut rng, c, r),
            );
        }
    }
}

/// Rays marched together (`march_batch`, whose bounds `eval_many` evaluates a tape's lanes
/// at a time) take exactly the steps each takes alone, on random trees of every node kind.
#[test]
fn batched_marches_equal_single_marches() {
    use zeno::eval::tape::Tape;
    use zeno::trace::march::{MarchParams, march, march_batch};
    let mut rng = SplitMix64::new(64);
    let mp = MarchParams {
        max_steps: 300,
        max_distance: 30.0,
        epsilon: 1e-3,
        pixel_angle: 1e-3,
        relax: 1.0,
    };
    for case in 0..120 {
        let root = random_tree(2 + case % 40, &mut rng, &mut Ids(1));
        let prog = compile(&root, 50.0);
        let tape = Tape::of(&prog);
        let eye = DVec3::new(rng.signed(), rng.signed(), 4.0 + rng.unit());
        let dirs: Vec<DVec3> = (0..13)
            .map(|_| (DVec3::new(rng.signed(), rng.signed(), 0.0) * 0.4 - eye).normalize())
            .collect();
        let mut single = Evaluator::new(&prog);
        let mut together = Evaluator::with_tape(&prog, None, &tape);
        let batch = march_batch(&mut together, eye, &dirs, &mp);
        for (d, b) in dirs.iter().zip(&batch) {
            let a = march(&mut single, eye, *d, &mp);
            assert_eq!(
                (a.outcome, a.steps, a.inside),
                (b.outcome, b.steps, b.inside),
                "case {case}"
            );
            // The tape's fused spheres round differently from the program's (a few ulps).
            assert!(
                (a.t - b.t).abs() <= 1e-9 * (1.0 + a.t),
                "case {case}: {} vs {}",
                a.t,
                b.t
            );
        }
        assert_eq!(single.take_counts(), together.take_counts(), "case {case}");
    }
}

/// The tree of bounding boxes (`accel::hierarchy`) finds a hard union's value: exactly the
/// program's (to the tapes' rounding) where the objects are exact, and elsewhere a value
/// between the program's and the distance: at least the program's, of the same sign, and
/// leaving a segment of its length free of the surface in every direction. Colours are the
/// program's.
#[test]
fn the_hierarchy_finds_the_union_value() {
    use zeno::accel::hierarchy::Hierarchy;
    use zeno::scene::{Node, NodeId, NodeKind};
    let mut rng = SplitMix64::new(1996);
    for case in 0..400 {
        let exact = case % 2 == 0;
        let root = if exact {
            let json = random_exact_union(&mut rng, 4 + case % 120);
            from_json_str(
                &format!(
                    r#"{{"format": "zeno-scene", "version": 1, "root": {json},
                    "camera": {{"eye": [0, 0, 5], "target": [0, 0, 0], "up": [0, 1, 0], "fov_y": 40}}}}"#
                ),
                "random.json",
            )
            .unwrap()
            .root
        } else {
            let children = (0..2 + case % 30)
                .map(|_| random_tree(1 + case % 12, &mut rng, &mut Ids(1)))
                .collect();
            Node::new(NodeId(0), NodeKind::Union { children })
        };
        let prog = compile(&root, 50.0);
        let Some(tree) = Hierarchy::of(&prog, 2) else {
            continue;
        };
        let mut full = Evaluator::new(&prog);
        let mut ev = Evaluator::new(&prog).with_union(Some(&tree));
        for _ in 0..200 {
            let x = DVec3::new(rng.signed(), rng.signed(), rng.signed()) * 3.0;
            let (d, colour) = ev.eval_color(x);
            assert_eq!(d, ev.eval(x), "case {case}: colour and value differ at {x}");
            let (f, full_colour) = full.eval_color(x);
            let tol = 1e-12 * (1.0 + f.abs() + x.length());
            if exact || f <= 0.0 {
                assert!((d - f).abs() <= tol, "case {case}: {d} against {f} at {x}");
                if (d - f).abs() == 0.0 {
                    assert!(
                        (colour - full_colour).abs().max_element() < 1e-6,
                        "case {case}: colour {colour} against {full_colour} at {x}"
                    );
                }
            } else {
                assert!(
                    d >= f - tol,
                    "case {case}: {d} below the program's {f} at {x}"
                );
            }
            assert_eq!(d > 0.0, f > 0.0, "case {case}: sign differs at {x}");
            if d > 0.0 && d.is_finite() {
                assert_free_segment(&mut full, &mut rng, x, d, case);
            }
        }
    }
}

/// The list march drops the objects whose bounding spheres a ray never enters (Hart Sect.
/// 2.5.1): a ray past every sphere ends after one step without evaluating anything, and rays
/// that graze a sphere within the convergence threshold, either side, end as the plain march
/// ends them.
#[test]
fn rays_past_every_bounding_sphere_leave_the_list_at_once() {
    use zeno::accel::objects::Objects;
    use zeno::trace::list_march::{ListFlags, ListMarch};
    use zeno::trace::{MarchParams, Outcome, march};
    let kids: Vec<String> = (0..9)
        .map(|i| {
            let (x, y) = ((i % 3) as f64 * 1.3 - 1.3, (i / 3) as f64 * 1.3 - 1.3);
            format!(
                r#"{{"type": "transform", "translate": [{x}, {y}, 0], "child": {{"type": "sphere", "radius": 0.5}}}}"#
            )
        })
        .collect();
    let scene = union_of(&kids, "[0, 0, 5]", "nine.json");
    let prog = compile(&scene.root, 100.0);
    let objects = Objects::of(&prog).expect("nine objects");
    let flags = ListFlags {
        bounds: true,
        ..Default::default()
    };
    let mut list = ListMarch::new(&objects, flags);
    let mut plain = Evaluator::new(&prog);
    let mp = MarchParams {
        max_steps: 512,
        max_distance: 40.0,
        epsilon: 1e-3,
        pixel_angle: 1e-3,
        relax: 1.0,
    };
    let eye = DVec3::new(0.0, 0.0, 20.0);
    // Between the spheres and outside them: no evaluation at all.
    for target in [DVec3::new(0.65, 0.65, 0.0), DVec3::new(3.0, -2.5, 0.0)] {
        let m = list
            .march(eye, (target - eye).normalize(), &mp)
            .expect("listed");
        assert_eq!((m.outcome, m.steps), (Outcome::Miss, 1), "toward {target}");
        assert_eq!(list.take_counts().1, 0, "no node evaluated toward {target}");
    }
    // Rays parallel to the axis at distance r + delta from a sphere's centre, |delta| up to
    // 0.06: inside and beyond the growth of the bounding spheres (a pixel's footprint at the
    // farthest distance, 0.04 here), both sides of the surface.
    let mut rng = SplitMix64::new(251);
    for case in 0..400 {
        let c = DVec3::new(
            (case % 3) as f64 * 1.3 - 1.3,
            (case / 3 % 3) as f64 * 1.3 - 1.3,
            0.0,
        );
        let a = rng.unit() * std::f64::consts::TAU;
        let delta = rng.signed() * 0.06;
        let origin = c + DVec3::new(a.cos(), a.sin(), 0.0) * (0.5 + delta) + DVec3::Z * 20.0;
        let dir = -DVec3::Z;
        let want = march(&mut plain, origin, dir, &mp);
        let got = list.march(origin, dir, &mp).expect("listed");
        assert_eq!(got.outcome, want.outcome, "case {case}: delta {delta}");
        if want.outcome == Outcome::Hit {
            // Both stop where the distance is under the threshold: along a grazing ray that
            // holds over a chord of half-length sqrt(2 r thr) around the closest point.
            let thr = mp.threshold(want.t.max(got.t));
            let chord = (2.0 * 0.5 * thr).sqrt() + thr;
            assert!(
                (got.t - want.t).abs() <= 2.0 * chord,
                "case {case}: {} vs {}",
                got.t,
                want.t
            );
        }
    }
}

/// Hard shadow rays through the object list (`ListMarch::blocked`: objects whose bounding
/// spheres the ray misses never enter, convex objects it leaves drop out) are blocked where
/// the plain shadow march (`shade::shadow`) is, on a ground plane with spheres and boxes
/// above it, from points on the plane and on the objects. They may differ only for rays that
/// pass within the threshold of the surface, where either march may or may not sample a
/// distance under it: a dense scan of the exact distance along the ray (spacing eps / 2, so
/// it overestimates the closest approach by at most eps / 4) finds such rays.
#[test]
fn hard_shadows_through_the_object_list_are_the_plain_march_s() {
    use zeno::accel::objects::Objects;
    use zeno::trace::list_march::{ListFlags, ListMarch};
    use zeno::trace::shade::shadow;
    let mut rng = SplitMix64::new(907);
    let (mut blocked, mut lit, mut grazing) = (0, 0, 0);
    for case in 0..30 {
        let kids: Vec<String> = (0..6)
            .map(|k| {
                let c = [rng.signed() * 2.0, rng.range(0.3, 1.5), rng.signed() * 2.0];
                let s = rng.range(0.2, 0.6);
                let prim = if k % 2 == 0 {
                    format!(r#"{{"type": "sphere", "radius": {s}}}"#)
                } else {
                    format!(
                        r#"{{"type": "box", "half_extents": [{s}, {}, {s}]}}"#,
                        s * 0.7
                    )
                };
                format!(
                    r#"{{"type": "transform", "translate": [{}, {}, {}], "child": {prim}}}"#,
                    c[0], c[1], c[2]
                )
            })
            .collect();
        let mut kids = kids;
        kids.insert(
            0,
            r#"{"type": "plane", "normal": [0, 1, 0], "offset": 0}"#.into(),
        );
        let scene = union_of(&kids, "[0, 2, 6]", "shadows.json");
        let prog = compile(&scene.root, 100.0);
        let objects = Objects::of(&prog).expect("seven objects");
        assert!(objects.convex_count() >= 1, "the plane is convex");
        let flags = ListFlags {
            bounds: true,
            triangle: true,
            convex: true,
        };
        let mut list = ListMarch::new(&objects, flags);
        let mut plain = Evaluator::new(&prog);
        let mut exact = Evaluator::new(&prog);
        let eps = 1e-3;
        for _ in 0..40 {
            // A point just above the plane or on an object, as shading offsets it, and a
            // light direction above the horizon.
            let on = DVec3::new(rng.signed() * 3.0, 0.0, rng.signed() * 3.0);
            let origin = on + DVec3::Y * 4.0 * eps;
            let to_light = DVec3::new(rng.signed(), rng.range(0.15, 1.0), rng.signed()).normalize();
            let max_t = 50.0;
            let want = shadow(&mut plain, origin, to_light, max_t, eps, 0.0, 4096) == 0.0;
            // Starting inside a solid (under an object standing on the plane), the shader
            // takes the plain march.
            let Some(got) = list.blocked(origin, to_light, max_t, eps, 4096) else {
                assert!(exact.eval(origin) < 0.0, "case {case}: not listed outside");
                continue;
            };
            if got == want {
                if want {
                    blocked += 1
                } else {
                    lit += 1
                }
                continue;
            }
            let mut t = 0.0f64;
            let mut closest = f64::INFINITY;
            while t < 12.0 {
                closest = closest.min(exact.eval(origin + to_light * t));
                t += eps / 2.0;
            }
            assert!(
                closest < 2.0 * eps,
                "case {case}: list {got}, plain {want}, closest approach {closest}"
            );
            grazing += 1;
        }
    }
    // Both outcomes exercised, and disagreements rare.
    assert!(blocked > 50 && lit > 50, "blocked {blocked}, lit {lit}");
    assert!(grazing * 50 <= blocked + lit, "{grazing} grazing rays");
}

/// The object list's normals and colours at the hits it shades are the scene's: central
/// differences over the objects that can be nearest within the spacing h of the point (an
/// object more than 2h above the nearest value cannot undercut it there, values being
/// 1-Lipschitz) take the same minimum at every sample, so the gradient agrees to rounding
/// over 2h; where one exact convex object remains, its analytic gradient differs from
/// central differences by their truncation error, at most about h²/ρ² for a surface whose
/// radius of curvature is at least ρ (spheres and boxes rounded by at least 0.1 here). The
/// colour is the first nearest object's, as a union picks it. A tube segment's capped value
/// is min(value, cap), or where exactness is not asked, a lower bound within its proven
/// chord error. A convex chain's own walk gives its program's value (to rounding) and its
/// gradient.
#[test]
fn the_object_list_s_normals_colours_and_capped_segments_are_the_scene_s() {
    use zeno::accel::objects::Objects;
    use zeno::eval::{gradient, sd_bezier_segment_bound};
    use zeno::trace::list_march::{ListFlags, ListMarch};
    let mut rng = SplitMix64::new(4242);
    let (mut analytic, mut sampled, mut capped, mut creases, mut loose) = (0, 0, 0, 0, 0);
    let mut chains = 0;
    for case in 0..12 {
        let mut kids = vec![
            r#"{"type": "plane", "normal": [0, 1, 0], "offset": 0, "color": [0.5, 0.5, 0.5]}"#
                .to_string(),
        ];
        for k in 0..4 {
            let c = [rng.signed() * 2.0, rng.range(0.3, 1.5), rng.signed() * 2.0];
            let s = rng.range(0.25, 0.6);
            let col = [rng.range(0.0, 1.0), rng.range(0.0, 1.0), k as f64 / 4.0];
            let prim = if k % 2 == 0 {
                format!(r#"{{"type": "sphere", "radius": {s}, "color": {col:?}}}"#)
            } else {
                format!(
                    r#"{{"type": "box", "half_extents": [{s}, {}, {s}], "rounding": 0.1, "color": {col:?}}}"#,
                    s * 0.8
                )
            };
            // Convex chains of every kind: similarities with scale, and offsets above and
            // below them.
            let prim = if k == 2 {
                format!(r#"{{"type": "offset", "distance": 0.05, "child": {prim}}}"#)
            } else {
                prim
            };
            let placed = format!(
                r#"{{"type": "transform", "translate": {c:?}, "rotate": [{}, {}, 0], "scale": {}, "child": {prim}}}"#,
                rng.range(0.0, 90.0),
                rng.range(0.0, 90.0),
                rng.range(0.7, 1.3)
            );
            kids.push(if k == 3 {
                format!(r#"{{"type": "offset", "distance": 0.03, "child": {placed}}}"#)
            } else {
                placed
            });
        }
        // A tube of three segments (one object each) and a smooth union (not exact: always
        // a candidate).
        let pts: Vec<[f64; 3]> = (0..10)
            .map(|i| {
                [
                    i as f64 * 0.4 - 2.0,
                    0.8 + rng.signed() * 0.4,
                    rng.signed() * 0.8,
                ]
            })
            .collect();
        kids.push(format!(
            r#"{{"type": "bezier_tube", "radius": 0.12, "points": {pts:?}, "color": [0.9, 0.7, 0.2]}}"#
        ));
        kids.push(format!(
            r#"{{"type": "blend", "radius": 0.3, "children": [
                {{"type": "transform", "translate": [{}, 1, 1], "child": {{"type": "sphere", "radius": 0.3, "color": [0, 1, 0]}}}},
                {{"type": "transform", "translate": [{}, 1.2, 1], "child": {{"type": "sphere", "radius": 0.25, "color": [0, 0, 1]}}}}]}}"#,
            rng.signed(),
            rng.signed()
        ));
        let scene = union_of(&kids, "[0, 2, 6]", "list.json");
        let prog = compile(&scene.root, 100.0);
        let objects = Objects::of(&prog).expect("objects");
        let segments: Vec<_> = objects
            .list
            .iter()
            .filter_map(|o| o.segment.clone())
            .collect();
        assert_eq!(
            segments.len(),
            3,
            "case {case}: one object per tube segment"
        );
        let flags = ListFlags {
            bounds: true,
            triangle: true,
            convex: true,
        };
        let mut list = ListMarch::new(&objects, flags);
        let mut ev = Evaluator::new(&prog);
        let h = 1e-4;
        let mut found = 0;
        while found < 300 {
            let p = DVec3::new(rng.signed() * 3.0, rng.range(0.0, 2.5), rng.signed() * 3.0);
            let d = ev.eval(p);
            if !(d > 0.0 && d < 0.02) {
                continue;
            }
            found += 1;
            // A convex chain's own walk: its program's value to rounding, and a vector
            // along the same gradient.
            for o in objects.list.iter().filter(|o| o.convex()) {
                let (v, g) = o.value_gradient(p).expect("a convex chain");
                let want = Evaluator::new(&o.prog).eval(p);
                assert!(
                    (v - want).abs() <= 1e-12 * (1.0 + want.abs()),
                    "case {case}: chain value {v} against {want}"
                );
                match (g.map(|g| g.normalize()), o.gradient(p)) {
                    (Some(a), Some(b)) => {
                        assert!(
                            (a - b).length() < 1e-14,
                            "case {case}: gradient {a} against {b}"
                        )
                    }
                    (a, b) => assert_eq!(a, b, "case {case}: chain gradient"),
                }
                chains += 1;
            }
            let want = gradient(&mut ev, p, h).normalize();
            let got = list.gradient(p, h).normalize();
            let err = (got - want).length();
            if err < 1e-9 {
                sampled += 1;
            } else {
                analytic += 1;
            }
            assert!(
                err < 1e-5,
                "case {case}: normal {got} against {want} at {p}"
            );
            // A wide spacing puts more points within 2h of a second object (a crease):
            // there the differences must see every object the scene's minimum sees.
            let wide = 0.01;
            let values: Vec<f64> = objects
                .list
                .iter()
                .map(|o| Evaluator::new(&o.prog).eval(p))
                .collect();
            let least = values.iter().copied().fold(f64::INFINITY, f64::min);
            let near: Vec<usize> = (0..values.len())
                .filter(|&k| values[k] <= least + 2.0 * wide)
                .collect();
            if !(near.len() == 1 && objects.list[near[0]].convex()) {
                let want = gradient(&mut ev, p, wide).normalize();
                let got = list.gradient(p, wide).normalize();
                assert!(
                    (got - want).length() < 1e-8,
                    "case {case}: normal {got} against {want} at {p} (spacing {wide})"
                );
                creases += usize::from(near.len() > 1);
            }
            let (_, colour) = ev.eval_color(p);
            assert_eq!(list.color(p), Some(colour), "case {case}: colour at {p}");
            // Capped segments: min(value, cap) for caps below and above the value.
            let (s, r) = &segments[found % 3];
            let tube = format!(
                r#"{{"type": "bezier_tube", "radius": {r}, "points": {:?}}}"#,
                s.p.map(|q| q.to_array())
            );
            let one = scene_of(&tube, "[0, 2, 6]", "segment.json");
            let one = compile(&one.root, 100.0);
            let exact = Evaluator::new(&one).eval(p);
            for cap in [
                exact - 0.05,
                exact * 0.5,
                exact + 1e-6,
                exact + 0.3,
                f64::INFINITY,
            ] {
                let want = exact.min(cap);
                let tol = 1e-12 * (1.0 + exact.abs());
                let below = sd_bezier_segment_bound(p, s, *r, cap, f64::INFINITY);
                assert!(
                    (below - want).abs() <= tol,
                    "case {case}: capped {below} against min({exact}, {cap})"
                );
                // With a threshold of exactness: min(value, cap) below it, else a lower
                // bound short of it by at most twice the chord error and an eighth.
                for exact_below in [exact * 0.5, exact - 1e-9, exact + 1e-9, exact * 2.0] {
                    let got = sd_bezier_segment_bound(p, s, *r, cap, exact_below);
                    if exact < exact_below {
                        assert!((got - want).abs() <= tol, "case {case}: {got} not exact");
                    } else {
                        // Short only where the value is at least 16 chord errors.
                        let short = 2.0 * s.chord_error;
                        assert!(
                            got <= want + tol
                                && got >= want - short - tol
                                && (got >= want - tol || exact >= 16.0 * s.chord_error),
                            "case {case}: bound {got} against {want} (chord error {})",
                            s.chord_error
                        );
                        loose += usize::from(got < want - tol);
                    }
                }
                capped += 1;
            }
        }
    }
    // Both routes of the gradient exercised.
    assert!(
        analytic > 100 && sampled > 100,
        "analytic {analytic}, sampled {sampled}"
    );
    assert!(creases > 30, "{creases} points near creases");
    assert!(chains > 1000, "{chains} convex chains");
    assert!(capped > 0 && loose > 0, "{loose} chord bounds of {capped}");
}
