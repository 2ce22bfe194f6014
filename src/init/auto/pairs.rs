//! One pair's geometry: the homography test that a pair overlaps at all, the per-photo focal
//! check, and the rotation fit at known focal lengths that gives the graph its edges.
//!
//! Thresholds are in working-plane pixels (where the corners were found, so where their position
//! noise is known) and converted to each photo's full-resolution pixels. The acceptance test is
//! Brown & Lowe's (IJCV 2007): a pair is real when its inliers exceed `6 + 0.22 ×` its matches,
//! which rejects chance consensus among many random matches as well as a few lucky ones.

use glam::{DMat3, DVec3};

use super::descriptor::{Descriptor, Rng};
use super::focal::{pair_cost_ab, PairRays};
use super::geometry::{horn, ray_lens};
use super::homography;
use crate::geometry::Lens;

/// A photo as the geometry sees it.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct View {
    /// Full-resolution size.
    pub width: usize,
    pub height: usize,
    /// Working scale per axis (working / full).
    pub sx: f64,
    pub sy: f64,
    /// Corners in centred full-resolution pixels.
    pub pts: Vec<[f64; 2]>,
    pub desc: Vec<Descriptor>,
    /// The first `n_screen` corners are the screening set.
    pub n_screen: usize,
    /// Fraction of the photo with detail (see `solve::texture_fraction`).
    pub texture: f64,
    /// The lens's projection (rectilinear: the homography test holds).
    pub lens: Lens,
    /// For a fisheye: the focal lengths the overlap test tries (full-resolution pixels), since
    /// no homography holds to find pairs before f is known.
    pub f_trials: Vec<f64>,
}

impl View {
    /// Keeps the corners at least `inset` pixels inside `circle`'s texture disc (centred
    /// pixels, as [`View::pts`]); the screening set stays first.
    pub fn keep_inside(&mut self, circle: &crate::geometry::ImageCircle, inset: f64) {
        let keep: Vec<bool> = self
            .pts
            .iter()
            .map(|p| circle.contains(p[0], p[1], inset))
            .collect();
        self.n_screen = keep[..self.n_screen.min(keep.len())]
            .iter()
            .filter(|&&k| k)
            .count();
        let mut k = keep.iter();
        self.pts.retain(|_| *k.next().unwrap_or(&false));
        let mut k = keep.iter();
        self.desc.retain(|_| *k.next().unwrap_or(&false));
    }

    /// The view restricted to its screening corners.
    pub fn screen(&self) -> View {
        let n = self.n_screen.min(self.pts.len());
        View {
            pts: self.pts[..n].to_vec(),
            desc: self.desc[..n].to_vec(),
            n_screen: n,
            f_trials: self.f_trials.clone(),
            ..*self
        }
    }

    /// Mean working scale (pixel noise in full-resolution pixels is `1/scale` × working noise).
    pub fn scale(&self) -> f64 {
        0.5 * (self.sx + self.sy)
    }
}

/// A pair whose matches contain a homography.
#[derive(Clone, Debug, PartialEq)]
pub struct HomPair {
    pub a: usize,
    pub b: usize,
    pub matches: Vec<(u32, u32)>,
    /// Homography on centred full-resolution coordinates divided by `norm`.
    pub h: DMat3,
    /// Indices into `matches`.
    pub inliers: Vec<usize>,
}

impl HomPair {
    /// Up to `max` of the inliers, evenly taken, as a [`PairRays`] (threshold in b's
    /// full-resolution pixels). Forty matches pin a pair's rotation to well under the noise; the
    /// focal-length sweep evaluates every pair a few hundred times.
    pub fn rays(&self, views: &[View], tau_work: f64, max: usize) -> PairRays {
        let (va, vb) = (&views[self.a], &views[self.b]);
        let step = self.inliers.len().div_ceil(max.max(1)).max(1);
        let sel: Vec<usize> = self.inliers.iter().step_by(step).copied().collect();
        PairRays {
            a: sel
                .iter()
                .map(|&k| va.pts[self.matches[k].0 as usize])
                .collect(),
            b: sel
                .iter()
                .map(|&k| vb.pts[self.matches[k].1 as usize])
                .collect(),
            tau: tau_work / vb.scale(),
            lens: vb.lens,
        }
    }
}

/// Brown & Lowe's test of a pair's inlier count against its match count.
pub fn enough_inliers(inliers: usize, matches: usize, min_inliers: usize) -> bool {
    inliers >= min_inliers && inliers as f64 > 6.0 + 0.22 * matches as f64
}

/// RANSAC of a homography on the matches of `a` and `b`; None unless it passes
/// [`enough_inliers`]. The count is the best consensus found, passing or not.
pub fn homography_pair(
    views: &[View],
    a: usize,
    b: usize,
    matches: Vec<(u32, u32)>,
    norm: f64,
    tau_work: f64,
    min_inliers: usize,
) -> (Option<HomPair>, usize) {
    if matches.len() < min_inliers.min(8) {
        return (None, 0);
    }
    let (va, vb) = (&views[a], &views[b]);
    if !(va.lens.is_rectilinear() && vb.lens.is_rectilinear()) {
        return ray_pair(views, a, b, matches, tau_work, min_inliers);
    }
    let pts: Vec<([f64; 2], [f64; 2])> = matches
        .iter()
        .map(|&(i, j)| {
            let p = va.pts[i as usize];
            let q = vb.pts[j as usize];
            ([p[0] / norm, p[1] / norm], [q[0] / norm, q[1] / norm])
        })
        .collect();
    // 1× the threshold at b's centre to 3× in its corners (an unmodelled barrel lens bends
    // the corners' matches off any homography by several pixels on a wide lens).
    let tau = tau_work / vb.scale() / norm;
    let rc2 = ((vb.width as f64 / 2.0).powi(2) + (vb.height as f64 / 2.0).powi(2)) / (norm * norm);
    let taus: Vec<f64> = pts
        .iter()
        .map(|(_, q)| tau * (1.0 + 2.0 * (q[0] * q[0] + q[1] * q[1]) / rc2))
        .collect();
    let mut rng = Rng::new((a * 7919 + b) as u64 + 1);
    let Some(r) = homography::ransac(&pts, &taus, 500, &mut rng) else {
        return (None, 0);
    };
    if !enough_inliers(r.count, matches.len(), min_inliers) {
        return (None, r.count);
    }
    let inliers = r
        .inliers
        .iter()
        .enumerate()
        .filter(|(_, &f)| f)
        .map(|(k, _)| k)
        .collect();
    let count = r.count;
    (
        Some(HomPair {
            a,
            b,
            matches,
            h: r.h,
            inliers,
        }),
        count,
    )
}

/// Per photo, the focal length factor its own homography pairs prefer over the shared `f`
/// (others held at `f`), or 1 when the evidence is not clear: a photo shot at another zoom.
pub fn focal_factor(
    i: usize,
    pairs: &[HomPair],
    views: &[View],
    f: f64,
    kappa: f64,
    tau_work: f64,
) -> f64 {
    let mine: Vec<(bool, PairRays)> = pairs
        .iter()
        .filter(|p| p.a == i || p.b == i)
        .map(|p| (p.a == i, p.rays(views, tau_work, 60)))
        .collect();
    if mine.is_empty() {
        return 1.0;
    }
    let cost = |rho: f64| -> f64 {
        mine.iter()
            .map(|(is_a, pr)| {
                if *is_a {
                    pair_cost_ab(pr, f * rho, f, kappa)
                } else {
                    pair_cost_ab(pr, f, f * rho, kappa)
                }
            })
            .sum()
    };
    let c1 = cost(1.0);
    let mut best = (1.0, c1);
    let n = 24;
    for k in 0..=n {
        let rho = (0.7f64).powf(1.0 - 2.0 * k as f64 / n as f64);
        let c = cost(rho);
        if c < best.1 {
            best = (rho, c);
        }
    }
    // Clearly better (30 % less truncated error) and clearly different (≥ 4 %).
    if best.1 < 0.7 * c1 && best.0.ln().abs() >= 0.04 {
        // Polish by a finer local grid.
        let mut fine = best;
        for k in -8..=8 {
            let rho = best.0 * (0.005 * k as f64).exp();
            let c = cost(rho);
            if c < fine.1 {
                fine = (rho, c);
            }
        }
        fine.0
    } else {
        1.0
    }
}

/// A pair with a rotation that explains its matches at the photos' focal lengths.
#[derive(Clone, Debug, PartialEq)]
pub struct RotPair {
    pub a: usize,
    pub b: usize,
    /// `R_b R_aᵀ`.
    pub relative: DMat3,
    /// Inlier matches as `(index in a, index in b)`.
    pub inliers: Vec<(u32, u32)>,
    /// All matches the fit saw.
    pub n_matches: usize,
}

/// 2-point RANSAC of a rotation on all of the pair's matches at focal lengths `fa`, `fb`
/// (error: the chord between b's ray and the rotated ray of a, times `fb`: pixels in b). The
/// second result is the best inlier count even when the pair is rejected (for the report).
pub fn rotation_pair(
    views: &[View],
    hp: &HomPair,
    fa: f64,
    fb: f64,
    kappa: f64,
    tau_work: f64,
    min_inliers: usize,
) -> (Option<RotPair>, usize) {
    let (va, vb) = (&views[hp.a], &views[hp.b]);
    let ra: Vec<DVec3> = hp
        .matches
        .iter()
        .map(|&(i, _)| {
            let p = va.pts[i as usize];
            ray_lens(va.lens, p[0], p[1], fa, kappa)
        })
        .collect();
    let rb: Vec<DVec3> = hp
        .matches
        .iter()
        .map(|&(_, j)| {
            let p = vb.pts[j as usize];
            ray_lens(vb.lens, p[0], p[1], fb, kappa)
        })
        .collect();
    let n = ra.len();
    if n < 2 {
        return (None, 0);
    }
    let tau = tau_work / vb.scale() / fb;
    let mut rng = Rng::new((hp.a * 104_729 + hp.b) as u64 + 7);
    // Seed with the homography inliers' rotation (usually already right).
    let seed = horn(hp.inliers.iter().map(|&k| (ra[k], rb[k], 1.0)));
    let (r, fl) = ransac_rotation(&ra, &rb, tau * tau, Some(seed), &mut rng);
    let count = fl.iter().filter(|&&f| f).count();
    if !enough_inliers(count, n, min_inliers) {
        return (None, count);
    }
    let inliers = hp
        .matches
        .iter()
        .zip(&fl)
        .filter(|(_, &f)| f)
        .map(|(m, _)| *m)
        .collect();
    (
        Some(RotPair {
            a: hp.a,
            b: hp.b,
            relative: r,
            inliers,
            n_matches: n,
        }),
        count,
    )
}

/// 2-point RANSAC of the rotation `r` with `b ≈ r a` (chord² below `t2`), from `seed` when
/// given, then three Horn refits on the inliers: the rotation and the inlier flags.
fn ransac_rotation(
    ra: &[DVec3],
    rb: &[DVec3],
    t2: f64,
    seed: Option<DMat3>,
    rng: &mut Rng,
) -> (DMat3, Vec<bool>) {
    let n = ra.len();
    let flags = |r: &DMat3| -> Vec<bool> {
        ra.iter()
            .zip(rb)
            .map(|(&a, &b)| (b - *r * a).length_squared() < t2)
            .collect()
    };
    let mut best: Option<(DMat3, usize)> =
        seed.map(|s| (s, flags(&s).iter().filter(|&&f| f).count()));
    let mut needed = 200usize;
    let mut it = 0;
    while it < needed.min(200) {
        it += 1;
        let i = rng.below(n);
        let j = rng.below(n);
        if i == j || ra[i].dot(ra[j]) > 0.99995 {
            continue;
        }
        let r = horn([(ra[i], rb[i], 1.0), (ra[j], rb[j], 1.0)]);
        let c = flags(&r).iter().filter(|&&f| f).count();
        if best.as_ref().is_none_or(|b| c > b.1) {
            best = Some((r, c));
            let w = c as f64 / n as f64;
            let pf = 1.0 - w * w;
            needed = if pf <= 1e-12 {
                it
            } else {
                ((1e-3f64).ln() / pf.ln()).ceil() as usize
            };
        }
    }
    let mut r = best.map_or(DMat3::IDENTITY, |b| b.0);
    let mut fl = flags(&r);
    for _ in 0..3 {
        r = horn(
            ra.iter()
                .zip(rb)
                .zip(&fl)
                .filter(|(_, &f)| f)
                .map(|((&a, &b), _)| (a, b, 1.0)),
        );
        fl = flags(&r);
    }
    (r, fl)
}

/// The overlap test of a fisheye pair (in place of [`homography_pair`]: straight lines are
/// bent, no homography holds): the matches as rays at each of the photos' trial focal lengths
/// ([`View::f_trials`]), a rotation by [`ransac_rotation`] at twice the pixel threshold, the
/// trial with the largest consensus kept; the pair passes [`enough_inliers`] as a homography
/// pair would. (`h` of the result is the identity: no homography.)
fn ray_pair(
    views: &[View],
    a: usize,
    b: usize,
    matches: Vec<(u32, u32)>,
    tau_work: f64,
    min_inliers: usize,
) -> (Option<HomPair>, usize) {
    let (va, vb) = (&views[a], &views[b]);
    let mut rng = Rng::new((a * 7919 + b) as u64 + 1);
    let mut best: Option<Vec<bool>> = None;
    let mut best_count = 0;
    for &f in &vb.f_trials {
        let ray = |v: &View, k: u32| {
            let p = v.pts[k as usize];
            ray_lens(v.lens, p[0], p[1], f, 0.0)
        };
        let ra: Vec<DVec3> = matches.iter().map(|&(i, _)| ray(va, i)).collect();
        let rb: Vec<DVec3> = matches.iter().map(|&(_, j)| ray(vb, j)).collect();
        let tau = 2.0 * tau_work / vb.scale() / f;
        let (_, fl) = ransac_rotation(&ra, &rb, tau * tau, None, &mut rng);
        let c = fl.iter().filter(|&&x| x).count();
        if c > best_count {
            best_count = c;
            best = Some(fl);
        }
    }
    let Some(fl) = best else {
        return (None, 0);
    };
    if !enough_inliers(best_count, matches.len(), min_inliers) {
        return (None, best_count);
    }
    let inliers = fl
        .iter()
        .enumerate()
        .filter(|(_, &f)| f)
        .map(|(k, _)| k)
        .collect();
    (
        Some(HomPair {
            a,
            b,
            matches,
            h: DMat3::IDENTITY,
            inliers,
        }),
        best_count,
    )
}
