//! The wgpu preview: sphere tracing in f32 with the reference's camera, epsilon rule and
//! shading, progressive (coarse blocks first, then full resolution, then jittered samples
//! accumulated), with a work image of step counts. Pipelines are cached by topology hash;
//! a failed shader build keeps the last good pipeline.

mod context;
pub mod heat;
mod renderer;
mod warmer;

pub use context::{GpuContext, GpuError, PREVIEW_STORAGE_BUFFERS};
pub use renderer::{
    BuildReport, CoarseImage, GpuFrame, LEVEL_BLOCKS, MAX_SAMPLES, NODE_BUDGET, Pipelines,
    PresentMode, ProgressState, Renderer, SceneUpload,
};
pub use warmer::Warmer;
