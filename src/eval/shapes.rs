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

/// The curve, its first and its second derivative at `t`, by Horner in the power basis.
#[inline]
fn bezier_jet(c: &[DVec3; 4], t: f64) -> (DVec3, DVec3, DVec3) {
    let b = ((c[3] * t + c[2]) * t + c[1]) * t + c[0];
    let d1 = (c[3] * (3.0 * t) + c[2] * 2.0) * t + c[1];
    let d2 = c[3] * (6.0 * t) + c[2] * 2.0;
    (b, d1, d2)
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
    let mut at = bezier_jet(&s.coef, t);
    for _ in 0..6 {
        let (p, d1, d2) = at;
        let d = p - x;
        let g = d.dot(d1);
        let h = d1.length_squared() + d.dot(d2);
        if h <= 0.0 {
            break;
        }
        let next = (t - g / h).clamp(t0, t1);
        let done = (next - t).abs() < 1e-12;
        t = next;
        at = bezier_jet(&s.coef, t);
        if done {
            break;
        }
    }
    let d = (at.0 - x).length();
    d.min((a - x).length()).min((b - x).length())
}

/// Generalised cylinder about a piecewise cubic Bezier curve: the exact distance to the curve
/// minus the radius. Each segment is split into pieces whose chords lie within a proven error
/// of the curve; only pieces whose lower bound beats the best distance so far are refined.
pub fn sd_bezier_tube(x: DVec3, segments: &[BezierSegment], r: f64) -> f64 {
    if let [s] = segments {
        // The object list's case: one object per segment.
        return segment_distance(s, x, f64::INFINITY, f64::INFINITY) - r;
    }
    let mut best = f64::INFINITY;
    for chunk in segments.chunks(32) {
        let mut hull = [0.0f64; 32];
        let mut nearest = 0;
        for (i, s) in chunk.iter().enumerate() {
            hull[i] = s.hull.distance(x);
            if hull[i] < hull[nearest] {
                nearest = i;
            }
        }
        // The nearest hull's segment first gives a tight best distance; then only segments
        // whose hull is nearer than it can lower it (no sort: most are skipped at once).
        if hull[nearest] < best {
            best = segment_distance(&chunk[nearest], x, best, f64::INFINITY);
        }
        for (i, s) in chunk.iter().enumerate() {
            if i != nearest && hull[i] < best {
                best = segment_distance(s, x, best, f64::INFINITY);
            }
        }
    }
    best - r
}

/// A lower bound of a one-segment tube's value at `x`: min(value, cap) wherever the value
/// is below `exact_below`; elsewhere it may be the nearest piece's chord bound, short of
/// the value by at most twice the chord error and taken only where that is at most an
/// eighth of it. The object list marches on lower bounds, and needs exact values only
/// where one could undercut the nearest value or the step (`cap`) and come below the
/// convergence threshold (`exact_below`); Newton's refinement is the bulk of the cost.
pub fn sd_bezier_segment_bound(
    x: DVec3,
    s: &BezierSegment,
    r: f64,
    cap: f64,
    exact_below: f64,
) -> f64 {
    let best = cap + r;
    let loose = exact_below.max(16.0 * s.chord_error) + r;
    let d = segment_distance(s, x, best, loose);
    // (cap + r) − r may round below cap: a value not below it answers cap itself.
    if d >= best { cap } else { (d - r).min(cap) }
}

/// Distance from `x` to one segment, or at least `best` when the segment cannot beat it.
///
/// Where even the nearest piece's bound is at least `loose`, that bound is the answer.
fn segment_distance(s: &BezierSegment, x: DVec3, mut best: f64, loose: f64) -> f64 {
    let n = BEZIER_PIECES;
    let pts = &s.samples;
    // Squared distances to the chords, all pieces at once (structure of arrays); the
    // nearest piece's bound, sqrt(d²) − chord error, is taken only when it is needed.
    let [sx, sy, sz] = &s.starts_soa;
    let [cx, cy, cz] = &s.chords_soa;
    let mut d2 = [0.0f64; BEZIER_PIECES];
    for i in 0..n {
        let (ax, ay, az) = (x.x - sx[i], x.y - sy[i], x.z - sz[i]);
        let t = ((ax * cx[i] + ay * cy[i] + az * cz[i]) * s.inv_chord_len2[i]).clamp(0.0, 1.0);
        let (ex, ey, ez) = (ax - cx[i] * t, ay - cy[i] * t, az - cz[i] * t);
        d2[i] = ex * ex + ey * ey + ez * ez;
    }
    loop {
        let mut i = 0;
        for k in 1..n {
            if d2[k] < d2[i] {
                i = k;
            }
        }
        let bound = d2[i].sqrt() - s.chord_error;
        if bound >= best {
            return best;
        }
        if bound >= loose {
            return bound;
        }
        d2[i] = f64::INFINITY;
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
    threshold - soft_field(x, keys.iter(), f)
}

/// The field Σ w_i C_{R_i}(|x − p_i|) of `keys` (the node's, or the few of a grid cell that
/// can reach `x`).
pub fn soft_field<'a>(x: DVec3, keys: impl Iterator<Item = &'a SoftKeyData>, f: Falloff) -> f64 {
    keys.map(|k| soft_key_value(k, (x - k.center).length_squared(), f))
        .sum()
}

/// One key's term w C_R(r) of the field, at squared distance `r2` from its centre.
#[inline]
pub fn soft_key_value(k: &SoftKeyData, r2: f64, f: Falloff) -> f64 {
    if r2 >= k.radius2 {
        return 0.0;
    }
    k.weight
        * match f {
            Falloff::Cubic => falloff_cubic(r2.sqrt(), k.radius),
            Falloff::Wyvill => falloff_wyvill(r2, k.radius2),
        }
}
