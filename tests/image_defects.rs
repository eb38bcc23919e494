//! Final images without defects (issue 18): no ray painted as background because it ran out
//! of steps, on every asset, with and without cone antialiasing; the decision that settles
//! such rays is checked against closed-form intersections.

mod common;

use common::{Shape, first_hit, horizon_scene, worst_row_step};
use std::sync::atomic::AtomicBool;
use zeno::accel::AccelChoice;
use zeno::compile::compile;
use zeno::scene::{Scene, from_json_str, load_file};
use zeno::trace::{AaMode, Frame, RayCamera, RenderOptions, render};

fn assets() -> Vec<(String, Scene)> {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/scenes");
    let mut paths: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    paths.sort();
    paths
        .into_iter()
        .map(|p| {
            let name = p.file_stem().unwrap().to_string_lossy().into_owned();
            (name, load_file(&p).unwrap())
        })
        .collect()
}

/// The scene as `zeno render` draws it by default (accelerations on `auto`).
fn render_as_cli(scene: &Scene, aa: AaMode, w: u32, h: u32) -> Frame {
    render_with(scene, aa, w, h, "auto")
}

fn render_with(scene: &Scene, aa: AaMode, w: u32, h: u32, accel: &str) -> Frame {
    let prog = compile(&scene.root, scene.render.max_distance());
    let mut opts = RenderOptions::from_scene(scene);
    opts.width = w;
    opts.height = h;
    opts.aa = aa;
    opts.accel = AccelChoice::parse(accel)
        .unwrap()
        .resolve(&prog, w as u64 * h as u64);
    render(scene, &prog, &opts, &AtomicBool::new(false)).unwrap()
}

/// Pixels that show mostly background (coverage under a half) while all four neighbours are
/// fully covered: a hole inside an object's outline.
fn enclosed_holes(f: &Frame) -> Vec<(u32, u32)> {
    let (w, h) = (f.width as usize, f.height as usize);
    let full = |k: usize| f.alpha[k] >= 0.99;
    let mut out = Vec::new();
    for j in 1..h.saturating_sub(1) {
        for i in 1..w.saturating_sub(1) {
            let k = j * w + i;
            if f.alpha[k] < 0.5 && full(k - 1) && full(k + 1) && full(k - w) && full(k + w) {
                out.push((i as u32, j as u32));
            }
        }
    }
    out
}

/// Every asset at 160x120, with `--aa none` and `cone`: at most 0.01 % of the primary rays
/// stay undecided once the step limit stops them (`trace::decide`), and no background shows
/// through inside an outline.
#[test]
fn no_asset_shows_holes_where_rays_run_out_of_steps() {
    let (w, h) = (160, 120);
    let allowed = (w * h) as u64 / 10_000;
    let mut failures = Vec::new();
    for (name, scene) in assets() {
        for aa in [AaMode::None, AaMode::Cone] {
            let f = render_as_cli(&scene, aa, w, h);
            let holes = enclosed_holes(&f);
            eprintln!(
                "{name} {aa}: {} step-limited, {} undecided, holes {holes:?}",
                f.stats.nonconverged_rays, f.stats.undecided_rays
            );
            if f.stats.undecided_rays > allowed || !holes.is_empty() {
                failures.push(format!(
                    "{name} {aa}: {} undecided rays (at most {allowed}), holes at {holes:?}",
                    f.stats.undecided_rays
                ));
            }
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

/// Rays that the step limit stops (4 steps of the plain march, so that rays near the
/// silhouette of a sphere run out) are decided honestly: a decided hit lies within the pixel's cone of the
/// surface (the sphere's distance is exact), a miss really misses, and every ray that meets
/// the sphere is a hit. Without the decision the stopped rays would all be background.
#[test]
fn step_limited_rays_are_decided_by_the_cone_they_reach() {
    let doc = r#"{"format": "zeno-scene", "version": 1,
        "camera": {"eye": [0, 0.3, 5], "target": [0, 0, 0], "up": [0, 1, 0], "fov_y": 40},
        "render": {"max_steps": 4},
        "root": {"type": "sphere", "radius": 1}}"#;
    let scene = from_json_str(doc, "decide test").unwrap();
    let (w, h) = (96, 72);
    let f = render_with(&scene, AaMode::None, w, h, "none");
    let cam = RayCamera::new(&scene.camera, w, h);
    let cone = cam.pixel_angle / std::f64::consts::PI.sqrt();
    let sphere = Shape::Sphere(1.0);
    assert!(
        f.stats.nonconverged_rays > 100,
        "only {} rays stopped by 4 steps: the test would check nothing",
        f.stats.nonconverged_rays
    );
    let (mut hits, mut misses) = (0, 0);
    for j in 0..h {
        for i in 0..w {
            let k = (j * w + i) as usize;
            let dir = cam.ray(i, j);
            let truth = first_hit(&sphere, cam.eye, dir, 100.0);
            let t = f.depth[k] as f64;
            if t.is_finite() {
                let p = cam.eye + dir * t;
                let gap = p.length() - 1.0;
                // f32 depth: a few ulps of t on top of the cone's radius.
                assert!(
                    gap.abs() <= cone * t + 1e-6 * t,
                    "({i}, {j}) hit {gap} from the surface, cone {}",
                    cone * t
                );
                hits += 1;
            } else {
                assert!(
                    truth.is_none(),
                    "({i}, {j}) misses a sphere it meets at {truth:?}"
                );
                misses += 1;
            }
        }
    }
    assert!(hits > 0 && misses > 0);
    // The same rays with room to converge: every true intersection is still a hit.
    let mut roomy = scene.clone();
    roomy.render.max_steps = Some(512);
    let g = render_with(&roomy, AaMode::None, w, h, "none");
    for k in 0..(w * h) as usize {
        if g.depth[k].is_finite() {
            assert!(
                f.depth[k].is_finite(),
                "pixel {k}: a hit at 512 steps, a miss at 4"
            );
        }
    }
}

/// A clean horizon (`trace::yonder`): where the yonder sphere clips the ground, the plane
/// fades into the background across `FADE_ROWS` rows, so no two neighbouring rows below the
/// horizon differ by more than the contrast over `FADE_ROWS` (with a quarter to spare for
/// the columns at the side, whose rows cross the fade obliquely). A hard cut makes rows
/// differ by the whole contrast.
#[test]
fn the_ground_fades_into_the_background_before_the_yonder_sphere() {
    let scene = horizon_scene();
    let (w, h) = (160, 120);
    // The plane's colour: albedo x (ambient (0.5 + 0.5 n_y) + n · l) with n = l = up.
    let lit = 0.8 * (zeno::trace::shade::AMBIENT + 1.0);
    let contrast = lit - 0.05;
    let bound = 1.25 * contrast / zeno::trace::yonder::FADE_ROWS;
    for aa in [AaMode::None, AaMode::Cone] {
        let f = render_with(&scene, aa, w, h, "auto");
        let hits = f.depth.iter().filter(|d| d.is_finite()).count();
        assert!(
            hits > (w * h / 3) as usize,
            "{aa}: the plane fills the lower half"
        );
        let step = worst_row_step(&f.color, w as usize, h as usize);
        eprintln!("{aa}: worst mean row difference {step:.4}, bound {bound:.4}");
        assert!(step <= bound, "{aa}: rows differ by {step} (bound {bound})");
        // The plane itself is untouched away from the yonder sphere.
        let near = f.color[(h as usize - 1) * w as usize + w as usize / 2][0] as f64;
        assert!(
            (near - lit).abs() < 1e-3,
            "{aa}: near ground {near}, lit {lit}"
        );
    }
}

/// No dark dots on creases (`trace::shade::facing`): every hit's shading normal faces the
/// eye, on the default scene's carved cube (a box minus a sphere) and the crease assets, so
/// no pixel is shaded as the far side of its surface. Central differences straddling a
/// crease pointed away from the eye before (the carved cube's inner edges at 640x480).
#[test]
fn hits_are_shaded_with_normals_that_face_the_eye() {
    for (name, scene) in assets() {
        if !["default", "creases-cube", "creases-cylinders"].contains(&name.as_str()) {
            continue;
        }
        let (w, h) = (640, 480);
        let f = render_as_cli(&scene, AaMode::None, w, h);
        let cam = RayCamera::new(&scene.camera, w, h);
        let mut away = Vec::new();
        for j in 0..h {
            for i in 0..w {
                let k = (j * w + i) as usize;
                if !f.depth[k].is_finite() {
                    continue;
                }
                let n = f.normal[k].map(f64::from);
                let along = cam.ray(i, j).dot(n.into());
                // f32 normals: a few ulps of slack.
                if along > 1e-5 {
                    away.push((i, j, along));
                }
            }
        }
        assert!(
            away.is_empty(),
            "{name}: normals leaning away from the eye at {away:?}"
        );
    }
}

/// Antialiased hard shadows under cone tracing (`trace::shade::cone_shadow`): on the
/// shadow edge a bar outside the view casts across a floor seen from above (hard light,
/// the edge slanted against the pixel grid), the error of `--aa cone` against 16 x 16
/// supersamples is no worse than 4 x 4 supersampling's, and well under the jagged plain
/// picture's. The floor alone is in view, so every large step between neighbours is the
/// shadow's edge.
#[test]
fn hard_shadow_edges_are_antialiased_under_cone_tracing() {
    let doc = r#"{"format": "zeno-scene", "version": 1,
        "camera": {"eye": [0, 5, 0], "target": [0, 0, 0], "up": [0, 0, -1], "fov_y": 30},
        "background": [0.05, 0.06, 0.08],
        "lights": [{"type": "directional", "direction": [-1, -1, 0.3]}],
        "root": {"type": "union", "children": [
            {"type": "plane", "normal": [0, 1, 0], "offset": 0, "color": [0.8, 0.8, 0.8]},
            {"type": "transform", "translate": [3, 2, 0], "rotate": [0, 20, 0],
             "child": {"type": "box", "half_extents": [0.5, 0.1, 3]}}]}}"#;
    let scene = from_json_str(doc, "shadow edge test").unwrap();
    let (w, h) = (64, 48);
    let luma = |f: &Frame| -> Vec<f64> {
        f.color
            .iter()
            .map(|c| 0.2126 * c[0] as f64 + 0.7152 * c[1] as f64 + 0.0722 * c[2] as f64)
            .collect()
    };
    let truth = luma(&render_with(&scene, AaMode::Supersample(16), w, h, "none"));
    let (lo, hi) = truth
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(a, b), &v| (a.min(v), b.max(v)));
    // Edge pixels: their 3 x 3 neighbourhood spans a third of the contrast (the lit floor's
    // own gradient, specular included, spans far less over three pixels).
    let span = |k: usize| {
        let (x, y) = ((k % w as usize) as i64, (k / w as usize) as i64);
        let mut r = (f64::INFINITY, 0.0f64);
        for (dx, dy) in (-1..=1).flat_map(|dx| (-1..=1).map(move |dy| (dx, dy))) {
            let (u, v) = (x + dx, y + dy);
            if (0..w as i64).contains(&u) && (0..h as i64).contains(&v) {
                let t = truth[(v * w as i64 + u) as usize];
                r = (r.0.min(t), r.1.max(t));
            }
        }
        r.1 - r.0
    };
    let edge: Vec<usize> = (0..truth.len())
        .filter(|&k| span(k) > (hi - lo) / 3.0)
        .collect();
    assert!(edge.len() > 20, "only {} shadow-edge pixels", edge.len());
    let error = |aa: AaMode| {
        let l = luma(&render_with(&scene, aa, w, h, "none"));
        edge.iter().map(|&k| (l[k] - truth[k]).abs()).sum::<f64>() / edge.len() as f64
    };
    let (plain, cone, ss4) = (
        error(AaMode::None),
        error(AaMode::Cone),
        error(AaMode::Supersample(4)),
    );
    eprintln!(
        "shadow edge, {} pixels, contrast {:.3}: mean error none {plain:.4}, cone {cone:.4}, ss:4 {ss4:.4}",
        edge.len(),
        hi - lo
    );
    assert!(cone <= ss4, "cone {cone} against ss:4 {ss4}");
    assert!(cone < 0.5 * plain, "cone {cone} against none {plain}");
}

/// Soft shadows take the penumbra factor min d / (k t) over the whole shadow ray, not over
/// its samples, whose minimum jumps as they fall and drew contour rings on the floor inside
/// the default scene's carved cube. Against a dense march (steps of at most 0.002 t, so the
/// factor, whose slope along the ray is at most (1 + k) / (k t), moves by under
/// 0.002 (1 + k) / k = 0.027 between samples), the visibility of floor points inside and
/// around a carved cube is within 0.03.
#[test]
fn soft_shadows_take_the_least_penumbra_factor_along_the_ray() {
    let doc = r#"{"format": "zeno-scene", "version": 1,
        "camera": {"eye": [1.6, 1.2, 2.2], "target": [0, -0.1, 0], "up": [0, 1, 0], "fov_y": 40},
        "root": {"type": "union", "children": [
            {"type": "plane", "normal": [0, 1, 0], "offset": -0.5},
            {"type": "difference", "children": [
                {"type": "box", "half_extents": [0.5, 0.5, 0.5], "rounding": 0.04},
                {"type": "sphere", "radius": 0.66}]}]}}"#;
    let scene = from_json_str(doc, "carved cube").unwrap();
    let prog = compile(&scene.root, 100.0);
    let mut ev = zeno::eval::Evaluator::new(&prog);
    let (k, eps, far) = (0.08, 1e-4, 20.0);
    let to_light = glam::DVec3::new(0.5, 1.0, 0.35).normalize();
    let dense = |ev: &mut zeno::eval::Evaluator, o: glam::DVec3| {
        let (mut t, mut vis) = (0.0, 1.0f64);
        while t < far {
            let d = ev.eval(o + to_light * t);
            if d < eps {
                return 0.0;
            }
            if t > 0.0 {
                vis = vis.min(d / (k * t));
            }
            t += d.min(0.002 * t).max(1e-6);
        }
        vis
    };
    let (mut worst, mut penumbra) = (0.0f64, 0);
    for i in 0..40 {
        for j in 0..40 {
            let (x, z) = (-0.6 + 1.2 * i as f64 / 39.0, -0.6 + 1.2 * j as f64 / 39.0);
            let o = glam::DVec3::new(x, -0.5 + 4.0 * eps, z);
            if ev.eval(o) < eps {
                continue;
            }
            let want = dense(&mut ev, o);
            let got = zeno::trace::shade::shadow(&mut ev, o, to_light, far, eps, k, 100_000);
            if want > 0.05 && want < 0.95 {
                penumbra += 1;
            }
            worst = worst.max((got - want).abs());
        }
    }
    eprintln!(
        "soft shadow: worst difference {worst:.4} from the dense march, {penumbra} penumbra points"
    );
    assert!(penumbra > 100, "only {penumbra} points in penumbra");
    assert!(worst <= 0.03, "worst difference {worst}");
}
