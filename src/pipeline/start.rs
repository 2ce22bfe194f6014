//! Starting cameras: from a capture grid, or from the photos alone ([`crate::init::auto`]).

use crate::cameras::{CameraEntry, CameraSet, Placement, PlacementSummary};
use crate::error::{Error, Result};
use crate::geometry::camera::Intrinsics;
use crate::graph::grid::Grid;
use crate::imaging::image::Plane;
use crate::init::auto::{self, AutoError, Hints, PhotoInput, Progress};

/// Initial cameras for photos taken on `grid` (numbered row by row) with a horizontal field of
/// view of about `hfov_deg` across the longer side; `photos` are `(name, width, height)` in
/// capture order. The pair graph follows from the view overlap.
pub fn cameras_from_grid(
    grid: &Grid,
    hfov_deg: f64,
    photos: &[(String, usize, usize)],
) -> Result<CameraSet> {
    if photos.len() < 2 {
        return Err(Error::TooFewImages(photos.len()));
    }
    if grid.count() != photos.len() {
        return Err(Error::GridCount {
            grid: grid.count(),
            images: photos.len(),
        });
    }
    let (_, w, h) = photos[0];
    let k = Intrinsics::from_long_side_fov(hfov_deg, w, h)?;
    let images = grid
        .rotations()
        .into_iter()
        .zip(photos)
        .map(|(q, (name, w, h))| CameraEntry::new(name.clone(), *w, *h, q))
        .collect();
    Ok(CameraSet::new(k, images))
}

/// What is known of the field of view before the photos are placed.
#[derive(Clone, Debug, Default, PartialEq)]
pub enum FovHint {
    /// Nothing: found from the photos (20°–120° and beyond).
    #[default]
    Unknown,
    /// The focal length in pixels of photo 0, from its EXIF (`source` says which tags).
    Exif { focal_px: f64, source: String },
    /// The user's field of view across the longer side, degrees.
    Given { hfov_deg: f64 },
}

/// Starting cameras for photos `lumas` (luminance, in `names` order, any order of capture, any
/// sizes) from the photos alone: placed by [`crate::init::auto`] (features, pairs, focal length,
/// rotations), photos that match no other left out with their reason, the pairs that overlap.
/// `on_progress` sees each step and cancels by returning `false`.
pub fn cameras_from_photos(
    lumas: &[Plane],
    names: &[String],
    hint: &FovHint,
    mut on_progress: impl FnMut(Progress) -> bool,
) -> Result<CameraSet> {
    if lumas.len() != names.len() {
        return Err(Error::InvalidCameras(format!(
            "{} photos but {} names",
            lumas.len(),
            names.len()
        )));
    }
    if lumas.len() < 2 {
        return Err(Error::TooFewImages(lumas.len()));
    }
    let photos: Vec<PhotoInput> = lumas
        .iter()
        .map(|p| PhotoInput {
            width: p.width,
            height: p.height,
            luma: &p.data,
        })
        .collect();
    let (w0, h0) = (lumas[0].width, lumas[0].height);
    let long0 = w0.max(h0) as f64;
    let (hfov_deg, fov_source) = match hint {
        FovHint::Unknown => (None, "found from the photos".to_string()),
        FovHint::Exif { focal_px, source } => (
            Some((2.0 * (long0 / (2.0 * focal_px)).atan()).to_degrees()),
            source.clone(),
        ),
        FovHint::Given { hfov_deg } => (Some(*hfov_deg), "given".to_string()),
    };
    #[cfg(not(target_arch = "wasm32"))]
    let t0 = std::time::Instant::now();
    let p = auto::place_with(
        &photos,
        &Hints { hfov_deg },
        auto::Options::default(),
        &mut on_progress,
    )
    .map_err(|e| match e {
        AutoError::Cancelled => Error::Cancelled,
        AutoError::NothingPlaced(u) => Error::NotPlaced(
            u.iter()
                .map(|x| format!("'{}': {}", names[x.index], x.reason))
                .collect::<Vec<_>>()
                .join("; "),
        ),
        other => Error::BadOption(other.to_string()),
    })?;
    #[cfg(not(target_arch = "wasm32"))]
    let wall_s = t0.elapsed().as_secs_f64();
    #[cfg(target_arch = "wasm32")]
    let wall_s = 0.0;
    let mut k = Intrinsics::centred(p.focal, w0, h0);
    k.k1 = p.k1;
    let reasons: Vec<Option<&str>> = (0..lumas.len())
        .map(|i| {
            p.unplaced
                .iter()
                .find(|u| u.index == i)
                .map(|u| u.reason.as_str())
        })
        .collect();
    let images = lumas
        .iter()
        .enumerate()
        .map(|(i, l)| CameraEntry {
            focal: p.focal_per_photo[i],
            placement: match (p.placed[i], reasons[i]) {
                (true, _) => Placement::Placed,
                (false, why) => Placement::Unplaced(
                    why.unwrap_or("it matches none of the placed photos")
                        .to_string(),
                ),
            },
            ..CameraEntry::new(names[i].clone(), l.width, l.height, p.rotations[i])
        })
        .collect();
    let mut cams = CameraSet {
        adjacency: Some(p.adjacency.clone()),
        ..CameraSet::new(k, images)
    };
    let r = &p.report;
    cams.report.placement = Some(PlacementSummary {
        focal: p.focal,
        fov_source,
        pairs_matched: r.pairs_homography,
        pairs_kept: r.pairs_kept,
        root: r.root,
        wall_s,
    });
    Ok(cams)
}
