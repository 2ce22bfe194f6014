//! The small dense linear algebra the rest rests on: a Cholesky solve (the solver's dense path,
//! the photometric and lens fits), the smallest eigenvalue of a symmetric 3×3 matrix (how well a
//! photo's rotation is held), and a 3×3 symmetric eigen-decomposition (the horizon's up direction).

use glam::{DMat3, DVec3};

use crate::error::{Error, Result};

/// The Cholesky factor `L` (`A = L Lᵀ`) of a symmetric positive-definite matrix, kept to solve
/// many right-hand sides (the covariance blocks of an alignment).
pub struct Cholesky {
    l: Vec<Vec<f64>>,
}

impl Cholesky {
    /// Factors `a` (its lower triangle is read); errors when it is not positive definite.
    pub fn new(mut a: Vec<Vec<f64>>) -> Result<Self> {
        let n = a.len();
        for j in 0..n {
            let mut d = a[j][j];
            for k in 0..j {
                d -= a[j][k] * a[j][k];
            }
            if d <= 0.0 || !d.is_finite() {
                return Err(Error::Diverged(
                    "the normal equations are not positive definite".into(),
                ));
            }
            let d = d.sqrt();
            a[j][j] = d;
            for i in j + 1..n {
                let mut s = a[i][j];
                for k in 0..j {
                    s -= a[i][k] * a[j][k];
                }
                a[i][j] = s / d;
            }
        }
        Ok(Self { l: a })
    }

    /// `x` with `A x = b`.
    pub fn solve(&self, b: &[f64]) -> Vec<f64> {
        let (a, n) = (&self.l, b.len());
        let mut y = b.to_vec();
        for i in 0..n {
            for k in 0..i {
                y[i] -= a[i][k] * y[k];
            }
            y[i] /= a[i][i];
        }
        for i in (0..n).rev() {
            for k in i + 1..n {
                y[i] -= a[k][i] * y[k];
            }
            y[i] /= a[i][i];
        }
        y
    }
}

/// Dense Cholesky solve of a symmetric positive-definite system.
pub fn cholesky_solve(a: Vec<Vec<f64>>, b: &[f64]) -> Result<Vec<f64>> {
    Ok(Cholesky::new(a)?.solve(b))
}

/// Smallest eigenvalue of a symmetric 3×3 matrix (closed form).
pub fn min_eigenvalue(m: DMat3) -> f64 {
    let (a, b, c) = (m.x_axis.x, m.y_axis.y, m.z_axis.z);
    let (d, e, f) = (m.y_axis.x, m.z_axis.y, m.z_axis.x);
    let p1 = d * d + e * e + f * f;
    let q = (a + b + c) / 3.0;
    let p2 = (a - q).powi(2) + (b - q).powi(2) + (c - q).powi(2) + 2.0 * p1;
    let p = (p2 / 6.0).sqrt();
    if p < 1e-300 {
        return q;
    }
    let bm = (m - DMat3::from_diagonal(DVec3::splat(q))) * (1.0 / p);
    let r = (bm.determinant() / 2.0).clamp(-1.0, 1.0);
    let phi = r.acos() / 3.0;
    q + 2.0 * p * (phi + 2.0 * std::f64::consts::PI / 3.0).cos()
}

/// Eigen-decomposition of a symmetric 3×3 matrix by cyclic Jacobi rotations: `(values, vectors)`
/// with `vectors[k]` the unit eigenvector of `values[k]`, sorted by increasing value.
pub fn sym_eigen(a: [[f64; 3]; 3]) -> ([f64; 3], [DVec3; 3]) {
    let mut a = a;
    let mut v = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    for _ in 0..50 {
        let off = a[0][1].powi(2) + a[0][2].powi(2) + a[1][2].powi(2);
        if off < 1e-30 {
            break;
        }
        for (p, q) in [(0, 1), (0, 2), (1, 2)] {
            if a[p][q].abs() < 1e-300 {
                continue;
            }
            let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
            let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
            let t = if theta == 0.0 { 1.0 } else { t };
            let c = 1.0 / (t * t + 1.0).sqrt();
            let s = t * c;
            for k in 0..3 {
                let (akp, akq) = (a[k][p], a[k][q]);
                a[k][p] = c * akp - s * akq;
                a[k][q] = s * akp + c * akq;
            }
            for k in 0..3 {
                let (apk, aqk) = (a[p][k], a[q][k]);
                a[p][k] = c * apk - s * aqk;
                a[q][k] = s * apk + c * aqk;
            }
            for row in v.iter_mut() {
                let (vp, vq) = (row[p], row[q]);
                row[p] = c * vp - s * vq;
                row[q] = s * vp + c * vq;
            }
        }
    }
    let mut idx = [0, 1, 2];
    idx.sort_by(|&i, &j| a[i][i].total_cmp(&a[j][j]));
    let vals = idx.map(|i| a[i][i]);
    let vecs = idx.map(|i| DVec3::new(v[0][i], v[1][i], v[2][i]).normalize());
    (vals, vecs)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn min_eigenvalue_of_known_matrices() {
        let m = DMat3::from_diagonal(DVec3::new(3.0, 1.0, 2.0));
        assert!((min_eigenvalue(m) - 1.0).abs() < 1e-12);
        let r = crate::geometry::rotation::axis_angle(DVec3::new(1.0, 2.0, 3.0), 0.7);
        assert!((min_eigenvalue(r * m * r.transpose()) - 1.0).abs() < 1e-9);
    }
}
