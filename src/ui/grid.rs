//! The viewport's ground grid and axes: drawn per pixel by the viewport's copy pass, which
//! has the preview's depth map, so surfaces in front hide them (a grid painted over the
//! image would show through every object). Changing them costs one copy, never a re-trace.

use crate::trace::RayCamera;
use bytemuck::{Pod, Zeroable};

/// The grid's camera and settings (the WGSL `Grid`).
#[repr(C)]
#[derive(Copy, Clone, Debug, Default, Pod, Zeroable)]
pub struct GridUniforms {
    /// xyz, w: tan(fov_y / 2).
    pub eye: [f32; 4],
    /// xyz, w: width / height.
    pub forward: [f32; 4],
    /// xyz, w: the angle one pixel subtends.
    pub right: [f32; 4],
    /// xyz, w: the grid's spacing in world units.
    pub up: [f32; 4],
    /// x: grid on, y: axes on, z: the scene's yonder distance, w: the grid's height.
    pub flags: [f32; 4],
}

impl GridUniforms {
    /// The grid lies at height `ground` (the scene's floor, where it has one).
    pub fn new(
        cam: &RayCamera,
        spacing: f64,
        ground: f64,
        (grid, axes): (bool, bool),
        max_distance: f64,
    ) -> Self {
        let v = |d: glam::DVec3, w: f64| [d.x as f32, d.y as f32, d.z as f32, w as f32];
        GridUniforms {
            eye: v(cam.eye, cam.h),
            forward: v(cam.forward, cam.width as f64 / cam.height as f64),
            right: v(cam.right, cam.pixel_angle),
            up: v(cam.up, spacing),
            flags: [
                grid as u8 as f32,
                axes as u8 as f32,
                max_distance as f32,
                ground as f32,
            ],
        }
    }

    pub fn any(&self) -> bool {
        self.flags[0] > 0.0 || self.flags[1] > 0.0
    }
}

/// The height of the scene's floor: a horizontal `plane` at the root or among the root's
/// children (the grid lies on it); 0 when there is none.
pub fn ground_height(root: &crate::scene::Node) -> f64 {
    use crate::scene::NodeKind;
    let plane = |n: &crate::scene::Node| match &n.kind {
        NodeKind::Plane { normal, offset } if normal.y.abs() > 0.999 => {
            Some(offset * normal.y.signum())
        }
        _ => None,
    };
    let kids = match &root.kind {
        NodeKind::Union { children } => children.as_slice(),
        _ => std::slice::from_ref(root),
    };
    plane(root)
        .or_else(|| kids.iter().find_map(plane))
        .unwrap_or(0.0)
}

/// The height of a floor: a plane of the root union (or the root) whose normal points up,
/// so that everything below it is solid.
pub fn floor_height(root: &crate::scene::Node) -> Option<f64> {
    use crate::scene::NodeKind;
    let floor = |n: &crate::scene::Node| match &n.kind {
        NodeKind::Plane { normal, offset } if normal.y > 0.999 => Some(*offset),
        _ => None,
    };
    match &root.kind {
        NodeKind::Union { children } => children.iter().find_map(floor),
        _ => floor(root),
    }
}

/// Grid lines a power of ten apart, about a fifth of the view's distance to its focus or
/// less (ten minor cells across what the view shows).
pub fn spacing_for(distance: f64) -> f64 {
    10f64.powf((distance.max(1e-6) * 0.5).log10().floor())
}

/// WGSL functions the copy pass calls: `overlay(c, x, y, depth)` returns the encoded colour
/// with the grid and axes laid over where the ground plane y = 0 (or an axis) lies in front
/// of the surface the pixel shows.
pub const OVERLAY_WGSL: &str = "
struct Grid {
    eye: vec4<f32>,
    forward: vec4<f32>,
    right: vec4<f32>,
    up: vec4<f32>,
    flags: vec4<f32>,
}

// How much of a line `d` away (world units) covers a pixel of footprint `fw`.
fn line_cover(d: f32, fw: f32) -> f32 {
    return clamp(1.0 - d / max(fw, 1e-9), 0.0, 1.0);
}

// Lines every `s` units along both ground axes, faded out before they alias.
fn grid_lines(q: vec2<f32>, s: f32, fw: f32) -> f32 {
    let g = abs(fract(q / s + vec2<f32>(0.5)) - vec2<f32>(0.5)) * s;
    let fade = clamp(1.0 - fw / (0.25 * s), 0.0, 1.0);
    return max(line_cover(g.x, fw), line_cover(g.y, fw)) * fade;
}

fn overlay(c: vec3<f32>, x: f32, y: f32, w: f32, h: f32, depth: f32) -> vec3<f32> {
    let u = (x / w * 2.0 - 1.0) * G.forward.w * G.eye.w;
    let v = (1.0 - y / h * 2.0) * G.eye.w;
    let dir = normalize(G.forward.xyz + G.right.xyz * u + G.up.xyz * v);
    let eye = G.eye.xyz;
    // A floor at y = 0 itself shows the grid: coincident depths count as in front.
    let far = min(depth * 1.001 + 1e-4, G.flags.z);
    var out = c;
    if (abs(dir.y) > 1e-6) {
        // The grid on the ground (the scene's floor), where it lies in front of the surface.
        let t = (G.flags.w - eye.y) / dir.y;
        if (G.flags.x > 0.0 && t > 0.0 && t < far) {
            let q = eye + dir * t;
            // The pixel's footprint on the ground, stretched at grazing angles.
            let fw = t * G.right.w / max(abs(dir.y), 0.05);
            let s = G.up.w;
            // Out to a hundred lines away (the footprint fades each level before that).
            let fade = clamp(1.0 - t / (100.0 * s), 0.0, 1.0);
            let a = max(0.35 * grid_lines(q.xz, s, fw), 0.6 * grid_lines(q.xz, 10.0 * s, fw));
            // Dark lines on light ground, light lines on dark.
            let lum = dot(out, vec3<f32>(0.2126, 0.7152, 0.0722));
            out = mix(out, vec3<f32>(select(0.85, 0.2, lum > 0.5)), a * fade);
        }
        // The x and z axes, in the plane y = 0.
        let t0 = -eye.y / dir.y;
        if (G.flags.y > 0.0 && t0 > 0.0 && t0 < far) {
            let q = eye + dir * t0;
            let fw = 1.5 * t0 * G.right.w / max(abs(dir.y), 0.05);
            out = mix(out, vec3<f32>(0.85, 0.25, 0.25), 0.85 * line_cover(abs(q.z), fw));
            out = mix(out, vec3<f32>(0.3, 0.45, 0.95), 0.85 * line_cover(abs(q.x), fw));
        }
    }
    // The y axis: the vertical line through the origin, where the ray passes nearest it.
    if (G.flags.y > 0.0) {
        let dxz = dir.xz;
        let l2 = dot(dxz, dxz);
        if (l2 > 1e-8) {
            let t = -dot(eye.xz, dxz) / l2;
            if (t > 0.0 && t < far) {
                let d = length(eye.xz + dxz * t);
                let fw = 1.5 * t * G.right.w / sqrt(l2);
                out = mix(out, vec3<f32>(0.35, 0.85, 0.35), 0.85 * line_cover(d, fw));
            }
        }
    }
    return out;
}
";

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spacing_is_a_power_of_ten_below_half_the_distance() {
        assert_eq!(spacing_for(5.0), 1.0);
        assert_eq!(spacing_for(30.0), 10.0);
        assert!((spacing_for(1.0) - 0.1).abs() < 1e-12);
        for d in [0.01, 0.7, 3.0, 19.0, 2e3] {
            let s = spacing_for(d);
            assert!(s <= d * 0.5 && s * 10.0 > d * 0.5, "{d}: {s}");
        }
    }

    #[test]
    fn the_overlay_is_valid_wgsl() {
        let src = format!(
            "{OVERLAY_WGSL}\n@group(0) @binding(0) var<uniform> G: Grid;\n\
             @compute @workgroup_size(1) fn main() {{ let c = overlay(vec3<f32>(0.0), 1.0, 1.0, 2.0, 2.0, 1.0); }}"
        );
        crate::compile::wgsl::validate(&src).unwrap();
    }
}
