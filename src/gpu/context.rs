//! A headless wgpu device (no window or surface needed).

use std::fmt;

/// Why no GPU could be used.
#[derive(Debug, Clone)]
pub struct GpuError(pub String);

impl fmt::Display for GpuError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for GpuError {}

/// Storage buffers the preview binds in one stage (frame, parameters, lights, accumulation,
/// depth, steps, image, leaf ids): WebGPU's default limit of 8.
pub const PREVIEW_STORAGE_BUFFERS: u32 = 8;

pub struct GpuContext {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub info: wgpu::AdapterInfo,
}

impl GpuContext {
    /// The best adapter available without a surface (a real GPU, else a software one such as
    /// lavapipe), with the adapter's own limits for storage buffers.
    pub fn headless() -> Result<GpuContext, GpuError> {
        // WGPU_BACKEND and friends still choose, as in every wgpu program.
        let instance =
            wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
        let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            force_fallback_adapter: false,
            compatible_surface: None,
            apply_limit_buckets: false,
        }))
        .map_err(|e| {
            GpuError(format!(
                "no usable GPU adapter ({e}); install a Vulkan driver (for example Mesa's \
                 lavapipe: mesa-vulkan-drivers) or run on a machine with a GPU"
            ))
        })?;
        Self::from_adapter(adapter)
    }

    pub fn from_adapter(adapter: wgpu::Adapter) -> Result<GpuContext, GpuError> {
        let info = adapter.get_info();
        // The preview binds eight storage buffers and large images: ask for what the adapter has.
        let required = adapter.limits();
        if required.max_storage_buffers_per_shader_stage < PREVIEW_STORAGE_BUFFERS {
            return Err(GpuError(format!(
                "the adapter {} binds only {} storage buffers per stage ({PREVIEW_STORAGE_BUFFERS} needed)",
                info.name, required.max_storage_buffers_per_shader_stage
            )));
        }
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("zeno"),
            required_limits: required,
            ..Default::default()
        }))
        .map_err(|e| GpuError(format!("the adapter {} refused a device: {e}", info.name)))?;
        // Errors are captured by error scopes where they can occur; anything else is reported,
        // never a panic of the whole program.
        device.on_uncaptured_error(std::sync::Arc::new(|e| eprintln!("zeno: GPU error: {e}")));
        Ok(GpuContext {
            device,
            queue,
            info,
        })
    }

    /// "name (backend)".
    pub fn describe(&self) -> String {
        format!("{} ({:?})", self.info.name, self.info.backend)
    }
}
