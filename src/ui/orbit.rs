//! The viewport's orbit camera: yaw and pitch around a target (the document's camera is
//! separate and set from it on request).

use crate::scene::Camera;
use glam::DVec3;

#[derive(Clone, Debug, PartialEq)]
pub struct Orbit {
    pub target: DVec3,
    pub distance: f64,
    pub yaw: f64,
    pub pitch: f64,
    pub up: DVec3,
    pub fov_y: Option<f64>,
}

impl Orbit {
    pub fn from_camera(c: &Camera) -> Orbit {
        let d = c.eye - c.target;
        let distance = d.length().max(1e-6);
        Orbit {
            target: c.target,
            distance,
            yaw: d.x.atan2(d.z),
            pitch: (d.y / distance).clamp(-1.0, 1.0).asin(),
            up: DVec3::Y,
            fov_y: c.fov_y,
        }
    }

    pub fn camera(&self) -> Camera {
        let dir = DVec3::new(
            self.pitch.cos() * self.yaw.sin(),
            self.pitch.sin(),
            self.pitch.cos() * self.yaw.cos(),
        );
        Camera {
            eye: self.target + dir * self.distance,
            target: self.target,
            up: self.up,
            fov_y: self.fov_y,
        }
    }

    /// The vertical field of view in degrees (the format's default when unset).
    pub fn fov_deg(&self) -> f64 {
        self.fov_y.unwrap_or(40.0)
    }

    pub fn orbit(&mut self, dx: f64, dy: f64) {
        self.yaw -= dx * 0.01;
        self.pitch = (self.pitch + dy * 0.01).clamp(-1.55, 1.55);
    }

    /// Keeps an orbit that started above the floor at height `floor` (a solid below it)
    /// from passing under it: below lie only the floor's inside and the sky's back, where a
    /// new user loses the scene within a short drag. The eye stops a hundredth of the
    /// distance above it. An orbit that started below (the Bottom view) is left alone.
    pub fn stay_above(&mut self, before: &Orbit, floor: f64) {
        let margin = 0.01 * self.distance;
        let above = |o: &Orbit| o.camera().eye.y >= floor;
        if !above(before) || above(self) && self.camera().eye.y >= floor + margin {
            return;
        }
        if self.target.y <= floor + margin {
            return;
        }
        let lowest = ((floor + margin - self.target.y) / self.distance).clamp(-1.0, 1.0);
        self.pitch = self.pitch.max(lowest.asin());
    }

    pub fn pan(&mut self, dx: f64, dy: f64) {
        let c = self.camera();
        let f = (c.target - c.eye).normalize();
        let r = f.cross(self.up).normalize_or_zero();
        let u = r.cross(f);
        let s = self.distance * 0.002;
        self.target += (-r * dx + u * dy) * s;
    }

    pub fn zoom(&mut self, amount: f64) {
        self.distance = (self.distance * (-amount * 0.002).exp()).clamp(1e-4, 1e6);
    }
}
