//! How overlapping photos are combined, and the one entry point that renders a mosaic with the
//! chosen blend.

use crate::cameras::CameraSet;
use crate::error::{Error, Result};
use crate::imaging::image::RgbaImage;
use crate::output::multiband::{multiband_labelled, nearest_labels, Cover};
use crate::output::projection::{output_size, RenderOptions, MAX_OUTPUT_PIXELS};
use crate::output::seams::{optimise, Exclusion, Seams};
use crate::output::tiled::{render_multiband_tiled, TILE_PIXELS};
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

/// The largest mosaic multi-band blends as one plane (about 30 bytes a pixel, 8192×4096); larger
/// ones are blended in bands ([`render_multiband_tiled`]).
pub(crate) const MULTIBAND_WHOLE_PIXELS: usize = 1 << 25;

/// Renders the mosaic of `images` (same order as `cams.images`) with the chosen blend and the
/// default seams ([`Seams::Optimal`]). Size and projection follow
/// [`crate::output::projection::output_size`]; uncovered pixels are transparent.
pub fn render_blended(
    images: &[RgbaImage],
    cams: &CameraSet,
    opts: &RenderOptions,
    blend: Blend,
) -> Result<RgbaImage> {
    render_with_seams(images, cams, opts, blend, Seams::default())
}

/// [`render_blended`] with the seams multi-band blending switches detail at (feather blending
/// has none: it averages wherever photos overlap).
pub fn render_with_seams(
    images: &[RgbaImage],
    cams: &CameraSet,
    opts: &RenderOptions,
    blend: Blend,
    seams: Seams,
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
    if blend == Blend::MultiBand && w * h > MULTIBAND_WHOLE_PIXELS {
        // Band by band into the whole image (4 bytes a pixel), not 30 bytes a pixel at once.
        let mut out = RgbaImage {
            width: w,
            height: h,
            data: Vec::new(),
        };
        out.data.try_reserve_exact(w * h * 4).map_err(|_| {
            Error::BadOption(format!(
                "not enough memory for a {w}×{h} mosaic ({} MB); render a smaller width",
                (w * h * 4) >> 20
            ))
        })?;
        out.data.resize(w * h * 4, 0);
        render_multiband_tiled(images, cams, opts, seams, TILE_PIXELS, &mut |y0, rows| {
            out.data[y0 * w * 4..][..rows.len()].copy_from_slice(rows);
            Ok(())
        })?;
        return Ok(out);
    }
    match blend {
        Blend::Feather => crate::output::feather::render(images, cams, opts),
        Blend::MultiBand => {
            let wp = Warper::new(images, cams, opts)?;
            let (label, cover, exclusion) = labels(&wp, images, cams, opts, seams)?;
            multiband_labelled(&wp, &label, exclusion.as_ref(), &cover, 0)
        }
    }
}

/// The seam labels of `wp` (made from `images`, `cams`, `opts`) and the photos' coverage.
fn labels(
    wp: &Warper,
    images: &[RgbaImage],
    cams: &CameraSet,
    opts: &RenderOptions,
    seams: Seams,
) -> Result<(Vec<u32>, Cover, Option<Exclusion>)> {
    let (mut label, cover) = nearest_labels(wp);
    let exclusion = match seams {
        Seams::Optimal => Some(optimise(wp, images, cams, opts, &mut label)?),
        Seams::Nearest => None,
    };
    Ok((label, cover, exclusion))
}

/// The seam labels multi-band blending uses for these inputs: per output pixel the photo its
/// detail comes from (`u32::MAX` where none covers), row-major, with the output's width and
/// height.
pub fn seam_labels_with(
    images: &[RgbaImage],
    cams: &CameraSet,
    opts: &RenderOptions,
    seams: Seams,
) -> Result<(usize, usize, Vec<u32>)> {
    let wp = Warper::new(images, cams, opts)?;
    let (label, _, _) = labels(&wp, images, cams, opts, seams)?;
    Ok((wp.width, wp.height, label))
}
