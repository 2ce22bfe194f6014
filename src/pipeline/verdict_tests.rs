//! Each reason of the verdict on constructed camera sets: a ring of photos whose pairs agree
//! (nssd 0.05), then one thing made wrong.

use super::*;
use crate::cameras::{CameraEntry, PhotoStats, Placement};
use crate::geometry::camera::Intrinsics;
use crate::geometry::rotation::from_yaw_pitch_roll;

const N: usize = 8;

/// A ring of `N` 640×480 photos 45° apart, f 550, every neighbour pair agreeing.
fn ring() -> CameraSet {
    let images = (0..N)
        .map(|i| {
            let q = from_yaw_pitch_roll((i as f64 * 360.0 / N as f64).to_radians(), 0.0, 0.0);
            let mut e = CameraEntry::new(format!("p{i}.jpg"), 640, 480, q);
            e.stats = Some(PhotoStats {
                residual_rms: 0.01,
                overlap_terms: 100_000,
                rotation_sigma_deg: (i > 0).then_some(0.004),
                ..PhotoStats::default()
            });
            e
        })
        .collect();
    let mut cams = CameraSet::new(Intrinsics::new(550.0, 319.5, 239.5), images);
    let pairs: Vec<[usize; 2]> = (0..N).map(|i| [i, (i + 1) % N]).collect();
    cams.report.method = Some(Method::Global);
    cams.report.pairs = pairs
        .iter()
        .map(|&p| PairStats {
            images: p,
            terms: 100_000,
            nssd: Some(0.05),
            nssd_best_tiles: Some(0.03),
            texture: Some([20.0, 30.0]),
        })
        .collect();
    cams.adjacency = Some(pairs);
    cams
}

fn judge(cams: &CameraSet) -> Verdict {
    verdict(cams, &Evidence::default())
}

fn codes(v: &Verdict) -> Vec<ReasonCode> {
    v.reasons.iter().map(|r| r.code).collect()
}

/// Sets the nssd of every pair photo `i` takes part in.
fn photo_pairs(cams: &mut CameraSet, i: usize, nssd: f64, tiles: f64) {
    for p in cams
        .report
        .pairs
        .iter_mut()
        .filter(|p| p.images.contains(&i))
    {
        p.nssd = Some(nssd);
        p.nssd_best_tiles = Some(tiles);
    }
}

/// Leaves photo `i` out for `why` (its pairs unmeasured, as the aligner reports them).
fn leave_out(cams: &mut CameraSet, i: usize, why: &str) {
    cams.images[i].placement = Placement::Unplaced(why.into());
    for p in cams
        .report
        .pairs
        .iter_mut()
        .filter(|p| p.images.contains(&i))
    {
        p.nssd = None;
        p.nssd_best_tiles = None;
    }
}

#[test]
fn agreeing_ring_is_good() {
    let v = judge(&ring());
    assert_eq!(v.status, Status::Good, "{v:?}");
    assert!(v.reasons.is_empty());
}

#[test]
fn a_photo_in_a_wrong_minimum_is_named() {
    let mut cams = ring();
    photo_pairs(&mut cams, 3, 0.9, 0.85);
    let v = judge(&cams);
    assert_eq!(v.status, Status::Doubtful);
    assert_eq!(codes(&v), vec![ReasonCode::PhotoMismatch]);
    assert_eq!(v.reasons[0].photos, vec!["p3.jpg".to_string()]);
    // Contrast with the set: 0.3 is far above the typical 0.05.
    let mut cams = ring();
    photo_pairs(&mut cams, 5, 0.3, 0.25);
    assert_eq!(codes(&judge(&cams)), vec![ReasonCode::PhotoMismatch]);
}

#[test]
fn most_photos_wrong_is_failed() {
    let mut cams = ring();
    for i in 0..N {
        photo_pairs(&mut cams, i, 0.97, 0.9);
    }
    let v = judge(&cams);
    assert_eq!(v.status, Status::Failed);
    assert_eq!(v.reasons[0].photos.len(), N);
}

#[test]
fn a_stranger_left_out_does_not_belong() {
    let mut cams = ring();
    leave_out(&mut cams, 6, "not part of the scene");
    let v = judge(&cams);
    assert_eq!(v.status, Status::Doubtful);
    assert_eq!(codes(&v), vec![ReasonCode::Unplaced]);
    assert_eq!(v.reasons[0].photos, vec!["p6.jpg".to_string()]);
    assert!(v.reasons[0].message.contains("does not seem to belong"));
}

/// A photo of another scene that the placement found matches nothing: the panorama is good and
/// the user is told, as a note, in words without the placement's counts (issue 31).
#[test]
fn a_stranger_that_matches_nothing_is_a_note_on_a_good_panorama() {
    let why = "no other photo shares enough matching features with it (at most 59 candidate \
               matches, with photo 1, and no consistent view between them)";
    let mut cams = ring();
    leave_out(&mut cams, 6, why);
    let v = judge(&cams);
    assert_eq!(v.status, Status::Good, "{v:?}");
    assert!(v.reasons.is_empty(), "{v:?}");
    assert_eq!(v.notes.len(), 1);
    assert_eq!(v.notes[0].code, ReasonCode::Unplaced);
    assert_eq!(v.notes[0].photos, vec!["p6.jpg".to_string()]);
    let m = &v.notes[0].message;
    assert!(
        m.starts_with("p6.jpg does not belong to this panorama and was left out"),
        "{m}"
    );
    assert!(!m.contains("59") && !m.contains("grid"), "{m}");
    assert!(!m.contains("  "), "a run of spaces in the words: {m}");
    // With the placed photos in doubt the note stays a note and the doubt is said apart.
    cams.report.pairs[2].nssd = Some(0.9);
    cams.report.pairs[2].nssd_best_tiles = Some(0.9);
    let v = judge(&cams);
    assert_ne!(v.status, Status::Good);
    assert_eq!(v.notes.len(), 1);
    assert!(!codes(&v).contains(&ReasonCode::Unplaced), "{v:?}");
    // Half the photos "strangers": not a note, the set failed.
    let mut cams = ring();
    for i in 0..N / 2 {
        leave_out(&mut cams, i, why);
    }
    let v = judge(&cams);
    assert_eq!(v.status, Status::Failed);
    assert!(v.notes.is_empty());
    assert_eq!(codes(&v), vec![ReasonCode::Unplaced]);
}

#[test]
fn plain_photos_and_a_stranger_left_out_get_each_their_advice() {
    let mut cams = ring();
    leave_out(
        &mut cams,
        2,
        "too little detail to match: 0 % of it has texture",
    );
    leave_out(
        &mut cams,
        6,
        "it does not line up with any overlapping photo after alignment",
    );
    let v = judge(&cams);
    assert_eq!(codes(&v), vec![ReasonCode::Unplaced]);
    assert_eq!(v.reasons[0].photos, vec!["p2.jpg", "p6.jpg"]);
    let m = &v.reasons[0].message;
    let (plain, other) = m.split_at(m.find("p6.jpg left out").expect(m));
    assert!(
        plain.starts_with("p2.jpg left out") && plain.contains("too little detail to be placed")
    );
    assert!(
        other.contains("does not seem to belong") && !other.contains("p2.jpg"),
        "{m}"
    );
}

#[test]
fn one_disagreeing_pair_names_the_pair() {
    let mut cams = ring();
    cams.report.pairs[2].nssd = Some(0.8);
    // Part of the overlap fits (the rest textureless, its residual noise): no finding.
    cams.report.pairs[2].nssd_best_tiles = Some(0.2);
    assert!(judge(&cams).is_good());
    cams.report.pairs[2].nssd_best_tiles = Some(0.75);
    let v = judge(&cams);
    assert_eq!(codes(&v), vec![ReasonCode::PairMismatch]);
    assert_eq!(
        v.reasons[0].pairs,
        vec![["p2.jpg".to_string(), "p3.jpg".to_string()]]
    );
    assert!(v.reasons[0].message.contains("check the order"));
}

#[test]
fn overlaps_fitting_in_part_only_are_parallax() {
    let mut cams = ring();
    for p in &mut cams.report.pairs {
        p.nssd = Some(0.45);
        p.nssd_best_tiles = Some(0.06);
    }
    let v = judge(&cams);
    assert!(codes(&v).contains(&ReasonCode::Parallax), "{v:?}");
    assert!(v.reasons.iter().any(|r| r.message.contains("one point")));
    // The same residual everywhere in the overlap (no part fits) is not parallax.
    for p in &mut cams.report.pairs {
        p.nssd_best_tiles = Some(0.4);
    }
    assert!(!codes(&judge(&cams)).contains(&ReasonCode::Parallax));
}

#[test]
fn implausible_lens_is_flagged() {
    let mut cams = ring();
    cams.intrinsics.k1 = -0.03;
    assert!(judge(&cams).is_good());
    cams.intrinsics.k1 = -0.3;
    let v = judge(&cams);
    assert_eq!(codes(&v), vec![ReasonCode::Lens]);
}

#[test]
fn focal_length_against_exif() {
    let cams = ring();
    let at = |f: f64| {
        verdict(
            &cams,
            &Evidence {
                exif_focal_px: Some(f),
                ..Default::default()
            },
        )
    };
    assert!(at(560.0).is_good());
    assert_eq!(codes(&at(600.0)), vec![ReasonCode::FocalVsExif]);
    // EXIF of the photo at twice the size: not evidence.
    assert!(at(1100.0).is_good());
}

#[test]
fn photo_with_almost_no_terms_is_weak() {
    let mut cams = ring();
    if let Some(s) = cams.images[4].stats.as_mut() {
        s.overlap_terms = 1000;
    }
    let v = judge(&cams);
    assert_eq!(codes(&v), vec![ReasonCode::WeakOverlap]);
    assert_eq!(v.reasons[0].photos, vec!["p4.jpg".to_string()]);
}

#[test]
fn loosely_held_photo_is_uncertain() {
    let mut cams = ring();
    if let Some(s) = cams.images[2].stats.as_mut() {
        s.rotation_sigma_deg = Some(0.2);
    }
    assert_eq!(codes(&judge(&cams)), vec![ReasonCode::Uncertain]);
}

#[test]
fn nothing_measured_is_failed() {
    let mut cams = ring();
    cams.report.pairs.clear();
    let v = judge(&cams);
    assert_eq!(v.status, Status::Failed);
    assert_eq!(codes(&v), vec![ReasonCode::NoEvidence]);
}

#[test]
fn a_photo_held_only_by_plain_sky_is_named_and_plain_on_texture_is_not() {
    // p3's two overlaps are plain on both sides.
    let mut cams = ring();
    for p in cams
        .report
        .pairs
        .iter_mut()
        .filter(|p| p.images.contains(&3))
    {
        p.texture = Some([0.1, 0.2]);
    }
    // Plain but lining up (faint texture without noise): held, nothing to say.
    assert_eq!(codes(&judge(&cams)), Vec::<ReasonCode>::new());
    // Plain and lining up no better than noise against noise: named, though its σ is small
    // and its pairs are no worse than unrelated photos' typical.
    photo_pairs(&mut cams, 3, 0.9, 0.85);
    let v = judge(&cams);
    assert_eq!(codes(&v), vec![ReasonCode::Uncertain]);
    assert_eq!(v.reasons[0].photos, vec!["p3.jpg".to_string()]);
    assert!(v.reasons[0]
        .message
        .contains("held by nothing in the pixels"));
    // Texture on the other side of one overlap, not lining up: judged, and a mismatch.
    cams.report.pairs[2].texture = Some([0.1, 25.0]);
    assert_eq!(codes(&judge(&cams)), vec![ReasonCode::PhotoMismatch]);
}

#[test]
fn a_photo_placed_by_its_brightness_is_named_as_approximate_not_as_barely_overlapping() {
    // As the aligner reports it: placed, no pairs measured, no terms, weakly constrained.
    let mut cams = ring();
    leave_out(&mut cams, 5, "");
    cams.images[5].placement = Placement::Placed;
    if let Some(s) = cams.images[5].stats.as_mut() {
        s.overlap_terms = 0;
        s.weakly_constrained = true;
        s.rotation_sigma_deg = None;
    }
    assert_eq!(codes(&judge(&cams)), vec![ReasonCode::WeakOverlap]);
    cams.report.placed_by_shading = vec!["p5.jpg".into()];
    let v = judge(&cams);
    assert_eq!(codes(&v), vec![ReasonCode::Uncertain]);
    assert_eq!(v.status, Status::Doubtful);
    assert_eq!(v.reasons[0].photos, vec!["p5.jpg".to_string()]);
    assert!(v.reasons[0].message.contains("brightness of the sky alone"));
}

#[test]
fn photos_all_pointing_one_way_are_failed() {
    let mut cams = ring();
    for e in &mut cams.images {
        e.q = [1.0, 0.0, 0.0, 0.0];
    }
    let v = judge(&cams);
    assert_eq!(v.status, Status::Failed);
    assert_eq!(codes(&v), vec![ReasonCode::SameView]);
    assert!(v.reasons[0]
        .message
        .contains("all 8 photos point the same way"));
}

#[test]
fn a_pair_matching_pixel_for_pixel_is_a_copy() {
    let mut cams = ring();
    cams.report.pairs[2].nssd = Some(0.0);
    let v = judge(&cams);
    assert_eq!(v.status, Status::Doubtful);
    assert_eq!(codes(&v), vec![ReasonCode::SameView]);
    assert_eq!(v.reasons[0].photos, vec!["p2.jpg", "p3.jpg"]);
    assert!(v.reasons[0].message.contains("copies of one photo"));
}

#[test]
fn a_field_of_view_found_at_the_end_of_the_search_is_not_vouched_for() {
    let placed = |focal: f64, source: &str| {
        let mut cams = ring();
        cams.report.placement = Some(crate::cameras::PlacementSummary {
            focal,
            fov_source: source.into(),
            ..Default::default()
        });
        judge(&cams)
    };
    // 640 px across 150°: f = 320 / tan 75°.
    let at_end = 320.0 / 75f64.to_radians().tan();
    let v = placed(at_end, crate::pipeline::start::FOV_FOUND);
    assert_eq!(codes(&v), vec![ReasonCode::FocalAtLimit]);
    assert!(
        v.reasons[0].message.contains("150.0°"),
        "{}",
        v.reasons[0].message
    );
    // Within the range, or from a hint (the hint sets the range): nothing to say.
    assert!(placed(550.0, crate::pipeline::start::FOV_FOUND).is_good());
    assert!(placed(at_end, "given").is_good());
}

#[test]
fn a_fisheye_named_by_exif_is_said_and_never_overrides_the_lens() {
    let mut cams = ring();
    let evidence = Evidence {
        exif_fisheye: Some("EXIF LensModel 'EF8-15mm f/4L FISHEYE USM'".into()),
        ..Default::default()
    };
    // Aligned as rectilinear (as --lens said): a note that says how to use the EXIF's lens.
    let v = verdict(&cams, &evidence);
    assert!(v.is_good());
    assert_eq!(v.notes.len(), 1);
    assert!(
        v.notes[0].message.contains("give --lens fisheye"),
        "{}",
        v.notes[0].message
    );
    assert!(v.notes[0].message.contains("FISHEYE USM"));
    // Aligned through the fisheye: the note says so.
    cams.intrinsics.lens = crate::geometry::Lens::Equidistant;
    let v = verdict(&cams, &evidence);
    assert!(v.notes[0]
        .message
        .contains("aligned through --lens equidistant"));
    // No such EXIF: no note.
    assert!(verdict(&cams, &Evidence::default()).notes.is_empty());
}

#[test]
fn a_focal_length_held_by_few_overlaps_is_not_good() {
    // (a long lens: f 4000 px, a pixel 0.014°; the bar is then FOCAL_SPREAD_MAX_DEG)
    let with_spread_at = |spread: Option<f64>, f: f64| {
        let mut cams = ring();
        cams.intrinsics.f = f;
        cams.report.focal_floor_sigma_px = Some(0.0011 * f);
        cams.report.focal_spread_deg = spread;
        judge(&cams)
    };
    let with_spread = |spread: Option<f64>| with_spread_at(spread, 4000.0);
    let noted = |v: &Verdict| v.notes.iter().any(|n| n.code == ReasonCode::FocalWeak);
    // Small photos (f 550 px, a pixel 0.10°): the same 0.07° is under two pixels, not seen.
    assert!(!noted(&with_spread_at(Some(0.07), 550.0)));
    assert!(noted(&with_spread_at(Some(0.25), 550.0)));
    // The long-lens pans of bench/longlens.py: 0.07°; a 360° ring: ~0.002°.
    // A note, the status as the other checks say (the spread is not yet predictive across content).
    let v = with_spread(Some(0.07));
    assert_eq!(v.status, Status::Good);
    assert!(v.reasons.is_empty(), "{v:?}");
    assert_eq!(v.notes.len(), 1);
    assert_eq!(v.notes[0].code, ReasonCode::FocalWeak);
    let m = &v.notes[0].message;
    assert!(m.contains("focal length is held by few overlaps"), "{m}");
    assert!(!m.contains("  "), "a run of spaces in the words: {m}");
    assert!(m.contains("0.11 %") && m.contains("0.07°"), "{m}");
    for fine in [
        Some(0.002),
        Some(FOCAL_SPREAD_MAX_DEG),
        None,
        Some(f64::NAN),
    ] {
        assert!(!noted(&with_spread(fine)), "{fine:?}");
    }
}
