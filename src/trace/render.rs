//! The reference renderer: bands of rows traced in parallel (rayon) straight into the output
//! buffers (memory proportional to the image, no second copy), progress on stderr for long
//! renders, cancellation from code, and the per-pixel outputs of SCENE_FORMAT.md.

use super::aa::{AaMode, PixelCtx, PixelOut, cone_pixel, plain_pixels, supersample_pixel};
use super::camera::RayCamera;
use super::list_march::{ListFlags, ListMarch};
use super::march::{MarchParams, Outcome};
use super::segment_march::SegmentMarch;
use super::shade::ShadeLight;
use super::tracer::Tracer;
use crate::accel::frustum::Frustum;
use crate::accel::grid::{Grid, ViewFirst};
use crate::accel::hierarchy::Hierarchy;
use crate::accel::{Accel, RELAX_OMEGA, objects::Objects};
use crate::compile::Program;
use crate::eval::tape::LANES;
use crate::eval::{Evaluator, Locate};
use crate::scene::Scene;
use rayon::prelude::*;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// Rows per parallel work item.
const BAND: usize = 8;

/// A band of rows of the frame (colour, alpha, depth, steps, normals), and whether it has
/// been traced.
struct Band<'f> {
    index: usize,
    color: &'f mut [[f32; 3]],
    alpha: &'f mut [f32],
    depth: &'f mut [f32],
    steps: &'f mut [u32],
    normal: &'f mut [[f32; 3]],
    done: bool,
}

#[derive(Clone, Debug)]
pub struct RenderOptions {
    pub width: u32,
    pub height: u32,
    pub max_steps: u32,
    pub max_distance: f64,
    pub epsilon: f64,
    pub aa: AaMode,
    /// Worker threads (None: all cores).
    pub threads: Option<usize>,
    /// Show a progress bar on stderr once a render has run for a second.
    pub progress: bool,
    /// Rows finished so far, for callers that show their own progress (the editor's export).
    pub rows_done: Option<std::sync::Arc<AtomicU64>>,
    /// Accelerations (resolved: `auto` already decided).
    pub accel: Accel,
    /// Bytes the octrees of pruned programs may hold (`accel::grid::BYTE_BUDGET`), past
    /// which they evict the cells used longest ago.
    pub octree_bytes: usize,
}

/// The document-level `"extra"` key under which zeno records how an image was rendered
/// (`{"aa": "cone"}`), so that rendering a PNG zeno wrote reproduces it.
pub const RENDER_EXTRA_KEY: &str = "zeno_render";

impl RenderOptions {
    /// The scene's own render settings (and the antialiasing a zeno PNG recorded).
    pub fn from_scene(scene: &Scene) -> RenderOptions {
        let r = &scene.render;
        let aa = scene
            .extra
            .as_ref()
            .and_then(|e| e.get(RENDER_EXTRA_KEY))
            .and_then(|z| z.get("aa"))
            .and_then(|a| a.as_str())
            .and_then(|a| a.parse().ok())
            .unwrap_or(AaMode::None);
        RenderOptions {
            width: r.width(),
            height: r.height(),
            max_steps: r.max_steps(),
            max_distance: r.max_distance(),
            epsilon: r.epsilon(),
            aa,
            threads: None,
            progress: false,
            rows_done: None,
            accel: Accel::NONE,
            octree_bytes: crate::accel::grid::BYTE_BUDGET,
        }
    }
}

impl RenderOptions {
    /// `scene` with these settings written into it (size, step limit, epsilon in `render`,
    /// the antialiasing under `extra`): what a PNG embeds, so that `zeno render OUT.png`
    /// renders the same image.
    pub fn recorded_in(&self, scene: &Scene) -> Scene {
        let mut s = scene.clone();
        let r = &mut s.render;
        r.present = true;
        r.width = Some(self.width);
        r.height = Some(self.height);
        r.max_steps = Some(self.max_steps);
        r.epsilon = Some(self.epsilon);
        let extra = s.extra.get_or_insert_with(Default::default);
        extra.insert(
            RENDER_EXTRA_KEY.into(),
            serde_json::json!({ "aa": self.aa.to_string() }),
        );
        s
    }
}

#[derive(Clone, Debug, Default, PartialEq)]
pub struct RenderStats {
    pub width: u32,
    pub height: u32,
    pub seconds: f64,
    pub primary_rays: u64,
    /// All distance evaluations: primary rays, normals, colours, shadow rays, antialiasing.
    pub distance_evaluations: u64,
    /// Node evaluations those cost (fewer where pruned programs or bounds stood in).
    pub node_evaluations: u64,
    pub mean_steps: f64,
    pub max_steps: u32,
    pub hit_fraction: f64,
    /// Primary rays the step limit stopped before the epsilon rule held (then decided at
    /// their closest approach or by a continuation, `trace::decide`).
    pub nonconverged_rays: u64,
    /// Primary rays left undecided by that too (painted as background).
    pub undecided_rays: u64,
    /// Pixels supersampled by adaptive antialiasing.
    pub supersampled_pixels: u64,
    /// Octree cells dropped to keep within `RenderOptions::octree_bytes`.
    pub evicted_cells: u64,
}

/// A rendered image and its auxiliary outputs, row-major with row 0 at the top.
#[derive(Clone, Debug)]
pub struct Frame {
    pub width: u32,
    pub height: u32,
    /// Linear RGB, composited over the background.
    pub color: Vec<[f32; 3]>,
    /// Fraction of each pixel covered by geometry.
    pub alpha: Vec<f32>,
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

struct Progress {
    start: Instant,
    bar: indicatif::ProgressBar,
    shown: AtomicBool,
    enabled: bool,
}

impl Progress {
    fn new(total: u64, enabled: bool) -> Progress {
        let bar = indicatif::ProgressBar::hidden();
        bar.set_length(total);
        Progress {
            start: Instant::now(),
            bar,
            shown: AtomicBool::new(false),
            enabled,
        }
    }

    fn tick(&self, n: u64) {
        if !self.enabled {
            return;
        }
        self.bar.inc(n);
        if self.start.elapsed() > Duration::from_secs(1)
            && !self.shown.swap(true, Ordering::Relaxed)
        {
            self.bar.set_style(
                indicatif::ProgressStyle::with_template(
                    "rendering {bar:40} {percent:>3}% eta {eta}",
                )
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
            );
            self.bar
                .set_draw_target(indicatif::ProgressDrawTarget::stderr());
        }
    }
}

fn store(frame_row: (&mut [f32; 3], &mut f32, &mut f32, &mut u32, &mut [f32; 3]), px: &PixelOut) {
    let (c, a, d, s, n) = frame_row;
    *c = px.color.as_vec3().to_array();
    *a = px.alpha as f32;
    *d = if px.primary.outcome == Outcome::Hit {
        px.primary.t as f32
    } else {
        f32::INFINITY
    };
    *s = px.primary.steps;
    *n = px.normal.as_vec3().to_array();
}

/// What every tracer of a render shares but the octrees, which they borrow for a wave of
/// bands at most (see `render_in_pool`).
struct TracerParts<'p> {
    prog: &'p Program,
    tape: &'p crate::eval::tape::Tape,
    union: Option<&'p dyn crate::eval::Union>,
    list: Option<(&'p Objects, ListFlags)>,
    soft: Option<&'p crate::accel::soft::SoftGrid>,
}

impl TracerParts<'_> {
    fn tracer<'a>(&'a self, locate: Option<&'a dyn Locate>) -> Tracer<'a> {
        Tracer {
            ev: Evaluator::with_tape(self.prog, locate, self.tape).with_union(self.union),
            list: self.list.map(|(o, flags)| ListMarch::new(o, flags)),
            segment: self.soft.map(SegmentMarch::new),
        }
    }
}

/// A render's octrees of pruned programs: the world's and, with `tiles`, the view's.
struct Octrees {
    world: Option<Grid>,
    view: Option<Grid>,
}

impl Octrees {
    fn all(&self) -> impl Iterator<Item = &Grid> {
        self.world.iter().chain(&self.view)
    }

    /// Whether one of them wants eviction (bands not yet started then wait).
    fn pressed(&self) -> bool {
        self.all().any(Grid::wants_eviction)
    }

    fn next_band(&self) {
        self.all().for_each(Grid::next_band);
    }

    /// `Grid::evict` on each, while nothing borrows them; the cells dropped.
    fn evict(&mut self) -> usize {
        self.world
            .iter_mut()
            .chain(&mut self.view)
            .map(Grid::evict)
            .sum()
    }

    /// The view's octree, with the world's for the points outside it.
    fn view_first(&self) -> Option<ViewFirst<'_>> {
        self.view.as_ref().map(|view| ViewFirst {
            view,
            rest: self.world.as_ref(),
        })
    }
}

/// What the bands count as they are traced.
struct Tallies {
    /// Primary rays stopped by the step limit (`RenderStats::nonconverged_rays`).
    nonconverged: AtomicU64,
    /// Those of them left undecided (`RenderStats::undecided_rays`).
    undecided: AtomicU64,
    /// Per pixel, whether the cone test flagged an edge (adaptive antialiasing only).
    edges: Vec<AtomicBool>,
}

/// Traces every pixel of band `b` with `ev` into the band's rows.
fn trace_band(cx: &PixelCtx, ev: &mut Tracer, b: &mut Band, aa: AaMode, tallies: &Tallies) {
    let w = cx.cam.width as usize;
    let c_len = b.color.len();
    // Pixel (i, j) of the band's k-th, stepped along (no divisions per pixel).
    let (mut i, mut j) = (0u32, (b.index * BAND) as u32);
    let next = |(i, j): (u32, u32)| {
        if i as usize + 1 == w {
            (0, j + 1)
        } else {
            (i + 1, j)
        }
    };
    // Without antialiasing, neighbouring pixels' primary rays march together, into buffers
    // kept for the band.
    let mut plain: Vec<PixelOut> = Vec::with_capacity(LANES);
    let mut group = [(0u32, 0u32); LANES];
    for (k, row) in (b.color.iter_mut())
        .zip(b.alpha.iter_mut())
        .zip(b.depth.iter_mut())
        .zip(b.steps.iter_mut())
        .zip(b.normal.iter_mut())
        .enumerate()
    {
        let px = match aa {
            AaMode::None => {
                let lane = k % LANES;
                if lane == 0 {
                    let m = LANES.min(c_len - k);
                    let mut at = (i, j);
                    for g in &mut group[..m] {
                        *g = at;
                        at = next(at);
                    }
                    plain_pixels(cx, ev, &group[..m], &mut plain);
                }
                plain[lane].clone()
            }
            AaMode::Cone | AaMode::Adaptive(_) => cone_pixel(cx, ev, i, j),
            AaMode::Supersample(n) => supersample_pixel(cx, ev, i, j, n),
        };
        if px.primary.limited {
            tallies.nonconverged.fetch_add(1, Ordering::Relaxed);
        }
        if px.primary.outcome == Outcome::StepLimit {
            tallies.undecided.fetch_add(1, Ordering::Relaxed);
        }
        if px.edge && !tallies.edges.is_empty() {
            tallies.edges[j as usize * w + i as usize].store(true, Ordering::Relaxed);
        }
        let ((((c, a), d), s), nm) = row;
        store((c, a, d, s, nm), &px);
        (i, j) = next((i, j));
    }
}

/// What the evaluators look cells up in: the view's octree first where there is one.
fn locate_of<'a>(
    view: Option<&'a ViewFirst<'a>>,
    world: Option<&'a Grid>,
) -> Option<&'a dyn Locate> {
    match view {
        Some(v) => Some(v as &dyn Locate),
        None => world.map(|g| g as &dyn Locate),
    }
}

fn render_in_pool(
    scene: &Scene,
    prog: &Program,
    opts: &RenderOptions,
    cancel: &AtomicBool,
) -> Result<Frame, Cancelled> {
    let start = Instant::now();
    let (w, h) = (opts.width as usize, opts.height as usize);
    let cam = RayCamera::new(&scene.camera, opts.width, opts.height);
    let lights: Vec<ShadeLight> = scene.lights().iter().map(ShadeLight::from_scene).collect();
    let cx = PixelCtx {
        cam: &cam,
        mp: MarchParams {
            max_steps: opts.max_steps,
            max_distance: opts.max_distance,
            epsilon: opts.epsilon,
            pixel_angle: cam.pixel_angle,
            relax: if opts.accel.relax { RELAX_OMEGA } else { 1.0 },
        },
        lights: &lights,
        background: scene.background(),
        exact: prog.root().info.exact,
        horizon: super::yonder::Horizon::of(prog),
    };
    let n = w * h;
    let mut frame = Frame {
        width: opts.width,
        height: opts.height,
        color: vec![[0.0; 3]; n],
        alpha: vec![0.0; n],
        depth: vec![f32::INFINITY; n],
        steps: vec![0; n],
        normal: vec![[0.0; 3]; n],
        stats: RenderStats::default(),
    };
    let budget = crate::accel::grid::budget(opts.accel, opts.octree_bytes);
    let mut octrees = Octrees {
        world: Grid::for_render(prog, &scene.camera, opts.max_distance, opts.accel, budget),
        view: opts
            .accel
            .tiles
            .then(|| {
                let aspect = opts.width as f64 / opts.height.max(1) as f64;
                let bound = prog.root().info.bound;
                Frustum::of(&scene.camera, aspect, bound, opts.max_distance)
            })
            .flatten()
            .map(|f| Grid::for_view(prog, f, budget)),
    };
    let objects = if opts.accel.list() {
        Objects::of(prog)
    } else {
        None
    };
    let flags = ListFlags {
        bounds: opts.accel.bounds,
        triangle: opts.accel.triangle,
        convex: opts.accel.convex,
    };
    // Segment tracing needs a scene that is one soft-object node, and the grid of its keys.
    let soft = opts
        .accel
        .segment
        .then(|| crate::accel::soft::SoftGrid::of(prog))
        .flatten();
    let tape = crate::eval::tape::Tape::of(prog);
    let tree = opts
        .accel
        .hierarchy
        .then(|| Hierarchy::of(prog, 2))
        .flatten();
    let union = tree.as_ref().map(|t| t as &dyn crate::eval::Union);
    let parts = TracerParts {
        prog,
        tape: &tape,
        union,
        list: objects.as_ref().map(|o| (o, flags)),
        soft: soft.as_ref(),
    };
    let evaluations = AtomicU64::new(0);
    let node_evaluations = AtomicU64::new(0);
    // Tracers are reused across work items: each item hands over what it counted.
    let count = |(e, n): (u64, u64)| {
        evaluations.fetch_add(e, Ordering::Relaxed);
        node_evaluations.fetch_add(n, Ordering::Relaxed);
    };
    let tallies = Tallies {
        nonconverged: AtomicU64::new(0),
        undecided: AtomicU64::new(0),
        edges: if matches!(opts.aa, AaMode::Adaptive(_)) {
            (0..n).map(|_| AtomicBool::new(false)).collect()
        } else {
            Vec::new()
        },
    };
    let progress = Progress::new(h as u64, opts.progress);
    let chunk = BAND * w;
    // Bands are traced in waves. A wave ends early once an octree's budget fills (bands not
    // yet started wait for the next); between two waves nothing borrows the octrees, which
    // then drop their oldest cells (`Grid::evict`). Without that pressure the picture is
    // one wave: 16 bands a wave made the muscle 1.23x slower at 640x480 (each wave waits for
    // its slowest band).
    let mut bands: Vec<Band> = frame
        .color
        .chunks_mut(chunk)
        .zip(frame.alpha.chunks_mut(chunk))
        .zip(frame.depth.chunks_mut(chunk))
        .zip(frame.steps.chunks_mut(chunk))
        .zip(frame.normal.chunks_mut(chunk))
        .enumerate()
        .map(|(index, ((((color, alpha), depth), steps), normal))| Band {
            index,
            color,
            alpha,
            depth,
            steps,
            normal,
            done: false,
        })
        .collect();
    let mut evicted = 0;
    loop {
        // Where eviction could not relieve an octree, the wave runs to the end.
        let relieved = !octrees.pressed();
        let view_first = octrees.view_first();
        bands.par_iter_mut().filter(|b| !b.done).for_each_init(
            || parts.tracer(locate_of(view_first.as_ref(), octrees.world.as_ref())),
            |ev, b| {
                if cancel.load(Ordering::Relaxed) || relieved && octrees.pressed() {
                    return;
                }
                b.done = true;
                octrees.next_band();
                trace_band(&cx, ev, b, opts.aa, &tallies);
                count(ev.take_counts());
                let rows = (b.color.len() / w.max(1)) as u64;
                progress.tick(rows);
                if let Some(done) = &opts.rows_done {
                    done.fetch_add(rows, Ordering::Relaxed);
                }
            },
        );
        if cancel.load(Ordering::Relaxed) || bands.iter().all(|b| b.done) {
            break;
        }
        evicted += octrees.evict();
    }
    drop(bands);
    evicted += octrees.evict();
    let view_first = octrees.view_first();
    let mut supersampled = 0u64;
    if let AaMode::Adaptive(ns) = opts.aa {
        // Edges: what the cone test flagged, pixels whose neighbours disagree on hit/miss, and
        // contrast against a neighbour (shadow and colour edges) of more than 1/32 in sRGB.
        let hit = |k: usize| frame.depth[k].is_finite();
        let luma: Vec<f32> = frame
            .color
            .iter()
            .map(|c| crate::export::png::srgb_encode(0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2]))
            .collect();
        let differs =
            |a: usize, b: usize| hit(a) != hit(b) || (luma[a] - luma[b]).abs() > 1.0 / 32.0;
        let flagged: Vec<usize> = (0..n)
            .filter(|&k| {
                let (i, j) = (k % w, k / w);
                tallies.edges[k].load(Ordering::Relaxed)
                    || (i > 0 && differs(k - 1, k))
                    || (i + 1 < w && differs(k + 1, k))
                    || (j > 0 && differs(k - w, k))
                    || (j + 1 < h && differs(k + w, k))
            })
            .collect();
        supersampled = flagged.len() as u64;
        let results: Vec<(usize, PixelOut)> = flagged
            .par_iter()
            .map_init(
                || parts.tracer(locate_of(view_first.as_ref(), octrees.world.as_ref())),
                |ev, &k| {
                    let px = supersample_pixel(&cx, ev, (k % w) as u32, (k / w) as u32, ns);
                    count(ev.take_counts());
                    (k, px)
                },
            )
            .collect();
        for (k, px) in results {
            frame.color[k] = px.color.as_vec3().to_array();
            frame.alpha[k] = px.alpha as f32;
        }
    }
    progress.bar.finish_and_clear();
    if cancel.load(Ordering::Relaxed) {
        return Err(Cancelled);
    }
    let total_steps: u64 = frame.steps.iter().map(|&s| s as u64).sum();
    let hits = frame.depth.iter().filter(|d| d.is_finite()).count();
    frame.stats = RenderStats {
        width: opts.width,
        height: opts.height,
        seconds: start.elapsed().as_secs_f64(),
        primary_rays: n as u64,
        distance_evaluations: evaluations.load(Ordering::Relaxed),
        node_evaluations: node_evaluations.load(Ordering::Relaxed),
        mean_steps: total_steps as f64 / n.max(1) as f64,
        max_steps: frame.steps.iter().copied().max().unwrap_or(0),
        hit_fraction: hits as f64 / n.max(1) as f64,
        nonconverged_rays: tallies.nonconverged.load(Ordering::Relaxed),
        undecided_rays: tallies.undecided.load(Ordering::Relaxed),
        supersampled_pixels: supersampled,
        evicted_cells: evicted as u64,
    };
    Ok(frame)
}
