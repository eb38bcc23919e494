//! `zeno render`: the CPU reference tracer, antialiasing and every output file.

use super::{Failure, RenderArgs, bad_input, check_output, check_size, load_scene};
use crate::accel::AccelChoice;
use crate::export::job::{Done, ExportJob, Extras, JobError};
use crate::trace::RenderOptions;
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
    if let Some(mb) = a.octree_mb {
        if !(1..=1 << 20).contains(&mb) {
            return Err(bad_input(format!(
                "--octree-mb: must be in 1 ..= 1048576 (got {mb})"
            )));
        }
        opts.octree_bytes = mb << 20;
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
    let accel = AccelChoice::parse(&a.accel).map_err(|e| bad_input(format!("--accel: {e}")))?;
    let job = ExportJob {
        scene,
        opts,
        accel,
        bit_depth: a.bit_depth,
        transparent: a.transparent,
        output: a.output.clone(),
        extras: Extras {
            alpha: a.alpha.clone(),
            depth: a.depth.clone(),
            steps: a.steps.clone(),
            normal: a.normal.clone(),
            stats: a.stats.clone(),
        },
    };
    let Done { frame, accel } = job.run(&AtomicBool::new(false)).map_err(|e| match e {
        // Output paths are the user's input: exit 2, as for every bad argument.
        JobError::Write(..) => bad_input(e.to_string()),
        JobError::Cancelled | JobError::Encode(_) => Failure {
            code: 1,
            message: e.to_string(),
        },
    })?;
    let s = &frame.stats;
    eprintln!(
        "zeno: wrote {} ({}x{}, {:.3} s, mean steps {:.1}, hit fraction {:.3}, accel {}, \
         {:.0} node evaluations per pixel{})",
        a.output.display(),
        s.width,
        s.height,
        s.seconds,
        s.mean_steps,
        s.hit_fraction,
        accel,
        s.node_evaluations as f64 / s.primary_rays.max(1) as f64,
        if s.evicted_cells > 0 {
            format!(", {} octree cells evicted", s.evicted_cells)
        } else {
            String::new()
        }
    );
    Ok(())
}
