//! The numerical stability suite (`zeno stress`): scenes generated here that attack both
//! tracers — extreme scales, a far camera, grazing rays, sheets and shells 1e-5 thick, nearly
//! tangent CSG, huge and deep trees, deformations at the edge of their domains, 12 octaves of
//! noise, a camera inside a solid, extreme epsilons and step limits — checked for tunnelling
//! (a hit beyond the true first crossing), NaN or infinite values, non-finite normals, step-limit
//! rays, and GPU f32 against CPU f64 depth agreement.
//!
//! The true first crossing is found by certified bisection on the sign of f along the ray:
//! every node's value has Lipschitz constant <= 1, so an interval [a, b] with
//! |f(a)| + |f(b)| > b − a holds no root and is skipped; others are split.

use crate::compile::{Program, compile};
use crate::eval::Evaluator;
use crate::gpu::{GpuContext, PresentMode, Renderer, SceneUpload};
use crate::scene::{Scene, from_json_str};
use crate::trace::{RayCamera, RenderOptions, render};
use glam::DVec3;
use std::sync::atomic::AtomicBool;

/// One generated scene.
pub struct Case {
    pub name: String,
    pub scene: Scene,
}

/// What one tracer did on one case.
#[derive(Clone, Debug, Default)]
pub struct Report {
    pub case: String,
    pub tracer: &'static str,
    pub pixels: usize,
    pub hits: usize,
    pub tunnelled: usize,
    pub non_finite: usize,
    pub non_finite_normals: usize,
    /// Rays the step limit left undecided (`trace::decide`): background.
    pub step_limited: usize,
    /// Common hits whose GPU depth is within 1e-4 relative of the CPU's (GPU rows only).
    pub depth_agreement: Option<f64>,
    /// Rays whose true first crossing could not be certified within the evaluation budget.
    pub inconclusive: usize,
}

impl Report {
    pub fn failed(&self) -> bool {
        self.tunnelled > 0 || self.non_finite > 0 || self.non_finite_normals > 0
    }
}

fn doc(camera: &str, render: &str, root: &str) -> String {
    format!(
        r#"{{"format": "zeno-scene", "version": 1, "camera": {camera}, "render": {render},
            "lights": [{{"type": "directional", "direction": [-0.4, -1, -0.3]}}], "root": {root}}}"#
    )
}

fn cam(eye: [f64; 3], target: [f64; 3]) -> String {
    format!(r#"{{"eye": {eye:?}, "target": {target:?}, "up": [0, 1, 0], "fov_y": 40}}"#)
}

fn settings(max_distance: f64, epsilon: f64, max_steps: u32) -> String {
    format!(
        r#"{{"max_distance": {max_distance:e}, "epsilon": {epsilon:e}, "max_steps": {max_steps}}}"#
    )
}

/// The suite's scenes; `quick` keeps the large trees small enough for the test suite.
pub fn cases(quick: bool) -> Vec<Case> {
    let mut out = Vec::new();
    let mut add = |name: &str, text: String| {
        let scene =
            from_json_str(&text, name).unwrap_or_else(|e| panic!("stress case {name}: {e}"));
        out.push(Case {
            name: name.to_string(),
            scene,
        });
    };
    for s in [1e-4, 1e-2, 1.0, 1e2, 1e4] {
        add(
            &format!("scale {s:e}"),
            doc(
                &cam([s * 0.5, s * 0.8, s * 4.0], [0.0, 0.0, 0.0]),
                &settings(s * 100.0, 1e-3, 512),
                &format!(
                    r#"{{"type": "union", "children": [{{"type": "sphere", "radius": {s:e}}},
                        {{"type": "transform", "translate": [{:e}, 0, 0], "child": {{"type": "box", "half_extents": [{:e}, {:e}, {:e}], "rounding": {:e}}}}}]}}"#,
                    1.5 * s,
                    0.4 * s,
                    0.6 * s,
                    0.4 * s,
                    0.05 * s
                ),
            ),
        );
    }
    add(
        "camera 1e5 from the origin",
        doc(
            &cam([0.0, 2e4, 1e5], [0.0, 0.0, 0.0]),
            &settings(3e5, 1e-3, 1024),
            r#"{"type": "union", "children": [{"type": "sphere", "radius": 3000}, {"type": "plane", "normal": [0, 1, 0], "offset": -3000}]}"#,
        ),
    );
    add(
        "grazing rays along a plane",
        doc(
            &cam([0.0, 0.02, 6.0], [0.0, 0.0, -10.0]),
            &settings(100.0, 1e-3, 2048),
            r#"{"type": "plane", "normal": [0, 1, 0], "offset": 0}"#,
        ),
    );
    add(
        "grazing silhouettes",
        doc(
            &cam([0.0, 0.0, 5.0], [1.0, 0.0, 0.0]),
            &settings(100.0, 1e-3, 2048),
            r#"{"type": "union", "children": [{"type": "sphere", "radius": 1}, {"type": "transform", "translate": [2.2, 0, 0], "child": {"type": "torus", "major_radius": 0.8, "minor_radius": 0.05}}]}"#,
        ),
    );
    add(
        "sheets and shells 1e-5 thick",
        doc(
            &cam([0.6, 0.9, 3.0], [0.0, 0.0, 0.0]),
            &settings(100.0, 1e-3, 2048),
            r#"{"type": "union", "children": [
                {"type": "difference", "children": [{"type": "shell", "thickness": 1e-5, "child": {"type": "sphere", "radius": 0.8}},
                                                    {"type": "transform", "translate": [0, 0, 1], "child": {"type": "sphere", "radius": 0.7}}]},
                {"type": "transform", "translate": [0, -1, 0], "child": {"type": "box", "half_extents": [2, 1e-5, 2]}}]}"#,
        ),
    );
    add(
        "nearly tangent CSG",
        doc(
            &cam([0.0, 0.5, 4.0], [0.0, 0.0, 0.0]),
            &settings(100.0, 1e-3, 2048),
            r#"{"type": "union", "children": [
                {"type": "transform", "translate": [-0.5, 0, 0], "child": {"type": "sphere", "radius": 0.5}},
                {"type": "transform", "translate": [0.500000001, 0, 0], "child": {"type": "sphere", "radius": 0.5}},
                {"type": "difference", "children": [{"type": "transform", "translate": [0, 1, 0], "child": {"type": "sphere", "radius": 0.4}},
                                                    {"type": "transform", "translate": [0, 1.0000000001, 0], "child": {"type": "sphere", "radius": 0.4}}]},
                {"type": "intersection", "children": [{"type": "transform", "translate": [0, -1, 0], "child": {"type": "sphere", "radius": 0.4}},
                                                      {"type": "transform", "translate": [0.7999999999, -1, 0], "child": {"type": "sphere", "radius": 0.4}}]}]}"#,
        ),
    );
    let n = if quick { 300 } else { 10_000 };
    let side = (n as f64).sqrt().ceil() as usize;
    let spheres: Vec<String> = (0..n)
        .map(|i| {
            let (x, z) = ((i % side) as f64, (i / side) as f64);
            format!(
                r#"{{"type": "transform", "translate": [{:.4}, 0, {:.4}], "child": {{"type": "sphere", "radius": 0.3}}}}"#,
                x - side as f64 / 2.0,
                z - side as f64 / 2.0
            )
        })
        .collect();
    add(
        &format!("{} nodes", 2 * n + 1),
        doc(
            &cam([0.0, side as f64 * 0.6, side as f64 * 0.7], [0.0, 0.0, 0.0]),
            &settings(1000.0, 1e-3, 1024),
            &format!(
                r#"{{"type": "union", "children": [{}]}}"#,
                spheres.join(",")
            ),
        ),
    );
    let depth = if quick { 200 } else { 1000 };
    let mut nested = String::from(r#"{"type": "sphere", "radius": 1}"#);
    for i in 0..depth {
        nested = if i % 2 == 0 {
            format!(r#"{{"type": "transform", "rotate": [0, 0.36, 0], "child": {nested}}}"#)
        } else {
            format!(r#"{{"type": "offset", "distance": 0.0001, "child": {nested}}}"#)
        };
    }
    add(
        &format!("{depth}-deep nesting"),
        doc(
            &cam([0.0, 1.0, 4.0], [0.0, 0.0, 0.0]),
            &settings(100.0, 1e-3, 1024),
            &nested,
        ),
    );
    add(
        "twist and taper at the edge of their domains",
        doc(
            &cam([0.0, 1.0, 5.0], [0.0, 0.0, 0.0]),
            &settings(100.0, 1e-3, 2048),
            r#"{"type": "union", "children": [
                {"type": "transform", "translate": [-1.2, 0, 0], "child": {"type": "twist", "rate": 170, "bound_radius": 0.708,
                    "child": {"type": "box", "half_extents": [0.5, 1, 0.5]}}},
                {"type": "transform", "translate": [1.2, -1, 0], "child": {"type": "taper", "axis": "y", "start_scale": 1, "end_scale": 0.02, "length": 2,
                    "child": {"type": "cylinder", "radius": 0.6, "half_height": 0.99}}}]}"#,
        ),
    );
    add(
        "noise with 12 octaves",
        doc(
            &cam([0.0, 0.0, 3.5], [0.0, 0.0, 0.0]),
            &settings(100.0, 1e-3, 4096),
            r#"{"type": "displace", "amplitude": 0.15, "frequency": 2, "octaves": 12, "beta": 1, "child": {"type": "sphere", "radius": 1}}"#,
        ),
    );
    add(
        "camera inside a solid",
        doc(
            &cam([0.0, 0.0, 0.0], [0.0, 0.0, -1.0]),
            &settings(100.0, 1e-3, 1024),
            r#"{"type": "union", "children": [{"type": "sphere", "radius": 3}, {"type": "transform", "translate": [0, 0, -1.5], "child": {"type": "box", "half_extents": [0.3, 0.3, 0.3]}}]}"#,
        ),
    );
    for eps in [1e-7, 1.0] {
        add(
            &format!("epsilon {eps:e}"),
            doc(
                &cam([0.0, 1.0, 4.0], [0.0, 0.0, 0.0]),
                &settings(100.0, eps, 4096),
                r#"{"type": "blend", "radius": 0.3, "children": [{"type": "sphere", "radius": 1}, {"type": "transform", "translate": [1, 0.3, 0], "child": {"type": "torus", "major_radius": 0.6, "minor_radius": 0.2}}]}"#,
            ),
        );
    }
    add(
        "rays that hit the step limit",
        doc(
            &cam([0.0, 0.3, 6.0], [0.0, 0.0, 0.0]),
            &settings(100.0, 1e-3, 6),
            r#"{"type": "union", "children": [{"type": "plane", "normal": [0, 1, 0], "offset": -1}, {"type": "sphere", "radius": 1}]}"#,
        ),
    );
    out
}

/// What certified bisection found along a ray.
#[derive(Copy, Clone, Debug, PartialEq)]
pub enum Crossing {
    /// f keeps the sign it has at the origin over the whole interval.
    None,
    /// The first sign change, to within 1e-12 of the interval's scale.
    At(f64),
    /// The evaluation budget ran out before the answer was certain.
    Inconclusive,
}

/// The first t in [0, t_max] where f changes sign from its value at t = 0, certified by the
/// Lipschitz bound: intervals are examined front to back, skipped when they cannot hold a
/// root, and split otherwise.
pub fn first_crossing(ev: &mut Evaluator, o: DVec3, d: DVec3, t_max: f64) -> Crossing {
    let f0 = ev.eval(o);
    let inside = f0 < 0.0;
    let side = |f: f64| if inside { f < 0.0 } else { f >= 0.0 };
    let mut budget = 200_000;
    let min_width = 1e-12 * (1.0 + t_max + o.length());
    // A stack holding the intervals still to examine, the frontmost on top.
    let mut stack = vec![(0.0, f0, t_max, ev.eval(o + d * t_max))];
    while let Some((a, fa, b, fb)) = stack.pop() {
        budget -= 1;
        if budget == 0 {
            return Crossing::Inconclusive;
        }
        let crosses = !side(fb);
        if b - a <= min_width {
            if crosses {
                return Crossing::At(b);
            }
            continue;
        }
        // With Lipschitz constant 1, no root hides where |f(a)| + |f(b)| > b - a (and a sign
        // change forces |f(a)| + |f(b)| <= b - a, so crossing intervals are always split).
        if !crosses && fa.abs() + fb.abs() > (b - a) * (1.0 + 1e-12) {
            continue;
        }
        let m = 0.5 * (a + b);
        let fm = ev.eval(o + d * m);
        stack.push((m, fm, b, fb));
        stack.push((a, fa, m, fm));
    }
    Crossing::None
}

struct Depths<'a> {
    depth: &'a [f32],
    /// Additional tolerance per hit (f32 tracers carry rounding).
    relative_slack: f64,
}

fn check_depths(case: &Case, prog: &Program, cam: &RayCamera, d: &Depths, r: &mut Report) {
    let mut ev = Evaluator::new(prog);
    let mp_eps = case.scene.render.epsilon();
    for j in 0..cam.height {
        for i in 0..cam.width {
            let k = (j * cam.width + i) as usize;
            let t = d.depth[k] as f64;
            if d.depth[k].is_nan() {
                r.non_finite += 1;
                continue;
            }
            if !t.is_finite() {
                continue;
            }
            r.hits += 1;
            let dir = cam.ray(i, j);
            // The tracer stops within its threshold of the surface, before or (rounding) just
            // after it: a hit beyond the true crossing by more than that is a tunnel.
            let tol = (mp_eps * t * cam.pixel_angle).max(1e-7) * 4.0 + d.relative_slack * t;
            match first_crossing(&mut ev, cam.eye, dir, t + tol) {
                Crossing::At(tc) if t > tc + tol => r.tunnelled += 1,
                Crossing::Inconclusive => r.inconclusive += 1,
                _ => {}
            }
        }
    }
}

/// Runs one case on the CPU (f64 reference) and, given a device, on the GPU.
pub fn run_case(case: &Case, size: (u32, u32), gpu: Option<&GpuContext>) -> Vec<Report> {
    let scene = &case.scene;
    let prog = compile(&scene.root, scene.render.max_distance());
    let mut opts = RenderOptions::from_scene(scene);
    opts.width = size.0;
    opts.height = size.1;
    let cam = RayCamera::new(&scene.camera, size.0, size.1);
    let mut out = Vec::new();
    let cpu = render(scene, &prog, &opts, &AtomicBool::new(false)).expect("not cancelled");
    let mut r = Report {
        case: case.name.clone(),
        tracer: "cpu",
        pixels: cpu.depth.len(),
        step_limited: cpu.stats.undecided_rays as usize,
        ..Default::default()
    };
    r.non_finite += cpu
        .color
        .iter()
        .flatten()
        .filter(|v| !v.is_finite())
        .count();
    r.non_finite_normals = cpu
        .normal
        .iter()
        .flatten()
        .filter(|v| !v.is_finite())
        .count();
    check_depths(
        case,
        &prog,
        &cam,
        &Depths {
            depth: &cpu.depth,
            relative_slack: 1e-9,
        },
        &mut r,
    );
    out.push(r);
    // Large programs get looped code (compile/wgsl/looped.rs), so every case runs on both.
    if let Some(ctx) = gpu {
        let mut renderer = Renderer::new(ctx);
        let report = renderer.set_scene(&SceneUpload::new(scene, &prog));
        let mut r = Report {
            case: case.name.clone(),
            tracer: "gpu",
            pixels: cpu.depth.len(),
            ..Default::default()
        };
        if let Some(e) = report.error {
            eprintln!(
                "zeno: stress: {}: the GPU shader failed to build: {e}",
                case.name
            );
            r.non_finite = usize::MAX; // a shader that does not build fails the case
            out.push(r);
            return out;
        }
        renderer.set_size(size.0, size.1);
        renderer.render_pass(1);
        renderer.present(PresentMode::Shaded, 1.0);
        let g = renderer.read_frame();
        r.step_limited = g
            .steps
            .iter()
            .filter(|s| *s & crate::gpu::heat::STEP_LIMIT_FLAG != 0)
            .count();
        // f32 positions carry about 2^-24 of the distance travelled, relative.
        check_depths(
            case,
            &prog,
            &cam,
            &Depths {
                depth: &g.depth,
                relative_slack: 4e-6,
            },
            &mut r,
        );
        let (mut common, mut close) = (0usize, 0usize);
        for (a, b) in g.depth.iter().zip(&cpu.depth) {
            if a.is_finite() && b.is_finite() {
                common += 1;
                close += (((a - b) / b).abs() <= 1e-4) as usize;
            }
        }
        r.depth_agreement = Some(if common == 0 {
            1.0
        } else {
            close as f64 / common as f64
        });
        out.push(r);
    }
    out
}

/// The report table printed by `zeno stress`.
pub fn table(reports: &[Report]) -> String {
    let mut s = format!(
        "{:<46} {:<4} {:>6} {:>6} {:>9} {:>9} {:>8} {:>10} {:>8} {:>12}\n",
        "case",
        "",
        "pixels",
        "hits",
        "tunnelled",
        "nan/inf",
        "normals",
        "step limit",
        "uncert.",
        "gpu~cpu 1e-4"
    );
    for r in reports {
        s.push_str(&format!(
            "{:<46} {:<4} {:>6} {:>6} {:>9} {:>9} {:>8} {:>10} {:>8} {:>12}\n",
            r.case,
            r.tracer,
            r.pixels,
            r.hits,
            r.tunnelled,
            r.non_finite,
            r.non_finite_normals,
            r.step_limited,
            r.inconclusive,
            r.depth_agreement
                .map(|a| format!("{:.2}%", a * 100.0))
                .unwrap_or_else(|| "-".into())
        ));
    }
    s
}

/// The JSON report.
pub fn json(reports: &[Report]) -> serde_json::Value {
    serde_json::Value::Array(
        reports
            .iter()
            .map(|r| {
                serde_json::json!({
                    "case": r.case, "tracer": r.tracer, "pixels": r.pixels, "hits": r.hits,
                    "tunnelled": r.tunnelled, "non_finite": r.non_finite,
                    "non_finite_normals": r.non_finite_normals, "step_limited": r.step_limited,
                    "inconclusive": r.inconclusive, "gpu_depth_agreement": r.depth_agreement,
                })
            })
            .collect(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn prog(root: &str) -> Program {
        let s = from_json_str(
            &doc(
                &cam([0.0, 0.0, 5.0], [0.0, 0.0, 0.0]),
                &settings(100.0, 1e-3, 512),
                root,
            ),
            "t",
        )
        .unwrap();
        compile(&s.root, 100.0)
    }

    #[test]
    fn certified_bisection_finds_thin_first_crossings() {
        let p = prog(
            r#"{"type": "union", "children": [{"type": "transform", "translate": [0, 0, 2], "child": {"type": "box", "half_extents": [1, 1, 1e-6]}}, {"type": "sphere", "radius": 1}]}"#,
        );
        let mut ev = Evaluator::new(&p);
        match first_crossing(&mut ev, DVec3::new(0.0, 0.0, 5.0), DVec3::NEG_Z, 10.0) {
            Crossing::At(t) => assert!((t - (3.0 - 1e-6)).abs() < 1e-9, "{t}"),
            other => panic!("{other:?}"),
        }
        // A ray that misses everything.
        assert_eq!(
            first_crossing(&mut ev, DVec3::new(0.0, 5.0, 5.0), DVec3::Y, 10.0),
            Crossing::None
        );
    }

    #[test]
    fn a_hit_beyond_the_surface_counts_as_tunnelling() {
        let case = Case {
            name: "sphere".into(),
            scene: from_json_str(
                &doc(
                    &cam([0.0, 0.0, 5.0], [0.0, 0.0, 0.0]),
                    &settings(100.0, 1e-3, 512),
                    r#"{"type": "sphere", "radius": 1}"#,
                ),
                "t",
            )
            .unwrap(),
        };
        let p = compile(&case.scene.root, 100.0);
        let cam = RayCamera::new(&case.scene.camera, 3, 3);
        // The centre pixel's true hit is at 4; claim 4.5 (through the sphere's front).
        let mut depth = vec![f32::INFINITY; 9];
        depth[4] = 4.5;
        let mut r = Report::default();
        check_depths(
            &case,
            &p,
            &cam,
            &Depths {
                depth: &depth,
                relative_slack: 0.0,
            },
            &mut r,
        );
        assert_eq!((r.hits, r.tunnelled), (1, 1));
        depth[4] = 3.9999;
        let mut r = Report::default();
        check_depths(
            &case,
            &p,
            &cam,
            &Depths {
                depth: &depth,
                relative_slack: 0.0,
            },
            &mut r,
        );
        assert_eq!((r.hits, r.tunnelled), (1, 0));
    }
}
