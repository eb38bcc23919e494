//! Editor latency on the preview the editor drives: from an edit in the document (value or
//! structure) through re-validation, compilation, upload and (for structure) a new pipeline,
//! to the first presented frame and to a complete 1/8-resolution frame, at 1280x720 with the
//! editor's 25 ms frame budget.
//! Run: `cargo bench --bench editor [-- SCENE.json]` (Mesa's shader cache on, as users have it;
//! with `MESA_SHADER_CACHE_DISABLE=true` lavapipe was ~15x slower per dispatch here)
//! (the default scene without an argument).

use std::time::{Duration, Instant};
use zeno::compile::compile;
use zeno::gpu::{GpuContext, PresentMode, Renderer, SceneUpload};
use zeno::ui::document::Document;

const BUDGET: Duration = Duration::from_millis(25);

/// Applies the document's current scene and runs frames until the 1/8 level is complete:
/// (ms until the upload is applied, ms to the first presented frame, ms to the complete
/// coarse frame, shader build ms).
fn refresh(r: &mut Renderer, doc: &Document, start: Instant) -> [f64; 4] {
    let scene = doc.scene();
    let prog = compile(&scene.root, scene.render.max_distance());
    let report = r.set_scene(&SceneUpload::new(scene, &prog));
    assert!(report.error.is_none(), "{:?}", report.error);
    let applied = start.elapsed().as_secs_f64() * 1e3;
    let mut first = None;
    loop {
        let p = r.step(BUDGET, PresentMode::Shaded, 1.0);
        let ms = start.elapsed().as_secs_f64() * 1e3;
        first.get_or_insert(ms);
        if p.level >= 1 {
            return [applied, first.unwrap_or(ms), ms, report.build_ms];
        }
    }
}

fn row(what: &str, t: [f64; 4]) {
    println!(
        "{what:<12} {:>10.1} {:>14.1} {:>16.1} {:>10.1}",
        t[0], t[1], t[2], t[3]
    );
}

fn main() {
    let path = std::env::args().skip(1).find(|a| !a.starts_with('-'));
    let ctx = match GpuContext::headless() {
        Ok(c) => c,
        Err(e) => {
            println!("no GPU adapter: {e}");
            return;
        }
    };
    println!("adapter: {}", ctx.describe());
    let mut doc = match &path {
        Some(p) => Document::open(std::path::Path::new(p)).expect("scene"),
        None => Document::new(zeno::scene::default_scene()),
    };
    let mut r = Renderer::new(&ctx);
    r.set_size(1280, 720);
    let t = refresh(&mut r, &doc, Instant::now());
    println!(
        "open: 1/8 frame after {:.1} ms (shader build {:.1} ms)",
        t[2], t[3]
    );
    println!(
        "{:<12} {:>10} {:>14} {:>16} {:>10}",
        "edit", "applied ms", "first frame ms", "1/8 complete ms", "build ms"
    );
    let t = Instant::now();
    for _ in 0..10 {
        r.present(PresentMode::Shaded, 1.0);
    }
    println!("present pass: {:.1} ms", t.elapsed().as_secs_f64() * 1e2);
    // Value edits: a number field of the first node that has one.
    let target = doc
        .paths()
        .into_iter()
        .find_map(|p| {
            let n = doc.node(&p)?.as_object()?;
            let f = n.iter().find(|(_, v)| v.is_f64() || v.is_i64())?.0.clone();
            Some((p, f))
        })
        .expect("a numeric field");
    for i in 0..5 {
        let start = Instant::now();
        let v = doc.node(&target.0).unwrap()[&target.1].as_f64().unwrap();
        let next = serde_json::json!(v * if i % 2 == 0 { 1.01 } else { 1.0 / 1.01 });
        doc.set_field(&target.0, &target.1, Some(next), None);
        row("value", refresh(&mut r, &doc, start));
    }
    // Structural edits: each adds a node of a kind the scene had not combined this way, so
    // each needs a new pipeline.
    for kind in ["torus", "capsule", "cone", "ellipsoid", "cylinder"] {
        let start = Instant::now();
        doc.add(&[], kind).expect("add");
        row(&format!("+{kind}"), refresh(&mut r, &doc, start));
    }
}
