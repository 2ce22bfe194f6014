//! Robust rotation averaging (module doc, step 4): relative-rotation measurements to absolute
//! rotations, from a maximum-weight spanning tree then Cauchy-robust Gauss–Newton in the tangent
//! space.

use glam::{DMat3, DVec3};

use super::*;
use crate::geometry::rotation::{exp_so3, log_so3};

/// Robust rotation averaging (module doc, step 4) of `meas`; `base` is held. It starts once from
/// the maximum-weight spanning tree and once from `init` itself (a wrong tree edge can put a whole
/// branch in a wrong minimum; the initial cameras are within the search range) and keeps the
/// lower robust cost. Images no measurement reaches keep `init`. `scale` is the Cauchy scale and
/// the inlier threshold is 3× it (radians).
pub fn average_rotations(
    init: &[DMat3],
    meas: &[Measurement],
    base: usize,
    scale: f64,
) -> Averaged {
    let a = average_from(init, meas, base, scale, true);
    let b = average_from(init, meas, base, scale, false);
    if b.cost < a.cost {
        b
    } else {
        a
    }
}

pub(super) fn average_from(
    init: &[DMat3],
    meas: &[Measurement],
    base: usize,
    scale: f64,
    tree: bool,
) -> Averaged {
    let n = init.len();
    let mut r = init.to_vec();
    // Maximum-weight spanning tree from the base (Prim, O(n·E): cheap next to the search).
    let mut reached = vec![false; n];
    if base < n {
        reached[base] = true;
    }
    if !tree {
        for m in meas.iter().filter(|m| m.weight > 0.0 && m.a < n && m.b < n) {
            reached[m.a] = true;
            reached[m.b] = true;
        }
    }
    // Prim: the heaviest measurement from the reached set to an image outside it, until none.
    let crossing = |reached: &[bool]| {
        meas.iter()
            .filter(|m| m.weight > 0.0 && m.a < n && m.b < n && reached[m.a] != reached[m.b])
            .max_by(|x, y| x.weight.total_cmp(&y.weight))
    };
    while let Some(m) = crossing(&reached).filter(|_| tree) {
        if reached[m.a] {
            r[m.b] = m.relative * r[m.a];
            reached[m.b] = true;
        } else {
            r[m.a] = m.relative.transpose() * r[m.b];
            reached[m.a] = true;
        }
    }
    let residual_vec =
        |r: &[DMat3], m: &Measurement| log_so3(r[m.b].transpose() * m.relative * r[m.a]);
    // Cauchy IRLS with a scale halving from 8° down to `scale` (graduated non-convexity: a start
    // within the search range lands in the right minimum, outliers lose their pull gradually), then
    // the inliers alone with their plain weights.
    let mut schedule = vec![Some(scale)];
    while let Some(Some(s)) = schedule.last().copied() {
        if s >= 8f64.to_radians() || schedule.len() > 12 {
            break;
        }
        schedule.push(Some(2.0 * s));
    }
    schedule.reverse();
    for sc in schedule.into_iter().chain([None]) {
        let iters = if sc.is_some() { 8 } else { 10 };
        let inliers: Vec<bool> = meas
            .iter()
            .map(|m| m.a < n && m.b < n && residual_vec(&r, m).length() < 3.0 * scale)
            .collect();
        for _ in 0..iters {
            let w: Vec<f64> = meas
                .iter()
                .zip(&inliers)
                .map(|(m, &inl)| {
                    if m.weight <= 0.0 || m.a >= n || m.b >= n {
                        return 0.0;
                    }
                    match sc {
                        Some(c) => {
                            let e = residual_vec(&r, m).length();
                            m.weight / (1.0 + e * e / (c * c))
                        }
                        None if inl => m.weight,
                        None => 0.0,
                    }
                })
                .collect();
            let phi = tangent_step(&r, meas, &w, base, &reached);
            let mut max_step = 0.0f64;
            for (ri, p) in r.iter_mut().zip(&phi) {
                *ri *= exp_so3(*p);
                max_step = max_step.max(p.length());
            }
            if max_step < 1e-10 {
                break;
            }
        }
    }
    let c2 = scale * scale;
    let residual: Vec<f64> = meas
        .iter()
        .map(|m| {
            if m.a < n && m.b < n {
                residual_vec(&r, m).length()
            } else {
                f64::INFINITY
            }
        })
        .collect();
    // Bounded (Geman–McClure) cost: an outlier counts at most its weight, so the cost measures how
    // many measurements agree, and how well, rather than how far off the outliers are.
    let cost = meas
        .iter()
        .zip(&residual)
        .filter(|(m, e)| m.weight > 0.0 && e.is_finite())
        .map(|(m, e)| m.weight * e * e / (e * e + c2))
        .sum();
    let inlier = meas
        .iter()
        .zip(&residual)
        .map(|(m, &e)| m.weight > 0.0 && e < 3.0 * scale)
        .collect();
    Averaged {
        rotations: r,
        residual,
        inlier,
        cost,
    }
}

/// One Gauss–Newton step: with `R_i ← R_i Exp(φ_i)` (a world-axis rotation, as
/// [`crate::geometry::rotation::retract`]) the residual `log(R_bᵀ M R_a)` moves by `φ_a − φ_b`, so the step
/// solves the weighted graph Laplacian `L φ = −Σ w r (e_a − e_b)`, the same scalar system for the
/// three components (base and unreached images held). Preconditioned conjugate gradients.
pub(super) fn tangent_step(
    r: &[DMat3],
    meas: &[Measurement],
    w: &[f64],
    base: usize,
    reached: &[bool],
) -> Vec<DVec3> {
    let n = r.len();
    let free: Vec<bool> = (0..n).map(|i| i != base && reached[i]).collect();
    let mut diag = vec![0.0; n];
    let mut rhs = vec![DVec3::ZERO; n];
    let mut edges = Vec::new();
    for (m, &wi) in meas.iter().zip(w) {
        if wi <= 0.0 || m.a >= n || m.b >= n || !reached[m.a] || !reached[m.b] {
            continue;
        }
        let e = log_so3(r[m.b].transpose() * m.relative * r[m.a]);
        diag[m.a] += wi;
        diag[m.b] += wi;
        rhs[m.a] -= wi * e;
        rhs[m.b] += wi * e;
        edges.push((m.a, m.b, wi));
    }
    let apply = |x: &[DVec3]| -> Vec<DVec3> {
        let mut y: Vec<DVec3> = (0..n).map(|i| diag[i] * x[i]).collect();
        for &(a, b, wi) in &edges {
            y[a] -= wi * x[b];
            y[b] -= wi * x[a];
        }
        for (yi, &f) in y.iter_mut().zip(&free) {
            if !f {
                *yi = DVec3::ZERO;
            }
        }
        y
    };
    let inv: Vec<f64> = (0..n)
        .map(|i| {
            if free[i] && diag[i] > 0.0 {
                1.0 / diag[i]
            } else {
                0.0
            }
        })
        .collect();
    let mut x = vec![DVec3::ZERO; n];
    let mut res: Vec<DVec3> = (0..n)
        .map(|i| if free[i] { rhs[i] } else { DVec3::ZERO })
        .collect();
    let mut z: Vec<DVec3> = res.iter().zip(&inv).map(|(v, s)| *v * *s).collect();
    let mut p = z.clone();
    // Three independent scalar systems share the operator: CG per component, run side by side.
    let dot = |a: &[DVec3], b: &[DVec3]| -> DVec3 { a.iter().zip(b).map(|(u, v)| *u * *v).sum() };
    let mut rz = dot(&res, &z);
    let rz0 = rz.max_element().max(1e-300);
    for _ in 0..(4 * n + 20) {
        if rz.max_element() <= 1e-24 * rz0 {
            break;
        }
        let ap = apply(&p);
        let pap = dot(&p, &ap);
        let alpha = DVec3::select(pap.cmpgt(DVec3::ZERO), rz / pap, DVec3::ZERO);
        for i in 0..n {
            x[i] += alpha * p[i];
            res[i] -= alpha * ap[i];
            z[i] = res[i] * inv[i];
        }
        let rz_new = dot(&res, &z);
        let beta = DVec3::select(rz.cmpgt(DVec3::ZERO), rz_new / rz, DVec3::ZERO);
        for i in 0..n {
            p[i] = z[i] + beta * p[i];
        }
        rz = rz_new;
    }
    x
}
