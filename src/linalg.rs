//! Small dense linear algebra the scene needs: eigen- and singular values of 3x3 matrices
//! (for the Lipschitz constant of `linear`, Hart Appendix E, and the mesher's QEF) and the
//! Euler rotation of `transform`.

use glam::{DMat3, DVec3};

/// Singular values of `m`, largest first, from the eigenvalues of mᵀm (`symmetric_eigen`;
/// Hart suggests the power method instead).
pub fn singular_values(m: DMat3) -> [f64; 3] {
    let s = m.transpose() * m;
    let a = [
        [s.x_axis.x, s.y_axis.x, s.z_axis.x],
        [s.x_axis.y, s.y_axis.y, s.z_axis.y],
        [s.x_axis.z, s.y_axis.z, s.z_axis.z],
    ];
    let mut ev = symmetric_eigen(a).0.map(|e| e.max(0.0));
    ev.sort_by(|x, y| y.total_cmp(x));
    ev.map(f64::sqrt)
}

/// Eigenvalues and unit eigenvectors (the i-th vector the i-th value's) of a symmetric 3x3
/// matrix, by cyclic Jacobi rotations: exact to rounding (the mesher's QEF and `linear`'s
/// Lipschitz constant use it).
pub fn symmetric_eigen(mut a: [[f64; 3]; 3]) -> ([f64; 3], [DVec3; 3]) {
    let mut v = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    for _ in 0..64 {
        let off = a[0][1].abs() + a[0][2].abs() + a[1][2].abs();
        let diag = a[0][0].abs() + a[1][1].abs() + a[2][2].abs();
        if off <= 1e-300 || off <= 1e-17 * diag {
            break;
        }
        for (p, q) in [(0, 1), (0, 2), (1, 2)] {
            if a[p][q] == 0.0 {
                continue;
            }
            let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
            let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
            let c = 1.0 / (t * t + 1.0).sqrt();
            let s = t * c;
            // A ← Jᵀ A J, V ← V J, with J the rotation in the (p, q) plane.
            for row in &mut a {
                let (akp, akq) = (row[p], row[q]);
                row[p] = c * akp - s * akq;
                row[q] = s * akp + c * akq;
            }
            let (rp, rq) = (a[p], a[q]);
            for k in 0..3 {
                a[p][k] = c * rp[k] - s * rq[k];
                a[q][k] = s * rp[k] + c * rq[k];
            }
            for row in &mut v {
                let (vp, vq) = (row[p], row[q]);
                row[p] = c * vp - s * vq;
                row[q] = s * vp + c * vq;
            }
        }
    }
    let col = |k: usize| DVec3::new(v[0][k], v[1][k], v[2][k]);
    ([a[0][0], a[1][1], a[2][2]], [col(0), col(1), col(2)])
}

/// `R = Rz(rz) Ry(ry) Rx(rx)` for Euler angles in degrees (SCENE_FORMAT.md, `transform`).
pub fn euler_xyz_deg(r: DVec3) -> DMat3 {
    let r = r * (std::f64::consts::PI / 180.0);
    DMat3::from_rotation_z(r.z) * DMat3::from_rotation_y(r.y) * DMat3::from_rotation_x(r.x)
}

/// Builds a matrix from row-major rows.
pub fn from_rows(rows: &[DVec3; 3]) -> DMat3 {
    DMat3::from_cols(rows[0], rows[1], rows[2]).transpose()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn singular_values_of_diagonal_and_rotated() {
        let d = DMat3::from_diagonal(DVec3::new(3.0, -0.5, 2.0));
        let r = euler_xyz_deg(DVec3::new(10.0, 20.0, 30.0));
        let sv = singular_values(r * d * r.transpose());
        for (got, want) in sv.iter().zip([3.0, 2.0, 0.5]) {
            assert!((got - want).abs() < 1e-12, "{sv:?}");
        }
    }

    #[test]
    fn shear_singular_values_match_closed_form() {
        // [[1, k], [0, 1]] has sigma_max = (k + sqrt(k^2 + 4)) / 2.
        let k = 1.7;
        let m = from_rows(&[DVec3::new(1.0, k, 0.0), DVec3::Y, DVec3::Z]);
        let sv = singular_values(m);
        assert!((sv[0] - (k + (k * k + 4.0f64).sqrt()) / 2.0).abs() < 1e-12);
    }
}
