// The GPU preview's sphere tracer: the CPU reference's camera, epsilon rule, yonder sphere,
// step counting and shading model (src/trace), in f32. The generator (src/compile/wgsl.rs)
// prepends the Frame struct, the bindings, `sdf` and `sdf_color`, and removes the blocks a
// scene does not need (`// needs:` as in the other files).
// Keep in sync with src/trace/march.rs, src/trace/shade.rs and src/gpu/heat.rs.

fn threshold(t: f32, p: vec3<f32>) -> f32 {
    // The reference's rule, floored at a few f32 ulps of the position.
    return max(max(F.epsilon * t * F.pixel_angle, 1e-7), 4.8e-7 * length(p));
}

struct March {
    t: f32,
    steps: u32,
    // 0 hit, 1 miss, 2 step limit
    outcome: u32,
    inside: bool,
}

// needs: March, threshold
fn march(origin: vec3<f32>, dir: vec3<f32>) -> March {
    var m = March(0.0, 0u, 2u, false);
    var sgn = 1.0;
    loop {
        if (m.steps >= F.max_steps) {
            m.outcome = 2u;
            break;
        }
        let p = origin + dir * m.t;
        var d = sdf(p);
        m.steps = m.steps + 1u;
        if (m.steps == 1u && d < 0.0) {
            sgn = -1.0;
            m.inside = true;
        }
        d = d * sgn;
        if (d < threshold(m.t, p)) {
            m.outcome = 0u;
            break;
        }
        m.t = m.t + d;
        if (m.t > F.max_distance) {
            m.outcome = 1u;
            break;
        }
    }
    return m;
}

// Six samples in a loop: one call site, so the inlined scene is compiled once here.
fn normal_at(p: vec3<f32>, h: f32, fallback: vec3<f32>) -> vec3<f32> {
    var g = vec3<f32>(0.0);
    for (var a = 0u; a < 6u; a = a + 1u) {
        var o = vec3<f32>(0.0);
        let s = select(-1.0, 1.0, (a & 1u) == 0u);
        if (a < 2u) {
            o.x = s * h;
        } else if (a < 4u) {
            o.y = s * h;
        } else {
            o.z = s * h;
        }
        g = g + o * (sdf(p + o) / h);
    }
    let l = length(g);
    if (l > 0.0 && l < 3.0e38) {
        return g / l;
    }
    return fallback;
}

// needs: sdf
fn shadow(origin: vec3<f32>, dir: vec3<f32>, max_t: f32, eps: f32, softness: f32) -> f32 {
    var t = 0.0;
    var vis = 1.0;
    for (var i = 0u; i < F.max_steps; i = i + 1u) {
        let d = sdf(origin + dir * t);
        if (d < eps) {
            return 0.0;
        }
        if (softness > 0.0 && t > 0.0) {
            vis = min(vis, d / (softness * t));
        }
        t = t + d;
        if (t >= max_t) {
            break;
        }
    }
    return clamp(vis, 0.0, 1.0);
}

// needs: normal_at, sdf_color
fn shade(p: vec3<f32>, dir: vec3<f32>, t: f32, inside: bool) -> vec3<f32> {
    let h = max(0.1 * t * F.pixel_angle, 1e-5 * (1.0 + length(p)));
    var n = normal_at(p, h, -dir);
    if (inside) {
        n = -n;
    }
    let albedo = sdf_color(p);
    var color = albedo * (0.12 * (0.5 + 0.5 * n.y));
    //LIGHTS_BEGIN
    let eps = threshold(t, p);
    let origin = p + n * max(4.0 * eps, 2.0 * h);
    for (var i = 0u; i < F.light_count; i = i + 1u) {
        let a = L[3u * i];
        let b = L[3u * i + 1u];
        let radiance = L[3u * i + 2u].xyz;
        var to_light = -b.xyz;
        var dist = F.max_distance;
        if (a.x > 0.5) {
            let v = b.xyz - p;
            dist = length(v);
            if (dist == 0.0) {
                continue;
            }
            to_light = v / dist;
        }
        let ndl = dot(n, to_light);
        if (ndl <= 0.0) {
            continue;
        }
        let vis = shadow(origin, to_light, dist, eps, a.y);
        if (vis <= 0.0) {
            continue;
        }
        var half_v = to_light - dir;
        if (dot(half_v, half_v) > 0.0) {
            half_v = normalize(half_v);
        }
        let spec = 0.25 * pow(max(dot(n, half_v), 0.0), 48.0);
        color = color + radiance * (albedo * ndl + vec3<f32>(spec)) * vis;
    }
    //LIGHTS_END
    return color;
}

fn camera_dir(x: f32, y: f32) -> vec3<f32> {
    let w = f32(F.width);
    let hgt = f32(F.height);
    let u = (x / w * 2.0 - 1.0) * (w / hgt) * F.tan_half_fov;
    let v = (1.0 - y / hgt * 2.0) * F.tan_half_fov;
    return normalize(F.forward.xyz + F.right.xyz * u + F.up.xyz * v);
}

// needs: march, shade, camera_dir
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
    // The ray through the block's centre pixel (its centre, or a jittered sample).
    let cx = min(x0 + block / 2u, F.width - 1u);
    let cy = min(y0 + block / 2u, F.height - 1u);
    let dir = camera_dir(f32(cx) + 0.5 + F.jitter_x, f32(cy) + 0.5 + F.jitter_y);
    let m = march(F.eye.xyz, dir);
    var color = F.background.xyz;
    var depth = bitcast<f32>(0x7f800000u);
    // No leaf for a miss or a step-limit ray.
    var leaf = 0xffffffffu;
    if (m.outcome == 0u) {
        color = shade(F.eye.xyz + dir * m.t, dir, m.t, m.inside);
        // shade's one sdf_color call was at the hit point (its other evaluations are sdf).
        leaf = HIT_LEAF;
        depth = m.t;
    }
    let flags = select(0u, 0x80000000u, m.outcome == 2u);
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
                STEPS[k] = m.steps | flags;
                LEAF[k] = leaf;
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
    return (x > 0u && !in_range(LEAF[k - 1u], lo, hi))
        || (x + 1u < F.width && !in_range(LEAF[k + 1u], lo, hi))
        || (y > 0u && !in_range(LEAF[k - F.width], lo, hi))
        || (y + 1u < F.height && !in_range(LEAF[k + F.width], lo, hi));
}

// The selection (F.highlight.xy) and hover (.zw) ranges over a pixel's linear colour: a tint
// inside each range, its outline in the accent colour (the selection's drawn last). Pixels
// outside both ranges keep their colour exactly.
// needs: in_range, on_outline
fn highlight(color: vec3<f32>, x: u32, y: u32) -> vec3<f32> {
    let h = F.highlight;
    let id = LEAF[y * F.width + x];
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
        color = heat_color(STEPS[k], F.heat_scale);
    } else if (mode == 2u) {
        color = mix(color, heat_color(STEPS[k], F.heat_scale), F.overlay_opacity);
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
