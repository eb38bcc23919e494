//! Transform gizmos over the viewport: translate (axis arrows, plane squares), rotate
//! (rings) and scale (uniform, or per axis for nodes with per-axis sizes), in world or local
//! space. Drawn on egui's painter over the preview image: the handles are a few lines and
//! polygons whose hit tests and drag maths are plain functions of the camera, unit-tested
//! here. (transform-gizmo-egui has no release for egui 0.37 that builds with Rust 1.95,
//! and its core crate would need an adapter as large as this module.)

use crate::document::{Placement, euler_of};
use crate::trace::RayCamera;
use eframe::egui;
use glam::{DAffine3, DMat3, DVec3};

/// What a drag does.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Mode {
    #[default]
    Translate,
    Rotate,
    Scale,
}

/// The frame the handles' axes are in.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Space {
    #[default]
    World,
    Local,
}

/// A part of the gizmo under the pointer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Handle {
    /// Move along axis i.
    Axis(usize),
    /// Move in the plane whose normal is axis i.
    Plane(usize),
    /// Rotate about axis i.
    Ring(usize),
    /// Scale the transform uniformly.
    Uniform,
    /// Scale the node's own per-axis size (box half extents, ellipsoid radii) along axis i.
    Stretch(usize),
}

/// Snapping steps with Ctrl: 0.1 units, 15 degrees, 10 %.
pub const SNAP_MOVE: f64 = 0.1;
pub const SNAP_ANGLE_DEG: f64 = 15.0;
pub const SNAP_SCALE: f64 = 0.1;

/// Handle length on screen, in points; the pick tolerance around lines.
const SIZE_POINTS: f64 = 90.0;
const PICK_POINTS: f32 = 8.0;

/// The parameter along the line `axis_o + s axis_d` of its point closest to the ray
/// `o + t d`; `None` when the two are nearly parallel (the pointer's motion says nothing
/// about the axis there).
pub fn axis_param(o: DVec3, d: DVec3, axis_o: DVec3, axis_d: DVec3) -> Option<f64> {
    let (a, b, c) = (axis_d.dot(axis_d), axis_d.dot(d), d.dot(d));
    let w = axis_o - o;
    let (dd, e) = (axis_d.dot(w), d.dot(w));
    let denom = a * c - b * b;
    (denom > 1e-6 * a * c).then(|| (b * e - c * dd) / denom)
}

/// Where the ray `o + t d` (t > 0) meets the plane through `p0` with normal `n`.
pub fn plane_hit(o: DVec3, d: DVec3, p0: DVec3, n: DVec3) -> Option<DVec3> {
    let dn = d.dot(n);
    if dn.abs() < 1e-9 {
        return None;
    }
    let t = (p0 - o).dot(n) / dn;
    (t > 0.0).then(|| o + d * t)
}

/// The signed angle (radians, right-handed about `axis`) that turns `from` into `to`, both
/// taken in the plane normal to `axis`.
pub fn ring_angle(from: DVec3, to: DVec3, axis: DVec3) -> f64 {
    let a = axis.normalize_or_zero();
    let f = from - a * from.dot(a);
    let t = to - a * to.dot(a);
    f.cross(t).dot(a).atan2(f.dot(t))
}

/// `x` rounded to a multiple of `step`.
pub fn snap(x: f64, step: f64) -> f64 {
    (x / step).round() * step
}

/// The viewport's camera in the egui coordinates it is drawn at.
#[derive(Clone, Copy, Debug)]
pub struct View {
    pub cam: RayCamera,
    pub rect: egui::Rect,
}

impl View {
    /// The camera ray through a point of the screen (egui points).
    pub fn ray(&self, pos: egui::Pos2) -> (DVec3, DVec3) {
        let sx = self.cam.width as f64 / self.rect.width().max(1.0) as f64;
        let sy = self.cam.height as f64 / self.rect.height().max(1.0) as f64;
        let x = (pos.x - self.rect.min.x) as f64 * sx;
        let y = (pos.y - self.rect.min.y) as f64 * sy;
        (self.cam.eye, self.cam.dir_at(x, y))
    }

    /// Where a world point is drawn (egui points); `None` behind the camera.
    pub fn project(&self, p: DVec3) -> Option<egui::Pos2> {
        let c = &self.cam;
        let v = p - c.eye;
        let z = v.dot(c.forward);
        if z <= 1e-9 {
            return None;
        }
        let aspect = c.width as f64 / c.height as f64;
        let u = v.dot(c.right) / (z * aspect * c.h);
        let w = v.dot(c.up) / (z * c.h);
        Some(egui::pos2(
            self.rect.min.x + ((u + 1.0) * 0.5) as f32 * self.rect.width(),
            self.rect.min.y + ((1.0 - w) * 0.5) as f32 * self.rect.height(),
        ))
    }

    /// World units one screen point spans at the depth of `p`.
    pub fn units_per_point(&self, p: DVec3) -> f64 {
        let z = (p - self.cam.eye).dot(self.cam.forward).max(1e-9);
        z * 2.0 * self.cam.h / self.rect.height().max(1.0) as f64
    }
}

/// The gizmo's place: its centre and axes in the world, and the handles' world length.
#[derive(Clone, Copy, Debug)]
pub struct Frame {
    pub center: DVec3,
    pub axes: [DVec3; 3],
    pub size: f64,
}

impl Frame {
    /// The frame of a node placed by `own` under the transforms `world`, centred on `pivot`
    /// (in the placed node's space: its bounding sphere's centre): world axes, or the node's
    /// own rotated axes.
    pub fn new(
        view: &View,
        own: &Placement,
        world: &DAffine3,
        pivot: DVec3,
        space: Space,
    ) -> Frame {
        let center = world.transform_point3(own.affine().transform_point3(pivot));
        let axes = match space {
            Space::World => [DVec3::X, DVec3::Y, DVec3::Z],
            Space::Local => {
                let m = world.matrix3 * crate::linalg::euler_xyz_deg(own.rotate);
                [m.x_axis, m.y_axis, m.z_axis].map(|a| a.normalize_or(DVec3::X))
            }
        };
        Frame {
            center,
            axes,
            size: SIZE_POINTS * view.units_per_point(center),
        }
    }

    fn ring(&self, i: usize, n: usize) -> Vec<DVec3> {
        let (u, v) = (self.axes[(i + 1) % 3], self.axes[(i + 2) % 3]);
        (0..=n)
            .map(|k| {
                let a = k as f64 / n as f64 * std::f64::consts::TAU;
                self.center + (u * a.cos() + v * a.sin()) * self.size
            })
            .collect()
    }

    /// The corners of the plane square whose normal is axis i.
    fn square(&self, i: usize) -> [DVec3; 4] {
        let (u, v) = (
            self.axes[(i + 1) % 3] * self.size,
            self.axes[(i + 2) % 3] * self.size,
        );
        let c = self.center;
        let (a, b) = (0.25, 0.45);
        [
            c + u * a + v * a,
            c + u * b + v * a,
            c + u * b + v * b,
            c + u * a + v * b,
        ]
    }
}

fn segment_distance(p: egui::Pos2, a: egui::Pos2, b: egui::Pos2) -> f32 {
    let ab = b - a;
    let t = ((p - a).dot(ab) / ab.length_sq().max(1e-6)).clamp(0.0, 1.0);
    (a + ab * t - p).length()
}

fn inside(p: egui::Pos2, poly: &[egui::Pos2]) -> bool {
    let mut inside = false;
    for i in 0..poly.len() {
        let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
        if (a.y > p.y) != (b.y > p.y) && p.x < a.x + (p.y - a.y) / (b.y - a.y) * (b.x - a.x) {
            inside = !inside;
        }
    }
    inside
}

/// The handle under `pos`, if any. `stretch` says whether the node has per-axis sizes.
pub fn hit(view: &View, f: &Frame, mode: Mode, stretch: bool, pos: egui::Pos2) -> Option<Handle> {
    let c = view.project(f.center)?;
    let end = |i: usize| view.project(f.center + f.axes[i] * f.size);
    match mode {
        Mode::Translate => {
            for i in 0..3 {
                let sq: Option<Vec<egui::Pos2>> =
                    f.square(i).iter().map(|p| view.project(*p)).collect();
                if sq.is_some_and(|sq| inside(pos, &sq)) {
                    return Some(Handle::Plane(i));
                }
            }
            nearest_axis(c, end, pos).map(Handle::Axis)
        }
        Mode::Rotate => (0..3)
            .filter_map(|i| {
                let pts: Option<Vec<egui::Pos2>> =
                    f.ring(i, 48).iter().map(|p| view.project(*p)).collect();
                let pts = pts?;
                let d = pts
                    .windows(2)
                    .map(|w| segment_distance(pos, w[0], w[1]))
                    .fold(f32::INFINITY, f32::min);
                (d < PICK_POINTS).then_some((d, i))
            })
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .map(|(_, i)| Handle::Ring(i)),
        Mode::Scale => {
            if (pos - c).length() < 1.4 * PICK_POINTS {
                return Some(Handle::Uniform);
            }
            nearest_axis(c, end, pos).map(|i| {
                if stretch {
                    Handle::Stretch(i)
                } else {
                    Handle::Uniform
                }
            })
        }
    }
}

fn nearest_axis(
    c: egui::Pos2,
    end: impl Fn(usize) -> Option<egui::Pos2>,
    pos: egui::Pos2,
) -> Option<usize> {
    (0..3)
        .filter_map(|i| {
            let d = segment_distance(pos, c, end(i)?);
            (d < PICK_POINTS).then_some((d, i))
        })
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, i)| i)
}

/// A drag in progress: what was grabbed and everything as it was when it began, so each
/// frame's result is computed from the start (no drift) and Esc can restore it.
#[derive(Clone, Debug)]
pub struct Drag {
    pub handle: Handle,
    pub start: Placement,
    /// The transforms above the node's own.
    pub world: DAffine3,
    /// The point (in the placed node's space) that rotation and scale keep in place.
    pub pivot: DVec3,
    pub frame: Frame,
    pub start_pos: egui::Pos2,
    /// The node's per-axis size when the drag began (Stretch).
    pub start_size: Option<DVec3>,
    /// The undo key that merges the drag's edits.
    pub key: String,
    /// When the pointer first moved the node (for the drag-to-frame latency).
    pub moved: bool,
}

/// What a drag frame sets.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Edit {
    Place(Placement),
    Size(DVec3),
}

impl Drag {
    /// The edit for the pointer at `pos` (`snapping` with Ctrl).
    pub fn apply(&self, view: &View, pos: egui::Pos2, snapping: bool) -> Option<Edit> {
        let f = &self.frame;
        let (o0, d0) = view.ray(self.start_pos);
        let (o1, d1) = view.ray(pos);
        let parent = self.world.matrix3;
        let mut p = self.start;
        let c2 = view.project(f.center)?;
        match self.handle {
            Handle::Axis(i) => {
                let a = f.axes[i];
                let s0 = axis_param(o0, d0, f.center, a)?;
                let s1 = axis_param(o1, d1, f.center, a)?;
                let mut ds = s1 - s0;
                if snapping {
                    ds = snap(ds, SNAP_MOVE);
                }
                p.translate += parent.inverse() * (a * ds);
            }
            Handle::Plane(i) => {
                let h0 = plane_hit(o0, d0, f.center, f.axes[i])?;
                let h1 = plane_hit(o1, d1, f.center, f.axes[i])?;
                let mut dw = h1 - h0;
                if snapping {
                    let (u, v) = (f.axes[(i + 1) % 3], f.axes[(i + 2) % 3]);
                    dw = u * snap(dw.dot(u), SNAP_MOVE) + v * snap(dw.dot(v), SNAP_MOVE);
                }
                p.translate += parent.inverse() * dw;
            }
            Handle::Ring(i) => {
                let a = f.axes[i];
                let angle = match (
                    plane_hit(o0, d0, f.center, a),
                    plane_hit(o1, d1, f.center, a),
                ) {
                    // Seen nearly edge-on the plane hits run off to infinity: the angle
                    // about the centre on screen is steadier.
                    (Some(h0), Some(h1)) if d1.dot(a).abs() > 0.15 => {
                        ring_angle(h0 - f.center, h1 - f.center, a)
                    }
                    _ => {
                        let (u, v) = (self.start_pos - c2, pos - c2);
                        // Screen y points down: flip it for a right-handed angle.
                        let ccw = (-u.x * v.y + u.y * v.x) as f64;
                        let turn = ccw.atan2((u.x * v.x + u.y * v.y) as f64);
                        let toward = a.dot(view.cam.eye - f.center).signum();
                        turn * toward
                    }
                };
                let mut deg = angle.to_degrees();
                if snapping {
                    deg = snap(deg, SNAP_ANGLE_DEG);
                }
                let turn = DMat3::from_axis_angle(a, deg.to_radians());
                // The parent's linear part is a rotation times a uniform scale.
                let s = parent.determinant().cbrt();
                let pr = if s > 0.0 {
                    parent * (1.0 / s)
                } else {
                    DMat3::IDENTITY
                };
                let r = pr.transpose() * turn * pr * crate::linalg::euler_xyz_deg(p.rotate);
                p.rotate = euler_of(r);
            }
            Handle::Uniform => {
                let factor = self.factor(c2, pos, None, snapping);
                p.scale = (self.start.scale * factor).max(1e-4);
            }
            Handle::Stretch(i) => {
                // Sizes are about the node's own origin: no pivot to keep.
                let tip = view.project(f.center + f.axes[i] * f.size)?;
                let factor = self.factor(c2, pos, Some(tip - c2), snapping);
                let mut size = self.start_size?;
                size[i] = (size[i] * factor).max(1e-4);
                return Some(Edit::Size(size));
            }
        }
        // Rotation and scale turn about the pivot: keep its place in the parent's space.
        let before = self.start.affine().matrix3 * self.pivot;
        let after = p.affine().matrix3 * self.pivot;
        p.translate += before - after;
        Some(Edit::Place(p))
    }

    /// The scale factor from the pointer's distance to the centre on screen (along `dir`
    /// when given), relative to where the drag began.
    fn factor(
        &self,
        c: egui::Pos2,
        pos: egui::Pos2,
        dir: Option<egui::Vec2>,
        snapping: bool,
    ) -> f64 {
        let measure = |q: egui::Pos2| -> f64 {
            match dir {
                Some(d) => ((q - c).dot(d.normalized())) as f64,
                None => (q - c).length() as f64,
            }
        };
        let m0 = measure(self.start_pos);
        if m0.abs() < 2.0 {
            return 1.0;
        }
        let mut f = (measure(pos) / m0).max(0.01);
        if snapping {
            f = snap(f, SNAP_SCALE).max(SNAP_SCALE);
        }
        f
    }
}

/// Axis colours (x red, y green, z blue) and the highlight of the handle under the pointer.
const AXIS_COLORS: [egui::Color32; 3] = [
    egui::Color32::from_rgb(225, 65, 65),
    egui::Color32::from_rgb(90, 205, 80),
    egui::Color32::from_rgb(70, 125, 245),
];
const HOT: egui::Color32 = egui::Color32::from_rgb(255, 215, 0);

/// Draws the gizmo; `hot` is the handle under the pointer or being dragged.
pub fn draw(
    painter: &egui::Painter,
    view: &View,
    f: &Frame,
    mode: Mode,
    stretch: bool,
    hot: Option<Handle>,
) {
    let Some(c) = view.project(f.center) else {
        return;
    };
    let color = |i: usize, h: Handle| if hot == Some(h) { HOT } else { AXIS_COLORS[i] };
    let outline = egui::Stroke::new(1.0, egui::Color32::from_black_alpha(160));
    match mode {
        Mode::Translate => {
            for i in 0..3 {
                let sq: Option<Vec<egui::Pos2>> =
                    f.square(i).iter().map(|p| view.project(*p)).collect();
                if let Some(sq) = sq {
                    let fill = color(i, Handle::Plane(i)).gamma_multiply(0.45);
                    painter.add(egui::Shape::convex_polygon(sq, fill, outline));
                }
            }
            for i in 0..3 {
                let Some(e) = view.project(f.center + f.axes[i] * f.size) else {
                    continue;
                };
                let col = color(i, Handle::Axis(i));
                painter.line_segment([c, e], egui::Stroke::new(3.0, col));
                let dir = (e - c).normalized();
                let side = egui::vec2(-dir.y, dir.x) * 5.0;
                painter.add(egui::Shape::convex_polygon(
                    vec![e + dir * 12.0, e + side, e - side],
                    col,
                    outline,
                ));
            }
        }
        Mode::Rotate => {
            for i in 0..3 {
                let pts: Option<Vec<egui::Pos2>> =
                    f.ring(i, 64).iter().map(|p| view.project(*p)).collect();
                if let Some(pts) = pts {
                    let col = color(i, Handle::Ring(i));
                    painter.add(egui::Shape::line(pts, egui::Stroke::new(2.5, col)));
                }
            }
        }
        Mode::Scale => {
            for i in 0..3 {
                let Some(e) = view.project(f.center + f.axes[i] * f.size) else {
                    continue;
                };
                let h = if stretch {
                    Handle::Stretch(i)
                } else {
                    Handle::Uniform
                };
                let col = color(i, h);
                painter.line_segment([c, e], egui::Stroke::new(3.0, col));
                painter.rect(
                    egui::Rect::from_center_size(e, egui::vec2(9.0, 9.0)),
                    1.0,
                    col,
                    outline,
                    egui::StrokeKind::Outside,
                );
            }
            let col = if hot == Some(Handle::Uniform) {
                HOT
            } else {
                egui::Color32::from_gray(235)
            };
            painter.rect(
                egui::Rect::from_center_size(c, egui::vec2(12.0, 12.0)),
                2.0,
                col,
                outline,
                egui::StrokeKind::Outside,
            );
        }
    }
    painter.circle_filled(c, 3.0, egui::Color32::WHITE);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Camera;

    fn view() -> View {
        let cam = Camera {
            eye: DVec3::new(0.0, 0.0, 5.0),
            target: DVec3::ZERO,
            up: DVec3::Y,
            fov_y: Some(40.0),
        };
        View {
            cam: RayCamera::new(&cam, 800, 600),
            rect: egui::Rect::from_min_size(egui::pos2(100.0, 50.0), egui::vec2(400.0, 300.0)),
        }
    }

    #[test]
    fn closest_point_on_an_axis_follows_the_pointer() {
        let v = view();
        // A point on the x axis projects where the pointer is: the ray through it meets the
        // axis there (s = its x), whatever the depth.
        for x in [-1.5, 0.0, 0.7, 2.0] {
            let p = v.project(DVec3::new(x, 0.0, 0.0)).unwrap();
            let (o, d) = v.ray(p);
            let s = axis_param(o, d, DVec3::ZERO, DVec3::X).unwrap();
            assert!((s - x).abs() < 1e-4, "{x}: {s}");
        }
        // An axis seen end-on says nothing.
        assert!(
            axis_param(
                DVec3::new(0.0, 0.0, 5.0),
                DVec3::NEG_Z,
                DVec3::ZERO,
                DVec3::Z
            )
            .is_none()
        );
    }

    #[test]
    fn projection_and_rays_agree_and_scale_with_depth() {
        let v = view();
        for p in [DVec3::new(0.3, -0.4, 1.0), DVec3::new(-2.0, 1.0, -3.0)] {
            let s = v.project(p).unwrap();
            let (o, d) = v.ray(s);
            let t = (p - o).dot(d);
            assert!((o + d * t - p).length() < 1e-4 * (1.0 + t), "{p}");
        }
        // One point at distance 5 spans 2 tan(20 deg) 5 / 300 units.
        let u = v.units_per_point(DVec3::ZERO);
        assert!((u - 2.0 * 20f64.to_radians().tan() * 5.0 / 300.0).abs() < 1e-12);
        assert!(v.project(DVec3::new(0.0, 0.0, 6.0)).is_none(), "behind");
    }

    #[test]
    fn ring_angles_are_signed_about_the_axis() {
        let a = ring_angle(DVec3::X, DVec3::Y, DVec3::Z);
        assert!((a - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert!(
            (ring_angle(DVec3::Y, DVec3::X, DVec3::Z) + std::f64::consts::FRAC_PI_2).abs() < 1e-12
        );
        // Components along the axis do not count.
        let b = ring_angle(
            DVec3::new(1.0, 0.0, 3.0),
            DVec3::new(1.0, 1.0, -2.0),
            DVec3::Z,
        );
        assert!((b - std::f64::consts::FRAC_PI_4).abs() < 1e-12);
        assert_eq!(snap(0.26, 0.1), 0.30000000000000004);
        assert_eq!(snap(-22.0, 15.0), -15.0);
    }

    fn drag(handle: Handle, start_pos: egui::Pos2, v: &View) -> Drag {
        let own = Placement::default();
        let world = DAffine3::IDENTITY;
        Drag {
            handle,
            start: own,
            world,
            pivot: DVec3::ZERO,
            frame: Frame::new(v, &own, &world, DVec3::ZERO, Space::World),
            start_pos,
            start_size: Some(DVec3::new(0.4, 0.5, 0.6)),
            key: "t".into(),
            moved: false,
        }
    }

    #[test]
    fn dragging_the_x_arrow_moves_by_the_pointers_projected_motion() {
        let v = view();
        let c = v.project(DVec3::ZERO).unwrap();
        let d = drag(Handle::Axis(0), c + egui::vec2(40.0, 0.0), &v);
        // 50 points to the right at depth 5 (the axis is parallel to the image plane).
        let want = 50.0 * v.units_per_point(DVec3::ZERO);
        let Some(Edit::Place(p)) = d.apply(&v, c + egui::vec2(90.0, 0.0), false) else {
            panic!("a placement")
        };
        assert!((p.translate.x - want).abs() < 1e-9, "{}", p.translate);
        // Off the axis by 7 points the closest point barely moves (second order in the
        // offset: well under 1 %).
        let Some(Edit::Place(p)) = d.apply(&v, c + egui::vec2(90.0, 7.0), false) else {
            panic!("a placement")
        };
        assert!(
            (p.translate.x - want).abs() < 1e-2 * want,
            "{}",
            p.translate
        );
        assert!(p.translate.y.abs() < 1e-12 && p.translate.z.abs() < 1e-12);
        let Some(Edit::Place(s)) = d.apply(&v, c + egui::vec2(90.0, 7.0), true) else {
            panic!()
        };
        assert!((s.translate.x / SNAP_MOVE - (s.translate.x / SNAP_MOVE).round()).abs() < 1e-9);
        assert!((s.translate.x - want).abs() <= SNAP_MOVE / 2.0);
    }

    #[test]
    fn rings_rotate_and_snap_to_fifteen_degrees() {
        let v = view();
        let c = v.project(DVec3::ZERO).unwrap();
        // About z (toward the viewer): from the right to the top is +90 degrees.
        let d = drag(Handle::Ring(2), c + egui::vec2(60.0, 0.0), &v);
        let Some(Edit::Place(p)) = d.apply(&v, c + egui::vec2(0.0, -60.0), false) else {
            panic!()
        };
        assert!(
            (p.rotate - DVec3::new(0.0, 0.0, 90.0)).length() < 1e-6,
            "{}",
            p.rotate
        );
        let ang = 50f32.to_radians();
        let pos = c + egui::vec2(60.0 * ang.cos(), -60.0 * ang.sin());
        let Some(Edit::Place(s)) = d.apply(&v, pos, true) else {
            panic!()
        };
        assert!((s.rotate.z - 45.0).abs() < 1e-6, "{}", s.rotate);
    }

    #[test]
    fn rotation_and_scale_keep_the_pivot_in_place() {
        let v = view();
        let pivot = DVec3::new(0.3, -0.2, 0.1);
        let own = Placement {
            translate: DVec3::new(0.5, 0.0, 0.0),
            rotate: DVec3::new(10.0, 0.0, 0.0),
            scale: 1.5,
        };
        let mut d = drag(Handle::Ring(2), egui::Pos2::ZERO, &v);
        d.start = own;
        d.pivot = pivot;
        d.frame = Frame::new(&v, &own, &d.world, pivot, Space::World);
        let c = v.project(d.frame.center).unwrap();
        d.start_pos = c + egui::vec2(50.0, 0.0);
        let at = |p: &Placement| p.affine().transform_point3(pivot);
        for (handle, to) in [
            (Handle::Ring(2), c + egui::vec2(0.0, -50.0)),
            (Handle::Uniform, c + egui::vec2(80.0, 0.0)),
        ] {
            d.handle = handle;
            let Some(Edit::Place(p)) = d.apply(&v, to, false) else {
                panic!()
            };
            assert_ne!(p, own);
            assert!((at(&p) - at(&own)).length() < 1e-9, "{handle:?}: {p:?}");
        }
    }

    #[test]
    fn scale_follows_the_distance_to_the_centre() {
        let v = view();
        let c = v.project(DVec3::ZERO).unwrap();
        let d = drag(Handle::Uniform, c + egui::vec2(30.0, 40.0), &v);
        let Some(Edit::Place(p)) = d.apply(&v, c + egui::vec2(60.0, 80.0), false) else {
            panic!()
        };
        assert!((p.scale - 2.0).abs() < 1e-9);
        let Some(Edit::Place(s)) = d.apply(&v, c + egui::vec2(37.0, 50.0), true) else {
            panic!()
        };
        assert!(
            (s.scale - 1.2).abs() < 1e-9,
            "1.24 snaps to 1.2: {}",
            s.scale
        );
        // Per axis: along the projected y axis only (up on screen), the x motion ignored.
        let d = drag(Handle::Stretch(1), c + egui::vec2(0.0, -20.0), &v);
        let Some(Edit::Size(size)) = d.apply(&v, c + egui::vec2(15.0, -60.0), false) else {
            panic!()
        };
        assert!((size - DVec3::new(0.4, 1.5, 0.6)).length() < 1e-9, "{size}");
    }

    #[test]
    fn handles_are_found_under_the_pointer() {
        let v = view();
        let own = Placement::default();
        let f = Frame::new(&v, &own, &DAffine3::IDENTITY, DVec3::ZERO, Space::World);
        let c = v.project(DVec3::ZERO).unwrap();
        let on_x = v.project(DVec3::X * f.size * 0.8).unwrap();
        assert_eq!(
            hit(&v, &f, Mode::Translate, false, on_x),
            Some(Handle::Axis(0))
        );
        let on_y = v.project(DVec3::Y * f.size * 0.9).unwrap();
        assert_eq!(
            hit(&v, &f, Mode::Translate, false, on_y),
            Some(Handle::Axis(1))
        );
        let in_xy = v.project((DVec3::X + DVec3::Y) * f.size * 0.35).unwrap();
        assert_eq!(
            hit(&v, &f, Mode::Translate, false, in_xy),
            Some(Handle::Plane(2))
        );
        let on_ring = v.project(DVec3::new(0.6, 0.8, 0.0) * f.size).unwrap();
        assert_eq!(
            hit(&v, &f, Mode::Rotate, false, on_ring),
            Some(Handle::Ring(2))
        );
        assert_eq!(hit(&v, &f, Mode::Scale, false, c), Some(Handle::Uniform));
        assert_eq!(
            hit(&v, &f, Mode::Scale, true, on_x),
            Some(Handle::Stretch(0))
        );
        assert_eq!(hit(&v, &f, Mode::Scale, false, on_x), Some(Handle::Uniform));
        assert_eq!(
            hit(&v, &f, Mode::Translate, false, c + egui::vec2(200.0, 100.0)),
            None
        );
    }
}
