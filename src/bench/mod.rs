//! Run time against error (`zeno bench`): each scene rendered under each configuration
//! (each acceleration alone, `auto`, several epsilons and step limits, CPU and GPU) and
//! compared with a converged reference (f64, epsilon / 100, 4x the steps, no
//! accelerations). Hart's Table 2 and the histograms of Figs. 11 and 12 are in [`hart`];
//! the plots in [`plot`].

pub mod hart;
pub mod plot;

use crate::accel::Accel;
use crate::compile::{self, Program};
use crate::export::png::srgb_encode;
use crate::gpu::{GpuContext, Renderer, SceneUpload, heat};
use crate::scene::Scene;
use crate::trace::{Frame, RayCamera, RenderOptions, render};
use std::sync::atomic::AtomicBool;

/// What renders a configuration.
#[derive(Copy, Clone, Debug, PartialEq)]
pub enum Device {
    Cpu(Accel),
    /// The wgpu preview tracer at full resolution (one pass, no accumulation).
    Gpu,
}

/// One point of the sweep.
#[derive(Clone, Debug)]
pub struct Config {
    /// The acceleration set (`none`, `bounds`, ..., `auto`) or `gpu`.
    pub label: String,
    pub device: Device,
    /// Multiplies the scene's epsilon.
    pub epsilon_scale: f64,
    /// Multiplies the scene's step limit.
    pub steps_scale: f64,
}

/// The CPU acceleration sets the sweep measures at `pixels` pixels: none, each alone, and
/// `auto`.
pub fn cpu_sets(prog: &Program, pixels: u64) -> Vec<(String, Accel)> {
    let one = |f: fn(&mut Accel)| {
        let mut a = Accel::NONE;
        f(&mut a);
        a
    };
    vec![
        ("none".into(), Accel::NONE),
        ("bounds".into(), one(|a| a.bounds = true)),
        ("hierarchy".into(), one(|a| a.hierarchy = true)),
        ("triangle".into(), one(|a| a.triangle = true)),
        ("convex".into(), one(|a| a.convex = true)),
        ("relax".into(), one(|a| a.relax = true)),
        ("prune".into(), one(|a| a.prune = true)),
        (
            "segment".into(),
            one(|a| (a.segment, a.prune) = (true, true)),
        ),
        ("tiles".into(), one(|a| a.tiles = true)),
        ("auto".into(), Accel::auto(prog, pixels)),
    ]
}

/// The sweep of one acceleration set: three epsilons at the scene's step limit and a
/// quarter of the step limit at the scene's epsilon (`quick`: the scene's settings only).
pub fn sweep(label: &str, device: Device, quick: bool) -> Vec<Config> {
    let points: &[(f64, f64)] = if quick {
        &[(1.0, 1.0)]
    } else {
        &[(4.0, 1.0), (1.0, 1.0), (0.25, 1.0), (1.0, 0.25)]
    };
    points
        .iter()
        .map(|&(epsilon_scale, steps_scale)| Config {
            label: label.to_string(),
            device,
            epsilon_scale,
            steps_scale,
        })
        .collect()
}

/// One configuration's figures on one scene.
#[derive(Clone, Debug, Default)]
pub struct Row {
    pub scene: String,
    pub config: String,
    pub device: &'static str,
    /// What `auto` resolved to (the set itself otherwise).
    pub accel: String,
    pub epsilon: f64,
    pub max_steps: u32,
    /// The configuration's epsilon and step limit as multiples of the scene's.
    pub epsilon_scale: f64,
    pub steps_scale: f64,
    pub seconds: f64,
    /// Distance and node evaluations per pixel (CPU only; NaN on the GPU).
    pub distance_evals: f64,
    pub node_evals: f64,
    pub mean_steps: f64,
    pub p99_steps: f64,
    /// Fraction of pixels whose hit/miss differs from the reference.
    pub hit_disagreement: f64,
    /// Depth error in pixel footprints over pixels both hit: mean, 99th percentile, max.
    pub depth_mean: f64,
    pub depth_p99: f64,
    pub depth_max: f64,
    /// PSNR of the sRGB image against the reference's, in dB (inf when identical).
    pub psnr: f64,
}

impl Row {
    pub const CSV_HEADER: &str = "scene,config,device,accel,epsilon,max_steps,\
epsilon_scale,steps_scale,seconds,\
distance_evals_per_pixel,node_evals_per_pixel,mean_steps,p99_steps,hit_disagreement,\
depth_err_mean,depth_err_p99,depth_err_max,psnr_db";

    pub fn csv(&self) -> String {
        format!(
            "{},{},{},{},{},{},{},{},{:.6},{:.3},{:.3},{:.3},{},{:.6},{:.6},{:.6},{:.6},{:.3}",
            self.scene,
            self.config,
            self.device,
            self.accel,
            self.epsilon,
            self.max_steps,
            self.epsilon_scale,
            self.steps_scale,
            self.seconds,
            self.distance_evals,
            self.node_evals,
            self.mean_steps,
            self.p99_steps,
            self.hit_disagreement,
            self.depth_mean,
            self.depth_p99,
            self.depth_max,
            self.psnr,
        )
    }
}

/// What a render leaves for comparison: depth, sRGB colour in [0, 1] and primary steps.
pub struct Image {
    pub depth: Vec<f32>,
    pub srgb: Vec<[f32; 3]>,
    pub steps: Vec<u32>,
}

impl Image {
    fn of_frame(f: &Frame) -> Image {
        Image {
            depth: f.depth.clone(),
            srgb: f.color.iter().map(|c| c.map(srgb_encode)).collect(),
            steps: f.steps.clone(),
        }
    }
}

/// The converged reference the configurations are compared with.
pub fn reference(scene: &Scene, prog: &Program, width: u32, height: u32) -> Image {
    let mut o = RenderOptions::from_scene(scene);
    o.width = width;
    o.height = height;
    o.epsilon = scene.render.epsilon() / 100.0;
    o.max_steps = scene.render.max_steps().saturating_mul(4);
    Image::of_frame(&render(scene, prog, &o, &AtomicBool::new(false)).expect("never cancelled"))
}

/// Image size and timing repeats of a sweep.
#[derive(Copy, Clone, Debug)]
pub struct Size {
    pub width: u32,
    pub height: u32,
    /// Renders per configuration; the least wall time counts (the others are noise).
    pub repeats: u32,
}

/// Renders `cfg` and compares it with `reference`. `gpu` is the shared GPU context, if any.
pub fn measure(
    scene_name: &str,
    scene: &Scene,
    prog: &Program,
    cfg: &Config,
    size: Size,
    reference: &Image,
    gpu: Option<&GpuContext>,
) -> Option<Row> {
    let Size {
        width,
        height,
        repeats,
    } = size;
    let repeats = repeats.max(1);
    let epsilon = scene.render.epsilon() * cfg.epsilon_scale;
    let max_steps = ((scene.render.max_steps() as f64 * cfg.steps_scale).round() as u32).max(1);
    let n = (width as usize * height as usize).max(1) as f64;
    let (img, seconds, distance_evals, node_evals, accel, device) = match cfg.device {
        Device::Cpu(accel) => {
            let mut o = RenderOptions::from_scene(scene);
            o.width = width;
            o.height = height;
            o.epsilon = epsilon;
            o.max_steps = max_steps;
            o.accel = accel;
            let mut best = f64::INFINITY;
            let mut frame = None;
            for _ in 0..repeats {
                let f = render(scene, prog, &o, &AtomicBool::new(false)).ok()?;
                best = best.min(f.stats.seconds);
                frame = Some(f);
            }
            let f = frame?;
            let s = &f.stats;
            (
                Image::of_frame(&f),
                best,
                s.distance_evaluations as f64 / n,
                s.node_evaluations as f64 / n,
                accel.to_string(),
                "cpu",
            )
        }
        Device::Gpu => {
            let ctx = gpu?;
            let mut s = scene.clone();
            s.render.epsilon = Some(epsilon);
            s.render.max_steps = Some(max_steps);
            let mut r = Renderer::new(ctx);
            let report = r.set_scene(&SceneUpload::new(&s, prog));
            if report.error.is_some() {
                return None;
            }
            r.set_size(width, height);
            r.render_pass(1); // warm-up: pipeline caches, first dispatch
            let seconds = (0..repeats)
                .map(|_| r.render_pass(1) / 1e3)
                .fold(f64::INFINITY, f64::min);
            r.present(crate::gpu::PresentMode::Shaded, 1.0);
            let f = r.read_frame();
            let img = Image {
                depth: f.depth.clone(),
                srgb: f
                    .rgba
                    .chunks(4)
                    .map(|c| [c[0], c[1], c[2]].map(|v| v as f32 / 255.0))
                    .collect(),
                steps: f.steps.iter().map(|s| s & !heat::STEP_LIMIT_FLAG).collect(),
            };
            (img, seconds, f64::NAN, f64::NAN, "gpu".into(), "gpu")
        }
    };
    let cam = RayCamera::new(&scene.camera, width, height);
    let e = compare(reference, &img, cam.pixel_angle);
    let mut steps: Vec<u32> = img.steps.clone();
    steps.sort_unstable();
    Some(Row {
        scene: scene_name.to_string(),
        config: cfg.label.clone(),
        device,
        accel,
        epsilon,
        max_steps,
        epsilon_scale: cfg.epsilon_scale,
        steps_scale: cfg.steps_scale,
        seconds,
        distance_evals,
        node_evals,
        mean_steps: img.steps.iter().map(|&s| s as f64).sum::<f64>() / n,
        p99_steps: steps.get(steps.len() * 99 / 100).copied().unwrap_or(0) as f64,
        hit_disagreement: e.hit_disagreement,
        depth_mean: e.depth_mean,
        depth_p99: e.depth_p99,
        depth_max: e.depth_max,
        psnr: e.psnr,
    })
}

/// Errors of an image against the reference.
#[derive(Copy, Clone, Debug, Default)]
pub struct Errors {
    pub hit_disagreement: f64,
    pub depth_mean: f64,
    pub depth_p99: f64,
    pub depth_max: f64,
    pub psnr: f64,
}

/// Hit/miss disagreement, depth error in pixel footprints (t θ) where both hit, and PSNR.
pub fn compare(reference: &Image, img: &Image, pixel_angle: f64) -> Errors {
    let n = reference.depth.len().max(1);
    let mut flips = 0usize;
    let mut depth = Vec::new();
    for (a, b) in reference.depth.iter().zip(&img.depth) {
        match (a.is_finite(), b.is_finite()) {
            (true, true) => {
                let t = *a as f64;
                depth.push((t - *b as f64).abs() / (t * pixel_angle).max(f64::MIN_POSITIVE));
            }
            (false, false) => {}
            _ => flips += 1,
        }
    }
    depth.sort_by(f64::total_cmp);
    let mse = reference
        .srgb
        .iter()
        .zip(&img.srgb)
        .map(|(a, b)| (0..3).map(|c| ((a[c] - b[c]) as f64).powi(2)).sum::<f64>() / 3.0)
        .sum::<f64>()
        / n as f64;
    Errors {
        hit_disagreement: flips as f64 / n as f64,
        depth_mean: depth.iter().sum::<f64>() / depth.len().max(1) as f64,
        depth_p99: depth.get(depth.len() * 99 / 100).copied().unwrap_or(0.0),
        depth_max: depth.last().copied().unwrap_or(0.0),
        psnr: if mse > 0.0 {
            -10.0 * mse.log10()
        } else {
            f64::INFINITY
        },
    }
}

/// Compiles a scene as the renderers do.
pub fn program(scene: &Scene) -> Program {
    compile::compile(&scene.root, scene.render.max_distance())
}
