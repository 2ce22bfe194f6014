//! Fisheye lenses end to end (issue 29): a small procedural set shot through a 150° equisolid
//! fisheye, 6 around plus up and down, aligned from rough cameras and from the photos alone with
//! the lens named; the same photos forced through a rectilinear lens are not "good".
//! Synthetic scenes only (`spheremosaic::synth`), no `../shared`.

use spheremosaic::align::AlignOptions;
use spheremosaic::cameras::{CameraSet, Method};
use spheremosaic::geometry::Lens;
use spheremosaic::graph::Grid;
use spheremosaic::pipeline::{align, cameras_from_photos, FovHint};
use spheremosaic::synth::SynthOptions;
use spheremosaic::synth::{pairwise_rotation_error_deg, synth_set, ProceduralScene, SynthSet};
use spheremosaic::Plane;

/// `width × 2/3 width` photos.
fn fisheye_set(lens: Lens, width: usize) -> SynthSet {
    let o = SynthOptions {
        width,
        height: width * 2 / 3,
        hfov_deg: 150.0,
        roll_jitter_deg: 3.0,
        init_rot_deg: 2.0,
        init_f_pct: 4.0,
        seed: 3,
        lens,
        ..Default::default()
    };
    synth_set(
        &ProceduralScene { seed: 3 },
        &Grid::parse("0:6,80:1,-80:1").unwrap(),
        &o,
    )
    .unwrap()
}

fn lumas(set: &SynthSet) -> Vec<Plane> {
    set.images.iter().map(|i| i.luminance()).collect()
}

/// Rotation RMS over all pairs (degrees) and the relative focal error of `cams` against `truth`.
fn errors(cams: &CameraSet, truth: &CameraSet) -> (f64, f64) {
    let est: Vec<_> = cams.images.iter().map(|e| e.q).collect();
    let (rms, _) = pairwise_rotation_error_deg(&est, &truth.rotations());
    (rms, cams.intrinsics.f / truth.intrinsics.f - 1.0)
}

#[test]
fn equisolid_set_aligns_from_rough_cameras() {
    let set = fisheye_set(Lens::Equisolid, 300);
    assert_eq!(set.init.intrinsics.lens, Lens::Equisolid);
    let cams = align(
        lumas(&set),
        &set.init,
        Method::Global,
        &AlignOptions::default(),
        |_| true,
    )
    .unwrap();
    let (rms, fe) = errors(&cams, &set.truth);
    eprintln!(
        "from rough cameras: rms {rms:.5}°, focal {:.4} %",
        100.0 * fe
    );
    assert!(rms <= 0.02, "rotation RMS {rms}°");
    assert!(fe.abs() <= 0.001, "focal error {fe}");
    assert_eq!(cams.intrinsics.lens, Lens::Equisolid);
}

/// The wrong lens is never "good": the fisheye photos placed by themselves as if rectilinear
/// place nowhere, and the error names the lens that does place them, the true one.
#[test]
fn a_fisheye_set_forced_rectilinear_names_the_lens() {
    let set = fisheye_set(Lens::Equisolid, 450);
    let names: Vec<String> = set.init.images.iter().map(|e| e.name.clone()).collect();
    let err = cameras_from_photos(
        &lumas(&set),
        &names,
        &FovHint::Unknown,
        Lens::Rectilinear,
        |_| true,
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("give --lens equisolid"), "{err}");
}
