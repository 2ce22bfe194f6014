//! Automatic placement: the photos' rotations and the focal length from the photos alone, close
//! enough for the dense aligner to converge from them (issue #16).
//!
//! **Conventions** (the crate's, see `rotation` and `camera`): pixel `(u, v)` = (column, row), the
//! centre of column c is u = c; `ray_cam = K⁻¹ [u, v, 1]` with `K = [[f,0,cx],[0,f,cy],[0,0,1]]`
//! and the principal point at the centre `((W−1)/2, (H−1)/2)` of each photo (portrait and
//! landscape shots of one camera share f); the camera looks along +z, x right, y down;
//! `q = [w, x, y, z]` gives the WORLD → CAMERA rotation, `ray_cam_i = R_i ray_world`, so
//! `x_j ~ K_j R_j R_iᵀ K_i⁻¹ x_i`. The world frame is the camera frame of one photo (the
//! best-connected one, [`Report::root`]). Focal lengths are in full-resolution pixels.
//!
//! **Method** (a sparse bootstrap; each step's file says why it is done that way):
//! 1. [`plane`]: each photo reduced to a working copy (longer side ≤ [`Options::work_max_side`]),
//!    normalised to zero mean and unit deviation. [`features`]: FAST-9 corners ranked by Harris,
//!    spread over the photo, with an orientation; [`descriptor`]: steered 256-bit BRIEF.
//! 2. [`matching`]: every pair, mutual nearest neighbours with a ratio test (the order of the
//!    photos means nothing, so no pair is skipped); [`homography`] RANSAC tells the pairs that
//!    overlap ([`pairs::homography_pair`], Brown & Lowe's inlier test).
//! 3. [`focal`]: the shared focal length by a sweep of the rotation-fit error of all those pairs
//!    over the whole range (hfov 15°–150° without a hint); a photo at another zoom is found by the
//!    same test on its own pairs ([`pairs::focal_factor`]).
//! 4. [`pairs::rotation_pair`]: each pair's relative rotation by 2-point RANSAC at those focal
//!    lengths; [`graph`]: the largest connected group, first rotations along its maximum spanning
//!    tree; [`bundle`]: ray bundle adjustment of all rotations and f (Huber). Pairs whose matches
//!    the adjusted cameras do not explain are dropped and the group solved again; then the pairs
//!    are fitted once more at the adjusted focal length (a pair first rejected for a wrong f comes
//!    back) and adjusted again, last with a focal length per photo where one clearly differs.
//! 5. [`dense`]: photos still outside the largest group (a smooth scene has too few stable
//!    corners) are joined by pairs found from their pixels: a direct search of the rotation at
//!    the focal length found, trusted only where it lines up clearly, then verified with the
//!    feature pairs in the same bundle adjustment.
//! 6. [`overlap`]: the adjacency at the found cameras; photos outside the group are reported
//!    with a reason in plain words.
//!
//! The stage is a stepper ([`Placer::step`]): a page calls it repeatedly between frames and
//! shows [`Progress`]; [`place`] runs it to the end. No threads (rayon matches pairs in parallel
//! natively behind the `parallel` feature), no clock in wasm (times read 0), no panics: bad input
//! is an [`AutoError`].

pub(crate) mod bundle;
pub(crate) mod dense;
pub(crate) mod descriptor;
pub(crate) mod features;
pub(crate) mod focal;
pub(crate) mod geometry;
pub(crate) mod graph;
pub(crate) mod homography;
pub(crate) mod matching;
pub(crate) mod overlap;
pub(crate) mod pairs;
pub(crate) mod plane;
mod solve;
#[cfg(test)]
mod tests;

use std::fmt;

use crate::geometry::{ImageCircle, Lens};
use crate::imaging::image::Plane;
use descriptor::Pattern;
use features::DetectOptions;
use matching::MatchOptions;
use pairs::{HomPair, View};

/// One photo: its luminance (0..1, row-major, `width × height`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PhotoInput<'a> {
    pub width: usize,
    pub height: usize,
    pub luma: &'a [f32],
}

impl<'a> From<&'a Plane> for PhotoInput<'a> {
    fn from(p: &'a Plane) -> Self {
        Self {
            width: p.width,
            height: p.height,
            luma: &p.data,
        }
    }
}

/// What the user may know. Everything is optional.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Hints {
    /// Field of view across the longer side, degrees (from EXIF). The search then stays within
    /// ±20 % of it, so a wrong EXIF value (a crop) is still corrected.
    pub hfov_deg: Option<f64>,
    /// The lens's projection (rectilinear unless told): the field of view is through it, and a
    /// fisheye's pairs are found by rotations of rays instead of homographies.
    pub lens: Lens,
    /// A circular fisheye's image circle, in the first photo's pixels (each other photo's at the
    /// same offset from its own centre): corners outside its texture disc are not matched.
    pub circle: Option<ImageCircle>,
}

/// How the shared focal length is first estimated (the report compares both).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum FocalMethod {
    /// Sweep of the rotation-fit error over the range (default).
    #[default]
    Sweep,
    /// Median of OpenCV's `focalsFromHomography` over the pairs.
    Homographies,
}

/// Tuning (defaults measured on the bench sets; see REPORT.md).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Options {
    /// Longer side of the working copies (pixels).
    pub work_max_side: usize,
    pub detect: DetectOptions,
    pub matching: MatchOptions,
    /// RANSAC threshold, working pixels.
    pub tau_px: f64,
    /// Fewest inliers of an accepted pair.
    pub min_inliers: usize,
    pub focal_method: FocalMethod,
    /// Smallest relative difference reported as a photo's own focal length.
    pub per_photo_focal_min: f64,
    /// Estimate the lens's radial distortion with f (from two overlapping pairs on).
    pub lens: bool,
    /// Screening consensus (homography inliers) that makes a pair a candidate for full matching
    /// by itself.
    pub min_screen_matches: usize,
    /// Search the pairs of photos the features left out of the largest group by their pixels
    /// ([`dense`]).
    pub dense: bool,
}

impl Default for Options {
    fn default() -> Self {
        Self {
            work_max_side: 800,
            detect: DetectOptions::default(),
            matching: MatchOptions::default(),
            tau_px: 3.0,
            min_inliers: 12,
            focal_method: FocalMethod::Sweep,
            per_photo_focal_min: 0.02,
            min_screen_matches: 8,
            lens: true,
            dense: true,
        }
    }
}

/// A photo that could not be placed, and why.
#[derive(Clone, Debug, PartialEq)]
pub struct Unplaced {
    pub index: usize,
    pub reason: String,
}

/// Wall seconds per stage (0 in wasm).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StageTimes {
    pub features: f64,
    pub screening: f64,
    pub matching: f64,
    pub focal: f64,
    pub placement: f64,
}

impl StageTimes {
    pub fn total(&self) -> f64 {
        self.features + self.screening + self.matching + self.focal + self.placement
    }
}

/// Figures of a run.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Report {
    /// Corners per photo.
    pub corners: Vec<usize>,
    /// Fraction of each photo with detail.
    pub texture: Vec<f64>,
    /// Pairs matched in full (after the screening of all pairs), of which guided by the
    /// screening placement; photos the screening placed.
    pub pairs_full: usize,
    pub pairs_guided: usize,
    pub screen_placed: usize,
    /// Pairs with a homography / with an accepted rotation / kept after verification.
    pub pairs_homography: usize,
    pub pairs_rotation: usize,
    pub pairs_kept: usize,
    /// Focal length of the sweep and of the homographies (before the bundle adjustment).
    pub focal_sweep: Option<f64>,
    pub focal_homographies: Option<f64>,
    /// Focal length the pairs were fitted at first.
    pub focal_initial: f64,
    /// RMS of the inlier residuals after the last bundle adjustment (full-resolution pixels).
    pub rms_px: f64,
    /// Inlier matches in the last bundle adjustment.
    pub matches: usize,
    /// The photo whose camera frame is the world frame.
    pub root: usize,
    /// Every pair with a homography: `(a, b, matches, homography inliers, rotation inliers of
    /// the last fit (0: rejected), kept in the solution)`.
    pub pairs: Vec<(usize, usize, usize, usize, usize, bool)>,
    pub times: StageTimes,
}

/// The result.
#[derive(Clone, Debug, PartialEq)]
pub struct Placement {
    /// Per photo, world → camera `[w, x, y, z]` (identity when not placed).
    pub rotations: Vec<[f64; 4]>,
    pub placed: Vec<bool>,
    /// Shared focal length (full-resolution pixels).
    pub focal: f64,
    /// A photo's own focal length where it clearly differs from the shared one.
    pub focal_per_photo: Vec<Option<f64>>,
    /// Radial distortion as the crate's `k1` (`x_d = x_u (1 + k1 r_u²)`, f-normalised), fitted
    /// to the lens term κ the bundle adjustment found (a start for the dense aligner's own).
    pub k1: f64,
    /// The lens term itself (see `geometry::ray_k`).
    pub kappa: f64,
    /// The lens's projection (the hint's).
    pub lens: Lens,
    /// Overlapping pairs `[i, j]`, `i < j`, of placed photos.
    pub adjacency: Vec<[usize; 2]>,
    pub unplaced: Vec<Unplaced>,
    pub report: Report,
}

/// Why the stage could not run or place anything.
#[derive(Clone, Debug, PartialEq)]
pub enum AutoError {
    /// Fewer than two photos.
    TooFewPhotos(usize),
    /// A photo's buffer does not match its size, or the size is zero.
    BadPhoto { index: usize, reason: String },
    /// The hint is out of range.
    BadHint(String),
    /// No two photos could be placed together; each photo's reason.
    NothingPlaced(Vec<Unplaced>),
    /// The progress callback asked to stop.
    Cancelled,
    /// [`Placer::step`] called after the end.
    Finished,
}

impl fmt::Display for AutoError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            AutoError::TooFewPhotos(n) => {
                write!(f, "{n} photo(s) given; placing needs at least two")
            }
            AutoError::BadPhoto { index, reason } => write!(f, "photo {index}: {reason}"),
            AutoError::BadHint(s) => write!(f, "{s}"),
            AutoError::NothingPlaced(u) => {
                write!(f, "no two photos could be placed together:")?;
                for x in u {
                    write!(f, " photo {}: {};", x.index, x.reason)?;
                }
                Ok(())
            }
            AutoError::Cancelled => write!(f, "placement cancelled"),
            AutoError::Finished => write!(f, "placement already finished"),
        }
    }
}

impl std::error::Error for AutoError {}

/// Stages, in order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stage {
    /// Corners and descriptors, one photo a step.
    Features,
    /// Every pair on the screening corners, one photo a step (the last step also places the
    /// photos roughly from them, to choose the pairs matched in full).
    Screening,
    /// The chosen pairs on all corners, one photo a step.
    Matching,
    /// Focal length, rotations, verification: one step.
    Placement,
}

/// Where a run is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Progress {
    pub stage: Stage,
    pub done: usize,
    pub total: usize,
}

/// What a step produced.
#[derive(Clone, Debug, PartialEq)]
pub enum Step {
    Working(Progress),
    Done(Box<Placement>),
}

/// Wall clock (none in wasm32-unknown-unknown, where `Instant::now` panics).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Clock {
    #[cfg(not(target_arch = "wasm32"))]
    t: std::time::Instant,
}

impl Clock {
    pub(crate) fn start() -> Self {
        Self {
            #[cfg(not(target_arch = "wasm32"))]
            t: std::time::Instant::now(),
        }
    }

    pub(crate) fn seconds(&self) -> f64 {
        #[cfg(not(target_arch = "wasm32"))]
        {
            self.t.elapsed().as_secs_f64()
        }
        #[cfg(target_arch = "wasm32")]
        {
            0.0
        }
    }
}

/// The photos a [`Placer`] reads: borrowed from the caller ([`place`], the CLI), or owned, for a
/// caller that keeps the placer between calls (the page's worker steps it between frames, and a
/// borrow cannot outlive one call into the wasm module).
enum Photos<'a> {
    Borrowed(&'a [PhotoInput<'a>]),
    Owned(Vec<Plane>),
}

impl Photos<'_> {
    fn len(&self) -> usize {
        match self {
            Photos::Borrowed(p) => p.len(),
            Photos::Owned(p) => p.len(),
        }
    }

    fn get(&self, i: usize) -> PhotoInput<'_> {
        match self {
            Photos::Borrowed(p) => p[i],
            Photos::Owned(p) => PhotoInput::from(&p[i]),
        }
    }

    /// Longer side of photo i.
    fn long_side(&self, i: usize) -> usize {
        let p = self.get(i);
        p.width.max(p.height)
    }
}

/// The stepper. One [`Placer::step`] does one photo's features, one photo's matches against all
/// later photos, or the whole placement (tens of milliseconds each at 640×480).
pub struct Placer<'a> {
    photos: Photos<'a>,
    hints: Hints,
    opt: Options,
    pattern: Pattern,
    views: Vec<View>,
    /// Per photo: too small to describe.
    too_small: Vec<bool>,
    /// Per photo: the most matches with any other photo, and which.
    best_matches: Vec<(usize, usize)>,
    /// Screening: restricted views, `(i, j, matches, consensus)` of every pair, homography pairs.
    screen_views: Vec<View>,
    screen_counts: Vec<(usize, usize, usize, usize)>,
    screen_hom: Vec<HomPair>,
    /// Per photo i, the later photos matched in full.
    cand: Vec<Vec<(usize, solve::Plan)>>,
    pairs_full: usize,
    pairs_guided: usize,
    screen_placed: usize,
    hom: Vec<HomPair>,
    next: usize,
    stage: Stage,
    times: StageTimes,
    finished: bool,
}

impl<'a> Placer<'a> {
    /// Checks the input (sizes, hint) and prepares a run with default [`Options`].
    pub fn new(photos: &'a [PhotoInput<'a>], hints: &Hints) -> Result<Self, AutoError> {
        Self::with_options(photos, hints, Options::default())
    }

    /// As [`Placer::new`] with tuning.
    pub fn with_options(
        photos: &'a [PhotoInput<'a>],
        hints: &Hints,
        opt: Options,
    ) -> Result<Self, AutoError> {
        check(photos, hints, &opt)?;
        Ok(Self::prepared(Photos::Borrowed(photos), hints, opt))
    }

    /// As [`Placer::with_options`], owning the photos' luminance planes (0..1), which
    /// [`Placer::into_planes`] gives back.
    pub fn owned(
        planes: Vec<Plane>,
        hints: &Hints,
        opt: Options,
    ) -> Result<Placer<'static>, AutoError> {
        let inputs: Vec<PhotoInput> = planes.iter().map(PhotoInput::from).collect();
        check(&inputs, hints, &opt)?;
        drop(inputs);
        Ok(Placer::prepared(Photos::Owned(planes), hints, opt))
    }

    /// The planes an owning placer ([`Placer::owned`]) was given; nothing when it borrows them.
    pub fn into_planes(self) -> Option<Vec<Plane>> {
        match self.photos {
            Photos::Owned(p) => Some(p),
            Photos::Borrowed(_) => None,
        }
    }

    /// A run over checked photos.
    fn prepared(photos: Photos<'a>, hints: &Hints, opt: Options) -> Self {
        let n = photos.len();
        Self {
            photos,
            hints: hints.clone(),
            opt,
            pattern: Pattern::new(),
            views: Vec::with_capacity(n),
            too_small: vec![false; n],
            best_matches: vec![(0, usize::MAX); n],
            screen_views: Vec::new(),
            screen_counts: Vec::new(),
            screen_hom: Vec::new(),
            cand: Vec::new(),
            pairs_full: 0,
            pairs_guided: 0,
            screen_placed: 0,
            hom: Vec::new(),
            next: 0,
            stage: Stage::Features,
            times: StageTimes::default(),
            finished: false,
        }
    }

    /// Total steps of the current stage.
    fn total(&self) -> usize {
        match self.stage {
            Stage::Features | Stage::Screening | Stage::Matching => self.photos.len(),
            Stage::Placement => 1,
        }
    }

    /// Does the next piece of work.
    pub fn step(&mut self) -> Result<Step, AutoError> {
        if self.finished {
            return Err(AutoError::Finished);
        }
        let clock = Clock::start();
        match self.stage {
            Stage::Features => {
                let i = self.next;
                let (view, small) = solve::describe_photo(
                    &self.photos.get(i),
                    self.work_scale(i),
                    &self.opt,
                    &self.pattern,
                );
                let mut view = view;
                if let Some(c) = self.hints.circle {
                    let p0 = self.photos.get(0);
                    let (w0, h0) = (p0.width as f64, p0.height as f64);
                    // Centred pixels of this photo (the view's); a corner's descriptor patch
                    // within the disc too (8 working pixels in).
                    let at = ImageCircle {
                        cx: c.cx - (w0 - 1.0) / 2.0,
                        cy: c.cy - (h0 - 1.0) / 2.0,
                        ..c
                    };
                    view.keep_inside(&at, 8.0 / view.sx.min(view.sy));
                }
                view.lens = self.hints.lens;
                if !view.lens.is_rectilinear() {
                    view.f_trials = self.focal_trials();
                }
                self.views.push(view);
                self.too_small[i] = small;
                self.next += 1;
                self.times.features += clock.seconds();
                let p = Progress {
                    stage: Stage::Features,
                    done: self.next,
                    total: self.photos.len(),
                };
                if self.next == self.photos.len() {
                    self.stage = Stage::Screening;
                    self.next = 0;
                    self.screen_views = self.views.iter().map(|v| v.screen()).collect();
                }
                Ok(Step::Working(p))
            }
            Stage::Screening => {
                let i = self.next;
                let js: Vec<(usize, solve::Plan)> = (i + 1..self.photos.len())
                    .map(|j| (j, solve::Plan::Full))
                    .collect();
                let found =
                    solve::match_against(i, &js, &self.screen_views, &self.opt, self.norm());
                for (j, count, inl, hp) in found {
                    self.screen_counts.push((i, j, count, inl));
                    if let Some(hp) = hp {
                        self.screen_hom.push(hp);
                    }
                }
                self.next += 1;
                let p = Progress {
                    stage: Stage::Screening,
                    done: self.next,
                    total: self.photos.len(),
                };
                if self.next == self.photos.len() {
                    // A rough placement from the screening pairs chooses the pairs to match in
                    // full (see `solve::candidates`).
                    let mut t = StageTimes::default();
                    let ctx = solve::Context {
                        views: &self.screen_views,
                        hom: &self.screen_hom,
                        too_small: &self.too_small,
                        best_matches: &self.best_matches,
                        opt: &self.opt,
                        f_range: self.focal_range(),
                        norm: self.norm(),
                        quick: true,
                        photos: &[],
                    };
                    let first = solve::place_all(&ctx, &mut t).ok();
                    self.cand = solve::candidates(
                        &self.views,
                        &self.screen_counts,
                        first.as_ref(),
                        self.opt.min_screen_matches,
                    );
                    self.pairs_full = self.cand.iter().map(|c| c.len()).sum();
                    self.pairs_guided = self
                        .cand
                        .iter()
                        .flatten()
                        .filter(|c| matches!(c.1, solve::Plan::Guided(_)))
                        .count();
                    self.screen_placed = first
                        .as_ref()
                        .map_or(0, |p| p.placed.iter().filter(|&&x| x).count());
                    self.stage = Stage::Matching;
                    self.next = 0;
                }
                self.times.screening += clock.seconds();
                Ok(Step::Working(p))
            }
            Stage::Matching => {
                let i = self.next;
                let js = std::mem::take(&mut self.cand[i]);
                let found = solve::match_against(i, &js, &self.views, &self.opt, self.norm());
                for (j, count, _, hp) in found {
                    for (x, y) in [(i, j), (j, i)] {
                        if count > self.best_matches[x].0 {
                            self.best_matches[x] = (count, y);
                        }
                    }
                    if let Some(hp) = hp {
                        self.hom.push(hp);
                    }
                }
                self.next += 1;
                self.times.matching += clock.seconds();
                let p = Progress {
                    stage: Stage::Matching,
                    done: self.next,
                    total: self.photos.len(),
                };
                if self.next == self.photos.len() {
                    self.stage = Stage::Placement;
                    self.next = 0;
                }
                Ok(Step::Working(p))
            }
            Stage::Placement => {
                self.finished = true;
                let photos: Vec<PhotoInput> =
                    (0..self.photos.len()).map(|i| self.photos.get(i)).collect();
                let ctx = solve::Context {
                    views: &self.views,
                    hom: &self.hom,
                    too_small: &self.too_small,
                    best_matches: &self.best_matches,
                    opt: &self.opt,
                    f_range: self.focal_range(),
                    norm: self.norm(),
                    quick: false,
                    photos: &photos,
                };
                let mut placement = solve::place_all(&ctx, &mut self.times)?;
                placement.report.times = self.times;
                placement.report.pairs_full = self.pairs_full;
                placement.report.pairs_guided = self.pairs_guided;
                placement.report.screen_placed = self.screen_placed;
                Ok(Step::Done(Box::new(placement)))
            }
        }
    }

    /// Progress of the next step.
    pub fn progress(&self) -> Progress {
        Progress {
            stage: self.stage,
            done: self.next,
            total: self.total(),
        }
    }

    /// The camera's longer side: the median over the photos (a stranger of another size does not
    /// change it).
    fn long_side(&self) -> f64 {
        let mut l: Vec<usize> = (0..self.photos.len())
            .map(|i| self.photos.long_side(i))
            .collect();
        l.sort_unstable();
        l[l.len() / 2] as f64
    }

    /// Working scale of photo i: one factor for the set, so that corners have the same pixel
    /// noise everywhere; a photo much larger than the rest gets its own.
    fn work_scale(&self, i: usize) -> f64 {
        let m = self.opt.work_max_side as f64;
        let s = (m / self.long_side()).min(1.0);
        let l = self.photos.long_side(i) as f64;
        if l * s > 1.5 * m {
            m / l
        } else {
            s
        }
    }

    /// Normalisation of centred coordinates for the homographies.
    fn norm(&self) -> f64 {
        self.long_side() / 2.0
    }

    /// Focal range searched (full-resolution pixels).
    fn focal_range(&self) -> (f64, f64) {
        let l = self.long_side();
        let lens = self.hints.lens;
        if !lens.is_rectilinear() {
            let f_of = |h: f64| l / (2.0 * lens.radius(h.to_radians() / 2.0));
            // A fisheye: 90° across the longer side to twice its reach (less a margin).
            let widest = (2.0 * lens.max_theta().to_degrees() - 20.0).min(300.0);
            return match self.hints.hfov_deg {
                Some(h) => (f_of(h) / 1.2, f_of(h) * 1.2),
                None => (f_of(widest), f_of(90.0)),
            };
        }
        let f_of = |h: f64| l / (2.0 * (h.to_radians() / 2.0).tan());
        let (narrow, wide) = FOV_SEARCHED_DEG;
        match self.hints.hfov_deg {
            Some(h) => (f_of(h) / 1.2, f_of(h) * 1.2),
            None => (f_of(wide), f_of(narrow)),
        }
    }

    /// A fisheye's overlap-test focal lengths ([`pairs::View::f_trials`]): the focal range in
    /// steps of 4 %, whose rays are within 2 % of the truth's.
    fn focal_trials(&self) -> Vec<f64> {
        let (lo, hi) = self.focal_range();
        let n = ((hi / lo).ln() / 1.04f64.ln()).ceil().max(1.0) as usize;
        (0..=n)
            .map(|k| lo * (hi / lo).powf(k as f64 / n as f64))
            .collect()
    }
}

/// The fields of view (degrees across the longer side, narrowest and widest) searched without a
/// hint.
pub const FOV_SEARCHED_DEG: (f64, f64) = (15.0, 150.0);

/// Checks the photos (sizes, buffers), the hint and the working size before a run.
fn check(photos: &[PhotoInput], hints: &Hints, opt: &Options) -> Result<(), AutoError> {
    if photos.len() < 2 {
        return Err(AutoError::TooFewPhotos(photos.len()));
    }
    for (i, p) in photos.iter().enumerate() {
        if p.width == 0 || p.height == 0 {
            return Err(AutoError::BadPhoto {
                index: i,
                reason: format!("size {}×{} is empty", p.width, p.height),
            });
        }
        if p.width.checked_mul(p.height) != Some(p.luma.len()) {
            return Err(AutoError::BadPhoto {
                index: i,
                reason: format!(
                    "{} luminance values for a {}×{} photo (expected {})",
                    p.luma.len(),
                    p.width,
                    p.height,
                    p.width.saturating_mul(p.height)
                ),
            });
        }
    }
    if let Some(h) = hints.hfov_deg.filter(|_| hints.lens.is_rectilinear()) {
        if !(h.is_finite() && h > 1.0 && h < 170.0) {
            return Err(AutoError::BadHint(format!(
                "field of view hint {h}° must be between 1° and 170°"
            )));
        }
    }
    if let Some(h) = hints.hfov_deg.filter(|_| !hints.lens.is_rectilinear()) {
        let top = (2.0 * hints.lens.max_theta().to_degrees() - 20.0).min(300.0);
        if !(h.is_finite() && h > 1.0 && h < top) {
            return Err(AutoError::BadHint(format!(
                "field of view hint {h}° must be between 1° and {top}° for a {} lens",
                hints.lens
            )));
        }
    }
    if opt.work_max_side < 64 {
        return Err(AutoError::BadHint(format!(
            "working size {} is too small (at least 64 pixels)",
            opt.work_max_side
        )));
    }
    Ok(())
}

/// Places the photos (runs a [`Placer`] to the end).
pub fn place(photos: &[PhotoInput], hints: &Hints) -> Result<Placement, AutoError> {
    place_with(photos, hints, Options::default(), |_| true)
}

/// [`place`] with tuning and a progress callback; returning `false` from it stops the run (the
/// result is then [`AutoError::Cancelled`]).
pub fn place_with(
    photos: &[PhotoInput],
    hints: &Hints,
    opt: Options,
    mut progress: impl FnMut(Progress) -> bool,
) -> Result<Placement, AutoError> {
    let mut p = Placer::with_options(photos, hints, opt)?;
    loop {
        match p.step()? {
            Step::Working(pr) => {
                if !progress(pr) {
                    return Err(AutoError::Cancelled);
                }
            }
            Step::Done(pl) => return Ok(*pl),
        }
    }
}
