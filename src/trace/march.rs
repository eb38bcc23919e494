//! Hart's Fig. 1: step along the ray by the distance bound until it falls below the epsilon
//! rule of SCENE_FORMAT.md, the ray leaves the yonder sphere, or the step limit is reached;
//! optionally over-relaxed (Keinert et al. 2014).

use crate::eval::Evaluator;
use glam::DVec3;

/// Smallest convergence threshold in scene units (SCENE_FORMAT.md).
pub const MIN_EPSILON: f64 = 1e-7;

#[derive(Copy, Clone, Debug)]
pub struct MarchParams {
    pub max_steps: u32,
    pub max_distance: f64,
    /// Convergence as a fraction of the pixel footprint at the current distance.
    pub epsilon: f64,
    pub pixel_angle: f64,
    /// Over-relaxation factor ω in (0, 2) (1: plain sphere tracing).
    pub relax: f64,
}

impl MarchParams {
    /// Step of the central differences at `p`, distance `t`: a tenth of the pixel footprint,
    /// so normals are filtered at the scale the pixel sees (floored above f64 rounding).
    #[inline]
    pub fn gradient_step(&self, t: f64, p: DVec3) -> f64 {
        (0.1 * t * self.pixel_angle).max(1e-9 * (1.0 + p.length()))
    }

    /// The convergence threshold at distance `t`.
    #[inline]
    pub fn threshold(&self, t: f64) -> f64 {
        (self.epsilon * t * self.pixel_angle).max(MIN_EPSILON)
    }
}

#[derive(Copy, Clone, Debug, PartialEq)]
pub enum Outcome {
    Hit,
    Miss,
    /// Stopped by the step limit before converging or leaving the yonder sphere.
    StepLimit,
}

/// The closest approach a march saw: the point of smallest d / t, where the surface came
/// nearest in units of the pixel footprint. A ray the step limit stops is decided there
/// (`trace::decide`).
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct Closest {
    pub t: f64,
    /// The distance bound at `t` (of |f| for a ray traced from inside).
    pub d: f64,
}

impl Closest {
    pub const NONE: Closest = Closest {
        t: 0.0,
        d: f64::INFINITY,
    };

    /// Keeps (t, d) if it is closer in footprints than what was seen (t > 0 only: the eye
    /// has no footprint).
    #[inline]
    pub fn see(&mut self, t: f64, d: f64) {
        if t > 0.0 && d / t < self.ratio() {
            *self = Closest { t, d };
        }
    }

    /// d / t at the closest approach (+inf if none was seen).
    pub fn ratio(&self) -> f64 {
        if self.t > 0.0 {
            self.d / self.t
        } else {
            f64::INFINITY
        }
    }
}

#[derive(Copy, Clone, Debug)]
pub struct March {
    pub outcome: Outcome,
    /// Ray parameter of the hit (or where the march stopped).
    pub t: f64,
    /// Distance evaluations spent.
    pub steps: u32,
    /// The ray started inside the solid and traced the surface from within (|f|).
    pub inside: bool,
    /// Where the march came closest to a surface, relative to the distance travelled.
    pub closest: Closest,
    /// The step limit stopped the epsilon rule's march; `outcome` is what the decision of
    /// `trace::decide` made of it (`StepLimit` if it stayed undecided).
    pub limited: bool,
}

/// Sphere-traces the root of `ev` along `origin + t dir` (`dir` of unit length). A ray that
/// starts inside a solid traces −f, so it finds the first crossing of the surface from within.
///
/// With `mp.relax` = ω > 1 each step is ω d (Keinert et al. 2014). A relaxed step is safe
/// only while the unbounding spheres of consecutive points overlap (d_prev + d ≥ step): the
/// two balls then cover the segment. Where they do not, the march returns to the previous
/// point's own sphere and goes on unrelaxed, so no surface can be skipped.
pub fn march(ev: &mut Evaluator, origin: DVec3, dir: DVec3, mp: &MarchParams) -> March {
    march_observed(ev, origin, dir, mp, &mut |_| {})
}

/// [`march`] from `t0` on (`t` is still measured from `origin`, so the epsilon rule sees the
/// ray's true distance): the continuation of a march that stopped at `t0`.
pub fn march_from(
    ev: &mut Evaluator,
    origin: DVec3,
    dir: DVec3,
    t0: f64,
    mp: &MarchParams,
) -> March {
    march_inner(ev, origin, dir, t0, mp, &mut |_| {})
}

/// [`march`], calling `on_step` with the length of each step taken (the histograms of Hart
/// Figs. 11 and 12). ω below 1 under-relaxes, Fig. 12's experiment of underestimated
/// distances.
pub fn march_observed(
    ev: &mut Evaluator,
    origin: DVec3,
    dir: DVec3,
    mp: &MarchParams,
    on_step: &mut impl FnMut(f64),
) -> March {
    march_inner(ev, origin, dir, 0.0, mp, on_step)
}

fn march_inner(
    ev: &mut Evaluator,
    origin: DVec3,
    dir: DVec3,
    t0: f64,
    mp: &MarchParams,
    on_step: &mut impl FnMut(f64),
) -> March {
    let mut ray = Marcher::new(origin, dir, t0, mp);
    loop {
        let Some(p) = ray.next_point(mp) else {
            return ray.stopped();
        };
        if let Some(m) = ray.feed(ev.eval(p), mp, on_step) {
            return m;
        }
    }
}

/// One ray's march as a state machine: `next_point` is where to evaluate, `feed` takes the
/// bound there, so that several rays can march together (`march_batch`) with every step
/// exactly as `march` takes it.
#[derive(Copy, Clone, Debug)]
pub struct Marcher {
    origin: DVec3,
    dir: DVec3,
    t: f64,
    steps: u32,
    sign: f64,
    omega: f64,
    prev_t: f64,
    prev_d: f64,
    closest: Closest,
}

impl Marcher {
    pub fn new(origin: DVec3, dir: DVec3, t0: f64, mp: &MarchParams) -> Marcher {
        Marcher {
            origin,
            dir,
            t: t0,
            steps: 0,
            sign: 1.0,
            omega: mp.relax.clamp(0.01, 1.99),
            prev_t: t0,
            prev_d: 0.0,
            closest: Closest::NONE,
        }
    }

    /// Where the next bound is needed; `None` once the step limit is reached (the march is
    /// then `stopped`).
    #[inline]
    pub fn next_point(&self, mp: &MarchParams) -> Option<DVec3> {
        (self.steps < mp.max_steps).then(|| self.origin + self.dir * self.t)
    }

    fn done(&self, outcome: Outcome) -> March {
        March {
            outcome,
            t: self.t,
            steps: self.steps,
            inside: self.sign < 0.0,
            closest: self.closest,
            limited: outcome == Outcome::StepLimit,
        }
    }

    /// The march the step limit stopped.
    pub fn stopped(&self) -> March {
        self.done(Outcome::StepLimit)
    }

    /// Takes the bound `d` at `next_point`; the march once it is over.
    #[inline]
    pub fn feed(
        &mut self,
        d: f64,
        mp: &MarchParams,
        on_step: &mut impl FnMut(f64),
    ) -> Option<March> {
        self.steps += 1;
        if self.steps == 1 && d < 0.0 {
            self.sign = -1.0;
        }
        let d = d * self.sign;
        if !d.is_finite() {
            // A NaN or infinite bound cannot be stepped by: report where the ray stopped.
            return Some(self.done(Outcome::StepLimit));
        }
        let t = self.t;
        if self.omega > 1.0 && self.steps > 1 && self.prev_d + d < t - self.prev_t {
            // The relaxed step left the previous sphere uncovered: step back into it.
            self.omega = 1.0;
            self.t = self.prev_t + self.prev_d;
            return None;
        }
        if d < mp.threshold(t) {
            return Some(self.done(Outcome::Hit));
        }
        self.closest.see(t, d);
        (self.prev_t, self.prev_d) = (t, d);
        on_step(d * self.omega);
        self.t += d * self.omega;
        if self.t > mp.max_distance {
            return Some(self.done(Outcome::Miss));
        }
        None
    }
}

/// Rays marched together, a step of each at a time, so that their bounds are evaluated
/// together (`Evaluator::eval_many`: one pass over a cell's tape for every ray in that
/// cell). Each ray's march is exactly `march`'s.
pub fn march_batch(
    ev: &mut Evaluator,
    origin: DVec3,
    dirs: &[DVec3],
    mp: &MarchParams,
) -> Vec<March> {
    let mut rays: Vec<Marcher> = dirs
        .iter()
        .map(|&d| Marcher::new(origin, d, 0.0, mp))
        .collect();
    let mut out: Vec<Option<March>> = vec![None; dirs.len()];
    let mut active: Vec<usize> = (0..dirs.len()).collect();
    let mut points = Vec::with_capacity(dirs.len());
    let mut bounds = Vec::with_capacity(dirs.len());
    while !active.is_empty() {
        points.clear();
        active.retain(|&k| match rays[k].next_point(mp) {
            Some(p) => {
                points.push(p);
                true
            }
            None => {
                out[k] = Some(rays[k].stopped());
                false
            }
        });
        ev.eval_many(&points, &mut bounds);
        let mut b = bounds.iter();
        active.retain(|&k| {
            let d = *b.next().expect("a bound per point");
            match rays[k].feed(d, mp, &mut |_| {}) {
                Some(m) => {
                    out[k] = Some(m);
                    false
                }
                None => true,
            }
        });
    }
    out.into_iter()
        .map(|m| m.expect("every ray ends"))
        .collect()
}

/// Where the ray `origin + t dir` (`dir` of unit length) enters and leaves the sphere of
/// `center` and `radius` (either may be negative, behind the origin); `None` if it misses.
/// A sphere or ray that is not finite spans the whole ray.
pub fn ray_span(origin: DVec3, dir: DVec3, center: DVec3, radius: f64) -> Option<(f64, f64)> {
    let oc = center - origin;
    let along = oc.dot(dir);
    let miss2 = oc.length_squared() - along * along;
    if !miss2.is_finite() || !radius.is_finite() {
        return Some((f64::NEG_INFINITY, f64::INFINITY));
    }
    if miss2 > radius * radius {
        return None;
    }
    let half = (radius * radius - miss2).sqrt();
    Some((along - half, along + half))
}
