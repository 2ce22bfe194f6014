//! The exhaustive pairwise search (module doc, step 1) and its local refinement (step 2).

use glam::{DMat3, DVec3};

use crate::correlation::{accumulate_pair, TermOptions};
use crate::geometry::camera::Intrinsics;
use crate::geometry::rotation::{mat_to_quat, quat_to_mat, retract, Quat};
use crate::imaging::image::GradPlane;
use crate::imaging::pyramid::Pyramid;

/// Peaks kept per pair.
pub(super) const CANDIDATES: usize = 3;

/// The best distinct candidates `(M, zncc)` of one pair's exhaustive search (module doc, step 1),
/// best first; none when the pair has no overlap or no texture.
#[allow(clippy::too_many_arguments)]
pub(super) fn search_pair(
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
                let mut m = Moments::default();
                for &(u, v, a) in &samples {
                    let b = canvas[((v + dy + pad) * cw + u + dx + pad) as usize];
                    if b.is_finite() {
                        m.add(a, b);
                    }
                }
                surf[(ri * ns + yi) * ns + xi] = (m.zncc(), m.n);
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

/// Sums of two samples' values, squares and product: what a ZNCC needs.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct Moments {
    pub n: usize,
    pub sa: f64,
    pub sb: f64,
    pub saa: f64,
    pub sbb: f64,
    pub sab: f64,
}

impl Moments {
    #[inline]
    pub fn add(&mut self, a: f64, b: f64) {
        self.n += 1;
        self.sa += a;
        self.sb += b;
        self.saa += a * a;
        self.sbb += b * b;
        self.sab += a * b;
    }

    /// The ZNCC; NaN under 8 samples or without variance.
    pub fn zncc(&self) -> f64 {
        let Self {
            n,
            sa,
            sb,
            saa,
            sbb,
            sab,
        } = *self;
        let nf = n as f64;
        let va = nf * saa - sa * sa;
        let vb = nf * sbb - sb * sb;
        if n >= 8 && va > 1e-12 * nf * nf && vb > 1e-12 * nf * nf {
            (nf * sab - sa * sb) / (va * vb).sqrt()
        } else {
            f64::NAN
        }
    }

    /// The centred sums `(Σ(a−ā)(b−b̄), Σ(a−ā)², Σ(b−b̄)²)`.
    pub fn centred(&self) -> (f64, f64, f64) {
        let nf = self.n as f64;
        (
            self.sab - self.sa * self.sb / nf,
            self.saa - self.sa * self.sa / nf,
            self.sbb - self.sb * self.sb / nf,
        )
    }
}

/// The Marquardt step `−(H + μ diag H)⁻¹ g` of one rotation (a tiny ridge keeps a rank-deficient
/// H solvable); `None` when it is singular or not finite.
pub(super) fn damped_step(h: DMat3, g: DVec3, mu: f64) -> Option<DVec3> {
    let d = DVec3::new(h.x_axis.x, h.y_axis.y, h.z_axis.z);
    let hm = h + DMat3::from_diagonal(d * mu + DVec3::splat(1e-12));
    if hm.determinant().abs() < 1e-300 {
        return None;
    }
    let theta = -(hm.inverse() * g);
    theta.is_finite().then_some(theta)
}

/// A few pairwise LM steps on `levels` (coarse to fine), a held, b moving from `m ≈ R_b R_aᵀ`.
pub(super) fn refine_pair(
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
pub(super) fn correspondences(m: DMat3, k: &Intrinsics, w: usize, h: usize) -> Vec<[f64; 4]> {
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
