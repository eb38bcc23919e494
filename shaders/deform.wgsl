// Domain operations (Hart Appendix E): the point the child sees, and the node's value from
// the child's. Outside their convex domain, twist and taper evaluate the child at the
// projection and extend the bound with sqrt(d^2 + max(g, 0)^2).
// Keep in sync with src/eval/deform.rs (same names).

// Parameters at P[k ..]: the TRANSFORM layout (compile::layout); matrices column-major.
// needs: pmat3
fn map_transform(p: vec3<f32>, k: u32) -> vec3<f32> {
    let m = pmat3(k + TRANSFORM_ROT_INV);
    return m * (p - pv3(k + TRANSFORM_T)) * P[k + TRANSFORM_INV_S];
}

fn pmat3(k: u32) -> mat3x3<f32> {
    return mat3x3<f32>(pv3(k), pv3(k + 3u), pv3(k + 6u));
}

// Parameters at P[k ..]: the LINEAR layout.
// needs: pmat3
fn map_linear(p: vec3<f32>, k: u32) -> vec3<f32> {
    return pmat3(k + LINEAR_INV) * p;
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

// Parameters at P[k ..]: the TAPER layout.
// needs: clamp_radial, component, with_component
fn map_taper(p: vec3<f32>, axis: u32, k: u32) -> vec3<f32> {
    let q = clamp_radial(p, axis, P[k + TAPER_RHO]);
    let h = component(q, axis);
    let start = P[k + TAPER_START];
    let r = start + (P[k + TAPER_END] - start) * clamp(h / P[k + TAPER_LENGTH], 0.0, 1.0);
    return with_component(q / r, axis, h);
}

// needs: radial_excess, extend
fn value_taper(p: vec3<f32>, axis: u32, k: u32, child: f32) -> f32 {
    return extend(radial_excess(p, axis, P[k + TAPER_RHO]), child * P[k + TAPER_INV_LIP]);
}

// Parameters at P[k ..]: the TWIST layout (rate in radians per unit).
// needs: clamp_radial
fn map_twist(p: vec3<f32>, k: u32) -> vec3<f32> {
    let q = clamp_radial(p, 1u, P[k + TWIST_RHO]);
    let a = -P[k + TWIST_RATE] * q.y;
    let s = sin(a);
    let c = cos(a);
    return vec3<f32>(c * q.x + s * q.z, q.y, -s * q.x + c * q.z);
}

// needs: radial_excess, extend
fn value_twist(p: vec3<f32>, k: u32, child: f32) -> f32 {
    return extend(radial_excess(p, 1u, P[k + TWIST_RHO]), child * P[k + TWIST_INV_LIP]);
}

// Parameters at P[k ..]: the BEND layout (k in radians per unit).
fn map_bend(p: vec3<f32>, k: u32) -> vec3<f32> {
    let rate = P[k + BEND_K];
    if (rate == 0.0) {
        return p;
    }
    let s = sign(rate);
    let rc = 1.0 / abs(rate);
    let v = vec2<f32>(p.x, rc - s * p.y);
    let theta = atan2(v.x, v.y);
    let rho = clamp(length(v), P[k + BEND_R_IN], P[k + BEND_R_OUT]);
    return vec3<f32>(theta * rc, s * (rc - rho), p.z);
}

// needs: extend
fn value_bend(p: vec3<f32>, k: u32, child: f32) -> f32 {
    let rate = P[k + BEND_K];
    if (rate == 0.0) {
        return child;
    }
    let g = child * P[k + BEND_INV_LIP];
    let rho = length(vec2<f32>(p.x, 1.0 / abs(rate) - sign(rate) * p.y));
    let r_out = P[k + BEND_R_OUT];
    if (rho > r_out) {
        return extend(rho - r_out, g);
    }
    let r_in = P[k + BEND_R_IN];
    if (rho < r_in) {
        let d = r_in - rho;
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

// Parameters at P[k ..]: the REPEAT layout (count 0 = unlimited, gap < 0: none).
// needs: cell_index
fn map_repeat(p: vec3<f32>, k: u32) -> vec3<f32> {
    let period = pv3(k + REPEAT_PERIOD);
    let count = pv3(k + REPEAT_COUNT);
    var q = p;
    if (period.x > 0.0) {
        q.x = p.x - period.x * cell_index(p.x, period.x, count.x);
    }
    if (period.y > 0.0) {
        q.y = p.y - period.y * cell_index(p.y, period.y, count.y);
    }
    if (period.z > 0.0) {
        q.z = p.z - period.z * cell_index(p.z, period.z, count.z);
    }
    return q;
}

// needs: face_distance
fn value_repeat(p: vec3<f32>, k: u32, child: f32) -> f32 {
    let gap = P[k + REPEAT_GAP];
    if (gap < 0.0) {
        return child;
    }
    let period = pv3(k + REPEAT_PERIOD);
    let count = pv3(k + REPEAT_COUNT);
    var b = 3.0e38;
    if (period.x > 0.0) {
        b = min(b, face_distance(p.x, period.x, count.x));
    }
    if (period.y > 0.0) {
        b = min(b, face_distance(p.y, period.y, count.y));
    }
    if (period.z > 0.0) {
        b = min(b, face_distance(p.z, period.z, count.z));
    }
    return min(child, b + gap);
}

fn map_mirror(p: vec3<f32>, mask: vec3<bool>) -> vec3<f32> {
    return select(p, abs(p), mask);
}
