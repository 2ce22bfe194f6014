//! The shared focal length from the pairs' homography inliers, before any rotation is known.
//!
//! **Sweep** (the one in use): at a trial focal length `f` every pair's inlier matches become
//! camera rays, the best rotation between them has a closed form ([`horn`]), and what it leaves is
//! a reprojection error in pixels. Under a wrong `f` no rotation maps the rays onto each other (the
//! angles between the rays of one photo are wrong), so the summed truncated error over all pairs
//! is least at the true `f`. The sweep runs on a log grid over the whole allowed range (no start
//! needed, a minimum of a 1-D function cannot be missed), then a parabola refines the best step.
//! Pairs with little perspective (a narrow field of view) give a flat curve and simply weigh
//! little; the bundle adjustment then refines `f` with every loop of photos.
//!
//! **From homographies** (OpenCV's `focalsFromHomography`, median over pairs): kept as the
//! measured alternative (see the report); it needs no search but is unstable for pairs whose
//! homography is nearly affine, which the median has to out-vote.

use glam::{DMat3, DVec3};

use super::geometry::{horn, ray_lens};
use crate::geometry::Lens;

/// One pair's homography inliers in centred full-resolution pixels, with the pixel threshold in
/// photo b's full-resolution pixels.
#[derive(Clone, Debug, PartialEq)]
pub struct PairRays {
    pub a: Vec<[f64; 2]>,
    pub b: Vec<[f64; 2]>,
    pub tau: f64,
    /// The photos' lens (one camera).
    pub lens: Lens,
}

/// Truncated squared error of one pair at focal `f` and lens `kappa` (in b's pixels), after its
/// best rotation.
pub fn pair_cost(p: &PairRays, f: f64, kappa: f64) -> f64 {
    pair_cost_ab(p, f, f, kappa)
}

/// As [`pair_cost`] with focal `fa` for photo a and `fb` for photo b (a zoomed photo).
pub fn pair_cost_ab(p: &PairRays, fa: f64, fb: f64, kappa: f64) -> f64 {
    let ray = |q: &[f64; 2], f: f64| ray_lens(p.lens, q[0], q[1], f, kappa);
    let ra: Vec<DVec3> = p.a.iter().map(|q| ray(q, fa)).collect();
    let rb: Vec<DVec3> = p.b.iter().map(|q| ray(q, fb)).collect();
    let r = horn(ra.iter().zip(&rb).map(|(&a, &b)| (a, b, 1.0)));
    let t2 = p.tau * p.tau;
    ra.iter()
        .zip(&rb)
        .map(|(&a, &b)| {
            let e = (b - r * a).length() * fb;
            (e * e).min(t2)
        })
        .sum::<f64>()
        / t2
}

/// Summed cost of all pairs at `f`, `kappa`.
pub fn total_cost(pairs: &[PairRays], f: f64, kappa: f64) -> f64 {
    pairs.iter().map(|p| pair_cost(p, f, kappa)).sum()
}

/// Result of [`sweep`].
#[derive(Clone, Debug, PartialEq)]
pub struct Sweep {
    pub f: f64,
    /// Lens term of [`ray_k`] found with it (0 for [`sweep`]).
    pub kappa: f64,
    /// `(f, cost)` on the grid.
    pub curve: Vec<(f64, f64)>,
}

/// The focal length in `[f_min, f_max]` of least [`total_cost`]: a log grid of `step` (relative),
/// then a parabola through the best point and its neighbours in `ln f`, at lens term `kappa`.
pub fn sweep(pairs: &[PairRays], f_min: f64, f_max: f64, step: f64, kappa: f64) -> Option<Sweep> {
    if pairs.is_empty() || !(f_min > 0.0 && f_max > f_min) {
        return None;
    }
    let n = (((f_max / f_min).ln() / (1.0 + step).ln()).ceil() as usize).max(2);
    let curve: Vec<(f64, f64)> = (0..=n)
        .map(|k| {
            let f = f_min * (f_max / f_min).powf(k as f64 / n as f64);
            (f, total_cost(pairs, f, kappa))
        })
        .collect();
    let (kb, _) = curve
        .iter()
        .enumerate()
        .min_by(|a, b| a.1 .1.total_cmp(&b.1 .1))?;
    let mut f = curve[kb].0;
    if kb > 0 && kb < n {
        let (c0, c1, c2) = (curve[kb - 1].1, curve[kb].1, curve[kb + 1].1);
        let den = c0 - 2.0 * c1 + c2;
        if den > 0.0 {
            let off = (0.5 * (c0 - c2) / den).clamp(-0.5, 0.5);
            let h = (curve[kb + 1].0 / curve[kb].0).ln();
            f *= (off * h).exp();
        }
    }
    // A golden-section polish inside the bracket (the curve is not a parabola at 3 % steps).
    let lo = curve[kb.saturating_sub(1)].0.ln();
    let hi = curve[(kb + 1).min(n)].0.ln();
    let f = golden(|lf| total_cost(pairs, lf.exp(), kappa), lo, hi, f.ln(), 12).exp();
    Some(Sweep { f, kappa, curve })
}

/// Focal length and lens term together: [`sweep`] of f over the range without distortion, then
/// alternately κ (a grid over ±0.3, then golden section) and f (within ±15 %), twice. A lens's
/// barrel distortion otherwise biases f (by 5 % at 90° with k1 = −0.03) and pushes the corner
/// matches of wide photos out of the rotation fits' tolerance.
pub fn sweep_with_lens(pairs: &[PairRays], f_min: f64, f_max: f64) -> Option<Sweep> {
    let mut s = sweep(pairs, f_min, f_max, 0.03, 0.0)?;
    let mut kappa = 0.0;
    for _ in 0..2 {
        let f = s.f;
        let cost = |k: f64| total_cost(pairs, f, k);
        let grid: Vec<f64> = (-15..=15).map(|k| k as f64 * 0.02).collect();
        let (kb, _) = grid
            .iter()
            .map(|&k| (k, cost(k)))
            .min_by(|a, b| a.1.total_cmp(&b.1))?;
        kappa = golden(cost, kb - 0.02, kb + 0.02, kb, 10);
        let lo = (f / 1.15).max(f_min);
        let hi = (f * 1.15).min(f_max);
        s = sweep(pairs, lo, hi, 0.01, kappa)?;
    }
    s.kappa = kappa;
    Some(s)
}

/// Golden-section minimisation of `g` on `[lo, hi]`; returns the best of the search and `start`.
fn golden(g: impl Fn(f64) -> f64, mut lo: f64, mut hi: f64, start: f64, iters: usize) -> f64 {
    let r = 0.618_033_988_75;
    let mut best = (start, g(start));
    let mut x1 = hi - r * (hi - lo);
    let mut x2 = lo + r * (hi - lo);
    let mut g1 = g(x1);
    let mut g2 = g(x2);
    for _ in 0..iters {
        if g1 < g2 {
            hi = x2;
            x2 = x1;
            g2 = g1;
            x1 = hi - r * (hi - lo);
            g1 = g(x1);
        } else {
            lo = x1;
            x1 = x2;
            g1 = g2;
            x2 = lo + r * (hi - lo);
            g2 = g(x2);
        }
        for (x, v) in [(x1, g1), (x2, g2)] {
            if v < best.1 {
                best = (x, v);
            }
        }
    }
    best.0
}

/// OpenCV's `focalsFromHomography` for `h` taking centred coordinates of photo a to photo b:
/// the focal lengths `(f_a, f_b)` where they exist.
pub fn focals_from_homography(h: &DMat3) -> (Option<f64>, Option<f64>) {
    // Row-major entries h0..h8 as OpenCV's.
    let m = h.transpose().to_cols_array();
    let s = m[8];
    if s.abs() < 1e-12 {
        return (None, None);
    }
    let h: Vec<f64> = m.iter().map(|v| v / s).collect();
    let pick = |d1: f64, d2: f64, mut v1: f64, mut v2: f64| {
        if v1 < v2 {
            std::mem::swap(&mut v1, &mut v2);
        }
        if v1 > 0.0 && v2 > 0.0 {
            Some(if d1.abs() > d2.abs() { v1 } else { v2 }.sqrt())
        } else if v1 > 0.0 {
            Some(v1.sqrt())
        } else {
            None
        }
    };
    let d1 = h[6] * h[7];
    let d2 = (h[7] - h[6]) * (h[7] + h[6]);
    let v1 = -(h[0] * h[1] + h[3] * h[4]) / d1;
    let v2 = (h[0] * h[0] + h[3] * h[3] - h[1] * h[1] - h[4] * h[4]) / d2;
    let f1 = pick(d1, d2, v1, v2).filter(|v| v.is_finite());
    let d1 = h[0] * h[3] + h[1] * h[4];
    let d2 = h[0] * h[0] + h[1] * h[1] - h[3] * h[3] - h[4] * h[4];
    let v1 = -h[2] * h[5] / d1;
    let v2 = (h[5] * h[5] - h[2] * h[2]) / d2;
    let f0 = pick(d1, d2, v1, v2).filter(|v| v.is_finite());
    (f0, f1)
}

/// OpenCV's estimate: the median of `√(f_a f_b)` over the homographies where both exist.
pub fn from_homographies(hs: &[DMat3]) -> Option<f64> {
    let mut v: Vec<f64> = hs
        .iter()
        .filter_map(|h| match focals_from_homography(h) {
            (Some(a), Some(b)) => Some((a * b).sqrt()),
            _ => None,
        })
        .collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    Some(v[v.len() / 2])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::init::auto::geometry::exp_so3;

    fn synth_pair(f: f64, rot: DMat3) -> (PairRays, DMat3) {
        let mut a = Vec::new();
        let mut b = Vec::new();
        for y in -4..=4 {
            for x in -6..=6 {
                let p = [x as f64 * 40.0, y as f64 * 40.0];
                let r = rot * crate::init::auto::geometry::ray(p[0], p[1], f);
                if r.z <= 0.1 {
                    continue;
                }
                let q = [f * r.x / r.z, f * r.y / r.z];
                if q[0].abs() < 320.0 && q[1].abs() < 240.0 {
                    a.push(p);
                    b.push(q);
                }
            }
        }
        let k = DMat3::from_diagonal(DVec3::new(f, f, 1.0));
        let h = k * rot * k.inverse();
        (
            PairRays {
                a,
                b,
                tau: 2.0,
                lens: Lens::Rectilinear,
            },
            h,
        )
    }

    #[test]
    fn sweep_and_homography_find_the_focal_length() {
        let f = 554.0;
        let rots = [
            exp_so3(DVec3::new(0.05, 0.5, 0.02)),
            exp_so3(DVec3::new(0.4, 0.1, -0.03)),
            exp_so3(DVec3::new(-0.2, -0.35, 0.1)),
        ];
        let (pairs, hs): (Vec<_>, Vec<_>) = rots.iter().map(|&r| synth_pair(f, r)).unzip();
        let s = sweep(&pairs, 150.0, 2500.0, 0.03, 0.0).unwrap();
        assert!((s.f / f - 1.0).abs() < 2e-3, "{}", s.f);
        let fh = from_homographies(&hs).unwrap();
        assert!((fh / f - 1.0).abs() < 1e-6, "{fh}");
    }
}
