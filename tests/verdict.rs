//! The verdict on whole alignments (`spheremosaic::pipeline::verdict`): a deliberately wrong
//! start ends "not good", a good one "good". Synthetic scenes only (`spheremosaic::synth`).

mod pan_support;

use pan_support::pan_on;
use spheremosaic::align::AlignOptions;
use spheremosaic::cameras::{CameraSet, Method, Status};
use spheremosaic::graph::Grid;
use spheremosaic::pipeline::{align, cameras_from_grid};
use spheremosaic::synth::pairwise_rotation_error_deg;

/// A partial pan of 6 views 15° apart (hfov 60, 320×240), and the aligned cameras from `init`
/// (`None`: the synthetic 2° / 5 % start) with the true rotation RMS over all pairs (degrees).
fn pan(init: Option<&str>) -> (CameraSet, f64) {
    let set = pan_on("0:6:0:15", 5);
    let start = match init {
        Some(g) => {
            let photos: Vec<(String, usize, usize)> = set
                .truth
                .images
                .iter()
                .map(|e| (e.name.clone(), e.width, e.height))
                .collect();
            cameras_from_grid(&Grid::parse(g).unwrap(), 60.0, Default::default(), &photos).unwrap()
        }
        None => set.init.clone(),
    };
    let lumas = set.images.iter().map(|i| i.luminance()).collect();
    let cams = align(
        lumas,
        &start,
        Method::Global,
        &AlignOptions::default(),
        |_| true,
    )
    .unwrap();
    let est: Vec<_> = cams.images.iter().map(|e| e.q).collect();
    let tru: Vec<_> = set.truth.images.iter().map(|e| e.q).collect();
    (cams, pairwise_rotation_error_deg(&est, &tru).0)
}

fn status(cams: &CameraSet) -> Status {
    cams.report.verdict.as_ref().expect("a verdict").status
}

#[test]
fn a_good_start_is_good() {
    let (cams, rms) = pan(None);
    assert!(rms < 0.05, "rotation RMS {rms}°");
    assert!(!cams.report.pairs.is_empty());
    // Six 320×240 photos over 75° hold the focal length to ~0.4 % only (it ends ~0.1 % off,
    // 0.044° RMS): the verdict says so (`focal_weak`, issue 33) and nothing else.
    let v = cams.report.verdict.clone().expect("a verdict");
    assert!(
        v.reasons
            .iter()
            .all(|r| r.code == spheremosaic::cameras::ReasonCode::FocalWeak),
        "{v:?}"
    );
}

#[test]
fn a_start_at_twice_the_step_is_not_good() {
    // As the boat set from a 32° grid instead of 16°: every overlap starts at the wrong place.
    let (cams, rms) = pan(Some("0:6:0:30"));
    assert!(
        rms > 0.1,
        "the wrong start converged after all ({rms}°): pick another"
    );
    assert_ne!(status(&cams), Status::Good, "{:?}", cams.report.verdict);
}

/// Two rows of 8 photos 11° apart through a 25° lens (640×480, the procedural scene), aligned
/// from a 0.5° / 0.5 % start: every seam lines up but the overlaps barely tell the focal length
/// (issue 33, `bench/longlens.py`), so the verdict must not call it good; with the focal length
/// given and kept, it is.
#[test]
fn a_focal_length_held_by_few_overlaps_is_said() {
    use spheremosaic::cameras::ReasonCode;
    use spheremosaic::synth::{synth_set, ProceduralScene, SynthOptions};
    let o = SynthOptions {
        width: 640,
        height: 480,
        hfov_deg: 25.0,
        init_rot_deg: 0.5,
        init_f_pct: 0.5,
        seed: 3,
        ..Default::default()
    };
    let grid = Grid::parse("0:8:0:11,10:8:0:11").unwrap();
    let set = synth_set(&ProceduralScene { seed: 3 }, &grid, &o).unwrap();
    let run = |start: &CameraSet, opts: &AlignOptions| {
        let lumas = set.images.iter().map(|i| i.luminance()).collect();
        align(lumas, start, Method::Global, opts, |_| true).unwrap()
    };
    let cams = run(&set.init, &AlignOptions::default());
    let v = cams.report.verdict.clone().expect("a verdict");
    let spread = cams.report.focal_spread_deg.expect("a focal spread");
    assert!(spread > 0.05, "focal spread {spread}°");
    // (a note: the spread is not yet predictive enough across content to change the status)
    assert!(
        v.notes.iter().any(|r| r.code == ReasonCode::FocalWeak),
        "{v:?}"
    );
    let fixed = AlignOptions {
        refine_focal: false,
        ..AlignOptions::default()
    };
    let mut start = set.init.clone();
    start.intrinsics.f = set.truth.intrinsics.f;
    let cams = run(&start, &fixed);
    assert_eq!(cams.report.focal_spread_deg, None);
    assert_eq!(status(&cams), Status::Good, "{:?}", cams.report.verdict);
    let v = cams.report.verdict.clone().unwrap();
    assert!(
        !v.notes.iter().any(|r| r.code == ReasonCode::FocalWeak),
        "{v:?}"
    );
}
