//! Homographies: the 4-point DLT, a least-squares refit and RANSAC.
//!
//! Why a homography first, though the model is a rotation: before the focal length is known the
//! rotation model cannot be written, and a homography `H = K_b R K_a⁻¹` holds for any focal
//! lengths (a zoomed photo too). Its inliers are the matches the focal-length search and the
//! rotation fits use. Points are centred full-resolution coordinates divided by a common `norm`
//! (half the longer side), which keeps the 8×8 system well conditioned.

use glam::{DMat3, DVec3};

use super::descriptor::Rng;

/// `H` applied to a point (None at infinity).
#[inline]
pub fn apply(h: &DMat3, p: [f64; 2]) -> Option<[f64; 2]> {
    let v = *h * DVec3::new(p[0], p[1], 1.0);
    if v.z.abs() < 1e-12 {
        None
    } else {
        Some([v.x / v.z, v.y / v.z])
    }
}

/// Solves `A x = b` (8×8) by Gaussian elimination with partial pivoting.
// Index loops read as the textbook elimination.
#[allow(clippy::needless_range_loop)]
fn solve8(mut a: [[f64; 8]; 8], mut b: [f64; 8]) -> Option<[f64; 8]> {
    for c in 0..8 {
        let mut piv = c;
        for r in c + 1..8 {
            if a[r][c].abs() > a[piv][c].abs() {
                piv = r;
            }
        }
        if a[piv][c].abs() < 1e-12 {
            return None;
        }
        a.swap(c, piv);
        b.swap(c, piv);
        for r in c + 1..8 {
            let k = a[r][c] / a[c][c];
            if k != 0.0 {
                for cc in c..8 {
                    a[r][cc] -= k * a[c][cc];
                }
                b[r] -= k * b[c];
            }
        }
    }
    let mut x = [0.0; 8];
    for c in (0..8).rev() {
        let mut s = b[c];
        for cc in c + 1..8 {
            s -= a[c][cc] * x[cc];
        }
        x[c] = s / a[c][c];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

fn rows(p: [f64; 2], q: [f64; 2]) -> [([f64; 8], f64); 2] {
    let [x, y] = p;
    let [u, v] = q;
    [
        ([x, y, 1.0, 0.0, 0.0, 0.0, -x * u, -y * u], u),
        ([0.0, 0.0, 0.0, x, y, 1.0, -x * v, -y * v], v),
    ]
}

fn to_mat(h: [f64; 8]) -> DMat3 {
    DMat3::from_cols(
        DVec3::new(h[0], h[3], h[6]),
        DVec3::new(h[1], h[4], h[7]),
        DVec3::new(h[2], h[5], 1.0),
    )
}

/// Least-squares homography (h₃₃ = 1, algebraic error) taking `p` to `q`; exact for 4 points.
pub fn fit(pairs: &[([f64; 2], [f64; 2])]) -> Option<DMat3> {
    if pairs.len() < 4 {
        return None;
    }
    let mut ata = [[0.0f64; 8]; 8];
    let mut atb = [0.0f64; 8];
    for &(p, q) in pairs {
        for (r, rhs) in rows(p, q) {
            for i in 0..8 {
                atb[i] += r[i] * rhs;
                for j in 0..8 {
                    ata[i][j] += r[i] * r[j];
                }
            }
        }
    }
    solve8(ata, atb).map(to_mat)
}

/// Twice the area of the triangle (a, b, c).
fn area2(a: [f64; 2], b: [f64; 2], c: [f64; 2]) -> f64 {
    ((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])).abs()
}

/// Whether no three of the four points are (nearly) collinear.
fn well_spread(p: [[f64; 2]; 4], eps: f64) -> bool {
    let idx = [[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]];
    idx.iter().all(|t| area2(p[t[0]], p[t[1]], p[t[2]]) > eps)
}

/// RANSAC result: the homography refitted on its inliers, and the inlier flags.
#[derive(Clone, Debug, PartialEq)]
pub struct Ransac {
    pub h: DMat3,
    pub inliers: Vec<bool>,
    pub count: usize,
}

/// RANSAC of a homography taking `pairs[k].0` to `pairs[k].1` with transfer-error threshold
/// `tau[k]` (in the points' units; per match, so it can grow towards the corners where an
/// unmodelled lens bends a homography most), at most `max_iter` samples (adaptive to 99.9 %
/// confidence).
pub fn ransac(
    pairs: &[([f64; 2], [f64; 2])],
    tau: &[f64],
    max_iter: usize,
    rng: &mut Rng,
) -> Option<Ransac> {
    let n = pairs.len();
    if n < 4 || tau.len() != n {
        return None;
    }
    let t2: Vec<f64> = tau.iter().map(|t| t * t).collect();
    let inside = |h: &DMat3, k: usize| {
        let (p, q) = pairs[k];
        apply(h, p).is_some_and(|r| (r[0] - q[0]).powi(2) + (r[1] - q[1]).powi(2) < t2[k])
    };
    let count_in = |h: &DMat3| (0..n).filter(|&k| inside(h, k)).count();
    let mut best: Option<(DMat3, usize)> = None;
    let mut needed = max_iter;
    let mut it = 0;
    let eps = 1e-4;
    while it < needed.min(max_iter) {
        it += 1;
        let mut idx = [0usize; 4];
        let mut k = 0;
        let mut guard = 0;
        while k < 4 && guard < 100 {
            guard += 1;
            let c = rng.below(n);
            if !idx[..k].contains(&c) {
                idx[k] = c;
                k += 1;
            }
        }
        if k < 4 {
            break;
        }
        let s: Vec<_> = idx.iter().map(|&i| pairs[i]).collect();
        if !well_spread([s[0].0, s[1].0, s[2].0, s[3].0], eps)
            || !well_spread([s[0].1, s[1].1, s[2].1, s[3].1], eps)
        {
            continue;
        }
        let Some(h) = fit(&s) else { continue };
        let c = count_in(&h);
        if best.as_ref().is_none_or(|b| c > b.1) {
            best = Some((h, c));
            let w = c as f64 / n as f64;
            let p_fail = 1.0 - w.powi(4);
            if p_fail <= 1e-12 {
                needed = it;
            } else {
                let m = (1e-3f64).ln() / p_fail.ln();
                needed = (m.ceil() as usize).max(16);
            }
        }
    }
    let (mut h, _) = best?;
    // Refit on the inliers twice (the set may grow).
    let mut inl = Vec::new();
    for _ in 0..2 {
        let flags: Vec<bool> = (0..n).map(|k| inside(&h, k)).collect();
        let sel: Vec<_> = pairs
            .iter()
            .zip(&flags)
            .filter(|(_, &f)| f)
            .map(|(p, _)| *p)
            .collect();
        inl = flags;
        if let Some(h2) = fit(&sel) {
            h = h2;
        }
    }
    let flags: Vec<bool> = (0..n).map(|k| inside(&h, k)).collect();
    let count = flags.iter().filter(|&&f| f).count();
    if count < inl.iter().filter(|&&f| f).count() {
        // The refit lost support: keep the flags of the better one (rare).
        let c = inl.iter().filter(|&&f| f).count();
        return Some(Ransac {
            h,
            inliers: inl,
            count: c,
        });
    }
    Some(Ransac {
        h,
        inliers: flags,
        count,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ransac_recovers_a_homography_among_outliers() {
        let h = DMat3::from_cols(
            DVec3::new(1.02, 0.05, 0.1),
            DVec3::new(-0.03, 0.98, -0.05),
            DVec3::new(0.2, -0.1, 1.0),
        );
        let mut rng = Rng::new(1);
        let mut pairs = Vec::new();
        for k in 0..100 {
            let p = [rng.uniform() * 2.0 - 1.0, rng.uniform() * 1.5 - 0.75];
            let q = if k % 3 == 0 {
                [rng.uniform() * 2.0 - 1.0, rng.uniform() * 2.0 - 1.0]
            } else {
                apply(&h, p).unwrap()
            };
            pairs.push((p, q));
        }
        let r = ransac(&pairs, &vec![0.005; pairs.len()], 1000, &mut rng).unwrap();
        assert!(r.count >= 66, "{}", r.count);
        let d = (r.h - h)
            .to_cols_array()
            .iter()
            .map(|v| v.abs())
            .sum::<f64>();
        assert!(d < 1e-6, "{d}");
    }
}
