//! The reference renderer: tiles traced in parallel (rayon), progress on stderr for long
//! renders, cancellation from code, and the per-pixel outputs of SCENE_FORMAT.md.

use super::camera::RayCamera;
use super::march::{MarchParams, Outcome, march};
use super::shade::{ShadeLight, shade};
use crate::compile::Program;
use crate::eval::Evaluator;
use crate::scene::Scene;
use glam::DVec3;
use rayon::prelude::*;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

const TILE: u32 = 16;

#[derive(Clone, Debug)]
pub struct RenderOptions {
    pub width: u32,
    pub height: u32,
    pub max_steps: u32,
    pub max_distance: f64,
    pub epsilon: f64,
    /// Worker threads (None: all cores).
    pub threads: Option<usize>,
    /// Show a progress bar on stderr once a render has run for a second.
    pub progress: bool,
}

impl RenderOptions {
    /// The scene's own render settings.
    pub fn from_scene(scene: &Scene) -> RenderOptions {
        let r = &scene.render;
        RenderOptions {
            width: r.width(),
            height: r.height(),
            max_steps: r.max_steps(),
            max_distance: r.max_distance(),
            epsilon: r.epsilon(),
            threads: None,
            progress: false,
        }
    }
}

#[derive(Clone, Debug, Default, PartialEq)]
pub struct RenderStats {
    pub width: u32,
    pub height: u32,
    pub seconds: f64,
    pub primary_rays: u64,
    /// All distance evaluations: primary rays, normals, colours and shadow rays.
    pub distance_evaluations: u64,
    pub mean_steps: f64,
    pub max_steps: u32,
    pub hit_fraction: f64,
    /// Primary rays stopped by the step limit.
    pub nonconverged_rays: u64,
}

/// A rendered image and its auxiliary outputs, row-major with row 0 at the top.
#[derive(Clone, Debug)]
pub struct Frame {
    pub width: u32,
    pub height: u32,
    /// Linear RGB.
    pub color: Vec<[f32; 3]>,
    /// Ray parameter of the first hit along the unit direction (+inf for a miss).
    pub depth: Vec<f32>,
    /// Distance evaluations of the primary ray of each pixel centre.
    pub steps: Vec<u32>,
    /// Unit surface normals (zero for a miss).
    pub normal: Vec<[f32; 3]>,
    pub stats: RenderStats,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Cancelled;

impl std::fmt::Display for Cancelled {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("render cancelled")
    }
}

impl std::error::Error for Cancelled {}

struct TileOut {
    x0: u32,
    y0: u32,
    w: u32,
    h: u32,
    color: Vec<[f32; 3]>,
    depth: Vec<f32>,
    steps: Vec<u32>,
    normal: Vec<[f32; 3]>,
    hits: u64,
    nonconverged: u64,
}

/// Renders `prog` (compiled from `scene`) with the CPU reference tracer.
pub fn render(
    scene: &Scene,
    prog: &Program,
    opts: &RenderOptions,
    cancel: &AtomicBool,
) -> Result<Frame, Cancelled> {
    let pool = match opts.threads {
        Some(n) => rayon::ThreadPoolBuilder::new()
            .num_threads(n.max(1))
            .build(),
        None => rayon::ThreadPoolBuilder::new().build(),
    };
    match pool {
        Ok(pool) => pool.install(|| render_in_pool(scene, prog, opts, cancel)),
        Err(_) => render_in_pool(scene, prog, opts, cancel),
    }
}

fn render_in_pool(
    scene: &Scene,
    prog: &Program,
    opts: &RenderOptions,
    cancel: &AtomicBool,
) -> Result<Frame, Cancelled> {
    let start = Instant::now();
    let (w, h) = (opts.width, opts.height);
    let cam = RayCamera::new(&scene.camera, w, h);
    let mp = MarchParams {
        max_steps: opts.max_steps,
        max_distance: opts.max_distance,
        epsilon: opts.epsilon,
        pixel_angle: cam.pixel_angle,
    };
    let lights: Vec<ShadeLight> = scene.lights().iter().map(ShadeLight::from_scene).collect();
    let background = scene.background();
    let tiles: Vec<(u32, u32)> = (0..h.div_ceil(TILE))
        .flat_map(|ty| (0..w.div_ceil(TILE)).map(move |tx| (tx * TILE, ty * TILE)))
        .collect();
    let evaluations = AtomicU64::new(0);
    let bar = indicatif::ProgressBar::hidden();
    bar.set_length(tiles.len() as u64);
    let shown = AtomicBool::new(false);

    let outs: Vec<Option<TileOut>> = tiles
        .par_iter()
        .map_init(
            || Evaluator::new(prog),
            |ev, &(x0, y0)| {
                if cancel.load(Ordering::Relaxed) {
                    return None;
                }
                ev.evaluations = 0;
                let out = render_tile(ev, &cam, &mp, &lights, background, x0, y0, w, h);
                evaluations.fetch_add(ev.evaluations, Ordering::Relaxed);
                if opts.progress {
                    bar.inc(1);
                    if start.elapsed() > Duration::from_secs(1)
                        && !shown.swap(true, Ordering::Relaxed)
                    {
                        bar.set_style(
                            indicatif::ProgressStyle::with_template(
                                "rendering {bar:40} {percent:>3}% eta {eta}",
                            )
                            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
                        );
                        bar.set_draw_target(indicatif::ProgressDrawTarget::stderr());
                    }
                }
                Some(out)
            },
        )
        .collect();
    bar.finish_and_clear();
    if cancel.load(Ordering::Relaxed) || outs.iter().any(Option::is_none) {
        return Err(Cancelled);
    }

    let n = (w as usize) * (h as usize);
    let mut frame = Frame {
        width: w,
        height: h,
        color: vec![[0.0; 3]; n],
        depth: vec![f32::INFINITY; n],
        steps: vec![0; n],
        normal: vec![[0.0; 3]; n],
        stats: RenderStats::default(),
    };
    let (mut hits, mut nonconverged) = (0u64, 0u64);
    for t in outs.into_iter().flatten() {
        hits += t.hits;
        nonconverged += t.nonconverged;
        for y in 0..t.h {
            let src = (y * t.w) as usize..((y + 1) * t.w) as usize;
            let dst = ((t.y0 + y) * w + t.x0) as usize;
            let len = t.w as usize;
            frame.color[dst..dst + len].copy_from_slice(&t.color[src.clone()]);
            frame.depth[dst..dst + len].copy_from_slice(&t.depth[src.clone()]);
            frame.steps[dst..dst + len].copy_from_slice(&t.steps[src.clone()]);
            frame.normal[dst..dst + len].copy_from_slice(&t.normal[src]);
        }
    }
    let total_steps: u64 = frame.steps.iter().map(|&s| s as u64).sum();
    frame.stats = RenderStats {
        width: w,
        height: h,
        seconds: start.elapsed().as_secs_f64(),
        primary_rays: n as u64,
        distance_evaluations: evaluations.load(Ordering::Relaxed),
        mean_steps: total_steps as f64 / n.max(1) as f64,
        max_steps: frame.steps.iter().copied().max().unwrap_or(0),
        hit_fraction: hits as f64 / n.max(1) as f64,
        nonconverged_rays: nonconverged,
    };
    Ok(frame)
}

#[allow(clippy::too_many_arguments)]
fn render_tile(
    ev: &mut Evaluator,
    cam: &RayCamera,
    mp: &MarchParams,
    lights: &[ShadeLight],
    background: DVec3,
    x0: u32,
    y0: u32,
    w: u32,
    h: u32,
) -> TileOut {
    let tw = TILE.min(w - x0);
    let th = TILE.min(h - y0);
    let n = (tw * th) as usize;
    let mut out = TileOut {
        x0,
        y0,
        w: tw,
        h: th,
        color: Vec::with_capacity(n),
        depth: Vec::with_capacity(n),
        steps: Vec::with_capacity(n),
        normal: Vec::with_capacity(n),
        hits: 0,
        nonconverged: 0,
    };
    for j in y0..y0 + th {
        for i in x0..x0 + tw {
            let dir = cam.ray(i, j);
            let m = march(ev, cam.eye, dir, mp);
            out.steps.push(m.steps);
            match m.outcome {
                Outcome::Hit => {
                    out.hits += 1;
                    let p = cam.eye + dir * m.t;
                    let s = shade(ev, p, dir, m.t, m.inside, mp, lights);
                    out.color.push(s.color.as_vec3().to_array());
                    out.depth.push(m.t as f32);
                    out.normal.push(s.normal.as_vec3().to_array());
                }
                other => {
                    if other == Outcome::StepLimit {
                        out.nonconverged += 1;
                    }
                    out.color.push(background.as_vec3().to_array());
                    out.depth.push(f32::INFINITY);
                    out.normal.push([0.0; 3]);
                }
            }
        }
    }
    out
}
