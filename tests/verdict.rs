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
    assert_eq!(status(&cams), Status::Good, "{:?}", cams.report.verdict);
    assert!(!cams.report.pairs.is_empty());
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
