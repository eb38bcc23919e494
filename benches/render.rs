//! Every asset scene rendered by the CPU reference tracer at 640x480 (shadows on): seconds,
//! rays per second, mean steps and distance evaluations per pixel.
//! Run: `cargo bench --bench render [-- SCENE_NAME ...]`.

use std::sync::atomic::AtomicBool;
use zeno::compile::compile;
use zeno::scene::load_file;
use zeno::trace::{RenderOptions, render};

fn main() {
    let filter: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with('-'))
        .collect();
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/scenes");
    let mut paths: Vec<_> = std::fs::read_dir(dir)
        .expect("assets/scenes")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "json"))
        .collect();
    paths.sort();
    println!(
        "{:<20} {:>6} {:>9} {:>12} {:>10} {:>12} {:>8}",
        "scene", "nodes", "seconds", "rays/s", "mean steps", "evals/pixel", "hits"
    );
    for path in paths {
        let name = path.file_stem().unwrap().to_string_lossy().into_owned();
        if !filter.is_empty() && !filter.iter().any(|f| name.contains(f.as_str())) {
            continue;
        }
        let scene = load_file(&path).expect("asset scene");
        let mut opts = RenderOptions::from_scene(&scene);
        opts.width = 640;
        opts.height = 480;
        let prog = compile(&scene.root, opts.max_distance);
        // Best of two runs: the first also warms caches and the thread pool.
        let mut best: Option<zeno::trace::RenderStats> = None;
        for _ in 0..2 {
            let f = render(&scene, &prog, &opts, &AtomicBool::new(false)).expect("render");
            if best.as_ref().is_none_or(|b| f.stats.seconds < b.seconds) {
                best = Some(f.stats);
            }
        }
        let s = best.expect("two runs");
        println!(
            "{:<20} {:>6} {:>9.3} {:>12.0} {:>10.1} {:>12.1} {:>8.3}",
            name,
            prog.nodes.len(),
            s.seconds,
            s.primary_rays as f64 / s.seconds,
            s.mean_steps,
            s.distance_evaluations as f64 / s.primary_rays as f64,
            s.hit_fraction
        );
    }
}
