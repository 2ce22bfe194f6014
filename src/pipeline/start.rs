//! Starting cameras from a capture grid.

use crate::cameras::{CameraEntry, CameraSet};
use crate::error::{Error, Result};
use crate::geometry::camera::Intrinsics;
use crate::graph::grid::Grid;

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
