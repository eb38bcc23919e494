//! Hostile input: a fixed number of structured mutations of valid documents (values swapped
//! for extremes and wrong types, fields dropped or duplicated, subtrees nested and repeated),
//! each parsed, validated, compiled, evaluated and traced. Nothing may panic; a document is
//! either refused with errors that name a path or accepted and evaluates without NaN.
//! (cargo-fuzz needs a nightly toolchain; this harness runs in CI with the stable one.)

use glam::DVec3;
use serde_json::{Value, json};
use std::sync::atomic::AtomicBool;
use zeno::compile::compile;
use zeno::eval::Evaluator;
use zeno::scene::{from_json_str, to_json_value};
use zeno::trace::{RenderOptions, render};
use zeno::util::SplitMix64;

const ITERATIONS: usize = 20_000;

fn extreme(rng: &mut SplitMix64) -> Value {
    let choices = [
        json!(0),
        json!(-1),
        json!(1e-300),
        json!(1e300),
        json!(-1e300),
        json!(1e-12),
        json!(4096),
        json!(1.5),
        json!(i64::MAX),
        json!(u64::MAX),
        json!("x"),
        json!(null),
        json!(true),
        json!([]),
        json!({}),
        json!([0, 0, 0]),
        json!([1e300, -1e300, 0]),
        json!({"type": "sphere", "radius": 1}),
    ];
    choices[(rng.next_u64() % choices.len() as u64) as usize].clone()
}

/// Applies one random mutation somewhere in `v`.
fn mutate(v: &mut Value, rng: &mut SplitMix64, depth: usize) {
    match v {
        Value::Object(m) if !m.is_empty() => {
            let keys: Vec<String> = m.keys().cloned().collect();
            let key = &keys[(rng.next_u64() % keys.len() as u64) as usize];
            match rng.next_u64() % 6 {
                0 => {
                    m.remove(key);
                }
                1 => {
                    m.insert(key.clone(), extreme(rng));
                }
                2 if depth < 40 => {
                    // Nest the whole object one level deeper under a deformation.
                    let inner = Value::Object(m.clone());
                    m.clear();
                    m.insert("type".into(), json!("twist"));
                    m.insert("rate".into(), json!(rng.range(-720.0, 720.0)));
                    m.insert("bound_radius".into(), json!(rng.range(1e-6, 10.0)));
                    m.insert("child".into(), inner);
                }
                _ => {
                    if let Some(child) = m.get_mut(key) {
                        mutate(child, rng, depth + 1);
                    }
                }
            }
        }
        Value::Array(a) if !a.is_empty() => {
            let i = (rng.next_u64() % a.len() as u64) as usize;
            match rng.next_u64() % 5 {
                0 => {
                    a.remove(i);
                }
                1 => {
                    let copy = a[i].clone();
                    a.push(copy);
                }
                2 => a[i] = extreme(rng),
                _ => mutate(&mut a[i], rng, depth + 1),
            }
        }
        Value::Number(_) => {
            *v = match rng.next_u64() % 3 {
                0 => extreme(rng),
                1 => json!(rng.range(-1e3, 1e3)),
                _ => json!(rng.range(1e-3, 3.0)),
            }
        }
        _ => *v = extreme(rng),
    }
}

fn seeds() -> Vec<Value> {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/scenes");
    let mut out: Vec<Value> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| serde_json::from_slice(&std::fs::read(e.unwrap().path()).unwrap()).unwrap())
        .collect();
    let mut rng = SplitMix64::new(5);
    for ty in zeno::scene::all_types() {
        let mut s = zeno::scene::default_scene();
        s.root = zeno::scene::random::random_node(ty, &mut rng, &mut zeno::scene::random::Ids(0));
        out.push(to_json_value(&s));
    }
    out
}

#[test]
fn mutated_documents_never_panic_and_never_evaluate_to_nan() {
    let seeds = seeds();
    let mut rng = SplitMix64::new(0xf022);
    let (mut accepted, mut refused) = (0, 0);
    for it in 0..ITERATIONS {
        let mut doc = seeds[it % seeds.len()].clone();
        for _ in 0..1 + rng.next_u64() % 4 {
            mutate(&mut doc, &mut rng, 0);
        }
        let text = doc.to_string();
        let outcome = std::panic::catch_unwind(|| match from_json_str(&text, "fuzz.json") {
            Err(e) => {
                assert!(!e.errors.is_empty());
                for err in &e.errors {
                    assert!(!err.path.is_empty() && !err.rule.is_empty());
                }
                false
            }
            Ok(scene) => {
                let prog = compile(&scene.root, scene.render.max_distance());
                let mut ev = Evaluator::new(&prog);
                let mut prng = SplitMix64::new(it as u64);
                for _ in 0..16 {
                    let p = DVec3::new(prng.signed(), prng.signed(), prng.signed()) * 3.0;
                    let v = ev.eval(p);
                    assert!(!v.is_nan(), "NaN at {p}");
                }
                let mut opts = RenderOptions::from_scene(&scene);
                opts.width = 4;
                opts.height = 3;
                opts.max_steps = opts.max_steps.min(256);
                opts.threads = Some(1);
                let f = render(&scene, &prog, &opts, &AtomicBool::new(false)).unwrap();
                assert!(f.depth.iter().all(|d| !d.is_nan()));
                true
            }
        });
        match outcome {
            Ok(true) => accepted += 1,
            Ok(false) => refused += 1,
            Err(_) => panic!("iteration {it} panicked on:\n{text}"),
        }
    }
    eprintln!("{accepted} accepted, {refused} refused");
    // Both outcomes must be exercised, or the harness tests nothing.
    assert!(accepted > ITERATIONS / 20 && refused > ITERATIONS / 20);
}
