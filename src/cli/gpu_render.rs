//! `zeno gpu-render`: the wgpu preview tracer without a window.

use super::{Failure, GpuRenderArgs, bad_input, check_output, check_size, load_scene};
use crate::accel::{Accel, AccelChoice};
use crate::compile::{self, wgsl};
use crate::export::{atomic::Staged, npy, png};
use crate::gpu::{GpuContext, LEVEL_BLOCKS, PresentMode, Renderer, SceneUpload, heat};
use std::path::Path;
use std::time::Instant;

fn failure(message: impl Into<String>) -> Failure {
    Failure {
        code: 1,
        message: message.into(),
    }
}

/// Whether `--accel` asks for bounding-sphere culling; the CPU-only names are refused.
fn gpu_bounds(accel: &str) -> Result<bool, Failure> {
    match AccelChoice::parse(accel).map_err(|e| bad_input(format!("--accel: {e}")))? {
        AccelChoice::Auto => Ok(true),
        AccelChoice::Set(a) => {
            let cpu_only = Accel { bounds: false, ..a };
            if cpu_only != Accel::NONE {
                return Err(bad_input(format!(
                    "--accel: {cpu_only} runs on the CPU only (gpu-render takes none, auto or bounds)"
                )));
            }
            Ok(a.bounds)
        }
    }
}

pub(super) fn run(a: &GpuRenderArgs) -> Result<(), Failure> {
    let scene = load_scene(a.scene.as_deref())?;
    let width = a.width.unwrap_or(scene.render.width());
    let height = a.height.unwrap_or(scene.render.height());
    check_size(width, height)?;
    if let Some(o) = a.overlay
        && !(0.0..=1.0).contains(&o)
    {
        return Err(bad_input(format!(
            "--overlay: opacity must be in [0, 1] (got {o})"
        )));
    }
    if a.heatmap && a.overlay.is_some() {
        return Err(bad_input("--heatmap and --overlay: choose one"));
    }
    if !(a.heat_scale > 0.0 && a.heat_scale.is_finite()) {
        return Err(bad_input(format!(
            "--heat-scale: must be > 0 (got {})",
            a.heat_scale
        )));
    }
    if a.legend && !a.heatmap && a.overlay.is_none() {
        return Err(bad_input(
            "--legend: draws the heatmap's legend, so it needs --heatmap or --overlay",
        ));
    }
    if a.samples > 4096 {
        return Err(bad_input("--samples: at most 4096"));
    }
    let bounds = gpu_bounds(&a.accel)?;
    check_output(&a.output, "-o")?;
    for (p, flag) in [
        (&a.depth, "--depth"),
        (&a.steps, "--steps"),
        (&a.stats, "--stats"),
    ] {
        if let Some(p) = p {
            check_output(p, flag)?;
        }
    }
    let ctx = GpuContext::headless().map_err(|e| failure(e.to_string()))?;
    let mut renderer = Renderer::new(&ctx);
    let build_start = Instant::now();
    let prog = compile::compile(&scene.root, scene.render.max_distance());
    let upload = SceneUpload::with_code(&scene, &prog, wgsl::Code::with_bounds(&prog, bounds));
    let report = renderer.set_scene(&upload);
    let shader_build_ms = build_start.elapsed().as_secs_f64() * 1e3;
    if let Some(e) = report.error {
        return Err(failure(format!(
            "the generated shader failed to build:\n{e}"
        )));
    }
    renderer.set_size(width, height);
    // Every progressive level in turn; the last (full resolution) leaves depth and steps.
    let level_ms: Vec<f64> = LEVEL_BLOCKS
        .iter()
        .map(|&b| renderer.render_pass(b))
        .collect();
    let frame_ms = level_ms[LEVEL_BLOCKS.len() - 1];
    let accumulate_start = Instant::now();
    renderer.accumulate(a.samples);
    let accumulate_ms = accumulate_start.elapsed().as_secs_f64() * 1e3;
    let mode = if a.heatmap {
        PresentMode::Heat
    } else if let Some(o) = a.overlay {
        PresentMode::Overlay(o)
    } else {
        PresentMode::Shaded
    };
    renderer.present(mode, a.heat_scale);
    let f = renderer.read_frame();

    let (w, h) = (width as usize, height as usize);
    let io = |p: &Path, e: std::io::Error| bad_input(format!("{}: cannot write: {e}", p.display()));
    let mut rgb: Vec<u8> = f.rgba.chunks(4).flat_map(|c| [c[0], c[1], c[2]]).collect();
    if a.legend {
        crate::export::legend::draw(&mut rgb, width, height, a.heat_scale).map_err(failure)?;
    }
    let png_bytes = png::encode_rgb8(width, height, &rgb)
        .map_err(|e| failure(format!("PNG encoding failed: {e}")))?;
    let mut staged = Staged::default();
    staged
        .stage(&a.output, &png_bytes)
        .map_err(|e| io(&a.output, e))?;
    if let Some(p) = &a.depth {
        let bytes = npy::f32_array(&[h, w], f.depth.iter().copied());
        staged.stage(p, &bytes).map_err(|e| io(p, e))?;
    }
    let counts: Vec<u32> = f.steps.iter().map(|s| s & !heat::STEP_LIMIT_FLAG).collect();
    if let Some(p) = &a.steps {
        let bytes = npy::u32_array(&[h, w], counts.iter().copied());
        staged.stage(p, &bytes).map_err(|e| io(p, e))?;
    }
    let n = (w * h).max(1) as f64;
    let hits = f.depth.iter().filter(|d| d.is_finite()).count();
    let mean_steps = counts.iter().map(|&s| s as f64).sum::<f64>() / n;
    if let Some(p) = &a.stats {
        let v = serde_json::json!({
            "width": width,
            "height": height,
            "adapter": { "name": ctx.info.name, "backend": format!("{:?}", ctx.info.backend) },
            "shader_build_ms": shader_build_ms,
            "frame_ms": frame_ms,
            "level_ms": LEVEL_BLOCKS.iter().zip(&level_ms).map(|(b, ms)| serde_json::json!({"block": b, "ms": ms})).collect::<Vec<_>>(),
            "samples": a.samples,
            "accumulate_ms": accumulate_ms,
            "primary_rays": w * h,
            "mean_steps": mean_steps,
            "max_steps": counts.iter().copied().max().unwrap_or(0),
            "hit_fraction": hits as f64 / n,
            "nonconverged_rays": counts.iter().filter(|&&s| s >= upload.max_steps).count(),
            "undecided_rays": f.steps.iter().filter(|s| *s & heat::STEP_LIMIT_FLAG != 0).count(),
            "code": format!("{:?}", upload.shader_code),
            "trace_dispatches": renderer.trace_dispatches,
            "prune_ms": upload.prune_ms,
            "cells": upload.cells.as_ref().map(|c| serde_json::json!({
                "cells": c.cells, "programs": c.programs,
                "max_cost": c.max_cost, "mean_cost": c.mean_cost,
            })),
        });
        let text = serde_json::to_string_pretty(&v).unwrap_or_default() + "\n";
        staged.stage(p, text.as_bytes()).map_err(|e| io(p, e))?;
    }
    staged.commit().map_err(|e| io(&a.output, e))?;
    eprintln!(
        "zeno: wrote {} ({width}x{height} on {}, shader {shader_build_ms:.1} ms, frame {frame_ms:.1} ms, mean steps {mean_steps:.1}, {:?} code)",
        a.output.display(),
        ctx.describe(),
        upload.shader_code
    );
    Ok(())
}
