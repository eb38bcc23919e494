//! The CPU reference sphere tracer (Hart Fig. 1): camera rays, marching, shading and the
//! tiled parallel renderer. It never runs WGSL; the GPU preview is checked against it.

pub mod aa;
pub mod camera;
pub mod cone_shadow;
pub mod decide;
pub mod golden;
pub mod list_march;
pub mod march;
pub mod render;
pub mod segment_march;
pub mod shade;
pub mod tracer;
pub mod yonder;

pub use aa::AaMode;
pub use camera::RayCamera;
pub use march::{March, MarchParams, Outcome, march};
pub use render::{Cancelled, Frame, RenderOptions, RenderStats, render};
