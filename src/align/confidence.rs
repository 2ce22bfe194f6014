//! How firmly the photos are held at the solution: each photo's rotation σ and the focal length's
//! σ from the Gauss–Newton Hessian of the last evaluation (the gauge fixed by holding the base
//! photo), scaled by the residual variance per term and by the residuals' correlation area —
//! neighbouring band-passed residuals are not independent, so a naive `σ² (JᵀJ)⁻¹` would be too
//! confident by about the number of pixels over which they stay correlated.
//!
//! **How firmly the focal length holds the set's shape.** On a partial pan through a long lens the
//! overlaps barely tell the focal length: a longer one with every turn between the photos a little
//! shorter fits them nearly as well (the overlaps differ only by second-order terms), and the ends
//! of the pan turn against each other by the focal length's error times the pan's width. What
//! limits f there is not the noise the σ above measures but the matching's own floor (resampling,
//! band-pass filtering, the lens model: [`MATCH_FLOOR_PX`] of displacement, alike across an
//! overlap). How many pixels a relative change of f still moves once the rotations follow it is
//! `√ρ · r_rms`, with `ρ = 1 / (H_ff (H⁻¹)_ff)` the share of f's curvature the rotations leave
//! (1: nothing trades with f; the long-lens pan of issue 33 ~0.01) and
//! `r_rms` the RMS distance of a photo's pixels from its centre. So the focal length is known to
//! about `MATCH_FLOOR_PX / (√ρ r_rms)` ([`Confidence::focal_floor_sigma_px`]), and
//! [`Confidence::focal_spread_deg`] is how far that turns the photos against each other: the
//! rotations' regression on f (`Cov(θ, f) / Var f`, a column of `H⁻¹`) times it.

use super::evaluate::photo_intrinsics;
use super::*;
use crate::geometry::linalg::Cholesky;
use crate::imaging::image::GradPlane;

/// Above this many unknowns the covariance is not computed (a dense factorisation of the
/// Hessian: ~0.3 s at 1500 unknowns, 500 photos).
const MAX_DIM: usize = 1500;

/// The displacement (pixels of the finest level) to which the dense matching of one overlap is
/// trusted whatever its pixel count: on the long-lens pans of `bench/longlens.py` (10 seeds) the
/// focal length found is off by about this (median 0.14 %, 0.08–0.38 %) over the pixels a relative
/// change of f moves once the rotations follow it (~25 px there; module docs).
pub const MATCH_FLOOR_PX: f64 = 0.035;

/// Lags (pixels of the finest level) over which the residuals' autocorrelation is summed.
const LAG: i64 = 5;

/// The confidence figures of an alignment.
#[derive(Clone, Debug, PartialEq)]
pub struct Confidence {
    /// Per photo, the RMS rotation error in degrees the curvature allows (`None` for the base
    /// photo, which is the gauge, and for photos held fixed).
    pub rotation_sigma_deg: Vec<Option<f64>>,
    /// σ of the shared focal length, pixels, when it is refined.
    pub focal_sigma_px: Option<f64>,
    /// σ of the focal length with each overlap counted as one measurement (module docs), pixels.
    pub focal_floor_sigma_px: Option<f64>,
    /// The largest angle (degrees) by which a focal length off by [`Self::focal_floor_sigma_px`]
    /// turns two photos against each other once the rotations follow it (module docs).
    pub focal_spread_deg: Option<f64>,
    /// The residuals' correlation area (pixels) the variances are scaled by.
    pub correlation_area: f64,
}

impl Aligner {
    /// The confidence at the current cameras (after [`Aligner::step`] reported `done`: at the
    /// solution), or `None` before an evaluation or for more than 500 photos.
    pub fn confidence(&self) -> Option<Confidence> {
        let e = self.eval.as_ref()?;
        let imask = if self.opts.intrinsics != IntrinsicsMode::Fixed {
            self.intrinsics_mask()
        } else {
            [false; 5]
        };
        let zoom_free: Vec<bool> = if self.zoom_refined() {
            self.free.clone()
        } else {
            Vec::new()
        };
        let layout = Layout::with_zoom(&self.free, imask, &zoom_free);
        if layout.dim == 0 || layout.dim > MAX_DIM || e.count == 0 {
            return None;
        }
        let focals = Focals {
            f: self.k.f,
            zoom: &self.zoom,
        };
        let ne = NormalEquations::assemble_with(layout.clone(), &self.pairs, &e.pairs, &focals);
        let dense = ne.to_dense(0.0);
        let h_ff = layout.int_var[0].map(|v| dense[v][v]);
        let chol = Cholesky::new(dense).ok()?;
        let area = self.correlation_area();
        let s2 = e.objective() * area;
        let variance = |v: usize| {
            let mut unit = vec![0.0; layout.dim];
            unit[v] = 1.0;
            chol.solve(&unit)[v].max(0.0)
        };
        let rotation_sigma_deg = layout
            .rot_var
            .iter()
            .map(|v| {
                v.map(|v| {
                    let trace: f64 = (0..3).map(|k| variance(v + k)).sum();
                    // θ is half the rotation angle (R ← R (I + 2[θ]×)).
                    (2.0 * (s2 * trace).sqrt()).to_degrees()
                })
            })
            .collect();
        let focal_sigma_px = layout.int_var[0].map(|v| (s2 * variance(v)).sqrt());
        let (w, h) = self.sizes[0];
        let r_rms = ((w * w + h * h) as f64 / 12.0).sqrt();
        let (focal_floor_sigma_px, focal_spread_deg) = match (layout.int_var[0], h_ff) {
            (Some(v), Some(h_ff)) if h_ff > 0.0 && variance(v) > 0.0 => {
                let rho = (1.0 / (h_ff * variance(v))).min(1.0);
                let floor = self.k.f * MATCH_FLOOR_PX / (rho.sqrt() * r_rms);
                (Some(floor), Some(focal_spread(&layout, &chol, v, floor)))
            }
            _ => (None, None),
        };
        Some(Confidence {
            rotation_sigma_deg,
            focal_sigma_px,
            focal_floor_sigma_px,
            focal_spread_deg,
            correlation_area: area,
        })
    }

    /// The residuals' correlation area on the finest level evaluated: `Σ ρ(dx, dy)` over lags up
    /// to [`LAG`] pixels, from bands of rows of up to 16 pair directions (at least 1).
    fn correlation_area(&self) -> f64 {
        let level = self.level();
        let n_dirs = 2 * self.pairs.len();
        let every = (n_dirs / 16).max(1);
        let (mut num, mut den) = (vec![0.0f64; ((2 * LAG + 1) * (LAG + 1)) as usize], 0.0f64);
        for d in (0..n_dirs).step_by(every) {
            let [a, b] = self.pairs[d / 2];
            let (s, t) = if d % 2 == 0 { (a, b) } else { (b, a) };
            let (src, dst) = (
                &self.pyramids[s].levels[level],
                &self.pyramids[t].levels[level],
            );
            let ks = photo_intrinsics(&self.k, &self.zoom, &self.sizes, s);
            let kt = photo_intrinsics(&self.k, &self.zoom, &self.sizes, t);
            let (w, h) = (src.width as i64, src.height as i64);
            let r = band_residuals(src, dst, self.q[s], self.q[t], &ks, &kt, level);
            let at = |u: i64, v: i64| -> Option<f64> {
                (u >= 0 && v >= 0 && u < w && v < h)
                    .then(|| r[(v * w + u) as usize])
                    .flatten()
                    .map(|x| x as f64)
            };
            // Three bands of 12 rows (¼, ½, ¾ of the height).
            for band in 1..4 {
                let v0 = h * band / 4;
                for v in v0..(v0 + 12).min(h) {
                    for u in 0..w {
                        let Some(x) = at(u, v) else { continue };
                        den += x * x;
                        for dy in 0..=LAG {
                            for dx in -LAG..=LAG {
                                if let Some(y) = at(u + dx, v + dy) {
                                    num[(dy * (2 * LAG + 1) + dx + LAG) as usize] += x * y;
                                }
                            }
                        }
                    }
                }
            }
        }
        if den <= 0.0 {
            return 1.0;
        }
        // ρ(dx, dy) = ρ(−dx, −dy): the half-plane dy > 0 (and dx > 0 at dy = 0) counts twice.
        let mut area = 0.0;
        for dy in 0..=LAG {
            for dx in -LAG..=LAG {
                let rho = num[(dy * (2 * LAG + 1) + dx + LAG) as usize] / den;
                area += match (dy, dx) {
                    (0, 0) => rho,
                    (0, x) if x < 0 => 0.0,
                    _ => 2.0 * rho,
                };
            }
        }
        area.max(1.0)
    }
}

/// The largest angle, degrees, between the turns of two photos (the held ones turn by nothing)
/// when the focal length moves by `df` px and the rotations follow it along their regression on
/// f: `δθ = (H⁻¹ e_f / (H⁻¹)_ff) df`, tangent increments (a turn of 2|θ|).
fn focal_spread(layout: &Layout, chol: &Cholesky, v: usize, df: f64) -> f64 {
    let mut unit = vec![0.0; layout.dim];
    unit[v] = 1.0;
    let col = chol.solve(&unit);
    if col[v].is_nan() || col[v] <= 0.0 {
        return 0.0;
    }
    let turns: Vec<DVec3> = std::iter::once(DVec3::ZERO)
        .chain(
            layout
                .rot_var
                .iter()
                .flatten()
                .map(|&r| DVec3::new(col[r], col[r + 1], col[r + 2]) * (df / col[v])),
        )
        .collect();
    let mut widest: f64 = 0.0;
    for (i, a) in turns.iter().enumerate() {
        for b in &turns[i + 1..] {
            widest = widest.max(2.0 * (*a - *b).length());
        }
    }
    widest.to_degrees()
}

/// The residuals of the direction `src → dst` (as [`residuals_direction_between`], stride 1) on
/// the rows [`Aligner::correlation_area`] reads — its three bands and the lags below them —
/// `None` elsewhere: warping the whole photo cost 6 % of the alignment of 28 photos, and a third
/// of that of two 3-Mpixel ones.
#[allow(clippy::too_many_arguments)]
fn band_residuals(
    src: &GradPlane,
    dst: &GradPlane,
    qa: Quat,
    qb: Quat,
    ka: &Intrinsics,
    kb: &Intrinsics,
    level: usize,
) -> Vec<Option<f32>> {
    let m = quat_to_mat(qb) * quat_to_mat(qa).transpose();
    let (ksrc, kl) = (ka.at_level(level), kb.at_level(level));
    let (w, h) = (src.width, src.height);
    let mut out = vec![None; w * h];
    for band in 1..4 {
        let v0 = h * band / 4;
        for v in v0..(v0 + 12 + LAG as usize).min(h) {
            for u in 0..w {
                let r = m * ksrc.unproject(u as f64, v as f64);
                out[v * w + u] = kl
                    .project(r)
                    .and_then(|(x, y)| dst.sample(x as f32, y as f32))
                    .map(|[lb, _, _]| src.data[v * w + u][0] - lb);
            }
        }
    }
    out
}
