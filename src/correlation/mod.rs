//! One pair's dense-correlation terms: residuals, gradient and Gauss–Newton Hessian blocks.
//!
//! For the direction a → b, every pixel x of image a whose warp `p = π(K R_b R_aᵀ K⁻¹ x)` lands
//! inside image b (and in front of it) gives one term `e = L_a(x) − L_b(p)` of band-passed
//! luminance, L_b sampled bilinearly together with its Sobel gradient.
//!
//! Rotation derivatives use the tangent parametrisation of [`crate::geometry::rotation`]: a step θ rotates
//! a camera by `R ← R (I + 2[θ]×)`, a rotation about a WORLD axis. Because e depends on the two
//! rotations only through `R_b R_aᵀ`, `∂e/∂θ_a = −∂e/∂θ_b`, so one 3-vector per term is enough:
//! `∂e/∂θ_b = R_bᵀ j'` with `j' = 2 f (g_y + ȳ s, −g_x − x̄ s, g_x ȳ − g_y x̄)`, where
//! `(x̄, ȳ) = (r_x/r_z, r_y/r_z)`, `r = R_b R_aᵀ K⁻¹ x`, `g = ∇L_b(p)` and `s = g_x x̄ + g_y ȳ`.
//! The quaternion-space blocks of the seed (`G = Σ e ∂e/∂q`, 4×4 `H`) follow as `B θ`-blocks,
//! [`PairSystem::quaternion_blocks`]; the derivative of e along q itself is zero (R(s q) = s² R(q)).
//!
//! **Lens distortion** ([`crate::geometry::camera`]): the warp becomes
//! `n_d = (x − c)/f → n_u = U(n_d) → r = R_b R_aᵀ (n_u, 1) → n' = (r_x, r_y)/r_z → p = f D(n') + c`.
//! Since `∂p/∂θ = f J_D(n') ∂n'/∂θ`, the rotation formula above holds with `g̃ = J_D(n')ᵀ g` in place
//! of g (and `s̃ = g̃·n'`); the intrinsics derivatives (f, cx, cy, k1, k2, the source side through U
//! included) are those of [`crate::geometry::camera::warp_point`]. Without distortion the pass runs the
//! pinhole instantiation of the loop unchanged.
//!
//! **Fisheye lenses** ([`crate::geometry::Lens`]): `r = R_b R_aᵀ ray_a(n_u)`, `n' = P(r)` through the
//! lens, and `∂e/∂θ_b = R_bᵀ j'` with `j' = 2f (J_Pᵀ g̃) × r` (`J_P = ∂n'/∂r`; the pinhole formula
//! above is this for `P(r) = (r_x, r_y)/r_z`). Such a pass runs [`accumulate_direction_reference`]
//! (per pixel, f64): a fisheye's source rows are not lines in the target, so the row intervals and
//! the f32 lanes of the fast path do not apply; the pinhole keeps the fast path.
//!
//! **Image circle** ([`crate::geometry::camera::ImageCircle`]): a term needs its source pixel and
//! its target point inside their photos' texture discs, `margin` pixels in from the rim as from
//! the frame's border; such a pass runs the per-pixel form too.

pub(crate) mod solver;
mod sums;
#[cfg(test)]
mod tests;

pub use solver::{kkt_step, Focals, Layout, NormalEquations, DENSE_MAX_DIM};
use sums::outer;
pub use sums::{sum_directions, DirectionSums, PairSystem, QuatBlocks};

use glam::{BVec4A, DMat3, DVec3, Mat4, Vec3, Vec4};

use crate::geometry::camera::{warp_point_between, Intrinsics, RadialTerms};
use crate::geometry::rotation::{quat_to_mat, Quat};
use crate::imaging::image::GradPlane;

/// Which derivatives a pass accumulates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TermOptions {
    /// Sample every `stride`-th pixel of the source in both directions.
    pub stride: usize,
    /// Also accumulate derivatives with respect to f, cx, cy.
    pub intrinsics: bool,
    /// Pixels this close to a border (in level pixels) are skipped on both sides: the band-pass
    /// filter's replicated border makes them disagree between overlapping images.
    pub margin: usize,
    /// With `intrinsics`, also accumulate the derivatives with respect to cx, cy (off: only f and
    /// the distortion terms, a shorter kernel; their entries in [`DirectionSums`] stay zero).
    pub principal_point: bool,
    /// With `intrinsics`, also accumulate derivatives with respect to these of k1, k2 (this takes
    /// the distorted path even when k1 = k2 = 0; a lens with distortion always takes it).
    pub distortion: RadialTerms,
    /// With `intrinsics` and without `principal_point`, also accumulate the derivative with
    /// respect to the target's focal length alone, `∂e/∂ln f_b` (column [`LN_FB`]), for per-photo
    /// focal lengths.
    pub zoom: bool,
    /// Huber threshold δ on |e| (band-passed luminance units): terms beyond it count
    /// `2δ|e| − δ²` instead of `e²`: their gradient term is `δ·sign(e)` instead of `e`, and they
    /// add nothing to the Gauss–Newton Hessian. `f32::INFINITY` = plain least squares.
    pub huber_delta: f32,
}

impl Default for TermOptions {
    fn default() -> Self {
        Self {
            stride: 1,
            intrinsics: true,
            principal_point: true,
            margin: 0,
            distortion: RadialTerms::None,
            zoom: false,
            huber_delta: f32::INFINITY,
        }
    }
}

/// Number of shared intrinsics. Index order everywhere: f, cx, cy, k1, k2.
pub const N_INTRINSICS: usize = 5;
/// The intrinsics columns of the sums: the shared ones, then [`LN_FB`].
pub const N_COLUMNS: usize = N_INTRINSICS + 1;
/// Column of `∂e/∂ln f_b`, the target photo's own focal length ([`TermOptions::zoom`]).
pub const LN_FB: usize = N_INTRINSICS;
const NI: usize = N_COLUMNS;

/// Lane slots for `nk` accumulated intrinsics: 0 `e²`; 1–3 `e j̃`; 4–9 `j̃ j̃ᵀ` (upper triangle,
/// row-major); then `e k̃_c` at [`E_K`] + c, `j̃_r k̃_c` at [`j_k`]`(nk)` + nk r + c and `k̃ k̃ᵀ` at
/// [`k_k`]`(nk)` + [`tri`]`(nk, c, d)`; [`nsum`]`(nk)` slots in all (28 for the pinhole 3, as
/// before distortion existed, so the pinhole loop keeps its register and memory footprint).
const E_K: usize = 10;
const fn j_k(nk: usize) -> usize {
    E_K + nk
}
const fn k_k(nk: usize) -> usize {
    E_K + 4 * nk
}
const fn nsum(nk: usize) -> usize {
    k_k(nk) + nk * (nk + 1) / 2
}
/// The most slots any instantiation keeps.
const NSUM: usize = nsum(NI);

/// Index of `(c, d)`, `c ≤ d`, in the row-major upper triangle of an nk×nk matrix.
const fn tri(nk: usize, c: usize, d: usize) -> usize {
    c * (2 * nk - c + 1) / 2 + (d - c)
}

/// Per-row partial sums, one f32 lane per pixel position mod 4 (so 4 pixels are accumulated at once,
/// SSE2 natively and SIMD128 in wasm through glam's `Vec4`). With `j̃ = j / 2f` and `k̃_c = −k_c / σ_c`
/// (σ = s for f, cx, cy with s = 2⁻ˡ the level scale, σ = 1 for k1, k2), slots as [`E_K`] says. A
/// row holds at most a few thousand terms, ≤ ~500 per lane, so the f32 partial sums lose no more
/// than ~1e-5 relative before they are flushed into the f64 totals at the end of each row.
type Lanes<const L: usize> = [Vec4; L];

/// The warp of one direction at one level, in f32 for the loop.
struct Warp {
    m1: Vec3,
    m2: Vec3,
    m3: Vec3,
    /// Focal length of the target, and the source's and its inverse (per-photo focal lengths;
    /// equal otherwise); `src_ratio = f_b / f_a` scales the source side's principal-point terms.
    f: f32,
    sf: f32,
    inv_sf: f32,
    src_ratio: f32,
    /// Principal point of the target (`cx`, `cy`) and of the source (`scx`, `scy`): photos of
    /// different sizes share f and the principal point's offset from their own centre.
    cx: f32,
    cy: f32,
    scx: f32,
    scy: f32,
    /// Valid window of the warped point in the target: `[lo, hi_x] × [lo, hi_y]`.
    lo: f32,
    hi_x: f32,
    hi_y: f32,
    /// Distortion (the distorted path only).
    k1: f32,
    k2: f32,
    /// Target rays with `|n'|²` at or beyond this do not project ([`Intrinsics::fold_radius2`]).
    fold2: f32,
    /// Source pixels with `|n_d|²` at or beyond this have no ray.
    src_lim2: f32,
    /// [`row_span`]'s bounds for the distorted path: the source factor `t = |n_u| / |n_d|` lies in
    /// `[t_lo, t_hi]`, and the target window is widened by `grow` pixels. Pinhole: 1, 1, 0.
    t_lo: f64,
    t_hi: f64,
    grow: f64,
    /// No usable bounds: visit whole rows (the per-pixel test still decides).
    full_rows: bool,
    /// Newton steps of the source undistortion (see [`accumulate_group`]).
    newton: usize,
    /// Huber δ (∞: least squares).
    huber: f32,
    /// Texels from a group's first target point to where the next source row's will be (the
    /// row below its bottom row at stride 1), for [`prefetch`].
    ahead: usize,
}

/// The source pixels `u = u_min + i·stride`, `i < count`, of row `v` (`ry = (v − scy)/f_a`) that can
/// land in the target window: `[i0, i1)`, or `None`.
///
/// Pinhole: a row of the source is a line, and the homography maps it to a line: each condition
/// (`r_z > 0`, `px ≥ lo`, `px ≤ hi_x`, `py ≥ lo`, `py ≤ hi_y`; with `r_z > 0` each is `α·r ≥ 0`,
/// i.e. `a + b u ≥ 0`) is a half-line in u, so the valid pixels form one interval.
///
/// Distorted: the ray of source pixel u is `r = t (p + q u) + m3` with `p + q u` the pinhole ray's
/// xy part through M and `t = |U(n_d)| / |n_d| ∈ [t_lo, t_hi]`; each condition then holds only where
/// `t (a₀ + b u) + c ≥ 0` for some t in that range, the union of the two half-lines at the ends,
/// again a half-line. The target condition `D(n') ∈ window` implies `n'` in the window widened by
/// the largest displacement `|U(x) − x|` over the target (`grow`). So the interval is conservative.
///
/// Computed in f64 and widened by 2 pixels; the per-pixel f32 test in [`accumulate_group`] still
/// decides every term, so the interval only has to contain the valid pixels.
fn row_span(
    w: &Warp,
    ry: f32,
    u_min: usize,
    count: usize,
    stride: usize,
) -> Option<(usize, usize)> {
    if w.full_rows {
        return (count > 0).then_some((0, count));
    }
    let (m1, m2, m3) = (w.m1.as_dvec3(), w.m2.as_dvec3(), w.m3.as_dvec3());
    let (f, cx, cy) = (w.f as f64, w.cx as f64, w.cy as f64);
    let sf = w.sf as f64;
    let p = m2 * ry as f64 - m1 * (w.scx as f64 / sf);
    let q = m1 / sf;
    let (t_lo, t_hi) = (w.t_lo, w.t_hi);
    let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
    let mut cond = |alpha: DVec3, eps: f64| {
        let (a0, b, c) = (alpha.dot(p), alpha.dot(q), alpha.dot(m3) - eps);
        let root = |t: f64| -(t * a0 + c) / (t * b);
        if b > 0.0 {
            lo = lo.max(root(t_lo).min(root(t_hi)));
        } else if b < 0.0 {
            hi = hi.min(root(t_lo).max(root(t_hi)));
        } else if (t_lo * a0).max(t_hi * a0) + c < 0.0 {
            lo = f64::INFINITY;
        }
    };
    cond(DVec3::Z, 1e-6);
    let (wlo, wx, wy) = (
        w.lo as f64 - w.grow,
        w.hi_x as f64 + w.grow,
        w.hi_y as f64 + w.grow,
    );
    cond(DVec3::new(f, 0.0, cx - wlo), 0.0);
    cond(-DVec3::new(f, 0.0, cx - wx), 0.0);
    cond(DVec3::new(0.0, f, cy - wlo), 0.0);
    cond(-DVec3::new(0.0, f, cy - wy), 0.0);
    let (lo, hi) = (lo - 2.0, hi + 2.0);
    // (`f64::max`/`min` ignore a NaN bound, so lo and hi are never NaN.)
    if lo > hi {
        return None;
    }
    let s = stride as f64;
    let i0 = ((lo - u_min as f64) / s).ceil().max(0.0);
    let i1 = ((hi - u_min as f64) / s).floor() + 1.0;
    let i1 = i1.min(count as f64);
    (i0 < i1).then_some((i0 as usize, i1 as usize))
}

/// Over distorted radii `0 ≤ |n_d|² ≤ r2max`: the range of `t = |U(n_d)| / |n_d|` and the largest
/// displacement `|U(n_d) − n_d|`, sampled at 65 radii and widened (t by 1e-4 relative, the
/// displacement by 2 % + 1e-6); `None` when some radius has no ray.
fn radial_bounds(k: &Intrinsics, r2max: f64) -> Option<(f64, f64, f64)> {
    // Every direction of a pass asks with the same lens and sizes: remember the last few answers
    // (128 Newton undistortions per direction were a twentieth of a wasm pass).
    type Key = [u64; 4];
    type Bounds = Option<(f64, f64, f64)>;
    thread_local! {
        static SEEN: std::cell::RefCell<Vec<(Key, Bounds)>> =
            const { std::cell::RefCell::new(Vec::new()) };
    }
    let key = [k.f, k.k1, k.k2, r2max].map(f64::to_bits);
    if let Some(hit) = SEEN.with_borrow(|s| s.iter().find(|(k, _)| *k == key).map(|e| e.1)) {
        return hit;
    }
    let b = radial_bounds_uncached(k, r2max);
    SEEN.with_borrow_mut(|s| {
        if s.len() >= 8 {
            s.remove(0);
        }
        s.push((key, b));
    });
    b
}

fn radial_bounds_uncached(k: &Intrinsics, r2max: f64) -> Option<(f64, f64, f64)> {
    let rmax = r2max.max(0.0).sqrt();
    let (mut t_lo, mut t_hi, mut disp) = (1.0f64, 1.0f64, 0.0f64);
    for i in 1..=64 {
        let rd = rmax * i as f64 / 64.0;
        let ru = k.undistort(glam::DVec2::new(rd, 0.0))?.x;
        t_lo = t_lo.min(ru / rd);
        t_hi = t_hi.max(ru / rd);
        disp = disp.max((ru - rd).abs());
    }
    Some((t_lo * (1.0 - 1e-4), t_hi * (1.0 + 1e-4), disp * 1.02 + 1e-6))
}

/// The texel index `i0` of the cell of `dst` holding `(px, py)` clamped into the image (NaN → 0),
/// and the fractions `(fx, fy)` within it: `i0`, `i0 + 1`, `i0 + width`, `i0 + width + 1` are
/// always in bounds.
#[inline(always)]
fn cell_clamped(dst: &GradPlane, px: f32, py: f32) -> (usize, f32, f32) {
    let (dw, dh) = (dst.width, dst.height);
    // Comparisons, not `f32::max`/`min`: those are calls to fmaxf/fminf in wasm (their NaN rule
    // is not the instruction's), a tenth of the kernel's time there.
    let clamp = |p: f32, hi: f32| {
        let p = if p > 0.0 { p } else { 0.0 };
        if p < hi {
            p
        } else {
            hi
        }
    };
    let qx = clamp(px, (dw - 1) as f32);
    let qy = clamp(py, (dh - 1) as f32);
    // Via i32 (qx, qy ∈ [0, 2³¹)): the cheaper conversion natively and in wasm.
    let (x0, y0) = (
        (qx as i32 as usize).min(dw - 2),
        (qy as i32 as usize).min(dh - 2),
    );
    (y0 * dw + x0, qx - x0 as f32, qy - y0 as f32)
}

/// Bilinear `[L, ∂L/∂u, ∂L/∂v, 0]` of `dst` at `(px, py)` clamped into the image (NaN → 0), so
/// the reads are always in bounds; callers mask out the points that are not inside the window.
#[inline(always)]
fn sample_clamped(dst: &GradPlane, px: f32, py: f32) -> Vec4 {
    let dw = dst.width;
    let (i0, fx, fy) = cell_clamped(dst, px, py);
    let quad = &dst.data[i0..i0 + dw + 2];
    let (a, b) = (Vec4::from_array(quad[0]), Vec4::from_array(quad[1]));
    let (c, d) = (Vec4::from_array(quad[dw]), Vec4::from_array(quad[dw + 1]));
    let top = a + (b - a) * fx;
    let bot = c + (d - c) * fx;
    top + (bot - top) * fy
}

/// Asks for texel `i` of `dst` to be brought into the cache (x86-64; a no-op elsewhere).
///
/// Each source row reads the two target rows under its warped line, and the next source row
/// shares one of them and needs the row below: a row's worth of new cache lines, which along a
/// tilted line the hardware prefetchers do not foresee (the window slides into a new target row
/// every few dozen pixels), so every group waited for its own miss. Asking one source row ahead
/// takes the wait off the kernel: 20–30 % of its time natively (docs/performance.md). wasm has no
/// prefetch instruction (loading the lines in a separate pass first was no faster).
#[inline(always)]
fn prefetch(dst: &GradPlane, i: usize) {
    #[cfg(target_arch = "x86_64")]
    if let Some(t) = dst.data.get(i) {
        use core::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        // SAFETY: `_mm_prefetch` only hints the cache: it reads nothing into the program, cannot
        // fault and writes nothing, and here the address is that of a live element anyway; its
        // `sse` target feature is part of the x86-64 baseline, so the instruction exists.
        unsafe { _mm_prefetch::<_MM_HINT_T0>(t.as_ptr().cast()) };
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (dst, i);
}

/// Four source pixels warped together (see [`accumulate_group`]): the quantities the terms need.
struct Warped {
    xu: Vec4,
    yu: Vec4,
    tt: Vec4,
    iz: Vec4,
    xn: Vec4,
    yn: Vec4,
    rn2: Vec4,
    lp: Vec4,
    px: Vec4,
    py: Vec4,
    ok: BVec4A,
}

/// The warp and window test of four pixels of a source row (arguments as [`accumulate_group`]).
#[inline(always)]
fn warp_group<const DIST: bool>(w: &Warp, base: Vec3, ry: f32, uf: Vec4, live: BVec4A) -> Warped {
    let one = Vec4::ONE;
    let z = Vec4::ZERO;
    let xd = (uf - Vec4::splat(w.scx)) * w.inv_sf;
    // Undistorted source coordinates (xu, yu) = t (xd, yd), and the ray r = M (xu, yu, 1).
    let (xu, yu, tt, rd2, r_x, r_y, r_z) = if DIST {
        let yd = Vec4::splat(ry);
        let rd2 = xd * xd + yd * yd;
        let a = rd2 * w.k1;
        let b = rd2 * rd2 * w.k2;
        let mut t = one + a * (a * 3.0 - one) - b;
        for _ in 0..w.newton {
            let t2 = t * t;
            let h = t * (one + t2 * (a + b * t2)) - one;
            let dh = one + t2 * (a * 3.0 + b * t2 * 5.0);
            t -= h / dh;
        }
        let (xu, yu) = (xd * t, yd * t);
        let r_x = Vec4::splat(w.m3.x) + xu * w.m1.x + yu * w.m2.x;
        let r_y = Vec4::splat(w.m3.y) + xu * w.m1.y + yu * w.m2.y;
        let r_z = Vec4::splat(w.m3.z) + xu * w.m1.z + yu * w.m2.z;
        (xu, yu, t, rd2, r_x, r_y, r_z)
    } else {
        let r_x = Vec4::splat(base.x) + xd * w.m1.x;
        let r_y = Vec4::splat(base.y) + xd * w.m1.y;
        let r_z = Vec4::splat(base.z) + xd * w.m1.z;
        (xd, z, one, z, r_x, r_y, r_z)
    };
    let iz = one / r_z;
    let (xn, yn) = (r_x * iz, r_y * iz);
    let (rn2, lp) = if DIST {
        let rn2 = xn * xn + yn * yn;
        (rn2, one + rn2 * (Vec4::splat(w.k1) + rn2 * w.k2))
    } else {
        (z, one)
    };
    let (dx, dy) = if DIST { (xn * lp, yn * lp) } else { (xn, yn) };
    let px = dx * w.f + Vec4::splat(w.cx);
    let py = dy * w.f + Vec4::splat(w.cy);
    let (lo, hx, hy) = (Vec4::splat(w.lo), Vec4::splat(w.hi_x), Vec4::splat(w.hi_y));
    let mut ok = live
        & r_z.cmpgt(Vec4::splat(1e-6))
        & px.cmpge(lo)
        & px.cmple(hx)
        & py.cmpge(lo)
        & py.cmple(hy);
    if DIST {
        ok = ok & rd2.cmplt(Vec4::splat(w.src_lim2)) & rn2.cmplt(Vec4::splat(w.fold2));
    }
    Warped {
        xu,
        yu,
        tt,
        iz,
        xn,
        yn,
        rn2,
        lp,
        px,
        py,
        ok,
    }
}

/// Four grid pixels `us` (as f32: `uf`) of one source row (`base = m2 ry + m3`, `ry = (v − scy)/f_a`;
/// `live`: which of them exist): warps them together, tests them against the window without
/// branches, samples the target and adds their terms to the lane sums (invalid lanes are zeroed by
/// a select, so NaN/∞ from rays behind b cannot leak). Returns the number of valid terms.
///
/// `DIST` is the distorted model of [`crate::geometry::camera::warp_point`]: the source ray is undistorted
/// by Newton's method on `t = |n_u| / |n_d|` (`t (1 + a t² + b t⁴) = 1`, `a = k1 |n_d|²`,
/// `b = k2 |n_d|⁴`) from the series `t₀ = 1 − a + 3a² − b` (no division) with [`Warp::newton`]
/// steps: one when `|a| + |b| ≤ 0.035` over the image (relative error ≤ 5e-8, e.g. k1 = −0.05 at
/// the corner of a 60° view: 5e-9), three otherwise (≤ 6e-6 up to |a| = 0.16); the rotation
/// derivatives use `g̃ = J_D(n')ᵀ g` in place of the target gradient g, the intrinsics ones the
/// closed forms of `warp_point` (`ZOOM`: the last slot is `∂e/∂ln f_b`'s, `g·D(n')`).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn accumulate_group<
    const INT: bool,
    const DIST: bool,
    const PP: bool,
    const ZOOM: bool,
    const NK: usize,
    const L: usize,
>(
    w: &Warp,
    base: Vec3,
    ry: f32,
    row: &[[f32; 4]],
    dst: &GradPlane,
    uf: Vec4,
    us: [usize; 4],
    live: BVec4A,
    acc: &mut Lanes<L>,
    heavy: &mut u32,
) -> u32 {
    let one = Vec4::ONE;
    let z = Vec4::ZERO;
    let Warped {
        xu,
        yu,
        tt,
        iz,
        xn,
        yn,
        rn2,
        lp,
        px,
        py,
        ok,
    } = warp_group::<DIST>(w, base, ry, uf, live);
    let bits = ok.bitmask();
    if bits == 0 {
        return 0;
    }
    let (pxa, pya) = (px.to_array(), py.to_array());
    prefetch(dst, cell_clamped(dst, pxa[0], pya[0]).0 + w.ahead);
    let t = Mat4::from_cols(
        sample_clamped(dst, pxa[0], pya[0]),
        sample_clamped(dst, pxa[1], pya[1]),
        sample_clamped(dst, pxa[2], pya[2]),
        sample_clamped(dst, pxa[3], pya[3]),
    )
    .transpose();
    let src = Vec4::new(row[us[0]][0], row[us[1]][0], row[us[2]][0], row[us[3]][0]);
    let e = Vec4::select(ok, src - t.x_axis, z);
    let gx = Vec4::select(ok, t.y_axis, z);
    let gy = Vec4::select(ok, t.z_axis, z);
    let xn = Vec4::select(ok, xn, z);
    let yn = Vec4::select(ok, yn, z);
    let s = gx * xn + gy * yn;
    // g̃ = J_D(n') g = L' g + β' n' (n'·g), and s̃ = g̃·n'.
    let (rn2, lp) = if DIST {
        (Vec4::select(ok, rn2, z), Vec4::select(ok, lp, z))
    } else {
        (z, one)
    };
    let (gtx, gty, st) = if DIST {
        let beta = Vec4::splat(2.0 * w.k1) + rn2 * (4.0 * w.k2);
        let bs = beta * s;
        (lp * gx + bs * xn, lp * gy + bs * yn, s * (lp + beta * rn2))
    } else {
        (gx, gy, s)
    };
    let a = acc;
    let j0 = gty + yn * st;
    let j1 = -(gtx + xn * st);
    let j2 = gtx * yn - gty * xn;
    // Huber: the gradient takes ψ(e) = we (e below δ, δ·sign e above); the Hessian the exact
    // Gauss–Newton weight ρ″ (1 below δ, 0 above), applied to one factor of every product. (The
    // IRLS weight δ/|e| in the Hessian too made steps too short: level 0 crawled, 11 iterations
    // instead of 4.) Masked-off lanes have e = 0, weight 1 and add nothing.
    let hd = Vec4::splat(w.huber);
    let ae = e.abs();
    let small = ae.cmple(hd);
    *heavy += (!small & ok).bitmask().count_ones();
    let we = Vec4::select(small, e, hd.copysign(e));
    let (wj0, wj1, wj2) = (
        Vec4::select(small, j0, z),
        Vec4::select(small, j1, z),
        Vec4::select(small, j2, z),
    );
    a[0] += Vec4::select(small, e * e, (ae + ae - hd) * hd);
    a[1] += we * j0;
    a[2] += we * j1;
    a[3] += we * j2;
    a[4] += wj0 * j0;
    a[5] += wj0 * j1;
    a[6] += wj0 * j2;
    a[7] += wj1 * j1;
    a[8] += wj1 * j2;
    a[9] += wj2 * j2;
    if INT {
        // k̃ = g·∂p/∂(f, cx, cy, k1, k2) at this level, from camera::warp_point with
        // T(m) = g̃_x m.x + g̃_y m.y − s̃ m.z (pinhole: k̃ = (s + T(m3)/r_z, g_x − T(m1)/r_z, g_y − T(m2)/r_z)).
        let iz = Vec4::select(ok, iz, z);
        let tv = |m: Vec3| gtx * m.x + gty * m.y - st * m.z;
        let kv: [Vec4; NI] = if DIST {
            let (xu, yu, tt) = (
                Vec4::select(ok, xu, z),
                Vec4::select(ok, yu, z),
                Vec4::select(ok, tt, z),
            );
            let (t1, t2) = (tv(w.m1), tv(w.m2));
            let ru2 = xu * xu + yu * yu;
            let lu = one + ru2 * (Vec4::splat(w.k1) + ru2 * w.k2);
            let bu = Vec4::splat(2.0 * w.k1) + ru2 * (4.0 * w.k2);
            let lam = lu + bu * ru2;
            // q = R_n / (r_z Λ_u) with R_n = n_u·(T(m1), T(m2)); 1/L_u = t.
            let q = iz * (xu * t1 + yu * t2) / lam;
            let tb = tt * bu * q;
            let (rho, ps) = (Vec4::splat(w.src_ratio), lp * s);
            [
                ps - lu * q,
                gx - rho * (iz * tt * t1) + rho * (tb * xu),
                gy - rho * (iz * tt * t2) + rho * (tb * yu),
                (s * rn2 - ru2 * q) * w.f,
                (s * rn2 * rn2 - ru2 * ru2 * q) * w.f,
                ps,
            ]
        } else {
            let rho = Vec4::splat(w.src_ratio);
            [
                s + iz * tv(w.m3),
                gx - rho * iz * tv(w.m1),
                gy - rho * iz * tv(w.m2),
                z,
                z,
                s,
            ]
        };
        // Without the principal point: slots for (f, k1, k2) only (dead code for cx, cy); the
        // zoom's slot is the last.
        let zt = kv[LN_FB];
        let mut kv = if PP {
            kv
        } else {
            [kv[0], kv[3], kv[4], z, z, z]
        };
        if ZOOM {
            kv[NK - 1] = zt;
        }
        let nk = NK;
        for c in 0..nk {
            a[E_K + c] += we * kv[c];
        }
        for (r, j) in [wj0, wj1, wj2].into_iter().enumerate() {
            for c in 0..nk {
                a[j_k(NK) + NK * r + c] += j * kv[c];
            }
        }
        for c in 0..nk {
            let wk = Vec4::select(small, kv[c], z);
            for d in c..nk {
                a[k_k(NK) + tri(NK, c, d)] += wk * kv[d];
            }
        }
    }
    bits.count_ones()
}

/// All rows of one direction: the f64 totals of the [`Lanes`] slots (the first `L = nsum(NK)`),
/// the number of terms and of down-weighted terms.
fn accumulate_rows<
    const INT: bool,
    const DIST: bool,
    const PP: bool,
    const ZOOM: bool,
    const NK: usize,
    const L: usize,
>(
    src: &GradPlane,
    dst: &GradPlane,
    w: &Warp,
    mg: usize,
    stride: usize,
) -> ([f64; NSUM], u64, u64) {
    const { assert!(L == nsum(NK) && NK <= NI) };
    let mut tot = [0.0f64; NSUM];
    let mut count = 0u64;
    let mut heavy = 0u32;
    let (sw, sh) = (src.width, src.height);
    let n_u = (sw - 2 * mg).div_ceil(stride);
    for v in (mg..sh - mg).step_by(stride) {
        let ry = (v as f32 - w.scy) / w.sf;
        let base = w.m2 * ry + w.m3;
        let Some((i0, i1)) = row_span(w, ry, mg, n_u, stride) else {
            continue;
        };
        let row = &src.data[v * sw..(v + 1) * sw];
        let mut lanes: Lanes<L> = [Vec4::ZERO; L];
        let mut row_terms = 0u32;
        // The lanes' u as f32, stepped by 4·stride (exact: integers far below 2²⁴).
        let u_first = (mg + i0 * stride) as f32;
        let st = stride as f32;
        let mut uf = Vec4::new(
            u_first,
            u_first + st,
            u_first + 2.0 * st,
            u_first + 3.0 * st,
        );
        let du = Vec4::splat(4.0 * st);
        for i in (i0..i1).step_by(4) {
            // Lanes past the interval repeat its last pixel (in bounds) and are masked off.
            let u = |l: usize| mg + (i + l).min(i1 - 1) * stride;
            let live = BVec4A::new(true, i + 1 < i1, i + 2 < i1, i + 3 < i1);
            row_terms += accumulate_group::<INT, DIST, PP, ZOOM, NK, L>(
                w,
                base,
                ry,
                row,
                dst,
                uf,
                [u(0), u(1), u(2), u(3)],
                live,
                &mut lanes,
                &mut heavy,
            );
            uf += du;
        }
        if row_terms > 0 {
            count += row_terms as u64;
            for (t, l) in tot.iter_mut().zip(&lanes) {
                let [a, b, c, d] = l.to_array();
                *t += (a as f64 + b as f64) + (c as f64 + d as f64);
            }
        }
    }
    (tot, count, heavy as u64)
}

/// One instantiation of [`accumulate_rows`].
type RowsFn = fn(&GradPlane, &GradPlane, &Warp, usize, usize) -> ([f64; NSUM], u64, u64);

/// Whether a pass takes the distorted path: the lens has distortion, or its derivatives are wanted.
fn distorted_path(k: &Intrinsics, opts: &TermOptions) -> bool {
    k.has_distortion() || (opts.intrinsics && opts.distortion != RadialTerms::None)
}

/// How many of the intrinsics (in [`N_INTRINSICS`] order) a pass accumulates: f, cx, cy, and
/// k1 / k1, k2 as `opts.distortion` asks.
fn intrinsics_count(opts: &TermOptions) -> usize {
    match opts.distortion {
        RadialTerms::None => 3,
        RadialTerms::K1 => 4,
        RadialTerms::K1K2 => 5,
    }
}

/// `σ_c` of [`Lanes`]: ∂e/∂(full-resolution intrinsic c) = −σ_c k̃_c (for ln f_b, σ = f_b at
/// the level: `k̃ = g·D(n')` in level pixels).
fn intrinsics_scale(level: usize, f_b_level: f64) -> [f64; NI] {
    let s = 0.5f64.powi(level as i32);
    [s, s, s, 1.0, 1.0, f_b_level]
}

/// Accumulates one direction: source plane `src` (image a), target `dst` (image b), rotations `qa`,
/// `qb`, full-resolution intrinsics `k`, at pyramid `level`.
///
/// The fast path: per row, only the interval of pixels that can land in b is visited
/// ([`row_span`]); those are warped, tested, sampled and accumulated 4 at a time
/// ([`accumulate_group`]: glam's `Vec4`, i.e. SSE2 natively and SIMD128 in wasm, no branch per
/// pixel) in f32 lanes flushed into f64 once per row. A pinhole lens whose distortion is not
/// refined takes the pinhole instantiation (no distortion arithmetic at all). No allocation.
/// Equals [`accumulate_direction_reference`] up to float rounding (tested).
pub fn accumulate_direction(
    src: &GradPlane,
    dst: &GradPlane,
    qa: Quat,
    qb: Quat,
    k: &Intrinsics,
    level: usize,
    opts: &TermOptions,
) -> DirectionSums {
    accumulate_direction_between(src, dst, qa, qb, k, k, level, opts)
}

/// [`accumulate_direction`] for photos of different sizes or focal lengths: `ka`, `kb` are the two
/// images' full-resolution intrinsics (one lens: the same distortion; principal points at the
/// same offset from each centre, see [`Intrinsics::for_image`]; focal lengths may differ, see
/// [`DirectionSums`] for what the f column then means).
#[allow(clippy::too_many_arguments)]
pub fn accumulate_direction_between(
    src: &GradPlane,
    dst: &GradPlane,
    qa: Quat,
    qb: Quat,
    ka: &Intrinsics,
    kb: &Intrinsics,
    level: usize,
    opts: &TermOptions,
) -> DirectionSums {
    let circle = ka.circle.is_some() || kb.circle.is_some();
    if !(ka.lens.is_rectilinear() && kb.lens.is_rectilinear()) || circle {
        // A fisheye's rows do not map to lines, and an image circle cuts them: the per-pixel
        // f64 form, exact for every lens.
        return accumulate_direction_reference(src, dst, qa, qb, ka, kb, level, opts);
    }
    let k = kb;
    let rb = quat_to_mat(qb);
    let m = rb * quat_to_mat(qa).transpose();
    let kl = k.at_level(level);
    let ksrc = ka.at_level(level);
    let stride = opts.stride.max(1);
    let (w, h) = (src.width, src.height);
    let mg = opts.margin.min(w.min(h) / 4);
    if dst.width < 2 + 2 * mg || dst.height < 2 + 2 * mg || w <= 2 * mg || h <= 2 * mg {
        return DirectionSums::default();
    }
    let dist = distorted_path(k, opts);
    let (mut t_lo, mut t_hi, mut grow, mut full_rows) = (1.0, 1.0, 0.0, false);
    let r2 = ksrc.corner_radius2(w as f64 - 1.0, h as f64 - 1.0);
    let a_max = kl.k1.abs() * r2 + kl.k2.abs() * r2 * r2;
    if dist && kl.has_distortion() {
        let src_b = radial_bounds(&ksrc, r2);
        let dst_b = radial_bounds(
            &kl,
            kl.corner_radius2(dst.width as f64 - 1.0, dst.height as f64 - 1.0),
        );
        match (src_b, dst_b) {
            (Some((lo, hi, _)), Some((_, _, d))) => {
                (t_lo, t_hi, grow) = (lo, hi, kl.f * d + 0.5);
            }
            _ => full_rows = true,
        }
    }
    let warp = Warp {
        m1: m.x_axis.as_vec3(),
        m2: m.y_axis.as_vec3(),
        m3: m.z_axis.as_vec3(),
        f: kl.f as f32,
        sf: ksrc.f as f32,
        inv_sf: (1.0 / ksrc.f) as f32,
        src_ratio: (kl.f / ksrc.f) as f32,
        cx: kl.cx as f32,
        cy: kl.cy as f32,
        scx: ksrc.cx as f32,
        scy: ksrc.cy as f32,
        lo: mg as f32,
        hi_x: (dst.width - 1 - mg) as f32,
        hi_y: (dst.height - 1 - mg) as f32,
        k1: kl.k1 as f32,
        k2: kl.k2 as f32,
        fold2: kl.fold_radius2() as f32,
        src_lim2: kl.max_distorted_radius2() as f32,
        t_lo,
        t_hi,
        grow,
        full_rows,
        newton: if a_max <= 0.035 { 1 } else { 3 },
        huber: opts.huber_delta,
        ahead: (1 + stride) * dst.width,
    };
    let pp = opts.principal_point;
    // The zoom column is not combined with the principal point (no kernel instantiation for it).
    let zoom = opts.intrinsics && opts.zoom && !pp;
    let nk = match (opts.intrinsics, dist) {
        (false, _) => 0,
        (true, false) if pp => 3,
        (true, false) => 1,
        (true, true) => intrinsics_count(opts) - if pp { 0 } else { 2 },
    } + zoom as usize;
    let run = |f: RowsFn| f(src, dst, &warp, mg, stride);
    let (t, count, downweighted) = match (dist, pp, zoom, nk) {
        (false, _, _, 0) => run(accumulate_rows::<false, false, true, false, 0, 10>),
        (true, _, _, 0) => run(accumulate_rows::<false, true, true, false, 0, 10>),
        (false, true, _, _) => run(accumulate_rows::<true, false, true, false, 3, 28>),
        (false, false, false, _) => run(accumulate_rows::<true, false, false, false, 1, 15>),
        (false, false, true, _) => run(accumulate_rows::<true, false, false, true, 2, 21>),
        (true, true, _, 3) => run(accumulate_rows::<true, true, true, false, 3, 28>),
        (true, true, _, 4) => run(accumulate_rows::<true, true, true, false, 4, 36>),
        (true, true, _, _) => run(accumulate_rows::<true, true, true, false, 5, 45>),
        (true, false, false, 1) => run(accumulate_rows::<true, true, false, false, 1, 15>),
        (true, false, false, 2) => run(accumulate_rows::<true, true, false, false, 2, 21>),
        (true, false, false, _) => run(accumulate_rows::<true, true, false, false, 3, 28>),
        (true, false, true, 2) => run(accumulate_rows::<true, true, false, true, 2, 21>),
        (true, false, true, 3) => run(accumulate_rows::<true, true, false, true, 3, 28>),
        (true, false, true, _) => run(accumulate_rows::<true, true, false, true, 4, 36>),
    };
    // Slot c of the kernel's intrinsics → column in N_COLUMNS order.
    let full = |c: usize| match c {
        _ if zoom && c + 1 == nk => LN_FB,
        _ if pp => c,
        _ => [0, 3, 4][c],
    };
    // Undo the factoring: j = 2f j̃ (camera-b frame), k_c = −σ_c k̃_c.
    let jf = 2.0 * kl.f;
    let ks = intrinsics_scale(level, kl.f).map(|v| -v);
    let sym = |a: f64, b: f64, c: f64, d: f64, e: f64, f: f64| {
        DMat3::from_cols(
            DVec3::new(a, b, c),
            DVec3::new(b, d, e),
            DVec3::new(c, e, f),
        )
    };
    let g_rot = DVec3::new(t[1], t[2], t[3]) * jf;
    let h_rot = sym(t[4], t[5], t[6], t[7], t[8], t[9]) * (jf * jf);
    // Camera-b frame → world frame: ∂e/∂θ_b = R_bᵀ j'.
    let rt = rb.transpose();
    let mut out = DirectionSums {
        sse: t[0],
        count,
        downweighted,
        h_rot: rt * h_rot * rb,
        g_rot: rt * g_rot,
        ..Default::default()
    };
    let (jk, kk) = (j_k(nk), k_k(nk));
    for c in 0..nk {
        let fc = full(c);
        out.g_int[fc] = t[E_K + c] * ks[fc];
        out.h_rot_int[fc] =
            rt * (DVec3::new(t[jk + c], t[jk + nk + c], t[jk + 2 * nk + c]) * (jf * ks[fc]));
        for d in 0..nk {
            let fd = full(d);
            out.h_int[fc][fd] = t[kk + tri(nk, c.min(d), c.max(d))] * ks[fc] * ks[fd];
        }
    }
    out
}

/// The straightforward per-pixel form of [`accumulate_direction`] (f64 warp and derivatives from
/// [`crate::geometry::camera::warp_point`], f64 sums of every term, one bounds test and one bilinear sample
/// per source pixel): kept as the reference the fast path is tested against, and for the
/// benchmark's before/after ratio. The arguments of [`accumulate_direction_between`], the same
/// results (up to float rounding).
#[allow(clippy::too_many_arguments)]
pub fn accumulate_direction_reference(
    src: &GradPlane,
    dst: &GradPlane,
    qa: Quat,
    qb: Quat,
    ka: &Intrinsics,
    kb: &Intrinsics,
    level: usize,
    opts: &TermOptions,
) -> DirectionSums {
    let k = kb;
    let rb = quat_to_mat(qb);
    let m = rb * quat_to_mat(qa).transpose();
    let kl = k.at_level(level);
    let ksrc = ka.at_level(level);
    let sigma = intrinsics_scale(level, kl.f);
    let pinhole = ka.lens.is_rectilinear() && kb.lens.is_rectilinear();
    let nk = if distorted_path(k, opts) {
        intrinsics_count(opts)
    } else {
        3
    };
    let zoom = opts.zoom && !opts.principal_point;
    let mut local = DirectionSums::default();
    let f = kl.f;
    let stride = opts.stride.max(1);
    let (w, h) = (src.width, src.height);
    let mg = opts.margin.min(w.min(h) / 4);
    if dst.width < 2 + 2 * mg || dst.height < 2 + 2 * mg || w <= 2 * mg || h <= 2 * mg {
        return local;
    }
    let (lo, hi_x, hi_y) = (
        mg as f32,
        (dst.width - 1 - mg) as f32,
        (dst.height - 1 - mg) as f32,
    );
    for v in (mg..h - mg).step_by(stride) {
        let row = &src.data[v * w..(v + 1) * w];
        for u in (mg..w - mg).step_by(stride) {
            // Outside a circular fisheye's texture disc nothing is lit (or only its rim is): no
            // term on either side, `mg` inside it as inside the frame.
            if !ksrc.sees(u as f64, v as f64, mg as f64) {
                continue;
            }
            let Some(wp) = warp_point_between(&ksrc, &kl, m, u as f64, v as f64) else {
                continue;
            };
            if pinhole && wp.r.z <= 1e-6 {
                continue;
            }
            let (px, py) = (wp.p.x as f32, wp.p.y as f32);
            if !(px >= lo && px <= hi_x && py >= lo && py <= hi_y) {
                continue;
            }
            if !kl.sees(wp.p.x, wp.p.y, mg as f64) {
                continue;
            }
            let Some([lb, gx, gy]) = dst.sample(px, py) else {
                continue;
            };
            let e = (row[u][0] - lb) as f64;
            let g = glam::DVec2::new(gx as f64, gy as f64);
            // ∂p/∂θ = f J_D ∂n'/∂θ, so the pinhole formula applies with g̃ = J_Dᵀ g.
            let gt = wp.jd.transpose() * g;
            let (xn, yn) = (wp.n.x, wp.n.y);
            let st = gt.x * xn + gt.y * yn;
            // Any lens: j' = 2f (J_Pᵀ g̃) × r, which for the pinhole is the closed form.
            let j = if pinhole {
                DVec3::new(gt.y + yn * st, -gt.x - xn * st, gt.x * yn - gt.y * xn) * (2.0 * f)
            } else {
                (wp.jp[0] * gt.x + wp.jp[1] * gt.y).cross(wp.r) * (2.0 * f)
            };
            // Huber: ρ = e² below δ, 2δ|e| − δ² above; ψ = ρ′/2 in the gradient, the
            // Gauss–Newton weight ρ″/2 (1 or 0) in the Hessian.
            let delta = opts.huber_delta as f64;
            let (rho, psi, hw) = if e.abs() <= delta {
                (e * e, e, 1.0)
            } else {
                local.downweighted += 1;
                ((2.0 * e.abs() - delta) * delta, delta.copysign(e), 0.0)
            };
            local.sse += rho;
            local.count += 1;
            local.g_rot += j * psi;
            local.h_rot += outer(j, j) * hw;
            if opts.intrinsics {
                let kv: [f64; NI] = std::array::from_fn(|c| {
                    let dp = if c == LN_FB {
                        wp.dp_ln_fb / kl.f
                    } else {
                        wp.dp[c]
                    };
                    -g.dot(dp) * sigma[c]
                });
                let wanted = |c: usize| {
                    (c < nk && (opts.principal_point || !(c == 1 || c == 2)))
                        || (c == LN_FB && zoom)
                };
                for c in (0..NI).filter(|&c| wanted(c)) {
                    local.h_rot_int[c] += j * (hw * kv[c]);
                    local.g_int[c] += psi * kv[c];
                    for d in (0..NI).filter(|&d| wanted(d)) {
                        local.h_int[c][d] += hw * kv[c] * kv[d];
                    }
                }
            }
        }
    }
    // Camera-b frame → world frame: ∂e/∂θ_b = R_bᵀ j'.
    let rt = rb.transpose();
    let mut out = local;
    out.g_rot = rt * local.g_rot;
    out.h_rot = rt * local.h_rot * rb;
    for c in 0..NI {
        out.h_rot_int[c] = rt * local.h_rot_int[c];
    }
    out
}

/// The residual `e` of every sampled source pixel (row-major over the strided grid), `None` where the
/// warp leaves image b. For diagnostics and residual maps; the solver uses [`accumulate_direction`].
pub fn residuals_direction(
    src: &GradPlane,
    dst: &GradPlane,
    qa: Quat,
    qb: Quat,
    k: &Intrinsics,
    level: usize,
    stride: usize,
) -> Vec<Option<f32>> {
    residuals_direction_between(src, dst, qa, qb, k, k, level, stride)
}

/// [`residuals_direction`] for two cameras (sizes or focal lengths differ, see
/// [`accumulate_direction_between`]).
#[allow(clippy::too_many_arguments)]
pub fn residuals_direction_between(
    src: &GradPlane,
    dst: &GradPlane,
    qa: Quat,
    qb: Quat,
    ka: &Intrinsics,
    kb: &Intrinsics,
    level: usize,
    stride: usize,
) -> Vec<Option<f32>> {
    let m = quat_to_mat(qb) * quat_to_mat(qa).transpose();
    let (ksrc, kl) = (ka.at_level(level), kb.at_level(level));
    let stride = stride.max(1);
    let mut out = Vec::new();
    for v in (0..src.height).step_by(stride) {
        for u in (0..src.width).step_by(stride) {
            let r = m * ksrc.unproject(u as f64, v as f64);
            let e = kl
                .project(r)
                .filter(|&(x, y)| ksrc.sees(u as f64, v as f64, 0.0) && kl.sees(x, y, 0.0))
                .and_then(|(x, y)| dst.sample(x as f32, y as f32));
            out.push(e.map(|[lb, _, _]| src.data[v * src.width + u][0] - lb));
        }
    }
    out
}

/// Both directions of the pair `(a, b)` of photos of different sizes (intrinsics `ka`, `kb`, see
/// [`accumulate_direction_between`]).
#[allow(clippy::too_many_arguments)]
pub fn accumulate_pair_between(
    pa: &GradPlane,
    pb: &GradPlane,
    qa: Quat,
    qb: Quat,
    ka: &Intrinsics,
    kb: &Intrinsics,
    level: usize,
    opts: &TermOptions,
) -> PairSystem {
    PairSystem {
        ab: accumulate_direction_between(pa, pb, qa, qb, ka, kb, level, opts),
        ba: accumulate_direction_between(pb, pa, qb, qa, kb, ka, level, opts),
    }
}

/// Both directions of the pair `(a, b)`.
#[allow(clippy::too_many_arguments)]
pub fn accumulate_pair(
    pa: &GradPlane,
    pb: &GradPlane,
    qa: Quat,
    qb: Quat,
    k: &Intrinsics,
    level: usize,
    opts: &TermOptions,
) -> PairSystem {
    PairSystem {
        ab: accumulate_direction(pa, pb, qa, qb, k, level, opts),
        ba: accumulate_direction(pb, pa, qb, qa, k, level, opts),
    }
}
