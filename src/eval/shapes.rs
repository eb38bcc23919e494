//! Dispatch of leaf nodes to their distance functions, including the two primitives that need
//! data structures: Bezier tubes (Hart Appendix C) and soft objects (Appendix D.1).

use super::prims::*;
use crate::compile::{BEZIER_PIECES, BezierSegment, Op, Prim, SoftKeyData};
use crate::compile::{op_domain, op_folds, op_unary};
use crate::scene::Falloff;
use glam::DVec3;

/// Expands `kinds::leaf_ops!` into the CPU dispatch of primitives: each calls its distance
/// function of the same name in `prims.rs` with its parameters in layout order.
macro_rules! prim_eval {
    ($( $V:ident { $( $f:ident : $t:ty ),* } => $fun:ident; )*) => {
        /// The normalised value (a distance bound) of a primitive at `p`.
        #[inline]
        pub fn prim(pr: &Prim, p: DVec3) -> f64 {
            match pr { $( Prim::$V { $($f),* } => $fun(p, $(*$f),*) ),* }
        }
    };
}

crate::kinds::leaf_ops!(prim_eval);

/// The normalised value (a distance bound) of a leaf node at `p` (NaN for interior nodes,
/// whose values combine their children's).
#[inline]
pub fn primitive(op: &Op, p: DVec3) -> f64 {
    match op {
        Op::Prim(pr) => prim(pr, p),
        Op::BezierTube { segments, r } => sd_bezier_tube(p, segments, *r),
        Op::SoftObjects {
            keys,
            threshold,
            falloff,
            inv_lip,
            bound,
        } => (sd_soft_objects_raw(p, keys, *threshold, *falloff) * inv_lip).max(bound.distance(p)),
        op_folds!() | op_unary!() | op_domain!() | Op::Displace { .. } => f64::NAN,
    }
}

pub use crate::basis::bezier;

#[inline]
fn bezier_d1(p: &[DVec3; 4], t: f64) -> DVec3 {
    let u = 1.0 - t;
    (p[1] - p[0]) * (3.0 * u * u) + (p[2] - p[1]) * (6.0 * u * t) + (p[3] - p[2]) * (3.0 * t * t)
}

#[inline]
fn bezier_d2(p: &[DVec3; 4], t: f64) -> DVec3 {
    (p[2] - 2.0 * p[1] + p[0]) * (6.0 * (1.0 - t)) + (p[3] - 2.0 * p[2] + p[1]) * (6.0 * t)
}

/// Distance from `x` to the piece [t0, t1] of a segment: Newton on (B(t) − x)·B'(t) = 0
/// started at the chord projection, clamped to the piece (Hart Eq. 30).
fn refine_piece(s: &BezierSegment, x: DVec3, t0: f64, t1: f64, a: DVec3, b: DVec3) -> f64 {
    let ab = b - a;
    let l2 = ab.length_squared();
    let u = if l2 > 0.0 {
        ((x - a).dot(ab) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let mut t = t0 + (t1 - t0) * u;
    for _ in 0..6 {
        let d = bezier(&s.p, t) - x;
        let d1 = bezier_d1(&s.p, t);
        let g = d.dot(d1);
        let h = d1.length_squared() + d.dot(bezier_d2(&s.p, t));
        if h <= 0.0 {
            break;
        }
        let next = (t - g / h).clamp(t0, t1);
        let done = (next - t).abs() < 1e-12;
        t = next;
        if done {
            break;
        }
    }
    let d = (bezier(&s.p, t) - x).length();
    d.min((a - x).length()).min((b - x).length())
}

/// Generalised cylinder about a piecewise cubic Bezier curve: the exact distance to the curve
/// minus the radius. Each segment is split into pieces whose chords lie within a proven error
/// of the curve; only pieces whose lower bound beats the best distance so far are refined.
pub fn sd_bezier_tube(x: DVec3, segments: &[BezierSegment], r: f64) -> f64 {
    let mut best = f64::INFINITY;
    // Visit segments nearest hull first; a hull farther than the best distance is skipped.
    for chunk in segments.chunks(32) {
        let mut order = [(0.0f64, 0usize); 32];
        for (slot, (i, s)) in order.iter_mut().zip(chunk.iter().enumerate()) {
            *slot = (s.hull.distance(x), i);
        }
        let order = &mut order[..chunk.len()];
        order.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
        for &(hull_distance, i) in order.iter() {
            if hull_distance >= best {
                break;
            }
            best = segment_distance(&chunk[i], x, best);
        }
    }
    best - r
}

/// Distance from `x` to one segment, or at least `best` when the segment cannot beat it.
fn segment_distance(s: &BezierSegment, x: DVec3, mut best: f64) -> f64 {
    let n = BEZIER_PIECES;
    let pts = &s.samples;
    let mut lower = [0.0f64; BEZIER_PIECES];
    for i in 0..n {
        let a = pts[i];
        let ab = s.chords[i];
        let t = ((x - a).dot(ab) * s.inv_chord_len2[i]).clamp(0.0, 1.0);
        lower[i] = (x - a - ab * t).length() - s.chord_error;
    }
    loop {
        let (i, lb) = lower
            .iter()
            .copied()
            .enumerate()
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap_or((0, f64::INFINITY));
        if lb >= best {
            return best;
        }
        lower[i] = f64::INFINITY;
        let d = refine_piece(
            s,
            x,
            i as f64 / n as f64,
            (i + 1) as f64 / n as f64,
            pts[i],
            pts[i + 1],
        );
        best = best.min(d);
    }
}

/// Soft objects, raw: T − Σ w_i C_{R_i}(|x − p_i|) (Hart Eq. 32).
pub fn sd_soft_objects_raw(x: DVec3, keys: &[SoftKeyData], threshold: f64, f: Falloff) -> f64 {
    let mut sum = 0.0;
    for k in keys {
        let r2 = (x - k.center).length_squared();
        if r2 >= k.radius2 {
            continue;
        }
        sum += k.weight
            * match f {
                Falloff::Cubic => falloff_cubic(r2.sqrt(), k.radius),
                Falloff::Wyvill => falloff_wyvill(r2, k.radius2),
            };
    }
    threshold - sum
}
