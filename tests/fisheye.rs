//! Fisheye lenses end to end (issue 29): a small procedural set shot through a 150° equisolid
//! fisheye, 6 around plus up and down, aligned from rough cameras and from the photos alone with
//! the lens named; the same photos forced through a rectilinear lens are not "good".
//! Synthetic scenes only (`spheremosaic::synth`), no `../shared`.

use spheremosaic::align::AlignOptions;
use spheremosaic::cameras::{CameraSet, Method};
use spheremosaic::geometry::Lens;
use spheremosaic::graph::Grid;
use spheremosaic::imaging::circle::find_set_circle;
use spheremosaic::pipeline::{align, cameras_from_photos, fill_surrounds_with, FovHint};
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
        None,
        |_| true,
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("give --lens equisolid"), "{err}");
}

/// A circular fisheye (issue 29): 185° circles of 190 px in 300×200 frames, 4 around plus
/// zenith and nadir, placed from the photos alone with the circle found from their dark
/// surround, then aligned: the circle is the true one, the cameras are right, the photos render.
#[test]
fn circular_fisheye_set_from_photos_finds_its_circle() {
    let (w, h, d) = (300, 200, 190.0);
    let o = SynthOptions {
        width: w,
        height: h,
        hfov_deg: 185.0 * w as f64 / d,
        roll_jitter_deg: 3.0,
        seed: 5,
        lens: Lens::Equidistant,
        circle_diameter: d,
        ..Default::default()
    };
    let grid = Grid::parse("0:4,90:1,-90:1").unwrap();
    let set = synth_set(&ProceduralScene { seed: 5 }, &grid, &o).unwrap();
    let truth = set.truth.intrinsics.circle.unwrap();
    let mut planes = lumas(&set);
    let circle = find_set_circle(&planes).expect("the circle is found");
    assert!(
        (circle.cx - truth.cx).abs() < 0.5
            && (circle.cy - truth.cy).abs() < 0.5
            && (circle.radius - truth.radius).abs() < 1.5,
        "{circle:?} vs {truth:?}"
    );
    fill_surrounds_with(&mut planes, &circle);
    let names: Vec<String> = set.init.images.iter().map(|e| e.name.clone()).collect();
    let placed = cameras_from_photos(
        &planes,
        &names,
        &FovHint::Unknown,
        Lens::Equidistant,
        Some(circle),
        |_| true,
    )
    .unwrap();
    assert!(placed.images.iter().all(|e| e.is_placed()));
    assert_eq!(placed.intrinsics.circle, Some(circle));
    let cams = align(
        planes,
        &placed,
        Method::Global,
        &AlignOptions::default(),
        |_| true,
    )
    .unwrap();
    let (rms, fe) = errors(&cams, &set.truth);
    eprintln!("circular fisheye: rms {rms:.5}°, focal {:.4} %", 100.0 * fe);
    assert!(rms <= 0.02, "rotation RMS {rms}°");
    assert!(fe.abs() <= 0.001, "focal error {fe}");
    assert_eq!(cams.intrinsics.circle, Some(circle));
    // The render takes nothing from outside the circles: the zenith is covered, with no black.
    let opts = spheremosaic::output::projection::RenderOptions {
        width: 360,
        ..Default::default()
    };
    let pano = spheremosaic::output::render(&set.images, &cams, &opts).unwrap();
    let dark = pano
        .data
        .chunks_exact(4)
        .filter(|p| p[3] > 0 && p[0].max(p[1]).max(p[2]) < 8)
        .count();
    let covered = pano.data.chunks_exact(4).filter(|p| p[3] > 0).count();
    assert!(covered * 100 >= 99 * 360 * 180, "covered {covered}");
    assert!(dark * 1000 < covered, "{dark} black pixels of {covered}");
}
