// Perlin gradient noise as Hart Eq. 45-46 over a seeded lattice stored in the parameter
// buffer: 256 permutation entries, then 256 unit vectors (3 floats each).
// Keep in sync with src/eval/noise.rs (same names).

fn c1(t: f32) -> f32 {
    let a = abs(t);
    return (2.0 * a - 3.0) * a * a + 1.0;
}

fn lattice_grad(lat: u32, i: i32, j: i32, k: i32) -> vec3<f32> {
    let perm = lat + NOISE_PERM;
    let h0 = u32(P[perm + u32(i & 255)]);
    let h1 = u32(P[perm + ((h0 + u32(j & 255)) & 255u)]);
    let h2 = u32(P[perm + ((h1 + u32(k & 255)) & 255u)]);
    return pv3(lat + NOISE_GRADS + 3u * h2);
}

// needs: c1, lattice_grad
fn noise(lat: u32, p: vec3<f32>) -> f32 {
    let b = floor(p);
    let f = p - b;
    let i = vec3<i32>(b);
    var sum = 0.0;
    for (var c = 0; c < 8; c = c + 1) {
        let o = vec3<i32>(c & 1, (c >> 1u) & 1, (c >> 2u) & 1);
        let d = f - vec3<f32>(o);
        let w = c1(d.x) * c1(d.y) * c1(d.z);
        sum = sum + w * dot(lattice_grad(lat, i.x + o.x, i.y + o.y, i.z + o.z), d);
    }
    return sum;
}

// needs: noise
fn fractal_noise(lat: u32, p: vec3<f32>, octaves: u32, beta: u32) -> f32 {
    var sum = 0.0;
    var freq = 1.0;
    var amp = 1.0;
    let fall = select(0.25, 0.5, beta == 1u);
    for (var i = 0u; i < octaves; i = i + 1u) {
        sum = sum + amp * noise(lat, p * freq);
        freq = freq * 2.0;
        amp = amp * fall;
    }
    return sum;
}

// Parameters at P[k ..]: the DISPLACE layout, then the lattice (NOISE layout).
// needs: fractal_noise
fn value_displace(p: vec3<f32>, k: u32, child: f32) -> f32 {
    let octaves = u32(P[k + DISPLACE_OCTAVES]);
    let n = fractal_noise(k + DISPLACE_LATTICE, p * P[k + DISPLACE_FREQ], octaves, u32(P[k + DISPLACE_BETA]));
    return (child + P[k + DISPLACE_AMP] * n) * P[k + DISPLACE_INV_LIP];
}
