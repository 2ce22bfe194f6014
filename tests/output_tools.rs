//! Output interop with outside tools: `exiftool` reads our GPano XMP, Hugin's `nona` renders our
//! `.pto` the way we render it. Each tool test is skipped when the tool is not on PATH, unless
//! `SPHEREMOSAIC_REQUIRE_TOOLS=1` (CI), which makes it required.
#![cfg(not(target_arch = "wasm32"))]

use std::path::{Path, PathBuf};
use std::process::Command;

use spheremosaic::cameras::CameraSet;
use spheremosaic::formats::{pto, xmp};
use spheremosaic::graph::Grid;
use spheremosaic::imaging::RgbaImage;
use spheremosaic::output::projection::{Projection, RenderOptions};
use spheremosaic::output::render;
use spheremosaic::synth::{synth_set, ProceduralScene, SynthOptions};

fn tool(name: &str) -> bool {
    let found = Command::new("sh")
        .arg("-c")
        .arg(format!("command -v {name}"))
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    if !found && std::env::var("SPHEREMOSAIC_REQUIRE_TOOLS").as_deref() == Ok("1") {
        panic!("{name} is required (SPHEREMOSAIC_REQUIRE_TOOLS=1) but not on PATH");
    }
    if !found {
        eprintln!("{name} not on PATH: skipping its part of the test");
    }
    found
}

fn tmpdir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("spheremosaic_{tag}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn small_set() -> spheremosaic::synth::SynthSet {
    small_set_lens(0.0, 0.0)
}

/// [`small_set`] shot through a lens with radial distortion `k1, k2`.
fn small_set_lens(k1: f64, k2: f64) -> spheremosaic::synth::SynthSet {
    let o = SynthOptions {
        radial_k1: k1,
        radial_k2: k2,
        width: 160,
        height: 120,
        hfov_deg: 70.0,
        supersample: 1,
        roll_jitter_deg: 5.0,
        seed: 3,
        ..Default::default()
    };
    synth_set(
        &ProceduralScene { seed: 11 },
        &Grid::parse("-20:5,25:5:36").unwrap(),
        &o,
    )
    .unwrap()
}

#[test]
fn exiftool_reads_gpano_from_exported_jpeg() {
    let s = small_set();
    let pano = render(
        &s.images,
        &s.truth,
        &RenderOptions {
            width: 256,
            projection: Projection::Equirectangular,
        },
    )
    .unwrap();
    let dir = tmpdir("xmp");
    let path = dir.join("pano.jpg");
    let g = spheremosaic::pipeline::codec::write_equirect_jpeg(&path, &pano, 12.0, 90).unwrap();
    assert_eq!((g.full_width, g.full_height), (256, 128));
    assert!(g.cropped_height < 128 && g.cropped_top > 0, "{g:?}");
    assert_eq!(g.cropped_width % 2, 0);
    assert_eq!(g.cropped_height % 2, 0);
    // Our own parser always.
    let bytes = std::fs::read(&path).unwrap();
    let back = xmp::parse_gpano(&xmp::read_xmp(&bytes).unwrap()).unwrap();
    assert_eq!(back, g);
    if !tool("exiftool") {
        return;
    }
    let out = Command::new("exiftool")
        .args(["-s", "-XMP-GPano:all"])
        .arg(&path)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "exiftool failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let field = |name: &str| -> String {
        text.lines()
            .find(|l| l.starts_with(name) && l[name.len()..].trim_start().starts_with(':'))
            .unwrap_or_else(|| panic!("exiftool did not report {name}:\n{text}"))
            .split_once(':')
            .unwrap()
            .1
            .trim()
            .to_string()
    };
    assert_eq!(field("ProjectionType"), "equirectangular");
    assert_eq!(field("UsePanoramaViewer"), "True");
    assert_eq!(field("FullPanoWidthPixels"), "256");
    assert_eq!(field("FullPanoHeightPixels"), "128");
    assert_eq!(
        field("CroppedAreaImageWidthPixels"),
        g.cropped_width.to_string()
    );
    assert_eq!(
        field("CroppedAreaImageHeightPixels"),
        g.cropped_height.to_string()
    );
    assert_eq!(field("CroppedAreaLeftPixels"), g.cropped_left.to_string());
    assert_eq!(field("CroppedAreaTopPixels"), g.cropped_top.to_string());
    assert_eq!(field("PoseHeadingDegrees"), "12.0");
    let _ = std::fs::remove_dir_all(&dir);
}

fn save_png(path: &Path, img: &RgbaImage) {
    image::save_buffer(
        path,
        &img.data,
        img.width as u32,
        img.height as u32,
        image::ExtendedColorType::Rgba8,
    )
    .unwrap();
}

fn load_rgba(path: &Path) -> RgbaImage {
    let im = image::open(path).unwrap().to_rgba8();
    RgbaImage {
        width: im.width() as usize,
        height: im.height() as usize,
        data: im.into_raw(),
    }
}

#[test]
fn nona_renders_exported_pto_like_we_do() {
    if !tool("nona") {
        return;
    }
    // Pinhole; barrel k1 (exact in Hugin's a, b, c); k1 and k2 (least squares).
    for (k1, k2) in [(0.0, 0.0), (-0.12, 0.0), (-0.1, 0.03)] {
        nona_renders(k1, k2);
    }
}

fn nona_renders(k1: f64, k2: f64) {
    let s = small_set_lens(k1, k2);
    let dir = tmpdir(&format!("nona{k1}{k2}"));
    for (img, e) in s.images.iter().zip(&s.truth.images) {
        save_png(&dir.join(&e.name), img);
    }
    let pw = 512;
    let text = pto::to_pto(&s.truth, pw, "").unwrap();
    let project = dir.join("project.pto");
    std::fs::write(&project, &text).unwrap();
    // Hugin reads our project back as the same cameras.
    let back = pto::from_pto(&text).unwrap();
    if k2 == 0.0 {
        assert!((back.intrinsics.f - s.truth.intrinsics.f).abs() < 1e-6);
        assert!((back.intrinsics.k1 - k1).abs() < 1e-9);
    }
    for k in [0usize, 7] {
        let prefix = dir.join(format!("nona{k}_"));
        let st = Command::new("nona")
            .args(["-m", "PNG_m", "-i", &k.to_string(), "-o"])
            .arg(&prefix)
            .arg(&project)
            .current_dir(&dir)
            .output()
            .unwrap();
        assert!(
            st.status.success(),
            "nona failed: {}",
            String::from_utf8_lossy(&st.stderr)
        );
        let theirs = load_rgba(&dir.join(format!("nona{k}_{k:04}.png")));
        assert_eq!((theirs.width, theirs.height), (pw, pw / 2));
        let one = CameraSet {
            images: vec![s.truth.images[k].clone()],
            adjacency: None,
            ..s.truth.clone()
        };
        let ours = render(
            &s.images[k..k + 1],
            &one,
            &RenderOptions {
                width: pw,
                projection: Projection::Equirectangular,
            },
        )
        .unwrap();
        // Coverage agrees and colours agree at zero shift better than at a 2-pixel shift.
        let (mut both, mut either) = (0usize, 0usize);
        let diff = |dx: isize| -> f64 {
            let (mut sum, mut n) = (0.0, 0usize);
            for y in 0..pw / 2 {
                for x in 0..pw {
                    let xs = (x as isize + dx).rem_euclid(pw as isize) as usize;
                    let a = &ours.data[(y * pw + x) * 4..][..4];
                    let b = &theirs.data[(y * pw + xs) * 4..][..4];
                    if a[3] == 255 && b[3] == 255 {
                        sum += (0..3)
                            .map(|c| (a[c] as f64 - b[c] as f64).abs())
                            .sum::<f64>();
                        n += 3;
                    }
                }
            }
            sum / n.max(1) as f64
        };
        for i in 0..pw * pw / 2 {
            let (a, b) = (ours.data[i * 4 + 3] > 0, theirs.data[i * 4 + 3] > 0);
            both += (a && b) as usize;
            either += (a || b) as usize;
        }
        let iou = both as f64 / either as f64;
        let (d0, d2) = (diff(0), diff(2).min(diff(-2)));
        eprintln!(
            "k1 {k1} k2 {k2} image {k}: coverage IoU {iou:.4}, mean |Δ| {d0:.2} (at ±2 px: {d2:.2})"
        );
        assert!(iou > 0.97, "coverage IoU {iou}");
        assert!(d0 < 8.0 && d0 < 0.6 * d2, "mean |Δ| {d0} vs shifted {d2}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Hugin's own writer (`pano_modify`) re-emits our project: importing its file gives back our
/// rotations within 1e-6°, and after Hugin's `--straighten` the relative rotations are intact and
/// our horizon estimate agrees with Hugin's levelling.
#[test]
fn hugin_written_projects_import_to_the_same_rotations() {
    if !tool("pano_modify") {
        return;
    }
    use spheremosaic::geometry::rotation::{angle_of, quat_to_mat};
    use spheremosaic::output::{estimate_up, rotate_world};
    let s = small_set();
    let tilt = glam::DMat3::from_axis_angle(glam::DVec3::new(0.8, 0.0, 0.6), 0.15);
    let tilted = rotate_world(&s.truth, tilt);
    let dir = tmpdir("pano_modify");
    let ours = dir.join("ours.pto");
    std::fs::write(&ours, pto::to_pto(&tilted, 1024, "").unwrap()).unwrap();
    let run = |args: &[&str], out: &str| -> CameraSet {
        let o = Command::new("pano_modify")
            .args(args)
            .arg("-o")
            .arg(dir.join(out))
            .arg(&ours)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        pto::from_pto(&std::fs::read_to_string(dir.join(out)).unwrap()).unwrap()
    };
    let same = run(&[], "same.pto");
    for (a, b) in tilted.images.iter().zip(&same.images) {
        let ang = angle_of(quat_to_mat(a.q).transpose() * quat_to_mat(b.q)).to_degrees();
        assert!(ang < 1e-6, "{ang}°");
    }
    let st = run(&["--straighten"], "straight.pto");
    let rel = |c: &CameraSet, i: usize, j: usize| {
        quat_to_mat(c.images[j].q) * quat_to_mat(c.images[i].q).transpose()
    };
    for j in 1..st.images.len() {
        let ang = angle_of(rel(&st, 0, j).transpose() * rel(&tilted, 0, j)).to_degrees();
        assert!(ang < 1e-6, "relative rotation 0–{j} changed by {ang}°");
    }
    let up = estimate_up(&st).unwrap();
    let off = up.angle_between(glam::DVec3::NEG_Y).to_degrees();
    eprintln!("after Hugin's straighten our up estimate is {off:.2e}° from vertical");
    assert!(off < 1e-3, "{off}°");
    let _ = std::fs::remove_dir_all(&dir);
}
