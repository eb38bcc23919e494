//! Sphere tracing a collection of objects with Hart's enhancements, each switchable:
//! - `bounds` (Fig. 4): objects in order of their bounding-sphere distance, stopping once the
//!   nearest content is closer than every remaining sphere;
//! - `triangle` (Fig. 5): an object's last distance minus the way travelled since is a lower
//!   bound, so it is not evaluated while that bound exceeds the nearest distance found;
//! - `convex` (Theorem 4, Corollary 4.1): toward an exact convex object the ray may step to
//!   the tangent plane of its closest point, and an object whose gradient faces away from the
//!   ray is never hit, so it leaves the list (horizon planes).
//!
//! The hit test sees the same nearest distance as the plain march (skipped objects are
//! provably farther), so only steps change.

use super::march::{Closest, March, MarchParams, Outcome, ray_span};
use crate::accel::objects::Objects;
use crate::eval::Evaluator;
use glam::DVec3;

/// Which of Hart's list enhancements a [`ListMarch`] applies.
#[derive(Copy, Clone, Debug, Default, PartialEq, Eq)]
pub struct ListFlags {
    pub bounds: bool,
    pub triangle: bool,
    pub convex: bool,
}

/// Per-thread state: one evaluator per object and the per-ray bookkeeping.
pub struct ListMarch<'p> {
    objects: &'p Objects,
    flags: ListFlags,
    evs: Vec<Evaluator<'p>>,
    /// Lower bound of each object's distance at the current point (−inf: unknown).
    lower: Vec<f64>,
    /// Ray parameter up to which each object is certainly not hit.
    free_until: Vec<f64>,
    /// Corollary 4.1 removed the object for this ray.
    gone: Vec<bool>,
    order: Vec<(f64, u32)>,
    /// The objects `near` found, in the list's order, with their values there.
    near: Vec<(u32, f64)>,
    pub evaluations: u64,
    pub node_evaluations: u64,
}

impl<'p> ListMarch<'p> {
    pub fn new(objects: &'p Objects, flags: ListFlags) -> ListMarch<'p> {
        let n = objects.list.len();
        ListMarch {
            objects,
            flags,
            evs: objects
                .list
                .iter()
                .map(|o| Evaluator::with_tape(&o.prog, None, &o.tape))
                .collect(),
            lower: vec![f64::NEG_INFINITY; n],
            free_until: vec![0.0; n],
            gone: vec![false; n],
            order: Vec::with_capacity(n),
            near: Vec::with_capacity(n),
            evaluations: 0,
            node_evaluations: 0,
        }
    }

    /// Distance and node evaluations since the last call, and resets both.
    pub fn take_counts(&mut self) -> (u64, u64) {
        let mut nodes = self.node_evaluations;
        for ev in &mut self.evs {
            nodes += ev.take_counts().1;
        }
        let counts = (self.evaluations, nodes);
        self.evaluations = 0;
        self.node_evaluations = 0;
        counts
    }

    /// Traces the union of the objects; `None` when the ray starts inside a solid or meets
    /// a value that is not finite, which the plain march handles (it traces −f from within).
    pub fn march(&mut self, origin: DVec3, dir: DVec3, mp: &MarchParams) -> Option<March> {
        self.march_observed(origin, dir, mp, &mut |_| {})
    }

    /// [`ListMarch::march`], calling `on_step` with the length of each step taken.
    pub fn march_observed(
        &mut self,
        origin: DVec3,
        dir: DVec3,
        mp: &MarchParams,
        on_step: &mut impl FnMut(f64),
    ) -> Option<March> {
        // Bounding spheres are grown by a pixel's footprint at the farthest distance, so
        // rays that graze them within the convergence threshold or the pixel's cone (the
        // step limit's decision) still see their objects.
        let grow = mp.max_distance * mp.pixel_angle + mp.threshold(mp.max_distance);
        let reach = (mp.max_steps, mp.max_distance, grow);
        self.trace(origin, dir, reach, |t| mp.threshold(t), on_step)
    }

    /// A hard shadow ray: whether it meets the surface (a distance below `eps`) before
    /// `max_t`, as `shade::shadow` decides it, or `None` where the list march does not
    /// apply. Leaving a convex object, the ray drops it at its first step (Corollary 4.1),
    /// and objects whose bounding spheres it misses never enter the list: a shadow ray
    /// from a ground plane past objects it misses ends at once, where the plain march
    /// crept away from the plane in geometrically growing steps.
    pub fn blocked(
        &mut self,
        origin: DVec3,
        dir: DVec3,
        max_t: f64,
        eps: f64,
        max_steps: u32,
    ) -> Option<bool> {
        let m = self.trace(origin, dir, (max_steps, max_t, eps), |_| eps, &mut |_| {})?;
        Some(m.outcome == Outcome::Hit)
    }

    /// Object `k`'s value at `p` where it is below `cap`, else a lower bound of it no
    /// smaller than `cap`.
    fn value_below(&mut self, k: usize, p: DVec3, cap: f64, exact_below: f64) -> f64 {
        let obj = &self.objects.list[k];
        if let Some((s, r)) = &obj.segment {
            self.node_evaluations += 1;
            return crate::eval::sd_bezier_segment_bound(p, s, *r, cap, exact_below);
        }
        if let Some((v, _)) = obj.value_gradient(p) {
            self.node_evaluations += obj.tape.nodes() as u64;
            return v;
        }
        self.evs[k].eval(p)
    }

    /// The union's value at `p`, keeping in `near` every object whose value can be within
    /// `slack` of it: the others are exact objects whose bounding sphere lies farther than
    /// the value plus `slack` (outside its sphere, an exact object's value is its distance,
    /// at least the sphere's). Values are exact up to the nearest plus `exact_within`,
    /// capped there above it.
    fn near(&mut self, p: DVec3, slack: f64, exact_within: f64) -> f64 {
        self.evaluations += 1;
        self.order.clear();
        for (k, obj) in self.objects.list.iter().enumerate() {
            let lb = match &obj.bound {
                Some(b) if obj.prog.root().info.exact => b.distance(p),
                _ => f64::NEG_INFINITY,
            };
            self.order.push((lb, k as u32));
        }
        self.order.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
        self.near.clear();
        let mut nearest = f64::INFINITY;
        for i in 0..self.order.len() {
            let (lb, k) = self.order[i];
            if lb > 0.0 && lb > nearest + slack {
                break;
            }
            let d = self.value_below(k as usize, p, nearest + exact_within, f64::INFINITY);
            nearest = nearest.min(d);
            self.near.push((k, d));
        }
        self.near
            .retain(|&(_, d)| d <= nearest + slack || d.is_nan());
        self.near.sort_unstable_by_key(|&(k, _)| k);
        nearest
    }

    /// The union's gradient at `p` by central differences of spacing `h`, as
    /// `eval::gradient` takes them from the scene, evaluating at each sample only the
    /// objects that can be nearest within `h` of `p` (values are 1-Lipschitz: an object
    /// more than 2h above the nearest value at `p` stays above the union there). Where one
    /// exact convex object remains, its analytic gradient.
    pub fn gradient(&mut self, p: DVec3, h: f64) -> DVec3 {
        if let [only] = &self.objects.list[..]
            && let Some(g) = only.gradient(p)
        {
            // The only object is the nearest everywhere: no value is needed.
            return g;
        }
        self.near(p, 2.0 * h, 2.0 * h);
        if let [(k, _)] = self.near[..]
            && let Some(g) = self.objects.list[k as usize].gradient(p)
        {
            return g;
        }
        let near = std::mem::take(&mut self.near);
        let mut d = |o: DVec3| {
            let mut lo = f64::INFINITY;
            let mut hi = f64::INFINITY;
            for &(k, _) in &near {
                let ev = &mut self.evs[k as usize];
                hi = hi.min(ev.eval(p + o));
                lo = lo.min(ev.eval(p - o));
            }
            self.evaluations += 2;
            hi - lo
        };
        let g = DVec3::new(d(DVec3::X * h), d(DVec3::Y * h), d(DVec3::Z * h)) / (2.0 * h);
        self.near = near;
        g
    }

    /// The union's colour at `p` (`Evaluator::eval_color` with no cone): the colour of the
    /// first object in the list's order whose value is the union's, as a union picks it.
    pub fn color(&mut self, p: DVec3) -> Option<DVec3> {
        let objects = self.objects;
        let k = match &objects.list[..] {
            // The only object is the nearest: its value is not needed.
            [_] => 0,
            _ => {
                // Exact values: a capped one would tie with the nearest.
                let nearest = self.near(p, 0.0, f64::INFINITY);
                self.near.iter().find(|&&(_, d)| d == nearest)?.0 as usize
            }
        };
        match objects.list[k].flat_color {
            Some(c) => Some(c),
            None => Some(self.evs[k].eval_color(p).1),
        }
    }

    /// The march up to `max_distance` (`reach`: the step limit, that distance, and how far
    /// bounding spheres are grown for the ray to see their objects), converged where the
    /// nearest distance falls below `converged(t)`.
    fn trace(
        &mut self,
        origin: DVec3,
        dir: DVec3,
        (max_steps, max_distance, grow): (u32, f64, f64),
        converged: impl Fn(f64) -> f64,
        on_step: &mut impl FnMut(f64),
    ) -> Option<March> {
        let n = self.objects.list.len();
        self.lower.fill(f64::NEG_INFINITY);
        self.free_until.fill(0.0);
        self.gone.fill(false);
        // Where the march starts: nothing can be met before the ray first comes within the
        // convergence threshold of a bounding sphere (the threshold grows with t, so its
        // largest value serves all the way), or where it grazes one only within `grow`,
        // the first such sphere's entry (its closest approach still seen).
        let mut start = f64::INFINITY;
        let near_grow = converged(max_distance).min(grow);
        if self.flags.bounds {
            // An object whose bounding sphere the ray never enters cannot be hit: it leaves
            // the list at once (Sect. 2.5.1).
            for (gone, obj) in self.gone.iter_mut().zip(&self.objects.list) {
                let entry = match &obj.bound {
                    Some(b) => {
                        ray_entry(origin, dir, b.center, b.radius + grow, max_distance).map(|far| {
                            let r = b.radius + near_grow;
                            ray_entry(origin, dir, b.center, r, max_distance).unwrap_or(far)
                        })
                    }
                    None => Some(0.0),
                };
                *gone = entry.is_none();
                start = start.min(entry.unwrap_or(f64::INFINITY));
            }
        }
        let sorted = self.flags.bounds || self.flags.triangle;
        let mut t = if start.is_finite() { start } else { 0.0 };
        let mut last_t = t;
        let mut steps = 0;
        let mut closest = Closest::NONE;
        let result = |outcome, t, steps, closest| March {
            outcome,
            t,
            steps,
            inside: false,
            closest,
            limited: outcome == Outcome::StepLimit,
        };
        while steps < max_steps {
            let p = origin + dir * t;
            steps += 1;
            self.evaluations += 1;
            self.order.clear();
            let travelled = t - last_t;
            for k in 0..n {
                if self.gone[k] {
                    continue;
                }
                let mut lb = if self.flags.triangle {
                    self.lower[k] - travelled
                } else {
                    f64::NEG_INFINITY
                };
                // One object is evaluated whatever its bound (only the order reads it).
                if self.flags.bounds
                    && n > 1
                    && let Some(b) = &self.objects.list[k].bound
                {
                    lb = lb.max(b.distance(p));
                }
                self.lower[k] = lb;
                self.order.push((lb, k as u32));
            }
            if self.order.is_empty() {
                // Every object is behind the ray (Corollary 4.1).
                return Some(result(Outcome::Miss, max_distance, steps, closest));
            }
            if sorted {
                self.order.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
            }
            let (mut nearest, mut step) = (f64::INFINITY, f64::INFINITY);
            for i in 0..self.order.len() {
                let (lb, k) = self.order[i];
                let k = k as usize;
                if lb > nearest {
                    // Skipped: farther than the nearest content (Figs. 4 and 5).
                    step = step.min(lb.max(self.free_until[k] - t));
                    if sorted {
                        continue;
                    }
                }
                let obj = &self.objects.list[k];
                // A convex object's value and gradient come from one walk of its chain;
                // a value at or above both the nearest one and the step so far changes
                // neither: a tube segment is evaluated only as far as it could.
                let (d, g) = match obj.value_gradient(p).filter(|_| self.flags.convex) {
                    Some(vg) => {
                        self.node_evaluations += obj.tape.nodes() as u64;
                        vg
                    }
                    None => (
                        self.value_below(k, p, nearest.max(step), converged(t)),
                        None,
                    ),
                };
                if steps == 1 && d < 0.0 || !d.is_finite() {
                    return None;
                }
                self.lower[k] = d;
                nearest = nearest.min(d);
                let mut free = d;
                if d > 0.0
                    && let Some(g) = g
                {
                    // Along the gradient g (not of unit length): the ray approaches the
                    // tangent plane at the rate (−dir · g) / |g|.
                    let toward = -dir.dot(g);
                    if toward <= 0.0 {
                        // Corollary 4.1: the ray never meets this object again.
                        self.gone[k] = true;
                        free = f64::INFINITY;
                    } else {
                        free = d * g.length() / toward;
                    }
                }
                self.free_until[k] = t + free;
                step = step.min(free);
            }
            if nearest < converged(t) {
                return Some(result(Outcome::Hit, t, steps, closest));
            }
            closest.see(t, nearest);
            if nearest < 0.0 {
                // Stepped past a surface a convex step should have stopped at: let the plain
                // march decide (cannot happen for exact objects).
                return None;
            }
            last_t = t;
            on_step(step);
            t += step;
            if t > max_distance {
                return Some(result(Outcome::Miss, t, steps, closest));
            }
        }
        Some(result(Outcome::StepLimit, t, steps, closest))
    }
}

/// Where the ray `origin + t dir` (`dir` of unit length) first meets the ball (`center`,
/// `radius`) for t in [0, `max_t`], or `None` if it does not.
fn ray_entry(origin: DVec3, dir: DVec3, center: DVec3, radius: f64, max_t: f64) -> Option<f64> {
    let (enter, leave) = ray_span(origin, dir, center, radius)?;
    (leave >= 0.0 && enter <= max_t).then_some(enter.max(0.0))
}
