//! The block-sparse Levenberg–Marquardt step.
//!
//! Unknowns: a tangent step θ_i ∈ ℝ³ per free image (see [`crate::geometry::rotation`]) and, optionally, the
//! shared intrinsics (f, cx, cy, k1, k2 in the order of [`N_INTRINSICS`]) and per-photo focal
//! lengths `f_i = z_i f` as steps of `ζ_i = ln z_i` (the base photo's z held: gauge). The seed's constrained system
//! `[[H, Q], [Qᵀ, 0]] [ΔQ; Λ] = −[G; 0]` (Lagrange multipliers keeping `q_i · δq_i = 0`) is solved in
//! its documented equivalent tangent-space form: with `δq_i = B_i θ_i`, `Bᵢ` an orthonormal basis of
//! the tangent space at `q_i`, it reduces to `Bᵀ H B θ = −Bᵀ G`, the same step in a smaller,
//! positive-definite system ([`kkt_step`] solves the full Lagrange form, and a test checks both agree).
//! The base image's rotation is held fixed (gauge). Damping is Marquardt's: `A + μ diag(A)`.
//!
//! The reduced matrix is block-sparse (3×3 blocks, non-zero only for adjacent pairs) with a dense
//! border for the intrinsics. Up to [`DENSE_MAX_DIM`] unknowns it is solved by dense Cholesky;
//! beyond, by conjugate gradients with a block-Jacobi preconditioner (cost per iteration linear in
//! the number of pairs).

use glam::{DMat3, DVec3};

use crate::correlation::{DirectionSums, PairSystem, LN_FB, N_COLUMNS, N_INTRINSICS};
use crate::error::{Error, Result};
use crate::geometry::linalg::cholesky_solve;

/// Above this many unknowns the solve switches from dense Cholesky to preconditioned CG.
pub const DENSE_MAX_DIM: usize = 600;

/// Which unknowns are free.
#[derive(Clone, Debug, PartialEq)]
pub struct Layout {
    /// Index of each image's first unknown, `None` when its rotation is held fixed.
    pub rot_var: Vec<Option<usize>>,
    /// Index of each of f, cx, cy, k1, k2, `None` when held fixed.
    pub int_var: [Option<usize>; N_INTRINSICS],
    /// Index of each image's `ζ_i` (per-photo focal length), `None` when held; empty when no
    /// photo's is free.
    pub zoom_var: Vec<Option<usize>>,
    pub dim: usize,
}

impl Layout {
    /// Free rotations for images with `free[i]`, and intrinsics with `intrinsics[c]`.
    pub fn new(free: &[bool], intrinsics: [bool; N_INTRINSICS]) -> Self {
        Self::with_zoom(free, intrinsics, &[])
    }

    /// [`Layout::new`] plus a free focal length `f_i = z_i f` for each image with `zoom[i]`.
    pub fn with_zoom(free: &[bool], intrinsics: [bool; N_INTRINSICS], zoom: &[bool]) -> Self {
        let mut dim = 0;
        let rot_var = free
            .iter()
            .map(|&f| {
                f.then(|| {
                    dim += 3;
                    dim - 3
                })
            })
            .collect();
        let mut one = |on: bool| {
            on.then(|| {
                dim += 1;
                dim - 1
            })
        };
        let int_var = intrinsics.map(&mut one);
        let zoom_var: Vec<Option<usize>> = if zoom.iter().any(|&z| z) {
            zoom.iter().map(|&z| one(z)).collect()
        } else {
            Vec::new()
        };
        Self {
            rot_var,
            int_var,
            zoom_var,
            dim,
        }
    }

    /// The unknown of each global slot: the shared intrinsics, then each image's ζ.
    fn global_vars(&self) -> Vec<Option<usize>> {
        self.int_var.iter().chain(&self.zoom_var).copied().collect()
    }
}

/// Focal lengths of the evaluation the sums came from: the shared f and each photo's `z_i`
/// (`f_i = z_i f`; empty = all 1).
#[derive(Clone, Copy, Debug)]
pub struct Focals<'a> {
    pub f: f64,
    pub zoom: &'a [f64],
}

impl Focals<'_> {
    fn z(&self, i: usize) -> f64 {
        self.zoom.get(i).copied().unwrap_or(1.0)
    }
}

/// One direction's derivatives with respect to the global slots, as combinations of the sums'
/// [`N_COLUMNS`] columns: `(slot, coefficients)`. f: `∂e/∂f = z_t` × column f (see
/// [`DirectionSums`]); ζ_t: column [`LN_FB`]; ζ_s: `f_t` × column f − column ln f_b (since
/// `f ∂e/∂f = ∂e/∂ζ_s + ∂e/∂ζ_t`).
fn global_columns(
    target: usize,
    source: usize,
    focals: &Focals,
    zoom: bool,
) -> Vec<(usize, [f64; N_COLUMNS])> {
    let unit = |c: usize, v: f64| {
        let mut a = [0.0; N_COLUMNS];
        a[c] = v;
        a
    };
    let zt = focals.z(target);
    let mut out: Vec<(usize, [f64; N_COLUMNS])> = (0..N_INTRINSICS)
        .map(|c| (c, unit(c, if c == 0 { zt } else { 1.0 })))
        .collect();
    if zoom {
        out.push((N_INTRINSICS + target, unit(LN_FB, 1.0)));
        let mut s = unit(0, focals.f * zt);
        s[LN_FB] = -1.0;
        out.push((N_INTRINSICS + source, s));
    }
    out
}

/// The assembled normal equations `A x = −g` (A = JᵀJ, g = Jᵀe), block-sparse.
#[derive(Clone, Debug)]
pub struct NormalEquations {
    pub layout: Layout,
    /// Diagonal 3×3 blocks, per image (zero for fixed images).
    diag: Vec<DMat3>,
    /// Off-diagonal blocks `(i, j, A_ij)` with i < j, both free.
    off: Vec<(usize, usize, DMat3)>,
    /// The unknown of each global slot (shared intrinsics, then per-photo ζ), see [`Layout`].
    glob_var: Vec<Option<usize>>,
    /// Rotation–global coupling per image: entry x = A_{θ_i, slot x}.
    border: Vec<Vec<DVec3>>,
    /// Globals block.
    corner: Vec<Vec<f64>>,
    g_rot: Vec<DVec3>,
    g_glob: Vec<f64>,
}

impl NormalEquations {
    /// Sums the pairs' contributions (every photo at the shared focal length).
    pub fn assemble(layout: Layout, pairs: &[[usize; 2]], systems: &[PairSystem]) -> Self {
        Self::assemble_with(layout, pairs, systems, &Focals { f: 1.0, zoom: &[] })
    }

    /// [`NormalEquations::assemble`] for sums evaluated at per-photo focal lengths `focals`.
    pub fn assemble_with(
        layout: Layout,
        pairs: &[[usize; 2]],
        systems: &[PairSystem],
        focals: &Focals,
    ) -> Self {
        let n = layout.rot_var.len();
        let glob_var = layout.global_vars();
        let ng = glob_var.len();
        let zoom = ng > N_INTRINSICS;
        let mut s = Self {
            diag: vec![DMat3::ZERO; n],
            off: Vec::with_capacity(pairs.len()),
            border: vec![vec![DVec3::ZERO; ng]; n],
            corner: vec![vec![0.0; ng]; ng],
            g_rot: vec![DVec3::ZERO; n],
            g_glob: vec![0.0; ng],
            glob_var,
            layout,
        };
        for (&[a, b], sys) in pairs.iter().zip(systems) {
            let (g_a, g_b, h_aa, h_ab, h_bb) = sys.rotation_blocks();
            s.diag[a] += h_aa;
            s.diag[b] += h_bb;
            s.g_rot[a] += g_a;
            s.g_rot[b] += g_b;
            if s.layout.rot_var[a].is_some() && s.layout.rot_var[b].is_some() {
                s.off.push((a, b, h_ab));
            }
            // Direction a→b: ∂e/∂θ_b = j, ∂e/∂θ_a = −j; b→a: the reverse.
            for (dir, target, source) in [(&sys.ab, b, a), (&sys.ba, a, b)] {
                s.add_globals(dir, target, source, focals, zoom);
            }
        }
        s
    }

    /// One direction's global rows: its columns combined per [`global_columns`].
    fn add_globals(
        &mut self,
        dir: &DirectionSums,
        target: usize,
        source: usize,
        focals: &Focals,
        zoom: bool,
    ) {
        let cols = global_columns(target, source, focals, zoom);
        let comb = |w: &[f64; N_COLUMNS], x: &dyn Fn(usize) -> f64| {
            (0..N_COLUMNS).map(|c| w[c] * x(c)).sum::<f64>()
        };
        for (x, wx) in &cols {
            let hr = (0..N_COLUMNS).fold(DVec3::ZERO, |acc, c| acc + dir.h_rot_int[c] * wx[c]);
            self.border[target][*x] += hr;
            self.border[source][*x] -= hr;
            self.g_glob[*x] += comb(wx, &|c| dir.g_int[c]);
            for (y, wy) in &cols {
                self.corner[*x][*y] += comb(wx, &|c| comb(wy, &|d| dir.h_int[c][d]));
            }
        }
    }

    /// The reduced gradient restricted to the free unknowns.
    pub fn gradient(&self) -> Vec<f64> {
        let mut g = vec![0.0; self.layout.dim];
        for (i, v) in self.layout.rot_var.iter().enumerate() {
            if let Some(v) = *v {
                g[v..v + 3].copy_from_slice(&self.g_rot[i].to_array());
            }
        }
        for (c, v) in self.glob_var.iter().enumerate() {
            if let Some(v) = *v {
                g[v] = self.g_glob[c];
            }
        }
        g
    }

    /// Diagonal 3×3 block of image i (its information matrix).
    pub fn diag_block(&self, i: usize) -> DMat3 {
        self.diag[i]
    }

    /// `y = A x` (undamped), on the free unknowns.
    fn matvec(&self, x: &[f64], y: &mut [f64]) {
        y.iter_mut().for_each(|v| *v = 0.0);
        let lay = &self.layout;
        let v3 = |x: &[f64], i: usize| DVec3::new(x[i], x[i + 1], x[i + 2]);
        let add3 = |y: &mut [f64], i: usize, d: DVec3| {
            y[i] += d.x;
            y[i + 1] += d.y;
            y[i + 2] += d.z;
        };
        for (i, v) in lay.rot_var.iter().enumerate() {
            if let Some(v) = *v {
                add3(y, v, self.diag[i] * v3(x, v));
                for (c, iv) in self.glob_var.iter().enumerate() {
                    if let Some(iv) = *iv {
                        add3(y, v, self.border[i][c] * x[iv]);
                        y[iv] += self.border[i][c].dot(v3(x, v));
                    }
                }
            }
        }
        for &(a, b, m) in &self.off {
            let (va, vb) = (lay.rot_var[a].unwrap_or(0), lay.rot_var[b].unwrap_or(0));
            add3(y, va, m * v3(x, vb));
            add3(y, vb, m.transpose() * v3(x, va));
        }
        for (c, iv) in self.glob_var.iter().enumerate() {
            for (d, jv) in self.glob_var.iter().enumerate() {
                if let (Some(iv), Some(jv)) = (iv, jv) {
                    y[*iv] += self.corner[c][d] * x[*jv];
                }
            }
        }
    }

    /// Diagonal of A on the free unknowns.
    fn diagonal(&self) -> Vec<f64> {
        let mut d = vec![0.0; self.layout.dim];
        for (i, v) in self.layout.rot_var.iter().enumerate() {
            if let Some(v) = *v {
                for k in 0..3 {
                    d[v + k] = self.diag[i].col(k)[k];
                }
            }
        }
        for (c, v) in self.glob_var.iter().enumerate() {
            if let Some(v) = *v {
                d[v] = self.corner[c][c];
            }
        }
        d
    }

    /// The damped diagonal `A_kk + μ max(A_kk, floor)`: the floor keeps unknowns with no information
    /// (a textureless image) from making the system singular.
    fn damped_diagonal(&self, mu: f64) -> Vec<f64> {
        let d = self.diagonal();
        let mean = d.iter().sum::<f64>() / d.len().max(1) as f64;
        let floor = (1e-9 * mean).max(1e-300);
        d.iter().map(|&v| v + mu * v.max(floor) + floor).collect()
    }

    /// Dense copy of the damped matrix (small problems and tests).
    pub fn to_dense(&self, mu: f64) -> Vec<Vec<f64>> {
        let n = self.layout.dim;
        let mut m = vec![vec![0.0; n]; n];
        let mut e = vec![0.0; n];
        let mut col = vec![0.0; n];
        for c in 0..n {
            e[c] = 1.0;
            self.matvec(&e, &mut col);
            e[c] = 0.0;
            for r in 0..n {
                m[r][c] = col[r];
            }
        }
        let dd = self.damped_diagonal(mu);
        let d = self.diagonal();
        for k in 0..n {
            m[k][k] += dd[k] - d[k];
        }
        m
    }

    /// Solves `(A + μ diag A) x = −g` on the free unknowns.
    pub fn solve(&self, mu: f64) -> Result<Vec<f64>> {
        let g = self.gradient();
        if g.is_empty() {
            return Ok(g);
        }
        let rhs: Vec<f64> = g.iter().map(|v| -v).collect();
        let x = if self.layout.dim <= DENSE_MAX_DIM {
            cholesky_solve(self.to_dense(mu), &rhs)?
        } else {
            self.pcg(mu, &rhs)?
        };
        if x.iter().all(|v| v.is_finite()) {
            Ok(x)
        } else {
            Err(Error::Diverged(
                "the linear solve produced non-finite values".into(),
            ))
        }
    }

    /// Conjugate gradients on the damped system, preconditioned by the inverse 3×3 diagonal blocks.
    fn pcg(&self, mu: f64, b: &[f64]) -> Result<Vec<f64>> {
        let n = b.len();
        let dd = self.damped_diagonal(mu);
        let d = self.diagonal();
        // Block-Jacobi preconditioner: inverse damped 3×3 blocks, scalar for the intrinsics.
        let mut pre: Vec<(usize, DMat3)> = Vec::new();
        for (i, v) in self.layout.rot_var.iter().enumerate() {
            if let Some(v) = *v {
                let mut blk = self.diag[i];
                for k in 0..3 {
                    blk.col_mut(k)[k] += dd[v + k] - d[v + k];
                }
                pre.push((v, blk.inverse()));
            }
        }
        let apply_pre = |r: &[f64], z: &mut [f64]| {
            for (k, zk) in z.iter_mut().enumerate() {
                *zk = r[k] / dd[k];
            }
            for &(v, inv) in &pre {
                let p = inv * DVec3::new(r[v], r[v + 1], r[v + 2]);
                z[v..v + 3].copy_from_slice(&p.to_array());
            }
        };
        let matvec = |x: &[f64], y: &mut [f64]| {
            self.matvec(x, y);
            for k in 0..n {
                y[k] += (dd[k] - d[k]) * x[k];
            }
        };
        crate::geometry::linalg::pcg(b, 1e-10, matvec, apply_pre)
    }

    /// Solves with PCG even when small (tests, benchmarks).
    pub fn solve_pcg(&self, mu: f64) -> Result<Vec<f64>> {
        let rhs: Vec<f64> = self.gradient().iter().map(|v| -v).collect();
        self.pcg(mu, &rhs)
    }

    /// Predicted decrease of Σe² for step x: `−(2 gᵀx + xᵀ A x)` (Gauss–Newton model).
    pub fn predicted_decrease(&self, x: &[f64]) -> f64 {
        let g = self.gradient();
        let mut ax = vec![0.0; x.len()];
        self.matvec(x, &mut ax);
        let gx: f64 = g.iter().zip(x).map(|(a, b)| a * b).sum();
        let xax: f64 = x.iter().zip(&ax).map(|(a, b)| a * b).sum();
        -(2.0 * gx + xax)
    }
}

/// The seed's Lagrange form for the rotations alone: given quaternion-space `H` (4n×4n), `G` (4n)
/// and the unit quaternions, solves `[[H, Q], [Qᵀ, 0]] [ΔQ; Λ] = −[G; 0]` densely (Gaussian
/// elimination with partial pivoting). Returns `ΔQ`. For tests and small problems.
pub fn kkt_step(h: &[Vec<f64>], g: &[f64], qs: &[[f64; 4]]) -> Result<Vec<f64>> {
    let n4 = g.len();
    let n = qs.len();
    let dim = n4 + n;
    let mut m = vec![vec![0.0; dim + 1]; dim];
    for r in 0..n4 {
        m[r][..n4].copy_from_slice(&h[r][..n4]);
        m[r][dim] = -g[r];
    }
    for (i, q) in qs.iter().enumerate() {
        for k in 0..4 {
            m[4 * i + k][n4 + i] = q[k];
            m[n4 + i][4 * i + k] = q[k];
        }
    }
    for c in 0..dim {
        let p = (c..dim)
            .max_by(|&a, &b| m[a][c].abs().total_cmp(&m[b][c].abs()))
            .unwrap_or(c);
        if m[p][c].abs() < 1e-300 {
            return Err(Error::Diverged("the Lagrange system is singular".into()));
        }
        m.swap(c, p);
        for r in 0..dim {
            if r != c {
                let f = m[r][c] / m[c][c];
                if f != 0.0 {
                    for k in c..=dim {
                        m[r][k] -= f * m[c][k];
                    }
                }
            }
        }
    }
    Ok((0..n4).map(|r| m[r][dim] / m[r][r]).collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::correlation::{accumulate_pair, TermOptions};
    use crate::geometry::camera::Intrinsics;
    use crate::geometry::rotation::{from_yaw_pitch_roll, tangent_basis};
    use crate::imaging::filter::sobel;
    use crate::imaging::image::{GradPlane, Plane};

    fn textured(w: usize, h: usize, seed: u32) -> GradPlane {
        let p = Plane::from_fn(w, h, |u, v| {
            let x = u as f32 * 0.21 + seed as f32;
            let y = v as f32 * 0.17;
            (x.sin() * y.cos() + (0.13 * x + 0.4 * y).sin()) * 0.5
        });
        let (gx, gy) = sobel(&p);
        GradPlane::new(&p, &gx, &gy)
    }

    /// Three overlapping views in a row, image 0 fixed.
    fn small_problem() -> (NormalEquations, Vec<[f64; 4]>) {
        let k = Intrinsics::centred(100.0, 96, 72);
        let qs: Vec<_> = (0..3)
            .map(|i| from_yaw_pitch_roll(0.3 * i as f64 + 0.01, 0.02 * i as f64, 0.0))
            .collect();
        let planes: Vec<_> = (0..3).map(|i| textured(96, 72, i)).collect();
        let pairs = vec![[0, 1], [1, 2], [0, 2]];
        let systems: Vec<_> = pairs
            .iter()
            .map(|&[a, b]| {
                accumulate_pair(
                    &planes[a],
                    &planes[b],
                    qs[a],
                    qs[b],
                    &k,
                    0,
                    &TermOptions::default(),
                )
            })
            .collect();
        let layout = Layout::new(&[false, true, true], [false; N_INTRINSICS]);
        (NormalEquations::assemble(layout, &pairs, &systems), qs)
    }

    #[test]
    fn tangent_step_equals_the_lagrange_step_and_keeps_q_dot_dq_zero() {
        let (ne, qs) = small_problem();
        let theta = ne.solve(0.0).unwrap();
        // Build the 4n quaternion-space system of the free images from B A Bᵀ, B g.
        let free = [1usize, 2];
        let bs: Vec<_> = free.iter().map(|&i| tangent_basis(qs[i])).collect();
        let dense = ne.to_dense(0.0);
        let g3 = ne.gradient();
        let n4 = 4 * free.len();
        let mut h = vec![vec![0.0; n4]; n4];
        let mut g = vec![0.0; n4];
        for (a, ba) in bs.iter().enumerate() {
            for r in 0..4 {
                g[4 * a + r] = (0..3).map(|s| ba[s][r] * g3[3 * a + s]).sum();
                for (b, bb) in bs.iter().enumerate() {
                    for c in 0..4 {
                        let mut v = 0.0;
                        for s in 0..3 {
                            for t in 0..3 {
                                v += ba[s][r] * dense[3 * a + s][3 * b + t] * bb[t][c];
                            }
                        }
                        h[4 * a + r][4 * b + c] = v;
                    }
                }
            }
        }
        let free_q: Vec<_> = free.iter().map(|&i| qs[i]).collect();
        let dq = kkt_step(&h, &g, &free_q).unwrap();
        for (a, ba) in bs.iter().enumerate() {
            let dot: f64 = (0..4).map(|k| dq[4 * a + k] * free_q[a][k]).sum();
            assert!(dot.abs() < 1e-12, "q·δq = {dot}");
            for k in 0..4 {
                let from_theta: f64 = (0..3).map(|s| ba[s][k] * theta[3 * a + s]).sum();
                assert!(
                    (from_theta - dq[4 * a + k]).abs() < 1e-9 * (1.0 + dq[4 * a + k].abs()),
                    "{from_theta} vs {}",
                    dq[4 * a + k]
                );
            }
        }
    }

    #[test]
    fn pcg_matches_cholesky() {
        let (ne, _) = small_problem();
        for mu in [0.0, 1e-2] {
            let a = ne.solve(mu).unwrap();
            let b = ne.solve_pcg(mu).unwrap();
            for (x, y) in a.iter().zip(&b) {
                assert!((x - y).abs() < 1e-7 * (1.0 + x.abs()), "{x} vs {y}");
            }
        }
    }

    #[test]
    fn damping_shrinks_the_step_and_prediction_is_positive() {
        let (ne, _) = small_problem();
        let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
        let x0 = ne.solve(0.0).unwrap();
        let x1 = ne.solve(10.0).unwrap();
        assert!(norm(&x1) < norm(&x0));
        assert!(ne.predicted_decrease(&x0) > 0.0);
    }

    #[test]
    fn per_photo_focal_gradient_matches_finite_differences() {
        use crate::correlation::{accumulate_direction_between, DirectionSums};
        use crate::geometry::camera::RadialTerms;
        // A small view a inside a large view b, so no term enters or leaves under the bumps; the
        // planes are smooth with analytic gradients, so the check is of the chain, not a filter.
        let smooth = |w: usize, h: usize, ph: f32| {
            let f = |u: f32, v: f32| (u * 0.03 + ph).sin() * (v * 0.02).cos();
            let fu = |u: f32, v: f32| 0.03 * (u * 0.03 + ph).cos() * (v * 0.02).cos();
            let fv = |u: f32, v: f32| -0.02 * (u * 0.03 + ph).sin() * (v * 0.02).sin();
            let p =
                |g: &dyn Fn(f32, f32) -> f32| Plane::from_fn(w, h, |u, v| g(u as f32, v as f32));
            GradPlane::new(&p(&f), &p(&fu), &p(&fv))
        };
        let (pa, pb) = (smooth(160, 120, 0.0), smooth(480, 360, 1.3));
        let qa = from_yaw_pitch_roll(0.05, 0.02, 0.01);
        let qb = from_yaw_pitch_roll(0.05 - 0.45, 0.02 + 0.4, 0.03);
        let f = 150.0;
        let zoom = [1.04, 0.98];
        let opts = TermOptions {
            principal_point: false,
            zoom: true,
            distortion: RadialTerms::K1,
            ..TermOptions::default()
        };
        let lens = Intrinsics {
            k1: -0.05,
            ..Intrinsics::new(f, 80.3, 59.1)
        };
        let sums = |f: f64, z: [f64; 2]| {
            let ka = Intrinsics {
                f: f * z[0],
                ..lens
            };
            let kb = Intrinsics {
                f: f * z[1],
                ..lens
            };
            let kb = kb.for_image(160, 120, 480, 360);
            PairSystem {
                ab: accumulate_direction_between(&pa, &pb, qa, qb, &ka, &kb, 0, &opts),
                ba: DirectionSums::default(),
            }
        };
        let sys = sums(f, zoom);
        assert_eq!(sys.ab.count, 160 * 120);
        let layout = Layout::with_zoom(
            &[false, false],
            [true, false, false, true, false],
            &[true, true],
        );
        let ne = NormalEquations::assemble_with(
            layout.clone(),
            &[[0, 1]],
            &[sys],
            &Focals { f, zoom: &zoom },
        );
        let g = ne.gradient();
        let sse = |f: f64, z: [f64; 2]| sums(f, z).sse();
        let h = 1e-4;
        let checks = [
            (
                "f",
                layout.int_var[0],
                (sse(f + h * f, zoom) - sse(f - h * f, zoom)) / (2.0 * h * f),
            ),
            (
                "ζ_a (source)",
                layout.zoom_var[0],
                (sse(f, [zoom[0] * h.exp(), zoom[1]]) - sse(f, [zoom[0] * (-h).exp(), zoom[1]]))
                    / (2.0 * h),
            ),
            (
                "ζ_b (target)",
                layout.zoom_var[1],
                (sse(f, [zoom[0], zoom[1] * h.exp()]) - sse(f, [zoom[0], zoom[1] * (-h).exp()]))
                    / (2.0 * h),
            ),
        ];
        for (what, var, fd) in checks {
            let an = 2.0 * g[var.unwrap()];
            assert!(
                (fd - an).abs() < 0.01 * fd.abs().max(an.abs()),
                "{what}: fd {fd} vs {an}"
            );
        }
    }
}
