//! Alignment settings: one set of defaults ([`AlignOptions::DEFAULT`], which the command line's
//! flags show), one validation ([`AlignOptions::validate`]), and a serde form (the wasm module's
//! `setOptions` keys are these field names; unknown keys are refused).

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::geometry::camera::RadialTerms;
use crate::imaging::pyramid::BandPass;

/// How the shared intrinsics are refined.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase", try_from = "String")]
pub enum IntrinsicsMode {
    /// Keep f, cx, cy as given.
    Fixed,
    /// The seed's schedule: a rotation step, then an intrinsics step with rotations held.
    Alternate,
    /// One LM step over rotations and intrinsics together.
    Joint,
}

impl std::fmt::Display for IntrinsicsMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Fixed => "fixed",
            Self::Alternate => "alternate",
            Self::Joint => "joint",
        })
    }
}

impl TryFrom<String> for IntrinsicsMode {
    type Error = Error;
    fn try_from(s: String) -> Result<Self> {
        s.parse()
    }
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
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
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
        Self::DEFAULT
    }
}

impl AlignOptions {
    /// The defaults (a constant, so the command line's flags can show them).
    pub const DEFAULT: Self = Self {
        levels: None,
        min_level_side: 24,
        finest_level: 0,
        max_iterations: 30,
        tolerance: 1e-5,
        band_pass: BandPass::DEFAULT,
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
    };

    /// Checks every setting and their combinations; each failure says which setting and what
    /// values it takes. [`crate::align::Aligner::new`] calls it.
    pub fn validate(&self) -> Result<()> {
        let bad = |msg: String| Err(Error::BadOption(msg));
        if self.levels == Some(0) || self.levels.is_some_and(|l| l > 16) {
            return bad(format!(
                "levels {} must be between 1 and 16 (or automatic)",
                self.levels.unwrap_or(0)
            ));
        }
        if !(4..=4096).contains(&self.min_level_side) {
            return bad(format!(
                "the coarsest level's side {} must be between 4 and 4096 pixels",
                self.min_level_side
            ));
        }
        if self.max_iterations == 0 || self.max_iterations > 10_000 {
            return bad(format!(
                "iterations {} must be between 1 and 10000",
                self.max_iterations
            ));
        }
        if self.stride == 0 || self.stride > 64 {
            return bad(format!("stride {} must be between 1 and 64", self.stride));
        }
        if !(self.tolerance.is_finite() && self.tolerance > 0.0 && self.tolerance < 1.0) {
            return bad(format!(
                "tolerance {} must be a positive number below 1 (e.g. 1e-5)",
                self.tolerance
            ));
        }
        let bp = self.band_pass;
        if !(bp.sigma_fine > 0.0 && bp.sigma_coarse > bp.sigma_fine && bp.sigma_coarse <= 64.0) {
            return bad(format!(
                "band-pass σ {} and {} need 0 < fine σ < coarse σ ≤ 64",
                bp.sigma_fine, bp.sigma_coarse
            ));
        }
        let finite = |v: f64, lo: f64, hi: f64| v.is_finite() && (lo..=hi).contains(&v);
        if !finite(self.initial_damping, 1e-12, 1e6) {
            return bad(format!(
                "initial damping {} must be between 1e-12 and 1e6",
                self.initial_damping
            ));
        }
        if !finite(self.step_tolerance_px, 0.0, 100.0) {
            return bad(format!(
                "step tolerance {} px must be between 0 and 100",
                self.step_tolerance_px
            ));
        }
        if !finite(self.max_step_deg, 0.0, 180.0) {
            return bad(format!(
                "largest step {}° must be 0 (no limit) or up to 180",
                self.max_step_deg
            ));
        }
        if !finite(self.focal_sweep, 0.0, 0.9) {
            return bad(format!(
                "focal sweep {} must be between 0 (off) and 0.9",
                self.focal_sweep
            ));
        }
        if !finite(self.huber, 0.0, 1e3) {
            return bad(format!(
                "huber {} must be 0 (least squares) or a positive multiple of σ",
                self.huber
            ));
        }
        if !finite(self.search_range_deg, 0.0, 45.0) {
            return bad(format!(
                "search range {}° must be between 0 (off) and 45",
                self.search_range_deg
            ));
        }
        if !finite(self.fov_uncertainty, 0.0, 1.0) {
            return bad(format!(
                "field-of-view uncertainty {} must be between 0 (trust it) and 1 (a factor of 2)",
                self.fov_uncertainty
            ));
        }
        if self.per_photo_focal
            && (self.intrinsics == IntrinsicsMode::Fixed || self.refine_principal_point)
        {
            return bad(
                "per-photo focal lengths are refined with the intrinsics and a fixed \
                 principal point: use intrinsics joint or alternate, without principal-point \
                 refinement"
                    .into(),
            );
        }
        Ok(())
    }
}
