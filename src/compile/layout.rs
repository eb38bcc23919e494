//! Parameter layouts: how evaluation data is laid out as floats in the GPU's parameter
//! buffer. Every layout is declared by name (`kinds::leaf_ops!` for primitives), so the
//! upload and the generated WGSL accessors come from one declaration.

use glam::DVec3;

/// A parameter type of a layout: its width in floats and its upload.
pub trait Param {
    const FLOATS: u32;
    fn push(&self, out: &mut Vec<f32>);
}

impl Param for f64 {
    const FLOATS: u32 = 1;
    fn push(&self, out: &mut Vec<f32>) {
        out.push(*self as f32);
    }
}

impl Param for DVec3 {
    const FLOATS: u32 = 3;
    fn push(&self, out: &mut Vec<f32>) {
        out.extend([self.x as f32, self.y as f32, self.z as f32]);
    }
}
