//! Lens projections: how the angle θ between a camera ray and the optical axis (+z) becomes the
//! f-normalised radius `r` on the image plane, before the radial polynomial of
//! [`crate::geometry::camera`] acts on it and the pixel is `f r + c`.
//!
//! **Convention** (that of `../shared/bench/synth.py --lens` and of Hugin/PanoTools): a camera ray
//! `(x, y, z)` has `θ = atan2(ρ, z)`, `ρ = |(x, y)|`, θ ∈ [0, π] (rays behind the camera included),
//! and f-normalised coordinates `n = L(θ) (x, y)/ρ` with
//!
//! | lens | `L(θ)` | reach (θ below) |
//! |---|---|---|
//! | rectilinear | `tan θ` | 90° |
//! | equidistant ("fisheye") | `θ` | 180° |
//! | equisolid | `2 sin(θ/2)` | 180° |
//! | stereographic | `2 tan(θ/2)` | 180° |
//! | orthographic | `sin θ` | 90° |
//!
//! so a lens of reach 180° images fields of view up to 360° in principle (the issue asks 200°).
//! The inverse maps `n` to the unit ray `(sin θ n/|n|, cos θ)`, θ = L⁻¹(|n|); the rectilinear lens
//! keeps the un-normalised ray `(n, 1)` the rest of the code was written for (the fast path).

use glam::{DVec2, DVec3};
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// The projection of a lens (see the module doc for the formulas).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Lens {
    /// `r = tan θ`: the pinhole of ordinary lenses.
    #[default]
    Rectilinear,
    /// `r = θ`: most fisheye lenses (Hugin's full-frame and circular fisheye).
    #[serde(alias = "fisheye")]
    Equidistant,
    /// `r = 2 sin(θ/2)`: equal-area fisheyes (many modern ones).
    Equisolid,
    /// `r = 2 tan(θ/2)`: conformal fisheyes (e.g. Samyang 8 mm).
    Stereographic,
    /// `r = sin θ`: orthographic fisheyes.
    Orthographic,
}

impl Lens {
    /// Every projection, rectilinear first.
    pub const ALL: [Lens; 5] = [
        Lens::Rectilinear,
        Lens::Equidistant,
        Lens::Equisolid,
        Lens::Stereographic,
        Lens::Orthographic,
    ];

    /// Whether this is the pinhole projection (the fast paths of the kernel and the homography
    /// placement hold only for it).
    #[inline]
    pub fn is_rectilinear(self) -> bool {
        self == Lens::Rectilinear
    }

    /// The name used in cameras.json and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Lens::Rectilinear => "rectilinear",
            Lens::Equidistant => "equidistant",
            Lens::Equisolid => "equisolid",
            Lens::Stereographic => "stereographic",
            Lens::Orthographic => "orthographic",
        }
    }

    /// The angle θ (radians) the projection reaches: rays at or beyond it are not imaged.
    #[inline]
    pub fn max_theta(self) -> f64 {
        match self {
            Lens::Rectilinear | Lens::Orthographic => std::f64::consts::FRAC_PI_2,
            _ => std::f64::consts::PI,
        }
    }

    /// `L(θ)`, the f-normalised radius of a ray at angle θ off the axis.
    #[inline]
    pub fn radius(self, theta: f64) -> f64 {
        match self {
            Lens::Rectilinear => theta.tan(),
            Lens::Equidistant => theta,
            Lens::Equisolid => 2.0 * (0.5 * theta).sin(),
            Lens::Stereographic => 2.0 * (0.5 * theta).tan(),
            Lens::Orthographic => theta.sin(),
        }
    }

    /// `L′(θ) = dr/dθ` (positive below the reach).
    #[inline]
    pub fn radius_derivative(self, theta: f64) -> f64 {
        match self {
            Lens::Rectilinear => {
                let t = theta.tan();
                1.0 + t * t
            }
            Lens::Equidistant => 1.0,
            Lens::Equisolid => (0.5 * theta).cos(),
            Lens::Stereographic => {
                let t = (0.5 * theta).tan();
                1.0 + t * t
            }
            Lens::Orthographic => theta.cos(),
        }
    }

    /// `L⁻¹(r)`: the angle off the axis of radius `r ≥ 0`, `None` at or beyond the reach
    /// (`L(max_theta)`: ∞, π, 2, ∞, 1).
    #[inline]
    pub fn theta(self, r: f64) -> Option<f64> {
        let t = match self {
            Lens::Rectilinear => r.atan(),
            Lens::Equidistant => r,
            Lens::Equisolid if r < 2.0 => 2.0 * (0.5 * r).asin(),
            Lens::Stereographic => 2.0 * (0.5 * r).atan(),
            Lens::Orthographic if r < 1.0 => r.asin(),
            _ => return None,
        };
        (t.is_finite() && t < self.max_theta()).then_some(t)
    }

    /// `(sin θ/r, q)` at radius `r = L(θ)`, `q = (d/dr)(sin θ/r) / r`, with the small-radius limits
    /// (`sin θ/r → 1` for every lens since `L′(0) = 1`; `q → 2a − 1/3` for `θ = r + a r³ + …`).
    fn sinc(self, r: f64, theta: f64) -> (f64, f64) {
        if r < 1e-4 {
            let q = match self {
                Lens::Rectilinear => -1.0,
                Lens::Equidistant => -1.0 / 3.0,
                Lens::Equisolid => -0.25,
                Lens::Stereographic => -0.5,
                Lens::Orthographic => 0.0,
            };
            (1.0 + 0.5 * q * r * r, q)
        } else {
            let (s, c) = theta.sin_cos();
            let dtheta = 1.0 / self.radius_derivative(theta);
            (s / r, (c * dtheta * r - s) / (r * r * r))
        }
    }

    /// The ray of f-normalised coordinates `n` (see the module doc), `None` beyond the reach.
    #[inline]
    pub fn to_ray(self, n: DVec2) -> Option<DVec3> {
        if self.is_rectilinear() {
            return Some(DVec3::new(n.x, n.y, 1.0));
        }
        let r = n.length();
        let theta = self.theta(r)?;
        let (s, _) = self.sinc(r, theta);
        Some(DVec3::new(n.x * s, n.y * s, theta.cos()))
    }

    /// [`Lens::to_ray`], or beyond the reach the unit ray at the reach in the direction of `n`
    /// (for callers that need a ray for every point, e.g. a pixel outside an equisolid's image
    /// of the whole sphere).
    #[inline]
    pub fn to_ray_clamped(self, n: DVec2) -> DVec3 {
        self.to_ray(n).unwrap_or_else(|| {
            let (s, c) = self.max_theta().sin_cos();
            let e = n.try_normalize().unwrap_or(DVec2::X);
            DVec3::new(e.x * s, e.y * s, c)
        })
    }

    /// [`Lens::to_ray`] and its derivatives `∂ray/∂n_x`, `∂ray/∂n_y`:
    /// `∂(s n)/∂n = s I + q n nᵀ`, `∂cos θ/∂n = −s θ′(r) nᵀ` (`s = sin θ/r`, `θ′ = 1/L′(θ)`).
    pub fn to_ray_jacobian(self, n: DVec2) -> Option<(DVec3, [DVec3; 2])> {
        if self.is_rectilinear() {
            return Some((DVec3::new(n.x, n.y, 1.0), [DVec3::X, DVec3::Y]));
        }
        let r = n.length();
        let theta = self.theta(r)?;
        let (s, q) = self.sinc(r, theta);
        let dz = -s / self.radius_derivative(theta);
        let col = |c: usize| {
            let e = if c == 0 { DVec2::X } else { DVec2::Y };
            let xy = e * s + n * (q * n[c]);
            DVec3::new(xy.x, xy.y, dz * n[c])
        };
        Some((DVec3::new(n.x * s, n.y * s, theta.cos()), [col(0), col(1)]))
    }

    /// The f-normalised coordinates of camera ray `ray` (any length), `None` when it is at or
    /// beyond the reach (behind a rectilinear camera, beyond 180° off the axis of a fisheye).
    #[inline]
    pub fn to_plane(self, ray: DVec3) -> Option<DVec2> {
        self.to_plane_jacobian(ray).map(|(n, _)| n)
    }

    /// [`Lens::to_plane`] and its Jacobian `∂n/∂ray` as two rows. With `e = (x, y)/ρ`,
    /// `R² = ρ² + z²`: `dθ = (z eᵀ d(x, y) − ρ dz)/R²` and
    /// `dn = L′(θ) e dθ + (L(θ)/ρ)(I − e eᵀ) d(x, y)` (on the axis, `L(θ)/ρ → 1/z`).
    pub fn to_plane_jacobian(self, ray: DVec3) -> Option<(DVec2, [DVec3; 2])> {
        let (x, y, z) = (ray.x, ray.y, ray.z);
        if self.is_rectilinear() {
            if z <= 1e-9 {
                return None;
            }
            let iz = 1.0 / z;
            let n = DVec2::new(x * iz, y * iz);
            return Some((
                n,
                [
                    DVec3::new(iz, 0.0, -n.x * iz),
                    DVec3::new(0.0, iz, -n.y * iz),
                ],
            ));
        }
        let rho = x.hypot(y);
        let big2 = rho * rho + z * z;
        if !(big2 > 0.0 && big2.is_finite()) {
            return None;
        }
        let theta = rho.atan2(z);
        if theta >= self.max_theta() * (1.0 - 1e-9) {
            return None;
        }
        let l = self.radius(theta);
        let dl = self.radius_derivative(theta);
        let (e, t) = if rho > 0.0 {
            (DVec2::new(x / rho, y / rho), l / rho)
        } else {
            (DVec2::X, 1.0 / z)
        };
        let n = e * l;
        let a = dl * z / big2;
        let row = |c: usize| {
            let ec = e[c];
            DVec3::new(
                a * ec * e.x + t * (f64::from(c == 0) - ec * e.x),
                a * ec * e.y + t * (f64::from(c == 1) - ec * e.y),
                -dl * ec * rho / big2,
            )
        };
        Some((n, [row(0), row(1)]))
    }

    /// Hugin's lens type number (`f` in a `.pto` i-line): 0 rectilinear, 2 circular fisheye
    /// (equidistant; Hugin's 3 full-frame fisheye is the same projection), 8 orthographic,
    /// 10 stereographic, 21 equisolid.
    pub fn hugin_type(self) -> u32 {
        match self {
            Lens::Rectilinear => 0,
            Lens::Equidistant => 3,
            Lens::Orthographic => 8,
            Lens::Stereographic => 10,
            Lens::Equisolid => 21,
        }
    }

    /// The lens of Hugin's type number (see [`Lens::hugin_type`]); `None` for the types that are
    /// not lenses (1 panoramic, 4 equirectangular, …).
    pub fn from_hugin_type(t: u32) -> Option<Lens> {
        match t {
            0 => Some(Lens::Rectilinear),
            2 | 3 => Some(Lens::Equidistant),
            8 => Some(Lens::Orthographic),
            10 => Some(Lens::Stereographic),
            21 => Some(Lens::Equisolid),
            _ => None,
        }
    }
}

impl std::fmt::Display for Lens {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Lens {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s.to_ascii_lowercase().as_str() {
            "rectilinear" => Ok(Lens::Rectilinear),
            "fisheye" | "equidistant" => Ok(Lens::Equidistant),
            "equisolid" => Ok(Lens::Equisolid),
            "stereographic" => Ok(Lens::Stereographic),
            "orthographic" => Ok(Lens::Orthographic),
            _ => Err(Error::BadOption(format!(
                "lens '{s}': use rectilinear, fisheye (= equidistant), equisolid, stereographic \
                 or orthographic"
            ))),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn angles(l: Lens) -> Vec<f64> {
        let top = l.max_theta().min(100f64.to_radians() + 0.7) * 0.999;
        (0..=60)
            .map(|i| top * i as f64 / 60.0)
            .chain([1e-9, 3e-5, 2e-4])
            .collect()
    }

    #[test]
    fn radius_round_trip_and_derivative() {
        for l in Lens::ALL {
            for t in angles(l) {
                let r = l.radius(t);
                let back = l.theta(r).unwrap();
                assert!((back - t).abs() < 1e-12 * (1.0 + t), "{l} θ {t}: {back}");
                let h = 1e-6;
                if t > h {
                    let fd = (l.radius(t + h) - l.radius(t - h)) / (2.0 * h);
                    let d = l.radius_derivative(t);
                    assert!((fd - d).abs() < 1e-6 * (1.0 + d), "{l} θ {t}: {d} vs {fd}");
                }
            }
            assert!(
                l.theta(l.radius(l.max_theta()) * 1.0001 + 1e-9).is_none() || {
                    // Unbounded radii (rectilinear, stereographic) never leave the reach.
                    matches!(l, Lens::Rectilinear | Lens::Stereographic)
                }
            );
        }
    }

    #[test]
    fn ray_round_trip_every_projection() {
        for l in Lens::ALL {
            for t in angles(l) {
                for phi in [0.0f64, 0.7, 2.0, -2.9] {
                    let n = DVec2::new(phi.cos(), phi.sin()) * l.radius(t);
                    let ray = l.to_ray(n).unwrap();
                    let dir = ray.normalize();
                    let want = DVec3::new(t.sin() * phi.cos(), t.sin() * phi.sin(), t.cos());
                    assert!((dir - want).length() < 1e-12, "{l} θ {t}: {dir} vs {want}");
                    for scale in [1.0, 3.5] {
                        let back = l.to_plane(ray * scale).unwrap();
                        assert!(
                            (back - n).length() < 1e-11 * (1.0 + n.length()),
                            "{l} θ {t}"
                        );
                    }
                }
            }
        }
        // Rays beyond the reach do not project: behind a rectilinear or orthographic camera,
        // straight back for the fisheyes.
        assert!(Lens::Rectilinear
            .to_plane(DVec3::new(1.0, 0.0, -0.1))
            .is_none());
        assert!(Lens::Orthographic
            .to_plane(DVec3::new(1.0, 0.0, -0.1))
            .is_none());
        for l in [Lens::Equidistant, Lens::Equisolid, Lens::Stereographic] {
            // 100° off the axis: imaged.
            let t = 100f64.to_radians();
            assert!(l.to_plane(DVec3::new(t.sin(), 0.0, t.cos())).is_some());
            assert!(l.to_plane(DVec3::new(0.0, 0.0, -1.0)).is_none());
            assert!(l.to_plane(DVec3::ZERO).is_none());
        }
    }

    #[test]
    fn jacobians_match_finite_differences() {
        for l in Lens::ALL {
            for t in angles(l).into_iter().skip(1) {
                for phi in [0.3f64, 2.2, -1.1] {
                    // (Where L′ vanishes, at an orthographic lens's rim, the derivatives grow
                    // without bound and a finite difference is no check.)
                    if l.radius_derivative(t) < 0.05 {
                        continue;
                    }
                    let n = DVec2::new(phi.cos(), phi.sin()) * l.radius(t);
                    let (ray, jr) = l.to_ray_jacobian(n).unwrap();
                    assert_eq!(ray, l.to_ray(n).unwrap());
                    let h = 1e-7 * (1.0 + n.length());
                    for c in 0..2 {
                        let mut d = DVec2::ZERO;
                        d[c] = h;
                        let (Some(a), Some(b)) = (l.to_ray(n + d), l.to_ray(n - d)) else {
                            continue;
                        };
                        let fd = (a - b) / (2.0 * h);
                        assert!(
                            (fd - jr[c]).length() < 2e-6 * (1.0 + fd.length()),
                            "{l} θ {t} col {c}: {} vs {fd}",
                            jr[c]
                        );
                    }
                    let ray = ray * 1.7;
                    let (_, jp) = l.to_plane_jacobian(ray).unwrap();
                    let h = 1e-7;
                    for c in 0..3 {
                        let mut d = DVec3::ZERO;
                        d[c] = h;
                        let (Some(a), Some(b)) = (l.to_plane(ray + d), l.to_plane(ray - d)) else {
                            continue;
                        };
                        let fd = (a - b) / (2.0 * h);
                        let an = DVec2::new(jp[0][c], jp[1][c]);
                        assert!(
                            (fd - an).length() < 2e-6 * (1.0 + fd.length()),
                            "{l} θ {t} ray col {c}: {an} vs {fd}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn names_and_hugin_types() {
        for l in Lens::ALL {
            assert_eq!(l.name().parse::<Lens>().unwrap(), l);
            assert_eq!(Lens::from_hugin_type(l.hugin_type()), Some(l));
            let json = serde_json::to_string(&l).unwrap();
            assert_eq!(serde_json::from_str::<Lens>(&json).unwrap(), l);
        }
        assert_eq!("fisheye".parse::<Lens>().unwrap(), Lens::Equidistant);
        assert_eq!(
            serde_json::from_str::<Lens>("\"fisheye\"").unwrap(),
            Lens::Equidistant
        );
        assert!("fish".parse::<Lens>().is_err());
        assert_eq!(Lens::from_hugin_type(4), None);
    }
}
