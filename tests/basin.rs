//! The wide basin of the coarse pairwise search (`spheremosaic::init::coarse`), and photos that cannot be
//! placed. Synthetic scenes only (`spheremosaic::synth`).

use spheremosaic::align::{AlignOptions, Aligner};
use spheremosaic::geometry::Intrinsics;
use spheremosaic::graph::Grid;
use spheremosaic::imaging::Plane;
use spheremosaic::synth::{
    pairwise_rotation_error_deg, render_view, synth_set, ProceduralScene, SynthOptions, SynthSet,
};

fn lumas(set: &SynthSet) -> Vec<Plane> {
    set.images.iter().map(|i| i.luminance()).collect()
}

fn options(rot_deg: f64, f_pct: f64, seed: u64) -> SynthOptions {
    SynthOptions {
        width: 320,
        height: 240,
        hfov_deg: 60.0,
        roll_jitter_deg: 2.0,
        init_rot_deg: rot_deg,
        init_f_pct: f_pct,
        seed,
        ..Default::default()
    }
}

/// Aligns with the default options and the coarse search over `search_range_deg` and returns (rotation RMS over all pairs in degrees, focal
/// error in per cent, names of the photos reported as not placed).
fn align(
    set: &SynthSet,
    l: Vec<Plane>,
    search_range_deg: f64,
) -> (f64, f64, Vec<String>, spheremosaic::cameras::CameraSet) {
    let opts = AlignOptions {
        search_range_deg,
        ..Default::default()
    };
    let mut al = Aligner::new(l, &set.init, opts).unwrap();
    al.run(|_| true).unwrap();
    let cams = al.cameras();
    let est: Vec<_> = cams.images.iter().map(|e| e.q).collect();
    let tru: Vec<_> = set.truth.images.iter().map(|e| e.q).collect();
    let (rms, _) = pairwise_rotation_error_deg(&est, &tru);
    let f_err = 100.0 * (cams.intrinsics.f / set.truth.intrinsics.f - 1.0);
    let unplaced = al
        .image_stats()
        .into_iter()
        .filter(|s| !s.placed)
        .map(|s| s.name)
        .collect();
    (rms, f_err, unplaced, cams)
}

#[test]
fn a_ring_converges_from_10_degrees_and_25_percent_focal_error() {
    let grid = Grid::parse("0:12").unwrap();
    for seed in [1, 2, 3, 4] {
        let scene = ProceduralScene { seed };
        let set = synth_set(&scene, &grid, &options(10.0, 25.0, seed)).unwrap();
        let (rms, f_err, unplaced, _) = align(&set, lumas(&set), 10.0);
        assert!(unplaced.is_empty(), "seed {seed}: not placed {unplaced:?}");
        assert!(rms <= 0.05, "seed {seed}: rotation RMS {rms}°");
        assert!(f_err.abs() <= 0.5, "seed {seed}: focal error {f_err} %");
    }
}

/// Image `i` of `set` replaced by the same view of a differently seeded scene.
fn with_stranger(set: &SynthSet, i: usize) -> Vec<Plane> {
    let mut l = lumas(set);
    let (w, h) = (set.images[0].width, set.images[0].height);
    let k = Intrinsics::from_hfov(60.0, w, h).unwrap();
    let other = render_view(
        &ProceduralScene { seed: 99 },
        set.truth.images[i].q,
        &k,
        w,
        h,
        2,
    );
    l[i] = other.luminance();
    l
}

/// Every photo's `unplaced_reason` (for the failure message).
fn reasons(cams: &spheremosaic::cameras::CameraSet) -> Vec<Option<&str>> {
    cams.images.iter().map(|e| e.placement.reason()).collect()
}

#[test]
fn a_photo_of_another_scene_is_reported_and_the_others_align() {
    // Two rows, so that every loop but the stranger's own stays closed without it.
    let grid = Grid::parse("-20:10,20:10:18").unwrap();
    let set = synth_set(&ProceduralScene { seed: 7 }, &grid, &options(2.0, 5.0, 7)).unwrap();
    let (_, _, unplaced, cams) = align(&set, with_stranger(&set, 5), 3.0);
    let why = reasons(&cams);
    assert_eq!(unplaced, vec!["img_005.png".to_string()], "{why:?}");
    assert!(!cams.images[5].is_placed());
    assert!(cams.images[5].placement.reason().is_some());
    assert_eq!(cams.unplaced(), vec!["img_005.png".to_string()]);
    let json: serde_json::Value = serde_json::from_str(&cams.to_json_string()).unwrap();
    assert_eq!(json["images"][5]["placed"], false);
    assert_eq!(json["unplaced"], serde_json::json!(["img_005.png"]));
    let keep: Vec<usize> = (0..20).filter(|&i| i != 5).collect();
    let est: Vec<_> = keep.iter().map(|&i| cams.images[i].q).collect();
    let tru: Vec<_> = keep.iter().map(|&i| set.truth.images[i].q).collect();
    let (rms, _) = pairwise_rotation_error_deg(&est, &tru);
    assert!(rms <= 0.05, "others' RMS {rms}°");
}

#[test]
fn a_photo_of_another_scene_is_reported_from_10_degrees() {
    // A ring: without the stranger it is an open chain, so only the report is checked.
    let grid = Grid::parse("0:12").unwrap();
    let set = synth_set(&ProceduralScene { seed: 3 }, &grid, &options(10.0, 25.0, 3)).unwrap();
    let (_, _, unplaced, cams) = align(&set, with_stranger(&set, 5), 10.0);
    let why = reasons(&cams);
    assert_eq!(unplaced, vec!["img_005.png".to_string()], "{why:?}");
}

/// The revisit after the first pass ([`spheremosaic::init::coarse::revisit`]), on a ring aligned at the
/// truth but for three photos: one in a wrong minimum 8° off, one held out as not belonging and
/// one held out as too weak, both 8° off. All three come back to within a fraction of a degree;
/// the others do not move.
#[test]
fn the_revisit_brings_back_a_lost_and_two_held_out_photos() {
    use spheremosaic::geometry::rotation::{angle_of, mat_to_quat, quat_to_mat};
    use spheremosaic::imaging::{auto_levels, build_all, BandPass};
    use spheremosaic::init::coarse::{revisit, RevisitInput, TOO_WEAK};
    let grid = Grid::parse("-20:10,20:10:18").unwrap();
    let set = synth_set(&ProceduralScene { seed: 5 }, &grid, &options(0.0, 0.0, 5)).unwrap();
    let (w, h) = (set.images[0].width, set.images[0].height);
    let pyr = build_all(&lumas(&set), auto_levels(w, h, 24), BandPass::default());
    let pairs = set.truth.adjacency.clone().unwrap();
    let truth: Vec<glam::DMat3> = set.truth.images.iter().map(|e| quat_to_mat(e.q)).collect();
    let off = |i: usize, axis: glam::DVec3| {
        glam::DMat3::from_axis_angle(axis.normalize(), 8f64.to_radians()) * truth[i]
    };
    let mut rot = truth.clone();
    let (lost, strange, weak) = (3, 7, 14);
    rot[lost] = off(lost, glam::DVec3::new(1.0, 0.5, 0.0));
    rot[strange] = off(strange, glam::DVec3::new(0.0, 1.0, 0.3));
    rot[weak] = off(weak, glam::DVec3::new(-1.0, 0.2, 0.0));
    let mut unplaced: Vec<Option<String>> = vec![None; 20];
    unplaced[strange] = Some("nothing in it matches".into());
    unplaced[weak] = Some(TOO_WEAK.into());
    let usable = vec![true; 20];
    let input = RevisitInput {
        pyramids: &pyr,
        pairs: &pairs,
        init: &truth,
        k: &set.truth.intrinsics,
        usable: &usable,
        base: 0,
        check: 1,
        range: 10f64.to_radians(),
    };
    let r = revisit(&input, &mut rot, &mut unplaced);
    assert_eq!(r.resected, vec![lost], "{r:?}");
    assert!(
        r.admitted.contains(&strange) && r.admitted.contains(&weak),
        "{r:?}"
    );
    assert!(unplaced.iter().all(Option::is_none), "{unplaced:?}");
    for (i, (a, t)) in rot.iter().zip(&truth).enumerate() {
        let err = angle_of(*a * t.transpose()).to_degrees();
        let tol = if [lost, strange, weak].contains(&i) {
            0.5
        } else {
            0.0
        };
        assert!(
            err <= tol,
            "photo {i}: {err}° off (q {:?})",
            mat_to_quat(*a)
        );
    }
}
