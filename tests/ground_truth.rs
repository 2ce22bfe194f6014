//! End-to-end: a procedural 360° row is recovered from perturbed initial cameras.

use spheremosaic::align::{AlignOptions, Aligner};
use spheremosaic::graph::Grid;
use spheremosaic::imaging::Plane;
use spheremosaic::synth::{pairwise_rotation_error_deg, synth_set, ProceduralScene, SynthOptions};

fn lumas(set: &spheremosaic::synth::SynthSet) -> Vec<Plane> {
    set.images.iter().map(|i| i.luminance()).collect()
}

/// A 12-photo 320×240 ring of the procedural scene (seed 3), 60° views.
fn ring(o: SynthOptions) -> spheremosaic::synth::SynthSet {
    let grid = Grid::parse("0:12").unwrap();
    let o = SynthOptions {
        width: 320,
        height: 240,
        hfov_deg: 60.0,
        seed: 3,
        ..o
    };
    synth_set(&ProceduralScene { seed: 3 }, &grid, &o).unwrap()
}

#[test]
fn procedural_row_is_recovered_to_hundredths_of_a_degree() {
    let set = ring(SynthOptions {
        roll_jitter_deg: 3.0,
        ..Default::default()
    });
    let truth = set.truth.rotations();
    let (init_rms, _) = pairwise_rotation_error_deg(&set.init.rotations(), &truth);
    let t = std::time::Instant::now();
    let mut al = Aligner::new(lumas(&set), &set.init, AlignOptions::default()).unwrap();
    al.run(|p| {
        eprintln!(
            "level {} it {} obj {:.6e} step {:.4}° f {:.3} mu {:.1e} acc {}",
            p.level, p.iteration, p.objective, p.step_deg, p.focal, p.damping, p.accepted
        );
        true
    })
    .unwrap();
    let (rms, max) = pairwise_rotation_error_deg(al.rotations(), &truth);
    let f_err = al.intrinsics().f / set.truth.intrinsics.f - 1.0;
    eprintln!(
        "init {init_rms:.3}° → rms {rms:.5}° max {max:.5}°, focal err {:.4}%, {:?}",
        f_err * 100.0,
        t.elapsed()
    );
    assert!(rms <= 0.02, "rotation RMS {rms}°");
    assert!(f_err.abs() <= 0.002, "focal error {f_err}");
    // The loop closes: the seam between the last and the first photo is as good as any other.
    let closing = pairwise_rotation_error_deg(
        &[al.rotations()[11], al.rotations()[0]],
        &[truth[11], truth[0]],
    )
    .0;
    assert!(closing <= 0.02, "closing pair error {closing}°");
}

#[test]
fn a_textureless_image_does_not_diverge_and_is_reported() {
    // Wide views, so the ring stays closed through 3–5 without the flat image 4.
    let grid = Grid::parse("0:12").unwrap();
    let o = SynthOptions {
        width: 240,
        height: 180,
        hfov_deg: 90.0,
        seed: 4,
        ..Default::default()
    };
    let set = synth_set(&ProceduralScene { seed: 4 }, &grid, &o).unwrap();
    let mut l = lumas(&set);
    l[4] = Plane::new(240, 180, 0.4);
    let mut al = Aligner::new(l, &set.init, AlignOptions::default()).unwrap();
    al.run(|_| true).unwrap();
    let cams = al.cameras();
    let flat = &cams.images[4];
    assert!(flat.q.iter().all(|v| v.is_finite()));
    assert!(flat.stats.as_ref().unwrap().weakly_constrained);
    // It keeps its initial rotation; the others are still recovered.
    assert_eq!(flat.q, set.init.images[4].q);
    let keep: Vec<usize> = (0..12).filter(|&i| i != 4).collect();
    let est: Vec<_> = keep.iter().map(|&i| cams.images[i].q).collect();
    let tru: Vec<_> = keep.iter().map(|&i| set.truth.images[i].q).collect();
    let (rms, _) = pairwise_rotation_error_deg(&est, &tru);
    assert!(rms < 0.05, "others RMS {rms}°");
    assert!(cams
        .images
        .iter()
        .enumerate()
        .all(|(i, e)| i == 4 || !e.stats.as_ref().unwrap().weakly_constrained));
}

#[test]
fn no_step_turns_a_photo_beyond_the_trust_radius() {
    // Start 3° off with a 1° trust radius: every step is capped, yet the ring still converges.
    let set = ring(SynthOptions {
        init_rot_deg: 3.0,
        ..Default::default()
    });
    let opts = AlignOptions {
        max_step_deg: 1.0,
        ..AlignOptions::default()
    };
    let mut al = Aligner::new(lumas(&set), &set.init, opts).unwrap();
    let mut largest = 0.0f64;
    al.run(|p| {
        largest = largest.max(p.step_deg);
        true
    })
    .unwrap();
    let (rms, _) = pairwise_rotation_error_deg(al.rotations(), &set.truth.rotations());
    assert!(largest <= 1.0 + 1e-9, "a step of {largest}°");
    assert!(rms <= 0.02, "rotation RMS {rms}°");
    // Unlimited, the first coarse steps are longer than 1°, so the test above can fail.
    let mut al = Aligner::new(lumas(&set), &set.init, AlignOptions::default()).unwrap();
    let mut first = 0.0f64;
    al.run(|p| {
        first = first.max(p.step_deg);
        true
    })
    .unwrap();
    assert!(
        first > 1.0,
        "the unlimited run's longest step is only {first}°"
    );
    let bad = AlignOptions {
        max_step_deg: -1.0,
        ..AlignOptions::default()
    };
    let e = Aligner::new(lumas(&set), &set.init, bad)
        .err()
        .expect("rejected");
    assert!(e.to_string().contains("largest step"), "{e}");
}
