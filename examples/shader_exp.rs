//! Scratch: time a pass of a scene's generated shader, optionally rewritten (`from=>to`).
use std::time::Instant;
use zeno::gpu::{GpuContext, Renderer, SceneUpload};
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let scene = zeno::scene::load_file(std::path::Path::new(&args[1])).unwrap();
    let prog = zeno::compile::compile(&scene.root, 100.0);
    let mut up = SceneUpload::new(&scene, &prog);
    for rule in &args[2..] {
        let (a, b) = rule.split_once("=>").unwrap();
        up.shader.source = regex_lite_replace(&up.shader.source, a, b);
    }
    up.shader.topology_hash = zeno::compile::wgsl::hash(&up.shader.source);
    let ctx = GpuContext::headless().unwrap();
    let mut r = Renderer::new(&ctx);
    let rep = r.set_scene(&up);
    if let Some(e) = rep.error {
        println!("{e}");
        return;
    }
    r.set_size(640, 360);
    r.render_pass(4);
    let t = Instant::now();
    let ms = r.render_pass(2);
    println!(
        "block 2 at 640x360: {ms:.1} ms ({:.1})",
        t.elapsed().as_secs_f64() * 1e3
    );
}
fn regex_lite_replace(s: &str, a: &str, b: &str) -> String {
    s.replace(a, b)
}
