//! `cameras.json`, the interchange file (input and output), as a serialisation of
//! [`CameraSet`]:
//! `{"intrinsics": {"f", "cx", "cy", "k1"?, "k2"?}, "images": [{"name", "width", "height",
//! "q": [w, x, y, z]}], "adjacency"?: [[i, j], ...]}`. `q` follows [`crate::geometry::rotation`]
//! (world → camera); `cx`, `cy` are for the first image's size.
//!
//! Optional per image: `"f"`, `"cx"`, `"cy"` (its own intrinsics), `"gain"` (a number or
//! `[r, g, b]`), `"placed": false` with `"unplaced_reason"`, `"residual_rms"`, `"overlap_terms"`,
//! `"weakly_constrained"`, `"unreachable"`, `"normalised"`. Optional at the top: `"vignetting"`,
//! and an alignment's report ([`AlignReport`]): `"method"`, `"iterations"`, `"levels"`,
//! `"terms_evaluated"`, `"objective"`, `"robust_downweighted"`, `"photometric_downweighted"`,
//! `"wall_s"`, `"unplaced"`, `"loops"`, `"loop_gap_deg_max"`, `"loop_gap_px_max"`,
//! `"coarse_search"`, `"focal_estimate"`, `"failed_pairs"`, `"unreachable_images"`,
//! `"check_wall_s"` (the σ and pair figures' share of `"wall_s"`), `"relocated"` (the photos left
//! out that a search of the whole sphere placed again, by name), `"placed_by_shading"` (plain
//! photos placed by their brightness alone, approximately, by name), `"pair_stats"`
//! (`[{"pair": [i, j], "terms", "nssd", "nssd_best_tiles", "texture"}]`) and `"verdict"`
//! (`{"status": "good" | "doubtful" | "failed", "reasons": [{"code", "message", "photos":
//! [names], "pairs": [[a, b]]}], "notes"?: [the same shape]}`: notes do not put the panorama in
//! doubt, see [`crate::pipeline::verdict`]). Keys this version does not
//! know are kept and written back as they were.
//!
//! Every number is checked where it enters ([`CameraSet::validate`]): finite and plausible for the
//! photo (focal length, principal point, lens, gains, vignetting). A `"name"` is a path relative
//! to the images folder and stays inside it (no `..`, not absolute), each photo once
//! ([`crate::cameras::check_names`]; the rule is in `docs/limits.md`).

use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

use crate::cameras::{
    AlignReport, CameraEntry, CameraSet, CoarseSummary, FailedPair, LocalSummary, LoopReport,
    Method, PairStats, PhotoStats, Placement, PlacementSummary, Reason, ReasonCode, RevisitSummary,
    Status, Verdict,
};
use crate::error::{Error, Result};
use crate::geometry::camera::Intrinsics;
use crate::geometry::rotation::Quat;

impl CameraSet {
    /// Parses and validates (see [`CameraSet::validate`]). Syntax errors give line and column. A
    /// leading byte-order mark (as some Windows editors save) is skipped.
    pub fn from_json_str(text: &str) -> Result<Self> {
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        let file: FileSet = serde_json::from_str(text).map_err(|e| json_error(text, &e))?;
        let mut set = CameraSet::try_from(file)?;
        set.validate()?;
        Ok(set)
    }

    /// Pretty JSON.
    pub fn to_json_string(&self) -> String {
        // Serialising plain structs and JSON values cannot fail.
        serde_json::to_string_pretty(&FileSet::from(self)).unwrap_or_default()
    }
}

/// The error for JSON that does not fit: serde_json's words, except for an array longer than its
/// field (a rotation `q` of five numbers), which serde_json calls "trailing characters" as if
/// text followed the document.
fn json_error(text: &str, e: &serde_json::Error) -> Error {
    let whole_document = || {
        let mut values = serde_json::Deserializer::from_str(text).into_iter::<Value>();
        values.next().is_some_and(|v| v.is_ok()) && values.next().is_none()
    };
    if e.to_string().starts_with("trailing characters") && whole_document() {
        return Error::Json(format!(
            "an array at line {} column {} has more numbers than its field takes (a rotation \
             \"q\" has 4: [w, x, y, z]; a \"gain\" 3: [r, g, b]; an adjacency pair 2)",
            e.line(),
            e.column()
        ));
    }
    Error::Json(e.to_string())
}

/// A gain as written: one factor for all channels, or one per channel.
#[derive(Serialize, Deserialize)]
#[serde(untagged)]
enum Gain {
    One(f64),
    Rgb([f64; 3]),
}

#[derive(Serialize, Deserialize)]
struct FileEntry {
    name: String,
    width: usize,
    height: usize,
    q: Quat,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    f: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    cx: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    cy: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    gain: Option<Gain>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    placed: Option<bool>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    unplaced_reason: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    residual_rms: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    overlap_terms: Option<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    rotation_sigma_deg: Option<f64>,
    #[serde(default, skip_serializing_if = "is_false")]
    weakly_constrained: bool,
    #[serde(default, skip_serializing_if = "is_false")]
    unreachable: bool,
    #[serde(default, skip_serializing_if = "is_false")]
    normalised: bool,
    #[serde(flatten)]
    unknown: Map<String, Value>,
}

#[derive(Serialize, Deserialize)]
struct FileRevisit {
    admitted: Vec<String>,
    resected: Vec<String>,
    weak: Vec<String>,
    first_pass_kept: bool,
}

#[derive(Serialize, Deserialize)]
struct FileCoarse {
    pairs_searched: usize,
    pairs_significant: usize,
    pairs_consistent: usize,
    focal: f64,
    wall_s: f64,
    revisit: FileRevisit,
}

#[derive(Serialize, Deserialize)]
struct FilePlacement {
    focal: f64,
    fov_source: String,
    pairs_matched: usize,
    pairs_kept: usize,
    root: usize,
    wall_s: f64,
}

#[derive(Serialize, Deserialize)]
struct FileFailedPair {
    images: [String; 2],
    reason: String,
}

#[derive(Serialize, Deserialize)]
struct FileReason {
    code: String,
    message: String,
    photos: Vec<String>,
    pairs: Vec<[String; 2]>,
}

#[derive(Serialize, Deserialize)]
struct FileVerdict {
    status: String,
    reasons: Vec<FileReason>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    notes: Vec<FileReason>,
}

#[derive(Serialize, Deserialize)]
struct FilePairStats {
    pair: [usize; 2],
    terms: u64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    nssd: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    nssd_best_tiles: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    texture: Option<[f64; 2]>,
}

#[derive(Serialize, Deserialize)]
struct FileSet {
    intrinsics: Intrinsics,
    images: Vec<FileEntry>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    adjacency: Option<Vec<[usize; 2]>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    vignetting: Option<[f64; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    method: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    iterations: Option<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    levels: Option<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    terms_evaluated: Option<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    objective: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    robust_downweighted: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    photometric_downweighted: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    wall_s: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    focal_sigma_px: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    focal_floor_sigma_px: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    focal_spread_deg: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    residual_correlation_area: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    unplaced: Option<Vec<String>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    loops: Option<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    loop_gap_deg_max: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    loop_gap_px_max: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    placement: Option<FilePlacement>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    coarse_search: Option<FileCoarse>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    focal_estimate: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    failed_pairs: Option<Vec<FileFailedPair>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    unreachable_images: Option<Vec<String>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    check_wall_s: Option<f64>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    relocated: Vec<String>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    placed_by_shading: Vec<String>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pair_stats: Vec<FilePairStats>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    verdict: Option<FileVerdict>,
    #[serde(flatten)]
    unknown: Map<String, Value>,
}

impl FileVerdict {
    /// The verdict read (`None`, and the key kept as unknown, when it names a status or code
    /// this version does not know).
    fn to_verdict(&self) -> Option<Verdict> {
        let read = |list: &[FileReason]| {
            list.iter()
                .map(|r| {
                    Some(Reason {
                        code: ReasonCode::parse(&r.code)?,
                        message: r.message.clone(),
                        photos: r.photos.clone(),
                        pairs: r.pairs.clone(),
                    })
                })
                .collect::<Option<Vec<_>>>()
        };
        Some(Verdict {
            status: Status::parse(&self.status)?,
            reasons: read(&self.reasons)?,
            notes: read(&self.notes)?,
        })
    }

    fn from_verdict(v: &Verdict) -> Self {
        let write = |list: &[Reason]| {
            list.iter()
                .map(|r| FileReason {
                    code: r.code.name().to_string(),
                    message: r.message.clone(),
                    photos: r.photos.clone(),
                    pairs: r.pairs.clone(),
                })
                .collect()
        };
        FileVerdict {
            status: v.status.name().to_string(),
            reasons: write(&v.reasons),
            notes: write(&v.notes),
        }
    }
}

fn is_false(b: &bool) -> bool {
    !*b
}

impl TryFrom<FileEntry> for CameraEntry {
    type Error = Error;
    fn try_from(e: FileEntry) -> Result<Self> {
        let principal_point = match (e.cx, e.cy) {
            (Some(x), Some(y)) => Some([x, y]),
            (None, None) => None,
            _ => {
                return Err(Error::InvalidCameras(format!(
                    "image '{}' gives only one of \"cx\" and \"cy\"; give both or neither",
                    e.name
                )))
            }
        };
        let placement = match (e.placed, e.unplaced_reason) {
            (Some(false), why) => {
                Placement::Unplaced(why.unwrap_or_else(|| "left out by the cameras file".into()))
            }
            _ => Placement::Placed,
        };
        let stats = (e.residual_rms.is_some() || e.overlap_terms.is_some()).then(|| PhotoStats {
            residual_rms: e.residual_rms.unwrap_or(0.0),
            overlap_terms: e.overlap_terms.unwrap_or(0),
            weakly_constrained: e.weakly_constrained,
            unreachable: e.unreachable,
            rotation_sigma_deg: e.rotation_sigma_deg,
        });
        Ok(CameraEntry {
            name: e.name,
            width: e.width,
            height: e.height,
            q: e.q,
            focal: e.f,
            principal_point,
            gain: e.gain.map(|g| match g {
                Gain::One(v) => [v; 3],
                Gain::Rgb(v) => v,
            }),
            placement,
            stats,
            normalised: e.normalised,
            unknown: e.unknown,
        })
    }
}

impl From<&CameraEntry> for FileEntry {
    fn from(e: &CameraEntry) -> Self {
        let s = e.stats.as_ref();
        FileEntry {
            name: e.name.clone(),
            width: e.width,
            height: e.height,
            q: e.q,
            f: e.focal,
            cx: e.principal_point.map(|p| p[0]),
            cy: e.principal_point.map(|p| p[1]),
            gain: e.gain.map(Gain::Rgb),
            placed: (!e.is_placed()).then_some(false),
            unplaced_reason: e.placement.reason().map(str::to_string),
            residual_rms: s.map(|s| s.residual_rms),
            overlap_terms: s.map(|s| s.overlap_terms),
            rotation_sigma_deg: s.and_then(|s| s.rotation_sigma_deg),
            weakly_constrained: s.is_some_and(|s| s.weakly_constrained),
            unreachable: s.is_some_and(|s| s.unreachable),
            normalised: e.normalised,
            unknown: e.unknown.clone(),
        }
    }
}

impl TryFrom<FileSet> for CameraSet {
    type Error = Error;
    fn try_from(f: FileSet) -> Result<Self> {
        let images = f
            .images
            .into_iter()
            .map(CameraEntry::try_from)
            .collect::<Result<Vec<_>>>()?;
        let loops = f.loops.map(|count| LoopReport {
            count,
            gap_deg_max: f.loop_gap_deg_max.unwrap_or(0.0),
            gap_px_max: f.loop_gap_px_max.unwrap_or(0.0),
        });
        let coarse = f.coarse_search.map(|c| CoarseSummary {
            pairs_searched: c.pairs_searched,
            pairs_significant: c.pairs_significant,
            pairs_consistent: c.pairs_consistent,
            focal: c.focal,
            wall_s: c.wall_s,
            revisit: RevisitSummary {
                admitted: c.revisit.admitted,
                resected: c.revisit.resected,
                weak: c.revisit.weak,
                first_pass_kept: c.revisit.first_pass_kept,
            },
        });
        let local =
            (f.failed_pairs.is_some() || f.unreachable_images.is_some()).then(|| LocalSummary {
                focal_estimate: f.focal_estimate,
                failed_pairs: f
                    .failed_pairs
                    .unwrap_or_default()
                    .into_iter()
                    .map(|p| FailedPair {
                        images: p.images,
                        reason: p.reason,
                    })
                    .collect(),
                unreachable_images: f.unreachable_images.unwrap_or_default(),
            });
        // A method or verdict this version does not know is kept as an unknown key.
        let mut unknown = f.unknown;
        let verdict = match &f.verdict {
            Some(v) => {
                let read = v.to_verdict();
                if read.is_none() {
                    unknown.insert(
                        "verdict".into(),
                        serde_json::to_value(v).unwrap_or_default(),
                    );
                }
                read
            }
            None => None,
        };
        let n = images.len();
        let pairs = f
            .pair_stats
            .into_iter()
            .filter(|p| p.pair.iter().all(|&i| i < n))
            .map(|p| PairStats {
                images: p.pair,
                terms: p.terms,
                nssd: p.nssd,
                nssd_best_tiles: p.nssd_best_tiles,
                texture: p.texture,
            })
            .collect();
        let method = match f.method.as_deref().map(str::parse::<Method>) {
            Some(Ok(m)) => Some(m),
            Some(Err(_)) => {
                unknown.insert("method".into(), Value::from(f.method));
                None
            }
            None => None,
        };
        Ok(CameraSet {
            intrinsics: f.intrinsics,
            images,
            adjacency: f.adjacency,
            vignetting: f.vignetting,
            report: AlignReport {
                method,
                iterations: f.iterations,
                levels: f.levels,
                terms_evaluated: f.terms_evaluated,
                objective: f.objective,
                robust_downweighted: f.robust_downweighted,
                photometric_downweighted: f.photometric_downweighted,
                wall_s: f.wall_s,
                focal_sigma_px: f.focal_sigma_px,
                focal_floor_sigma_px: f.focal_floor_sigma_px,
                focal_spread_deg: f.focal_spread_deg,
                residual_correlation_area: f.residual_correlation_area,
                loops,
                coarse,
                local,
                placement: f.placement.map(|p| PlacementSummary {
                    focal: p.focal,
                    fov_source: p.fov_source,
                    pairs_matched: p.pairs_matched,
                    pairs_kept: p.pairs_kept,
                    root: p.root,
                    wall_s: p.wall_s,
                }),
                check_wall_s: f.check_wall_s,
                relocated: f.relocated,
                placed_by_shading: f.placed_by_shading,
                pairs,
                verdict,
            },
            unknown,
        })
    }
}

impl From<&CameraSet> for FileSet {
    fn from(s: &CameraSet) -> Self {
        let r = &s.report;
        let local = r.local.as_ref();
        FileSet {
            intrinsics: s.intrinsics,
            images: s.images.iter().map(FileEntry::from).collect(),
            adjacency: s.adjacency.clone(),
            vignetting: s.vignetting,
            method: r.method.map(|m| m.name().to_string()),
            iterations: r.iterations,
            levels: r.levels,
            terms_evaluated: r.terms_evaluated,
            objective: r.objective,
            robust_downweighted: r.robust_downweighted,
            photometric_downweighted: r.photometric_downweighted,
            wall_s: r.wall_s,
            focal_sigma_px: r.focal_sigma_px,
            focal_floor_sigma_px: r.focal_floor_sigma_px,
            focal_spread_deg: r.focal_spread_deg,
            residual_correlation_area: r.residual_correlation_area,
            unplaced: (r.method == Some(Method::Global)).then(|| s.unplaced()),
            loops: r.loops.map(|l| l.count),
            loop_gap_deg_max: r.loops.map(|l| l.gap_deg_max),
            loop_gap_px_max: r.loops.map(|l| l.gap_px_max),
            placement: r.placement.as_ref().map(|p| FilePlacement {
                focal: p.focal,
                fov_source: p.fov_source.clone(),
                pairs_matched: p.pairs_matched,
                pairs_kept: p.pairs_kept,
                root: p.root,
                wall_s: p.wall_s,
            }),
            coarse_search: r.coarse.as_ref().map(|c| FileCoarse {
                pairs_searched: c.pairs_searched,
                pairs_significant: c.pairs_significant,
                pairs_consistent: c.pairs_consistent,
                focal: c.focal,
                wall_s: c.wall_s,
                revisit: FileRevisit {
                    admitted: c.revisit.admitted.clone(),
                    resected: c.revisit.resected.clone(),
                    weak: c.revisit.weak.clone(),
                    first_pass_kept: c.revisit.first_pass_kept,
                },
            }),
            focal_estimate: local.and_then(|l| l.focal_estimate),
            failed_pairs: local.map(|l| {
                l.failed_pairs
                    .iter()
                    .map(|p| FileFailedPair {
                        images: p.images.clone(),
                        reason: p.reason.clone(),
                    })
                    .collect()
            }),
            unreachable_images: local.map(|l| l.unreachable_images.clone()),
            check_wall_s: r.check_wall_s,
            relocated: r.relocated.clone(),
            placed_by_shading: r.placed_by_shading.clone(),
            pair_stats: r
                .pairs
                .iter()
                .map(|p| FilePairStats {
                    pair: p.images,
                    terms: p.terms,
                    nssd: p.nssd,
                    nssd_best_tiles: p.nssd_best_tiles,
                    texture: p.texture,
                })
                .collect(),
            verdict: r.verdict.as_ref().map(FileVerdict::from_verdict),
            unknown: s.unknown.clone(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"{"intrinsics": {"f": 500, "cx": 319.5, "cy": 239.5},
        "images": [{"name": "a.png", "width": 640, "height": 480, "q": [2, 0, 0, 0], "gain": 1.1,
                    "note": "kept"},
                   {"name": "b.png", "width": 640, "height": 480, "q": [0.6, 0, 0.8, 0]}],
        "adjacency": [[0, 1]], "wall_s": 3.5, "synth": {"seed": 3}}"#;

    #[test]
    fn parses_normalises_and_keeps_unknown_fields() {
        let set = CameraSet::from_json_str(GOOD).unwrap();
        assert_eq!(set.images[0].q, [1.0, 0.0, 0.0, 0.0]);
        assert!(set.images[0].normalised);
        assert_eq!(set.images[0].gain, Some([1.1; 3]));
        assert_eq!(set.images[1].gain, None);
        assert_eq!(set.report.wall_s, Some(3.5));
        assert_eq!(set.unknown["synth"]["seed"], 3);
        assert_eq!(set.images[0].unknown["note"], "kept");
        let mut again = CameraSet::from_json_str(&set.to_json_string()).unwrap();
        assert_eq!(again, set);
        again.images[1].gain = Some([0.9, 1.0, 1.2]);
        again.images[1].placement = Placement::Unplaced("not part of the scene".into());
        again.vignetting = Some([-0.3, 0.01, 0.0]);
        again.report.method = Some(Method::Global);
        again.report.loops = Some(LoopReport {
            count: 2,
            gap_deg_max: 0.0,
            gap_px_max: 0.0,
        });
        let text = again.to_json_string();
        let json: Value = serde_json::from_str(&text).unwrap();
        assert_eq!(json["images"][1]["placed"], false);
        assert_eq!(json["unplaced"][0], "b.png");
        assert_eq!(json["loops"], 2);
        assert_eq!(CameraSet::from_json_str(&text).unwrap(), again);
    }

    #[test]
    fn verdict_and_pair_figures_round_trip_in_the_documented_shape() {
        let mut set = CameraSet::from_json_str(GOOD).unwrap();
        set.report.pairs = vec![PairStats {
            images: [0, 1],
            terms: 1200,
            nssd: Some(0.05),
            nssd_best_tiles: Some(0.02),
            texture: Some([20.0, 30.0]),
        }];
        set.report.verdict = Some(Verdict {
            status: Status::Doubtful,
            reasons: vec![Reason {
                code: ReasonCode::PairMismatch,
                message: "check the order".into(),
                photos: vec!["a.png".into(), "b.png".into()],
                pairs: vec![["a.png".into(), "b.png".into()]],
            }],
            notes: vec![Reason {
                code: ReasonCode::Unplaced,
                message: "x.png does not belong".into(),
                photos: vec!["x.png".into()],
                pairs: vec![],
            }],
        });
        let text = set.to_json_string();
        let json: Value = serde_json::from_str(&text).unwrap();
        let v = &json["verdict"];
        assert_eq!(v["status"], "doubtful");
        assert_eq!(v["reasons"][0]["code"], "pair_mismatch");
        assert_eq!(v["reasons"][0]["pairs"][0][1], "b.png");
        assert_eq!(v["reasons"][0]["photos"][0], "a.png");
        assert_eq!(v["notes"][0]["code"], "unplaced");
        assert_eq!(v["notes"][0]["photos"][0], "x.png");
        assert_eq!(json["pair_stats"][0]["pair"][1], 1);
        assert_eq!(CameraSet::from_json_str(&text).unwrap(), set);
        // A status from a later version is kept as it was, not misread.
        let later = text.replace("\"doubtful\"", "\"unsure\"");
        let read = CameraSet::from_json_str(&later).unwrap();
        assert_eq!(read.report.verdict, None);
        assert_eq!(read.unknown["verdict"]["status"], "unsure");
    }

    #[test]
    fn bad_json_says_where() {
        let err = CameraSet::from_json_str("{\"intrinsics\": {\"f\": 1,\n \"cx\": }").unwrap_err();
        assert!(err.to_string().contains("line 2"), "{err}");
        let zero_q = GOOD.replace("[2, 0, 0, 0]", "[0, 0, 0, 0]");
        assert!(CameraSet::from_json_str(&zero_q)
            .unwrap_err()
            .to_string()
            .contains("a.png"));
        let neg_f = GOOD.replace("\"f\": 500", "\"f\": -5");
        assert!(CameraSet::from_json_str(&neg_f).is_err());
        let one_cx = GOOD.replace("\"gain\": 1.1", "\"cx\": 3");
        assert!(CameraSet::from_json_str(&one_cx).is_err());
    }

    #[test]
    fn a_byte_order_mark_is_skipped_and_a_long_array_is_named() {
        assert!(CameraSet::from_json_str(&format!("\u{feff}{GOOD}")).is_ok());
        let long = GOOD.replace("\"q\": [0.6, 0, 0.8, 0]", "\"q\": [0.6, 0, 0.8, 0, 5]");
        let e = CameraSet::from_json_str(&long).unwrap_err().to_string();
        assert!(
            e.contains("more numbers than its field takes") && e.contains("line 4"),
            "{e}"
        );
        // Text after the document is still called that.
        let e = CameraSet::from_json_str(&format!("{GOOD} x"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("trailing characters"), "{e}");
    }
}
