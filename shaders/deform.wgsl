// Domain operations (Hart Appendix E): the point the child sees, and the node's value from
// the child's. Outside their convex domain, twist and taper evaluate the child at the
// projection and extend the bound with sqrt(d^2 + max(g, 0)^2).
// Keep in sync with src/eval/deform.rs (same names).

// Parameters at P[k ..]: inverse rotation (9, column-major), translation (3), scale, 1/scale.
fn map_transform(p: vec3<f32>, k: u32) -> vec3<f32> {
    let m = mat3x3<f32>(
        vec3<f32>(P[k], P[k + 1u], P[k + 2u]),
        vec3<f32>(P[k + 3u], P[k + 4u], P[k + 5u]),
        vec3<f32>(P[k + 6u], P[k + 7u], P[k + 8u]));
    let t = vec3<f32>(P[k + 9u], P[k + 10u], P[k + 11u]);
    return m * (p - t) * P[k + 13u];
}

// Parameters at P[k ..]: inverse matrix (9, column-major).
fn map_linear(p: vec3<f32>, k: u32) -> vec3<f32> {
    let m = mat3x3<f32>(
        vec3<f32>(P[k], P[k + 1u], P[k + 2u]),
        vec3<f32>(P[k + 3u], P[k + 4u], P[k + 5u]),
        vec3<f32>(P[k + 6u], P[k + 7u], P[k + 8u]));
    return m * p;
}

fn component(p: vec3<f32>, axis: u32) -> f32 {
    return select(select(p.z, p.y, axis == 1u), p.x, axis == 0u);
}

fn with_component(p: vec3<f32>, axis: u32, v: f32) -> vec3<f32> {
    var q = p;
    if (axis == 0u) {
        q.x = v;
    } else if (axis == 1u) {
        q.y = v;
    } else {
        q.z = v;
    }
    return q;
}

// needs: component, with_component
fn radial_excess(p: vec3<f32>, axis: u32, rho: f32) -> f32 {
    let q = with_component(p, axis, 0.0);
    return max(length(q) - rho, 0.0);
}

// needs: component, with_component
fn clamp_radial(p: vec3<f32>, axis: u32, rho: f32) -> vec3<f32> {
    let q = with_component(p, axis, 0.0);
    let r = length(q);
    if (r <= rho) {
        return p;
    }
    return with_component(q * (rho / r), axis, component(p, axis));
}

fn extend(d: f32, g: f32) -> f32 {
    if (d > 0.0) {
        let gp = max(g, 0.0);
        return sqrt(d * d + gp * gp);
    }
    return g;
}

// Parameters at P[k ..]: start, end, length, rho, 1/Lipschitz.
// needs: clamp_radial, component, with_component
fn map_taper(p: vec3<f32>, axis: u32, k: u32) -> vec3<f32> {
    let q = clamp_radial(p, axis, P[k + 3u]);
    let h = component(q, axis);
    let r = P[k] + (P[k + 1u] - P[k]) * clamp(h / P[k + 2u], 0.0, 1.0);
    return with_component(q / r, axis, h);
}

// needs: radial_excess, extend
fn value_taper(p: vec3<f32>, axis: u32, k: u32, child: f32) -> f32 {
    return extend(radial_excess(p, axis, P[k + 3u]), child * P[k + 4u]);
}

// Parameters at P[k ..]: rate (radians per unit), rho, 1/Lipschitz.
// needs: clamp_radial
fn map_twist(p: vec3<f32>, k: u32) -> vec3<f32> {
    let q = clamp_radial(p, 1u, P[k + 1u]);
    let a = -P[k] * q.y;
    let s = sin(a);
    let c = cos(a);
    return vec3<f32>(c * q.x + s * q.z, q.y, -s * q.x + c * q.z);
}

// needs: radial_excess, extend
fn value_twist(p: vec3<f32>, k: u32, child: f32) -> f32 {
    return extend(radial_excess(p, 1u, P[k + 1u]), child * P[k + 2u]);
}

// Parameters at P[k ..]: k (radians per unit), r_in, r_out, 1/Lipschitz.
fn map_bend(p: vec3<f32>, k: u32) -> vec3<f32> {
    let rate = P[k];
    if (rate == 0.0) {
        return p;
    }
    let s = sign(rate);
    let rc = 1.0 / abs(rate);
    let v = vec2<f32>(p.x, rc - s * p.y);
    let theta = atan2(v.x, v.y);
    let rho = clamp(length(v), P[k + 1u], P[k + 2u]);
    return vec3<f32>(theta * rc, s * (rc - rho), p.z);
}

// needs: extend
fn value_bend(p: vec3<f32>, k: u32, child: f32) -> f32 {
    let rate = P[k];
    if (rate == 0.0) {
        return child;
    }
    let g = child * P[k + 3u];
    let rho = length(vec2<f32>(p.x, 1.0 / abs(rate) - sign(rate) * p.y));
    if (rho > P[k + 2u]) {
        return extend(rho - P[k + 2u], g);
    }
    if (rho < P[k + 1u]) {
        let d = P[k + 1u] - rho;
        return max(d, g - d);
    }
    return g;
}

fn cell_index(x: f32, period: f32, count: f32) -> f32 {
    if (count == 0.0) {
        return round(x / period);
    }
    let half = (count - 1.0) * 0.5;
    return clamp(round(x / period + half), 0.0, count - 1.0) - half;
}

// needs: cell_index
fn face_distance(x: f32, period: f32, count: f32) -> f32 {
    let k = cell_index(x, period, count);
    let local = x - k * period;
    if (count == 0.0) {
        return period * 0.5 - abs(local);
    }
    let half = (count - 1.0) * 0.5;
    let lo = select(3.0e38, period * 0.5 + local, k > -half);
    let hi = select(3.0e38, period * 0.5 - local, k < half);
    return min(lo, hi);
}

// Parameters at P[k ..]: period (3), count (3, 0 = unlimited), gap (< 0: none).
// needs: cell_index
fn map_repeat(p: vec3<f32>, k: u32) -> vec3<f32> {
    var q = p;
    if (P[k] > 0.0) {
        q.x = p.x - P[k] * cell_index(p.x, P[k], P[k + 3u]);
    }
    if (P[k + 1u] > 0.0) {
        q.y = p.y - P[k + 1u] * cell_index(p.y, P[k + 1u], P[k + 4u]);
    }
    if (P[k + 2u] > 0.0) {
        q.z = p.z - P[k + 2u] * cell_index(p.z, P[k + 2u], P[k + 5u]);
    }
    return q;
}

// needs: face_distance
fn value_repeat(p: vec3<f32>, k: u32, child: f32) -> f32 {
    let gap = P[k + 6u];
    if (gap < 0.0) {
        return child;
    }
    var b = 3.0e38;
    if (P[k] > 0.0) {
        b = min(b, face_distance(p.x, P[k], P[k + 3u]));
    }
    if (P[k + 1u] > 0.0) {
        b = min(b, face_distance(p.y, P[k + 1u], P[k + 4u]));
    }
    if (P[k + 2u] > 0.0) {
        b = min(b, face_distance(p.z, P[k + 2u], P[k + 5u]));
    }
    return min(child, b + gap);
}

fn map_mirror(p: vec3<f32>, mask: vec3<bool>) -> vec3<f32> {
    return select(p, abs(p), mask);
}
