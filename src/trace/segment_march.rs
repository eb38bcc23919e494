//! Segment tracing (Galin et al. 2020) of a scene that is one soft-object node: the step is
//! bounded by how fast the field can rise along the next segment of the ray, not by its
//! Lipschitz constant over all space. For each key the slope of its falloff is bounded over
//! the range of distances the segment spans (the slope rises to one peak and falls, so the
//! bound is the peak where the range contains it and the larger end value otherwise), and
//! only the part of the segment where the key can raise the field counts. The keys come
//! from the grid cell around the segment's start (`accel::soft`), whose grown box the
//! segment never leaves, so keys outside it cannot matter; empty stretches of the grid are
//! crossed in one step each. The segment grows by `KAPPA` after each step and shrinks to the
//! step taken, as in the paper.

use super::march::{Closest, March, MarchParams, Outcome, ray_span};
use crate::accel::soft::{KeyList, Region, SoftGrid, slabs};
use crate::eval::prims::{CUBIC_LIP_TIMES_R, WYVILL_LIP_TIMES_R};
use crate::eval::soft_key_value;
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
fn field_and_rise(keys: KeyList, f: Falloff, a: DVec3, v: DVec3, len: f64) -> (f64, f64) {
    let (s_peak, l_peak) = peak(f);
    let (mut field, mut lip) = (0.0, 0.0);
    for k in keys.iter() {
        let ac = a - k.center;
        let d2 = ac.length_squared();
        field += soft_key_value(k, d2, f);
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
    grid: &'p SoftGrid,
    pub evaluations: u64,
    pub node_evaluations: u64,
}

impl<'p> SegmentMarch<'p> {
    pub fn new(grid: &'p SoftGrid) -> SegmentMarch<'p> {
        SegmentMarch {
            grid,
            evaluations: 0,
            node_evaluations: 0,
        }
    }

    /// The scene's gradient (central differences of spacing `h`) and colour at a hit `p`,
    /// from the keys of its grid cell: `None` where the samples leave the cell's box.
    pub fn gradient_and_color(&mut self, p: DVec3, h: f64) -> Option<(DVec3, DVec3)> {
        let (g, keys) = self.grid.gradient(p, h)?;
        self.evaluations += 6;
        self.node_evaluations += 6 * keys as u64;
        Some((g, self.grid.color))
    }

    pub fn take_counts(&mut self) -> (u64, u64) {
        let c = (self.evaluations, self.node_evaluations);
        (self.evaluations, self.node_evaluations) = (0, 0);
        c
    }

    /// Traces the ray; `None` where segment tracing does not apply (a ray that starts
    /// inside), left to the plain march.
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
        let grid = self.grid;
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
        // Nothing can be met outside the sphere that holds the surface, nor outside the
        // grid's box (Hart Sect. 2.5.1): most of the particles' rays pass beside the cluster
        // and take no step.
        let sphere = grid.bound();
        let span = ray_span(
            origin,
            dir,
            sphere.center,
            sphere.radius + converged(max_distance),
        )
        .zip(grid.span(origin, dir))
        .map(|((a, b), (c, d))| (a.max(c), b.min(d)));
        let (mut t, leave) = match span {
            Some((enter, leave)) if leave >= 0.0 && enter <= leave && enter <= max_distance => {
                (enter.max(0.0), leave)
            }
            _ => return Some(done(Outcome::Miss, max_distance, 0, closest)),
        };
        let mut last: Option<Region> = None;
        while steps < max_steps {
            let p = origin + dir * t;
            // Consecutive steps mostly stay in one cell: its answer serves again.
            let region = match last.take() {
                Some(r) if r.serves(p) => r,
                _ => match grid.region(p) {
                    Some(r) => r,
                    None => return Some(done(Outcome::Miss, t, steps, closest)),
                },
            };
            steps += 1;
            self.evaluations += 1;
            // How far the ray stays in the region's box.
            let room = slabs(p, dir, region.lo, region.hi).1.max(0.0);
            let step = if region.keys.is_empty() {
                // No positive key reaches the box: the field is at most zero, below the
                // threshold, all the way through it.
                closest.see(t, room);
                room
            } else {
                self.node_evaluations += region.keys.len() as u64;
                let len = seg.min(room);
                let (field, lip) = field_and_rise(region.keys, grid.falloff, p, dir, len);
                let g = grid.threshold - field;
                if g <= 0.0 {
                    if steps == 1 {
                        return None;
                    }
                    // A step never crosses the surface; land on it within rounding.
                    return Some(done(Outcome::Hit, t, steps, closest));
                }
                let free = if lip > 0.0 { g / lip } else { f64::INFINITY };
                if free < converged(t) {
                    return Some(done(Outcome::Hit, t, steps, closest));
                }
                closest.see(t, free);
                free.min(len)
            };
            seg = KAPPA * step;
            last = Some(region);
            if !step.is_finite() {
                return None;
            }
            // A step to the box's face ends a margin inside the next cell, whose keys the
            // next lookup finds.
            t += step;
            if t > max_distance || t > leave {
                return Some(done(Outcome::Miss, t, steps, closest));
            }
        }
        Some(done(Outcome::StepLimit, t, steps, closest))
    }
}
