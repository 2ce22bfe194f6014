//! Photometric model: a gain per image (per colour channel) and a radial vignetting shared by all
//! images, estimated from the overlaps at the current cameras.
//!
//! **Model:** an observed value is `O = g_{i,c} · V(ρ) · T` (T: the scene), with
//! `ρ = |x − centre| / half-diagonal` (0 at the image centre, 1 at its corners, so the same
//! coefficients fit every image size) and `V(ρ) = exp(β₁ρ² + β₂ρ⁴ + β₃ρ⁶)` (1 at the centre).
//! In the log domain this is linear, `log O_a(x) − log O_b(p) = γ_a − γ_b + β·(φ(ρ_a) − φ(ρ_b))`
//! with `γ = log g` and `φ(ρ) = (ρ², ρ⁴, ρ⁶)`, so the estimate is one linear least-squares
//! problem (sparse: a photo's gains meet only its neighbours', see [`SymmetricSystem`]), made
//! robust by IRLS with Huber weights (moving water and clouds). The base image's gains are 1
//! (gauge); a weak prior pulls gains towards 1 so an image with little overlap keeps 1.
//! There is no additive bias: the band-pass filter of the objective removes offsets anyway, and
//! JPEGs rarely have a black-level offset worth modelling.

use glam::DVec3;

use crate::cameras::CameraSet;
use crate::error::{Error, Result};
use crate::geometry::camera::Intrinsics;
use crate::geometry::linalg::SymmetricSystem;
use crate::geometry::rotation::quat_to_mat;
use crate::imaging::filter::{downsample2, gaussian_blur};
use crate::imaging::image::{Plane, RgbaImage};

/// Number of vignetting coefficients (β₁, β₂, β₃).
pub const VIGNETTING_TERMS: usize = 3;

/// Estimated gains and vignetting.
#[derive(Clone, Debug, PartialEq)]
pub struct PhotometricModel {
    /// Per image, per channel (R, G, B; a luminance-only estimate repeats one value).
    pub gains: Vec<[f64; 3]>,
    /// β of [`vignetting_factor`]; zeros = none.
    pub vignetting: [f64; VIGNETTING_TERMS],
    /// Fraction of correspondences the Huber weights down-weighted in the last IRLS pass.
    pub downweighted: f64,
    /// Correspondences used.
    pub samples: usize,
}

impl PhotometricModel {
    /// No compensation (gains 1, no vignetting) for `n` images.
    pub fn identity(n: usize) -> Self {
        Self {
            gains: vec![[1.0; 3]; n],
            vignetting: [0.0; VIGNETTING_TERMS],
            downweighted: 0.0,
            samples: 0,
        }
    }

    /// Luminance gain of image `i` (Rec. 709 weights of the channel gains).
    pub fn luma_gain(&self, i: usize) -> f64 {
        let g = self.gains[i];
        0.2126 * g[0] + 0.7152 * g[1] + 0.0722 * g[2]
    }

    /// The model stored in a camera set (`gain` per image, `vignetting`), identity where absent.
    pub fn from_cameras(cams: &CameraSet) -> Self {
        let mut m = Self::identity(cams.images.len());
        for (g, e) in m.gains.iter_mut().zip(&cams.images) {
            if let Some(v) = e.gain {
                *g = v;
            }
        }
        if let Some(v) = cams.vignetting {
            m.vignetting = v;
        }
        m
    }

    /// Writes the model into a camera set.
    pub fn store(&self, cams: &mut CameraSet) {
        for (e, g) in cams.images.iter_mut().zip(&self.gains) {
            e.gain = Some(*g);
        }
        cams.vignetting = Some(self.vignetting);
    }

    /// Whether the model changes anything.
    pub fn is_identity(&self) -> bool {
        self.vignetting.iter().all(|&b| b == 0.0) && self.gains.iter().flatten().all(|&g| g == 1.0)
    }
}

/// `V(ρ)` for `ρ² = rho2` (see the module doc).
#[inline]
pub fn vignetting_factor(beta: &[f64; VIGNETTING_TERMS], rho2: f64) -> f64 {
    (rho2 * (beta[0] + rho2 * (beta[1] + rho2 * beta[2]))).exp()
}

/// `1 / half-diagonal²` of a `w × h` image, so `ρ² = |x − centre|² · inv_half_diag2(w, h)`.
#[inline]
pub fn inv_half_diag2(w: usize, h: usize) -> f64 {
    4.0 / ((w * w + h * h) as f64)
}

/// Divides `plane` (an image of `full_w × full_h` pixels, possibly shown at a reduced size) by
/// `gain · V(ρ)` in place: the compensated luminance the objective compares.
pub fn compensate_plane(plane: &mut Plane, gain: f64, beta: &[f64; VIGNETTING_TERMS]) {
    let g_inv = 1.0 / gain.max(1e-6);
    if beta.iter().all(|&b| b == 0.0) {
        plane
            .data
            .iter_mut()
            .for_each(|p| *p = (*p as f64 * g_inv) as f32);
        return;
    }
    let map = vignetting_map(plane.width, plane.height, beta);
    for (p, v) in plane.data.iter_mut().zip(map) {
        *p = (*p as f64 * (g_inv / v)) as f32;
    }
}

/// `V(ρ)` at every pixel of a `w × h` image, row-major: what [`compensate_plane`] divides by, for
/// callers that compensate many photos of one size.
pub fn vignetting_map(w: usize, h: usize, beta: &[f64; VIGNETTING_TERMS]) -> Vec<f64> {
    let inv = inv_half_diag2(w, h);
    let (cx, cy) = ((w as f64 - 1.0) / 2.0, (h as f64 - 1.0) / 2.0);
    let mut map = Vec::with_capacity(w * h);
    for v in 0..h {
        let dy2 = (v as f64 - cy).powi(2);
        map.extend((0..w).map(|u| vignetting_factor(beta, ((u as f64 - cx).powi(2) + dy2) * inv)));
    }
    map
}

/// Estimation settings.
#[derive(Clone, Debug, PartialEq)]
pub struct PhotometricOptions {
    /// Estimate the vignetting (else hold `fixed_vignetting`).
    pub vignetting: bool,
    /// Vignetting used when not estimated.
    pub fixed_vignetting: [f64; VIGNETTING_TERMS],
    /// The working planes are halved until their longer side is at most this.
    pub max_side: usize,
    /// Image whose gains are 1.
    pub base_image: usize,
    /// IRLS passes.
    pub passes: usize,
}

impl Default for PhotometricOptions {
    fn default() -> Self {
        Self {
            vignetting: true,
            fixed_vignetting: [0.0; VIGNETTING_TERMS],
            max_side: 200,
            base_image: 0,
            passes: 4,
        }
    }
}

/// Reduced, blurred copies of one image's channels (values in any consistent unit, > 0 where valid)
/// with the size of the full image they come from.
pub struct WorkingImage {
    pub channels: Vec<Plane>,
    pub full_width: usize,
    pub full_height: usize,
    /// Halvings from the full image.
    pub level: usize,
}

impl WorkingImage {
    /// Halves `channels` (full resolution) until the longer side is ≤ `max_side`, then blurs them
    /// lightly, so a small misalignment does not look like a gain difference.
    pub fn new(channels: Vec<Plane>, max_side: usize) -> Self {
        let (fw, fh) = (channels[0].width, channels[0].height);
        let mut level = 0;
        let mut side = fw.max(fh);
        while side > max_side.max(16) {
            side = side.div_ceil(2);
            level += 1;
        }
        let channels = channels
            .into_iter()
            .map(|mut p| {
                for _ in 0..level {
                    p = downsample2(&p);
                }
                gaussian_blur(&p, 1.0)
            })
            .collect();
        Self {
            channels,
            full_width: fw,
            full_height: fh,
            level,
        }
    }

    /// From an RGBA image: three channels in [0, 1].
    pub fn from_rgba(img: &RgbaImage, max_side: usize) -> Self {
        let chan = |c: usize| Plane {
            width: img.width,
            height: img.height,
            data: img
                .data
                .chunks_exact(4)
                .map(|p| p[c] as f32 / 255.0)
                .collect(),
        };
        Self::new(vec![chan(0), chan(1), chan(2)], max_side)
    }
}

/// One correspondence: log-ratio per channel and the vignetting features' difference.
struct Sample {
    a: u32,
    b: u32,
    d: [f32; 3],
    dphi: [f32; VIGNETTING_TERMS],
}

/// At most about this many candidate correspondences (half the pixels of every direction's
/// source image, a typical overlap). A few thousand per photo pin down ~30 unknowns; more only
/// cost time (the estimate runs twice per alignment and was a sixth of it in wasm).
const MAX_SAMPLES: usize = 1_000_000;

/// Values outside this range (of 1) are clipped or too dark to carry a ratio.
const VALID: (f32, f32) = (6.0 / 255.0, 247.0 / 255.0);

/// Correspondences of all pairs, both directions, at the working resolution.
fn collect_samples(
    imgs: &[WorkingImage],
    cams: &CameraSet,
    pairs: &[[usize; 2]],
    nc: usize,
) -> Vec<Sample> {
    let rots: Vec<_> = cams.images.iter().map(|e| quat_to_mat(e.q)).collect();
    let (w0, h0) = (cams.images[0].width, cams.images[0].height);
    let k_of = |i: usize| -> Intrinsics {
        let wi = &imgs[i];
        // (The photo's own focal length, when it has one.)
        Intrinsics {
            f: cams.intrinsics_of(i).f,
            ..cams
                .intrinsics
                .for_image(w0, h0, wi.full_width, wi.full_height)
        }
        .at_level(wi.level)
    };
    // A budget of samples (32 B each): a 12-photo ring stays whole (~0.4 M candidates), a
    // 28-photo set (~2.4 M) is sampled every 2nd working pixel each way, a 100-photo set (~17 M)
    // every 5th.
    let candidates: usize = pairs
        .iter()
        .map(|&[i, j]| {
            let px = |k: usize| imgs[k].channels[0].width * imgs[k].channels[0].height;
            (px(i) + px(j)) / 2
        })
        .sum();
    let step = ((candidates as f64 / MAX_SAMPLES as f64).sqrt().ceil() as usize).max(1);
    // ln of every source pixel, once (not once per direction it takes part in).
    let logs: Vec<Vec<Vec<f32>>> = imgs
        .iter()
        .map(|w| {
            w.channels[..nc]
                .iter()
                .map(|p| p.data.iter().map(|v| v.ln()).collect())
                .collect()
        })
        .collect();
    // Typically a fifth to a half of the candidates of both directions land in the other image:
    // reserve for half (no copies as the vector grows).
    let mut out = Vec::with_capacity(candidates / (step * step));
    for &[i, j] in pairs {
        for (a, b) in [(i, j), (j, i)] {
            let (ia, ib) = (&imgs[a], &imgs[b]);
            let (ka, kb) = (k_of(a), k_of(b));
            let m = rots[b] * rots[a].transpose();
            let (wa, ha) = (ia.channels[0].width, ia.channels[0].height);
            let (wb, hb) = (ib.channels[0].width, ib.channels[0].height);
            let (inv_a, inv_b) = (
                inv_half_diag2(ia.full_width, ia.full_height),
                inv_half_diag2(ib.full_width, ib.full_height),
            );
            let sa = (1u64 << ia.level) as f64;
            let sb = (1u64 << ib.level) as f64;
            let (ca, cb) = (
                (
                    (ia.full_width as f64 - 1.0) / 2.0,
                    (ia.full_height as f64 - 1.0) / 2.0,
                ),
                (
                    (ib.full_width as f64 - 1.0) / 2.0,
                    (ib.full_height as f64 - 1.0) / 2.0,
                ),
            );
            // Stay 2 working pixels inside both images (the blur's replicated border).
            let (u_lo, u_hi) = (2, wa.saturating_sub(2));
            for v in (2..ha.saturating_sub(2)).step_by(step) {
                let (u0, u1) = if ka.has_distortion() || kb.has_distortion() {
                    (u_lo, u_hi)
                } else {
                    match pinhole_span(&m, &ka, &kb, v as f64, (wb, hb)) {
                        // The first pixel of the row's grid at or after lo, as the full loop has it.
                        Some((lo, hi)) => (
                            u_lo + lo.saturating_sub(u_lo).div_ceil(step) * step,
                            hi.min(u_hi),
                        ),
                        None => continue,
                    }
                };
                for u in (u0..u1).step_by(step) {
                    let r: DVec3 = m * ka.unproject(u as f64, v as f64);
                    let Some((x, y)) = kb.project(r) else {
                        continue;
                    };
                    if !(x >= 2.0 && y >= 2.0 && x <= (wb - 3) as f64 && y <= (hb - 3) as f64) {
                        continue;
                    }
                    // A circular fisheye's surround and soft rim are not the scene's colours.
                    if !(ka.sees(u as f64, v as f64, 2.0) && kb.sees(x, y, 2.0)) {
                        continue;
                    }
                    let mut d = [0.0f32; 3];
                    let mut ok = true;
                    for c in 0..nc {
                        let va = ia.channels[c].get(u, v);
                        let vb = ib.channels[c].bilinear(x as f32, y as f32).unwrap_or(0.0);
                        if !(va > VALID.0 && va < VALID.1 && vb > VALID.0 && vb < VALID.1) {
                            ok = false;
                            break;
                        }
                        d[c] = logs[a][c][v * wa + u] - vb.ln();
                    }
                    if !ok {
                        continue;
                    }
                    // Radii in full-resolution pixels (working pixel centres map back by
                    // u_full = s (u + ½) − ½).
                    let rho2 = |uu: f64, vv: f64, s: f64, c: (f64, f64), inv: f64| {
                        let (fu, fv) = (s * (uu + 0.5) - 0.5, s * (vv + 0.5) - 0.5);
                        ((fu - c.0).powi(2) + (fv - c.1).powi(2)) * inv
                    };
                    let (p2a, p2b) = (
                        rho2(u as f64, v as f64, sa, ca, inv_a),
                        rho2(x, y, sb, cb, inv_b),
                    );
                    let phi = |p2: f64| [p2, p2 * p2, p2 * p2 * p2];
                    let (fa, fb) = (phi(p2a), phi(p2b));
                    out.push(Sample {
                        a: a as u32,
                        b: b as u32,
                        d,
                        dphi: [0, 1, 2].map(|t| (fa[t] - fb[t]) as f32),
                    });
                }
            }
        }
    }
    out
}

/// One sample's `w z zᵀ` (lower triangle, rows 0..NZ) and `w y z` (row NZ) into a run's sums; NZ
/// a constant so the loops unroll (the estimate's inner loop).
#[inline(always)]
fn add_sample<const NZ: usize>(r: &mut [[f64; 4]; 5], w: f64, y: f64, z: &[f64; 4]) {
    for p in 0..NZ {
        let wz = w * z[p];
        r[NZ][p] += wz * y;
        for q in 0..=p {
            r[p][q] += wz * z[q];
        }
    }
}

/// For a pinhole pair: the source pixels `[lo, hi)` of row `v` that can project into the target
/// window `[2, w_b − 3] × [2, h_b − 3]` in front of it, or `None`. The ray `m K_a⁻¹ (u, v, 1)` is
/// affine in u, so each condition (`r_z > 0` and the four window sides, each `α·r ≥ 0`) holds on a
/// half-line; their intersection is widened by a pixel and the per-pixel test still decides.
fn pinhole_span(
    m: &glam::DMat3,
    ka: &Intrinsics,
    kb: &Intrinsics,
    v: f64,
    (wb, hb): (usize, usize),
) -> Option<(usize, usize)> {
    let base = *m * DVec3::new(-ka.cx / ka.f, (v - ka.cy) / ka.f, 1.0);
    let q = m.x_axis / ka.f;
    let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
    let (x0, x1, y0, y1) = (2.0, (wb as f64) - 3.0, 2.0, (hb as f64) - 3.0);
    let conds = [
        DVec3::Z,
        DVec3::new(kb.f, 0.0, kb.cx - x0),
        DVec3::new(-kb.f, 0.0, x1 - kb.cx),
        DVec3::new(0.0, kb.f, kb.cy - y0),
        DVec3::new(0.0, -kb.f, y1 - kb.cy),
    ];
    for alpha in conds {
        // α·(base + u q) ≥ 0.
        let (a, b) = (alpha.dot(base), alpha.dot(q));
        if b > 0.0 {
            lo = lo.max(-a / b);
        } else if b < 0.0 {
            hi = hi.min(-a / b);
        } else if a < 0.0 {
            return None;
        }
    }
    let (lo, hi) = ((lo - 1.0).floor().max(0.0), (hi + 2.0).floor());
    (lo < hi).then(|| (lo as usize, hi.min(1e9) as usize))
}

/// Estimates gains (per channel of `imgs`: 1 for luminance, 3 for RGB) and, if enabled, the
/// vignetting, from the overlaps of `pairs` at the cameras `cams`.
pub fn estimate(
    imgs: &[WorkingImage],
    cams: &CameraSet,
    pairs: &[[usize; 2]],
    opts: &PhotometricOptions,
) -> Result<PhotometricModel> {
    let n = imgs.len();
    cams.check_count(n)?;
    if opts.base_image >= n {
        return Err(Error::BadOption(format!(
            "base image {} does not exist (there are {n})",
            opts.base_image
        )));
    }
    let nc = imgs.iter().map(|w| w.channels.len()).min().unwrap_or(0);
    if !(nc == 1 || nc == 3) {
        return Err(Error::BadOption(
            "photometric estimation needs 1 (luminance) or 3 (RGB) channels per image".into(),
        ));
    }
    let samples = collect_samples(imgs, cams, pairs, nc);
    let mut model = PhotometricModel::identity(n);
    model.samples = samples.len();
    model.vignetting = opts.fixed_vignetting;
    if samples.len() < 50 {
        return Ok(model);
    }
    let u = Unknowns::new(n, nc, opts);
    let mut gamma = vec![0.0f64; u.n_gamma];
    let mut beta = opts.fixed_vignetting;
    let mut delta = [f64::INFINITY; 3];
    // Residuals of the samples, `nc` per sample, at the estimate of the last pass.
    let mut resid: Vec<f64> = Vec::new();
    for pass in 0..opts.passes.max(1) {
        let first = pass == 0;
        let (mut a, rhs, heavy, total) =
            u.normal_equations(&samples, &beta, (!first).then_some(&resid[..]), &delta);
        u.add_priors(&mut a, samples.len());
        let x = a.solve(&rhs)?;
        gamma.copy_from_slice(&x[..u.n_gamma]);
        if u.nb > 0 {
            beta.copy_from_slice(&x[u.n_gamma..]);
        }
        model.downweighted = if first {
            0.0
        } else {
            heavy as f64 / total.max(1) as f64
        };
        if pass + 1 == opts.passes.max(1) {
            break;
        }
        // The residuals at the new estimate (the next pass's weights) and, per channel, the Huber
        // scale from their median absolute deviation.
        resid = u.residuals(&samples, &gamma, &beta);
        delta = u.huber_scales(&resid);
    }
    for i in 0..n {
        if let Some(v) = u.var[i] {
            let mut g = [0.0; 3];
            for (k, gk) in g.iter_mut().enumerate() {
                *gk = gamma[v * nc + k.min(nc - 1)].exp();
            }
            model.gains[i] = g;
        }
    }
    model.vignetting = beta;
    Ok(model)
}

/// The unknowns of the photometric fit: the log gain γ_{i,c} of every photo but the base at
/// `var[i]·nc + c`, then (if estimated) the `nb` vignetting coefficients β.
struct Unknowns {
    var: Vec<Option<usize>>,
    nc: usize,
    nb: usize,
    n_gamma: usize,
    n: usize,
}

/// Per channel, the sums of one run of samples: rows 0..nz the lower triangle of Σ w z zᵀ, row nz
/// Σ w y z, with z = (1, Δφ).
type RunSums = [[[f64; 1 + VIGNETTING_TERMS]; 2 + VIGNETTING_TERMS]; 3];

impl Unknowns {
    fn new(n: usize, nc: usize, opts: &PhotometricOptions) -> Self {
        let mut k = 0;
        let var = (0..n)
            .map(|i| {
                (i != opts.base_image).then(|| {
                    k += 1;
                    k - 1
                })
            })
            .collect();
        Self {
            var,
            nc,
            nb: if opts.vignetting { VIGNETTING_TERMS } else { 0 },
            n_gamma: (n - 1) * nc,
            n,
        }
    }

    fn dim(&self) -> usize {
        self.n_gamma + self.nb
    }

    /// The IRLS normal equations `(A, b)` at vignetting `beta`: Huber weights from the last
    /// pass's residuals `resid` and scales `delta` (none in the first pass, where δ = ∞). Also
    /// counts the down-weighted terms and all terms. Every sample's row is (+1 at γ_a, −1 at
    /// γ_b, Δφ at β): z = (1, Δφ) and the target are accumulated per run of samples of one
    /// direction (they come grouped), then each run's small sums are spread into the system.
    fn normal_equations(
        &self,
        samples: &[Sample],
        beta: &[f64; VIGNETTING_TERMS],
        resid: Option<&[f64]>,
        delta: &[f64; 3],
    ) -> (SymmetricSystem, Vec<f64>, usize, usize) {
        let (nc, nb) = (self.nc, self.nb);
        let dim = self.dim();
        let mut a = SymmetricSystem::zeros(dim);
        let mut rhs = vec![0.0f64; dim];
        let (mut heavy, mut total) = (0usize, 0usize);
        let nz = 1 + nb;
        let mut run: RunSums = [[[0.0f64; 1 + VIGNETTING_TERMS]; 2 + VIGNETTING_TERMS]; 3];
        let mut cur: Option<(u32, u32)> = None;
        for (k, s) in samples.iter().enumerate() {
            if cur != Some((s.a, s.b)) {
                if let Some((pa, pb)) = cur {
                    self.spread_run(&mut run, pa, pb, &mut a, &mut rhs);
                }
                cur = Some((s.a, s.b));
            }
            let vig: f64 = (0..3).map(|t| beta[t] * s.dphi[t] as f64).sum();
            let z = [1.0, s.dphi[0] as f64, s.dphi[1] as f64, s.dphi[2] as f64];
            for (c, r) in run.iter_mut().enumerate().take(nc) {
                // residual r = d − (γ_a − γ_b) − β·Δφ (from the last pass); unknown coefficients
                // x: (+1, −1, Δφ).
                let d = s.d[c] as f64;
                let res = resid.map_or(0.0, |r| r[k * nc + c]);
                let w = if res.abs() <= delta[c] {
                    1.0
                } else {
                    heavy += 1;
                    delta[c] / res.abs()
                };
                total += 1;
                // Target: d − β_fixed·Δφ when β is held.
                let y = if nb == 0 { d - vig } else { d };
                match nz {
                    1 => add_sample::<1>(r, w, y, &z),
                    _ => add_sample::<{ 1 + VIGNETTING_TERMS }>(r, w, y, &z),
                }
            }
        }
        if let Some((pa, pb)) = cur {
            self.spread_run(&mut run, pa, pb, &mut a, &mut rhs);
        }
        (a, rhs, heavy, total)
    }

    /// Adds one run's sums (the samples of photos `pa` → `pb`) into the system and clears them.
    fn spread_run(
        &self,
        run: &mut RunSums,
        pa: u32,
        pb: u32,
        a: &mut SymmetricSystem,
        rhs: &mut [f64],
    ) {
        let (nc, nb, n_gamma) = (self.nc, self.nb, self.n_gamma);
        let nz = 1 + nb;
        let (va, vb) = (self.var[pa as usize], self.var[pb as usize]);
        for (c, r) in run.iter_mut().enumerate().take(nc) {
            // Unknown index and sign of z's entry 0 (the gains), entries 1.. are β.
            let gi = [
                va.map(|v| (v * nc + c, 1.0)),
                vb.map(|v| (v * nc + c, -1.0)),
            ];
            let sum = |p: usize, q: usize| r[p.max(q)][p.min(q)];
            for (ip, sp) in gi.iter().flatten() {
                rhs[*ip] += sp * r[nz][0];
                for (iq, sq) in gi.iter().flatten() {
                    a.add(*ip, *iq, sp * sq * sum(0, 0));
                }
                for t in 0..nb {
                    a.add(*ip, n_gamma + t, sp * sum(0, 1 + t));
                    a.add(n_gamma + t, *ip, sp * sum(0, 1 + t));
                }
            }
            for t in 0..nb {
                rhs[n_gamma + t] += r[nz][1 + t];
                for u in 0..nb {
                    a.add(n_gamma + t, n_gamma + u, sum(1 + t, 1 + u));
                }
            }
            *r = [[0.0; 4]; 5];
        }
    }

    /// Weak priors: gains towards 1 (one sample's weight per 1000 of the mean per image), β
    /// towards 0, so an image with no usable overlap keeps 1 and the system stays definite.
    fn add_priors(&self, a: &mut SymmetricSystem, samples: usize) {
        let nc = self.nc;
        let per_image = (samples * nc) as f64 / self.n as f64;
        for i in 0..self.n_gamma {
            a.add(i, i, 1e-3 * per_image + 1e-9);
        }
        for t in 0..self.nb {
            let i = self.n_gamma + t;
            a.add(i, i, 1e-6 * (samples * nc) as f64 + 1e-9);
        }
    }

    /// Every sample's residual per channel at the estimate `gamma`, `beta`.
    fn residuals(&self, samples: &[Sample], gamma: &[f64], beta: &[f64; 3]) -> Vec<f64> {
        let nc = self.nc;
        let mut resid = Vec::with_capacity(samples.len() * nc);
        for s in samples {
            let vig: f64 = (0..3).map(|t| beta[t] * s.dphi[t] as f64).sum();
            for c in 0..nc {
                let ga = self.var[s.a as usize].map_or(0.0, |v| gamma[v * nc + c]);
                let gb = self.var[s.b as usize].map_or(0.0, |v| gamma[v * nc + c]);
                resid.push(s.d[c] as f64 - (ga - gb) - vig);
            }
        }
        resid
    }

    /// Per channel, the Huber scale from the median absolute residual.
    fn huber_scales(&self, resid: &[f64]) -> [f64; 3] {
        let nc = self.nc;
        let mut delta = [f64::INFINITY; 3];
        for (c, dc) in delta.iter_mut().enumerate().take(nc) {
            let mut res: Vec<f32> = resid[c..]
                .iter()
                .step_by(nc)
                .map(|r| r.abs() as f32)
                .collect();
            let mid = res.len() / 2;
            let (_, med, _) = res.select_nth_unstable_by(mid, f32::total_cmp);
            *dc = (1.345 * 1.4826 * *med as f64).max(1e-4);
        }
        delta
    }
}

/// The colour version of the aligner's model, for rendering: per-channel gains of `images` (any
/// size; reduced internally) at the cameras `cams`, with the vignetting `cams` carries held fixed
/// (the same compensation the alignment used), written into a copy of `cams`. Pairs are `cams`'
/// adjacency, or derived from view overlap.
pub fn estimate_colour(images: &[RgbaImage], cams: &CameraSet) -> Result<CameraSet> {
    cams.check_count(images.len())?;
    let pairs = cams.pairs()?;
    // Describe the cameras at the size of the images given (render copies may be larger).
    let s = images[0].width as f64 / cams.images[0].width as f64;
    let mut scaled = cams.clone();
    scaled.intrinsics = cams.intrinsics.scaled(s);
    for (e, img) in scaled.images.iter_mut().zip(images) {
        (e.width, e.height) = (img.width, img.height);
    }
    let working: Vec<WorkingImage> = images
        .iter()
        .map(|img| WorkingImage::from_rgba(img, PHOTO_MAX_SIDE))
        .collect();
    let opts = PhotometricOptions {
        vignetting: false,
        fixed_vignetting: cams.vignetting.unwrap_or([0.0; VIGNETTING_TERMS]),
        base_image: 0,
        ..Default::default()
    };
    let m = estimate(&working, &scaled, &pairs, &opts)?;
    let mut out = cams.clone();
    m.store(&mut out);
    Ok(out)
}

/// Longer side of the reduced images photometric models are estimated from.
pub const PHOTO_MAX_SIDE: usize = 200;
