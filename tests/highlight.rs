//! The preview's per-pixel leaf ids against the CPU picking rule, and the selection and hover
//! highlight of the present pass. Without an adapter these tests fail when `CI` is set and
//! are skipped (with a message) otherwise, as in tests/gpu.rs.

use std::time::Duration;
use zeno::compile::wgsl::Code;
use zeno::compile::{Program, compile};
use zeno::eval::Evaluator;
use zeno::export::png::srgb_encode;
use zeno::gpu::{GpuFrame, LEVEL_BLOCKS, PresentMode, Renderer, SceneUpload};
use zeno::scene::Scene;
use zeno::trace::RayCamera;
use zeno::trace::march::{MarchParams, Outcome, march};

const MISS: u32 = u32::MAX;
const CODES: [Code; 3] = [Code::Straight, Code::Culled, Code::Looped];

mod gpu_context;
use gpu_context::context;

/// A ground plane, a sphere and a box apart from each other under the root union, and a
/// blend of a sphere and a torus (whose seam is a near-tie of two leaves), with a light so
/// that shadow rays evaluate the scene after `sdf_color`.
fn scene() -> Scene {
    let doc = r#"{
        "format": "zeno-scene", "version": 1,
        "camera": {"eye": [0, 1.6, 5], "target": [0, 0, 0], "up": [0, 1, 0], "fov_y": 45},
        "background": [0.05, 0.06, 0.08],
        "lights": [{"type": "directional", "direction": [-0.4, -1, -0.3], "color": [1, 1, 1], "intensity": 1.0}],
        "render": {"max_steps": 256, "max_distance": 50, "epsilon": 0.001},
        "root": {"type": "union", "children": [
            {"type": "plane", "normal": [0, 1, 0], "offset": -0.8, "color": [0.5, 0.5, 0.5]},
            {"type": "transform", "translate": [-1.4, 0, 0],
             "child": {"type": "sphere", "radius": 0.55, "color": [0.2, 0.4, 0.9]}},
            {"type": "transform", "translate": [1.4, 0, 0],
             "child": {"type": "box", "half_extents": [0.45, 0.45, 0.45], "color": [0.3, 0.8, 0.3]}},
            {"type": "blend", "radius": 0.3, "children": [
                {"type": "transform", "translate": [0, 0.45, 0],
                 "child": {"type": "sphere", "radius": 0.35, "color": [0.8, 0.2, 0.6]}},
                {"type": "torus", "major_radius": 0.5, "minor_radius": 0.15, "color": [0.9, 0.9, 0.2]}
            ]}
        ]}
    }"#;
    zeno::scene::from_json_str(doc, "highlight").expect("test scene")
}

/// `scene()` and its program.
fn scene_and_program() -> (Scene, Program) {
    let scene = scene();
    let prog = compile(&scene.root, scene.render.max_distance());
    (scene, prog)
}

/// The half-open preorder range of `i`'s subtree.
fn subtree(prog: &Program, i: usize) -> [u32; 2] {
    let mut end = i + 1;
    let mut stack = vec![i];
    while let Some(n) = stack.pop() {
        for &k in prog.kids(n) {
            end = end.max(k as usize + 1);
            stack.push(k as usize);
        }
    }
    [i as u32, end as u32]
}

/// The first node of type `ty`.
fn node_of(prog: &Program, ty: &str) -> usize {
    (0..prog.nodes.len())
        .find(|&i| prog.nodes[i].type_name == ty)
        .unwrap_or_else(|| panic!("no {ty}"))
}

/// The CPU's picking rule (`App::pick`): march the pixel's ray with the reference tracer,
/// then the first leaf of least |value| at the hit.
fn cpu_leaf(scene: &Scene, prog: &Program, cam: &RayCamera, i: u32, j: u32) -> Option<usize> {
    let mp = MarchParams {
        max_steps: scene.render.max_steps(),
        max_distance: scene.render.max_distance(),
        epsilon: scene.render.epsilon(),
        pixel_angle: cam.pixel_angle,
        relax: 1.0,
    };
    let dir = cam.ray(i, j);
    let mut ev = Evaluator::new(prog);
    let m = march(&mut ev, cam.eye, dir, &mp);
    if m.outcome != Outcome::Hit {
        return None;
    }
    ev.eval(cam.eye + dir * m.t);
    let vals = ev.node_values();
    (0..prog.nodes.len())
        .filter(|&i| prog.kids(i).is_empty())
        .min_by(|&a, &b| vals[a].abs().total_cmp(&vals[b].abs()))
}

/// The image traced so far, presented with `highlight` in `mode`, read back.
fn frame(r: &mut Renderer, mode: PresentMode, highlight: [u32; 4]) -> GpuFrame {
    r.set_highlight(highlight);
    r.present(mode, 1.0);
    r.read_frame()
}

fn upload(r: &mut Renderer, scene: &Scene, prog: &Program, code: Code, w: u32, h: u32) {
    let report = r.set_scene(&SceneUpload::with_code(scene, prog, code));
    assert!(report.error.is_none(), "{code:?}: {:?}", report.error);
    r.set_size(w, h);
}

#[test]
fn leaf_ids_follow_the_cpu_picking_rule() {
    let Some(ctx) = context() else { return };
    let mut r = Renderer::new(&ctx);
    let (scene, prog) = scene_and_program();
    let (w, h) = (96, 72);
    let cam = RayCamera::new(&scene.camera, w, h);
    let cpu: Vec<Option<usize>> = (0..w * h)
        .map(|k| cpu_leaf(&scene, &prog, &cam, k % w, k / w))
        .collect();
    for code in CODES {
        upload(&mut r, &scene, &prog, code, w, h);
        r.render_pass(1);
        let g = frame(&mut r, PresentMode::Shaded, [0; 4]);
        let (mut common, mut agree) = (0, 0);
        let mut seen = std::collections::BTreeSet::new();
        for (k, &want) in cpu.iter().enumerate() {
            let leaf = g.leaf[k];
            // A miss or a step-limit ray (depth +inf) has no leaf; a hit has a leaf's index.
            assert_eq!(
                leaf == MISS,
                !g.depth[k].is_finite(),
                "{code:?} pixel {k}: leaf {leaf:#x}, depth {}",
                g.depth[k]
            );
            if leaf == MISS {
                continue;
            }
            assert!(
                (leaf as usize) < prog.code.len() && prog.kids(leaf as usize).is_empty(),
                "{code:?} pixel {k}: {leaf} is not a leaf"
            );
            seen.insert(leaf);
            if let Some(c) = want {
                common += 1;
                agree += (c == leaf as usize) as usize;
            }
        }
        // Both tracers stop within the convergence threshold of the surface (eps x t x pixel
        // angle, about 6e-5 here) and evaluate in f32 and f64 (rounding near 1e-6): the
        // leaves' values at the two hits differ by at most about 1e-4 (each has Lipschitz
        // constant <= 1), so only pixels where two leaves' |values| lie that close can
        // disagree. That is the blend's seam, where the difference of the two |values|
        // changes by about a pixel footprint (t x pixel angle, ~0.06) from one pixel to the
        // next: under 1e-4 on ~1/600 of the seam's ~100 pixels; and the rare grazing
        // silhouette pixel where the two tracers stop on different surfaces. 2 % (about 110
        // of the ~5,700 common hits) bounds both with a wide margin (measured on lavapipe:
        // all agree).
        let fraction = agree as f64 / common.max(1) as f64;
        eprintln!(
            "{code:?}: {agree} of {common} common hits name the CPU's leaf ({:.3}%)",
            fraction * 100.0
        );
        assert!(common > w as usize * h as usize / 3, "{code:?}: few hits");
        assert!(fraction >= 0.98, "{code:?}: only {fraction} agree");
        // Every leaf is visible in this view, so every one must appear.
        let leaves = (0..prog.code.len())
            .filter(|&i| prog.kids(i).is_empty())
            .count();
        assert_eq!(seen.len(), leaves, "{code:?}: leaves seen {seen:?}");
    }
}

fn srgb_byte(x: f32) -> u8 {
    (srgb_encode(x) * 255.0).round() as u8
}

fn in_range(id: u32, r: [u32; 2]) -> bool {
    id >= r[0] && id < r[1]
}

/// Pixels of the range with a 4-neighbour (inside the image) outside it.
fn outline(f: &GpuFrame, r: [u32; 2], k: usize) -> bool {
    let (w, h) = (f.width as usize, f.height as usize);
    let (x, y) = (k % w, k / w);
    let out = |j: usize| !in_range(f.leaf[j], r);
    in_range(f.leaf[k], r)
        && ((x > 0 && out(k - 1))
            || (x + 1 < w && out(k + 1))
            || (y > 0 && out(k - w))
            || (y + 1 < h && out(k + w)))
}

fn px(f: &GpuFrame, k: usize) -> &[u8] {
    &f.rgba[4 * k..4 * k + 4]
}

/// What one range's highlight changed against the unhighlighted frame: only its pixels, all
/// of them, its outline in `accent`.
fn check_range(base: &GpuFrame, lit: &GpuFrame, r: [u32; 2], accent: [f32; 3], what: &str) {
    let accent = [
        srgb_byte(accent[0]),
        srgb_byte(accent[1]),
        srgb_byte(accent[2]),
        255,
    ];
    let (mut inside, mut edge) = (0, 0);
    assert_eq!(base.leaf, lit.leaf, "{what}: the leaf ids changed");
    for k in 0..base.leaf.len() {
        let changed = px(base, k) != px(lit, k);
        if in_range(base.leaf[k], r) {
            inside += 1;
            assert!(changed, "{what}: pixel {k} in the range is unchanged");
            if outline(base, r, k) {
                edge += 1;
                assert_eq!(px(lit, k), accent, "{what}: outline pixel {k}");
            }
        } else {
            // Outlines lie inside the range: everything else keeps its bytes.
            assert!(!changed, "{what}: pixel {k} outside the range changed");
        }
    }
    assert!(
        inside > 50 && edge > 10,
        "{what}: {inside} pixels, {edge} on the outline"
    );
    assert!(edge < inside, "{what}: all outline");
}

#[test]
fn the_highlight_changes_exactly_its_ranges_pixels() {
    let Some(ctx) = context() else { return };
    let mut r = Renderer::new(&ctx);
    let (scene, prog) = scene_and_program();
    // The box with its transform, and the blend with both its primitives.
    let boxed = subtree(&prog, node_of(&prog, "box") - 1);
    assert_eq!(prog.nodes[boxed[0] as usize].type_name, "transform");
    assert_eq!(boxed[1] - boxed[0], 2);
    let blend = subtree(&prog, node_of(&prog, "blend"));
    assert_eq!(blend[1] - blend[0], 4);
    let (sel, hover) = ([1.0, 0.55, 0.1], [0.4, 0.8, 1.0]);
    for code in CODES {
        upload(&mut r, &scene, &prog, code, 96, 72);
        r.render_pass(1);
        for mode in [PresentMode::Shaded, PresentMode::Overlay(0.5)] {
            let what = format!("{code:?} {mode:?}");
            let base = frame(&mut r, mode, [0; 4]);
            let lit = frame(&mut r, mode, [boxed[0], boxed[1], 0, 0]);
            check_range(&base, &lit, boxed, sel, &format!("{what} selection"));
            let lit = frame(&mut r, mode, [0, 0, blend[0], blend[1]]);
            check_range(&base, &lit, blend, hover, &format!("{what} hover"));
            // Both at once: each range as alone where they do not meet.
            let both = frame(&mut r, mode, [boxed[0], boxed[1], blend[0], blend[1]]);
            let sel_only = frame(&mut r, mode, [boxed[0], boxed[1], 0, 0]);
            let hover_only = frame(&mut r, mode, [0, 0, blend[0], blend[1]]);
            for k in 0..base.leaf.len() {
                let want = if in_range(base.leaf[k], boxed) {
                    &sel_only
                } else {
                    &hover_only
                };
                assert_eq!(
                    px(&both, k),
                    px(want, k),
                    "{what}: pixel {k} with both ranges"
                );
            }
            // Empty ranges highlight nothing.
            let empty = frame(&mut r, mode, [5, 5, 9, 2]);
            assert_eq!(empty.rgba, base.rgba, "{what}: empty ranges");
        }
        // The work image alone is never highlighted (a shaded present first, so that the
        // heat present converts every pixel with the highlight set).
        let all = [0, prog.code.len() as u32, 0, 0];
        let heat = frame(&mut r, PresentMode::Heat, [0; 4]);
        frame(&mut r, PresentMode::Shaded, all);
        let lit = frame(&mut r, PresentMode::Heat, all);
        assert_eq!(
            heat.rgba, lit.rgba,
            "{code:?}: the heat image was highlighted"
        );
    }
}

/// The image presented so far against a full present of the same look (another mode
/// first, so that every pixel is converted).
fn assert_full(r: &mut Renderer, what: &str) -> GpuFrame {
    let partial = r.read_frame();
    r.present(PresentMode::Heat, 1.0);
    r.present(PresentMode::Shaded, 1.0);
    assert!(
        r.read_frame().rgba == partial.rgba,
        "{what}: partial presents differ from a full one"
    );
    partial
}

#[test]
fn a_new_highlight_costs_one_present_and_no_restart() {
    let Some(ctx) = context() else { return };
    let mut r = Renderer::new(&ctx);
    let (scene, prog) = scene_and_program();
    let boxed = subtree(&prog, node_of(&prog, "box") - 1);
    let blend = subtree(&prog, node_of(&prog, "blend"));
    let hl = [boxed[0], boxed[1], blend[0], blend[1]];
    for code in [Code::Culled, Code::Looped] {
        upload(&mut r, &scene, &prog, code, 96, 72);
        // Highlighted from the start, stepping with zero budgets (one tile per step, so each
        // present converts one tile's region): a tile's new leaf ids move the outlines of the
        // pixels around it, which the partial present must convert too.
        r.set_highlight(hl);
        while r.progress().level < LEVEL_BLOCKS.len() {
            r.step(Duration::ZERO, PresentMode::Shaded, 1.0);
        }
        assert_full(&mut r, &format!("{code:?} after the full-resolution level"));
        let mut guard = 0;
        while !r
            .step(Duration::from_millis(200), PresentMode::Shaded, 1.0)
            .finished()
        {
            guard += 1;
            assert!(guard < 10_000, "{code:?}: the sequence never converged");
        }
        let g0 = r.image_generation();
        let progress = r.progress();
        // Converged and presented: a step does nothing.
        r.step(Duration::ZERO, PresentMode::Shaded, 1.0);
        assert_eq!(
            r.image_generation(),
            g0,
            "{code:?}: a converged step presented"
        );
        let stepped = assert_full(&mut r, &format!("{code:?} converged"));
        let g1 = r.image_generation();

        // A new highlight: one present, the sequence stays converged.
        r.set_highlight([0; 4]);
        r.step(Duration::ZERO, PresentMode::Shaded, 1.0);
        assert_eq!(r.image_generation(), g1 + 1, "{code:?}: no new image");
        assert_eq!(r.progress(), progress, "{code:?}: the sequence restarted");
        let plain = r.read_frame();
        assert_ne!(
            plain.rgba, stepped.rgba,
            "{code:?}: the highlight did not go"
        );
        // The same highlight again, or another empty one: nothing to do.
        r.set_highlight([0; 4]);
        r.step(Duration::ZERO, PresentMode::Shaded, 1.0);
        r.set_highlight([7, 7, 3, 1]);
        r.step(Duration::ZERO, PresentMode::Shaded, 1.0);
        assert_eq!(
            r.image_generation(),
            g1 + 1,
            "{code:?}: an unchanged highlight presented"
        );
        // Back to the first highlight: its image again.
        r.set_highlight(hl);
        r.step(Duration::ZERO, PresentMode::Shaded, 1.0);
        assert_eq!(r.image_generation(), g1 + 2);
        assert_eq!(r.read_frame().rgba, stepped.rgba, "{code:?}");
        // A direct present in another look (as an export or a test makes): the next step
        // in the shaded look must bring the shaded image back, not trust the old record.
        r.present(PresentMode::Heat, 1.0);
        r.step(Duration::ZERO, PresentMode::Shaded, 1.0);
        assert_eq!(r.image_generation(), g1 + 4);
        assert_eq!(
            r.read_frame().rgba,
            stepped.rgba,
            "{code:?}: the heat image stayed"
        );
    }
}

/// A selection of several nodes tints and outlines every one of them (the first through
/// `set_highlight`, the rest through `set_more_selected`), and nothing else: pixels whose
/// leaf lies in none of the ranges keep their colour exactly.
#[test]
fn every_selected_node_is_highlighted() {
    let Some(ctx) = context() else { return };
    let mut r = Renderer::new(&ctx);
    let (scene, prog) = scene_and_program();
    let sphere = subtree(&prog, node_of(&prog, "sphere") - 1);
    let boxed = subtree(&prog, node_of(&prog, "box") - 1);
    let blend = subtree(&prog, node_of(&prog, "blend"));
    upload(&mut r, &scene, &prog, Code::Culled, 96, 72);
    r.render_pass(1);
    r.set_more_selected(&[]);
    let plain = frame(&mut r, PresentMode::Shaded, [0; 4]);
    r.set_more_selected(&[boxed, blend]);
    let lit = frame(&mut r, PresentMode::Shaded, [sphere[0], sphere[1], 0, 0]);
    let mut changed = [0usize; 3];
    for k in 0..plain.leaf.len() {
        let leaf = plain.leaf[k];
        let px = |f: &GpuFrame| f.rgba[4 * k..4 * k + 3].to_vec();
        let range = [sphere, boxed, blend]
            .iter()
            .position(|[lo, hi]| (*lo..*hi).contains(&leaf));
        match range {
            Some(i) => changed[i] += usize::from(px(&lit) != px(&plain)),
            None => assert_eq!(px(&lit), px(&plain), "pixel {k} (leaf {leaf:#x}) changed"),
        }
    }
    assert!(
        changed.iter().all(|&n| n > 20),
        "tinted pixels per selected node: {changed:?}"
    );
}
