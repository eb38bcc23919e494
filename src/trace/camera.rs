//! The pinhole camera of SCENE_FORMAT.md, implemented exactly so that other tools can check
//! depth maps.

use crate::scene::Camera;
use glam::DVec3;

#[derive(Copy, Clone, Debug)]
pub struct RayCamera {
    pub eye: DVec3,
    pub forward: DVec3,
    pub right: DVec3,
    pub up: DVec3,
    /// tan(fov_y / 2).
    pub h: f64,
    pub width: u32,
    pub height: u32,
    /// 2 tan(fov_y / 2) / height: the angle one pixel subtends (the epsilon rule's footprint).
    pub pixel_angle: f64,
}

impl RayCamera {
    pub fn new(c: &Camera, width: u32, height: u32) -> RayCamera {
        let (forward, right, up, h) = c.basis();
        RayCamera {
            eye: c.eye,
            forward,
            right,
            up,
            h,
            width,
            height,
            pixel_angle: 2.0 * h / height as f64,
        }
    }

    /// Unit direction through image position (x, y) in pixels (pixel centres at i + 0.5).
    #[inline]
    pub fn dir_at(&self, x: f64, y: f64) -> DVec3 {
        let a = self.width as f64 / self.height as f64;
        let u = (x / self.width as f64 * 2.0 - 1.0) * a * self.h;
        let v = (1.0 - y / self.height as f64 * 2.0) * self.h;
        (self.forward + self.right * u + self.up * v).normalize()
    }

    /// Unit direction of the centre of pixel column `i`, row `j` (row 0 at the top).
    #[inline]
    pub fn ray(&self, i: u32, j: u32) -> DVec3 {
        self.dir_at(i as f64 + 0.5, j as f64 + 0.5)
    }
}
