//! Radial lens distortion end to end: a procedural ring shot through a barrel lens is aligned with
//! k1 refined from 0, and rendering undistorts the photos.

use glam::{DVec2, DVec3};
use spheremosaic::align::{AlignOptions, Aligner};
use spheremosaic::geometry::{Intrinsics, RadialTerms};
use spheremosaic::graph::Grid;
use spheremosaic::imaging::Plane;
use spheremosaic::output::projection::{Projection, RenderOptions};
use spheremosaic::output::render;
use spheremosaic::synth::{
    pairwise_rotation_error_deg, synth_set, ProceduralScene, Scene, SynthOptions,
};

fn lumas(set: &spheremosaic::synth::SynthSet) -> Vec<Plane> {
    set.images.iter().map(|i| i.luminance()).collect()
}

#[test]
fn barrel_ring_converges_with_k1_from_zero() {
    let grid = Grid::parse("0:12").unwrap();
    let o = SynthOptions {
        width: 320,
        height: 240,
        hfov_deg: 60.0,
        roll_jitter_deg: 2.0,
        init_rot_deg: 2.0,
        init_f_pct: 5.0,
        seed: 4,
        radial_k1: -0.05,
        ..Default::default()
    };
    let set = synth_set(&ProceduralScene { seed: 4 }, &grid, &o).unwrap();
    assert_eq!(set.init.intrinsics.k1, 0.0);
    assert_eq!(set.truth.intrinsics.k1, -0.05);
    let truth = set.truth.rotations();
    let opts = AlignOptions {
        refine_distortion: RadialTerms::K1,
        ..Default::default()
    };
    let mut al = Aligner::new(lumas(&set), &set.init, opts).unwrap();
    al.run(|_| true).unwrap();
    let (rms, max) = pairwise_rotation_error_deg(al.rotations(), &truth);
    let k = al.intrinsics();
    let f_err = k.f / set.truth.intrinsics.f - 1.0;
    eprintln!(
        "rms {rms:.5}° max {max:.5}°, focal err {:.4} %, k1 {:.5}",
        f_err * 100.0,
        k.k1
    );
    assert!((k.k1 + 0.05).abs() <= 0.005, "k1 = {}", k.k1);
    assert!(rms <= 0.02, "rotation RMS {rms}°");
    assert!(f_err.abs() <= 0.002, "focal error {f_err}");
    assert_eq!(k.k2, 0.0, "k2 is not refined with RadialTerms::K1");
}

#[test]
fn undistort_of_distort_is_the_identity() {
    for (k1, k2) in [(-0.05, 0.0), (-0.15, 0.02), (0.07, 0.0)] {
        let k = Intrinsics {
            k1,
            k2,
            ..Intrinsics::from_hfov(60.0, 640, 480).unwrap()
        };
        k.validate_for_size(640, 480).unwrap();
        for (u, v) in [(0.0, 0.0), (639.0, 0.0), (320.0, 17.5), (100.25, 479.0)] {
            let nd = DVec2::new((u - k.cx) / k.f, (v - k.cy) / k.f);
            let nu = k.undistort(nd).unwrap();
            assert!(
                (k.distort(nu) - nd).length() < 1e-14,
                "{k1} {k2} ({u}, {v})"
            );
            let (pu, pv) = k.project(k.unproject(u, v)).unwrap();
            assert!((pu - u).abs() < 1e-9 && (pv - v).abs() < 1e-9);
        }
    }
}

/// Mean absolute error along the horizon between a mosaic and the scene.
fn horizon_error(out: &spheremosaic::imaging::RgbaImage, scene: &dyn Scene, rows: &[usize]) -> f32 {
    let (w, h) = (out.width, out.height);
    let (mut err, mut n) = (0.0, 0);
    for &y in rows {
        for x in (0..w).step_by(3) {
            let lon = ((x as f64 + 0.5) / w as f64 - 0.5) * std::f64::consts::TAU;
            let lat = (0.5 - (y as f64 + 0.5) / h as f64) * std::f64::consts::PI;
            let d = DVec3::new(lat.cos() * lon.sin(), -lat.sin(), lat.cos() * lon.cos());
            let want = scene.color(d);
            let px = &out.data[(y * w + x) * 4..][..4];
            assert_eq!(px[3], 255);
            err += (0..3).map(|c| (px[c] as f32 - want[c]).abs()).sum::<f32>() / 3.0;
            n += 1;
        }
    }
    err / n as f32
}

#[test]
fn rendering_undistorts_the_photos() {
    let scene = ProceduralScene { seed: 6 };
    let grid = Grid::parse("0:8").unwrap();
    let o = SynthOptions {
        width: 200,
        height: 150,
        hfov_deg: 75.0,
        supersample: 1,
        radial_k1: -0.12,
        ..Default::default()
    };
    let set = synth_set(&scene, &grid, &o).unwrap();
    let opts = RenderOptions {
        width: 720,
        projection: Projection::Equirectangular,
    };
    // Rows on and a little off the horizon, where several photos overlap near their borders.
    let rows = [150, 165, 180, 195, 210];
    let good = horizon_error(
        &render(&set.images, &set.truth, &opts).unwrap(),
        &scene,
        &rows,
    );
    let mut pinhole = set.truth.clone();
    pinhole.intrinsics.k1 = 0.0;
    let bad = horizon_error(
        &render(&set.images, &pinhole, &opts).unwrap(),
        &scene,
        &rows,
    );
    eprintln!("mean abs error: with the lens model {good:.2}, ignoring it {bad:.2}");
    assert!(good < 25.0, "{good}");
    assert!(
        bad > 1.3 * good,
        "ignoring distortion should be visibly worse: {bad} vs {good}"
    );
}

#[test]
fn cameras_json_without_k_loads_and_a_folding_lens_is_an_error() {
    use spheremosaic::cameras::CameraSet;
    let json = |intr: &str| {
        format!(
            r#"{{"intrinsics": {intr}, "images": [{{"name": "a.png", "width": 640, "height": 480, "q": [1, 0, 0, 0]}}]}}"#
        )
    };
    let set = CameraSet::from_json_str(&json(r#"{"f": 500, "cx": 319.5, "cy": 239.5}"#)).unwrap();
    assert_eq!((set.intrinsics.k1, set.intrinsics.k2), (0.0, 0.0));
    // A pinhole camera writes no k1/k2, so files stay as they were.
    assert!(!set.to_json_string().contains("k1"));
    let set = CameraSet::from_json_str(&json(
        r#"{"f": 500, "cx": 319.5, "cy": 239.5, "k1": -0.05, "k2": 0.001}"#,
    ))
    .unwrap();
    assert_eq!((set.intrinsics.k1, set.intrinsics.k2), (-0.05, 0.001));
    assert!(set.to_json_string().contains("\"k1\""));
    // k1 = −1 folds back well inside a 640×480 frame at f = 500: no ray for the corners.
    let err =
        CameraSet::from_json_str(&json(r#"{"f": 500, "cx": 319.5, "cy": 239.5, "k1": -1.0}"#))
            .expect_err("a folding lens is rejected");
    assert!(err.to_string().contains("folds back"), "{err}");
}
