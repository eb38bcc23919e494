//! Evaluation cost per node kind: ns per f64 evaluation of a program made of one node of each
//! kind (operations over random primitive children), at random points near the surface.
//! Run: `cargo bench --bench eval`.

use std::hint::black_box;
use std::time::Instant;
use zeno::compile::compile;
use zeno::eval::Evaluator;
use zeno::scene::all_types;
use zeno::scene::random::{Ids, random_node};
use zeno::util::SplitMix64;

fn main() {
    let n = 200_000;
    println!(
        "{:<14} {:>6} {:>10} {:>12}",
        "kind", "nodes", "ns/eval", "ns/node"
    );
    for ty in all_types() {
        let mut rng = SplitMix64::new(42);
        let node = random_node(ty, &mut rng, &mut Ids(0));
        let prog = compile(&node, 100.0);
        let mut ev = Evaluator::new(&prog);
        let pts: Vec<_> = (0..1024)
            .map(|_| glam::DVec3::new(rng.signed(), rng.signed(), rng.signed()) * 1.5)
            .collect();
        // Warm up, then time.
        for p in &pts {
            black_box(ev.eval(*p));
        }
        let t = Instant::now();
        let mut acc = 0.0;
        for i in 0..n {
            acc += ev.eval(pts[i & 1023]);
        }
        black_box(acc);
        let ns = t.elapsed().as_secs_f64() * 1e9 / n as f64;
        println!(
            "{:<14} {:>6} {:>10.1} {:>12.1}",
            ty,
            prog.nodes.len(),
            ns,
            ns / prog.nodes.len() as f64
        );
    }
}
