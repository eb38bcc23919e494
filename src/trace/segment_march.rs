//! Segment tracing (Galin et al. 2020) of a scene that is one soft-object node: the step is
//! bounded by how fast the field can rise along the next segment of the ray, not by its
//! Lipschitz constant over all space. For each key the slope of its falloff is bounded over
//! the range of distances the segment spans (the slope rises to one peak and falls, so the
//! bound is the peak where the range contains it and the larger end value otherwise), and
//! only the part of the segment where the key can raise the field counts. The keys
//! come from the octree cell around the segment's start (`accel::grid`), whose ball the
//! segment never leaves, so keys outside it cannot matter. The segment grows by `KAPPA`
//! after each step and shrinks to the step taken, as in the paper.

use super::march::{Closest, March, MarchParams, Outcome, ray_span};
use crate::compile::{Op, SoftKeyData};
use crate::eval::prims::{CUBIC_LIP_TIMES_R, WYVILL_LIP_TIMES_R, falloff_cubic, falloff_wyvill};
use crate::eval::{Answer, Locate, Located, answer, answer_at};
use crate::scene::Falloff;
use glam::DVec3;

/// Growth of the candidate segment after a step.
const KAPPA: f64 = 2.0;

/// Slope |C'(r)| of a falloff, and where it peaks, per unit radius (`s = r / R`).
fn slope(f: Falloff, s: f64) -> f64 {
    let s = s.clamp(0.0, 1.0);
    match f {
        // C = 2 s³ − 3 s² + 1: |C'| R = 6 s (1 − s).
        Falloff::Cubic => 6.0 * s * (1.0 - s),
        // C = (1 − s²)³: |C'| R = 6 s (1 − s²)².
        Falloff::Wyvill => 6.0 * s * (1.0 - s * s).powi(2),
    }
}

fn peak(f: Falloff) -> (f64, f64) {
    match f {
        Falloff::Cubic => (0.5, CUBIC_LIP_TIMES_R),
        Falloff::Wyvill => (1.0 / 5f64.sqrt(), WYVILL_LIP_TIMES_R),
    }
}

/// Bound of the rate at which the field F = Σ w C(|a + t v − c|) can *rise* for t in
/// [0, len] (`v` of unit length): only a rise moves the ray toward the surface F = T.
/// With r(t) the distance to a key, dF/dt = Σ w C'(r) r', and C' ≤ 0, so a key of positive
/// weight raises F only while the ray approaches it (r' < 0, before its closest point t0)
/// and one of negative weight only while the ray recedes. Over that part |C'| is bounded on
/// its range of distances and |r'| by its value at the part's far end from t0.
fn field_and_rise(keys: &[SoftKeyData], f: Falloff, a: DVec3, v: DVec3, len: f64) -> (f64, f64) {
    let (s_peak, l_peak) = peak(f);
    let (mut field, mut lip) = (0.0, 0.0);
    for k in keys {
        let ac = a - k.center;
        let d2 = ac.length_squared();
        if d2 < k.radius2 {
            field += k.weight
                * match f {
                    Falloff::Cubic => falloff_cubic(d2.sqrt(), k.radius),
                    Falloff::Wyvill => falloff_wyvill(d2, k.radius2),
                };
        }
        let t0 = -ac.dot(v);
        // Squared distance of the key from the ray's line: no part nearer than that.
        let h2 = (d2 - t0 * t0).max(0.0);
        if h2 >= k.radius2 {
            continue;
        }
        // The part of [0, len] where the key's term can rise.
        let (t_lo, t_hi) = if k.weight > 0.0 {
            (0.0, t0.min(len))
        } else {
            (t0.max(0.0), len)
        };
        if t_hi <= t_lo {
            continue;
        }
        let r_at = |t: f64| ((t - t0) * (t - t0) + h2).sqrt();
        let (x, y) = (r_at(t_lo), r_at(t_hi));
        let (lo, hi) = (x.min(y) / k.radius, x.max(y) / k.radius);
        if lo >= 1.0 {
            continue;
        }
        // |r'(t)| = |t − t0| / r(t) grows with |t − t0|: largest at the end farther from t0.
        let (far_t, r_far) = if k.weight > 0.0 { (t_lo, x) } else { (t_hi, y) };
        let cos = if r_far > 0.0 {
            ((far_t - t0).abs() / r_far).min(1.0)
        } else {
            1.0
        };
        let per_r = if lo <= s_peak && s_peak <= hi {
            l_peak
        } else {
            slope(f, lo).max(slope(f, hi))
        };
        lip += k.weight.abs() * per_r / k.radius * cos;
    }
    (field, lip)
}

/// Per-thread state of segment tracing (counts only).
pub struct SegmentMarch<'p> {
    cells: &'p dyn Locate,
    pub evaluations: u64,
    pub node_evaluations: u64,
}

impl<'p> SegmentMarch<'p> {
    pub fn new(cells: &'p dyn Locate) -> SegmentMarch<'p> {
        SegmentMarch {
            cells,
            evaluations: 0,
            node_evaluations: 0,
        }
    }

    pub fn take_counts(&mut self) -> (u64, u64) {
        let c = (self.evaluations, self.node_evaluations);
        (self.evaluations, self.node_evaluations) = (0, 0);
        c
    }

    /// Traces the ray; `None` where segment tracing does not apply (a cell without a
    /// soft-object root or its ball, or a ray that starts inside), left to the plain march.
    pub fn march(&mut self, origin: DVec3, dir: DVec3, mp: &MarchParams) -> Option<March> {
        self.trace(origin, dir, (mp.max_steps, mp.max_distance), |t| {
            mp.threshold(t)
        })
    }

    /// A hard shadow ray: whether it meets the surface before `max_t` (threshold `eps`), or
    /// `None` where segment tracing does not apply.
    pub fn blocked(
        &mut self,
        origin: DVec3,
        dir: DVec3,
        max_t: f64,
        eps: f64,
        max_steps: u32,
    ) -> Option<bool> {
        let m = self.trace(origin, dir, (max_steps, max_t), |_| eps)?;
        Some(m.outcome != Outcome::Miss)
    }

    fn trace(
        &mut self,
        origin: DVec3,
        dir: DVec3,
        (max_steps, max_distance): (u32, f64),
        converged: impl Fn(f64) -> f64,
    ) -> Option<March> {
        let mut seg = f64::INFINITY;
        let mut steps = 0;
        let mut closest = Closest::NONE;
        let done = |outcome, t, steps, closest| March {
            outcome,
            t,
            steps,
            inside: false,
            closest,
            limited: outcome == Outcome::StepLimit,
        };
        // Nothing can be met before the ray comes within the convergence threshold of the
        // sphere that holds the surface, nor after it leaves (Hart Sect. 2.5.1): most of the
        // particles' rays pass beside the cluster, and stepping by the sphere's distance
        // took them 2 to 5 steps each, half of all the evaluations.
        let (mut t, leave) = match self.cells.bound() {
            Some(b) => match ray_span(origin, dir, b.center, b.radius + converged(max_distance)) {
                Some((enter, leave)) if leave >= 0.0 && enter <= max_distance => {
                    (enter.max(0.0), leave)
                }
                _ => return Some(done(Outcome::Miss, max_distance, 0, closest)),
            },
            None => (0.0, f64::INFINITY),
        };
        // The last cell's box and what it answers (`Locate::locate_in_box`): a ray's steps
        // mostly stay in one cell, and walking the octree from its root at each step was a
        // third of the particles' render.
        let cells = self.cells;
        let mut last: Option<Answer<'p>> = None;
        let mut locate = |p: DVec3| -> Located<'p> {
            if let Some(found) = last.as_ref().and_then(|a| answer_at(a, p)) {
                return found.map(Some);
            }
            let (found, cell) = cells.locate_in_box(p);
            last = answer(&found, cell);
            found
        };
        while steps < max_steps {
            let p = origin + dir * t;
            steps += 1;
            self.evaluations += 1;
            let step = match locate(p) {
                Err(d) if d >= 0.0 => d,
                Err(_) | Ok(None) => return None,
                Ok(Some(local)) => {
                    let Op::SoftObjects {
                        keys,
                        threshold,
                        falloff,
                        bound,
                        ..
                    } = &*local.prog.code[0].op
                    else {
                        return None;
                    };
                    let (c, r) = local.valid_in?;
                    self.node_evaluations += keys.len() as u64;
                    let room = r - (p - c).length();
                    let len = seg.min(room).max(0.0);
                    let (field, lip) = field_and_rise(keys, *falloff, p, dir, len);
                    let g = threshold - field;
                    if g <= 0.0 {
                        if steps == 1 {
                            return None;
                        }
                        // A step never crosses the surface; land on it within rounding.
                        return Some(done(Outcome::Hit, t, steps, closest));
                    }
                    let free = if lip > 0.0 { g / lip } else { f64::INFINITY };
                    // The keys' bounding sphere proves a free stretch too, but only inside the
                    // ball: keys outside the cell's list may lie beyond it.
                    let step = free.min(len).max(bound.distance(p).min(room));
                    if free < converged(t) {
                        return Some(done(Outcome::Hit, t, steps, closest));
                    }
                    closest.see(t, free);
                    seg = KAPPA * step;
                    step
                }
            };
            if !step.is_finite() {
                return None;
            }
            t += step;
            if t > max_distance || t > leave {
                return Some(done(Outcome::Miss, t, steps, closest));
            }
        }
        Some(done(Outcome::StepLimit, t, steps, closest))
    }
}
