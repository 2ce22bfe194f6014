//! End-to-end: a procedural 360° row is recovered from perturbed initial cameras.

use spheremosaic::adjacency::Grid;
use spheremosaic::align::{AlignOptions, Aligner};
use spheremosaic::image::Plane;
use spheremosaic::synth::{pairwise_rotation_error_deg, synth_set, ProceduralScene, SynthOptions};

fn lumas(set: &spheremosaic::synth::SynthSet) -> Vec<Plane> {
    set.images.iter().map(|i| i.luminance()).collect()
}

#[test]
fn procedural_row_is_recovered_to_hundredths_of_a_degree() {
    let grid = Grid::parse("0:12").unwrap();
    let o = SynthOptions {
        width: 320,
        height: 240,
        hfov_deg: 60.0,
        roll_jitter_deg: 3.0,
        seed: 3,
        ..Default::default()
    };
    let set = synth_set(&ProceduralScene { seed: 3 }, &grid, &o).unwrap();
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
}
