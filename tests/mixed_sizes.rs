//! Photos of different sizes from one camera (a portrait shot among landscape ones): shared focal
//! length, each principal point at the same offset from its own image's centre.

use spheremosaic::align::{AlignOptions, Aligner};
use spheremosaic::graph::Grid;
use spheremosaic::synth::{
    pairwise_rotation_error_deg, render_view, synth_set, ProceduralScene, SynthOptions,
};

#[test]
fn a_portrait_photo_among_landscape_ones_is_aligned() {
    let scene = ProceduralScene { seed: 8 };
    let o = SynthOptions {
        width: 320,
        height: 240,
        hfov_deg: 65.0,
        seed: 8,
        ..Default::default()
    };
    let mut set = synth_set(&scene, &Grid::parse("0:10").unwrap(), &o).unwrap();
    // Photo 3 is portrait: same camera (f, principal point offset), sensor turned.
    let k = set.truth.intrinsics.for_image(320, 240, 240, 320);
    set.images[3] = render_view(&scene, set.truth.images[3].q, &k, 240, 320, 2);
    for cams in [&mut set.truth, &mut set.init] {
        (cams.images[3].width, cams.images[3].height) = (240, 320);
    }
    let lumas = set.images.iter().map(|i| i.luminance()).collect();
    let mut al = Aligner::new(lumas, &set.init, AlignOptions::default()).unwrap();
    al.run(|_| true).unwrap();
    let (rms, max) = pairwise_rotation_error_deg(al.rotations(), &set.truth.rotations());
    let f_err = al.intrinsics().f / set.truth.intrinsics.f - 1.0;
    eprintln!("rms {rms:.5}° max {max:.5}° focal {:.4} %", f_err * 100.0);
    assert!(rms <= 0.02, "rotation RMS {rms}°");
    assert!(f_err.abs() <= 0.002, "focal error {f_err}");
    // The portrait photo itself is placed as well as the others.
    let cams = al.cameras();
    let (rms3, _) = pairwise_rotation_error_deg(
        &[cams.images[2].q, cams.images[3].q, cams.images[4].q],
        &[
            set.truth.images[2].q,
            set.truth.images[3].q,
            set.truth.images[4].q,
        ],
    );
    assert!(rms3 <= 0.03, "portrait photo: {rms3}°");
}
