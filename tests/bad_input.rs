//! Bad input gives a clear error, never a panic.

use std::process::Command;

use spheremosaic::align::{AlignOptions, Aligner};
use spheremosaic::cameras::{CameraEntry, CameraSet};
use spheremosaic::geometry::rotation::from_yaw_pitch_roll;
use spheremosaic::geometry::Intrinsics;
use spheremosaic::imaging::Plane;
use spheremosaic::Error;

fn cams(n: usize, yaw_step_deg: f64) -> CameraSet {
    let images = (0..n)
        .map(|i| {
            let q = from_yaw_pitch_roll((i as f64 * yaw_step_deg).to_radians(), 0.0, 0.0);
            CameraEntry::new(format!("img_{i}.png"), 64, 48, q)
        })
        .collect();
    CameraSet::new(Intrinsics::from_hfov(60.0, 64, 48).unwrap(), images)
}

fn planes(n: usize) -> Vec<Plane> {
    (0..n)
        .map(|i| Plane::from_fn(64, 48, |u, v| ((u * 7 + v * 13 + i) % 17) as f32 / 17.0))
        .collect()
}

fn err(lumas: Vec<Plane>, c: &CameraSet) -> String {
    match Aligner::new(lumas, c, AlignOptions::default()) {
        Ok(_) => panic!("expected an error"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn too_few_images() {
    assert!(matches!(
        Aligner::new(vec![], &cams(1, 20.0), AlignOptions::default()),
        Err(Error::TooFewImages(0))
    ));
    assert!(err(planes(1), &cams(1, 20.0)).contains("at least 2"));
}

#[test]
fn images_of_different_sizes_name_the_odd_one() {
    let mut p = planes(3);
    p[2] = Plane::new(50, 40, 0.5);
    let e = err(p, &cams(3, 20.0));
    assert!(e.contains("img_2.png") && e.contains("50×40"), "{e}");
}

#[test]
fn adjacency_naming_a_missing_image() {
    let mut c = cams(3, 20.0);
    c.adjacency = Some(vec![[0, 1], [1, 5]]);
    let e = err(planes(3), &c);
    assert!(e.contains("[1, 5]") && e.contains("only 3 images"), "{e}");
}

#[test]
fn disconnected_graph_says_which_groups() {
    let mut c = cams(4, 20.0);
    c.adjacency = Some(vec![[0, 1], [2, 3]]);
    let e = err(planes(4), &c);
    assert!(
        e.contains("2 separate groups")
            && e.contains("[img_0.png, img_1.png]")
            && e.contains("[img_2.png, img_3.png]"),
        "{e}"
    );
    // Without explicit adjacency, views that do not overlap at all are disconnected too.
    let e = err(planes(2), &cams(2, 120.0));
    assert!(e.contains("separate groups"), "{e}");
}

#[test]
fn declared_pair_without_overlap() {
    let mut c = cams(3, 20.0);
    c.images[2].q = from_yaw_pitch_roll(3.0, 0.0, 0.0);
    c.adjacency = Some(vec![[0, 1], [1, 2]]);
    let e = err(planes(3), &c);
    assert!(
        e.contains("img_1.png") && e.contains("img_2.png") && e.contains("do not overlap"),
        "{e}"
    );
}

#[test]
fn bad_focal_lengths() {
    for f in [f64::NAN, 0.0, -100.0, f64::INFINITY] {
        let mut c = cams(2, 20.0);
        c.intrinsics.f = f;
        let e = err(planes(2), &c);
        assert!(e.contains("focal length"), "f={f}: {e}");
    }
}

#[test]
fn quaternions_zero_rejected_non_unit_normalised() {
    let mut c = cams(2, 20.0);
    c.images[1].q = [0.0, 0.0, 0.0, 0.0];
    assert!(err(planes(2), &c).contains("img_1.png"));
    let text = cams(2, 20.0).to_json_string().replacen(
        "\"q\": [\n        1.0,",
        "\"q\": [\n        3.0,",
        1,
    );
    let set = CameraSet::from_json_str(&text).unwrap();
    assert!(set.images[0].normalised);
    assert!((set.images[0].q.iter().map(|v| v * v).sum::<f64>() - 1.0).abs() < 1e-12);
}

#[test]
fn malformed_json_gives_line_and_column() {
    let e = CameraSet::from_json_str("{\n  \"intrinsics\": {\"f\": 500,\n  ")
        .unwrap_err()
        .to_string();
    assert!(e.contains("line 3") && e.contains("column"), "{e}");
    let e = CameraSet::from_json_str("{\"intrinsics\": {\"f\": 500, \"cx\": 1, \"cy\": 1}}")
        .unwrap_err()
        .to_string();
    assert!(e.contains("images"), "{e}");
}

fn cli(args: &[&str]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_spheremosaic"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn cli_rejects_unreadable_and_non_image_files_and_grid_mismatch() {
    let dir = std::env::temp_dir().join(format!("sm-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let txt = dir.join("notes.png");
    std::fs::write(&txt, "this is not an image").unwrap();
    let out = dir.join("o.json");
    let (ok, err) = cli(&[
        "align",
        txt.to_str().unwrap(),
        txt.to_str().unwrap(),
        "--grid",
        "0:2",
        "--hfov",
        "60",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(
        !ok && err.contains("notes.png") && err.contains("not a readable"),
        "{err}"
    );
    let (ok, err) = cli(&[
        "align",
        dir.join("missing.jpg").to_str().unwrap(),
        "--grid",
        "0:1",
        "--hfov",
        "60",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(!ok && err.contains("missing.jpg"), "{err}");
    // Two real images but a grid of three.
    let img = image::RgbaImage::from_fn(32, 24, |x, y| {
        image::Rgba([(x * 8) as u8, (y * 10) as u8, 0, 255])
    });
    let (a, b) = (dir.join("a.png"), dir.join("b.png"));
    img.save(&a).unwrap();
    img.save(&b).unwrap();
    let (ok, err) = cli(&[
        "align",
        a.to_str().unwrap(),
        b.to_str().unwrap(),
        "--grid",
        "0:3",
        "--hfov",
        "60",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(!ok && err.contains("describes 3 photos but 2"), "{err}");
    let (ok, err) = cli(&[
        "align",
        a.to_str().unwrap(),
        b.to_str().unwrap(),
        "--grid",
        "0:x",
        "--hfov",
        "60",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(!ok && err.contains("grid"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}
