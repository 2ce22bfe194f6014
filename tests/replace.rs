//! Photos left out, placed again after the alignment by a search of the whole sphere against the
//! aligned photos (issue 16, "just the photos"): one that belongs goes back to its place; one
//! whose place cannot be told stays out with its reason. Synthetic scenes only
//! (`spheremosaic::synth`).

mod pan_support;

use pan_support::pan_on;
use spheremosaic::align::AlignOptions;
use spheremosaic::cameras::{CameraSet, Method, Placement};
use spheremosaic::geometry::rotation::retract;
use spheremosaic::pipeline::align;
use spheremosaic::synth::{pairwise_rotation_error_deg, SynthSet};
use spheremosaic::RgbaImage;

/// The photo left out.
const ODD: usize = 3;

/// Why the start leaves it out (as the placement from the photos alone says it).
const WHY: &str = "too little detail to match: 1 % of it has texture (plain sky, haze or blur)";

/// A 360° row of 9 views 40° apart (hfov 60, 320×240: each overlaps its neighbours by a
/// third, so one left out leaves a gap) with their 2° / 5 % start.
fn pan() -> SynthSet {
    pan_on("0:9:0:40", 5)
}

/// The start with photo `ODD` left out, its rotation far from the truth (40° about a tilted
/// axis: nothing near where it belongs).
fn start_without_odd(set: &SynthSet) -> CameraSet {
    let mut start = set.init.clone();
    let e = &mut start.images[ODD];
    e.q = retract(e.q, glam::DVec3::new(0.1, 0.3, 0.1));
    e.placement = Placement::Unplaced(WHY.to_string());
    start
}

fn aligned(images: &[RgbaImage], start: &CameraSet) -> CameraSet {
    let lumas = images.iter().map(|i| i.luminance()).collect();
    align(
        lumas,
        start,
        Method::Global,
        &AlignOptions::default(),
        |_| true,
    )
    .unwrap()
}

/// The rotation RMS over all pairs of `photos` against the truth (degrees).
fn rms_of(cams: &CameraSet, truth: &CameraSet, photos: &[usize]) -> f64 {
    let est: Vec<_> = photos.iter().map(|&i| cams.images[i].q).collect();
    let tru: Vec<_> = photos.iter().map(|&i| truth.images[i].q).collect();
    pairwise_rotation_error_deg(&est, &tru).0
}

#[test]
fn a_photo_left_out_by_the_start_is_placed_again() {
    let set = pan();
    let cams = aligned(&set.images, &start_without_odd(&set));
    assert!(
        cams.images.iter().all(|e| e.is_placed()),
        "{:?}",
        cams.images[ODD].placement
    );
    assert_eq!(cams.report.relocated, vec![cams.images[ODD].name.clone()]);
    let all: Vec<usize> = (0..set.images.len()).collect();
    let rms = rms_of(&cams, &set.truth, &all);
    assert!(rms < 0.01, "rotation RMS {rms}°");
}

#[test]
fn a_plain_photo_stays_left_out_with_its_reason() {
    let set = pan();
    let mut images = set.images.clone();
    // Grey with faint noise: texture to search with, nothing to find.
    let mut rng = spheremosaic::synth::Rng::new(3);
    let im = &mut images[ODD];
    for px in im.data.chunks_mut(4) {
        let v = (128.0 + 3.0 * (rng.uniform() - 0.5)) as u8;
        px[..3].fill(v);
    }
    let cams = aligned(&images, &start_without_odd(&set));
    let odd = &cams.images[ODD];
    let why = odd.placement.reason().expect("it stays out");
    assert!(cams.report.relocated.is_empty());
    assert!(why.starts_with(WHY), "{why}");
    assert!(why.contains("search of the whole sphere"), "{why}");
    let others: Vec<usize> = (0..images.len()).filter(|&i| i != ODD).collect();
    assert!(others.iter().all(|&i| cams.images[i].is_placed()));
    // (Without it the ring is open: its ends hold each other by one third of a view only.)
    let rms = rms_of(&cams, &set.truth, &others);
    assert!(rms < 0.5, "the others: rotation RMS {rms}°");
}
