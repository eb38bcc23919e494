//! The wgpu preview on a real device (lavapipe in CI) against the CPU reference. Without an
//! adapter these tests fail when `CI` is set and are skipped (with a message) otherwise.

use glam::DVec3;
use std::sync::atomic::AtomicBool;
use std::time::Duration;
use zeno::compile::wgsl::Code;
use zeno::compile::{Program, compile};
use zeno::eval::Evaluator;
use zeno::export::png::srgb_encode;
use zeno::gpu::{LEVEL_BLOCKS, PresentMode, Renderer, SceneUpload, Warmer, heat};
use zeno::scene::Node;
use zeno::scene::random::{Ids, random_node, random_tree};
use zeno::scene::{Scene, all_types, default_scene, load_file};
use zeno::trace::{RenderOptions, render};
use zeno::util::SplitMix64;

mod common;
mod gpu_context;
use gpu_context::context;

fn asset(name: &str) -> Scene {
    let dir = env!("CARGO_MANIFEST_DIR");
    load_file(std::path::Path::new(&format!(
        "{dir}/assets/scenes/{name}.json"
    )))
    .unwrap()
}

/// A scene around `node`, for uploading programs that are not whole documents.
fn upload_for(prog: &Program, code: Code) -> SceneUpload {
    let scene = default_scene();
    SceneUpload::with_code(&scene, prog, code)
}

/// f32 carries 24 bits: a value computed from coordinates of magnitude `m` through a short
/// chain of operations, each rounding by at most 2^-24 relative, is off by a small multiple
/// of 2^-24 x m (16 covers every kind's chain; measured worst cases use under a third).
/// Noise adds its own term: the lattice coordinate p·freq·2^octave carries the rounding, and
/// the noise's slope (at most 3 per octave) times the amplitude carries it into the value.
fn tolerance(p: DVec3, value: f64, prog: &Program) -> f64 {
    let ulp = 2f64.powi(-24);
    let mut m = 1.0 + p.length().max(value.abs());
    for n in &prog.code {
        // The bend measures from its centre of curvature, 1/|k| away: that magnitude cancels.
        if let zeno::compile::Op::Bend { k, .. } = *n.op
            && k != 0.0
        {
            m += 1.0 / k.abs();
        }
    }
    let ops = 16.0;
    let mut tol = ops * ulp * m;
    for n in &prog.code {
        if let zeno::compile::Op::Displace {
            amp, freq, octaves, ..
        } = *n.op
        {
            // Noise sees p·freq·2^i; its slope is bounded by the fractal Lipschitz constant.
            let arg = p.length() * freq * 2f64.powi(octaves as i32);
            tol += 64.0 * ulp * arg * amp.abs() * 3.0 * octaves as f64 + 64.0 * ulp * m;
        }
    }
    tol
}

/// GPU values of `prog` at `pts` against the CPU's, within [`tolerance`]; returns the worst
/// error / tolerance.
fn compare_points(r: &mut Renderer, prog: &Program, code: Code, pts: &[DVec3], what: &str) -> f64 {
    compare_upload(r, &upload_for(prog, code), prog, pts, what)
}

/// As [`compare_points`], through the upload `up` of `prog`.
fn compare_upload(
    r: &mut Renderer,
    up: &SceneUpload,
    prog: &Program,
    pts: &[DVec3],
    what: &str,
) -> f64 {
    let report = r.set_scene(up);
    assert!(report.error.is_none(), "{what}: {:?}", report.error);
    let gpu = r.eval_points(pts);
    assert_eq!(gpu.len(), pts.len());
    let mut ev = Evaluator::new(prog);
    let mut max_ratio: f64 = 0.0;
    for (p, g) in pts.iter().zip(&gpu) {
        let c = ev.eval(*p);
        let tol = tolerance(*p, c, prog);
        let err = (*g as f64 - c).abs();
        max_ratio = max_ratio.max(err / tol);
        assert!(
            err <= tol,
            "{what}: GPU {g} vs CPU {c} at {p} (error {err:.3e} > tolerance {tol:.3e})"
        );
    }
    max_ratio
}

#[test]
fn every_kind_agrees_with_the_cpu_at_ten_thousand_points() {
    let Some(ctx) = context() else { return };
    let mut r = Renderer::new(&ctx);
    for code in [Code::Straight, Code::Looped] {
        let mut worst = Vec::new();
        for ty in all_types() {
            let mut rng = SplitMix64::new(0x6a1 + ty.len() as u64);
            let node = random_node(ty, &mut rng, &mut Ids(0));
            let prog = compile(&node, 100.0);
            let pts: Vec<DVec3> = (0..10_000)
                .map(|_| DVec3::new(rng.signed(), rng.signed(), rng.signed()) * 2.0)
                .collect();
            let ratio = compare_points(&mut r, &prog, code, &pts, &format!("{ty} ({code:?})"));
            worst.push(format!("{ty} {ratio:.3}"));
        }
        eprintln!("{code:?}: worst error / tolerance: {}", worst.join(", "));
    }
}

/// The looped interpreter on whole trees: wide n-ary nodes, nested domain operations, and
/// nesting deeper than its smallest stacks.
#[test]
fn looped_code_agrees_with_the_cpu_on_random_and_deep_trees() {
    let Some(ctx) = context() else { return };
    let mut r = Renderer::new(&ctx);
    let mut rng = SplitMix64::new(0x100b);
    let mut trees: Vec<(String, Node)> = (0..12)
        .map(|i| {
            let size = 20 + i * 25;
            (
                format!("random tree {i} ({size} nodes)"),
                random_tree(size, &mut rng, &mut Ids(0)),
            )
        })
        .collect();
    // 40 levels of transform over a union (the child and a small sphere): 40 points and 40
    // accumulators deep, beyond the smallest stacks (8).
    let mut nested = String::from(r#"{"type": "sphere", "radius": 0.5}"#);
    for i in 0..40 {
        nested = format!(
            r#"{{"type": "transform", "rotate": [0, 9, 0], "translate": [0.01, 0, 0], "child": {{"type": "union", "children": [{nested}, {{"type": "transform", "translate": [{:.3}, 0.6, 0], "child": {{"type": "sphere", "radius": 0.05}}}}]}}}}"#,
            (i as f64 * 0.37).sin()
        );
    }
    let doc = format!(
        r#"{{"format": "zeno-scene", "version": 1, "camera": {{"eye": [0, 0, 5], "target": [0, 0, 0], "up": [0, 1, 0], "fov_y": 40}}, "root": {nested}}}"#
    );
    let scene = zeno::scene::from_json_str(&doc, "nested").expect("nested tree");
    trees.push(("40-deep nesting".into(), scene.root));
    // A left-deep fold of 150 smooth unions of moved spheres (as the molecule is written):
    // late frames nest it one deep, and its leaf ids come from the reordered events.
    let mut chain = String::from(r#"{"type": "sphere", "radius": 0.2}"#);
    for i in 0..150 {
        let a = i as f64 * 0.61;
        chain = format!(
            r#"{{"type": "blend", "mode": "polynomial", "op": "union", "radius": 0.05, "children": [{chain}, {{"type": "transform", "translate": [{:.3}, {:.3}, {:.3}], "color": [{:.2}, 0.5, 0.5], "child": {{"type": "sphere", "radius": 0.12}}}}]}}"#,
            a.sin() * 1.2,
            (a * 1.7).cos() * 1.2,
            (a * 0.3).sin() * 1.2,
            (i % 10) as f64 / 10.0
        );
    }
    let doc = format!(
        r#"{{"format": "zeno-scene", "version": 1, "camera": {{"eye": [0, 0, 5], "target": [0, 0, 0], "up": [0, 1, 0], "fov_y": 40}}, "root": {chain}}}"#
    );
    let scene = zeno::scene::from_json_str(&doc, "chain").expect("left-deep chain");
    assert!(zeno::compile::wgsl::looped::frame_depth(&compile(&scene.root, 100.0)) <= 2);
    trees.push(("150-long left-deep blend chain".into(), scene.root));
    for (what, tree) in &trees {
        let prog = compile(tree, 100.0);
        let pts: Vec<DVec3> = (0..2_000)
            .map(|_| DVec3::new(rng.signed(), rng.signed(), rng.signed()) * 2.0)
            .collect();
        compare_points(&mut r, &prog, Code::Looped, &pts, what);
    }
}

/// Which upload of a scene a comparison draws.
#[derive(Copy, Clone, PartialEq)]
enum Upload {
    /// The code `Code::with_bounds` chooses, with bounds (culled or pruned) or not.
    Chosen { culled: bool },
    /// The universal interpreter (`SceneUpload::interpreted`).
    Universal,
}

/// Hit mask, depth and step counts of an asset scene on the GPU against the CPU reference.
fn compare_scene(r: &mut Renderer, name: &str, w: u32, h: u32, upload: Upload) {
    let scene = asset(name);
    let prog = compile(&scene.root, scene.render.max_distance());
    let culled = upload == Upload::Chosen { culled: true };
    let code = Code::with_bounds(&prog, culled);
    if culled && code == Code::Straight {
        return;
    }
    let up = match upload {
        Upload::Chosen { .. } => SceneUpload::with_code(&scene, &prog, code),
        Upload::Universal => SceneUpload::interpreted(&scene, &prog).expect("interpretable"),
    };
    let report = r.set_scene(&up);
    assert!(report.error.is_none(), "{name}: {:?}", report.error);
    r.set_size(w, h);
    r.render_pass(1);
    r.present(PresentMode::Shaded, 1.0);
    let g = r.read_frame();
    let mut opts = RenderOptions::from_scene(&scene);
    opts.width = w;
    opts.height = h;
    let c = render(&scene, &prog, &opts, &AtomicBool::new(false)).unwrap();
    let hit = |d: f32| d.is_finite();
    let cam = zeno::trace::RayCamera::new(&scene.camera, w, h);
    let eps = scene.render.epsilon();
    let (wi, hi) = (w as i64, h as i64);
    let at = |i: i64, j: i64| hit(c.depth[(j * wi + i) as usize]);
    let (mut mismatched, mut common, mut close) = (0, 0, 0);
    let (mut step_diff, mut step_sum) = (0u64, 0u64);
    for j in 0..hi {
        for i in 0..wi {
            let k = (j * wi + i) as usize;
            let silhouette = (-1..=1).any(|dj: i64| {
                (-1..=1).any(|di: i64| {
                    let (x, y) = (i + di, j + dj);
                    x >= 0 && y >= 0 && x < wi && y < hi && at(x, y) != at(i, j)
                })
            });
            let (gd, cd) = (g.depth[k], c.depth[k]);
            if hit(gd) != hit(cd) && !silhouette {
                mismatched += 1;
            }
            // Both tracers stop within eps x t x pixel angle of the surface along its normal,
            // i.e. up to that over |n . d| along the ray: where this alone exceeds 1e-4 of t
            // (grazing rays), 1e-4 agreement cannot be asked of them.
            let n = c.normal[k];
            let d = cam.ray(i as u32, j as u32);
            let cos = (n[0] as f64 * d.x + n[1] as f64 * d.y + n[2] as f64 * d.z).abs();
            let attainable = eps * cam.pixel_angle / cos.max(1e-12) <= 1e-4;
            if hit(gd) && hit(cd) && attainable {
                common += 1;
                if ((gd - cd) / cd).abs() <= 1e-4 {
                    close += 1;
                } else if std::env::var_os("ZENO_DEBUG_PARITY").is_some() {
                    eprintln!(
                        "{name} ({i}, {j}): gpu {gd} cpu {cd} steps {} / {}",
                        g.steps[k], c.steps[k]
                    );
                }
            }
            let gs = (g.steps[k] & !heat::STEP_LIMIT_FLAG) as i64;
            step_diff += (gs - c.steps[k] as i64).unsigned_abs();
            step_sum += c.steps[k] as u64;
        }
    }
    let close_fraction = close as f64 / common.max(1) as f64;
    let step_error = step_diff as f64 / step_sum.max(1) as f64;
    eprintln!(
        "{name}: {mismatched} hit/miss mismatches off silhouettes, {:.4}% of {common} common non-grazing hits within 1e-4, mean |steps| difference {:.2}%",
        close_fraction * 100.0,
        step_error * 100.0
    );
    // Noise makes f32 and f64 surfaces differ by more than a pixel's worth in a few places.
    let allowed = if prog
        .code
        .iter()
        .any(|n| matches!(*n.op, zeno::compile::Op::Displace { .. }))
    {
        (w * h / 500) as usize
    } else {
        0
    };
    assert!(
        mismatched <= allowed,
        "{name}: {mismatched} hit/miss mismatches away from silhouettes"
    );
    assert!(
        close_fraction >= 0.999,
        "{name}: only {close_fraction} of common hits within 1e-4"
    );
    // Culled code steps by bounding spheres where the reference evaluates, pruned code by
    // far cells' bounds: only their pictures must agree.
    assert!(
        culled || step_error <= 0.05,
        "{name}: step counts differ by {step_error} on average"
    );
}

#[test]
fn asset_scenes_agree_with_the_cpu_reference() {
    let Some(ctx) = context() else { return };
    let mut r = Renderer::new(&ctx);
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/scenes");
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| {
            e.unwrap()
                .path()
                .file_stem()
                .unwrap()
                .to_string_lossy()
                .into_owned()
        })
        .collect();
    names.sort();
    for name in names {
        if name == "city" {
            // 2,767 nodes: interpreted unpruned, 4,100 events per evaluation (minutes on
            // lavapipe); the pruned grid is what the preview uses.
            compare_scene(&mut r, &name, 96, 72, Upload::Chosen { culled: true });
            continue;
        }
        // The logo's Bezier tube is slow on lavapipe: a smaller image suffices.
        let (w, h) = if name == "logo" { (64, 48) } else { (128, 96) };
        compare_scene(&mut r, &name, w, h, Upload::Chosen { culled: false });
        compare_scene(&mut r, &name, w, h, Upload::Chosen { culled: true });
    }
}

/// What the editor shows first after a structural edit: the universal interpreter, one
/// pipeline for every kind, every choice and every tree (within its frame depth), agreeing
/// with the CPU as the scene's own code does.
#[test]
fn one_universal_pipeline_interprets_every_kind_and_tree() {
    let Some(ctx) = context() else { return };
    let mut r = Renderer::new(&ctx);
    let scene = default_scene();
    let mut rng = SplitMix64::new(0x0417);
    let mut progs: Vec<(String, Program)> = all_types()
        .map(|ty| {
            let node = random_node(ty, &mut rng, &mut Ids(0));
            (ty.to_string(), compile(&node, 100.0))
        })
        .collect();
    for i in 0..8 {
        let tree = random_tree(20 + i * 30, &mut rng, &mut Ids(0));
        progs.push((format!("random tree {i}"), compile(&tree, 100.0)));
    }
    let mut interpreted = 0;
    for (what, prog) in &progs {
        let Some(up) = SceneUpload::interpreted(&scene, prog) else {
            assert!(
                zeno::compile::wgsl::looped::frame_depth(prog)
                    > zeno::compile::wgsl::universal::FRAMES,
                "{what}: no universal upload though its frames fit"
            );
            continue;
        };
        assert_eq!(
            up.shader.topology_hash,
            zeno::compile::wgsl::universal::shader().topology_hash
        );
        let pts: Vec<DVec3> = (0..4_000)
            .map(|_| DVec3::new(rng.signed(), rng.signed(), rng.signed()) * 2.0)
            .collect();
        compare_upload(&mut r, &up, prog, &pts, &format!("{what} (universal)"));
        interpreted += 1;
    }
    assert!(
        interpreted >= all_types().count() + 4,
        "{interpreted} interpreted"
    );
    assert_eq!(r.builds, 1, "one pipeline for them all");
    // Traced and shaded, with and without lights and shadows.
    for name in ["tori-blend", "creases-cube", "nine-spheres"] {
        compare_scene(&mut r, name, 64, 48, Upload::Universal);
    }
    assert_eq!(r.builds, 1, "one pipeline for them all");
}

#[test]
fn value_edits_reuse_the_pipeline_and_broken_shaders_keep_the_last_one() {
    let Some(ctx) = context() else { return };
    let mut r = Renderer::new(&ctx);
    let scene = asset("nine-spheres");
    let prog = compile(&scene.root, 100.0);
    let first = r.set_scene(&SceneUpload::new(&scene, &prog));
    assert!(first.rebuilt && first.error.is_none());
    assert_eq!(r.builds, 1);
    r.set_size(48, 32);
    r.render_pass(1);
    r.present(PresentMode::Shaded, 1.0);
    let before = r.read_frame();

    // A value edit: the ground plane's offset.
    let text = zeno::scene::to_json_string(&scene).replace("\"offset\": -0.5", "\"offset\": -0.6");
    let edited = zeno::scene::from_json_str(&text, "edited").unwrap();
    let report = r.set_scene(&SceneUpload::new(&edited, &compile(&edited.root, 100.0)));
    assert!(!report.rebuilt && report.error.is_none());
    assert_eq!(r.builds, 1, "a value edit rebuilt the pipeline");
    r.render_pass(1);
    r.present(PresentMode::Shaded, 1.0);
    assert_ne!(
        r.read_frame().depth,
        before.depth,
        "the edit did not reach the GPU"
    );

    // A structural edit: one more sphere.
    let text = text.replacen(
        "\"children\": [",
        "\"children\": [{\"type\": \"sphere\", \"radius\": 0.3},",
        1,
    );
    let grown = zeno::scene::from_json_str(&text, "grown").unwrap();
    let report = r.set_scene(&SceneUpload::new(&grown, &compile(&grown.root, 100.0)));
    assert!(report.rebuilt && report.error.is_none());
    assert_eq!(r.builds, 2);

    // Back to the first scene: the cached pipeline, no build.
    let report = r.set_scene(&SceneUpload::new(&scene, &prog));
    assert!(!report.rebuilt);
    assert_eq!(r.builds, 2);

    // A broken shader: an error with naga's message, and the last good pipeline stays.
    let broken = r.load_shader("fn broken( {", 42, true);
    let message = broken.error.expect("a broken shader must fail");
    assert!(message.contains("error"), "{message}");
    assert_eq!(r.last_error.as_deref(), Some(message.as_str()));
    assert_eq!(r.builds, 2);
    r.render_pass(1);
    r.present(PresentMode::Shaded, 1.0);
    let after = r.read_frame();
    assert_eq!(
        after.depth, before.depth,
        "the viewport changed after a failed build"
    );
    assert_eq!(after.rgba, before.rgba);
}

#[test]
fn the_heatmap_has_the_colours_its_step_counts_imply() {
    let Some(ctx) = context() else { return };
    let mut r = Renderer::new(&ctx);
    let mut scene = asset("nine-spheres");
    // Some rays stop at the step limit far from any surface, where nothing decides them.
    scene.render.max_steps = Some(3);
    let prog = compile(&scene.root, 100.0);
    r.set_scene(&SceneUpload::new(&scene, &prog));
    r.set_size(96, 64);
    r.render_pass(1);
    for (mode, scale) in [
        (PresentMode::Heat, 1.0f32),
        (PresentMode::Heat, 0.5),
        (PresentMode::Overlay(0.5), 1.0),
    ] {
        r.present(mode, scale);
        let f = r.read_frame();
        let shaded = {
            r.present(PresentMode::Shaded, 1.0);
            r.read_frame().rgba
        };
        let mut limited = 0;
        for (k, &s) in f.steps.iter().enumerate() {
            limited += (s & heat::STEP_LIMIT_FLAG != 0) as usize;
            let hc = heat::heat_color(s, scale);
            for ch in 0..3 {
                let want = match mode {
                    PresentMode::Overlay(o) => {
                        // The overlay blends in linear RGB before encoding.
                        let lin = srgb_decode;
                        let base = lin(shaded[4 * k + ch]);
                        (srgb_encode(base + (hc[ch] - base) * o) * 255.0).round()
                    }
                    _ => (srgb_encode(hc[ch]) * 255.0).round(),
                };
                let got = f.rgba[4 * k + ch] as f32;
                if matches!(mode, PresentMode::Overlay(_)) && shaded[4 * k + ch] == 255 {
                    // The shaded value was brighter than white: 8 bits do not tell by how much.
                    continue;
                }
                // The overlay's base went through 8 bits once more: allow that rounding.
                let tol = if matches!(mode, PresentMode::Overlay(_)) {
                    3.0
                } else {
                    1.0
                };
                assert!(
                    (got - want).abs() <= tol,
                    "pixel {k} channel {ch}: {got} vs {want} (steps {s})"
                );
            }
        }
        assert!(limited > 0, "no ray reached the step limit");
    }
}

#[test]
fn progressive_levels_refine_then_accumulate() {
    let Some(ctx) = context() else { return };
    let mut r = Renderer::new(&ctx);
    let scene = asset("sphere");
    let prog = compile(&scene.root, 100.0);
    r.set_scene(&SceneUpload::new(&scene, &prog));
    r.set_size(64, 48);
    // A zero budget still does one tile per call: the levels come in order.
    let first = r.step(Duration::ZERO, PresentMode::Shaded, 1.0);
    assert_eq!(first.level, 1, "the coarse level is one tile at 64x48");
    let coarse = r.read_frame();
    // Coarse blocks are uniform: each 8x8 block has one depth.
    for j in 0..48usize {
        for i in 0..64usize {
            assert_eq!(
                coarse.depth[j * 64 + i].to_bits(),
                coarse.depth[(j / 8 * 8) * 64 + i / 8 * 8].to_bits()
            );
        }
    }
    let mut state = first;
    while state.level < LEVEL_BLOCKS.len() {
        state = r.step(Duration::from_millis(5), PresentMode::Shaded, 1.0);
    }
    let full = r.read_frame();
    r.render_pass(1);
    r.present(PresentMode::Shaded, 1.0);
    assert_eq!(
        full.depth,
        r.read_frame().depth,
        "the last level is the full-resolution pass"
    );
    let more = r.step(Duration::from_millis(50), PresentMode::Shaded, 1.0);
    assert!(more.samples >= 1, "no jittered samples were accumulated");
    // Any edit restarts the sequence.
    r.set_scene(&SceneUpload::new(&scene, &prog));
    assert_eq!(r.progress().level, 0);
}

/// A ray's march, normal, colour and shadow rays resume across dispatches exactly: with one
/// scene evaluation per dispatch (hundreds of dispatches per tile) the frame is bit for bit
/// the one a budget that never interrupts a ray gives, in the progressive sequence too.
#[test]
fn bounded_dispatches_resume_rays_exactly() {
    let Some(ctx) = context() else { return };
    let mut r = Renderer::new(&ctx);
    // Two lights (a soft shadow among them), blends, noise: every phase of a ray.
    let scene = asset("default");
    assert!(scene.lights().len() >= 2);
    let prog = compile(&scene.root, scene.render.max_distance());
    r.set_scene(&SceneUpload::new(&scene, &prog));
    r.set_size(40, 30);
    r.set_node_budget(u32::MAX);
    r.render_pass(1);
    r.present(PresentMode::Shaded, 1.0);
    let whole = r.read_frame();
    let before = r.trace_dispatches;
    r.set_node_budget(1);
    r.render_pass(1);
    r.present(PresentMode::Shaded, 1.0);
    let bounded = r.read_frame();
    let dispatches = r.trace_dispatches - before;
    assert!(
        dispatches > 50,
        "one evaluation per dispatch took only {dispatches} dispatches"
    );
    assert_eq!(whole.depth, bounded.depth);
    assert_eq!(whole.steps, bounded.steps);
    assert_eq!(whole.leaf, bounded.leaf);
    assert_eq!(whole.rgba, bounded.rgba);
    // The progressive sequence resumes open tiles across calls, whatever their budget.
    r.restart();
    let mut state = r.progress();
    while state.level < LEVEL_BLOCKS.len() {
        state = r.step(Duration::ZERO, PresentMode::Shaded, 1.0);
    }
    assert_eq!(r.read_frame().rgba, whole.rgba);
    // `step` fits the evaluations per dispatch to its budget: one where nothing fits, the
    // node budget's share where everything does; the picture stays the same.
    r.set_node_budget(zeno::gpu::NODE_BUDGET);
    r.restart();
    state = r.progress();
    while state.level < LEVEL_BLOCKS.len() {
        state = r.step(Duration::ZERO, PresentMode::Shaded, 1.0);
    }
    assert_eq!(r.evaluations_per_dispatch(), 1);
    assert_eq!(r.read_frame().rgba, whole.rgba);
    r.restart();
    state = r.progress();
    while state.level < LEVEL_BLOCKS.len() {
        state = r.step(Duration::from_secs(60), PresentMode::Shaded, 1.0);
    }
    let share =
        zeno::gpu::NODE_BUDGET / zeno::compile::wgsl::eval_cost(&prog, Code::for_program(&prog));
    assert_eq!(r.evaluations_per_dispatch(), share);
}

/// Pipelines built on a background thread (`Warmer`, over a twin renderer) draw in the
/// editor's renderer without a build there, the same frame bit for bit; a scene whose
/// pipeline fails is reported back so the renderer builds it itself and keeps the error;
/// a warmer on its own device reports the scene primed, for the renderer to build.
#[test]
fn pipelines_warmed_off_thread_draw_without_a_build() {
    let Some(ctx) = context() else { return };
    let scene = asset("default");
    let prog = compile(&scene.root, scene.render.max_distance());
    let up = std::sync::Arc::new(SceneUpload::new(&scene, &prog));
    let hash = up.shader.topology_hash;
    let frame_of = |r: &mut Renderer| {
        r.set_size(40, 30);
        r.render_pass(1);
        r.present(PresentMode::Shaded, 1.0);
        r.read_frame()
    };
    let mut own = Renderer::new(&ctx);
    assert!(own.set_scene(&up).rebuilt);
    let reference = frame_of(&mut own);

    let mut r = Renderer::new(&ctx);
    let mut warmer = Warmer::new(&r);
    assert!(!r.has_pipelines(hash));
    warmer.request(&up);
    assert!(warmer.is_pending(hash));
    // A liveness bound, not a timing: lavapipe compiles this in a few seconds.
    let deadline = std::time::Instant::now() + Duration::from_secs(300);
    while !r.has_pipelines(hash) {
        assert!(
            std::time::Instant::now() < deadline,
            "the warmer never answered"
        );
        std::thread::sleep(Duration::from_millis(10));
        warmer.poll(&mut r);
    }
    assert!(!warmer.is_pending(hash) && !warmer.failed(hash));
    assert_eq!(r.builds, 1, "the adopted pipeline counts as built");
    let report = r.set_scene(&up);
    assert!(!report.rebuilt && report.error.is_none());
    let warmed = frame_of(&mut r);
    assert_eq!(warmed.depth, reference.depth);
    assert_eq!(warmed.rgba, reference.rgba);
    assert_eq!(warmed.leaf, reference.leaf);

    // A broken shader comes back failed, and the renderer keeps its pipeline.
    let mut broken = SceneUpload::new(&scene, &prog);
    broken.shader.source.push_str("\nfn broken( {");
    broken.shader.topology_hash ^= 1;
    let broken = std::sync::Arc::new(broken);
    warmer.request(&broken);
    while warmer.is_pending(broken.shader.topology_hash) {
        assert!(
            std::time::Instant::now() < deadline,
            "the warmer never answered"
        );
        std::thread::sleep(Duration::from_millis(10));
        warmer.poll(&mut r);
    }
    assert!(warmer.failed(broken.shader.topology_hash));
    assert!(!r.has_pipelines(broken.shader.topology_hash));
    assert!(r.set_scene(&broken).error.is_some());
    assert_eq!(frame_of(&mut r).rgba, reference.rgba);

    // On a device of its own the warmer only primes the driver: the scene comes back
    // settled, and the renderer builds it itself, to the same frame.
    let own = zeno::gpu::GpuContext::headless().expect("a second device");
    let mut warmer = Warmer::on_device(&own);
    let mut r = Renderer::new(&ctx);
    warmer.request(&up);
    while !warmer.settled(hash) {
        assert!(
            std::time::Instant::now() < deadline,
            "the warmer never answered"
        );
        std::thread::sleep(Duration::from_millis(10));
        warmer.poll(&mut r);
    }
    assert!(!warmer.failed(hash) && !r.has_pipelines(hash));
    assert!(r.set_scene(&up).rebuilt);
    assert_eq!(frame_of(&mut r).rgba, reference.rgba);
}

/// The editor's CPU stand-in (`ui::standin`) shown by the renderer: every pixel gets its
/// block's colour and depth exactly, with no leaf, and stays so until rays of a scene land.
#[test]
fn a_cpu_stand_in_fills_the_image_block_by_block() {
    let Some(ctx) = context() else { return };
    let mut r = Renderer::new(&ctx);
    let old = asset("nine-spheres");
    r.set_scene(&SceneUpload::new(&old, &compile(&old.root, 100.0)));
    let (w, h) = (37, 29);
    r.set_size(w, h);
    r.render_pass(1);
    r.present(PresentMode::Shaded, 1.0);
    let scene = asset("tori-blend");
    let prog = compile(&scene.root, scene.render.max_distance());
    let img = zeno::ui::standin::coarse_image(
        &scene,
        &prog,
        scene.camera.clone(),
        [w, h],
        &AtomicBool::new(false),
    )
    .expect("not cancelled");
    assert_eq!(img.block, zeno::ui::standin::block_for([w, h]));
    assert!(img.cols * img.block >= w && img.rows * img.block >= h);
    assert!(
        img.depth.iter().any(|d| d.is_finite()),
        "the tori are in view"
    );
    r.show_image(&img);
    let check = |g: &zeno::gpu::GpuFrame| {
        for y in 0..h {
            for x in 0..w {
                let k = (y * w + x) as usize;
                let b = ((y / img.block) * img.cols + x / img.block) as usize;
                assert_eq!(
                    g.depth[k].to_bits(),
                    img.depth[b].to_bits(),
                    "depth at ({x}, {y})"
                );
                assert_eq!(
                    g.rgba[4 * k..4 * k + 4],
                    img.rgba[b].to_le_bytes(),
                    "({x}, {y})"
                );
                assert_eq!(g.leaf[k], u32::MAX);
            }
        }
    };
    check(&r.read_frame());
    // A present with no new rays keeps it.
    r.present(PresentMode::Shaded, 1.0);
    check(&r.read_frame());
    // The scene's own rays replace it.
    r.set_scene(&SceneUpload::new(&scene, &prog));
    r.render_pass(1);
    r.present(PresentMode::Shaded, 1.0);
    let own = r.read_frame();
    assert!(
        own.leaf.iter().any(|&l| l != u32::MAX),
        "leaf ids of the traced scene"
    );
}

/// A left-deep fold of 150 smooth unions of moved spheres (as the molecule is written), with
/// sphere `moved.0` moved by `moved.1` and grown to radius `moved.2`, and the blend above
/// level 120 of radius `k`.
fn blend_chain(moved: (usize, [f64; 3], f64), k: f64) -> Scene {
    let mut chain = String::from(r#"{"type": "sphere", "radius": 0.2}"#);
    for i in 0..150 {
        let a = i as f64 * 0.61;
        let (d, radius) = if i == moved.0 {
            (moved.1, moved.2)
        } else {
            ([0.0; 3], 0.12)
        };
        chain = format!(
            r#"{{"type": "blend", "mode": "polynomial", "op": "union", "radius": {}, "children": [{chain}, {{"type": "transform", "translate": [{:.3}, {:.3}, {:.3}], "color": [{:.2}, 0.5, 0.5], "child": {{"type": "sphere", "radius": {radius}}}}}]}}"#,
            if i == 120 { k } else { 0.05 },
            a.sin() * 1.2 + d[0],
            (a * 1.7).cos() * 1.2 + d[1],
            (a * 0.3).sin() * 1.2 + d[2],
            (i % 10) as f64 / 10.0
        );
    }
    let doc = format!(
        r#"{{"format": "zeno-scene", "version": 1, "camera": {{"eye": [0, 0, 5], "target": [0, 0, 0], "up": [0, 1, 0], "fov_y": 40}}, "root": {chain}}}"#
    );
    zeno::scene::from_json_str(&doc, "chain").expect("left-deep chain")
}

#[test]
fn value_edits_rebuild_the_grid_exact_for_the_edited_scene() {
    use zeno::compile::wgsl::pruned;
    // A rebuild keeps the blocks whose program stays exact (their parent's program as before
    // and the edit within their slack), so it may keep a program a build afresh prunes
    // further, or a far bound moved by the edit's bound: it prunes fewer blocks, and its
    // buffer evaluates as the scene does wherever a fresh one does.
    let scene = blend_chain((40, [0.0; 3], 0.12), 0.05);
    let mut prog = compile(&scene.root, 100.0);
    let (mut up, layout) = SceneUpload::pruned(&scene, &prog, None, false);
    assert_eq!(up.shader_code, Code::Pruned);
    let mut layout = layout.expect("a grid");
    let edits = [
        ("a sphere moved", (40, [0.04, -0.03, 0.02], 0.12), 0.05),
        ("a sphere grown", (40, [0.04, -0.03, 0.02], 0.16), 0.05),
        ("a blend widened", (40, [0.04, -0.03, 0.02], 0.16), 0.09),
        ("moved back", (40, [0.0; 3], 0.16), 0.09),
    ];
    let mut rebuilt = Vec::new();
    for (what, moved, k) in edits {
        let scene = blend_chain(moved, k);
        let next = compile(&scene.root, 100.0);
        let (u, l) =
            SceneUpload::pruned(&scene, &next, Some((&up, &prog, layout, Vec::new())), false);
        let l = l.expect("a grid");
        let fresh = pruned::grid_of(&next).expect("a grid");
        let stats = u.cells.clone().expect("grid stats");
        assert!(
            stats.blocks_kept > 0 && stats.blocks_pruned < fresh.layout.blocks_pruned,
            "{what}: pruned {} blocks and kept {} (afresh {})",
            stats.blocks_pruned,
            stats.blocks_kept,
            fresh.layout.blocks_pruned
        );
        (up, prog, layout) = (u, next, l);
        rebuilt.push((what, up.params.clone(), up.shader.clone(), prog.clone()));
    }
    // The patched buffers (programs where a block fell free, or appended) evaluate as the
    // scene does wherever a fresh upload does, near the edit and everywhere, and elsewhere
    // give a bound of the distance that is never nearer than the surface.
    let Some(ctx) = context() else { return };
    let mut r = Renderer::new(&ctx);
    let mut rng = SplitMix64::new(16);
    let a = 40.0f64 * 0.61;
    let near = DVec3::new(a.sin(), (a * 1.7).cos(), (a * 0.3).sin()) * 1.2;
    let pts: Vec<DVec3> = (0..3_000)
        .map(|i| {
            let p = DVec3::new(rng.signed(), rng.signed(), rng.signed());
            if i % 3 == 0 { near + p * 0.3 } else { p * 1.6 }
        })
        .collect();
    for (what, params, shader, prog) in rebuilt {
        let fresh = upload_for(&prog, Code::Pruned);
        assert!(r.set_scene(&fresh).error.is_none());
        let want = r.eval_points(&pts);
        let up = SceneUpload {
            params,
            shader,
            ..fresh
        };
        assert!(r.set_scene(&up).error.is_none());
        let got = r.eval_points(&pts);
        let mut ev = Evaluator::new(&prog);
        let (mut exact, mut exact_fresh) = (0, 0);
        for ((p, g), w) in pts.iter().zip(&got).zip(&want) {
            let (c, g, w) = (ev.eval(*p), *g as f64, *w as f64);
            let tol = tolerance(*p, c, &prog);
            let is_exact = (g - c).abs() <= tol;
            exact += is_exact as usize;
            exact_fresh += ((w - c).abs() <= tol) as usize;
            assert!(
                is_exact || (g * c.signum() > 0.0 && g.abs() <= c.abs() + tol),
                "{what}: {g} at {p}, the scene {c} (afresh {w})"
            );
        }
        assert!(exact * 3 > pts.len(), "{what}: {exact} exact values");
        assert!(
            exact * 100 >= exact_fresh * 99,
            "{what}: {exact} exact values, afresh {exact_fresh}"
        );
    }
}

/// A ground plane and a 9x9 block of boxes and spheres on it, object 40 (the middle one)
/// of radius `r`, moved by `dx`.
fn town(r40: f64, dx: f64, ground: f64) -> Scene {
    let kids: Vec<String> = (0..81)
        .map(|i| {
            let (x, z) = ((i % 9) as f64 * 0.5 - 2.0, (i / 9) as f64 * 0.5 - 2.0);
            let (r, dx) = if i == 40 {
                (r40, dx)
            } else {
                (0.1 + 0.02 * (i % 3) as f64, 0.0)
            };
            let shape = if i % 2 == 0 {
                format!(r#"{{"type": "sphere", "radius": {r}}}"#)
            } else {
                format!(r#"{{"type": "box", "half_extents": [{r}, {r}, {r}], "rounding": 0.02}}"#)
            };
            format!(
                r#"{{"type": "transform", "translate": [{}, {r}, {z}], "child": {shape}}}"#,
                x + dx
            )
        })
        .collect();
    let doc = format!(
        r#"{{"format": "zeno-scene", "version": 1, "camera": {{"eye": [0, 2, 5], "target": [0, 0, 0], "up": [0, 1, 0], "fov_y": 40}},
        "root": {{"type": "union", "children": [{{"type": "plane", "normal": [0, 1, 0], "offset": {ground}}},
        {{"type": "union", "children": [{}]}}]}}}}"#,
        kids.join(", ")
    );
    zeno::scene::from_json_str(&doc, "town").expect("town")
}

#[test]
fn a_patched_grid_evaluates_the_edited_scene_with_the_same_pipeline() {
    // A value edit of one object shows the grid before, patched (`SceneUpload::patched`):
    // the same shader, and the edited scene's values on the GPU, near the edit and all over.
    let scene = town(0.1, 0.0, 0.0);
    let prog = compile(&scene.root, 100.0);
    let (up, _) = SceneUpload::pruned(&scene, &prog, None, false);
    assert_eq!(up.shader_code, Code::Pruned);
    let Some(ctx) = context() else { return };
    let mut r = Renderer::new(&ctx);
    assert!(r.set_scene(&up).error.is_none());
    let mut rng = SplitMix64::new(19);
    let pts: Vec<DVec3> = (0..3_000)
        .map(|i| {
            let p = DVec3::new(rng.signed(), rng.signed(), rng.signed());
            if i % 3 == 0 { p * 0.6 } else { p * 2.5 }
        })
        .collect();
    // The ground raised and a sphere grown a little keep programs that hold them, which
    // read the edited values from the scene's table.
    for (what, r40, dx, ground) in [
        ("ground raised", 0.1, 0.0, 0.04),
        ("grown a little", 0.1001, 0.0, 0.0),
        ("grown", 0.4, 0.0, 0.0),
        ("shrunk", 0.03, 0.0, 0.0),
        ("moved", 0.1, 0.3, 0.0),
    ] {
        let edited = town(r40, dx, ground);
        let next = compile(&edited.root, 100.0);
        let q = SceneUpload::patched(&edited, &next, (&up, &prog)).expect("a patch");
        assert_eq!(q.shader.source, up.shader.source, "{what}: the same shader");
        let report = r.set_scene(&q);
        assert!(
            report.error.is_none() && !report.rebuilt,
            "{what}: {report:?}"
        );
        let got = r.eval_points(&pts);
        let mut ev = Evaluator::new(&next);
        let mut near = 0;
        for (p, g) in pts.iter().zip(&got) {
            let (c, g) = (ev.eval(*p), *g as f64);
            let tol = tolerance(*p, c, &next);
            // A bound of the distance everywhere (far cells and outside the cube give such
            // bounds, of the right sign), and exact
            // within a tenth of the surface, where every cell has a program (a far cell's
            // bound exceeds its half-diagonal, 0.17 here).
            assert!(
                g.abs() <= c.abs() + tol && (c.abs() <= tol || g * c > 0.0),
                "{what}: {g} on the GPU no bound of {c} on the CPU at {p}"
            );
            if c.abs() < 0.1 {
                near += 1;
                assert!(
                    (g - c).abs() <= tol,
                    "{what}: {g} on the GPU, {c} on the CPU at {p}"
                );
            }
        }
        assert!(near > 100, "{what}: {near} points near the surface");
    }
}

/// The preview's horizon is the reference's (`trace::yonder`): the ground fades into the
/// background before the yonder sphere, so neighbouring rows below the horizon differ by at
/// most the contrast over the fade's 8 rows (a quarter to spare, and 8-bit rounding).
#[test]
fn the_preview_fades_the_ground_before_the_yonder_sphere() {
    let Some(ctx) = context() else { return };
    let mut r = Renderer::new(&ctx);
    let scene = common::horizon_scene();
    let prog = compile(&scene.root, scene.render.max_distance());
    r.set_scene(&SceneUpload::new(&scene, &prog));
    let (w, h) = (160usize, 120usize);
    r.set_size(w as u32, h as u32);
    r.render_pass(1);
    r.present(PresentMode::Shaded, 1.0);
    let f = r.read_frame();
    let lin = srgb_decode;
    let color: Vec<[f32; 3]> = f
        .rgba
        .chunks(4)
        .map(|c| [lin(c[0]), lin(c[1]), lin(c[2])])
        .collect();
    let contrast = 0.8 * (zeno::trace::shade::AMBIENT + 1.0) - 0.05;
    let bound = 1.25 * contrast / zeno::trace::yonder::FADE_ROWS + 0.01;
    let step = common::worst_row_step(&color, w, h);
    eprintln!("preview: worst mean row difference {step:.4}, bound {bound:.4}");
    assert!(step <= bound, "rows differ by {step} (bound {bound})");
    let hits = f.depth.iter().filter(|d| d.is_finite()).count();
    assert!(hits > w * h / 3, "the plane fills the lower half");
}

/// No dark dots on creases in the preview: no hit pixel is near black (luminance under
/// 0.004, sRGB 12 of 255) where the reference's is not (over twice that), at 640x480 on the
/// default scene, whose carved cube's inner edges had back-facing normals (`shade::facing`).
#[test]
fn the_preview_shades_creases_as_the_reference_does() {
    let Some(ctx) = context() else { return };
    let (w, h) = (640u32, 480u32);
    let (g, c) = preview_and_reference(&ctx, &asset("default"), w, h);
    let lin = srgb_decode;
    let luma = |c: [f32; 3]| 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2];
    let mut dark = Vec::new();
    for k in 0..(w * h) as usize {
        if !(g.depth[k].is_finite() && c.depth[k].is_finite()) {
            continue;
        }
        let gl = luma([0, 1, 2].map(|ch| lin(g.rgba[4 * k + ch])));
        let cl = luma(c.color[k]);
        if gl < 0.004 && cl > 0.008 {
            dark.push((k as u32 % w, k as u32 / w, gl, cl));
        }
    }
    assert!(
        dark.is_empty(),
        "near-black preview pixels the reference lights: {dark:?}"
    );
}

/// The preview's soft shadows take the least penumbra factor between samples, as the
/// reference does (`shade::shadow`, whose test bounds it against a dense march): on the floor
/// inside a carved cube, where the samples' minimum alone drew contour rings, the preview's
/// mean luma differs from the reference's by at most 0.01 (the factor within 0.03 of the
/// truth on both, times the floor's albedo and n · l, with f32 to spare).
#[test]
fn the_preview_draws_penumbrae_without_contour_rings() {
    let Some(ctx) = context() else { return };
    let doc = r#"{"format": "zeno-scene", "version": 1,
        "camera": {"eye": [1.6, 1.2, 2.2], "target": [0, -0.1, 0], "up": [0, 1, 0], "fov_y": 40},
        "lights": [{"type": "directional", "direction": [-0.5, -1, -0.35], "shadow_softness": 0.08}],
        "root": {"type": "union", "children": [
            {"type": "plane", "normal": [0, 1, 0], "offset": -0.5},
            {"type": "difference", "children": [
                {"type": "box", "half_extents": [0.5, 0.5, 0.5], "rounding": 0.04},
                {"type": "sphere", "radius": 0.66}]}]}}"#;
    let scene = zeno::scene::from_json_str(doc, "carved cube").unwrap();
    let (w, h) = (320u32, 240u32);
    let (g, c) = preview_and_reference(&ctx, &scene, w, h);
    let cam = zeno::trace::RayCamera::new(&scene.camera, w, h);
    let lin = |b: u8| f64::from(srgb_decode(b));
    let luma = |c: [f64; 3]| 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2];
    let (mut sum, mut n) = (0.0, 0);
    for k in 0..(w * h) as usize {
        let t = c.depth[k] as f64;
        if !(t.is_finite() && g.depth[k].is_finite()) {
            continue;
        }
        let p = cam.eye + cam.ray(k as u32 % w, k as u32 / w) * t;
        if (p.y + 0.5).abs() > 1e-3 || p.x.abs() > 0.45 || p.z.abs() > 0.45 {
            continue;
        }
        let gl = luma([0, 1, 2].map(|ch| lin(g.rgba[4 * k + ch])));
        let cl = luma(c.color[k].map(f64::from));
        sum += (gl - cl).abs();
        n += 1;
    }
    let mean = sum / n as f64;
    eprintln!("floor inside the cube: {n} pixels, mean luma difference {mean:.4}");
    assert!(n > 500, "only {n} floor pixels inside the cube");
    assert!(mean <= 0.01, "mean luma difference {mean}");
}

/// The linear value of an 8-bit sRGB byte.
fn srgb_decode(b: u8) -> f32 {
    let x = b as f32 / 255.0;
    if x <= 0.04045 {
        x / 12.92
    } else {
        ((x + 0.055) / 1.055).powf(2.4)
    }
}

/// One shaded preview pass of `scene` at w x h, and the reference's render of it.
fn preview_and_reference(
    ctx: &zeno::gpu::GpuContext,
    scene: &Scene,
    w: u32,
    h: u32,
) -> (zeno::gpu::GpuFrame, zeno::trace::Frame) {
    let prog = compile(&scene.root, scene.render.max_distance());
    let mut r = Renderer::new(ctx);
    r.set_scene(&SceneUpload::new(scene, &prog));
    r.set_size(w, h);
    r.render_pass(1);
    r.present(PresentMode::Shaded, 1.0);
    let mut opts = RenderOptions::from_scene(scene);
    opts.width = w;
    opts.height = h;
    let c = render(scene, &prog, &opts, &AtomicBool::new(false)).unwrap();
    (r.read_frame(), c)
}
