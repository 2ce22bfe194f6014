//! Per-photo focal lengths (`AlignOptions::per_photo_focal`): a zoom lens that moved between shots.

use spheremosaic::align::{AlignOptions, Aligner};
use spheremosaic::geometry::Intrinsics;
use spheremosaic::graph::Grid;
use spheremosaic::synth::{
    pairwise_rotation_error_deg, render_view, synth_set, ProceduralScene, SynthOptions, SynthSet,
};

/// Each photo's true focal length, relative to the set's (±2 %).
const ZOOM: [f64; 10] = [
    1.0, 1.012, 0.99, 1.02, 0.985, 1.0, 1.015, 0.98, 1.006, 0.995,
];

/// A ring of 10 photos, each rendered at its own focal length `ZOOM[i] f`; the start is the
/// synthetic set's usual 2° / 5 % off, with one shared f.
fn zoomed_ring() -> SynthSet {
    let scene = ProceduralScene { seed: 4 };
    let o = SynthOptions {
        width: 320,
        height: 240,
        hfov_deg: 65.0,
        seed: 4,
        ..Default::default()
    };
    let mut set = synth_set(&scene, &Grid::parse("0:10").unwrap(), &o).unwrap();
    let k = set.truth.intrinsics;
    for (i, z) in ZOOM.iter().enumerate() {
        let ki = Intrinsics { f: k.f * z, ..k };
        set.images[i] = render_view(&scene, set.truth.images[i].q, &ki, 320, 240, 2);
    }
    set
}

fn align(set: &SynthSet, per_photo_focal: bool) -> Aligner {
    align_with(
        set,
        AlignOptions {
            per_photo_focal,
            ..Default::default()
        },
    )
}

fn align_with(set: &SynthSet, opts: AlignOptions) -> Aligner {
    let lumas = set.images.iter().map(|i| i.luminance()).collect();
    let mut al = Aligner::new(lumas, &set.init, opts).unwrap();
    al.run(|_| true).unwrap();
    al
}

#[test]
fn per_photo_focal_lengths_are_recovered_and_beat_one_shared_focal_length() {
    let set = zoomed_ring();
    let f_true = set.truth.intrinsics.f;
    let per = align(&set, true);
    let (rms, _) = pairwise_rotation_error_deg(per.rotations(), &set.truth.rotations());
    let cams = per.cameras();
    let f_err: Vec<f64> = (0..ZOOM.len())
        .map(|i| cams.intrinsics_of(i).f / (f_true * ZOOM[i]) - 1.0)
        .collect();
    let worst = f_err.iter().fold(0.0f64, |m, e| m.max(e.abs()));
    let shared = align(&set, false);
    let (rms_shared, _) = pairwise_rotation_error_deg(shared.rotations(), &set.truth.rotations());
    eprintln!(
        "per-photo: rms {rms:.5}°, worst focal {:.4} %; shared: rms {rms_shared:.5}°",
        worst * 100.0
    );
    assert!(rms <= 0.015, "per-photo rotation RMS {rms}°");
    assert!(worst <= 1e-3, "per-photo focal errors {f_err:?}");
    // One shared f cannot follow the zoom: the rotations absorb it.
    assert!(
        rms_shared > 3.0 * rms,
        "shared {rms_shared}° vs per-photo {rms}°"
    );
    // The reported shared f is the photos' geometric mean; every entry has its own f.
    let mean = (0..ZOOM.len())
        .map(|i| cams.intrinsics_of(i).f.ln())
        .sum::<f64>()
        / ZOOM.len() as f64;
    assert!((mean.exp() / cams.intrinsics.f - 1.0).abs() < 1e-9);
    assert!(cams.images.iter().all(|e| e.focal.is_some()));
    assert!(shared.cameras().images.iter().all(|e| e.focal.is_none()));
}

/// After a coarse search the focal lengths are freed only once the revisit has judged the photos
/// with one shared focal length: in the second pass, or in a pass of the two finest levels.
#[test]
fn per_photo_focal_lengths_after_a_coarse_search() {
    let set = zoomed_ring();
    let mut passes = Vec::new();
    let lumas = set.images.iter().map(|i| i.luminance()).collect();
    let opts = AlignOptions {
        per_photo_focal: true,
        search_range_deg: 10.0,
        ..Default::default()
    };
    let mut al = Aligner::new(lumas, &set.init, opts).unwrap();
    al.run(|p| {
        passes.push((p.pass, p.level));
        true
    })
    .unwrap();
    let (rms, _) = pairwise_rotation_error_deg(al.rotations(), &set.truth.rotations());
    let cams = al.cameras();
    let f_true = set.truth.intrinsics.f;
    let worst = (0..ZOOM.len())
        .map(|i| (cams.intrinsics_of(i).f / (f_true * ZOOM[i]) - 1.0).abs())
        .fold(0.0f64, f64::max);
    eprintln!(
        "with the search: rms {rms:.5}°, worst focal {:.4} %",
        worst * 100.0
    );
    assert!(rms <= 0.015, "rotation RMS {rms}°");
    assert!(worst <= 1e-3, "worst focal error {worst}");
    // The last pass went back to a coarser level than the finest.
    let last = passes.iter().rposition(|p| p.0 == 1).expect("a first pass");
    assert!(passes[last + 1..].iter().any(|p| p.1 > 0), "{passes:?}");
}

#[test]
fn per_photo_focal_needs_refined_intrinsics_and_a_fixed_principal_point() {
    let set = zoomed_ring();
    for opts in [
        AlignOptions {
            per_photo_focal: true,
            refine_principal_point: true,
            ..Default::default()
        },
        AlignOptions {
            per_photo_focal: true,
            intrinsics: spheremosaic::align::IntrinsicsMode::Fixed,
            ..Default::default()
        },
    ] {
        let lumas = set.images.iter().map(|i| i.luminance()).collect();
        let err = Aligner::new(lumas, &set.init, opts)
            .err()
            .expect("rejected");
        assert!(err.to_string().contains("per-photo"), "{err}");
    }
}
