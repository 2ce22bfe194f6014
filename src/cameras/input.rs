//! The one check of photos against cameras that every method starts with: one camera per photo of
//! its size, a valid base image and options, and a connected pair graph whose declared pairs
//! overlap.

use crate::cameras::CameraSet;
use crate::error::{Error, Result};
use crate::geometry::rotation::{angle_of, quat_to_mat};
use crate::graph::adjacency::{
    check_connected, from_view_overlap_sized, overlap_fraction_sized, validate_pairs,
};

/// [`check_connected`] over the photos with `active[i]` only.
fn check_connected_among(pairs: &[[usize; 2]], names: &[String], active: &[bool]) -> Result<()> {
    let index: Vec<Option<usize>> = {
        let mut k = 0;
        active
            .iter()
            .map(|&a| {
                a.then(|| {
                    k += 1;
                    k - 1
                })
            })
            .collect()
    };
    let compact: Vec<[usize; 2]> = pairs
        .iter()
        .filter_map(|&[a, b]| Some([index[a]?, index[b]?]))
        .collect();
    let kept: Vec<String> = (0..names.len())
        .filter(|&i| active[i])
        .map(|i| names[i].clone())
        .collect();
    check_connected(&compact, &kept)
}

/// Validated input shared by the global and local methods.
pub struct CheckedInput {
    /// The cameras, validated (quaternions normalised).
    pub cams: CameraSet,
    /// Adjacent pairs `i < j`: explicit, or derived from view overlap at the initial rotations.
    pub pairs: Vec<[usize; 2]>,
    /// The smallest width and height over the photos (the pyramid depth follows them).
    pub width: usize,
    pub height: usize,
    /// Whether every photo has the same size.
    pub uniform: bool,
}

/// Checks photos of `sizes` against cameras (one camera of that size per photo, the base image)
/// and the pair graph (valid indices, connected, every declared pair overlapping). Every failure is
/// a plain-words [`Error`].
pub fn check_input(
    sizes: &[(usize, usize)],
    cams: &CameraSet,
    base_image: usize,
) -> Result<CheckedInput> {
    check_input_with(sizes, cams, base_image, 0.0)
}

/// [`check_input`] where a declared pair need only come within `slack` radians of overlapping at
/// its initial rotations (the coarse search starts from errors where it may not overlap yet).
pub fn check_input_with(
    sizes: &[(usize, usize)],
    cams: &CameraSet,
    base_image: usize,
    slack: f64,
) -> Result<CheckedInput> {
    let mut cams = cams.clone();
    cams.validate()?;
    let n = sizes.len();
    if n < 2 {
        return Err(Error::TooFewImages(n));
    }
    cams.check_count(n)?;
    // Photos may differ in size (portrait and landscape shots of one camera): each entry must
    // match its own image.
    let (w, h) = sizes[0];
    for (&(pw, ph), e) in sizes.iter().zip(&cams.images) {
        if (e.width, e.height) != (pw, ph) {
            return Err(Error::InvalidCameras(format!(
                "cameras say '{}' is {}×{} but the image is {pw}×{ph}",
                e.name, e.width, e.height
            )));
        }
    }
    if base_image >= n {
        return Err(Error::BadOption(format!(
            "base image {base_image} does not exist (there are {n})"
        )));
    }
    // Photos the start left out (an earlier stage's judgement) take no part: no pairs, and the
    // others need only be connected among themselves.
    let placed: Vec<bool> = cams.images.iter().map(|e| e.is_placed()).collect();
    if !placed[base_image] {
        return Err(Error::BadOption(format!(
            "the base image '{}' is not placed; choose a placed photo as the base",
            cams.images[base_image].name
        )));
    }
    let k = cams.intrinsics;
    let q = cams.rotations();
    let names = cams.names();
    let pairs: Vec<[usize; 2]> = match &cams.adjacency {
        Some(p) => validate_pairs(p, n)?,
        None => from_view_overlap_sized(&q, &k, sizes, 0.1),
    }
    .into_iter()
    .filter(|&[a, b]| placed[a] && placed[b])
    .collect();
    check_connected_among(&pairs, &names, &placed)?;
    // Optical axes further apart than the view's diagonal (plus the slack) cannot overlap.
    let diagonal = 2.0 * ((w as f64).hypot(h as f64) / (2.0 * k.f)).atan();
    for &[a, b] in &pairs {
        let apart = angle_of(quat_to_mat(q[b]) * quat_to_mat(q[a]).transpose());
        let (ka, kb) = (cams.intrinsics_of(a), cams.intrinsics_of(b));
        let no_overlap = if slack > 0.0 {
            apart > diagonal + slack
        } else {
            overlap_fraction_sized(q[a], q[b], &ka, &kb, sizes[a], sizes[b]) == 0.0
                && overlap_fraction_sized(q[b], q[a], &kb, &ka, sizes[b], sizes[a]) == 0.0
        };
        if no_overlap {
            return Err(Error::NoOverlap {
                a: names[a].clone(),
                b: names[b].clone(),
            });
        }
    }
    let uniform = sizes.iter().all(|&s| s == (w, h));
    Ok(CheckedInput {
        width: sizes.iter().map(|s| s.0).min().unwrap_or(w),
        height: sizes.iter().map(|s| s.1).min().unwrap_or(h),
        uniform,
        cams,
        pairs,
    })
}
