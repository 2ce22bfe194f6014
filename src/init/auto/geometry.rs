//! Rotations, rays and the closed-form rotation between two ray sets.
//!
//! Convention (as the crate's `rotation` and `camera` modules): `q = [w, x, y, z]`, `R(q)` maps a
//! WORLD ray to the CAMERA ray. A feature at full-resolution pixel `(U, V)` of a `W × H` photo has
//! centred coordinates `(X, Y) = (U − (W−1)/2, V − (H−1)/2)` and camera ray
//! `normalise(X/f, Y/f, 1)`; the camera looks along +z, x right, y down.

use glam::{DMat3, DQuat, DVec2, DVec3};

use crate::geometry::Lens;

pub use crate::geometry::rotation::{exp_so3, mat_to_quat};

/// `[w, x, y, z]`, of any length, → rotation matrix (world → camera).
pub fn quat_to_mat(q: [f64; 4]) -> DMat3 {
    DMat3::from_quat(DQuat::from_xyzw(q[1], q[2], q[3], q[0]).normalize())
}

/// Re-orthonormalises a nearly orthonormal matrix (through its quaternion).
pub fn orthonormalise(m: DMat3) -> DMat3 {
    DMat3::from_quat(DQuat::from_mat3(&m).normalize())
}

/// Unit camera ray of centred full-resolution coordinates `(x, y)` at focal length `f` (the
/// placement itself uses [`ray_lens`]).
#[cfg(test)]
#[inline]
pub fn ray(x: f64, y: f64, f: f64) -> DVec3 {
    DVec3::new(x / f, y / f, 1.0).normalize()
}

/// Unit camera ray of a pixel seen through radial distortion: the observed normalised
/// coordinates `n_d = (x, y)/f` are undistorted by `n_u = n_d (1 + κ |n_d|²)` (the inverse
/// direction of the crate's `x_d = x_u (1 + k1 r_u²)`, so no iteration is needed here; see
/// [`k1_from_kappa`]).
#[inline]
pub fn ray_k(x: f64, y: f64, f: f64, kappa: f64) -> DVec3 {
    let (nx, ny) = (x / f, y / f);
    let s = 1.0 + kappa * (nx * nx + ny * ny);
    DVec3::new(nx * s, ny * s, 1.0).normalize()
}

/// [`ray_k`] through `lens`: the undistorted coordinates `n_u` are the lens's f-normalised
/// radius of the ray ([`Lens`]); the rectilinear lens is [`ray_k`] itself.
#[inline]
pub fn ray_lens(lens: Lens, x: f64, y: f64, f: f64, kappa: f64) -> DVec3 {
    if lens.is_rectilinear() {
        return ray_k(x, y, f, kappa);
    }
    let (nx, ny) = (x / f, y / f);
    let s = 1.0 + kappa * (nx * nx + ny * ny);
    lens.to_ray_clamped(DVec2::new(nx * s, ny * s))
}

/// Centred pixel `f n` of camera ray `c` through `lens` (no distortion), `None` beyond its
/// reach (behind a rectilinear camera).
#[inline]
pub fn project_lens(lens: Lens, c: DVec3, f: f64) -> Option<[f64; 2]> {
    if lens.is_rectilinear() {
        return (c.z > 1e-9).then(|| [f * c.x / c.z, f * c.y / c.z]);
    }
    lens.to_plane(c).map(|n| [f * n.x, f * n.y])
}

/// The crate's forward coefficient `k1` (`x_d = x_u (1 + k1 r_u²)`) closest, in least squares
/// over distorted radii `0..r_max` (normalised), to the inverse model `n_u = n_d (1 + κ r_d²)`.
pub fn k1_from_kappa(kappa: f64, r_max: f64) -> f64 {
    let (mut num, mut den) = (0.0, 0.0);
    for k in 1..=50 {
        let rd = r_max * k as f64 / 50.0;
        let ru = rd * (1.0 + kappa * rd * rd);
        num += (rd - ru) * ru.powi(3);
        den += ru.powi(6);
    }
    if den > 0.0 {
        num / den
    } else {
        0.0
    }
}

/// The rotation `R` minimising `Σ w_k |b_k − R a_k|²` (Horn's quaternion method): the unit
/// eigenvector of the largest eigenvalue of the 4×4 matrix built from `Σ w a bᵀ`. Exact from two
/// non-parallel ray pairs on, so it is also the 2-point minimal solver of the RANSAC.
pub fn horn<I: IntoIterator<Item = (DVec3, DVec3, f64)>>(pairs: I) -> DMat3 {
    let mut s = [[0.0f64; 3]; 3];
    for (a, b, w) in pairs {
        let a = a.to_array();
        let b = b.to_array();
        for r in 0..3 {
            for c in 0..3 {
                s[r][c] += w * a[r] * b[c];
            }
        }
    }
    let [[sxx, sxy, sxz], [syx, syy, syz], [szx, szy, szz]] = s;
    let n = [
        [sxx + syy + szz, syz - szy, szx - sxz, sxy - syx],
        [syz - szy, sxx - syy - szz, sxy + syx, szx + sxz],
        [szx - sxz, sxy + syx, -sxx + syy - szz, syz + szy],
        [sxy - syx, szx + sxz, syz + szy, -sxx - syy + szz],
    ];
    let q = top_eigenvector4(n);
    quat_to_mat(q)
}

/// Unit eigenvector of the largest eigenvalue of a symmetric 4×4 matrix (cyclic Jacobi).
// Index loops read as the textbook rotation of rows p and q.
#[allow(clippy::needless_range_loop)]
fn top_eigenvector4(mut a: [[f64; 4]; 4]) -> [f64; 4] {
    let mut v = [[0.0f64; 4]; 4];
    for (i, r) in v.iter_mut().enumerate() {
        r[i] = 1.0;
    }
    for _sweep in 0..30 {
        let off: f64 = (0..4)
            .flat_map(|i| (0..4).filter(move |&j| j != i).map(move |j| (i, j)))
            .map(|(i, j)| a[i][j] * a[i][j])
            .sum();
        let diag: f64 = (0..4).map(|i| a[i][i] * a[i][i]).sum();
        if off <= 1e-30 * diag.max(1e-300) {
            break;
        }
        for p in 0..3 {
            for q in p + 1..4 {
                if a[p][q].abs() < 1e-300 {
                    continue;
                }
                let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for k in 0..4 {
                    let akp = a[k][p];
                    let akq = a[k][q];
                    a[k][p] = c * akp - s * akq;
                    a[k][q] = s * akp + c * akq;
                }
                for k in 0..4 {
                    let apk = a[p][k];
                    let aqk = a[q][k];
                    a[p][k] = c * apk - s * aqk;
                    a[q][k] = s * apk + c * aqk;
                }
                for row in v.iter_mut() {
                    let vp = row[p];
                    let vq = row[q];
                    row[p] = c * vp - s * vq;
                    row[q] = s * vp + c * vq;
                }
            }
        }
    }
    let mut best = 0;
    for i in 1..4 {
        if a[i][i] > a[best][best] {
            best = i;
        }
    }
    let q = [v[0][best], v[1][best], v[2][best], v[3][best]];
    let n = q.iter().map(|x| x * x).sum::<f64>().sqrt();
    if n.is_finite() && n > 0.0 {
        q.map(|x| x / n)
    } else {
        [1.0, 0.0, 0.0, 0.0]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::rotation::angle_of;

    #[test]
    fn horn_recovers_a_rotation() {
        let r = exp_so3(DVec3::new(0.3, -0.5, 0.2));
        let a: Vec<DVec3> = [
            (0.1, 0.2),
            (-0.3, 0.1),
            (0.25, -0.2),
            (0.0, 0.0),
            (-0.1, -0.3),
        ]
        .iter()
        .map(|&(x, y)| ray(x, y, 1.0))
        .collect();
        let est = horn(a.iter().map(|&v| (v, r * v, 1.0)));
        assert!(angle_of(est.transpose() * r) < 1e-9);
        // Minimal: two rays.
        let est2 = horn(a[..2].iter().map(|&v| (v, r * v, 1.0)));
        assert!(angle_of(est2.transpose() * r) < 1e-9);
    }

    #[test]
    fn quaternion_round_trip_matches_the_crate_convention() {
        // The crate's R(q) for q = (cos 15°, 0, sin 15°, 0) is a rotation of 30° about y.
        let h = 15f64.to_radians();
        let m = quat_to_mat([h.cos(), 0.0, h.sin(), 0.0]);
        let want = DMat3::from_rotation_y(2.0 * h);
        assert!(angle_of(m.transpose() * want) < 1e-12);
        let q = mat_to_quat(m);
        assert!((q[0] - h.cos()).abs() < 1e-12 && (q[2] - h.sin()).abs() < 1e-12);
    }
}
