//! The earlier, *local* method (the baseline the global method is measured against).
//!
//! For every adjacent pair `(a, b)` an 8-parameter homography `M_ab` (`x_b ~ M_ab x_a`, full-resolution
//! pixels) is estimated by direct dense registration of the band-pass luminance: Levenberg–Marquardt
//! over the 8 parameters, coarse-to-fine on the same [`Pyramid`] levels and filter as [`crate::align`],
//! initialised from `K R_b R_aᵀ K⁻¹` of the initial cameras. The residual is one-directional,
//! `e(x) = L_b(W(x)) − L_a(x)` over the pixels x of `a` whose warp lands inside `b`.
//!
//! **Lens distortion** (k1, k2 of [`crate::geometry::camera::Intrinsics`]) is ignored here: a homography is a
//! pinhole-to-pinhole map, and this baseline is kept as it was measured. Use the global method for
//! photos through a distorting lens.
//!
//! **Parametrisation.** Internally the pair is registered in coordinates normalised by the initial
//! intrinsics, `G = K₀⁻¹ M K₀` with `G₂₂ = 1`; the 8 free parameters are the other entries of G
//! (row-major). At pyramid level `l` the pixel homography is `M_l = K₀,l G K₀,l⁻¹`, which equals
//! `S_l M S_l⁻¹` with `S_l = [[s, 0, (s−1)/2], [0, s, (s−1)/2], [0, 0, 1]]` (`s = 2⁻ˡ`, from the
//! pixel-centre convention `c_l = s(c + ½) − ½`); see [`homography_to_level`]. So G needs no rescaling
//! between levels, and its entries are O(1), which keeps the 8×8 normal equations well conditioned.
//!
//! **Rotation extraction** (closed form): `R_ab ≈ K⁻¹ M_ab K`, scaled to determinant 1, then the
//! nearest rotation in the Frobenius norm — the orthogonal factor of the polar decomposition, computed
//! by Newton's iteration `X ← (X + X⁻ᵀ)/2` ([`nearest_rotation`]). With `estimate_focal` the focal
//! length is first estimated from all homographies by Szeliski & Shum's formulas
//! ([`focal_from_homography`]; median over pairs) and that K is used.
//!
//! **Chaining:** absolute rotations follow a breadth-first spanning tree from the base image
//! (`R_b = R_ab R_a` along each tree edge); the base keeps its initial rotation. Pairs not in the tree
//! are estimated but unused — which is exactly where the loop fails to close ([`crate::graph::loops`]).
//!
//! **Failed pairs** do not abort the run. A pair is left out when its initial rotation cannot be
//! parametrised (near 90°), when fewer than [`MIN_TERMS`] pixels overlap on every level, when the fit
//! is not finite, when its normalised residual (residual over signal power in the overlap) exceeds
//! [`LocalOptions::max_objective_ratio`] × the median over the pairs, when `K⁻¹ M K` is degenerate or mirrored (det ≤ 0: no rotation), or when the
//! extracted rotation is more than [`LocalOptions::max_rotation_change_deg`] away from the initial
//! cameras' (a fit that slid over sky or water, whose residual is small for any warp). Failed pairs
//! are listed in [`LocalResult::failed`] and, by image names, in the output's `failed_pairs`;
//! the output adjacency holds only the pairs that were used (so `fits`, `relative` and
//! `cameras.adjacency` stay index-aligned). The spanning tree is built over the remaining graph. An
//! image it no longer reaches **keeps its initial rotation** and is marked (per image
//! `"unreachable": true` and `"weakly_constrained": true`; `"unreachable_images"` lists
//! the names): keeping it, rather than dropping it, keeps image indices stable for callers that pair
//! the output with the input photos (rendering, loop figures).

use glam::{DMat3, DVec3};

use crate::cameras::{
    check_input, AlignReport, CameraSet, CheckedInput, LocalSummary, Method, PhotoStats,
};
use crate::error::{Error, Result};
use crate::geometry::camera::Intrinsics;
use crate::geometry::rotation::{angle_of, mat_to_quat, quat_to_mat};
use crate::graph::loops::bfs_tree;
use crate::imaging::image::{GradPlane, Plane};
use crate::imaging::pyramid::{resolve_levels, BandPass, Pyramid};

/// Settings of the local method. Defaults mirror [`crate::align::AlignOptions`] where they overlap.
#[derive(Clone, Debug, PartialEq)]
pub struct LocalOptions {
    /// Pyramid levels (None: automatic, coarsest side ≥ `min_level_side`).
    pub levels: Option<usize>,
    pub min_level_side: usize,
    /// Finest level registered (0 = full resolution).
    pub finest_level: usize,
    /// Maximum LM iterations per level and pair.
    pub max_iterations: usize,
    /// Relative decrease of the mean squared residual below which a level has converged.
    pub tolerance: f64,
    pub band_pass: BandPass,
    /// Sampling stride on every level (1 = every pixel).
    pub stride: usize,
    /// The image whose (initial) rotation defines the world frame and roots the spanning tree.
    pub base_image: usize,
    /// Estimate f from the homographies (Szeliski–Shum) instead of keeping the initial f.
    pub estimate_focal: bool,
    /// Initial Marquardt damping (relative to the diagonal).
    pub initial_damping: f64,
    /// A pair whose normalised residual (final mean squared residual over the mean squared
    /// band-passed signal of the overlap, see [`PairFit::signal`]) exceeds this multiple of the
    /// median over the registered pairs is treated as failed (`f64::INFINITY` disables the test).
    pub max_objective_ratio: f64,
    /// A pair whose extracted relative rotation differs from the initial cameras' `R_b R_aᵀ` by more
    /// than this many degrees is treated as failed: far beyond the pyramid's capture range, such a
    /// fit has slid along texture-poor regions (sky, water) rather than registered them.
    pub max_rotation_change_deg: f64,
}

/// Fewest residual terms for a pyramid level to be registered (and for a pair to count as overlapping).
pub const MIN_TERMS: u64 = 16;

impl Default for LocalOptions {
    fn default() -> Self {
        Self {
            levels: None,
            min_level_side: 24,
            finest_level: 0,
            max_iterations: 30,
            tolerance: 1e-6,
            band_pass: BandPass::default(),
            stride: 1,
            base_image: 0,
            estimate_focal: false,
            initial_damping: 1e-3,
            max_objective_ratio: 5.0,
            max_rotation_change_deg: 10.0,
        }
    }
}

/// One pair's registration.
#[derive(Clone, Debug, PartialEq)]
pub struct PairFit {
    /// `[a, b]`, `a < b`; the homography maps pixels of a to pixels of b.
    pub pair: [usize; 2],
    /// `M_ab` in full-resolution pixels, scaled so `M₂₂`-equivalent normalisation `G₂₂ = 1`.
    pub homography: DMat3,
    /// Mean squared band-passed residual at the finest level, and the number of terms.
    pub objective: f64,
    pub terms: u64,
    /// Mean squared band-passed signal over the same terms (how much texture the overlap has).
    pub signal: f64,
    /// LM iterations over all levels.
    pub iterations: usize,
}

/// An adjacent pair that could not be registered and was left out of the chain.
#[derive(Clone, Debug, PartialEq)]
pub struct FailedPair {
    /// `[a, b]` as in the input adjacency.
    pub pair: [usize; 2],
    /// Why, in words (also in the report's `failed_pairs`).
    pub reason: String,
}

/// Output of [`align_local`].
#[derive(Clone, Debug)]
pub struct LocalResult {
    /// The cameras, with the local method's report. Its adjacency holds only the pairs used.
    pub cameras: CameraSet,
    /// Per used pair (in `cameras.adjacency` order) the registration.
    pub fits: Vec<PairFit>,
    /// Per used pair the extracted relative rotation `R_ab` (`≈ R_b R_aᵀ`).
    pub relative: Vec<DMat3>,
    /// The Szeliski–Shum focal estimate (when it could be formed), full-resolution pixels.
    pub focal_estimate: Option<f64>,
    /// Pairs left out (see the module doc).
    pub failed: Vec<FailedPair>,
    /// Images the spanning tree over the used pairs does not reach; they keep their initial rotation.
    pub unreachable: Vec<usize>,
}

/// Pixel homography at level 0 → the same homography at level `level`, with the pixel-centre
/// convention `x_l = s(x + ½) − ½`: `M_l = S M S⁻¹`, `S = [[s,0,(s−1)/2],[0,s,(s−1)/2],[0,0,1]]`.
pub fn homography_to_level(m: DMat3, level: usize) -> DMat3 {
    let s = 0.5f64.powi(level as i32);
    let t = (s - 1.0) / 2.0;
    let sm = DMat3::from_cols(
        DVec3::new(s, 0.0, 0.0),
        DVec3::new(0.0, s, 0.0),
        DVec3::new(t, t, 1.0),
    );
    sm * m * sm.inverse()
}

/// `K` as a matrix.
pub fn k_matrix(k: &Intrinsics) -> DMat3 {
    DMat3::from_cols(
        DVec3::new(k.f, 0.0, 0.0),
        DVec3::new(0.0, k.f, 0.0),
        DVec3::new(k.cx, k.cy, 1.0),
    )
}

/// The 8 parameters (row-major, `G₂₂ = 1` implied) → matrix.
pub fn params_to_mat(g: &[f64; 8]) -> DMat3 {
    DMat3::from_cols(
        DVec3::new(g[0], g[3], g[6]),
        DVec3::new(g[1], g[4], g[7]),
        DVec3::new(g[2], g[5], 1.0),
    )
}

/// Matrix → the 8 parameters after scaling to `G₂₂ = 1`; `None` when `G₂₂` is not safely positive
/// (the pair's rotation is near 90° or the matrix is degenerate).
pub fn mat_to_params(m: DMat3) -> Option<[f64; 8]> {
    let s = m.z_axis.z;
    if !(s.is_finite()
        && s > 1e-3
            * m.to_cols_array()
                .iter()
                .map(|v| v.abs())
                .fold(0.0, f64::max))
    {
        return None;
    }
    let m = m * (1.0 / s);
    Some([
        m.x_axis.x, m.y_axis.x, m.z_axis.x, m.x_axis.y, m.y_axis.y, m.z_axis.y, m.x_axis.z,
        m.y_axis.z,
    ])
}

/// Target point `(X, Y)` and its derivatives `[∂X/∂g, ∂Y/∂g]`.
pub type WarpJacobian = ((f64, f64), [[f64; 8]; 2]);

/// Warp of the normalised point `n = (nx, ny, 1)` by `G`: returns `(X, Y)` (normalised, in the target)
/// and `∂(X, Y)/∂g` for the 8 parameters. `None` when the point maps behind the target camera.
///
/// With `n' = G n`, `D = n'_z`, `X = n'_x / D`, `Y = n'_y / D`:
/// `∂X/∂(g₀, g₁, g₂) = (nx, ny, 1)/D`, `∂X/∂(g₆, g₇) = −X (nx, ny)/D`, and likewise Y with `g₃..g₅`.
#[inline]
pub fn warp_jacobian(g: &[f64; 8], nx: f64, ny: f64) -> Option<WarpJacobian> {
    let d = g[6] * nx + g[7] * ny + 1.0;
    if d <= 1e-9 {
        return None;
    }
    let id = 1.0 / d;
    let x = (g[0] * nx + g[1] * ny + g[2]) * id;
    let y = (g[3] * nx + g[4] * ny + g[5]) * id;
    let (a, b) = (nx * id, ny * id);
    let jx = [a, b, id, 0.0, 0.0, 0.0, -x * a, -x * b];
    let jy = [0.0, 0.0, 0.0, a, b, id, -y * a, -y * b];
    Some(((x, y), [jx, jy]))
}

struct Sums {
    sse: f64,
    /// Σ of the squared band-passed signal (mean of both images) over the terms.
    energy: f64,
    count: u64,
    h: [[f64; 8]; 8],
    g: [f64; 8],
}

/// Residual sums (and, with `normal`, the Gauss–Newton system) of one direction at one level.
fn accumulate(
    src: &GradPlane,
    dst: &GradPlane,
    k: &Intrinsics,
    g: &[f64; 8],
    stride: usize,
    normal: bool,
) -> Sums {
    let mut s = Sums {
        sse: 0.0,
        energy: 0.0,
        count: 0,
        h: [[0.0; 8]; 8],
        g: [0.0; 8],
    };
    let (w, h) = (src.width, src.height);
    for v in (0..h).step_by(stride) {
        for u in (0..w).step_by(stride) {
            let nx = (u as f64 - k.cx) / k.f;
            let ny = (v as f64 - k.cy) / k.f;
            let Some(((x, y), j)) = warp_jacobian(g, nx, ny) else {
                continue;
            };
            let (px, py) = (k.f * x + k.cx, k.f * y + k.cy);
            let Some([lb, gx, gy]) = dst.sample(px as f32, py as f32) else {
                continue;
            };
            let la = src.data[v * w + u][0] as f64;
            let e = lb as f64 - la;
            s.sse += e * e;
            s.energy += 0.5 * (la * la + lb as f64 * lb as f64);
            s.count += 1;
            if normal {
                let (gx, gy) = (gx as f64 * k.f, gy as f64 * k.f);
                let mut d = [0.0; 8];
                for p in 0..8 {
                    d[p] = gx * j[0][p] + gy * j[1][p];
                }
                for p in 0..8 {
                    s.g[p] += d[p] * e;
                    for q in p..8 {
                        s.h[p][q] += d[p] * d[q];
                    }
                }
            }
        }
    }
    if normal {
        for p in 0..8 {
            for q in 0..p {
                s.h[p][q] = s.h[q][p];
            }
        }
    }
    s
}

/// Solves the symmetric 8×8 system by Cholesky; `None` when not positive definite.
fn solve8(a: &[[f64; 8]; 8], b: &[f64; 8]) -> Option<[f64; 8]> {
    let mut l = [[0.0; 8]; 8];
    for i in 0..8 {
        for j in 0..=i {
            let mut s = a[i][j];
            for k in 0..j {
                s -= l[i][k] * l[j][k];
            }
            if i == j {
                if s.is_nan() || s <= 0.0 {
                    return None;
                }
                l[i][i] = s.sqrt();
            } else {
                l[i][j] = s / l[j][j];
            }
        }
    }
    let mut y = [0.0; 8];
    for i in 0..8 {
        let mut s = b[i];
        for k in 0..i {
            s -= l[i][k] * y[k];
        }
        y[i] = s / l[i][i];
    }
    let mut x = [0.0; 8];
    for i in (0..8).rev() {
        let mut s = y[i];
        for k in i + 1..8 {
            s -= l[k][i] * x[k];
        }
        x[i] = s / l[i][i];
    }
    Some(x)
}

/// Registers one pair coarse-to-fine. `g` is `K₀⁻¹ M K₀` (8 parameters); returns the refined
/// parameters, the finest level's mean squared residual, term count and mean squared signal, and the
/// iterations used.
fn register_pair(
    pa: &Pyramid,
    pb: &Pyramid,
    k0: &Intrinsics,
    mut g: [f64; 8],
    opts: &LocalOptions,
) -> PairOutcome {
    let levels = pa.levels.len();
    let mut iters = 0;
    let (mut obj, mut cnt, mut signal) = (f64::INFINITY, 0, 0.0);
    for l in (opts.finest_level..levels).rev() {
        let k = k0.at_level(l);
        let (src, dst) = (&pa.levels[l], &pb.levels[l]);
        let mut mu = opts.initial_damping;
        let mut cur = accumulate(src, dst, &k, &g, opts.stride, true);
        if cur.count < MIN_TERMS {
            continue;
        }
        for _ in 0..opts.max_iterations {
            iters += 1;
            let cur_obj = cur.sse / cur.count as f64;
            let mut accepted = None;
            for _ in 0..8 {
                let mut a = cur.h;
                for p in 0..8 {
                    a[p][p] += mu * cur.h[p][p].max(1e-12);
                }
                let neg_g = cur.g.map(|v| -v);
                let Some(step) = solve8(&a, &neg_g) else {
                    mu *= 10.0;
                    continue;
                };
                let mut trial = g;
                for p in 0..8 {
                    trial[p] += step[p];
                }
                let t = accumulate(src, dst, &k, &trial, opts.stride, false);
                if t.count >= MIN_TERMS && t.sse / (t.count as f64) < cur_obj {
                    accepted = Some((trial, t.sse / t.count as f64));
                    mu = (mu / 10.0).max(1e-9);
                    break;
                }
                mu *= 10.0;
            }
            let Some((trial, new_obj)) = accepted else {
                break;
            };
            g = trial;
            cur = accumulate(src, dst, &k, &g, opts.stride, true);
            if (cur_obj - new_obj) < opts.tolerance * cur_obj {
                break;
            }
        }
        obj = cur.sse / cur.count.max(1) as f64;
        signal = cur.energy / cur.count.max(1) as f64;
        cnt = cur.count;
    }
    (g, obj, cnt, signal, iters)
}

/// Refined parameters, objective, terms, signal, iterations (see [`register_pair`]).
type PairOutcome = ([f64; 8], f64, u64, f64, usize);

/// Nearest rotation to `m` (Frobenius norm): `m` is scaled to determinant 1 (error if det ≤ 0), then
/// the orthogonal factor of its polar decomposition is found by Newton's iteration
/// `X ← (X + X⁻ᵀ)/2`, which converges quadratically for any non-singular start.
pub fn nearest_rotation(m: DMat3) -> Result<DMat3> {
    let det = m.determinant();
    if !(det.is_finite() && det > 1e-300) {
        return Err(Error::Diverged(format!(
            "a pairwise homography is degenerate or mirrored (det {det:e}); the pair does not \
             overlap enough to register"
        )));
    }
    let mut x = m * (1.0 / det.cbrt());
    for _ in 0..50 {
        let next = (x + x.inverse().transpose()) * 0.5;
        let change = (next - x)
            .to_cols_array()
            .iter()
            .map(|v| v.abs())
            .sum::<f64>();
        x = next;
        if change < 1e-15 {
            break;
        }
    }
    Ok(x)
}

/// Szeliski–Shum focal estimates from a pixel homography `M` (`x_b ~ M x_a`), with the principal
/// point `(cx, cy)` removed first. Writing `M` row-major as `m₀..m₈`:
/// `f_a² = −m₂m₅ / (m₀m₃ + m₁m₄)` or `(m₅² − m₂²) / (m₀² + m₁² − m₃² − m₄²)` (rows of `K_b⁻¹MK_a`
/// orthogonal / of equal length), `f_b² = −(m₀m₁ + m₃m₄) / (m₆m₇)` or
/// `(m₀² + m₃² − m₁² − m₄²) / (m₇² − m₆²)` (columns). Of each pair of formulas the one with the larger
/// denominator is used. Returns `(f_a, f_b)`, either `None` when it cannot be formed.
pub fn focal_from_homography(m: DMat3, cx: f64, cy: f64) -> (Option<f64>, Option<f64>) {
    let t = DMat3::from_cols(DVec3::X, DVec3::Y, DVec3::new(-cx, -cy, 1.0));
    let c = t * m * t.inverse();
    let c = c
        * (1.0
            / c.to_cols_array()
                .iter()
                .map(|v| v.abs())
                .fold(0.0, f64::max));
    let r = |i: usize, j: usize| c.col(j)[i];
    let (m0, m1, m2, m3, m4, m5, m6, m7) = (
        r(0, 0),
        r(0, 1),
        r(0, 2),
        r(1, 0),
        r(1, 1),
        r(1, 2),
        r(2, 0),
        r(2, 1),
    );
    let pick = |n1: f64, d1: f64, n2: f64, d2: f64| {
        let f2 = if d1.abs() > d2.abs() {
            n1 / d1
        } else {
            n2 / d2
        };
        (f2.is_finite() && f2 > 0.0).then(|| f2.sqrt())
    };
    let fa = pick(
        -m2 * m5,
        m0 * m3 + m1 * m4,
        m5 * m5 - m2 * m2,
        m0 * m0 + m1 * m1 - m3 * m3 - m4 * m4,
    );
    let fb = pick(
        -(m0 * m1 + m3 * m4),
        m6 * m7,
        m0 * m0 + m3 * m3 - m1 * m1 - m4 * m4,
        m7 * m7 - m6 * m6,
    );
    (fa, fb)
}

/// Median of the per-pair geometric means `√(f_a f_b)` (pairs where both could be formed; a pair
/// with only one estimate contributes that one). `None` when no pair gives an estimate.
pub fn estimate_focal(homographies: &[DMat3], cx: f64, cy: f64) -> Option<f64> {
    let mut fs: Vec<f64> = homographies
        .iter()
        .filter_map(|&m| match focal_from_homography(m, cx, cy) {
            (Some(a), Some(b)) => Some((a * b).sqrt()),
            (Some(a), None) | (None, Some(a)) => Some(a),
            _ => None,
        })
        .collect();
    if fs.is_empty() {
        return None;
    }
    fs.sort_by(f64::total_cmp);
    let n = fs.len();
    Some(if n % 2 == 1 {
        fs[n / 2]
    } else {
        0.5 * (fs[n / 2 - 1] + fs[n / 2])
    })
}

/// Relative rotations `R_ab` from pixel homographies, using intrinsics `k`.
pub fn rotations_from_homographies(homographies: &[DMat3], k: &Intrinsics) -> Result<Vec<DMat3>> {
    let km = k_matrix(k);
    let ki = km.inverse();
    homographies
        .iter()
        .map(|&m| nearest_rotation(ki * m * km))
        .collect()
}

/// Chains relative rotations along the breadth-first spanning tree from `base` (which keeps
/// `base_rotation`): `R_b = R_ab R_a` for a tree edge `[a, b]` walked a → b, `R_a = R_abᵀ R_b` when
/// walked b → a. Returns one rotation per image.
pub fn chain_rotations(
    n: usize,
    pairs: &[[usize; 2]],
    relative: &[DMat3],
    base: usize,
    base_rotation: DMat3,
) -> Vec<DMat3> {
    let tree = bfs_tree(n, pairs, base);
    let mut r = vec![DMat3::IDENTITY; n];
    r[base] = base_rotation;
    for &node in &tree.order {
        if let Some((parent, e)) = tree.parent[node] {
            let [a, _] = pairs[e];
            r[node] = if a == parent {
                relative[e] * r[parent]
            } else {
                relative[e].transpose() * r[parent]
            };
        }
    }
    r
}

/// The local method: pairwise homographies by direct registration, closed-form rotations, chained
/// from the base image. `lumas` are luminance planes in the order of `cams.images`. Errors (never
/// panics) on inconsistent input, as [`crate::align::Aligner::new`] does.
pub fn align_local(
    lumas: Vec<Plane>,
    cams: &CameraSet,
    opts: &LocalOptions,
) -> Result<LocalResult> {
    let sizes: Vec<(usize, usize)> = lumas.iter().map(|p| (p.width, p.height)).collect();
    let CheckedInput {
        cams,
        pairs,
        width: w,
        height: h,
        uniform,
    } = check_input(&sizes, cams, opts.base_image)?;
    if !uniform {
        return Err(Error::BadOption(
            "the local method needs photos of one size; use the global method for mixed \
             portrait and landscape shots"
                .into(),
        ));
    }
    let n = lumas.len();
    let k0 = cams.intrinsics;
    let rots: Vec<DMat3> = cams.rotations().iter().map(|&q| quat_to_mat(q)).collect();
    let levels = resolve_levels(opts.levels, w, h, opts.min_level_side, opts.finest_level)?;
    let mut failed: Vec<FailedPair> = Vec::new();
    let todo = parametrisable_pairs(&pairs, &rots, &mut failed);
    let pyr = crate::imaging::pyramid::build_all(&lumas, levels, opts.band_pass);
    let mut fits = register_pairs(&pyr, &todo, &k0, opts, &mut failed);
    reject_unregistered(&mut fits, opts.max_objective_ratio, &mut failed);
    let homs: Vec<DMat3> = fits.iter().map(|f| f.homography).collect();
    let focal_estimate = estimate_focal(&homs, k0.cx, k0.cy);
    let mut k = k0;
    if opts.estimate_focal {
        match focal_estimate {
            Some(f) if f.is_finite() && f > 0.0 => k.f = f,
            _ => {
                return Err(Error::Diverged(
                    "the focal length could not be estimated from the pairwise homographies \
                     (pure pans about the optical axis carry no focal information); run without \
                     focal estimation"
                        .into(),
                ))
            }
        }
    }
    let relative = extract_rotations(&mut fits, &k, &rots, opts, &mut failed);
    failed.sort_by_key(|f| f.pair);
    let used: Vec<[usize; 2]> = fits.iter().map(|f| f.pair).collect();
    let abs = chain_rotations(n, &used, &relative, opts.base_image, rots[opts.base_image]);
    let tree = bfs_tree(n, &used, opts.base_image);
    let unreachable: Vec<usize> = (0..n).filter(|&i| tree.depth[i] == usize::MAX).collect();
    let iterations = fits.iter().map(|f| f.iterations).sum::<usize>();
    let mut out = cams.clone();
    out.intrinsics = k;
    out.adjacency = Some(used);
    for (e, r) in out.images.iter_mut().zip(&abs) {
        e.q = mat_to_quat(*r);
    }
    let names = cams.names();
    for &i in &unreachable {
        let e = &mut out.images[i];
        e.q = cams.images[i].q;
        e.stats = Some(PhotoStats {
            weakly_constrained: true,
            unreachable: true,
            ..Default::default()
        });
    }
    out.report = AlignReport {
        method: Some(Method::Local),
        levels: Some(levels),
        iterations: Some(iterations),
        local: Some(LocalSummary {
            focal_estimate,
            failed_pairs: failed
                .iter()
                .map(|f| crate::cameras::FailedPair {
                    images: [names[f.pair[0]].clone(), names[f.pair[1]].clone()],
                    reason: f.reason.clone(),
                })
                .collect(),
            unreachable_images: unreachable.iter().map(|&i| names[i].clone()).collect(),
        }),
        ..AlignReport::default()
    };
    Ok(LocalResult {
        cameras: out,
        fits,
        relative,
        focal_estimate,
        failed,
        unreachable,
    })
}

/// The pairs whose initial rotation can be parametrised (G₂₂ safely positive), with their
/// starting parameters; the others fail.
fn parametrisable_pairs(
    pairs: &[[usize; 2]],
    rots: &[DMat3],
    failed: &mut Vec<FailedPair>,
) -> Vec<([usize; 2], [f64; 8])> {
    let mut todo = Vec::with_capacity(pairs.len());
    for &[a, b] in pairs {
        match mat_to_params(rots[b] * rots[a].transpose()) {
            Some(g) => todo.push(([a, b], g)),
            None => failed.push(FailedPair {
                pair: [a, b],
                reason: "the initial cameras are about 90° apart (no homography between them)"
                    .into(),
            }),
        }
    }
    todo
}

/// Registers every pair of `todo` (in parallel natively); pairs that do not overlap or give
/// non-finite values fail.
fn register_pairs(
    pyr: &[Pyramid],
    todo: &[([usize; 2], [f64; 8])],
    k0: &Intrinsics,
    opts: &LocalOptions,
    failed: &mut Vec<FailedPair>,
) -> Vec<PairFit> {
    let register =
        |(p, g): &([usize; 2], [f64; 8])| register_pair(&pyr[p[0]], &pyr[p[1]], k0, *g, opts);
    #[cfg(all(feature = "parallel", not(target_arch = "wasm32")))]
    let results: Vec<PairOutcome> = {
        use rayon::prelude::*;
        todo.par_iter().map(register).collect()
    };
    #[cfg(not(all(feature = "parallel", not(target_arch = "wasm32"))))]
    let results: Vec<PairOutcome> = todo.iter().map(register).collect();
    let km = k_matrix(k0);
    let kmi = km.inverse();
    let mut fits = Vec::with_capacity(todo.len());
    for (&(pair, _), (g, obj, cnt, signal, it)) in todo.iter().zip(results) {
        let reason = if cnt < MIN_TERMS || !obj.is_finite() {
            "the images do not overlap on any pyramid level"
        } else if g.iter().any(|v| !v.is_finite()) {
            "the fit produced non-finite values"
        } else {
            fits.push(PairFit {
                pair,
                homography: km * params_to_mat(&g) * kmi,
                objective: obj,
                terms: cnt,
                signal,
                iterations: it,
            });
            continue;
        };
        failed.push(FailedPair {
            pair,
            reason: reason.into(),
        });
    }
    fits
}

/// Robustness: the residual relative to the signal, `ε = mean e² / mean ½(L_a² + L_b²)`
/// (= 2(1 − ρ) for the correlation ρ of equally strong signals; 2 for unrelated ones), much larger
/// than the typical pair's (`max_ratio` × the median) means the fit has locked onto the wrong
/// structure, or onto none (sky, water, where any warp leaves a small absolute residual).
fn reject_unregistered(fits: &mut Vec<PairFit>, max_ratio: f64, failed: &mut Vec<FailedPair>) {
    let norm = |f: &PairFit| {
        if f.signal > 0.0 {
            f.objective / f.signal
        } else {
            f64::INFINITY
        }
    };
    let Some(m) = median(fits.iter().map(norm).collect()) else {
        return;
    };
    let limit = max_ratio * m;
    fits.retain(|f| {
        let e = norm(f);
        let keep = e <= limit;
        if !keep {
            failed.push(FailedPair {
                pair: f.pair,
                reason: format!(
                    "normalised residual {e:.3} is {:.1}× the median over the pairs \
                     ({m:.3}): the fit did not register (texture-poor or mismatched overlap)",
                    e / m
                ),
            });
        }
        keep
    });
}

/// The relative rotation of every fit at intrinsics `k` (closed form, [`nearest_rotation`]); fits
/// that give no rotation, or one too far from the initial cameras' (`rots`), fail.
fn extract_rotations(
    fits: &mut Vec<PairFit>,
    k: &Intrinsics,
    rots: &[DMat3],
    opts: &LocalOptions,
    failed: &mut Vec<FailedPair>,
) -> Vec<DMat3> {
    let kf = k_matrix(k);
    let kfi = kf.inverse();
    let mut relative = Vec::with_capacity(fits.len());
    fits.retain(|f| match nearest_rotation(kfi * f.homography * kf) {
        Ok(r) => {
            let [a, b] = f.pair;
            let change = angle_of(r * (rots[b] * rots[a].transpose()).transpose()).to_degrees();
            if change > opts.max_rotation_change_deg || !change.is_finite() {
                failed.push(FailedPair {
                    pair: f.pair,
                    reason: format!(
                        "the fit turns the pair {change:.1}° away from the initial cameras \
                         (limit {:.1}°)",
                        opts.max_rotation_change_deg
                    ),
                });
                return false;
            }
            relative.push(r);
            true
        }
        Err(_) => {
            failed.push(FailedPair {
                pair: f.pair,
                reason: format!(
                    "K⁻¹MK is degenerate or mirrored (det {:.2e}), not a rotation",
                    (kfi * f.homography * kf).determinant()
                ),
            });
            false
        }
    });
    relative
}

/// Median of finite values (`None` when there are none).
fn median(mut v: Vec<f64>) -> Option<f64> {
    v.retain(|x| x.is_finite());
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    Some(if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::rotation::axis_angle;

    #[test]
    fn warp_jacobian_matches_finite_differences() {
        let g = [1.02, 0.03, 0.4, -0.02, 0.97, -0.1, 0.3, -0.05];
        for (nx, ny) in [(0.1, -0.2), (-0.5, 0.4), (0.0, 0.0)] {
            let (_, j) = warp_jacobian(&g, nx, ny).unwrap();
            for p in 0..8 {
                let h = 1e-6;
                let (mut gp, mut gm) = (g, g);
                gp[p] += h;
                gm[p] -= h;
                let (a, _) = warp_jacobian(&gp, nx, ny).unwrap();
                let (b, _) = warp_jacobian(&gm, nx, ny).unwrap();
                let fd = [(a.0 - b.0) / (2.0 * h), (a.1 - b.1) / (2.0 * h)];
                assert!(
                    (fd[0] - j[0][p]).abs() < 1e-8 && (fd[1] - j[1][p]).abs() < 1e-8,
                    "p={p}: {:?} vs {fd:?}",
                    [j[0][p], j[1][p]]
                );
            }
        }
        assert!(warp_jacobian(&[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, -2.0, 0.0], 1.0, 0.0).is_none());
    }

    #[test]
    fn level_homography_equals_level_intrinsics_form() {
        let k = Intrinsics::centred(500.0, 640, 480);
        let r = axis_angle(DVec3::new(0.1, 1.0, 0.05), 0.5);
        let m0 = k_matrix(&k) * r * k_matrix(&k).inverse();
        for l in 1..4 {
            let kl = k.at_level(l);
            let want = k_matrix(&kl) * r * k_matrix(&kl).inverse();
            let got = homography_to_level(m0, l);
            let d = (want - got)
                .to_cols_array()
                .iter()
                .map(|v| v.abs())
                .fold(0.0, f64::max);
            assert!(d < 1e-9, "level {l}: {got:?} vs {want:?}");
        }
    }

    #[test]
    fn nearest_rotation_recovers_a_perturbed_rotation() {
        let r = axis_angle(DVec3::new(1.0, -2.0, 0.5), 0.8);
        let noisy =
            (r + DMat3::from_cols_array(&[1e-3, -2e-3, 0.0, 5e-4, 0.0, 1e-3, 0.0, 0.0, 2e-3]))
                * 3.0;
        let x = nearest_rotation(noisy).unwrap();
        let orth = (x.transpose() * x - DMat3::IDENTITY)
            .to_cols_array()
            .iter()
            .map(|v| v.abs())
            .fold(0.0, f64::max);
        assert!(orth < 1e-12 && (x.determinant() - 1.0).abs() < 1e-12);
        assert!(crate::geometry::rotation::angle_of(x.transpose() * r) < 3e-3);
        assert!(nearest_rotation(-DMat3::IDENTITY).is_err());
        assert!(nearest_rotation(DMat3::ZERO).is_err());
    }

    #[test]
    fn szeliski_shum_recovers_the_focal_length() {
        let k = Intrinsics::new(612.0, 330.0, 236.0);
        for (axis, ang) in [
            (DVec3::new(0.05, 1.0, 0.02), 0.5),
            (DVec3::new(1.0, 0.3, 0.1), 0.4),
        ] {
            let m = k_matrix(&k) * axis_angle(axis, ang) * k_matrix(&k).inverse() * 1.7;
            let (fa, fb) = focal_from_homography(m, k.cx, k.cy);
            assert!((fa.unwrap() - k.f).abs() < 1e-6, "{fa:?}");
            assert!((fb.unwrap() - k.f).abs() < 1e-6, "{fb:?}");
        }
        let m = k_matrix(&k) * axis_angle(DVec3::Y, 0.5) * k_matrix(&k).inverse();
        assert!((estimate_focal(&[m, m, m], k.cx, k.cy).unwrap() - k.f).abs() < 1e-6);
    }

    #[test]
    fn chaining_follows_the_tree() {
        let truth: Vec<DMat3> = (0..4)
            .map(|i| axis_angle(DVec3::new(0.1, 1.0, 0.0), i as f64 * 0.5))
            .collect();
        let pairs = [[0, 1], [1, 2], [2, 3], [0, 3]];
        let rel: Vec<DMat3> = pairs
            .iter()
            .map(|&[a, b]| truth[b] * truth[a].transpose())
            .collect();
        let got = chain_rotations(4, &pairs, &rel, 0, truth[0]);
        for (g, t) in got.iter().zip(&truth) {
            assert!(crate::geometry::rotation::angle_of(g.transpose() * *t) < 1e-9);
        }
    }
}
