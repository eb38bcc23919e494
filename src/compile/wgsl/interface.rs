//! The GPU interface every generated shader shares: the frame's named fields, the binding
//! table (one declaration for the WGSL text and the bind group layouts) and the parameter
//! buffer's declaration.

use bytemuck::{Pod, Zeroable};

/// Declares the frame once: the Rust struct uploaded each dispatch and its WGSL twin
/// `Frame` ([`frame_wgsl`]); a test checks the sizes with naga's layouter.
macro_rules! frame {
    ($( $(#[$m:meta])* $f:ident: $rt:ty => $wt:literal ),* $(,)?) => {
        /// Per-dispatch values of the preview shaders (`F` in WGSL).
        #[repr(C)]
        #[derive(Copy, Clone, Debug, Default, Pod, Zeroable)]
        pub struct FrameUniforms { $( $(#[$m])* pub $f: $rt ),* }

        /// WGSL twin of [`FrameUniforms`].
        pub fn frame_wgsl() -> String {
            let mut s = String::from("struct Frame {\n");
            $( s.push_str(&format!("    {}: {},\n", stringify!($f), $wt)); )*
            s.push_str("}\n");
            s
        }
    };
}

frame! {
    /// xyz; w unused (as in the other vectors).
    eye: [f32; 4] => "vec4<f32>",
    forward: [f32; 4] => "vec4<f32>",
    right: [f32; 4] => "vec4<f32>",
    up: [f32; 4] => "vec4<f32>",
    background: [f32; 4] => "vec4<f32>",
    width: u32 => "u32",
    height: u32 => "u32",
    max_steps: u32 => "u32",
    light_count: u32 => "u32",
    max_distance: f32 => "f32",
    epsilon: f32 => "f32",
    pixel_angle: f32 => "f32",
    /// tan(fov_y / 2).
    tan_half_fov: f32 => "f32",
    /// Pixels per side of a traced block (progressive levels).
    block: u32 => "u32",
    /// 0 overwrites; later samples accumulate.
    sample: u32 => "u32",
    /// 0 shaded, 1 heat, 2 overlay.
    present_mode: u32 => "u32",
    /// 0: the dispatch starts the tile's rays; 1: it resumes them from `RAYS`.
    resume: u32 => "u32",
    /// Sample offset in pixels.
    jitter_x: f32 => "f32",
    jitter_y: f32 => "f32",
    heat_scale: f32 => "f32",
    overlay_opacity: f32 => "f32",
    /// First block x, first block y, blocks wide, blocks high (the dispatched tile); for the
    /// present pass, the pixel region x0, y0, width, height it converts.
    tile: [u32; 4] => "vec4<u32>",
    /// Present pass: the selected and the hovered half-open ranges of program indices
    /// (sel_lo, sel_hi, hover_lo, hover_hi); a range with lo >= hi is empty, so the zeros of
    /// the default highlight nothing.
    highlight: [u32; 4] => "vec4<u32>",
    /// Scene evaluations per ray and dispatch (`Renderer`: a node budget over the cost of
    /// one evaluation).
    budget: u32 => "u32",
    spare0: u32 => "u32",
    spare1: u32 => "u32",
    spare2: u32 => "u32",
    /// Where surfaces fade before the yonder sphere: the bounded content's sphere (xyz, w
    /// its radius; w 0: all content is unbounded; w −1: nothing fades; `trace::yonder`).
    horizon: [f32; 4] => "vec4<f32>",
    /// Present pass: up to four more selected ranges (lo, hi pairs, as in `highlight`), for
    /// a selection of several nodes; tinted and outlined as the first.
    selection: [[u32; 4]; 2] => "array<vec4<u32>, 2>",
}

/// The buffers of the preview shaders, by binding number.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum Bind {
    Frame = 0,
    Params = 1,
    Lights = 2,
    Accumulation = 3,
    Depth = 4,
    /// Per pixel: the primary ray's evaluations (with the step-limit flag) and the program
    /// index of the leaf nearest the hit (`u32::MAX` where none).
    Hits = 5,
    Image = 6,
    /// The march state of the tile's rays between dispatches (`RayBuffer`).
    Rays = 7,
}

/// How a shader accesses a binding.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum Access {
    Read,
    ReadWrite,
    /// A uniform buffer up to [`UNIFORM_PARAMS_MAX`] floats, read-only storage beyond.
    Params,
}

/// One binding: its number, its WGSL variable and type, and its access.
#[derive(Copy, Clone, Debug)]
pub struct Binding {
    pub bind: Bind,
    pub var: &'static str,
    pub ty: &'static str,
    pub access: Access,
}

// The frame is a storage buffer, not a uniform one: llvmpipe compiles a shader variant for
// each new set of uniform values that branches or loops read (inlined uniforms), and the
// frame's tile, sample and block change every dispatch: as a uniform it made lavapipe
// compile and keep a new variant per pass (memory grew without bound).
/// Every binding of the preview shaders (group 0).
pub const BINDINGS: [Binding; 8] = [
    Binding {
        bind: Bind::Frame,
        var: "F",
        ty: "Frame",
        access: Access::Read,
    },
    Binding {
        bind: Bind::Params,
        var: "PU",
        ty: "array<vec4<f32>, N> (uniform) or PS: array<f32> (storage)",
        access: Access::Params,
    },
    Binding {
        bind: Bind::Lights,
        var: "L",
        ty: "array<vec4<f32>>",
        access: Access::Read,
    },
    Binding {
        bind: Bind::Accumulation,
        var: "ACC",
        ty: "array<vec4<f32>>",
        access: Access::ReadWrite,
    },
    Binding {
        bind: Bind::Depth,
        var: "DEPTH",
        ty: "array<f32>",
        access: Access::ReadWrite,
    },
    Binding {
        bind: Bind::Hits,
        var: "HITS",
        ty: "array<vec2<u32>>",
        access: Access::ReadWrite,
    },
    Binding {
        bind: Bind::Image,
        var: "IMAGE",
        ty: "array<u32>",
        access: Access::ReadWrite,
    },
    Binding {
        bind: Bind::Rays,
        var: "RAYS",
        ty: "RayBuffer",
        access: Access::ReadWrite,
    },
];

/// Most parameters held in a uniform buffer (64 KiB, WebGPU's default binding limit); larger
/// scenes read them from a storage buffer. Uniform reads are several times faster on lavapipe.
pub const UNIFORM_PARAMS_MAX: usize = 16384;

/// The WGSL declarations of every binding, the parameter buffer as a uniform array of
/// `uniform_vec4s` vec4s or (`None`) as storage, and the parameter accessors.
pub fn bindings_wgsl(uniform_vec4s: Option<usize>) -> String {
    let mut s = String::new();
    for b in BINDINGS {
        let n = b.bind as u32;
        match (b.access, uniform_vec4s) {
            (Access::Read, _) => {
                s += &format!(
                    "@group(0) @binding({n}) var<storage, read> {}: {};\n",
                    b.var, b.ty
                )
            }
            (Access::ReadWrite, _) => {
                s += &format!(
                    "@group(0) @binding({n}) var<storage, read_write> {}: {};\n",
                    b.var, b.ty
                )
            }
            (Access::Params, Some(v)) => {
                s += &format!(
                    "@group(0) @binding({n}) var<uniform> PU: array<vec4<f32>, {v}>;\n\
                     fn pget(i: u32) -> f32 {{\n    return PU[i >> 2u][i & 3u];\n}}\n\
                     // i a multiple of 4\n\
                     fn pget4(i: u32) -> vec4<f32> {{\n    return PU[i >> 2u];\n}}\n"
                )
            }
            (Access::Params, None) => {
                s += &format!(
                    "@group(0) @binding({n}) var<storage, read> PS: array<f32>;\n\
                     fn pget(i: u32) -> f32 {{\n    return PS[i];\n}}\n\
                     fn pget4(i: u32) -> vec4<f32> {{\n    \
                     return vec4<f32>(PS[i], PS[i + 1u], PS[i + 2u], PS[i + 3u]);\n}}\n"
                )
            }
        }
    }
    s.push_str("fn pv3(k: u32) -> vec3<f32> {\n    return vec3<f32>(pget(k), pget(k + 1u), pget(k + 2u));\n}\n");
    s
}
