//! The live viewport: the progressive GPU preview drawn inside egui through an egui-wgpu
//! paint callback. GPU objects (the preview [`Renderer`] and a blit pipeline that draws its
//! image buffer) live in egui-wgpu's callback resources; the UI only sends plain values.

use crate::gpu::{GpuContext, PresentMode, ProgressState, Renderer, SceneUpload};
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
}

/// Sent with every paint callback: the scene (by revision), camera and display settings.
pub struct ViewportFrame {
    pub revision: u64,
    pub upload: Arc<SceneUpload>,
    pub camera: Camera,
    /// Top-left corner of the viewport in framebuffer pixels, and its size in pixels.
    pub origin: [u32; 2],
    pub size: [u32; 2],
    pub mode: PresentMode,
    pub heat_scale: f32,
    pub budget: Duration,
    pub status: Arc<Mutex<PreviewStatus>>,
    pub changed_at: Instant,
}

/// GPU state kept across frames in the callback resources.
pub struct ViewportResources {
    renderer: Renderer,
    revision: u64,
    camera: Option<Camera>,
    blit: wgpu::RenderPipeline,
    layout: wgpu::BindGroupLayout,
    uniforms: wgpu::Buffer,
    bind_group: Option<wgpu::BindGroup>,
    waiting_since: Option<Instant>,
}

const BLIT_WGSL: &str = "
@group(0) @binding(0) var<storage, read> IMG: array<u32>;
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
    let c = unpack4x8unorm(IMG[y * B.z + x]);
    //SRGB_TARGET
    return vec4<f32>(c.rgb, 1.0);
}
";

impl ViewportResources {
    pub fn new(rs: &egui_wgpu::RenderState) -> ViewportResources {
        let ctx = GpuContext {
            device: rs.device.clone(),
            queue: rs.queue.clone(),
            info: rs.adapter.get_info(),
        };
        let device = &rs.device;
        // The preview image holds sRGB-encoded bytes: an sRGB target would encode again.
        let source = if rs.target_format.is_srgb() {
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
        let entry = |binding, ty| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::FRAGMENT,
            ty: wgpu::BindingType::Buffer {
                ty,
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        };
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("zeno blit"),
            entries: &[
                entry(0, wgpu::BufferBindingType::Storage { read_only: true }),
                entry(1, wgpu::BufferBindingType::Uniform),
            ],
        });
        let pl = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("zeno blit"),
            bind_group_layouts: &[Some(&layout)],
            ..Default::default()
        });
        let blit = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("zeno blit"),
            layout: Some(&pl),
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
                targets: &[Some(rs.target_format.into())],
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
        ViewportResources {
            renderer: Renderer::new(&ctx),
            revision: 0,
            camera: None,
            blit,
            layout,
            uniforms,
            bind_group: None,
            waiting_since: None,
        }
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
        if res.revision != self.revision {
            let report = res.renderer.set_scene(&self.upload);
            if report.rebuilt {
                status.build_ms = report.build_ms;
            }
            status.error = res.renderer.last_error.clone();
            status.builds = res.renderer.builds;
            res.revision = self.revision;
            res.camera = Some(self.upload.camera.clone());
            res.waiting_since = Some(self.changed_at);
        }
        if res.camera.as_ref() != Some(&self.camera) {
            res.renderer.set_camera(&self.camera);
            res.camera = Some(self.camera.clone());
            res.waiting_since = Some(self.changed_at);
        }
        let [w, h] = [self.size[0].max(1), self.size[1].max(1)];
        if res.renderer.size() != (w, h) {
            res.renderer.set_size(w, h);
            res.bind_group = None;
        }
        status.progress = res.renderer.step(self.budget, self.mode, self.heat_scale);
        if let Some(t) = res.waiting_since.take() {
            status.updated_after = Some(t.elapsed());
        }
        let b = [self.origin[0], self.origin[1], w, h];
        queue.write_buffer(&res.uniforms, 0, bytemuck::cast_slice(&b));
        if res.bind_group.is_none() {
            res.bind_group = Some(device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("zeno blit"),
                layout: &res.layout,
                entries: &[
                    wgpu::BindGroupEntry {
                        binding: 0,
                        resource: res.renderer.image_buffer().as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 1,
                        resource: res.uniforms.as_entire_binding(),
                    },
                ],
            }));
        }
        status.frame_ms = start.elapsed().as_secs_f64() * 1e3;
        if let Ok(mut s) = self.status.lock() {
            *s = status;
        }
        vec![]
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
        let Some(bg) = &res.bind_group else {
            return;
        };
        let _ = info;
        pass.set_pipeline(&res.blit);
        pass.set_bind_group(0, bg, &[]);
        pass.draw(0..3, 0..1);
    }
}
