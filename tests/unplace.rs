//! Photos that line up with no neighbour after the alignment are left out (issue 16, "just the
//! photos"): reported unplaced by name with the reason, and the others aligned without them.
//! Synthetic scenes only (`spheremosaic::synth`).

mod pan_support;

use pan_support::pan_on;
use spheremosaic::align::AlignOptions;
use spheremosaic::cameras::{CameraSet, Method, ReasonCode, Status};
use spheremosaic::geometry::rotation::retract;
use spheremosaic::pipeline::align;
use spheremosaic::synth::{pairwise_rotation_error_deg, SynthSet};
use spheremosaic::RgbaImage;

/// The photo made wrong.
const ODD: usize = 3;

/// 8 views 15° apart.
fn pan(scene: u64) -> SynthSet {
    pan_on("0:8:0:15", scene)
}

/// `images` aligned from `start`; the rotation RMS over the pairs of the placed photos against
/// `truth` (degrees).
fn aligned(images: &[RgbaImage], start: &CameraSet, truth: &CameraSet) -> (CameraSet, f64) {
    let lumas = images.iter().map(|i| i.luminance()).collect();
    let cams = align(
        lumas,
        start,
        Method::Global,
        &AlignOptions::default(),
        |_| true,
    )
    .unwrap();
    let placed: Vec<usize> = (0..cams.images.len())
        .filter(|&i| cams.images[i].is_placed())
        .collect();
    let est: Vec<_> = placed.iter().map(|&i| cams.images[i].q).collect();
    let tru: Vec<_> = placed.iter().map(|&i| truth.images[i].q).collect();
    (cams, pairwise_rotation_error_deg(&est, &tru).0)
}

/// Only photo `ODD` is unplaced, for lining up with no neighbour, and the verdict names it.
fn assert_left_out(cams: &CameraSet) {
    for (i, e) in cams.images.iter().enumerate() {
        assert_eq!(e.is_placed(), i != ODD, "{}: {:?}", e.name, e.placement);
    }
    let why = cams.images[ODD].placement.reason().unwrap();
    assert!(why.contains("does not line up"), "{why}");
    let v = cams.report.verdict.as_ref().unwrap();
    assert_eq!(v.status, Status::Doubtful, "{v:?}");
    let r = v
        .reasons
        .iter()
        .find(|r| r.code == ReasonCode::Unplaced)
        .expect("the unplaced photo in the verdict");
    assert_eq!(r.photos, vec![cams.images[ODD].name.clone()]);
    // (Its pairs are measured no more: nothing else is mismatched.)
    assert!(!v
        .reasons
        .iter()
        .any(|r| r.code == ReasonCode::PhotoMismatch));
}

#[test]
fn a_correct_set_keeps_every_photo() {
    let set = pan(5);
    let (cams, rms) = aligned(&set.images, &set.init, &set.truth);
    assert!(cams.images.iter().all(|e| e.is_placed()));
    assert!(rms < 0.05, "rotation RMS {rms}°");
    // (The end photos of a partial pan are held loosely, and so is its focal length (issue 33):
    // the verdict may say so, nothing more.)
    let v = cams.report.verdict.as_ref().unwrap();
    assert!(
        v.reasons
            .iter()
            .all(|r| matches!(r.code, ReasonCode::Uncertain | ReasonCode::FocalWeak)),
        "{v:?}"
    );
}

#[test]
fn a_photo_started_far_off_is_left_out() {
    let set = pan(5);
    let mut start = set.init.clone();
    // About the optical axis and tilted: too far for the coarse levels to pull in.
    let q = &mut start.images[ODD].q;
    *q = retract(*q, glam::DVec3::new(0.05, 0.1, 0.4));
    let (cams, rms) = aligned(&set.images, &start, &set.truth);
    assert_left_out(&cams);
    assert!(rms < 0.05, "the others: rotation RMS {rms}°");
}

#[test]
fn a_photo_of_another_scene_is_left_out() {
    let set = pan(5);
    let mut images = set.images.clone();
    images[ODD] = pan(77).images[ODD].clone();
    let (cams, rms) = aligned(&images, &set.init, &set.truth);
    assert_left_out(&cams);
    assert!(rms < 0.05, "the others: rotation RMS {rms}°");
}

#[test]
fn a_plain_photo_where_the_scene_has_texture_is_left_out() {
    // A grey card (flat grey and sensor noise, σ 2 levels) where the scene has texture: its
    // neighbours show texture in the overlaps, it shows none — another scene. (Plain against
    // plain, sky against sky, is not judged: `align::pairs` tests.)
    let set = pan(5);
    let mut images = set.images.clone();
    let mut rng = 0x9E37_79B9_7F4A_7C15u64;
    for p in images[ODD].data.chunks_exact_mut(4) {
        // A sum of 4 uniforms: about normal, σ ≈ 2 levels.
        let mut n = 0.0;
        for _ in 0..4 {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            n += (rng >> 40) as f64 / (1u64 << 24) as f64 - 0.5;
        }
        let v = (150.0 + 3.46 * n).round() as u8;
        p[..3].copy_from_slice(&[v, v, v]);
    }
    let (cams, rms) = aligned(&images, &set.init, &set.truth);
    assert_left_out(&cams);
    assert!(rms < 0.05, "the others: rotation RMS {rms}°");
}

#[test]
fn a_photo_joining_two_groups_stays() {
    // 40° apart: each photo overlaps only its two neighbours, so photo 2 alone joins 0–1 to 3–4.
    let set = pan_on("0:5:0:40", 5);
    let mut images = set.images.clone();
    images[2] = pan_on("0:5:0:40", 77).images[2].clone();
    let (cams, _) = aligned(&images, &set.init, &set.truth);
    assert!(cams.images.iter().all(|e| e.is_placed()));
    let v = cams.report.verdict.as_ref().unwrap();
    let r = v
        .reasons
        .iter()
        .find(|r| r.code == ReasonCode::PhotoMismatch)
        .unwrap_or_else(|| panic!("the verdict names it: {v:?}"));
    assert_eq!(r.photos, vec![cams.images[2].name.clone()]);
}
