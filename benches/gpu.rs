//! The wgpu preview on every asset scene at 1280x720: shader generation, validation and
//! pipeline creation, the first dispatch (drivers such as lavapipe compile lazily), and the
//! wall time of each progressive level once warm.
//! Run: `cargo bench --bench gpu [-- SCENE_NAME ...]` (the logo's Bezier tube takes minutes).

use std::time::Instant;
use zeno::compile::compile;
use zeno::gpu::{GpuContext, LEVEL_BLOCKS, Renderer, SceneUpload};
use zeno::scene::load_file;

fn main() {
    let filter: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with('-'))
        .collect();
    let ctx = match GpuContext::headless() {
        Ok(c) => c,
        Err(e) => {
            println!("no GPU adapter: {e}");
            return;
        }
    };
    println!("adapter: {}", ctx.describe());
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/scenes");
    let mut paths: Vec<_> = std::fs::read_dir(dir)
        .expect("assets/scenes")
        .map(|e| e.expect("entry").path())
        .collect();
    paths.sort();
    println!(
        "{:<18} {:>7} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}",
        "scene",
        "gen ms",
        "build ms",
        "first ms",
        "1/8 ms",
        "1/4 ms",
        "1/2 ms",
        "full ms",
        "params"
    );
    for path in paths {
        let name = path.file_stem().unwrap().to_string_lossy().into_owned();
        let wanted = if filter.is_empty() {
            name != "logo"
        } else {
            filter.iter().any(|f| name.contains(f.as_str()))
        };
        if !wanted {
            continue;
        }
        let scene = load_file(&path).expect("asset");
        let mut r = Renderer::new(&ctx);
        let t = Instant::now();
        let prog = compile(&scene.root, scene.render.max_distance());
        let up = SceneUpload::new(&scene, &prog);
        let gen_ms = t.elapsed().as_secs_f64() * 1e3;
        let report = r.set_scene(&up);
        assert!(report.error.is_none(), "{name}: {:?}", report.error);
        r.set_size(1280, 720);
        let first = r.render_pass(LEVEL_BLOCKS[0]);
        let levels: Vec<f64> = LEVEL_BLOCKS.iter().map(|&b| r.render_pass(b)).collect();
        println!(
            "{:<18} {:>7.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9}",
            name,
            gen_ms,
            report.build_ms,
            first,
            levels[0],
            levels[1],
            levels[2],
            levels[3],
            if up.shader.uniform_params {
                format!("{} u", up.params.len())
            } else {
                format!("{} s", up.params.len())
            }
        );
    }
}
