//! The verdict on an alignment, as the camera model carries it: whether the cameras can be
//! trusted (`Good`), may be wrong (`Doubtful`) or are wrong (`Failed`), and the reasons, each
//! naming the photos and pairs concerned with a suggestion in a photographer's words. The stage
//! that reaches it is [`crate::pipeline::verdict`]; `cameras.json` writes it as
//! `"verdict": {"status", "reasons": [{"code", "message", "photos", "pairs"}]}`.

/// How far the cameras can be trusted.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord)]
pub enum Status {
    /// Every check passed: the mosaic should look right.
    #[default]
    Good,
    /// Some check failed: look at the mosaic (and the reasons) before trusting it.
    Doubtful,
    /// The cameras are wrong or nothing could be checked.
    Failed,
}

impl Status {
    /// The name in `cameras.json` and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Status::Good => "good",
            Status::Doubtful => "doubtful",
            Status::Failed => "failed",
        }
    }

    /// The status named `s` (`None` for a name this version does not know).
    pub fn parse(s: &str) -> Option<Self> {
        [Status::Good, Status::Doubtful, Status::Failed]
            .into_iter()
            .find(|v| v.name() == s)
    }
}

/// What a reason is about (its `"code"`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ReasonCode {
    /// Photos the alignment left out.
    Unplaced,
    /// A placed photo whose overlaps all disagree: a wrong minimum, or not of this scene.
    PhotoMismatch,
    /// One pair disagrees while both photos agree with others.
    PairMismatch,
    /// Most overlaps disagree a little everywhere: not taken from one point.
    Parallax,
    /// The focal length is far from the one the EXIF gives.
    FocalVsExif,
    /// The lens distortion found is implausibly large.
    Lens,
    /// Photos whose overlaps carry almost no terms.
    WeakOverlap,
    /// Photos held too loosely for their place to be vouched for (rotation σ).
    Uncertain,
    /// Relative rotations that do not close around the loops of the pair graph.
    Loops,
    /// Nothing could be measured (no overlap, no figures).
    NoEvidence,
    /// The photos show one view: they all point the same way, or overlaps match pixel for
    /// pixel (copies of one photo).
    SameView,
    /// The field of view found from the photos is at an end of the range searched: they did not
    /// tell it.
    FocalAtLimit,
    /// The focal length is held by few overlaps: its uncertainty turns the photos against each
    /// other by more than the set can be vouched for at (a partial pan through a long lens).
    FocalWeak,
}

impl ReasonCode {
    /// Every code, for reading a file back.
    pub const ALL: [ReasonCode; 13] = [
        ReasonCode::Unplaced,
        ReasonCode::PhotoMismatch,
        ReasonCode::PairMismatch,
        ReasonCode::Parallax,
        ReasonCode::FocalVsExif,
        ReasonCode::Lens,
        ReasonCode::WeakOverlap,
        ReasonCode::Uncertain,
        ReasonCode::Loops,
        ReasonCode::NoEvidence,
        ReasonCode::SameView,
        ReasonCode::FocalAtLimit,
        ReasonCode::FocalWeak,
    ];

    /// The name in `cameras.json`.
    pub fn name(self) -> &'static str {
        match self {
            ReasonCode::Unplaced => "unplaced",
            ReasonCode::PhotoMismatch => "photo_mismatch",
            ReasonCode::PairMismatch => "pair_mismatch",
            ReasonCode::Parallax => "parallax",
            ReasonCode::FocalVsExif => "focal_vs_exif",
            ReasonCode::Lens => "lens",
            ReasonCode::WeakOverlap => "weak_overlap",
            ReasonCode::Uncertain => "uncertain",
            ReasonCode::Loops => "loops",
            ReasonCode::NoEvidence => "no_evidence",
            ReasonCode::SameView => "same_view",
            ReasonCode::FocalAtLimit => "focal_at_limit",
            ReasonCode::FocalWeak => "focal_weak",
        }
    }

    /// The code named `s`.
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|c| c.name() == s)
    }
}

/// One finding: what was measured and what to try, with the photos and pairs (by name).
#[derive(Clone, Debug, PartialEq)]
pub struct Reason {
    pub code: ReasonCode,
    /// What is wrong and what to try, in plain words.
    pub message: String,
    pub photos: Vec<String>,
    pub pairs: Vec<[String; 2]>,
}

/// The verdict: the worst severity of its reasons (`Good` without any), and notes: what the
/// user should know that does not put the panorama in doubt (a photo of another scene, rightly
/// left out), so that a good panorama is not shown under a warning.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Verdict {
    pub status: Status,
    pub reasons: Vec<Reason>,
    pub notes: Vec<Reason>,
}

impl Verdict {
    /// A verdict of these findings, each with the status it alone implies: the worst of them.
    /// A finding whose status is `Good` is a note.
    pub fn of(findings: Vec<(Status, Reason)>) -> Self {
        let (notes, reasons): (Vec<_>, Vec<_>) =
            findings.into_iter().partition(|f| f.0 == Status::Good);
        Self {
            status: reasons.iter().map(|f| f.0).max().unwrap_or(Status::Good),
            reasons: reasons.into_iter().map(|f| f.1).collect(),
            notes: notes.into_iter().map(|f| f.1).collect(),
        }
    }

    /// Whether every check passed.
    pub fn is_good(&self) -> bool {
        self.status == Status::Good
    }
}

/// One adjacent pair's figures at the end of an alignment (both directions, finest level
/// evaluated).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PairStats {
    /// The photos (indices into the camera set).
    pub images: [usize; 2],
    /// Terms (both directions) the alignment evaluated in the overlap.
    pub terms: u64,
    /// Normalised band-passed residual `Σe² / Σ(a² + b²)` over the overlap: ≈ 0 for photos that
    /// agree (noise and moving things apart), ≈ 1 for unrelated content (what the texture alone
    /// predicts), `None` without texture.
    pub nssd: Option<f64>,
    /// The same over the best-agreeing quarter of the overlap's tiles (texture-weighted): low
    /// when part of the overlap fits, even if the whole does not (parallax, moving things).
    pub nssd_best_tiles: Option<f64>,
    /// Each photo's own mean band-passed energy (`a²` per sample of it in the overlap): how
    /// much texture it brings to the two `nssd` figures (plain sky's is its noise, far below a
    /// textured photo's).
    pub texture: Option<[f64; 2]>,
}
