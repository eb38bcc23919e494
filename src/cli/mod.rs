//! The `zeno` command line. Bad input exits with code 2 and a message naming the file, the JSON
//! path and the rule, before anything is written; outputs are written atomically.

use crate::compile::{self, Program};
use crate::export::{atomic::Staged, npy, png};
use crate::scene::{self, MAX_IMAGE_PIXELS, MAX_IMAGE_SIDE, Scene};
use crate::trace::{self, Frame, RenderOptions};
use clap::{Parser, Subcommand};

mod gpu_render;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

#[derive(Parser, Debug)]
#[command(
    name = "zeno",
    version,
    about = "Sphere tracing of implicit surfaces (Hart 1996)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Render a scene with the CPU reference tracer.
    Render(RenderArgs),
    /// Render a scene with the wgpu preview tracer, headless (no window needed).
    GpuRender(GpuRenderArgs),
    /// Run the numerical stability suite on both tracers; exits non-zero on any tunnelling
    /// or non-finite value.
    Stress {
        /// Write the report as JSON.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Smaller images and trees (what the test suite runs).
        #[arg(long)]
        quick: bool,
    },
    /// Validate a scene and print each node's Lipschitz bound and exactness.
    Check {
        /// Scene file (JSON).
        scene: PathBuf,
    },
}

#[derive(clap::Args, Debug)]
struct RenderArgs {
    /// Scene file (JSON); the built-in default scene when omitted.
    scene: Option<PathBuf>,
    /// Output PNG.
    #[arg(short, long, default_value = "render.png")]
    output: PathBuf,
    #[arg(long)]
    width: Option<u32>,
    #[arg(long)]
    height: Option<u32>,
    /// Convergence threshold as a fraction of the pixel footprint.
    #[arg(long)]
    epsilon: Option<f64>,
    #[arg(long)]
    max_steps: Option<u32>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Depth map (.npy, float32, +inf for misses).
    #[arg(long)]
    depth: Option<PathBuf>,
    /// Step counts of the primary rays (.npy, uint32).
    #[arg(long)]
    steps: Option<PathBuf>,
    /// Surface normals (.npy, float32, H x W x 3).
    #[arg(long)]
    normal: Option<PathBuf>,
    /// Render statistics (JSON).
    #[arg(long)]
    stats: Option<PathBuf>,
    /// Antialiasing: none, cone (Hart's cone tracing with covers), ss:N (N x N stratified
    /// samples) or adaptive:N (cone tracing, N x N samples on edges).
    #[arg(long, default_value = "none")]
    aa: String,
    /// Coverage of each pixel by geometry (.npy, float32 in [0, 1]).
    #[arg(long)]
    alpha: Option<PathBuf>,
    /// Write RGBA with the coverage as alpha.
    #[arg(long)]
    transparent: bool,
    /// Bits per channel of the PNG: 8 (dithered) or 16.
    #[arg(long, default_value_t = 8)]
    bit_depth: u8,
}

#[derive(clap::Args, Debug)]
struct GpuRenderArgs {
    /// Scene file (JSON); the built-in default scene when omitted.
    scene: Option<PathBuf>,
    /// Output PNG.
    #[arg(short, long, default_value = "gpu-render.png")]
    output: PathBuf,
    #[arg(long)]
    width: Option<u32>,
    #[arg(long)]
    height: Option<u32>,
    /// Write the work image (step counts as a heatmap) instead of the shaded image.
    #[arg(long)]
    heatmap: bool,
    /// Blend the work image over the shaded image with this opacity in [0, 1].
    #[arg(long)]
    overlay: Option<f32>,
    /// Divide step counts by this before colouring the work image.
    #[arg(long, default_value_t = 1.0)]
    heat_scale: f32,
    /// Jittered samples accumulated per pixel after the centre sample (antialiasing).
    #[arg(long, default_value_t = 0)]
    samples: u32,
    /// Depth map (.npy, float32, +inf for misses).
    #[arg(long)]
    depth: Option<PathBuf>,
    /// Step counts of the primary rays (.npy, uint32).
    #[arg(long)]
    steps: Option<PathBuf>,
    /// Render statistics (JSON), with the adapter and shader build and frame times.
    #[arg(long)]
    stats: Option<PathBuf>,
}

/// A failure and the exit code it maps to.
#[derive(Debug)]
pub struct Failure {
    pub code: i32,
    pub message: String,
}

pub(crate) fn bad_input(message: impl Into<String>) -> Failure {
    Failure {
        code: 2,
        message: message.into(),
    }
}

/// Runs the command line; returns the process exit code.
pub fn main() -> i32 {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let _ = e.print();
            return if e.use_stderr() { 2 } else { 0 };
        }
    };
    let res = match cli.command {
        Command::Render(args) => cmd_render(&args),
        Command::GpuRender(args) => crate::cli::gpu_render::run(&args),
        Command::Check { scene } => cmd_check(&scene),
        Command::Stress { json, quick } => cmd_stress(json.as_deref(), quick),
    };
    match res {
        Ok(()) => 0,
        Err(f) => {
            eprintln!("zeno: {}", f.message);
            f.code
        }
    }
}

/// Loads a scene file (JSON, or a PNG that zeno rendered: it carries its scene), or the
/// built-in default scene.
pub fn load_scene(path: Option<&Path>) -> Result<Scene, Failure> {
    let Some(p) = path else {
        return Ok(scene::default_scene());
    };
    let is_png = std::fs::File::open(p)
        .and_then(|mut f| {
            let mut head = [0u8; 8];
            std::io::Read::read_exact(&mut f, &mut head).map(|_| png::is_png(&head))
        })
        .unwrap_or(false);
    if !is_png {
        return scene::load_file(p).map_err(|e| bad_input(e.to_string()));
    }
    let file = p.display().to_string();
    let bytes =
        std::fs::read(p).map_err(|e| bad_input(format!("{file}: $: cannot read file: {e}")))?;
    let text = png::embedded_scene(&bytes).ok_or_else(|| {
        bad_input(format!(
            "{file}: $: this PNG carries no zeno scene (an iTXt chunk \"{}\")",
            png::SCENE_KEYWORD
        ))
    })?;
    scene::from_json_str(&text, &file).map_err(|e| bad_input(e.to_string()))
}

pub(crate) fn check_output(path: &Path, flag: &str) -> Result<(), Failure> {
    if path.is_dir() {
        return Err(bad_input(format!(
            "{}: {flag}: is a directory, not a file",
            path.display()
        )));
    }
    let parent = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    if !parent.is_dir() {
        return Err(bad_input(format!(
            "{}: {flag}: the directory {} does not exist",
            path.display(),
            parent.display()
        )));
    }
    Ok(())
}

/// Refuses image sizes beyond the documented limits.
pub(crate) fn check_size(width: u32, height: u32) -> Result<(), Failure> {
    for (name, v) in [("--width", width), ("--height", height)] {
        if v == 0 || v > MAX_IMAGE_SIDE {
            return Err(bad_input(format!(
                "{name}: image sides must be in [1, {MAX_IMAGE_SIDE}] pixels (got {v})"
            )));
        }
    }
    if width as u64 * height as u64 > MAX_IMAGE_PIXELS {
        return Err(bad_input(format!(
            "--width x --height: at most {MAX_IMAGE_PIXELS} pixels (got {})",
            width as u64 * height as u64
        )));
    }
    Ok(())
}

fn cmd_render(a: &RenderArgs) -> Result<(), Failure> {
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
    opts.aa =
        a.aa.parse()
            .map_err(|e: String| bad_input(format!("--aa: {e}")))?;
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
    let frame =
        trace::render(&scene, &prog, &opts, &AtomicBool::new(false)).map_err(|e| Failure {
            code: 1,
            message: e.to_string(),
        })?;
    write_outputs(a, &scene, &frame)?;
    let s = &frame.stats;
    eprintln!(
        "zeno: wrote {} ({}x{}, {:.3} s, mean steps {:.1}, hit fraction {:.3})",
        a.output.display(),
        s.width,
        s.height,
        s.seconds,
        s.mean_steps,
        s.hit_fraction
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
        "mean_steps": s.mean_steps,
        "max_steps": s.max_steps,
        "hit_fraction": s.hit_fraction,
        "nonconverged_rays": s.nonconverged_rays,
        "supersampled_pixels": s.supersampled_pixels,
    });
    serde_json::to_string_pretty(&v).unwrap_or_default() + "\n"
}

/// The report of `zeno check`: node count, then one line per node.
pub fn check_report(scene: &Scene, prog: &Program) -> String {
    let mut names = std::collections::HashMap::new();
    let mut stack = vec![&scene.root];
    while let Some(n) = stack.pop() {
        if let Some(name) = &n.name {
            names.insert(n.id, name.as_str());
        }
        stack.extend(n.children());
    }
    let mut out = format!("{} nodes\n", prog.nodes.len());
    for n in &prog.nodes {
        let i = &n.info;
        let indent = "  ".repeat(n.depth as usize);
        let name = names
            .get(&n.id)
            .map(|s| format!(" \"{s}\""))
            .unwrap_or_default();
        out.push_str(&format!(
            "{indent}{}{name}: lipschitz {:.6}, {}{}{}\n",
            n.type_name,
            i.lipschitz,
            if i.exact { "exact" } else { "bound" },
            if i.convex { ", convex" } else { "" },
            match i.bound {
                Some(b) => format!(", bounded (radius {:.4})", b.radius),
                None => ", unbounded".into(),
            },
        ));
        if let Some(w) = &i.warning {
            out.push_str(&format!("{indent}  warning: {w}\n"));
        }
    }
    out
}

fn cmd_stress(json: Option<&Path>, quick: bool) -> Result<(), Failure> {
    if let Some(p) = json {
        check_output(p, "--json")?;
    }
    let gpu = match crate::gpu::GpuContext::headless() {
        Ok(c) => Some(c),
        Err(e) if std::env::var_os("CI").is_some() => {
            return Err(Failure {
                code: 1,
                message: format!("CI requires the GPU tracer: {e}"),
            });
        }
        Err(e) => {
            eprintln!("zeno: stress: GPU tracer skipped: {e}");
            None
        }
    };
    let size = if quick { (48, 36) } else { (96, 72) };
    let mut reports = Vec::new();
    for case in crate::stress::cases(quick) {
        let start = std::time::Instant::now();
        reports.extend(crate::stress::run_case(&case, size, gpu.as_ref()));
        if std::env::var_os("ZENO_STRESS_TIMES").is_some() {
            eprintln!("{}: {:.2} s", case.name, start.elapsed().as_secs_f64());
        }
    }
    print!("{}", crate::stress::table(&reports));
    if let Some(p) = json {
        let text = serde_json::to_string_pretty(&crate::stress::json(&reports)).unwrap_or_default();
        crate::export::atomic::write(p, text.as_bytes())
            .map_err(|e| bad_input(format!("{}: cannot write: {e}", p.display())))?;
    }
    let failed: Vec<String> = reports
        .iter()
        .filter(|r| r.failed())
        .map(|r| format!("{} ({})", r.case, r.tracer))
        .collect();
    if failed.is_empty() {
        Ok(())
    } else {
        Err(Failure {
            code: 1,
            message: format!(
                "stress: tunnelling or non-finite values in {}",
                failed.join(", ")
            ),
        })
    }
}

fn cmd_check(path: &Path) -> Result<(), Failure> {
    let scene = load_scene(Some(path))?;
    let prog = compile::compile(&scene.root, scene.render.max_distance());
    use std::io::Write;
    // A closed pipe (`zeno check … | head`) is not an error of the scene: stop quietly.
    let _ = write!(
        std::io::stdout().lock(),
        "{}: {}",
        path.display(),
        check_report(&scene, &prog)
    );
    Ok(())
}
