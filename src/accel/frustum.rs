//! The camera's view frustum as a unit cube: picture x and y (with a sliver to spare) and the
//! logarithm of depth along the view. An octree over this cube (`Grid::for_view`) has tiles of
//! the picture for cells, split into slabs of depth: pruning each cell's program for the ball
//! around its piece of the frustum is the per-tile pruning along the view of Fidget and Keeter
//! (2020), with the Lipschitz balls of `accel::prune` in place of interval arithmetic. Depth is
//! logarithmic so that a cell's depth grows with its distance, as its width does.

use crate::compile::Bound;
use crate::scene::Camera;
use glam::DVec3;

/// The picture's half-extents are grown by this factor, so that rays through the edge
/// pixels (and antialiasing samples) stay inside.
const SPARE: f64 = 1.002;
/// Most unit cubes the frustum is deep.
const MAX_SLABS: f64 = 64.0;

#[derive(Copy, Clone, Debug)]
pub struct Frustum {
    eye: DVec3,
    right: DVec3,
    up: DVec3,
    forward: DVec3,
    /// Half-extents of the image plane at unit depth (tangents of the half-angles).
    half_x: f64,
    half_y: f64,
    near: f64,
    /// ln(far / near) over `slabs`: the unit cube's z is one slab, and the frustum `slabs`
    /// cubes deep, so that cells are about as deep as they are wide.
    log_step: f64,
    slabs: usize,
}

impl Frustum {
    /// The frustum of `camera`'s pictures at `aspect` (width / height), from the nearest to
    /// the farthest point of `bound` along the view (or, unbounded, from a thousandth of the
    /// target's distance to `max_distance`); `None` where that span is empty.
    pub fn of(
        camera: &Camera,
        aspect: f64,
        bound: Option<Bound>,
        max_distance: f64,
    ) -> Option<Frustum> {
        let (forward, right, up, h) = camera.basis();
        let eye = camera.eye;
        let target = (camera.target - eye).length();
        let (near, far) = match bound.filter(|b| b.radius.is_finite()) {
            Some(b) => {
                let z = (b.center - eye).dot(forward);
                ((z - b.radius).max(1e-4 * b.radius), z + b.radius)
            }
            None => (1e-3 * target, max_distance),
        };
        let far = far.min(max_distance);
        let ok = near.is_finite() && far.is_finite() && near > 0.0 && far > near;
        let (half_x, half_y) = (h * aspect * SPARE, h * SPARE);
        // A cell of side s spans s ln(far / near) / slabs of log depth and 2 s half of the
        // picture: as many slabs as make those alike (an unbounded scene's frustum, a
        // thousandth of the target's distance to the yonder sphere, is 9 to 14 units of log
        // depth deep, and one cube of that had cells 10x deeper than wide).
        let log_depth = (far / near).ln();
        let slabs = (log_depth / (2.0 * half_x.min(half_y)))
            .ceil()
            .clamp(1.0, MAX_SLABS);
        ok.then(|| Frustum {
            eye,
            right,
            up,
            forward,
            half_x,
            half_y,
            near,
            log_step: log_depth / slabs,
            slabs: slabs as usize,
        })
    }

    /// How many unit cubes deep the frustum is.
    pub fn slabs(&self) -> usize {
        self.slabs
    }

    /// `p` in cube coordinates (x and y in [0, 1), z in [0, slabs)), or `None` outside the
    /// frustum.
    #[inline]
    pub fn unit(&self, p: DVec3) -> Option<DVec3> {
        let d = p - self.eye;
        let z = d.dot(self.forward);
        if z.is_nan() || z < self.near {
            return None;
        }
        let q = DVec3::new(
            0.5 + 0.5 * d.dot(self.right) / (z * self.half_x),
            0.5 + 0.5 * d.dot(self.up) / (z * self.half_y),
            (z / self.near).ln() / self.log_step,
        );
        let inside = q.min_element() >= 0.0 && q.x < 1.0 && q.y < 1.0;
        (inside && q.z < self.slabs as f64).then_some(q)
    }

    /// The world point at cube coordinates `q`.
    pub fn world(&self, q: DVec3) -> DVec3 {
        let z = self.near * (q.z * self.log_step).exp();
        let x = (2.0 * q.x - 1.0) * self.half_x * z;
        let y = (2.0 * q.y - 1.0) * self.half_y * z;
        self.eye + self.right * x + self.up * y + self.forward * z
    }

    /// A ball around the piece of the frustum that the cube `lo .. lo + side` maps to: the
    /// piece is bounded by planes (through the eye, or across the view), so it is the convex
    /// hull of its eight corners, and a ball around them holds it.
    pub fn ball(&self, lo: DVec3, side: f64) -> (DVec3, f64) {
        let corners: [DVec3; 8] = std::array::from_fn(|k| {
            let o = DVec3::new((k & 1) as f64, ((k >> 1) & 1) as f64, ((k >> 2) & 1) as f64);
            self.world(lo + o * side)
        });
        let (mut a, mut b) = (corners[0], corners[0]);
        for c in &corners[1..] {
            a = a.min(*c);
            b = b.max(*c);
        }
        let center = 0.5 * (a + b);
        let r = corners
            .iter()
            .map(|c| (*c - center).length())
            .fold(0.0, f64::max);
        // Rounding of the corners' maps: a hair more.
        (center, r * (1.0 + 1e-9) + 1e-12 * center.length())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::util::SplitMix64;

    #[test]
    fn points_of_a_cell_lie_in_its_ball_and_map_back() {
        let camera = Camera {
            eye: DVec3::new(0.3, 1.0, 6.0),
            target: DVec3::new(0.0, 0.2, 0.0),
            up: DVec3::Y,
            fov_y: Some(50.0),
        };
        let bound = Bound {
            center: DVec3::ZERO,
            radius: 3.5,
        };
        let unbounded = Frustum::of(&camera, 1.5, None, 100.0).expect("a frustum");
        assert!(unbounded.slabs() > 4, "{} slabs", unbounded.slabs());
        let f = Frustum::of(&camera, 1.5, Some(bound), 100.0).expect("a frustum");
        let mut rng = SplitMix64::new(3);
        for k in 0..4000 {
            let f = if k % 2 == 0 { f } else { unbounded };
            let side = 0.5f64.powi((rng.unit() * 8.0) as i32);
            let slab = (rng.unit() * f.slabs() as f64).floor();
            let lo =
                DVec3::new(rng.unit(), rng.unit(), rng.unit()) * (1.0 - side) + DVec3::Z * slab;
            let (c, r) = f.ball(lo, side);
            let u = DVec3::new(rng.unit(), rng.unit(), rng.unit());
            let q = lo + u * side;
            let p = f.world(q);
            assert!(
                (p - c).length() <= r,
                "{q} of the cell at {lo} ({side}) off its ball"
            );
            let back = f.unit(p).expect("inside");
            assert!((back - q).length() < 1e-9, "{q} maps back to {back}");
        }
        // Every pixel's ray is in the frustum wherever it is in the bound.
        let cam = crate::trace::RayCamera::new(&camera, 30, 20);
        let mut inside = 0;
        for (i, j) in [(0, 0), (29, 0), (0, 19), (29, 19), (15, 10)] {
            let d = cam.ray(i, j);
            for k in 0..200 {
                let p = cam.eye + d * (k as f64 * 0.05);
                if (p - bound.center).length() < bound.radius {
                    assert!(f.unit(p).is_some(), "pixel {i},{j} at {p}");
                    inside += 1;
                }
            }
        }
        assert!(inside > 100);
    }
}
