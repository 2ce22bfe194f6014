//! Starting cameras: from a capture grid, or from the photos alone ([`crate::init::auto`]).

use crate::align::AlignOptions;
use crate::cameras::{CameraEntry, CameraSet, Placement, PlacementSummary};
use crate::error::{num, Error, Result};
use crate::geometry::camera::Intrinsics;
use crate::geometry::{ImageCircle, Lens};
use crate::graph::grid::Grid;
use crate::imaging::circle::find_set_circle;
use crate::imaging::image::Plane;
use crate::init::auto::{self, AutoError, Hints, PhotoInput, Placer, Progress, Step};
use crate::pipeline::circle::fill_surrounds_with;

/// Initial cameras for photos taken on `grid` (numbered row by row) with a horizontal field of
/// view of about `hfov_deg` across the longer side; `photos` are `(name, width, height)` in
/// capture order, through `lens`. The pair graph follows from the view overlap.
pub fn cameras_from_grid(
    grid: &Grid,
    hfov_deg: f64,
    lens: Lens,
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
    let long = Intrinsics::from_hfov_lens(lens, hfov_deg, w.max(h), h)?;
    let k = Intrinsics::centred(long.f, w, h).with_lens(lens);
    let images = grid
        .rotations()
        .into_iter()
        .zip(photos)
        .map(|(q, (name, w, h))| CameraEntry::new(name.clone(), *w, *h, q))
        .collect();
    Ok(CameraSet::new(k, images))
}

/// The placement's `fov_source` when no hint was given.
pub const FOV_FOUND: &str = "found from the photos";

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

/// The widest and narrowest field of view (degrees, across the longer side) an EXIF focal length
/// may give to be a hint: the placement's own range. Outside it the EXIF is wrong (a focal length
/// of 1e9 mm, a sensor resolution for another size, an equivalent focal length of 1 mm).
pub const EXIF_FOV_RANGE_DEG: (f64, f64) = (1.0, 170.0);

/// The field of view across the longer side (degrees) that `focal_px` gives a `width × height`
/// photo, when it is within [`EXIF_FOV_RANGE_DEG`]; `None` for one no lens gives.
pub fn plausible_exif_fov(focal_px: f64, width: usize, height: usize) -> Option<f64> {
    let fov = (2.0 * (width.max(height) as f64 / (2.0 * focal_px)).atan()).to_degrees();
    let (lo, hi) = EXIF_FOV_RANGE_DEG;
    (focal_px.is_finite() && fov > lo && fov < hi).then_some(fov)
}

/// The focal length of photo 0 from the photos' EXIF (`focals[i]`: photo i's focal length in
/// its own pixels and the tags that gave it; the median over those that have it, each scaled to
/// photo 0's longer side; `sizes` are the photos' `(width, height)`), or nothing known; and a
/// note for each photo whose EXIF gives a field of view no lens has (it is left out of the
/// median: one such photo must not stop the placement). The CLI and the Node build read the same
/// tags (`codec::exif_focal_px`).
pub fn exif_hint(
    names: &[String],
    sizes: &[(usize, usize)],
    focals: &[Option<(f64, String)>],
) -> (FovHint, Vec<String>) {
    let long = |i: usize| sizes[i].0.max(sizes[i].1) as f64;
    let mut notes = Vec::new();
    let mut known: Vec<(f64, &str)> = Vec::new();
    for (i, f) in focals.iter().enumerate().take(sizes.len()) {
        let Some((f, source)) = f else { continue };
        if plausible_exif_fov(*f, sizes[i].0, sizes[i].1).is_some() {
            known.push((f * long(0) / long(i), source.as_str()));
            continue;
        }
        let fov = (2.0 * (long(i) / (2.0 * f)).atan()).to_degrees();
        let name = names
            .get(i)
            .map_or_else(|| format!("photo {i}"), Clone::clone);
        notes.push(format!(
            "{name}: its {source} gives a focal length of {} px, a field of view of {}° across \
             the photo, which no lens has: that EXIF is ignored (the field of view is found from \
             the photos, or give --hfov)",
            num(*f),
            num(fov)
        ));
    }
    if known.is_empty() {
        return (FovHint::Unknown, notes);
    }
    known.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (focal_px, source) = known[known.len() / 2];
    let hint = FovHint::Exif {
        focal_px,
        source: source.to_string(),
    };
    (hint, notes)
}

/// The placement's hint (field of view across photo 0's longer side, `long0` pixels) and the
/// words saying where the field of view came from.
/// `lens`: the lens's projection, through which the field of view is meant.
fn auto_hints(
    hint: &FovHint,
    long0: f64,
    lens: Lens,
    circle: Option<ImageCircle>,
) -> (Hints, String) {
    let (hfov_deg, fov_source) = match hint {
        FovHint::Unknown => (None, FOV_FOUND.to_string()),
        FovHint::Exif { focal_px, source } => (
            Some(
                Intrinsics::new(*focal_px, 0.0, 0.0)
                    .with_lens(lens)
                    .hfov_deg(long0 as usize),
            ),
            source.clone(),
        ),
        FovHint::Given { hfov_deg } => (Some(*hfov_deg), "given".to_string()),
    };
    (
        Hints {
            hfov_deg,
            lens,
            circle,
        },
        fov_source,
    )
}

/// The core's error for a placement that failed, naming the photos.
fn placement_error(e: AutoError, names: &[String]) -> Error {
    match e {
        AutoError::Cancelled => Error::Cancelled,
        AutoError::NothingPlaced(u) => Error::NotPlaced(
            u.iter()
                .map(|x| format!("'{}': {}", names[x.index], x.reason))
                .collect::<Vec<_>>()
                .join("; "),
        ),
        other => Error::BadOption(other.to_string()),
    }
}

/// A rectilinear placement that placed nothing, tried again through each fisheye projection:
/// the error `e` with the lens that places the most photos (at least two; else `e`), and of
/// those the one whose matches fit best, named.
fn with_fisheye_advice(e: Error, photos: &[PhotoInput], hints: &Hints) -> Error {
    let tried = Lens::ALL[1..].iter().filter_map(|&lens| {
        let h = Hints {
            lens,
            ..hints.clone()
        };
        let p = auto::place_with(photos, &h, auto::Options::default(), &mut |_| true).ok()?;
        Some((
            lens,
            p.placed.iter().filter(|&&x| x).count(),
            p.report.rms_px,
        ))
    });
    // The most photos placed, then the matches' smallest RMS: the lens that fits best.
    let best = tried.max_by(|a, b| a.1.cmp(&b.1).then(b.2.total_cmp(&a.2)));
    match (e, best) {
        (Error::NotPlaced(why), Some((lens, n, _))) if n >= 2 => Error::NotPlaced(format!(
            "{why}. Through a fisheye lens they do: {n} of {} photos place with --lens {lens}, \
             so give --lens {lens} if the photos are from a fisheye",
            photos.len()
        )),
        (e, _) => e,
    }
}

/// Checks that there is a name per photo and at least two photos.
fn check_names(photos: usize, names: &[String]) -> Result<()> {
    if photos != names.len() {
        return Err(Error::InvalidCameras(format!(
            "{photos} photos but {} names",
            names.len()
        )));
    }
    if photos < 2 {
        return Err(Error::TooFewImages(photos));
    }
    Ok(())
}

/// Starting cameras for photos `lumas` (luminance, in `names` order, any order of capture, any
/// sizes) from the photos alone: placed by [`crate::init::auto`] (features, pairs, focal length,
/// rotations), photos that match no other left out with their reason, the pairs that overlap.
/// `on_progress` sees each step and cancels by returning `false`. `circle`: a circular
/// fisheye's image circle in the first photo's pixels (corners outside it are not matched; the
/// planes' surrounds should already be filled, [`crate::pipeline::fill_surrounds_with`]), kept
/// in the cameras.
pub fn cameras_from_photos(
    lumas: &[Plane],
    names: &[String],
    hint: &FovHint,
    lens: Lens,
    circle: Option<ImageCircle>,
    mut on_progress: impl FnMut(Progress) -> bool,
) -> Result<CameraSet> {
    check_names(lumas.len(), names)?;
    let photos: Vec<PhotoInput> = lumas.iter().map(PhotoInput::from).collect();
    let long0 = lumas[0].width.max(lumas[0].height) as f64;
    let (hints, fov_source) = auto_hints(hint, long0, lens, circle);
    #[cfg(not(target_arch = "wasm32"))]
    let t0 = std::time::Instant::now();
    let p = match auto::place_with(&photos, &hints, auto::Options::default(), &mut on_progress) {
        Ok(p) => p,
        Err(AutoError::NothingPlaced(u)) if lens.is_rectilinear() => {
            let e = placement_error(AutoError::NothingPlaced(u), names);
            return Err(with_fisheye_advice(e, &photos, &hints));
        }
        Err(e) => return Err(placement_error(e, names)),
    };
    #[cfg(not(target_arch = "wasm32"))]
    let wall_s = t0.elapsed().as_secs_f64();
    #[cfg(target_arch = "wasm32")]
    let wall_s = 0.0;
    let sizes: Vec<(usize, usize)> = lumas.iter().map(|l| (l.width, l.height)).collect();
    Ok(cameras_from_placement(
        &p, &sizes, names, fov_source, wall_s, circle,
    ))
}

/// [`cameras_from_photos`] step by step, owning the photos' planes, for a caller that returns
/// between steps (the page's worker shows each step's progress and cannot hold a borrow across
/// calls into the wasm module). Natively both run the same [`Placer`] steps, so they agree.
pub struct PhotoPlacer {
    /// Nothing once done.
    placer: Option<Placer<'static>>,
    names: Vec<String>,
    sizes: Vec<(usize, usize)>,
    fov_source: String,
    circle: Option<ImageCircle>,
}

/// What a [`PhotoPlacer::step`] produced.
pub enum PlaceStep {
    /// Working: where the placement is.
    Working(Progress),
    /// Done: the starting cameras (as [`cameras_from_photos`] returns them) and the planes back.
    Done(Box<CameraSet>, Vec<Plane>),
}

impl PhotoPlacer {
    /// Checks the photos and the hint and prepares the run.
    /// `lens`: the lens's projection ([`Lens::Rectilinear`] for ordinary lenses). A circular
    /// fisheye's image circle is found from the photos (their surrounds filled, in the planes
    /// handed back) and kept in the cameras.
    pub fn new(
        mut lumas: Vec<Plane>,
        names: Vec<String>,
        hint: &FovHint,
        lens: Lens,
    ) -> Result<Self> {
        check_names(lumas.len(), &names)?;
        let circle = find_set_circle(&lumas);
        if let Some(c) = &circle {
            fill_surrounds_with(&mut lumas, c);
        }
        let long0 = lumas[0].width.max(lumas[0].height) as f64;
        let (hints, fov_source) = auto_hints(hint, long0, lens, circle);
        let sizes = lumas.iter().map(|l| (l.width, l.height)).collect();
        let placer = Placer::owned(lumas, &hints, auto::Options::default())
            .map_err(|e| placement_error(e, &names))?;
        Ok(Self {
            placer: Some(placer),
            names,
            sizes,
            fov_source,
            circle,
        })
    }

    /// Progress of the next step.
    pub fn progress(&self) -> Progress {
        self.placer.as_ref().map_or(
            Progress {
                stage: auto::Stage::Placement,
                done: 1,
                total: 1,
            },
            Placer::progress,
        )
    }

    /// Does the next piece of work (see [`Placer::step`]). `wall_s`: the seconds placing took so
    /// far by the caller's clock (there is none in wasm), for the report. After `Done` the placer
    /// is spent: a further step is an error.
    pub fn step(&mut self, wall_s: f64) -> Result<PlaceStep> {
        let placer = self
            .placer
            .as_mut()
            .ok_or_else(|| placement_error(AutoError::Finished, &self.names))?;
        match placer.step().map_err(|e| placement_error(e, &self.names))? {
            Step::Working(p) => Ok(PlaceStep::Working(p)),
            Step::Done(p) => {
                let cams = cameras_from_placement(
                    &p,
                    &self.sizes,
                    &self.names,
                    self.fov_source.clone(),
                    wall_s,
                    self.circle,
                );
                let planes = self
                    .placer
                    .take()
                    .and_then(Placer::into_planes)
                    .unwrap_or_default();
                Ok(PlaceStep::Done(Box::new(cams), planes))
            }
        }
    }
}

/// The alignment options for cameras placed from the photos alone (as the CLI and the page
/// align them): a focal length per photo when the placement found a photo at another zoom,
/// unless the user chose how the focal length is refined (`focal_chosen`); the base photo is the
/// placement's root when the chosen base was left out.
pub fn options_for_placed(options: &mut AlignOptions, placed: &CameraSet, focal_chosen: bool) {
    if !focal_chosen && placed.images.iter().any(|e| e.focal.is_some()) {
        options.per_photo_focal = true;
    }
    let base_left_out = placed
        .images
        .get(options.base_image)
        .is_none_or(|e| !e.is_placed());
    if base_left_out {
        if let Some(p) = &placed.report.placement {
            options.base_image = p.root;
        }
    }
}

/// The starting cameras of a finished placement `p` of photos of `sizes`, named `names`.
fn cameras_from_placement(
    p: &auto::Placement,
    sizes: &[(usize, usize)],
    names: &[String],
    fov_source: String,
    wall_s: f64,
    circle: Option<ImageCircle>,
) -> CameraSet {
    let (w0, h0) = sizes[0];
    let mut k = Intrinsics::centred(p.focal, w0, h0);
    k.k1 = p.k1;
    k.lens = p.lens;
    k.circle = circle;
    let reasons: Vec<Option<&str>> = (0..sizes.len())
        .map(|i| {
            p.unplaced
                .iter()
                .find(|u| u.index == i)
                .map(|u| u.reason.as_str())
        })
        .collect();
    let images = sizes
        .iter()
        .enumerate()
        .map(|(i, &(w, h))| CameraEntry {
            focal: p.focal_per_photo[i],
            placement: match (p.placed[i], reasons[i]) {
                (true, _) => Placement::Placed,
                (false, why) => Placement::Unplaced(
                    why.unwrap_or("it matches none of the placed photos")
                        .to_string(),
                ),
            },
            ..CameraEntry::new(names[i].clone(), w, h, p.rotations[i])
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
    cams
}
