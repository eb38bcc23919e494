//! What the compiler and the evaluator share, below both: the noise lattice, the Lipschitz
//! constants (and maxima) of noise and of the soft-object falloffs, and Bezier points.
//! `compile` proves its bounds with these; `eval` computes the functions they bound.

use crate::util::SplitMix64;
use glam::DVec3;

/// A Lipschitz constant of one octave of `eval::noise::noise`, for any lattice of unit vectors.
///
/// Hart derives 3 (Lip C_1 = 3/2 times Lip Γ = 2). With ∇noise = Σ_c M_c g_c,
/// M_c = W_c I + ∇W_c d_cᵀ, the worst case over all unit gradients is
/// sup_x max_|u|=1 Σ_c |M_cᵀ u|; the test `noise_lipschitz_bound_holds` evaluates it over the
/// cell and finds about 2.18, so Hart's 3 holds with margin.
pub const NOISE_LIP: f64 = 3.0;
/// A bound on |noise(x)|: Σ_c W_c |d_c| peaks at √3/2 in the cell centre (same test).
pub const NOISE_MAX: f64 = 1.0;

const TABLE: usize = 256;

/// The seeded lattice: a permutation for hashing and 256 random unit vectors.
#[derive(Clone, Debug, PartialEq)]
pub struct Lattice {
    perm: Vec<u8>,
    grads: Vec<DVec3>,
}

impl Lattice {
    pub fn new(seed: i64) -> Lattice {
        let mut rng = SplitMix64::new(seed as u64 ^ 0x0005_eed0_f2e0_u64);
        let mut perm: Vec<u8> = (0..TABLE).map(|i| i as u8).collect();
        for i in (1..TABLE).rev() {
            let j = (rng.next_u64() % (i as u64 + 1)) as usize;
            perm.swap(i, j);
        }
        let grads = (0..TABLE)
            .map(|_| {
                loop {
                    let v = DVec3::new(rng.signed(), rng.signed(), rng.signed());
                    let l = v.length();
                    if l > 1e-3 && l <= 1.0 {
                        break v / l;
                    }
                }
            })
            .collect();
        Lattice { perm, grads }
    }

    /// The lattice gradient of integer point (i, j, k).
    #[inline]
    pub fn grad(&self, i: i64, j: i64, k: i64) -> DVec3 {
        let h = self.hash(self.hash(self.hash(0, i), j), k);
        self.gradient_at(h)
    }

    /// One step of the lattice hash: perm[(h + i) mod TABLE].
    #[inline]
    pub fn hash(&self, h: i64, i: i64) -> i64 {
        self.perm[((h + i) & (TABLE as i64 - 1)) as usize] as i64
    }

    /// The gradient a full hash of (i, j, k) names.
    #[inline]
    pub fn gradient_at(&self, h: i64) -> DVec3 {
        self.grads[h as usize]
    }

    pub fn gradients(&self) -> &[DVec3] {
        &self.grads
    }
    pub fn permutation(&self) -> &[u8] {
        &self.perm
    }
}

/// Lipschitz constant of `eval::noise::fractal_noise`: Hart Eq. 47 (β = 1: 3n) and Eq. 48 (β = 2:
/// 3(2 − 2^(1−n))), i.e. Σ_i NOISE_LIP · 2^i / 2^(βi).
pub fn fractal_lipschitz(octaves: u32, beta: u32) -> f64 {
    let ratio: f64 = if beta == 1 { 1.0 } else { 0.5 };
    (0..octaves).map(|i| NOISE_LIP * ratio.powi(i as i32)).sum()
}

/// A bound on |fractal_noise|.
pub fn fractal_max(octaves: u32, beta: u32) -> f64 {
    let fall: f64 = if beta == 1 { 0.5 } else { 0.25 };
    (0..octaves).map(|i| NOISE_MAX * fall.powi(i as i32)).sum()
}

/// Lip C_R for the cubic falloff times R: |C'(R/2)| R = 3/2 (Hart Eq. 36).
pub const CUBIC_LIP_TIMES_R: f64 = 1.5;
/// Lip C_R for (1 - r²/R²)³ times R: max over s of 6 s (1 - s²)², at s² = 1/5: 96 / (25 √5).
pub const WYVILL_LIP_TIMES_R: f64 = 1.717_300_206_719_838_4;

/// The cubic Bezier segment with control points `p` at parameter `t` (the compiler samples
/// its chords, the evaluator refines distances on it).
#[inline]
pub fn bezier(p: &[DVec3; 4], t: f64) -> DVec3 {
    let u = 1.0 - t;
    p[0] * (u * u * u) + p[1] * (3.0 * u * u * t) + p[2] * (3.0 * u * t * t) + p[3] * (t * t * t)
}
