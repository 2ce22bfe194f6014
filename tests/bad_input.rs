//! Bad input gives a clear error, never a panic.

mod hostile_support;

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
    // (Two files: one file given twice is refused first, as the same photo twice.)
    let txt2 = dir.join("notes2.png");
    std::fs::write(&txt2, "nor is this").unwrap();
    let out = dir.join("o.json");
    let (ok, err) = cli(&[
        "align",
        txt.to_str().unwrap(),
        txt2.to_str().unwrap(),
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

// ---- hostile and degenerate input (issue 19) ----

/// A fresh folder holding a small synthetic set (6 × 64×48, `truth.json`, `init.json`).
fn small_set(tag: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("sm-hostile-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let (ok, err) = cli(&[
        "synth",
        dir.to_str().unwrap(),
        "--grid",
        "0:6",
        "--hfov",
        "80",
        "--width",
        "64",
        "--height",
        "48",
    ]);
    assert!(ok, "{err}");
    dir
}

fn p(d: &std::path::Path, name: &str) -> String {
    d.join(name).to_str().unwrap().to_string()
}

#[test]
fn output_sizes_are_bounded_and_checked_before_the_work() {
    let d = small_set("width");
    let (truth, out) = (p(&d, "truth.json"), p(&d, "o.png"));
    for w in ["0", "1", "3", "17", "10000000"] {
        let (ok, err) = cli(&[
            "render",
            &truth,
            d.to_str().unwrap(),
            "--width",
            w,
            "-o",
            &out,
        ]);
        assert!(
            !ok && err.contains("output width") && err.contains(w),
            "{w}: {err}"
        );
        assert!(!d.join("o.png").exists(), "--width {w} wrote a file");
    }
    let (ok, err) = cli(&["seams", &truth, d.to_str().unwrap(), "--width", "10000000"]);
    assert!(!ok && err.contains("width"), "{err}");
    let (ok, err) = cli(&["synth", &p(&d, "big"), "--width", "10000000"]);
    assert!(!ok && err.contains("8 to 8192"), "{err}");
    // The format and the folder are checked before the cameras are even read.
    let (ok, err) = cli(&[
        "render",
        &p(&d, "no.json"),
        d.to_str().unwrap(),
        "-o",
        &p(&d, "x.bmp"),
    ]);
    assert!(
        !ok && err.contains("x.bmp") && err.contains(".png or .jpg"),
        "{err}"
    );
    let (ok, err) = cli(&[
        "align",
        d.to_str().unwrap(),
        "--init",
        &p(&d, "no.json"),
        "-o",
        "/proc/none/o.json",
    ]);
    assert!(
        !ok && err.contains("could not write '/proc/none/o.json'"),
        "{err}"
    );
    // A render that succeeds leaves the file and no temporary beside it.
    let (ok, err) = cli(&[
        "render",
        &truth,
        d.to_str().unwrap(),
        "--width",
        "64",
        "-o",
        &out,
    ]);
    assert!(ok, "{err}");
    let left: Vec<_> = std::fs::read_dir(&d)
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".part"))
        .collect();
    assert!(d.join("o.png").exists() && left.is_empty(), "{left:?}");
    // Non-finite turns and a seam of one photo are refused in words.
    let (ok, err) = cli(&[
        "render",
        &truth,
        d.to_str().unwrap(),
        "--yaw",
        "nan",
        "-o",
        &out,
    ]);
    assert!(!ok && err.contains("finite"), "{err}");
    let (ok, err) = cli(&[
        "render",
        &truth,
        d.to_str().unwrap(),
        "--seam",
        "0,0",
        "-o",
        &out,
    ]);
    assert!(!ok && err.contains("twice"), "{err}");
    std::fs::remove_dir_all(&d).ok();
}

/// `init.json` of the small set, edited by `f`, written as `name` beside it.
fn edited(d: &std::path::Path, name: &str, f: impl FnOnce(&mut serde_json::Value)) -> String {
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("init.json")).unwrap()).unwrap();
    f(&mut v);
    std::fs::write(d.join(name), serde_json::to_string_pretty(&v).unwrap()).unwrap();
    p(d, name)
}

#[test]
fn cameras_json_with_absurd_numbers_duplicates_or_outside_names_is_refused() {
    let d = small_set("cams");
    let dir = d.to_str().unwrap().to_string();
    let align = |init: &str| cli(&["align", &dir, "--init", init, "-q", "-o", &p(&d, "o.json")]);
    type Edit = Box<dyn FnOnce(&mut serde_json::Value)>;
    let cases: Vec<(&str, Edit, &str)> = vec![
        (
            "dup.json",
            Box::new(|v| v["images"][4]["name"] = v["images"][1]["name"].clone()),
            "both named",
        ),
        (
            "up.json",
            Box::new(|v| v["images"][1]["name"] = "../img_001.png".into()),
            "leaves the images folder",
        ),
        (
            "abs.json",
            Box::new(|v| v["images"][1]["name"] = "/etc/passwd".into()),
            "absolute path",
        ),
        (
            "k2.json",
            Box::new(|v| v["intrinsics"]["k2"] = 1e6.into()),
            "distortion",
        ),
        (
            "f.json",
            Box::new(|v| v["intrinsics"]["f"] = 1e-300.into()),
            "f = 1e-300 px",
        ),
        (
            "vig.json",
            Box::new(|v| v["vignetting"] = serde_json::json!([1e300, 0, 0])),
            "vignetting",
        ),
        (
            "pf.json",
            Box::new(|v| v["images"][2]["f"] = 1e-9.into()),
            "own focal length 1e-9",
        ),
        (
            "pp.json",
            Box::new(|v| v["intrinsics"]["cx"] = 1e300.into()),
            "principal point",
        ),
    ];
    for (name, f, want) in cases {
        let (ok, err) = align(&edited(&d, name, f));
        assert!(!ok && err.contains(want), "{name}: {err}");
        assert!(err.len() < 400, "{name}: a long message: {err}");
    }
    // Huge components are a rotation all the same: normalised, not "zero or not finite".
    let text = std::fs::read_to_string(edited(&d, "q.json", |v| {
        v["images"][0]["q"] = serde_json::json!([1e200, 0, 0, 0])
    }))
    .unwrap();
    let set = CameraSet::from_json_str(&text).unwrap();
    assert_eq!(set.images[0].q, [1.0, 0.0, 0.0, 0.0]);
    assert!(set.images[0].normalised);
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn pto_with_non_finite_or_huge_angles_and_names_a_pto_cannot_hold() {
    use spheremosaic::formats::pto::{from_pto, to_pto};
    let set = cams(3, 20.0);
    let text = to_pto(&set, 1024, "").unwrap();
    assert!(from_pto(&text).is_ok());
    for bad in ["ynan", "yinf", "y-inf", "y1e308", "y361", "pnan", "rinf"] {
        let key = &bad[..1];
        let mutated: String = text
            .lines()
            .map(|l| {
                if l.starts_with("i ") && l.contains("n\"img_1.png\"") {
                    l.split(' ')
                        .map(|t| {
                            if t.starts_with(key) && t[1..].parse::<f64>().is_ok() {
                                bad.to_string()
                            } else {
                                t.to_string()
                            }
                        })
                        .collect::<Vec<_>>()
                        .join(" ")
                } else {
                    l.to_string()
                }
            })
            .collect::<Vec<_>>()
            .join("\n");
        assert!(mutated.contains(bad), "{bad} not placed in {mutated}");
        let e = from_pto(&mutated).unwrap_err().to_string();
        assert!(
            e.contains(".pto") && e.contains(&format!("'{key}'")),
            "{bad}: {e}"
        );
    }
    for name in ["a\nb.png", "a\rb.png", "a\"b.png", "a\tb.png"] {
        let mut s = cams(2, 20.0);
        s.images[1].name = name.into();
        let e = to_pto(&s, 1024, "").unwrap_err().to_string();
        assert!(e.contains("cannot hold"), "{name:?}: {e}");
    }
    assert!(to_pto(&cams(2, 20.0), 1024, "dir\nwith break").is_err());
}

#[test]
fn truncated_jpegs_and_special_files_are_refused_naming_the_photo() {
    use spheremosaic::pipeline::codec::{decode_image, encode_jpeg_with_gpano, jpeg_is_complete};
    let img = spheremosaic::imaging::RgbaImage {
        width: 96,
        height: 64,
        data: (0..96 * 64 * 4).map(|k| (k * 7 % 251) as u8).collect(),
    };
    let g = spheremosaic::formats::xmp::GPano {
        full_width: 96,
        full_height: 48,
        cropped_width: 96,
        cropped_height: 64,
        cropped_left: 0,
        cropped_top: 0,
        pose_heading_deg: 0.0,
    };
    let jpeg = encode_jpeg_with_gpano(&img, &g, 85).unwrap();
    assert!(jpeg_is_complete(&jpeg) && decode_image("ok.jpg", &jpeg).is_ok());
    for pct in [10, 50, 90, 99] {
        let e = decode_image("cut.jpg", &jpeg[..jpeg.len() * pct / 100])
            .err()
            .unwrap_or_else(|| panic!("a JPEG cut at {pct} % decoded"))
            .to_string();
        assert!(e.contains("cut.jpg"), "{pct} %: {e}");
    }
    // An end marker inside a segment before the scan (an EXIF thumbnail's) does not count.
    let mut thumb = jpeg[..2].to_vec();
    thumb.extend_from_slice(&[0xFF, 0xE1, 0x00, 0x06, 0xFF, 0xD8, 0xFF, 0xD9]);
    thumb.extend_from_slice(&jpeg[2..]);
    assert!(decode_image("t.jpg", &thumb).is_ok());
    assert!(!jpeg_is_complete(&thumb[..thumb.len() - 40]));
    // A PNG header declaring 100000² over a few bytes: refused from the header, in words.
    let mut png = Vec::new();
    image::RgbaImage::from_pixel(8, 8, image::Rgba([9, 9, 9, 255]))
        .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .unwrap();
    hostile_support::claim_size(&mut png, 100_000, 100_000);
    let e = decode_image("bomb.png", &png).unwrap_err().to_string();
    assert!(e.contains("bomb.png") && e.contains("100000×100000"), "{e}");
    // A FIFO named .png is refused at once (reading it would block forever).
    let d = small_set("fifo");
    std::fs::remove_file(d.join("img_002.png")).unwrap();
    let made = Command::new("mkfifo").arg(d.join("img_002.png")).status();
    if made.is_ok_and(|s| s.success()) {
        let t = std::time::Instant::now();
        let (ok, err) = cli(&[
            "align",
            d.to_str().unwrap(),
            "--grid",
            "0:6",
            "--hfov",
            "80",
            "-q",
            "-o",
            &p(&d, "o.json"),
        ]);
        assert!(
            !ok && err.contains("img_002.png") && err.contains("not a regular file"),
            "{err}"
        );
        assert!(t.elapsed().as_secs() < 30);
    }
    std::fs::remove_dir_all(&d).ok();
}
