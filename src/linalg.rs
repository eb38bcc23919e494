//! Small dense linear algebra the scene needs: singular values of 3x3 matrices (for the
//! Lipschitz constant of `linear`, Hart Appendix E) and the Euler rotation of `transform`.

use glam::{DMat3, DVec3};

/// Singular values of `m`, largest first, from the eigenvalues of mᵀm by cyclic Jacobi sweeps
/// (exact to rounding for symmetric 3x3 matrices; Hart suggests the power method instead).
#[allow(clippy::needless_range_loop)] // Jacobi rotations read as index arithmetic
pub fn singular_values(m: DMat3) -> [f64; 3] {
    let s = m.transpose() * m;
    let mut a = [
        [s.x_axis.x, s.y_axis.x, s.z_axis.x],
        [s.x_axis.y, s.y_axis.y, s.z_axis.y],
        [s.x_axis.z, s.y_axis.z, s.z_axis.z],
    ];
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
            let t = if theta == 0.0 { 1.0 } else { t };
            let c = 1.0 / (t * t + 1.0).sqrt();
            let sn = t * c;
            // a <- Jᵀ a J with the rotation J in the (p, q) plane.
            for k in 0..3 {
                let akp = a[k][p];
                let akq = a[k][q];
                a[k][p] = c * akp - sn * akq;
                a[k][q] = sn * akp + c * akq;
            }
            for k in 0..3 {
                let apk = a[p][k];
                let aqk = a[q][k];
                a[p][k] = c * apk - sn * aqk;
                a[q][k] = sn * apk + c * aqk;
            }
        }
    }
    let mut ev = [a[0][0].max(0.0), a[1][1].max(0.0), a[2][2].max(0.0)];
    ev.sort_by(|x, y| y.total_cmp(x));
    ev.map(f64::sqrt)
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
