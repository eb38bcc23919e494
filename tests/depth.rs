//! Depth maps of analytic scenes against ray intersections computed here in closed form
//! (quadrics and slabs; the torus by bracketing the roots of its quartic), CSG by interval
//! arithmetic on the ray: no pixel may hit beyond the true first hit (tunnelling), hit and
//! miss agree away from silhouettes, and the 99th-percentile depth error is at most 0.01 of a
//! pixel footprint at epsilon 1e-3.

mod common;

use common::{Shape, first_hit, xf};
use glam::DVec3;
use std::sync::atomic::AtomicBool;
use zeno::compile::compile;
use zeno::scene::from_json_str;
use zeno::trace::{RayCamera, RenderOptions, render};

struct Case {
    name: &'static str,
    root: &'static str,
    shape: Shape,
    eye: [f64; 3],
}

fn cases() -> Vec<Case> {
    vec![
        Case {
            name: "union of transformed primitives over a floor slab",
            root: r#"{"type": "union", "children": [
                {"type": "intersection", "children": [
                    {"type": "plane", "normal": [0, 2, 0], "offset": -1},
                    {"type": "box", "half_extents": [4, 3, 4]}]},
                {"type": "transform", "translate": [-1.2, 0, 0], "child": {"type": "sphere", "radius": 0.8}},
                {"type": "transform", "translate": [1.2, 0.1, 0.3], "rotate": [20, 35, -10], "scale": 0.7,
                 "child": {"type": "box", "half_extents": [0.9, 0.6, 0.8]}}]}"#,
            shape: Shape::Union(vec![
                Shape::Inter(vec![
                    Shape::Plane(DVec3::Y, -1.0),
                    Shape::Box(DVec3::new(4.0, 3.0, 4.0)),
                ]),
                xf([-1.2, 0.0, 0.0], [0.0; 3], 1.0, Shape::Sphere(0.8)),
                xf(
                    [1.2, 0.1, 0.3],
                    [20.0, 35.0, -10.0],
                    0.7,
                    Shape::Box(DVec3::new(0.9, 0.6, 0.8)),
                ),
            ]),
            eye: [0.5, 3.5, 5.0],
        },
        Case {
            name: "torus, capped cylinder and capsule",
            root: r#"{"type": "union", "children": [
                {"type": "transform", "rotate": [60, 0, 20], "child": {"type": "torus", "major_radius": 1.0, "minor_radius": 0.3}},
                {"type": "transform", "translate": [2.2, 0, -0.5], "rotate": [0, 0, 30], "child": {"type": "cylinder", "radius": 0.5, "half_height": 0.9}},
                {"type": "capsule", "a": [-2.4, -0.6, 0.2], "b": [-1.6, 0.9, -0.4], "radius": 0.35}]}"#,
            shape: Shape::Union(vec![
                xf([0.0; 3], [60.0, 0.0, 20.0], 1.0, Shape::Torus(1.0, 0.3)),
                xf(
                    [2.2, 0.0, -0.5],
                    [0.0, 0.0, 30.0],
                    1.0,
                    Shape::Cylinder(0.5, 0.9),
                ),
                Shape::Capsule(
                    DVec3::new(-2.4, -0.6, 0.2),
                    DVec3::new(-1.6, 0.9, -0.4),
                    0.35,
                ),
            ]),
            eye: [0.3, 1.2, 6.0],
        },
        Case {
            name: "intersection and difference under transforms",
            root: r#"{"type": "union", "children": [
                {"type": "transform", "translate": [-1.1, 0, 0], "rotate": [0, 30, 0],
                 "child": {"type": "intersection", "children": [
                    {"type": "box", "half_extents": [0.8, 0.8, 0.8]},
                    {"type": "sphere", "radius": 1.05}]}},
                {"type": "transform", "translate": [1.1, 0, 0], "rotate": [25, -20, 0], "scale": 1.2,
                 "child": {"type": "difference", "children": [
                    {"type": "box", "half_extents": [0.6, 0.6, 0.6]},
                    {"type": "sphere", "radius": 0.75},
                    {"type": "transform", "translate": [0, 0.6, 0], "child": {"type": "cylinder", "radius": 0.25, "half_height": 0.5}}]}}]}"#,
            shape: Shape::Union(vec![
                xf(
                    [-1.1, 0.0, 0.0],
                    [0.0, 30.0, 0.0],
                    1.0,
                    Shape::Inter(vec![Shape::Box(DVec3::splat(0.8)), Shape::Sphere(1.05)]),
                ),
                xf(
                    [1.1, 0.0, 0.0],
                    [25.0, -20.0, 0.0],
                    1.2,
                    Shape::Diff(vec![
                        Shape::Box(DVec3::splat(0.6)),
                        Shape::Sphere(0.75),
                        xf([0.0, 0.6, 0.0], [0.0; 3], 1.0, Shape::Cylinder(0.25, 0.5)),
                    ]),
                ),
            ]),
            eye: [0.8, 2.0, 5.0],
        },
    ]
}

#[test]
fn depth_maps_match_closed_form_intersections() {
    let (w, h) = (160u32, 120u32);
    for case in cases() {
        let doc = format!(
            r#"{{"format": "zeno-scene", "version": 1,
                "camera": {{"eye": {:?}, "target": [0, 0, 0], "up": [0, 1, 0], "fov_y": 45}},
                "render": {{"max_steps": 1024, "max_distance": 100, "epsilon": 1e-3}},
                "root": {}}}"#,
            case.eye, case.root
        );
        let scene = from_json_str(&doc, case.name).unwrap();
        let prog = compile(&scene.root, 100.0);
        let mut opts = RenderOptions::from_scene(&scene);
        opts.width = w;
        opts.height = h;
        let frame = render(&scene, &prog, &opts, &AtomicBool::new(false)).unwrap();
        let cam = RayCamera::new(&scene.camera, w, h);
        let reference: Vec<Option<f64>> = (0..h)
            .flat_map(|j| (0..w).map(move |i| (i, j)))
            .map(|(i, j)| first_hit(&case.shape, cam.eye, cam.ray(i, j), 100.0))
            .collect();
        let at = |i: i64, j: i64| reference[(j * w as i64 + i) as usize].is_some();
        let mut errors = Vec::new();
        let (mut mismatches, mut tunnels) = (Vec::new(), Vec::new());
        for j in 0..h as i64 {
            for i in 0..w as i64 {
                let k = (j * w as i64 + i) as usize;
                let got = frame.depth[k];
                let hit = got.is_finite();
                let silhouette = (-1..=1).any(|dj: i64| {
                    (-1..=1).any(|di: i64| {
                        let (x, y) = (i + di, j + dj);
                        x >= 0 && y >= 0 && x < w as i64 && y < h as i64 && at(x, y) != at(i, j)
                    })
                });
                if let (true, Some(t)) = (hit, reference[k]) {
                    // The tracer stops short of the surface; f32 storage rounds by 2^-24.
                    if got as f64 > t * (1.0 + 1e-6) + 1e-9 {
                        tunnels.push((i, j, got, t));
                    }
                    errors.push((t - got as f64).abs() / (t * cam.pixel_angle));
                }
                if hit != reference[k].is_some() && !silhouette {
                    mismatches.push((i, j, got, reference[k]));
                }
            }
        }
        assert!(
            tunnels.is_empty(),
            "{}: tunnelled at {:?}",
            case.name,
            &tunnels[..tunnels.len().min(5)]
        );
        assert!(
            mismatches.is_empty(),
            "{}: hit/miss differ away from silhouettes at {:?}",
            case.name,
            &mismatches[..mismatches.len().min(5)]
        );
        errors.sort_by(f64::total_cmp);
        assert!(
            errors.len() > (w * h / 10) as usize,
            "{}: too few hits",
            case.name
        );
        let p99 = errors[errors.len() * 99 / 100];
        eprintln!(
            "{}: {} hits, p99 depth error {p99:.2e} footprints, max {:.2e}",
            case.name,
            errors.len(),
            errors.last().unwrap()
        );
        assert!(
            p99 <= 0.01,
            "{}: p99 depth error {p99} footprints",
            case.name
        );
    }
}
