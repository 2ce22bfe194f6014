//! Issue 32's native cases through the command line: writes that cannot be turned against the
//! user (a planted symbolic link, special files as `-o`, stale temporary files), every check
//! before the work, Ctrl-C during a render, names written two ways, a degenerate set, `--levels
//! 1`, absurd EXIF, and the messages that misled. Each case runs on a small synthetic set (8
//! photos of 320×240, the issue's `good`).
#![cfg(unix)]

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant, SystemTime};

/// The binary under test: this build's, or `SM_HOSTILE_BIN` (to show a case failing on an older
/// build).
fn bin() -> String {
    std::env::var("SM_HOSTILE_BIN").unwrap_or_else(|_| env!("CARGO_BIN_EXE_spheremosaic").into())
}

/// A fresh folder for one test.
fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sm-hostile-native-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn run(args: &[&str], dir: &Path) -> Output {
    Command::new(bin())
        .args(args)
        .current_dir(dir)
        .output()
        .unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The issue's `good` set in `dir/good` (with `init.json`).
fn good(dir: &Path) {
    let o = run(
        &[
            "synth", "good", "--grid", "0:8", "--hfov", "70", "--width", "320", "--height", "240",
            "--seed", "1",
        ],
        dir,
    );
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn a_planted_symlink_at_the_temporary_name_is_not_followed() {
    let d = scratch("planted");
    good(&d);
    std::fs::create_dir_all(d.join("out")).unwrap();
    std::fs::create_dir_all(d.join("elsewhere")).unwrap();
    std::fs::write(d.join("elsewhere/victim.txt"), "keep me").unwrap();
    // The reproduction: the link at the name the process would use, `$$` being its pid.
    let script = format!(
        "ln -s {}/elsewhere/victim.txt out/.planted.json.$$.part; exec {} align good --init \
         good/init.json -q -o out/planted.json",
        d.display(),
        bin()
    );
    let o = Command::new("sh")
        .args(["-c", &script])
        .current_dir(&d)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(
        std::fs::read_to_string(d.join("elsewhere/victim.txt")).unwrap(),
        "keep me"
    );
    let written = std::fs::read_to_string(d.join("out/planted.json")).unwrap();
    assert!(written.contains("\"intrinsics\""));
}

#[test]
fn special_files_as_output_are_refused_before_the_work_and_left_alone() {
    let d = scratch("special");
    good(&d);
    std::fs::write(d.join("victim.txt"), "keep me").unwrap();
    std::os::unix::fs::symlink("victim.txt", d.join("link.json")).unwrap();
    std::fs::create_dir(d.join("folder.json")).unwrap();
    assert!(Command::new("mkfifo")
        .arg(d.join("fifo.json"))
        .status()
        .unwrap()
        .success());
    // A device node of our own (as root; skipped otherwise), never the system's /dev/null.
    let device = Command::new("mknod")
        .arg(d.join("device.json"))
        .args(["c", "1", "3"])
        .status()
        .is_ok_and(|s| s.success());
    let mut cases = vec![
        ("link.json", "symbolic link"),
        ("folder.json", "folder"),
        ("fifo.json", "FIFO"),
    ];
    if device {
        cases.push(("device.json", "device"));
    }
    for (name, what) in cases {
        let before = std::fs::symlink_metadata(d.join(name)).unwrap().file_type();
        let o = run(
            &[
                "align",
                "good",
                "--init",
                "good/init.json",
                "-q",
                "-o",
                name,
            ],
            &d,
        );
        let e = stderr(&o);
        assert!(!o.status.success(), "{name}: {e}");
        assert!(e.contains(what) && e.contains(name), "{name}: {e}");
        assert!(
            !e.contains("aligned"),
            "{name}: refused after the work: {e}"
        );
        let after = std::fs::symlink_metadata(d.join(name)).unwrap().file_type();
        assert_eq!(before, after, "{name} was replaced");
        // The render's output and the Hugin export are guarded alike.
        let png = name.replace(".json", ".png");
        if name != "folder.json" {
            std::fs::rename(d.join(name), d.join(&png)).unwrap();
            let o = run(
                &[
                    "render",
                    "good/init.json",
                    "good",
                    "--width",
                    "64",
                    "-o",
                    &png,
                ],
                &d,
            );
            assert!(!o.status.success() && stderr(&o).contains(what), "{png}");
            std::fs::rename(d.join(&png), d.join(name)).unwrap();
        }
        let o = run(&["pto", "good/init.json", "good", "-o", name], &d);
        assert!(
            !o.status.success() && stderr(&o).contains(what),
            "pto {name}"
        );
    }
    assert_eq!(
        std::fs::read_to_string(d.join("victim.txt")).unwrap(),
        "keep me"
    );
}

/// A process id no process has now: one that has just ended.
fn dead_pid() -> u32 {
    let mut c = Command::new("true").spawn().unwrap();
    let pid = c.id();
    c.wait().unwrap();
    pid
}

fn age(p: &Path, secs: u64) {
    let f = std::fs::File::options().write(true).open(p).unwrap();
    f.set_modified(SystemTime::now() - Duration::from_secs(secs))
        .unwrap();
}

#[test]
fn stale_temporary_files_of_a_killed_run_are_removed_on_the_next_write() {
    let d = scratch("stale");
    good(&d);
    let dead = dead_pid();
    let alive = std::process::id();
    let stale = [
        format!(".p.pto.{dead}.part"),
        format!(".p.pto.{dead}.0123456789abcdef.part"),
    ];
    let kept = [
        format!(".p.pto.{alive}.part"), // a writer still running
        format!(".p.pto.{dead}.fedcba9876543210.part"), // too young: maybe another machine's
        format!(".q.pto.{dead}.part"),  // another file's
        format!(".p.pto.{dead}.notours.part"),
    ];
    for n in stale.iter().chain(&kept) {
        std::fs::write(d.join(n), "partial").unwrap();
        if !n.contains("fedcba") {
            age(&d.join(n), 120);
        }
    }
    let o = run(&["pto", "good/init.json", "good", "-o", "p.pto"], &d);
    assert!(o.status.success(), "{}", stderr(&o));
    for n in &stale {
        assert!(!d.join(n).exists(), "{n} left behind");
    }
    for n in &kept {
        assert!(d.join(n).exists(), "{n} removed");
    }
    // And the write itself leaves no temporary file.
    let left: Vec<String> = std::fs::read_dir(&d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(".p.pto.") && !kept.contains(n))
        .collect();
    assert!(left.is_empty(), "{left:?}");
}

#[test]
fn demo_and_synth_into_a_file_are_refused_before_the_work() {
    let d = scratch("late");
    std::fs::write(d.join("afile"), "x").unwrap();
    refused_early(&d, "demo afile", "not a folder");
    let e = refused_early(
        &d,
        "synth afile --grid 0:8 --hfov 70 --width 320 --height 240",
        "not a folder",
    );
    assert!(!e.contains("could not read"), "{e}");
    // An output whose folder cannot be made is refused before the alignment too.
    good(&d);
    let init = "good --init good/init.json -q";
    refused_early(
        &d,
        &format!("align {init} -o /proc/nope/c.json"),
        "'/proc/nope'",
    );
    // So is a cube face that is a folder.
    std::fs::create_dir(d.join("cube_front.png")).unwrap();
    refused_early(
        &d,
        &format!("stitch {init} --projection cubemap -o cube.png"),
        "cube_front.png",
    );
}

/// Runs `args` (split at spaces) in `dir`: it must fail saying `want`, before any work (nothing
/// synthesised, nothing aligned); its message.
fn refused_early(dir: &Path, args: &str, want: &str) -> String {
    let args: Vec<&str> = args.split(' ').collect();
    let o = run(&args, dir);
    let e = stderr(&o);
    assert!(!o.status.success() && e.contains(want), "{args:?}: {e}");
    let worked = e
        .lines()
        .any(|l| l.starts_with("synthesising") || l.starts_with("aligned "));
    assert!(!worked, "{args:?}: refused after the work: {e}");
    e
}

#[test]
fn ctrl_c_during_the_render_of_a_stitch_cancels_it() {
    let d = scratch("sigint");
    good(&d);
    let mut child = Command::new(bin())
        .args([
            "stitch",
            "good",
            "--init",
            "good/init.json",
            "-q",
            "--width",
            "8192",
            "-o",
            "big.jpg",
        ])
        .current_dir(&d)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stderr.take().unwrap()).lines();
    let mut said = String::new();
    // The alignment is over when it says so; the render of 8192×4096 pixels then takes seconds.
    for line in lines.by_ref() {
        let line = line.unwrap();
        said.push_str(&line);
        said.push('\n');
        if line.starts_with("aligned 8 images") {
            break;
        }
    }
    std::thread::sleep(Duration::from_millis(300));
    let kill = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    for line in lines {
        said.push_str(&line.unwrap());
        said.push('\n');
    }
    let status = child.wait().unwrap();
    assert!(!status.success(), "rendered on after Ctrl-C: {said}");
    assert!(said.contains("cancelled"), "{said}");
    assert!(!d.join("big.jpg").exists());
}

/// `good`'s cameras with photo `i` renamed `name`.
fn renamed(dir: &Path, from: &str, i: usize, name: &str, to: &str) {
    let text = std::fs::read_to_string(dir.join(from)).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["images"][i]["name"] = name.into();
    std::fs::write(dir.join(to), v.to_string()).unwrap();
}

#[test]
fn one_photo_named_two_ways_is_an_error() {
    let d = scratch("names");
    good(&d);
    for (name, file) in [("./img_002.png", "a.json"), (".//img_002.png", "b.json")] {
        renamed(&d, "good/init.json", 5, name, file);
        for args in [
            vec!["render", file, "good", "--width", "64", "-o", "r.png"],
            vec!["align", "good", "--init", file, "-q", "-o", "c.json"],
        ] {
            let o = run(&args, &d);
            let e = stderr(&o);
            assert!(!o.status.success(), "{args:?}: {e}");
            assert!(e.contains("images 2 and 5") && e.contains(name), "{e}");
        }
    }
    // One file under two names (a link; or another case where the file system folds it).
    std::os::unix::fs::symlink("img_002.png", d.join("good/img_two.png")).unwrap();
    renamed(&d, "good/init.json", 5, "img_two.png", "c.json");
    let o = run(
        &["render", "c.json", "good", "--width", "64", "-o", "r.png"],
        &d,
    );
    let e = stderr(&o);
    assert!(!o.status.success() && e.contains("the same file"), "{e}");
    assert!(!d.join("r.png").exists());
}

#[test]
fn copies_of_one_photo_are_a_failed_verdict() {
    let d = scratch("copies");
    good(&d);
    std::fs::create_dir(d.join("same")).unwrap();
    for i in 0..8 {
        std::fs::copy(
            d.join("good/img_003.png"),
            d.join(format!("same/copy_{i}.png")),
        )
        .unwrap();
    }
    let o = run(&["align", "same", "-o", "same.json"], &d);
    let e = stderr(&o);
    assert!(e.contains("verdict: failed"), "{e}");
    assert!(e.contains("point the same way"), "{e}");
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("same.json")).unwrap()).unwrap();
    assert_eq!(v["verdict"]["status"], "failed");
    let codes: Vec<&str> = v["verdict"]["reasons"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|r| r["code"].as_str())
        .collect();
    assert!(codes.contains(&"same_view"), "{codes:?}");
    assert!(codes.contains(&"focal_at_limit"), "{codes:?}");
}

/// Waits for `child` (its stderr piped) at most `limit`; `None`, and the child killed, when it
/// runs on.
fn wait_within(child: &mut std::process::Child, limit: Duration) -> Option<Output> {
    let t = Instant::now();
    while t.elapsed() < limit {
        if let Some(status) = child.try_wait().unwrap() {
            let mut err = Vec::new();
            if let Some(mut e) = child.stderr.take() {
                std::io::Read::read_to_end(&mut e, &mut err).unwrap();
            }
            return Some(Output {
                status,
                stdout: Vec::new(),
                stderr: err,
            });
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    let _ = child.kill();
    let _ = child.wait();
    None
}

#[test]
fn one_level_finishes() {
    let d = scratch("levels1");
    good(&d);
    // The searches of the whole sphere ran on the full-size photos with one level: more than
    // 400 s and 1 GB for these 8 small photos (seconds now; the limit is generous for a busy
    // machine, the point is that it ends).
    let mut child = Command::new(bin())
        .args([
            "align",
            "good",
            "--init",
            "good/init.json",
            "--levels",
            "1",
            "-q",
            "-o",
            "l1.json",
        ])
        .current_dir(&d)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let o = wait_within(&mut child, Duration::from_secs(180)).expect("--levels 1 did not finish");
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(d.join("l1.json").exists());
}

#[test]
fn too_many_levels_for_small_photos_say_so() {
    let d = scratch("levels8");
    good(&d);
    let e = refused_early(
        &d,
        "align good --init good/init.json --levels 8 -q -o c.json",
        "at most 6 levels",
    );
    assert!(
        e.contains("levels 8") && !e.contains("check the grid"),
        "{e}"
    );
}

/// A JPEG's bytes with an EXIF segment (after SOI) holding the Exif IFD entries `entries`:
/// `(tag, type, count, value or offset)` big-endian, with `data` appended after the IFD (offsets
/// in `entries` relative to the start of `data`, fixed up here).
fn with_exif(jpeg: &[u8], entries: &[(u16, u16, u32, u32, bool)], data: &[u8]) -> Vec<u8> {
    let mut tiff = b"MM\0\x2a\0\0\0\x08".to_vec();
    // IFD0: one entry, the Exif IFD pointer.
    let exif_ifd = 8 + 2 + 12 + 4;
    tiff.extend(1u16.to_be_bytes());
    tiff.extend(0x8769u16.to_be_bytes());
    tiff.extend(4u16.to_be_bytes());
    tiff.extend(1u32.to_be_bytes());
    tiff.extend((exif_ifd as u32).to_be_bytes());
    tiff.extend(0u32.to_be_bytes());
    let data_at = exif_ifd + 2 + 12 * entries.len() + 4;
    tiff.extend((entries.len() as u16).to_be_bytes());
    for &(tag, ty, count, value, offset) in entries {
        tiff.extend(tag.to_be_bytes());
        tiff.extend(ty.to_be_bytes());
        tiff.extend(count.to_be_bytes());
        if offset {
            tiff.extend((value + data_at as u32).to_be_bytes());
        } else if ty == 3 {
            tiff.extend((value as u16).to_be_bytes());
            tiff.extend([0, 0]);
        } else {
            tiff.extend(value.to_be_bytes());
        }
    }
    tiff.extend(0u32.to_be_bytes());
    tiff.extend(data);
    let mut seg = b"Exif\0\0".to_vec();
    seg.extend(tiff);
    let mut out = jpeg[..2].to_vec();
    out.extend([0xFF, 0xE1]);
    out.extend(((seg.len() + 2) as u16).to_be_bytes());
    out.extend(seg);
    out.extend(&jpeg[2..]);
    out
}

fn rational(n: u32, d: u32) -> Vec<u8> {
    [n.to_be_bytes(), d.to_be_bytes()].concat()
}

/// Issue 29: the lens a photo's EXIF names, by its LensModel or a focal length only a fisheye
/// has (the CLI's hint when no --lens is given).
#[test]
fn exif_names_a_fisheye_by_its_lens_model_or_its_focal_length() {
    use spheremosaic::geometry::Lens;
    use spheremosaic::pipeline::codec::{encode_image, exif_lens};
    let img =
        spheremosaic::imaging::RgbaImage::from_rgb("grey", 60, 40, &[128; 60 * 40 * 3]).unwrap();
    let jpeg = encode_image(&img, "jpg").unwrap();
    let model = |m: &str| {
        let mut d = m.as_bytes().to_vec();
        d.push(0);
        with_exif(&jpeg, &[(0xA434, 2, d.len() as u32, 0, true)], &d)
    };
    let (lens, why) = exif_lens(&model("EF8-15mm f/4L FISHEYE USM"), 600, 400).unwrap();
    assert_eq!(lens, Lens::Equidistant);
    assert!(
        why.contains("LensModel 'EF8-15mm f/4L FISHEYE USM'"),
        "{why}"
    );
    assert!(exif_lens(&model("Samyang 8mm Fish-eye CS II"), 600, 400).is_some());
    assert_eq!(exif_lens(&model("EF24-105mm f/4L IS USM"), 600, 400), None);
    // 35 mm-equivalent 8 mm: 132° across a 3:2 photo through an ordinary lens.
    let f35 = |mm: u32| with_exif(&jpeg, &[(0xA405, 3, 1, mm, false)], &[]);
    let (lens, why) = exif_lens(&f35(8), 600, 400).unwrap();
    assert_eq!(lens, Lens::Equidistant);
    assert!(why.contains("FocalLengthIn35mmFilm 8 mm"), "{why}");
    assert_eq!(exif_lens(&f35(14), 600, 400), None);
    assert_eq!(exif_lens(&jpeg, 600, 400), None);
}

#[test]
fn absurd_exif_is_ignored_with_a_note_and_the_placement_goes_on() {
    let d = scratch("exif");
    good(&d);
    use spheremosaic::pipeline::codec::{encode_image, exif_focal_px, load_image};
    // FocalLength 1e9 mm with a sensor resolution; FocalLengthIn35mmFilm 65535 mm.
    let focal_1e9 = |jpeg: &[u8]| {
        let data = [rational(1_000_000_000, 1), rational(1000, 1)].concat();
        with_exif(
            jpeg,
            &[(0x920A, 5, 1, 0, true), (0xA20E, 5, 1, 8, true)],
            &data,
        )
    };
    let f35_65535 = |jpeg: &[u8]| with_exif(jpeg, &[(0xA405, 3, 1, 65535, false)], &[]);
    for (case, (absurd, tag)) in [
        (
            &focal_1e9 as &dyn Fn(&[u8]) -> Vec<u8>,
            "FocalLength 1e9 mm",
        ),
        (&f35_65535, "FocalLengthIn35mmFilm 65535 mm"),
    ]
    .into_iter()
    .enumerate()
    {
        let set = d.join(format!("jpeg{case}"));
        std::fs::create_dir_all(&set).unwrap();
        for i in 0..8 {
            let img = load_image(&d.join(format!("good/img_{i:03}.png"))).unwrap();
            let mut jpeg = encode_image(&img, "jpg").unwrap();
            if i == 3 {
                jpeg = absurd(&jpeg);
                assert!(exif_focal_px(&jpeg, 320, 240).is_some(), "the EXIF is read");
            }
            std::fs::write(set.join(format!("img_{i:03}.jpg")), jpeg).unwrap();
        }
        let o = run(&["align", set.to_str().unwrap(), "-q", "-o", "c.json"], &d);
        let e = stderr(&o);
        assert!(o.status.success(), "{tag}: {e}");
        assert!(
            e.contains("img_003.jpg") && e.contains(tag) && e.contains("ignored"),
            "{tag}: {e}"
        );
        // The placement went on (how many of these small JPEGs it places is not the point).
        assert!(e.contains("from the photos alone"), "{tag}: {e}");
        assert!(!e.contains("invalid option"), "{tag}: {e}");
    }
}

#[test]
fn a_render_of_cameras_with_no_placed_photo_is_an_error() {
    let d = scratch("noneplaced");
    good(&d);
    let text = std::fs::read_to_string(d.join("good/init.json")).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    for e in v["images"].as_array_mut().unwrap() {
        e["placed"] = false.into();
    }
    std::fs::write(d.join("none.json"), v.to_string()).unwrap();
    let o = run(
        &[
            "render",
            "none.json",
            "good",
            "--width",
            "64",
            "-o",
            "r.png",
        ],
        &d,
    );
    let e = stderr(&o);
    assert!(
        !o.status.success() && e.contains("none of the 8 photos is placed"),
        "{e}"
    );
    assert!(!d.join("r.png").exists());
}

/// The photos' own width (`render` without `--width`) beyond a whole mosaic's is refused before
/// the colour estimate and the render, naming that limit and the way to a wider one — not the
/// windows' 1048576, nor a width the user never gave.
#[test]
fn the_photos_own_width_beyond_a_whole_mosaic_names_that_limit() {
    let d = scratch("nativewidth");
    good(&d);
    let text = std::fs::read_to_string(d.join("good/init.json")).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    // A 0.6° lens: 2π f is about 188 000 pixels.
    v["intrinsics"]["f"] = 30000.0.into();
    std::fs::write(d.join("long.json"), v.to_string()).unwrap();
    for out in ["r.png", "r.jpg"] {
        let o = run(&["render", "long.json", "good", "-o", out], &d);
        let e = stderr(&o);
        assert!(!o.status.success(), "{e}");
        assert!(
            e.contains("the photos' own detail needs a mosaic 188496 pixels wide")
                && e.contains("at most 32768")
                && e.contains("--region X,Y,W,H"),
            "{e}"
        );
        assert!(!d.join(out).exists());
    }
}

/// A folder of links into a photo library is read as the photos (the links are followed, as the
/// Node reader does): reading through a link is the photographer's own choice; writing never
/// follows one (`a_planted_symlink_at_the_temporary_name_is_not_followed`).
#[test]
fn a_folder_of_links_to_photos_elsewhere_is_read() {
    let d = scratch("linkfolder");
    good(&d);
    std::fs::create_dir(d.join("links")).unwrap();
    for i in 0..8 {
        let name = format!("img_{i:03}.png");
        std::os::unix::fs::symlink(d.join("good").join(&name), d.join("links").join(&name))
            .unwrap();
    }
    let o = run(
        &[
            "render",
            "good/init.json",
            "links",
            "--width",
            "64",
            "-o",
            "r.png",
        ],
        &d,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(d.join("r.png").is_file());
}

// Issue 32: the EXIF parser's values, not only its bytes (tests/fuzz_decoder.rs): whatever
// numbers a photo's focal-length tags hold, the focal length read is finite and positive or
// nothing, and the hint the placement takes from it is a field of view in the placement's range
// or, with a note naming the photo and the tag, none — never an error that stops the placement.
proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig { cases: 256, ..Default::default() })]
    #[test]
    fn any_exif_focal_values_give_a_hint_in_range_or_a_note(
        mm in (proptest::num::u32::ANY, proptest::num::u32::ANY),
        res in (proptest::num::u32::ANY, proptest::num::u32::ANY),
        unit in proptest::option::of(0u32..8),
        f35 in proptest::option::of(proptest::num::u32::ANY),
        pixel in proptest::option::of(proptest::num::u32::ANY),
    ) {
        use spheremosaic::pipeline::codec::{encode_image, exif_focal_px};
        use spheremosaic::pipeline::{exif_hint, plausible_exif_fov, FovHint};
        let img = spheremosaic::imaging::RgbaImage::from_rgb("grey", 16, 12, &[128; 16 * 12 * 3]).unwrap();
        let jpeg = encode_image(&img, "jpg").unwrap();
        // FocalLength, FocalPlaneXResolution (rationals), the unit, the 35 mm equivalent, PixelXDimension
        let mut entries = vec![(0x920A, 5, 1, 0, true), (0xA20E, 5, 1, 8, true)];
        if let Some(u) = unit { entries.push((0xA210, 3, 1, u, false)); }
        if let Some(f) = f35 { entries.push((0xA405, 3, 1, f & 0xffff, false)); }
        if let Some(p) = pixel { entries.push((0xA002, 4, 1, p, false)); }
        entries.sort_by_key(|e| e.0);
        let data = [rational(mm.0, mm.1), rational(res.0, res.1)].concat();
        let bytes = with_exif(&jpeg, &entries, &data);
        let read = exif_focal_px(&bytes, 600, 400);
        if let Some((f, source)) = &read {
            proptest::prop_assert!(f.is_finite() && *f > 0.0, "focal {f} from {source}");
        }
        let (hint, notes) = exif_hint(&["p.jpg".to_string()], &[(600, 400)], std::slice::from_ref(&read));
        match hint {
            FovHint::Exif { focal_px, .. } => {
                proptest::prop_assert!(plausible_exif_fov(focal_px, 600, 400).is_some(), "hint {focal_px} px");
                proptest::prop_assert!(notes.is_empty());
            }
            _ => proptest::prop_assert!(read.is_none() || notes.iter().any(|n| n.starts_with("p.jpg: its EXIF")), "{read:?} {notes:?}"),
        }
    }
}
