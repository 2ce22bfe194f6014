//! The dense fallback (issue 33): a pair's relative rotation from its pixels, for the photos the
//! features could not join to the largest group (a smooth scene has too few stable corners).
//!
//! Why a direct search: once the features have given the focal length (from the pairs they do
//! find), only the three angles of a pair are unknown, and on a copy of 48 pixels across (about
//! 2° a pixel at 70°) every rotation that overlaps the two views can be scored. The score is the
//! zero-normalised cross-correlation (ZNCC: insensitive to gain and offset) of band-passed
//! luminance (difference of Gaussians, then zero mean and unit deviation), over a's samples
//! that land in b. The rotation is `M = R_z(ρ) R_x(θ) R_y(ψ)` (`ray_b = M ray_a`, so
//! `M = R_b R_aᵀ`): ψ, θ over every offset at which the views still overlap by a tenth, one and
//! a half coarse pixels apart; the roll ρ within ±[`ROLL_DEG`] (hand-held rows: a portrait photo
//! among landscape ones, or a zenith shot, needs its features). The best [`PEAKS`] distinct peaks
//! are climbed on a copy of 96 pixels (pattern search down to an eighth of a pixel), the best of
//! them again on one of 192, and the pair is trusted only when it lines up well there
//! ([`MIN_ZNCC`]: detail that lines up by chance at 96 pixels no longer does at 192) and clearly
//! better than every other peak more than [`DISTINCT_DEG`] from it ([`MARGIN`]): on repetitive
//! detail two places fit about as well, and a wrong pair is worse than a photo left out. A trusted pair becomes matches (a
//! grid of a's pixels in the overlap and where the rotation puts them in b) and joins the feature
//! pairs in the bundle adjustment, whose verification drops it like any pair its cameras do not
//! explain.
//!
//! No threads, no clock: the same in wasm.

use glam::{DMat3, DVec3};

use super::plane::{gaussian, normalise, resample_area, Plane};
use super::PhotoInput;

/// Longer side of the searched copy, pixels.
const COARSE_SIDE: usize = 48;
/// Longer side of the copy the peaks are climbed on.
const FINE_SIDE: usize = 96;
/// Longer side of the copy the best peak is climbed on last and judged by.
const VERIFY_SIDE: usize = 192;
/// Largest roll between the two photos searched, degrees.
pub const ROLL_DEG: f64 = 10.0;
/// Peaks climbed.
const PEAKS: usize = 6;
/// Two places closer than this are one peak (degrees).
const DISTINCT_DEG: f64 = 4.0;
/// The best must line up at least this well on the finest copy (true pairs of the smooth
/// procedural scene: 0.968–0.977; the best place of pairs that do not overlap: 0.41–0.78) …
pub const MIN_ZNCC: f64 = 0.9;
/// … and this much better than the best other place on the copy they were climbed on (true
/// pairs: 0.17–0.31).
pub const MARGIN: f64 = 0.1;
/// Least fraction of a's samples landing in b for a place to count.
const MIN_OVERLAP: f64 = 0.1;

/// A band-passed, normalised copy of a photo and how its pixels map to the photo's.
#[derive(Clone, Debug)]
pub struct Level {
    plane: Plane,
    /// Level pixels per full-resolution pixel, per axis.
    sx: f64,
    sy: f64,
}

impl Level {
    /// The copy of `p` whose longer side is `side` pixels (none larger than the photo).
    fn new(p: &PhotoInput, side: usize) -> Self {
        let s = (side as f64 / p.width.max(p.height) as f64).min(1.0);
        let nw = ((p.width as f64 * s).round() as usize).max(4);
        let nh = ((p.height as f64 * s).round() as usize).max(4);
        let small = resample_area(p.luma, p.width, p.height, nw, nh);
        // Band-pass: the detail of a few pixels, not the shading across the frame (which a gain
        // or vignetting changes between photos).
        let fine = gaussian(&small, 0.7);
        let coarse = gaussian(&small, 3.0);
        let mut plane = Plane {
            width: nw,
            height: nh,
            data: fine
                .data
                .iter()
                .zip(&coarse.data)
                .map(|(a, b)| a - b)
                .collect(),
        };
        normalise(&mut plane);
        Self {
            plane,
            sx: nw as f64 / p.width as f64,
            sy: nh as f64 / p.height as f64,
        }
    }

    /// The camera ray (unnormalised, z = 1) of level pixel `(u, v)` at full-resolution focal `f`.
    fn ray(&self, u: f64, v: f64, f: f64) -> DVec3 {
        let x = (u + 0.5 - self.plane.width as f64 / 2.0) / self.sx;
        let y = (v + 0.5 - self.plane.height as f64 / 2.0) / self.sy;
        DVec3::new(x / f, y / f, 1.0)
    }

    /// Bilinear value where camera ray `c` lands, if inside.
    #[inline]
    fn sample(&self, c: DVec3, f: f64) -> Option<f32> {
        if c.z <= 1e-6 {
            return None;
        }
        let (w, h) = (self.plane.width, self.plane.height);
        let u = f * c.x / c.z * self.sx + w as f64 / 2.0 - 0.5;
        let v = f * c.y / c.z * self.sy + h as f64 / 2.0 - 0.5;
        if !(u >= 0.0 && v >= 0.0 && u <= (w - 1) as f64 && v <= (h - 1) as f64) {
            return None;
        }
        let (x0, y0) = (u.floor() as usize, v.floor() as usize);
        let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
        let (fx, fy) = ((u - x0 as f64) as f32, (v - y0 as f64) as f32);
        let d = &self.plane.data;
        let top = d[y0 * w + x0] * (1.0 - fx) + d[y0 * w + x1] * fx;
        let bot = d[y1 * w + x0] * (1.0 - fx) + d[y1 * w + x1] * fx;
        Some(top * (1.0 - fy) + bot * fy)
    }
}

/// The two copies of one photo the fallback works on.
#[derive(Clone, Debug)]
pub struct DenseView {
    coarse: Level,
    fine: Level,
    verify: Level,
    /// Full-resolution size.
    width: usize,
    height: usize,
}

impl DenseView {
    pub fn new(p: &PhotoInput) -> Self {
        Self {
            coarse: Level::new(p, COARSE_SIDE),
            fine: Level::new(p, FINE_SIDE),
            verify: Level::new(p, VERIFY_SIDE),
            width: p.width,
            height: p.height,
        }
    }
}

/// a's samples on one level: rays and values (every `step`-th pixel).
fn samples(l: &Level, f: f64, step: usize) -> Vec<(DVec3, f32)> {
    let p = &l.plane;
    (0..p.height)
        .step_by(step)
        .flat_map(|v| (0..p.width).step_by(step).map(move |u| (u, v)))
        .map(|(u, v)| (l.ray(u as f64, v as f64, f), p.data[v * p.width + u]))
        .collect()
}

/// ZNCC of a's samples against b at `m`, and the fraction of them inside b.
fn score(sa: &[(DVec3, f32)], lb: &Level, m: &DMat3, f: f64) -> (f64, f64) {
    let (mut n, mut s_a, mut s_b, mut saa, mut sbb, mut sab) = (0usize, 0.0, 0.0, 0.0, 0.0, 0.0);
    for &(r, a) in sa {
        if let Some(b) = lb.sample(*m * r, f) {
            let (a, b) = (a as f64, b as f64);
            n += 1;
            s_a += a;
            s_b += b;
            saa += a * a;
            sbb += b * b;
            sab += a * b;
        }
    }
    let nf = n as f64;
    let va = nf * saa - s_a * s_a;
    let vb = nf * sbb - s_b * s_b;
    let z = if n >= 16 && va > 1e-9 * nf * nf && vb > 1e-9 * nf * nf {
        (nf * sab - s_a * s_b) / (va * vb).sqrt()
    } else {
        f64::NAN
    };
    (z, nf / sa.len().max(1) as f64)
}

/// `R_z(ρ) R_x(θ) R_y(ψ)`.
fn rotation(psi: f64, theta: f64, rho: f64) -> DMat3 {
    DMat3::from_rotation_z(rho) * DMat3::from_rotation_x(theta) * DMat3::from_rotation_y(psi)
}

/// What the search found for a pair.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DensePair {
    /// `R_b R_aᵀ`.
    pub relative: DMat3,
    /// ZNCC on the finest copy.
    pub zncc: f64,
    /// ZNCC of the best peak on the copy they were all climbed on …
    pub fine: f64,
    /// … and of the best other peak more than [`DISTINCT_DEG`] from it (NaN: none).
    pub runner_up: f64,
}

impl DensePair {
    /// Whether the pair can be trusted (module doc).
    pub fn trusted(&self) -> bool {
        // No runner-up (NaN) is no rival.
        self.zncc >= MIN_ZNCC && (self.runner_up.is_nan() || self.runner_up <= self.fine - MARGIN)
    }
}

/// The search of the rotation between photos a and b at focal length `f` (full-resolution
/// pixels, both photos): its best place and the runner-up, or none when they have no texture or
/// cannot overlap.
pub fn search(a: &DenseView, b: &DenseView, f: f64) -> Option<DensePair> {
    // Every third pixel: the band-pass is smooth at this scale, and the peaks are climbed finer.
    let sa = samples(&a.coarse, f, 3);
    // Offsets at which the views still overlap: up to the sum of the half fields of view, less
    // a tenth of a's.
    let half = |s: usize| (s as f64 / 2.0 / f).atan();
    let psi_max = 0.9 * (half(a.width) + half(b.width));
    let theta_max = 0.9 * (half(a.height) + half(b.height));
    let f_l = f * a.coarse.sx;
    let step = 1.5 / f_l;
    let np = (psi_max / step).ceil() as i64;
    let nt = (theta_max / step).ceil() as i64;
    // Rolls: 2.5 pixels apart at b's edge, where the overlap is (the climb finds the rest).
    let roll_step = 2.5 / (0.5 * b.coarse.plane.width as f64);
    let nr = (ROLL_DEG.to_radians() / roll_step).ceil() as i64;
    let mut surf: Vec<(f64, f64, f64, f64)> = Vec::new();
    for ir in -nr..=nr {
        let rho = ir as f64 * ROLL_DEG.to_radians() / nr as f64;
        for it in -nt..=nt {
            let theta = it as f64 * step;
            for ip in -np..=np {
                let psi = ip as f64 * step;
                let m = rotation(psi, theta, rho);
                let (z, cover) = score(&sa, &b.coarse, &m, f);
                if z.is_finite() && cover >= MIN_OVERLAP {
                    surf.push((z, psi, theta, rho));
                }
            }
        }
    }
    surf.sort_by(|x, y| y.0.total_cmp(&x.0));
    let distinct = DISTINCT_DEG.to_radians();
    let mut peaks: Vec<(f64, f64, f64, f64)> = Vec::new();
    for s in surf {
        if peaks
            .iter()
            .all(|p| (p.1 - s.1).abs() > distinct || (p.2 - s.2).abs() > distinct)
        {
            peaks.push(s);
            if peaks.len() == PEAKS {
                break;
            }
        }
    }
    let sf = samples(&a.fine, f, 2);
    let f_fine = f * a.fine.sx;
    let mut climbed: Vec<(f64, ([f64; 3], DMat3))> = peaks
        .iter()
        .map(|&(_, psi, theta, rho)| {
            let (z, x) = climb(&sf, &b.fine, f, f_fine, [psi, theta, rho]);
            (z, (x, rotation(x[0], x[1], x[2])))
        })
        .collect();
    climbed.sort_by(|x, y| y.0.total_cmp(&x.0));
    let (fine, best) = *climbed.first()?;
    let runner_up = climbed
        .iter()
        .skip(1)
        .filter(|c| angle(c.1 .1.transpose() * best.1) > distinct)
        .map(|c| c.0)
        .fold(f64::NAN, f64::max);
    // The best climbed again and judged on the finer copy, where detail that lines up by chance
    // at 96 pixels no longer does.
    let sv = samples(&a.verify, f, 2);
    let (zncc, x) = climb(&sv, &b.verify, f, f * a.verify.sx, best.0);
    let relative = rotation(x[0], x[1], x[2]);
    Some(DensePair {
        relative,
        zncc,
        fine,
        runner_up,
    })
}

/// Rotation angle of `m` (radians).
fn angle(m: DMat3) -> f64 {
    ((m.x_axis.x + m.y_axis.y + m.z_axis.z - 1.0) / 2.0)
        .clamp(-1.0, 1.0)
        .acos()
}

/// Pattern search of `(ψ, θ, ρ)` from `x` maximising the ZNCC (from one fine pixel down to an
/// eighth); the best ZNCC and its angles.
fn climb(sa: &[(DVec3, f32)], lb: &Level, f: f64, f_l: f64, mut x: [f64; 3]) -> (f64, [f64; 3]) {
    let eval = |x: &[f64; 3]| {
        let (z, cover) = score(sa, lb, &rotation(x[0], x[1], x[2]), f);
        if z.is_finite() && cover >= MIN_OVERLAP {
            z
        } else {
            f64::NEG_INFINITY
        }
    };
    let mut best = eval(&x);
    // Roll moves the overlap's pixels by about their distance from b's centre, half its width:
    // its step is scaled to move them as far as ψ's.
    let roll_scale = 1.0 / (0.5 * lb.plane.width as f64);
    let mut step = 1.0 / f_l;
    while step * f_l >= 0.125 {
        let mut moved = true;
        let mut guard = 0;
        while moved && guard < 20 {
            moved = false;
            guard += 1;
            for k in 0..3 {
                let d = if k == 2 {
                    step * f_l * roll_scale
                } else {
                    step
                };
                for s in [-1.0, 1.0] {
                    let mut y = x;
                    y[k] += s * d;
                    let z = eval(&y);
                    if z > best {
                        best = z;
                        x = y;
                        moved = true;
                    }
                }
            }
        }
        step *= 0.5;
    }
    (best, x)
}

/// Matches standing for a trusted pair: an 8×6 grid of a's centred full-resolution pixels and
/// where `m` puts them in b (those inside b).
pub fn grid_matches(
    m: DMat3,
    f: f64,
    (wa, ha): (usize, usize),
    (wb, hb): (usize, usize),
) -> Vec<([f64; 2], [f64; 2])> {
    let mut out = Vec::new();
    for j in 0..6 {
        for i in 0..8 {
            let x = ((i as f64 + 0.5) / 8.0 - 0.5) * wa as f64;
            let y = ((j as f64 + 0.5) / 6.0 - 0.5) * ha as f64;
            let c = m * DVec3::new(x / f, y / f, 1.0);
            if c.z <= 1e-6 {
                continue;
            }
            let (u, v) = (f * c.x / c.z, f * c.y / c.z);
            if u.abs() <= wb as f64 / 2.0 && v.abs() <= hb as f64 / 2.0 {
                out.push(([x, y], [u, v]));
            }
        }
    }
    out
}
