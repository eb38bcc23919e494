// The GPU preview's sphere tracer: the CPU reference's camera, epsilon rule, yonder sphere,
// step counting and shading model (src/trace), in f32. The generator (src/compile/wgsl.rs)
// prepends the Frame struct, the bindings, `sdf` and `sdf_color`, and removes the blocks a
// scene does not need (`// needs:` as in the other files).
// Keep in sync with src/trace/march.rs, src/trace/shade.rs and src/gpu/heat.rs.

fn threshold(t: f32, p: vec3<f32>) -> f32 {
    // The reference's rule, floored at a few f32 ulps of the position.
    return max(max(F.epsilon * t * F.pixel_angle, 1e-7), 4.8e-7 * length(p));
}

// A ray's march state between dispatches (RAYS.rays, one per ray of the tile); the
// functions below advance it through a pointer to the kernel's local copy. Each dispatch
// advances every unfinished ray by at most F.budget scene evaluations, so no invocation runs
// long on any scene: llvmpipe stops every loop of an invocation after 65,535 iterations in
// all, and real GPUs' watchdogs end long dispatches.
// needs: PHASE_MARCH, PHASE_NORMAL, PHASE_COLOR, PHASE_SHADOW, PHASE_DONE, RAY_INSIDE, RAY_HIT, RAY_NEAR, CONE_SLOPE
struct Ray {
    // The normal's difference sum while sampling it, then the normal.
    g: vec3<f32>,
    // Primary ray parameter.
    t: f32,
    // Light reaching the hit, to be multiplied by its albedo: the ambient term plus each
    // light's radiance x n.l x visibility. The albedo is evaluated once, as the ray ends.
    lit: vec3<f32>,
    // Shadow ray parameter.
    st: f32,
    // The background for a miss; for a hit the specular sum, then the final colour.
    color: vec3<f32>,
    // Shadow visibility so far.
    vis: f32,
    // Primary evaluations, with 0x80000000 for a step-limit ray.
    steps: u32,
    // PHASE_* | RAY_INSIDE.
    phase: u32,
    // Normal sample (0-5) or light index.
    sub: u32,
    leaf: u32,
    // Shadow evaluations of the current light.
    ss: u32,
    // The march's closest approach (smallest d / t; near_t 0 before the first step), where a
    // ray the step limit stops is decided (src/trace/decide.rs). During a soft shadow ray:
    // the penumbra ratios d / (k s) of its two samples before this one.
    near_t: f32,
    near_d: f32,
    // A soft shadow ray's search for the least ratio between samples (RAY_REFINE): where
    // the march resumes, the bracket, and its retained point with that point's ratio.
    resume: f32,
    lo: f32,
    hi: f32,
    x: f32,
    fx: f32,
}

struct RayBuffer {
    // Rays a dispatch left unfinished (the renderer clears it before each dispatch).
    unfinished: atomic<u32>,
    pad0: u32,
    pad1: u32,
    pad2: u32,
    rays: array<Ray>,
}

const PHASE_MARCH: u32 = 0u;
const PHASE_NORMAL: u32 = 1u;
const PHASE_COLOR: u32 = 2u;
const PHASE_SHADOW: u32 = 3u;
const PHASE_DONE: u32 = 4u;
const RAY_INSIDE: u32 = 256u;
// The primary ray hit (it went on to the normal).
const RAY_HIT: u32 = 512u;
// The hit is the closest approach of a ray the step limit stopped: it stands once the
// normal's samples confirm the surface within the pixel's cone there.
const RAY_NEAR: u32 = 1024u;
// A soft shadow ray searches for the least penumbra ratio between two samples; the search's
// step count is in bits 12-15.
const RAY_REFINE: u32 = 2048u;
const REFINE_STEPS: u32 = 10u;
const GOLDEN: f32 = 0.618034;
// The pixel cone's radius per unit of distance over the pixel angle: 1 / sqrt(pi).
const CONE_SLOPE: f32 = 0.5641896;

fn phase(r: ptr<function, Ray>) -> u32 {
    return (*r).phase & 255u;
}

fn set_phase(r: ptr<function, Ray>, ph: u32) {
    (*r).phase = ((*r).phase & ~255u) | ph;
}

// Offset of normal sample `a` (+x, -x, +y, -y, +z, -z) at spacing h.
fn normal_offset(a: u32, h: f32) -> vec3<f32> {
    var o = vec3<f32>(0.0);
    let s = select(-1.0, 1.0, (a & 1u) == 0u);
    if (a < 2u) {
        o.x = s * h;
    } else if (a < 4u) {
        o.y = s * h;
    } else {
        o.z = s * h;
    }
    return o;
}

// The normals' difference spacing at the hit (the reference's rule).
fn normal_h(r: ptr<function, Ray>, p: vec3<f32>) -> f32 {
    return max(0.1 * (*r).t * F.pixel_angle, 1e-5 * (1.0 + length(p)));
}

struct LightRay {
    dir: vec3<f32>,
    dist: f32,
    ndl: f32,
}

// Light i seen from p with normal n.
fn light_ray(i: u32, p: vec3<f32>, n: vec3<f32>) -> LightRay {
    let a = L[3u * i];
    let b = L[3u * i + 1u];
    var to_light = -b.xyz;
    var dist = F.max_distance;
    if (a.x > 0.5) {
        let v = b.xyz - p;
        dist = length(v);
        if (dist == 0.0) {
            return LightRay(vec3<f32>(0.0), 0.0, 0.0);
        }
        to_light = v / dist;
    }
    return LightRay(to_light, dist, dot(n, to_light));
}

// Where the shadow rays of the hit start: off the surface by the epsilon rule and the
// normals' spacing.
fn shadow_origin(r: ptr<function, Ray>, p: vec3<f32>) -> vec3<f32> {
    let eps = threshold((*r).t, p);
    return p + (*r).g * max(4.0 * eps, 2.0 * normal_h(r, p));
}

// Starts the shadow ray of the first light from `i` on that faces the hit, or finishes.
// needs: LightRay, light_ray
fn next_light(r: ptr<function, Ray>, i: u32, p: vec3<f32>) {
    //LIGHTS_BEGIN
    for (var j = i; j < F.light_count; j = j + 1u) {
        let lr = light_ray(j, p, (*r).g);
        if (lr.ndl > 0.0) {
            set_phase(r, PHASE_SHADOW);
            (*r).sub = j;
            (*r).st = 0.0;
            (*r).vis = 1.0;
            (*r).ss = 0u;
            (*r).near_t = 3.0e38;
            (*r).near_d = 3.0e38;
            return;
        }
    }
    //LIGHTS_END
    set_phase(r, PHASE_DONE);
}

// The current stage of a ray as a ray of its own, evaluating the scene at o + v s: the
// march (the eye ray, s = t), a normal sample (o the hit, v the sample's offset, s = 1) or
// a shadow ray (from off the hit toward the light, s = st). Rebuilt from the Ray at each
// change of stage, so that the loop over evaluations keeps only this in locals.
struct Stage {
    o: vec3<f32>,
    s: f32,
    v: vec3<f32>,
    // The normal's spacing, or the shadow ray's epsilon.
    h: f32,
    // The shadow ray's softness and length.
    soft: f32,
    dist: f32,
}

// The stage the ray is in, from its state (at the start of a dispatch, or after a change).
// needs: Stage, normal_offset, normal_h, light_ray, shadow_origin, threshold, phase
fn enter_stage(r: ptr<function, Ray>, dir: vec3<f32>) -> Stage {
    let ph = phase(r);
    let hit = F.eye.xyz + dir * (*r).t;
    var g = Stage(F.eye.xyz, (*r).t, dir, 0.0, 0.0, 0.0);
    if (ph == PHASE_NORMAL) {
        let h = normal_h(r, hit);
        g = Stage(hit, 1.0, normal_offset((*r).sub, h), h, 0.0, 0.0);
    }
    //LIGHTS_BEGIN
    if (ph == PHASE_SHADOW) {
        let i = (*r).sub;
        let lr = light_ray(i, hit, (*r).g);
        let eps = threshold((*r).t, hit);
        g = Stage(shadow_origin(r, hit), (*r).st, lr.dir, eps, L[3u * i].y, lr.dist);
    }
    //LIGHTS_END
    return g;
}

// One evaluation's worth of the current stage, d0 being the scene at q = o + v s (the
// reference's march, Hart Fig. 1 with the epsilon rule and the yonder sphere; central
// differences for the normal; its soft shadow). True when the stage has ended: a hit, a
// miss or the step limit; the sixth normal sample; a decided shadow ray. Cheap: every lane
// of a SIMD group runs it after every evaluation.
// needs: Stage, threshold, normal_offset, phase, RAY_REFINE, REFINE_STEPS, GOLDEN
fn stage_step(r: ptr<function, Ray>, g: ptr<function, Stage>, d0: f32, q: vec3<f32>) -> bool {
    let ph = phase(r);
    if (ph == PHASE_MARCH) {
        let steps = (*r).steps + 1u;
        (*r).steps = steps;
        if (steps == 1u && d0 < 0.0) {
            (*r).phase = (*r).phase | RAY_INSIDE;
        }
        let d = select(d0, -d0, ((*r).phase & RAY_INSIDE) != 0u);
        if (d < threshold((*g).s, q)) {
            (*r).phase = (*r).phase | RAY_HIT;
            return true;
        }
        if ((*g).s > 0.0 && ((*r).near_t == 0.0 || d * (*r).near_t < (*r).near_d * (*g).s)) {
            (*r).near_t = (*g).s;
            (*r).near_d = d;
        }
        (*g).s = (*g).s + d;
        if ((*g).s > F.max_distance) {
            return true;
        }
        if (steps >= F.max_steps) {
            if ((*r).near_t > 0.0 && (*r).near_d < CONE_SLOPE * F.pixel_angle * (*r).near_t) {
                // Stopped by the step limit within a pixel's cone of a surface: decided at
                // the closest approach if the normal's samples confirm it (finish_normal).
                (*g).s = (*r).near_t;
                (*r).phase = (*r).phase | RAY_HIT | RAY_NEAR;
            }
            return true;
        }
        return false;
    }
    if (ph == PHASE_NORMAL) {
        let h = (*g).h;
        (*r).g = (*r).g + (*g).v * (d0 / h);
        (*r).sub = (*r).sub + 1u;
        (*g).v = normal_offset((*r).sub, h);
        return (*r).sub == 6u;
    }
    //LIGHTS_BEGIN
    (*r).ss = (*r).ss + 1u;
    let k = (*g).soft;
    if (((*r).phase & RAY_REFINE) != 0u) {
        // A step of the golden-section search (src/trace/cone_shadow.rs, golden_min) for
        // the least ratio between two samples: the probe against the retained point.
        let y = (*g).s;
        let fy = d0 / (k * max(y, 1.0e-30));
        (*r).vis = min((*r).vis, fy);
        let n = ((*r).phase >> 12u) & 15u;
        if (n == 0u) {
            (*r).x = y;
            (*r).fx = fy;
        } else {
            let y_low = y < (*r).x;
            let keep_y = fy < (*r).fx;
            // The bracket shrinks to the side of the lower point.
            if (keep_y == y_low) {
                (*r).hi = select(y, (*r).x, y_low);
            } else {
                (*r).lo = select((*r).x, y, y_low);
            }
            if (keep_y) {
                (*r).x = y;
                (*r).fx = fy;
            }
        }
        if (n + 1u >= REFINE_STEPS) {
            (*r).phase = (*r).phase & ~(RAY_REFINE | (15u << 12u));
            (*g).s = (*r).resume;
        } else {
            (*r).phase = ((*r).phase & ~(15u << 12u)) | ((n + 1u) << 12u);
            (*g).s = (*r).lo + (*r).hi - (*r).x;
        }
        return (*g).s >= (*g).dist || (*r).ss >= F.max_steps;
    }
    if (d0 < (*g).h) {
        (*r).vis = 0.0;
        return true;
    }
    let next = (*g).s + d0;
    if (k > 0.0 && (*g).s > 0.0) {
        let ratio = d0 / (k * (*g).s);
        (*r).vis = min((*r).vis, ratio);
        let older = (*r).near_t;
        let last = (*r).near_d;
        (*r).near_t = last;
        (*r).near_d = ratio;
        if (last <= older && last < ratio && last < 2.0 * (*r).vis) {
            // The last sample is a local minimum of the ratio: search between its
            // neighbours, whose positions the steps give back (s = t1 (1 + k r1)).
            let t1 = (*g).s / (1.0 + k * last);
            let t0 = select(0.0, t1 / (1.0 + k * older), older < 1.0e38);
            (*r).lo = max(t0, 1.0e-9 * (*g).s);
            (*r).hi = (*g).s;
            (*r).resume = next;
            (*r).phase = ((*r).phase & ~(15u << 12u)) | RAY_REFINE;
            (*g).s = (*r).hi - GOLDEN * ((*r).hi - (*r).lo);
            return false;
        }
    }
    (*g).s = next;
    return (*g).s >= (*g).dist || (*r).ss >= F.max_steps;
    //LIGHTS_END
    return true;
}

// The hit's normal from its samples, the ambient term, then the first light.
// needs: next_light, normal_h, set_phase
fn finish_normal(r: ptr<function, Ray>, dir: vec3<f32>, p: vec3<f32>) {
    let l = length((*r).g);
    if (((*r).phase & RAY_NEAR) != 0u) {
        // The first-order distance d / |grad f| (|grad f| = l / 2h from the samples) must lie
        // within the cone, else the ray stays undecided: background, flagged.
        let grad = l / (2.0 * normal_h(r, p));
        if (!((*r).near_d < CONE_SLOPE * F.pixel_angle * (*r).t * grad)) {
            (*r).phase = (*r).phase & ~RAY_HIT;
            (*r).steps = (*r).steps | 0x80000000u;
            set_phase(r, PHASE_DONE);
            return;
        }
    }
    var n = -dir;
    if (l > 0.0 && l < 3.0e38) {
        n = (*r).g / l;
    }
    if (((*r).phase & RAY_INSIDE) != 0u) {
        n = -n;
    }
    // Turned to face the eye where central differences at a crease mixed both sides'
    // gradients into one pointing away (the reference's shade::facing).
    let along = dot(n, dir);
    if (along > 0.0) {
        let across = n - dir * along;
        let len = length(across);
        n = -dir;
        if (len > 0.0) {
            n = across / len;
        }
    }
    (*r).g = n;
    (*r).lit = vec3<f32>(0.12 * (0.5 + 0.5 * n.y));
    (*r).color = vec3<f32>(0.0);
    next_light(r, 0u, p);
}

// A decided shadow ray: the light's contribution (diffuse to `lit`, specular to `color`),
// then the next light.
// needs: next_light, light_ray
fn finish_shadow(r: ptr<function, Ray>, dir: vec3<f32>, p: vec3<f32>) {
    let i = (*r).sub;
    let vis = clamp((*r).vis, 0.0, 1.0);
    if (vis > 0.0) {
        let lr = light_ray(i, p, (*r).g);
        let n = (*r).g;
        var half_v = lr.dir - dir;
        if (dot(half_v, half_v) > 0.0) {
            half_v = normalize(half_v);
        }
        let spec = 0.25 * pow(max(dot(n, half_v), 0.0), 48.0);
        let radiance = L[3u * i + 2u].xyz;
        (*r).lit = (*r).lit + radiance * (lr.ndl * vis);
        (*r).color = (*r).color + radiance * (spec * vis);
    }
    next_light(r, i + 1u, p);
}

// What follows the stage that just ended (`g` its state): the normal after a hit, the lights
// after the normal, the next light after a shadow ray, or the end.
// needs: Stage, finish_normal, set_phase, phase
fn end_stage(r: ptr<function, Ray>, g: Stage, dir: vec3<f32>) {
    let ph = phase(r);
    if (ph == PHASE_MARCH) {
        (*r).t = g.s;
        if (((*r).phase & RAY_HIT) != 0u) {
            set_phase(r, PHASE_NORMAL);
            (*r).sub = 0u;
            (*r).g = vec3<f32>(0.0);
        } else {
            if (g.s <= F.max_distance) {
                (*r).steps = (*r).steps | 0x80000000u;
            }
            set_phase(r, PHASE_DONE);
        }
        return;
    }
    let hit = F.eye.xyz + dir * (*r).t;
    if (ph == PHASE_NORMAL) {
        finish_normal(r, dir, hit);
        return;
    }
    //LIGHTS_BEGIN
    finish_shadow(r, dir, hit);
    //LIGHTS_END
}

// The part of a hit's pixel inside the yonder sphere: unbounded surfaces outside the bounded
// content's sphere (F.horizon) fade over the last rows before the clipping circle (the
// reference's src/trace/yonder.rs, FADE_ROWS 8).
fn yonder_coverage(p: vec3<f32>, t: f32, dir: vec3<f32>, n: vec3<f32>) -> f32 {
    let h = F.horizon;
    if (h.w < 0.0 || (h.w > 0.0 && length(p - h.xyz) <= h.w)) {
        return 1.0;
    }
    let room = F.max_distance - t;
    return clamp(room * abs(dot(n, dir)) / (8.0 * F.max_distance * F.pixel_angle), 0.0, 1.0);
}

fn camera_dir(x: f32, y: f32) -> vec3<f32> {
    let w = f32(F.width);
    let hgt = f32(F.height);
    let u = (x / w * 2.0 - 1.0) * (w / hgt) * F.tan_half_fov;
    let v = (1.0 - y / hgt * 2.0) * F.tan_half_fov;
    return normalize(F.forward.xyz + F.right.xyz * u + F.up.xyz * v);
}

// One dispatch of a tile's rays (one per block, F.tile in blocks): a fresh ray when
// F.resume is 0, else the state the last dispatch left; at most F.budget evaluations.
// needs: Ray, RayBuffer, enter_stage, stage_step, end_stage, sdf_color, camera_dir, phase, yonder_coverage
@compute @workgroup_size(8, 8, 1)
fn trace_main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let block = F.block;
    let bx = F.tile.x + gid.x;
    let by = F.tile.y + gid.y;
    if (gid.x >= F.tile.z || gid.y >= F.tile.w) {
        return;
    }
    let x0 = bx * block;
    let y0 = by * block;
    if (x0 >= F.width || y0 >= F.height) {
        return;
    }
    let ri = gid.y * F.tile.z + gid.x;
    // A local, not a private global: llvmpipe keeps each invocation's privates in memory,
    // where every access of the state became a gather or scatter.
    var ray: Ray;
    let r = &ray;
    if (F.resume == 0u) {
        ray = Ray(vec3<f32>(0.0), 0.0, vec3<f32>(0.0), 0.0, F.background.xyz, 1.0, 0u, PHASE_MARCH, 0u, 0xffffffffu, 0u, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    } else {
        ray = RAYS.rays[ri];
        if (phase(r) == PHASE_DONE) {
            return;
        }
    }
    // The ray through the block's centre pixel (its centre, or a jittered sample).
    let cx = min(x0 + block / 2u, F.width - 1u);
    let cy = min(y0 + block / 2u, F.height - 1u);
    let dir = camera_dir(f32(cx) + 0.5 + F.jitter_x, f32(cy) + 0.5 + F.jitter_y);
    // The ray's stages (march, normal samples, shadow rays) share one evaluation of the
    // scene, in an inner loop that keeps only the stage's state in locals: lavapipe
    // compiles the scene's code once per call site (three sites took 1.7x the compile
    // time), and every lane of a SIMD group runs all of a loop's code, so the costly
    // changes of stage wait outside it (a lane whose stage ended idles until the group's
    // inner loop ends, as separate loops per stage did). A stage the budget interrupts
    // goes on in the next dispatch.
    var calls = 0u;
    var g = enter_stage(r, dir);
    loop {
        if (calls >= F.budget || phase(r) == PHASE_DONE) {
            break;
        }
        var ended = false;
        loop {
            if (calls >= F.budget) {
                break;
            }
            let q = g.o + g.v * g.s;
            let d = sdf(q);
            calls = calls + 1u;
            if (stage_step(r, &g, d, q)) {
                ended = true;
                break;
            }
        }
        if (!ended) {
            break;
        }
        end_stage(r, g, dir);
        g = enter_stage(r, dir);
    }
    // Where the budget interrupted a march or shadow ray.
    if (phase(r) == PHASE_MARCH) {
        (*r).t = g.s;
    } else if (phase(r) == PHASE_SHADOW) {
        (*r).st = g.s;
    }
    if (phase(r) == PHASE_DONE && ((*r).phase & RAY_HIT) != 0u) {
        // The albedo and leaf (sdf_color's side effect), once, as the ray ends.
        let p = F.eye.xyz + dir * (*r).t;
        let albedo = sdf_color(p);
        (*r).leaf = HIT_LEAF;
        let cover = yonder_coverage(p, (*r).t, dir, (*r).g);
        (*r).color = mix(F.background.xyz, albedo * (*r).lit + (*r).color, cover);
    }
    RAYS.rays[ri] = ray;
    if (phase(r) != PHASE_DONE) {
        atomicAdd(&RAYS.unfinished, 1u);
        return;
    }
    var depth = bitcast<f32>(0x7f800000u);
    // A miss or a step-limit ray keeps the background, no leaf and an infinite depth.
    if (((*r).phase & RAY_HIT) != 0u) {
        depth = (*r).t;
    }
    let color = (*r).color;
    let accumulate = F.sample > 0u;
    for (var j = 0u; j < block; j = j + 1u) {
        for (var i = 0u; i < block; i = i + 1u) {
            let x = x0 + i;
            let y = y0 + j;
            if (x >= F.width || y >= F.height) {
                continue;
            }
            let k = y * F.width + x;
            if (accumulate) {
                ACC[k] = ACC[k] + vec4<f32>(color, 1.0);
            } else {
                ACC[k] = vec4<f32>(color, 1.0);
                DEPTH[k] = depth;
                HITS[k] = vec2<u32>((*r).steps, (*r).leaf);
            }
        }
    }
}

fn srgb_encode(x: f32) -> f32 {
    let c = clamp(x, 0.0, 1.0);
    if (c <= 0.0031308) {
        return 12.92 * c;
    }
    return 1.055 * pow(c, 1.0 / 2.4) - 0.055;
}

// The work image (Hart Fig. 7, lower right): dark blue through blue (10 evaluations), green
// (50) to red (100 and more), with the counts scaled by `scale`; rays stopped by the step
// limit are magenta. Returns linear RGB.
fn heat_color(steps: u32, scale: f32) -> vec3<f32> {
    if ((steps & 0x80000000u) != 0u) {
        return vec3<f32>(1.0, 0.0, 1.0);
    }
    let s = f32(steps & 0x7fffffffu) / max(scale, 1e-6);
    if (s <= 10.0) {
        return mix(vec3<f32>(0.0, 0.0, 0.15), vec3<f32>(0.0, 0.1, 1.0), s / 10.0);
    }
    if (s <= 50.0) {
        return mix(vec3<f32>(0.0, 0.1, 1.0), vec3<f32>(0.0, 0.9, 0.1), (s - 10.0) / 40.0);
    }
    if (s <= 100.0) {
        return mix(vec3<f32>(0.0, 0.9, 0.1), vec3<f32>(1.0, 0.0, 0.0), (s - 50.0) / 50.0);
    }
    return vec3<f32>(1.0, 0.0, 0.0);
}

fn in_range(id: u32, lo: u32, hi: u32) -> bool {
    return id >= lo && id < hi;
}

// Pixel (x, y), whose leaf is in [lo, hi), has a 4-neighbour whose leaf is not (the image's
// edge is no neighbour): the range's outline.
// needs: in_range
fn on_outline(x: u32, y: u32, lo: u32, hi: u32) -> bool {
    let k = y * F.width + x;
    return (x > 0u && !in_range(HITS[k - 1u].y, lo, hi))
        || (x + 1u < F.width && !in_range(HITS[k + 1u].y, lo, hi))
        || (y > 0u && !in_range(HITS[k - F.width].y, lo, hi))
        || (y + 1u < F.height && !in_range(HITS[k + F.width].y, lo, hi));
}

// The selection (F.highlight.xy and F.selection) and hover (.zw) ranges over a pixel's
// linear colour: a tint
// inside each range, its outline in the accent colour (the selection's drawn last). Pixels
// outside both ranges keep their colour exactly.
// The selected range (F.highlight.xy, then F.selection's) holding leaf `id`, or an empty one.
// needs: in_range
fn selection_of(id: u32) -> vec2<u32> {
    var r = vec2<u32>(0u, 0u);
    let a = F.selection[0];
    let b = F.selection[1];
    r = select(r, b.zw, in_range(id, b.z, b.w));
    r = select(r, b.xy, in_range(id, b.x, b.y));
    r = select(r, a.zw, in_range(id, a.z, a.w));
    r = select(r, a.xy, in_range(id, a.x, a.y));
    r = select(r, F.highlight.xy, in_range(id, F.highlight.x, F.highlight.y));
    return r;
}

// needs: in_range, on_outline, selection_of
fn highlight(color: vec3<f32>, x: u32, y: u32) -> vec3<f32> {
    let h = F.highlight;
    let id = HITS[y * F.width + x].y;
    let range = selection_of(id);
    let sel = range.x < range.y;
    let hover = in_range(id, h.z, h.w);
    if (!sel && !hover) {
        return color;
    }
    // Clamped first: a tint of a colour brighter than white would not show in 8 bits.
    var c = clamp(color, vec3<f32>(0.0), vec3<f32>(1.0));
    let sel_accent = vec3<f32>(1.0, 0.55, 0.1);
    let hover_accent = vec3<f32>(0.4, 0.8, 1.0);
    if (sel) {
        c = mix(c, sel_accent, 0.25);
    }
    if (hover) {
        c = mix(c, hover_accent, 0.15);
        if (on_outline(x, y, h.z, h.w)) {
            c = hover_accent;
        }
    }
    if (sel && on_outline(x, y, range.x, range.y)) {
        c = sel_accent;
    }
    return c;
}

// needs: srgb_encode, heat_color, highlight
@compute @workgroup_size(8, 8, 1)
fn present_main(@builtin(global_invocation_id) gid: vec3<u32>) {
    // Only the region in F.tile (pixels: x0, y0, width, height) changed.
    let x = F.tile.x + gid.x;
    let y = F.tile.y + gid.y;
    if (gid.x >= F.tile.z || gid.y >= F.tile.w || x >= F.width || y >= F.height) {
        return;
    }
    let k = y * F.width + x;
    let acc = ACC[k];
    var color = acc.xyz / max(acc.w, 1.0);
    let mode = F.present_mode;
    if (mode == 1u) {
        color = heat_color(HITS[k].x, F.heat_scale);
    } else if (mode == 2u) {
        color = mix(color, heat_color(HITS[k].x, F.heat_scale), F.overlay_opacity);
    }
    if (mode != 1u) {
        color = highlight(color, x, y);
    }
    let r = u32(round(srgb_encode(color.x) * 255.0));
    let g = u32(round(srgb_encode(color.y) * 255.0));
    let b = u32(round(srgb_encode(color.z) * 255.0));
    IMAGE[k] = r | (g << 8u) | (b << 16u) | (255u << 24u);
}

// Evaluates the scene at the points in ACC (xyz) into DEPTH: for CPU/GPU parity tests.
// needs: sdf
@compute @workgroup_size(64, 1, 1)
fn eval_main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= F.width) {
        return;
    }
    DEPTH[i] = sdf(ACC[i].xyz);
}
