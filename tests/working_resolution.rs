//! The CLI aligns on reduced working copies (`--align-max-side`) and writes cameras in the
//! photos' own pixels; a render without `--width` keeps the photos' detail (2π f).

use std::path::{Path, PathBuf};
use std::process::Command;

use spheremosaic::cameras::CameraSet;
use spheremosaic::pipeline::codec::load_image;
use spheremosaic::pipeline::native_width;
use spheremosaic::synth::pairwise_rotation_error_deg;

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

fn set(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sm-working-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let (ok, err) = cli(&[
        "synth",
        dir.to_str().unwrap(),
        "--grid",
        "0:8",
        "--hfov",
        "60",
        "--width",
        "400",
        "--height",
        "300",
        "--seed",
        "4",
    ]);
    assert!(ok, "{err}");
    dir
}

fn read(p: &Path) -> CameraSet {
    CameraSet::from_json_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

#[test]
fn working_copies_align_and_the_cameras_are_in_the_photos_pixels() {
    let d = set("align");
    let s = |n: &str| d.join(n).to_str().unwrap().to_string();
    let truth = read(&d.join("truth.json"));
    for (side, out) in [("200", "half.json"), ("full", "full.json")] {
        let (ok, err) = cli(&[
            "align",
            d.to_str().unwrap(),
            "--init",
            &s("init.json"),
            "--align-max-side",
            side,
            "-q",
            "-o",
            &s(out),
        ]);
        assert!(ok, "{err}");
        assert_eq!(
            side == "200",
            err.contains("200×150 working copies"),
            "{err}"
        );
        let cams = read(&d.join(out));
        assert!(cams
            .images
            .iter()
            .all(|e| (e.width, e.height) == (400, 300)));
        let f_err = cams.intrinsics.f / truth.intrinsics.f - 1.0;
        let (rms, _) = pairwise_rotation_error_deg(&cams.rotations(), &truth.rotations());
        eprintln!("--align-max-side {side}: rotation RMS {rms:.4}°, focal {f_err:+.2e}");
        assert!(f_err.abs() < 2e-3, "focal off by {f_err:+.2e}");
        assert!(rms < 0.05, "rotation RMS {rms}°");
    }
    let (ok, err) = cli(&[
        "align",
        d.to_str().unwrap(),
        "--init",
        &s("init.json"),
        "--align-max-side",
        "tiny",
        "-o",
        &s("x.json"),
    ]);
    assert!(!ok && err.contains("'full'"), "{err}");
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn a_render_without_width_keeps_the_photos_detail() {
    let d = set("render");
    let s = |n: &str| d.join(n).to_str().unwrap().to_string();
    let truth = read(&d.join("truth.json"));
    let (ok, err) = cli(&[
        "render",
        &s("truth.json"),
        d.to_str().unwrap(),
        "-o",
        &s("n.png"),
    ]);
    assert!(ok, "{err}");
    let img = load_image(&d.join("n.png")).unwrap();
    let w = native_width(truth.intrinsics.f);
    assert_eq!((img.width, img.height), (w, w / 2));
    assert!(w as f64 >= std::f64::consts::TAU * truth.intrinsics.f);
    // An explicit width is as it was; `-q` as `align` takes it (issue 31; refused before).
    let at_256 = |out: &str, quiet: bool| {
        let (c, dir, o) = (s("truth.json"), d.to_str().unwrap(), s(out));
        let mut args = vec![
            "render",
            c.as_str(),
            dir,
            "--width",
            "256",
            "-o",
            o.as_str(),
        ];
        if quiet {
            args.push("-q");
        }
        let (ok, err) = cli(&args);
        assert!(ok, "{err}");
        std::fs::read(d.join(out)).unwrap()
    };
    let plain = at_256("w.png", false);
    let img = load_image(&d.join("w.png")).unwrap();
    assert_eq!((img.width, img.height), (256, 128));
    assert_eq!(at_256("q.png", true), plain, "-q changes the picture");
    std::fs::remove_dir_all(&d).ok();
}
