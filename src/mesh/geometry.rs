//! Geometry of triangles the mesher's passes share: normals, shape quality, whether two
//! triangles overlap, the degree a triangle faces as the surface does, and the point
//! tangent planes agree on (a QEF).

use crate::eval::{Evaluator, gradient};
use crate::linalg::symmetric_eigen;
use glam::DVec3;

/// Eigenvalues of the QEF below this share of the largest are dropped (Ju et al. 2002).
const TRUNCATE: f64 = 0.1;

/// The cosine between triangle `t`'s normal and the scene's gradient at its centre
/// (central differences of spacing `h`); `None` for a triangle of area below 1e-9 side²
/// (`side`: the grid's cell), whose normal means nothing.
pub fn facing(ev: &mut Evaluator, t: [DVec3; 3], h: f64, side: f64) -> Option<f64> {
    let n = raw_normal(t);
    if n.length() <= 1e-9 * side * side {
        return None;
    }
    let g = gradient(ev, (t[0] + t[1] + t[2]) / 3.0, h).normalize_or_zero();
    Some(n.normalize().dot(g))
}

/// The share of the mesh's area whose normal is more than `degrees` off the scene's
/// gradient at its triangle's centre (spacing `h`): how far a mesh is from being as sharp
/// as its surface (tests and the Fidget bench measure it).
pub fn area_off_normal(
    ev: &mut Evaluator,
    (vertices, triangles): (&[DVec3], &[[u32; 3]]),
    degrees: f64,
    h: f64,
) -> f64 {
    let (mut total, mut off) = (0.0, 0.0);
    for t in triangles {
        let p = t.map(|i| vertices[i as usize]);
        let n = raw_normal(p);
        let g = gradient(ev, (p[0] + p[1] + p[2]) / 3.0, h).normalize_or_zero();
        total += 0.5 * n.length();
        if n.normalize_or_zero().dot(g) < degrees.to_radians().cos() {
            off += 0.5 * n.length();
        }
    }
    off / total.max(f64::MIN_POSITIVE)
}

/// 4√3 A / Σ l²: 1 for an equilateral triangle, 0 for a degenerate one.
pub fn quality(t: [DVec3; 3]) -> f64 {
    let sum_l2: f64 = (0..3)
        .map(|k| (t[k] - t[(k + 1) % 3]).length_squared())
        .sum();
    let a2 = raw_normal(t).length();
    if sum_l2 > 0.0 {
        2.0 * 3f64.sqrt() * a2 / sum_l2
    } else {
        0.0
    }
}

/// The point whose distances to the tangent planes (`points[i]`, `normals[i]`) have the
/// least sum of squares, in the span of the eigenvectors that are not small, from the
/// points' mean (so a flat patch gives a point on its plane near the mean, a crease a point
/// on the crease line), and the crease's direction where exactly one was dropped.
pub fn qef(points: &[DVec3], normals: &[DVec3]) -> Option<(DVec3, Option<DVec3>)> {
    let m = points.iter().sum::<DVec3>() / points.len() as f64;
    qef_about(points, normals, m)
}

/// As `qef`, from `m` instead of the points' mean: along a crease or on a plane, the point
/// nearest `m`.
pub fn qef_about(points: &[DVec3], normals: &[DVec3], m: DVec3) -> Option<(DVec3, Option<DVec3>)> {
    let mut a = [[0.0; 3]; 3];
    let mut b = DVec3::ZERO;
    for (p, n) in points.iter().zip(normals) {
        for (i, row) in a.iter_mut().enumerate() {
            for (j, x) in row.iter_mut().enumerate() {
                *x += n[i] * n[j];
            }
        }
        b += *n * n.dot(*p - m);
    }
    let (values, vectors) = symmetric_eigen(a);
    let top = values.iter().fold(0.0f64, |x, &y| x.max(y));
    if top.is_nan() || top <= 0.0 {
        return None;
    }
    let mut x = m;
    let mut dropped = Vec::new();
    for k in 0..3 {
        if values[k] > TRUNCATE * top {
            x += vectors[k] * (vectors[k].dot(b) / values[k]);
        } else {
            dropped.push(vectors[k]);
        }
    }
    let along = (dropped.len() == 1).then(|| dropped[0]);
    x.is_finite().then_some((x, along))
}

/// The triangle's normal times twice its area.
pub fn raw_normal(t: [DVec3; 3]) -> DVec3 {
    (t[1] - t[0]).cross(t[2] - t[0])
}

/// Whether two triangles meet anywhere but in the corners and edges they share: each is
/// shrunk towards its centre by a millionth of its size, so that what they share no longer
/// touches, and tested for a separating axis (the two normals, the nine cross products of
/// edges, and each triangle's in-plane edge normals for triangles in one plane).
pub fn overlap(s: [DVec3; 3], t: [DVec3; 3]) -> bool {
    let shrink = |t: [DVec3; 3]| {
        let c = (t[0] + t[1] + t[2]) / 3.0;
        t.map(|p| c + (p - c) * (1.0 - 1e-6))
    };
    let (s, t) = (shrink(s), shrink(t));
    let (lo_s, hi_s) = (s[0].min(s[1]).min(s[2]), s[0].max(s[1]).max(s[2]));
    let (lo_t, hi_t) = (t[0].min(t[1]).min(t[2]), t[0].max(t[1]).max(t[2]));
    if (lo_s.cmpgt(hi_t) | lo_t.cmpgt(hi_s)).any() {
        return false;
    }
    let es = [s[1] - s[0], s[2] - s[1], s[0] - s[2]];
    let et = [t[1] - t[0], t[2] - t[1], t[0] - t[2]];
    let (ns, nt) = (es[0].cross(es[1]), et[0].cross(et[1]));
    let mut axes = vec![ns, nt];
    for a in es {
        for b in et {
            axes.push(a.cross(b));
        }
    }
    // In-plane axes too, which separate triangles lying in one plane.
    axes.extend(es.map(|e| ns.cross(e)));
    axes.extend(et.map(|e| nt.cross(e)));
    let scale = (hi_s - lo_s).max(hi_t - lo_t).max_element();
    !axes.iter().any(|&axis| {
        if axis.length_squared() <= 1e-24 * scale.powi(4) {
            return false;
        }
        let (mut a0, mut a1) = (f64::INFINITY, f64::NEG_INFINITY);
        let (mut b0, mut b1) = (f64::INFINITY, f64::NEG_INFINITY);
        for p in s {
            let d = axis.dot(p);
            (a0, a1) = (a0.min(d), a1.max(d));
        }
        for p in t {
            let d = axis.dot(p);
            (b0, b1) = (b0.min(d), b1.max(d));
        }
        // Separated by more than rounding: triangles folded onto each other lie in one
        // plane only to within it, which must not separate them along their normal.
        let gap = 1e-10 * axis.length() * scale;
        a1 + gap < b0 || b1 + gap < a0
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn triangles_folded_onto_each_other_overlap() {
        // Two triangles on an edge, one folded back over the other: they lie in one plane
        // only to within rounding (an adaptive mesh's split at a corner made these).
        let p = |x: f64, y: f64, z: f64| DVec3::new(x, y, z);
        let (a, b) = (
            p(0.3997418096036726, -0.10097701653502877, 0.4),
            p(
                0.40914751377919034,
                -0.10000000000000002,
                0.3928065192908665,
            ),
        );
        let t = [p(0.3673180110233524, -0.10097701653502877, 0.4), a, b];
        let u = [
            a,
            p(0.3997418096036726, -0.10000000000000002, 0.3928065192908665),
            b,
        ];
        assert!(raw_normal(t).normalize().dot(raw_normal(u).normalize()) < -0.999);
        assert!(overlap(t, u));
        // Unfolded (the third corner mirrored across the edge), they only share the edge.
        let m = a + b - u[1];
        assert!(!overlap(t, [a, b, m]));
    }

    #[test]
    fn the_qef_finds_a_crease_and_a_corner() {
        // Two faces of the unit cube meeting along the edge x = 1, y = 1.
        let pts = [
            DVec3::new(1.0, 0.7, 0.2),
            DVec3::new(1.0, 0.9, 0.6),
            DVec3::new(0.8, 1.0, 0.3),
            DVec3::new(0.6, 1.0, 0.5),
        ];
        let ns = [DVec3::X, DVec3::X, DVec3::Y, DVec3::Y];
        let (x, along) = qef(&pts, &ns).unwrap();
        assert!(
            (x.x - 1.0).abs() < 1e-12 && (x.y - 1.0).abs() < 1e-12,
            "{x}"
        );
        assert!(
            (x.z - 0.4).abs() < 1e-12,
            "{x}: along the crease at the mean"
        );
        assert!(along.unwrap().cross(DVec3::Z).length() < 1e-12);
        let pts = [pts[0], pts[2], DVec3::new(0.9, 0.8, 1.0)];
        let (x, along) = qef(&pts, &[DVec3::X, DVec3::Y, DVec3::Z]).unwrap();
        assert!((x - DVec3::ONE).length() < 1e-12 && along.is_none(), "{x}");
    }

    #[test]
    fn overlap_finds_crossings_but_not_shared_corners_or_edges() {
        let p = |x: f64, y: f64, z: f64| DVec3::new(x, y, z);
        let a = [p(0.0, 0.0, 0.0), p(1.0, 0.0, 0.0), p(0.0, 1.0, 0.0)];
        // Pierced through its inside.
        assert!(overlap(
            a,
            [p(0.2, 0.2, -1.0), p(0.3, 0.3, 1.0), p(0.5, 0.1, 1.0)]
        ));
        // Sharing an edge, folded up; sharing a corner; far away.
        assert!(!overlap(
            a,
            [p(1.0, 0.0, 0.0), p(0.0, 1.0, 0.0), p(0.5, 0.5, 1.0)]
        ));
        assert!(!overlap(
            a,
            [p(1.0, 0.0, 0.0), p(2.0, 0.0, 0.0), p(1.5, 1.0, 0.0)]
        ));
        assert!(!overlap(
            a,
            [p(5.0, 5.0, 5.0), p(6.0, 5.0, 5.0), p(5.0, 6.0, 5.0)]
        ));
        // Sharing an edge, folded back onto it: they overlap in a strip; in one plane on
        // either side of it, they do not.
        assert!(overlap(
            a,
            [p(1.0, 0.0, 0.0), p(0.0, 1.0, 0.0), p(0.2, 0.2, 0.0)]
        ));
        assert!(!overlap(
            a,
            [p(1.0, 0.0, 0.0), p(0.0, 1.0, 0.0), p(1.0, 1.0, 0.0)]
        ));
    }
}
