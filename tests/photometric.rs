//! Photometric model end to end: per-image gains, vignetting and noise (as
//! `../shared/bench/synth.py --gain-sigma 0.15 --vignette 0.3 --noise 2` makes them) are
//! estimated, and the rotations stay as accurate as on clean photos.

use spheremosaic::align::{AlignOptions, Aligner};
use spheremosaic::graph::Grid;
use spheremosaic::photometric::vignetting_factor;
use spheremosaic::synth::{pairwise_rotation_error_deg, synth_set, ProceduralScene, SynthOptions};

fn run(set: &spheremosaic::synth::SynthSet, opts: AlignOptions) -> (Aligner, f64) {
    let lumas = set.images.iter().map(|i| i.luminance()).collect();
    let mut al = Aligner::new(lumas, &set.init, opts).unwrap();
    al.run(|_| true).unwrap();
    let (rms, _) = pairwise_rotation_error_deg(al.rotations(), &set.truth.rotations());
    (al, rms)
}

#[test]
fn gains_vignetting_and_noise_are_compensated() {
    let grid = Grid::parse("0:12").unwrap();
    let o = SynthOptions {
        width: 320,
        height: 240,
        hfov_deg: 60.0,
        roll_jitter_deg: 3.0,
        seed: 5,
        gain_sigma: 0.15,
        vignette: 0.3,
        noise: 2.0,
        ..Default::default()
    };
    let set = synth_set(&ProceduralScene { seed: 5 }, &grid, &o).unwrap();
    let (al, rms) = run(&set, AlignOptions::default());
    let f_err = al.intrinsics().f / set.truth.intrinsics.f - 1.0;
    let m = al.photometric();
    let g0 = set.truth.images[0].gain.unwrap()[0];
    let gain_err = set
        .truth
        .images
        .iter()
        .zip(&m.gains)
        .map(|(t, g)| (g[1] / (t.gain.unwrap()[1] / g0)).ln().abs())
        .fold(0.0, f64::max);
    let corner = vignetting_factor(&m.vignetting, 1.0);
    eprintln!(
        "rms {rms:.5}°, focal {:.4} %, worst gain {:.4}, \
         V(corner) {corner:.4} (true 0.7)",
        f_err * 100.0,
        gain_err
    );
    assert!(rms <= 0.02, "rotation RMS {rms}°");
    assert!(f_err.abs() <= 0.002, "focal error {f_err}");
    assert!(gain_err < 0.02, "a gain is off by {gain_err} (log)");
    assert!(
        (corner - 0.7).abs() < 0.03,
        "vignetting at the corner {corner}"
    );
}
