// Signed distances of the primitives in canonical pose (Hart Appendix A-D), in f32.
// Keep in sync with src/eval/prims.rs and src/eval/shapes.rs (same names).
// Each function is one block: `fn` at column 0 to `}` at column 0; `// needs:` lists the
// blocks it calls, so the generator emits exactly what a scene uses.

fn sd_sphere(p: vec3<f32>, r: f32) -> f32 {
    return length(p) - r;
}

fn sd_plane(p: vec3<f32>, n: vec3<f32>, offset: f32) -> f32 {
    return dot(p, n) - offset;
}

fn sd_box(p: vec3<f32>, h: vec3<f32>, r: f32) -> f32 {
    let q = abs(p) - h + vec3<f32>(r);
    return length(max(q, vec3<f32>(0.0))) + min(max(q.x, max(q.y, q.z)), 0.0) - r;
}

fn sd_cylinder_inf(p: vec3<f32>, r: f32) -> f32 {
    return length(p.xz) - r;
}

fn sd_cylinder(p: vec3<f32>, r: f32, hh: f32) -> f32 {
    let d = vec2<f32>(length(p.xz) - r, abs(p.y) - hh);
    return min(max(d.x, d.y), 0.0) + length(max(d, vec2<f32>(0.0)));
}

fn sd_cone_inf(p: vec3<f32>, sin_a: f32, cos_a: f32) -> f32 {
    return length(p.xz) * cos_a - abs(p.y) * sin_a;
}

fn seg2(p: vec2<f32>, a: vec2<f32>, b: vec2<f32>) -> f32 {
    let ab = b - a;
    let t = clamp(dot(p - a, ab) / dot(ab, ab), 0.0, 1.0);
    return length(p - a - ab * t);
}

// needs: seg2
fn sd_cone(p: vec3<f32>, tan_a: f32, height: f32) -> f32 {
    let q = vec2<f32>(length(p.xz), p.y);
    let rim = vec2<f32>(height * tan_a, -height);
    let d = min(seg2(q, vec2<f32>(0.0), rim), seg2(q, vec2<f32>(0.0, -height), rim));
    let inside = q.y <= 0.0 && q.y >= -height && q.x <= -q.y * tan_a;
    return select(d, -d, inside);
}

fn sd_torus(p: vec3<f32>, major: f32, minor: f32) -> f32 {
    return length(vec2<f32>(length(p.xz) - major, p.y)) - minor;
}

fn sd_capsule(p: vec3<f32>, a: vec3<f32>, b: vec3<f32>, r: f32) -> f32 {
    let ab = b - a;
    let l2 = dot(ab, ab);
    var t = 0.0;
    if (l2 > 0.0) {
        t = clamp(dot(p - a, ab) / l2, 0.0, 1.0);
    }
    return length(p - a - ab * t) - r;
}

// Hexagonal prism, axis y, flat sides facing +-z at `apothem` (twin of src/eval/prims.rs).
fn sd_hex_prism(p: vec3<f32>, apothem: f32, hh: f32) -> f32 {
    let k = vec2<f32>(-0.8660254, 0.5);
    var q = abs(p.xz);
    q = q - 2.0 * min(dot(k, q), 0.0) * k;
    let half_side = apothem * 0.57735027;
    let side = vec2<f32>(clamp(q.x, -half_side, half_side), apothem);
    let d_side = length(q - side) * select(-1.0, 1.0, q.y >= apothem);
    let d_cap = abs(p.y) - hh;
    return min(max(d_side, d_cap), 0.0) + length(max(vec2<f32>(d_side, d_cap), vec2<f32>(0.0)));
}

fn sd_ellipsoid(p: vec3<f32>, inv_radii: vec3<f32>, scale: f32) -> f32 {
    return (length(p * inv_radii) - 1.0) * scale;
}

fn lp2(a: f32, b: f32, e: f32) -> f32 {
    let m = max(a, b);
    if (m == 0.0) {
        return 0.0;
    }
    let x = a / m;
    let y = b / m;
    return m * pow(pow(x, e) + pow(y, e), 1.0 / e);
}

// needs: lp2
fn pq_norm(u: vec3<f32>, e1: f32, e2: f32) -> f32 {
    let inner = lp2(abs(u.x), abs(u.z), e1);
    return lp2(inner, abs(u.y), e2);
}

// needs: pq_norm
fn sd_superquadric(p: vec3<f32>, inv_radii: vec3<f32>, e1: f32, e2: f32, scale: f32) -> f32 {
    return (pq_norm(p * inv_radii, e1, e2) - 1.0) * scale;
}

fn falloff_cubic(r: f32, big_r: f32) -> f32 {
    if (r >= big_r) {
        return 0.0;
    }
    let s = r / big_r;
    return 2.0 * s * s * s - 3.0 * s * s + 1.0;
}

fn falloff_wyvill(r2: f32, big_r2: f32) -> f32 {
    if (r2 >= big_r2) {
        return 0.0;
    }
    let s = 1.0 - r2 / big_r2;
    return s * s * s;
}

// Soft objects, raw (Hart Eq. 32). Keys at P[base ..]: the SOFT_KEY layout each.
// `wyvill` selects the falloff.
// needs: falloff_cubic, falloff_wyvill
fn sd_soft_objects_raw(x: vec3<f32>, base: u32, count: u32, threshold: f32, wyvill: bool) -> f32 {
    var sum = 0.0;
    for (var i = 0u; i < count; i = i + 1u) {
        let k = base + SOFT_KEY_LEN * i;
        let c = pv3(k + SOFT_KEY_CENTER);
        let radius = P[k + SOFT_KEY_RADIUS];
        let d = x - c;
        let r2 = dot(d, d);
        if (r2 >= radius * radius) {
            continue;
        }
        var w = 0.0;
        if (wyvill) {
            w = falloff_wyvill(r2, radius * radius);
        } else {
            w = falloff_cubic(sqrt(r2), radius);
        }
        sum = sum + P[k + SOFT_KEY_WEIGHT] * w;
    }
    return threshold - sum;
}

fn bezier(p0: vec3<f32>, p1: vec3<f32>, p2: vec3<f32>, p3: vec3<f32>, t: f32) -> vec3<f32> {
    let u = 1.0 - t;
    return p0 * (u * u * u) + p1 * (3.0 * u * u * t) + p2 * (3.0 * u * t * t) + p3 * (t * t * t);
}

// Distance from x to a cubic Bezier segment at P[k ..] (the BEZIER_SEGMENT layout), or `best` if the segment cannot beat it: the CPU's
// algorithm (pieces refined in order of their chord lower bound, only while they can win).
// needs: bezier
fn bezier_segment_distance(x: vec3<f32>, k: u32, best_in: f32) -> f32 {
    var best = best_in;
    let p0 = pv3(k + BEZIER_SEGMENT_P);
    let p1 = pv3(k + BEZIER_SEGMENT_P + 3u);
    let p2 = pv3(k + BEZIER_SEGMENT_P + 6u);
    let p3 = pv3(k + BEZIER_SEGMENT_P + 9u);
    let err = P[k + BEZIER_SEGMENT_CHORD_ERROR];
    var lower: array<f32, 8>;
    var a = p0;
    for (var i = 0u; i < 8u; i = i + 1u) {
        let b = bezier(p0, p1, p2, p3, f32(i + 1u) / 8.0);
        let ab = b - a;
        let l2 = dot(ab, ab);
        var u = 0.0;
        if (l2 > 0.0) {
            u = clamp(dot(x - a, ab) / l2, 0.0, 1.0);
        }
        lower[i] = length(x - a - ab * u) - err;
        a = b;
    }
    for (var round = 0u; round < 8u; round = round + 1u) {
        var i = 0u;
        for (var j = 1u; j < 8u; j = j + 1u) {
            if (lower[j] < lower[i]) {
                i = j;
            }
        }
        if (lower[i] >= best) {
            break;
        }
        lower[i] = 3.0e38;
        let t0 = f32(i) / 8.0;
        let t1 = f32(i + 1u) / 8.0;
        let pa = bezier(p0, p1, p2, p3, t0);
        let pb = bezier(p0, p1, p2, p3, t1);
        let ab = pb - pa;
        let l2 = dot(ab, ab);
        var u = 0.0;
        if (l2 > 0.0) {
            u = clamp(dot(x - pa, ab) / l2, 0.0, 1.0);
        }
        // Newton on (B(t) - x) . B'(t) = 0 from the chord projection, clamped to the piece.
        var t = t0 + (t1 - t0) * u;
        for (var it = 0; it < 6; it = it + 1) {
            let s = 1.0 - t;
            let d = bezier(p0, p1, p2, p3, t) - x;
            let d1 = (p1 - p0) * (3.0 * s * s) + (p2 - p1) * (6.0 * s * t) + (p3 - p2) * (3.0 * t * t);
            let d2 = (p2 - 2.0 * p1 + p0) * (6.0 * s) + (p3 - 2.0 * p2 + p1) * (6.0 * t);
            let h = dot(d1, d1) + dot(d, d2);
            if (h <= 0.0) {
                break;
            }
            let next = clamp(t - dot(d, d1) / h, t0, t1);
            let done = abs(next - t) < 1e-7;
            t = next;
            if (done) {
                break;
            }
        }
        let dist = min(length(bezier(p0, p1, p2, p3, t) - x), min(length(pa - x), length(pb - x)));
        best = min(best, dist);
    }
    return best;
}

// needs: bezier_segment_distance
fn sd_bezier_tube(x: vec3<f32>, base: u32, count: u32, r: f32) -> f32 {
    var best = 3.0e38;
    for (var i = 0u; i < count; i = i + 1u) {
        let k = base + BEZIER_SEGMENT_LEN * i;
        let hull = length(x - pv3(k + BEZIER_SEGMENT_HULL_CENTER)) - P[k + BEZIER_SEGMENT_HULL_RADIUS];
        if (hull < best) {
            best = bezier_segment_distance(x, k, best);
        }
    }
    return best - r;
}
