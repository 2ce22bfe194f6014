//! End-to-end tests on synthetic photos: views of a procedural sphere (piecewise-constant random
//! cells at three scales, so corners are T- and X-junctions with random surroundings), rendered
//! with exact cameras. No data files needed.

use glam::{DMat3, DVec3};

use super::geometry::quat_to_mat;
use super::*;
use crate::geometry::rotation::{angle_of, exp_so3};

fn hash(x: i64, y: i64, z: i64, seed: u64) -> f32 {
    let mut h = (x as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (y as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
        ^ (z as u64).wrapping_mul(0x1656_67B1_9E37_79F9)
        ^ seed.wrapping_mul(0xD6E8_FEB8_6659_FD93);
    h ^= h >> 33;
    h = h.wrapping_mul(0xFF51_AFD7_ED55_8CCD);
    h ^= h >> 33;
    (h >> 40) as f32 / (1u64 << 24) as f32
}

/// Luminance of the scene in world direction `d`.
fn scene(d: DVec3, seed: u64) -> f32 {
    let r1 = exp_so3(DVec3::new(0.3, 0.7, -0.2));
    let r2 = exp_so3(DVec3::new(-0.5, 0.1, 0.9));
    let cell = |p: DVec3, s: u64| {
        hash(
            p.x.floor() as i64,
            p.y.floor() as i64,
            p.z.floor() as i64,
            s,
        )
    };
    0.5 * cell(d * 9.0, seed)
        + 0.3 * cell(r1 * d * 21.0, seed + 1)
        + 0.2 * cell(r2 * d * 47.0, seed + 2)
}

/// A `w × h` view at focal `f` with world → camera rotation `r` (2×2 supersampled).
fn render(w: usize, h: usize, f: f64, r: DMat3, seed: u64) -> Vec<f32> {
    let (cx, cy) = ((w as f64 - 1.0) / 2.0, (h as f64 - 1.0) / 2.0);
    let c = r.transpose();
    let mut out = Vec::with_capacity(w * h);
    for v in 0..h {
        for u in 0..w {
            let mut acc = 0.0;
            for (du, dv) in [(-0.25, -0.25), (0.25, -0.25), (-0.25, 0.25), (0.25, 0.25)] {
                let ray = DVec3::new((u as f64 + du - cx) / f, (v as f64 + dv - cy) / f, 1.0);
                acc += scene(c * ray.normalize(), seed);
            }
            out.push(acc / 4.0);
        }
    }
    out
}

/// World → camera rotation for yaw (right), pitch (up), roll, degrees (the crate's convention).
fn ypr(yaw: f64, pitch: f64, roll: f64) -> DMat3 {
    let c = DMat3::from_rotation_y(yaw.to_radians())
        * DMat3::from_rotation_x(pitch.to_radians())
        * DMat3::from_rotation_z(roll.to_radians());
    c.transpose()
}

struct Shot {
    w: usize,
    h: usize,
    f: f64,
    r: DMat3,
    seed: u64,
}

/// A hand-held 360° row of `n` photos (jittered), `hfov` across the longer side of 320×240.
fn ring(n: usize, hfov: f64) -> Vec<Shot> {
    let f = 160.0 / (hfov.to_radians() / 2.0).tan();
    (0..n)
        .map(|k| {
            let j = |a: u64| (hash(k as i64, 7, 3, a) as f64 - 0.5) * 2.0;
            Shot {
                w: 320,
                h: 240,
                f,
                r: ypr(
                    k as f64 * 360.0 / n as f64 + 3.0 * j(1),
                    3.0 * j(2),
                    2.0 * j(3),
                ),
                seed: 5,
            }
        })
        .collect()
}

fn photos(shots: &[Shot]) -> Vec<Vec<f32>> {
    shots
        .iter()
        .map(|s| render(s.w, s.h, s.f, s.r, s.seed))
        .collect()
}

fn inputs<'a>(shots: &[Shot], lumas: &'a [Vec<f32>]) -> Vec<PhotoInput<'a>> {
    shots
        .iter()
        .zip(lumas)
        .map(|(s, l)| PhotoInput {
            width: s.w,
            height: s.h,
            luma: l,
        })
        .collect()
}

/// Largest relative-rotation error (degrees) over all pairs of the given photos.
fn max_pair_error(pl: &Placement, shots: &[Shot], which: &[usize]) -> f64 {
    let mut worst: f64 = 0.0;
    for (k, &i) in which.iter().enumerate() {
        for &j in &which[k + 1..] {
            let est = quat_to_mat(pl.rotations[j]) * quat_to_mat(pl.rotations[i]).transpose();
            let tru = shots[j].r * shots[i].r.transpose();
            worst = worst.max(angle_of(est.transpose() * tru).to_degrees());
        }
    }
    worst
}

/// A fixed shuffle of `0..n`.
fn shuffled(n: usize) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..n).collect();
    idx.sort_by(|&a, &b| hash(a as i64, 1, 2, 99).total_cmp(&hash(b as i64, 1, 2, 99)));
    idx
}

#[test]
fn places_a_shuffled_ring_without_a_field_of_view() {
    let base = ring(10, 65.0);
    let f_true = base[0].f;
    let order = shuffled(base.len());
    let shots: Vec<Shot> = order.iter().map(|&k| Shot { ..base[k] }).collect();
    let lumas = photos(&shots);
    let pl = place(&inputs(&shots, &lumas), &Hints::default()).unwrap();
    assert!(pl.unplaced.is_empty(), "{:?}", pl.unplaced);
    let all: Vec<usize> = (0..shots.len()).collect();
    let err = max_pair_error(&pl, &shots, &all);
    assert!(err < 0.3, "max pair error {err}°");
    assert!(
        (pl.focal / f_true - 1.0).abs() < 0.01,
        "f {} vs {f_true}: sweep {:?} h {:?} init {} kappa {} rms {}",
        pl.focal,
        pl.report.focal_sweep,
        pl.report.focal_homographies,
        pl.report.focal_initial,
        pl.kappa,
        pl.report.rms_px
    );
    assert!(pl.focal_per_photo.iter().all(|f| f.is_none()));
    // The ring's neighbours are adjacent (10 photos of a closed loop: at least 10 pairs).
    assert!(pl.adjacency.len() >= 10, "{:?}", pl.adjacency);
    assert!(pl.adjacency.iter().all(|&[i, j]| i < j));
}

#[test]
fn finds_the_focal_length_of_a_wide_lens_with_a_wrong_hint() {
    // 100° lens, EXIF hint says 90°: the hint only narrows the search.
    let shots = ring(7, 100.0);
    let lumas = photos(&shots);
    let hints = Hints {
        hfov_deg: Some(90.0),
        ..Default::default()
    };
    let pl = place(&inputs(&shots, &lumas), &hints).unwrap();
    assert!(pl.unplaced.is_empty(), "{:?}", pl.unplaced);
    assert!((pl.focal / shots[0].f - 1.0).abs() < 0.01, "f {}", pl.focal);
    let all: Vec<usize> = (0..shots.len()).collect();
    assert!(max_pair_error(&pl, &shots, &all) < 0.3);
}

#[test]
fn gives_a_zoomed_photo_its_own_focal_length() {
    let mut shots = ring(9, 65.0);
    shots[4].f *= 1.15;
    let lumas = photos(&shots);
    let pl = place(&inputs(&shots, &lumas), &Hints::default()).unwrap();
    assert!(pl.unplaced.is_empty(), "{:?}", pl.unplaced);
    let f4 = pl.focal_per_photo[4].expect("photo 4 has its own focal length");
    assert!(
        (f4 / shots[4].f - 1.0).abs() < 0.01,
        "{f4} vs {}",
        shots[4].f
    );
    assert!((pl.focal / shots[0].f - 1.0).abs() < 0.01);
    for (i, f) in pl.focal_per_photo.iter().enumerate() {
        assert!(i == 4 || f.is_none(), "photo {i}: {f:?}");
    }
    let all: Vec<usize> = (0..shots.len()).collect();
    assert!(max_pair_error(&pl, &shots, &all) < 0.3);
}

#[test]
fn leaves_out_a_stranger_of_another_size() {
    let mut shots = ring(9, 65.0);
    let f = shots[0].f;
    // Another scene, portrait.
    shots.insert(
        3,
        Shot {
            w: 240,
            h: 320,
            f,
            r: ypr(20.0, 5.0, 0.0),
            seed: 77,
        },
    );
    let lumas = photos(&shots);
    let pl = place(&inputs(&shots, &lumas), &Hints::default()).unwrap();
    assert_eq!(pl.unplaced.len(), 1, "{:?}", pl.unplaced);
    assert_eq!(pl.unplaced[0].index, 3);
    assert!(!pl.unplaced[0].reason.is_empty());
    assert!(!pl.placed[3]);
    assert!(pl.adjacency.iter().all(|&[i, j]| i != 3 && j != 3));
    let rest: Vec<usize> = (0..shots.len()).filter(|&i| i != 3).collect();
    assert!(max_pair_error(&pl, &shots, &rest) < 0.3);
}

#[test]
fn places_portrait_and_landscape_shots_of_one_camera() {
    let mut shots = ring(9, 65.0);
    let f = shots[0].f;
    for k in [1, 4, 6] {
        // Portrait: the camera rolled by 90°, the photo 240×320, same focal length.
        shots[k].w = 240;
        shots[k].h = 320;
        shots[k].r = DMat3::from_rotation_z(std::f64::consts::FRAC_PI_2).transpose() * shots[k].r;
        shots[k].f = f;
    }
    let lumas = photos(&shots);
    let pl = place(&inputs(&shots, &lumas), &Hints::default()).unwrap();
    assert!(pl.unplaced.is_empty(), "{:?}", pl.unplaced);
    let all: Vec<usize> = (0..shots.len()).collect();
    let err = max_pair_error(&pl, &shots, &all);
    assert!(err < 0.3, "{err}");
    assert!((pl.focal / f - 1.0).abs() < 0.01);
}

#[test]
fn reports_progress_stage_by_stage() {
    let shots = ring(6, 80.0);
    let lumas = photos(&shots);
    let inp = inputs(&shots, &lumas);
    let mut p = Placer::new(&inp, &Hints::default()).unwrap();
    let mut seen = Vec::new();
    loop {
        match p.step().unwrap() {
            Step::Working(pr) => {
                assert!(pr.done <= pr.total);
                seen.push(pr.stage);
            }
            Step::Done(pl) => {
                assert!(pl.unplaced.is_empty());
                break;
            }
        }
    }
    assert_eq!(seen.first(), Some(&Stage::Features));
    assert_eq!(seen.last(), Some(&Stage::Matching));
    assert!(seen.windows(2).all(|w| w[0] as u8 <= w[1] as u8));
    assert_eq!(p.step(), Err(AutoError::Finished));
    // Cancelling from the callback.
    let r = place_with(&inp, &Hints::default(), Options::default(), |pr| {
        pr.stage == Stage::Features
    });
    assert_eq!(r, Err(AutoError::Cancelled));
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let l = vec![0.5f32; 100];
    let one = [PhotoInput {
        width: 10,
        height: 10,
        luma: &l,
    }];
    assert_eq!(
        place(&one, &Hints::default()).unwrap_err(),
        AutoError::TooFewPhotos(1)
    );
    let bad = [
        one[0],
        PhotoInput {
            width: 11,
            height: 10,
            luma: &l,
        },
    ];
    assert!(matches!(
        place(&bad, &Hints::default()),
        Err(AutoError::BadPhoto { index: 1, .. })
    ));
    let hint = Hints {
        hfov_deg: Some(f64::NAN),
        ..Default::default()
    };
    assert!(matches!(
        place(&[one[0], one[0]], &hint),
        Err(AutoError::BadHint(_))
    ));
    // Flat, tiny, NaN-filled and unrelated photos: no panic, a plain error.
    let flat = vec![0.2f32; 200 * 150];
    let nan = vec![f32::NAN; 200 * 150];
    let noise: Vec<f32> = (0..200 * 150).map(|i| hash(i, 0, 0, 3)).collect();
    let tiny = vec![0.0f32; 4];
    let odd = [
        PhotoInput {
            width: 200,
            height: 150,
            luma: &flat,
        },
        PhotoInput {
            width: 200,
            height: 150,
            luma: &nan,
        },
        PhotoInput {
            width: 200,
            height: 150,
            luma: &noise,
        },
        PhotoInput {
            width: 2,
            height: 2,
            luma: &tiny,
        },
    ];
    match place(&odd, &Hints::default()) {
        Err(AutoError::NothingPlaced(u)) => {
            assert_eq!(u.len(), 4);
            assert!(u.iter().all(|x| !x.reason.is_empty()));
            assert!(u[3].reason.contains("too small"), "{}", u[3].reason);
        }
        other => panic!("{other:?}"),
    }
}

/// The `good` set of issue 33 (`spheremosaic synth --grid 0:8 --hfov 70 --width 320 --height
/// 240 --seed 1`: a level 360° row of the smooth procedural scene, whose round discs give few
/// stable corners), as luminance, with its true rotations (world → camera).
fn smooth_row() -> (Vec<Plane>, Vec<DMat3>) {
    use crate::graph::grid::Grid;
    use crate::synth::{synth_set, ProceduralScene, SynthOptions};
    let o = SynthOptions {
        hfov_deg: 70.0,
        seed: 1,
        ..Default::default()
    };
    let set = synth_set(
        &ProceduralScene { seed: 1 },
        &Grid::parse("0:8").unwrap(),
        &o,
    )
    .unwrap();
    let lumas = set.images.iter().map(|im| im.luminance()).collect();
    let truth = set.truth.images.iter().map(|e| quat_to_mat(e.q)).collect();
    (lumas, truth)
}

fn inputs_of(lumas: &[Plane]) -> Vec<PhotoInput<'_>> {
    lumas.iter().map(PhotoInput::from).collect()
}

/// Largest pair error (degrees) of the photos `which` against `truth`.
fn max_error_vs(pl: &Placement, truth: &[DMat3], which: &[usize]) -> f64 {
    let shots: Vec<Shot> = truth
        .iter()
        .map(|&r| Shot {
            w: 0,
            h: 0,
            f: 0.0,
            r,
            seed: 0,
        })
        .collect();
    max_pair_error(pl, &shots, which)
}

#[test]
fn the_dense_fallback_places_a_smooth_row_the_features_cannot() {
    let (lumas, truth) = smooth_row();
    let photos = inputs_of(&lumas);
    let without = Options {
        dense: false,
        ..Default::default()
    };
    let features = place_with(&photos, &Hints::default(), without, |_| true).unwrap();
    let n_features = features.placed.iter().filter(|&&p| p).count();
    assert!(
        n_features < 8,
        "the features alone placed {n_features} of 8"
    );
    let pl = place(&photos, &Hints::default()).unwrap();
    assert!(pl.placed.iter().all(|&p| p), "{:?}", pl.unplaced);
    let all: Vec<usize> = (0..8).collect();
    let err = max_error_vs(&pl, &truth, &all);
    // Close enough for the dense aligner (its basin is about 2°).
    assert!(err < 1.0, "pair error {err}°");
    let f_true = 160.0 / 35f64.to_radians().tan();
    assert!((pl.focal / f_true - 1.0).abs() < 0.02, "f {}", pl.focal);
}

#[test]
fn the_dense_fallback_does_not_attach_a_stranger() {
    use crate::geometry::camera::Intrinsics;
    use crate::geometry::rotation::from_yaw_pitch_roll;
    use crate::synth::{render_view, ProceduralScene};
    let (mut lumas, _) = smooth_row();
    // A view of the same scene straight above the row (pitch 80°: its lowest edge at 53°, the
    // row's top at 27°): the same kind of detail, nothing in common with any photo.
    let k = Intrinsics::from_hfov_lens(crate::geometry::Lens::Rectilinear, 70.0, 320, 240).unwrap();
    let q = from_yaw_pitch_roll(0.4, 80f64.to_radians(), 0.0);
    lumas.insert(
        3,
        render_view(&ProceduralScene { seed: 1 }, q, &k, 320, 240, 2).luminance(),
    );
    let pl = place(&inputs_of(&lumas), &Hints::default()).unwrap();
    assert!(!pl.placed[3], "the stranger was placed");
    let placed = pl.placed.iter().filter(|&&p| p).count();
    assert_eq!(placed, 8, "{:?}", pl.unplaced);
}
