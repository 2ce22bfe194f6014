//! Preparing a render, for both front ends: exposure compensation (the colour gains estimated
//! once at the photos given), the horizon levelled and the output turned, the output width (the
//! photos' own detail, `2π f`, or a given one), and the blend.

use crate::cameras::CameraSet;
use crate::error::{Error, Result};
use crate::formats::xmp::{crop_to_coverage_owned, GPano};
use crate::geometry::rotation::quat_to_mat;
use crate::imaging::image::RgbaImage;
use crate::output::blend::{render_with_seams, Blend, MULTIBAND_WHOLE_PIXELS};
use crate::output::covered::{covered_plane, render_covered_multiband};
use crate::output::cubemap::{level_horizon, rotate_output};
use crate::output::projection::{
    output_size, Projection, RenderOptions, MAX_OUTPUT_WIDTH, MAX_WINDOWED_WIDTH,
};
use crate::output::seams::Seams;
use crate::output::{
    covered_cost, render_multiband_covered, render_tiled_covered, CoveredCost, COVERED_MAX_PIXELS,
    FEATHER_BAND_ROWS, TILE_PIXELS,
};
use crate::photometric::estimate_colour;

/// How wide the mosaic is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum OutputWidth {
    /// This many pixels.
    Pixels(usize),
    /// The photos' own scale: `2π f` (one mosaic pixel per photo pixel at the centre).
    Native,
}

/// What a render should do with the cameras.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RenderSettings {
    pub width: OutputWidth,
    pub projection: Projection,
    /// `None`: the default, multi-band.
    pub blend: Option<Blend>,
    /// Where multi-band blending switches photos (optimal: around moving things).
    pub seams: Seams,
    /// Compensate the gains and vignetting the alignment estimated (off: the photos' own
    /// exposure and colour).
    pub exposure: bool,
    /// Level the horizon (up from the photos' x axes).
    pub level: bool,
    /// Turn the output by yaw (right), pitch (up), roll, degrees, after levelling.
    pub turn_deg: [f64; 3],
}

impl Default for RenderSettings {
    fn default() -> Self {
        Self {
            width: OutputWidth::Pixels(4096),
            projection: Projection::Equirectangular,
            blend: None,
            seams: Seams::default(),
            exposure: true,
            level: false,
            turn_deg: [0.0; 3],
        }
    }
}

/// A render ready to run.
#[derive(Clone, Debug, PartialEq)]
pub struct RenderPlan {
    /// The cameras as rendered (compensated, levelled, turned).
    pub cams: CameraSet,
    pub options: RenderOptions,
    pub blend: Blend,
    pub seams: Seams,
    /// The tilt levelling removed, degrees.
    pub levelled_deg: Option<f64>,
    /// What the user should know about the render.
    pub notes: Vec<String>,
}

/// The mosaic width that keeps the photos' detail at focal length `f` (pixels): `2π f`, rounded
/// up to a multiple of 16.
pub fn native_width(f: f64) -> usize {
    ((std::f64::consts::TAU * f / 16.0).ceil().max(1.0) as usize) * 16
}

/// Checks that `cams` has a photo to render: a set whose photos were all left out would give a
/// blank mosaic.
pub fn check_renderable(cams: &CameraSet) -> Result<()> {
    if cams.images.iter().any(|e| e.is_placed()) {
        return Ok(());
    }
    Err(Error::InvalidCameras(format!(
        "none of the {} photos is placed (each has \"placed\": false), so the mosaic would be \
         blank; align the photos again (or set \"placed\": true on those that belong)",
        cams.images.len()
    )))
}

/// Checks, before any work, the width a render is asked for against the limit that applies:
/// a window of the mosaic (`windowed`: a region, or a seam's) is cut from one up to
/// [`MAX_WINDOWED_WIDTH`] wide; anything else, the covered part too (its bands are the whole
/// mosaic's), is at most [`MAX_OUTPUT_WIDTH`]. `native`: the width is the photos' own detail,
/// not one given. `window`: how the front end asks for a window (`--region X,Y,W,H`), named in
/// the message as the way to a wider mosaic.
pub fn check_render_width(width: usize, native: bool, windowed: bool, window: &str) -> Result<()> {
    if windowed || width <= MAX_OUTPUT_WIDTH {
        return RenderOptions::check_width(width, windowed);
    }
    let what = if native {
        format!("the photos' own detail needs a mosaic {width} pixels wide")
    } else {
        format!("output width {width}")
    };
    Err(Error::BadOption(format!(
        "{what}: a whole mosaic is at most {MAX_OUTPUT_WIDTH} pixels wide (the covered part \
         too); give a smaller width, or render windows of a wider one with {window} (up to \
         {MAX_WINDOWED_WIDTH} wide)"
    )))
}

/// Prepares the render of `cams`; `images` (in `cams` order, any size proportional to the
/// cameras') are the photos the colour gains are estimated from.
pub fn plan_render(
    cams: &CameraSet,
    images: &[RgbaImage],
    s: &RenderSettings,
) -> Result<RenderPlan> {
    check_renderable(cams)?;
    let mut cams = if !s.exposure {
        cams.without_exposure()
    } else if cams.vignetting.is_some() {
        estimate_colour(images, cams)?
    } else {
        cams.clone()
    };
    let mut levelled_deg = None;
    if s.level {
        let (levelled, tilt) = level_horizon(&cams)?;
        levelled_deg = Some(tilt.to_degrees());
        cams = levelled;
    }
    let [yaw, pitch, roll] = s.turn_deg;
    if !(yaw.is_finite() && pitch.is_finite() && roll.is_finite()) {
        return Err(Error::BadOption(format!(
            "the output turn ({yaw}°, {pitch}°, {roll}°) must be finite degrees"
        )));
    }
    if yaw != 0.0 || pitch != 0.0 || roll != 0.0 {
        cams = rotate_output(
            &cams,
            yaw.to_radians(),
            pitch.to_radians(),
            roll.to_radians(),
        );
    }
    let width = match s.width {
        OutputWidth::Pixels(w) => w,
        OutputWidth::Native => native_width(cams.intrinsics.f),
    };
    // A whole mosaic is bounded again when it is rendered (`render_blended`).
    RenderOptions::check_width(width, true)?;
    let options = RenderOptions {
        width,
        projection: s.projection,
    };
    // Multi-band at any size: beyond 8192×4096 it is blended band by band.
    let blend = s.blend.unwrap_or_default();
    let notes = Vec::new();
    Ok(RenderPlan {
        cams,
        options,
        blend,
        seams: s.seams,
        levelled_deg,
        notes,
    })
}

/// The equirectangular mosaic of `plan` cropped to what the photos cover, with the GPano fields
/// placing the crop on the sphere: what a 360° JPEG holds. Multi-band over a covered window of
/// up to [`COVERED_MAX_PIXELS`] is rendered over that window only, each photo's pyramid once
/// ([`crate::output::covered`]: the same pixels as the whole mosaic cropped). Otherwise up to
/// 2²⁵ pixels the whole mosaic is rendered and cropped; beyond, only the covered rows are
/// rendered, band by band, so the photos' own detail (a sphere of hundreds of megapixels) needs
/// the crop's rows and one band. `images`: the photos in `plan.cams` order, at any size
/// proportional to the cameras'; `done(fraction)` as it goes.
pub fn render_covered(
    images: &[RgbaImage],
    plan: &RenderPlan,
    done: &mut dyn FnMut(f64),
) -> Result<(RgbaImage, GPano)> {
    render_covered_timed(images, plan, done, &mut |_, _| ())
}

/// [`render_covered`], with `stage(name, seconds)` after each stage of a multi-band render of
/// the covered window (natively; 0 s in wasm).
pub fn render_covered_timed(
    images: &[RgbaImage],
    plan: &RenderPlan,
    done: &mut dyn FnMut(f64),
    stage: &mut dyn FnMut(&str, f64),
) -> Result<(RgbaImage, GPano)> {
    let (cams, opts) = (&plan.cams, &plan.options);
    if opts.projection != Projection::Equirectangular {
        return Err(Error::BadOption(
            "only an equirectangular mosaic is cropped to its covered part; render the \
             cylindrical one whole"
                .into(),
        ));
    }
    let (w, h) = output_size(cams, opts);
    if plan.blend == Blend::MultiBand {
        let plane = covered_plane(images, cams, opts)?;
        if let Some(p @ [left, top, pw, ph]) = plane.filter(|p| p[2] * p[3] <= COVERED_MAX_PIXELS) {
            let strip = render_covered_multiband(images, cams, opts, plan.seams, p, done, stage)?;
            debug_assert_eq!((strip.width, strip.height), (pw, ph));
            return Ok(place_strip(strip, top, left, (w, h)));
        }
    }
    if w * h <= MULTIBAND_WHOLE_PIXELS {
        let pano = render_with_seams(images, cams, opts, plan.blend, plan.seams)?;
        done(1.0);
        return Ok(crop_to_coverage_owned(pano, 0.0));
    }
    let (strip, top, left) = match plan.blend {
        Blend::Feather => {
            let (strip, top) = render_tiled_covered(images, cams, opts, FEATHER_BAND_ROWS, done)?;
            (strip, top, 0)
        }
        Blend::MultiBand => {
            render_multiband_covered(images, cams, opts, plan.seams, TILE_PIXELS, done)?
        }
    };
    Ok(place_strip(strip, top, left, (w, h)))
}

/// The covered crop of `strip`, rows and columns of a `(w, h)` mosaic from `top` and `left`, and
/// its GPano fields on that mosaic.
fn place_strip(
    strip: RgbaImage,
    top: usize,
    left: usize,
    (w, h): (usize, usize),
) -> (RgbaImage, GPano) {
    let (mut crop, mut g) = crop_to_coverage_owned(strip, 0.0);
    (g.full_width, g.full_height) = (w, h);
    g.cropped_top += top;
    g.cropped_left += left;
    // The strip ends at the last covered row, so its crop may be odd: one uncovered row more
    // makes it even, as the whole mosaic's crop is.
    if g.cropped_height % 2 == 1 && g.cropped_top + g.cropped_height < h {
        crop.data.resize(crop.data.len() + crop.width * 4, 0);
        crop.height += 1;
        g.cropped_height += 1;
    }
    (crop, g)
}

/// What [`render_covered`] of `plan` will hold in memory and roughly where the photos are.
pub fn covered_render_cost(images: &[RgbaImage], plan: &RenderPlan) -> Result<CoveredCost> {
    covered_cost(images, &plan.cams, &plan.options, plan.blend)
}

/// The `size × size` window of the equirectangular mosaic (`opts`) centred between photos `i`
/// and `j` (0-based), where their seam runs: `[x, y, w, h]`.
pub fn seam_window(
    cams: &CameraSet,
    opts: &RenderOptions,
    i: usize,
    j: usize,
    size: usize,
) -> Result<[usize; 4]> {
    let n = cams.images.len();
    if i == j {
        return Err(Error::BadOption(format!(
            "seam {i},{j} names photo {i} twice; a seam is between two different photos"
        )));
    }
    if i >= n || j >= n {
        return Err(Error::BadOption(format!(
            "seam {i},{j}: there is no photo {}; the photos are numbered 0 to {}",
            i.max(j),
            n.saturating_sub(1)
        )));
    }
    if opts.projection != Projection::Equirectangular {
        return Err(Error::BadOption(
            "a seam window needs the equirectangular projection".into(),
        ));
    }
    let (fw, fh) = output_size(cams, opts);
    // The optical axes in the world frame (q is world → camera), halfway between the two photos.
    let axis = |k: usize| quat_to_mat(cams.images[k].q).transpose() * glam::DVec3::Z;
    let d = (axis(i) + axis(j)).normalize_or_zero();
    if d == glam::DVec3::ZERO {
        return Err(Error::BadOption(format!(
            "photos {i} and {j} look in opposite directions"
        )));
    }
    let lon = d.x.atan2(d.z);
    let lat = (-d.y).clamp(-1.0, 1.0).asin();
    let cx = (lon / std::f64::consts::TAU + 0.5) * fw as f64;
    let cy = (0.5 - lat / std::f64::consts::PI) * fh as f64;
    let (w, h) = (size.min(fw), size.min(fh));
    let x = (cx - w as f64 / 2.0).round().clamp(0.0, (fw - w) as f64) as usize;
    let y = (cy - h as f64 / 2.0).round().clamp(0.0, (fh - h) as f64) as usize;
    Ok([x, y, w, h])
}
