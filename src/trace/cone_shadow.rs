//! Antialiased hard shadows under cone tracing (Hart Sect. 3): the shadow rays of a
//! pixel's footprint toward a light, and the part of the footprint occluders cover, which
//! the plain shadow ray's yes-or-no cannot tell (it leaves shadow edges jagged).

use super::golden::golden_min;
use crate::eval::blend::disk_coverage;
use crate::eval::{Evaluator, gradient};
use glam::DVec3;

/// The shadow rays of a pixel's footprint toward a hard light (cone antialiasing, Hart
/// Sect. 3): the pixel's square at the hit (perpendicular to the view ray), carried along
/// the view ray onto the receiving surface's tangent plane and from there along the light's
/// direction; kept for a directional light, narrowing to the point of a point light.
#[derive(Copy, Clone, Debug)]
pub struct Bundle {
    /// The pixel cone's radius at the hit.
    pub radius: f64,
    /// The pixel's half sides at the hit (the camera's right and up, scaled), perpendicular
    /// to the view ray.
    pub half_sides: [DVec3; 2],
    /// The receiving surface's normal, facing the eye.
    pub normal: DVec3,
    /// The primary ray's direction.
    pub view: DVec3,
    pub point: bool,
    /// The step of the central differences that find an occluder's edge direction.
    pub h: f64,
}

impl Bundle {
    /// The part of the pixel an occluder's shadow covers, seen at `q` on a shadow ray (light
    /// direction `l`) where the occluder's value is `f`, with the bundle shrunk by `scale`
    /// (toward a point light). To first order the occluder's edge is a
    /// line across the plane perpendicular to l at distance f / |∇f⊥| from the ray, with
    /// normal m = ∇f⊥ / |∇f⊥|. The pixel's square maps onto that plane by x ↦ x − v (x · n) /
    /// (v · n) (along the view ray onto the surface), then along l, a linear map; a half
    /// side e lands at extent e · w along m, with w = m − n (m · v) / (v · n). So the shadow
    /// covers what the pulled-back line cuts off the square (`square_cover`): the box filter
    /// that the supersampled reference integrates, where a disk of the pixel's area (Eq. 19)
    /// would blur a straight edge by up to 3 % of its contrast.
    fn covered(&self, ev: &mut Evaluator, q: DVec3, l: DVec3, f: f64, scale: f64) -> f64 {
        let g = gradient(ev, q, self.h);
        let perp = g - l * g.dot(l);
        let len = perp.length();
        if !(len.is_finite() && len > 1e-3) {
            return disk_coverage(f, self.radius * scale);
        }
        let m = perp / len;
        // The eye-facing normal makes v · n < 0; grazing views stretch the footprint, by at
        // most 8 here.
        let vn = self.view.dot(self.normal).min(-0.125);
        let w = m - self.normal * (m.dot(self.view) / vn);
        let [e1, e2] = self.half_sides;
        square_cover(f / len, w.dot(e1).abs() * scale, w.dot(e2).abs() * scale)
    }
}

/// The fraction of the square {a x + b y : x, y ∈ [−1, 1]} lying below −`dist` (the part a
/// half-plane at signed distance `dist` from the centre covers, in coordinates where the
/// square's half sides reach `a` and `b` along the half-plane's normal): the distribution
/// function of the sum of two uniform variables, a trapezoid's integral.
pub fn square_cover(dist: f64, a: f64, b: f64) -> f64 {
    let (p, q) = (a.max(b), a.min(b));
    let z = -dist;
    if p <= 1e-300 {
        return f64::from(u8::from(z >= 0.0));
    }
    let c = if z <= -(p + q) {
        0.0
    } else if z >= p + q {
        1.0
    } else if z <= q - p {
        (z + p + q).powi(2) / (8.0 * p * q)
    } else if z <= p - q {
        (z + p) / (2.0 * p)
    } else {
        1.0 - (p + q - z).powi(2) / (8.0 * p * q)
    };
    c.clamp(0.0, 1.0)
}

/// A sample of f along a shadow ray: (s, f).
type Sample = (f64, f64);

/// Visibility of a hard light over a pixel's footprint, in [0, 1]: the part of the
/// footprint no occluder's shadow covers (`Bundle::covered`), as the primary cone estimates
/// silhouettes. Where the centre ray passes free, its closest near miss (smallest d / ρ
/// among the local minima of f along it) decides; where it is blocked, the occluder's
/// deepest value along it (walked as the primary cone's probe) does. Only local minima
/// count, because that is where an occluder's silhouette runs past the ray (∇f ⊥ l there,
/// as the line model of `covered` needs); the surface being lit rises monotonically from
/// the ray's start, so it never counts as its own occluder. Without occluders near the ray
/// it is exactly 1, as the plain shadow ray says.
pub fn cone_shadow(
    ev: &mut Evaluator,
    (origin, dir, max_t): (DVec3, DVec3, f64),
    eps: f64,
    b: Bundle,
    max_steps: u32,
) -> f64 {
    // How far beyond ρ the footprint reaches: its half diagonal (√(π / 2) ρ), stretched by
    // grazing views as in `Bundle::covered`.
    let reach = (std::f64::consts::PI / 2.0).sqrt() / -b.view.dot(b.normal).min(-0.125);
    // The bundle's radius at s: kept toward a directional light, narrowing to a point light.
    let radius = |s: f64| {
        if b.point {
            b.radius * (1.0 - s / max_t).max(0.0)
        } else {
            b.radius
        }
    };
    let mut s = 0.0;
    // The two samples before this one, (s, f), and the closest near miss so far:
    // (f / ρ, the bracket around it, its sample).
    let (mut older, mut last): (Option<Sample>, Option<Sample>) = (None, None);
    let mut closest: Option<(f64, (f64, f64), Sample)> = None;
    for _ in 0..max_steps {
        let q = origin + dir * s;
        let rho = radius(s);
        let mut d = ev.eval(q);
        if d < rho * reach || d < eps {
            // Near misses and blocks are measured on the scene itself, not on an
            // acceleration's lower bound (see `Evaluator::eval_scene`).
            d = ev.eval_scene(q);
        }
        if !d.is_finite() {
            return 0.0;
        }
        if d < eps {
            if rho <= 0.0 {
                return 0.0;
            }
            // Walk into the occluder: steps of at least ρ / 4 bracket its deepest value
            // (f is convex along a chord through a convex solid), which golden-section steps
            // then find.
            let (mut q, mut before) = (s, s);
            let (mut deepest, mut at, mut bracket) = (d, s, (s, s));
            for _ in 0..64 {
                let f = ev.eval_scene(origin + dir * q);
                let next = q + (-f).max(0.25 * rho.max(eps));
                if f < deepest {
                    (deepest, at, bracket) = (f, q, (before, next));
                }
                if deepest <= -rho * reach || (f > eps && q > s) || q >= max_t {
                    break;
                }
                (before, q) = (q, next);
            }
            if deepest > -rho * reach {
                (at, deepest) = valley(ev, (origin, dir), bracket, (at, deepest));
            }
            let cover = b.covered(ev, origin + dir * at, dir, deepest, rho / b.radius);
            return (1.0 - cover).clamp(0.0, 1.0);
        }
        if let (Some((s0, f0)), Some((s1, f1))) = (older, last) {
            // The last sample is a local minimum within the footprint's reach.
            let r1 = radius(s1);
            if f1 <= f0 && f1 < d && f1 < r1 * reach && closest.is_none_or(|c| f1 / r1 < c.0) {
                closest = Some((f1 / r1, (s0, s), (s1, f1)));
            }
        }
        (older, last) = (last, Some((s, d)));
        s += d;
        if s >= max_t {
            break;
        }
    }
    let Some((_, bracket, sample)) = closest else {
        return 1.0;
    };
    let (s, d) = valley(ev, (origin, dir), bracket, sample);
    let scale = radius(s) / b.radius;
    (1.0 - b.covered(ev, origin + dir * s, dir, d, scale)).clamp(0.0, 1.0)
}

/// The smallest value of f along the ray between `lo` and `hi`, around the sample `best`
/// (s, f(s)) taken there: sphere tracing samples a near miss every f, so its closest
/// sample can lie well above the closest approach, which decides the cover.
fn valley(
    ev: &mut Evaluator,
    (o, dir): (DVec3, DVec3),
    bracket: (f64, f64),
    best: (f64, f64),
) -> (f64, f64) {
    golden_min(|s| ev.eval_scene(o + dir * s), bracket, best)
}

#[cfg(test)]
mod tests {
    use super::square_cover;

    /// The closed form against counting a fine lattice of the square's points: the lattice's
    /// error is below its spacing times the boundary it crosses (2 / n of the area).
    #[test]
    fn square_cover_is_the_area_the_half_plane_cuts_off() {
        let n = 400;
        for (a, b) in [(1.0, 0.0), (0.7, 0.3), (0.5, 0.5), (2.0, 0.1)] {
            for k in -14..=14 {
                let dist = f64::from(k) * 0.1;
                let below = (0..n * n)
                    .filter(|i| {
                        let x = -1.0 + (2.0 * f64::from(i % n) + 1.0) / f64::from(n);
                        let y = -1.0 + (2.0 * f64::from(i / n) + 1.0) / f64::from(n);
                        a * x + b * y < -dist
                    })
                    .count();
                let counted = below as f64 / f64::from(n * n);
                let exact = square_cover(dist, a, b);
                assert!(
                    (counted - exact).abs() <= 2.0 / f64::from(n),
                    "a {a}, b {b}, distance {dist}: {exact} against {counted}"
                );
            }
        }
        assert_eq!(square_cover(0.0, 0.3, 0.7), 0.5);
        assert_eq!(square_cover(-0.1, 0.0, 0.0), 1.0);
    }
}
