// CSG and smooth CSG (SCENE_FORMAT.md, Hart Sect. 2.4 and Appendix D.2), in f32.
// Keep in sync with src/eval/blend.rs (same names).

fn op_union(a: f32, b: f32) -> f32 {
    return min(a, b);
}

fn op_intersection(a: f32, b: f32) -> f32 {
    return max(a, b);
}

fn op_difference(a: f32, b: f32) -> f32 {
    return max(a, -b);
}

fn op_complement(a: f32) -> f32 {
    return -a;
}

fn op_offset(a: f32, d: f32) -> f32 {
    return a - d;
}

fn op_shell(a: f32, t: f32) -> f32 {
    return abs(a) - t;
}

fn smin_polynomial(a: f32, b: f32, r: f32) -> f32 {
    let h = max(r - abs(a - b), 0.0);
    return min(a, b) - h * h / (4.0 * r);
}

fn smin_exponential(a: f32, b: f32, r: f32) -> f32 {
    let m = min(a, b);
    return m - r * log(1.0 + exp(-abs(a - b) / r));
}

fn smin_pseudonorm(a: f32, b: f32, r: f32, e: f32) -> f32 {
    let u = max(r - a, 0.0);
    let v = max(r - b, 0.0);
    let m = max(u, v);
    var norm = 0.0;
    if (m > 0.0) {
        norm = m * pow(pow(u / m, e) + pow(v / m, e), 1.0 / e);
    }
    return max(r, min(a, b)) - norm;
}

// Colour weight of `a` against `b` in a smooth union (mode 0 polynomial, 1 exponential,
// 2 pseudonorm).
fn union_weight(mode: u32, a: f32, b: f32, r: f32, e: f32) -> f32 {
    if (mode == 0u) {
        return clamp(0.5 + 0.5 * (b - a) / r, 0.0, 1.0);
    }
    if (mode == 1u) {
        return 1.0 / (1.0 + exp(clamp((a - b) / r, -80.0, 80.0)));
    }
    let u = pow(max(r - a, 0.0), e);
    let v = pow(max(r - b, 0.0), e);
    if (u + v > 0.0) {
        return u / (u + v);
    }
    return select(0.0, 1.0, a <= b);
}
