//! The progressive preview renderer. Owns its buffers and a pipeline cache keyed by the
//! shader's topology hash; `set_scene` rewrites only the parameter buffer when the topology is
//! unchanged.

use super::context::GpuContext;
use crate::compile::Program;
use crate::compile::wgsl::{self, Access, BINDINGS, Bind, FrameUniforms};
use crate::scene::{LightKind, Scene};
use crate::trace::RayCamera;
use crate::trace::shade::ShadeLight;
use std::collections::HashMap;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Block size of each progressive level: 1/8, 1/4, 1/2 of the resolution, then full.
pub const LEVEL_BLOCKS: [u32; 4] = [8, 4, 2, 1];
/// Pixels per side of one dispatched tile in whole passes (`render_pass`, `accumulate`).
const TILE_PIXELS: u32 = 256;
/// Rays per side of a progressive tile: `step` sizes its tiles from the measured cost per
/// ray so that one tile takes about half the frame budget, within these limits.
const STEP_TILE_MIN: u32 = 8;
const STEP_TILE_MAX: u32 = 256;
/// Jittered samples accumulated after the full-resolution level.
pub const MAX_SAMPLES: u32 = 64;
/// Rays a pass needs before its mean cost per ray estimates the time to converge.
const MIN_ESTIMATE_RAYS: f64 = 16384.0;
/// Node evaluations per ray and dispatch: with the interpreter's loop over a program's events
/// this keeps every invocation far below llvmpipe's limit of 65,535 loop iterations, and a
/// dispatch short enough for a real GPU's watchdog.
pub const NODE_BUDGET: u32 = 16384;

/// Topologies whose pipelines a renderer keeps (undo and redo across a few structural edits
/// build nothing; older ones are built again, from the driver's cache where it has one).
pub const PIPELINE_CACHE: usize = 6;
/// Most rays one dispatch traces (the largest tile), and the bytes of one ray's march state
/// (`Ray` in shaders/trace.wgsl).
const MAX_TILE_RAYS: u64 = (STEP_TILE_MAX * STEP_TILE_MAX) as u64;
const RAY_STATE_BYTES: u64 = 96;

#[derive(Copy, Clone, Debug, PartialEq)]
pub enum PresentMode {
    Shaded,
    /// The work image alone.
    Heat,
    /// The work image blended over the shaded image with this opacity.
    Overlay(f32),
}

/// Where the progressive sequence stands.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Default)]
pub struct ProgressState {
    /// Index into `LEVEL_BLOCKS`; `LEVEL_BLOCKS.len()` once the full level is done.
    pub level: usize,
    /// Accumulated jittered samples after the full level.
    pub samples: u32,
    /// Next tile of the current pass.
    pub next_tile: u32,
}

impl ProgressState {
    pub fn finished(&self) -> bool {
        self.level >= LEVEL_BLOCKS.len() && self.samples >= MAX_SAMPLES
    }
}

/// What `set_scene` did about the pipeline.
#[derive(Clone, Debug, Default)]
pub struct BuildReport {
    /// A new pipeline was built (the topology was not in the cache).
    pub rebuilt: bool,
    /// Generation, validation and pipeline creation, in milliseconds.
    pub build_ms: f64,
    /// The build failed: the previous pipeline stays in use.
    pub error: Option<String>,
}

/// Everything a scene contributes to the GPU: shader, parameters, lights and camera.
pub struct SceneUpload {
    pub shader: wgsl::Shader,
    /// Which kind of code the shader is (straight, culled or looped).
    pub shader_code: wgsl::Code,
    pub params: Vec<f32>,
    pub lights: Vec<[f32; 4]>,
    pub camera: crate::scene::Camera,
    pub background: [f32; 3],
    pub max_steps: u32,
    pub max_distance: f32,
    pub epsilon: f32,
    /// Where surfaces fade before the yonder sphere (`horizon_row`).
    pub horizon: [f32; 4],
    /// Nodes (interpreter events, list entries) one scene evaluation costs at most.
    pub eval_cost: u32,
    /// Pruned code: the time its grid took to build, and what it holds.
    pub prune_ms: Option<f64>,
    pub cells: Option<CellStats>,
    /// Pruned code: what a value edit's quick patch of the grid reads (`patched`).
    pub snapshot: Option<Arc<wgsl::pruned::Snapshot>>,
}

/// What a grid of pruned programs holds (pruned code).
#[derive(Clone, Debug)]
pub struct CellStats {
    pub cells: usize,
    /// Distinct programs among the cells.
    pub programs: usize,
    /// Node evaluations of the costliest cell's program, and the mean over cells.
    pub max_cost: usize,
    pub mean_cost: f64,
    /// Blocks of the grid pruned for this upload, and blocks kept whole from the grid it
    /// was rebuilt from (none for a grid built afresh).
    pub blocks_pruned: usize,
    pub blocks_kept: usize,
}

impl SceneUpload {
    pub fn new(scene: &Scene, prog: &Program) -> SceneUpload {
        SceneUpload::with_code(scene, prog, wgsl::Code::for_program(prog))
    }

    /// The scene through the universal interpreter (`wgsl::universal`), whose pipeline is
    /// the same for every scene: `None` for programs it cannot run (frames nested deeper
    /// than it supports).
    pub fn interpreted(scene: &Scene, prog: &Program) -> Option<SceneUpload> {
        let params = wgsl::universal::params(prog)?;
        let code = wgsl::Code::Looped;
        Some(SceneUpload {
            shader: wgsl::universal::shader().clone(),
            shader_code: code,
            params,
            eval_cost: wgsl::eval_cost(prog, code),
            prune_ms: None,
            cells: None,
            ..SceneUpload::frame_of(scene, prog)
        })
    }

    /// Everything but the code: lights, camera, render settings and the horizon.
    fn frame_of(scene: &Scene, prog: &Program) -> SceneUpload {
        let bg = scene.background();
        SceneUpload {
            shader: wgsl::Shader {
                source: String::new(),
                topology_hash: 0,
                param_len: 0,
                uniform_params: false,
                blocks: Vec::new(),
            },
            shader_code: wgsl::Code::Straight,
            params: Vec::new(),
            lights: light_rows(scene),
            camera: scene.camera.clone(),
            background: [bg.x as f32, bg.y as f32, bg.z as f32],
            max_steps: scene.render.max_steps(),
            max_distance: scene.render.max_distance() as f32,
            epsilon: scene.render.epsilon() as f32,
            horizon: horizon_row(&crate::trace::yonder::Horizon::of(prog)),
            eval_cost: 1,
            prune_ms: None,
            cells: None,
            snapshot: None,
        }
    }

    /// After a value edit from `base_prog` (the program of `base`, an upload of pruned code)
    /// to `prog`: `base`'s grid patched for `prog` at once (`wgsl::pruned::patch`), with
    /// `base`'s shader, to show while the grid is rebuilt. `None` where that does not apply.
    pub fn patched(
        scene: &Scene,
        prog: &Program,
        (base, base_prog): (&SceneUpload, &Program),
    ) -> Option<SceneUpload> {
        let snap = base.snapshot.as_ref()?;
        let mut p = wgsl::pruned::patch(prog, base_prog, &base.params, snap)?;
        // A uniform array has the length the shader declares.
        if base.shader.uniform_params && p.params.len() > base.shader.param_len {
            return None;
        }
        p.params
            .resize(p.params.len().max(base.shader.param_len), 0.0);
        let cells = base.cells.clone().map(|c| CellStats {
            blocks_pruned: p.pruned,
            blocks_kept: 0,
            ..c
        });
        Some(SceneUpload {
            shader: base.shader.clone(),
            shader_code: wgsl::Code::Pruned,
            params: p.params,
            eval_cost: p.eval_cost,
            prune_ms: Some(p.ms),
            cells,
            ..SceneUpload::frame_of(scene, prog)
        })
    }

    /// As `new`, with straight-line or looped code chosen by the caller.
    pub fn with_code(scene: &Scene, prog: &Program, code: wgsl::Code) -> SceneUpload {
        match wgsl::pruned::grid_for(prog, code) {
            Some(grid) => SceneUpload::of_grid(scene, prog, grid).0,
            None => SceneUpload::unpruned(scene, prog, wgsl::resolve(prog, code, None)),
        }
    }

    /// Pruned code: the upload of `prog`'s grid, rebuilt from the grid of the upload
    /// `before` (of `before.1`, the program before a value edit, with its layout) where
    /// that is possible (`wgsl::pruned::rebuild`), else built afresh; and the new grid's
    /// layout, for the next rebuild. `before.3` is a buffer no upload uses any more (or an
    /// empty one), which a rebuild writes into; `drag`: the edit is a step of a continuous
    /// one (`cells::HOT_DRAG`). Falls back to `Code::unpruned`'s code without a grid.
    pub fn pruned(
        scene: &Scene,
        prog: &Program,
        before: Option<(&SceneUpload, &Program, wgsl::pruned::Layout, Vec<f32>)>,
        drag: bool,
    ) -> (SceneUpload, Option<wgsl::pruned::Layout>) {
        let rebuilt = before.and_then(|(up, p, layout, spare)| {
            (up.shader_code == wgsl::Code::Pruned)
                .then(|| wgsl::pruned::rebuild(prog, p, (&up.params, layout), (spare, drag)))
                .flatten()
        });
        match rebuilt.or_else(|| wgsl::pruned::grid_of(prog)) {
            Some(grid) => {
                let (up, layout) = SceneUpload::of_grid(scene, prog, grid);
                (up, Some(layout))
            }
            None => {
                let code = wgsl::Code::unpruned(prog, true);
                (SceneUpload::unpruned(scene, prog, code), None)
            }
        }
    }

    /// A buffer for the next rebuild of this grid to write into (`pruned`), its pages in
    /// memory already (written once): a fresh one faults them in, on the molecule 9 ms of
    /// its first edit. An eighth larger, for the programs rebuilds append.
    pub fn spare(&self) -> Vec<f32> {
        let n = self.params.len() + self.params.len() / 8;
        // Written, not `vec![0.0; n]`: zeroed memory comes as pages not yet faulted in.
        let mut v = Vec::with_capacity(n);
        v.resize(n, 0.0);
        v
    }

    fn of_grid(
        scene: &Scene,
        prog: &Program,
        mut grid: wgsl::pruned::Grid,
    ) -> (SceneUpload, wgsl::pruned::Layout) {
        let code = wgsl::Code::Pruned;
        let shader = wgsl::generate_for(prog, scene.lights().len(), code, Some(&grid));
        let l = &grid.layout;
        let (cells, programs, max_cost, mean_cost) = l.stats();
        let stats = CellStats {
            cells,
            programs,
            max_cost,
            mean_cost,
            blocks_pruned: l.blocks_pruned,
            blocks_kept: l.blocks_kept,
        };
        let (eval_cost, prune_ms) = (l.eval_cost(), l.prune_ms);
        let mut params = std::mem::take(&mut grid.params);
        params.resize(params.len().max(shader.param_len), 0.0);
        let up = SceneUpload {
            shader,
            shader_code: code,
            params,
            eval_cost,
            prune_ms: Some(prune_ms),
            cells: Some(stats),
            snapshot: Some(grid.snapshot.clone()),
            ..SceneUpload::frame_of(scene, prog)
        };
        (up, grid.layout)
    }

    /// Code without a grid.
    fn unpruned(scene: &Scene, prog: &Program, code: wgsl::Code) -> SceneUpload {
        let shader = wgsl::generate_for(prog, scene.lights().len(), code, None);
        let mut params = wgsl::params_for(prog, code, None);
        // A uniform binding must cover the whole array the shader declares.
        params.resize(params.len().max(shader.param_len), 0.0);
        SceneUpload {
            shader,
            shader_code: code,
            params,
            eval_cost: wgsl::eval_cost(prog, code),
            ..SceneUpload::frame_of(scene, prog)
        }
    }
}

/// The tiles of `per` x `per` rays of a pass of `block`-pixel rays over `width` x `height`:
/// rows from the top, or with a `focus` (pixels), nearest it first (the edited object shows
/// before the rest of the pass).
fn tiles(width: u32, height: u32, block: u32, per: u32, focus: Option<[f32; 2]>) -> Vec<[u32; 4]> {
    let bw = width.div_ceil(block);
    let bh = height.div_ceil(block);
    let mut out = Vec::new();
    for ty in 0..bh.div_ceil(per) {
        for tx in 0..bw.div_ceil(per) {
            let (x0, y0) = (tx * per, ty * per);
            out.push([x0, y0, per.min(bw - x0), per.min(bh - y0)]);
        }
    }
    if let Some([fx, fy]) = focus {
        let away = |t: &[u32; 4]| {
            let cx = (t[0] as f32 + 0.5 * t[2] as f32) * block as f32 - fx;
            let cy = (t[1] as f32 + 0.5 * t[3] as f32) * block as f32 - fy;
            (cx * cx + cy * cy) as u64
        };
        out.sort_by_key(away);
    }
    out
}

/// The horizon as the shader reads it (`Frame::horizon`): the bounded content's sphere,
/// centre and radius; radius 0 where all content is unbounded; −1 where none is (no fade).
fn horizon_row(h: &crate::trace::yonder::Horizon) -> [f32; 4] {
    match (h.unbounded, h.bounded) {
        (false, _) => [0.0, 0.0, 0.0, -1.0],
        (true, None) => [0.0; 4],
        (true, Some(b)) => [
            b.center.x as f32,
            b.center.y as f32,
            b.center.z as f32,
            b.radius as f32,
        ],
    }
}

/// The lights as the shader reads them, three vec4 rows each, with the reference's own
/// light conversion (normalised directions, radiance).
fn light_rows(scene: &Scene) -> Vec<[f32; 4]> {
    let lights: Vec<ShadeLight> = scene.lights().iter().map(ShadeLight::from_scene).collect();
    let mut l = Vec::new();
    for light in &lights {
        let (kind, v) = match light.kind {
            LightKind::Directional { direction } => (0.0, direction),
            LightKind::Point { position } => (1.0, position),
        };
        let rad = light.radiance;
        l.push([kind, light.softness as f32, 0.0, 0.0]);
        l.push([v.x as f32, v.y as f32, v.z as f32, 0.0]);
        l.push([rad.x as f32, rad.y as f32, rad.z as f32, 0.0]);
    }
    l
}

/// A coarse picture made elsewhere, one colour and depth per block of pixels (the editor's
/// CPU stand-in while a pipeline compiles, `ui::standin`), for [`Renderer::show_image`].
#[derive(Clone, Debug)]
pub struct CoarseImage {
    /// The image size it was made for, in pixels, and its block size.
    pub size: [u32; 2],
    pub block: u32,
    /// Blocks per row and rows of blocks.
    pub cols: u32,
    pub rows: u32,
    /// Per block, row-major: linear RGB, the same as the preview's image holds it (sRGB
    /// bytes, red lowest, alpha 255) and the first-hit distance (+inf for a miss).
    pub color: Vec<[f32; 3]>,
    pub rgba: Vec<u32>,
    pub depth: Vec<f32>,
}

/// A scene's compiled pipelines, as [`Renderer::warm`] hands them from one renderer to
/// another on the same device.
pub struct Pipelines {
    /// Parameters are bound as a uniform buffer (else as a storage buffer).
    uniform_params: bool,
    trace: wgpu::ComputePipeline,
    present: wgpu::ComputePipeline,
    eval: wgpu::ComputePipeline,
}

struct Targets {
    acc: wgpu::Buffer,
    depth: wgpu::Buffer,
    /// Per pixel: steps (with the step-limit flag), leaf.
    hits: wgpu::Buffer,
    image: wgpu::Buffer,
}

/// A frame read back from the GPU, row-major, row 0 at the top.
pub struct GpuFrame {
    pub width: u32,
    pub height: u32,
    /// sRGB RGBA8.
    pub rgba: Vec<u8>,
    /// First-hit ray parameter (+inf for a miss).
    pub depth: Vec<f32>,
    /// Distance evaluations of the primary ray, with `heat::STEP_LIMIT_FLAG` for step-limit rays.
    pub steps: Vec<u32>,
    /// Program index of the leaf nearest the first hit (least |value|, as `App::pick`
    /// chooses), `u32::MAX` for a miss or a step-limit ray.
    pub leaf: Vec<u32>,
}

pub struct Renderer {
    device: wgpu::Device,
    queue: wgpu::Queue,
    /// Bind group and pipeline layouts for uniform [0] and storage [1] parameters.
    layouts: [wgpu::BindGroupLayout; 2],
    pipeline_layouts: [wgpu::PipelineLayout; 2],
    /// Pipelines by topology, with when each was last used: at most [`PIPELINE_CACHE`]
    /// (lavapipe holds about 20 MB of compiled code per pipeline, so an editing session
    /// grew by that much with every structural edit).
    cache: HashMap<u64, (Arc<Pipelines>, u64)>,
    uses: u64,
    current: Option<Arc<Pipelines>>,
    /// Pipelines built so far (cache misses that succeeded).
    pub builds: usize,
    /// The last shader error, shown until a build succeeds.
    pub last_error: Option<String>,
    uniforms: wgpu::Buffer,
    params: wgpu::Buffer,
    lights: wgpu::Buffer,
    targets: Targets,
    /// The tile's march state between dispatches, and where its unfinished count is read.
    rays: wgpu::Buffer,
    unfinished: wgpu::Buffer,
    /// The current progressive tile was dispatched and has unfinished rays: the next
    /// dispatch resumes it. Its GPU time so far, in nanoseconds.
    tile_open: bool,
    tile_ns: f64,
    /// Node evaluations per ray and dispatch ([`NODE_BUDGET`]), and what one scene
    /// evaluation costs: their ratio is the frame's evaluation budget.
    node_budget: u32,
    eval_cost: u32,
    /// Trace dispatches so far (each bounded by the budget).
    pub trace_dispatches: u64,
    bind_group: Option<(bool, wgpu::BindGroup)>,
    frame: FrameUniforms,
    width: u32,
    height: u32,
    progress: ProgressState,
    /// The scene's camera (rays are regenerated when the size changes).
    camera: Option<crate::scene::Camera>,
    /// Rays per side of the tiles of the current progressive pass.
    step_tile: u32,
    /// Where the user looks (`set_focus`), and where the pass under way began its tiles.
    focus: Option<[f32; 2]>,
    pass_focus: Option<[f32; 2]>,
    /// Measured GPU time per ray of the last progressive tile, in nanoseconds.
    ns_per_ray: f64,
    /// The costliest tile's ns per ray in this pass and in the last: the next pass's tiles
    /// are sized by the larger, so that no tile of it takes much more than the budget
    /// (sized by the last tile's cost, a pass after cheap sky tiles got tiles whose
    /// dispatches took a second each on the molecule).
    worst_ns_per_ray: [f64; 2],
    /// Wall time of the current progressive pass so far, and of the last one finished.
    pass_ms: f64,
    last_pass_ms: Option<f64>,
    /// Rays of the current pass so far, and the mean cost per ray of the passes finished
    /// since the last restart (nanoseconds): what the time to converge is estimated from,
    /// steadier than one tile's cost.
    pass_rays: f64,
    mean_ns_per_ray: Option<f64>,
    /// What the image buffer shows once the sequence has finished: while it stays so, `step`
    /// does no GPU work at all.
    presented: Option<Look>,
    /// How the image buffer was last presented, and the pixels traced since (rectangles x0,
    /// y0, x1, y1, one per row band of tiles): a present in the same look converts only
    /// those.
    shown: Option<Look>,
    dirty: Vec<[u32; 4]>,
    /// Counts present passes: the image buffer changed when this did.
    image_generation: u64,
    /// Samples `accumulate` added since the last restart.
    accumulated: u32,
    /// Measured cost of presenting one pixel, in nanoseconds (0 until measured): `step`
    /// sizes its tiles and stops tracing so that the present of what it traced fits the
    /// budget too (a full 1280x720 present took 87 ms on lavapipe).
    present_ns_px: f64,
    /// Pixels the last present converted.
    presented_px: u64,
}

/// How an image is presented: mode, heat scale bits and highlight. A present in another look
/// converts every pixel.
type Look = (PresentMode, u32, [u32; 4], [[u32; 4]; 2]);

fn storage(
    device: &wgpu::Device,
    label: &str,
    size: u64,
    extra: wgpu::BufferUsages,
) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size: size.max(16),
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST | extra,
        mapped_at_creation: false,
    })
}

fn targets(device: &wgpu::Device, n: u64) -> Targets {
    let src = wgpu::BufferUsages::COPY_SRC;
    Targets {
        acc: storage(device, "zeno accumulation", n * 16, src),
        depth: storage(device, "zeno depth", n * 4, src),
        hits: storage(device, "zeno hits", n * 8, src),
        image: storage(device, "zeno image", n * 4, src),
    }
}

fn entry(binding: u32, ty: wgpu::BufferBindingType) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty,
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

impl Renderer {
    pub fn new(ctx: &GpuContext) -> Renderer {
        let device = ctx.device.clone();
        let ro = wgpu::BufferBindingType::Storage { read_only: true };
        let rw = wgpu::BufferBindingType::Storage { read_only: false };
        // One entry per row of the binding table the WGSL declarations come from.
        let layout = |params: wgpu::BufferBindingType| {
            let entries = BINDINGS.map(|b| {
                let ty = match b.access {
                    Access::Read => ro,
                    Access::ReadWrite => rw,
                    Access::Params => params,
                };
                entry(b.bind as u32, ty)
            });
            device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some("zeno preview"),
                entries: &entries,
            })
        };
        let layouts = [layout(wgpu::BufferBindingType::Uniform), layout(ro)];
        let pipeline_layout = |l: &wgpu::BindGroupLayout| {
            device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("zeno preview"),
                bind_group_layouts: &[Some(l)],
                ..Default::default()
            })
        };
        let pipeline_layouts = [pipeline_layout(&layouts[0]), pipeline_layout(&layouts[1])];
        Renderer::with_layouts(
            ctx.device.clone(),
            ctx.queue.clone(),
            layouts,
            pipeline_layouts,
        )
    }

    /// A renderer of its own (buffers, cache, state) sharing this one's device and layouts:
    /// the pipelines it builds ([`Renderer::warm`]) bind to this one's buffers.
    pub fn twin(&self) -> Renderer {
        Renderer::with_layouts(
            self.device.clone(),
            self.queue.clone(),
            self.layouts.clone(),
            self.pipeline_layouts.clone(),
        )
    }

    fn with_layouts(
        device: wgpu::Device,
        queue: wgpu::Queue,
        layouts: [wgpu::BindGroupLayout; 2],
        pipeline_layouts: [wgpu::PipelineLayout; 2],
    ) -> Renderer {
        let uniforms = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("zeno frame"),
            size: std::mem::size_of::<FrameUniforms>() as u64,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let params = storage(&device, "zeno params", 16, wgpu::BufferUsages::UNIFORM);
        let lights = storage(&device, "zeno lights", 16, wgpu::BufferUsages::empty());
        let targets = targets(&device, 1);
        let rays = storage(
            &device,
            "zeno rays",
            16 + MAX_TILE_RAYS * RAY_STATE_BYTES,
            wgpu::BufferUsages::COPY_SRC,
        );
        let unfinished = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("zeno unfinished"),
            size: 4,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        Renderer {
            rays,
            unfinished,
            tile_open: false,
            tile_ns: 0.0,
            node_budget: NODE_BUDGET,
            eval_cost: 1,
            trace_dispatches: 0,
            queue,
            layouts,
            pipeline_layouts,
            cache: HashMap::new(),
            uses: 0,
            current: None,
            builds: 0,
            last_error: None,
            uniforms,
            params,
            lights,
            targets,
            bind_group: None,
            frame: FrameUniforms::default(),
            width: 1,
            height: 1,
            progress: ProgressState::default(),
            camera: None,
            step_tile: 64,
            focus: None,
            pass_focus: None,
            ns_per_ray: 1000.0,
            worst_ns_per_ray: [0.0; 2],
            pass_ms: 0.0,
            last_pass_ms: None,
            present_ns_px: 0.0,
            presented_px: 0,
            pass_rays: 0.0,
            mean_ns_per_ray: None,
            presented: None,
            shown: None,
            dirty: Vec::new(),
            image_generation: 0,
            accumulated: 0,
            device,
        }
    }

    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    pub fn progress(&self) -> ProgressState {
        self.progress
    }

    /// Restarts the progressive sequence (after any edit).
    pub fn restart(&mut self) {
        self.progress = ProgressState::default();
        self.tile_open = false;
        self.tile_ns = 0.0;
        self.presented = None;
        // `shown` stays: the image keeps the last picture where no new ray has landed yet,
        // so the next present covers only the traced tiles (a full present of 1280x720
        // took 87 ms on lavapipe, most of a value edit's first frame).
        self.accumulated = 0;
        self.pass_ms = 0.0;
        self.last_pass_ms = None;
        self.pass_rays = 0.0;
    }

    /// Wall time of the last finished progressive pass, in milliseconds.
    pub fn last_pass_ms(&self) -> Option<f64> {
        self.last_pass_ms
    }

    /// The time the progressive sequence still needs at the measured cost per ray.
    pub fn time_to_converge(&self) -> Duration {
        let (w, h) = (self.width as f64, self.height as f64);
        let mut rays = 0.0;
        let p = self.progress;
        for (i, &b) in LEVEL_BLOCKS.iter().enumerate().skip(p.level) {
            let n = (w / b as f64).ceil() * (h / b as f64).ceil();
            rays += if i == p.level {
                let tiles = self.tiles(b, self.step_tile).len().max(1) as f64;
                n * (1.0 - p.next_tile as f64 / tiles)
            } else {
                n
            };
        }
        let full_done = if p.level >= LEVEL_BLOCKS.len() {
            let tiles = self.tiles(1, self.step_tile).len().max(1) as f64;
            p.samples as f64 + p.next_tile as f64 / tiles
        } else {
            0.0
        };
        rays += (MAX_SAMPLES as f64 - full_done).max(0.0) * w * h;
        let ns = self.mean_ns_per_ray.unwrap_or(self.ns_per_ray);
        Duration::from_secs_f64(rays * ns * 1e-9)
    }

    /// Builds the pipelines of `up` and runs them once on a 1x1 image, so that drivers that
    /// compile at the first dispatch (lavapipe) have compiled them: what a background thread
    /// does with a [`Renderer::twin`] while the editor's renderer keeps drawing. The result
    /// goes to [`Renderer::adopt`].
    pub fn warm(&mut self, up: &SceneUpload) -> Result<Arc<Pipelines>, String> {
        let report = self.set_scene(up);
        if let Some(e) = report.error {
            return Err(e);
        }
        self.set_size(1, 1);
        self.render_pass(1);
        self.present(PresentMode::Shaded, 1.0);
        self.current
            .clone()
            .ok_or_else(|| "no pipeline".to_string())
    }

    /// Builds the pipelines of `up` into the cache without drawing it, and dispatches each
    /// once over no pixels, so that a driver that compiles at the first dispatch (lavapipe)
    /// has compiled them: a later `set_scene` of that topology draws at once. The image,
    /// scene and progress stay as they were.
    pub fn prebuild(&mut self, up: &SceneUpload) -> BuildReport {
        let hash = up.shader.topology_hash;
        if self.cache.contains_key(&hash) {
            return BuildReport::default();
        }
        let current = self.current.clone();
        let error = self.last_error.clone();
        let report = self.load_shader(&up.shader.source, hash, up.shader.uniform_params);
        let built = self.current.clone();
        self.current = current;
        self.last_error = error;
        // A uniform array the bound buffer does not cover (or a buffer past the uniform
        // binding limit) cannot be dispatched: it then compiles at its first real dispatch.
        let size = self.params.size();
        let fits = !up.shader.uniform_params
            || (size >= up.shader.param_len as u64 * 4
                && size <= (wgsl::UNIFORM_PARAMS_MAX * 4) as u64);
        if let (Some(p), None, true) = (built, &report.error, fits) {
            let tile = self.frame.tile;
            self.frame.tile = [0, 0, 0, 0];
            // Not `eval` (tests only): it would read the points buffer whatever the tile.
            for pipeline in [&p.trace, &p.present] {
                self.dispatch(&p, pipeline, (1, 1));
            }
            self.frame.tile = tile;
            self.wait();
        }
        report
    }

    /// Shows `img` (made for this image size, or stretched to it: the viewport may change
    /// its size by a status bar's line while a stand-in stands) as the image, the
    /// accumulation (a later present of pixels no ray has reached keeps it) and the depth
    /// map (the viewport's grid hides behind it), with no leaf ids; the scene and its
    /// progress stay as they were, so the caller stops stepping until it sets the scene
    /// `img` shows.
    pub fn show_image(&mut self, img: &CoarseImage) {
        let (w, h) = (self.width, self.height);
        let blocks = (img.cols * img.rows) as usize;
        let complete = [img.color.len(), img.rgba.len(), img.depth.len()] == [blocks; 3];
        if blocks == 0 || !complete || img.size.contains(&0) {
            return;
        }
        // Pixel x of this image lies at x · size / w of the one `img` was made for.
        let (sx, sy) = (img.size[0] as f64 / w as f64, img.size[1] as f64 / h as f64);
        let block_x = |x: u32| (((x as f64 * sx) as u32) / img.block).min(img.cols - 1);
        let block_y = |y: u32| (((y as f64 * sy) as u32) / img.block).min(img.rows - 1);
        // One row of pixels per row of blocks, uploaded once (about 1 MB at 1280x720), then
        // copied down each block on the device: expanding and writing whole targets from
        // here took 45-80 ms on lavapipe.
        let (rows, wu) = (img.rows, w as usize);
        let mut image: Vec<u32> = Vec::with_capacity(wu * rows as usize);
        let mut acc: Vec<[f32; 4]> = Vec::with_capacity(wu * rows as usize);
        let mut depth: Vec<f32> = Vec::with_capacity(wu * rows as usize);
        for r in 0..rows {
            for x in 0..w {
                let k = (r * img.cols + block_x(x)) as usize;
                let c = img.color[k];
                image.push(img.rgba[k]);
                acc.push([c[0], c[1], c[2], 1.0]);
                depth.push(img.depth[k]);
            }
        }
        let hits = vec![[0u32, u32::MAX]; wu];
        let parts: [&[u8]; 4] = [
            bytemuck::cast_slice(&image),
            bytemuck::cast_slice(&acc),
            bytemuck::cast_slice(&depth),
            bytemuck::cast_slice(&hits),
        ];
        let mut offsets = [0u64; 4];
        let mut total = 0u64;
        for (o, p) in offsets.iter_mut().zip(parts) {
            *o = total;
            total += p.len() as u64;
        }
        let staging = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("zeno stand-in rows"),
            size: total,
            usage: wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        for (o, p) in offsets.iter().zip(parts) {
            self.queue.write_buffer(&staging, *o, p);
        }
        let mut enc = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("zeno stand-in"),
            });
        let targets = [
            (&self.targets.image, 4u64),
            (&self.targets.acc, 16),
            (&self.targets.depth, 4),
            (&self.targets.hits, 8),
        ];
        for y in 0..h as u64 {
            let r = block_y(y as u32) as u64;
            for (i, (target, bytes)) in targets.iter().enumerate() {
                let row = w as u64 * bytes;
                // The leaf ids are one row for all.
                let from = offsets[i] + if i == 3 { 0 } else { r * row };
                enc.copy_buffer_to_buffer(&staging, from, target, y * row, row);
            }
        }
        self.queue.submit([enc.finish()]);
        self.dirty.clear();
        self.image_generation += 1;
    }

    /// Drops every pipeline this renderer holds (a warmer on a device of its own keeps
    /// none: its pipelines only primed the driver's cache, and lavapipe's compiled code is
    /// about 25 MB a pipeline).
    pub fn drop_pipelines(&mut self) {
        self.cache.clear();
        self.current = None;
        self.bind_group = None;
    }

    /// Takes pipelines a twin built for the topology `hash`: a later `set_scene` of that
    /// topology builds nothing.
    pub fn adopt(&mut self, hash: u64, pipelines: Arc<Pipelines>) {
        if !self.cache.contains_key(&hash) {
            self.remember(hash, pipelines);
            self.builds += 1;
        }
    }

    /// Caches `p` for `hash` as just used, forgetting the least recently used beyond
    /// [`PIPELINE_CACHE`] (never the current one).
    fn remember(&mut self, hash: u64, p: Arc<Pipelines>) {
        self.uses += 1;
        self.cache.insert(hash, (p, self.uses));
        while self.cache.len() > PIPELINE_CACHE {
            let current = self.current.as_ref();
            let oldest = self
                .cache
                .iter()
                .filter(|(_, (q, _))| current.is_none_or(|c| !Arc::ptr_eq(c, q)))
                .min_by_key(|(_, (_, used))| *used)
                .map(|(h, _)| *h);
            match oldest {
                Some(h) => self.cache.remove(&h),
                None => break,
            };
        }
    }

    /// Whether `set_scene` of a scene with this topology would find its pipelines built.
    pub fn has_pipelines(&self, hash: u64) -> bool {
        self.cache.contains_key(&hash)
    }

    /// Builds (or finds in the cache) the pipelines of `source`. On failure the previous
    /// pipeline stays current and the error (naga's message with the source line) is kept.
    pub fn load_shader(&mut self, source: &str, hash: u64, uniform_params: bool) -> BuildReport {
        let start = Instant::now();
        self.uses += 1;
        if let Some((p, used)) = self.cache.get_mut(&hash) {
            *used = self.uses;
            self.current = Some(p.clone());
            self.last_error = None;
            return BuildReport::default();
        }
        let result = self.build(source, uniform_params);
        let build_ms = start.elapsed().as_secs_f64() * 1e3;
        match result {
            Ok(p) => {
                let p = Arc::new(p);
                self.current = Some(p.clone());
                self.remember(hash, p);
                self.builds += 1;
                self.last_error = None;
                BuildReport {
                    rebuilt: true,
                    build_ms,
                    error: None,
                }
            }
            Err(e) => {
                self.last_error = Some(e.clone());
                BuildReport {
                    rebuilt: false,
                    build_ms,
                    error: Some(e),
                }
            }
        }
    }

    fn build(&self, source: &str, uniform_params: bool) -> Result<Pipelines, String> {
        let layout = &self.pipeline_layouts[if uniform_params { 0 } else { 1 }];
        wgsl::validate(source)?;
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let desc = wgpu::ShaderModuleDescriptor {
            label: Some("zeno scene"),
            source: wgpu::ShaderSource::Wgsl(source.into()),
        };
        // SAFETY: the generated shader indexes P only at constant offsets below the parameter
        // count (the buffer always holds at least that many: `set_scene` uploads the parameters
        // of the pipeline it keeps), the lattice with masked indices, L below 3 x the light
        // count it was written with, and the images below width x height after explicit range
        // tests; every loop is bounded by a count or max_steps. Bounds checks on every storage
        // read made lavapipe several times slower.
        let module = unsafe {
            self.device
                .create_shader_module_trusted(desc, wgpu::ShaderRuntimeChecks::unchecked())
        };
        let make = |entry: &str| {
            self.device
                .create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                    label: Some(entry),
                    layout: Some(layout),
                    module: &module,
                    entry_point: Some(entry),
                    compilation_options: Default::default(),
                    cache: None,
                })
        };
        let p = Pipelines {
            uniform_params,
            trace: make("trace_main"),
            present: make("present_main"),
            eval: make("eval_main"),
        };
        match pollster::block_on(scope.pop()) {
            Some(e) => Err(format!("pipeline creation failed: {e}")),
            None => Ok(p),
        }
    }

    /// Uploads a scene: a new pipeline only when the topology changed, always the parameters,
    /// lights and camera. Restarts the progressive sequence.
    pub fn set_scene(&mut self, up: &SceneUpload) -> BuildReport {
        let report = self.load_shader(
            &up.shader.source,
            up.shader.topology_hash,
            up.shader.uniform_params,
        );
        if report.error.is_some() {
            // The last good pipeline stays, with the parameters laid out for it.
            return report;
        }
        let params_bytes: &[u8] = bytemuck::cast_slice(&up.params);
        // A uniform binding covers whole vec4s.
        let needed = (params_bytes.len() as u64).div_ceil(16) * 16;
        // A uniform binding is the whole buffer: one left large by a storage-bound scene
        // would exceed the uniform binding limit.
        let uniform_max = (wgsl::UNIFORM_PARAMS_MAX * 4) as u64;
        let too_large = up.shader.uniform_params && self.params.size() > uniform_max;
        if needed > self.params.size() || too_large {
            // A storage buffer gets an eighth more room: a grid's rebuilds append their new
            // programs, and a new 30 MB buffer (the molecule's) cost its first edit's frame
            // 8 ms more.
            let limits = self.device.limits();
            let most = limits
                .max_storage_buffer_binding_size
                .min(limits.max_buffer_size);
            let size = match up.shader.uniform_params {
                true => needed,
                false => ((needed + needed / 8).div_ceil(16) * 16)
                    .min(most)
                    .max(needed),
            };
            let usage = wgpu::BufferUsages::UNIFORM;
            self.params = storage(&self.device, "zeno params", size, usage);
            self.bind_group = None;
        }
        if !params_bytes.is_empty() {
            self.queue.write_buffer(&self.params, 0, params_bytes);
        }
        let light_bytes: &[u8] = bytemuck::cast_slice(&up.lights);
        if light_bytes.len() as u64 > self.lights.size() {
            self.lights = storage(
                &self.device,
                "zeno lights",
                light_bytes.len() as u64,
                wgpu::BufferUsages::empty(),
            );
            self.bind_group = None;
        }
        if !light_bytes.is_empty() {
            self.queue.write_buffer(&self.lights, 0, light_bytes);
        }
        self.camera = Some(up.camera.clone());
        self.frame.background = [up.background[0], up.background[1], up.background[2], 0.0];
        self.frame.max_steps = up.max_steps;
        self.frame.light_count = (up.lights.len() / 3) as u32;
        self.frame.max_distance = up.max_distance;
        self.frame.epsilon = up.epsilon;
        self.frame.horizon = up.horizon;
        // Until its first pass is measured, a scene's rays cost what the last one's did per
        // node evaluation.
        let ratio = up.eval_cost.max(1) as f64 / self.eval_cost as f64;
        self.ns_per_ray *= ratio;
        self.worst_ns_per_ray = self.worst_ns_per_ray.map(|w| w * ratio);
        // The nodes a ray evaluates per dispatch, as `step` last fitted them, carry over
        // (the first scene starts at the node budget).
        let nodes = match self.frame.budget {
            0 => u64::MAX,
            evals => evals as u64 * self.eval_cost as u64,
        };
        self.eval_cost = up.eval_cost.max(1);
        self.frame.budget =
            (nodes / self.eval_cost as u64).clamp(1, self.most_evaluations() as u64) as u32;
        self.update_camera();
        self.restart();
        report
    }

    /// Sets the node evaluations each ray may spend per dispatch (at least one scene
    /// evaluation is always made): smaller budgets make more, shorter dispatches.
    pub fn set_node_budget(&mut self, nodes: u32) {
        self.node_budget = nodes.max(1);
        self.frame.budget = self.most_evaluations();
    }

    /// The evaluations per ray and dispatch the node budget allows (at least one).
    fn most_evaluations(&self) -> u32 {
        (self.node_budget / self.eval_cost).max(1)
    }

    /// The evaluations each ray makes per dispatch now (`step` fits them to its budget).
    pub fn evaluations_per_dispatch(&self) -> u32 {
        self.frame.budget
    }

    /// Moves the camera without touching the pipeline or parameters (orbiting in the editor).
    pub fn set_camera(&mut self, camera: &crate::scene::Camera) {
        self.camera = Some(camera.clone());
        self.update_camera();
        self.restart();
    }

    /// The presented image: `width x height` packed sRGB RGBA8 words, row 0 at the top (the
    /// editor draws it straight from this buffer).
    pub fn image_buffer(&self) -> &wgpu::Buffer {
        &self.targets.image
    }

    /// First-hit distances, `width x height` f32 (+inf for a miss): the viewport's grid
    /// is hidden behind them.
    pub fn depth_buffer(&self) -> &wgpu::Buffer {
        &self.targets.depth
    }

    fn update_camera(&mut self) {
        let Some(c) = &self.camera else {
            return;
        };
        let cam = RayCamera::new(c, self.width, self.height);
        let v = |d: glam::DVec3, w: f64| [d.x as f32, d.y as f32, d.z as f32, w as f32];
        self.frame.eye = v(cam.eye, 0.0);
        self.frame.forward = v(cam.forward, 0.0);
        self.frame.right = v(cam.right, 0.0);
        self.frame.up = v(cam.up, 0.0);
        self.frame.width = self.width;
        self.frame.height = self.height;
        self.frame.pixel_angle = cam.pixel_angle as f32;
        self.frame.tan_half_fov = cam.h as f32;
    }

    /// Resizes the image (and restarts the progressive sequence).
    pub fn set_size(&mut self, width: u32, height: u32) {
        let (width, height) = (width.max(1), height.max(1));
        if (width, height) != (self.width, self.height) {
            self.targets = targets(&self.device, width as u64 * height as u64);
            self.bind_group = None;
            // New, empty targets: the next present covers them all.
            self.shown = None;
            self.width = width;
            self.height = height;
        }
        self.update_camera();
        self.restart();
    }

    fn bind_group(&mut self, uniform_params: bool) -> wgpu::BindGroup {
        if let Some((u, b)) = &self.bind_group
            && *u == uniform_params
        {
            return b.clone();
        }
        let b = self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("zeno preview"),
            layout: &self.layouts[if uniform_params { 0 } else { 1 }],
            entries: &BINDINGS.map(|b| wgpu::BindGroupEntry {
                binding: b.bind as u32,
                resource: match b.bind {
                    Bind::Frame => &self.uniforms,
                    Bind::Params => &self.params,
                    Bind::Lights => &self.lights,
                    Bind::Accumulation => &self.targets.acc,
                    Bind::Depth => &self.targets.depth,
                    Bind::Hits => &self.targets.hits,
                    Bind::Image => &self.targets.image,
                    Bind::Rays => &self.rays,
                }
                .as_entire_binding(),
            }),
        });
        self.bind_group = Some((uniform_params, b.clone()));
        b
    }

    fn dispatch(
        &mut self,
        pipelines: &Pipelines,
        pipeline: &wgpu::ComputePipeline,
        groups: (u32, u32),
    ) {
        self.dispatch_counted(pipelines, pipeline, groups, false);
    }

    /// Records and submits one dispatch; with `count`, the rays it leaves unfinished are
    /// counted and the count copied to the readback buffer (read it after `wait`).
    fn dispatch_counted(
        &mut self,
        pipelines: &Pipelines,
        pipeline: &wgpu::ComputePipeline,
        groups: (u32, u32),
        count: bool,
    ) {
        self.queue
            .write_buffer(&self.uniforms, 0, bytemuck::bytes_of(&self.frame));
        if count {
            self.queue.write_buffer(&self.rays, 0, &[0; 4]);
        }
        let bg = self.bind_group(pipelines.uniform_params);
        let mut enc = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("zeno"),
            });
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("zeno"),
                timestamp_writes: None,
            });
            pass.set_pipeline(pipeline);
            pass.set_bind_group(0, &bg, &[]);
            pass.dispatch_workgroups(groups.0.max(1), groups.1.max(1), 1);
        }
        if count {
            enc.copy_buffer_to_buffer(&self.rays, 0, &self.unfinished, 0, 4);
        }
        self.queue.submit([enc.finish()]);
    }

    /// Waits for the last counted dispatch and returns the rays it left unfinished.
    fn read_unfinished(&self) -> u32 {
        let slice = self.unfinished.slice(..);
        slice.map_async(wgpu::MapMode::Read, |_| {});
        self.wait();
        let n = slice
            .get_mapped_range()
            .map(|v| u32::from_le_bytes([v[0], v[1], v[2], v[3]]))
            .unwrap_or(0);
        self.unfinished.unmap();
        n
    }

    fn wait(&self) {
        let _ = self.device.poll(wgpu::PollType::wait_indefinitely());
    }

    /// Tiles of one pass at block size `block`: (first block x, y, blocks wide, high).
    fn tiles(&self, block: u32, per: u32) -> Vec<[u32; 4]> {
        tiles(self.width, self.height, block, per, self.pass_focus)
    }

    /// Where the user looks, in pixels (the edited object): each pass traces its tiles
    /// nearest it first. Takes effect at the next pass.
    pub fn set_focus(&mut self, focus: Option<[f32; 2]>) {
        self.focus = focus;
    }

    /// One dispatch of a tile's rays: fresh ones, or (`resume`) those the last dispatch left
    /// unfinished. Waits for it and returns the rays still unfinished.
    fn run_tile(&mut self, block: u32, sample: u32, tile: [u32; 4], resume: bool) -> u32 {
        let Some(p) = self.current.clone() else {
            return 0;
        };
        self.frame.block = block;
        self.frame.sample = sample;
        self.frame.resume = resume as u32;
        self.frame.jitter_x = 0.0;
        self.frame.jitter_y = 0.0;
        if sample > 0 {
            // R2 low-discrepancy jitter within the pixel.
            let g = 1.324_717_957_244_746_f64;
            let (a1, a2) = (1.0 / g, 1.0 / (g * g));
            self.frame.jitter_x = ((0.5 + a1 * sample as f64).fract() - 0.5) as f32;
            self.frame.jitter_y = ((0.5 + a2 * sample as f64).fract() - 0.5) as f32;
        }
        self.frame.tile = tile;
        let groups = (tile[2].div_ceil(8), tile[3].div_ceil(8));
        self.dispatch_counted(&p, &p.trace, groups, true);
        self.trace_dispatches += 1;
        let px = [
            tile[0] * block,
            tile[1] * block,
            ((tile[0] + tile[2]) * block).min(self.width),
            ((tile[1] + tile[3]) * block).min(self.height),
        ];
        // Tiles of one row band merge; a new band is a rectangle of its own (the bounding box
        // of a row's last tile and the next row's first was the whole image's width).
        match self.dirty.last_mut() {
            Some(d) if d[1] == px[1] && d[3] == px[3] => {
                d[0] = d[0].min(px[0]);
                d[2] = d[2].max(px[2]);
            }
            _ => self.dirty.push(px),
        }
        self.read_unfinished()
    }

    /// Scales the evaluations each ray makes per dispatch so that a dispatch of the smallest
    /// tile takes at most half the frame `budget` (`took`: the last one's time), within 1 and
    /// the node budget's share. On slow adapters with costly programs (the molecule's cells
    /// interpreted on lavapipe) a dispatch at the full share took up to 1.1 s, and the
    /// editor's frame with it.
    fn fit_dispatch(&mut self, took: Duration, budget: Duration) {
        let most = self.most_evaluations();
        let half = budget.as_secs_f64() * 0.5;
        let took = took.as_secs_f64().max(1e-6);
        let evals = self.frame.budget;
        if took > half && evals > 1 {
            self.frame.budget = ((evals as f64 * half / took) as u32).max(1);
        } else if took < half / 4.0 && evals < most {
            self.frame.budget = (evals * 2).min(most);
        }
    }

    /// Traces a tile to the end, one bounded dispatch after another.
    fn finish_tile(&mut self, block: u32, sample: u32, tile: [u32; 4]) {
        let mut resume = false;
        while self.run_tile(block, sample, tile, resume) > 0 {
            resume = true;
        }
    }

    /// Advances the progressive sequence for at most `budget` (at least one tile), then
    /// presents. Returns the state reached.
    pub fn step(&mut self, budget: Duration, mode: PresentMode, heat_scale: f32) -> ProgressState {
        let shown = Some(self.look(mode, heat_scale));
        if self.progress.finished() && self.presented == shown {
            // Converged and already presented this way: nothing to do on the GPU.
            return self.progress;
        }
        let start = Instant::now();
        // The present of the pixels traced so far, at the measured cost per pixel.
        let presenting = |r: &Renderer| {
            let px: u64 = r
                .dirty
                .iter()
                .map(|d| (d[2] - d[0]) as u64 * (d[3] - d[1]) as u64)
                .sum();
            Duration::from_secs_f64(px as f64 * r.present_ns_px * 1e-9)
        };
        // The first frame after a restart (an edit, a camera move) traces one dispatch and
        // presents it: the edit shows a budget sooner, and the next frames go on.
        let fresh = self.progress == ProgressState::default() && !self.tile_open;
        let mut dispatched = false;
        loop {
            if self.progress.finished() || self.current.is_none() || (fresh && dispatched) {
                break;
            }
            dispatched = true;
            let (block, sample) = if self.progress.level < LEVEL_BLOCKS.len() {
                (LEVEL_BLOCKS[self.progress.level], 0)
            } else {
                (1, self.progress.samples + 1)
            };
            if self.progress.next_tile == 0 && !self.tile_open {
                self.pass_focus = self.focus;
            }
            if self.progress.next_tile == 0 {
                // A new pass: tiles that take about half the budget at the measured cost,
                // to trace and to present (a ray covers block² pixels).
                let half = budget.as_secs_f64() * 0.5e9;
                let [now, last] = self.worst_ns_per_ray;
                let traced = half / self.ns_per_ray.max(now).max(last).max(1.0);
                self.worst_ns_per_ray = [0.0, now.max(last * 0.5)];
                let shown = half / (self.present_ns_px * (block * block) as f64).max(1e-3);
                let rays = traced.min(shown);
                self.step_tile = (rays.sqrt() as u32).clamp(STEP_TILE_MIN, STEP_TILE_MAX);
            }
            let tiles = self.tiles(block, self.step_tile);
            let tile = tiles[self.progress.next_tile as usize];
            let t = Instant::now();
            let unfinished = self.run_tile(block, sample, tile, self.tile_open);
            self.fit_dispatch(t.elapsed(), budget);
            self.tile_ns += t.elapsed().as_secs_f64() * 1e9;
            self.pass_ms += t.elapsed().as_secs_f64() * 1e3;
            self.tile_open = unfinished > 0;
            if self.tile_open {
                // The tile goes on in the next dispatch (this frame's, or the next one's).
                if start.elapsed() + presenting(self) >= budget {
                    break;
                }
                continue;
            }
            let rays = (tile[2] * tile[3]).max(1) as f64;
            self.ns_per_ray = std::mem::take(&mut self.tile_ns) / rays;
            self.worst_ns_per_ray[0] = self.worst_ns_per_ray[0].max(self.ns_per_ray);
            self.pass_rays += rays;
            self.progress.next_tile += 1;
            if self.progress.next_tile as usize >= tiles.len() {
                self.progress.next_tile = 0;
                let ms = std::mem::take(&mut self.pass_ms);
                let rays = std::mem::take(&mut self.pass_rays).max(1.0);
                // Small passes cost mostly dispatch overhead: they would overstate the rest.
                if rays >= MIN_ESTIMATE_RAYS || self.mean_ns_per_ray.is_none() {
                    self.mean_ns_per_ray = Some(ms * 1e6 / rays);
                }
                self.last_pass_ms = Some(ms);
                if self.progress.level < LEVEL_BLOCKS.len() {
                    self.progress.level += 1;
                } else {
                    self.progress.samples += 1;
                }
            }
            // At least one tile is traced whatever the present costs; another only if it
            // and its present fit too, at the costs just measured.
            let next = Duration::from_secs_f64(
                rays * (self.ns_per_ray + self.present_ns_px * (block * block) as f64) * 1e-9,
            );
            if start.elapsed() + presenting(self) + next >= budget {
                break;
            }
        }
        let t = Instant::now();
        self.presented_px = 0;
        self.present(mode, heat_scale);
        // Small presents cost mostly their dispatch: they would overstate the rest.
        if self.presented_px >= 16_384 {
            let ns = t.elapsed().as_secs_f64() * 1e9 / self.presented_px as f64;
            self.present_ns_px = if self.present_ns_px > 0.0 {
                0.5 * (self.present_ns_px + ns)
            } else {
                ns
            };
        }
        self.progress
    }

    /// Renders one whole pass at `block` (sample 0: pixel or block centres) and waits for it.
    /// Returns its wall time in milliseconds.
    pub fn render_pass(&mut self, block: u32) -> f64 {
        let start = Instant::now();
        for tile in self.tiles(block, TILE_PIXELS.div_ceil(block).max(8)) {
            self.finish_tile(block, 0, tile);
        }
        start.elapsed().as_secs_f64() * 1e3
    }

    /// Accumulates `n` more jittered samples over the full-resolution pass (antialiasing),
    /// going on along the jitter sequence from the samples accumulated since the last restart.
    pub fn accumulate(&mut self, n: u32) {
        let first = self.accumulated + 1;
        self.accumulated += n;
        for s in first..first + n {
            for tile in self.tiles(1, TILE_PIXELS) {
                self.finish_tile(1, s, tile);
            }
        }
    }

    /// Highlights the program indices in `h` = (sel_lo, sel_hi, hover_lo, hover_hi), two
    /// half-open ranges (empty where lo >= hi), in the shaded and overlay modes: each range
    /// tinted (the hovered one lightly) and outlined. Only the present pass reads it, so a
    /// change costs one present and never restarts the sequence.
    pub fn set_highlight(&mut self, h: [u32; 4]) {
        // Empty ranges are all alike: they must not force a present.
        let range = |lo: u32, hi: u32| if lo < hi { [lo, hi] } else { [0, 0] };
        let [a, b] = range(h[0], h[1]);
        let [c, d] = range(h[2], h[3]);
        self.frame.highlight = [a, b, c, d];
    }

    /// The other selected nodes' ranges, besides the first in [`Renderer::set_highlight`]:
    /// up to four (the last four given), tinted and outlined as it is.
    pub fn set_more_selected(&mut self, ranges: &[[u32; 2]]) {
        let mut flat = [0u32; 8];
        let keep = &ranges[ranges.len().saturating_sub(4)..];
        for (i, &[lo, hi]) in keep.iter().enumerate() {
            if lo < hi {
                flat[2 * i] = lo;
                flat[2 * i + 1] = hi;
            }
        }
        self.frame.selection = [
            [flat[0], flat[1], flat[2], flat[3]],
            [flat[4], flat[5], flat[6], flat[7]],
        ];
    }

    fn look(&self, mode: PresentMode, heat_scale: f32) -> Look {
        // The work image alone shows no highlight: changing it there changes nothing.
        let (highlight, more) = match mode {
            PresentMode::Heat => ([0; 4], [[0; 4]; 2]),
            PresentMode::Shaded | PresentMode::Overlay(_) => {
                (self.frame.highlight, self.frame.selection)
            }
        };
        (mode, heat_scale.to_bits(), highlight, more)
    }

    /// Which present pass last wrote the image buffer (it changes with every present).
    pub fn image_generation(&self) -> u64 {
        self.image_generation
    }

    /// Converts the accumulated image (or the work image) to RGBA8.
    pub fn present(&mut self, mode: PresentMode, heat_scale: f32) {
        let Some(p) = self.current.clone() else {
            return;
        };
        let (m, opacity) = match mode {
            PresentMode::Shaded => (0, 0.0),
            PresentMode::Heat => (1, 1.0),
            PresentMode::Overlay(o) => (2, o.clamp(0.0, 1.0)),
        };
        self.frame.present_mode = m;
        self.frame.heat_scale = heat_scale;
        self.frame.overlay_opacity = opacity;
        // In the look shown last, only the pixels traced since change; otherwise all.
        let mode_now = Some(self.look(mode, heat_scale));
        // Recorded here, not in `step`: a direct present (an export, a test) changes the
        // image too, and a converged `step` trusts this record.
        self.presented = self.progress.finished().then_some(()).and(mode_now);
        let regions: Vec<[u32; 4]> = if self.shown == mode_now {
            if self.dirty.is_empty() {
                return;
            }
            // One pixel more on each side: a traced pixel's leaf moves its neighbours'
            // outlines.
            let (w, h) = (self.width, self.height);
            self.dirty
                .iter()
                .map(|d| {
                    let (x1, y1) = ((d[2] + 1).min(w), (d[3] + 1).min(h));
                    [d[0].saturating_sub(1), d[1].saturating_sub(1), x1, y1]
                })
                .collect()
        } else {
            vec![[0, 0, self.width, self.height]]
        };
        self.shown = mode_now;
        self.dirty.clear();
        self.image_generation += 1;
        self.presented_px = 0;
        for region in regions {
            self.presented_px += (region[2] - region[0]) as u64 * (region[3] - region[1]) as u64;
            self.frame.tile = [
                region[0],
                region[1],
                region[2] - region[0],
                region[3] - region[1],
            ];
            let groups = (
                self.frame.tile[2].div_ceil(8),
                self.frame.tile[3].div_ceil(8),
            );
            self.dispatch(&p, &p.present, groups);
        }
        self.wait();
    }

    fn read(&self, buf: &wgpu::Buffer, bytes: u64) -> Vec<u8> {
        let staging = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("zeno readback"),
            size: bytes.max(4),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut enc = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("zeno readback"),
            });
        enc.copy_buffer_to_buffer(buf, 0, &staging, 0, bytes.max(4));
        self.queue.submit([enc.finish()]);
        let slice = staging.slice(..);
        slice.map_async(wgpu::MapMode::Read, |_| {});
        self.wait();
        let data = slice
            .get_mapped_range()
            .map(|v| v.to_vec())
            .unwrap_or_default();
        staging.unmap();
        data
    }

    /// Reads the presented image, the depth map, the step counts and the leaf ids back.
    pub fn read_frame(&self) -> GpuFrame {
        let n = self.width as u64 * self.height as u64;
        let rgba = self.read(&self.targets.image, n * 4);
        let depth = self.read(&self.targets.depth, n * 4);
        let hits: Vec<u32> = bytemuck::pod_collect_to_vec(&self.read(&self.targets.hits, n * 8));
        GpuFrame {
            width: self.width,
            height: self.height,
            rgba,
            depth: bytemuck::cast_slice(&depth).to_vec(),
            steps: hits.iter().step_by(2).copied().collect(),
            leaf: hits.iter().skip(1).step_by(2).copied().collect(),
        }
    }

    /// Evaluates the scene's distance at `points` on the GPU (for parity tests).
    pub fn eval_points(&mut self, points: &[glam::DVec3]) -> Vec<f32> {
        let Some(p) = self.current.clone() else {
            return vec![];
        };
        let n = points.len() as u32;
        self.set_size(n.max(1), 1);
        let data: Vec<[f32; 4]> = points
            .iter()
            .map(|q| [q.x as f32, q.y as f32, q.z as f32, 0.0])
            .collect();
        self.queue
            .write_buffer(&self.targets.acc, 0, bytemuck::cast_slice(&data));
        self.frame.width = n;
        self.dispatch(&p, &p.eval, (n.div_ceil(64), 1));
        self.wait();
        let out = self.read(&self.targets.depth, n as u64 * 4);
        self.update_camera();
        bytemuck::cast_slice(&out).to_vec()
    }
}

#[cfg(test)]
mod tests {
    use super::tiles;

    #[test]
    fn tiles_cover_the_image_once_and_start_at_the_focus() {
        let (w, h, block, per) = (1280, 720, 8, 16);
        let rows = tiles(w, h, block, per, None);
        let near = tiles(w, h, block, per, Some([900.0, 600.0]));
        // The same tiles, every ray once.
        let mut a = rows.clone();
        let mut b = near.clone();
        a.sort();
        b.sort();
        assert_eq!(a, b);
        let rays: u32 = rows.iter().map(|t| t[2] * t[3]).sum();
        assert_eq!(rays, w.div_ceil(block) * h.div_ceil(block));
        // Rows from the top without a focus; with one, its tile first, the far corner last.
        assert_eq!(rows[0][..2], [0, 0]);
        let holds = |t: &[u32; 4], [x, y]: [u32; 2]| {
            (t[0]..t[0] + t[2]).contains(&(x / block)) && (t[1]..t[1] + t[3]).contains(&(y / block))
        };
        assert!(holds(&near[0], [900, 600]), "{:?}", near[0]);
        assert!(holds(near.last().unwrap(), [0, 0]), "{:?}", near.last());
    }
}
