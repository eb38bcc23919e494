//! Domain operations (Hart Appendix E): how each maps the point its child sees, and how it
//! turns the child's value into its own bound. Deformations that are Lipschitz only on a
//! cylinder or annulus (twist, taper, bend) evaluate the child at the point projected onto
//! that domain and extend the bound outside it with √(d² + g₊²), which stays a bound because
//! the domain's projection satisfies |x − s|² >= d(x)² + |π(x) − s|² for s inside it.
//! Keep in sync with `shaders/deform.wgsl`.

use super::noise::fractal_noise;
use crate::compile::Op;
use crate::compile::{op_folds, op_leaves, op_unary};
use glam::{DMat3, DVec2, DVec3};

/// Radial projection of the component orthogonal to `axis` onto radius `rho`.
#[inline]
fn clamp_radial(p: DVec3, axis: usize, rho: f64) -> (DVec3, f64) {
    let mut q = p;
    q[axis] = 0.0;
    let r = q.length();
    if r <= rho {
        return (p, 0.0);
    }
    let mut out = q * (rho / r);
    out[axis] = p[axis];
    (out, r - rho)
}

#[inline]
fn taper_scale(h: f64, start: f64, end: f64, length: f64) -> f64 {
    start + (end - start) * (h / length).clamp(0.0, 1.0)
}

/// The polar coordinates of the bend: (angle from the −y ray, distance from the centre of
/// curvature), with the bend for negative rates mirrored in y.
#[inline]
fn bend_polar(p: DVec3, k: f64) -> (f64, f64, f64) {
    let s = k.signum();
    let rc = 1.0 / k.abs();
    let v = DVec2::new(p.x, rc - s * p.y);
    (v.x.atan2(v.y), v.length(), s)
}

pub fn map_transform(p: DVec3, rot_inv: &DMat3, t: DVec3, inv_s: f64) -> DVec3 {
    *rot_inv * (p - t) * inv_s
}

pub fn map_linear(p: DVec3, inv: &DMat3) -> DVec3 {
    *inv * p
}

pub fn map_taper(p: DVec3, axis: usize, start: f64, end: f64, length: f64, rho: f64) -> DVec3 {
    let (q, _) = clamp_radial(p, axis, rho);
    let r = taper_scale(q[axis], start, end, length);
    let mut out = q / r;
    out[axis] = q[axis];
    out
}

pub fn map_twist(p: DVec3, rate: f64, rho: f64) -> DVec3 {
    let (q, _) = clamp_radial(p, 1, rho);
    let (s, c) = (-rate * q.y).sin_cos();
    DVec3::new(c * q.x + s * q.z, q.y, -s * q.x + c * q.z)
}

pub fn map_bend(p: DVec3, k: f64, r_in: f64, r_out: f64) -> DVec3 {
    if k == 0.0 {
        return p;
    }
    let (theta, rho, s) = bend_polar(p, k);
    let rho = rho.clamp(r_in, r_out);
    let rc = 1.0 / k.abs();
    DVec3::new(theta * rc, s * (rc - rho), p.z)
}

pub fn map_repeat(p: DVec3, period: DVec3, count: [u32; 3]) -> DVec3 {
    let mut q = p;
    for a in 0..3 {
        if period[a] > 0.0 {
            q[a] -= period[a] * cell_index(p[a], period[a], count[a]);
        }
    }
    q
}

pub fn map_mirror(p: DVec3, mask: [bool; 3]) -> DVec3 {
    let mut q = p;
    for a in 0..3 {
        if mask[a] {
            q[a] = q[a].abs();
        }
    }
    q
}

/// The point a domain operation's child is evaluated at.
#[inline]
pub fn map_point(op: &Op, p: DVec3) -> DVec3 {
    match op {
        Op::Transform {
            rot_inv, t, inv_s, ..
        } => map_transform(p, rot_inv, *t, *inv_s),
        Op::Translate { t } => p - *t,
        Op::Linear { inv, .. } => map_linear(p, inv),
        Op::Taper {
            axis,
            start,
            end,
            length,
            rho,
            ..
        } => map_taper(p, *axis, *start, *end, *length, *rho),
        Op::Twist { rate, rho, .. } => map_twist(p, *rate, *rho),
        Op::Bend { k, r_in, r_out, .. } => map_bend(p, *k, *r_in, *r_out),
        Op::Repeat { period, count, .. } => map_repeat(p, *period, *count),
        Op::Mirror { mask } => map_mirror(p, *mask),
        // Not domain operations: their children see their point.
        op_leaves!() | op_folds!() | op_unary!() | Op::Displace { .. } => p,
    }
}

/// Offset (in periods) of the copy nearest to `x`; copies are centred on the origin, `count`
/// of them (0 = unlimited).
#[inline]
fn cell_index(x: f64, period: f64, count: u32) -> f64 {
    if count == 0 {
        (x / period).round()
    } else {
        let half = (count as f64 - 1.0) * 0.5;
        ((x / period + half).round().clamp(0.0, count as f64 - 1.0)) - half
    }
}

/// Distance from `x` to the nearest interior face of its repetition cell along one axis.
#[inline]
fn face_distance(x: f64, period: f64, count: u32) -> f64 {
    let k = cell_index(x, period, count);
    let local = x - k * period;
    if count == 0 {
        return period * 0.5 - local.abs();
    }
    let half = (count as f64 - 1.0) * 0.5;
    let lo = if k > -half {
        period * 0.5 + local
    } else {
        f64::INFINITY
    };
    let hi = if k < half {
        period * 0.5 - local
    } else {
        f64::INFINITY
    };
    lo.min(hi)
}

/// Outside-the-domain extension of a bound `g` at distance `d` from a convex domain.
#[inline]
fn extend(d: f64, g: f64) -> f64 {
    if d > 0.0 { d.hypot(g.max(0.0)) } else { g }
}

pub fn value_taper(p: DVec3, axis: usize, rho: f64, inv_lip: f64, child: f64) -> f64 {
    extend(clamp_radial(p, axis, rho).1, child * inv_lip)
}

pub fn value_twist(p: DVec3, rho: f64, inv_lip: f64, child: f64) -> f64 {
    extend(clamp_radial(p, 1, rho).1, child * inv_lip)
}

pub fn value_bend(p: DVec3, k: f64, r_in: f64, r_out: f64, inv_lip: f64, child: f64) -> f64 {
    if k == 0.0 {
        return child;
    }
    let g = child * inv_lip;
    let (_, rho, _) = bend_polar(p, k);
    if rho > r_out {
        extend(rho - r_out, g)
    } else if rho < r_in {
        // Inside the inner circle no surface lies closer than r_in − ρ; the projected bound
        // minus the distance moved stays valid (not Lipschitz near the centre).
        let d = r_in - rho;
        d.max(g - d)
    } else {
        g
    }
}

pub fn value_repeat(p: DVec3, period: DVec3, count: [u32; 3], gap: f64, child: f64) -> f64 {
    let mut b = f64::INFINITY;
    for a in 0..3 {
        if period[a] > 0.0 {
            b = b.min(face_distance(p[a], period[a], count[a]));
        }
    }
    child.min(b + gap)
}

pub fn value_displace(p: DVec3, op: &Op, child: f64) -> f64 {
    let Op::Displace {
        amp,
        freq,
        octaves,
        beta,
        lattice,
        inv_lip,
    } = op
    else {
        return child;
    };
    (child + amp * fractal_noise(lattice, p * *freq, *octaves, *beta)) * inv_lip
}

/// The value of a domain operation or displacement given its child's value.
#[inline]
pub fn value(op: &Op, p: DVec3, child: f64) -> f64 {
    match op {
        Op::Transform { s, .. } => child * s,
        Op::Linear { inv_lip, .. } => child * inv_lip,
        Op::Taper {
            axis, rho, inv_lip, ..
        } => value_taper(p, *axis, *rho, *inv_lip, child),
        Op::Twist { rho, inv_lip, .. } => value_twist(p, *rho, *inv_lip, child),
        Op::Bend {
            k,
            r_in,
            r_out,
            inv_lip,
        } => value_bend(p, *k, *r_in, *r_out, *inv_lip, child),
        Op::Repeat {
            period,
            count,
            gap: Some(gap),
        } => value_repeat(p, *period, *count, *gap, child),
        Op::Displace { .. } => value_displace(p, op, child),
        // A repeat that cannot prove a gap, and nodes that are not domain operations.
        op_leaves!()
        | op_folds!()
        | op_unary!()
        | Op::Repeat { gap: None, .. }
        | Op::Mirror { .. }
        | Op::Translate { .. } => child,
    }
}
