//! The crate's one error type. Every message says what was wrong and how to fix it.

use thiserror::Error;

/// Result alias used by every fallible public function.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Everything that can go wrong, in words a user can act on.
#[derive(Debug, Error)]
pub enum Error {
    /// Too few images to stitch.
    #[error("need at least 2 overlapping images, got {0}; add more photos of the same scene")]
    TooFewImages(usize),
    /// Images whose size differs from the first one.
    #[error(
        "image '{name}' is {got_w}×{got_h} but the others are {want_w}×{want_h}; \
         all photos must come from the same camera at the same size"
    )]
    SizeMismatch {
        name: String,
        got_w: usize,
        got_h: usize,
        want_w: usize,
        want_h: usize,
    },
    /// An image with no pixels or an inconsistent buffer.
    #[error("image '{name}': {reason}")]
    BadImage { name: String, reason: String },
    /// A file that could not be read or decoded.
    #[error("could not read '{path}': {reason}")]
    Io { path: String, reason: String },
    /// A file that could not be written.
    #[error("could not write '{path}': {reason}")]
    Write { path: String, reason: String },
    /// JSON that does not parse or does not fit the cameras.json schema.
    #[error("cameras.json is not valid: {0}")]
    Json(String),
    /// A Hugin project that does not parse or describes no usable cameras.
    #[error("the .pto project is not valid: {0}")]
    Pto(String),
    /// A camera set that parses but makes no sense.
    #[error("invalid cameras: {0}")]
    InvalidCameras(String),
    /// Bad intrinsics (focal length, principal point).
    #[error("invalid intrinsics: {0}")]
    InvalidIntrinsics(String),
    /// An adjacency pair naming an image that does not exist, or pairing an image with itself.
    #[error("adjacency pair [{i}, {j}] is invalid: {reason}")]
    BadPair { i: usize, j: usize, reason: String },
    /// The adjacency graph splits into several groups that share no pair.
    #[error(
        "the photos form {n} separate groups with no overlap between them: {groups}; \
         add photos that bridge the groups or check the capture grid"
    )]
    Disconnected { n: usize, groups: String },
    /// A pair declared adjacent whose images do not overlap at the initial rotations.
    #[error(
        "images '{a}' and '{b}' are listed as adjacent but do not overlap at their initial \
         rotations; check the grid or the field of view"
    )]
    NoOverlap { a: String, b: String },
    /// A capture-grid description that does not parse.
    #[error("grid '{text}' is invalid: {reason}; expected rows like \"-30:8,0:12,30:8\" (pitch:count[:yaw0[:step]])")]
    BadGrid { text: String, reason: String },
    /// Grid and image count disagree.
    #[error("the grid describes {grid} photos but {images} were given; fix the counts per row")]
    GridCount { grid: usize, images: usize },
    /// A bad option value.
    #[error("invalid option: {0}")]
    BadOption(String),
    /// The optimisation produced non-finite values or could not make progress.
    #[error("alignment failed: {0}")]
    Diverged(String),
    /// No two photos could be placed together from the photos alone.
    #[error(
        "no two photos could be placed together: {0}; check that they overlap (about a third of \
         each photo) and were taken by turning the camera about one point, or describe the \
         capture grid"
    )]
    NotPlaced(String),
    /// The caller cancelled.
    #[error("cancelled")]
    Cancelled,
}

impl Error {
    pub fn io(path: impl AsRef<std::path::Path>, reason: impl std::fmt::Display) -> Self {
        Error::Io {
            path: path.as_ref().display().to_string(),
            reason: reason.to_string(),
        }
    }

    /// [`Error::Write`] for `path`.
    pub fn write(path: impl AsRef<std::path::Path>, reason: impl std::fmt::Display) -> Self {
        Error::Write {
            path: path.as_ref().display().to_string(),
            reason: reason.to_string(),
        }
    }
}

/// A number as an error message shows it: plain when it reads well, else in scientific notation
/// (`1e-300`, not three hundred zeros): six significant digits, scientific notation below 0.001
/// and from 1e7.
pub fn num(v: f64) -> String {
    let a = v.abs();
    if !v.is_finite() || v == 0.0 {
        return format!("{v}");
    }
    if (1e-3..1e7).contains(&a) {
        // Six significant digits, trailing zeros dropped.
        let decimals = (5 - a.log10().floor() as i32).max(0) as usize;
        let s = format!("{v:.decimals$}");
        return if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        };
    }
    let s = format!("{v:.5e}");
    match s.split_once('e') {
        Some((m, e)) => format!("{}e{e}", m.trim_end_matches('0').trim_end_matches('.')),
        None => s,
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn numbers_in_messages_stay_short() {
        for (v, want) in [
            (1e-300, "1e-300"),
            (119.96443256633763, "119.964"),
            (18334.533089, "18334.5"),
            (0.349068, "0.349068"),
            (-1.0, "-1"),
            (1e308, "1e308"),
            (4.694484e7, "4.69448e7"),
            (f64::NAN, "NaN"),
            (0.0, "0"),
        ] {
            assert_eq!(super::num(v), want);
        }
    }
}
