//! Coarse pairwise search: the wide basin in front of the dense alignment.
//!
//! The global LM of [`crate::align`] converges from ~2° / 5 % initial error. This module brings the
//! cameras there from ~10° per photo and ±25 % focal length, and finds photos that cannot be placed:
//!
//! 1. **Pairwise search** on the coarsest pyramid level: for each adjacent pair (a, b) the relative
//!    rotation is searched exhaustively, one level pixel apart, over a box of ±2·`range_deg` (two
//!    photos each off by up to R are off by up to 2R relative to each other). The frame of the
//!    search is camera a, centred on the overlap: `c` is the ray of the centroid `x_c` of a's
//!    pixels that land in b at the initial rotations. A candidate is `(d, ρ)`: the overlap shifted
//!    by `d` level pixels in a's image (yaw/pitch) and rolled by ρ about `c`; its relative rotation is
//!    `M = M₀ R(c, ρ) T(d)`, with `M₀ = R_b R_aᵀ` initially and `T(d)` the smallest rotation taking
//!    `c` to the ray of `x_c + d`. b is warped into a's frame once per roll on a padded canvas; the
//!    shifts are translations of that canvas. The score is the zero-normalised cross-correlation
//!    (ZNCC, insensitive to gain and offset) of band-passed luminance over the overlap; candidates
//!    with less than half the largest overlap found are not considered (a tiny overlap correlates
//!    by chance). The peak's significance is its height above the mean of the rest of the surface
//!    in standard deviations of it.
//! 2. **Local refinement** of the best candidate: a few pairwise LM steps with
//!    [`correlation::accumulate_pair`](crate::correlation::accumulate_pair) on the two coarsest
//!    levels (a held, b moving).
//! 3. **Focal length** from loop consistency: each refined pair becomes point correspondences; at a
//!    trial focal length they give a relative rotation (a small Wahba fit), and the robust rotation
//!    averaging leaves a loop residual. A wrong focal length makes the measured angles between
//!    photos too small or too large, so loops (a 360° row above all) do not close; the focal length
//!    with the least residual wins (2 % steps, then a parabola). Steps 1–3 run at focal lengths
//!    10 % apart over the range (a search 25 % off biases the loops too); the one whose pairs agree
//!    best is kept and searched again at its estimate.
//! 4. **Rotation averaging**: a maximum-weight spanning tree from the base image, then iterative
//!    Gauss–Newton in the tangent space (weights from the scores, Cauchy-robust), then pairs whose
//!    measurement disagrees with the averaged rotations are rejected and the inliers re-solved.
//!    The base image keeps its rotation (the gauge).
//! 5. **Resection**: each photo again, alone against its neighbours held at the averaged
//!    rotations (first the base, re-setting the gauge when it moved), by an exhaustive search of
//!    its rotation scored by the pooled ZNCC of all its overlaps, then LM. Pooled, the overlaps pin
//!    a photo whose pairwise peaks are each weak or chance (the plain-sky views).
//! 6. **Placement**: a textured photo none of whose pairs gives a significant peak that agrees with
//!    the averaged rotations cannot be placed (it does not belong to the set, or its overlaps
//!    have nothing in common with its neighbours'); it keeps its initial rotation and the caller
//!    drops its pairs. Photos with little texture are not judged (they stay weakly constrained).
//!    Last, a residual check at the placed rotations rejects a photo whose band-passed luminance
//!    explains none of its neighbours'; up to two more rounds of resection without the rejected
//!    photos judge them again (a stranger still in pulls its neighbours off, which then fail too).
//! 7. **Revisit** ([`revisit`]), after the fine alignment of the placed photos: a held-out
//!    photo that, resected against them, now explains a neighbour comes back; a textured photo
//!    none of whose overlaps its neighbours explain (it sits in a wrong minimum) is resected again
//!    against them, now accurate; a weakly textured one (plain sky) is placed by LM of the fine
//!    objective alone against them from several starts, and goes where most starts end (the
//!    correct minimum has the widest basin once the neighbours are right: on Jordan Pond the sky
//!    view comes back from 12° off, which its correlation peaks cannot do). Then the caller runs
//!    the coarse-to-fine schedule once more, if a photo moved, and keeps whichever pass explains
//!    the photos better.

use glam::{DMat3, DQuat, DVec3};

use crate::correlation::{accumulate_pair, TermOptions};
use crate::geometry::camera::Intrinsics;
use crate::geometry::rotation::{exp_so3, log_so3, mat_to_quat, quat_to_mat, retract, Quat};
use crate::imaging::image::GradPlane;
use crate::imaging::pyramid::Pyramid;

/// Settings of the coarse stage.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CoarseOptions {
    /// Largest initial rotation error of a photo, degrees (the pairwise box is twice this).
    pub range_deg: f64,
    /// Relative range of the focal-length search: `f / (1 + r) … f (1 + r)` (0: keep f).
    pub focal_range: f64,
    /// The image whose rotation is the gauge.
    pub base_image: usize,
}

/// One candidate relative rotation of a pair.
#[derive(Clone, Debug, PartialEq)]
pub struct Candidate {
    /// `R_b R_aᵀ` at the focal length of the search, after local refinement.
    pub relative: DMat3,
    /// ZNCC of the search peak.
    pub zncc: f64,
    /// Full-resolution correspondences `[u_a, v_a, u_b, v_b]` of the warp on the overlap.
    pub corr: Vec<[f64; 4]>,
}

/// One pair's search result: its distinct peaks, best first, and the one in use.
#[derive(Clone, Debug, PartialEq)]
pub struct PairMatch {
    pub pair: [usize; 2],
    pub candidates: Vec<Candidate>,
    pub chosen: usize,
}

impl PairMatch {
    fn cand(&self) -> &Candidate {
        &self.candidates[self.chosen]
    }

    /// A clear correlation peak: the ZNCC of unrelated band-passed images stays mostly below 0.5
    /// over the overlap of a coarse level.
    pub fn is_significant(&self) -> bool {
        self.candidates[0].zncc >= 0.5
    }
}

/// One relative-rotation measurement for [`average_rotations`]: `relative ≈ R_b R_aᵀ`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Measurement {
    pub a: usize,
    pub b: usize,
    pub relative: DMat3,
    pub weight: f64,
}

/// Result of [`average_rotations`].
#[derive(Clone, Debug, PartialEq)]
pub struct Averaged {
    /// World→camera rotations.
    pub rotations: Vec<DMat3>,
    /// Per measurement, the angle (radians) between it and the averaged rotations.
    pub residual: Vec<f64>,
    /// Per measurement, whether it was kept as an inlier.
    pub inlier: Vec<bool>,
    /// Bounded robust cost `Σ w r²/(r² + scale²)` of the weighted measurements at the end.
    pub cost: f64,
}

/// What the coarse stage found.
#[derive(Clone, Debug, PartialEq)]
pub struct CoarseReport {
    pub rotations: Vec<Quat>,
    pub focal: f64,
    /// Per image: why it cannot be placed, or `None`.
    pub unplaced: Vec<Option<String>>,
    pub pairs_searched: usize,
    pub pairs_significant: usize,
    pub pairs_consistent: usize,
    /// Wall seconds of the stage (0 in wasm, which has no clock here).
    pub wall_s: f64,
    /// What the revisit after the first pass changed (empty until then).
    pub revisited: Revisit,
}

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

fn average_from(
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
fn tangent_step(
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

/// Peaks kept per pair.
const CANDIDATES: usize = 3;

/// The best distinct candidates `(M, zncc)` of one pair's exhaustive search (module doc, step 1),
/// best first; none when the pair has no overlap or no texture.
#[allow(clippy::too_many_arguments)]
fn search_pair(
    la: &GradPlane,
    lb: &GradPlane,
    qa: Quat,
    qb: Quat,
    k: &Intrinsics,
    level: usize,
    range: f64,
    roll_range: f64,
) -> Vec<(DMat3, f64)> {
    let kl = k.at_level(level);
    let m0 = quat_to_mat(qb) * quat_to_mat(qa).transpose();
    let (w, h) = (la.width, la.height);
    let inside = |x: f64, y: f64, p: &GradPlane| {
        x >= 0.0 && y >= 0.0 && x <= (p.width - 1) as f64 && y <= (p.height - 1) as f64
    };
    // Shifts: ±f·tan(range), one level pixel apart (at most 25 steps a side).
    let reach = (kl.f * range.min(1.2).tan()).ceil().max(1.0);
    let step = (reach / 25.0).ceil().max(1.0) as i64;
    let pad = reach as i64;
    let shifts: Vec<i64> = (-pad / step..=pad / step).map(|s| s * step).collect();
    // Overlap centroid and radius at the initial rotations; when they do not overlap (a large
    // initial error), the pixels that land within the search reach of b.
    let centroid = |grow: f64| {
        let (mut sx, mut sy, mut sxx, mut cnt) = (0.0, 0.0, 0.0, 0usize);
        for v in 0..h {
            for u in 0..w {
                if let Some((x, y)) = kl.project(m0 * kl.unproject(u as f64, v as f64)) {
                    if x >= -grow
                        && y >= -grow
                        && x <= (lb.width - 1) as f64 + grow
                        && y <= (lb.height - 1) as f64 + grow
                    {
                        sx += u as f64;
                        sy += v as f64;
                        sxx += (u * u + v * v) as f64;
                        cnt += 1;
                    }
                }
            }
        }
        (cnt >= 4).then(|| {
            let (xc, yc) = (sx / cnt as f64, sy / cnt as f64);
            (
                xc,
                yc,
                (sxx / cnt as f64 - xc * xc - yc * yc).max(1.0).sqrt(),
            )
        })
    };
    let Some((xc, yc, radius)) = centroid(0.0).or_else(|| centroid(reach)) else {
        return Vec::new();
    };
    let c = kl.unproject(xc, yc).normalize();
    // Rolls: one level pixel at the overlap's radius, 1°–8° apart.
    let roll_step = (1.0 / radius)
        .atan()
        .clamp(1f64.to_radians(), 8f64.to_radians());
    let nr = (roll_range / roll_step).ceil().max(1.0) as i64;
    let rolls: Vec<f64> = (-nr..=nr)
        .map(|j| j as f64 * roll_range / nr as f64)
        .collect();
    // Both images are resampled into a virtual camera V looking along c (same focal length): there
    // a rotation about an axis across c is, to a few per cent even at 20°, a translation of the
    // image, and a roll about c a rotation about V's centre.
    let axis = c.cross(DVec3::Z);
    let rv = if axis.length() > 1e-12 {
        DMat3::from_axis_angle(axis.normalize(), axis.length().atan2(c.z))
    } else {
        DMat3::IDENTITY
    };
    let rvt = rv.transpose();
    // a's samples in V (every second pixel: the band-pass is smooth at this scale).
    let samples: Vec<(i64, i64, f64)> = (0..h)
        .step_by(2)
        .flat_map(|v| (0..w).step_by(2).map(move |u| (u as i64, v as i64)))
        .filter_map(|(u, v)| {
            let (x, y) = kl.project(rvt * kl.unproject(u as f64, v as f64))?;
            if !inside(x, y, la) {
                return None;
            }
            la.sample(x as f32, y as f32).map(|s| (u, v, s[0] as f64))
        })
        .collect();
    let (cw, ch) = (w as i64 + 2 * pad, h as i64 + 2 * pad);
    let mut canvas = vec![f64::NAN; (cw * ch) as usize];
    // (zncc, count) per (roll, dy, dx).
    let ns = shifts.len();
    let mut surf = vec![(f64::NAN, 0usize); rolls.len() * ns * ns];
    for (ri, &roll) in rolls.iter().enumerate() {
        let mr = m0 * DMat3::from_axis_angle(c, roll) * rvt;
        for cv in 0..ch {
            for cu in 0..cw {
                let ray = mr * kl.unproject((cu - pad) as f64, (cv - pad) as f64);
                canvas[(cv * cw + cu) as usize] = match kl.project(ray) {
                    Some((x, y)) if inside(x, y, lb) => lb
                        .sample(x as f32, y as f32)
                        .map_or(f64::NAN, |s| s[0] as f64),
                    _ => f64::NAN,
                };
            }
        }
        for (yi, &dy) in shifts.iter().enumerate() {
            for (xi, &dx) in shifts.iter().enumerate() {
                let (mut n, mut sa, mut sb, mut saa, mut sbb, mut sab) =
                    (0usize, 0.0, 0.0, 0.0, 0.0, 0.0);
                for &(u, v, a) in &samples {
                    let b = canvas[((v + dy + pad) * cw + u + dx + pad) as usize];
                    if b.is_finite() {
                        n += 1;
                        sa += a;
                        sb += b;
                        saa += a * a;
                        sbb += b * b;
                        sab += a * b;
                    }
                }
                let nf = n as f64;
                let va = nf * saa - sa * sa;
                let vb = nf * sbb - sb * sb;
                let z = if n >= 8 && va > 1e-12 * nf * nf && vb > 1e-12 * nf * nf {
                    (nf * sab - sa * sb) / (va * vb).sqrt()
                } else {
                    f64::NAN
                };
                surf[(ri * ns + yi) * ns + xi] = (z, n);
            }
        }
    }
    let n_max = surf.iter().map(|s| s.1).max().unwrap_or(0);
    let min_n = (n_max / 2).max(16);
    let mut order: Vec<usize> = (0..surf.len())
        .filter(|&i| surf[i].0.is_finite() && surf[i].1 >= min_n)
        .collect();
    order.sort_by(|&i, &j| surf[j].0.total_cmp(&surf[i].0));
    // The best few distinct peaks (more than 2 level pixels apart in shift, any roll): on smooth or
    // repetitive content the right one is often not the highest, and loop consistency decides.
    let mut picked: Vec<usize> = Vec::new();
    for i in order {
        let (yi, xi) = ((i / ns) % ns, i % ns);
        if picked
            .iter()
            .all(|&p| ((p / ns) % ns).abs_diff(yi) > 2 || (p % ns).abs_diff(xi) > 2)
        {
            picked.push(i);
            if picked.len() == CANDIDATES {
                break;
            }
        }
    }
    picked
        .into_iter()
        .map(|i| {
            let (ri, yi, xi) = (i / (ns * ns), (i / ns) % ns, i % ns);
            let (dx, dy) = (shifts[xi] as f64, shifts[yi] as f64);
            let c2 = kl.unproject(kl.cx + dx, kl.cy + dy).normalize();
            let axis = DVec3::Z.cross(c2);
            let t = if axis.length() > 1e-15 {
                rvt * DMat3::from_axis_angle(axis.normalize(), axis.length().atan2(c2.z)) * rv
            } else {
                DMat3::IDENTITY
            };
            (m0 * DMat3::from_axis_angle(c, rolls[ri]) * t, surf[i].0)
        })
        .collect()
}

/// The Marquardt step `−(H + μ diag H)⁻¹ g` of one rotation (a tiny ridge keeps a rank-deficient
/// H solvable); `None` when it is singular or not finite.
fn damped_step(h: DMat3, g: DVec3, mu: f64) -> Option<DVec3> {
    let d = DVec3::new(h.x_axis.x, h.y_axis.y, h.z_axis.z);
    let hm = h + DMat3::from_diagonal(d * mu + DVec3::splat(1e-12));
    if hm.determinant().abs() < 1e-300 {
        return None;
    }
    let theta = -(hm.inverse() * g);
    theta.is_finite().then_some(theta)
}

/// A few pairwise LM steps on `levels` (coarse to fine), a held, b moving from `m ≈ R_b R_aᵀ`.
fn refine_pair(
    pa: &Pyramid,
    pb: &Pyramid,
    qa: Quat,
    m: DMat3,
    k: &Intrinsics,
    levels: &[usize],
) -> DMat3 {
    let ra = quat_to_mat(qa);
    let mut qb = mat_to_quat(m * ra);
    let opts = TermOptions {
        intrinsics: false,
        ..Default::default()
    };
    for &l in levels {
        let (ga, gb) = (&pa.levels[l], &pb.levels[l]);
        let mut cur = accumulate_pair(ga, gb, qa, qb, k, l, &opts);
        let mut mu = 1e-3;
        let fl = k.at_level(l).f;
        for _ in 0..6 {
            if cur.count() == 0 {
                break;
            }
            let mse = cur.sse() / cur.count() as f64;
            let (_, g_b, _, _, h_bb) = cur.rotation_blocks();
            let Some(theta) = damped_step(h_bb, g_b, mu) else {
                break;
            };
            let trial_q = retract(qb, theta);
            let trial = accumulate_pair(ga, gb, qa, trial_q, k, l, &opts);
            if trial.count() > 0 && trial.sse() / (trial.count() as f64) < mse {
                qb = trial_q;
                cur = trial;
                mu = (mu * 0.3).max(1e-8);
                if 2.0 * theta.length() * fl < 0.01 {
                    break;
                }
            } else {
                mu *= 10.0;
            }
        }
    }
    quat_to_mat(qb) * ra.transpose()
}

/// Correspondences of the warp `m` on an 8×6 grid of a's full-resolution pixels (those landing in b).
fn correspondences(m: DMat3, k: &Intrinsics, w: usize, h: usize) -> Vec<[f64; 4]> {
    let mut out = Vec::new();
    for j in 0..6 {
        for i in 0..8 {
            let u = (i as f64 + 0.5) * w as f64 / 8.0 - 0.5;
            let v = (j as f64 + 0.5) * h as f64 / 6.0 - 0.5;
            if let Some((x, y)) = k.project(m * k.unproject(u, v)) {
                if x >= 0.0 && y >= 0.0 && x <= (w - 1) as f64 && y <= (h - 1) as f64 {
                    out.push([u, v, x, y]);
                }
            }
        }
    }
    out
}

/// The rotation `M` nearest `start` with `ray_b ≈ M ray_a` for the correspondences seen with
/// focal `f` (Gauss–Newton on `Σ |b − M a|²`, a Wahba problem).
fn fit_relative(corr: &[[f64; 4]], k: &Intrinsics, start: DMat3) -> DMat3 {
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
fn measure(matches: &[PairMatch], kf: &Intrinsics) -> Vec<Measurement> {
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
fn parabola(pts: &[(f64, f64)]) -> Option<(f64, f64)> {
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
fn select_candidates(matches: &mut [PairMatch], rot: &[DMat3], kf: &Intrinsics) {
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
fn agreeing_weight(meas: &[Measurement], avg: &Averaged) -> f64 {
    let c2 = 1f64.to_radians().powi(2);
    meas.iter()
        .zip(&avg.residual)
        .filter(|(m, e)| m.weight > 0.0 && e.is_finite())
        .map(|(m, e)| m.weight * c2 / (e * e + c2))
        .sum()
}

/// Per image: the number of significant pairs, and of those that are inliers of `avg`.
fn agreement(matches: &[PairMatch], avg: &Averaged, n: usize) -> (Vec<usize>, Vec<usize>) {
    let mut sig = vec![0usize; n];
    let mut agree = vec![0usize; n];
    for (p, &ok) in matches.iter().zip(&avg.inlier) {
        if p.is_significant() {
            for i in p.pair {
                sig[i] += 1;
                agree[i] += ok as usize;
            }
        }
    }
    (sig, agree)
}

/// Placed by consensus: two pairs agree, or its only clear pair does.
fn consensus(sig: usize, agree: usize) -> bool {
    agree >= 2 || (agree == 1 && sig == 1)
}

/// The focal length over `f_mid · step^s`, `s ∈ [lo, hi]`, with the least loop residual (bounded
/// cost of the averaging at `scale`), refined by a parabola; `None` when the cost is flat (no loop
/// constrains f) or no better than at `k.f`.
#[allow(clippy::too_many_arguments)]
fn best_focal(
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

/// Pooled ZNCC of image `i` at world→camera rotation `ri` against its neighbours `nb` at `rot`, on
/// `level` (every `stride`-th pixel of i): `Σ cov / √(Σ var_i · Σ var_j)` over the overlaps, with
/// each overlap's own means removed, so an overlap of plain sky (little variance) weighs little
/// next to one with texture. Returns (score, terms).
#[allow(clippy::too_many_arguments)]
pub(crate) fn joint_zncc(
    pyramids: &[Pyramid],
    i: usize,
    ri: DMat3,
    nb: &[usize],
    rot: &[DMat3],
    kl: &Intrinsics,
    level: usize,
    stride: usize,
) -> (f64, usize) {
    let pi = &pyramids[i].levels[level];
    let (mut cov, mut vi, mut vj, mut total) = (0.0, 0.0, 0.0, 0usize);
    for &j in nb {
        let pj = &pyramids[j].levels[level];
        let m = rot[j] * ri.transpose();
        let (mut n, mut sa, mut sb, mut saa, mut sbb, mut sab) = (0usize, 0.0, 0.0, 0.0, 0.0, 0.0);
        for v in (0..pi.height).step_by(stride) {
            for u in (0..pi.width).step_by(stride) {
                let Some((x, y)) = kl.project(m * kl.unproject(u as f64, v as f64)) else {
                    continue;
                };
                if x < 0.0 || y < 0.0 || x > (pj.width - 1) as f64 || y > (pj.height - 1) as f64 {
                    continue;
                }
                let Some(b) = pj.sample(x as f32, y as f32) else {
                    continue;
                };
                let a = pi.data[v * pi.width + u][0] as f64;
                let b = b[0] as f64;
                n += 1;
                sa += a;
                sb += b;
                saa += a * a;
                sbb += b * b;
                sab += a * b;
            }
        }
        if n >= 8 {
            let nf = n as f64;
            cov += sab - sa * sb / nf;
            vi += saa - sa * sa / nf;
            vj += sbb - sb * sb / nf;
            total += n;
        }
    }
    let s = if vi > 0.0 && vj > 0.0 {
        cov / (vi * vj).sqrt()
    } else {
        f64::NAN
    };
    (s, total)
}

/// Resection of image `i` against its neighbours `nb` held at `rot` (the base's misplaced
/// neighbours, the plain-sky views whose pairwise peaks are chance): an exhaustive search of
/// `Exp(δ) R_i` over `|δ| ≤ range` per axis on the coarsest level by [`joint_zncc`] (each overlap
/// alone is too weak there, together they pin it), then LM on the three coarsest levels with the
/// neighbours held. Returns the rotation and its joint ZNCC on the next finer level.
pub(crate) fn resect(
    pyramids: &[Pyramid],
    i: usize,
    nb: &[usize],
    rot: &[DMat3],
    starts: &[DMat3],
    k: &Intrinsics,
    range: f64,
) -> Option<(DMat3, f64)> {
    let level = pyramids[i].levels.len() - 1;
    let kl = k.at_level(level);
    // Yaw/pitch one level pixel apart, roll 2 px at the image's half-width.
    let step = (1.0 / kl.f).max(0.5f64.to_radians());
    let roll_step = 2.0 * step * kl.f / (0.5 * pyramids[i].levels[level].width as f64).max(1.0);
    let n1 = (range / step).ceil() as i64;
    let nr = (range / roll_step).ceil() as i64;
    let mut cands = Vec::new();
    for s in starts {
        for a in -n1..=n1 {
            for b in -n1..=n1 {
                for c in -nr..=nr {
                    let d = DVec3::new(a as f64 * step, b as f64 * step, c as f64 * roll_step);
                    cands.push(exp_so3(d) * *s);
                }
            }
        }
    }
    let scored: Vec<(f64, usize, DMat3)> = cands
        .into_iter()
        .map(|r| {
            let (s, n) = joint_zncc(pyramids, i, r, nb, rot, &kl, level, 2);
            (s, n, r)
        })
        .collect();
    let n_max = scored.iter().map(|s| s.1).max()?;
    let (_, _, r0) = scored
        .iter()
        .filter(|s| s.0.is_finite() && 2 * s.1 >= n_max)
        .max_by(|a, b| a.0.total_cmp(&b.0))?;
    Some(refine_image(pyramids, i, nb, rot, *r0, k, level))
}

/// Gradient, Gauss–Newton Hessian (tangent space of image `i` at `q`), Σe² and term count of
/// image `i`'s pairs with `nb` held at `rot`, on level `l`.
fn held_system(
    pyramids: &[Pyramid],
    i: usize,
    nb: &[usize],
    rot: &[DMat3],
    q: Quat,
    k: &Intrinsics,
    l: usize,
) -> (DVec3, DMat3, f64, u64) {
    let opts = TermOptions {
        intrinsics: false,
        ..Default::default()
    };
    let (mut g, mut h, mut sse, mut cnt) = (DVec3::ZERO, DMat3::ZERO, 0.0, 0u64);
    for &j in nb {
        let (pi, pj) = (&pyramids[i].levels[l], &pyramids[j].levels[l]);
        let ps = accumulate_pair(pi, pj, q, mat_to_quat(rot[j]), k, l, &opts);
        let (g_a, _, h_aa, _, _) = ps.rotation_blocks();
        g += g_a;
        h += h_aa;
        sse += ps.sse();
        cnt += ps.count();
    }
    (g, h, sse, cnt)
}

/// LM of image `i`'s rotation from `r0` on `level` and the two finer ones, its neighbours `nb`
/// held at `rot`; returns the rotation and its [`joint_zncc`] on the level below `level`.
fn refine_image(
    pyramids: &[Pyramid],
    i: usize,
    nb: &[usize],
    rot: &[DMat3],
    r0: DMat3,
    k: &Intrinsics,
    level: usize,
) -> (DMat3, f64) {
    let mut q = mat_to_quat(r0);
    for l in (level.saturating_sub(2)..=level).rev() {
        let mut mu = 1e-3;
        let sys = |q: Quat| {
            let (g, h, sse, cnt) = held_system(pyramids, i, nb, rot, q, k, l);
            (
                g,
                h,
                if cnt > 0 {
                    sse / cnt as f64
                } else {
                    f64::INFINITY
                },
            )
        };
        let mut cur = sys(q);
        for _ in 0..8 {
            let (g, h, mse) = cur;
            let Some(theta) = damped_step(h, g, mu) else {
                break;
            };
            let tq = retract(q, theta);
            let trial = sys(tq);
            if trial.2 < mse {
                q = tq;
                cur = trial;
                mu = (mu * 0.3).max(1e-8);
                if theta.length() * k.at_level(l).f < 0.01 {
                    break;
                }
            } else {
                mu *= 10.0;
            }
        }
    }
    let r = quat_to_mat(q);
    let check = level.saturating_sub(1);
    let (s, _) = joint_zncc(pyramids, i, r, nb, rot, &k.at_level(check), check, 1);
    (r, s)
}

/// What [`revisit`] changed.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Revisit {
    /// Held-out photos placed after all (their reasons cleared).
    pub admitted: Vec<usize>,
    /// Textured photos in a wrong minimum, resected again.
    pub resected: Vec<usize>,
    /// Weakly textured photos placed again.
    pub weak: Vec<usize>,
    /// Whether the first pass's cameras explained the photos better than the second's, and were
    /// kept (set by the aligner at the end).
    pub first_pass_kept: bool,
}

/// Step 7 of the module doc. `rot` holds the fine alignment's rotations (world → camera), `init`
/// the initial ones (their relative rotations predict a photo's place from its neighbours'),
/// `usable[i]` whether photo i may take part (free before the coarse stage, or the base),
/// `unplaced` the coarse stage's
/// reasons (cleared for the photos placed now). `check` is the level whose residuals judge the
/// textured photos, `range` (radians) the search range. Rotations are updated in place.
#[allow(clippy::too_many_arguments)]
pub fn revisit(
    pyramids: &[Pyramid],
    pairs: &[[usize; 2]],
    rot: &mut [DMat3],
    init: &[DMat3],
    k: &Intrinsics,
    usable: &[bool],
    unplaced: &mut [Option<String>],
    base: usize,
    check: usize,
    range: f64,
) -> Revisit {
    let n = rot.len();
    let top = pyramids[0].levels.len() - 1;
    let mut out = Revisit::default();
    let held_weak: Vec<bool> = unplaced
        .iter()
        .map(|u| u.as_deref() == Some(TOO_WEAK))
        .collect();
    let mut in_use: Vec<bool> = (0..n).map(|i| usable[i] && unplaced[i].is_none()).collect();
    let neighbours = |i: usize, ok: &dyn Fn(usize) -> bool| -> Vec<usize> {
        pairs
            .iter()
            .filter_map(|&[a, b]| (a == i).then_some(b).or((b == i).then_some(a)))
            .filter(|&j| ok(j))
            .collect()
    };
    // Where each neighbour's initial relative rotation puts photo i, averaged.
    let predict = |i: usize, nb: &[usize], rot: &[DMat3]| {
        let mut sum = DQuat::from_xyzw(0.0, 0.0, 0.0, 0.0);
        for &j in nb {
            let q = DQuat::from_mat3(&(init[i] * init[j].transpose() * rot[j]));
            sum += if sum.dot(q) < 0.0 { -q } else { q };
        }
        DMat3::from_quat(sum.normalize())
    };
    // A photo that belongs explains some neighbour's band-passed luminance (normalised SSD
    // `Σe² / (n (σ_a² + σ_b²))`, see [`unexplained`]); one in a wrong minimum, or of another
    // scene, none.
    let opts = TermOptions {
        intrinsics: false,
        ..Default::default()
    };
    let pair_nssd = |a: usize, b: usize, rot: &[DMat3]| {
        let (pa, pb) = (&pyramids[a], &pyramids[b]);
        let (qa, qb) = (mat_to_quat(rot[a]), mat_to_quat(rot[b]));
        let ps = accumulate_pair(
            &pa.levels[check],
            &pb.levels[check],
            qa,
            qb,
            k,
            check,
            &opts,
        );
        let var = pa.texture[check].powi(2) + pb.texture[check].powi(2);
        (ps.count() > 0 && var > 0.0).then(|| ps.sse() / (ps.count() as f64 * var))
    };
    // Per pair of photos in use, once (the pair is symmetric: either side gives the same value).
    let mut nssd: Vec<Option<f64>> = pairs
        .iter()
        .map(|&[a, b]| {
            (in_use[a] && in_use[b])
                .then(|| pair_nssd(a, b, rot))
                .flatten()
        })
        .collect();
    let best_of = |i: usize, nssd: &[Option<f64>]| {
        pairs
            .iter()
            .zip(nssd)
            .filter(|(&[a, b], _)| a == i || b == i)
            .filter_map(|(_, v)| *v)
            .fold(f64::INFINITY, f64::min)
    };
    let mut bests: Vec<f64> = (0..n)
        .filter(|&i| in_use[i])
        .map(|i| best_of(i, &nssd))
        .filter(|v| v.is_finite())
        .collect();
    bests.sort_by(f64::total_cmp);
    let median_nssd = bests.get(bests.len() / 2).copied().unwrap_or(0.0);
    let kc = k.at_level(top.saturating_sub(1));
    let slack = range + 2f64.to_radians();
    // Textured photos held out as not belonging: a second look from the prediction.
    for i in 0..n {
        if i == base || !usable[i] || unplaced[i].is_none() || held_weak[i] {
            continue;
        }
        let nb = neighbours(i, &|j| in_use[j]);
        if nb.is_empty() {
            continue;
        }
        let starts = [predict(i, &nb, rot), rot[i]];
        if let Some((r, _)) = resect(pyramids, i, &nb, rot, &starts, k, slack) {
            let mut trial = rot.to_vec();
            trial[i] = r;
            let mine: Vec<(usize, Option<f64>)> = pairs
                .iter()
                .enumerate()
                .filter(|(_, &[a, b])| (a == i && in_use[b]) || (b == i && in_use[a]))
                .map(|(e, &[a, b])| (e, pair_nssd(a, b, &trial)))
                .collect();
            let best = mine
                .iter()
                .filter_map(|m| m.1)
                .fold(f64::INFINITY, f64::min);
            if !unexplained(best, median_nssd) {
                rot[i] = r;
                unplaced[i] = None;
                in_use[i] = true;
                out.admitted.push(i);
                for (e, v) in mine {
                    nssd[e] = v;
                }
            }
        }
    }
    // Placed textured photos that explain no neighbour: in a wrong minimum.
    let lost: Vec<usize> = (0..n)
        .filter(|&i| {
            i != base && in_use[i] && !out.admitted.contains(&i) && {
                let s = best_of(i, &nssd);
                s.is_finite() && unexplained(s, median_nssd)
            }
        })
        .collect();
    for &i in &lost {
        let nb = neighbours(i, &|j| in_use[j] && !lost.contains(&j));
        let lv = top.saturating_sub(1);
        let (old, _) = joint_zncc(pyramids, i, rot[i], &nb, rot, &kc, lv, 1);
        if let Some((r, s)) = resect(pyramids, i, &nb, rot, &[rot[i]], k, slack) {
            if s > old || old.is_nan() {
                rot[i] = r;
                out.resected.push(i);
            }
        }
    }
    // Weak photos: held out, or placed with less than half the median texture.
    let mut tex: Vec<f64> = pyramids.iter().map(|p| p.texture[top]).collect();
    tex.sort_by(f64::total_cmp);
    let median_tex = tex[n / 2];
    let mut weak: Vec<usize> = (0..n)
        .filter(|&i| {
            i != base
                && usable[i]
                && (held_weak[i] || (in_use[i] && pyramids[i].texture[top] < 0.5 * median_tex))
        })
        .collect();
    // The most textured first: each placed one then helps place the next (two sky views that
    // overlap each other, both off, can hold each other there).
    weak.sort_by(|&a, &b| pyramids[b].texture[top].total_cmp(&pyramids[a].texture[top]));
    let levels: Vec<usize> = (top.saturating_sub(1)..=top).rev().collect();
    let near = |a: &DMat3, b: &DMat3| {
        crate::geometry::rotation::angle_of(*a * b.transpose()) < 1.5f64.to_radians()
    };
    for (w, &i) in weak.iter().enumerate() {
        let nb = neighbours(i, &|j| in_use[j] && !weak[w..].contains(&j));
        if nb.is_empty() {
            continue;
        }
        let pred = predict(i, &nb, rot);
        // A photo is off by at most the range, its neighbours too: an end further from the
        // prediction is a wrong minimum.
        let plausible = |r: &DMat3| {
            crate::geometry::rotation::angle_of(*r * pred.transpose())
                < 2.0 * range + 2f64.to_radians()
        };
        let mut bases = vec![pred];
        if !held_weak[i] && plausible(&rot[i]) {
            bases.push(rot[i]);
        }
        // Each base, and 5° off it about the camera's x and y axes.
        let d = 5f64.to_radians();
        let offsets = [DVec3::ZERO, DVec3::X, -DVec3::X, DVec3::Y, -DVec3::Y];
        let ends: Vec<(f64, DMat3)> = bases
            .iter()
            .flat_map(|b| offsets.iter().map(move |o| exp_so3(*o * d) * *b))
            .filter_map(|start| {
                let (r, sse, cnt) = place_alone(pyramids, i, &nb, rot, start, k, &levels);
                (cnt > 0 && plausible(&r)).then(|| (sse / cnt as f64, r))
            })
            .collect();
        // The end most starts reach; the lower mean squared difference breaks a tie.
        let best = ends
            .iter()
            .map(|(m, r)| (ends.iter().filter(|(_, o)| near(r, o)).count(), *m, *r))
            .max_by(|a, b| a.0.cmp(&b.0).then(b.1.total_cmp(&a.1)));
        if let Some((_, _, r)) = best {
            // On down one more level, so the next weak photo is placed against an accurate one.
            let finer = [top.saturating_sub(2)];
            rot[i] = place_alone(pyramids, i, &nb, rot, r, k, &finer).0;
            out.weak.push(i);
            if held_weak[i] {
                unplaced[i] = None;
                in_use[i] = true;
                out.admitted.push(i);
            }
        }
    }
    out
}

/// Image `i` placed alone by LM against its neighbours `nb` held at `rot`, from `start` on each
/// of `levels` (coarse to fine) in turn, no step turning it more than 3° (the fine alignment's
/// trust radius). Returns the rotation and, on the last level, the sum of squared differences
/// and the number of terms.
fn place_alone(
    pyramids: &[Pyramid],
    i: usize,
    nb: &[usize],
    rot: &[DMat3],
    start: DMat3,
    k: &Intrinsics,
    levels: &[usize],
) -> (DMat3, f64, u64) {
    let max_step = 3f64.to_radians();
    let mut q = mat_to_quat(start);
    let mut last = (0.0, 0u64);
    for &l in levels {
        let mut mu = 1e-3;
        let sys = |q: Quat| held_system(pyramids, i, nb, rot, q, k, l);
        let mut cur = sys(q);
        for _ in 0..30 {
            let (g, h, sse, _) = cur;
            let Some(mut theta) = damped_step(h, g, mu) else {
                break;
            };
            // θ is half the rotation angle (R ← R (I + 2[θ]×)).
            let turn = 2.0 * theta.length();
            if turn > max_step {
                theta *= max_step / turn;
            }
            let tq = retract(q, theta);
            let trial = sys(tq);
            if trial.3 > 0 && trial.2 < sse {
                q = tq;
                cur = trial;
                mu = (mu * 0.3).max(1e-8);
                if theta.length() * k.at_level(l).f < 0.01 {
                    break;
                }
            } else {
                mu *= 10.0;
                if mu > 1e8 {
                    break;
                }
            }
        }
        last = (cur.2, cur.3);
    }
    (quat_to_mat(q), last.0, last.1)
}

/// Whether a photo whose best pair has normalised SSD `nssd` leaves its neighbours unexplained,
/// when the median photo's best is `median` (a photo that belongs: well below 0.1).
fn unexplained(nssd: f64, median: f64) -> bool {
    nssd > 0.8 || (nssd > 0.1 && nssd > 4.0 * median)
}

/// Why a weakly textured photo is held out of the first pass (its pairwise peaks are chance);
/// [`revisit`] places it once its neighbours are aligned.
pub const TOO_WEAK: &str = "too little texture to place it from so far off; give a closer start";

/// Why a photo the residual check rejects is held out.
const UNEXPLAINED: &str =
    "nothing in it matches its neighbours at any rotation tried (not part of the scene?)";

/// Runs the coarse stage (module doc) on `pairs` from rotations `q0` and intrinsics `k`. Images
/// with `free[i] == false` (textureless, held by the caller) and their pairs are left out.
///
/// Two passes: the first searches every pair over ±2·range from `q0`; the second searches again
/// the pairs of images the first could not place by consensus, from the averaged rotations of
/// their placed neighbours (a box of ±(range + 1°) instead of ±2·range: a quarter of the area,
/// so fewer chance peaks on weak texture such as sky).
pub fn coarse_align(
    pyramids: &[Pyramid],
    pairs: &[[usize; 2]],
    q0: &[Quat],
    k: &Intrinsics,
    free: &[bool],
    opts: &CoarseOptions,
) -> CoarseReport {
    #[cfg(not(target_arch = "wasm32"))]
    let t0 = std::time::Instant::now();
    let n = q0.len();
    let base = opts.base_image;
    let level = pyramids[0].levels.len() - 1;
    let usable = |i: usize| free[i] || i == base;
    // Refinement on the two coarsest levels: the coarsest alone is too smooth to pin a pair.
    let refine_levels: Vec<usize> = (level.saturating_sub(1)..=level).rev().collect();
    let range = opts.range_deg.to_radians();
    let (w, h) = (pyramids[0].levels[0].width, pyramids[0].levels[0].height);
    // The shift box can grow with the focal uncertainty r (a focal length off by r changes the
    // apparent angle θ between two photos by about r·θ): the third entry of a job. Measured on
    // Jordan Pond, r = 0.35 in the first pass found more chance peaks than it recovered, so it
    // uses 0; the second, after the focal estimate, allows 5 %.
    let search =
        |q: &[Quat], kk: &Intrinsics, todo: &[(usize, f64, f64)]| -> Vec<(usize, PairMatch)> {
            let one = |&(e, box_rad, fr): &(usize, f64, f64)| -> Option<(usize, PairMatch)> {
                let [a, b] = pairs[e];
                if !(usable(a) && usable(b)) {
                    return None;
                }
                let (pa, pb) = (&pyramids[a], &pyramids[b]);
                let apart = crate::geometry::rotation::angle_of(
                    quat_to_mat(q[b]) * quat_to_mat(q[a]).transpose(),
                );
                let found = search_pair(
                    &pa.levels[level],
                    &pb.levels[level],
                    q[a],
                    q[b],
                    kk,
                    level,
                    box_rad + fr * apart,
                    box_rad,
                );
                let candidates: Vec<Candidate> = found
                    .into_iter()
                    .map(|(m0, zncc)| {
                        let m = refine_pair(pa, pb, q[a], m0, kk, &refine_levels);
                        // The refinement is local: one that runs away (to a sliver of overlap) is undone.
                        let moved = crate::geometry::rotation::angle_of(m.transpose() * m0)
                            * kk.at_level(level).f;
                        let m = if moved < 8.0 { m } else { m0 };
                        Candidate {
                            relative: m,
                            zncc,
                            corr: correspondences(m, kk, w, h),
                        }
                    })
                    .collect();
                (!candidates.is_empty()).then_some((
                    e,
                    PairMatch {
                        pair: [a, b],
                        candidates,
                        chosen: 0,
                    },
                ))
            };
            #[cfg(all(feature = "parallel", not(target_arch = "wasm32")))]
            {
                use rayon::prelude::*;
                todo.par_iter().filter_map(one).collect()
            }
            #[cfg(not(all(feature = "parallel", not(target_arch = "wasm32"))))]
            todo.iter().filter_map(one).collect()
        };
    // Pass 1, with the focal length from loop consistency (module doc, step 3).
    let todo: Vec<(usize, f64, f64)> = (0..pairs.len()).map(|e| (e, 2.0 * range, 0.0)).collect();
    let init: Vec<DMat3> = q0.iter().map(|&q| quat_to_mat(q)).collect();
    let r = opts.focal_range.clamp(0.0, 1.0);
    // One search at `fs`: its matches, the focal length their loops close best at (2 % steps over
    // ±`span` steps, then 1 % steps with the best candidates chosen), and how well they agree.
    let pass = |fs: f64, span: i32| {
        let ks = Intrinsics { f: fs, ..*k };
        let found = search(q0, &ks, &todo);
        let index: Vec<usize> = found.iter().map(|(e, _)| *e).collect();
        let mut matches: Vec<PairMatch> = found.into_iter().map(|(_, m)| m).collect();
        let mut f = fs;
        if r > 0.0 {
            f = best_focal(
                &matches,
                &init,
                &ks,
                base,
                fs,
                1.02,
                (-span, span),
                4f64.to_radians(),
            )
            .unwrap_or(fs);
            let kf = Intrinsics { f, ..*k };
            let avg = average_rotations(&init, &measure(&matches, &kf), base, 1f64.to_radians());
            select_candidates(&mut matches, &avg.rotations, &kf);
            let kf = Intrinsics { f, ..kf };
            f = best_focal(
                &matches,
                &init,
                &kf,
                base,
                f,
                1.01,
                (-6, 6),
                1f64.to_radians(),
            )
            .unwrap_or(f);
        }
        let kf = Intrinsics { f, ..*k };
        let avg = average_rotations(&init, &measure(&matches, &kf), base, 1f64.to_radians());
        (
            agreeing_weight(&measure(&matches, &kf), &avg),
            f,
            index,
            matches,
        )
    };
    // The search and refinement are done at a focal length, and a wrong one (beyond ~5 %) both
    // weakens the peaks and biases the measured angles (the warp is right only near the overlap's
    // centre), so the loops close at a focal length between the searched one and the truth. Hence
    // searches at focal lengths 10 % apart over the range, the one whose pairs agree best kept,
    // then a search again at its estimate.
    let (index, mut matches, f) = if r > 0.0 {
        let j = ((1.0 + r).ln() / 1.1f64.ln()).round() as i32;
        let best = (-j..=j)
            .map(|s| pass(k.f * 1.1f64.powi(s), 5))
            .max_by(|a, b| a.0.total_cmp(&b.0))
            .map(|p| p.1)
            .unwrap_or(k.f);
        // Each search nearer the truth moves the estimate nearer it: again while it moves > 1.5 %.
        let (mut fs, mut p) = (best, pass(best, 3));
        for _ in 0..2 {
            if (p.1 / fs).ln().abs() < 0.015 {
                break;
            }
            fs = p.1;
            p = pass(fs, 3);
        }
        (p.2, p.3, p.1)
    } else {
        let (_, f, index, matches) = pass(k.f, 0);
        (index, matches, f)
    };
    let mut index = index;
    let kf = Intrinsics { f, ..*k };
    let avg = average_rotations(&init, &measure(&matches, &kf), base, 1f64.to_radians());
    let (sig, agree) = agreement(&matches, &avg, n);
    let placed: Vec<bool> = (0..n)
        .map(|i| i == base || consensus(sig[i], agree[i]))
        .collect();
    // Pass 2 (see above).
    let q1: Vec<Quat> = (0..n)
        .map(|i| {
            if placed[i] {
                mat_to_quat(avg.rotations[i])
            } else {
                q0[i]
            }
        })
        .collect();
    let slack = |i: usize| if placed[i] { 1f64.to_radians() } else { range };
    let todo: Vec<(usize, f64, f64)> = (0..pairs.len())
        .filter(|&e| !(placed[pairs[e][0]] && placed[pairs[e][1]]))
        .map(|e| (e, slack(pairs[e][0]) + slack(pairs[e][1]), 0.05))
        .collect();
    let init1: Vec<DMat3> = q1.iter().map(|&q| quat_to_mat(q)).collect();
    if !todo.is_empty() {
        for (e, m) in search(&q1, &kf, &todo) {
            match index.iter().position(|&x| x == e) {
                Some(j) => matches[j] = m,
                None => {
                    index.push(e);
                    matches.push(m);
                }
            }
        }
        let avg = average_rotations(&init1, &measure(&matches, &kf), base, 1f64.to_radians());
        select_candidates(&mut matches, &avg.rotations, &kf);
    }
    let meas = measure(&matches, &kf);
    let avg = average_rotations(&init1, &meas, base, 1f64.to_radians());
    // Placement (module doc, step 6).
    let tex_i: Vec<f64> = (0..n).map(|i| pyramids[i].texture[level]).collect();
    let mut tex = tex_i.clone();
    tex.sort_by(f64::total_cmp);
    let median_tex = tex[n / 2];
    let (sig, agree) = agreement(&matches, &avg, n);
    // How far the placed images moved from their start (with the base held): the initial error.
    let mut moves: Vec<f64> = (0..n)
        .filter(|&i| i != base && consensus(sig[i], agree[i]))
        .map(|i| crate::geometry::rotation::angle_of(avg.rotations[i] * init[i].transpose()))
        .collect();
    moves.sort_by(f64::total_cmp);
    let moved = moves.get(moves.len() / 2).copied().unwrap_or(0.0);
    // From a large initial error an image the search could not pin down would only pull its
    // neighbours in the fine alignment; from a small one the fine alignment can still place it
    // (the weakly textured sky views of a set).
    let large = moved > 5f64.to_radians();
    // Weak images agree with each other by chance (smooth sky): count the agreeing pairs with a
    // textured neighbour.
    let mut agree_textured = vec![0usize; n];
    for (p, &ok) in matches.iter().zip(&avg.inlier) {
        let [a, b] = p.pair;
        if ok && p.is_significant() {
            agree_textured[a] += (tex_i[b] >= 0.5 * median_tex) as usize;
            agree_textured[b] += (tex_i[a] >= 0.5 * median_tex) as usize;
        }
    }
    let jumped = |i: usize| {
        crate::geometry::rotation::angle_of(avg.rotations[i] * init[i].transpose())
            > 2.0 * moved + 2f64.to_radians()
    };
    let unplaced: Vec<Option<String>> = (0..n)
        .map(|i| {
            if i == base || !free[i] {
                return None;
            }
            let weak = tex_i[i] < 0.5 * median_tex;
            // A textured photo is judged by the residual check below (contradicting peaks alone
            // also happen to photos that belong, measured); a weak one by consensus.
            let enough = if weak {
                consensus(sig[i], agree[i])
            } else {
                sig[i] >= 1
            };
            if enough && !(weak && (jumped(i) || (large && agree_textured[i] == 0))) {
                return None;
            }
            if weak {
                return large.then(|| TOO_WEAK.to_string());
            }
            Some(if sig[i] == 0 {
                "no overlap matches a neighbour (no correlation peak above the noise)".to_string()
            } else {
                "its matches with the neighbours contradict each other (not part of the scene?)"
                    .to_string()
            })
        })
        .collect();
    // Re-average without the held-out images, so they cannot pull the others.
    let meas: Vec<Measurement> = meas
        .into_iter()
        .map(|m| {
            if unplaced[m.a].is_some() || unplaced[m.b].is_some() {
                Measurement { weight: 0.0, ..m }
            } else {
                m
            }
        })
        .collect();
    let avg2 = average_rotations(&init1, &meas, base, 1f64.to_radians());
    let mut unplaced = unplaced;
    let mut rotations: Vec<Quat> = (0..n)
        .map(|i| {
            if unplaced[i].is_some() || !usable(i) {
                q0[i]
            } else if agree[i] == 0 || jumped(i) || (large && agree_textured[i] == 0) {
                // No agreeing pair (weak texture), or a consensus of chance peaks that moved it
                // far more than the others: the best guess is where it started.
                q0[i]
            } else {
                mat_to_quat(avg2.rotations[i])
            }
        })
        .collect();
    // Resection (module doc, step 5): the base first (a wrong pair of the base can put every other
    // photo off by a common rotation; then the gauge is re-set), then every other photo, twice.
    let weak_only = |u: &Option<String>| u.as_deref() == Some(TOO_WEAK);
    let neighbours = |i: usize, unplaced: &[Option<String>]| -> Vec<usize> {
        pairs
            .iter()
            .filter_map(|&[a, b]| (a == i).then_some(b).or((b == i).then_some(a)))
            .filter(|&j| usable(j) && unplaced[j].is_none())
            .collect()
    };
    let check = level.saturating_sub(1);
    let kc = kf.at_level(check);
    let rot_start: Vec<DMat3> = rotations.iter().map(|&q| quat_to_mat(q)).collect();
    let unplaced_start = unplaced.clone();
    let mut held: Vec<usize> = Vec::new();
    for round in 0..3 {
        let mut rot: Vec<DMat3> = rot_start.clone();
        unplaced.clone_from(&unplaced_start);
        for &i in &held {
            unplaced[i] = Some(UNEXPLAINED.to_string());
        }
        if !held.is_empty() {
            // Re-averaged without the held photos, so they cannot pull their neighbours.
            let meas_h: Vec<Measurement> = meas
                .iter()
                .map(|m| {
                    if held.contains(&m.a) || held.contains(&m.b) {
                        Measurement { weight: 0.0, ..*m }
                    } else {
                        *m
                    }
                })
                .collect();
            let avg_h = average_rotations(&init1, &meas_h, base, 1f64.to_radians());
            for i in 0..n {
                if !held.contains(&i) && rot_start[i] != init[i] {
                    rot[i] = avg_h.rotations[i];
                }
            }
        }
        let slack = range + 2f64.to_radians();
        {
            let nb = neighbours(base, &unplaced);
            let (old, _) = joint_zncc(pyramids, base, rot[base], &nb, &rot, &kc, check, 1);
            // Every other photo may be off by up to twice the range relative to the base.
            let wide = 2.0 * range + 2f64.to_radians();
            if let Some((r0, s)) = resect(pyramids, base, &nb, &rot, &[rot[base]], &kf, wide) {
                if s > old + 0.02 {
                    let gauge = r0.transpose() * rot[base];
                    for (i, r) in rot.iter_mut().enumerate() {
                        if unplaced[i].is_none() || weak_only(&unplaced[i]) {
                            *r *= gauge;
                        }
                    }
                    rot[base] = init[base];
                }
            }
        }
        for _ in 0..2 {
            let todo: Vec<usize> = (0..n)
                .filter(|&i| {
                    i != base
                        && usable(i)
                        && (unplaced[i].is_none() || weak_only(&unplaced[i]) || held.contains(&i))
                })
                .collect();
            let one = |&i: &usize| {
                let nb = neighbours(i, &unplaced);
                let (old, _) = joint_zncc(pyramids, i, rot[i], &nb, &rot, &kc, check, 1);
                // From where the averaging put it and from where it started (the averaging can move a
                // photo of chance peaks further off).
                let start = init[i] * init[base].transpose() * rot[base];
                let starts = if crate::geometry::rotation::angle_of(start * rot[i].transpose())
                    > 2f64.to_radians()
                {
                    vec![rot[i], start]
                } else {
                    vec![rot[i]]
                };
                // A weakly textured photo's own rotation is no better than a guess: any finite score.
                // A textured one needs a clear gain: its pooled score can be dominated by the
                // horizon, an edge that matches as well shifted along itself (a view of a ridge,
                // measured, moved 8° off from 1° for a gain of 0.02–0.04; true corrections gain
                // 0.15 and more).
                let (floor, margin) = if weak_only(&unplaced[i]) {
                    (-1.0, 0.0)
                } else if tex_i[i] < 0.5 * median_tex {
                    (0.3, 0.0)
                } else {
                    (0.3, 0.05)
                };
                resect(pyramids, i, &nb, &rot, &starts, &kf, slack)
                    .filter(|(_, s)| *s > (old + margin).max(floor) || (old.is_nan() && *s > floor))
                    .map(|(r, s)| (i, r, s))
            };
            #[cfg(all(feature = "parallel", not(target_arch = "wasm32")))]
            let found: Vec<(usize, DMat3, f64)> = {
                use rayon::prelude::*;
                todo.par_iter().filter_map(one).collect()
            };
            #[cfg(not(all(feature = "parallel", not(target_arch = "wasm32"))))]
            let found: Vec<(usize, DMat3, f64)> = todo.iter().filter_map(one).collect();
            for (i, r, s) in found {
                rot[i] = r;
                // Chance peaks of plain sky reach a pooled ZNCC of ~0.25 (measured on Jordan Pond).
                if weak_only(&unplaced[i]) && s > 0.35 {
                    unplaced[i] = None;
                }
            }
        }
        for (q, r) in rotations.iter_mut().zip(&rot) {
            *q = mat_to_quat(*r);
        }
        // The held photos, resected against the others alone, are judged again.
        for &i in &held {
            unplaced[i] = None;
        }
        // The residual check: at the placed rotations, band-passed luminance of a photo that belongs
        // explains its neighbours' (normalised SSD `Σe² / (n (σ_a² + σ_b²))` well below 1); one
        // of another scene leaves them unexplained in every pair (≈ 1, or at least several times the
        // others' best), whatever its peaks said.
        let opts_t = TermOptions {
            intrinsics: false,
            ..Default::default()
        };
        let mut best_nssd = vec![f64::INFINITY; n];
        for &[a, b] in pairs {
            if !(usable(a) && usable(b)) || unplaced[a].is_some() || unplaced[b].is_some() {
                continue;
            }
            let (pa, pb) = (&pyramids[a], &pyramids[b]);
            let ps = accumulate_pair(
                &pa.levels[check],
                &pb.levels[check],
                rotations[a],
                rotations[b],
                &kf,
                check,
                &opts_t,
            );
            let var = pa.texture[check].powi(2) + pb.texture[check].powi(2);
            if ps.count() > 0 && var > 0.0 {
                let nssd = ps.sse() / (ps.count() as f64 * var);
                best_nssd[a] = best_nssd[a].min(nssd);
                best_nssd[b] = best_nssd[b].min(nssd);
            }
        }
        let mut finite: Vec<f64> = best_nssd
            .iter()
            .copied()
            .filter(|v| v.is_finite())
            .collect();
        finite.sort_by(f64::total_cmp);
        let median_nssd = finite.get(finite.len() / 2).copied().unwrap_or(0.0);
        let flagged: Vec<usize> = (0..n)
            .filter(|&i| {
                let weak = tex_i[i] < 0.5 * median_tex;
                i != base
                    && usable(i)
                    && unplaced[i].is_none()
                    && !weak
                    && unexplained(best_nssd[i], median_nssd)
            })
            .collect();
        // A photo of another scene, still in while its neighbours are resected, pulls them off too:
        // up to two rounds hold out every unexplained photo, re-average and resect the others
        // without them, resect the held ones against those, and judge them again.
        if round < 2 && !flagged.is_empty() {
            held = flagged;
            continue;
        }
        for i in flagged {
            unplaced[i] = Some(UNEXPLAINED.to_string());
            rotations[i] = q0[i];
        }
        break;
    }
    for &i in &held {
        rotations[i] = q0[i];
    }
    #[cfg(not(target_arch = "wasm32"))]
    let wall_s = t0.elapsed().as_secs_f64();
    #[cfg(target_arch = "wasm32")]
    let wall_s = 0.0;
    CoarseReport {
        rotations,
        focal: f,
        unplaced,
        pairs_searched: matches.len(),
        pairs_significant: matches.iter().filter(|p| p.is_significant()).count(),
        pairs_consistent: matches
            .iter()
            .zip(&avg.inlier)
            .filter(|(p, &ok)| ok && p.is_significant())
            .count(),
        wall_s,
        revisited: Revisit::default(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::rotation::axis_angle;
    use crate::synth::Rng;

    fn random_rotations(n: usize, seed: u64) -> Vec<DMat3> {
        let mut rng = Rng::new(seed);
        (0..n)
            .map(|_| axis_angle(rng.unit_vector(), 3.0 * rng.uniform()))
            .collect()
    }

    /// A ring with chords: every image paired with the next two.
    fn ring_measurements(truth: &[DMat3]) -> Vec<Measurement> {
        let n = truth.len();
        (0..n)
            .flat_map(|i| [(i, (i + 1) % n), (i, (i + 2) % n)])
            .map(|(a, b)| Measurement {
                a,
                b,
                relative: truth[b] * truth[a].transpose(),
                weight: 1.0,
            })
            .collect()
    }

    fn max_err_deg(est: &[DMat3], truth: &[DMat3]) -> f64 {
        est.iter()
            .zip(truth)
            .map(|(e, t)| crate::geometry::rotation::angle_of(e.transpose() * *t).to_degrees())
            .fold(0.0, f64::max)
    }

    /// `truth` with every rotation but the base's (the gauge) turned by `angle` radians about a
    /// random axis.
    fn perturbed(truth: &[DMat3], rng: &mut Rng, angle: f64) -> Vec<DMat3> {
        truth
            .iter()
            .enumerate()
            .map(|(i, t)| {
                if i == 0 {
                    *t
                } else {
                    axis_angle(rng.unit_vector(), angle) * *t
                }
            })
            .collect()
    }

    #[test]
    fn exact_relative_rotations_give_the_exact_absolute_ones() {
        let truth = random_rotations(10, 1);
        let meas = ring_measurements(&truth);
        // Start 20° off everywhere but at the base (the gauge).
        let mut rng = Rng::new(9);
        let init = perturbed(&truth, &mut rng, 0.35);
        let avg = average_rotations(&init, &meas, 0, 0.01);
        assert!(max_err_deg(&avg.rotations, &truth) < 1e-7);
        assert!(avg.inlier.iter().all(|&b| b));
        assert_eq!(avg.rotations[0], truth[0]);
    }

    #[test]
    fn one_corrupted_pair_is_rejected() {
        let truth = random_rotations(10, 2);
        let mut meas = ring_measurements(&truth);
        // Noise of 0.05° on every measurement, and one pair 15° wrong.
        let mut rng = Rng::new(3);
        for m in &mut meas {
            m.relative = axis_angle(rng.unit_vector(), 0.05f64.to_radians()) * m.relative;
        }
        meas[5].relative = axis_angle(DVec3::new(0.3, 1.0, -0.2), 0.26) * meas[5].relative;
        meas[5].weight = 2.0;
        let avg = average_rotations(&truth, &meas, 0, 0.5f64.to_radians());
        assert!(!avg.inlier[5]);
        assert_eq!(avg.inlier.iter().filter(|&&b| !b).count(), 1);
        assert!(max_err_deg(&avg.rotations, &truth) < 0.1);
    }

    #[test]
    fn a_quarter_of_outliers_from_a_10_degree_start() {
        let truth = random_rotations(28, 5);
        let n = truth.len();
        let mut rng = Rng::new(11);
        let mut meas: Vec<Measurement> = (0..n)
            .flat_map(|i| [(i, (i + 1) % n), (i, (i + 3) % n), (i, (i + 7) % n)])
            .map(|(a, b)| Measurement {
                a,
                b,
                relative: axis_angle(rng.unit_vector(), 0.1f64.to_radians())
                    * truth[b]
                    * truth[a].transpose(),
                weight: 0.5 + 0.4 * rng.uniform(),
            })
            .collect();
        let mut bad = vec![false; meas.len()];
        for (i, m) in meas.iter_mut().enumerate() {
            if i % 4 == 1 {
                m.relative = axis_angle(
                    rng.unit_vector(),
                    (10.0 + 20.0 * rng.uniform()).to_radians(),
                ) * m.relative;
                m.weight = 0.9;
                bad[i] = true;
            }
        }
        let init = perturbed(&truth, &mut rng, 0.17);
        let avg = average_rotations(&init, &meas, 0, 0.5f64.to_radians());
        let err = max_err_deg(&avg.rotations, &truth);
        let wrong = avg
            .inlier
            .iter()
            .zip(&bad)
            .filter(|(i, b)| **i == **b)
            .count();
        assert!(wrong <= 1, "misclassified {wrong}");
        assert!(err < 0.5, "{err}");
    }

    #[test]
    fn log_and_exp_are_inverse() {
        let phi = DVec3::new(0.3, -1.2, 0.5);
        assert!((log_so3(exp_so3(phi)) - phi).length() < 1e-12);
        assert!(log_so3(DMat3::IDENTITY).length() < 1e-15);
    }

    #[test]
    fn wahba_fit_recovers_a_rotation_from_its_correspondences() {
        let k = Intrinsics::centred(300.0, 320, 240);
        let m = axis_angle(DVec3::new(0.1, 1.0, 0.05), 0.3);
        let corr = correspondences(m, &k, 320, 240);
        assert!(corr.len() > 10);
        let fit = fit_relative(&corr, &k, DMat3::IDENTITY);
        assert!(crate::geometry::rotation::angle_of(fit.transpose() * m) < 1e-9);
    }

    #[test]
    fn resection_recovers_a_photo_8_degrees_off_from_its_neighbours() {
        use crate::graph::grid::Grid;
        use crate::imaging::pyramid::BandPass;
        use crate::synth::{synth_set, ProceduralScene, SynthOptions};
        let opts = SynthOptions {
            width: 320,
            height: 240,
            hfov_deg: 60.0,
            ..Default::default()
        };
        let grid = Grid::parse("0:12").unwrap();
        let set = synth_set(&ProceduralScene { seed: 4 }, &grid, &opts).unwrap();
        let pyr: Vec<Pyramid> = set
            .images
            .iter()
            .map(|im| Pyramid::build(&im.luminance(), 4, BandPass::default()))
            .collect();
        let truth: Vec<DMat3> = set.truth.images.iter().map(|e| quat_to_mat(e.q)).collect();
        let k = set.truth.intrinsics;
        let mut rot = truth.clone();
        rot[5] = axis_angle(DVec3::new(0.3, -1.0, 0.4).normalize(), 8f64.to_radians()) * truth[5];
        let (at_truth, _) = joint_zncc(&pyr, 5, truth[5], &[4, 6], &rot, &k.at_level(2), 2, 1);
        let (at_start, _) = joint_zncc(&pyr, 5, rot[5], &[4, 6], &rot, &k.at_level(2), 2, 1);
        assert!(at_truth > 0.9 && at_start < 0.5, "{at_truth} {at_start}");
        let (r, s) = resect(&pyr, 5, &[4, 6], &rot, &[rot[5]], &k, 10f64.to_radians()).unwrap();
        let err = crate::geometry::rotation::angle_of(r * truth[5].transpose()).to_degrees();
        assert!(err < 0.1, "{err}°");
        assert!(s > 0.9, "{s}");
    }
}
