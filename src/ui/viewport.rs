//! The live viewport: the progressive GPU preview drawn inside egui through an egui-wgpu
//! paint callback. GPU objects (the preview [`Renderer`] and a blit pipeline that draws its
//! image buffer) live in egui-wgpu's callback resources; the UI only sends plain values.

use super::grid::{GridUniforms, OVERLAY_WGSL};
use crate::gpu::{
    CoarseImage, GpuContext, PREVIEW_STORAGE_BUFFERS, PresentMode, ProgressState, Renderer,
    SceneUpload, Warmer,
};
use crate::scene::Camera;
use eframe::egui_wgpu::{self, CallbackResources, CallbackTrait, ScreenDescriptor};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// What the preview last reported, read by the status bar.
#[derive(Clone, Debug, Default)]
pub struct PreviewStatus {
    pub progress: ProgressState,
    pub frame_ms: f64,
    pub build_ms: f64,
    pub builds: usize,
    pub error: Option<String>,
    /// When the first frame after the latest scene or camera change was presented.
    pub updated_after: Option<Duration>,
    /// Wall time of the last finished progressive pass, in milliseconds.
    pub pass_ms: Option<f64>,
    /// Estimated time until the sample cap is reached.
    pub eta: Option<Duration>,
    /// How long the latest sequence took to converge, once it has.
    pub converged_after: Option<Duration>,
    /// The scene's pipeline is being compiled in the background (the viewport shows the
    /// interpreter's image meanwhile, or the previous scene's).
    pub compiling: bool,
    /// How long after the latest edit the CPU stand-in showed, while it is shown.
    pub stand_in_after: Option<Duration>,
}

/// Sent with every paint callback: the scene (by revision), camera and display settings.
pub struct ViewportFrame {
    /// Changes whenever `upload` does.
    pub revision: u64,
    pub upload: Arc<SceneUpload>,
    /// The same scene through the universal interpreter: shown while `upload`'s pipeline
    /// is compiled in the background, once its own (built once) is there.
    pub quick: Option<Arc<SceneUpload>>,
    /// The CPU stand-in of this revision's scene, once traced (`super::standin`): shown
    /// while its pipeline compiles, where no universal upload is.
    pub stand_in: Option<Arc<CoarseImage>>,
    /// That stand-in is being traced: the compile waits for it (`StandIn::pending`).
    pub stand_in_pending: bool,
    pub camera: Camera,
    /// Top-left corner of the viewport in framebuffer pixels, and its size in pixels.
    pub origin: [u32; 2],
    pub size: [u32; 2],
    pub mode: PresentMode,
    pub heat_scale: f32,
    /// The ground grid and axes laid over the image.
    pub grid: GridUniforms,
    /// Program index ranges (sel_lo, sel_hi, hover_lo, hover_hi) for
    /// [`Renderer::set_highlight`]: the selection's subtree and the hovered row's node.
    pub highlight: [u32; 4],
    /// The other selected nodes' ranges ([`Renderer::set_more_selected`]).
    pub more_selected: Vec<[u32; 2]>,
    /// The selected node's place in the viewport, in pixels: passes trace near it first.
    pub focus: Option<[f32; 2]>,
    /// The whole frame's budget (UI and preview work together).
    pub budget: Duration,
    /// Nobody has touched the window for a while: the preview may take as long per frame
    /// as the UI does (half the wall time) instead of what the budget leaves it.
    pub idle: bool,
    /// The upload is a grid kept in view while a value edit's rebuild is awaited
    /// (`Uploads::holds`): no refining it meanwhile.
    pub hold: bool,
    pub status: Arc<Mutex<PreviewStatus>>,
    pub changed_at: Instant,
}

/// GPU state kept across frames in the callback resources.
pub struct ViewportResources {
    renderer: Renderer,
    /// Builds pipelines off the UI thread.
    warmer: Warmer,
    /// The universal interpreter's pipeline failed to build: structural edits wait for
    /// their own pipelines.
    universal_failed: bool,
    /// The revision whose stand-in was shown (never twice), and whether it is on screen:
    /// stepping the previous scene would draw over it.
    stood_in: Option<u64>,
    standing: bool,
    /// The revision whose final upload the renderer has, and the upload it draws (the
    /// final one or the quick one).
    revision: u64,
    shown: Option<Arc<SceneUpload>>,
    camera: Option<Camera>,
    device: wgpu::Device,
    copy: wgpu::ComputePipeline,
    copy_layout: wgpu::BindGroupLayout,
    blit: wgpu::RenderPipeline,
    blit_layout: wgpu::BindGroupLayout,
    uniforms: wgpu::Buffer,
    grid_uniforms: wgpu::Buffer,
    /// The preview image as a texture, the copy's and the blit's bind groups for it.
    image: Option<(wgpu::Texture, wgpu::BindGroup, wgpu::BindGroup)>,
    /// The renderer's image generation and the grid last copied into the texture.
    copied: Option<(u64, GridUniforms)>,
    /// The edit whose first frame is awaited (the status bar's "edit to frame").
    waiting_since: Option<Instant>,
    /// The edit the applied upload shows: a later upload of the same edit (a value edit's
    /// rebuilt grid after its patch) refines a picture already shown, and is not timed.
    shown_edit: Option<Instant>,
    /// When the current progressive sequence began, and how much of the time since went to
    /// preview steps (the rest is the UI's frames in between).
    sequence_start: Instant,
    stepped: Duration,
    /// When the last frame was prepared, and how long its preview work took: the rest of a
    /// frame's interval is the UI's own cost, which the next frame's budget leaves room for.
    last_prepare: Option<Instant>,
    last_step: Duration,
}

/// The least preview work per frame, so that a slow UI (egui on a software GPU takes about
/// 30 ms a frame) still refines at a useful rate.
const MIN_STEP_BUDGET: Duration = Duration::from_millis(12);
/// The most preview work per frame while the window is idle (input waits at most this).
const MAX_IDLE_STEP: Duration = Duration::from_millis(150);
/// Frames further apart than this were idle, not busy: their interval says nothing.
const BUSY_INTERVAL: Duration = Duration::from_millis(250);

/// Copies the preview's packed RGBA8 words into a texture. A compute pass does it because
/// fragment stages may have no storage buffers at all (GL), and row-aligned buffer copies
/// would need a padded image.
/// The ground grid and axes are laid over here, where the depth map hides them behind
/// surfaces ([`super::grid`]).
const COPY_WGSL: &str = "
@group(0) @binding(0) var<storage, read> IMG: array<u32>;
// x0, y0 (viewport origin in framebuffer pixels), width, height
@group(0) @binding(1) var<uniform> B: vec4<u32>;
@group(0) @binding(2) var OUT: texture_storage_2d<rgba8unorm, write>;
@group(0) @binding(3) var<storage, read> DEPTH: array<f32>;
@group(0) @binding(4) var<storage, read> G: Grid;

@compute @workgroup_size(8, 8)
fn copy_main(@builtin(global_invocation_id) g: vec3<u32>) {
    if (g.x >= B.z || g.y >= B.w) {
        return;
    }
    let k = g.y * B.z + g.x;
    var c = unpack4x8unorm(IMG[k]);
    if (G.flags.x > 0.0 || G.flags.y > 0.0) {
        let x = f32(g.x) + 0.5;
        let y = f32(g.y) + 0.5;
        c = vec4<f32>(overlay(c.rgb, x, y, f32(B.z), f32(B.w), DEPTH[k]), 1.0);
    }
    textureStore(OUT, vec2<i32>(i32(g.x), i32(g.y)), c);
}
";

const BLIT_WGSL: &str = "
@group(0) @binding(0) var IMG: texture_2d<f32>;
// x0, y0 (viewport origin in framebuffer pixels), width, height
@group(0) @binding(1) var<uniform> B: vec4<u32>;

@vertex
fn vs(@builtin(vertex_index) i: u32) -> @builtin(position) vec4<f32> {
    let x = f32((i << 1u) & 2u) * 2.0 - 1.0;
    let y = f32(i & 2u) * 2.0 - 1.0;
    return vec4<f32>(x, y, 0.0, 1.0);
}

fn decode(c: f32) -> f32 {
    return select(pow((c + 0.055) / 1.055, 2.4), c / 12.92, c <= 0.04045);
}

@fragment
fn fs(@builtin(position) pos: vec4<f32>) -> @location(0) vec4<f32> {
    let x = min(u32(max(pos.x - f32(B.x), 0.0)), B.z - 1u);
    let y = min(u32(max(pos.y - f32(B.y), 0.0)), B.w - 1u);
    let c = textureLoad(IMG, vec2<i32>(i32(x), i32(y)), 0);
    //SRGB_TARGET
    return vec4<f32>(c.rgb, 1.0);
}
";

impl ViewportResources {
    /// Draws `up` from now on (its pipeline built, found, or failing with its error kept).
    /// Shows `up` from the viewport's `view` (an upload carries the scene's own camera).
    fn apply(
        &mut self,
        up: &Arc<SceneUpload>,
        (changed_at, view): (Instant, &Camera),
        status: &mut PreviewStatus,
    ) {
        let report = self.renderer.set_scene(up);
        if report.rebuilt {
            status.build_ms = report.build_ms;
        }
        status.error = self.renderer.last_error.clone();
        self.shown = Some(up.clone());
        self.renderer.set_camera(view);
        self.camera = Some(view.clone());
        if self.shown_edit != Some(changed_at) {
            self.waiting_since = Some(changed_at);
            self.shown_edit = Some(changed_at);
        }
        self.standing = false;
    }

    /// Builds the universal interpreter's pipeline once, in the background, after the first
    /// scene is shown: from then on a structural edit shows at once (`quick`). On a software
    /// adapter the warmer only primes the driver's cache on its own device, and the build
    /// here then takes a fraction of a compile, once.
    fn prepare_universal(&mut self, quick: Option<&Arc<SceneUpload>>) {
        let Some(q) = quick else { return };
        let hash = q.shader.topology_hash;
        if self.shown.is_none() || self.universal_failed || self.renderer.has_pipelines(hash) {
            return;
        }
        if self.warmer.failed(hash) {
            self.universal_failed = true;
        } else if self.warmer.settled(hash) {
            self.universal_failed = self.renderer.prebuild(q).error.is_some();
        } else {
            self.warmer.request(q);
        }
    }

    /// The viewport's GPU state on the editor's device; an error (in words) when the device
    /// cannot run the preview.
    pub fn new(rs: &egui_wgpu::RenderState) -> Result<ViewportResources, String> {
        let ctx = GpuContext {
            device: rs.device.clone(),
            queue: rs.queue.clone(),
            info: rs.adapter.get_info(),
        };
        let limits = rs.device.limits();
        if limits.max_storage_buffers_per_shader_stage < PREVIEW_STORAGE_BUFFERS
            || limits.max_storage_textures_per_shader_stage < 1
        {
            return Err(format!(
                "the adapter {} cannot run the preview ({} storage buffers and {} storage \
                 textures per stage; {PREVIEW_STORAGE_BUFFERS} and 1 needed)",
                ctx.describe(),
                limits.max_storage_buffers_per_shader_stage,
                limits.max_storage_textures_per_shader_stage
            ));
        }
        let scope = rs.device.push_error_scope(wgpu::ErrorFilter::Validation);
        // A software adapter (lavapipe) compiles on each device's one queue thread: the
        // warmer gets a device of its own there (see `gpu::Warmer`).
        let own = (ctx.info.device_type == wgpu::DeviceType::Cpu)
            .then(|| GpuContext::from_adapter(rs.adapter.clone()).ok())
            .flatten();
        let res = ViewportResources::assemble(&ctx, rs.target_format, own.as_ref());
        match pollster::block_on(scope.pop()) {
            Some(e) => Err(format!(
                "the preview failed to start on {}: {e}",
                ctx.describe()
            )),
            None => Ok(res),
        }
    }

    /// The viewport's GPU state on `ctx`, drawing into targets of `target_format`.
    pub fn with_context(ctx: &GpuContext, target_format: wgpu::TextureFormat) -> ViewportResources {
        ViewportResources::assemble(ctx, target_format, None)
    }

    /// As `with_context`, with the warmer on `own`, a second device of the same adapter.
    fn assemble(
        ctx: &GpuContext,
        target_format: wgpu::TextureFormat,
        own: Option<&GpuContext>,
    ) -> ViewportResources {
        let device = &ctx.device;
        // The preview image holds sRGB-encoded bytes: an sRGB target would encode again.
        let source = if target_format.is_srgb() {
            BLIT_WGSL.replace(
                "//SRGB_TARGET",
                "let c3 = vec3<f32>(decode(c.r), decode(c.g), decode(c.b));\n    return vec4<f32>(c3, 1.0);",
            )
        } else {
            BLIT_WGSL.to_string()
        };
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("zeno blit"),
            source: wgpu::ShaderSource::Wgsl(source.into()),
        });
        let copy_module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("zeno viewport copy"),
            source: wgpu::ShaderSource::Wgsl(format!("{OVERLAY_WGSL}{COPY_WGSL}").into()),
        });
        let entry = |binding, visibility, ty| wgpu::BindGroupLayoutEntry {
            binding,
            visibility,
            ty,
            count: None,
        };
        let uniform = wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Uniform,
            has_dynamic_offset: false,
            min_binding_size: None,
        };
        let storage = wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Storage { read_only: true },
            has_dynamic_offset: false,
            min_binding_size: None,
        };
        let compute = wgpu::ShaderStages::COMPUTE;
        let copy_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("zeno viewport copy"),
            entries: &[
                entry(0, compute, storage),
                entry(1, compute, uniform),
                entry(
                    2,
                    compute,
                    wgpu::BindingType::StorageTexture {
                        access: wgpu::StorageTextureAccess::WriteOnly,
                        format: wgpu::TextureFormat::Rgba8Unorm,
                        view_dimension: wgpu::TextureViewDimension::D2,
                    },
                ),
                entry(3, compute, storage),
                // Storage, not uniform: llvmpipe compiles a variant per set of uniform
                // values that branches read, and the grid follows the camera.
                entry(4, compute, storage),
            ],
        });
        let fragment = wgpu::ShaderStages::FRAGMENT;
        let blit_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("zeno blit"),
            entries: &[
                entry(
                    0,
                    fragment,
                    wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Float { filterable: false },
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                ),
                entry(1, fragment, uniform),
            ],
        });
        let layout_of = |l: &wgpu::BindGroupLayout, label| {
            device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some(label),
                bind_group_layouts: &[Some(l)],
                ..Default::default()
            })
        };
        let copy = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some("zeno viewport copy"),
            layout: Some(&layout_of(&copy_layout, "zeno viewport copy")),
            module: &copy_module,
            entry_point: Some("copy_main"),
            compilation_options: Default::default(),
            cache: None,
        });
        let blit = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("zeno blit"),
            layout: Some(&layout_of(&blit_layout, "zeno blit")),
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some("vs"),
                compilation_options: Default::default(),
                buffers: &[],
            },
            fragment: Some(wgpu::FragmentState {
                module: &module,
                entry_point: Some("fs"),
                compilation_options: Default::default(),
                targets: &[Some(target_format.into())],
            }),
            primitive: Default::default(),
            depth_stencil: None,
            multisample: Default::default(),
            multiview_mask: None,
            cache: None,
        });
        let uniforms = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("zeno blit"),
            size: 16,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let grid_uniforms = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("zeno viewport grid"),
            size: std::mem::size_of::<GridUniforms>() as u64,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let renderer = Renderer::new(ctx);
        ViewportResources {
            warmer: own.map_or_else(|| Warmer::new(&renderer), Warmer::on_device),
            shown: None,
            universal_failed: false,
            stood_in: None,
            standing: false,
            renderer,
            grid_uniforms,
            revision: 0,
            camera: None,
            device: device.clone(),
            copy,
            copy_layout,
            blit,
            blit_layout,
            uniforms,
            image: None,
            copied: None,
            waiting_since: None,
            shown_edit: None,
            sequence_start: Instant::now(),
            stepped: Duration::ZERO,
            last_prepare: None,
            last_step: Duration::ZERO,
        }
    }

    /// The texture the blit reads and its bind groups, for an image of `w x h`.
    fn image_for(&mut self, w: u32, h: u32) {
        if self
            .image
            .as_ref()
            .is_some_and(|(t, _, _)| (t.width(), t.height()) == (w, h))
        {
            return;
        }
        let device = &self.device;
        let tex = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("zeno viewport image"),
            size: wgpu::Extent3d {
                width: w,
                height: h,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::Rgba8Unorm,
            usage: wgpu::TextureUsages::STORAGE_BINDING | wgpu::TextureUsages::TEXTURE_BINDING,
            view_formats: &[],
        });
        let view = tex.create_view(&Default::default());
        let copy = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("zeno viewport copy"),
            layout: &self.copy_layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: self.renderer.image_buffer().as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: self.uniforms.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: wgpu::BindingResource::TextureView(&view),
                },
                wgpu::BindGroupEntry {
                    binding: 3,
                    resource: self.renderer.depth_buffer().as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 4,
                    resource: self.grid_uniforms.as_entire_binding(),
                },
            ],
        });
        let blit = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("zeno blit"),
            layout: &self.blit_layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: wgpu::BindingResource::TextureView(&view),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: self.uniforms.as_entire_binding(),
                },
            ],
        });
        self.image = Some((tex, copy, blit));
        self.copied = None;
    }
}

impl CallbackTrait for ViewportFrame {
    fn prepare(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        _screen: &ScreenDescriptor,
        _encoder: &mut wgpu::CommandEncoder,
        resources: &mut CallbackResources,
    ) -> Vec<wgpu::CommandBuffer> {
        let Some(res) = resources.get_mut::<ViewportResources>() else {
            return vec![];
        };
        let start = Instant::now();
        let mut status = self.status.lock().map(|s| s.clone()).unwrap_or_default();
        res.warmer.poll(&mut res.renderer);
        status.compiling = false;
        if res.revision != self.revision {
            let hash = self.upload.shader.topology_hash;
            // At the start, with no stand-in, there is nothing else to show: build it here.
            let opening = res.shown.is_none() && self.stand_in.is_none() && !self.stand_in_pending;
            let ready = res.renderer.has_pipelines(hash) || res.warmer.settled(hash) || opening;
            if ready {
                res.apply(&self.upload, (self.changed_at, &self.camera), &mut status);
                res.revision = self.revision;
            } else {
                if !self.stand_in_pending {
                    res.warmer.request(&self.upload);
                }
                status.compiling = true;
                if let Some(q) = &self.quick {
                    let shown = res.shown.as_ref().is_some_and(|s| Arc::ptr_eq(s, q));
                    if !shown && res.renderer.has_pipelines(q.shader.topology_hash) {
                        res.apply(q, (self.changed_at, &self.camera), &mut status);
                    }
                }
            }
        }
        res.prepare_universal(self.quick.as_ref());
        status.builds = res.renderer.builds;
        if res.camera.as_ref() != Some(&self.camera) {
            res.renderer.set_camera(&self.camera);
            res.camera = Some(self.camera.clone());
            res.waiting_since = Some(self.changed_at);
            // The stand-in was traced from the camera before.
            res.standing = false;
        }
        let [w, h] = [self.size[0].max(1), self.size[1].max(1)];
        if res.renderer.size() != (w, h) {
            res.renderer.set_size(w, h);
            // The renderer's image buffer is new too, and a stand-in goes up again.
            res.image = None;
            res.stood_in = None;
        }
        if res.renderer.progress() == Default::default() {
            res.sequence_start = Instant::now();
            res.stepped = Duration::ZERO;
            status.converged_after = None;
        }
        let was_finished = status.progress.finished();
        // The frame's budget covers the UI too: the preview gets what the UI leaves of it.
        let now = Instant::now();
        let ui_cost = res
            .last_prepare
            .map(|t| now - t)
            .filter(|d| *d < BUSY_INTERVAL)
            .map(|interval| interval.saturating_sub(res.last_step));
        let budget = ui_cost.map_or(self.budget, |c| {
            if self.idle {
                // On lavapipe an egui frame costs over 100 ms: a fixed 25 ms frame left
                // the preview a tenth of the time while nobody was waiting for the UI.
                c.clamp(self.budget, MAX_IDLE_STEP)
            } else {
                self.budget.saturating_sub(c).max(MIN_STEP_BUDGET)
            }
        });
        // Before the step: a new highlight makes it present even a converged image.
        res.renderer.set_highlight(self.highlight);
        res.renderer.set_more_selected(&self.more_selected);
        res.renderer.set_focus(self.focus);
        let waiting = res.revision != self.revision;
        // While the pipeline compiles, or (for an edit applied at once) until the preview's
        // first pass has drawn over it.
        if let Some(img) = &self.stand_in
            && (waiting || res.renderer.progress().level == 0)
            && res.stood_in != Some(self.revision)
            && self.mode == PresentMode::Shaded
        {
            res.renderer.show_image(img);
            res.stood_in = Some(self.revision);
            res.standing = true;
            status.stand_in_after = Some(self.changed_at.elapsed());
        }
        res.standing &= waiting;
        if !res.standing && !self.hold {
            status.progress = res.renderer.step(budget, self.mode, self.heat_scale);
            if status.progress.level >= 1 {
                status.stand_in_after = None;
            }
        }
        res.last_step = now.elapsed();
        res.stepped += res.last_step;
        res.last_prepare = Some(now);
        status.pass_ms = res.renderer.last_pass_ms();
        // The renderer knows its own work; the wall clock also runs through the UI's frames
        // between steps (on lavapipe most of it): scale by the share measured so far.
        let share = if res.stepped > Duration::from_millis(300) {
            (res.sequence_start.elapsed().as_secs_f64() / res.stepped.as_secs_f64()).max(1.0)
        } else {
            1.0
        };
        status.eta = Some(res.renderer.time_to_converge().mul_f64(share));
        if status.progress.finished() && (!was_finished || status.converged_after.is_none()) {
            status.converged_after = Some(res.sequence_start.elapsed());
        }
        if let Some(t) = res.waiting_since.take() {
            status.updated_after = Some(t.elapsed());
        }
        let b = [self.origin[0], self.origin[1], w, h];
        queue.write_buffer(&res.uniforms, 0, bytemuck::cast_slice(&b));
        res.image_for(w, h);
        let generation = res.renderer.image_generation();
        let mut out = vec![];
        let wanted = (generation, self.grid);
        let same = res.copied.is_some_and(|(g, grid)| {
            g == generation && bytemuck::bytes_of(&grid) == bytemuck::bytes_of(&self.grid)
        });
        if !same && let Some((_, copy, _)) = &res.image {
            queue.write_buffer(&res.grid_uniforms, 0, bytemuck::bytes_of(&self.grid));
            let mut enc = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("zeno viewport copy"),
            });
            {
                let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                    label: Some("zeno viewport copy"),
                    timestamp_writes: None,
                });
                pass.set_pipeline(&res.copy);
                pass.set_bind_group(0, copy, &[]);
                pass.dispatch_workgroups(w.div_ceil(8), h.div_ceil(8), 1);
            }
            out.push(enc.finish());
            res.copied = Some(wanted);
        }
        status.frame_ms = start.elapsed().as_secs_f64() * 1e3;
        if let Ok(mut s) = self.status.lock() {
            *s = status;
        }
        out
    }

    fn paint(
        &self,
        info: eframe::egui::PaintCallbackInfo,
        pass: &mut wgpu::RenderPass<'static>,
        resources: &CallbackResources,
    ) {
        let Some(res) = resources.get::<ViewportResources>() else {
            return;
        };
        let Some((_, _, bg)) = &res.image else {
            return;
        };
        let _ = info;
        pass.set_pipeline(&res.blit);
        pass.set_bind_group(0, bg, &[]);
        pass.draw(0..3, 0..1);
    }
}
