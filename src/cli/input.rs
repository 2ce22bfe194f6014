//! Finding and reading the photos and the starting cameras a command names.

use std::path::{Path, PathBuf};

use spheremosaic::cameras::CameraSet;
use spheremosaic::geometry::Lens;
use spheremosaic::graph::Grid;
use spheremosaic::imaging::RgbaImage;
use spheremosaic::pipeline::codec::{
    exif_lens, load_image, load_working, load_working_luminance, read_file, MAX_FILE_BYTES,
};
use spheremosaic::pipeline::{cameras_from_grid, exif_hint, FovHint, WorkingPhoto, WorkingSize};
use spheremosaic::{Error, Result};

use crate::args::InputArgs;

/// The largest cameras.json or .pto read.
const MAX_CAMERAS_BYTES: u64 = 64 << 20;

/// Where the alignment starts.
pub enum Start {
    /// From these cameras (`--init`, or `--grid` with `--hfov`).
    Cameras(Box<CameraSet>),
    /// From the photos alone (neither given): these names, this field-of-view hint.
    Photos {
        names: Vec<String>,
        hint: FovHint,
        lens: Lens,
    },
}

/// The photos as the alignment sees them (reduced working copies, [`WorkingPhoto`]), their files
/// (the render reads them again) and where the alignment starts.
pub struct Input {
    pub photos: Vec<WorkingPhoto>,
    pub paths: Vec<PathBuf>,
    pub start: Start,
}

/// Loads the photos (one at a time, each reduced to `size` before the next is read; `on_photo`
/// sees each file before it is decoded) and where the alignment starts: `--init`, `--grid` +
/// `--hfov`, or — with neither — the photos alone (any order; `--hfov`, else EXIF, as a hint).
/// The starting cameras are in the photos' own pixels. `keep_colour`: also a reduced colour copy
/// (the render's exposure estimate).
pub fn load_input(
    a: &InputArgs,
    size: WorkingSize,
    keep_colour: bool,
    on_photo: &mut dyn FnMut(usize, usize, &Path),
) -> Result<Input> {
    let paths = input_paths(a)?;
    check_distinct(&paths)?;
    let mut photos = Vec::with_capacity(paths.len());
    let mut focals = Vec::with_capacity(paths.len());
    for (i, p) in paths.iter().enumerate() {
        on_photo(i, paths.len(), p);
        let (photo, focal) = if keep_colour {
            load_working(p, size)?
        } else {
            load_working_luminance(p, size)?
        };
        photos.push(photo);
        focals.push(focal);
    }
    // The lens: --lens, else (without --init) a fisheye the photos' EXIF names, said.
    let mut lens = a.lens;
    if lens.is_none() && a.init.is_none() {
        let sizes: Vec<_> = photos.iter().map(|p| (p.width, p.height)).collect();
        if let Some((l, why)) = exif_fisheye(&paths, &sizes) {
            eprintln!(
                "the photos' EXIF ({why}) names a fisheye lens: placing them through --lens \
                 {l} (give --lens to choose another)"
            );
            lens = Some(l);
        }
    }
    let start = if a.init.is_none() && a.grid.is_none() {
        let names: Vec<String> = paths.iter().map(|p| file_name(p)).collect();
        let hint = match a.hfov {
            Some(hfov_deg) => FovHint::Given { hfov_deg },
            None => {
                let sizes: Vec<_> = photos.iter().map(|p| (p.width, p.height)).collect();
                let (hint, notes) = exif_hint(&names, &sizes, &focals);
                for note in notes {
                    eprintln!("{note}");
                }
                hint
            }
        };
        Start::Photos {
            names,
            hint,
            lens: lens.unwrap_or_default(),
        }
    } else {
        Start::Cameras(Box::new(start_cameras(a, lens, &paths, &photos)?))
    };
    Ok(Input {
        photos,
        paths,
        start,
    })
}

/// The fisheye lens the first of `paths` (of `sizes`) whose EXIF names one names ([`exif_lens`];
/// the first three files are read; one that cannot be read again gives nothing).
pub fn exif_fisheye(paths: &[PathBuf], sizes: &[(usize, usize)]) -> Option<(Lens, String)> {
    paths.iter().zip(sizes).take(3).find_map(|(p, &(w, h))| {
        let bytes = read_file(p, MAX_FILE_BYTES).ok()?;
        exif_lens(&bytes, w, h)
    })
}

/// The photo files in the order of the starting cameras: `--init`'s by name, else as given.
fn input_paths(a: &InputArgs) -> Result<Vec<PathBuf>> {
    let Some(init) = &a.init else {
        if a.grid.is_some() && a.hfov.is_none() {
            return Err(missing_start());
        }
        return photo_paths(&a.images);
    };
    let cams = read_cameras(init)?;
    if a.images.len() == 1 && a.images[0].is_dir() {
        return Ok(cams
            .images
            .iter()
            .map(|e| a.images[0].join(&e.name))
            .collect());
    }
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
        .collect()
}

fn missing_start() -> Error {
    Error::BadOption(
        "give the initial cameras: --init cameras.json, or --grid \"0:12\" with --hfov DEG".into(),
    )
}

/// `--init` or `--grid` + `--hfov`, in the photos' own pixels.
/// `lens`: `--lens`, or the one the photos' EXIF names.
fn start_cameras(
    a: &InputArgs,
    lens: Option<Lens>,
    paths: &[PathBuf],
    photos: &[WorkingPhoto],
) -> Result<CameraSet> {
    if let Some(init) = &a.init {
        let mut cams = read_cameras(init)?;
        if let Some(lens) = a.lens {
            cams.intrinsics.lens = lens;
        }
        return Ok(cams);
    }
    let (Some(grid), Some(hfov)) = (&a.grid, a.hfov) else {
        return Err(missing_start());
    };
    let grid = Grid::parse(grid)?;
    let sizes: Vec<(String, usize, usize)> = paths
        .iter()
        .zip(photos)
        .map(|(p, ph)| (file_name(p), ph.width, ph.height))
        .collect();
    cameras_from_grid(&grid, hfov, lens.unwrap_or_default(), &sizes)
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
    let paths: Vec<PathBuf> = cams.images.iter().map(|e| dir.join(&e.name)).collect();
    load_paths(&paths, &mut |_, _, _| {})
}

/// The photos at `paths`, full size, in order (`on_photo` sees each before it is decoded).
pub fn load_paths(
    paths: &[PathBuf],
    on_photo: &mut dyn FnMut(usize, usize, &Path),
) -> Result<Vec<RgbaImage>> {
    check_distinct(paths)?;
    paths
        .iter()
        .enumerate()
        .map(|(i, p)| {
            on_photo(i, paths.len(), p);
            load_image(p)
        })
        .collect()
}

/// Checks that no two of `paths` are one file (one photo named twice, by a link, or in another
/// case on a file system that folds case): it would be placed twice and another left out. Files
/// are compared by their identity on the disk (Unix), else by their canonical paths.
fn check_distinct(paths: &[PathBuf]) -> Result<()> {
    let mut seen = std::collections::HashMap::new();
    for (i, p) in paths.iter().enumerate() {
        let Some(id) = file_identity(p) else { continue };
        if let Some(j) = seen.insert(id, i) {
            return Err(Error::InvalidCameras(format!(
                "photos {j} and {i} ('{}' and '{}') are the same file; each photo may appear \
                 once: remove the duplicate",
                paths[j].display(),
                p.display()
            )));
        }
    }
    Ok(())
}

/// What makes a file itself (missing files have none: reading them will say so).
#[cfg(unix)]
fn file_identity(p: &Path) -> Option<(u64, u64)> {
    use std::os::unix::fs::MetadataExt;
    std::fs::metadata(p).ok().map(|m| (m.dev(), m.ino()))
}

/// What makes a file itself (missing files have none: reading them will say so).
#[cfg(not(unix))]
fn file_identity(p: &Path) -> Option<PathBuf> {
    std::fs::canonicalize(p)
        .ok()
        .map(|c| PathBuf::from(c.to_string_lossy().to_lowercase()))
}
