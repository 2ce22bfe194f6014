//! Pair measurements at a trial focal length, and the focal length whose loops close best
//! (module doc, step 3).

use glam::{DMat3, DVec3};

use super::*;
use crate::geometry::camera::Intrinsics;
use crate::geometry::rotation::{exp_so3, log_so3};

/// The rotation `M` nearest `start` with `ray_b ≈ M ray_a` for the correspondences seen with
/// focal `f` (Gauss–Newton on `Σ |b − M a|²`, a Wahba problem).
pub(super) fn fit_relative(corr: &[[f64; 4]], k: &Intrinsics, start: DMat3) -> DMat3 {
    let rays: Vec<(DVec3, DVec3)> = corr
        .iter()
        .map(|c| {
            (
                k.unproject(c[0], c[1]).normalize(),
                k.unproject(c[2], c[3]).normalize(),
            )
        })
        .collect();
    let mut m = start;
    for _ in 0..6 {
        let (mut a_mat, mut rhs) = (DMat3::ZERO, DVec3::ZERO);
        for (a, b) in &rays {
            let v = m * *a;
            let r0 = *b - v;
            a_mat += DMat3::from_diagonal(DVec3::splat(v.length_squared()))
                - DMat3::from_cols(v * v.x, v * v.y, v * v.z);
            rhs += v.cross(r0);
        }
        if a_mat.determinant().abs() < 1e-18 {
            break;
        }
        let phi = a_mat.inverse() * rhs;
        m = exp_so3(phi) * m;
        if phi.length() < 1e-12 {
            break;
        }
    }
    m
}

/// Measurements of `matches` at focal `kf`: the chosen candidates' correspondences re-fitted
/// (they are pixels, so any search focal length gives them).
pub(super) fn measure(matches: &[PairMatch], kf: &Intrinsics) -> Vec<Measurement> {
    matches
        .iter()
        .map(|p| {
            let c = p.cand();
            Measurement {
                a: p.pair[0],
                b: p.pair[1],
                relative: if c.corr.len() < 3 {
                    c.relative
                } else {
                    fit_relative(&c.corr, kf, c.relative)
                },
                weight: if p.is_significant() {
                    c.zncc.max(0.0).powi(2)
                } else {
                    0.0
                },
            }
        })
        .collect()
}

/// Least-squares `y ≈ a₂x² + a₁x + a₀`: `(a₂, a₁)`, or `None` with fewer than 3 distinct points.
pub(super) fn parabola(pts: &[(f64, f64)]) -> Option<(f64, f64)> {
    let mut m = DMat3::ZERO;
    let mut r = DVec3::ZERO;
    for &(x, y) in pts {
        let v = DVec3::new(x * x, x, 1.0);
        m += DMat3::from_cols(v * v.x, v * v.y, v * v.z);
        r += v * y;
    }
    if m.determinant().abs() < 1e-9 {
        return None;
    }
    let a = m.inverse() * r;
    Some((a.x, a.y))
}

/// Per pair, the candidate that agrees best (within 3°) with the rotations `rot` at focal `kf`.
pub(super) fn select_candidates(matches: &mut [PairMatch], rot: &[DMat3], kf: &Intrinsics) {
    for p in matches {
        let [a, b] = p.pair;
        let res = |c: &Candidate| {
            let m = if c.corr.len() >= 3 {
                fit_relative(&c.corr, kf, c.relative)
            } else {
                c.relative
            };
            log_so3(rot[b].transpose() * m * rot[a]).length()
        };
        let best = p
            .candidates
            .iter()
            .map(res)
            .enumerate()
            .min_by(|x, y| x.1.total_cmp(&y.1));
        if let Some((i, e)) = best {
            if e < 3f64.to_radians() {
                p.chosen = i;
            }
        }
    }
}

/// How much of `meas` the averaged rotations explain: `Σ w c²/(r² + c²)` at c = 1°, the weight of
/// the agreeing measurements (a search at a better focal length finds more, and stronger, peaks
/// that agree, so this compares searches where the bounded cost, lower with fewer peaks, cannot).
pub(super) fn agreeing_weight(meas: &[Measurement], avg: &Averaged) -> f64 {
    let c2 = 1f64.to_radians().powi(2);
    meas.iter()
        .zip(&avg.residual)
        .filter(|(m, e)| m.weight > 0.0 && e.is_finite())
        .map(|(m, e)| m.weight * c2 / (e * e + c2))
        .sum()
}

/// The focal length over `f_mid · step^s`, `s ∈ [lo, hi]`, with the least loop residual (bounded
/// cost of the averaging at `scale`), refined by a parabola; `None` when the cost is flat (no loop
/// constrains f) or no better than at `k.f`.
#[allow(clippy::too_many_arguments)]
pub(super) fn best_focal(
    matches: &[PairMatch],
    init: &[DMat3],
    k: &Intrinsics,
    base: usize,
    f_mid: f64,
    step: f64,
    (lo, hi): (i32, i32),
    scale: f64,
) -> Option<f64> {
    let cost_at = |f: f64| {
        let kf = Intrinsics { f, ..*k };
        average_rotations(init, &measure(matches, &kf), base, scale).cost
    };
    let costs: Vec<(i32, f64)> = (lo..=hi)
        .map(|s| (s, cost_at(f_mid * step.powi(s))))
        .collect();
    let c_ref = cost_at(k.f);
    if std::env::var("SM_DEBUG_F").is_ok() {
        for c in &costs {
            eprintln!("COST {:.1} {:.4}", f_mid * step.powi(c.0), c.1);
        }
    }
    let &(s, cb) = costs.iter().min_by(|a, b| a.1.total_cmp(&b.1))?;
    // The cost varies by a few per cent from noise alone (each trial averages into its own local
    // minimum); a flat curve (no loop constrains f) keeps the given focal length.
    if cb.partial_cmp(&(0.97 * c_ref)) != Some(std::cmp::Ordering::Less) {
        return None;
    }
    // Least-squares parabola through the costs within ±3 steps of the minimum: the cost is noisy
    // (each trial focal length averages to its own local minimum), a 3-point fit follows the noise.
    let near: Vec<(f64, f64)> = costs
        .iter()
        .filter(|c| (c.0 - s).abs() <= 3)
        .map(|c| ((c.0 - s) as f64, c.1))
        .collect();
    // …unless the minimum is a single sharp dip (one loop: every wrong f leaves one outlier pair,
    // the right one none), where the 3-point parabola is the better fit.
    let at = |t: i32| costs.iter().find(|c| c.0 == t).map(|c| c.1);
    let three = match (at(s - 1), at(s + 1)) {
        (Some(cm), Some(cp)) if cm - 2.0 * cb + cp > 0.0 => {
            (0.5 * (cm - cp) / (cm - 2.0 * cb + cp)).clamp(-0.5, 0.5)
        }
        _ => 0.0,
    };
    let best = s as f64
        + match parabola(&near) {
            Some((a2, a1)) if a2 > 0.0 && (a1 / (2.0 * a2)).abs() <= 1.5 => -a1 / (2.0 * a2),
            _ => three,
        };
    Some(f_mid * step.powf(best))
}
