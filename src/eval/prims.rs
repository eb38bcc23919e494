//! Signed distances of the primitives in their canonical pose (Hart Appendix A-D).
//! Each function is the CPU twin of the WGSL function of the same name in `shaders/`;
//! keep in sync with `shaders/prims.wgsl`.

use glam::{DVec2, DVec3};

/// Hart Eq. 21, scaled: exact.
#[inline]
pub fn sd_sphere(p: DVec3, r: f64) -> f64 {
    p.length() - r
}

/// Hart Eq. 20: exact; `n` has unit length.
#[inline]
pub fn sd_plane(p: DVec3, n: DVec3, offset: f64) -> f64 {
    p.dot(n) - offset
}

/// Axis-aligned box of half extents `h` whose edges are rounded by `r` (outer size stays `h`).
#[inline]
pub fn sd_box(p: DVec3, h: DVec3, r: f64) -> f64 {
    let q = p.abs() - h + DVec3::splat(r);
    q.max(DVec3::ZERO).length() + q.max_element().min(0.0) - r
}

/// Infinite cylinder about y (Hart Eq. 22).
#[inline]
pub fn sd_cylinder_inf(p: DVec3, r: f64) -> f64 {
    DVec2::new(p.x, p.z).length() - r
}

/// Capped cylinder about y: exact.
#[inline]
pub fn sd_cylinder(p: DVec3, r: f64, hh: f64) -> f64 {
    let d = DVec2::new(DVec2::new(p.x, p.z).length() - r, p.y.abs() - hh);
    d.x.max(d.y).min(0.0) + d.max(DVec2::ZERO).length()
}

/// Infinite double cone about y with half-angle θ (Hart Eq. 23): exact.
#[inline]
pub fn sd_cone_inf(p: DVec3, sin_a: f64, cos_a: f64) -> f64 {
    DVec2::new(p.x, p.z).length() * cos_a - p.y.abs() * sin_a
}

/// Distance from `p` to the segment `a`-`b` in 2D.
#[inline]
fn seg2(p: DVec2, a: DVec2, b: DVec2) -> f64 {
    let ab = b - a;
    let t = ((p - a).dot(ab) / ab.length_squared()).clamp(0.0, 1.0);
    (p - a - ab * t).length()
}

/// Capped cone: apex at the origin, opening towards -y down to `-height`, base radius
/// `height * tan(angle)`. Exact: the 2D distance in the (radius, y) half plane to the
/// triangle's slanted side and base, signed by containment.
#[inline]
pub fn sd_cone(p: DVec3, tan_a: f64, height: f64) -> f64 {
    let q = DVec2::new(DVec2::new(p.x, p.z).length(), p.y);
    let rim = DVec2::new(height * tan_a, -height);
    let d = seg2(q, DVec2::ZERO, rim).min(seg2(q, DVec2::new(0.0, -height), rim));
    let inside = q.y <= 0.0 && q.y >= -height && q.x <= -q.y * tan_a;
    if inside { -d } else { d }
}

/// Torus in the xz plane (Hart Eq. 24 with y as the axis): exact.
#[inline]
pub fn sd_torus(p: DVec3, major: f64, minor: f64) -> f64 {
    DVec2::new(DVec2::new(p.x, p.z).length() - major, p.y).length() - minor
}

/// Capsule: distance to the segment `a`-`b` minus the radius. Exact.
#[inline]
pub fn sd_capsule(p: DVec3, a: DVec3, b: DVec3, r: f64) -> f64 {
    let ab = b - a;
    let l2 = ab.length_squared();
    let t = if l2 > 0.0 {
        ((p - a).dot(ab) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p - a - ab * t).length() - r
}

/// Hexagonal prism with axis y: flat sides facing ±z at distance `apothem` from the axis,
/// corners on ±x, caps at y = ±hh. Exact: the hexagon's mirror symmetries (|x|, |z|, and
/// the line at 60° with normal k) fold every point of the (x, z) plane into the sector
/// between 60° and 90°, where the nearest point of the outline lies on the side z = apothem
/// (|x| <= apothem / √3) and, inside, that side is also the nearest (its projection is the
/// largest); the 2-D distance and the caps' combine as for a box.
#[inline]
pub fn sd_hex_prism(p: DVec3, apothem: f64, hh: f64) -> f64 {
    let k = glam::DVec2::new(-0.5 * 3f64.sqrt(), 0.5);
    let mut q = glam::DVec2::new(p.x.abs(), p.z.abs());
    q -= 2.0 * k.dot(q).min(0.0) * k;
    let half_side = apothem / 3f64.sqrt();
    let side = glam::DVec2::new(q.x.clamp(-half_side, half_side), apothem);
    let d_side = (q - side).length() * if q.y >= apothem { 1.0 } else { -1.0 };
    let d_cap = p.y.abs() - hh;
    d_side.max(d_cap).min(0.0) + glam::DVec2::new(d_side.max(0.0), d_cap.max(0.0)).length()
}

/// Ellipsoid as the unit sphere under a non-uniform scale (Hart Appendix E): the scaled
/// distance `(|p / radii| - 1)` has Lipschitz constant `1 / min(radii)`, so multiplying by the
/// smallest radius gives a bound: `scale` is that radius (over the gradient bound).
#[inline]
pub fn sd_ellipsoid(p: DVec3, inv_radii: DVec3, scale: f64) -> f64 {
    ((p * inv_radii).length() - 1.0) * scale
}

/// The pq-norm of Hart Eq. 27 with y as the axis: `||(||(x, z)||_p, y)||_q`.
#[inline]
pub fn pq_norm(u: DVec3, p: f64, q: f64) -> f64 {
    let a = u.x.abs();
    let b = u.z.abs();
    let c = u.y.abs();
    let inner = lp2(a, b, p);
    lp2(inner, c, q)
}

/// `(a^p + b^p)^(1/p)` for a, b >= 0, scaled to avoid overflow and underflow.
#[inline]
fn lp2(a: f64, b: f64, p: f64) -> f64 {
    let m = a.max(b);
    if m == 0.0 {
        return 0.0;
    }
    if p == 2.0 {
        return a.hypot(b);
    }
    let (x, y) = (a / m, b / m);
    m * (x.powf(p) + y.powf(p)).powf(1.0 / p)
}

/// Superquadric: the pq-norm distance `pq_norm(p / radii) - 1` times `scale`, which converts
/// it to a Euclidean bound (Hart Eq. 28 generalised, see `compile`).
#[inline]
pub fn sd_superquadric(p: DVec3, inv_radii: DVec3, e1: f64, e2: f64, scale: f64) -> f64 {
    (pq_norm(p * inv_radii, e1, e2) - 1.0) * scale
}

/// Soft-object falloffs C(r) and their Lipschitz constants per unit radius.
#[inline]
pub fn falloff_cubic(r: f64, big_r: f64) -> f64 {
    if r >= big_r {
        return 0.0;
    }
    let s = r / big_r;
    2.0 * s * s * s - 3.0 * s * s + 1.0
}

#[inline]
pub fn falloff_wyvill(r2: f64, big_r2: f64) -> f64 {
    if r2 >= big_r2 {
        return 0.0;
    }
    let s = 1.0 - r2 / big_r2;
    s * s * s
}

pub use crate::basis::{CUBIC_LIP_TIMES_R, WYVILL_LIP_TIMES_R};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wyvill_constant_is_the_maximum_slope() {
        let want = 96.0 / (25.0 * 5f64.sqrt());
        assert!((WYVILL_LIP_TIMES_R - want).abs() < 1e-15);
        let mut best: f64 = 0.0;
        for i in 0..=100_000 {
            let s = i as f64 / 100_000.0;
            best = best.max(6.0 * s * (1.0 - s * s).powi(2));
        }
        assert!(best <= want * (1.0 + 1e-12) && best > want * (1.0 - 1e-6));
    }

    #[test]
    fn pq_norm_is_euclidean_for_two() {
        let u = DVec3::new(0.3, -1.2, 2.0);
        assert!((pq_norm(u, 2.0, 2.0) - u.length()).abs() < 1e-14);
    }
}
