//! Smooth CSG as SCENE_FORMAT.md defines it (polynomial, exponential and Rockwood's
//! pseudonorm blends, Hart Appendix D.2), and how operations mix their children's colours.
//! Keep in sync with `shaders/blend.wgsl`.

use crate::compile::Op;
use crate::compile::{op_domain, op_leaves, op_unary};
use crate::scene::{BlendMode, BlendOp};
use glam::DVec3;

#[inline]
pub fn op_union(a: f64, b: f64) -> f64 {
    a.min(b)
}

#[inline]
pub fn op_intersection(a: f64, b: f64) -> f64 {
    a.max(b)
}

/// `a` minus `b` (Hart Sect. 2.4: intersection with the complement).
#[inline]
pub fn op_difference(a: f64, b: f64) -> f64 {
    a.max(-b)
}

#[inline]
pub fn op_complement(a: f64) -> f64 {
    -a
}

#[inline]
pub fn op_offset(a: f64, d: f64) -> f64 {
    a - d
}

#[inline]
pub fn op_shell(a: f64, t: f64) -> f64 {
    a.abs() - t
}

/// Quadratic smooth minimum: min(a, b) − max(r − |a − b|, 0)² / (4r).
#[inline]
pub fn smin_polynomial(a: f64, b: f64, r: f64) -> f64 {
    let h = (r - (a - b).abs()).max(0.0);
    a.min(b) - h * h / (4.0 * r)
}

/// `smin_polynomial` with 1/(4r) given (`quarter_over_r`): tapes precompute it, keeping a
/// division off the chain of a fold's dependent steps.
#[inline]
pub fn smin_polynomial_with(a: f64, b: f64, r: f64, quarter_over_r: f64) -> f64 {
    let h = (r - (a - b).abs()).max(0.0);
    a.min(b) - h * h * quarter_over_r
}

/// Exponential smooth minimum −r ln(e^(−a/r) + e^(−b/r)), evaluated without overflow.
#[inline]
pub fn smin_exponential(a: f64, b: f64, r: f64) -> f64 {
    let m = a.min(b);
    m - r * (-(a - b).abs() / r).exp().ln_1p()
}

/// Pseudonorm blend: max(r, min(a, b)) − ||(max(r − a, 0), max(r − b, 0))||_p.
#[inline]
pub fn smin_pseudonorm(a: f64, b: f64, r: f64, p: f64) -> f64 {
    let u = (r - a).max(0.0);
    let v = (r - b).max(0.0);
    let m = u.max(v);
    let norm = if m == 0.0 {
        0.0
    } else if p == 2.0 {
        u.hypot(v)
    } else {
        m * ((u / m).powf(p) + (v / m).powf(p)).powf(1.0 / p)
    };
    r.max(a.min(b)) - norm
}

#[inline]
fn smin(mode: BlendMode, a: f64, b: f64, r: f64, p: f64) -> f64 {
    match mode {
        BlendMode::Polynomial => smin_polynomial(a, b, r),
        BlendMode::Exponential => smin_exponential(a, b, r),
        BlendMode::Pseudonorm => smin_pseudonorm(a, b, r, p),
    }
}

/// One smooth CSG step of a blend: union, intersection = −union(−a, −b), and
/// difference = intersection(a, −b).
#[inline]
pub fn blend2(mode: BlendMode, op: BlendOp, a: f64, b: f64, r: f64, p: f64) -> f64 {
    match op {
        BlendOp::Union => smin(mode, a, b, r, p),
        BlendOp::Intersection => -smin(mode, -a, -b, r, p),
        BlendOp::Difference => -smin(mode, -a, b, r, p),
    }
}

/// Folds a blend over its children left to right, then applies the Lipschitz normalisation.
pub fn fold(op: &Op, kids: &[u32], vals: &[f64]) -> f64 {
    let Op::Blend {
        r,
        mode,
        degree,
        op,
        inv_lip,
    } = op
    else {
        return f64::NAN;
    };
    let mut acc = vals[kids[0] as usize];
    for &k in &kids[1..] {
        acc = blend2(*mode, *op, acc, vals[k as usize], *r, *degree);
    }
    acc * inv_lip
}

/// Weight of `a` (against `b`) in a smooth union's colour.
pub(crate) fn union_weight(mode: BlendMode, a: f64, b: f64, r: f64, p: f64) -> f64 {
    match mode {
        BlendMode::Polynomial => (0.5 + 0.5 * (b - a) / r).clamp(0.0, 1.0),
        BlendMode::Exponential => 1.0 / (1.0 + ((a - b) / r).exp()),
        BlendMode::Pseudonorm => {
            let u = (r - a).max(0.0).powf(p);
            let v = (r - b).max(0.0).powf(p);
            if u + v > 0.0 {
                u / (u + v)
            } else if a <= b {
                1.0
            } else {
                0.0
            }
        }
    }
}

/// Fraction of a disk of radius `r` covered by a half-plane whose edge passes at signed
/// distance `f` from the centre (positive: the centre is outside), Hart Eq. 19.
pub fn disk_coverage(f: f64, r: f64) -> f64 {
    if r <= 0.0 {
        return if f <= 0.0 { 1.0 } else { 0.0 };
    }
    let x = (f / r).clamp(-1.0, 1.0);
    (0.5 - (x * (1.0 - x * x).sqrt()) / std::f64::consts::PI - x.asin() / std::f64::consts::PI)
        .clamp(0.0, 1.0)
}

/// The colour an operation shows: that of the child that determines its value, or for blends
/// a mix weighted as the blend weighs the children's values. With a cone radius `cone` > 0,
/// hard CSG mixes the children whose surfaces pass within the cone by their coverage.
pub fn combine_color(op: &Op, kids: &[u32], vals: &[f64], cols: &[DVec3], cone: f64) -> DVec3 {
    let v = |k: u32| vals[k as usize];
    let c = |k: u32| cols[k as usize];
    let pick = |better: &dyn Fn(f64, f64) -> bool, sign: &dyn Fn(usize) -> f64| {
        let mut best = kids[0];
        let mut bv = v(best) * sign(0);
        for (i, &k) in kids.iter().enumerate().skip(1) {
            let x = v(k) * sign(i);
            if better(x, bv) {
                best = k;
                bv = x;
            }
        }
        if cone <= 0.0 {
            return c(best);
        }
        // Weight each child by the coverage of its edge against the winner's.
        let (mut sum, mut wsum) = (DVec3::ZERO, 0.0);
        for (i, &k) in kids.iter().enumerate() {
            let gap = (v(k) * sign(i) - bv).abs();
            let w = disk_coverage(gap, cone);
            sum += c(k) * w;
            wsum += w;
        }
        if wsum > 0.0 { sum / wsum } else { c(best) }
    };
    match op {
        Op::Union => pick(&|x, b| x < b, &|_| 1.0),
        Op::Intersection => pick(&|x, b| x > b, &|_| 1.0),
        Op::Difference => pick(&|x, b| x > b, &|i| if i == 0 { 1.0 } else { -1.0 }),
        Op::Blend {
            r,
            mode,
            degree,
            op,
            ..
        } => {
            let mut acc = v(kids[0]);
            let mut col = c(kids[0]);
            for &k in &kids[1..] {
                let b = v(k);
                let (sa, sb) = match op {
                    BlendOp::Union => (acc, b),
                    BlendOp::Intersection => (-acc, -b),
                    BlendOp::Difference => (-acc, b),
                };
                let w = union_weight(*mode, sa, sb, *r, *degree);
                col = col * w + c(k) * (1.0 - w);
                acc = blend2(*mode, *op, acc, b, *r, *degree);
            }
            col
        }
        // Nodes that do not fold several children keep their first child's colour.
        op_leaves!() | op_unary!() | op_domain!() | Op::Displace { .. } => c(kids[0]),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blends_equal_min_far_from_the_seam() {
        for mode in [BlendMode::Polynomial, BlendMode::Pseudonorm] {
            assert_eq!(smin(mode, 2.0, 5.0, 0.5, 2.0), 2.0);
        }
        assert!((smin_exponential(2.0, 50.0, 0.5) - 2.0).abs() < 1e-12);
    }

    #[test]
    fn pseudonorm_degree_two_is_round() {
        // Inside the blend region: r − √((r − a)² + (r − b)²).
        let (a, b, r): (f64, f64, f64) = (0.1, 0.2, 0.5);
        let want = r - ((r - a).powi(2) + (r - b).powi(2)).sqrt();
        assert!((smin_pseudonorm(a, b, r, 2.0) - want).abs() < 1e-15);
    }
}
