//! Pinhole camera intrinsics, projection and its derivatives.
//!
//! **Convention:** pixel `(u, v)` is the centre of column u, row v; the image centre is
//! `((W−1)/2, (H−1)/2)`. `ray_cam = K⁻¹ (u, v, 1)ᵀ` with `K = [[f, 0, cx], [0, f, cy], [0, 0, 1]]`;
//! the camera looks along +z, x right, y down. Pyramid level `l` (scale `s = 2⁻ˡ`, 2×2 box
//! decimation) sees the same camera with `f_l = s f` and `c_l = s (c + ½) − ½`.

use glam::DVec3;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// Shared internal calibration: focal length and principal point, in full-resolution pixels.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    pub f: f64,
    pub cx: f64,
    pub cy: f64,
}

impl Intrinsics {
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

    /// Intrinsics with focal `f` and the principal point at the image centre.
    #[inline]
    pub fn centred(f: f64, width: usize, height: usize) -> Self {
        Self {
            f,
            cx: (width as f64 - 1.0) / 2.0,
            cy: (height as f64 - 1.0) / 2.0,
        }
    }

    /// The same camera for the image resampled by `s` (pixel centres map by `u' = s (u + ½) − ½`).
    #[inline]
    pub fn scaled(&self, s: f64) -> Self {
        let mut k = *self;
        k.f = self.f * s;
        k.cx = (self.cx + 0.5) * s - 0.5;
        k.cy = (self.cy + 0.5) * s - 0.5;
        k
    }

    /// The intrinsics of an image of `w × h` pixels when `self` is for `ref_w × ref_h`: same focal
    /// length, principal point at the same offset from the image's own centre (portrait and
    /// landscape shots, or differently cropped frames, of one camera).
    #[inline]
    pub fn for_image(&self, ref_w: usize, ref_h: usize, w: usize, h: usize) -> Self {
        let mut k = *self;
        k.cx += (w as f64 - ref_w as f64) / 2.0;
        k.cy += (h as f64 - ref_h as f64) / 2.0;
        k
    }

    /// Horizontal field of view in degrees for an image of `width` pixels.
    pub fn hfov_deg(&self, width: usize) -> f64 {
        (2.0 * (width as f64 / (2.0 * self.f)).atan()).to_degrees()
    }

    /// Checks the values are usable (finite, positive focal).
    pub fn validate(&self) -> Result<()> {
        if !(self.f.is_finite() && self.f > 0.0) {
            return Err(Error::InvalidIntrinsics(format!(
                "focal length f = {} must be a positive number of pixels (f = W / (2 tan(hfov/2)))",
                self.f
            )));
        }
        if !(self.cx.is_finite() && self.cy.is_finite()) {
            return Err(Error::InvalidIntrinsics(format!(
                "principal point ({}, {}) must be finite",
                self.cx, self.cy
            )));
        }
        Ok(())
    }

    /// The same camera seen at pyramid level `level` (see the module doc).
    #[inline]
    pub fn at_level(&self, level: usize) -> Self {
        let s = 0.5f64.powi(level as i32);
        Self {
            f: self.f * s,
            cx: (self.cx + 0.5) * s - 0.5,
            cy: (self.cy + 0.5) * s - 0.5,
        }
    }

    /// `K⁻¹ (u, v, 1)ᵀ` (not normalised; z = 1).
    #[inline]
    pub fn unproject(&self, u: f64, v: f64) -> DVec3 {
        DVec3::new((u - self.cx) / self.f, (v - self.cy) / self.f, 1.0)
    }

    /// Pixel of a camera ray; `None` when the ray points behind the camera.
    #[inline]
    pub fn project(&self, r: DVec3) -> Option<(f64, f64)> {
        if r.z <= 1e-9 {
            return None;
        }
        Some((self.f * r.x / r.z + self.cx, self.f * r.y / r.z + self.cy))
    }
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
    use crate::rotation::{quat_to_mat, Quat};

    fn warp(k: &Intrinsics, qi: Quat, qj: Quat, u: f64, v: f64) -> (f64, f64) {
        let m = quat_to_mat(qj) * quat_to_mat(qi).transpose();
        k.project(m * k.unproject(u, v)).unwrap()
    }

    #[test]
    fn intrinsics_jacobian_matches_finite_differences() {
        let k = Intrinsics {
            f: 500.0,
            cx: 321.0,
            cy: 237.5,
        };
        let qi = crate::rotation::normalize([0.99, 0.02, 0.1, -0.03]).unwrap();
        let qj = crate::rotation::normalize([0.97, -0.01, -0.2, 0.05]).unwrap();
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
            assert!(Intrinsics {
                f,
                cx: 0.0,
                cy: 0.0
            }
            .validate()
            .is_err());
        }
    }
}
