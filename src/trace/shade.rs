//! Shading of a hit: Lambert plus Blinn-Phong highlights for directional and point lights,
//! with hard shadows or soft shadows whose penumbra is the minimum of d / (k t) along the
//! shadow ray.

use super::cone_shadow::{Bundle, cone_shadow};
use super::golden::golden_min;
use super::list_march::ListMarch;
use super::march::MarchParams;
use super::segment_march::SegmentMarch;
use super::tracer::Tracer;
use crate::eval::{Evaluator, gradient, unit_or};
use crate::scene::{Light, LightKind};
use glam::DVec3;

/// Sky-like ambient term (scaled by 0.5 + 0.5 n_y).
pub const AMBIENT: f64 = 0.12;
pub const SPECULAR: f64 = 0.25;
pub const SHININESS: i32 = 48;

#[derive(Clone, Debug)]
pub struct ShadeLight {
    /// Direction towards a directional light, or the position of a point light.
    pub kind: LightKind,
    pub radiance: DVec3,
    pub softness: f64,
}

impl ShadeLight {
    pub fn from_scene(l: &Light) -> ShadeLight {
        let kind = match l.kind {
            LightKind::Directional { direction } => LightKind::Directional {
                direction: direction.normalize(),
            },
            ref k => k.clone(),
        };
        ShadeLight {
            kind,
            radiance: l.color() * l.intensity(),
            softness: l.softness(),
        }
    }
}

/// The hit's normal `n`, turned to face the eye where it points away (n · dir > 0).
///
/// The surface a ray meets from outside faces it, but central differences at a crease
/// (the edge a difference or intersection cuts, within the differences' spacing of it) mix
/// the gradients of both sides, and can point away from the eye: such a pixel was shaded as
/// the far side of the surface, with no light and almost no ambient, a black dot on the edge.
/// Its component along the ray is dropped, the rest kept: the pixel is shaded as a
/// silhouette seen from the same side. Normals that face the eye, grazing ones included,
/// are left alone (the yonder fade reads how much a ground plane is grazed).
pub fn facing(n: DVec3, dir: DVec3) -> DVec3 {
    let along = n.dot(dir);
    if along <= 0.0 {
        return n;
    }
    (n - dir * along).try_normalize().unwrap_or(-dir)
}

/// What shading a hit produced.
pub struct Shaded {
    pub color: DVec3,
    pub normal: DVec3,
}

/// Shades the hit at `p` (ray parameter `t`, direction `dir`). Hard shadow rays take the
/// tracer's segment tracing or its object-list march where they apply.
pub fn shade(
    tr: &mut Tracer,
    p: DVec3,
    dir: DVec3,
    t: f64,
    inside: bool,
    mp: &MarchParams,
    lights: &[ShadeLight],
) -> Shaded {
    let route = match (tr.segment.as_mut(), tr.list.as_mut()) {
        (Some(seg), _) => Some(Route::Segment(seg)),
        (None, Some(list)) => Some(Route::List(list)),
        (None, None) => None,
    };
    shade_with(&mut tr.ev, route, (p, dir, t, inside), mp, lights, None)
}

/// A faster route than the scene's evaluator: for hard shadow rays (segment tracing or the
/// object list), and for a hit's normal and colour (the soft grid's keys or the object list).
enum Route<'a, 'p> {
    Segment(&'a mut SegmentMarch<'p>),
    List(&'a mut ListMarch<'p>),
}

impl Route<'_, '_> {
    /// Whether the shadow ray is blocked, or `None` where the route does not apply.
    fn blocked(
        &mut self,
        (origin, dir, max_t): (DVec3, DVec3, f64),
        eps: f64,
        steps: u32,
    ) -> Option<bool> {
        match self {
            Route::Segment(seg) => seg.blocked(origin, dir, max_t, eps, steps),
            Route::List(list) => list.blocked(origin, dir, max_t, eps, steps),
        }
    }

    /// The scene's gradient (central differences of spacing `h`) and colour at `p`, where
    /// the route finds them faster than the scene's evaluator.
    fn gradient_and_color(&mut self, p: DVec3, h: f64) -> Option<(DVec3, DVec3)> {
        match self {
            Route::Segment(seg) => seg.gradient_and_color(p, h),
            Route::List(list) => Some((list.gradient(p, h), list.color(p)?)),
        }
    }
}

/// A pixel's footprint at a hit: its cone's radius and its square's half sides there.
#[derive(Copy, Clone, Debug)]
pub struct Footprint {
    pub radius: f64,
    pub half_sides: [DVec3; 2],
}

impl Footprint {
    /// The footprint at distance `t` of a pixel subtending `pixel_angle`, whose sides run
    /// along the camera's `right` and `up`: the cone of the pixel's area (radius
    /// pixel_angle t / √π) and the square of side pixel_angle t.
    pub fn at(t: f64, pixel_angle: f64, right: DVec3, up: DVec3) -> Footprint {
        let side = pixel_angle * t;
        Footprint {
            radius: side / std::f64::consts::PI.sqrt(),
            half_sides: [right * (0.5 * side), up * (0.5 * side)],
        }
    }
}

/// As [`shade`], mixing the colours of CSG edges within the footprint's cone at `p`, and
/// antialiasing hard shadows over the footprint (`cone_shadow`).
#[allow(clippy::too_many_arguments)]
pub fn shade_cone(
    ev: &mut Evaluator,
    p: DVec3,
    dir: DVec3,
    t: f64,
    inside: bool,
    mp: &MarchParams,
    lights: &[ShadeLight],
    footprint: Footprint,
) -> Shaded {
    shade_with(ev, None, (p, dir, t, inside), mp, lights, Some(footprint))
}

fn shade_with(
    ev: &mut Evaluator,
    mut route: Option<Route>,
    (p, dir, t, inside): (DVec3, DVec3, f64, bool),
    mp: &MarchParams,
    lights: &[ShadeLight],
    footprint: Option<Footprint>,
) -> Shaded {
    let cone = footprint.map_or(0.0, |f| f.radius);
    let h = mp.gradient_step(t, p);
    let fast = match route.as_mut() {
        Some(r) if cone <= 0.0 => r.gradient_and_color(p, h),
        _ => None,
    };
    let (g, albedo) = fast.unwrap_or_else(|| (gradient(ev, p, h), ev.eval_color_cone(p, cone).1));
    let mut n = unit_or(g, -dir);
    if inside {
        n = -n;
    }
    let n = facing(n, dir);
    let eps = mp.threshold(t);
    let origin = p + n * (4.0 * eps).max(2.0 * h);
    let mut color = albedo * (AMBIENT * (0.5 + 0.5 * n.y));
    for l in lights {
        let (to_light, dist) = match l.kind {
            LightKind::Directional { direction } => (-direction, mp.max_distance),
            LightKind::Point { position } => {
                let v = position - p;
                let d = v.length();
                if d == 0.0 {
                    continue;
                }
                (v / d, d)
            }
        };
        let ndl = n.dot(to_light);
        if ndl <= 0.0 {
            continue;
        }
        let hard = match route.as_mut() {
            Some(r) if l.softness <= 0.0 => r.blocked((origin, to_light, dist), eps, mp.max_steps),
            _ => None,
        };
        let point = matches!(l.kind, LightKind::Point { .. });
        let vis = match hard {
            Some(blocked) => f64::from(u8::from(!blocked)),
            None if cone > 0.0 && l.softness <= 0.0 => {
                let bundle = Bundle {
                    radius: cone,
                    half_sides: footprint.map_or([DVec3::ZERO; 2], |f| f.half_sides),
                    normal: n,
                    view: dir,
                    point,
                    h,
                };
                cone_shadow(ev, (origin, to_light, dist), eps, bundle, mp.max_steps)
            }
            None => shadow(ev, origin, to_light, dist, eps, l.softness, mp.max_steps),
        };
        if vis <= 0.0 {
            continue;
        }
        let half = (to_light - dir).normalize_or_zero();
        let spec = SPECULAR * n.dot(half).max(0.0).powi(SHININESS);
        color += l.radiance * (albedo * ndl + DVec3::splat(spec)) * vis;
    }
    Shaded { color, normal: n }
}

/// Visibility of a light along a shadow ray in [0, 1]: 0 where the ray hits the surface,
/// and with `softness` > 0 the penumbra factor min over the ray of d / (softness · t). The
/// samples alone fall differently from pixel to pixel, so their minimum jumps and draws
/// contour rings across penumbrae (inside the default scene's carved cube); each local
/// minimum of the sampled ratio that could lower the factor is searched between its
/// neighbours for the true one (`golden_min`), on the scene's own values
/// (`Evaluator::eval_scene`: an acceleration's lower bounds would darken it).
pub fn shadow(
    ev: &mut Evaluator,
    origin: DVec3,
    dir: DVec3,
    max_t: f64,
    eps: f64,
    softness: f64,
    max_steps: u32,
) -> f64 {
    let mut vis: f64 = 1.0;
    let mut t = 0.0;
    // The two samples before this one: (t, d / (softness t)).
    let (mut older, mut last) = ((0.0f64, f64::INFINITY), (0.0f64, f64::INFINITY));
    for _ in 0..max_steps {
        let q = origin + dir * t;
        let mut d = ev.eval(q);
        if d < eps || (softness > 0.0 && t > 0.0 && d < 2.0 * vis * softness * t) {
            d = ev.eval_scene(q);
        }
        if !d.is_finite() || d < eps {
            return 0.0;
        }
        if softness > 0.0 && t > 0.0 {
            let ratio = d / (softness * t);
            vis = vis.min(ratio);
            if last.1 <= older.1 && last.1 < ratio && last.1 < 2.0 * vis {
                // The last sample is a local minimum of the ratio: the true one lies
                // between its neighbours.
                let f = |s: f64| ev.eval_scene(origin + dir * s) / (softness * s.max(1e-300));
                vis = vis.min(golden_min(f, (older.0.max(1e-9 * t), t), last).1);
            }
            (older, last) = (last, (t, ratio));
        }
        t += d;
        if t >= max_t {
            break;
        }
    }
    vis.clamp(0.0, 1.0)
}
