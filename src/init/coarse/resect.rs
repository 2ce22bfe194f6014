//! One photo placed against its neighbours held (module doc, step 5): pooled correlation,
//! exhaustive search, LM.

use glam::{DMat3, DVec3};

use super::*;
use crate::correlation::{accumulate_pair, TermOptions};
use crate::geometry::camera::Intrinsics;
use crate::geometry::rotation::{exp_so3, mat_to_quat, quat_to_mat, retract, Quat};
use crate::imaging::pyramid::Pyramid;

/// Image `i`'s pixels on one level as [`pooled_zncc`] reads them: every `stride`-th pixel's
/// ray in its camera (unprojected once: with k1 the unprojection iterates, and a resection scores
/// thousands of rotations of the same pixels) and band-passed value.
pub(crate) struct ZnccSamples {
    pub(crate) rays: Vec<(DVec3, f64)>,
}

impl ZnccSamples {
    pub(crate) fn new(
        pyramids: &[Pyramid],
        i: usize,
        kl: &Intrinsics,
        level: usize,
        stride: usize,
    ) -> Self {
        let pi = &pyramids[i].levels[level];
        let mut rays = Vec::new();
        for v in (0..pi.height).step_by(stride) {
            for u in (0..pi.width).step_by(stride) {
                let a = pi.data[v * pi.width + u][0] as f64;
                rays.push((kl.unproject(u as f64, v as f64), a));
            }
        }
        Self { rays }
    }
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
    let samples = ZnccSamples::new(pyramids, i, kl, level, stride);
    let p = pooled_zncc(&samples, pyramids, ri, nb, rot, kl, level);
    (p.score, p.terms)
}

/// What [`pooled_zncc`] measured.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Pooled {
    /// The pooled ZNCC (NaN without variance).
    pub score: f64,
    /// Samples summed over the overlaps (a sample seen by two neighbours counts twice).
    pub terms: usize,
    /// Samples of the image that land in at least one neighbour.
    pub covered: usize,
}

/// [`joint_zncc`] of the image whose pixels `samples` holds, also counting its samples that
/// land in some neighbour (how much of it the neighbours cover).
pub(crate) fn pooled_zncc(
    samples: &ZnccSamples,
    pyramids: &[Pyramid],
    ri: DMat3,
    nb: &[usize],
    rot: &[DMat3],
    kl: &Intrinsics,
    level: usize,
) -> Pooled {
    let (mut cov, mut vi, mut vj, mut total) = (0.0, 0.0, 0.0, 0usize);
    let mut seen = vec![false; samples.rays.len()];
    for &j in nb {
        let pj = &pyramids[j].levels[level];
        let m = rot[j] * ri.transpose();
        let mut mo = Moments::default();
        for (&(ray, a), seen) in samples.rays.iter().zip(seen.iter_mut()) {
            let Some((x, y)) = kl.project(m * ray) else {
                continue;
            };
            if x < 0.0 || y < 0.0 || x > (pj.width - 1) as f64 || y > (pj.height - 1) as f64 {
                continue;
            }
            let Some(b) = pj.sample(x as f32, y as f32) else {
                continue;
            };
            mo.add(a, b[0] as f64);
            *seen = true;
        }
        if mo.n >= 8 {
            let (c, a, b) = mo.centred();
            cov += c;
            vi += a;
            vj += b;
            total += mo.n;
        }
    }
    let score = if vi > 0.0 && vj > 0.0 {
        cov / (vi * vj).sqrt()
    } else {
        f64::NAN
    };
    Pooled {
        score,
        terms: total,
        covered: seen.iter().filter(|&&s| s).count(),
    }
}

impl ZnccSamples {
    /// The number of samples.
    pub(crate) fn len(&self) -> usize {
        self.rays.len()
    }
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
    let samples = ZnccSamples::new(pyramids, i, &kl, level, 2);
    let scored: Vec<(f64, usize, DMat3)> = cands
        .into_iter()
        .map(|r| {
            let p = pooled_zncc(&samples, pyramids, r, nb, rot, &kl, level);
            (p.score, p.terms, r)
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
pub(super) fn held_system(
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
pub(super) fn refine_image(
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

/// Image `i` placed alone by LM against its neighbours `nb` held at `rot`, from `start` on each
/// of `levels` (coarse to fine) in turn, no step turning it more than 3° (the fine alignment's
/// trust radius). Returns the rotation and, on the last level, the sum of squared differences
/// and the number of terms.
pub(crate) fn place_alone(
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
