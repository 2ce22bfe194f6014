//! What an alignment reports next to the cameras: per photo how well its overlaps agree, and for
//! the run its figures, loop closure, and what the coarse search or the local method found.
//! `cameras.json` carries all of it ([`crate::formats`]); a camera set read from a file keeps what
//! the file said.

/// Which method produced the cameras.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Method {
    /// All rotations and the intrinsics refined together (the default).
    Global,
    /// Pairwise homographies chained along a spanning tree (the baseline).
    Local,
}

impl Method {
    /// The name used on the command line and in `cameras.json`.
    pub fn name(self) -> &'static str {
        match self {
            Method::Global => "global",
            Method::Local => "local",
        }
    }
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Method {
    type Err = crate::error::Error;
    fn from_str(s: &str) -> crate::error::Result<Self> {
        match s {
            "global" => Ok(Method::Global),
            "local" => Ok(Method::Local),
            m => Err(crate::error::Error::BadOption(format!(
                "method '{m}': use global or local"
            ))),
        }
    }
}

/// One photo's figures at the end of an alignment.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PhotoStats {
    /// RMS of the band-passed residual over the photo's overlaps.
    pub residual_rms: f64,
    /// Number of terms (both directions) involving the photo.
    pub overlap_terms: u64,
    /// Little information constrains its rotation (textureless overlap).
    pub weakly_constrained: bool,
    /// No registered pair reaches it (the local method): it keeps its initial rotation.
    pub unreachable: bool,
    /// The RMS rotation error (degrees) the alignment's curvature allows, gauge = the base photo
    /// ([`crate::align::Confidence`]); `None` for the base and held photos.
    pub rotation_sigma_deg: Option<f64>,
}

/// Loop closure: how far the relative rotations composed around each independent cycle of the
/// pair graph are from the identity (0 for the global method, by construction).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LoopReport {
    /// Independent cycles.
    pub count: usize,
    /// Largest closure angle, degrees.
    pub gap_deg_max: f64,
    /// Largest seam displacement at a closing pair, pixels.
    pub gap_px_max: f64,
}

/// What the revisit after the first pass changed (names of photos).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RevisitSummary {
    pub admitted: Vec<String>,
    pub resected: Vec<String>,
    pub weak: Vec<String>,
    pub first_pass_kept: bool,
}

/// The coarse search's findings ([`crate::init::coarse`]).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CoarseSummary {
    pub pairs_searched: usize,
    pub pairs_significant: usize,
    pub pairs_consistent: usize,
    pub focal: f64,
    pub wall_s: f64,
    pub revisit: RevisitSummary,
}

/// A pair the local method could not register.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FailedPair {
    pub images: [String; 2],
    pub reason: String,
}

/// The local method's findings ([`crate::init::local`]).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LocalSummary {
    /// Szeliski–Shum focal length from the homographies, when estimated.
    pub focal_estimate: Option<f64>,
    pub failed_pairs: Vec<FailedPair>,
    pub unreachable_images: Vec<String>,
}

/// How the photos were placed from the photos alone ([`crate::init::auto`]).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PlacementSummary {
    /// The focal length found (pixels of photo 0's size).
    pub focal: f64,
    /// Where the field of view came from: EXIF tags, "given", or "found from the photos".
    pub fov_source: String,
    /// Pairs with a consistent homography, and those kept in the solution.
    pub pairs_matched: usize,
    pub pairs_kept: usize,
    /// The photo whose camera frame the placement used as the world frame.
    pub root: usize,
    /// Wall seconds of the placement (0 in wasm).
    pub wall_s: f64,
}

/// The run's figures (every field `None` or empty before an alignment).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct AlignReport {
    pub method: Option<Method>,
    /// LM iterations over all levels and passes.
    pub iterations: Option<usize>,
    /// Pyramid levels.
    pub levels: Option<usize>,
    pub terms_evaluated: Option<u64>,
    /// Mean squared (robust) residual per term at the end.
    pub objective: Option<f64>,
    /// Fraction of terms the Huber loss down-weighted at the end.
    pub robust_downweighted: Option<f64>,
    /// Fraction of samples the photometric estimate down-weighted.
    pub photometric_downweighted: Option<f64>,
    /// Wall seconds of the alignment.
    pub wall_s: Option<f64>,
    /// σ of the shared focal length, pixels ([`crate::align::Confidence`]).
    pub focal_sigma_px: Option<f64>,
    /// σ of the focal length with each overlap counted as one measurement, pixels
    /// ([`crate::align::Confidence::focal_floor_sigma_px`]).
    pub focal_floor_sigma_px: Option<f64>,
    /// How far (degrees) that focal length error turns the photos against each other
    /// ([`crate::align::Confidence::focal_spread_deg`]): above a few hundredths, f holds the set's
    /// shape weakly.
    pub focal_spread_deg: Option<f64>,
    /// The residuals' correlation area (pixels) the σ are scaled by.
    pub residual_correlation_area: Option<f64>,
    pub loops: Option<LoopReport>,
    pub coarse: Option<CoarseSummary>,
    pub local: Option<LocalSummary>,
    pub placement: Option<PlacementSummary>,
    /// The photos left out that a search of the whole sphere against the aligned ones placed
    /// again at the end (names; `"relocated"` in cameras.json).
    pub relocated: Vec<String>,
    /// Plain photos (sky with no detail) placed by their brightness alone, approximately, and
    /// not refined by the detail (names; `"placed_by_shading"` in cameras.json).
    pub placed_by_shading: Vec<String>,
    /// Wall seconds of the checks at the end (the σ and the pair figures the verdict weighs;
    /// natively).
    pub check_wall_s: Option<f64>,
    /// Every adjacent pair's figures at the end (empty when not measured).
    pub pairs: Vec<super::PairStats>,
    /// The verdict on the cameras ([`crate::pipeline::verdict`]).
    pub verdict: Option<super::Verdict>,
}
