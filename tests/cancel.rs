//! Renders can be cancelled from code: before they start, and from another thread midway.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use zeno::compile::compile;
use zeno::scene::load_file;
use zeno::trace::{AaMode, Cancelled, RenderOptions, render};

fn scene() -> zeno::scene::Scene {
    let dir = env!("CARGO_MANIFEST_DIR");
    load_file(std::path::Path::new(&format!(
        "{dir}/assets/scenes/rock.json"
    )))
    .unwrap()
}

#[test]
fn a_cancelled_render_returns_cancelled() {
    let scene = scene();
    let prog = compile(&scene.root, 100.0);
    let opts = RenderOptions::from_scene(&scene);
    let cancel = AtomicBool::new(true);
    assert_eq!(
        render(&scene, &prog, &opts, &cancel).unwrap_err(),
        Cancelled
    );
}

#[test]
fn cancelling_midway_stops_the_render_early() {
    let scene = scene();
    let prog = compile(&scene.root, 100.0);
    let mut opts = RenderOptions::from_scene(&scene);
    // Several seconds of work when not cancelled.
    opts.width = 1280;
    opts.height = 960;
    opts.aa = AaMode::Supersample(2);
    let cancel = AtomicBool::new(false);
    let start = Instant::now();
    let result = std::thread::scope(|s| {
        s.spawn(|| {
            std::thread::sleep(Duration::from_millis(100));
            cancel.store(true, Ordering::Relaxed);
        });
        render(&scene, &prog, &opts, &cancel)
    });
    assert_eq!(result.unwrap_err(), Cancelled);
    // Bands already started finish; the rest are skipped. Uncancelled, this render takes
    // about 140 s on a 2-core machine (4x the pixels of rock at 640x480, 7 s, times 5 rays a
    // pixel); a bound far below that and far above one band's work cannot flake.
    assert!(
        start.elapsed() < Duration::from_secs(60),
        "took {:?}",
        start.elapsed()
    );
}
