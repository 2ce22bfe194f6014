//! The verdict stage: after every alignment, whether its cameras can be trusted
//! ([`crate::cameras::Verdict`]), from evidence the alignment measured — never from how long it
//! ran or whether it converged. Each check below is one function and one reason code; the
//! figures they read:
//!
//! - `nssd` of a pair ([`PairStats`]): `Σe² / Σ(a² + b²)` of the band-passed luminance over the
//!   overlap. Photos that agree give ≈ 0 (noise, moving things), unrelated content ≈ 1 (what the
//!   texture alone predicts). A photo whose *best* pair is above [`MISMATCH`] (or far above the
//!   set's typical best) lines up with no neighbour: the wrong-minimum test of the coarse search's
//!   revisit, applied to the final cameras.
//! - `nssd_best_tiles`: the same over the best quarter of the overlap's tiles. When most pairs
//!   fit poorly overall but well in part, the photos disagree by depth: not taken from one point.
//! - `rotation_sigma_deg` ([`crate::align::Confidence`]): the RMS rotation error the curvature
//!   allows; above [`SIGMA_MAX_DEG`] a photo's place cannot be vouched for.
//! - `focal_spread_deg` ([`crate::align::Confidence::focal_spread_deg`]): how far the focal
//!   length's uncertainty, each overlap counted as one measurement, turns the photos against each
//!   other; above [`FOCAL_SPREAD_MAX_DEG`] the set's shape is held by f weakly.
//! - The focal length against the EXIF one, the lens distortion at the corner, the terms per
//!   photo against the median photo's, the loop closure (the local method's).
//!
//! The thresholds were set on synthetic sets with truth and the real sets
//! (`bench/verdict.py`, `docs/accuracy.md`).

use crate::align::{is_plain, mismatched_photos, plain_only, texture_floor};
use crate::cameras::{CameraSet, Method, PairStats, Reason, ReasonCode, Status, Verdict};
use crate::geometry::{Intrinsics, Lens};

pub use crate::align::{MISMATCH, MISMATCH_FACTOR, MISMATCH_FLOOR};

/// A pair (of photos that each agree with another neighbour) whose `nssd` is above this, and
/// above [`PAIR_FACTOR`] × the median pair's, and whose best tiles fit no better than this
/// either, disagrees: a wrong order or a wrong minimum. (Real
/// sets with moving water have pairs at 0.2–0.4 that agree; a wrong overlap is at ≈ 1.)
pub const PAIR_MISMATCH: f64 = 0.5;
pub const PAIR_FACTOR: f64 = 2.0;

/// A pair above this disagrees whatever the others do (unrelated content is at ≈ 1).
pub const PAIR_UNRELATED: f64 = 0.85;

/// Most pairs above this `nssd` while their best tiles fit ([`PARALLAX_TILES`]): parallax.
pub const PARALLAX_NSSD: f64 = 0.35;
pub const PARALLAX_TILES: f64 = 0.15;

/// The focal length may differ from the EXIF one by this fraction (EXIF rounds the focal
/// length to a millimetre, and zoom lenses report the nominal one).
pub const FOCAL_TOLERANCE: f64 = 0.05;

/// An EXIF focal length this many times longer or shorter than the one found describes the
/// photo at another size (a reduced copy whose EXIF kept the original's sensor figures and no
/// pixel dimensions): not evidence. A wrong fit does not change the focal length that much.
pub const FOCAL_OTHER_SIZE: f64 = 1.4;

/// Largest plausible radial displacement at the image corner, as a fraction of the radius
/// (`|k1 r² + k2 r⁴|` at the corner: ordinary lenses stay below a few per cent).
pub const LENS_MAX: f64 = 0.06;

/// A photo with fewer terms than this fraction of the median photo's barely overlaps.
pub const WEAK_TERMS: f64 = 0.03;

/// A photo held more loosely than this (degrees, 1σ) cannot be vouched for at 0.1°.
pub const SIGMA_MAX_DEG: f64 = 0.05;

/// Largest turn between two photos, degrees, that the focal length's uncertainty may allow in a
/// trusted set (`focal_spread_deg`): the bar of [`SIGMA_MAX_DEG`] for one photo's place.
pub const FOCAL_SPREAD_MAX_DEG: f64 = SIGMA_MAX_DEG;
/// …and above this many pixels at the photos' own scale: a spread of a pixel or two between the
/// panorama's ends is not seen in it.
pub const FOCAL_SPREAD_MAX_PX: f64 = 2.0;

/// Largest loop closure gap of a trusted set, degrees.
pub const LOOP_MAX_DEG: f64 = 0.5;

/// Photos whose rotations all lie within this fraction of the field of view of one another
/// show one view, not a panorama (copies of one photo, or no turn between shots).
pub const SAME_VIEW_FOV: f64 = 0.02;

/// An overlap whose `nssd` is below this matches pixel for pixel: two copies of one photo
/// (different photos differ at least by their noise and the resampling, ≥ 1e-3 on every set).
pub const IDENTICAL_NSSD: f64 = 1e-6;

/// A field of view found within this fraction of an end of the range the placement searched
/// ([`crate::init::auto::FOV_SEARCHED_DEG`]) was not found: the search ran into its end.
pub const FOV_AT_LIMIT: f64 = 0.005;

/// What the alignment itself does not know: the EXIF focal length (pixels of photo 0's size),
/// when the photos carry one, and the fisheye their EXIF names ([`crate::pipeline::codec`]'s
/// `exif_lens`), with the tag that named it.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Evidence {
    pub exif_focal_px: Option<f64>,
    pub exif_fisheye: Option<String>,
}

/// The verdict on `cams` (an alignment's result, with its report) given `evidence`.
pub fn verdict(cams: &CameraSet, evidence: &Evidence) -> Verdict {
    let mut found = Vec::new();
    let mismatched = photo_mismatches(cams, &mut found);
    found.extend(unplaced(cams));
    found.extend(no_evidence(cams));
    found.extend(pair_mismatches(cams, &mismatched));
    found.extend(parallax(cams));
    found.extend(focal_vs_exif(cams, evidence));
    found.extend(lens(cams));
    found.extend(lens_vs_exif(cams, evidence));
    found.extend(weak_overlap(cams));
    found.extend(uncertain(cams, &mismatched));
    found.extend(loops(cams));
    found.extend(same_view(cams));
    found.extend(focal_at_limit(cams));
    found.extend(focal_weak(cams));
    Verdict::of(found)
}

/// `cams` with its verdict in the report.
pub fn with_verdict(mut cams: CameraSet, evidence: &Evidence) -> CameraSet {
    cams.report.verdict = Some(verdict(&cams, evidence));
    cams
}

/// The verdict in plain words, one line per reason (as the CLI prints it).
pub fn verdict_lines(v: &Verdict) -> Vec<String> {
    let mut out = vec![format!("verdict: {}", v.status.name())];
    out.extend(v.reasons.iter().map(|r| format!("  - {}", r.message)));
    out.extend(v.notes.iter().map(|r| format!("  note: {}", r.message)));
    out
}

type Finding = (Status, Reason);

fn reason(
    code: ReasonCode,
    message: String,
    photos: Vec<String>,
    pairs: Vec<[String; 2]>,
) -> Reason {
    Reason {
        code,
        message,
        photos,
        pairs,
    }
}

/// "a, b and c" of photo names.
fn listed(names: &[String]) -> String {
    match names {
        [] => String::new(),
        [one] => one.clone(),
        [init @ .., last] => format!("{} and {last}", init.join(", ")),
    }
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied()
}

/// The pairs with figures (both photos placed, texture in the overlap).
fn measured(cams: &CameraSet) -> impl Iterator<Item = (&PairStats, f64)> {
    cams.report
        .pairs
        .iter()
        .filter_map(|p| p.nssd.map(|v| (p, v)))
        .filter(|(p, _)| p.images.iter().all(|&i| i < cams.images.len()))
}

/// Photos whose best pair lines up no better than unrelated content (returns their indices;
/// the measure is [`crate::align::mismatched_photos`], the one the aligner leaves photos out by).
fn photo_mismatches(cams: &CameraSet, found: &mut Vec<Finding>) -> Vec<usize> {
    let Some(m) = mismatched_photos(cams.images.len(), &cams.report.pairs) else {
        return Vec::new();
    };
    let bad: Vec<usize> = m.photos.iter().map(|p| p.0).collect();
    let (worst, typical) = (m.photos.iter().map(|p| p.1).fold(0.0, f64::max), m.typical);
    let names: Vec<String> = bad.iter().map(|&i| cams.images[i].name.clone()).collect();
    let placed = cams.images.iter().filter(|e| e.is_placed()).count();
    let severity = if m.most_of(placed) {
        Status::Failed
    } else {
        Status::Doubtful
    };
    let message = format!(
        "{} line{} up with no neighbour (overlap residual up to {:.0} % of unrelated content's; \
         the photos here typically {:.0} %): the alignment found a wrong fit. Check the order \
         of the photos, or try rough grid accuracy (--search-range 10); a photo of another \
         scene does not belong{}",
        listed(&names),
        if names.len() == 1 { "s" } else { "" },
        100.0 * worst,
        100.0 * typical,
        wrong_lens_advice(cams)
    );
    found.push((
        severity,
        reason(ReasonCode::PhotoMismatch, message, names, vec![]),
    ));
    bad
}

/// Photos the alignment left out: those too plain to match (sky, haze: the mosaic has a gap),
/// strangers (nothing in them matches the others: a photo of another scene, rightly left out)
/// and the others (no neighbour to line up with), each group with its words. Strangers are a
/// note, not a doubt on the panorama, while most photos were placed: the placed photos' own
/// checks say whether those fit. The technical reason stays in each photo's `unplaced_reason`.
fn unplaced(cams: &CameraSet) -> Vec<Finding> {
    type Entries<'a> = Vec<&'a crate::cameras::CameraEntry>;
    let out: Entries = cams.images.iter().filter(|e| !e.is_placed()).collect();
    if out.is_empty() {
        return Vec::new();
    }
    let severity = if 2 * out.len() >= cams.images.len() {
        Status::Failed
    } else {
        Status::Doubtful
    };
    let why = |e: &crate::cameras::CameraEntry| e.placement.reason().unwrap_or("").to_string();
    let is_plain = |e: &crate::cameras::CameraEntry| {
        let r = why(e);
        r.contains("texture") || r.contains("detail")
    };
    // (Half the set or more left out is no stranger: the set failed, said as before.)
    let is_stranger = |e: &crate::cameras::CameraEntry| {
        let r = why(e);
        severity != Status::Failed
            && (r.starts_with("no other photo shares") || r.contains("fit no camera turning"))
    };
    let (plain, rest): (Entries, Entries) = out.iter().partition(|e| is_plain(e));
    let (strangers, other): (Entries, Entries) = rest.iter().partition(|e| is_stranger(e));
    let names = |g: &Entries| g.iter().map(|e| e.name.clone()).collect::<Vec<String>>();
    let mut found = Vec::new();
    if !strangers.is_empty() {
        let n = names(&strangers);
        let one = n.len() == 1;
        let message = format!(
            "{} {} not belong to this panorama and {} left out: nothing in {} matches the other \
             photos (if {} {} belong, take a photo that overlaps both {} and the others)",
            listed(&n),
            if one { "does" } else { "do" },
            if one { "was" } else { "were" },
            if one { "it" } else { "them" },
            if one { "it" } else { "they" },
            if one { "does" } else { "do" },
            if one { "it" } else { "them" },
        );
        found.push((
            Status::Good,
            reason(ReasonCode::Unplaced, message, n, vec![]),
        ));
    }
    let groups = [
        (
            plain,
            "it has too little detail to be placed: the mosaic has a gap there (include some \
             horizon or scenery in each photo)",
            "they have too little detail to be placed: the mosaic has gaps there (include some \
             horizon or scenery in each photo)",
        ),
        (
            other,
            "if it belongs, check the order of the photos or try rough grid accuracy; \
             otherwise this photo does not seem to belong to this panorama",
            "if they belong, check the order of the photos or try rough grid accuracy; \
             otherwise these photos do not seem to belong to this panorama",
        ),
    ];
    let parts: Vec<String> = groups
        .iter()
        .filter(|g| !g.0.is_empty())
        .map(|(group, one, many)| {
            let n = names(group);
            let whys: Vec<String> = group
                .iter()
                .map(|e| format!("{}: {}", e.name, why(e)))
                .collect();
            format!(
                "{} left out of the mosaic ({}): {}",
                listed(&n),
                whys.join("; "),
                if n.len() == 1 { one } else { many }
            )
        })
        .collect();
    if !parts.is_empty() {
        let n: Vec<String> = out
            .iter()
            .filter(|e| is_plain(e) || !is_stranger(e))
            .map(|e| e.name.clone())
            .collect();
        found.push((
            severity,
            reason(ReasonCode::Unplaced, parts.join(". "), n, vec![]),
        ));
    }
    found
}

/// A global alignment of two or more placed photos with no pair measured.
fn no_evidence(cams: &CameraSet) -> Option<Finding> {
    let placed = cams.images.iter().filter(|e| e.is_placed()).count();
    let global = cams.report.method == Some(Method::Global);
    (global && placed >= 2 && measured(cams).next().is_none()).then(|| {
        let message = "no overlap between the photos could be measured: nothing says the \
                       cameras are right. Check that the photos overlap (about a third of each) \
                       and the field of view"
            .to_string();
        (
            Status::Failed,
            reason(ReasonCode::NoEvidence, message, vec![], vec![]),
        )
    })
}

/// The pairs by the names of their photos, and those photos (sorted, once each).
fn named<'a>(
    cams: &CameraSet,
    pairs: impl Iterator<Item = &'a PairStats>,
) -> (Vec<[String; 2]>, Vec<String>) {
    let name = |i: usize| cams.images[i].name.clone();
    let pairs: Vec<[String; 2]> = pairs
        .map(|p| [name(p.images[0]), name(p.images[1])])
        .collect();
    let mut photos: Vec<String> = pairs.iter().flatten().cloned().collect();
    photos.sort();
    photos.dedup();
    (pairs, photos)
}

/// Pairs that disagree while both photos agree with other neighbours (plain on plain, sky
/// against sky, is not judged: `align::is_plain`).
fn pair_mismatches(cams: &CameraSet, mismatched: &[usize]) -> Option<Finding> {
    let typical = median(measured(cams).map(|(_, v)| v).collect())?;
    let limit = PAIR_MISMATCH.max(PAIR_FACTOR * typical).min(PAIR_UNRELATED);
    let floor = texture_floor(cams.images.len(), &cams.report.pairs);
    let bad: Vec<(&PairStats, f64)> = measured(cams)
        .filter(|(p, v)| {
            *v > limit
                && p.nssd_best_tiles.unwrap_or(f64::INFINITY) > PAIR_MISMATCH
                && !is_plain(p, floor)
                && !p.images.iter().any(|i| mismatched.contains(i))
        })
        .collect();
    if bad.is_empty() {
        return None;
    }
    let (pairs, photos) = named(cams, bad.iter().map(|b| b.0));
    let said: Vec<String> = pairs.iter().map(|[a, b]| format!("{a}–{b}")).collect();
    let message = format!(
        "the overlap{} of {} disagree{} (residual up to {:.0} % of unrelated content's, typical \
         {:.0} %): check the order of these photos, or try rough grid accuracy",
        if bad.len() == 1 { "" } else { "s" },
        listed(&said),
        if bad.len() == 1 { "s" } else { "" },
        100.0 * bad.iter().map(|b| b.1).fold(0.0, f64::max),
        100.0 * typical
    );
    Some((
        Status::Doubtful,
        reason(ReasonCode::PairMismatch, message, photos, pairs),
    ))
}

/// Most overlaps fit poorly as a whole but well in part: the photos disagree by depth.
fn parallax(cams: &CameraSet) -> Option<Finding> {
    let pairs: Vec<(&PairStats, f64)> = measured(cams).collect();
    if pairs.len() < 2 {
        return None;
    }
    let split: Vec<&(&PairStats, f64)> = pairs
        .iter()
        .filter(|(p, v)| {
            *v > PARALLAX_NSSD && p.nssd_best_tiles.is_some_and(|t| t < PARALLAX_TILES)
        })
        .collect();
    if 2 * split.len() <= pairs.len() {
        return None;
    }
    let (pair_names, photos) = named(cams, split.iter().map(|s| s.0));
    let message = format!(
        "{} of {} overlaps line up in part only (nearby and distant things disagree): the \
         photos do not seem to be taken from one point. Turn the camera about the lens, without \
         walking between shots; a flat document scanned in pieces cannot be stitched as a \
         panorama",
        split.len(),
        pairs.len()
    );
    Some((
        Status::Doubtful,
        reason(ReasonCode::Parallax, message, photos, pair_names),
    ))
}

/// The focal length against the EXIF one.
fn focal_vs_exif(cams: &CameraSet, evidence: &Evidence) -> Option<Finding> {
    let exif = evidence
        .exif_focal_px
        .filter(|f| f.is_finite() && *f > 0.0)?;
    let f = cams.intrinsics.f;
    let off = f / exif - 1.0;
    let other_size = !(1.0 / FOCAL_OTHER_SIZE..FOCAL_OTHER_SIZE).contains(&(f / exif));
    (off.abs() > FOCAL_TOLERANCE && !other_size).then(|| {
        let message = format!(
            "the focal length found, {f:.0} px, is {:.0} % {} than the photos' EXIF gives \
             ({exif:.0} px): a wrong fit, or a cropped or converted photo. Try rough grid \
             accuracy, or give the field of view",
            100.0 * off.abs(),
            if off < 0.0 { "shorter" } else { "longer" }
        );
        (
            Status::Doubtful,
            reason(ReasonCode::FocalVsExif, message, vec![], vec![]),
        )
    })
}

/// The lens the photos' EXIF names: said in a note, and when the photos were aligned as
/// rectilinear anyway (`--lens` is never overridden), the note says how to use it.
fn lens_vs_exif(cams: &CameraSet, evidence: &Evidence) -> Option<Finding> {
    let why = evidence.exif_fisheye.as_ref()?;
    let lens = cams.intrinsics.lens;
    let message = if lens.is_rectilinear() {
        format!(
            "the photos' EXIF ({why}) names a fisheye lens, but they were aligned through an \
             ordinary (rectilinear) one: if they are from a fisheye, give --lens fisheye (or \
             equisolid, stereographic)"
        )
    } else {
        format!("a fisheye lens, as the photos' EXIF says ({why}): aligned through --lens {lens}")
    };
    Some((
        Status::Good,
        reason(ReasonCode::Lens, message, vec![], vec![]),
    ))
}

/// Lens distortion larger than ordinary lenses have.
fn lens(cams: &CameraSet) -> Option<Finding> {
    let k = &cams.intrinsics;
    let first = cams.images.first()?;
    let r2 =
        ((first.width as f64 / 2.0).powi(2) + (first.height as f64 / 2.0).powi(2)) / (k.f * k.f);
    let corner = k.k1 * r2 + k.k2 * r2 * r2;
    (corner.abs() > LENS_MAX).then(|| {
        let fisheye = closest_fisheye(k, first.width, first.height)
            .map(|l| {
                format!(
                    "; a barrel this strong is what a fisheye lens shows: if it is one, give \
                     --lens {l} (the projection closest to the one found)"
                )
            })
            .unwrap_or_default();
        let message = format!(
            "the lens distortion found moves the corners by {:.0} % (k1 = {:.3}): more than \
             ordinary lenses, a sign of a wrong fit. Try rough grid accuracy, or \
             --distortion none for a lens without distortion{fisheye}",
            100.0 * corner.abs(),
            k.k1
        );
        (
            Status::Doubtful,
            reason(ReasonCode::Lens, message, vec![], vec![]),
        )
    })
}

/// The advice for a fit that may be through the wrong lens: a rectilinear fit whose barrel
/// looks like a fisheye ([`closest_fisheye`]) or whose field of view across the longer side is
/// beyond 100° (a fisheye's, seldom an ordinary lens's) names the lens to give; else nothing.
fn wrong_lens_advice(cams: &CameraSet) -> String {
    let k = &cams.intrinsics;
    let Some(first) = cams.images.first() else {
        return String::new();
    };
    if !k.lens.is_rectilinear() {
        return String::new();
    }
    let wide = k.hfov_deg(first.width.max(first.height)) > 100.0;
    match closest_fisheye(k, first.width, first.height) {
        Some(l) => format!(
            ". The lens found bends like a {l} fisheye: if the photos are from a fisheye, \
             give --lens {l}"
        ),
        None if wide => ". The field of view found is a fisheye's: if the photos are from a \
                         fisheye, give --lens fisheye (or equisolid, stereographic)"
            .to_string(),
        None => String::new(),
    }
}

/// For a rectilinear fit with barrel distortion (k1 < 0): the fisheye projection whose radius
/// `f' L(θ)` (best f' by least squares) is closest to the one found, `f D(tan θ)`, over the
/// angles off the axis out to the photo's corner, when it is closer than the fit's own pinhole
/// part is. `None` for a fisheye already, or without barrel.
pub fn closest_fisheye(k: &Intrinsics, width: usize, height: usize) -> Option<Lens> {
    if !k.lens.is_rectilinear() || k.k1 >= 0.0 {
        return None;
    }
    let corner = (width as f64 / 2.0).hypot(height as f64 / 2.0) / k.f;
    // The radii found, at undistorted radii up to the corner's (below the fold).
    let top = k.undistort(glam::DVec2::new(corner, 0.0))?.x;
    let samples: Vec<(f64, f64)> = (1..=32)
        .map(|i| {
            let ru = top * i as f64 / 32.0;
            (ru.atan(), ru * k.radial_factor(ru * ru))
        })
        .collect();
    let misfit = |l: Lens| {
        let (mut num, mut den) = (0.0, 0.0);
        for &(t, rd) in &samples {
            num += rd * l.radius(t);
            den += l.radius(t) * l.radius(t);
        }
        let s = num / den;
        samples
            .iter()
            .map(|&(t, rd)| (rd - s * l.radius(t)).powi(2))
            .sum::<f64>()
    };
    let pinhole = misfit(Lens::Rectilinear);
    Lens::ALL[1..]
        .iter()
        .map(|&l| (l, misfit(l)))
        .filter(|&(_, m)| m < 0.25 * pinhole)
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(l, _)| l)
}

/// Placed photos whose overlaps carry almost no terms.
fn weak_overlap(cams: &CameraSet) -> Option<Finding> {
    let terms: Vec<(String, u64)> = cams
        .images
        .iter()
        .filter(|e| e.is_placed() && !shaded(cams, e))
        .filter_map(|e| e.stats.as_ref().map(|s| (e.name.clone(), s.overlap_terms)))
        .collect();
    let typical = median(terms.iter().map(|t| t.1 as f64).collect())?;
    let names: Vec<String> = terms
        .into_iter()
        .filter(|t| (t.1 as f64) < WEAK_TERMS * typical)
        .map(|t| t.0)
        .collect();
    (!names.is_empty()).then(|| {
        let message = format!(
            "{} barely overlap{} the other photos (under {:.0} % of a typical photo's overlap): \
             {} place rests on very little. Take the photos with about a third overlapping",
            listed(&names),
            if names.len() == 1 { "s" } else { "" },
            100.0 * WEAK_TERMS,
            if names.len() == 1 { "its" } else { "their" }
        );
        (
            Status::Doubtful,
            reason(ReasonCode::WeakOverlap, message, names, vec![]),
        )
    })
}

/// Placed photos held too loosely to vouch for (the mismatched ones are reported already):
/// a large rotation σ, or overlaps that are all plain on both sides (`align::is_plain`: then
/// the σ, from noise against noise, means nothing, and neither does the residual), or placed by
/// their brightness alone (`report.placed_by_shading`).
fn uncertain(cams: &CameraSet, mismatched: &[usize]) -> Option<Finding> {
    let plain = plain_only(cams.images.len(), &cams.report.pairs);
    let candidates = || {
        cams.images
            .iter()
            .enumerate()
            .filter(|(i, e)| e.is_placed() && !mismatched.contains(i))
    };
    let loose: Vec<(String, f64)> = candidates()
        .filter(|(i, _)| !plain[*i])
        .filter_map(|(_, e)| {
            let s = e.stats.as_ref()?.rotation_sigma_deg?;
            (s > SIGMA_MAX_DEG).then(|| (e.name.clone(), s))
        })
        .collect();
    let bare: Vec<String> = candidates()
        .filter(|(i, e)| plain[*i] && !shaded(cams, e))
        .map(|(_, e)| e.name.clone())
        .collect();
    let by_brightness: Vec<String> = candidates()
        .filter(|(_, e)| shaded(cams, e))
        .map(|(_, e)| e.name.clone())
        .collect();
    if loose.is_empty() && bare.is_empty() && by_brightness.is_empty() {
        return None;
    }
    let is = |n: usize| if n == 1 { "is" } else { "are" };
    let sits = |n: usize| if n == 1 { "it sits" } else { "they sit" };
    let mut said = Vec::new();
    if !loose.is_empty() {
        let names: Vec<String> = loose.iter().map(|l| l.0.clone()).collect();
        said.push(format!(
            "{} {} held loosely (rotation uncertain by up to {:.2}°): little texture in the \
             overlaps",
            listed(&names),
            is(names.len()),
            loose.iter().map(|l| l.1).fold(0.0, f64::max)
        ));
    }
    if !bare.is_empty() {
        said.push(format!(
            "{} {} held by nothing in the pixels: only plain sky (or a plain wall) in every \
             overlap, so nothing confirms where {}",
            listed(&bare),
            is(bare.len()),
            sits(bare.len())
        ));
    }
    if !by_brightness.is_empty() {
        said.push(format!(
            "{} {} placed by the brightness of the sky alone (no detail to match): where {} is \
             only approximate, to about a degree",
            listed(&by_brightness),
            is(by_brightness.len()),
            sits(by_brightness.len())
        ));
    }
    let names: Vec<String> = loose
        .iter()
        .map(|l| l.0.clone())
        .chain(bare)
        .chain(by_brightness)
        .collect();
    let message = format!(
        "{}. The mosaic may show a seam there; more overlap or a more textured view helps",
        said.join("; ")
    );
    Some((
        Status::Doubtful,
        reason(ReasonCode::Uncertain, message, names, vec![]),
    ))
}

/// Whether photo `e` was placed by its brightness alone (`report.placed_by_shading`).
fn shaded(cams: &CameraSet, e: &crate::cameras::CameraEntry) -> bool {
    cams.report.placed_by_shading.contains(&e.name)
}

/// Relative rotations that do not close around the loops (the local method's chain).
fn loops(cams: &CameraSet) -> Option<Finding> {
    let l = cams.report.loops?;
    (l.gap_deg_max > LOOP_MAX_DEG).then(|| {
        let message = format!(
            "the pairwise rotations do not close around the loops (gap up to {:.2}°, {:.0} px): \
             some pair is wrong. Try the global method, or check the order of the photos",
            l.gap_deg_max, l.gap_px_max
        );
        (
            Status::Doubtful,
            reason(ReasonCode::Loops, message, vec![], vec![]),
        )
    })
}

/// The photos show one view: every placed photo points the same way (failed: nothing to stitch),
/// or some overlaps match pixel for pixel (copies of one photo: doubtful, they add nothing).
fn same_view(cams: &CameraSet) -> Option<Finding> {
    let placed: Vec<usize> = (0..cams.images.len())
        .filter(|&i| cams.images[i].is_placed())
        .collect();
    let &first = placed.first()?;
    let e0 = &cams.images[first];
    let fov = cams.intrinsics.hfov_deg(e0.width.max(e0.height));
    let apart = |i: usize| {
        let (a, b) = (cams.images[first].q, cams.images[i].q);
        let dot = (a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3]).abs();
        2.0 * dot.min(1.0).acos().to_degrees()
    };
    let spread = placed.iter().map(|&i| apart(i)).fold(0.0, f64::max);
    if placed.len() >= 2 && spread.is_finite() && spread <= SAME_VIEW_FOV * fov {
        let message = format!(
            "all {} photos point the same way (within {:.2}°): they are copies of one photo, or \
             were taken without turning the camera. A panorama needs the camera turned between \
             shots, each photo overlapping the next by about a third",
            placed.len(),
            spread
        );
        let names = placed
            .iter()
            .map(|&i| cams.images[i].name.clone())
            .collect();
        return Some((
            Status::Failed,
            reason(ReasonCode::SameView, message, names, vec![]),
        ));
    }
    let copies: Vec<&PairStats> = measured(cams)
        .filter(|(p, v)| *v < IDENTICAL_NSSD && p.texture.is_some_and(|t| t[0].min(t[1]) > 0.0))
        .map(|(p, _)| p)
        .collect();
    if copies.is_empty() {
        return None;
    }
    let (pairs, photos) = named(cams, copies.into_iter());
    let said: Vec<String> = pairs.iter().map(|[a, b]| format!("{a} and {b}")).collect();
    let message = format!(
        "{} match pixel for pixel where they overlap: copies of one photo. Keep one of each",
        listed(&said)
    );
    Some((
        Status::Doubtful,
        reason(ReasonCode::SameView, message, photos, pairs),
    ))
}

/// The field of view found from the photos alone at an end of the range the placement searched:
/// the photos did not tell it (the search stopped at its end), so neither the focal length nor
/// the places built on it can be vouched for.
fn focal_at_limit(cams: &CameraSet) -> Option<Finding> {
    let p = cams.report.placement.as_ref()?;
    if p.fov_source != crate::pipeline::start::FOV_FOUND {
        return None;
    }
    let e0 = cams.images.first()?;
    let fov = (2.0 * (e0.width.max(e0.height) as f64 / (2.0 * p.focal)).atan()).to_degrees();
    let (narrow, wide) = crate::init::auto::FOV_SEARCHED_DEG;
    let at = [narrow, wide]
        .into_iter()
        .find(|end| (fov / end - 1.0).abs() <= FOV_AT_LIMIT)?;
    let message = format!(
        "the field of view found from the photos, {fov:.1}°, is the end of the range searched \
         ({narrow}°–{wide}°): the photos did not tell it, so the focal length and the places \
         built on it are not vouched for. Give the field of view (--hfov DEG){}",
        if at == wide {
            ", and check that the photos are of one scene and overlap"
        } else {
            ""
        }
    );
    Some((
        Status::Doubtful,
        reason(ReasonCode::FocalAtLimit, message, vec![], vec![]),
    ))
}

/// A note (not a reason: the floor model behind the spread is not yet predictive across
/// content — it gives 0.13–0.15° on long-lens pans that are 0.04–0.17° off, and 0.34° on a
/// Jordan Pond capture that is 0.001° off): the focal length held by few overlaps
/// (`focal_spread_deg` above [`FOCAL_SPREAD_MAX_DEG`] and [`FOCAL_SPREAD_MAX_PX`] pixels):
/// a longer focal length with smaller turns between the photos fits them nearly as well, so the
/// panorama's ends may be turned against each other although every seam lines up.
fn focal_weak(cams: &CameraSet) -> Option<Finding> {
    let r = &cams.report;
    let spread = r.focal_spread_deg.filter(|s| s.is_finite())?;
    let f = cams.intrinsics.f;
    let pixel_deg = if f > 0.0 { (1.0 / f).to_degrees() } else { 0.0 };
    if spread <= FOCAL_SPREAD_MAX_DEG.max(FOCAL_SPREAD_MAX_PX * pixel_deg) {
        return None;
    }
    let pct = r
        .focal_floor_sigma_px
        .filter(|s| s.is_finite() && f > 0.0)
        .map(|s| format!(" (uncertain by about {:.2} %)", 100.0 * s / f))
        .unwrap_or_default();
    let message = format!(
        "the focal length is held by few overlaps{pct}: a slightly longer or shorter one with the \
         photos turned a little less or more apart fits them almost as well, so the ends of the \
         panorama may be off by up to {spread:.2}° against each other although every seam lines \
         up (usual for a partial pan with a long lens). Give the field of view if you know it \
         exactly (--hfov DEG with --fix-focal), or add photos that close the circle or another \
         row"
    );
    Some((
        Status::Good,
        reason(ReasonCode::FocalWeak, message, vec![], vec![]),
    ))
}

#[cfg(test)]
#[path = "verdict_tests.rs"]
mod tests;
