//! The `zeno` command line. Bad input exits with code 2 and a message naming the file, the JSON
//! path and the rule, before anything is written; outputs are written atomically.

use crate::compile::{self, Program};
use crate::export::png;
use crate::scene::{self, MAX_IMAGE_PIXELS, MAX_IMAGE_SIDE, Scene};
use clap::{Parser, Subcommand};

mod bench;
mod gpu_render;
mod mesh;
mod render;
mod stress;
use std::path::{Path, PathBuf};

#[derive(Parser, Debug)]
#[command(
    name = "zeno",
    version,
    about = "Sphere tracing of implicit surfaces (Hart 1996)"
)]
struct Cli {
    /// Without a command, the editor opens on the built-in default scene.
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Open the interactive editor on a scene file.
    Edit {
        /// Scene file (JSON, or a PNG zeno exported).
        scene: PathBuf,
    },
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
    /// Measure run time against error: each scene under each acceleration, epsilon and step
    /// limit, CPU and GPU, against a converged reference; Hart's Table 2 with --table2.
    Bench(BenchArgs),
    /// Export the scene's solid as a closed, manifold triangle mesh (STL, OBJ, PLY, GLB or
    /// 3MF, with colours), every vertex within the tolerance of the surface, edges and
    /// corners kept sharp.
    Mesh(MeshArgs),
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
    /// Memory in MiB the octrees of pruned programs (--accel prune, segment, tiles) may
    /// hold; past it they evict the cells used longest ago. Default 256.
    #[arg(long)]
    octree_mb: Option<usize>,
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
    /// samples) or adaptive:N (cone tracing, N x N samples on edges). Default: what a PNG
    /// zeno wrote records, else none.
    #[arg(long)]
    aa: Option<String>,
    /// Coverage of each pixel by geometry (.npy, float32 in [0, 1]).
    #[arg(long)]
    alpha: Option<PathBuf>,
    /// Write RGBA with the coverage as alpha.
    #[arg(long)]
    transparent: bool,
    /// Bits per channel of the PNG: 8 (dithered) or 16.
    #[arg(long, default_value_t = 8)]
    bit_depth: u8,
    /// Accelerations: none, auto (what pays off for the scene) or a comma-separated list of
    /// bounds (Hart Fig. 4), hierarchy (Fig. 4 over a tree of bounding boxes), triangle
    /// (Fig. 5), convex (Theorem 4, Corollary 4.1), relax
    /// (over-relaxation), prune (per-cell pruned programs and bounding-sphere skips),
    /// segment (local Lipschitz constants of soft objects) and tiles (programs pruned per
    /// tile of the picture and slab of depth).
    #[arg(long, default_value = "auto")]
    accel: String,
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
    /// Draw the heatmap's legend (colour ramp, scale, step-limit colour) into the image.
    #[arg(long)]
    legend: bool,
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
    /// Accelerations the shader applies: none, auto or bounds (bounding-sphere culling in
    /// unions, Hart Fig. 4); the CPU's others do not fit a shader.
    #[arg(long, default_value = "auto")]
    accel: String,
}

#[derive(clap::Args, Debug)]
struct MeshArgs {
    /// Scene file (JSON, or a PNG zeno exported).
    scene: PathBuf,
    /// Output mesh: .stl, .obj (with an MTL), .ply, .glb or .3mf (by extension).
    #[arg(short, long)]
    output: PathBuf,
    /// The largest |f| at a vertex, in scene units [default: the cell side / 64]. Given
    /// alone, the mesh is adaptive, from 32 cells per side down to 1024 where needed, until
    /// |f| at every triangle's centre is within it.
    #[arg(long)]
    tolerance: Option<f64>,
    /// Cells per side of the bounding cube [default: 128].
    #[arg(long)]
    resolution: Option<u32>,
    /// Adaptive: the coarsest cells per side where the surface passes (which sets the
    /// smallest feature always caught); finer cells, down to --resolution's, only where the
    /// flat triangles would leave the surface by more than the tolerance [default: 32 with
    /// --tolerance alone, else the resolution: a uniform grid].
    #[arg(long)]
    coarsest: Option<u32>,
    /// At most this many triangles: the resolution is halved until the mesh fits.
    #[arg(long)]
    max_triangles: Option<usize>,
    /// Also write the report as JSON.
    #[arg(long)]
    report: Option<PathBuf>,
    /// Leave out the root union's unbounded children (ground planes).
    #[arg(long)]
    bounded_only: bool,
    /// Collapse edges wherever the mesh stays closed and manifold, its vertices within the
    /// tolerance, its triangles within it (or no farther than they were) and off the
    /// creases: several times fewer triangles on smooth and flat parts [default].
    #[arg(long, overrides_with = "no_simplify")]
    simplify: bool,
    /// Keep marching tetrahedra's triangles as they are (sharpened, not simplified): a few
    /// times faster, several times the triangles.
    #[arg(long)]
    no_simplify: bool,
}

#[derive(clap::Args, Debug)]
struct BenchArgs {
    /// Scene files; every built-in asset scene when omitted (and --table2 is not given).
    scenes: Vec<PathBuf>,
    /// Write one row per scene and configuration as CSV.
    #[arg(long)]
    csv: Option<PathBuf>,
    /// Plot time against image error with each configuration's Pareto front (PNG).
    #[arg(long)]
    plot: Option<PathBuf>,
    #[arg(long, default_value_t = 160)]
    width: u32,
    #[arg(long, default_value_t = 120)]
    height: u32,
    /// CPU acceleration sets to measure, separated by spaces or semicolons (each a --accel
    /// value); default: none, each acceleration alone, and auto.
    #[arg(long)]
    configs: Option<String>,
    /// Only each scene's own epsilon and step limit (no sweep).
    #[arg(long)]
    quick: bool,
    /// Runs per configuration; the least wall time is reported.
    #[arg(long, default_value_t = 3)]
    repeat: u32,
    /// Leave the GPU out.
    #[arg(long)]
    no_gpu: bool,
    /// Hart's Table 2 on the primary rays (sphere, nine spheres and plane, logo), at
    /// --width x --height.
    #[arg(long)]
    table2: bool,
    /// Write the step-size histograms of Hart Figs. 11 and 12 (PNG).
    #[arg(long)]
    histograms: Option<PathBuf>,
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
        None => run_editor(None),
        Some(Command::Edit { scene }) => run_editor(Some(scene)),
        Some(c) => run_command(c),
    };
    match res {
        Ok(()) => 0,
        Err(f) => {
            eprintln!("zeno: {}", f.message);
            f.code
        }
    }
}

fn run_command(c: Command) -> Result<(), Failure> {
    if !matches!(c, Command::Edit { .. }) {
        grow_heaps_in_large_steps();
    }
    match c {
        Command::Render(args) => render::run(&args),
        Command::GpuRender(args) => crate::cli::gpu_render::run(&args),
        Command::Check { scene } => cmd_check(&scene),
        Command::Mesh(args) => mesh::run(&args),
        Command::Bench(args) => bench::run(&args),
        Command::Stress { json, quick } => stress::run(json.as_deref(), quick),
        Command::Edit { scene } => run_editor(Some(scene)),
    }
}

/// Batch commands build octree cells from every worker thread, and glibc grows a thread's
/// heap a few pages at a time, one `mprotect` each (8,000 in the particles' render, a tenth
/// of its time). Steps of 64 MiB, a whole heap, leave 20; pages count only once touched.
/// Not for the editor: trimming keeps the pad, so freed memory would stay resident.
fn grow_heaps_in_large_steps() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only sets a tunable of glibc's allocator, before any thread starts.
    unsafe {
        libc::mallopt(libc::M_TOP_PAD, 64 << 20);
    }
}

/// The editor's exports run on fresh threads beside the preview's and the GPU driver's, and
/// glibc gave each a heap of its own (up to eight per core) that kept what the mesher freed
/// in pieces too small to return: resident memory grew by about 45 MB with every mesh
/// export of the default scene (192 MB to 632 MB after nine, with `malloc_trim`). Two heaps
/// share that work: 184 MB at start, 231 MB after six exports; the exports take as long.
fn keep_few_heaps() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only sets a tunable of glibc's allocator, before any thread starts.
    unsafe {
        libc::mallopt(libc::M_ARENA_MAX, 2);
    }
}

/// Opens the editor; a scene that does not load is bad input (exit 2) before any window.
fn run_editor(scene: Option<PathBuf>) -> Result<(), Failure> {
    keep_few_heaps();
    if let Some(p) = &scene {
        load_scene(Some(p))?;
    }
    crate::ui::run(scene).map_err(|message| Failure { code: 1, message })
}

/// Loads a scene file (JSON, or a PNG that zeno rendered: it carries its scene), or the
/// built-in default scene.
pub fn load_scene(path: Option<&Path>) -> Result<Scene, Failure> {
    let Some(p) = path else {
        return Ok(scene::default_scene());
    };
    png::load_scene(p)
        .map(|(s, _)| s)
        .map_err(|e| bad_input(e.to_string()))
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
