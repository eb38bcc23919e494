//! The preview renderer's memory stays bounded while it refines: resident memory after many
//! accumulation passes stays within a small margin of what it was early on. In a file of its
//! own, so that no other test shares (and disturbs) the process's memory figures.

use zeno::compile::compile;
use zeno::gpu::{GpuContext, Renderer, SceneUpload};
use zeno::scene::Scene;

/// Resident set size of this process in bytes (Linux `/proc/self/status`).
fn rss() -> u64 {
    let s = std::fs::read_to_string("/proc/self/status").expect("/proc/self/status");
    s.lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
        .expect("VmRSS")
        * 1024
}

fn asset(name: &str) -> Scene {
    zeno::scene::asset_scene(name).expect("built-in asset")
}

/// 256 accumulation passes of `scene` at 96 x 72 (one submission per tile, as the editor);
/// the RSS after the last is within 50 MB of the RSS after the 8th (a leak of a few
/// hundred kB per pass, as before, grows 60 MB and more over the passes between).
fn bounded(ctx: &GpuContext, name: &str) {
    let scene = asset(name);
    let prog = compile(&scene.root, scene.render.max_distance());
    let mut r = Renderer::new(ctx);
    let report = r.set_scene(&SceneUpload::new(&scene, &prog));
    assert!(report.error.is_none(), "{name}: {:?}", report.error);
    r.set_size(96, 72);
    for b in zeno::gpu::LEVEL_BLOCKS {
        r.render_pass(b);
    }
    let mut after_8th = 0;
    for pass in 1..=256 {
        r.accumulate(1);
        if pass == 8 {
            after_8th = rss();
        }
    }
    let last = rss();
    let grew = last as i64 - after_8th as i64;
    eprintln!(
        "{name}: RSS {} MB after the 8th pass, {} MB after the 256th",
        after_8th >> 20,
        last >> 20
    );
    assert!(
        grew < 50 << 20,
        "{name}: resident memory grew {} MB between the 8th and the 256th pass",
        grew >> 20
    );
}

#[test]
fn accumulation_keeps_memory_bounded() {
    let ctx = match GpuContext::headless() {
        Ok(c) => c,
        Err(e) => {
            assert!(
                std::env::var_os("CI").is_none(),
                "CI must provide a GPU adapter (Mesa lavapipe): {e}"
            );
            eprintln!("skipping GPU test: {e}");
            return;
        }
    };
    for name in ["tori-blend", "default"] {
        bounded(&ctx, name);
    }
    // In the same test: tests run in parallel threads and would share the process's memory.
    value_edits(&ctx);
}

/// 1,000 value edits (a blend radius and a torus radius, as a slider drag makes them), each
/// uploaded and rendered at the coarsest level: memory after the last is within 50 MB of
/// memory after the 100th (a driver that compiled a variant per value set would grow).
fn value_edits(ctx: &GpuContext) {
    let mut doc = zeno::document::Document::new(asset("tori-blend"));
    let mut r = Renderer::new(ctx);
    r.set_size(96, 72);
    let blend = vec![zeno::document::Step::Children(0)];
    let mut after_100th = 0;
    for i in 1..=1000 {
        let radius = 0.3 + 0.2 * ((i as f64) * 0.01).sin().abs();
        doc.set_field(&blend, "radius", Some(serde_json::json!(radius)), None);
        let scene = doc.scene();
        let prog = compile(&scene.root, scene.render.max_distance());
        let report = r.set_scene(&SceneUpload::new(scene, &prog));
        assert!(report.error.is_none(), "{:?}", report.error);
        r.render_pass(8);
        if i == 100 {
            after_100th = rss();
        }
    }
    let last = rss();
    eprintln!(
        "value edits: RSS {} MB after 100, {} MB after 1,000",
        after_100th >> 20,
        last >> 20
    );
    assert!(
        (last as i64 - after_100th as i64) < 50 << 20,
        "resident memory grew {} MB over 900 value edits",
        (last as i64 - after_100th as i64) >> 20
    );
}
