//! The editor's re-validation after an edit: the document's JSON value parsed as it is
//! (`scene::from_json_value`, what `Document` does) against the text round trip it replaced
//! (`to_string` then `from_json_str`). Medians of 15 runs per scene, in one process.
//! Run: `cargo bench --bench document [SCENE.json ...]` (default: the assets).

use std::time::Instant;
use zeno::scene::{self, ASSET_SCENES};

fn median_ms(mut f: impl FnMut()) -> f64 {
    let mut t: Vec<f64> = (0..15)
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[t.len() / 2]
}

fn main() {
    stacker::grow(256 << 20, run);
}

fn run() {
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| a != "--bench")
        .collect();
    let scenes: Vec<(String, String)> = if args.is_empty() {
        ASSET_SCENES
            .iter()
            .map(|(n, j)| (n.to_string(), j.to_string()))
            .collect()
    } else {
        args.iter()
            .map(|p| {
                (
                    p.clone(),
                    std::fs::read_to_string(p).expect("readable scene"),
                )
            })
            .collect()
    };
    println!(
        "{:<28} {:>8} {:>12} {:>12} {:>7}",
        "scene", "nodes", "text ms", "value ms", "ratio"
    );
    for (name, json) in scenes {
        // Deep documents (the molecule nests 1,000 blends): read through the parser, which
        // allows any depth, and work on a large stack.
        let value = match scene::from_json_str(&json, &name) {
            Ok(s) => stacker::grow(256 << 20, || scene::to_json_value(&s)),
            Err(e) => {
                println!("{e}");
                continue;
            }
        };
        let nodes = match scene::from_json_value(&value, &name) {
            Ok(s) => s.root.count(),
            Err(e) => {
                println!("{e}");
                continue;
            }
        };
        let text = median_ms(|| {
            let t = value.to_string();
            std::hint::black_box(scene::from_json_str(&t, &name).is_ok());
        });
        let direct = median_ms(|| {
            std::hint::black_box(scene::from_json_value(&value, &name).is_ok());
        });
        println!(
            "{:<28} {:>8} {:>12.3} {:>12.3} {:>7.2}",
            name,
            nodes,
            text,
            direct,
            text / direct
        );
    }
}
