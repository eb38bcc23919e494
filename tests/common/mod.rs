//! Closed-form ray intersections for tests: quadrics and slabs, the torus by bracketing the
//! roots of its quartic, CSG by interval arithmetic along the ray.
#![allow(dead_code)]

use glam::{DMat3, DVec3};
use zeno::linalg::euler_xyz_deg;

/// Intervals of t (sorted, disjoint) where the ray o + t d is inside the solid.
pub type Spans = Vec<(f64, f64)>;

pub enum Shape {
    Sphere(f64),
    Box(DVec3),
    /// Half-space x·n <= offset (n unit).
    Plane(DVec3, f64),
    Cylinder(f64, f64),
    Capsule(DVec3, DVec3, f64),
    Torus(f64, f64),
    Union(Vec<Shape>),
    Inter(Vec<Shape>),
    Diff(Vec<Shape>),
    /// child placed at translate + R (scale p).
    Xform(DVec3, DMat3, f64, Box<Shape>),
}

fn quadratic(a: f64, b: f64, c: f64) -> Option<(f64, f64)> {
    let disc = b * b - 4.0 * a * c;
    if disc < 0.0 || a == 0.0 {
        return None;
    }
    let s = disc.sqrt();
    let q = -0.5 * (b + b.signum() * s);
    let (t0, t1) = (q / a, c / q);
    Some((t0.min(t1), t0.max(t1)))
}

fn slab(o: f64, d: f64, lo: f64, hi: f64) -> Option<(f64, f64)> {
    if d == 0.0 {
        return (o >= lo && o <= hi).then_some((f64::NEG_INFINITY, f64::INFINITY));
    }
    let (a, b) = ((lo - o) / d, (hi - o) / d);
    Some((a.min(b), a.max(b)))
}

fn intersect(a: &Spans, b: &Spans) -> Spans {
    let mut out = Vec::new();
    for &(a0, a1) in a {
        for &(b0, b1) in b {
            let (s, e) = (a0.max(b0), a1.min(b1));
            if s < e {
                out.push((s, e));
            }
        }
    }
    out.sort_by(|x, y| x.0.total_cmp(&y.0));
    out
}

fn union(mut all: Spans) -> Spans {
    all.sort_by(|x, y| x.0.total_cmp(&y.0));
    let mut out: Spans = Vec::new();
    for (s, e) in all {
        match out.last_mut() {
            Some(last) if s <= last.1 => last.1 = last.1.max(e),
            _ => out.push((s, e)),
        }
    }
    out
}

fn complement(a: &Spans) -> Spans {
    let mut out = Vec::new();
    let mut start = f64::NEG_INFINITY;
    for &(s, e) in a {
        if s > start {
            out.push((start, s));
        }
        start = e;
    }
    if start < f64::INFINITY {
        out.push((start, f64::INFINITY));
    }
    out
}

pub fn spans(shape: &Shape, o: DVec3, d: DVec3) -> Spans {
    match shape {
        Shape::Sphere(r) => quadratic(d.dot(d), 2.0 * o.dot(d), o.dot(o) - r * r)
            .into_iter()
            .collect(),
        Shape::Box(h) => {
            let mut s = (f64::NEG_INFINITY, f64::INFINITY);
            for a in 0..3 {
                match slab(o[a], d[a], -h[a], h[a]) {
                    Some((t0, t1)) => s = (s.0.max(t0), s.1.min(t1)),
                    None => return vec![],
                }
            }
            if s.0 < s.1 { vec![s] } else { vec![] }
        }
        Shape::Plane(n, off) => {
            let (on, dn) = (o.dot(*n), d.dot(*n));
            if dn == 0.0 {
                return if on <= *off {
                    vec![(f64::NEG_INFINITY, f64::INFINITY)]
                } else {
                    vec![]
                };
            }
            let t = (off - on) / dn;
            if dn > 0.0 {
                vec![(f64::NEG_INFINITY, t)]
            } else {
                vec![(t, f64::INFINITY)]
            }
        }
        Shape::Cylinder(r, hh) => {
            let a = d.x * d.x + d.z * d.z;
            let b = 2.0 * (o.x * d.x + o.z * d.z);
            let c = o.x * o.x + o.z * o.z - r * r;
            let radial = if a == 0.0 {
                (c <= 0.0).then_some((f64::NEG_INFINITY, f64::INFINITY))
            } else {
                quadratic(a, b, c)
            };
            match (radial, slab(o.y, d.y, -hh, *hh)) {
                (Some(x), Some(y)) => intersect(&vec![x], &vec![y]),
                _ => vec![],
            }
        }
        Shape::Capsule(a, b, r) => {
            // The union of two balls and the finite cylinder between them, in a frame whose y
            // axis runs from a to b.
            let axis = (*b - *a).normalize();
            let len = (*b - *a).length();
            let frame = DMat3::from_cols(axis.any_orthonormal_vector(), axis, DVec3::ZERO);
            let frame = DMat3::from_cols(frame.x_axis, axis, frame.x_axis.cross(axis));
            let mid = (*a + *b) * 0.5;
            let cyl = Shape::Xform(mid, frame, 1.0, Box::new(Shape::Cylinder(*r, len * 0.5)));
            let ball =
                |c: DVec3| Shape::Xform(c, DMat3::IDENTITY, 1.0, Box::new(Shape::Sphere(*r)));
            spans(&Shape::Union(vec![cyl, ball(*a), ball(*b)]), o, d)
        }
        Shape::Torus(big, small) => torus_spans(o, d, *big, *small),
        Shape::Union(c) => union(c.iter().flat_map(|s| spans(s, o, d)).collect()),
        Shape::Inter(c) => c
            .iter()
            .map(|s| spans(s, o, d))
            .reduce(|a, b| intersect(&a, &b))
            .unwrap_or_default(),
        Shape::Diff(c) => {
            let rest = union(c[1..].iter().flat_map(|s| spans(s, o, d)).collect());
            intersect(&spans(&c[0], o, d), &complement(&rest))
        }
        Shape::Xform(t, rot, s, child) => {
            // o + t d maps to local o' + t d' with the same t.
            let inv = rot.transpose();
            spans(child, inv * (o - *t) / *s, inv * d / *s)
        }
    }
}

/// The torus (x² + y² + z² + R² − r²)² − 4R²(x² + z²) <= 0 along the ray: its quartic's sign
/// changes, bracketed on a fine grid inside the bounding sphere and bisected to 1e-13.
fn torus_spans(o: DVec3, d: DVec3, big: f64, small: f64) -> Spans {
    let f = |t: f64| {
        let p = o + d * t;
        let k = p.length_squared() + big * big - small * small;
        k * k - 4.0 * big * big * (p.x * p.x + p.z * p.z)
    };
    let Some((t0, t1)) = quadratic(d.dot(d), 2.0 * o.dot(d), o.dot(o) - (big + small).powi(2))
    else {
        return vec![];
    };
    let n = 3_000;
    let mut roots = Vec::new();
    let mut prev = f(t0);
    for i in 1..=n {
        let t = t0 + (t1 - t0) * i as f64 / n as f64;
        let v = f(t);
        if (v <= 0.0) != (prev <= 0.0) {
            let (mut lo, mut hi) = (t - (t1 - t0) / n as f64, t);
            for _ in 0..200 {
                let mid = 0.5 * (lo + hi);
                if (f(mid) <= 0.0) == (prev <= 0.0) {
                    lo = mid;
                } else {
                    hi = mid;
                }
                if hi - lo < 1e-13 {
                    break;
                }
            }
            roots.push(0.5 * (lo + hi));
        }
        prev = v;
    }
    roots
        .chunks(2)
        .filter(|c| c.len() == 2)
        .map(|c| (c[0], c[1]))
        .collect()
}

pub fn first_hit(shape: &Shape, o: DVec3, d: DVec3, max_t: f64) -> Option<f64> {
    spans(shape, o, d)
        .into_iter()
        .find(|&(_, e)| e > 0.0)
        .map(|(s, _)| s.max(0.0))
        .filter(|&t| t <= max_t)
}

pub fn xf(t: [f64; 3], r: [f64; 3], s: f64, child: Shape) -> Shape {
    Shape::Xform(
        DVec3::from(t),
        euler_xyz_deg(DVec3::from(r)),
        s,
        Box::new(child),
    )
}

/// A ground plane under a level camera with a wide view, so that the yonder sphere's circle
/// on it curves across the rows (a stepped edge where it is cut hard). Lit from straight
/// above: the plane's shading is one colour (ambient + diffuse; the highlight's
/// (n · h)^48 is below 1e-7 at these angles) and nothing casts a shadow on it.
pub fn horizon_scene() -> zeno::scene::Scene {
    let doc = r#"{"format": "zeno-scene", "version": 1,
        "camera": {"eye": [0, 1, 0], "target": [0, 1, -10], "up": [0, 1, 0], "fov_y": 60},
        "background": [0.05, 0.06, 0.08],
        "lights": [{"type": "directional", "direction": [0, -1, 0]}],
        "render": {"max_distance": 40},
        "root": {"type": "plane", "normal": [0, 1, 0], "offset": 0, "color": [0.8, 0.8, 0.8]}}"#;
    zeno::scene::from_json_str(doc, "horizon test").unwrap()
}

/// The largest mean absolute difference, over the columns, between neighbouring rows that
/// both lie below the true horizon (the camera is level, so: the lower half), per channel.
#[allow(clippy::needless_range_loop)] // the channel indexes two rows' pixels
pub fn worst_row_step(color: &[[f32; 3]], w: usize, h: usize) -> f64 {
    let mut worst: f64 = 0.0;
    for j in h / 2 + 1..h - 1 {
        for ch in 0..3 {
            let sum: f64 = (0..w)
                .map(|i| (color[j * w + i][ch] - color[(j + 1) * w + i][ch]).abs() as f64)
                .sum();
            worst = worst.max(sum / w as f64);
        }
    }
    worst
}
