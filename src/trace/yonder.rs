//! A clean horizon: unbounded surfaces fade into the background as they reach the yonder
//! sphere.
//!
//! The yonder sphere (radius D, Hart Fig. 1) clips every ray at D, so a ground plane ends on
//! a circle whose image is a hard, stepped edge below the horizon. A pixel whose ray grazes a
//! surface sees a long stretch of it; near D part of that stretch lies beyond the sphere, so
//! the pixel is only partly covered. Zeno's coverage there is (D − t) |n · dir| / (K D θ)
//! (θ the pixel angle, K = [`FADE_ROWS`]): the stretch the pixel would see at D, in K-fold
//! units. For a plane at height h below the eye, |n · dir| = h / t and the image row r
//! counted from the horizon is h / (t θ), so the coverage is (r − r_D) / K: linear in the
//! rows, falling to 0 at the clipping circle across K rows, whatever the plane's distance or
//! tilt.
//!
//! Only unbounded surfaces reach D: the fade applies to hits outside the sphere that holds
//! the scene's bounded content ([`Horizon`]). Bounded objects never fade, so the normals of
//! their silhouettes, perpendicular to the ray, cannot darken them.
//! Keep in sync with `yonder_coverage` in `shaders/trace.wgsl`.

use crate::compile::{Bound, Op, Program};
use crate::scene::BlendOp;
use glam::DVec3;

/// Image rows over which a grazed plane fades before the yonder sphere: neighbouring rows
/// differ by at most 1/8 of the contrast between the surface and the background.
pub const FADE_ROWS: f64 = 8.0;

/// Where surfaces may reach the yonder sphere: outside the sphere of the bounded content.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Horizon {
    /// The scene has unbounded content (planes; anything unbounded below other than a
    /// union counts as such).
    pub unbounded: bool,
    /// The merged bounds of the bounded subtrees, found through unions from the root.
    pub bounded: Option<Bound>,
}

impl Horizon {
    /// Unions (plain and smooth) evaluate their children in their own space, so the bounds
    /// of bounded children merge; every other unbounded node is unbounded content.
    pub fn of(prog: &Program) -> Horizon {
        let mut h = Horizon {
            unbounded: false,
            bounded: None,
        };
        let mut stack = vec![0usize];
        while let Some(i) = stack.pop() {
            if let Some(b) = prog.nodes[i].info.bound {
                h.bounded = Some(h.bounded.map_or(b, |a| Bound::merge(a, b)));
                continue;
            }
            let union = match &*prog.code[i].op {
                Op::Union => true,
                Op::Blend { op, .. } => *op == BlendOp::Union,
                _ => false,
            };
            if union {
                stack.extend(prog.kids(i).iter().map(|&k| k as usize));
            } else {
                h.unbounded = true;
            }
        }
        h
    }

    /// The fraction of a pixel covered by the surface it hits at `p` (ray parameter `t`,
    /// unit direction `dir`, unit normal `n`) that lies inside the yonder sphere of radius
    /// `max_distance` (see the module documentation).
    pub fn coverage(
        &self,
        p: DVec3,
        (t, dir, n): (f64, DVec3, DVec3),
        pixel_angle: f64,
        max_distance: f64,
    ) -> f64 {
        if !self.unbounded || self.bounded.is_some_and(|b| b.distance(p) <= 0.0) {
            return 1.0;
        }
        let room = max_distance - t;
        (room * n.dot(dir).abs() / (FADE_ROWS * max_distance * pixel_angle)).clamp(0.0, 1.0)
    }
}
