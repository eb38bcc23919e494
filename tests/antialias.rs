//! Antialiasing against ground truth: cone-traced coverage of silhouettes against the exact
//! covered fraction of each pixel square (dense supersampling of closed-form intersections),
//! cone against supersampling on asset scenes, and no change where nothing needs it.

mod common;

use common::{Shape, first_hit, xf};
use glam::DVec3;
use std::sync::atomic::AtomicBool;
use zeno::compile::compile;
use zeno::scene::{Scene, from_json_str, load_file};
use zeno::trace::{AaMode, Frame, RayCamera, RenderOptions, render};

const W: u32 = 64;
const H: u32 = 48;

fn scene_of(root: &str, eye: [f64; 3]) -> Scene {
    let doc = format!(
        r#"{{"format": "zeno-scene", "version": 1,
            "camera": {{"eye": {eye:?}, "target": [0, 0, 0], "up": [0, 1, 0], "fov_y": 40}},
            "root": {root}}}"#
    );
    from_json_str(&doc, "aa test").unwrap()
}

fn render_with(scene: &Scene, aa: AaMode, w: u32, h: u32) -> Frame {
    let prog = compile(&scene.root, scene.render.max_distance());
    let mut opts = RenderOptions::from_scene(scene);
    opts.width = w;
    opts.height = h;
    opts.aa = aa;
    render(scene, &prog, &opts, &AtomicBool::new(false)).unwrap()
}

/// The exact covered fraction of every pixel square, by 24 x 24 stratified closed-form rays
/// (within 1/576 of the true fraction on an edge pixel).
fn exact_coverage(shape: &Shape, scene: &Scene) -> Vec<f64> {
    let cam = RayCamera::new(&scene.camera, W, H);
    let n = 24;
    let mut out = Vec::new();
    for j in 0..H {
        for i in 0..W {
            let mut hits = 0;
            for b in 0..n {
                for a in 0..n {
                    let x = i as f64 + (a as f64 + 0.5) / n as f64;
                    let y = j as f64 + (b as f64 + 0.5) / n as f64;
                    hits += first_hit(shape, cam.eye, cam.dir_at(x, y), 100.0).is_some() as u32;
                }
            }
            out.push(hits as f64 / (n * n) as f64);
        }
    }
    out
}

#[test]
fn cone_coverage_matches_the_exact_fraction_on_silhouettes() {
    let cases = [
        (
            "sphere",
            r#"{"type": "sphere", "radius": 1}"#,
            Shape::Sphere(1.0),
            [0.0, 0.0, 4.0],
        ),
        (
            "rotated box",
            r#"{"type": "transform", "rotate": [25, 30, 10], "child": {"type": "box", "half_extents": [0.8, 0.6, 0.7]}}"#,
            xf(
                [0.0; 3],
                [25.0, 30.0, 10.0],
                1.0,
                Shape::Box(DVec3::new(0.8, 0.6, 0.7)),
            ),
            [0.3, 0.4, 4.0],
        ),
        (
            "thin torus",
            r#"{"type": "transform", "rotate": [70, 0, 15], "child": {"type": "torus", "major_radius": 1.1, "minor_radius": 0.06}}"#,
            xf([0.0; 3], [70.0, 0.0, 15.0], 1.0, Shape::Torus(1.1, 0.06)),
            [0.0, 0.0, 4.0],
        ),
    ];
    for (name, root, shape, eye) in cases {
        let scene = scene_of(root, eye);
        let exact = exact_coverage(&shape, &scene);
        let edges: Vec<usize> = (0..exact.len())
            .filter(|&k| exact[k] > 1e-3 && exact[k] < 1.0 - 1e-3)
            .collect();
        assert!(edges.len() > 20, "{name}: only {} edge pixels", edges.len());
        let mae = |f: &Frame| {
            edges
                .iter()
                .map(|&k| (f.alpha[k] as f64 - exact[k]).abs())
                .sum::<f64>()
                / edges.len() as f64
        };
        let cone = render_with(&scene, AaMode::Cone, W, H);
        let none = render_with(&scene, AaMode::None, W, H);
        let ss4 = render_with(&scene, AaMode::Supersample(4), W, H);
        let (e_cone, e_none, e_ss4) = (mae(&cone), mae(&none), mae(&ss4));
        eprintln!(
            "{name}: {} edge pixels, mean |coverage error|: cone {e_cone:.4}, none {e_none:.4}, ss:4 {e_ss4:.4}",
            edges.len()
        );
        assert!(e_cone <= 0.03, "{name}: cone coverage error {e_cone}");
        // Away from edges coverage is exact.
        for k in 0..exact.len() {
            if exact[k] == 0.0 || exact[k] == 1.0 {
                let (i, j) = (k as i64 % W as i64, k as i64 / W as i64);
                let near_edge = (-1..=1).any(|dj: i64| {
                    (-1..=1).any(|di: i64| {
                        let (x, y) = (i + di, j + dj);
                        x >= 0
                            && y >= 0
                            && x < W as i64
                            && y < H as i64
                            && exact[(y * W as i64 + x) as usize] != exact[k]
                    })
                });
                if !near_edge {
                    assert_eq!(
                        cone.alpha[k] as f64, exact[k],
                        "{name}: pixel {k} away from edges"
                    );
                }
            }
        }
    }
}

fn psnr(a: &Frame, b: &Frame) -> f64 {
    let enc = |x: f32| zeno::export::png::srgb_encode(x) as f64;
    let mut se = 0.0;
    for (p, q) in a.color.iter().zip(&b.color) {
        for c in 0..3 {
            se += (enc(p[c]) - enc(q[c])).powi(2);
        }
    }
    let mse = se / (a.color.len() * 3) as f64;
    10.0 * (1.0 / mse.max(1e-12)).log10()
}

#[test]
fn cone_tracing_approaches_supersampling_on_asset_scenes() {
    let dir = env!("CARGO_MANIFEST_DIR");
    for name in ["sphere", "nine-spheres", "tori-blend", "creases-cube"] {
        let scene = load_file(std::path::Path::new(&format!(
            "{dir}/assets/scenes/{name}.json"
        )))
        .unwrap();
        let reference = render_with(&scene, AaMode::Supersample(8), W, H);
        let cone = render_with(&scene, AaMode::Cone, W, H);
        let none = render_with(&scene, AaMode::None, W, H);
        let (p_cone, p_none) = (psnr(&cone, &reference), psnr(&none, &reference));
        eprintln!("{name}: PSNR against ss:8, cone {p_cone:.2} dB, none {p_none:.2} dB");
        assert!(
            p_cone > p_none,
            "{name}: cone ({p_cone} dB) no better than none ({p_none} dB)"
        );
        assert!(p_cone >= 30.0, "{name}: cone only {p_cone} dB from ss:8");
    }
}

#[test]
fn antialiasing_changes_nothing_where_no_silhouette_is_in_a_cone() {
    // A ground plane that fills the view: no silhouettes anywhere.
    let scene = scene_of(
        r#"{"type": "union", "children": [{"type": "plane", "normal": [0, 1, 0], "offset": -1, "color": [0.6, 0.5, 0.4]}]}"#,
        [0.0, 3.0, 0.5],
    );
    let none = render_with(&scene, AaMode::None, W, H);
    let cone = render_with(&scene, AaMode::Cone, W, H);
    assert!(none.alpha.iter().all(|&a| a == 1.0));
    assert_eq!(none.color, cone.color);
    assert_eq!(none.alpha, cone.alpha);
    assert_eq!(none.depth, cone.depth);
    assert_eq!(none.steps, cone.steps);
}
