//! Hart's Fig. 1: step along the ray by the distance bound until it falls below the epsilon
//! rule of SCENE_FORMAT.md, the ray leaves the yonder sphere, or the step limit is reached.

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

#[derive(Copy, Clone, Debug)]
pub struct March {
    pub outcome: Outcome,
    /// Ray parameter of the hit (or where the march stopped).
    pub t: f64,
    /// Distance evaluations spent.
    pub steps: u32,
    /// The ray started inside the solid and traced the surface from within (|f|).
    pub inside: bool,
}

/// Sphere-traces the root of `ev` along `origin + t dir` (`dir` of unit length). A ray that
/// starts inside a solid traces −f, so it finds the first crossing of the surface from within.
pub fn march(ev: &mut Evaluator, origin: DVec3, dir: DVec3, mp: &MarchParams) -> March {
    let mut t = 0.0;
    let mut steps = 0;
    let mut sign = 1.0;
    while steps < mp.max_steps {
        let d = ev.eval(origin + dir * t);
        steps += 1;
        if steps == 1 && d < 0.0 {
            sign = -1.0;
        }
        let d = d * sign;
        if !d.is_finite() {
            // A NaN or infinite bound cannot be stepped by: report where the ray stopped.
            return March {
                outcome: Outcome::StepLimit,
                t,
                steps,
                inside: sign < 0.0,
            };
        }
        if d < mp.threshold(t) {
            return March {
                outcome: Outcome::Hit,
                t,
                steps,
                inside: sign < 0.0,
            };
        }
        t += d;
        if t > mp.max_distance {
            return March {
                outcome: Outcome::Miss,
                t,
                steps,
                inside: sign < 0.0,
            };
        }
    }
    March {
        outcome: Outcome::StepLimit,
        t,
        steps,
        inside: sign < 0.0,
    }
}
