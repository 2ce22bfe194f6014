//! Output projections and the output frame, shared by every renderer.
//!
//! Output frame: the world frame of [`crate::geometry::rotation`] (x right, y down, z forward =
//! longitude 0), i.e. the base image's camera at yaw/pitch/roll 0. Equirectangular pixel (x, y) of
//! a W×H output looks along `lon = ((x+½)/W − ½)·2π` (to the right positive),
//! `lat = (½ − (y+½)/H)·π` (up positive). Cylindrical: same longitudes, rows linear in `tan(lat)`
//! over the covered latitude range. Both are full 360° in longitude.

use crate::cameras::CameraSet;
use crate::error::{Error, Result};
use crate::geometry::rotation::quat_to_mat;

/// Output projection.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Projection {
    Equirectangular,
    Cylindrical,
}

impl std::str::FromStr for Projection {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "equirect" | "equirectangular" => Ok(Self::Equirectangular),
            "cylindrical" | "cylinder" => Ok(Self::Cylindrical),
            _ => Err(Error::BadOption(format!(
                "projection '{s}': use equirect or cylindrical"
            ))),
        }
    }
}

/// Rendering settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RenderOptions {
    /// Output width in pixels (height follows from the projection).
    pub width: usize,
    pub projection: Projection,
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self {
            width: 2048,
            projection: Projection::Equirectangular,
        }
    }
}

/// The narrowest mosaic rendered, pixels (narrower is no picture: `--width 1` used to give 2×1).
pub const MIN_OUTPUT_WIDTH: usize = 16;
/// The widest mosaic rendered whole: 32768 × 16384 equirectangular, 2 GiB of RGBA.
pub const MAX_OUTPUT_WIDTH: usize = 32_768;
/// The most pixels of a mosaic rendered whole (32768 × 16384).
pub const MAX_OUTPUT_PIXELS: usize = MAX_OUTPUT_WIDTH * MAX_OUTPUT_WIDTH / 2;
/// The widest mosaic a window (`--region`, `--seam`, a `.pto`'s p line) may be a part of: only the
/// window is allocated.
pub const MAX_WINDOWED_WIDTH: usize = 1 << 20;

impl RenderOptions {
    /// Checks the width: even (an equirectangular mosaic is exactly 2:1), at least
    /// [`MIN_OUTPUT_WIDTH`], at most [`MAX_OUTPUT_WIDTH`] for a whole mosaic, or
    /// [`MAX_WINDOWED_WIDTH`] when only a `windowed` part of it is rendered.
    pub fn check_width(width: usize, windowed: bool) -> Result<()> {
        let max = if windowed {
            MAX_WINDOWED_WIDTH
        } else {
            MAX_OUTPUT_WIDTH
        };
        if width < MIN_OUTPUT_WIDTH || width > max || !width.is_multiple_of(2) {
            return Err(Error::BadOption(format!(
                "output width {width} must be an even number of pixels from {MIN_OUTPUT_WIDTH} \
                 to {max}{}",
                if windowed {
                    ""
                } else {
                    " (a larger mosaic: render windows of it with --region)"
                }
            )));
        }
        Ok(())
    }
}

/// Highest |tan(latitude)| of any photo corner, capped at 75° (for the cylindrical height).
pub(crate) fn covered_tan_lat(cams: &CameraSet) -> f64 {
    let mut t: f64 = 0.1;
    for (i, e) in cams
        .images
        .iter()
        .enumerate()
        .filter(|(_, e)| e.is_placed())
    {
        let k = cams.intrinsics_of(i);
        let rt = quat_to_mat(e.q).transpose();
        for (u, v) in [
            (0.0, 0.0),
            (e.width as f64, 0.0),
            (0.0, e.height as f64),
            (e.width as f64, e.height as f64),
            (e.width as f64 / 2.0, 0.0),
            (e.width as f64 / 2.0, e.height as f64),
        ] {
            let d = rt * k.unproject(u, v);
            t = t.max(d.y.abs() / d.x.hypot(d.z).max(1e-9));
        }
    }
    t.min(75f64.to_radians().tan())
}

/// Output size for `opts` (equirectangular: W × W/2).
pub fn output_size(cams: &CameraSet, opts: &RenderOptions) -> (usize, usize) {
    let w = opts.width.max(2);
    match opts.projection {
        Projection::Equirectangular => (w, (w / 2).max(1)),
        Projection::Cylindrical => {
            let t = covered_tan_lat(cams);
            (
                w,
                ((w as f64 / std::f64::consts::TAU) * 2.0 * t)
                    .round()
                    .max(1.0) as usize,
            )
        }
    }
}
