//! One export job, shared by `zeno render` and the editor's export: compile the scene, choose
//! the accelerations, render, encode the PNG with the scene and the settings that reproduce
//! it, and write it (and any auxiliary arrays) atomically: all files or none.

use super::{atomic::Staged, npy, png};
use crate::accel::{Accel, AccelChoice};
use crate::compile;
use crate::scene::{self, Scene};
use crate::trace::{self, Frame, RenderOptions};
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

/// The optional files beside the PNG (`zeno render --alpha`, `--depth` and so on).
#[derive(Clone, Debug, Default)]
pub struct Extras {
    pub alpha: Option<PathBuf>,
    pub depth: Option<PathBuf>,
    pub steps: Option<PathBuf>,
    pub normal: Option<PathBuf>,
    pub stats: Option<PathBuf>,
}

/// What to render and where.
#[derive(Clone, Debug)]
pub struct ExportJob {
    pub scene: Scene,
    pub opts: RenderOptions,
    /// `auto` is resolved for the compiled program.
    pub accel: AccelChoice,
    pub bit_depth: u8,
    pub transparent: bool,
    pub output: PathBuf,
    pub extras: Extras,
}

/// Why a job produced no files.
#[derive(Debug)]
pub enum JobError {
    Cancelled,
    Encode(String),
    /// A file could not be written (nothing was: writes are staged).
    Write(PathBuf, std::io::Error),
}

impl std::fmt::Display for JobError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            JobError::Cancelled => write!(f, "export cancelled"),
            JobError::Encode(e) => write!(f, "PNG encoding failed: {e}"),
            JobError::Write(p, e) => write!(f, "{}: cannot write: {e}", p.display()),
        }
    }
}

/// A finished job: the frame and the accelerations it used.
pub struct Done {
    pub frame: Frame,
    pub accel: Accel,
}

impl ExportJob {
    /// An export of `scene` at its own settings to `output` (8-bit, opaque, `auto`).
    pub fn new(scene: Scene, output: PathBuf) -> ExportJob {
        ExportJob {
            opts: RenderOptions::from_scene(&scene),
            scene,
            accel: AccelChoice::Auto,
            bit_depth: 8,
            transparent: false,
            output,
            extras: Extras::default(),
        }
    }

    /// Renders and writes every file, or none.
    pub fn run(self, cancel: &AtomicBool) -> Result<Done, JobError> {
        let prog = compile::compile(&self.scene.root, self.opts.max_distance);
        let opts = RenderOptions {
            accel: self
                .accel
                .resolve(&prog, self.opts.width as u64 * self.opts.height as u64),
            ..self.opts.clone()
        };
        let frame =
            trace::render(&self.scene, &prog, &opts, cancel).map_err(|_| JobError::Cancelled)?;
        // The PNG carries the scene with these settings, so rendering it again reproduces it.
        self.write(&opts.recorded_in(&self.scene), &frame)?;
        Ok(Done {
            frame,
            accel: opts.accel,
        })
    }

    fn write(&self, scene: &Scene, f: &Frame) -> Result<(), JobError> {
        let (w, h) = (f.width as usize, f.height as usize);
        let io = |p: &Path| {
            let p = p.to_path_buf();
            move |e| JobError::Write(p, e)
        };
        let mut staged = Staged::default();
        let bg = scene.background().as_vec3().to_array();
        let png_opts = png::PngOptions {
            bit_depth: self.bit_depth,
            transparent: self.transparent,
            scene_json: Some(scene::to_json_compact(scene)),
        };
        let png_bytes = png::encode_frame(f.width, f.height, &f.color, &f.alpha, bg, &png_opts)
            .map_err(|e| JobError::Encode(e.to_string()))?;
        staged
            .stage(&self.output, &png_bytes)
            .map_err(io(&self.output))?;
        let x = &self.extras;
        if let Some(p) = &x.alpha {
            let bytes = npy::f32_array(&[h, w], f.alpha.iter().copied());
            staged.stage(p, &bytes).map_err(io(p))?;
        }
        if let Some(p) = &x.depth {
            let bytes = npy::f32_array(&[h, w], f.depth.iter().copied());
            staged.stage(p, &bytes).map_err(io(p))?;
        }
        if let Some(p) = &x.steps {
            let bytes = npy::u32_array(&[h, w], f.steps.iter().copied());
            staged.stage(p, &bytes).map_err(io(p))?;
        }
        if let Some(p) = &x.normal {
            let bytes = npy::f32_array(&[h, w, 3], f.normal.iter().flatten().copied());
            staged.stage(p, &bytes).map_err(io(p))?;
        }
        if let Some(p) = &x.stats {
            staged.stage(p, stats_json(f).as_bytes()).map_err(io(p))?;
        }
        staged.commit().map_err(io(&self.output))
    }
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
        "undecided_rays": s.undecided_rays,
        "supersampled_pixels": s.supersampled_pixels,
        "evicted_cells": s.evicted_cells,
    });
    serde_json::to_string_pretty(&v).unwrap_or_default() + "\n"
}
