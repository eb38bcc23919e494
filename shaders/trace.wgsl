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
// needs: PHASE_MARCH, PHASE_NORMAL, PHASE_COLOR, PHASE_SHADOW, PHASE_DONE, RAY_INSIDE, RAY_HIT
struct Ray {
    // The normal's difference sum while sampling it, then the normal.
    g: vec3<f32>,
    // Primary ray parameter.
    t: f32,
    albedo: vec3<f32>,
    // Shadow ray parameter.
    st: f32,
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
    pad0: u32,
    pad1: u32,
    pad2: u32,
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
            return;
        }
    }
    //LIGHTS_END
    set_phase(r, PHASE_DONE);
}

// The shadow ray of the current light from the hit p: traced in a loop of its own, at
// most `budget` evaluations (the reference's soft shadow); once decided, the light's
// contribution and the next light. Returns the evaluations made.
// needs: next_light, shadow_origin
fn shadow(r: ptr<function, Ray>, p: vec3<f32>, dir: vec3<f32>, budget: u32) -> u32 {
    let i = (*r).sub;
    let lr = light_ray(i, p, (*r).g);
    let eps = threshold((*r).t, p);
    let softness = L[3u * i].y;
    let origin = shadow_origin(r, p);
    // The loop in locals, as the march's.
    var st = (*r).st;
    var vis = (*r).vis;
    var ss = (*r).ss;
    var calls = 0u;
    var done = false;
    while (calls < budget && !done) {
        let d = sdf(origin + lr.dir * st);
        calls = calls + 1u;
        ss = ss + 1u;
        if (d < eps) {
            vis = 0.0;
            done = true;
        } else {
            if (softness > 0.0 && st > 0.0) {
                vis = min(vis, d / (softness * st));
            }
            st = st + d;
            done = st >= lr.dist || ss >= F.max_steps;
        }
    }
    (*r).st = st;
    (*r).vis = vis;
    (*r).ss = ss;
    if (!done) {
        return calls;
    }
    vis = clamp(vis, 0.0, 1.0);
    if (vis > 0.0) {
        let n = (*r).g;
        var half_v = lr.dir - dir;
        if (dot(half_v, half_v) > 0.0) {
            half_v = normalize(half_v);
        }
        let spec = 0.25 * pow(max(dot(n, half_v), 0.0), 48.0);
        let radiance = L[3u * i + 2u].xyz;
        (*r).color = (*r).color + radiance * ((*r).albedo * lr.ndl + vec3<f32>(spec)) * vis;
    }
    next_light(r, i + 1u, p);
    return calls;
}

// The reference's march (Hart Fig. 1, the epsilon rule, the yonder sphere) for at most
// F.budget evaluations, in locals (the hot loop touches nothing else). Returns the
// evaluations made.
// needs: threshold, set_phase
fn march(r: ptr<function, Ray>, dir: vec3<f32>) -> u32 {
    let budget = F.budget;
    let eye = F.eye.xyz;
    var t = (*r).t;
    var steps = (*r).steps;
    var inside = ((*r).phase & RAY_INSIDE) != 0u;
    var calls = 0u;
    // 0 marching, 1 hit, 2 missed or stopped by the step limit.
    var outcome = 0u;
    loop {
        if (calls >= budget) {
            break;
        }
        let p = eye + dir * t;
        var d = sdf(p);
        calls = calls + 1u;
        steps = steps + 1u;
        if (steps == 1u && d < 0.0) {
            inside = true;
        }
        if (inside) {
            d = -d;
        }
        if (d < threshold(t, p)) {
            outcome = 1u;
            break;
        }
        t = t + d;
        if (t > F.max_distance) {
            outcome = 2u;
            break;
        }
        if (steps >= F.max_steps) {
            steps = steps | 0x80000000u;
            outcome = 2u;
            break;
        }
    }
    (*r).t = t;
    (*r).steps = steps;
    if (inside) {
        (*r).phase = (*r).phase | RAY_INSIDE;
    }
    if (outcome == 1u) {
        (*r).phase = (*r).phase | RAY_HIT;
        set_phase(r, PHASE_NORMAL);
        (*r).sub = 0u;
        (*r).g = vec3<f32>(0.0);
    } else if (outcome == 2u) {
        set_phase(r, PHASE_DONE);
    }
    return calls;
}

// Normal sample (*r).sub of the hit p (central differences, the reference's spacing):
// adds the sample's distance d to the sum.
// needs: normal_offset, normal_h, set_phase
fn normal_sample(r: ptr<function, Ray>, d: f32, p: vec3<f32>) {
    let h = normal_h(r, p);
    (*r).g = (*r).g + normal_offset((*r).sub, h) * (d / h);
    (*r).sub = (*r).sub + 1u;
    if ((*r).sub == 6u) {
        set_phase(r, PHASE_COLOR);
    }
}

// The hit's colour evaluation: its albedo and leaf (sdf_color's side effect), the normal,
// the ambient term, then the lights.
// needs: sdf_color, next_light
fn color_step(r: ptr<function, Ray>, dir: vec3<f32>) {
    let p = F.eye.xyz + dir * (*r).t;
    let l = length((*r).g);
    var n = -dir;
    if (l > 0.0 && l < 3.0e38) {
        n = (*r).g / l;
    }
    if (((*r).phase & RAY_INSIDE) != 0u) {
        n = -n;
    }
    (*r).g = n;
    (*r).albedo = sdf_color(p);
    (*r).leaf = HIT_LEAF;
    (*r).color = (*r).albedo * (0.12 * (0.5 + 0.5 * n.y));
    next_light(r, 0u, p);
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
// needs: Ray, RayBuffer, march, normal_sample, color_step, camera_dir, phase, set_phase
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
        ray = Ray(vec3<f32>(0.0), 0.0, vec3<f32>(0.0), 0.0, F.background.xyz, 1.0, 0u, PHASE_MARCH, 0u, 0xffffffffu, 0u, 0u, 0u, 0u);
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
    // The ray's stages in turn, each in a loop of its own, so that the lanes of a SIMD group
    // (lavapipe's invocations) pass through them together; a stage the budget interrupts
    // goes on in the next dispatch. The march's steps are most of the work.
    var calls = 0u;
    if (phase(r) == PHASE_MARCH) {
        calls = march(r, dir);
    }
    let hit = F.eye.xyz + dir * (*r).t;
    while (calls < F.budget && phase(r) == PHASE_NORMAL) {
        let q = hit + normal_offset((*r).sub, normal_h(r, hit));
        normal_sample(r, sdf(q), hit);
        calls = calls + 1u;
    }
    if (calls < F.budget && phase(r) == PHASE_COLOR) {
        color_step(r, dir);
        calls = calls + 1u;
    }
    //LIGHTS_BEGIN
    while (calls < F.budget && phase(r) == PHASE_SHADOW) {
        calls = calls + shadow(r, hit, dir, F.budget - calls);
    }
    //LIGHTS_END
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

// The selection (F.highlight.xy) and hover (.zw) ranges over a pixel's linear colour: a tint
// inside each range, its outline in the accent colour (the selection's drawn last). Pixels
// outside both ranges keep their colour exactly.
// needs: in_range, on_outline
fn highlight(color: vec3<f32>, x: u32, y: u32) -> vec3<f32> {
    let h = F.highlight;
    let id = HITS[y * F.width + x].y;
    let sel = in_range(id, h.x, h.y);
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
    if (sel && on_outline(x, y, h.x, h.y)) {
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
