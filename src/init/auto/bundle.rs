//! Ray bundle adjustment: all rotations, the shared focal length and optionally a focal length per
//! photo, from the inlier matches, by Levenberg–Marquardt with a Huber loss.
//!
//! The residual of a match between photos a and b is the difference of its two WORLD rays,
//! `e = f (C_a n_a − C_b n_b)`, with `C = Rᵀ` (camera → world), `n` the unit camera ray and `f`
//! the shared focal length, times the local pixel density `1/(cos θ_a cos θ_b)`, so `e` is in
//! pixels. This is OpenCV's `BundleAdjusterRay` objective (symmetric in a and b, no projection, so
//! no trouble with rays far off a photo's axis, a zenith shot) except for the scale: with a fixed
//! one, a chain of photos that closes no loop can shrink its cost by growing f (all rays drawn
//! towards the axes), which a narrow lens then does without bound; with f alone, by shrinking f.
//!
//! Unknowns: a rotation increment `δ` per photo (`C ← Exp(δ) C`, a rotation about the world axis
//! `δ`), except the gauge photo; `ln f`; and with per-photo focal lengths an offset `d_i` of
//! `ln f_i = ln f + d_i` each, held to 0 by a prior of `prior_sigma` (so only a photo that clearly
//! needs another focal length gets one, and the gauge of `f` vs the offsets is fixed). The normal
//! equations are dense (≤ 4 unknowns a photo: a few hundred at most), solved by Cholesky.

use glam::{DMat3, DVec2, DVec3};

use crate::geometry::Lens;

use super::geometry::exp_so3;

/// One inlier match in centred full-resolution pixels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Obs {
    pub a: usize,
    pub b: usize,
    pub pa: [f64; 2],
    pub pb: [f64; 2],
}

/// Settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BundleOptions {
    pub iterations: usize,
    /// Huber threshold in (full-resolution) pixels.
    pub huber_px: f64,
    pub refine_focal: bool,
    /// Refine the shared lens term κ of [`ray_k`](super::geometry::ray_k).
    pub refine_kappa: bool,
    pub per_photo_focal: bool,
    /// Standard deviation of the prior on each per-photo `ln f` offset.
    pub prior_sigma: f64,
}

/// Which photos' focal offsets are free with `per_photo_focal` (None: all).
pub type OffsetMask<'a> = Option<&'a [bool]>;

impl Default for BundleOptions {
    fn default() -> Self {
        Self {
            iterations: 30,
            huber_px: 2.0,
            refine_focal: true,
            refine_kappa: true,
            per_photo_focal: false,
            prior_sigma: 0.05,
        }
    }
}

/// The state the adjustment moves.
#[derive(Clone, Debug, PartialEq)]
pub struct State {
    /// World → camera rotations.
    pub rotations: Vec<DMat3>,
    /// Shared focal length (full-resolution pixels).
    pub f: f64,
    /// Per photo `ln f_i − ln f`.
    pub dlog_f: Vec<f64>,
    /// Shared lens term (see [`ray_k`](super::geometry::ray_k)).
    pub kappa: f64,
    /// The lens's projection (see [`ray_lens`](super::geometry::ray_lens)).
    pub lens: Lens,
}

impl State {
    pub fn focal_of(&self, i: usize) -> f64 {
        self.f * self.dlog_f.get(i).copied().unwrap_or(0.0).exp()
    }
}

/// Summary of a run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BundleReport {
    pub iterations: usize,
    pub cost_start: f64,
    pub cost_end: f64,
    /// RMS of the residual over all matches (pixels).
    pub rms_px: f64,
}

/// Unit camera ray of centred pixel `p` at focal `f` and lens term `kappa`, and its
/// derivatives by `ln f` and by `kappa`.
/// Through a fisheye the ray is `lens.to_ray(n_u)`, a unit vector, whose derivatives are its
/// Jacobian times those of `n_u` (zero beyond the reach, where the ray is held at the reach).
#[inline]
fn ray_derivs(lens: Lens, p: [f64; 2], f: f64, kappa: f64) -> (DVec3, DVec3, DVec3) {
    let (nx, ny) = (p[0] / f, p[1] / f);
    let r2 = nx * nx + ny * ny;
    let s = 1.0 + kappa * r2;
    if !lens.is_rectilinear() {
        let g = 1.0 + 3.0 * kappa * r2;
        let nu = DVec2::new(nx * s, ny * s);
        return match lens.to_ray_jacobian(nu) {
            Some((n, j)) => (
                n,
                -(j[0] * nx + j[1] * ny) * g,
                j[0] * (nx * r2) + j[1] * (ny * r2),
            ),
            None => (lens.to_ray_clamped(nu), DVec3::ZERO, DVec3::ZERO),
        };
    }
    let a = DVec3::new(nx * s, ny * s, 1.0);
    let len = a.length();
    let n = a / len;
    let g = 1.0 + 3.0 * kappa * r2;
    let da_f = DVec3::new(-nx * g, -ny * g, 0.0);
    let da_k = DVec3::new(nx * r2, ny * r2, 0.0);
    let dn_f = (da_f - n * n.dot(da_f)) / len;
    let dn_k = (da_k - n * n.dot(da_k)) / len;
    (n, dn_f, dn_k)
}

/// Pixels per radian of ray angle near a match, relative to `f`: `1/(cos θ_a cos θ_b)` of the
/// rays' angles off their axes (`f / cos² θ` radially). Without it the chord residual either
/// rewards a growing f (fixed scale: rays of an open chain drawn together) or a shrinking one
/// (scale f: rays crowding at 90° off axis).
/// Through a fisheye: `√(L′(θ_a) L′(θ_b))` (the rectilinear `L′ = 1/cos² θ` gives the above).
#[inline]
fn density(lens: Lens, na: DVec3, nb: DVec3) -> f64 {
    if lens.is_rectilinear() {
        return 1.0 / (na.z * nb.z).max(1e-3);
    }
    let d = |n: DVec3| {
        lens.radius_derivative(n.z.clamp(-1.0, 1.0).acos())
            .max(1e-3)
    };
    (d(na) * d(nb)).sqrt()
}

/// Residual (pixels, at focal length `scale` times the photos' own focal factors) of each match
/// at `s`.
pub fn residuals(s: &State, obs: &[Obs], scale: f64) -> Vec<f64> {
    obs.iter()
        .map(|o| {
            let (na, _, _) = ray_derivs(s.lens, o.pa, s.focal_of(o.a), s.kappa);
            let (nb, _, _) = ray_derivs(s.lens, o.pb, s.focal_of(o.b), s.kappa);
            let wa = s.rotations[o.a].transpose() * na;
            let wb = s.rotations[o.b].transpose() * nb;
            let fab = (s.focal_of(o.a) * s.focal_of(o.b)).sqrt() / s.f;
            (wa - wb).length() * scale * fab * density(s.lens, na, nb)
        })
        .collect()
}

/// Weight of the prior holding κ near 0 where the matches say nothing about it (a single pair,
/// a narrow lens): a standard deviation of 0.1 against pixel residuals.
const KAPPA_PRIOR: f64 = 100.0;

fn huber_cost(r: &[f64], k: f64) -> f64 {
    r.iter()
        .map(|&e| {
            if e <= k {
                0.5 * e * e
            } else {
                k * (e - 0.5 * k)
            }
        })
        .sum()
}

/// Parameter layout: rotation blocks for the free photos, then ln f, then the offsets.
struct Layout {
    rot: Vec<Option<usize>>,
    lnf: Option<usize>,
    kappa: Option<usize>,
    off: Vec<Option<usize>>,
    n: usize,
}

fn layout(
    n_img: usize,
    active: &[bool],
    base: usize,
    opt: &BundleOptions,
    mask: OffsetMask,
) -> Layout {
    let mut k = 0;
    let rot = (0..n_img)
        .map(|i| {
            (active[i] && i != base).then(|| {
                k += 3;
                k - 3
            })
        })
        .collect();
    let lnf = opt.refine_focal.then(|| {
        k += 1;
        k - 1
    });
    let kappa = opt.refine_kappa.then(|| {
        k += 1;
        k - 1
    });
    let off = (0..n_img)
        .map(|i| {
            let free = mask.is_none_or(|m| m.get(i).copied().unwrap_or(false));
            (opt.per_photo_focal && opt.refine_focal && active[i] && free).then(|| {
                k += 1;
                k - 1
            })
        })
        .collect();
    Layout {
        rot,
        lnf,
        kappa,
        off,
        n: k,
    }
}

/// Runs the adjustment on `obs` from `s`; photos not `active` (and `base`) are held.
pub fn adjust(
    s: &mut State,
    obs: &[Obs],
    active: &[bool],
    base: usize,
    opt: &BundleOptions,
) -> BundleReport {
    adjust_masked(s, obs, active, base, opt, None)
}

/// [`adjust`] with only the focal offsets of `mask` free.
pub fn adjust_masked(
    s: &mut State,
    obs: &[Obs],
    active: &[bool],
    base: usize,
    opt: &BundleOptions,
    mask: OffsetMask,
) -> BundleReport {
    let n_img = s.rotations.len();
    if s.dlog_f.len() != n_img {
        s.dlog_f = vec![0.0; n_img];
    }
    let lay = layout(n_img, active, base, opt, mask);
    let prior_w = 1.0 / (opt.prior_sigma * opt.prior_sigma).max(1e-12);
    let cost_of = |st: &State| {
        let mut c = huber_cost(&residuals(st, obs, st.f), opt.huber_px);
        if opt.per_photo_focal {
            // The prior is on the offsets in ln f, weighted like one match's squared pixel error
            // per prior standard deviation (scaled by the number of matches of the photo is not
            // needed: it only has to hold the gauge and a photo without evidence).
            c += 0.5 * prior_w * st.dlog_f.iter().map(|d| d * d).sum::<f64>();
        }
        if opt.refine_kappa {
            c += 0.5 * KAPPA_PRIOR * st.kappa * st.kappa;
        }
        c
    };
    let mut cost = cost_of(s);
    let cost_start = cost;
    let mut lambda = 1e-4;
    let mut it = 0;
    if lay.n == 0 || obs.is_empty() {
        let r = residuals(s, obs, s.f);
        return BundleReport {
            iterations: 0,
            cost_start,
            cost_end: cost,
            rms_px: rms(&r),
        };
    }
    while it < opt.iterations {
        it += 1;
        let m = lay.n;
        let mut h = vec![0.0f64; m * m];
        let mut g = vec![0.0f64; m];
        for o in obs {
            let fa = s.focal_of(o.a);
            let fb = s.focal_of(o.b);
            let (na, dna, dka) = ray_derivs(s.lens, o.pa, fa, s.kappa);
            let (nb, dnb, dkb) = ray_derivs(s.lens, o.pb, fb, s.kappa);
            let ca = s.rotations[o.a].transpose();
            let cb = s.rotations[o.b].transpose();
            let wa = ca * na;
            let wb = cb * nb;
            // The density factor is held within a step (its derivative is left out of J).
            let scale = (fa * fb).sqrt() * density(s.lens, na, nb);
            let e = (wa - wb) * scale;
            let el = e.length();
            let w = if el <= opt.huber_px {
                1.0
            } else {
                opt.huber_px / el
            };
            let mut cols: [(usize, DVec3); 10] = [(usize::MAX, DVec3::ZERO); 10];
            let mut nc = 0;
            let axes = [DVec3::X, DVec3::Y, DVec3::Z];
            if let Some(k) = lay.rot[o.a] {
                for (d, ax) in axes.iter().enumerate() {
                    cols[nc] = (k + d, ax.cross(wa) * scale);
                    nc += 1;
                }
            }
            if let Some(k) = lay.rot[o.b] {
                for (d, ax) in axes.iter().enumerate() {
                    cols[nc] = (k + d, -ax.cross(wb) * scale);
                    nc += 1;
                }
            }
            let ja = ca * dna * scale;
            let jb = -(cb * dnb) * scale;
            if let Some(k) = lay.lnf {
                // The residual is in pixels at the current f, so f also scales it.
                cols[nc] = (k, ja + jb + e);
                nc += 1;
            }
            if let Some(k) = lay.kappa {
                cols[nc] = (k, (ca * dka - cb * dkb) * scale);
                nc += 1;
            }
            if let Some(k) = lay.off[o.a] {
                cols[nc] = (k, ja);
                nc += 1;
            }
            if let Some(k) = lay.off[o.b] {
                cols[nc] = (k, jb);
                nc += 1;
            }
            for x in 0..nc {
                let (ix, cx) = cols[x];
                g[ix] += w * cx.dot(e);
                for &(iy, cy) in &cols[..nc] {
                    h[ix * m + iy] += w * cx.dot(cy);
                }
            }
        }
        if opt.per_photo_focal {
            for (i, k) in lay.off.iter().enumerate() {
                if let Some(k) = *k {
                    h[k * m + k] += prior_w;
                    g[k] += prior_w * s.dlog_f[i];
                }
            }
        }
        if let Some(k) = lay.kappa {
            h[k * m + k] += KAPPA_PRIOR;
            g[k] += KAPPA_PRIOR * s.kappa;
        }
        // LM: try steps with growing damping until the cost drops.
        let mut improved = false;
        for _ in 0..10 {
            let mut a = h.clone();
            for d in 0..m {
                a[d * m + d] += lambda * (h[d * m + d] + 1e-9);
            }
            let Some(step) = cholesky_solve(&a, &g, m) else {
                lambda *= 10.0;
                continue;
            };
            let mut trial = s.clone();
            apply_step(&mut trial, &lay, &step);
            let c = cost_of(&trial);
            if c.is_finite() && c < cost {
                let rel = (cost - c) / cost.max(1e-300);
                *s = trial;
                cost = c;
                lambda = (lambda * 0.3).max(1e-9);
                improved = true;
                if rel < 1e-6 {
                    it = opt.iterations;
                }
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    let r = residuals(s, obs, s.f);
    BundleReport {
        iterations: it.min(opt.iterations),
        cost_start,
        cost_end: cost,
        rms_px: rms(&r),
    }
}

fn rms(r: &[f64]) -> f64 {
    if r.is_empty() {
        0.0
    } else {
        (r.iter().map(|e| e * e).sum::<f64>() / r.len() as f64).sqrt()
    }
}

fn apply_step(s: &mut State, lay: &Layout, step: &[f64]) {
    // The step solves H δ = g with g = Jᵀe, so the update is −δ.
    for (i, k) in lay.rot.iter().enumerate() {
        if let Some(k) = *k {
            let d = -DVec3::new(step[k], step[k + 1], step[k + 2]);
            let c = exp_so3(d) * s.rotations[i].transpose();
            s.rotations[i] = super::geometry::orthonormalise(c.transpose());
        }
    }
    if let Some(k) = lay.lnf {
        s.f *= (-step[k]).exp();
    }
    if let Some(k) = lay.kappa {
        s.kappa -= step[k];
    }
    for (i, k) in lay.off.iter().enumerate() {
        if let Some(k) = *k {
            s.dlog_f[i] -= step[k];
        }
    }
}

/// Solves `A x = b` for symmetric positive definite `A` (m×m, row-major); None if not SPD.
fn cholesky_solve(a: &[f64], b: &[f64], m: usize) -> Option<Vec<f64>> {
    let mut l = vec![0.0f64; m * m];
    for i in 0..m {
        for j in 0..=i {
            let mut s = a[i * m + j];
            for k in 0..j {
                s -= l[i * m + k] * l[j * m + k];
            }
            if i == j {
                if s <= 0.0 || !s.is_finite() {
                    return None;
                }
                l[i * m + i] = s.sqrt();
            } else {
                l[i * m + j] = s / l[j * m + j];
            }
        }
    }
    let mut y = vec![0.0f64; m];
    for i in 0..m {
        let mut s = b[i];
        for k in 0..i {
            s -= l[i * m + k] * y[k];
        }
        y[i] = s / l[i * m + i];
    }
    let mut x = vec![0.0f64; m];
    for i in (0..m).rev() {
        let mut s = y[i];
        for k in i + 1..m {
            s -= l[k * m + i] * x[k];
        }
        x[i] = s / l[i * m + i];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::rotation::angle_of;
    use crate::init::auto::geometry::ray;

    /// Matches between photos of a 360° row at focal `f`, projected exactly.
    fn ring(n: usize, f: f64, zoom: &[(usize, f64)]) -> (Vec<DMat3>, Vec<Obs>, Vec<f64>) {
        let fi: Vec<f64> = (0..n)
            .map(|i| zoom.iter().find(|z| z.0 == i).map_or(f, |z| f * z.1))
            .collect();
        let rots: Vec<DMat3> = (0..n)
            .map(|i| {
                let yaw = i as f64 * std::f64::consts::TAU / n as f64;
                exp_so3(DVec3::new(
                    0.02 * (i % 3) as f64,
                    yaw,
                    0.01 * (i % 2) as f64,
                ))
                .transpose()
            })
            .collect();
        let mut obs = Vec::new();
        for a in 0..n {
            let b = (a + 1) % n;
            for y in -3..=3 {
                for x in 0..8 {
                    let pa = [100.0 + x as f64 * 25.0, y as f64 * 60.0];
                    let w = rots[a].transpose() * ray(pa[0], pa[1], fi[a]);
                    let c = rots[b] * w;
                    if c.z <= 0.0 {
                        continue;
                    }
                    let pb = [fi[b] * c.x / c.z, fi[b] * c.y / c.z];
                    if pb[0].abs() < 320.0 && pb[1].abs() < 240.0 {
                        obs.push(Obs {
                            a: a.min(b),
                            b: a.max(b),
                            pa: if a < b { pa } else { pb },
                            pb: if a < b { pb } else { pa },
                        });
                    }
                }
            }
        }
        (rots, obs, fi)
    }

    #[test]
    fn recovers_rotations_and_focal_of_a_ring_from_a_wrong_focal() {
        let f = 554.0;
        let (truth, obs, _) = ring(12, f, &[]);
        let mut s = State {
            rotations: truth
                .iter()
                .enumerate()
                .map(|(i, r)| exp_so3(DVec3::new(0.0, 0.01 * i as f64, 0.0)) * *r)
                .collect(),
            f: f * 1.08,
            dlog_f: vec![0.0; 12],
            kappa: 0.0,
            lens: Lens::Rectilinear,
        };
        let rep = adjust(&mut s, &obs, &[true; 12], 0, &BundleOptions::default());
        assert!(rep.rms_px < 1e-6, "{rep:?}");
        assert!((s.f / f - 1.0).abs() < 1e-8, "{}", s.f);
        for i in 0..12 {
            let rel_t = truth[i] * truth[0].transpose();
            let rel_e = s.rotations[i] * s.rotations[0].transpose();
            assert!(angle_of(rel_t.transpose() * rel_e) < 1e-8);
        }
    }

    #[test]
    fn per_photo_focal_finds_the_zoomed_photo() {
        let f = 554.0;
        let (truth, obs, _) = ring(12, f, &[(5, 1.15)]);
        let mut s = State {
            rotations: truth.clone(),
            f,
            dlog_f: vec![0.0; 12],
            kappa: 0.0,
            lens: Lens::Rectilinear,
        };
        let opt = BundleOptions {
            per_photo_focal: true,
            prior_sigma: 0.5,
            ..Default::default()
        };
        adjust(&mut s, &obs, &[true; 12], 0, &opt);
        assert!(
            (s.focal_of(5) / (f * 1.15) - 1.0).abs() < 2e-3,
            "{}",
            s.focal_of(5)
        );
        assert!((s.focal_of(0) / f - 1.0).abs() < 2e-3, "{}", s.focal_of(0));
    }
}
