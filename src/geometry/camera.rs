//! Camera intrinsics (pinhole plus radial lens distortion), projection and its derivatives.
//!
//! **Convention:** pixel `(u, v)` is the centre of column u, row v; the image centre is
//! `((W−1)/2, (H−1)/2)`. The camera looks along +z, x right, y down. Pyramid level `l` (scale
//! `s = 2⁻ˡ`, 2×2 box decimation) sees the same camera with `f_l = s f` and `c_l = s (c + ½) − ½`;
//! `k1`, `k2` act on f-normalised coordinates and are the same at every level.
//!
//! **Lens model** (Brown radial, the one `../shared/bench/synth.py --radial K1` renders): a camera
//! ray `(x, y, z)` has undistorted normalised coordinates `n_u = (x/z, y/z)`, distorted ones
//! `n_d = D(n_u) = n_u (1 + k1 r² + k2 r⁴)` with `r² = |n_u|²`, and pixel `f n_d + c`. The inverse
//! `U = D⁻¹` ([`Intrinsics::undistort`]) is solved per radius by safeguarded Newton. D is used only
//! where it is monotone in the radius (`D′(r) = 1 + 3 k1 r² + 5 k2 r⁴ > 0`, i.e. `r² <`
//! [`Intrinsics::fold_radius2`]): a ray beyond that radius does not project (a real lens images no
//! point twice), and a pixel beyond `D(fold)` has no ray.
//!
//! **Projection** ([`Lens`]): for a fisheye, `n_u = L(θ) (x, y)/ρ` replaces `(x/z, y/z)` (θ the
//! angle off the axis, [`crate::geometry::lens`]); k1, k2 then act on it as above and the pixel is
//! `f n_d + c`, the convention of `synth.py --lens` and Hugin. The rectilinear lens (`L = tan θ`)
//! keeps the pinhole code unchanged, so pinhole results are bit-identical to before lenses existed.

use glam::{DMat2, DMat3, DVec2, DVec3};
use serde::{Deserialize, Serialize};

use crate::error::{num, Error, Result};
pub use crate::geometry::lens::Lens;

/// Shared internal calibration: focal length and principal point in full-resolution pixels, and the
/// radial distortion coefficients (see the module doc; 0 = pinhole, the default when absent).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    pub f: f64,
    pub cx: f64,
    pub cy: f64,
    #[serde(default, skip_serializing_if = "is_zero")]
    pub k1: f64,
    #[serde(default, skip_serializing_if = "is_zero")]
    pub k2: f64,
    /// The projection (rectilinear, the default, when absent).
    #[serde(default, skip_serializing_if = "is_rectilinear")]
    pub lens: Lens,
    /// A circular fisheye's image circle (none, the default when absent: the whole frame is lit).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub circle: Option<ImageCircle>,
}

/// The lit disc of a circular fisheye, in the image's pixels (the convention of the module doc):
/// nothing outside it is compared, matched or blended. It is where the lens lights the sensor,
/// not part of the projection: its centre need not be the principal point, and it stays where
/// it is when f or c are refined.
///
/// **Rim.** A real lens's circle fades over a few pixels (and the band-pass filters smear its
/// edge further), so only the disc of [`ImageCircle::texture_radius`] — the radius less
/// [`ImageCircle::rim`] — counts as texture.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ImageCircle {
    pub cx: f64,
    pub cy: f64,
    pub radius: f64,
}

impl ImageCircle {
    /// The soft rim left out: 2 px plus 1.5 % of the radius (a 180° circle of 290 px radius
    /// loses 6 px, under 2° at its edge).
    #[inline]
    pub fn rim(&self) -> f64 {
        2.0 + 0.015 * self.radius
    }

    /// The radius of the disc taken for texture.
    #[inline]
    pub fn texture_radius(&self) -> f64 {
        (self.radius - self.rim()).max(0.0)
    }

    /// Whether pixel `(u, v)` is at least `inset` pixels inside the texture disc.
    #[inline]
    pub fn contains(&self, u: f64, v: f64, inset: f64) -> bool {
        let r = self.texture_radius() - inset;
        let (du, dv) = (u - self.cx, v - self.cy);
        r > 0.0 && du * du + dv * dv <= r * r
    }

    /// The circle of the image resampled by `s` (pixel centres map by `u' = s (u + ½) − ½`).
    #[inline]
    pub fn scaled(&self, s: f64) -> Self {
        Self {
            cx: (self.cx + 0.5) * s - 0.5,
            cy: (self.cy + 0.5) * s - 0.5,
            radius: self.radius * s,
        }
    }

    /// Checks the values for a `width × height` image: finite, a radius of at least 8 px, the
    /// centre inside the image.
    pub fn validate_for_size(&self, width: usize, height: usize) -> Result<()> {
        let (w, h) = (width as f64, height as f64);
        let finite = self.cx.is_finite() && self.cy.is_finite() && self.radius.is_finite();
        if !(finite
            && self.radius >= 8.0
            && (0.0..=w).contains(&self.cx)
            && (0.0..=h).contains(&self.cy))
        {
            return Err(Error::InvalidIntrinsics(format!(
                "image circle at ({}, {}) of radius {} px does not fit the {width}×{height} photo: \
                 give its centre inside the photo and a radius of at least 8 px (or leave it out \
                 for a lens that lights the whole frame)",
                num(self.cx),
                num(self.cy),
                num(self.radius)
            )));
        }
        Ok(())
    }
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

fn is_rectilinear(l: &Lens) -> bool {
    l.is_rectilinear()
}

impl Intrinsics {
    /// A pinhole camera (no distortion).
    #[inline]
    pub fn new(f: f64, cx: f64, cy: f64) -> Self {
        Self {
            f,
            cx,
            cy,
            k1: 0.0,
            k2: 0.0,
            lens: Lens::Rectilinear,
            circle: None,
        }
    }

    /// Whether pixel `(u, v)` is lit and taken for texture, at least `inset` pixels inside the
    /// image circle's texture disc (always, without a circle).
    #[inline]
    pub fn sees(&self, u: f64, v: f64, inset: f64) -> bool {
        self.circle.is_none_or(|c| c.contains(u, v, inset))
    }

    /// The same camera with projection `lens` (f, c, k1, k2 kept).
    #[inline]
    pub fn with_lens(self, lens: Lens) -> Self {
        Self { lens, ..self }
    }

    /// Focal length from a horizontal field of view (degrees) through `lens`:
    /// `f = (W/2) / L(hfov/2)` (so a fisheye's hfov may exceed 180°, up to twice its reach).
    pub fn from_hfov_lens(lens: Lens, hfov_deg: f64, width: usize, height: usize) -> Result<Self> {
        if lens.is_rectilinear() {
            return Self::from_hfov(hfov_deg, width, height);
        }
        let top = 2.0 * lens.max_theta().to_degrees() - 1.0;
        if !(hfov_deg.is_finite() && hfov_deg > 1.0 && hfov_deg < top) {
            return Err(Error::InvalidIntrinsics(format!(
                "horizontal field of view {hfov_deg}° must be between 1° and {top}° for a {lens} lens"
            )));
        }
        let f = width as f64 / (2.0 * lens.radius(hfov_deg.to_radians() / 2.0));
        Ok(Self::centred(f, width, height).with_lens(lens))
    }

    /// Focal length from a horizontal field of view (degrees) for an image of `width` pixels, with
    /// the principal point at the image centre.
    pub fn from_hfov(hfov_deg: f64, width: usize, height: usize) -> Result<Self> {
        if !(hfov_deg.is_finite() && hfov_deg > 1.0 && hfov_deg < 179.0) {
            return Err(Error::InvalidIntrinsics(format!(
                "horizontal field of view {hfov_deg}° must be between 1° and 179°"
            )));
        }
        let f = width as f64 / (2.0 * (hfov_deg.to_radians() / 2.0).tan());
        Ok(Self::centred(f, width, height))
    }

    /// Focal length from the field of view across the LONGER side (a landscape shot's horizontal
    /// field of view, which also describes the same camera's portrait shots), principal point at
    /// the centre of this `width × height` image.
    pub fn from_long_side_fov(fov_deg: f64, width: usize, height: usize) -> Result<Self> {
        let k = Self::from_hfov(fov_deg, width.max(height), height)?;
        Ok(Self::centred(k.f, width, height))
    }

    /// Intrinsics with focal `f`, the principal point at the image centre and no distortion.
    #[inline]
    pub fn centred(f: f64, width: usize, height: usize) -> Self {
        Self::new(f, (width as f64 - 1.0) / 2.0, (height as f64 - 1.0) / 2.0)
    }

    /// The same camera for the image resampled by `s` (pixel centres map by `u' = s (u + ½) − ½`).
    #[inline]
    pub fn scaled(&self, s: f64) -> Self {
        let mut k = *self;
        k.f = self.f * s;
        k.cx = (self.cx + 0.5) * s - 0.5;
        k.cy = (self.cy + 0.5) * s - 0.5;
        k.circle = self.circle.map(|c| c.scaled(s));
        k
    }

    /// The intrinsics of an image of `w × h` pixels when `self` is for `ref_w × ref_h`: same focal
    /// length, principal point at the same offset from the image's own centre (portrait and
    /// landscape shots, or differently cropped frames, of one camera).
    #[inline]
    pub fn for_image(&self, ref_w: usize, ref_h: usize, w: usize, h: usize) -> Self {
        let mut k = *self;
        let (dx, dy) = (
            (w as f64 - ref_w as f64) / 2.0,
            (h as f64 - ref_h as f64) / 2.0,
        );
        k.cx += dx;
        k.cy += dy;
        if let Some(c) = &mut k.circle {
            c.cx += dx;
            c.cy += dy;
        }
        k
    }

    /// Horizontal field of view in degrees for an image of `width` pixels (through the lens,
    /// without the distortion; at most twice the lens's reach).
    pub fn hfov_deg(&self, width: usize) -> f64 {
        let r = width as f64 / (2.0 * self.f);
        if self.lens.is_rectilinear() {
            return (2.0 * r.atan()).to_degrees();
        }
        (2.0 * self.lens.theta(r).unwrap_or(self.lens.max_theta())).to_degrees()
    }

    /// Checks the values are usable (finite, positive focal, finite distortion).
    pub fn validate(&self) -> Result<()> {
        if !(self.f.is_finite() && self.f > 0.0) {
            return Err(Error::InvalidIntrinsics(format!(
                "focal length f = {} must be a positive number of pixels (f = W / (2 tan(hfov/2)))",
                num(self.f)
            )));
        }
        if !(self.cx.is_finite() && self.cy.is_finite()) {
            return Err(Error::InvalidIntrinsics(format!(
                "principal point ({}, {}) must be finite",
                num(self.cx),
                num(self.cy)
            )));
        }
        if !(self.k1.is_finite() && self.k2.is_finite()) {
            return Err(Error::InvalidIntrinsics(format!(
                "distortion k1 = {}, k2 = {} must be finite",
                num(self.k1),
                num(self.k2)
            )));
        }
        Ok(())
    }

    /// Checks the values for a `width × height` image: a focal length whose field of view across
    /// the longer side is 0.5–179.5° (a wider or narrower one is a typo or a unit mix-up), a
    /// principal point within one image size of the image, a distortion that moves the corners
    /// by less than their own radius, and a ray for every pixel: the corners lie inside the
    /// radius where the distortion polynomial folds back (see the module doc).
    pub fn validate_for_size(&self, width: usize, height: usize) -> Result<()> {
        self.validate()?;
        let long = width.max(height) as f64;
        let fov = 2.0 * (long / (2.0 * self.f)).atan().to_degrees();
        if self.lens.is_rectilinear() && !(0.5..=179.5).contains(&fov) {
            return Err(Error::InvalidIntrinsics(format!(
                "focal length f = {} px gives a {width}×{height} photo a {}° field of view; \
                 give f = W / (2 tan(fov/2)) for a field of view of 0.5° to 179.5° \
                 ({} to {} px here)",
                num(self.f),
                num(fov),
                num(long / (2.0 * 89.75f64.to_radians().tan())),
                num(long / (2.0 * 0.25f64.to_radians().tan()))
            )));
        }
        let (w, h) = (width as f64, height as f64);
        if !((-w..=2.0 * w).contains(&self.cx) && (-h..=2.0 * h).contains(&self.cy)) {
            return Err(Error::InvalidIntrinsics(format!(
                "principal point ({}, {}) is far outside the {width}×{height} photo; it is near \
                 the centre ({}, {}) for most cameras",
                num(self.cx),
                num(self.cy),
                (w - 1.0) / 2.0,
                (h - 1.0) / 2.0
            )));
        }
        let r2 = self.corner_radius2(w - 1.0, h - 1.0);
        let lim = self.max_distorted_radius2();
        if r2 >= lim {
            return Err(Error::InvalidIntrinsics(format!(
                "distortion k1 = {}, k2 = {} folds back inside the {width}×{height} image (f = {}): \
                 the corners would have no ray; use smaller coefficients",
                num(self.k1),
                num(self.k2),
                num(self.f)
            )));
        }
        let shift = self.k1 * r2 + self.k2 * r2 * r2;
        if shift.abs() > 1.0 {
            return Err(Error::InvalidIntrinsics(format!(
                "distortion k1 = {}, k2 = {} moves the corners of the {width}×{height} photo \
                 (f = {}) by {} % of their distance from the centre; real lenses stay well \
                 under 100 %: use smaller coefficients",
                num(self.k1),
                num(self.k2),
                num(self.f),
                num(100.0 * shift)
            )));
        }
        if let Some(c) = &self.circle {
            c.validate_for_size(width, height)?;
        }
        Ok(())
    }

    /// Largest squared normalised distance from the principal point of the corners of the pixel
    /// window `[0, x1] × [0, y1]`.
    pub fn corner_radius2(&self, x1: f64, y1: f64) -> f64 {
        let dx = self.cx.abs().max((x1 - self.cx).abs()) / self.f;
        let dy = self.cy.abs().max((y1 - self.cy).abs()) / self.f;
        dx * dx + dy * dy
    }

    /// Whether the lens has any distortion.
    #[inline]
    pub fn has_distortion(&self) -> bool {
        self.k1 != 0.0 || self.k2 != 0.0
    }

    /// The same camera seen at pyramid level `level` (see the module doc).
    #[inline]
    pub fn at_level(&self, level: usize) -> Self {
        let s = 0.5f64.powi(level as i32);
        Self {
            f: self.f * s,
            cx: (self.cx + 0.5) * s - 0.5,
            cy: (self.cy + 0.5) * s - 0.5,
            circle: self.circle.map(|c| c.scaled(s)),
            ..*self
        }
    }

    /// Squared undistorted radius below which D is monotone: the smallest positive root of
    /// `1 + 3 k1 x + 5 k2 x² = 0` (x = r²), or ∞.
    pub fn fold_radius2(&self) -> f64 {
        let (a, b) = (5.0 * self.k2, 3.0 * self.k1);
        let mut best = f64::INFINITY;
        if a == 0.0 {
            if b < 0.0 {
                best = -1.0 / b;
            }
        } else {
            let disc = b * b - 4.0 * a;
            if disc >= 0.0 {
                let sq = disc.sqrt();
                for x in [(-b - sq) / (2.0 * a), (-b + sq) / (2.0 * a)] {
                    if x > 0.0 {
                        best = best.min(x);
                    }
                }
            }
        }
        best
    }

    /// Squared distorted radius `D(fold)²`: pixels at or beyond it have no ray (∞ without a fold).
    pub fn max_distorted_radius2(&self) -> f64 {
        let x = self.fold_radius2();
        if x.is_finite() {
            let d = x.sqrt() * self.radial_factor(x);
            d * d
        } else {
            f64::INFINITY
        }
    }

    /// `1 + k1 r² + k2 r⁴` at `r2 = r²`.
    #[inline]
    pub fn radial_factor(&self, r2: f64) -> f64 {
        1.0 + r2 * (self.k1 + self.k2 * r2)
    }

    /// `D(n_u)`: undistorted → distorted normalised coordinates.
    #[inline]
    pub fn distort(&self, n: DVec2) -> DVec2 {
        n * self.radial_factor(n.length_squared())
    }

    /// Jacobian of D at `n`: `L I + (2 k1 + 4 k2 r²) n nᵀ` (symmetric), L the radial factor.
    #[inline]
    pub fn distort_jacobian(&self, n: DVec2) -> DMat2 {
        let r2 = n.length_squared();
        let l = self.radial_factor(r2);
        let beta = 2.0 * self.k1 + 4.0 * self.k2 * r2;
        DMat2::from_cols(
            DVec2::new(l + beta * n.x * n.x, beta * n.x * n.y),
            DVec2::new(beta * n.x * n.y, l + beta * n.y * n.y),
        )
    }

    /// `U(n_d) = D⁻¹(n_d)`: distorted → undistorted normalised coordinates, `None` when `n_d` is at
    /// or beyond the fold (no ray). The radius is found by Newton's method safeguarded by
    /// bisection on `[0, min(fold, bracket)]`, to `|Δr| ≤ 1e-15 (1 + r)`: D(U(n_d)) = n_d to a few
    /// ulps (tested).
    pub fn undistort(&self, nd: DVec2) -> Option<DVec2> {
        if !self.has_distortion() {
            return Some(nd);
        }
        let rd = nd.length();
        if rd == 0.0 {
            return Some(nd);
        }
        let d = |r: f64| r * self.radial_factor(r * r);
        let dd = |r: f64| 1.0 + r * r * (3.0 * self.k1 + 5.0 * self.k2 * r * r);
        let fold = self.fold_radius2();
        let mut lo = 0.0;
        let mut hi = if fold.is_finite() {
            fold.sqrt()
        } else {
            // No fold: D is increasing without bound (k2 ≥ 0); grow a bracket.
            let mut h = rd.max(1.0);
            for _ in 0..200 {
                if d(h) >= rd {
                    break;
                }
                h *= 2.0;
            }
            h
        };
        // (NaN-safe: a NaN D(hi) also has no ray.)
        let dh = d(hi);
        let bracketed = if fold.is_finite() { dh > rd } else { dh >= rd };
        if !bracketed {
            return None;
        }
        let mut r = rd.clamp(lo, hi);
        for _ in 0..100 {
            let e = d(r) - rd;
            if e > 0.0 {
                hi = r;
            } else {
                lo = r;
            }
            let mut next = r - e / dd(r);
            if !(next > lo && next < hi) {
                next = 0.5 * (lo + hi);
            }
            let done = (next - r).abs() <= 1e-15 * (1.0 + r);
            r = next;
            if done {
                break;
            }
        }
        Some(nd * (r / rd))
    }

    /// The ray of pixel `(u, v)`: `(U((u − cx)/f, (v − cy)/f), 1)` (not normalised; z = 1). A pixel
    /// beyond the fold (rejected by [`Intrinsics::validate_for_size`] for real images) gets the
    /// pinhole ray instead.
    ///
    /// Through a fisheye the ray is a unit vector, and a pixel beyond the lens's reach (outside
    /// an equisolid's or orthographic's image of the whole sphere) gets the ray at the reach.
    #[inline]
    pub fn unproject(&self, u: f64, v: f64) -> DVec3 {
        let nd = DVec2::new((u - self.cx) / self.f, (v - self.cy) / self.f);
        let n = self.undistort(nd).unwrap_or(nd);
        if self.lens.is_rectilinear() {
            return DVec3::new(n.x, n.y, 1.0);
        }
        self.lens.to_ray_clamped(n)
    }

    /// The ray of pixel `(u, v)`, `None` where the pixel has no ray (beyond the fold or the
    /// lens's reach).
    #[inline]
    pub fn try_unproject(&self, u: f64, v: f64) -> Option<DVec3> {
        let nd = DVec2::new((u - self.cx) / self.f, (v - self.cy) / self.f);
        self.lens.to_ray(self.undistort(nd)?)
    }

    /// Pixel of a camera ray; `None` when the ray is beyond the lens's reach (behind a
    /// rectilinear camera) or beyond the fold.
    #[inline]
    pub fn project(&self, r: DVec3) -> Option<(f64, f64)> {
        let n = if self.lens.is_rectilinear() {
            if r.z <= 1e-9 {
                return None;
            }
            DVec2::new(r.x / r.z, r.y / r.z)
        } else {
            self.lens.to_plane(r)?
        };
        if self.has_distortion() && n.length_squared() >= self.fold_radius2() {
            return None;
        }
        let p = self.distort(n);
        Some((self.f * p.x + self.cx, self.f * p.y + self.cy))
    }
}

/// Which radial distortion coefficients an alignment refines (the others keep their given values).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase", try_from = "String")]
pub enum RadialTerms {
    None,
    K1,
    K1K2,
}

impl RadialTerms {
    /// `[k1, k2]` refined.
    pub fn mask(self) -> [bool; 2] {
        match self {
            Self::None => [false, false],
            Self::K1 => [true, false],
            Self::K1K2 => [true, true],
        }
    }
}

impl std::fmt::Display for RadialTerms {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::None => "none",
            Self::K1 => "k1",
            Self::K1K2 => "k1k2",
        })
    }
}

impl TryFrom<String> for RadialTerms {
    type Error = Error;
    fn try_from(s: String) -> Result<Self> {
        s.parse()
    }
}

impl std::str::FromStr for RadialTerms {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "none" => Ok(Self::None),
            "k1" => Ok(Self::K1),
            "k1k2" => Ok(Self::K1K2),
            _ => Err(Error::BadOption(format!(
                "distortion '{s}': use none, k1 or k1k2"
            ))),
        }
    }
}

/// One source pixel warped into the target with its derivatives: see [`warp_point`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WarpPoint {
    /// Target pixel.
    pub p: DVec2,
    /// Target ray `r = M ray_a(n_u)` and its undistorted normalised coordinates `n' = P(r)`
    /// (pinhole: `ray_a = (n_u, 1)`, `P(r) = (r_x, r_y)/r_z`; a fisheye: [`Lens`]).
    pub r: DVec3,
    pub n: DVec2,
    /// `∂n'/∂r` as two rows: `∂p/∂θ = f J_D J_P ∂r/∂θ`.
    pub jp: [DVec3; 2],
    /// `J_D(n')`: the rotation derivatives of p are those of the pinhole warp times `f J_D`.
    pub jd: DMat2,
    /// `∂p/∂(f, cx, cy, k1, k2)` (same K on both sides, the level's values). With two focal
    /// lengths ([`warp_point_between`]) the f entry is along both scaled together, per unit of
    /// the target's: `(f_a/f_b) ∂p/∂f_a + ∂p/∂f_b`.
    pub dp: [DVec2; 5],
    /// `∂p/∂ln f_b = f_b D(n')`: the target's focal length alone (per-photo focal lengths).
    pub dp_ln_fb: DVec2,
}

/// The warp `p = f D(π(M (U((x − c)/f), 1))) + c` of source pixel `(u, v)` under `M = R_b R_aᵀ` and
/// its derivatives with respect to the shared intrinsics (both sides). `None` where the pixel has no
/// ray or the ray does not project.
///
/// Source side by the implicit function theorem on `D(n_u) = n_d`:
/// `dn_u = J_D(n_u)⁻¹ (dn_d − ∂D/∂k dk)`, with `dn_d = −(n_d df + dc)/f`, `∂D/∂k1 = n r²`,
/// `∂D/∂k2 = n r⁴`, and `J_D⁻¹ = (I − β n nᵀ/Λ)/L` (Sherman–Morrison, `Λ = L + β r²`), so the f and
/// k terms are radial: `J_D⁻¹ n = n/Λ`. Then `dr = M (dn_u, 0)`, `dn' = J_π dr` and
/// `dp = f J_D(n') dn' + (D(n') df, dc, f n' r'² dk1, f n' r'⁴ dk2)`.
#[inline]
pub fn warp_point(k: &Intrinsics, m: DMat3, u: f64, v: f64) -> Option<WarpPoint> {
    warp_point_between(k, k, m, u, v)
}

/// [`warp_point`] from a source camera `ka` to a target camera `kb` that share the lens (k1, k2)
/// but may differ in focal length and principal point (photos of different sizes, per-photo
/// focal lengths): the source side uses `f_a`, `c_a`, the target side `f_b`, `c_b`; a principal
/// point step moves both by the same amount, a focal step scales both by the same factor (see
/// [`WarpPoint::dp`]).
pub fn warp_point_between(
    ka: &Intrinsics,
    kb: &Intrinsics,
    m: DMat3,
    u: f64,
    v: f64,
) -> Option<WarpPoint> {
    let nd = DVec2::new((u - ka.cx) / ka.f, (v - ka.cy) / ka.f);
    let nu = ka.undistort(nd)?;
    let pinhole = ka.lens.is_rectilinear() && kb.lens.is_rectilinear();
    // Source ray and its derivative along n_u (pinhole: (n_u, 1), ∂ = the x, y axes).
    let (ra, ja) = if pinhole {
        (DVec3::new(nu.x, nu.y, 1.0), [DVec3::X, DVec3::Y])
    } else {
        ka.lens.to_ray_jacobian(nu)?
    };
    let r = m * ra;
    let (n, jp) = if pinhole {
        if r.z <= 1e-9 {
            return None;
        }
        let n = DVec2::new(r.x / r.z, r.y / r.z);
        let iz = 1.0 / r.z;
        (
            n,
            [
                DVec3::new(iz, 0.0, -n.x * iz),
                DVec3::new(0.0, iz, -n.y * iz),
            ],
        )
    } else {
        kb.lens.to_plane_jacobian(r)?
    };
    let rn2 = n.length_squared();
    if kb.has_distortion() && rn2 >= kb.fold_radius2() {
        return None;
    }
    let lp = kb.radial_factor(rn2);
    let jd = kb.distort_jacobian(n);
    let p = n * (kb.f * lp) + DVec2::new(kb.cx, kb.cy);
    // Source side.
    let ru2 = nu.length_squared();
    let lu = ka.radial_factor(ru2);
    let bu = 2.0 * ka.k1 + 4.0 * ka.k2 * ru2;
    let lam = lu + bu * ru2;
    let g_inv = |w: DVec2| (w - nu * (bu * nu.dot(w) / lam)) / lu;
    let dnu = [
        // (f_a/f_b) ∂n_u/∂f_a.
        -nu * (lu / lam) / kb.f,
        -g_inv(DVec2::X) / ka.f,
        -g_inv(DVec2::Y) / ka.f,
        -nu * (ru2 / lam),
        -nu * (ru2 * ru2 / lam),
    ];
    let direct = [
        n * lp,
        DVec2::X,
        DVec2::Y,
        n * (kb.f * rn2),
        n * (kb.f * rn2 * rn2),
    ];
    let mut dp = [DVec2::ZERO; 5];
    let (ma, mb) = (m * ja[0], m * ja[1]);
    for c in 0..5 {
        let dn = if pinhole {
            let iz = 1.0 / r.z;
            let dr = m.x_axis * dnu[c].x + m.y_axis * dnu[c].y;
            DVec2::new(dr.x - n.x * dr.z, dr.y - n.y * dr.z) * iz
        } else {
            let dr = ma * dnu[c].x + mb * dnu[c].y;
            DVec2::new(jp[0].dot(dr), jp[1].dot(dr))
        };
        dp[c] = jd * dn * kb.f + direct[c];
    }
    Some(WarpPoint {
        p,
        r,
        n,
        jp,
        jd,
        dp,
        dp_ln_fb: n * (lp * kb.f),
    })
}

/// Derivatives of the warped pixel `p = π(K M K⁻¹ x)` with respect to the shared `f, cx, cy`
/// (the same K on both sides), given the source ray `a = K⁻¹ x`, the matrix columns `m1, m2, m3`
/// of `M = R_j R_iᵀ`, and `r = M a`. Returns `[∂p/∂f, ∂p/∂cx, ∂p/∂cy]`, each `(∂u, ∂v)`.
///
/// With `(x̄, ȳ) = (r_x/r_z, r_y/r_z)` and `J_n(v) = ((v_x − x̄ v_z)/r_z, (v_y − ȳ v_z)/r_z)`:
/// `∂p/∂f = (x̄, ȳ) + J_n(m3)`, `∂p/∂cx = (1, 0) − J_n(m1)`, `∂p/∂cy = (0, 1) − J_n(m2)`.
#[inline]
pub fn warp_intrinsics_jacobian(m1: DVec3, m2: DVec3, m3: DVec3, r: DVec3) -> [[f64; 2]; 3] {
    let iz = 1.0 / r.z;
    let (xn, yn) = (r.x * iz, r.y * iz);
    let jn = |v: DVec3| [(v.x - xn * v.z) * iz, (v.y - yn * v.z) * iz];
    let a = jn(m3);
    let b = jn(m1);
    let c = jn(m2);
    [
        [xn + a[0], yn + a[1]],
        [1.0 - b[0], -b[1]],
        [-c[0], 1.0 - c[1]],
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::rotation::{quat_to_mat, Quat};

    fn warp(k: &Intrinsics, qi: Quat, qj: Quat, u: f64, v: f64) -> (f64, f64) {
        let m = quat_to_mat(qj) * quat_to_mat(qi).transpose();
        k.project(m * k.unproject(u, v)).unwrap()
    }

    #[test]
    fn intrinsics_jacobian_matches_finite_differences() {
        let k = Intrinsics::new(500.0, 321.0, 237.5);
        let qi = crate::geometry::rotation::normalize([0.99, 0.02, 0.1, -0.03]).unwrap();
        let qj = crate::geometry::rotation::normalize([0.97, -0.01, -0.2, 0.05]).unwrap();
        let m = quat_to_mat(qj) * quat_to_mat(qi).transpose();
        for (u, v) in [(10.0, 20.0), (600.0, 400.0), (320.0, 240.0)] {
            let a = k.unproject(u, v);
            let jac = warp_intrinsics_jacobian(m.x_axis, m.y_axis, m.z_axis, m * a);
            for (n, d) in jac.iter().enumerate() {
                let h = 1e-4;
                let (mut kp, mut km) = (k, k);
                match n {
                    0 => (kp.f += h, km.f -= h),
                    1 => (kp.cx += h, km.cx -= h),
                    _ => (kp.cy += h, km.cy -= h),
                };
                let (up, vp) = warp(&kp, qi, qj, u, v);
                let (um, vm) = warp(&km, qi, qj, u, v);
                let fd = [(up - um) / (2.0 * h), (vp - vm) / (2.0 * h)];
                assert!(
                    (fd[0] - d[0]).abs() < 1e-6 && (fd[1] - d[1]).abs() < 1e-6,
                    "param {n}: {d:?} vs {fd:?}"
                );
            }
        }
    }

    #[test]
    fn level_scaling_keeps_pixel_centres() {
        let k = Intrinsics::centred(500.0, 640, 480);
        let k2 = k.at_level(1);
        assert!((k2.cx - 159.5).abs() < 1e-12 && (k2.cy - 119.5).abs() < 1e-12);
        assert!((k2.f - 250.0).abs() < 1e-12);
    }

    #[test]
    fn hfov_round_trip_and_validation() {
        let k = Intrinsics::from_hfov(60.0, 640, 480).unwrap();
        assert!((k.f - 554.2562584220407).abs() < 1e-9);
        assert!((k.hfov_deg(640) - 60.0).abs() < 1e-12);
        assert!(Intrinsics::from_hfov(0.0, 640, 480).is_err());
        for f in [f64::NAN, 0.0, -3.0] {
            assert!(Intrinsics::new(f, 0.0, 0.0).validate().is_err());
        }
    }

    fn distorted() -> Intrinsics {
        Intrinsics {
            k1: -0.08,
            k2: 0.012,
            ..Intrinsics::new(500.0, 321.0, 237.5)
        }
    }

    #[test]
    fn undistort_inverts_distort() {
        for (k1, k2) in [
            (-0.05, 0.0),
            (-0.2, 0.03),
            (0.1, 0.0),
            (0.05, -0.01),
            (0.0, 0.02),
        ] {
            let k = Intrinsics {
                k1,
                k2,
                ..Intrinsics::new(500.0, 320.0, 240.0)
            };
            let lim = k.fold_radius2().min(4.0).sqrt();
            for i in 0..200 {
                let a = i as f64 * 0.7;
                let r = lim * 0.98 * (i as f64 / 199.0);
                let n = DVec2::new(a.cos(), a.sin()) * r;
                let back = k.undistort(k.distort(n)).unwrap();
                assert!(
                    (back - n).length() < 1e-13,
                    "k {k1} {k2} r {r}: {n} -> {back}"
                );
                let d = k.distort(k.undistort(n).unwrap_or(n));
                if k.undistort(n).is_some() {
                    assert!((d - n).length() < 1e-13);
                }
            }
            // Pixel round trip through the ray.
            for (u, v) in [(0.0, 0.0), (639.0, 479.0), (100.5, 400.25)] {
                let (pu, pv) = k.project(k.unproject(u, v) * 3.0).unwrap();
                assert!((pu - u).abs() < 1e-9 && (pv - v).abs() < 1e-9);
            }
        }
        // Beyond the fold there is no ray, and rays beyond it do not project.
        let k = Intrinsics {
            k1: -0.3,
            ..Intrinsics::new(100.0, 50.0, 50.0)
        };
        let fold = k.fold_radius2();
        assert!((fold - 1.0 / 0.9).abs() < 1e-12);
        assert!(k.undistort(DVec2::new(2.0, 0.0)).is_none());
        assert!(k
            .project(DVec3::new(fold.sqrt() * 1.01, 0.0, 1.0))
            .is_none());
        assert!(k.validate_for_size(400, 400).is_err());
        let centred = Intrinsics {
            k1: -0.3,
            ..Intrinsics::centred(100.0, 90, 90)
        };
        assert!(centred.validate_for_size(90, 90).is_ok());
        assert!(centred.validate_for_size(110, 110).is_err());
        assert_eq!(Intrinsics::new(1.0, 0.0, 0.0).fold_radius2(), f64::INFINITY);
    }

    #[test]
    fn distortion_jacobian_matches_finite_differences() {
        let k = distorted();
        for n in [
            DVec2::new(0.3, -0.2),
            DVec2::new(-0.6, 0.45),
            DVec2::new(0.0, 0.1),
        ] {
            let j = k.distort_jacobian(n);
            for c in 0..2 {
                let mut h = DVec2::ZERO;
                h[c] = 1e-6;
                let fd = (k.distort(n + h) - k.distort(n - h)) / 2e-6;
                assert!((fd - j.col(c)).length() < 1e-8, "{fd} vs {}", j.col(c));
            }
        }
    }

    #[test]
    fn distorted_warp_jacobian_matches_finite_differences() {
        let qi = crate::geometry::rotation::normalize([0.99, 0.02, 0.1, -0.03]).unwrap();
        let qj = crate::geometry::rotation::normalize([0.97, -0.01, -0.2, 0.05]).unwrap();
        let m = quat_to_mat(qj) * quat_to_mat(qi).transpose();
        for k in [distorted(), Intrinsics::new(500.0, 321.0, 237.5)] {
            for (u, v) in [(10.0, 20.0), (600.0, 400.0), (320.0, 240.0), (150.0, 420.0)] {
                let w = warp_point(&k, m, u, v).unwrap();
                let (pu, pv) = warp(&k, qi, qj, u, v);
                assert!((w.p - DVec2::new(pu, pv)).length() < 1e-9);
                for (n, d) in w.dp.iter().enumerate() {
                    let h = if n < 3 { 1e-4 } else { 1e-6 };
                    let bump = |s: f64| {
                        let mut kk = k;
                        match n {
                            0 => kk.f += s,
                            1 => kk.cx += s,
                            2 => kk.cy += s,
                            3 => kk.k1 += s,
                            _ => kk.k2 += s,
                        };
                        let (a, b) = warp(&kk, qi, qj, u, v);
                        DVec2::new(a, b)
                    };
                    let fd = (bump(h) - bump(-h)) / (2.0 * h);
                    let tol = 1e-6 * (1.0 + fd.length());
                    assert!(
                        (fd - *d).length() < tol,
                        "k1 {} param {n} at ({u}, {v}): {d} vs {fd}",
                        k.k1
                    );
                }
                if !k.has_distortion() {
                    let old = warp_intrinsics_jacobian(m.x_axis, m.y_axis, m.z_axis, w.r);
                    for c in 0..3 {
                        assert!((DVec2::from(old[c]) - w.dp[c]).length() < 1e-9);
                    }
                }
                // Rotation: bumping M by a small rotation of the target moves p by f J_D dn'.
                for axis in 0..3 {
                    let mut t = DVec3::ZERO;
                    t[axis] = 1e-6;
                    let rp = crate::geometry::rotation::axis_angle(t.normalize(), 1e-6);
                    let rm = crate::geometry::rotation::axis_angle(t.normalize(), -1e-6);
                    let nu = k.unproject(u, v);
                    let proj = |r: DMat3| {
                        let (a, b) = k.project(r * m * nu).unwrap();
                        DVec2::new(a, b)
                    };
                    let fd = (proj(rp) - proj(rm)) / 2e-6;
                    // Analytic: dr = [axis]× r, dn' = J_π dr, dp = f J_D dn'.
                    let dr = t.normalize().cross(w.r);
                    let dn = DVec2::new(dr.x - w.n.x * dr.z, dr.y - w.n.y * dr.z) / w.r.z;
                    let an = w.jd * dn * k.f;
                    assert!(
                        (fd - an).length() < 1e-5 * (1.0 + an.length()),
                        "{fd} vs {an}"
                    );
                }
            }
        }
    }

    /// The two cameras with parameter `n` bumped by `s`: 0..5 the shared ones (f scaling both per
    /// unit of f_b, cx, cy, k1, k2), 5 ln f_b alone.
    fn bumped(ka: Intrinsics, kb: Intrinsics, n: usize, s: f64) -> (Intrinsics, Intrinsics) {
        let (mut a, mut b) = (ka, kb);
        match n {
            0 => (a.f *= 1.0 + s / kb.f, b.f += s),
            1 => (a.cx += s, b.cx += s),
            2 => (a.cy += s, b.cy += s),
            3 => (a.k1 += s, b.k1 += s),
            4 => (a.k2 += s, b.k2 += s),
            _ => ((), b.f *= s.exp()),
        };
        (a, b)
    }

    #[test]
    fn warp_between_two_focal_lengths_matches_finite_differences() {
        let qi = crate::geometry::rotation::normalize([0.99, 0.02, 0.1, -0.03]).unwrap();
        let qj = crate::geometry::rotation::normalize([0.97, -0.01, -0.2, 0.05]).unwrap();
        let m = quat_to_mat(qj) * quat_to_mat(qi).transpose();
        for lens in [distorted(), Intrinsics::new(500.0, 321.0, 237.5)] {
            let ka = Intrinsics {
                f: lens.f * 1.04,
                cx: lens.cx - 12.0,
                cy: lens.cy + 7.0,
                ..lens
            };
            let kb = lens;
            let warp2 = |ka: &Intrinsics, kb: &Intrinsics, u: f64, v: f64| {
                let (a, b) = kb.project(m * ka.unproject(u, v)).unwrap();
                DVec2::new(a, b)
            };
            for (u, v) in [(10.0, 20.0), (600.0, 400.0), (320.0, 240.0), (150.0, 420.0)] {
                let w = warp_point_between(&ka, &kb, m, u, v).unwrap();
                assert!((w.p - warp2(&ka, &kb, u, v)).length() < 1e-9);
                // 0..5: the shared parameters (f scaling both per unit of f_b); 5: ln f_b alone.
                for n in 0..6 {
                    let h = if n < 3 { 1e-4 } else { 1e-6 };
                    let bump = |s: f64| {
                        let (a, b) = bumped(ka, kb, n, s);
                        warp2(&a, &b, u, v)
                    };
                    let fd = (bump(h) - bump(-h)) / (2.0 * h);
                    let d = if n < 5 { w.dp[n] } else { w.dp_ln_fb };
                    assert!(
                        (fd - d).length() < 1e-6 * (1.0 + fd.length()),
                        "k1 {} param {n} at ({u}, {v}): {d} vs {fd}",
                        lens.k1
                    );
                }
            }
        }
    }

    /// A 150° camera (100° for the lenses that reach 90°) for lens `l` on a 900×600 photo, with distortion.
    fn lens_camera(l: Lens) -> Intrinsics {
        let hfov = if l.max_theta() > 2.0 { 150.0 } else { 100.0 };
        Intrinsics {
            k1: -0.02,
            k2: 0.004,
            cx: 452.0,
            cy: 297.5,
            ..Intrinsics::from_hfov_lens(l, hfov, 900, 600).unwrap()
        }
    }

    #[test]
    fn every_lens_round_trips_pixels() {
        for l in Lens::ALL {
            let k = lens_camera(l);
            assert!(k.validate_for_size(900, 600).is_ok(), "{l}");
            for (u, v) in [(0.0, 0.0), (899.0, 599.0), (452.0, 297.5), (100.5, 400.25)] {
                let ray = k.unproject(u, v);
                assert_eq!(Some(ray), k.try_unproject(u, v));
                let (pu, pv) = k.project(ray * 2.5).unwrap();
                assert!(
                    (pu - u).abs() < 1e-8 && (pv - v).abs() < 1e-8,
                    "{l} ({u}, {v})"
                );
            }
            // The lens, not the pinhole: a point 80° off the axis lands at f L(80°) (k = 0).
            let k0 = Intrinsics {
                k1: 0.0,
                k2: 0.0,
                ..k
            };
            let t = 80f64.to_radians();
            let (pu, _) = k0.project(DVec3::new(t.sin(), 0.0, t.cos())).unwrap();
            assert!((pu - k0.cx - k0.f * l.radius(t)).abs() < 1e-9, "{l}");
        }
        // A fisheye sees beside and behind itself; the pinhole does not.
        let fish = lens_camera(Lens::Equidistant);
        assert!(fish.project(DVec3::new(1.0, 0.0, -0.2)).is_some());
        assert!(lens_camera(Lens::Rectilinear)
            .project(DVec3::new(1.0, 0.0, -0.2))
            .is_none());
        let fov = Intrinsics::from_hfov_lens(Lens::Equisolid, 150.0, 900, 600).unwrap();
        assert!((fov.hfov_deg(900) - 150.0).abs() < 1e-9);
        assert!(Intrinsics::from_hfov_lens(Lens::Equidistant, 200.0, 900, 600).is_ok());
        assert!(Intrinsics::from_hfov_lens(Lens::Orthographic, 200.0, 900, 600).is_err());
    }

    #[test]
    fn every_lens_warp_jacobian_matches_finite_differences() {
        let qi = crate::geometry::rotation::normalize([0.98, 0.05, 0.15, -0.03]).unwrap();
        let qj = crate::geometry::rotation::normalize([0.97, -0.01, -0.1, 0.05]).unwrap();
        let m = quat_to_mat(qj) * quat_to_mat(qi).transpose();
        for l in Lens::ALL {
            let kb = lens_camera(l);
            let ka = Intrinsics {
                f: kb.f * 1.03,
                cx: kb.cx - 9.0,
                cy: kb.cy + 5.0,
                ..kb
            };
            let warp2 = |ka: &Intrinsics, kb: &Intrinsics, m: DMat3, u: f64, v: f64| {
                let (a, b) = kb.project(m * ka.unproject(u, v))?;
                Some(DVec2::new(a, b))
            };
            let mut checked = 0;
            for (u, v) in [(10.0, 20.0), (850.0, 500.0), (452.0, 300.0), (150.0, 420.0)] {
                let Some(w) = warp_point_between(&ka, &kb, m, u, v) else {
                    continue;
                };
                checked += 1;
                assert!(
                    (w.p - warp2(&ka, &kb, m, u, v).unwrap()).length() < 1e-9,
                    "{l}"
                );
                for n in 0..6 {
                    let h = if n < 3 { 1e-4 } else { 1e-6 };
                    let bump = |s: f64| {
                        let (a, b) = bumped(ka, kb, n, s);
                        warp2(&a, &b, m, u, v).unwrap()
                    };
                    let fd = (bump(h) - bump(-h)) / (2.0 * h);
                    let d = if n < 5 { w.dp[n] } else { w.dp_ln_fb };
                    assert!(
                        (fd - d).length() < 2e-6 * (1.0 + fd.length()),
                        "{l} param {n} at ({u}, {v}): {d} vs {fd}"
                    );
                }
                // Rotation of the target by a small angle about each axis: dp = f J_D J_P dr.
                for axis in 0..3 {
                    let mut t = DVec3::ZERO;
                    t[axis] = 1.0;
                    let rot = |s: f64| crate::geometry::rotation::axis_angle(t, s) * m;
                    let fd = (warp2(&ka, &kb, rot(1e-6), u, v).unwrap()
                        - warp2(&ka, &kb, rot(-1e-6), u, v).unwrap())
                        / 2e-6;
                    let dr = t.cross(w.r);
                    let dn = DVec2::new(w.jp[0].dot(dr), w.jp[1].dot(dr));
                    let an = w.jd * dn * kb.f;
                    assert!(
                        (fd - an).length() < 1e-5 * (1.0 + an.length()),
                        "{l} axis {axis}: {fd} vs {an}"
                    );
                }
            }
            assert!(checked >= 3, "{l}: only {checked} points overlap");
        }
    }
}
