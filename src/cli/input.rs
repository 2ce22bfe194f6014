//! Finding and reading the photos and the starting cameras a command names.

use std::path::{Path, PathBuf};

use spheremosaic::cameras::CameraSet;
use spheremosaic::graph::Grid;
use spheremosaic::imaging::RgbaImage;
use spheremosaic::pipeline::codec::{load_image, load_photo, read_file};
use spheremosaic::pipeline::{cameras_from_grid, exif_hint, FovHint};
use spheremosaic::{Error, Result};

use crate::args::InputArgs;

/// The largest cameras.json or .pto read.
const MAX_CAMERAS_BYTES: u64 = 64 << 20;

/// Where the alignment starts.
pub enum Start {
    /// From these cameras (`--init`, or `--grid` with `--hfov`).
    Cameras(Box<CameraSet>),
    /// From the photos alone (neither given): these names, this field-of-view hint.
    Photos { names: Vec<String>, hint: FovHint },
}

/// Loads the photos and where the alignment starts: `--init`, `--grid` + `--hfov`, or — with
/// neither — the photos alone (any order; `--hfov`, else EXIF, as a hint).
pub fn load_input(a: &InputArgs) -> Result<(Vec<RgbaImage>, Start)> {
    if a.init.is_none() && a.grid.is_none() {
        let paths = photo_paths(&a.images)?;
        let (images, focals): (Vec<RgbaImage>, Vec<Option<(f64, String)>>) = paths
            .iter()
            .map(|p| load_photo(p))
            .collect::<Result<Vec<_>>>()?
            .into_iter()
            .unzip();
        let names = paths.iter().map(|p| file_name(p)).collect();
        let hint = match a.hfov {
            Some(hfov_deg) => FovHint::Given { hfov_deg },
            None => {
                let sizes: Vec<_> = images.iter().map(|i| (i.width, i.height)).collect();
                exif_hint(&sizes, &focals)
            }
        };
        return Ok((images, Start::Photos { names, hint }));
    }
    let (images, cams) = load_cameras(a)?;
    Ok((images, Start::Cameras(Box::new(cams))))
}

/// `--init` or `--grid` + `--hfov`.
fn load_cameras(a: &InputArgs) -> Result<(Vec<RgbaImage>, CameraSet)> {
    if let Some(init) = &a.init {
        let cams = read_cameras(init)?;
        let paths: Vec<PathBuf> = if a.images.len() == 1 && a.images[0].is_dir() {
            cams.images
                .iter()
                .map(|e| a.images[0].join(&e.name))
                .collect()
        } else {
            // Match files to cameras by name.
            cams.images
                .iter()
                .map(|e| {
                    a.images
                        .iter()
                        .find(|p| {
                            p.file_name()
                                .is_some_and(|n| n.to_string_lossy() == e.name.as_str())
                        })
                        .cloned()
                        .ok_or_else(|| {
                            Error::InvalidCameras(format!(
                                "cameras.json names '{}' but no such image was given",
                                e.name
                            ))
                        })
                })
                .collect::<Result<_>>()?
        };
        let images = paths
            .iter()
            .map(|p| load_image(p))
            .collect::<Result<Vec<_>>>()?;
        return Ok((images, cams));
    }
    let (Some(grid), Some(hfov)) = (&a.grid, a.hfov) else {
        return Err(Error::BadOption(
            "give the initial cameras: --init cameras.json, or --grid \"0:12\" with --hfov DEG"
                .into(),
        ));
    };
    let grid = Grid::parse(grid)?;
    let paths = photo_paths(&a.images)?;
    let images = paths
        .iter()
        .map(|p| load_image(p))
        .collect::<Result<Vec<_>>>()?;
    let photos: Vec<(String, usize, usize)> = paths
        .iter()
        .zip(&images)
        .map(|(p, img)| (file_name(p), img.width, img.height))
        .collect();
    let cams = cameras_from_grid(&grid, hfov, &photos)?;
    Ok((images, cams))
}

/// The photo files: those given, or a directory's PNG and JPEG files in name order.
fn photo_paths(given: &[PathBuf]) -> Result<Vec<PathBuf>> {
    if !(given.len() == 1 && given[0].is_dir()) {
        return Ok(given.to_vec());
    }
    let dir = &given[0];
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| Error::io(dir, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            matches!(
                p.extension()
                    .and_then(|x| x.to_str())
                    .map(str::to_ascii_lowercase)
                    .as_deref(),
                Some("png" | "jpg" | "jpeg")
            )
        })
        .collect();
    v.sort();
    Ok(v)
}

/// A path's file name, as cameras.json names the photo.
pub fn file_name(p: &Path) -> String {
    p.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default()
}

/// Reads cameras.json, or a Hugin project when the file ends in `.pto`.
pub fn read_cameras(p: &Path) -> Result<CameraSet> {
    let bytes = read_file(p, MAX_CAMERAS_BYTES)?;
    let text = String::from_utf8(bytes).map_err(|_| Error::io(p, "not UTF-8 text"))?;
    if p.extension()
        .and_then(|x| x.to_str())
        .is_some_and(|x| x.eq_ignore_ascii_case("pto"))
    {
        return spheremosaic::formats::pto::from_pto(&text);
    }
    CameraSet::from_json_str(&text)
}

/// The photos `cams` names, from `dir`, in its order.
pub fn load_named(cams: &CameraSet, dir: &Path) -> Result<Vec<RgbaImage>> {
    cams.images
        .iter()
        .map(|e| load_image(&dir.join(&e.name)))
        .collect()
}
