//! Parameter layouts: how evaluation data is laid out as floats in the GPU's parameter
//! buffer. Every layout is declared by name (`kinds::leaf_ops!` for primitives, [`layouts!`]
//! for the others), so the upload, the generated WGSL and the library's reads
//! (`P[k + TRANSFORM_INV_S]`) come from one declaration.
#![allow(non_snake_case)]

use glam::DVec3;

/// A parameter type of a layout: its width in floats and how it is written into them.
pub trait Param {
    const FLOATS: u32;
    /// Writes the `FLOATS` floats of the value into `out` (exactly that long).
    fn put(&self, out: &mut [f32]);

    /// Appends the value's floats to `out`.
    fn push(&self, out: &mut Vec<f32>) {
        let at = out.len();
        out.resize(at + Self::FLOATS as usize, 0.0);
        self.put(&mut out[at..]);
    }
}

impl Param for f64 {
    const FLOATS: u32 = 1;
    fn put(&self, out: &mut [f32]) {
        out[0] = *self as f32;
    }
}

impl Param for DVec3 {
    const FLOATS: u32 = 3;
    fn put(&self, out: &mut [f32]) {
        out.copy_from_slice(&[self.x as f32, self.y as f32, self.z as f32]);
    }
}

impl Param for glam::DMat3 {
    const FLOATS: u32 = 9;
    /// Column-major, as WGSL's `mat3x3` constructor from columns reads it.
    fn put(&self, out: &mut [f32]) {
        out.copy_from_slice(&self.to_cols_array().map(|c| c as f32));
    }
}

/// Offsets of a layout's fields from its first (each field's width follows its name).
macro_rules! offsets {
    ($at:expr;) => {};
    ($at:expr; $F:ident: $n:expr $(, $R:ident: $rn:expr)*) => {
        pub const $F: u32 = $at;
        offsets!($at + $n; $($R: $rn),*);
    };
}

/// Declares named parameter layouts: a module per layout with each field's offset and the
/// length `LEN`, and their WGSL twins as constants `LAYOUT_FIELD` (see [`wgsl_constants`]).
macro_rules! layouts {
    ($( $(#[$m:meta])* $L:ident { $($F:ident: $n:expr),* $(,)? } )*) => {
        $(
            $(#[$m])*
            pub mod $L {
                offsets!(0; $($F: $n),*);
                pub const LEN: u32 = 0 $(+ $n)*;
            }
        )*

        /// Every layout's offsets as WGSL constants (`TRANSFORM_INV_S`), emitted in every
        /// shader so that `shaders/*.wgsl` read parameters by name.
        pub fn wgsl_constants() -> String {
            let mut s = String::new();
            $(
                $( s.push_str(&format!(
                    "const {}_{}: u32 = {}u;\n",
                    stringify!($L), stringify!($F), $L::$F
                )); )*
                s.push_str(&format!("const {}_LEN: u32 = {}u;\n", stringify!($L), $L::LEN));
            )*
            s
        }
    };
}

layouts! {
    /// Transform and translate: inverse rotation (column-major), translation, scale, 1/scale.
    TRANSFORM { ROT_INV: 9, T: 3, S: 1, INV_S: 1 }
    /// Linear: the inverse matrix (column-major), 1/Lipschitz.
    LINEAR { INV: 9, INV_LIP: 1 }
    TAPER { START: 1, END: 1, LENGTH: 1, RHO: 1, INV_LIP: 1 }
    /// Twist: rate in radians per unit, domain radius, 1/Lipschitz.
    TWIST { RATE: 1, RHO: 1, INV_LIP: 1 }
    /// Bend: rate in radians per unit, domain radii, 1/Lipschitz.
    BEND { K: 1, R_IN: 1, R_OUT: 1, INV_LIP: 1 }
    /// Repeat: period, copies per axis (0 = unlimited), gap (< 0: none).
    REPEAT { PERIOD: 3, COUNT: 3, GAP: 1 }
    /// Displace: then the lattice's permutation and gradients (`NOISE_*`).
    DISPLACE { AMP: 1, FREQ: 1, INV_LIP: 1, OCTAVES: 1, BETA: 1, LATTICE: super::NOISE::LEN }
    NOISE { PERM: 256, GRADS: 3 * 256 }
    BLEND { R: 1, DEGREE: 1, INV_LIP: 1 }
    OFFSET { D: 1 }
    SHELL { T: 1 }
    /// Soft objects: then `SOFT_KEY` per key.
    SOFT_OBJECTS { THRESHOLD: 1, INV_LIP: 1, BOUND_CENTER: 3, BOUND_RADIUS: 1 }
    SOFT_KEY { CENTER: 3, RADIUS: 1, WEIGHT: 1 }
    /// Bezier tube: then `BEZIER_SEGMENT` per segment.
    BEZIER_TUBE { R: 1 }
    BEZIER_SEGMENT { P: 12, HULL_CENTER: 3, HULL_RADIUS: 1, CHORD_ERROR: 1 }
    /// After every leaf's parameters: its colour.
    LEAF { COLOR: 3 }
}

/// Writes one node's parameters by name: the node's slots start as NaN, so a field the
/// upload forgets shows (tests check no NaN reaches the buffer).
pub struct Slots<'a> {
    out: &'a mut Vec<f32>,
    base: usize,
}

impl<'a> Slots<'a> {
    /// Reserves `len` floats at the end of `out`.
    pub fn new(out: &'a mut Vec<f32>, len: u32) -> Slots<'a> {
        let base = out.len();
        out.resize(base + len as usize, f32::NAN);
        Slots { out, base }
    }

    /// Writes `v` at field offset `at`.
    pub fn set<P: Param>(&mut self, at: u32, v: P) -> &mut Self {
        let i = self.base + at as usize;
        v.put(&mut self.out[i..i + P::FLOATS as usize]);
        self
    }

    /// Writes raw floats at field offset `at`.
    pub fn set_floats(&mut self, at: u32, v: &[f32]) -> &mut Self {
        let i = self.base + at as usize;
        self.out[i..i + v.len()].copy_from_slice(v);
        self
    }
}
