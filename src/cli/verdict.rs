//! The verdict as the command line sees it: the EXIF focal length the core's verdict weighs
//! ([`spheremosaic::pipeline::verdict`]), and the exit code `--strict` asks for.

use std::path::PathBuf;

use spheremosaic::cameras::{CameraSet, Status};
use spheremosaic::pipeline::codec::{exif_focal_px, read_file, MAX_FILE_BYTES};
use spheremosaic::pipeline::{plausible_exif_fov, Evidence};

use crate::args::InputArgs;
use crate::input::file_name;

/// The exit code of `align` / `stitch --strict` when the verdict is not good.
pub const NOT_GOOD: u8 = 3;

/// What the photos' files say that the alignment does not know: the EXIF focal length, the
/// median over the photos that have one a lens could give, in pixels of photo 0's size (a file that cannot be read
/// again simply gives none).
pub fn evidence(input: &InputArgs, cams: &CameraSet) -> Evidence {
    let Some(first) = cams.images.first() else {
        return Evidence::default();
    };
    let long0 = first.width.max(first.height) as f64;
    let mut known: Vec<f64> = cams
        .images
        .iter()
        .filter_map(|e| {
            let path = photo_path(input, &e.name)?;
            let bytes = read_file(&path, MAX_FILE_BYTES).ok()?;
            let (f, _) = exif_focal_px(&bytes, e.width, e.height)?;
            plausible_exif_fov(f, e.width, e.height)?;
            Some(f * long0 / e.width.max(e.height) as f64)
        })
        .collect();
    known.sort_by(f64::total_cmp);
    let (paths, sizes): (Vec<PathBuf>, Vec<_>) = cams
        .images
        .iter()
        .filter_map(|e| Some((photo_path(input, &e.name)?, (e.width, e.height))))
        .unzip();
    Evidence {
        exif_focal_px: known.get(known.len() / 2).copied(),
        exif_fisheye: crate::input::exif_fisheye(&paths, &sizes).map(|(_, why)| why),
    }
}

/// The file of the photo named `name`: in the folder given, or among the files given.
fn photo_path(input: &InputArgs, name: &str) -> Option<PathBuf> {
    match input.images.as_slice() {
        [dir] if dir.is_dir() => Some(dir.join(name)),
        files => files.iter().find(|p| file_name(p) == name).cloned(),
    }
}

/// The exit code for `cams`: 0, or [`NOT_GOOD`] with `strict` unless the verdict is good.
pub fn exit_code(cams: &CameraSet, strict: bool) -> u8 {
    let good = cams
        .report
        .verdict
        .as_ref()
        .is_some_and(|v| v.status == Status::Good);
    if strict && !good {
        NOT_GOOD
    } else {
        0
    }
}
