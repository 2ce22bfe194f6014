//! The alignment schedule: coarse-to-fine Levenberg–Marquardt over all rotations and the shared
//! intrinsics, one resumable iteration at a time (so a page can show progress and cancel).

use glam::{DMat3, DVec3};
use serde::Serialize;
use serde_json::Value;

use crate::cameras::CameraSet;
use crate::correlation::solver::{Focals, Layout, NormalEquations};
use crate::correlation::{
    accumulate_pair_between, residuals_direction_between, DirectionSums, PairSystem, TermOptions,
};
use crate::error::{Error, Result};
use crate::geometry::camera::{Intrinsics, RadialTerms};
use crate::geometry::rotation::{mat_to_quat, quat_to_mat, retract, Quat};
use crate::graph::adjacency::{
    check_connected, from_view_overlap_sized, overlap_fraction_sized, validate_pairs,
};
use crate::imaging::filter::band_pass;
use crate::imaging::image::Plane;
use crate::imaging::pyramid::{resolve_levels, scale_field, BandPass, Pyramid, ScaleField};
use crate::init::coarse::{coarse_align, revisit, CoarseOptions, CoarseReport};
use crate::photometric::{
    estimate, inv_half_diag2, vignetting_map, PhotometricModel, PhotometricOptions, WorkingImage,
};

/// How the shared intrinsics are refined.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum IntrinsicsMode {
    /// Keep f, cx, cy as given.
    Fixed,
    /// The seed's schedule: a rotation step, then an intrinsics step with rotations held.
    Alternate,
    /// One LM step over rotations and intrinsics together.
    Joint,
}

impl std::str::FromStr for IntrinsicsMode {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "fixed" => Ok(Self::Fixed),
            "alternate" => Ok(Self::Alternate),
            "joint" => Ok(Self::Joint),
            _ => Err(Error::BadOption(format!(
                "intrinsics mode '{s}': use fixed, alternate or joint"
            ))),
        }
    }
}

/// Alignment settings. Defaults suit 2° / 5 % initial errors on 320–2048 px photos.
#[derive(Clone, Debug, PartialEq)]
pub struct AlignOptions {
    /// Pyramid levels (None: automatic, coarsest side ≥ `min_level_side`).
    pub levels: Option<usize>,
    pub min_level_side: usize,
    /// Finest level optimised (0 = full resolution).
    pub finest_level: usize,
    /// Maximum LM iterations per level.
    pub max_iterations: usize,
    /// Relative decrease of the normalised objective below which a level has converged
    /// (the finest level uses a tenth of it).
    pub tolerance: f64,
    pub band_pass: BandPass,
    pub intrinsics: IntrinsicsMode,
    pub refine_focal: bool,
    /// Off by default: a single row or a few photos barely constrain the principal point (it trades
    /// against a common tilt), and on real sets refining it let it drift by 30–430 px while making
    /// the overlaps agree worse (`docs/real-photos.md`); on the 3-row synthetic sets it changes the
    /// rotations by < 0.001°.
    pub refine_principal_point: bool,
    /// Sampling stride on the finest level (1 = every pixel).
    pub stride: usize,
    /// The image whose rotation defines the world frame.
    pub base_image: usize,
    /// Initial Marquardt damping μ.
    pub initial_damping: f64,
    /// Border pixels (per level) left out of the objective, see [`TermOptions::margin`].
    pub margin: usize,
    /// A level has converged only once the largest rotation step moves pixels by less than this
    /// (in pixels of that level).
    pub step_tolerance_px: f64,
    /// Trust radius: no step turns a photo by more than this many degrees, or the search range
    /// when that is larger (more damping instead, see `Aligner::solve_within_trust_radius`;
    /// 0 = no limit).
    pub max_step_deg: f64,
    /// Relative half-range of the coarse focal-length sweep (0 = off; see `Aligner::sweep_focal`).
    /// Off by default: on a 360° ring it widens the focal basin from ~5 % to 20 %, but on sets
    /// with sky-only views the coarse objective can prefer a wrong focal length.
    pub focal_sweep: f64,
    /// Estimate per-image gains (and `vignetting`) from the overlaps and compare compensated
    /// luminance ([`crate::photometric`]): once from the initial cameras, again before the two
    /// finest levels.
    pub photometric: bool,
    /// Also estimate the shared radial vignetting (only with 4 photos or more: with fewer, the few
    /// overlaps cannot tell vignetting from exposure and tone-curve differences).
    pub vignetting: bool,
    /// Huber threshold as a multiple of the residual's robust σ (1.4826 × median |e|, measured at
    /// the start of each level), so moving water, clouds and people stop pulling the rotations;
    /// 0 = plain least squares.
    pub huber: f64,
    /// Radial distortion coefficients refined with the other intrinsics (model in
    /// [`crate::geometry::camera`]; only when `intrinsics` is not `Fixed`). Default k1, because real lenses
    /// distort and ignoring it is costly: on Jordan Pond (28 × 640×480, 60°) shot through
    /// k1 = −0.05, refining k1 from 0 gives 0.0014° RMS and k1 = −0.04999, leaving it out 0.19° and
    /// −1.1 % focal. k2 is off: it adds nothing there (k2 ≈ 7e-6, same RMS) and on pinhole data it
    /// drifts the focal (+0.002 %). The price on pinhole data is time (the distorted kernel costs
    /// ~2× per term and level 0 takes 2 more iterations: 3.3 s → 7.2 s on one thread) and 0.0033° →
    /// 0.0036° RMS; `RadialTerms::None` is the pinhole path exactly as before.
    pub refine_distortion: RadialTerms,
    /// Largest initial rotation error per photo the coarse pairwise search covers, degrees
    /// (0 = no search; see [`crate::init::coarse`]). Off by default: it keeps the 2° / 5 % Jordan Pond
    /// accuracy but costs seconds there, and from 10° / ±25 % it converges on 3 of 10 Jordan
    /// Pond seeds (see README, Basin).
    pub search_range_deg: f64,
    /// Relative uncertainty of the focal length the coarse stage searches, `f/(1+r) … f(1+r)`
    /// (0 = trust f).
    pub fov_uncertainty: f64,
    /// A focal length per photo, `f_i = z_i f` (the base photo's z = 1), refined on the two finest
    /// levels with the rotations: for a zoom lens that moved, or focus breathing, between shots.
    /// Off by default: one camera has one focal length, and each z is one more way for a photo to
    /// fit noise. Needs the intrinsics refined and the principal point fixed.
    pub per_photo_focal: bool,
}

impl Default for AlignOptions {
    fn default() -> Self {
        Self {
            levels: None,
            min_level_side: 24,
            finest_level: 0,
            max_iterations: 30,
            tolerance: 1e-5,
            band_pass: BandPass::default(),
            intrinsics: IntrinsicsMode::Joint,
            refine_focal: true,
            refine_principal_point: false,
            stride: 1,
            base_image: 0,
            initial_damping: 1e-4,
            margin: 0,
            step_tolerance_px: 0.01,
            max_step_deg: 3.0,
            focal_sweep: 0.0,
            photometric: true,
            vignetting: true,
            huber: 1.345,
            refine_distortion: RadialTerms::K1,
            search_range_deg: 0.0,
            fov_uncertainty: 0.35,
            per_photo_focal: false,
        }
    }
}

/// What one iteration did.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Progress {
    /// Pyramid level (0 = full resolution) and the number of levels.
    pub level: usize,
    pub levels: usize,
    /// Iteration within the level, and over the whole run.
    pub iteration: usize,
    pub total_iterations: usize,
    /// Mean squared residual per term after the iteration.
    pub objective: f64,
    /// Largest rotation change of any image in this iteration, degrees.
    pub step_deg: f64,
    /// Focal length after the iteration.
    pub focal: f64,
    /// Damping μ in use.
    pub damping: f64,
    /// Whether the step was accepted.
    pub accepted: bool,
    /// Terms evaluated so far.
    pub terms: u64,
    /// True once the finest level has converged.
    pub done: bool,
    /// 1, or 2 in the second coarse-to-fine pass after a coarse search (or the pass that frees
    /// the per-photo focal lengths after one).
    pub pass: u8,
}

/// Per-image statistics at the end.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ImageStats {
    pub name: String,
    /// RMS of the band-passed residual over the image's overlaps.
    pub residual_rms: f64,
    /// Number of terms (both directions) involving the image.
    pub overlap_terms: u64,
    /// Little information constrains its rotation (textureless overlap).
    pub weakly_constrained: bool,
    /// Its rotation was held at the initial value (flat image, or the base image).
    pub held_fixed: bool,
    /// False when the image could not be placed (no texture, or it matches no neighbour): it
    /// keeps its initial rotation, its pairs are left out, and renders skip it.
    pub placed: bool,
    /// Why it could not be placed.
    pub unplaced_reason: Option<String>,
}

struct Evaluation {
    pairs: Vec<PairSystem>,
    sse: f64,
    count: u64,
}

impl Evaluation {
    fn objective(&self) -> f64 {
        if self.count == 0 {
            f64::INFINITY
        } else {
            self.sse / self.count as f64
        }
    }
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

/// Checks images against cameras (count, one size, base image, options) and the pair graph
/// (valid indices, connected, every declared pair overlapping). Every failure is a plain-words
/// [`Error`].
pub fn check_input(
    lumas: &[Plane],
    cams: &CameraSet,
    base_image: usize,
    max_iterations: usize,
    stride: usize,
) -> Result<CheckedInput> {
    check_input_with(lumas, cams, base_image, max_iterations, stride, 0.0)
}

/// [`check_input`] where a declared pair need only come within `slack` radians of overlapping at
/// its initial rotations (the coarse search starts from errors where it may not overlap yet).
pub fn check_input_with(
    lumas: &[Plane],
    cams: &CameraSet,
    base_image: usize,
    max_iterations: usize,
    stride: usize,
    slack: f64,
) -> Result<CheckedInput> {
    let mut cams = cams.clone();
    cams.validate()?;
    let n = lumas.len();
    if n < 2 {
        return Err(Error::TooFewImages(n));
    }
    if cams.images.len() != n {
        return Err(Error::InvalidCameras(format!(
            "{n} images were given but the cameras list {}; give one camera per image",
            cams.images.len()
        )));
    }
    // Photos may differ in size (portrait and landscape shots of one camera): each entry must
    // match its own image.
    let (w, h) = (lumas[0].width, lumas[0].height);
    for (p, e) in lumas.iter().zip(&cams.images) {
        if (e.width, e.height) != (p.width, p.height) {
            return Err(Error::InvalidCameras(format!(
                "cameras say '{}' is {}×{} but the image is {}×{}",
                e.name, e.width, e.height, p.width, p.height
            )));
        }
    }
    if base_image >= n {
        return Err(Error::BadOption(format!(
            "base image {} does not exist (there are {n})",
            base_image
        )));
    }
    if max_iterations == 0 || stride == 0 {
        return Err(Error::BadOption(
            "iterations and stride must be at least 1".into(),
        ));
    }
    let k = cams.intrinsics;
    let q = cams.rotations();
    let names = cams.names();
    let sizes = cams.sizes();
    let pairs = match &cams.adjacency {
        Some(p) => validate_pairs(p, n)?,
        None => from_view_overlap_sized(&q, &k, &sizes, 0.1),
    };
    check_connected(&pairs, &names)?;
    // Optical axes further apart than the view's diagonal (plus the slack) cannot overlap.
    let diagonal = 2.0 * ((w as f64).hypot(h as f64) / (2.0 * k.f)).atan();
    for &[a, b] in &pairs {
        let apart = crate::geometry::rotation::angle_of(
            crate::geometry::rotation::quat_to_mat(q[b])
                * crate::geometry::rotation::quat_to_mat(q[a]).transpose(),
        );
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

/// The other replicas of a split alignment (see [`Aligner::set_split`]).
pub trait Exchange {
    /// Sends this replica's pair systems (flattened, see [`DirectionSums::to_flat`]) and returns
    /// every replica's, in replica order (this one's included). Blocks until all have sent.
    fn exchange(&mut self, mine: Vec<f64>) -> Result<Vec<Vec<f64>>>;
}

/// This replica's share of the pair evaluations: `index` of `count`.
struct Split {
    index: usize,
    count: usize,
    exchange: Box<dyn Exchange>,
}

/// A resumable alignment. Call [`Aligner::step`] until it reports `done`, or [`Aligner::run`].
pub struct Aligner {
    names: Vec<String>,
    pyramids: Vec<Pyramid>,
    pairs: Vec<[usize; 2]>,
    q: Vec<Quat>,
    k: Intrinsics,
    free: Vec<bool>,
    opts: AlignOptions,
    levels: usize,
    /// Index into the schedule (0 = coarsest level).
    stage: usize,
    iter_in_level: usize,
    total_iters: usize,
    mu_rot: f64,
    mu_int: f64,
    eval: Option<Evaluation>,
    swept: bool,
    coarse: Option<CoarseReport>,
    terms: u64,
    done: bool,
    template: CameraSet,
    photo: PhotometricModel,
    /// Reduced luminance the photometric model is estimated from.
    working: Vec<WorkingImage>,
    /// Whether the two finest levels have been prepared (photometric model re-estimated at the
    /// refined cameras, negligible distortion frozen).
    fine_prepared: bool,
    /// Huber δ of the current level (∞: least squares).
    huber_delta: f32,
    /// `(width, height)` of every photo (full resolution).
    sizes: Vec<(usize, usize)>,
    /// The distortion terms refined now: `opts.refine_distortion` until the two finest levels,
    /// where a lens found distortion-free (< 0.05 px at the corners) is fixed at k = 0, so the
    /// costly iterations run the pinhole kernel (half the cost per term).
    distortion: RadialTerms,
    split: Option<Split>,
    /// Whether the second pass after a coarse search runs (see [`Aligner::start_second_pass`]).
    second_pass: bool,
    /// The first pass's cameras, while the second runs: whichever explains the photos better wins.
    first_pass: Option<(Vec<Quat>, Intrinsics, Vec<f64>)>,
    /// Per-photo focal lengths `f_i = zoom[i] · k.f` (all 1 unless `opts.per_photo_focal`).
    zoom: Vec<f64>,
    /// Whether the pass that frees the per-photo focal lengths runs (see
    /// [`Aligner::start_focal_pass`]).
    focal_pass: bool,
}

impl Aligner {
    /// Splits every evaluation pass over `count` replicas of this alignment (e.g. Web Workers,
    /// each with its own wasm instance): this one, replica `index`, accumulates pairs `index`,
    /// `index + count`, … and `exchange` swaps the sums with the others. Every replica must be
    /// built from the same photos, cameras and options and stepped in lock-step; since each then
    /// combines the same sums in the same order, all take the same steps and reach the same
    /// cameras, bit for bit. Everything but the pair sums (the photometric model, the Huber scale,
    /// the solve) runs on every replica.
    pub fn set_split(
        &mut self,
        index: usize,
        count: usize,
        exchange: Box<dyn Exchange>,
    ) -> Result<()> {
        if count == 0 || index >= count {
            return Err(Error::BadOption(format!(
                "replica {index} of {count} does not exist; use 0 ≤ index < count"
            )));
        }
        self.split = Some(Split {
            index,
            count,
            exchange,
        });
        Ok(())
    }

    /// Prepares an alignment of `lumas` (luminance planes, in the order of `cams.images`) from the
    /// initial cameras. Errors on inconsistent input (see [`Error`]).
    pub fn new(lumas: Vec<Plane>, cams: &CameraSet, opts: AlignOptions) -> Result<Self> {
        // (Options first: their errors do not depend on the photos.)
        if opts.per_photo_focal
            && (opts.intrinsics == IntrinsicsMode::Fixed || opts.refine_principal_point)
        {
            return Err(Error::BadOption(
                "per-photo focal lengths are refined with the intrinsics and a fixed principal \
                 point: use intrinsics joint or alternate, without principal-point refinement"
                    .into(),
            ));
        }
        let CheckedInput {
            cams,
            pairs,
            width: w,
            height: h,
            uniform,
        } = check_input_with(
            &lumas,
            cams,
            opts.base_image,
            opts.max_iterations,
            opts.stride,
            // Two photos each off by the search range; the focal length off by its uncertainty.
            (2.0 * opts.search_range_deg).to_radians() * (1.0 + opts.fov_uncertainty),
        )?;
        if opts.search_range_deg > 0.0 && !uniform {
            return Err(Error::BadOption(
                "the coarse search (search range) needs photos of one size; start from a closer \
                 grid or cameras.json instead"
                    .into(),
            ));
        }
        if !(0.0..=45.0).contains(&opts.search_range_deg) {
            return Err(Error::BadOption(format!(
                "search range {}° must be between 0 (off) and 45",
                opts.search_range_deg
            )));
        }
        if opts.max_step_deg.is_nan() || opts.max_step_deg < 0.0 {
            return Err(Error::BadOption(format!(
                "largest step {}° must be 0 (no limit) or more",
                opts.max_step_deg
            )));
        }
        if !(0.0..=1.0).contains(&opts.fov_uncertainty) {
            return Err(Error::BadOption(format!(
                "field-of-view uncertainty {} must be between 0 (trust it) and 1 (a factor of 2)",
                opts.fov_uncertainty
            )));
        }
        let n = lumas.len();
        let k = cams.intrinsics;
        let q = cams.rotations();
        // A start with per-photo focal lengths (e.g. a peer's cameras) keeps them.
        let zoom: Vec<f64> = cams
            .images
            .iter()
            .map(|e| match e.focal() {
                Some(f) if opts.per_photo_focal => f / k.f,
                _ => 1.0,
            })
            .collect();
        let names = cams.names();
        let levels = resolve_levels(opts.levels, w, h, opts.min_level_side, opts.finest_level)?;
        let mut template = cams.clone();
        template.adjacency = Some(pairs.clone());
        // Reduced luminance: for the photometric model, and to find flat images (the
        // compensation would give a flat photo a faint radial texture).
        let working: Vec<WorkingImage> = lumas
            .iter()
            .map(|p| WorkingImage::new(vec![p.clone()], crate::photometric::PHOTO_MAX_SIDE))
            .collect();
        let photo = if opts.photometric {
            estimate(&working, &template, &pairs, &photo_options(&opts, n))?
        } else {
            PhotometricModel::identity(n)
        };
        let pyramids = build_compensated(lumas, &photo, levels, opts.band_pass);
        // Hold textureless images: their band-passed luminance carries no information.
        let texture: Vec<f64> = working
            .iter()
            .map(|w| band_pass(&w.channels[0], 1.0, 4.0).mean_std().1)
            .collect();
        let mut tex = texture.clone();
        tex.sort_by(f64::total_cmp);
        let median = tex[n / 2];
        let free: Vec<bool> = (0..n)
            .map(|i| i != opts.base_image && texture[i] > 1e-3 * median && texture[i] > 1e-7)
            .collect();
        Ok(Self {
            distortion: opts.refine_distortion,
            names,
            pyramids,
            pairs,
            q,
            k,
            free,
            mu_rot: opts.initial_damping,
            mu_int: opts.initial_damping,
            opts,
            levels,
            stage: 0,
            iter_in_level: 0,
            total_iters: 0,
            eval: None,
            swept: false,
            coarse: None,
            terms: 0,
            done: false,
            template,
            photo,
            working,
            fine_prepared: false,
            huber_delta: f32::INFINITY,
            sizes: cams.sizes(),
            split: None,
            second_pass: false,
            first_pass: None,
            zoom,
            focal_pass: false,
        })
    }

    /// Whether the per-photo focal lengths are refined now: on the two finest levels of the last
    /// pass. (After a coarse search, not in the first pass: the revisit judges the photos with
    /// one shared focal length.)
    fn zoom_refined(&self) -> bool {
        self.opts.per_photo_focal
            && self.opts.intrinsics != IntrinsicsMode::Fixed
            && self.level() <= self.opts.finest_level + 1
            && (self.coarse.is_none() || self.second_pass || self.focal_pass)
    }

    /// After a coarse search that needed no second pass, with per-photo focal lengths: the two
    /// finest levels again, now with each photo's focal length free. Returns whether it starts.
    fn start_focal_pass(&mut self) -> bool {
        // (At the finest level: refined already unless it is the first pass after a search.)
        if !self.opts.per_photo_focal
            || self.opts.intrinsics == IntrinsicsMode::Fixed
            || self.zoom_refined()
        {
            return false;
        }
        self.focal_pass = true;
        self.stage = self.levels - 1 - (self.opts.finest_level + 1).min(self.levels - 1);
        self.iter_in_level = 0;
        self.eval = None;
        true
    }

    /// Per-photo focal lengths, `f_i / f` (all 1 unless [`AlignOptions::per_photo_focal`]).
    pub fn zooms(&self) -> &[f64] {
        &self.zoom
    }

    /// `template` at cameras `q`, `k`, `zoom`: rotations, shared intrinsics, and each photo's own
    /// focal length when they differ.
    fn camera_set(&self, q: &[Quat], k: &Intrinsics, zoom: &[f64]) -> CameraSet {
        let mut cams = self.template.clone();
        cams.intrinsics = *k;
        for ((e, q), z) in cams.images.iter_mut().zip(q).zip(zoom) {
            e.q = *q;
            e.set_focal(self.opts.per_photo_focal.then_some(k.f * z));
        }
        cams
    }

    /// The photometric model in use.
    pub fn photometric(&self) -> &PhotometricModel {
        &self.photo
    }

    /// Before the two finest levels: a lens whose distortion moves the image corners by less than
    /// 0.05 px is taken as distortion-free (k = 0, pinhole kernel from here on).
    fn freeze_negligible_distortion(&mut self) {
        if self.distortion == RadialTerms::None {
            return;
        }
        let (w, h) = self.largest_size();
        let r = (w as f64 / 2.0).hypot(h as f64 / 2.0) / self.k.f;
        let r2 = r * r;
        let disp = self.k.f * r * (self.k.k1 * r2 + self.k.k2 * r2 * r2).abs();
        if disp < 0.05 {
            self.k.k1 = 0.0;
            self.k.k2 = 0.0;
            self.distortion = RadialTerms::None;
            self.eval = None;
        }
    }

    /// Re-estimates the photometric model at the current cameras and, when it changed noticeably
    /// (> 0.2 % in a gain or in the vignetting at the corners), rescales the pyramids by old / new
    /// compensation (exact for the gains; the vignetting ratio is smooth, see
    /// [`Pyramid::scale_by`]) instead of filtering every photo again.
    fn refine_photometric(&mut self) -> Result<()> {
        if !self.opts.photometric {
            return Ok(());
        }
        let cams = self.camera_set(&self.q, &self.k, &self.zoom);
        let m = estimate(
            &self.working,
            &cams,
            &self.pairs,
            &photo_options(&self.opts, self.q.len()),
        )?;
        let dg = m
            .gains
            .iter()
            .zip(&self.photo.gains)
            .map(|(a, b)| (a[1] / b[1]).ln().abs())
            .fold(0.0, f64::max);
        let dv = (crate::photometric::vignetting_factor(&m.vignetting, 1.0)
            / crate::photometric::vignetting_factor(&self.photo.vignetting, 1.0))
        .ln()
        .abs();
        if dg > 2e-3 || dv > 2e-3 {
            let (old, new) = (self.photo.vignetting, m.vignetting);
            // r = V_old / V_new, shared by the photos of one size.
            let mut fields: Vec<((usize, usize), ScaleField)> = Vec::new();
            for i in 0..self.pyramids.len() {
                let size = self.sizes[i];
                if !fields.iter().any(|(s, _)| *s == size) {
                    let (w, h) = size;
                    let inv = inv_half_diag2(w, h);
                    let (cx, cy) = ((w as f64 - 1.0) / 2.0, (h as f64 - 1.0) / 2.0);
                    let p = |b: &[f64; 3], s: f64| s * (b[0] + s * (b[1] + s * b[2]));
                    let dp = |b: &[f64; 3], s: f64| b[0] + s * (2.0 * b[1] + s * 3.0 * b[2]);
                    let field = scale_field(&self.pyramids[i], |x, y| {
                        let (dx, dy) = (x - cx, y - cy);
                        let s = (dx * dx + dy * dy) * inv;
                        let r = (p(&old, s) - p(&new, s)).exp();
                        let ds = r * (dp(&old, s) - dp(&new, s)) * 2.0 * inv;
                        (r, ds * dx, ds * dy)
                    });
                    fields.push((size, field));
                }
                let field = &fields.iter().find(|(s, _)| *s == size).expect("added").1;
                let gain = self.photo.luma_gain(i) / m.luma_gain(i);
                self.pyramids[i].scale_by(gain as f32, field);
            }
            self.eval = None;
        }
        self.photo = m;
        Ok(())
    }

    /// Current pyramid level.
    pub fn level(&self) -> usize {
        self.levels - 1 - self.stage
    }

    /// Number of pyramid levels.
    pub fn levels(&self) -> usize {
        self.levels
    }

    /// The adjacent pairs in use (pairs with a textureless image are left out).
    pub fn pairs(&self) -> &[[usize; 2]] {
        &self.pairs
    }

    /// Current rotations.
    pub fn rotations(&self) -> &[Quat] {
        &self.q
    }

    /// Current intrinsics.
    pub fn intrinsics(&self) -> Intrinsics {
        self.k
    }

    /// Whether the finest level has converged.
    pub fn is_done(&self) -> bool {
        self.done
    }

    fn term_options(&self, level: usize) -> TermOptions {
        TermOptions {
            stride: if level == 0 { self.opts.stride } else { 1 },
            intrinsics: self.opts.intrinsics != IntrinsicsMode::Fixed,
            principal_point: self.opts.refine_principal_point,
            margin: self.opts.margin,
            huber_delta: self.huber_delta,
            distortion: self.distortion,
            zoom: self.zoom_refined(),
        }
    }

    fn evaluate(&mut self, q: &[Quat], k: &Intrinsics, zoom: &[f64]) -> Result<Evaluation> {
        let level = self.level();
        let opts = self.term_options(level);
        let pyr = &self.pyramids;
        let sizes = &self.sizes;
        let k_of = |i: usize| photo_intrinsics(k, zoom, sizes, i);
        let one = |&[a, b]: &[usize; 2]| {
            let (ka, kb) = (k_of(a), k_of(b));
            accumulate_pair_between(
                &pyr[a].levels[level],
                &pyr[b].levels[level],
                q[a],
                q[b],
                &ka,
                &kb,
                level,
                &opts,
            )
        };
        let (index, count) = self.split.as_ref().map_or((0, 1), |s| (s.index, s.count));
        let mine: Vec<[usize; 2]> = self
            .pairs
            .iter()
            .copied()
            .skip(index)
            .step_by(count)
            .collect();
        #[cfg(all(feature = "parallel", not(target_arch = "wasm32")))]
        let mine: Vec<PairSystem> = {
            use rayon::prelude::*;
            mine.par_iter().map(one).collect()
        };
        #[cfg(not(all(feature = "parallel", not(target_arch = "wasm32"))))]
        let mine: Vec<PairSystem> = mine.iter().map(one).collect();
        let pairs = match &mut self.split {
            None => mine,
            Some(split) => {
                let mut flat = Vec::with_capacity(mine.len() * 2 * DirectionSums::FLAT_LEN);
                for p in &mine {
                    p.ab.to_flat(&mut flat);
                    p.ba.to_flat(&mut flat);
                }
                let all = split.exchange.exchange(flat)?;
                let n = DirectionSums::FLAT_LEN;
                let bad = || {
                    Error::Diverged("a replica of the split alignment sent malformed sums".into())
                };
                if all.len() != count {
                    return Err(bad());
                }
                // Pair p was evaluated by replica p mod count, as its (p div count)-th.
                (0..self.pairs.len())
                    .map(|p| {
                        let x = all[p % count].get((p / count) * 2 * n..(p / count + 1) * 2 * n);
                        let x = x.ok_or_else(bad)?;
                        Ok(PairSystem {
                            ab: DirectionSums::from_flat(&x[..n]).ok_or_else(bad)?,
                            ba: DirectionSums::from_flat(&x[n..]).ok_or_else(bad)?,
                        })
                    })
                    .collect::<Result<Vec<_>>>()?
            }
        };
        let sse = pairs.iter().map(|p| p.sse()).sum();
        let count = pairs.iter().map(|p| p.count()).sum();
        self.terms += count;
        Ok(Evaluation { pairs, sse, count })
    }

    fn intrinsics_mask(&self) -> [bool; 5] {
        let pp = self.opts.refine_principal_point;
        let [k1, k2] = self.distortion.mask();
        [self.opts.refine_focal, pp, pp, k1, k2]
    }

    /// One damped step over the unknowns selected by `rot` / `int`; retries with more damping until
    /// the normalised objective decreases (at most a few times). Returns (accepted, relative
    /// decrease, largest rotation step in degrees).
    fn lm_step(&mut self, rot: bool, int: bool) -> Result<(bool, f64, f64)> {
        let free: Vec<bool> = if rot {
            self.free.clone()
        } else {
            vec![false; self.q.len()]
        };
        let imask = if int {
            self.intrinsics_mask()
        } else {
            [false; 5]
        };
        // Per-photo focal lengths go with the intrinsics, for the photos whose rotation is free.
        let zoom_free: Vec<bool> = if int && self.zoom_refined() {
            self.free.clone()
        } else {
            Vec::new()
        };
        let layout = Layout::with_zoom(&free, imask, &zoom_free);
        if layout.dim == 0 {
            return Ok((false, 0.0, 0.0));
        }
        let cur = self.eval.take().expect("evaluation present");
        let focals = Focals {
            f: self.k.f,
            zoom: &self.zoom,
        };
        let ne = NormalEquations::assemble_with(layout.clone(), &self.pairs, &cur.pairs, &focals);
        let mut mu = if rot { self.mu_rot } else { self.mu_int };
        let mut result = (false, 0.0, 0.0);
        let mut next = cur;
        for _ in 0..4 {
            let Some((x, mu_step)) = self.solve_within_trust_radius(&ne, &layout, mu) else {
                mu *= 10.0;
                continue;
            };
            let mut q = self.q.clone();
            for (i, v) in layout.rot_var.iter().enumerate() {
                if let Some(v) = *v {
                    q[i] = retract(q[i], DVec3::new(x[v], x[v + 1], x[v + 2]));
                }
            }
            let max_step = longest_turn(&layout, &x);
            let mut k = self.k;
            let params = [&mut k.f, &mut k.cx, &mut k.cy, &mut k.k1, &mut k.k2];
            for (c, p) in params.into_iter().enumerate() {
                if let Some(v) = layout.int_var[c] {
                    *p += x[v];
                }
            }
            let mut zoom = self.zoom.clone();
            let mut max_dz: f64 = 0.0;
            for (z, v) in zoom.iter_mut().zip(&layout.zoom_var) {
                if let Some(v) = *v {
                    *z *= x[v].exp();
                    max_dz = max_dz.max(x[v].abs());
                }
            }
            // When the step moves no pixel by `step_tolerance_px`, or the Gauss–Newton model
            // promises (almost) nothing, the level has converged: don't spend an evaluation pass
            // (or four, with rising damping) to find that out.
            // (× (1 + μ): Marquardt's damping shortens the step by about that; a short step
            // from heavy damping is not convergence.)
            let step_px = self.step_pixels(max_step, &k, max_dz) * (1.0 + mu_step);
            if step_px < self.opts.step_tolerance_px
                || ne.predicted_decrease(&x) < 1e-3 * self.opts.tolerance * next.sse
            {
                break;
            }
            let full = &self.pyramids[0].levels[0];
            // (A photo's focal length more than 30 % from the others' is no zoom but a runaway.)
            if !(k.f.is_finite() && k.f > 0.0)
                || k.validate_for_size(full.width, full.height).is_err()
                || !zoom.iter().all(|z| z.ln().abs() < 0.3)
            {
                mu *= 10.0;
                continue;
            }
            let trial = self.evaluate(&q, &k, &zoom)?;
            let (old, new) = (next.objective(), trial.objective());
            if new.is_finite() && new < old {
                self.q = q;
                self.k = k;
                self.zoom = zoom;
                result = (true, (old - new) / old.max(1e-300), max_step.to_degrees());
                next = trial;
                mu = (mu * 0.3).max(1e-10);
                break;
            }
            // A step this small that still fails is at the objective's noise floor: more damping
            // would only shorten it further.
            if step_px < self.opts.step_tolerance_px {
                break;
            }
            mu *= 10.0;
        }
        if rot {
            self.mu_rot = mu.min(1e6);
        } else {
            self.mu_int = mu.min(1e6);
        }
        self.eval = Some(next);
        Ok(result)
    }

    /// The damped step `(H + μ D) x = −g`, and the damping it took: μ raised (×10, at most 8
    /// times) while the step would turn some photo by more than the trust radius, then shortened
    /// to it as a last resort. Damping, unlike shortening, curbs mostly the weakly determined
    /// directions: on Jordan Pond the coarse levels otherwise let the sky view jump 10° per
    /// iteration down a nearly flat valley (whether it came back depended on 1e-7 details of the
    /// photometric estimate). The raised μ is for this step only: kept, it would shrink the next
    /// steps until the level looked converged. `None` when the system cannot be solved.
    fn solve_within_trust_radius(
        &self,
        ne: &NormalEquations,
        layout: &Layout,
        mut mu: f64,
    ) -> Option<(Vec<f64>, f64)> {
        // After the coarse search a photo may still be off by up to its range: let it move so far
        // (in the first pass; the second starts from the revisited, accurate rotations).
        let cap = match self.opts.max_step_deg {
            m if m > 0.0 && self.second_pass => m.to_radians(),
            m if m > 0.0 => m.max(self.opts.search_range_deg).to_radians(),
            _ => 0.0,
        };
        let longest = |x: &[f64]| longest_turn(layout, x);
        let mut x = ne.solve(mu).ok()?;
        if cap <= 0.0 {
            return Some((x, mu));
        }
        for _ in 0..8 {
            if longest(&x) <= cap {
                return Some((x, mu));
            }
            mu *= 10.0;
            x = ne.solve(mu).ok()?;
        }
        let l = longest(&x);
        if l > cap {
            x.iter_mut().for_each(|v| *v *= cap / l);
        }
        Some((x, mu))
    }

    /// Runs one LM iteration (a rotation step and, per the intrinsics mode, an intrinsics step) and
    /// advances the schedule. Call until `done`.
    pub fn step(&mut self) -> Result<Progress> {
        if self.done {
            return Ok(self.progress(0.0, false));
        }
        if self.stage == 0 && !self.swept {
            self.swept = true;
            if self.opts.search_range_deg > 0.0 {
                self.coarse_stage();
            }
            if self.opts.focal_sweep > 0.0
                && self.opts.refine_focal
                && self.opts.intrinsics != IntrinsicsMode::Fixed
            {
                self.sweep_focal()?;
            }
        }
        if !self.fine_prepared && self.level() <= self.opts.finest_level + 1 && self.stage > 0 {
            self.fine_prepared = true;
            // (Freeze first: the photometric samples then warp through a pinhole lens.)
            self.freeze_negligible_distortion();
            self.refine_photometric()?;
        }
        self.ensure_evaluation()?;
        let (accepted, rel, step_deg) = self.iterate()?;
        if !self.q.iter().all(|q| q.iter().all(|v| v.is_finite())) {
            return Err(Error::Diverged("rotations became non-finite".into()));
        }
        self.iter_in_level += 1;
        self.total_iters += 1;
        let level = self.level();
        let tol = self.level_tolerance();
        // Converged when the objective stalls AND no image still moves by more than `step_tolerance`
        // pixels of this level (weakly textured images move while the total barely changes).
        let step_px = step_deg.to_radians() * self.k.at_level(level).f;
        let converged = !accepted
            || (rel < tol && step_px < self.opts.step_tolerance_px)
            || self.iter_in_level >= self.opts.max_iterations;
        let p = self.progress(step_deg, accepted);
        if converged {
            if level == self.opts.finest_level
                && !self.second_pass
                && !self.focal_pass
                && self.start_second_pass()?
            {
                return Ok(p);
            }
            if level == self.opts.finest_level && self.start_focal_pass() {
                return Ok(p);
            }
            if level == self.opts.finest_level {
                self.keep_the_better_pass()?;
                self.done = true;
                return Ok(Progress { done: true, ..p });
            }
            self.stage += 1;
            self.iter_in_level = 0;
            self.eval = None;
            // A new level starts with moderate damping.
            self.mu_rot = self.mu_rot.min(self.opts.initial_damping * 10.0);
            self.mu_int = self.mu_int.min(self.opts.initial_damping * 10.0);
        }
        Ok(p)
    }

    /// The largest width and the largest height among the photos (full resolution).
    fn largest_size(&self) -> (usize, usize) {
        self.sizes
            .iter()
            .fold((0, 0), |(a, b), &(w, h)| (a.max(w), b.max(h)))
    }

    /// How far a step (largest rotation `rot_rad`, intrinsics `self.k` → `k`, largest per-photo
    /// `|Δ ln z|` `dz`) moves any pixel of the current level, at most: rotation × f plus the
    /// intrinsics' displacement at the corner.
    fn step_pixels(&self, rot_rad: f64, k: &Intrinsics, dz: f64) -> f64 {
        let (w, h) = self.largest_size();
        let old = &self.k;
        let r2 = old.corner_radius2(w as f64, h as f64);
        let r = r2.sqrt();
        let int = ((k.f - old.f).abs() + dz * old.f) * r * old.radial_factor(r2)
            + (k.cx - old.cx).abs().max((k.cy - old.cy).abs())
            + old.f * r * ((k.k1 - old.k1).abs() * r2 + (k.k2 - old.k2).abs() * r2 * r2);
        (rot_rad * old.f + int) * 0.5f64.powi(self.level() as i32)
    }

    /// The relative decrease that ends the current level (the finest level asks for a tenth).
    fn level_tolerance(&self) -> f64 {
        if self.level() == self.opts.finest_level {
            self.opts.tolerance * 0.1
        } else {
            self.opts.tolerance
        }
    }

    /// The Huber δ for the current level: `huber` × the robust σ of the residuals at the current
    /// cameras (a strided sample of every pair, both directions).
    fn robust_delta(&self) -> f32 {
        if self.opts.huber.is_nan() || self.opts.huber <= 0.0 {
            return f32::INFINITY;
        }
        let level = self.level();
        let pyr = &self.pyramids;
        let w = pyr[0].levels[level].width;
        // ~20 samples across a photo: ~1.5e4 in the overlaps of a 28-photo set, plenty for a
        // median (each is an f64 warp with Newton undistortion: 40 across were 4 % of wasm time).
        let stride = (w / 20).max(1);
        let k_of = |i: usize| photo_intrinsics(&self.k, &self.zoom, &self.sizes, i);
        let mut abs: Vec<f32> = Vec::new();
        for &[a, b] in &self.pairs {
            for (i, j) in [(a, b), (b, a)] {
                let r = residuals_direction_between(
                    &pyr[i].levels[level],
                    &pyr[j].levels[level],
                    self.q[i],
                    self.q[j],
                    &k_of(i),
                    &k_of(j),
                    level,
                    stride,
                );
                abs.extend(r.into_iter().flatten().map(f32::abs));
            }
        }
        if abs.len() < 100 {
            return f32::INFINITY;
        }
        let mid = abs.len() / 2;
        let (_, med, _) = abs.select_nth_unstable_by(mid, f32::total_cmp);
        let sigma = 1.4826 * *med as f64;
        if sigma > 0.0 {
            (self.opts.huber * sigma) as f32
        } else {
            f32::INFINITY
        }
    }

    fn ensure_evaluation(&mut self) -> Result<()> {
        if self.eval.is_none() {
            self.huber_delta = self.robust_delta();
            let (q, k, z) = (self.q.clone(), self.k, self.zoom.clone());
            let e = self.evaluate(&q, &k, &z)?;
            if e.count == 0 {
                return Err(Error::Diverged(
                    "no pixel of any pair overlaps at the current rotations; check the grid and field of view".into(),
                ));
            }
            self.eval = Some(e);
        }
        Ok(())
    }

    /// One LM iteration per the intrinsics mode: (accepted, relative decrease, step in degrees).
    fn iterate(&mut self) -> Result<(bool, f64, f64)> {
        Ok(match self.opts.intrinsics {
            IntrinsicsMode::Fixed => self.lm_step(true, false)?,
            IntrinsicsMode::Joint => self.lm_step(true, true)?,
            IntrinsicsMode::Alternate => {
                let a = self.lm_step(true, false)?;
                let b = self.lm_step(false, true)?;
                (a.0 || b.0, a.1.max(b.1), a.2)
            }
        })
    }

    /// The focal length's basin is narrow (a ring of photos locks into a wrong-focal local minimum
    /// beyond ~5 % error), so on the coarsest level, where an iteration is cheap, try focal lengths
    /// 6 % apart over ±`focal_sweep` and keep the one that converges to the lowest objective.
    fn sweep_focal(&mut self) -> Result<()> {
        let (q0, k0) = (self.q.clone(), self.k);
        let r = self.opts.focal_sweep.clamp(0.0, 0.9);
        let steps = ((1.0 + r).ln() / 1.06f64.ln()).floor() as i32;
        let low = -((1.0 / (1.0 - r)).ln() / 1.06f64.ln()).floor() as i32;
        let mut best: Option<(f64, Vec<Quat>, Intrinsics, Evaluation)> = None;
        for s in low..=steps {
            self.q = q0.clone();
            self.k = Intrinsics {
                f: k0.f * 1.06f64.powi(s),
                ..k0
            };
            self.eval = None;
            self.mu_rot = self.opts.initial_damping;
            self.mu_int = self.opts.initial_damping;
            if self.ensure_evaluation().is_err() {
                continue;
            }
            for _ in 0..self.opts.max_iterations {
                let (accepted, rel, step_deg) = self.iterate()?;
                let step_px = step_deg.to_radians() * self.k.at_level(self.level()).f;
                if !accepted || (rel < self.opts.tolerance && step_px < self.opts.step_tolerance_px)
                {
                    break;
                }
            }
            let Some(e) = self.eval.take() else { continue };
            if best.as_ref().is_none_or(|b| e.objective() < b.0) {
                best = Some((e.objective(), self.q.clone(), self.k, e));
            }
        }
        let (_, q, k, e) = best.ok_or_else(|| {
            Error::Diverged(
                "no focal length in the sweep gave any overlap; check the field of view".into(),
            )
        })?;
        self.q = q;
        self.k = k;
        self.eval = Some(e);
        self.mu_rot = self.opts.initial_damping;
        self.mu_int = self.opts.initial_damping;
        Ok(())
    }

    /// The wide basin ([`crate::init::coarse`]): new starting rotations and focal length, and the
    /// images that cannot be placed are held out (their pairs dropped).
    fn coarse_stage(&mut self) {
        let fit_f = self.opts.refine_focal && self.opts.intrinsics != IntrinsicsMode::Fixed;
        let opts = CoarseOptions {
            range_deg: self.opts.search_range_deg,
            focal_range: if fit_f {
                self.opts.fov_uncertainty
            } else {
                0.0
            },
            base_image: self.opts.base_image,
        };
        let r = coarse_align(
            &self.pyramids,
            &self.pairs,
            &self.q,
            &self.k,
            &self.free,
            &opts,
        );
        self.q.clone_from(&r.rotations);
        self.k.f = r.focal;
        for (free, u) in self.free.iter_mut().zip(&r.unplaced) {
            *free &= u.is_none();
        }
        let out = &r.unplaced;
        self.pairs
            .retain(|&[a, b]| out[a].is_none() && out[b].is_none());
        self.eval = None;
        self.coarse = Some(r);
    }

    /// After the first pass with a coarse search: revisits the photos it may have left in a wrong
    /// place ([`crate::init::coarse::revisit`]; the held-out weak ones come back), then restarts the
    /// schedule at the coarsest level for the second pass, whose trust radius is the plain
    /// `max_step_deg` (the search's errors are corrected by now) — if the revisit moved a photo.
    /// Measured on Jordan Pond from 10° / ±25 %: a group of photos tied 15° off by one wrong pair
    /// comes back in this pass, as do the sky views. Returns whether the second pass starts.
    fn start_second_pass(&mut self) -> Result<bool> {
        let Some(c) = &mut self.coarse else {
            return Ok(false);
        };
        let base = self.opts.base_image;
        // (The coarse stage judges free photos only, and clears `free` of those it holds out.)
        let usable: Vec<bool> = (0..self.q.len())
            .map(|i| self.free[i] || i == base || c.unplaced[i].is_some())
            .collect();
        let all = self.template.adjacency.clone().unwrap_or_default();
        let init: Vec<DMat3> = self
            .template
            .images
            .iter()
            .map(|e| quat_to_mat(e.q))
            .collect();
        let first = (self.q.clone(), self.k, self.zoom.clone());
        let before: Vec<DMat3> = self.q.iter().map(|&q| quat_to_mat(q)).collect();
        let mut rot = before.clone();
        let check = (self.opts.finest_level + 1).min(self.levels - 1);
        let r = revisit(
            &self.pyramids,
            &all,
            &mut rot,
            &init,
            &self.k,
            &usable,
            &mut c.unplaced,
            base,
            check,
            self.opts.search_range_deg.to_radians(),
        );
        for &i in &r.admitted {
            self.free[i] = true;
        }
        // Nothing moved (0.05° is ~0.3 px of a 640-px photo): the first pass stands.
        let moved = rot.iter().zip(&before).any(|(a, b)| {
            crate::geometry::rotation::angle_of(*a * b.transpose()) > 0.05f64.to_radians()
        });
        let admitted = !r.admitted.is_empty();
        c.revisited = r;
        if !moved && !admitted {
            return Ok(false);
        }
        self.q = rot.into_iter().map(mat_to_quat).collect();
        let out = &c.unplaced;
        self.pairs = all
            .into_iter()
            .filter(|&[a, b]| out[a].is_none() && out[b].is_none())
            .collect();
        // Gains of the photos back in: estimated without their pairs in the first pass.
        self.refine_photometric()?;
        // (A photo back in was held at its start by the first pass: that pass cannot win then.)
        self.first_pass = (!admitted).then_some(first);
        self.second_pass = true;
        self.stage = 0;
        self.iter_in_level = 0;
        self.eval = None;
        // The two finest levels are prepared again: the photometric model with the photos back.
        self.fine_prepared = false;
        self.mu_rot = self.opts.initial_damping;
        self.mu_int = self.opts.initial_damping;
        Ok(true)
    }

    /// At the end of the second pass: the first pass's cameras are evaluated on the same terms
    /// (pairs, pyramids, Huber δ) and kept when they explain the photos better. Moving a sky view
    /// that was right to where the coarse levels' single-photo LM ends (2–4° off on the 2° / 5 %
    /// Jordan Pond set with gains, vignetting and noise) can leave the second pass in a worse
    /// minimum (measured: 4.6° off), which the objective shows.
    fn keep_the_better_pass(&mut self) -> Result<()> {
        let Some((q1, k1, z1)) = self.first_pass.take() else {
            return Ok(());
        };
        let e1 = self.evaluate(&q1, &k1, &z1)?;
        let now = self.eval.as_ref().map_or(f64::INFINITY, |e| e.objective());
        if e1.objective() < now {
            self.q = q1;
            self.k = k1;
            self.zoom = z1;
            self.eval = Some(e1);
            if let Some(c) = &mut self.coarse {
                c.revisited.first_pass_kept = true;
            }
        }
        Ok(())
    }

    /// The coarse stage's findings, once it has run.
    pub fn coarse_report(&self) -> Option<&CoarseReport> {
        self.coarse.as_ref()
    }

    fn progress(&self, step_deg: f64, accepted: bool) -> Progress {
        Progress {
            level: self.level(),
            levels: self.levels,
            iteration: self.iter_in_level,
            total_iterations: self.total_iters,
            objective: self.eval.as_ref().map_or(f64::NAN, |e| e.objective()),
            step_deg,
            focal: self.k.f,
            damping: self.mu_rot,
            accepted,
            terms: self.terms,
            done: self.done,
            pass: 1 + (self.second_pass || self.focal_pass) as u8,
        }
    }

    /// Runs to the end; `on_progress` returning `false` cancels (→ [`Error::Cancelled`]).
    pub fn run(&mut self, mut on_progress: impl FnMut(&Progress) -> bool) -> Result<()> {
        while !self.done {
            let p = self.step()?;
            if !on_progress(&p) {
                return Err(Error::Cancelled);
            }
        }
        Ok(())
    }

    /// Per-image statistics at the current rotations (from the last evaluation).
    pub fn image_stats(&self) -> Vec<ImageStats> {
        let n = self.q.len();
        let mut sse = vec![0.0; n];
        let mut cnt = vec![0u64; n];
        let mut info = vec![DMat3::ZERO; n];
        if let Some(e) = &self.eval {
            for (&[a, b], s) in self.pairs.iter().zip(&e.pairs) {
                for i in [a, b] {
                    sse[i] += s.sse();
                    cnt[i] += s.count();
                }
                let (_, _, h_aa, _, h_bb) = s.rotation_blocks();
                info[a] += h_aa;
                info[b] += h_bb;
            }
        }
        let min_eig: Vec<f64> = info.iter().map(|m| min_eigenvalue(*m)).collect();
        let mut sorted = min_eig.clone();
        sorted.sort_by(f64::total_cmp);
        let median = sorted[n / 2];
        (0..n)
            .map(|i| ImageStats {
                name: self.names[i].clone(),
                residual_rms: if cnt[i] > 0 {
                    (sse[i] / cnt[i] as f64).sqrt()
                } else {
                    0.0
                },
                overlap_terms: cnt[i],
                weakly_constrained: min_eig[i] < 0.01 * median
                    || (!self.free[i] && i != self.opts.base_image),
                held_fixed: !self.free[i],
                placed: self.unplaced_reason(i).is_none(),
                unplaced_reason: self.unplaced_reason(i),
            })
            .collect()
    }

    /// Why image `i` is not placed: the coarse stage's reason, or no texture at all.
    fn unplaced_reason(&self, i: usize) -> Option<String> {
        if let Some(Some(why)) = self.coarse.as_ref().map(|c| &c.unplaced[i]) {
            return Some(why.clone());
        }
        (!self.free[i] && i != self.opts.base_image)
            .then(|| "no texture: nothing to align it by".to_string())
    }

    /// The cameras now, in `cameras.json` form with per-image statistics and run figures.
    pub fn cameras(&self) -> CameraSet {
        // Per-photo focal lengths are reported around their geometric mean over the placed photos
        // (the shared f then is a typical one; the mosaic is the same).
        let stats = self.image_stats();
        let mut k = self.k;
        let mut zoom = self.zoom.clone();
        if self.opts.per_photo_focal {
            let placed: Vec<f64> = (0..zoom.len())
                .filter(|&i| stats[i].placed)
                .map(|i| zoom[i].ln())
                .collect();
            let mean = (placed.iter().sum::<f64>() / placed.len().max(1) as f64).exp();
            k.f *= mean;
            zoom.iter_mut().for_each(|z| *z /= mean);
        }
        let mut out = self.camera_set(&self.q, &k, &zoom);
        for (e, s) in out.images.iter_mut().zip(stats) {
            e.extra
                .insert("residual_rms".into(), Value::from(s.residual_rms));
            e.extra
                .insert("overlap_terms".into(), Value::from(s.overlap_terms));
            if s.weakly_constrained {
                e.extra
                    .insert("weakly_constrained".into(), Value::Bool(true));
            }
            if let Some(why) = s.unplaced_reason {
                e.extra.insert("placed".into(), Value::Bool(false));
                e.extra.insert("unplaced_reason".into(), Value::from(why));
            }
        }
        let unplaced: Vec<Value> = out
            .images
            .iter()
            .filter(|e| e.extra.get("placed") == Some(&Value::Bool(false)))
            .map(|e| Value::from(e.name.clone()))
            .collect();
        out.extra.insert("unplaced".into(), Value::Array(unplaced));
        if let Some(c) = &self.coarse {
            let names =
                |v: &[usize]| -> Vec<String> { v.iter().map(|&i| self.names[i].clone()).collect() };
            out.extra.insert(
                "coarse_search".into(),
                serde_json::json!({
                    "pairs_searched": c.pairs_searched,
                    "pairs_significant": c.pairs_significant,
                    "pairs_consistent": c.pairs_consistent,
                    "focal": c.focal,
                    "wall_s": c.wall_s,
                    "revisit": {
                        "admitted": names(&c.revisited.admitted),
                        "resected": names(&c.revisited.resected),
                        "weak": names(&c.revisited.weak),
                        "first_pass_kept": c.revisited.first_pass_kept,
                    },
                }),
            );
        }
        if self.opts.photometric {
            self.photo.store(&mut out);
            out.extra.insert(
                "photometric_downweighted".into(),
                Value::from(self.photo.downweighted),
            );
        }
        out.extra.insert("method".into(), Value::from("global"));
        out.extra
            .insert("iterations".into(), Value::from(self.total_iters));
        out.extra.insert("levels".into(), Value::from(self.levels));
        out.extra
            .insert("terms_evaluated".into(), Value::from(self.terms));
        if let Some(e) = &self.eval {
            out.extra
                .insert("objective".into(), Value::from(e.objective()));
            let heavy: u64 = e
                .pairs
                .iter()
                .map(|p| p.ab.downweighted + p.ba.downweighted)
                .sum();
            out.extra.insert(
                "robust_downweighted".into(),
                Value::from(heavy as f64 / e.count.max(1) as f64),
            );
        }
        out
    }
}

/// Photo `i`'s intrinsics: the shared `k` for its size (`sizes`, the first is `k`'s) with its own
/// focal length `zoom[i] · f`.
fn photo_intrinsics(
    k: &Intrinsics,
    zoom: &[f64],
    sizes: &[(usize, usize)],
    i: usize,
) -> Intrinsics {
    let (w0, h0) = sizes[0];
    Intrinsics {
        f: k.f * zoom[i],
        ..k.for_image(w0, h0, sizes[i].0, sizes[i].1)
    }
}

/// The largest rotation, in radians, that the step `x` (tangent increments, see
/// [`crate::geometry::rotation::retract`]) gives any photo.
fn longest_turn(layout: &Layout, x: &[f64]) -> f64 {
    layout
        .rot_var
        .iter()
        .flatten()
        .map(|&v| 2.0 * DVec3::new(x[v], x[v + 1], x[v + 2]).length())
        .fold(0.0f64, f64::max)
}

fn photo_options(o: &AlignOptions, n: usize) -> PhotometricOptions {
    PhotometricOptions {
        vignetting: o.vignetting && n >= 4,
        base_image: o.base_image,
        ..Default::default()
    }
}

/// Pyramids of the luminance divided by each image's gain and the vignetting, consuming the
/// planes: each is compensated in place and dropped once its pyramid is built, so the peak holds
/// no second copy of the photos. `V(ρ)` is computed once per photo size.
fn build_compensated(
    lumas: Vec<Plane>,
    m: &PhotometricModel,
    levels: usize,
    bp: BandPass,
) -> Vec<Pyramid> {
    // V(ρ) once per size; the division below is `compensate_plane`'s, so the planes are bit for
    // bit what it gives (the coarse search's decisions are that sensitive).
    let mut maps: Vec<((usize, usize), Vec<f64>)> = Vec::new();
    let vig = m.vignetting.iter().any(|&b| b != 0.0);
    if !m.is_identity() && vig {
        for p in &lumas {
            let (w, h) = (p.width, p.height);
            if !maps.iter().any(|(s, _)| *s == (w, h)) {
                maps.push(((w, h), vignetting_map(w, h, &m.vignetting)));
            }
        }
    }
    let build = |(i, mut p): (usize, Plane)| {
        if !m.is_identity() {
            let g_inv = 1.0 / m.luma_gain(i).max(1e-6);
            match maps.iter().find(|(s, _)| *s == (p.width, p.height)) {
                Some((_, map)) => {
                    for (l, &v) in p.data.iter_mut().zip(map) {
                        *l = (*l as f64 * (g_inv / v)) as f32;
                    }
                }
                None => p
                    .data
                    .iter_mut()
                    .for_each(|l| *l = (*l as f64 * g_inv) as f32),
            }
        }
        Pyramid::build(&p, levels, bp)
    };
    #[cfg(all(feature = "parallel", not(target_arch = "wasm32")))]
    {
        use rayon::prelude::*;
        lumas.into_par_iter().enumerate().map(build).collect()
    }
    #[cfg(not(all(feature = "parallel", not(target_arch = "wasm32"))))]
    lumas.into_iter().enumerate().map(build).collect()
}

/// Smallest eigenvalue of a symmetric 3×3 matrix (closed form).
fn min_eigenvalue(m: DMat3) -> f64 {
    let (a, b, c) = (m.x_axis.x, m.y_axis.y, m.z_axis.z);
    let (d, e, f) = (m.y_axis.x, m.z_axis.y, m.z_axis.x);
    let p1 = d * d + e * e + f * f;
    let q = (a + b + c) / 3.0;
    let p2 = (a - q).powi(2) + (b - q).powi(2) + (c - q).powi(2) + 2.0 * p1;
    let p = (p2 / 6.0).sqrt();
    if p < 1e-300 {
        return q;
    }
    let bm = (m - DMat3::from_diagonal(DVec3::splat(q))) * (1.0 / p);
    let r = (bm.determinant() / 2.0).clamp(-1.0, 1.0);
    let phi = r.acos() / 3.0;
    q + 2.0 * p * (phi + 2.0 * std::f64::consts::PI / 3.0).cos()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn min_eigenvalue_of_known_matrices() {
        let m = DMat3::from_diagonal(DVec3::new(3.0, 1.0, 2.0));
        assert!((min_eigenvalue(m) - 1.0).abs() < 1e-12);
        let r = crate::geometry::rotation::axis_angle(DVec3::new(1.0, 2.0, 3.0), 0.7);
        assert!((min_eigenvalue(r * m * r.transpose()) - 1.0).abs() < 1e-9);
    }
}
