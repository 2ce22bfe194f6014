//! The linear algebra the rest rests on: a dense Cholesky solve (the solver's dense path, the lens
//! fits), preconditioned conjugate gradients (the solver's path for many photos) and a symmetric
//! system that is dense when small and sparse beyond (the photometric gains), the smallest
//! eigenvalue of a symmetric 3×3 matrix (how well a photo's rotation is held), and a 3×3
//! symmetric eigen-decomposition (the horizon's up direction).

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

/// Up to this many unknowns a [`SymmetricSystem`] is dense and solved by Cholesky.
pub const DENSE_MAX_DIM: usize = 600;

/// A symmetric positive-definite system assembled entry by entry. Up to [`DENSE_MAX_DIM`]
/// unknowns it is a dense matrix solved by [`cholesky_solve`]; beyond, its non-zero entries are
/// kept by row and it is solved by Jacobi-preconditioned conjugate gradients, so a system whose
/// rows couple a few neighbours each (the photometric gains of thousands of photos) costs memory
/// and time in proportion to its non-zeros, not `n²` and `n³`.
pub enum SymmetricSystem {
    Dense(Vec<Vec<f64>>),
    Sparse(Vec<std::collections::BTreeMap<usize, f64>>),
}

impl SymmetricSystem {
    /// A zero system of `dim` unknowns.
    pub fn zeros(dim: usize) -> Self {
        if dim <= DENSE_MAX_DIM {
            Self::Dense(vec![vec![0.0; dim]; dim])
        } else {
            Self::Sparse(vec![Default::default(); dim])
        }
    }

    /// Adds `v` to entry (i, j) (the caller adds (j, i) too).
    #[inline]
    pub fn add(&mut self, i: usize, j: usize, v: f64) {
        match self {
            Self::Dense(a) => a[i][j] += v,
            Self::Sparse(rows) => *rows[i].entry(j).or_insert(0.0) += v,
        }
    }

    /// Solves `A x = b`.
    pub fn solve(self, b: &[f64]) -> Result<Vec<f64>> {
        match self {
            Self::Dense(a) => cholesky_solve(a, b),
            Self::Sparse(rows) => sparse_pcg(&rows, b),
        }
    }
}

/// Conjugate gradients with the diagonal as preconditioner, to a relative residual of 1e-13.
fn sparse_pcg(rows: &[std::collections::BTreeMap<usize, f64>], b: &[f64]) -> Result<Vec<f64>> {
    let csr: Vec<Vec<(usize, f64)>> = rows
        .iter()
        .map(|r| r.iter().map(|(&j, &v)| (j, v)).collect())
        .collect();
    let diag: Vec<f64> = rows
        .iter()
        .enumerate()
        .map(|(i, r)| r.get(&i).copied().unwrap_or(0.0))
        .collect();
    if !diag.iter().all(|d| d.is_finite() && *d > 0.0) {
        return Err(not_definite());
    }
    let matvec = |x: &[f64], y: &mut [f64]| {
        for (yi, row) in y.iter_mut().zip(&csr) {
            *yi = row.iter().map(|&(j, v)| v * x[j]).sum();
        }
    };
    let jacobi = |r: &[f64], z: &mut [f64]| {
        for ((z, r), d) in z.iter_mut().zip(r).zip(&diag) {
            *z = r / d;
        }
    };
    pcg(b, 1e-13, matvec, jacobi)
}

fn not_definite() -> Error {
    Error::Diverged("the normal equations are not positive definite".into())
}

/// Preconditioned conjugate gradients for `A x = b` (A symmetric positive definite, given by
/// `matvec(x, y)`: y = A x; `precond(r, z)`: z ≈ A⁻¹ r), from x = 0 until the residual is below
/// `tol` relative to `b`, at most `max(10 n, 100)` iterations.
pub fn pcg(
    b: &[f64],
    tol: f64,
    matvec: impl Fn(&[f64], &mut [f64]),
    precond: impl Fn(&[f64], &mut [f64]),
) -> Result<Vec<f64>> {
    let n = b.len();
    let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
    let mut x = vec![0.0; n];
    if b.iter().all(|v| *v == 0.0) {
        return Ok(x);
    }
    let mut r = b.to_vec();
    let mut z = vec![0.0; n];
    precond(&r, &mut z);
    let mut p = z.clone();
    let mut rz = dot(&r, &z);
    let b_norm = dot(b, b).sqrt().max(1e-300);
    let mut ap = vec![0.0; n];
    for _ in 0..(10 * n).max(100) {
        matvec(&p, &mut ap);
        let pap = dot(&p, &ap);
        if pap <= 0.0 || !pap.is_finite() {
            return Err(not_definite());
        }
        let alpha = rz / pap;
        for k in 0..n {
            x[k] += alpha * p[k];
            r[k] -= alpha * ap[k];
        }
        if dot(&r, &r).sqrt() < tol * b_norm {
            break;
        }
        precond(&r, &mut z);
        let rz_new = dot(&r, &z);
        let beta = rz_new / rz;
        rz = rz_new;
        for k in 0..n {
            p[k] = z[k] + beta * p[k];
        }
    }
    Ok(x)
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
