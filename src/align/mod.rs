//! The alignment schedule: coarse-to-fine Levenberg–Marquardt over all rotations and the shared
//! intrinsics, one resumable iteration at a time (so a page can show progress and cancel).

use glam::{DMat3, DVec3};
use serde::Serialize;

use crate::cameras::{
    check_input_with, AlignReport, CameraSet, CheckedInput, CoarseSummary, Method, PairStats,
    PhotoStats, Placement, RevisitSummary,
};
use crate::correlation::solver::{Focals, Layout, NormalEquations};
use crate::correlation::{
    accumulate_pair_between, residuals_direction_between, DirectionSums, PairSystem, TermOptions,
};
use crate::error::{Error, Result};
use crate::geometry::camera::{Intrinsics, RadialTerms};
use crate::geometry::linalg::min_eigenvalue;
use crate::geometry::rotation::{mat_to_quat, quat_to_mat, retract, Quat};
use crate::imaging::filter::band_pass;
use crate::imaging::image::Plane;
use crate::imaging::pyramid::{
    auto_levels, resolve_levels, scale_field, BandPass, Pyramid, ScaleField,
};
use crate::init::coarse::{coarse_align, revisit, CoarseOptions, CoarseReport, RevisitInput};
use crate::photometric::{
    estimate, inv_half_diag2, vignetting_map, PhotometricModel, PhotometricOptions, WorkingImage,
};

mod confidence;
mod evaluate;
mod lm;
mod options;
mod pairs;
mod passes;
mod replace;
mod report;
mod schedule;
mod shade;
mod stall;

pub use confidence::Confidence;
pub use options::{AlignOptions, IntrinsicsMode};
pub use pairs::{
    is_plain, mismatched_photos, plain_only, texture_floor, Mismatched, MISMATCH, MISMATCH_FACTOR,
    MISMATCH_FLOOR, MISMATCH_MIN_TEXTURE,
};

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
    /// the per-photo focal lengths after one); the two finest levels run again without photos
    /// that lined up with no neighbour show the number of the pass they finish.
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
    /// Where the schedule stands.
    phase: Phase,
    iter_in_level: usize,
    /// This level's iterations so far: (relative decrease, step in level pixels), for
    /// [`stall::crawls`].
    recent: Vec<(f64, f64)>,
    total_iters: usize,
    mu_rot: f64,
    mu_int: f64,
    eval: Option<Evaluation>,
    coarse: Option<CoarseReport>,
    terms: u64,
    template: CameraSet,
    photo: PhotometricModel,
    /// Reduced luminance the photometric model is estimated from.
    working: Vec<WorkingImage>,
    /// Huber δ of the current level (∞: least squares).
    huber_delta: f32,
    /// `(width, height)` of every photo (full resolution).
    sizes: Vec<(usize, usize)>,
    /// The distortion terms refined now: `opts.refine_distortion` until the two finest levels,
    /// where a lens found distortion-free (< 0.05 px at the corners) is fixed at k = 0, so the
    /// costly iterations run the pinhole kernel (half the cost per term).
    distortion: RadialTerms,
    split: Option<Split>,
    /// Per-photo focal lengths `f_i = zoom[i] · k.f` (all 1 unless `opts.per_photo_focal`).
    zoom: Vec<f64>,
    /// Photos the start left out (an earlier stage's reason), or that the finished alignment
    /// found lining up with no neighbour ([`Aligner::leave_out_mismatched`]): held, their pairs
    /// dropped, and reported unplaced.
    held_out: Vec<Option<String>>,
    /// The pair figures at the end (measured for the leave-out check, reported by
    /// [`Aligner::cameras`]) and the seconds they took.
    final_pairs: Option<(Vec<PairStats>, f64)>,
    /// The photos left out that [`Aligner::place_left_out`] placed again, with the rotation it
    /// put each at, once it has run.
    relocated: Option<Vec<replace::Relocated>>,
    /// The plain photos [`Aligner::place_by_brightness`] placed, once it has run: placed, not
    /// refined, reported apart.
    shaded: Option<Vec<usize>>,
}

/// The cameras at one moment: rotations, shared intrinsics, per-photo focal-length factors.
#[derive(Clone, Debug, PartialEq)]
struct Snapshot {
    q: Vec<Quat>,
    k: Intrinsics,
    zoom: Vec<f64>,
}

/// Which coarse-to-fine pass runs.
#[derive(Clone, Debug, PartialEq)]
enum Pass {
    /// From the starting cameras (or the coarse search's).
    First,
    /// After a coarse search whose revisit moved or re-admitted a photo, every level again
    /// ([`Aligner::start_second_pass`]); `first` holds the first pass's cameras (unless a photo
    /// came back), and whichever explains the photos better wins at the end.
    Second { first: Option<Snapshot> },
    /// After a coarse search that needed no second pass, the two finest levels again with each
    /// photo's focal length free ([`Aligner::start_focal_pass`]).
    Focal,
    /// After any pass whose result had photos lining up with no neighbour: the two finest levels
    /// again without them ([`Aligner::leave_out_mismatched`]); `shown` is the pass number the
    /// progress keeps showing (that of the pass it finishes).
    Pruned { shown: u8 },
    /// At the end, with photos left out placed again by a search of the whole sphere: the two
    /// finest levels again with them ([`Aligner::place_left_out`]).
    Replaced { shown: u8 },
}

/// Where the schedule stands: the state machine [`Aligner::step`] advances.
#[derive(Clone, Debug, PartialEq)]
enum Phase {
    /// Before the first iteration: the coarse search and the focal sweep, when asked for, run
    /// first (on the coarsest level).
    Start,
    /// Iterating on one pyramid level of a pass: `stage` counts from the coarsest level (0);
    /// `fine_prepared` once the two finest levels of this pass are prepared (photometric model
    /// re-estimated at the refined cameras, negligible distortion frozen).
    Level {
        pass: Pass,
        stage: usize,
        fine_prepared: bool,
    },
    /// The finest level of the last `pass` has converged.
    Done { pass: Pass },
}
