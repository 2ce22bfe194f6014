//! The working resolution: photos of 10–24 Mpixel are aligned on reduced copies (their longer
//! side at most [`WorkingSize::MaxSide`]), since the dense correlation's accuracy in degrees is
//! set by the band-passed detail the copy still carries, not by the file's pixel count
//! (docs/performance.md measures the choice). Cameras go to the aligner in the copies' pixels
//! ([`CameraSet::rescaled`]) and come back in the photos' own pixels ([`to_photo_pixels`]), so
//! cameras.json never shows the working scale.
//!
//! A [`WorkingPhoto`] keeps only the reduced luminance and a reduced colour copy (for the
//! exposure estimate of the render): the full-size RGBA of a photo is dropped once it is reduced,
//! and the render reads the files again.

use crate::cameras::CameraSet;
use crate::error::{Error, Result};
use crate::imaging::image::{Plane, RgbaImage};
use crate::init::auto::plane::resample_area;

/// The longer side the CLI aligns at by default (docs/performance.md, "Working resolution").
pub const DEFAULT_ALIGN_MAX_SIDE: usize = 1536;

/// The shortest longer side the alignment works at.
pub const MIN_ALIGN_MAX_SIDE: usize = 64;

/// The longest side of the colour copy kept for the render's exposure estimate.
const COLOUR_MAX_SIDE: usize = 1536;

/// The resolution the alignment runs at.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WorkingSize {
    /// The files' own pixels.
    Full,
    /// Reduced (area filter) so the longer side is at most this many pixels; smaller photos as
    /// they are.
    MaxSide(usize),
}

impl Default for WorkingSize {
    fn default() -> Self {
        Self::MaxSide(DEFAULT_ALIGN_MAX_SIDE)
    }
}

impl std::str::FromStr for WorkingSize {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        if s.eq_ignore_ascii_case("full") {
            return Ok(Self::Full);
        }
        s.parse::<usize>().map_or_else(
            |_| {
                Err(Error::BadOption(format!(
                    "align max side '{s}': give a longer side in pixels (at least \
                     {MIN_ALIGN_MAX_SIDE}, e.g. 1536) or 'full'"
                )))
            },
            Self::max_side,
        )
    }
}

impl std::fmt::Display for WorkingSize {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Full => write!(f, "full"),
            Self::MaxSide(n) => write!(f, "{n}"),
        }
    }
}

impl WorkingSize {
    /// Reduced to at most `n` pixels on the longer side; refused below [`MIN_ALIGN_MAX_SIDE`].
    pub fn max_side(n: usize) -> Result<Self> {
        if n < MIN_ALIGN_MAX_SIDE {
            return Err(Error::BadOption(format!(
                "align max side {n}: give a longer side in pixels (at least \
                 {MIN_ALIGN_MAX_SIDE}, e.g. 1536) or 'full'"
            )));
        }
        Ok(Self::MaxSide(n))
    }

    /// The working size of a `width × height` photo: each side scaled by one factor and
    /// rounded, never enlarged.
    pub fn dims(&self, width: usize, height: usize) -> (usize, usize) {
        match *self {
            Self::Full => (width, height),
            Self::MaxSide(m) => reduced_dims(width, height, m),
        }
    }
}

fn reduced_dims(width: usize, height: usize, max_side: usize) -> (usize, usize) {
    let long = width.max(height);
    if long <= max_side || long == 0 {
        return (width, height);
    }
    let s = max_side as f64 / long as f64;
    let side = |v: usize| ((v as f64 * s).round() as usize).max(1);
    (side(width), side(height))
}

/// A photo as the alignment sees it.
#[derive(Clone, Debug, PartialEq)]
pub struct WorkingPhoto {
    /// The photo's own size (as decoded, upright).
    pub width: usize,
    pub height: usize,
    /// Rec. 709 luminance at the working size (empty once [`WorkingPhoto::take_luma`] gave it to
    /// the alignment).
    pub luma: Plane,
    /// The colours at the working size, at most [`COLOUR_MAX_SIDE`] long (the exposure estimate
    /// takes photos proportional to the cameras); empty (0×0) when not kept
    /// ([`WorkingPhoto::luminance_only`]).
    pub colour: RgbaImage,
    /// The working size (kept when the luminance is taken).
    dims: (usize, usize),
}

impl WorkingPhoto {
    /// Reduces `img` to `size` (the full-size pixels are dropped on return).
    pub fn new(img: RgbaImage, size: WorkingSize) -> Self {
        Self::reduce(img, size, true)
    }

    /// [`WorkingPhoto::new`] without the colour copy: for an alignment that renders nothing
    /// (24 × 1536×1152 colour copies are 170 MB, and reducing them costs a pass over every
    /// full-size photo).
    pub fn luminance_only(img: RgbaImage, size: WorkingSize) -> Self {
        Self::reduce(img, size, false)
    }

    fn reduce(img: RgbaImage, size: WorkingSize, keep_colour: bool) -> Self {
        let (width, height) = (img.width, img.height);
        let (lw, lh) = size.dims(width, height);
        let full_luma = img.luminance();
        let luma = if (lw, lh) == (width, height) {
            full_luma
        } else {
            resample_area(&full_luma.data, width, height, lw, lh)
        };
        let colour = if keep_colour {
            let (cw, ch) = reduced_dims(lw, lh, COLOUR_MAX_SIDE);
            reduce_rgba(img, cw, ch)
        } else {
            RgbaImage {
                width: 0,
                height: 0,
                data: Vec::new(),
            }
        };
        Self {
            width,
            height,
            dims: (luma.width, luma.height),
            luma,
            colour,
        }
    }

    /// The working size.
    pub fn working_dims(&self) -> (usize, usize) {
        self.dims
    }

    /// Hands the working luminance over (the aligner builds its pyramids from it and drops it),
    /// so it is not held twice; the photo keeps its sizes.
    pub fn take_luma(&mut self) -> Plane {
        std::mem::take(&mut self.luma)
    }
}

/// `img` area-filtered to `w × h`, one channel at a time (one full-size float plane at most).
fn reduce_rgba(img: RgbaImage, w: usize, h: usize) -> RgbaImage {
    if (w, h) == (img.width, img.height) {
        return img;
    }
    area_filtered(&img, w, h)
}

/// The copy of `img` the alignment works on at `size` (area-filtered, as [`WorkingPhoto`]'s
/// colours), or `None` when `size` keeps it whole: for a front end that hands the core both the
/// working copy and the photo (the JS library in Node).
pub fn working_copy(img: &RgbaImage, size: WorkingSize) -> Option<RgbaImage> {
    let (w, h) = size.dims(img.width, img.height);
    ((w, h) != (img.width, img.height)).then(|| area_filtered(img, w, h))
}

fn area_filtered(img: &RgbaImage, w: usize, h: usize) -> RgbaImage {
    let mut data = vec![0u8; w * h * 4];
    let mut channel = vec![0f32; img.width * img.height];
    for c in 0..4 {
        for (v, p) in channel.iter_mut().zip(img.data.chunks_exact(4)) {
            *v = p[c] as f32;
        }
        let r = resample_area(&channel, img.width, img.height, w, h);
        for (o, v) in data.chunks_exact_mut(4).zip(&r.data) {
            o[c] = v.round().clamp(0.0, 255.0) as u8;
        }
    }
    RgbaImage {
        width: w,
        height: h,
        data,
    }
}

/// `cams` (in the photos' own pixels, one entry per photo in order) in the working copies'
/// pixels. An entry whose size is not its photo's is refused, naming it (as the aligner would).
pub fn to_working(cams: &CameraSet, photos: &[WorkingPhoto]) -> Result<CameraSet> {
    cams.check_count(photos.len())?;
    for (e, p) in cams.images.iter().zip(photos) {
        if (e.width, e.height) != (p.width, p.height) {
            return Err(Error::InvalidCameras(format!(
                "cameras say '{}' is {}×{} but the image is {}×{}",
                e.name, e.width, e.height, p.width, p.height
            )));
        }
    }
    let sizes: Vec<(usize, usize)> = photos.iter().map(WorkingPhoto::working_dims).collect();
    cams.rescaled(&sizes)
}

/// `cams` from the working copies' pixels back in the photos' own (`photos` in order), the
/// report's pixel figures with them.
pub fn to_photo_pixels(cams: &CameraSet, photos: &[WorkingPhoto]) -> Result<CameraSet> {
    let sizes: Vec<(usize, usize)> = photos.iter().map(|p| (p.width, p.height)).collect();
    let Some(first) = cams.images.first() else {
        return Ok(cams.clone());
    };
    let s = sizes[0].0 as f64 / first.width.max(1) as f64;
    let mut out = cams.rescaled(&sizes)?;
    if s != 1.0 {
        let r = &mut out.report;
        r.focal_sigma_px = r.focal_sigma_px.map(|v| v * s);
        r.focal_floor_sigma_px = r.focal_floor_sigma_px.map(|v| v * s);
        if let Some(l) = r.loops.as_mut() {
            l.gap_px_max *= s;
        }
        if let Some(c) = r.coarse.as_mut() {
            c.focal *= s;
        }
        // (The placement's focal length is scaled by `rescaled` itself.)
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cameras::CameraEntry;
    use crate::geometry::camera::Intrinsics;

    fn photo(w: usize, h: usize) -> RgbaImage {
        let data = (0..w * h * 4).map(|i| ((i / 4) % 251) as u8).collect();
        RgbaImage {
            width: w,
            height: h,
            data,
        }
    }

    #[test]
    fn sizes_parse_and_reduce_by_one_factor() {
        assert_eq!("full".parse::<WorkingSize>().unwrap(), WorkingSize::Full);
        assert_eq!(
            "1536".parse::<WorkingSize>().unwrap(),
            WorkingSize::MaxSide(1536)
        );
        assert!("12".parse::<WorkingSize>().is_err());
        assert!("big".parse::<WorkingSize>().is_err());
        assert_eq!(WorkingSize::MaxSide(1536).dims(3888, 2592), (1536, 1024));
        assert_eq!(WorkingSize::MaxSide(1536).dims(2592, 3888), (1024, 1536));
        assert_eq!(WorkingSize::MaxSide(1536).dims(640, 480), (640, 480));
        assert_eq!(WorkingSize::Full.dims(3888, 2592), (3888, 2592));
    }

    #[test]
    fn a_working_photo_keeps_the_mean_and_the_full_size() {
        let img = photo(300, 200);
        let full_mean = img.luminance().mean_std().0;
        let p = WorkingPhoto::new(img, WorkingSize::MaxSide(150));
        assert_eq!((p.width, p.height), (300, 200));
        assert_eq!(p.working_dims(), (150, 100));
        assert_eq!((p.colour.width, p.colour.height), (150, 100));
        assert!((p.luma.mean_std().0 - full_mean).abs() < 1e-3);
    }

    #[test]
    fn a_photo_keeps_its_sizes_when_its_luminance_is_taken() {
        let mut p = WorkingPhoto::luminance_only(photo(300, 200), WorkingSize::MaxSide(150));
        assert_eq!((p.colour.width, p.colour.height), (0, 0));
        let l = p.take_luma();
        assert_eq!((l.width, l.height), (150, 100));
        assert!(p.luma.data.is_empty());
        assert_eq!(p.working_dims(), (150, 100));
        assert_eq!((p.width, p.height), (300, 200));
    }

    #[test]
    fn cameras_go_to_the_working_pixels_and_back() {
        let photos: Vec<WorkingPhoto> = (0..2)
            .map(|_| WorkingPhoto::new(photo(400, 300), WorkingSize::MaxSide(100)))
            .collect();
        let k = Intrinsics::centred(350.0, 400, 300);
        let images = (0..2)
            .map(|i| CameraEntry::new(format!("p{i}"), 400, 300, [1.0, 0.0, 0.0, 0.0]))
            .collect();
        let cams = CameraSet::new(k, images);
        let mut w = to_working(&cams, &photos).unwrap();
        w.report.focal_sigma_px = Some(0.25);
        w.report.placement = Some(crate::cameras::PlacementSummary {
            focal: 87.5,
            fov_source: "found from the photos".into(),
            pairs_matched: 1,
            pairs_kept: 1,
            root: 0,
            wall_s: 0.0,
        });
        assert_eq!((w.images[0].width, w.images[0].height), (100, 75));
        assert!((w.intrinsics.f - 87.5).abs() < 1e-9);
        let back = to_photo_pixels(&w, &photos).unwrap();
        assert!((back.intrinsics.f - 350.0).abs() < 1e-9);
        assert!((back.intrinsics.cx - cams.intrinsics.cx).abs() < 1e-9);
        assert_eq!(back.images[1].width, 400);
        let mut odd = cams.clone();
        odd.images[1].width = 401;
        let e = to_working(&odd, &photos).unwrap_err().to_string();
        assert!(
            e.contains("'p1' is 401×300 but the image is 400×300"),
            "{e}"
        );
        assert!((back.report.focal_sigma_px.unwrap() - 1.0).abs() < 1e-12);
        // The placement's focal length comes back once, as the intrinsics do (it was scaled twice).
        let placed = back.report.placement.as_ref().unwrap().focal;
        assert!((placed - 350.0).abs() < 1e-9, "placement focal {placed}");
    }
}
