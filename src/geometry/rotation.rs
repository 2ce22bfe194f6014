//! Rotations as unit quaternions.
//!
//! **Convention (used everywhere in the crate):** a quaternion is stored `q = [w, x, y, z]` (scalar
//! first, as in `cameras.json`) and `R(q)` maps a WORLD ray to the CAMERA ray:
//! `ray_cam = R(q) · ray_world`. Hence a pixel of image i maps into image j by
//! `x_j ~ K R_j R_iᵀ K⁻¹ x_i`. Quaternion products are Hamilton products, so `R(p ⊗ q) = R(p) R(q)`.
//!
//! The tangent space at `q` is spanned by `B(q) = [q ⊗ (0,e₁), q ⊗ (0,e₂), q ⊗ (0,e₃)]`, an
//! orthonormal 4×3 basis with `qᵀB = 0`. A step `θ ∈ ℝ³` moves `q ← normalise(q + B θ)`, which rotates
//! the camera by `R ← R (I + 2[θ]×)`: a rotation of angle `2|θ|` about the WORLD axis `θ`.

use glam::{DMat3, DQuat, DVec3};

/// A quaternion in `[w, x, y, z]` order (not necessarily unit).
pub type Quat = [f64; 4];

/// Quaternion → rotation matrix by the seed's formula (quadratic in q, so `R(s q) = s² R(q)`).
#[inline]
pub fn quat_to_mat(q: Quat) -> DMat3 {
    let [w, x, y, z] = q;
    // Rows of the seed's matrix, written column by column for glam.
    DMat3::from_cols(
        DVec3::new(
            w * w + x * x - y * y - z * z,
            2.0 * (y * x + w * z),
            2.0 * (z * x - w * y),
        ),
        DVec3::new(
            2.0 * (x * y - w * z),
            w * w - x * x + y * y - z * z,
            2.0 * (z * y + w * x),
        ),
        DVec3::new(
            2.0 * (x * z + w * y),
            2.0 * (y * z - w * x),
            w * w - x * x - y * y + z * z,
        ),
    )
}

/// `∂R/∂q_k` for `k = w, x, y, z` (each entry of R is quadratic in q, so these are linear in q).
pub fn dmat_dq(q: Quat) -> [DMat3; 4] {
    let [w, x, y, z] = q;
    let m = |c0: [f64; 3], c1: [f64; 3], c2: [f64; 3]| {
        DMat3::from_cols(
            DVec3::from_array(c0),
            DVec3::from_array(c1),
            DVec3::from_array(c2),
        ) * 2.0
    };
    [
        m([w, z, -y], [-z, w, x], [y, -x, w]),
        m([x, y, z], [y, -x, w], [z, -w, -x]),
        m([-y, x, -w], [x, y, z], [w, z, -y]),
        m([-z, w, x], [-w, -z, y], [x, y, z]),
    ]
}

/// `[w, x, y, z]` → glam quaternion.
#[inline]
pub fn to_dquat(q: Quat) -> DQuat {
    DQuat::from_xyzw(q[1], q[2], q[3], q[0])
}

/// glam quaternion → `[w, x, y, z]`.
#[inline]
pub fn from_dquat(q: DQuat) -> Quat {
    [q.w, q.x, q.y, q.z]
}

/// Normalises `q`; `None` when it is zero or not finite.
pub fn normalize(q: Quat) -> Option<Quat> {
    let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    if n.is_finite() && n >= 1e-12 {
        return Some([q[0] / n, q[1] / n, q[2] / n, q[3] / n]);
    }
    // Components so large or small that their squares overflow or underflow (1e200, 1e-200):
    // scaled by the largest first, still a rotation.
    let m = q.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if !(m.is_finite() && m > 0.0) || q.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let s = q.map(|v| v / m);
    let n = s.iter().map(|v| v * v).sum::<f64>().sqrt();
    Some(s.map(|v| v / n))
}

/// Rotation matrix (orthonormal) → unit quaternion with `w ≥ 0`.
pub fn mat_to_quat(m: DMat3) -> Quat {
    let q = from_dquat(DQuat::from_mat3(&m).normalize());
    if q[0] < 0.0 {
        [-q[0], -q[1], -q[2], -q[3]]
    } else {
        q
    }
}

/// The orthonormal tangent basis `B(q)` (columns `q ⊗ (0, e_k)`), for unit `q`.
pub fn tangent_basis(q: Quat) -> [Quat; 3] {
    let p = to_dquat(q);
    [DVec3::X, DVec3::Y, DVec3::Z].map(|e| from_dquat(p * DQuat::from_xyzw(e.x, e.y, e.z, 0.0)))
}

/// Retraction: `normalise(q + B(q) θ)`. Rotates the camera by about `2|θ|` about world axis θ.
#[inline]
pub fn retract(q: Quat, theta: DVec3) -> Quat {
    let p = to_dquat(q) * DQuat::from_xyzw(theta.x, theta.y, theta.z, 1.0);
    from_dquat(p.normalize())
}

/// World→camera rotation for a camera with yaw (to the right), pitch (up) and roll (clockwise as seen
/// by the photographer), in radians. Camera-to-world is `C = R_y(yaw) R_x(pitch) R_z(roll)` with
/// `R_x(θ) = [[1,0,0],[0,cos θ,−sin θ],[0,sin θ,cos θ]]`, `R_y(ψ) = [[cos ψ,0,sin ψ],[0,1,0],[−sin ψ,0,cos ψ]]`,
/// `R_z(φ) = [[cos φ,−sin φ,0],[sin φ,cos φ,0],[0,0,1]]`; the returned R is `Cᵀ`. World: x right,
/// y down, z forward at yaw 0; so pitch > 0 looks up.
pub fn from_yaw_pitch_roll(yaw: f64, pitch: f64, roll: f64) -> Quat {
    let c = DMat3::from_rotation_y(yaw) * rx(pitch) * DMat3::from_rotation_z(roll);
    mat_to_quat(c.transpose())
}

/// Inverse of [`from_yaw_pitch_roll`]: `(yaw, pitch, roll)` in radians.
pub fn to_yaw_pitch_roll(q: Quat) -> (f64, f64, f64) {
    let c = quat_to_mat(normalize(q).unwrap_or([1.0, 0.0, 0.0, 0.0])).transpose();
    // C = Ry Rx Rz: C[1][2] (row 1, col 2) = −sin p; C[0][2] = sin y cos p; C[2][2] = cos y cos p;
    // C[1][0] = cos p sin r; C[1][1] = cos p cos r.
    let pitch = (-c.z_axis.y).clamp(-1.0, 1.0).asin();
    let yaw = c.z_axis.x.atan2(c.z_axis.z);
    let roll = c.x_axis.y.atan2(c.y_axis.y);
    (yaw, pitch, roll)
}

/// `R_x(θ)` with the sign convention above (glam's `from_rotation_x` uses the same matrix).
#[inline]
fn rx(t: f64) -> DMat3 {
    DMat3::from_rotation_x(t)
}

/// Angle (radians) of the rotation `R`.
pub fn angle_of(m: DMat3) -> f64 {
    let c = (m.x_axis.x + m.y_axis.y + m.z_axis.z - 1.0) / 2.0;
    let s = 0.5
        * DVec3::new(
            m.y_axis.z - m.z_axis.y,
            m.z_axis.x - m.x_axis.z,
            m.x_axis.y - m.y_axis.x,
        )
        .length();
    s.atan2(c)
}

/// Rotation matrix of angle `angle` (radians) about `axis` (any non-zero length).
pub fn axis_angle(axis: DVec3, angle: f64) -> DMat3 {
    DMat3::from_axis_angle(axis.normalize(), angle)
}

/// `Exp(φ)`: rotation of angle |φ| about φ.
pub fn exp_so3(phi: DVec3) -> DMat3 {
    let a = phi.length();
    if a < 1e-15 {
        DMat3::IDENTITY
    } else {
        DMat3::from_axis_angle(phi / a, a)
    }
}

/// `log(R)`: the rotation vector (angle in [0, π]).
pub fn log_so3(m: DMat3) -> DVec3 {
    let mut q = DQuat::from_mat3(&m).normalize();
    if q.w < 0.0 {
        q = -q;
    }
    let v = DVec3::new(q.x, q.y, q.z);
    let s = v.length();
    if s < 1e-12 {
        2.0 * v
    } else {
        v * (2.0 * s.atan2(q.w) / s)
    }
}

/// The mean of rotations (the Karcher mean on SO(3): the rotation that minimises the sum of squared
/// angles to them), by Gauss–Newton from the first; `None` for none. For rotations within a few
/// tens of degrees of each other, as the gauge fits of [`crate::cameras::orient_like`] are.
pub fn mean_rotation(rots: &[DMat3]) -> Option<DMat3> {
    let mut m = *rots.first()?;
    for _ in 0..50 {
        let step = rots
            .iter()
            .map(|r| log_so3(m.transpose() * *r))
            .fold(DVec3::ZERO, |a, v| a + v)
            / rots.len() as f64;
        m *= exp_so3(step);
        if step.length() < 1e-13 {
            break;
        }
    }
    Some(m)
}

/// The world's up direction from cameras' world → camera rotations: the smallest eigenvector of
/// `Σ xᵢ xᵢᵀ` of their x axes `xᵢ = R_iᵀ e_x` (photographers keep the camera's x axis level),
/// signed like their up (`−y`) axes; `None` when the x axes do not determine it (all alike:
/// one photo, or one column of photos).
pub fn level_up(rot: impl IntoIterator<Item = DMat3>) -> Option<DVec3> {
    let mut s = [[0.0f64; 3]; 3];
    let mut cam_up = DVec3::ZERO;
    for r in rot {
        let x = r.row(0);
        cam_up -= r.row(1);
        for (i, si) in s.iter_mut().enumerate() {
            for (j, sij) in si.iter_mut().enumerate() {
                *sij += x[i] * x[j];
            }
        }
    }
    let (vals, vecs) = crate::geometry::linalg::sym_eigen(s);
    let gap = vals[1] - vals[0];
    if gap.is_nan() || gap <= 1e-3 * vals[2].max(1e-12) {
        return None;
    }
    let up = vecs[0];
    Some(if up.dot(cam_up) < 0.0 { -up } else { up })
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_mean_rotation_of_rotations_about_one_mean() {
        // rotations spread symmetrically about m: ±a about three axes → exactly m
        let m = quat_to_mat(from_yaw_pitch_roll(0.7, -0.3, 0.2));
        let mut rots = Vec::new();
        for axis in [DVec3::X, DVec3::Y, DVec3::Z] {
            for a in [-0.2, 0.2] {
                rots.push(m * exp_so3(axis * a));
            }
        }
        let got = mean_rotation(&rots).unwrap();
        assert!(angle_of(got.transpose() * m) < 1e-10);
        // one rotation is its own mean; none has none
        assert!(angle_of(mean_rotation(&[m]).unwrap().transpose() * m) < 1e-12);
        assert!(mean_rotation(&[]).is_none());
        // two rotations: the midpoint on the geodesic
        let b = m * exp_so3(DVec3::new(0.0, 0.4, 0.0));
        let mid = mean_rotation(&[m, b]).unwrap();
        assert!((angle_of(mid.transpose() * m) - 0.2).abs() < 1e-10);
        assert!((angle_of(mid.transpose() * b) - 0.2).abs() < 1e-10);
    }

    use super::*;

    fn close(a: DMat3, b: DMat3, tol: f64) -> bool {
        (a - b).to_cols_array().iter().all(|v| v.abs() < tol)
    }

    const QS: [Quat; 3] = [
        [0.9, 0.1, -0.3, 0.2],
        [0.2, -0.7, 0.5, 0.4],
        [1.0, 0.0, 0.0, 0.0],
    ];

    #[test]
    fn seed_formula_matches_glam_for_unit_quaternions() {
        for q in QS {
            let q = normalize(q).unwrap();
            let seed = quat_to_mat(q);
            let glam = DMat3::from_quat(to_dquat(q));
            assert!(close(seed, glam, 1e-12), "{seed:?} vs {glam:?}");
            // Row 0 of the seed's printed formula, entry by entry.
            let [w, x, y, z] = q;
            assert!((seed.x_axis.x - (w * w + x * x - y * y - z * z)).abs() < 1e-15);
            assert!((seed.y_axis.x - 2.0 * (x * y - w * z)).abs() < 1e-15);
            assert!((seed.z_axis.x - 2.0 * (x * z + w * y)).abs() < 1e-15);
            assert!((seed.x_axis.y - 2.0 * (y * x + w * z)).abs() < 1e-15);
        }
    }

    #[test]
    fn dmat_dq_matches_finite_differences() {
        for q in QS {
            let d = dmat_dq(q);
            for k in 0..4 {
                let h = 1e-6;
                let (mut qp, mut qm) = (q, q);
                qp[k] += h;
                qm[k] -= h;
                let fd = (quat_to_mat(qp) - quat_to_mat(qm)) * (0.5 / h);
                assert!(close(d[k], fd, 1e-8), "k={k}: {:?} vs {fd:?}", d[k]);
            }
        }
    }

    #[test]
    fn tangent_basis_is_orthonormal_and_orthogonal_to_q() {
        let q = normalize(QS[1]).unwrap();
        let b = tangent_basis(q);
        let dot = |a: Quat, c: Quat| a.iter().zip(c).map(|(x, y)| x * y).sum::<f64>();
        for i in 0..3 {
            assert!(dot(b[i], q).abs() < 1e-12);
            for j in 0..3 {
                let want = if i == j { 1.0 } else { 0.0 };
                assert!((dot(b[i], b[j]) - want).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn retraction_rotates_by_twice_theta_about_world_axis() {
        let q = normalize(QS[0]).unwrap();
        let theta = DVec3::new(1e-4, -2e-4, 3e-4);
        let r0 = quat_to_mat(q);
        let r1 = quat_to_mat(retract(q, theta));
        let skew = |v: DVec3| {
            DMat3::from_cols(
                DVec3::new(0.0, v.z, -v.y),
                DVec3::new(-v.z, 0.0, v.x),
                DVec3::new(v.y, -v.x, 0.0),
            )
        };
        let want = r0 * (DMat3::IDENTITY + skew(2.0 * theta));
        assert!(close(r1, want, 2e-6));
        assert!((angle_of(r0.transpose() * r1) - 2.0 * theta.length()).abs() < 1e-9);
    }

    #[test]
    fn yaw_pitch_roll_round_trip_and_meaning() {
        let (y, p, r) = (0.7, -0.3, 0.1);
        let q = from_yaw_pitch_roll(y, p, r);
        let (y2, p2, r2) = to_yaw_pitch_roll(q);
        assert!((y - y2).abs() < 1e-12 && (p - p2).abs() < 1e-12 && (r - r2).abs() < 1e-12);
        // Pitch up: the optical axis (camera +z) points to world −y (up, since y is down).
        let axis = quat_to_mat(from_yaw_pitch_roll(0.0, 0.5, 0.0)).transpose() * DVec3::Z;
        assert!(axis.y < -0.4);
        // Yaw right: the optical axis turns to world +x.
        let axis = quat_to_mat(from_yaw_pitch_roll(0.5, 0.0, 0.0)).transpose() * DVec3::Z;
        assert!(axis.x > 0.4);
    }
}
