//! One pair's dense-correlation terms: residuals, gradient and Gauss–Newton Hessian blocks.
//!
//! For the direction a → b, every pixel x of image a whose warp `p = π(K R_b R_aᵀ K⁻¹ x)` lands
//! inside image b (and in front of it) gives one term `e = L_a(x) − L_b(p)` of band-passed
//! luminance, L_b sampled bilinearly together with its Sobel gradient.
//!
//! Rotation derivatives use the tangent parametrisation of [`crate::rotation`]: a step θ rotates
//! a camera by `R ← R (I + 2[θ]×)`, a rotation about a WORLD axis. Because e depends on the two
//! rotations only through `R_b R_aᵀ`, `∂e/∂θ_a = −∂e/∂θ_b`, so one 3-vector per term is enough:
//! `∂e/∂θ_b = R_bᵀ j'` with `j' = 2 f (g_y + ȳ s, −g_x − x̄ s, g_x ȳ − g_y x̄)`, where
//! `(x̄, ȳ) = (r_x/r_z, r_y/r_z)`, `r = R_b R_aᵀ K⁻¹ x`, `g = ∇L_b(p)` and `s = g_x x̄ + g_y ȳ`.
//! The quaternion-space blocks of the seed (`G = Σ e ∂e/∂q`, 4×4 `H`) follow as `B θ`-blocks,
//! [`PairSystem::quaternion_blocks`]; the derivative of e along q itself is zero (R(s q) = s² R(q)).

use glam::{DMat3, DVec3, Vec3};

use crate::camera::{warp_intrinsics_jacobian, Intrinsics};
use crate::image::GradPlane;
use crate::rotation::{quat_to_mat, tangent_basis, Quat};

/// Which derivatives a pass accumulates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TermOptions {
    /// Sample every `stride`-th pixel of the source in both directions.
    pub stride: usize,
    /// Also accumulate derivatives with respect to f, cx, cy.
    pub intrinsics: bool,
    /// Pixels this close to a border (in level pixels) are skipped on both sides: the band-pass
    /// filter's replicated border makes them disagree between overlapping images.
    pub margin: usize,
}

impl Default for TermOptions {
    fn default() -> Self {
        Self {
            stride: 1,
            intrinsics: true,
            margin: 0,
        }
    }
}

/// Sums over the terms of one direction, in the WORLD frame. Index order of intrinsics: f, cx, cy
/// (derivatives with respect to the full-resolution values).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DirectionSums {
    /// Σ e².
    pub sse: f64,
    /// Number of terms.
    pub count: u64,
    /// Σ j jᵀ with j = ∂e/∂θ_target (symmetric 3×3).
    pub h_rot: DMat3,
    /// Σ e j.
    pub g_rot: DVec3,
    /// Σ j kᵀ with k = ∂e/∂(f, cx, cy): column c is Σ j k_c.
    pub h_rot_int: [DVec3; 3],
    /// Σ k kᵀ.
    pub h_int: [[f64; 3]; 3],
    /// Σ e k.
    pub g_int: [f64; 3],
}

impl DirectionSums {
    fn add(&mut self, o: &DirectionSums) {
        self.sse += o.sse;
        self.count += o.count;
        self.h_rot += o.h_rot;
        self.g_rot += o.g_rot;
        for c in 0..3 {
            self.h_rot_int[c] += o.h_rot_int[c];
            self.g_int[c] += o.g_int[c];
            for d in 0..3 {
                self.h_int[c][d] += o.h_int[c][d];
            }
        }
    }
}

/// Both directions of one adjacent pair `(a, b)`: `ab` has target b (terms on a's grid), `ba` target a.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PairSystem {
    pub ab: DirectionSums,
    pub ba: DirectionSums,
}

/// The seed's quaternion-space blocks for one pair: `G_x = Σ e ∂e/∂q_x`, `H_xy = Σ ∂e/∂q_x ∂e/∂q_yᵀ`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QuatBlocks {
    pub g_a: [f64; 4],
    pub g_b: [f64; 4],
    pub h_aa: [[f64; 4]; 4],
    pub h_ab: [[f64; 4]; 4],
    pub h_bb: [[f64; 4]; 4],
}

impl PairSystem {
    /// Σ e² over both directions.
    pub fn sse(&self) -> f64 {
        self.ab.sse + self.ba.sse
    }

    /// Terms over both directions.
    pub fn count(&self) -> u64 {
        self.ab.count + self.ba.count
    }

    /// Gradient and Hessian blocks of this pair with respect to the two rotations' tangent
    /// coordinates `(θ_a, θ_b)`: returns `(g_a, g_b, H_aa, H_ab, H_bb)`.
    pub fn rotation_blocks(&self) -> (DVec3, DVec3, DMat3, DMat3, DMat3) {
        // Direction a→b: ∂e/∂θ_b = j, ∂e/∂θ_a = −j; direction b→a the other way round.
        let g_b = self.ab.g_rot - self.ba.g_rot;
        let g_a = self.ba.g_rot - self.ab.g_rot;
        let h = self.ab.h_rot + self.ba.h_rot;
        (g_a, g_b, h, -h, h)
    }

    /// The seed's 4-D quaternion blocks, mapped through the tangent bases `B(q_a)`, `B(q_b)`:
    /// `∂e/∂q = B (∂e/∂θ)` since ∂e/∂q has no component along q.
    pub fn quaternion_blocks(&self, qa: Quat, qb: Quat) -> QuatBlocks {
        let (g_a, g_b, h_aa, h_ab, h_bb) = self.rotation_blocks();
        let (ba, bb) = (tangent_basis(qa), tangent_basis(qb));
        let vec4 = |b: &[Quat; 3], g: DVec3| {
            let mut out = [0.0; 4];
            for (k, o) in out.iter_mut().enumerate() {
                *o = b[0][k] * g.x + b[1][k] * g.y + b[2][k] * g.z;
            }
            out
        };
        let mat4 = |bl: &[Quat; 3], m: DMat3, br: &[Quat; 3]| {
            let mut out = [[0.0; 4]; 4];
            for (r, row) in out.iter_mut().enumerate() {
                for (c, o) in row.iter_mut().enumerate() {
                    for s in 0..3 {
                        for t in 0..3 {
                            *o += bl[s][r] * m.col(t)[s] * br[t][c];
                        }
                    }
                }
            }
            out
        };
        QuatBlocks {
            g_a: vec4(&ba, g_a),
            g_b: vec4(&bb, g_b),
            h_aa: mat4(&ba, h_aa, &ba),
            h_ab: mat4(&ba, h_ab, &bb),
            h_bb: mat4(&bb, h_bb, &bb),
        }
    }
}

/// Accumulates one direction: source plane `src` (image a), target `dst` (image b), rotations `qa`,
/// `qb`, full-resolution intrinsics `k`, at pyramid `level`.
pub fn accumulate_direction(
    src: &GradPlane,
    dst: &GradPlane,
    qa: Quat,
    qb: Quat,
    k: &Intrinsics,
    level: usize,
    opts: &TermOptions,
) -> DirectionSums {
    let rb = quat_to_mat(qb);
    let m = rb * quat_to_mat(qa).transpose();
    let kl = k.at_level(level);
    let scale = 0.5f64.powi(level as i32);
    let mut local = DirectionSums::default();
    let (m1, m2, m3) = (m.x_axis.as_vec3(), m.y_axis.as_vec3(), m.z_axis.as_vec3());
    let (f, cx, cy) = (kl.f as f32, kl.cx as f32, kl.cy as f32);
    let stride = opts.stride.max(1);
    let (w, h) = (src.width, src.height);
    let mg = opts.margin.min(w.min(h) / 4);
    let (lo, hi_x, hi_y) = (
        mg as f32,
        (dst.width - 1 - mg) as f32,
        (dst.height - 1 - mg) as f32,
    );
    for v in (mg..h - mg).step_by(stride) {
        let ry = (v as f32 - cy) / f;
        let base = m2 * ry + m3;
        let row = &src.data[v * w..(v + 1) * w];
        for u in (mg..w - mg).step_by(stride) {
            let rx = (u as f32 - cx) / f;
            let r: Vec3 = base + m1 * rx;
            if r.z <= 1e-6 {
                continue;
            }
            let iz = 1.0 / r.z;
            let (xn, yn) = (r.x * iz, r.y * iz);
            let (px, py) = (f * xn + cx, f * yn + cy);
            if !(px >= lo && px <= hi_x && py >= lo && py <= hi_y) {
                continue;
            }
            let Some([lb, gx, gy]) = dst.sample(px, py) else {
                continue;
            };
            let e = row[u][0] - lb;
            let s = gx * xn + gy * yn;
            let j = Vec3::new(gy + yn * s, -gx - xn * s, gx * yn - gy * xn) * (2.0 * f);
            let (jd, ed) = (j.as_dvec3(), e as f64);
            local.sse += ed * ed;
            local.count += 1;
            local.g_rot += jd * ed;
            local.h_rot += outer(jd, jd);
            if opts.intrinsics {
                let dp = warp_intrinsics_jacobian(m.x_axis, m.y_axis, m.z_axis, r.as_dvec3());
                let kv = dp.map(|d| -(gx as f64 * d[0] + gy as f64 * d[1]) * scale);
                for c in 0..3 {
                    local.h_rot_int[c] += jd * kv[c];
                    local.g_int[c] += ed * kv[c];
                    for d in 0..3 {
                        local.h_int[c][d] += kv[c] * kv[d];
                    }
                }
            }
        }
    }
    // Camera-b frame → world frame: ∂e/∂θ_b = R_bᵀ j'.
    let rt = rb.transpose();
    let mut out = local;
    out.g_rot = rt * local.g_rot;
    out.h_rot = rt * local.h_rot * rb;
    for c in 0..3 {
        out.h_rot_int[c] = rt * local.h_rot_int[c];
    }
    out
}

/// The residual `e` of every sampled source pixel (row-major over the strided grid), `None` where the
/// warp leaves image b. For diagnostics and residual maps; the solver uses [`accumulate_direction`].
pub fn residuals_direction(
    src: &GradPlane,
    dst: &GradPlane,
    qa: Quat,
    qb: Quat,
    k: &Intrinsics,
    level: usize,
    stride: usize,
) -> Vec<Option<f32>> {
    let m = quat_to_mat(qb) * quat_to_mat(qa).transpose();
    let kl = k.at_level(level);
    let stride = stride.max(1);
    let mut out = Vec::new();
    for v in (0..src.height).step_by(stride) {
        for u in (0..src.width).step_by(stride) {
            let r = m * kl.unproject(u as f64, v as f64);
            let e = kl
                .project(r)
                .and_then(|(x, y)| dst.sample(x as f32, y as f32));
            out.push(e.map(|[lb, _, _]| src.data[v * src.width + u][0] - lb));
        }
    }
    out
}

/// Both directions of the pair `(a, b)`.
#[allow(clippy::too_many_arguments)]
pub fn accumulate_pair(
    pa: &GradPlane,
    pb: &GradPlane,
    qa: Quat,
    qb: Quat,
    k: &Intrinsics,
    level: usize,
    opts: &TermOptions,
) -> PairSystem {
    PairSystem {
        ab: accumulate_direction(pa, pb, qa, qb, k, level, opts),
        ba: accumulate_direction(pb, pa, qb, qa, k, level, opts),
    }
}

#[inline]
fn outer(a: DVec3, b: DVec3) -> DMat3 {
    DMat3::from_cols(a * b.x, a * b.y, a * b.z)
}

/// Adds several direction sums (e.g. partial sums from threads).
pub fn sum_directions<'a>(parts: impl IntoIterator<Item = &'a DirectionSums>) -> DirectionSums {
    let mut s = DirectionSums::default();
    for p in parts {
        s.add(p);
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::image::Plane;
    use crate::rotation::{from_yaw_pitch_roll, normalize};

    /// A smooth image with exact analytic gradient, so finite differences of the objective test the
    /// Jacobian chain and not the gradient filter.
    fn smooth_plane(w: usize, h: usize, phase: f32) -> GradPlane {
        // Low frequencies: the bilinear interpolant's slope then equals the analytic gradient to <1 %.
        let fu = |u: f32, v: f32| {
            (u * 0.03 + phase).sin() * (v * 0.02).cos() + 0.5 * (0.015 * (u + 2.0 * v)).sin()
        };
        let du = |u: f32, v: f32| {
            0.03 * (u * 0.03 + phase).cos() * (v * 0.02).cos()
                + 0.0075 * (0.015 * (u + 2.0 * v)).cos()
        };
        let dv = |u: f32, v: f32| {
            -0.02 * (u * 0.03 + phase).sin() * (v * 0.02).sin()
                + 0.015 * (0.015 * (u + 2.0 * v)).cos()
        };
        let val = Plane::from_fn(w, h, |u, v| fu(u as f32, v as f32));
        let gx = Plane::from_fn(w, h, |u, v| du(u as f32, v as f32));
        let gy = Plane::from_fn(w, h, |u, v| dv(u as f32, v as f32));
        GradPlane::new(&val, &gx, &gy)
    }

    /// A small source view whose every pixel lands well inside a large target view, so the set of
    /// terms cannot change under the finite-difference bumps.
    fn setup() -> (GradPlane, GradPlane, Quat, Quat, Intrinsics) {
        let k = Intrinsics {
            f: 150.0,
            cx: 80.3,
            cy: 59.1,
        };
        let qa = from_yaw_pitch_roll(0.05, 0.02, 0.01);
        let qb = from_yaw_pitch_roll(0.05 - 0.45, 0.02 + 0.4, 0.03);
        (
            smooth_plane(160, 120, 0.0),
            smooth_plane(480, 360, 1.3),
            qa,
            qb,
            k,
        )
    }

    fn one_way(
        pa: &GradPlane,
        pb: &GradPlane,
        qa: Quat,
        qb: Quat,
        k: &Intrinsics,
        level: usize,
    ) -> PairSystem {
        PairSystem {
            ab: accumulate_direction(pa, pb, qa, qb, k, level, &TermOptions::default()),
            ba: DirectionSums::default(),
        }
    }

    fn rel_close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol * a.abs().max(b.abs()).max(1e-9)
    }

    #[test]
    fn every_source_pixel_is_a_term_in_the_fd_setup() {
        let (pa, pb, qa, qb, k) = setup();
        assert_eq!(one_way(&pa, &pb, qa, qb, &k, 0).count(), 160 * 120);
    }

    #[test]
    fn quaternion_gradient_matches_finite_differences() {
        let (pa, pb, qa, qb, k) = setup();
        let blocks = one_way(&pa, &pb, qa, qb, &k, 0).quaternion_blocks(qa, qb);
        // dE/dq = 2 Σ e ∂e/∂q = 2 G, on raw (non-normalised) quaternion components.
        for which in 0..2 {
            for c in 0..4 {
                let h = 1e-4;
                let bump = |s: f64| {
                    let (mut a, mut b) = (qa, qb);
                    if which == 0 {
                        a[c] += s;
                    } else {
                        b[c] += s;
                    }
                    one_way(&pa, &pb, a, b, &k, 0).sse()
                };
                let fd = (bump(h) - bump(-h)) / (2.0 * h);
                let an = 2.0
                    * if which == 0 {
                        blocks.g_a[c]
                    } else {
                        blocks.g_b[c]
                    };
                let scale = blocks.g_a.iter().map(|v| v.abs()).fold(0.0, f64::max);
                assert!(
                    (fd - an).abs() < 0.01 * 2.0 * scale,
                    "q{which}[{c}]: fd {fd} vs {an}"
                );
            }
        }
    }

    #[test]
    fn tangent_gradient_and_hessian_match_finite_differences() {
        use crate::rotation::retract;
        let (pa, pb, qa, qb, k) = setup();
        let sys = one_way(&pa, &pb, qa, qb, &k, 0);
        let (g_a, g_b, _, _, h_bb) = sys.rotation_blocks();
        // H = Σ j jᵀ with j from central differences of the residual vector.
        let mut jac = Vec::new();
        for axis in 0..3 {
            let mut t = DVec3::ZERO;
            t[axis] = 1e-4;
            let rp = residuals_direction(&pa, &pb, qa, retract(qb, t), &k, 0, 1);
            let rm = residuals_direction(&pa, &pb, qa, retract(qb, -t), &k, 0, 1);
            jac.push(
                rp.iter()
                    .zip(&rm)
                    .map(|(p, m)| (p.unwrap() - m.unwrap()) as f64 / 2e-4)
                    .collect::<Vec<_>>(),
            );
        }
        for r in 0..3 {
            for c in 0..3 {
                let fd: f64 = jac[r].iter().zip(&jac[c]).map(|(x, y)| x * y).sum();
                let scale = h_bb.col(r)[r].max(h_bb.col(c)[c]);
                assert!(
                    (fd - h_bb.col(c)[r]).abs() < 0.02 * scale,
                    "H[{r}][{c}]: fd {fd} vs {}",
                    h_bb.col(c)[r]
                );
            }
        }
        for axis in 0..3 {
            let mut t = DVec3::ZERO;
            t[axis] = 1e-4;
            let e = |a: Quat, b: Quat| one_way(&pa, &pb, a, b, &k, 0).sse();
            let fd_b = (e(qa, retract(qb, t)) - e(qa, retract(qb, -t))) / 2e-4;
            let fd_a = (e(retract(qa, t), qb) - e(retract(qa, -t), qb)) / 2e-4;
            assert!(
                rel_close(fd_b, 2.0 * g_b[axis], 0.01),
                "b axis {axis}: {fd_b} vs {}",
                2.0 * g_b[axis]
            );
            assert!(
                rel_close(fd_a, 2.0 * g_a[axis], 0.01),
                "a axis {axis}: {fd_a} vs {}",
                2.0 * g_a[axis]
            );
        }
    }

    #[test]
    fn intrinsics_gradient_matches_finite_differences() {
        let (pa, pb, qa, qb, k) = setup();
        for level in [0usize, 1] {
            // The same level-`level` camera for every level, so the support stays inside.
            let s = 2f64.powi(level as i32);
            let k = Intrinsics {
                f: k.f * s,
                cx: (k.cx + 0.5) * s - 0.5,
                cy: (k.cy + 0.5) * s - 0.5,
            };
            let sys = one_way(&pa, &pb, qa, qb, &k, level);
            assert_eq!(sys.count(), 160 * 120);
            for c in 0..3 {
                let h = 2e-2;
                let bump = |s: f64| {
                    let mut kk = k;
                    match c {
                        0 => kk.f += s,
                        1 => kk.cx += s,
                        _ => kk.cy += s,
                    }
                    one_way(&pa, &pb, qa, qb, &kk, level).sse()
                };
                let fd = (bump(h) - bump(-h)) / (2.0 * h);
                let an = 2.0 * sys.ab.g_int[c];
                assert!(
                    rel_close(fd, an, 0.01),
                    "level {level} param {c}: fd {fd} vs {an}"
                );
            }
        }
    }

    #[test]
    fn hessian_is_gauss_newton_outer_product_and_tangent() {
        let (pa, pb, qa, qb, k) = setup();
        let sys = accumulate_pair(&pa, &pb, qa, qb, &k, 0, &TermOptions::default());
        let blocks = sys.quaternion_blocks(qa, qb);
        // ∂e/∂q ⊥ q, so H q = 0 and G·q = 0.
        let qa_n = normalize(qa).unwrap();
        let hq: f64 = (0..4).map(|c| blocks.h_aa[0][c] * qa_n[c]).sum();
        let gq: f64 = (0..4).map(|c| blocks.g_a[c] * qa_n[c]).sum();
        assert!(hq.abs() < 1e-6 * blocks.h_aa[1][1].abs().max(1.0));
        assert!(gq.abs() < 1e-6 * blocks.g_a.iter().map(|v| v.abs()).sum::<f64>().max(1.0));
        assert!(sys.ab.count > 1000);
    }
}
