//! Hart's Table 2 (enhanced sphere tracing of a sphere, nine spheres and a plane, and the
//! logo) and the step-size histograms of Figs. 11 and 12, on the primary rays alone: shading
//! and shadows would add the same work to every row and hide the tracer's share.
//!
//! Hart's unenhanced baseline evaluates every object of the scene's list at every step, so
//! "None" here is the list march with no enhancement (for the logo that evaluates all 14
//! Bezier segments; `--accel none` instead keeps the tube's own nearest-hull-first search).

use crate::accel::objects::Objects;
use crate::eval::Evaluator;
use crate::scene::{Scene, asset_scene};
use crate::trace::RayCamera;
use crate::trace::list_march::{ListFlags, ListMarch};
use crate::trace::march::{MarchParams, march_observed};
use crate::trace::tracer::Tracer;
use rayon::prelude::*;
use std::time::Instant;

/// One row of Table 2 as measured here, with Hart's relative time beside it.
#[derive(Clone, Debug)]
pub struct Table2Row {
    pub scene: &'static str,
    pub enhancement: &'static str,
    pub hart_percent: f64,
    pub seconds: f64,
    pub node_evals: f64,
    pub mean_steps: f64,
    /// Time and node evaluations relative to the scene's "None" row, in percent.
    pub time_percent: f64,
    pub evals_percent: f64,
}

const NONE: ListFlags = ListFlags {
    bounds: false,
    triangle: false,
    convex: false,
};

/// Table 2's rows: scene, enhancement, flags, Hart's relative time in percent.
const ROWS: [(&str, &str, ListFlags, f64); 9] = [
    ("sphere", "None", NONE, 100.0),
    (
        "sphere",
        "Convexity",
        ListFlags {
            convex: true,
            ..NONE
        },
        69.0,
    ),
    ("nine-spheres", "None", NONE, 100.0),
    (
        "nine-spheres",
        "Convexity",
        ListFlags {
            convex: true,
            ..NONE
        },
        59.0,
    ),
    (
        "nine-spheres",
        "Triangle inequality",
        ListFlags {
            triangle: true,
            ..NONE
        },
        46.0,
    ),
    (
        "nine-spheres",
        "Both",
        ListFlags {
            convex: true,
            triangle: true,
            ..NONE
        },
        40.0,
    ),
    ("logo", "None", NONE, 100.0),
    (
        "logo",
        "Triangle inequality",
        ListFlags {
            triangle: true,
            ..NONE
        },
        73.0,
    ),
    (
        "logo",
        "Bounding spheres",
        ListFlags {
            bounds: true,
            ..NONE
        },
        21.0,
    ),
];

fn params(scene: &Scene, cam: &RayCamera, relax: f64) -> MarchParams {
    MarchParams {
        max_steps: scene.render.max_steps(),
        max_distance: scene.render.max_distance(),
        epsilon: scene.render.epsilon(),
        pixel_angle: cam.pixel_angle,
        relax,
    }
}

/// Traces every primary ray of `scene` with the list march under `flags`; the best of
/// `repeats` wall times, node evaluations and steps per pixel.
fn trace_primary(scene: &Scene, flags: ListFlags, w: u32, h: u32, repeats: u32) -> (f64, f64, f64) {
    let prog = super::program(scene);
    let objects = Objects::of(&prog);
    let cam = RayCamera::new(&scene.camera, w, h);
    let mp = params(scene, &cam, 1.0);
    let mut best = f64::INFINITY;
    let (mut nodes, mut steps) = (0u64, 0u64);
    for _ in 0..repeats.max(1) {
        let start = Instant::now();
        let (n, s) = (0..h)
            .into_par_iter()
            .map_init(
                || Tracer {
                    list: objects.as_ref().map(|o| ListMarch::new(o, flags)),
                    ..Tracer::plain(Evaluator::new(&prog))
                },
                |tr, j| {
                    let mut s = 0u64;
                    for i in 0..w {
                        s += tr.march(cam.eye, cam.ray(i, j), &mp).steps as u64;
                    }
                    (tr.take_counts().1, s)
                },
            )
            .reduce(|| (0, 0), |a, b| (a.0 + b.0, a.1 + b.1));
        best = best.min(start.elapsed().as_secs_f64());
        (nodes, steps) = (n, s);
    }
    let px = (w as f64 * h as f64).max(1.0);
    (best, nodes as f64 / px, steps as f64 / px)
}

/// Measures Table 2 at `w` x `h`.
pub fn table2(w: u32, h: u32, repeats: u32) -> Vec<Table2Row> {
    let mut rows: Vec<Table2Row> = Vec::new();
    for (name, enhancement, flags, hart_percent) in ROWS {
        let scene = asset_scene(name).expect("built-in asset");
        let (seconds, node_evals, mean_steps) = trace_primary(&scene, flags, w, h, repeats);
        let base = rows.iter().find(|r| r.scene == name).cloned();
        let (bt, be) = base
            .map(|b| (b.seconds, b.node_evals))
            .unwrap_or((seconds, node_evals));
        rows.push(Table2Row {
            scene: name,
            enhancement,
            hart_percent,
            seconds,
            node_evals,
            mean_steps,
            time_percent: 100.0 * seconds / bt,
            evals_percent: 100.0 * node_evals / be,
        });
    }
    rows
}

/// Step lengths of the primary rays of the single sphere (Figs. 11 and 12): unenhanced,
/// with convexity, and with every step halved (ω = 1/2, an underestimating bound).
pub struct StepSamples {
    /// The histograms' range: steps up to 1.25 times the eye's distance to the target (a
    /// missing ray's steps grow without bound on its way to the yonder sphere).
    pub range: f64,
    pub plain: Vec<f64>,
    pub convex: Vec<f64>,
    pub halved: Vec<f64>,
}

pub fn step_samples(w: u32, h: u32) -> StepSamples {
    let scene = asset_scene("sphere").expect("built-in asset");
    let prog = super::program(&scene);
    let objects = Objects::of(&prog).expect("a sphere is convex");
    let cam = RayCamera::new(&scene.camera, w, h);
    let mut ev = Evaluator::new(&prog);
    let mut list = ListMarch::new(
        &objects,
        ListFlags {
            convex: true,
            ..NONE
        },
    );
    let mut out = StepSamples {
        range: 1.25 * (scene.camera.eye - scene.camera.target).length(),
        plain: Vec::new(),
        convex: Vec::new(),
        halved: Vec::new(),
    };
    for j in 0..h {
        for i in 0..w {
            let dir = cam.ray(i, j);
            let mp = params(&scene, &cam, 1.0);
            march_observed(&mut ev, cam.eye, dir, &mp, &mut |s| out.plain.push(s));
            let half = params(&scene, &cam, 0.5);
            march_observed(&mut ev, cam.eye, dir, &half, &mut |s| out.halved.push(s));
            list.march_observed(cam.eye, dir, &mp, &mut |s| out.convex.push(s));
        }
    }
    out
}

/// Counts of `samples` in `bins` equal bins over [0, hi); samples beyond are left out.
pub fn histogram(samples: &[f64], hi: f64, bins: usize) -> Vec<u64> {
    let mut counts = vec![0u64; bins];
    for &s in samples {
        if (0.0..hi).contains(&s) {
            counts[((s / hi) * bins as f64) as usize % bins] += 1;
        }
    }
    counts
}
