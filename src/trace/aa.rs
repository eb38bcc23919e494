//! Antialiasing (Hart Sect. 3): cone tracing with covers, stratified supersampling, and
//! adaptive supersampling of the pixels the cone test finds on an edge.
//!
//! The cone of a pixel has the radius of the disk of the pixel's area, r(t) = t θ / √π.
//! The march takes the reference's steps (so a pixel without silhouettes in its cone renders
//! exactly as without antialiasing) and watches the unbounding spheres: while they fit inside
//! the cone (0 <= d < r) the smallest d / r is the representative of a near miss; when the
//! spheres grow out of the cone again, the near miss is shaded at its representative and
//! composited front to back with coverage α = Eq. 19. At a hit, the ray probes how deep it
//! goes: reaching the inner cover f = −r means full coverage (the usual case), otherwise the
//! hit is a grazing one with α = Eq. 19 at the deepest f, and the ray goes on behind it.

use super::camera::RayCamera;
use super::decide::{first_order, settle};
use super::march::{Closest, MarchParams, Outcome};
use super::shade::{Footprint, ShadeLight, shade, shade_cone};
use super::tracer::Tracer;
use crate::eval::blend::disk_coverage;
use crate::eval::tape::LANES;
use crate::eval::{Evaluator, gradient};
use glam::DVec3;
use std::fmt;

/// Most supersamples per pixel side.
pub const MAX_SAMPLES_PER_SIDE: u32 = 64;

#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum AaMode {
    None,
    Cone,
    /// Stratified N x N samples per pixel.
    Supersample(u32),
    /// Cone tracing, then N x N samples where the cone test or the neighbours find an edge.
    Adaptive(u32),
}

impl fmt::Display for AaMode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            AaMode::None => f.write_str("none"),
            AaMode::Cone => f.write_str("cone"),
            AaMode::Supersample(n) => write!(f, "ss:{n}"),
            AaMode::Adaptive(n) => write!(f, "adaptive:{n}"),
        }
    }
}

impl std::str::FromStr for AaMode {
    type Err = String;
    fn from_str(s: &str) -> Result<AaMode, String> {
        let rule = format!(
            "antialiasing is none, cone, ss:N or adaptive:N with N in [1, {MAX_SAMPLES_PER_SIDE}] (got \"{s}\")"
        );
        let n = |v: &str| match v.parse::<u32>() {
            Ok(n) if (1..=MAX_SAMPLES_PER_SIDE).contains(&n) => Ok(n),
            _ => Err(rule.clone()),
        };
        match s {
            "none" => Ok(AaMode::None),
            "cone" => Ok(AaMode::Cone),
            _ => match s.split_once(':') {
                Some(("ss", v)) => n(v).map(AaMode::Supersample),
                Some(("adaptive", v)) => n(v).map(AaMode::Adaptive),
                _ => Err(rule.clone()),
            },
        }
    }
}

/// What one pixel produced.
#[derive(Clone, Debug)]
pub struct PixelOut {
    /// Colour composited over the background (linear RGB).
    pub color: DVec3,
    /// Fraction of the pixel covered by geometry.
    pub alpha: f64,
    /// The pixel centre's primary ray (depth, steps and normal outputs).
    pub primary: super::march::March,
    pub normal: DVec3,
    /// The cone test saw a silhouette or grazing hit in this pixel.
    pub edge: bool,
}

/// Everything a pixel needs besides its evaluator.
pub struct PixelCtx<'a> {
    pub cam: &'a RayCamera,
    pub mp: MarchParams,
    pub lights: &'a [ShadeLight],
    pub background: DVec3,
    /// The root's value is an exact distance outside (no first-order correction needed).
    pub exact: bool,
    /// Where surfaces fade before the yonder sphere.
    pub horizon: super::yonder::Horizon,
}

impl PixelCtx<'_> {
    /// Cone radius per unit of distance: the disk of the pixel's area.
    pub fn cone_slope(&self) -> f64 {
        super::decide::cone_slope(&self.mp)
    }

    /// The pixel's footprint at distance `t` along its ray.
    fn footprint(&self, t: f64) -> Footprint {
        Footprint::at(t, self.mp.pixel_angle, self.cam.right, self.cam.up)
    }

    /// The part of a hit's pixel inside the yonder sphere (`yonder`): 1 but near it.
    fn yonder(&self, t: f64, dir: DVec3, n: DVec3) -> f64 {
        let p = self.cam.eye + dir * t;
        let (angle, far) = (self.mp.pixel_angle, self.mp.max_distance);
        self.horizon.coverage(p, (t, dir, n), angle, far)
    }
}

/// The plain pixel: the centre ray, shaded or background.
pub fn plain_pixel(cx: &PixelCtx, tr: &mut Tracer, i: u32, j: u32) -> PixelOut {
    let dir = cx.cam.ray(i, j);
    let m = tr.primary(cx.cam.eye, dir, &cx.mp);
    shade_pixel(cx, tr, dir, m)
}

/// `plain_pixel` of each of `pixels` (at most `LANES`), into `out`: their primary rays
/// marched together (`Tracer::primaries`).
pub fn plain_pixels(
    cx: &PixelCtx,
    tr: &mut Tracer,
    pixels: &[(u32, u32)],
    out: &mut Vec<PixelOut>,
) {
    let mut dirs = [DVec3::ZERO; LANES];
    let dirs = &mut dirs[..pixels.len()];
    for (d, &(i, j)) in dirs.iter_mut().zip(pixels) {
        *d = cx.cam.ray(i, j);
    }
    let marches = tr.primaries(cx.cam.eye, dirs, &cx.mp);
    out.clear();
    out.extend(
        dirs.iter()
            .zip(marches)
            .map(|(&dir, m)| shade_pixel(cx, tr, dir, m)),
    );
}

/// The pixel that the primary march `m` along `dir` shows.
fn shade_pixel(cx: &PixelCtx, tr: &mut Tracer, dir: DVec3, m: super::march::March) -> PixelOut {
    if m.outcome == Outcome::Hit {
        let p = cx.cam.eye + dir * m.t;
        let s = shade(tr, p, dir, m.t, m.inside, &cx.mp, cx.lights);
        let alpha = cx.yonder(m.t, dir, s.normal);
        PixelOut {
            color: s.color * alpha + cx.background * (1.0 - alpha),
            alpha,
            primary: m,
            normal: s.normal,
            edge: false,
        }
    } else {
        PixelOut {
            color: cx.background,
            alpha: 0.0,
            primary: m,
            normal: DVec3::ZERO,
            edge: false,
        }
    }
}

/// Stratified N x N supersampling; depth, steps and normal from the centre ray.
pub fn supersample_pixel(cx: &PixelCtx, tr: &mut Tracer, i: u32, j: u32, n: u32) -> PixelOut {
    let mut centre = plain_pixel(cx, tr, i, j);
    let (mut sum, mut covered) = (DVec3::ZERO, 0.0);
    for b in 0..n {
        for a in 0..n {
            let x = i as f64 + (a as f64 + 0.5) / n as f64;
            let y = j as f64 + (b as f64 + 0.5) / n as f64;
            let dir = cx.cam.dir_at(x, y);
            let m = tr.primary(cx.cam.eye, dir, &cx.mp);
            if m.outcome == Outcome::Hit {
                let p = cx.cam.eye + dir * m.t;
                let s = shade(tr, p, dir, m.t, m.inside, &cx.mp, cx.lights);
                let a = cx.yonder(m.t, dir, s.normal);
                sum += s.color * a + cx.background * (1.0 - a);
                covered += a;
            } else {
                sum += cx.background;
            }
        }
    }
    let k = (n * n) as f64;
    centre.color = sum / k;
    centre.alpha = covered / k;
    centre
}

struct Composite {
    color: DVec3,
    alpha: f64,
}

impl Composite {
    /// Porter-Duff "over", front to back.
    fn add(&mut self, color: DVec3, alpha: f64) {
        let a = alpha.clamp(0.0, 1.0) * (1.0 - self.alpha);
        self.color += color * a;
        self.alpha += a;
    }
}

/// Cone tracing with covers (see the module documentation). It watches every sphere of the
/// scene's own function, so it takes the plain march's steps, not the list march's.
pub fn cone_pixel(cx: &PixelCtx, tr: &mut Tracer, i: u32, j: u32) -> PixelOut {
    let dir = cx.cam.ray(i, j);
    let o = cx.cam.eye;
    let mp = &cx.mp;
    let k = cx.cone_slope();
    if tr.ev.eval(o) < 0.0 {
        // A camera inside a solid sees no silhouettes in the usual sense.
        return plain_pixel(cx, tr, i, j);
    }
    let ev = &mut tr.ev;
    let mut out = Composite {
        color: DVec3::ZERO,
        alpha: 0.0,
    };
    let mut primary: Option<super::march::March> = None;
    let mut normal = DVec3::ZERO;
    let mut edge = false;
    // The near miss under way: (d / r, t, d).
    let mut episode: Option<(f64, f64, f64)> = None;
    let mut t = 0.0;
    let mut steps = 0u32;
    // Set when the ray leaves a solid it grazed: the spheres inside the cone that follow belong
    // to the same silhouette, already composited.
    let mut leaving = false;
    // The step limit stopped the ray and `decide` could not settle it.
    let mut undecided = false;

    // Composites a near miss; returns whether it covered anything.
    let near_miss = |ev: &mut Evaluator, out: &mut Composite, (_, tr, d): (f64, f64, f64)| {
        let p = o + dir * tr;
        let r = k * tr;
        let h = mp.gradient_step(tr, p);
        let f = if cx.exact {
            d
        } else {
            first_order(ev, p, d, h)
        };
        let alpha = disk_coverage(f, r);
        if alpha > 0.0 {
            let s = shade_cone(ev, p, dir, tr, false, mp, cx.lights, cx.footprint(tr));
            out.add(s.color, alpha * cx.yonder(tr, dir, s.normal));
        }
        alpha > 0.0
    };

    while steps < mp.max_steps && out.alpha < 1.0 - 1e-9 {
        let mut p = o + dir * t;
        let d = ev.eval(p);
        steps += 1;
        if !d.is_finite() {
            break;
        }
        let mut hit_here = d < mp.threshold(t);
        let mut limited = false;
        if !hit_here && steps == mp.max_steps && primary.is_none() {
            // The step limit stopped the ray: decided at the closest approach of its near miss
            // or by the continuation (module `decide`), then probed and shaded as any hit.
            let closest = episode.map_or(Closest::NONE, |(_, t, d)| Closest { t, d });
            let (at, more) = settle(ev, (o, dir), t + d, closest, mp, cx.exact);
            steps += more.steps;
            if let Some(te) = at {
                (t, p, hit_here, limited) = (te, o + dir * te, true, true);
            } else {
                undecided = more.outcome == Outcome::StepLimit;
            }
        }
        let r = k * t;
        if hit_here {
            let hit = super::march::March {
                outcome: Outcome::Hit,
                t,
                steps,
                inside: false,
                closest: Closest::NONE,
                limited,
            };
            let first = primary.is_none();
            if first {
                primary = Some(hit);
            }
            // The approach to a hit is not a near miss: the hit supersedes it.
            episode = None;
            // Probe the chord: does the ray reach the inner cover f = −r?
            let (deepest, at, exit) = probe(ev, o, dir, t, r, mp);
            let alpha = if deepest <= -r {
                1.0
            } else {
                edge = true;
                let q = o + dir * at;
                let h = mp.gradient_step(at, q);
                disk_coverage(cross_section_distance(ev, q, dir, deepest, h), r)
            };
            let s = shade_cone(ev, p, dir, t, false, mp, cx.lights, cx.footprint(t));
            if first {
                normal = s.normal;
            }
            out.add(s.color, alpha * cx.yonder(t, dir, s.normal));
            match exit {
                Some(te) if alpha < 1.0 => {
                    t = te;
                    leaving = true;
                    continue;
                }
                _ => break,
            }
        }
        if leaving {
            leaving = d < r;
        } else if d < r {
            let ratio = d / r.max(1e-300);
            if episode.is_none_or(|e| ratio < e.0) {
                episode = Some((ratio, t, d));
            }
        } else if let Some(e) = episode.take() {
            edge |= near_miss(ev, &mut out, e);
        }
        t += d;
        if t > mp.max_distance {
            break;
        }
    }
    if let Some(e) = episode.take() {
        edge |= near_miss(ev, &mut out, e);
    }
    let primary = primary.unwrap_or(super::march::March {
        outcome: if undecided {
            Outcome::StepLimit
        } else {
            Outcome::Miss
        },
        t,
        steps,
        inside: false,
        closest: Closest::NONE,
        limited: steps >= mp.max_steps,
    });
    let alpha = out.alpha;
    PixelOut {
        color: out.color + cx.background * (1.0 - alpha),
        alpha,
        primary,
        normal,
        edge,
    }
}

/// From a hit at `t`, walks into the solid along the ray: the deepest value of f reached
/// (stopping once it is at or below −r), where it was reached, and where the ray leaves the
/// solid again (if it does within the walk).
fn probe(
    ev: &mut Evaluator,
    o: DVec3,
    dir: DVec3,
    t: f64,
    r: f64,
    mp: &MarchParams,
) -> (f64, f64, Option<f64>) {
    let mut s = t;
    let mut deepest: f64 = 0.0;
    let mut at = t;
    // Steps of at least r / 4 find the deepest f to within a small fraction of r (f is
    // smooth along a chord), and keep long grazing chords affordable.
    let floor = 0.25 * r.max(mp.threshold(t));
    for _ in 0..256 {
        let f = ev.eval(o + dir * s);
        if f < deepest {
            deepest = f;
            at = s;
        }
        if deepest <= -r {
            return (deepest, at, None);
        }
        if f > mp.threshold(s) && s > t {
            return (deepest, at, Some(s));
        }
        // Inside, |f| bounds the distance to the exit: a step of −f cannot pass it.
        s += (-f).max(floor);
    }
    (deepest.min(-r), at, None)
}

/// The signed distance within the cone's cross-section (the plane perpendicular to the ray)
/// from `p` to the surface, to first order: f / |∇f projected onto that plane|. At a sharp
/// silhouette edge the nearest face is not parallel to the ray, and f alone understates how
/// far inside the silhouette the ray passes.
fn cross_section_distance(ev: &mut Evaluator, p: DVec3, dir: DVec3, f: f64, h: f64) -> f64 {
    let g = gradient(ev, p, h);
    let perp = (g - dir * g.dot(dir)).length();
    if perp.is_finite() && perp > 1e-3 {
        f / perp
    } else {
        f
    }
}
