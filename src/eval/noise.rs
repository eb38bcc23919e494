//! Perlin gradient noise exactly as Hart Eq. 45: the cubic C_1 (Eq. 31) interpolates a seeded
//! lattice of random unit vectors, so its Lipschitz constant is provable (see `NOISE_LIP`).
//! Keep in sync with `shaders/noise.wgsl`.

use glam::DVec3;

pub use crate::basis::{Lattice, NOISE_LIP, NOISE_MAX, fractal_lipschitz, fractal_max};

/// Hart's C_1(t) = 2|t|³ − 3t² + 1 on |t| <= 1.
#[inline]
pub fn c1(t: f64) -> f64 {
    let a = t.abs();
    (2.0 * a - 3.0) * a * a + 1.0
}

/// ⌊x⌋ without a library call (x86-64's baseline has no rounding instruction, and noise
/// floors three coordinates per octave): exact where |x| < 2^52, where f64 holds fractions.
#[inline]
fn floor(x: f64) -> f64 {
    if x.abs() < 4_503_599_627_370_496.0 {
        let i = x as i64;
        (i - (x < i as f64) as i64) as f64
    } else {
        x.floor()
    }
}

/// One octave of gradient noise (Hart Eq. 45).
#[allow(clippy::needless_range_loop)] // corner offsets index the weights
pub fn noise(lat: &Lattice, p: DVec3) -> f64 {
    let b = DVec3::new(floor(p.x), floor(p.y), floor(p.z));
    let f = p - b;
    let (i, j, k) = (b.x as i64, b.y as i64, b.z as i64);
    let wx = [c1(f.x), c1(f.x - 1.0)];
    let wy = [c1(f.y), c1(f.y - 1.0)];
    let wz = [c1(f.z), c1(f.z - 1.0)];
    // The corners share the first two steps of the lattice hash (`Lattice::grad`).
    let hx = [lat.hash(0, i), lat.hash(0, i + 1)];
    let hxy = [0, 1, 2, 3].map(|c| lat.hash(hx[c & 1], j + (c >> 1) as i64));
    let mut sum = 0.0;
    for dz in 0..2 {
        for dy in 0..2 {
            let wyz = wy[dy] * wz[dz];
            for dx in 0..2 {
                let d = f - DVec3::new(dx as f64, dy as f64, dz as f64);
                let g = lat.gradient_at(lat.hash(hxy[dx + 2 * dy], k + dz as i64));
                sum += wx[dx] * wyz * g.dot(d);
            }
        }
    }
    sum
}

/// Fractal noise of Hart Eq. 46: Σ_{i<n} noise(2^i x) / 2^(βi).
pub fn fractal_noise(lat: &Lattice, p: DVec3, octaves: u32, beta: u32) -> f64 {
    let mut sum = 0.0;
    let mut freq = 1.0;
    let mut amp = 1.0;
    let fall = if beta == 1 { 0.5 } else { 0.25 };
    for _ in 0..octaves {
        sum += amp * noise(lat, p * freq);
        freq *= 2.0;
        amp *= fall;
    }
    sum
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The matrices M_c = W_c I + ∇W_c d_cᵀ with ∇noise(x) = Σ_c M_c g_c, and Σ_c W_c |d_c|.
    fn cell_terms(f: DVec3) -> ([glam::DMat3; 8], f64) {
        let dc1 = |t: f64| 6.0 * t.abs() * (t.abs() - 1.0) * t.signum();
        let mut m = [glam::DMat3::ZERO; 8];
        let mut val_bound = 0.0;
        for (c, mc) in m.iter_mut().enumerate() {
            let o = DVec3::new((c & 1) as f64, ((c >> 1) & 1) as f64, ((c >> 2) & 1) as f64);
            let d = f - o;
            let w = c1(d.x) * c1(d.y) * c1(d.z);
            let gw = DVec3::new(
                dc1(d.x) * c1(d.y) * c1(d.z),
                c1(d.x) * dc1(d.y) * c1(d.z),
                c1(d.x) * c1(d.y) * dc1(d.z),
            );
            // Column j of ∇W_c d_cᵀ is ∇W_c d_c[j].
            *mc = glam::DMat3::from_diagonal(DVec3::splat(w))
                + glam::DMat3::from_cols(gw * d.x, gw * d.y, gw * d.z);
            val_bound += w * d.length();
        }
        (m, val_bound)
    }

    /// max over unit gradients g_c of |Σ_c M_c g_c| = max over unit u of Σ_c |M_cᵀ u|
    /// (for fixed u the best g_c is M_cᵀu / |M_cᵀu|), by restarts of the fixed-point
    /// iteration u <- normalise(Σ_c M_c g_c(u)), which never decreases the objective.
    fn worst_gradient(m: &[glam::DMat3; 8]) -> f64 {
        let objective = |u: DVec3| {
            m.iter()
                .map(|mc| (mc.transpose() * u).length())
                .sum::<f64>()
        };
        let mut best: f64 = 0.0;
        for start in 0..26 {
            let s = DVec3::new(
                (start % 3) as f64 - 1.0,
                ((start / 3) % 3) as f64 - 1.0,
                (start / 9) as f64 - 1.0,
            );
            let mut u = if s == DVec3::ZERO { DVec3::ONE } else { s }.normalize();
            for _ in 0..30 {
                let g: DVec3 = m
                    .iter()
                    .map(|mc| *mc * (mc.transpose() * u).normalize_or_zero())
                    .sum();
                if g.length() == 0.0 {
                    break;
                }
                u = g.normalize();
            }
            best = best.max(objective(u));
        }
        best
    }

    #[test]
    fn noise_lipschitz_bound_holds() {
        // The cell is symmetric under x -> 1 - x per axis, so [0, 1/2]³ covers it.
        let n = 20;
        let (mut gmax, mut vmax): (f64, f64) = (0.0, 0.0);
        for i in 0..=n {
            for j in 0..=n {
                for k in 0..=n {
                    let f = DVec3::new(i as f64, j as f64, k as f64) / (2 * n) as f64;
                    let (m, v) = cell_terms(f);
                    gmax = gmax.max(worst_gradient(&m));
                    vmax = vmax.max(v);
                }
            }
        }
        eprintln!("worst-case |grad noise| {gmax}, |noise| bound {vmax}");
        assert!(gmax < NOISE_LIP * 0.98, "gradient bound {gmax}");
        assert!(vmax < NOISE_MAX * 0.98, "value bound {vmax}");
    }

    #[test]
    fn fractal_lipschitz_matches_hart() {
        assert!((fractal_lipschitz(6, 1) - 18.0).abs() < 1e-12);
        assert!((fractal_lipschitz(6, 2) - 3.0 * (2.0 - 0.5f64.powi(5))).abs() < 1e-12);
        assert!((fractal_lipschitz(1, 2) - 3.0).abs() < 1e-12);
    }
}
