//! The parameter buffer of a program: each node's floats, laid out by its named layout
//! (`compile::layout`), in preorder.

use super::super::layout::*;
use super::super::{Op, Program};
use glam::{DMat3, DVec3};

/// Number of parameters of a node (depends on topology only).
pub fn param_count(op: &Op, leaf: bool) -> usize {
    let color = if leaf { LEAF::LEN } else { 0 };
    let own = match op {
        Op::Prim(pr) => pr.param_count() as u32,
        Op::BezierTube { segments, .. } => {
            BEZIER_TUBE::LEN + BEZIER_SEGMENT::LEN * segments.len() as u32
        }
        Op::SoftObjects { keys, .. } => SOFT_OBJECTS::LEN + SOFT_KEY::LEN * keys.len() as u32,
        Op::Union | Op::Intersection | Op::Difference | Op::Complement | Op::Mirror { .. } => 0,
        Op::Blend { .. } => BLEND::LEN,
        Op::Offset { .. } => OFFSET::LEN,
        Op::Shell { .. } => SHELL::LEN,
        Op::Transform { .. } | Op::Translate { .. } => TRANSFORM::LEN,
        Op::Linear { .. } => LINEAR::LEN,
        Op::Taper { .. } => TAPER::LEN,
        Op::Twist { .. } => TWIST::LEN,
        Op::Bend { .. } => BEND::LEN,
        Op::Repeat { .. } => REPEAT::LEN,
        Op::Displace { .. } => DISPLACE::LEN,
    };
    (color + own) as usize
}

/// Offset of each node's parameters in the buffer, and the buffer length.
pub fn param_offsets(prog: &Program) -> (Vec<u32>, usize) {
    let mut offsets = Vec::with_capacity(prog.code.len());
    let mut at = 0usize;
    for (i, ins) in prog.code.iter().enumerate() {
        offsets.push(at as u32);
        at += param_count(&ins.op, prog.kids(i).is_empty());
    }
    (offsets, at)
}

pub(super) fn v3(v: DVec3, out: &mut Vec<f32>) {
    v.push(out);
}

/// Appends every node's parameters, in preorder, as [`param_offsets`] lays them out.
pub(super) fn node_params(prog: &Program, out: &mut Vec<f32>) {
    for i in 0..prog.code.len() {
        one_node_params(prog, i, out);
    }
}

/// Appends node `i`'s parameters.
pub(super) fn one_node_params(prog: &Program, i: usize, out: &mut Vec<f32>) {
    let ins = &prog.code[i];
    let leaf = prog.kids(i).is_empty();
    let start = out.len();
    node(&ins.op, out);
    if leaf {
        Slots::new(out, LEAF::LEN).set(LEAF::COLOR, ins.color.as_dvec3());
    }
    debug_assert_eq!(out.len() - start, param_count(&ins.op, leaf));
}

/// One node's own parameters.
fn node(op: &Op, out: &mut Vec<f32>) {
    match op {
        Op::Prim(pr) => pr.write_params(out),
        Op::BezierTube { segments, r } => {
            Slots::new(out, BEZIER_TUBE::LEN).set(BEZIER_TUBE::R, *r);
            for s in segments.iter() {
                let mut w = Slots::new(out, BEZIER_SEGMENT::LEN);
                for (j, p) in s.p.iter().enumerate() {
                    w.set(BEZIER_SEGMENT::P + 3 * j as u32, *p);
                }
                w.set(BEZIER_SEGMENT::HULL_CENTER, s.hull.center)
                    .set(BEZIER_SEGMENT::HULL_RADIUS, s.hull.radius)
                    .set(BEZIER_SEGMENT::CHORD_ERROR, s.chord_error);
            }
        }
        Op::SoftObjects {
            keys,
            threshold,
            inv_lip,
            bound,
            ..
        } => {
            Slots::new(out, SOFT_OBJECTS::LEN)
                .set(SOFT_OBJECTS::THRESHOLD, *threshold)
                .set(SOFT_OBJECTS::INV_LIP, *inv_lip)
                .set(SOFT_OBJECTS::BOUND_CENTER, bound.center)
                .set(SOFT_OBJECTS::BOUND_RADIUS, bound.radius);
            for k in keys.iter() {
                Slots::new(out, SOFT_KEY::LEN)
                    .set(SOFT_KEY::CENTER, k.center)
                    .set(SOFT_KEY::RADIUS, k.radius)
                    .set(SOFT_KEY::WEIGHT, k.weight);
            }
        }
        Op::Union | Op::Intersection | Op::Difference | Op::Complement | Op::Mirror { .. } => {}
        Op::Blend {
            r, degree, inv_lip, ..
        } => {
            Slots::new(out, BLEND::LEN)
                .set(BLEND::R, *r)
                .set(BLEND::DEGREE, *degree)
                .set(BLEND::INV_LIP, *inv_lip);
        }
        Op::Offset { d } => {
            Slots::new(out, OFFSET::LEN).set(OFFSET::D, *d);
        }
        Op::Shell { t } => {
            Slots::new(out, SHELL::LEN).set(SHELL::T, *t);
        }
        Op::Transform {
            rot_inv,
            t,
            s,
            inv_s,
        } => {
            Slots::new(out, TRANSFORM::LEN)
                .set(TRANSFORM::ROT_INV, *rot_inv)
                .set(TRANSFORM::T, *t)
                .set(TRANSFORM::S, *s)
                .set(TRANSFORM::INV_S, *inv_s);
        }
        Op::Translate { t } => {
            Slots::new(out, TRANSFORM::LEN)
                .set(TRANSFORM::ROT_INV, DMat3::IDENTITY)
                .set(TRANSFORM::T, *t)
                .set(TRANSFORM::S, 1.0)
                .set(TRANSFORM::INV_S, 1.0);
        }
        Op::Linear { inv, inv_lip } => {
            Slots::new(out, LINEAR::LEN)
                .set(LINEAR::INV, *inv)
                .set(LINEAR::INV_LIP, *inv_lip);
        }
        Op::Taper {
            start,
            end,
            length,
            rho,
            inv_lip,
            ..
        } => {
            Slots::new(out, TAPER::LEN)
                .set(TAPER::START, *start)
                .set(TAPER::END, *end)
                .set(TAPER::LENGTH, *length)
                .set(TAPER::RHO, *rho)
                .set(TAPER::INV_LIP, *inv_lip);
        }
        Op::Twist { rate, rho, inv_lip } => {
            Slots::new(out, TWIST::LEN)
                .set(TWIST::RATE, *rate)
                .set(TWIST::RHO, *rho)
                .set(TWIST::INV_LIP, *inv_lip);
        }
        Op::Bend {
            k,
            r_in,
            r_out,
            inv_lip,
        } => {
            Slots::new(out, BEND::LEN)
                .set(BEND::K, *k)
                .set(BEND::R_IN, *r_in)
                .set(BEND::R_OUT, *r_out)
                .set(BEND::INV_LIP, *inv_lip);
        }
        Op::Repeat { period, count, gap } => {
            Slots::new(out, REPEAT::LEN)
                .set(REPEAT::PERIOD, *period)
                .set_floats(REPEAT::COUNT, &count.map(|c| c as f32))
                .set(REPEAT::GAP, gap.unwrap_or(-1.0));
        }
        Op::Displace {
            amp,
            freq,
            octaves,
            beta,
            lattice,
            inv_lip,
        } => {
            let perm: Vec<f32> = lattice.permutation().iter().map(|&x| x as f32).collect();
            let mut grads = Vec::with_capacity(NOISE::GRADS as usize);
            for g in lattice.gradients() {
                g.push(&mut grads);
            }
            Slots::new(out, DISPLACE::LEN)
                .set(DISPLACE::AMP, *amp)
                .set(DISPLACE::FREQ, *freq)
                .set(DISPLACE::INV_LIP, *inv_lip)
                .set(DISPLACE::OCTAVES, *octaves as f64)
                .set(DISPLACE::BETA, *beta as f64)
                .set_floats(DISPLACE::LATTICE + NOISE::PERM, &perm)
                .set_floats(DISPLACE::LATTICE + NOISE::GRADS, &grads);
        }
    }
}
