//! Every node kind, with random valid parameters, is a signed distance bound after Lipschitz
//! normalisation (Hart Theorem 1): |f(x) − f(y)| <= |x − y| (1 + 1e-9) on 10^4 point pairs,
//! and the kinds that declare themselves exact return the distance to their surface outside
//! the solid.

use glam::DVec3;
use zeno::compile::{Op, Program, compile};
use zeno::eval::Evaluator;
use zeno::scene::all_types;
use zeno::scene::random::{Ids, random_node};
use zeno::util::SplitMix64;

const PAIRS_PER_KIND: usize = 10_000;
const INSTANCES: usize = 25;

/// A seed per kind (FNV-1a of its name), so each kind draws its own parameters.
fn seed_of(ty: &str) -> u64 {
    ty.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ b as u64).wrapping_mul(0x0100_0000_01b3)
    })
}

fn point(rng: &mut SplitMix64, scale: f64) -> DVec3 {
    DVec3::new(rng.signed(), rng.signed(), rng.signed()) * scale
}

/// A random instance of `ty` whose bound holds everywhere the test samples (instances that the
/// compiler warns about hold only on a domain the child leaves, and are drawn again).
fn instance(ty: &str, rng: &mut SplitMix64) -> Program {
    loop {
        let node = random_node(ty, rng, &mut Ids(0));
        let prog = compile(&node, 100.0);
        if prog.nodes.iter().all(|n| n.info.warning.is_none()) {
            return prog;
        }
    }
}

/// Points where a bend's extension is not Lipschitz (inside its inner circle, by design).
fn outside_domain(prog: &Program, p: DVec3) -> bool {
    prog.code.iter().any(|ins| match *ins.op {
        Op::Bend { k, r_in, .. } if k != 0.0 => {
            let rc = 1.0 / k.abs();
            let v = glam::DVec2::new(p.x, rc - k.signum() * p.y);
            v.length() < r_in + 0.5
        }
        _ => false,
    })
}

#[test]
fn every_kind_is_one_lipschitz_after_normalisation() {
    let mut failures = Vec::new();
    for ty in all_types() {
        let mut rng = SplitMix64::new(0x11b5 ^ seed_of(ty));
        let mut checked = 0;
        let mut worst: f64 = 0.0;
        for inst in 0..INSTANCES {
            let prog = instance(ty, &mut rng);
            let mut ev = Evaluator::new(&prog);
            let mut pairs = 0;
            while pairs < PAIRS_PER_KIND / INSTANCES {
                // Half the pairs close together (local slope), half far apart.
                let x = point(&mut rng, 2.5);
                let y = if pairs % 2 == 0 {
                    x + point(&mut rng, 0.05)
                } else {
                    point(&mut rng, 2.5)
                };
                if outside_domain(&prog, x) || outside_domain(&prog, y) {
                    continue;
                }
                pairs += 1;
                let (fx, fy) = (ev.eval(x), ev.eval(y));
                assert!(fx.is_finite() && fy.is_finite(), "{ty}: non-finite value");
                let ratio = (fx - fy).abs() / (x - y).length();
                worst = worst.max(ratio);
                if ratio > 1.0 + 1e-9 {
                    failures.push(format!(
                        "{ty} (instance {inst}): |f(x) - f(y)| / |x - y| = {ratio} at x = {x}, y = {y}"
                    ));
                }
            }
            checked += pairs;
        }
        assert!(checked >= PAIRS_PER_KIND, "{ty}: only {checked} pairs");
        eprintln!("{ty:<14} worst slope {worst:.6}");
    }
    assert!(
        failures.is_empty(),
        "{}",
        failures[..failures.len().min(20)].join("\n")
    );
}

/// Numerical gradient of the root (central differences, h small against the shapes).
fn gradient(ev: &mut Evaluator, p: DVec3) -> DVec3 {
    zeno::eval::gradient(ev, p, 1e-6)
}

/// Projects `p` onto the zero set by Newton steps along the gradient.
fn project(ev: &mut Evaluator, mut p: DVec3) -> Option<DVec3> {
    for _ in 0..50 {
        let f = ev.eval(p);
        if f.abs() < 1e-12 {
            return Some(p);
        }
        let g = gradient(ev, p);
        if g.length_squared() < 1e-12 {
            return None;
        }
        p -= g * (f / g.length_squared());
    }
    None
}

#[test]
fn exact_kinds_return_the_distance_to_their_surface() {
    let mut tested = Vec::new();
    for ty in all_types() {
        let mut rng = SplitMix64::new(0xe8ac7 ^ seed_of(ty));
        for _ in 0..6 {
            let prog = instance(ty, &mut rng);
            if !prog.root().info.exact {
                continue;
            }
            tested.push(ty);
            let mut ev = Evaluator::new(&prog);
            // A dense sample of the surface: random points projected onto it.
            let mut surface = Vec::new();
            while surface.len() < 6000 {
                if let Some(s) = project(&mut ev, point(&mut rng, 2.0)) {
                    surface.push(s);
                }
            }
            let mut outside = 0;
            while outside < 300 {
                let x = point(&mut rng, 2.0);
                let f = ev.eval(x);
                // `exact` promises the distance outside the solid (a bound inside).
                if f <= 0.0 {
                    continue;
                }
                outside += 1;
                // (a) The foot point x − f ∇f lies on the surface at distance |f|: dist <= |f|.
                let g = gradient(&mut ev, x);
                if (g.length() - 1.0).abs() > 1e-4 {
                    // On a medial axis or crease the gradient is undefined; skip such points.
                    continue;
                }
                let foot = x - g.normalize() * f;
                let on_surface = ev.eval(foot).abs();
                assert!(
                    on_surface < 1e-6 * (1.0 + f.abs()),
                    "{ty}: foot point of {x} is {on_surface} off the surface"
                );
                // (b) No sampled surface point is nearer than |f|: |f| <= dist.
                let nearest = surface
                    .iter()
                    .map(|s| (*s - x).length())
                    .fold(f64::INFINITY, f64::min);
                assert!(
                    f.abs() <= nearest + 1e-9,
                    "{ty}: |f| = {} exceeds the distance {nearest} to a surface sample",
                    f.abs()
                );
            }
        }
    }
    for ty in [
        "sphere",
        "plane",
        "box",
        "cylinder",
        "cone",
        "torus",
        "capsule",
        "bezier_tube",
    ] {
        assert!(tested.contains(&ty), "{ty} was never tested as exact");
    }
}

/// Chains and trees of polynomial smooth unions of spheres: wherever a point lies outside
/// a blend's `core` sphere, its value is at least the distance to the core minus the `gap`
/// (`compile::lower::poly_union_gap`'s argument), so the surface lies inside `bound`.
#[test]
fn smooth_union_chains_stay_inside_their_bounds() {
    let mut rng = SplitMix64::new(41);
    for case in 0..30 {
        let k = rng.range(0.02, 0.4);
        let n = 2 + case * 5;
        // Spheres along a random walk (the molecule's chain is spatially ordered), blended
        // as a chain, or, every third case, as a balanced tree.
        let mut c = DVec3::ZERO;
        let mut leaves: Vec<String> = Vec::new();
        for _ in 0..n {
            c += point(&mut rng, 0.15);
            leaves.push(format!(
                r#"{{"type": "transform", "translate": [{}, {}, {}], "child": {{"type": "sphere", "radius": {}}}}}"#,
                c.x,
                c.y,
                c.z,
                rng.range(0.02, 0.12)
            ));
        }
        let blend = |a: &str, b: &str| {
            format!(
                r#"{{"type": "blend", "mode": "polynomial", "op": "union", "radius": {k}, "children": [{a}, {b}]}}"#
            )
        };
        let text = if case % 3 == 2 {
            let mut level = leaves;
            while level.len() > 1 {
                level = level
                    .chunks(2)
                    .map(|p| {
                        if p.len() == 2 {
                            blend(&p[0], &p[1])
                        } else {
                            p[0].clone()
                        }
                    })
                    .collect();
            }
            level.remove(0)
        } else {
            leaves
                .iter()
                .skip(1)
                .fold(leaves[0].clone(), |acc, l| blend(&acc, l))
        };
        let doc = format!(
            r#"{{"format": "zeno-scene", "version": 1, "camera": {{"eye": [0, 0, 5], "target": [0, 0, 0], "up": [0, 1, 0], "fov_y": 40}}, "root": {text}}}"#
        );
        let scene = zeno::scene::from_json_str(&doc, "chain.json").expect("valid scene");
        let prog = compile(&scene.root, 100.0);
        let info = &prog.root().info;
        let (core, bound) = (info.core.unwrap(), info.bound.unwrap());
        let mut ev = Evaluator::new(&prog);
        for _ in 0..2000 {
            let dir = point(&mut rng, 1.0).normalize_or_zero();
            let p = bound.center + dir * bound.radius * rng.range(0.5, 3.0);
            let v = ev.eval(p);
            let d = core.distance(p);
            assert!(
                v >= d - info.gap - 1e-12,
                "case {case}: value {v} below {d} − gap {} at {p}",
                info.gap
            );
            if bound.distance(p) > 0.0 {
                assert!(v > 0.0, "case {case}: surface outside the bound at {p}");
            }
        }
    }
}
