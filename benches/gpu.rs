//! The wgpu preview on every asset scene at 1280x720: shader generation, validation and
//! pipeline creation, the first dispatch (drivers such as lavapipe compile lazily), and the
//! wall time of each progressive level once warm.
//! Run: `cargo bench --bench gpu [-- SCENE_NAME ...]` (the logo's Bezier tube takes minutes).
//! `cargo bench --bench gpu -- --code` compares straight-line and looped code on unions of
//! N spheres instead (run with `MESA_SHADER_CACHE_DISABLE=true` for cold compiles).
//! `cargo bench --bench gpu -- --scale [WxH]` compares straight, looped and pruned code on
//! unions of N spheres (17 to 20,001 nodes) and the peer scenes of `../shared/bench`
//! (default 160x120): build ms (generation, pruning,
//! pipeline), first frame ms (the coarse level with the driver's lazy compile), full frame
//! ms, mean primary evaluations and the node evaluations one costs (the pruned grid's mean
//! over cells; looped: its events).

use std::time::Instant;
use zeno::compile::compile;
use zeno::compile::wgsl::{self, Code};
use zeno::gpu::{GpuContext, LEVEL_BLOCKS, Renderer, SceneUpload};
use zeno::scene::{from_json_str, load_file};

/// A union of `n` spheres on a grid, seen from above.
fn spheres(n: usize) -> zeno::scene::Scene {
    let side = (n as f64).sqrt().ceil() as usize;
    let kids: Vec<String> = (0..n)
        .map(|i| {
            let (x, z) = ((i % side) as f64 - side as f64 / 2.0, (i / side) as f64 - side as f64 / 2.0);
            format!(r#"{{"type": "transform", "translate": [{x}, 0, {z}], "child": {{"type": "sphere", "radius": 0.4}}}}"#)
        })
        .collect();
    let s = side as f64;
    let doc = format!(
        r#"{{"format": "zeno-scene", "version": 1,
            "camera": {{"eye": [0, {}, {}], "target": [0, 0, 0], "up": [0, 1, 0], "fov_y": 50}},
            "lights": [{{"type": "directional", "direction": [-0.4, -1, -0.3]}}],
            "root": {{"type": "union", "children": [{}]}}}}"#,
        s * 0.8,
        s * 0.9,
        kids.join(",")
    );
    from_json_str(&doc, "spheres").expect("generated scene")
}

fn compare_codes(ctx: &GpuContext) {
    println!(
        "{:<8} {:>6} {:>9} {:>9} {:>9} {:>10}",
        "code", "nodes", "build ms", "first ms", "1/8 ms", "full ms"
    );
    for n in [8, 32, 64, 128, 256, 512] {
        let scene = spheres(n);
        let prog = compile(&scene.root, scene.render.max_distance());
        for code in [Code::Straight, Code::Looped] {
            if code == Code::Straight && n > 256 {
                continue; // minutes of compilation on lavapipe
            }
            let mut r = Renderer::new(ctx);
            let up = SceneUpload::with_code(&scene, &prog, code);
            let report = r.set_scene(&up);
            assert!(report.error.is_none(), "{n}: {:?}", report.error);
            r.set_size(640, 360);
            let first = r.render_pass(LEVEL_BLOCKS[0]);
            let coarse = r.render_pass(LEVEL_BLOCKS[0]);
            let full = r.render_pass(1);
            println!(
                "{:<8} {:>6} {:>9.1} {:>9.1} {:>9.1} {:>10.1}",
                format!("{code:?}"),
                prog.code.len(),
                report.build_ms,
                first,
                coarse,
                full
            );
        }
    }
}

fn scale(ctx: &GpuContext) {
    let size = std::env::args()
        .skip_while(|a| a != "--scale")
        .nth(1)
        .and_then(|a| {
            let (w, h) = a.split_once('x')?;
            Some((w.parse().ok()?, h.parse().ok()?))
        })
        .unwrap_or((160u32, 120u32));
    println!("{}x{}", size.0, size.1);
    println!(
        "{:<8} {:>6} {:>9} {:>9} {:>10} {:>8} {:>11} {:>11}",
        "code", "nodes", "build ms", "first ms", "full ms", "evals", "nodes/eval", "nodes/px"
    );
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/bench");
    let mut scenes: Vec<(String, zeno::scene::Scene)> = [8, 64, 512, 2048, 10000]
        .into_iter()
        .map(|n| (format!("{n} spheres"), spheres(n)))
        .collect();
    for peer in [
        "galin2020-particles",
        "barbier2025-trees-approx",
        "barbier2025-molecule",
    ] {
        match load_file(std::path::Path::new(&format!("{dir}/{peer}.json"))) {
            Ok(s) => scenes.push((peer.to_string(), s)),
            Err(e) => println!("{peer}: {e}"),
        }
    }
    for (name, scene) in &scenes {
        let prog = compile(&scene.root, scene.render.max_distance());
        let n = prog.code.len();
        println!("{name}");
        for code in [Code::Straight, Code::Looped, Code::Pruned] {
            if (code == Code::Straight && n > 129) || (code == Code::Looped && n > 4097) {
                continue; // minutes of compilation, or of interpretation, on lavapipe
            }
            let mut r = Renderer::new(ctx);
            let t = Instant::now();
            let up = SceneUpload::with_code(scene, &prog, code);
            let report = r.set_scene(&up);
            let build = t.elapsed().as_secs_f64() * 1e3;
            assert!(report.error.is_none(), "{name}: {:?}", report.error);
            r.set_size(size.0, size.1);
            let first = r.render_pass(LEVEL_BLOCKS[0]);
            let full = r.render_pass(1);
            let f = r.read_frame();
            let evals = f
                .steps
                .iter()
                .map(|s| (s & 0x7fff_ffff) as f64)
                .sum::<f64>()
                / f.steps.len().max(1) as f64;
            let per_eval = match &up.cells {
                Some(c) => c.mean_cost,
                None => wgsl::eval_cost(&prog, up.shader_code) as f64,
            };
            println!(
                "{:<8} {:>6} {:>9.1} {:>9.1} {:>10.1} {:>8.1} {:>11.1} {:>11.0}",
                format!("{:?}", up.shader_code),
                prog.code.len(),
                build,
                first,
                full,
                evals,
                per_eval,
                evals * per_eval
            );
        }
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    // Scene names: the arguments that are neither flags nor `--scale`'s size.
    let filter: Vec<String> = args
        .iter()
        .enumerate()
        .filter(|(i, a)| !a.starts_with('-') && (*i == 0 || args[i - 1] != "--scale"))
        .map(|(_, a)| a.clone())
        .collect();
    let ctx = match GpuContext::headless() {
        Ok(c) => c,
        Err(e) => {
            println!("no GPU adapter: {e}");
            return;
        }
    };
    println!("adapter: {}", ctx.describe());
    if std::env::args().any(|a| a == "--scale") {
        scale(&ctx);
        return;
    }
    if std::env::args().any(|a| a == "--code") {
        compare_codes(&ctx);
        return;
    }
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
