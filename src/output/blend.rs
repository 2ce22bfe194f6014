//! How overlapping photos are combined, and the one entry point that renders a mosaic with the
//! chosen blend.

use crate::cameras::CameraSet;
use crate::error::{Error, Result};
use crate::imaging::image::RgbaImage;
use crate::output::multiband::multiband;
use crate::output::projection::{output_size, RenderOptions, MAX_OUTPUT_PIXELS};
use crate::output::warp::Warper;

/// How overlapping photos are combined.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Blend {
    /// Weighted average with weights falling linearly to 0 at each photo's border (fast).
    Feather,
    /// Laplacian-pyramid blending with seam masks (seamless exposure transitions, sharp detail).
    #[default]
    MultiBand,
}

impl std::str::FromStr for Blend {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "feather" => Ok(Self::Feather),
            "multiband" | "multi-band" => Ok(Self::MultiBand),
            _ => Err(Error::BadOption(format!(
                "blend '{s}': use multiband or feather"
            ))),
        }
    }
}

/// Renders the mosaic of `images` (same order as `cams.images`) with the chosen blend. Size and
/// projection follow [`crate::output::projection::output_size`]; uncovered pixels are transparent.
pub fn render_blended(
    images: &[RgbaImage],
    cams: &CameraSet,
    opts: &RenderOptions,
    blend: Blend,
) -> Result<RgbaImage> {
    RenderOptions::check_width(opts.width, false)?;
    let (w, h) = output_size(cams, opts);
    if w * h > MAX_OUTPUT_PIXELS {
        return Err(Error::BadOption(format!(
            "a {w}×{h} mosaic is more than the {} megapixels rendered whole; render a smaller \
             width, or windows of it (--region)",
            MAX_OUTPUT_PIXELS >> 20
        )));
    }
    if blend == Blend::MultiBand && w * h > 1 << 25 {
        return Err(Error::BadOption(format!(
            "{w}×{h} is too large for multi-band blending (about 30 bytes per pixel, limit 33 \
             megapixels, e.g. 8192×4096); use feather blending or render_tiled for larger outputs"
        )));
    }
    match blend {
        Blend::Feather => crate::output::feather::render(images, cams, opts),
        Blend::MultiBand => multiband(&Warper::new(images, cams, opts)?, 0),
    }
}
