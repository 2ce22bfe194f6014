//! The camera model of a capture, as every stage reads and writes it: one [`CameraEntry`] per
//! photo (name, size, world→camera rotation, its own focal length or principal point where it has
//! one, exposure gain, whether it was placed, and its figures after an alignment), the shared
//! [`Intrinsics`] and lens, the shared vignetting, the pair graph, and the [`AlignReport`] of the
//! alignment that produced it. `cameras.json` is its serialisation ([`crate::formats`]).
//!
//! Conventions: `q` follows [`crate::geometry::rotation`] (world → camera). The shared intrinsics
//! are for image 0's size; an image of another size has its principal point at the same offset
//! from its own centre ([`Intrinsics::for_image`]); an entry's own focal length (a zoom that moved,
//! or a peer's per-photo estimate) and principal point override the shared ones
//! ([`CameraSet::intrinsics_of`]).

mod input;
mod orient;
mod report;
mod verdict;

pub use input::{check_input, check_input_with, CheckedInput};
pub use orient::{orient_like, Orientation};
pub use report::{
    AlignReport, CoarseSummary, FailedPair, LocalSummary, LoopReport, Method, PhotoStats,
    PlacementSummary, RevisitSummary,
};
pub use verdict::{PairStats, Reason, ReasonCode, Status, Verdict};

use serde_json::{Map, Value};

use crate::error::{num, Error, Result};
use crate::geometry::camera::Intrinsics;
use crate::geometry::rotation::{normalize, Quat};
use crate::graph::adjacency::{from_view_overlap_sized, validate_pairs};

/// The largest photo side a camera set describes (the decoder reads up to 32768; the page may
/// give reduced copies of larger photos through their own sizes).
pub const MAX_SIDE: usize = 1 << 20;

/// Checks the photos' names: each once (two entries of one photo would pull it to two places),
/// and each a path inside the folder the cameras are read against — relative, with no `..`
/// component — so a cameras.json cannot make a tool read, or a `.pto` point at, files outside
/// it. Names are compared as paths ([`name_key`]): `./a.png`, `a.png` and `.//a.png` are one
/// photo. (The rule, for both front ends: `docs/limits.md`.)
pub fn check_names(images: &[CameraEntry]) -> Result<()> {
    let mut seen = std::collections::HashMap::new();
    for (i, e) in images.iter().enumerate() {
        if let Some(j) = seen.insert(name_key(&e.name), i) {
            let first = &images[j].name;
            let named = if *first == e.name {
                format!("are both named '{first}'")
            } else {
                format!("name the same file: '{first}' and '{}'", e.name)
            };
            return Err(Error::InvalidCameras(format!(
                "images {j} and {i} {named}; each photo may appear once: remove the duplicate \
                 (or rename one of two different photos)"
            )));
        }
        if let Some(why) = name_escapes(&e.name) {
            return Err(Error::InvalidCameras(format!(
                "image name '{}' {why}; a name is a file name (or a path below the images \
                 folder) relative to that folder: copy the photo into it",
                e.name
            )));
        }
    }
    Ok(())
}

/// A photo's name as the path it is within the images folder: its components without the empty
/// and `.` ones, joined by `/` (either separator splits, as in [`name_escapes`]), so two spellings
/// of one file compare equal.
pub fn name_key(name: &str) -> String {
    name.split(['/', '\\'])
        .filter(|c| !c.is_empty() && *c != ".")
        .collect::<Vec<_>>()
        .join("/")
}

/// Why `name` does not stay inside the images folder, if it does not.
fn name_escapes(name: &str) -> Option<&'static str> {
    if name.is_empty() {
        return Some("is empty");
    }
    if name.contains('\0') {
        return Some("contains a NUL character");
    }
    // Both separators, whatever the platform: a cameras.json travels between systems.
    let absolute = name.starts_with(['/', '\\'])
        || name.as_bytes().get(1) == Some(&b':') && name.as_bytes()[0].is_ascii_alphabetic();
    if absolute {
        return Some("is an absolute path");
    }
    if name.split(['/', '\\']).any(|c| c == "..") {
        return Some("leaves the images folder (a '..' component)");
    }
    if name_key(name).is_empty() {
        return Some("names no file (only '.' and separators)");
    }
    None
}

/// Whether a photo is part of the mosaic.
#[derive(Clone, Debug, Default, PartialEq)]
pub enum Placement {
    #[default]
    Placed,
    /// Left out (not part of the scene, no texture, …): renders skip it; the reason in words.
    Unplaced(String),
}

impl Placement {
    /// Whether the photo takes part.
    pub fn is_placed(&self) -> bool {
        matches!(self, Placement::Placed)
    }

    /// Why it was left out.
    pub fn reason(&self) -> Option<&str> {
        match self {
            Placement::Placed => None,
            Placement::Unplaced(why) => Some(why),
        }
    }
}

/// One photo's camera.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CameraEntry {
    pub name: String,
    pub width: usize,
    pub height: usize,
    /// World → camera rotation.
    pub q: Quat,
    /// The photo's own focal length (`"f"`), overriding the shared one.
    pub focal: Option<f64>,
    /// The photo's own principal point (`"cx"`, `"cy"`), overriding the shared one.
    pub principal_point: Option<[f64; 2]>,
    /// Exposure gain per channel (`"gain"`) from the photometric model.
    pub gain: Option<[f64; 3]>,
    pub placement: Placement,
    /// The alignment's figures for this photo.
    pub stats: Option<PhotoStats>,
    /// The file's quaternion was not of unit length and was normalised (`"normalised": true`).
    pub normalised: bool,
    /// Keys of a file read that this version does not know: written back as they were, never
    /// read (tools that share the format, such as the benchmark harness, keep their own notes).
    pub unknown: Map<String, Value>,
}

impl CameraEntry {
    /// A photo of `width × height` named `name` at rotation `q`, nothing else known.
    pub fn new(name: impl Into<String>, width: usize, height: usize, q: Quat) -> Self {
        Self {
            name: name.into(),
            width,
            height,
            q,
            ..Default::default()
        }
    }

    /// Sets the photo's own focal length (`None`: the shared one applies), and drops an own
    /// principal point (ours is always the shared one).
    pub fn set_focal(&mut self, f: Option<f64>) {
        self.principal_point = None;
        self.focal = f;
    }

    /// Whether the photo takes part in the mosaic.
    pub fn is_placed(&self) -> bool {
        self.placement.is_placed()
    }
}

/// The whole camera set.
#[derive(Clone, Debug, PartialEq)]
pub struct CameraSet {
    pub intrinsics: Intrinsics,
    pub images: Vec<CameraEntry>,
    /// Adjacent pairs `[i, j]`; `None`: derived from the view overlap at the rotations.
    pub adjacency: Option<Vec<[usize; 2]>>,
    /// Shared radial vignetting `[β₁, β₂, β₃]` ([`crate::photometric`]).
    pub vignetting: Option<[f64; 3]>,
    /// What the alignment that produced these cameras found (empty before one).
    pub report: AlignReport,
    /// Top-level keys of a file read that this version does not know (see
    /// [`CameraEntry::unknown`]).
    pub unknown: Map<String, Value>,
}

impl CameraSet {
    /// A set of `images` with intrinsics `k`, nothing else known.
    pub fn new(intrinsics: Intrinsics, images: Vec<CameraEntry>) -> Self {
        Self {
            intrinsics,
            images,
            adjacency: None,
            vignetting: None,
            report: AlignReport::default(),
            unknown: Map::new(),
        }
    }

    /// Checks intrinsics, image sizes and every number a photo carries; normalises non-unit
    /// quaternions (noting it in [`CameraEntry::normalised`]) and rejects zero or non-finite ones.
    pub fn validate(&mut self) -> Result<()> {
        self.intrinsics.validate()?;
        if self.images.is_empty() {
            return Err(Error::TooFewImages(0));
        }
        if let Some(b) = self.vignetting {
            if !b.iter().all(|v| v.is_finite() && v.abs() <= 10.0) {
                return Err(Error::InvalidCameras(format!(
                    "vignetting {b:?} is not a plausible lens falloff; each coefficient must be \
                     between −10 and 10 (or remove the field)"
                )));
            }
        }
        check_names(&self.images)?;
        for e in &mut self.images {
            if !((8..=MAX_SIDE).contains(&e.width) && (8..=MAX_SIDE).contains(&e.height)) {
                return Err(Error::InvalidCameras(format!(
                    "image '{}' has size {}×{}; width and height must be 8 to {MAX_SIDE}",
                    e.name, e.width, e.height
                )));
            }
            self.intrinsics.validate_for_size(e.width, e.height)?;
            if let Some(f) = e.focal {
                let shared = self.intrinsics.f;
                if !(f.is_finite() && f > 0.0 && (f / shared).ln().abs() < 3.0) {
                    return Err(Error::InvalidCameras(format!(
                        "image '{}' has its own focal length {}, which is not within a factor \
                         of 20 of the shared one ({}); fix or remove its \"f\"",
                        e.name,
                        num(f),
                        num(shared)
                    )));
                }
            }
            if let Some(p) = e.principal_point {
                if !p.iter().all(|v| v.is_finite()) {
                    return Err(Error::InvalidCameras(format!(
                        "image '{}' has a principal point that is not finite",
                        e.name
                    )));
                }
            }
            if let Some(g) = e.gain {
                if !g.iter().all(|v| v.is_finite() && *v > 1e-3 && *v < 1e3) {
                    return Err(Error::InvalidCameras(format!(
                        "image '{}' has gain {g:?}; a gain must be a positive factor between \
                         0.001 and 1000 (or remove the field)",
                        e.name
                    )));
                }
            }
            let n = e.q.iter().map(|v| v * v).sum::<f64>().sqrt();
            let q = normalize(e.q).ok_or_else(|| {
                Error::InvalidCameras(format!(
                    "image '{}' has quaternion {:?}, which is zero or not finite; give a rotation \
                     [w, x, y, z] such as [1, 0, 0, 0]",
                    e.name, e.q
                ))
            })?;
            if (n - 1.0).abs() > 1e-6 {
                e.q = q;
                e.normalised = true;
            }
        }
        Ok(())
    }

    /// Errors unless the set has one camera for each of `n` photos (in the same order).
    pub fn check_count(&self, n: usize) -> Result<()> {
        if self.images.len() == n {
            return Ok(());
        }
        Err(Error::InvalidCameras(format!(
            "{n} images but {} cameras; give one camera per image",
            self.images.len()
        )))
    }

    /// `(width, height)` of every image, in order.
    pub fn sizes(&self) -> Vec<(usize, usize)> {
        self.images.iter().map(|e| (e.width, e.height)).collect()
    }

    /// The intrinsics of image `i`: the shared ones with the principal point for its own size (see
    /// [`Intrinsics::for_image`]), or the entry's own focal length and principal point where it
    /// has them.
    ///
    /// # Panics
    /// When `i` is out of range.
    pub fn intrinsics_of(&self, i: usize) -> Intrinsics {
        let (e0, e) = (&self.images[0], &self.images[i]);
        let mut k = self
            .intrinsics
            .for_image(e0.width, e0.height, e.width, e.height);
        if let Some(f) = e.focal.filter(|f| f.is_finite() && *f > 0.0) {
            k.f = f;
        }
        if let Some([cx, cy]) = e.principal_point {
            if cx.is_finite() && cy.is_finite() {
                k.cx = cx;
                k.cy = cy;
            }
        }
        k
    }

    /// The same cameras for the photos resampled to `sizes` (one per image, in order): each
    /// image's focal length and principal point follow its own scale (`u' = s (u + ½) − ½` per
    /// axis, as [`Intrinsics::scaled`]), the shared intrinsics image 0's. Lens coefficients are
    /// on f-normalised coordinates and stay. (The page aligns reduced copies of the photos and
    /// reports cameras in the photos' own pixels.)
    pub fn rescaled(&self, sizes: &[(usize, usize)]) -> Result<CameraSet> {
        if sizes.len() != self.images.len() {
            return Err(Error::InvalidCameras(format!(
                "{} sizes were given for {} cameras; give one size per photo",
                sizes.len(),
                self.images.len()
            )));
        }
        let scale = |e: &CameraEntry, (w, h): (usize, usize)| {
            (w as f64 / e.width as f64, h as f64 / e.height as f64)
        };
        let pixel = |v: f64, s: f64| (v + 0.5) * s - 0.5;
        let mut out = self.clone();
        let (sx, sy) = scale(&self.images[0], sizes[0]);
        out.intrinsics.f *= sx;
        out.intrinsics.cx = pixel(out.intrinsics.cx, sx);
        out.intrinsics.cy = pixel(out.intrinsics.cy, sy);
        out.intrinsics.circle = out.intrinsics.circle.map(|c| c.scaled(sx));
        // The placement's focal length is in photo 0's pixels too.
        if let Some(p) = &mut out.report.placement {
            p.focal *= sx;
        }
        for (e, &(w, h)) in out.images.iter_mut().zip(sizes) {
            let (sx, sy) = scale(e, (w, h));
            e.focal = e.focal.map(|f| f * sx);
            e.principal_point = e.principal_point.map(|[x, y]| [pixel(x, sx), pixel(y, sy)]);
            e.width = w;
            e.height = h;
        }
        Ok(out)
    }

    /// Image names in order.
    pub fn names(&self) -> Vec<String> {
        self.images.iter().map(|e| e.name.clone()).collect()
    }

    /// Quaternions in order.
    pub fn rotations(&self) -> Vec<Quat> {
        self.images.iter().map(|e| e.q).collect()
    }

    /// The adjacent pairs: the explicit `adjacency` (validated), or those whose views overlap by
    /// more than 10 % at the rotations.
    pub fn pairs(&self) -> Result<Vec<[usize; 2]>> {
        match &self.adjacency {
            Some(p) => validate_pairs(p, self.images.len()),
            None => Ok(from_view_overlap_sized(
                &self.rotations(),
                &self.intrinsics,
                &self.sizes(),
                0.1,
            )),
        }
    }

    /// The names of the photos left out of the mosaic.
    pub fn unplaced(&self) -> Vec<String> {
        self.images
            .iter()
            .filter(|e| !e.is_placed())
            .map(|e| e.name.clone())
            .collect()
    }

    /// The same set without exposure compensation (gains and vignetting removed): a render then
    /// keeps the photos' own exposure and colour.
    pub fn without_exposure(&self) -> CameraSet {
        let mut out = self.clone();
        out.vignetting = None;
        for e in &mut out.images {
            e.gain = None;
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn set() -> CameraSet {
        let mut a = CameraEntry::new("a.png", 640, 480, [1.0, 0.0, 0.0, 0.0]);
        a.gain = Some([1.1; 3]);
        let mut b = CameraEntry::new("b.png", 640, 480, [0.6, 0.0, 0.8, 0.0]);
        b.focal = Some(510.0);
        CameraSet::new(Intrinsics::new(500.0, 319.5, 239.5), vec![a, b])
    }

    #[test]
    fn rescaling_there_and_back_is_the_identity() {
        let set = set();
        let small = set.rescaled(&[(320, 240), (320, 240)]).unwrap();
        assert_eq!(small.intrinsics.f, 250.0);
        assert_eq!(small.intrinsics.cx, 159.5);
        assert_eq!(small.images[1].focal, Some(255.0));
        assert_eq!(small.images[0].width, 320);
        let back = small.rescaled(&[(640, 480), (640, 480)]).unwrap();
        assert_eq!(back, set);
        assert!(set.rescaled(&[(320, 240)]).is_err());
    }

    #[test]
    fn validation_normalises_and_refuses_absurd_numbers() {
        let mut s = set();
        s.images[0].q = [2.0, 0.0, 0.0, 0.0];
        s.validate().unwrap();
        assert_eq!(s.images[0].q, [1.0, 0.0, 0.0, 0.0]);
        assert!(s.images[0].normalised && !s.images[1].normalised);
        for bad in [
            |s: &mut CameraSet| s.images[0].q = [0.0; 4],
            |s: &mut CameraSet| s.images[1].focal = Some(1e-9),
            |s: &mut CameraSet| s.images[1].gain = Some([f64::NAN, 1.0, 1.0]),
            |s: &mut CameraSet| s.vignetting = Some([1e300, 0.0, 0.0]),
            |s: &mut CameraSet| s.images[0].width = 4,
        ] {
            let mut s = set();
            bad(&mut s);
            assert!(s.validate().is_err());
        }
        assert!(set()
            .check_count(3)
            .unwrap_err()
            .to_string()
            .contains("3 images but 2"));
    }

    #[test]
    fn names_written_two_ways_are_one_photo() {
        assert_eq!(name_key("./a.png"), "a.png");
        assert_eq!(name_key(".//sub//./a.png"), "sub/a.png");
        assert_eq!(name_key("sub\\a.png"), "sub/a.png");
        let q = [1.0, 0.0, 0.0, 0.0];
        for (a, b) in [
            ("a.png", "./a.png"),
            ("sub/a.png", "sub//a.png"),
            ("a.png", "a.png"),
        ] {
            let images = vec![
                CameraEntry::new(a, 64, 48, q),
                CameraEntry::new("b.png", 64, 48, q),
                CameraEntry::new(b, 64, 48, q),
            ];
            let e = check_names(&images).unwrap_err().to_string();
            assert!(e.contains("images 0 and 2") && e.contains(b), "{e}");
        }
        let only_dots = vec![CameraEntry::new("./", 64, 48, q)];
        assert!(check_names(&only_dots)
            .unwrap_err()
            .to_string()
            .contains("names no file"));
    }
}
