//! What a primary ray the step limit stopped shows. The epsilon rule (a hit once d falls
//! below 1e-3 of the pixel footprint) can take thousands of steps where a ray grazes a surface
//! whose bound underestimates the distance (noise, displacements): each step shrinks the gap
//! by a constant factor. Such a ray is not background: it passed within a fraction of a pixel
//! of the surface. It is decided from what its march saw:
//!
//! 1. **At the closest approach**, the point of smallest d / t. If the surface lies within the
//!    pixel's cone there (radius t θ / √π, the disk of the pixel's area, as the cone tracer
//!    uses), the ray hits there. The distance is d itself for exact scenes, else the
//!    first-order estimate f / |∇f| (Hart Sect. 3): a bound that underestimates would
//!    otherwise count surfaces far off as near.
//! 2. **Else it continues** from where it stopped, with the cone's radius as the threshold: a
//!    certified march (no step passes a surface) that stops at the first surface the pixel's
//!    cone touches, or leaves the yonder sphere.
//! 3. **Else it stays undecided** (`Outcome::StepLimit`): background, and counted.

use super::march::{Closest, March, MarchParams, Outcome, march_from};
use super::tracer::Tracer;
use crate::eval::{Evaluator, gradient};
use glam::DVec3;

/// First-order distance f / |∇f| (Hart Sect. 3, after Taubin), for bounds that underestimate.
pub fn first_order(ev: &mut Evaluator, p: DVec3, f: f64, h: f64) -> f64 {
    let g = gradient(ev, p, h);
    let l = g.length();
    if l.is_finite() && l > 1e-6 { f / l } else { f }
}

/// The pixel cone's radius per unit of distance: the disk of the pixel's area.
pub fn cone_slope(mp: &MarchParams) -> f64 {
    mp.pixel_angle / std::f64::consts::PI.sqrt()
}

/// Whether the surface lies within the pixel's cone at `p` (ray parameter `t`): |f| for
/// exact scenes, else its first-order estimate, below the cone's radius.
pub fn within_cone(ev: &mut Evaluator, p: DVec3, t: f64, mp: &MarchParams, exact: bool) -> bool {
    let f = ev.eval(p).abs();
    let distance = if exact || !f.is_finite() {
        f
    } else {
        first_order(ev, p, f, mp.gradient_step(t, p)).abs()
    };
    distance < cone_slope(mp) * t
}

/// Where a ray the step limit stopped at `t_stop` hits, by the closest approach or the
/// continuation (see the module documentation), and the evaluations the continuation took;
/// `None` if it stays undecided or the continuation leaves the yonder sphere.
pub fn settle(
    ev: &mut Evaluator,
    (origin, dir): (DVec3, DVec3),
    t_stop: f64,
    closest: Closest,
    mp: &MarchParams,
    exact: bool,
) -> (Option<f64>, March) {
    let c = closest;
    if c.ratio() < cone_slope(mp) && within_cone(ev, origin + dir * c.t, c.t, mp, exact) {
        let at = March {
            outcome: Outcome::Hit,
            t: c.t,
            steps: 0,
            inside: false,
            closest: c,
            limited: true,
        };
        return (Some(c.t), at);
    }
    let wide = MarchParams {
        epsilon: 1.0 / std::f64::consts::PI.sqrt(),
        relax: 1.0,
        ..*mp
    };
    let more = if t_stop.is_finite() {
        march_from(ev, origin, dir, t_stop, &wide)
    } else {
        March {
            outcome: Outcome::StepLimit,
            t: t_stop,
            steps: 0,
            inside: false,
            closest: c,
            limited: true,
        }
    };
    ((more.outcome == Outcome::Hit).then_some(more.t), more)
}

/// A step-limited march `m` of the ray `origin + t dir`, decided (see the module
/// documentation); other marches are returned as they are.
pub fn decide(tr: &mut Tracer, origin: DVec3, dir: DVec3, m: March, mp: &MarchParams) -> March {
    if m.outcome != Outcome::StepLimit {
        return m;
    }
    let exact = tr.ev.program().root().info.exact;
    let (_, more) = settle(&mut tr.ev, (origin, dir), m.t, m.closest, mp, exact);
    March {
        outcome: more.outcome,
        t: more.t,
        steps: m.steps + more.steps,
        inside: m.inside,
        closest: m.closest,
        limited: true,
    }
}
