//! `zeno render`: the CPU reference tracer, antialiasing and every output file.

use super::{Failure, RenderArgs, bad_input, check_output, check_size, load_scene};
use crate::accel::AccelChoice;
use crate::compile;
use crate::export::{atomic::Staged, npy, png};
use crate::scene::{self, Scene};
use crate::trace::{self, Frame, RenderOptions};
use std::path::Path;
use std::sync::atomic::AtomicBool;

pub(super) fn run(a: &RenderArgs) -> Result<(), Failure> {
    let scene = load_scene(a.scene.as_deref())?;
    let mut opts = RenderOptions::from_scene(&scene);
    opts.progress = true;
    opts.threads = a.threads;
    if let Some(w) = a.width {
        opts.width = w;
    }
    if let Some(h) = a.height {
        opts.height = h;
    }
    check_size(opts.width, opts.height)?;
    if let Some(e) = a.epsilon {
        if !(e > 0.0 && e <= 1.0) {
            return Err(bad_input(format!("--epsilon: must be in (0, 1] (got {e})")));
        }
        opts.epsilon = e;
    }
    if let Some(n) = a.max_steps {
        if n == 0 {
            return Err(bad_input("--max-steps: must be >= 1"));
        }
        opts.max_steps = n;
    }
    if a.threads == Some(0) {
        return Err(bad_input("--threads: must be >= 1"));
    }
    if let Some(aa) = &a.aa {
        opts.aa = aa
            .parse()
            .map_err(|e: String| bad_input(format!("--aa: {e}")))?;
    }
    if a.bit_depth != 8 && a.bit_depth != 16 {
        return Err(bad_input(format!(
            "--bit-depth: 8 or 16 (got {})",
            a.bit_depth
        )));
    }
    check_output(&a.output, "-o")?;
    for (p, flag) in [
        (&a.alpha, "--alpha"),
        (&a.depth, "--depth"),
        (&a.steps, "--steps"),
        (&a.normal, "--normal"),
        (&a.stats, "--stats"),
    ] {
        if let Some(p) = p {
            check_output(p, flag)?;
        }
    }
    let prog = compile::compile(&scene.root, opts.max_distance);
    opts.accel = AccelChoice::parse(&a.accel)
        .map_err(|e| bad_input(format!("--accel: {e}")))?
        .resolve(&prog);
    let frame =
        trace::render(&scene, &prog, &opts, &AtomicBool::new(false)).map_err(|e| Failure {
            code: 1,
            message: e.to_string(),
        })?;
    // The PNG carries the scene with these settings, so rendering it again reproduces it.
    write_outputs(a, &opts.recorded_in(&scene), &frame)?;
    let s = &frame.stats;
    eprintln!(
        "zeno: wrote {} ({}x{}, {:.3} s, mean steps {:.1}, hit fraction {:.3}, accel {}, \
         {:.0} node evaluations per pixel)",
        a.output.display(),
        s.width,
        s.height,
        s.seconds,
        s.mean_steps,
        s.hit_fraction,
        opts.accel,
        s.node_evaluations as f64 / s.primary_rays.max(1) as f64
    );
    Ok(())
}

fn write_outputs(a: &RenderArgs, scene: &Scene, f: &Frame) -> Result<(), Failure> {
    let (w, h) = (f.width as usize, f.height as usize);
    let io = |p: &Path, e: std::io::Error| bad_input(format!("{}: cannot write: {e}", p.display()));
    let mut staged = Staged::default();
    let bg = scene.background().as_vec3().to_array();
    let png_opts = png::PngOptions {
        bit_depth: a.bit_depth,
        transparent: a.transparent,
        scene_json: Some(scene::to_json_string(scene)),
    };
    let png_bytes = png::encode_frame(f.width, f.height, &f.color, &f.alpha, bg, &png_opts)
        .map_err(|e| Failure {
            code: 1,
            message: format!("PNG encoding failed: {e}"),
        })?;
    staged
        .stage(&a.output, &png_bytes)
        .map_err(|e| io(&a.output, e))?;
    if let Some(p) = &a.alpha {
        let bytes = npy::f32_array(&[h, w], f.alpha.iter().copied());
        staged.stage(p, &bytes).map_err(|e| io(p, e))?;
    }
    if let Some(p) = &a.depth {
        let bytes = npy::f32_array(&[h, w], f.depth.iter().copied());
        staged.stage(p, &bytes).map_err(|e| io(p, e))?;
    }
    if let Some(p) = &a.steps {
        let bytes = npy::u32_array(&[h, w], f.steps.iter().copied());
        staged.stage(p, &bytes).map_err(|e| io(p, e))?;
    }
    if let Some(p) = &a.normal {
        let bytes = npy::f32_array(&[h, w, 3], f.normal.iter().flatten().copied());
        staged.stage(p, &bytes).map_err(|e| io(p, e))?;
    }
    if let Some(p) = &a.stats {
        staged
            .stage(p, stats_json(f).as_bytes())
            .map_err(|e| io(p, e))?;
    }
    staged.commit().map_err(|e| io(&a.output, e))
}

/// The statistics file of `zeno render --stats`.
pub fn stats_json(f: &Frame) -> String {
    let s = &f.stats;
    let v = serde_json::json!({
        "width": s.width,
        "height": s.height,
        "seconds": s.seconds,
        "primary_rays": s.primary_rays,
        "distance_evaluations": s.distance_evaluations,
        "node_evaluations": s.node_evaluations,
        "mean_steps": s.mean_steps,
        "max_steps": s.max_steps,
        "hit_fraction": s.hit_fraction,
        "nonconverged_rays": s.nonconverged_rays,
        "supersampled_pixels": s.supersampled_pixels,
    });
    serde_json::to_string_pretty(&v).unwrap_or_default() + "\n"
}
