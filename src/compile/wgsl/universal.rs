//! The universal interpreter: looped code ([`looped`]) whose switches hold a case for every
//! node kind and choice there is, so one shader, always the same text, interprets any scene
//! whose frames nest at most [`FRAMES`] deep. Its pipeline is built once, in the background;
//! after a structural edit the editor shows the new scene through it at once, while the
//! scene's own pipeline compiles (lavapipe: 2-3 s), because only buffers change.
//!
//! The per-node cost is higher than the scene's own code (a switch over every kind, and no
//! constant folding), which is fine for the frames until the scene's own pipeline is there.

use super::looped::{self, SCENE_FUNCTIONS, Switches};
use super::{Shader, assemble, exprs::needs_of};
use crate::basis::Lattice;
use crate::compile::{Bound, Op, Prim, Program};
use crate::scene::{BlendMode, BlendOp, Choice, Falloff};
use glam::{DMat3, DVec3};
use std::collections::BTreeSet;
use std::sync::{Arc, OnceLock};

/// Deepest nesting of frames the universal interpreter supports (its stack has one more).
/// Deeper programs get no universal upload and wait for their own pipeline.
pub const FRAMES: usize = 15;

/// One op of every kind and choice, each with whether it is a leaf: every text a scene's
/// looped code can have is one of theirs (the numbers live in the parameter buffer).
fn catalogue() -> &'static [(Op, bool)] {
    static CATALOGUE: OnceLock<Vec<(Op, bool)>> = OnceLock::new();
    CATALOGUE.get_or_init(|| {
        let z = DVec3::ZERO;
        let mut ops: Vec<(Op, bool)> = Prim::every_kind()
            .into_iter()
            .map(|p| (Op::Prim(p), true))
            .collect();
        ops.push((
            Op::BezierTube {
                segments: Arc::new([]),
                r: 0.0,
            },
            true,
        ));
        for &falloff in Falloff::ALL {
            let bound = Bound {
                center: z,
                radius: 0.0,
            };
            let keys = Arc::new([]);
            let (threshold, inv_lip) = (0.0, 0.0);
            let op = Op::SoftObjects {
                keys,
                threshold,
                falloff,
                inv_lip,
                bound,
            };
            ops.push((op, true));
        }
        let mut interior = vec![
            Op::Union,
            Op::Intersection,
            Op::Difference,
            Op::Complement,
            Op::Offset { d: 0.0 },
            Op::Shell { t: 0.0 },
            Op::Transform {
                rot_inv: DMat3::IDENTITY,
                t: z,
                s: 1.0,
                inv_s: 1.0,
            },
            Op::Translate { t: z },
            Op::Linear {
                inv: DMat3::IDENTITY,
                inv_lip: 1.0,
            },
            Op::Twist {
                rate: 0.0,
                rho: 0.0,
                inv_lip: 1.0,
            },
            Op::Bend {
                k: 0.0,
                r_in: 0.0,
                r_out: 0.0,
                inv_lip: 1.0,
            },
            Op::Repeat {
                period: z,
                count: [0; 3],
                gap: None,
            },
            Op::Displace {
                amp: 0.0,
                freq: 1.0,
                octaves: 1,
                beta: 2,
                lattice: Arc::new(Lattice::new(0)),
                inv_lip: 1.0,
            },
        ];
        for &mode in BlendMode::ALL {
            for &op in BlendOp::ALL {
                interior.push(Op::Blend {
                    r: 0.0,
                    mode,
                    degree: 2.0,
                    op,
                    inv_lip: 1.0,
                });
            }
        }
        for axis in 0..3 {
            interior.push(Op::Taper {
                axis,
                start: 0.0,
                end: 0.0,
                length: 1.0,
                rho: 0.0,
                inv_lip: 1.0,
            });
        }
        for m in 0..8u32 {
            let mask = [m & 1 != 0, m & 2 != 0, m & 4 != 0];
            interior.push(Op::Mirror { mask });
        }
        debug_assert!(interior.iter().all(|op| covered(op) == Role::Interior));
        ops.extend(interior.into_iter().map(|op| (op, false)));
        ops
    })
}

#[derive(PartialEq, Debug)]
enum Role {
    Leaf,
    Interior,
}

/// Every op's role, spelled out variant by variant: a new `Op` variant fails to compile
/// here until it joins the catalogue above (and `tests/wgsl.rs` checks that every kind's
/// program finds its cases).
fn covered(op: &Op) -> Role {
    match op {
        Op::Prim(_) | Op::BezierTube { .. } | Op::SoftObjects { .. } => Role::Leaf,
        Op::Union
        | Op::Intersection
        | Op::Difference
        | Op::Complement
        | Op::Blend { .. }
        | Op::Offset { .. }
        | Op::Shell { .. }
        | Op::Transform { .. }
        | Op::Translate { .. }
        | Op::Linear { .. }
        | Op::Taper { .. }
        | Op::Twist { .. }
        | Op::Bend { .. }
        | Op::Repeat { .. }
        | Op::Mirror { .. }
        | Op::Displace { .. } => Role::Interior,
    }
}

/// The universal interpreter's shader: one text for every scene, parameters in storage, the
/// light code kept (its loops run to the frame's light count, which may be 0).
pub fn shader() -> &'static Shader {
    static SHADER: OnceLock<Shader> = OnceLock::new();
    SHADER.get_or_init(|| {
        let cat = catalogue();
        let needs: BTreeSet<&'static str> = cat.iter().flat_map(|(op, _)| needs_of(op)).collect();
        let sw = looped::switches_over(cat);
        let mut functions = looped::interpreter_text(&sw, FRAMES);
        functions.push_str(SCENE_FUNCTIONS);
        assemble(&functions, &needs, true, None, 0)
    })
}

fn switches(prog: &Program) -> Option<Switches> {
    looped::switches_over(catalogue()).with_ids(prog)
}

/// The parameter buffer of `prog` for the universal interpreter, or `None` when its frames
/// nest deeper than [`FRAMES`].
pub fn params(prog: &Program) -> Option<Vec<f32>> {
    if looped::frame_depth(prog) > FRAMES {
        return None;
    }
    let sw = switches(prog)?;
    let origin: Vec<u32> = (0..prog.code.len() as u32).collect();
    Some(looped::block(prog, &sw, &origin, 0, None))
}
