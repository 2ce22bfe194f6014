//! wasm-bindgen tests run in Node (`wasm-bindgen-test-runner`): the core aligns a small procedural
//! set inside wasm and agrees with the native result (written by `wasm_parity_native.rs`, see
//! `tests/wasm_support`), the `Mosaic` binding the page uses works end to end, and bad input gives
//! plain-words errors rather than traps.
//!
//! `CARGO_TARGET_WASM32_UNKNOWN_UNKNOWN_RUNNER=wasm-bindgen-test-runner cargo test --target wasm32-unknown-unknown --test wasm_node`
#![cfg(target_arch = "wasm32")]

mod wasm_support;

use spheremosaic::cameras::CameraSet;
use spheremosaic::synth::pairwise_rotation_error_deg;
use spheremosaic::wasm::{
    add_gpano_xmp, add_gpano_xmp_js, parse_grid_js, synth_sample, synth_sample_js, Mosaic,
};
use wasm_bindgen::prelude::*;
use wasm_bindgen_test::*;

fn msg(e: JsError) -> String {
    let v: JsValue = e.into();
    js_sys::Error::from(v).message().into()
}

#[track_caller]
fn ok<T>(r: Result<T, JsError>) -> T {
    r.unwrap_or_else(|e| panic!("unexpected error: {}", msg(e)))
}

#[track_caller]
fn err<T>(r: Result<T, JsError>) -> String {
    match r {
        Ok(_) => panic!("expected an error"),
        Err(e) => msg(e),
    }
}

fn get(o: &JsValue, k: &str) -> JsValue {
    js_sys::Reflect::get(o, &JsValue::from_str(k)).expect("field")
}

#[wasm_bindgen_test]
fn core_aligns_in_wasm_and_agrees_with_native() {
    let set = wasm_support::sample();
    let (cams, steps) = wasm_support::align(&set);
    let (rms, max) = pairwise_rotation_error_deg(&cams.rotations(), &set.truth.rotations());
    assert!(
        rms < 0.05,
        "wasm rotation RMS vs truth {rms}° (max {max}°) after {steps} steps"
    );
    let df = (cams.intrinsics.f - set.truth.intrinsics.f).abs() / set.truth.intrinsics.f;
    assert!(df < 0.005, "wasm focal error {df}");
    let native = CameraSet::from_json_str(wasm_support::NATIVE_RESULT).expect("fixture");
    let (d_rms, d_max) = pairwise_rotation_error_deg(&cams.rotations(), &native.rotations());
    assert!(
        d_max < 1e-3,
        "wasm and native disagree: rms {d_rms}°, max {d_max}°"
    );
    let dfn = (cams.intrinsics.f - native.intrinsics.f).abs() / native.intrinsics.f;
    assert!(dfn < 1e-5, "wasm and native focal disagree by {dfn}");
}

/// The page's seams are the native CLI's: the same label map and mosaic, byte for byte, for a
/// sample with a mover in a seam (written by `wasm_parity_native.rs`).
#[wasm_bindgen_test]
fn seams_in_wasm_are_the_native_seams() {
    let set = wasm_support::sample();
    let native = CameraSet::from_json_str(wasm_support::NATIVE_RESULT).expect("fixture");
    let bytes = wasm_support::seam_bytes(&set, &native);
    let want = wasm_support::NATIVE_SEAMS;
    assert_eq!(bytes.len(), want.len());
    let n = bytes.len() / 8;
    assert!(
        bytes[..n * 4] == want[..n * 4],
        "the seam labels differ from native"
    );
    // The mosaic itself may differ by a level where wasm's libm rounds a sine differently.
    let d: Vec<i32> = (n * 4..bytes.len())
        .map(|i| (bytes[i] as i32 - want[i] as i32).abs())
        .filter(|&d| d > 0)
        .collect();
    assert!(
        d.len() <= 16 && d.iter().all(|&d| d <= 1),
        "mosaic bytes differ: {d:?}"
    );
}

/// A `Mosaic` holding every photo of a `synthSample` result, added as the page adds them.
fn mosaic_of(sample: &JsValue) -> Mosaic {
    let mut m = Mosaic::new();
    for im in js_sys::Array::from(&get(sample, "images")).iter() {
        let name = get(&im, "name").as_string().unwrap();
        let w = get(&im, "width").as_f64().unwrap() as usize;
        let h = get(&im, "height").as_f64().unwrap() as usize;
        let rgba = js_sys::Uint8Array::from(get(&im, "rgba")).to_vec();
        ok(m.add_image(name, w, h, rgba));
    }
    m
}

#[wasm_bindgen_test]
fn mosaic_binding_stitches_the_sample() {
    let s = ok(synth_sample("0:8", 70.0, 192, 144, 3));
    assert_eq!(js_sys::Array::from(&get(&s, "images")).length(), 8);
    let mut m = mosaic_of(&s);
    assert_eq!(m.length(), 8);
    let truth = CameraSet::from_json_str(&get(&s, "truth").as_string().unwrap()).unwrap();
    ok(m.set_grid("0:8", 66.0)); // a rough guess of the field of view, as a user would give
    let mut last = JsValue::NULL;
    for _ in 0..1000 {
        last = ok(m.step());
        if get(&last, "done").as_bool() == Some(true) {
            break;
        }
    }
    assert!(m.done());
    assert!(get(&last, "objective").as_f64().unwrap().is_finite());
    let cams = CameraSet::from_json_str(&ok(m.cameras_json())).unwrap();
    let (rms, _) = pairwise_rotation_error_deg(&cams.rotations(), &truth.rotations());
    assert!(rms < 0.05, "Mosaic rotation RMS {rms}°");
    // The verdict, as the CLI writes and prints it: in camerasJson() and in notes().
    let v = cams
        .report
        .verdict
        .as_ref()
        .expect("camerasJson carries the verdict");
    assert_ne!(v.status, spheremosaic::cameras::Status::Failed, "{v:?}");
    assert!(!cams.report.pairs.is_empty());
    let notes = ok(m.notes());
    let said = format!("verdict: {}", v.status.name());
    assert!(notes.iter().any(|l| *l == said), "{notes:?}");
    let width = ok(m.suggested_pano_width());
    assert!(width >= 512 && width.is_multiple_of(16));
    let buf = js_sys::Uint8Array::new_with_length(512 * 256 * 4);
    ok(m.render_equirect(512, &buf));
    let out = buf.to_vec();
    let covered = out.chunks_exact(4).filter(|p| p[3] > 0).count();
    // one row at hfov 66–70° covers a ±27° band: about 30 % of the sphere's rows
    assert!(covered > 512 * 256 / 5, "only {covered} pixels covered");
    covered_render_is_the_whole_renders_covered_box(&mut m);
}

/// `render({covered: true})` is the whole render's covered bounding box, placed by `crop`, and
/// `renderCost` says roughly where it is and what it holds.
fn covered_render_is_the_whole_renders_covered_box(m: &mut Mosaic) {
    let settings = |covered: bool| {
        let o = js_sys::Object::new();
        js_sys::Reflect::set(&o, &"width".into(), &512.into()).unwrap();
        js_sys::Reflect::set(&o, &"covered".into(), &covered.into()).unwrap();
        JsValue::from(o)
    };
    let pixels = |r: &JsValue| {
        let img = js_sys::Array::from(&get(r, "images")).get(0);
        let n = |k: &str| get(&img, k).as_f64().unwrap() as usize;
        let rgba = js_sys::Uint8Array::new(&get(&img, "rgba")).to_vec();
        (n("width"), n("height"), rgba)
    };
    let whole = ok(m.render(settings(false), None));
    assert!(get(&whole, "crop").is_null());
    let (w, h, all) = pixels(&whole);
    // The progress callback sees the render end.
    let seen = std::rc::Rc::new(std::cell::RefCell::new(Vec::new()));
    let s2 = seen.clone();
    let cb = wasm_bindgen::closure::Closure::<dyn FnMut(f64)>::new(move |f: f64| {
        s2.borrow_mut().push(f)
    });
    let part = ok(m.render(
        settings(true),
        Some(cb.as_ref().unchecked_ref::<js_sys::Function>().clone()),
    ));
    assert_eq!(seen.borrow().last(), Some(&1.0), "{:?}", seen.borrow());
    let crop = get(&part, "crop");
    let c = |k: &str| get(&crop, k).as_f64().unwrap() as usize;
    let (cw, ch, mine) = pixels(&part);
    assert_eq!(
        (c("fullWidth"), c("fullHeight"), c("width"), c("height")),
        (w, h, cw, ch)
    );
    let (left, top) = (c("left"), c("top"));
    assert!(
        top > 0 && top + ch < h,
        "a one-row set leaves the poles out: top {top}, {ch} rows"
    );
    for y in 0..h {
        for x in 0..w {
            let p = &all[(y * w + x) * 4..][..4];
            if (top..top + ch).contains(&y) && (left..left + cw).contains(&x) {
                assert_eq!(
                    p,
                    &mine[((y - top) * cw + x - left) * 4..][..4],
                    "({x}, {y})"
                );
            } else {
                assert_eq!(p[3], 0, "({x}, {y}) is covered outside the crop");
            }
        }
    }
    let cost = ok(m.render_cost(settings(true)));
    let covered = get(&cost, "covered");
    let k = |k: &str| get(&covered, k).as_f64().unwrap() as usize;
    // Measured on a copy at most 1024 wide, one working pixel more each side.
    assert!(
        k("top") <= top && k("top") + 2 >= top,
        "{} vs {top}",
        k("top")
    );
    assert!(
        k("height") >= ch && k("height") <= ch + 4,
        "{} vs {ch}",
        k("height")
    );
    // (multi-band over the covered window: its bytes a pixel of that window, at least the
    // covered box's, never more than the whole mosaic's plane)
    let bytes = get(&cost, "bytes").as_f64().unwrap();
    let per = spheremosaic::output::COVERED_BYTES_PER_PIXEL as f64;
    assert!(
        bytes >= per * (k("width") * k("height")) as f64 && bytes <= 30.0 * (w * h) as f64,
        "{bytes} bytes for a covered {}×{} of {w}×{h}",
        k("width"),
        k("height")
    );
    assert_eq!(get(&cost, "width").as_f64(), Some(w as f64));
}

/// The live preview and the disagreement map: the preview covers what the mosaic covers and
/// changes as the cameras converge; the map is finite only where photos overlap, and the aligned
/// cameras disagree less than the starting ones; bad widths are errors in words.
#[wasm_bindgen_test]
fn preview_and_disagreement_follow_the_alignment() {
    let s = ok(synth_sample("0:8", 70.0, 192, 144, 3));
    let mut m = mosaic_of(&s);
    ok(m.set_init(&get(&s, "init").as_string().unwrap()));
    let frame = |m: &mut Mosaic| {
        let buf = js_sys::Uint8Array::new_with_length(256 * 128 * 4);
        ok(m.render_preview(256, &buf));
        buf.to_vec()
    };
    let mean = |d: &spheremosaic::output::Disagreement| {
        let f: Vec<f64> = d
            .values
            .iter()
            .filter(|v| v.is_finite())
            .map(|&v| v as f64)
            .collect();
        (f.len(), f.iter().sum::<f64>() / f.len() as f64)
    };
    let before = frame(&mut m);
    let (n0, d0) = mean(&ok(m.disagreement(256)));
    while !m.done() {
        ok(m.step());
    }
    let after = frame(&mut m);
    let covered = after.chunks_exact(4).filter(|p| p[3] > 0).count();
    assert!(covered > 256 * 128 / 5, "only {covered} pixels covered");
    let changed = before
        .iter()
        .zip(&after)
        .filter(|(a, b)| a.abs_diff(**b) > 8)
        .count();
    assert!(
        changed > 1000,
        "the preview did not change: {changed} bytes"
    );
    let map = ok(m.disagreement(256));
    assert_eq!(
        (map.width, map.height, map.values.len()),
        (256, 128, 256 * 128)
    );
    let (n1, d1) = mean(&map);
    assert!(n0 > 1000 && n1 > 1000 && n1 < 256 * 128 / 2, "{n0} {n1}");
    assert!(d1 < 0.5 * d0, "aligned {d1} vs start {d0}");
    // Through the JS wrapper: a Float32Array.
    let o = ok(m.disagreement_js(JsValue::from(128.0)));
    assert_eq!(
        js_sys::Float32Array::from(get(&o, "values")).length(),
        128 * 64
    );
    assert!(get(&o, "typical").as_f64().unwrap() > 0.0);
    let e = err(m.disagreement_js(JsValue::from(127.0)));
    assert!(e.contains("even"), "{e}");
    let e = err(m.disagreement_js(JsValue::from_str("256")));
    assert!(e.contains("map width") && e.contains("whole number"), "{e}");
    let e = err(m.render_preview_js(JsValue::from(64.0), js_sys::Array::new().into()));
    assert!(e.contains("Uint8Array"), "{e}");
    let buf = js_sys::Uint8Array::new_with_length(10);
    assert!(err(m.render_preview(64, &buf)).contains("64×32"));
}

#[wasm_bindgen_test]
fn mosaic_binding_aligns_a_portrait_photo_among_landscape_ones() {
    use spheremosaic::graph::Grid;
    use spheremosaic::synth::{render_view, synth_set, ProceduralScene, SynthOptions};
    let scene = ProceduralScene { seed: 9 };
    let o = SynthOptions {
        width: 192,
        height: 144,
        hfov_deg: 70.0,
        seed: 9,
        ..SynthOptions::default()
    };
    let mut set = synth_set(&scene, &Grid::parse("0:8").unwrap(), &o).unwrap();
    let kp = set.truth.intrinsics.for_image(192, 144, 144, 192);
    set.images[2] = render_view(&scene, set.truth.images[2].q, &kp, 144, 192, 2);
    let mut m = Mosaic::new();
    for (img, e) in set.images.iter().zip(&set.truth.images) {
        ok(m.add_image(e.name.clone(), img.width, img.height, img.data.clone()));
    }
    // The field of view across the longer side, as for the landscape photos.
    ok(m.set_grid("0:8", 67.0));
    for _ in 0..1000 {
        if get(&ok(m.step()), "done").as_bool() == Some(true) {
            break;
        }
    }
    let cams = CameraSet::from_json_str(&ok(m.cameras_json())).unwrap();
    assert_eq!((cams.images[2].width, cams.images[2].height), (144, 192));
    let (rms, max) = pairwise_rotation_error_deg(&cams.rotations(), &set.truth.rotations());
    assert!(rms < 0.05, "rotation RMS {rms}° (max {max}°)");
    let buf = js_sys::Uint8Array::new_with_length(512 * 256 * 4);
    ok(m.render_equirect(512, &buf));
}

#[wasm_bindgen_test]
fn bad_inputs_are_errors_not_traps() {
    let mut m = Mosaic::new();
    // a buffer of the wrong length
    let e = err(m.add_image("a.png".into(), 16, 16, vec![0; 10]));
    assert!(e.contains("a.png"), "{e}");
    let e = err(m.add_image("huge.png".into(), 1 << 20, 1 << 20, vec![0; 64]));
    assert!(e.contains("huge.png"), "{e}");
    let e = err(m.add_image("tiny.png".into(), 2, 2, vec![0; 16]));
    assert!(e.contains("at least 8"), "{e}");
    // too few images
    ok(m.add_image("a.png".into(), 16, 12, vec![128; 16 * 12 * 4]));
    let e = err(m.set_grid("0:1", 60.0));
    assert!(e.contains("at least 2"), "{e}");
    assert!(err(m.step()).contains("at least 2"));
    // a buffer that does not match its size
    let e = err(m.add_image("b.png".into(), 12, 15, vec![128; 16 * 12 * 4]));
    assert!(e.contains("b.png") && e.contains("12×15"), "{e}");
    ok(m.add_image("b.png".into(), 16, 12, vec![100; 16 * 12 * 4]));
    // no initial cameras yet
    assert!(err(m.step()).contains("setGrid"));
    // grid grammar, grid count, field of view
    assert!(err(m.set_grid("zero:eight", 60.0)).contains("pitch:count"));
    assert!(err(m.set_grid("0:8", 60.0)).contains("grid describes 8 photos but 2"));
    assert!(err(m.set_grid("0:2", f64::NAN)).contains("field of view"));
    assert!(err(m.set_grid("0:2", -5.0)).contains("field of view"));
    // malformed or inconsistent cameras.json
    assert!(err(m.set_init("{\"intrinsics\": {\"f\": 1,\n \"cx\": }")).contains("line 2"));
    let one = r#"{"intrinsics":{"f":10,"cx":7.5,"cy":5.5},"images":[{"name":"a.png","width":16,"height":12,"q":[1,0,0,0]}]}"#;
    assert!(err(m.set_init(one)).contains("2 images but 1 cameras"));
    let zero_q = r#"{"intrinsics":{"f":10,"cx":7.5,"cy":5.5},"images":[{"name":"a.png","width":16,"height":12,"q":[0,0,0,0]},{"name":"b.png","width":16,"height":12,"q":[1,0,0,0]}]}"#;
    assert!(err(m.set_init(zero_q)).contains("a.png"));
    // bad options
    let o = js_sys::JSON::parse(r#"{"intrinsics": "sometimes"}"#).unwrap();
    assert!(err(m.set_options(o)).contains("fixed, alternate or joint"));
    let o = js_sys::JSON::parse(r#"{"no_such_option": 1}"#).unwrap();
    assert!(err(m.set_options(o)).contains("no_such_option"));
    // flat images: a clear error or a finite result, never a trap
    ok(m.set_grid("0:2", 90.0));
    // per-photo focal lengths with a refined principal point: refused in words, when set
    let o = js_sys::JSON::parse(r#"{"per_photo_focal": true, "refine_principal_point": true}"#);
    let e = err(m.set_options(o.unwrap()));
    assert!(e.contains("per-photo"), "{e}");
    // a NaN becomes null in JSON: refused, as the command line refuses it
    let o = js_sys::Object::new();
    js_sys::Reflect::set(&o, &"tolerance".into(), &f64::NAN.into()).unwrap();
    assert!(err(m.set_options(o.into())).contains("tolerance"));
    let o = js_sys::JSON::parse(r#"{"per_photo_focal": false, "refine_principal_point": false}"#);
    ok(m.set_options(o.unwrap()));
    for _ in 0..200 {
        match m.step() {
            Ok(p) if get(&p, "done").as_bool() == Some(true) => break,
            Ok(_) => {}
            Err(e) => {
                assert!(!msg(e).is_empty());
                break;
            }
        }
    }
    // render buffer of the wrong size, odd width
    let small = js_sys::Uint8Array::new_with_length(8);
    assert!(err(m.render_equirect(64, &small)).contains("needs"));
    assert!(err(m.render_equirect(63, &small)).contains("even"));
    let opts = |k: &str, v: &str| {
        let o = js_sys::Object::new();
        js_sys::Reflect::set(&o, &k.into(), &v.into()).unwrap();
        JsValue::from(o)
    };
    assert!(err(m.render(opts("seams", "best"), None)).contains("optimal or nearest"));
    assert!(err(m.render(opts("blend", "x"), None)).contains("multiband or feather"));
    assert!(err(m.render(opts("colour", "x"), None)).contains("invalid render setting"));
    // render copy of the wrong shape, for a photo that does not exist
    assert!(err(m.set_render_image(0, 16, 16, vec![0; 16 * 16 * 4])).contains("shape"));
    assert!(err(m.set_render_image(5, 16, 12, vec![0; 16 * 12 * 4])).contains("no photo number 5"));
    // the sample generator refuses silly sizes
    assert!(err(synth_sample("0:8", 70.0, 100_000, 100_000, 1)).contains("limited"));
    assert!(err(synth_sample("0:8", 500.0, 64, 48, 1)).contains("field of view"));
}

/// Issue 19: the functions the page calls, given JS values of the wrong type or out of range,
/// throw a plain-words error naming the argument (they used to trap with "memory access out of
/// bounds", or coerce 2³² + 16, 16.9 and "16" to 16 silently).
#[wasm_bindgen_test]
fn js_arguments_of_the_wrong_type_or_range_are_errors_not_traps() {
    let n = |x: f64| JsValue::from(x);
    let s = |x: &str| JsValue::from_str(x);
    let px = |len: usize| JsValue::from(js_sys::Uint8Array::new_with_length(len as u32));
    let mut m = Mosaic::new();
    let e = err(m.add_image_js(n(42.0), n(16.0), n(12.0), px(16 * 12 * 4)));
    assert!(e.contains("name") && e.contains("42"), "{e}");
    let e = err(m.add_image_js(s("a.png"), n(16.0), n(12.0), JsValue::NULL));
    assert!(e.contains("pixels of 'a.png'") && e.contains("null"), "{e}");
    for w in [
        n(4294967296.0 + 16.0),
        n(16.9),
        s("16"),
        n(f64::NAN),
        n(-16.0),
        JsValue::UNDEFINED,
    ] {
        let e = err(m.add_image_js(s("a.png"), w.clone(), n(12.0), px(16 * 12 * 4)));
        assert!(
            e.contains("width of 'a.png'") && e.contains("whole number"),
            "{w:?}: {e}"
        );
    }
    assert_eq!(m.length(), 0);
    // A Uint8ClampedArray (ImageData's) and an ArrayBuffer are bytes too.
    let clamped = js_sys::Uint8ClampedArray::new_with_length(16 * 12 * 4);
    ok(m.add_image_js(s("a.png"), n(16.0), n(12.0), clamped.into()));
    let buf = js_sys::ArrayBuffer::new(16 * 12 * 4);
    ok(m.add_image_js(s("b.png"), n(16.0), n(12.0), buf.into()));
    let e = err(m.set_init_js(js_sys::Object::new().into()));
    assert!(
        e.contains("cameras.json text") && e.contains("object"),
        "{e}"
    );
    let e = err(m.set_grid_js(n(8.0), n(70.0)));
    assert!(e.contains("grid rows"), "{e}");
    let e = err(m.set_grid_js(s("0:2"), s("70")));
    assert!(e.contains("field of view"), "{e}");
    ok(m.set_grid_js(s("0:2"), n(90.0)));
    assert!(err(m.set_photo_size_js(n(0.0), n(1e10), n(8.0))).contains("width"));
    assert!(err(m.set_render_image_js(n(0.5), n(16.0), n(12.0), px(768))).contains("photo number"));
    let e = err(m.set_split_js(n(0.0), n(1.0), n(3.0)));
    assert!(e.contains("exchange") && e.contains("function"), "{e}");
    let e = err(m.render_equirect_js(n(64.0), js_sys::Array::new().into()));
    assert!(e.contains("Uint8Array"), "{e}");
    let e = err(m.render_equirect_js(n(64.5), px(64 * 32 * 4)));
    assert!(e.contains("mosaic width"), "{e}");
    // Infinite or NaN options are named (JSON would have turned them into null).
    let o = js_sys::Object::new();
    js_sys::Reflect::set(&o, &"huber".into(), &f64::INFINITY.into()).unwrap();
    let e = err(m.set_options(o.into()));
    assert!(e.contains("huber") && e.contains("finite"), "{e}");
    // The free functions.
    assert!(err(parse_grid_js(n(8.0))).contains("grid text"));
    assert!(err(synth_sample_js(
        s("0:8"),
        n(70.0),
        n(192.5),
        n(144.0),
        n(1.0)
    ))
    .contains("width"));
    assert!(err(add_gpano_xmp_js(
        JsValue::NULL,
        n(64.0),
        n(64.0),
        n(32.0),
        n(0.0),
        n(0.0)
    ))
    .contains("JPEG"));
}

#[wasm_bindgen_test]
fn gpano_xmp_goes_into_the_jpeg() {
    let jpeg = [0xFF, 0xD8, 0xFF, 0xD9];
    let out = ok(add_gpano_xmp(&jpeg, 4096, 4096, 800, 0, 624));
    let back = spheremosaic::formats::xmp::parse_gpano(
        &spheremosaic::formats::xmp::read_xmp(&out).expect("xmp"),
    )
    .expect("gpano");
    assert_eq!(
        (
            back.full_width,
            back.full_height,
            back.cropped_height,
            back.cropped_top
        ),
        (4096, 2048, 800, 624)
    );
    assert!(err(add_gpano_xmp(&jpeg, 4096, 4096, 800, 0, 1500)).contains("does not fit"));
    assert!(err(add_gpano_xmp(&jpeg, 4096, 4097, 800, 0, 0)).contains("does not fit"));
    assert!(err(add_gpano_xmp(&[1, 2, 3, 4], 64, 64, 32, 0, 0)).contains("not a JPEG"));
}

/// The page's multi-worker split goes through `Mosaic::setSplit` and a JS exchange function: here a
/// single replica whose exchange hands its own sums back gives the unsplit cameras exactly, and an
/// exchange that throws (a helper worker gone) is an error, not a trap.
#[wasm_bindgen_test]
fn split_exchange_through_js_gives_the_same_cameras_and_reports_failures() {
    let s = ok(synth_sample("0:6", 80.0, 160, 120, 2));
    let mosaic = |exchange: Option<js_sys::Function>| {
        let mut m = mosaic_of(&s);
        ok(m.set_init(&get(&s, "init").as_string().unwrap()));
        if let Some(f) = exchange {
            ok(m.set_split(0, 1, f));
        }
        m
    };
    let run = |m: &mut Mosaic| -> Result<String, JsError> {
        for _ in 0..1000 {
            if get(&m.step()?, "done").as_bool() == Some(true) {
                break;
            }
        }
        // (Everything but the wall time, which the two runs measure separately.)
        let mut v: serde_json::Value =
            serde_json::from_str(&m.cameras_json()?).map_err(|e| JsError::new(&e.to_string()))?;
        if let Some(o) = v.as_object_mut() {
            o.remove("wall_s");
        }
        Ok(v.to_string())
    };
    // The cameras, without the wall time (which differs from run to run).
    let timeless = |json: String| {
        let mut v: serde_json::Value = serde_json::from_str(&json).unwrap();
        v.as_object_mut().unwrap().remove("wall_s");
        v
    };
    let whole = timeless(ok(run(&mut mosaic(None))));
    let echo = js_sys::Function::new_with_args("x", "return [x];");
    assert_eq!(timeless(ok(run(&mut mosaic(Some(echo))))), whole);
    // An exchange returning nonsense (NaN, NaN sums, not arrays) is an error, not a "done" with
    // objective null.
    for body in [
        "return NaN;",
        "return [x.map(() => NaN)];",
        "return [Array.from(x)];",
        "return [x, x];",
    ] {
        let f = js_sys::Function::new_with_args("x", body);
        let e = err(run(&mut mosaic(Some(f))));
        assert!(e.contains("split alignment"), "{body}: {e}");
    }
    let gone = js_sys::Function::new_with_args("x", "throw new Error('helper worker gone');");
    let e = err(run(&mut mosaic(Some(gone))));
    assert!(e.contains("helper worker gone"), "{e}");
    assert!(
        err(mosaic(None).set_split(1, 1, js_sys::Function::new_no_args("")))
            .contains("does not exist")
    );
}

/// `setAutomatic`: photos in a shuffled order, one of them portrait, no grid and no field of view,
/// plus a stranger of another size from another scene. `step()` reports the placement stage by
/// stage, then aligns; the placed cameras match the truth to ≤ 0.01° (rotation RMS over all
/// pairs) and 0.1 % focal, and the stranger is left out by name (cameras.json and notes).
#[wasm_bindgen_test]
fn set_automatic_places_shuffled_photos_and_leaves_out_a_stranger() {
    use spheremosaic::graph::Grid;
    use spheremosaic::synth::{render_view, synth_set, CellScene, SynthOptions};
    // (Cells: corners everywhere; the smooth procedural scene has too few to link every pair.)
    let scene = CellScene { seed: 5 };
    let o = SynthOptions {
        width: 320,
        height: 240,
        hfov_deg: 70.0,
        roll_jitter_deg: 2.0,
        seed: 5,
        ..SynthOptions::default()
    };
    let mut set = synth_set(&scene, &Grid::parse("0:8").unwrap(), &o).unwrap();
    let kp = set.truth.intrinsics.for_image(320, 240, 240, 320);
    set.images[3] = render_view(&scene, set.truth.images[3].q, &kp, 240, 320, 2);
    let other = CellScene { seed: 777 };
    let k = set.truth.intrinsics.for_image(320, 240, 200, 150);
    let stranger = render_view(&other, set.truth.images[0].q, &k, 200, 150, 2);
    let order = [5, 2, 7, 0, 3, 6, 1, 4];
    let mut m = Mosaic::new();
    for (n, &i) in order.iter().enumerate() {
        let img = &set.images[i];
        ok(m.add_image(
            set.truth.images[i].name.clone(),
            img.width,
            img.height,
            img.data.clone(),
        ));
        if n == 3 {
            ok(m.add_image("stranger.png".into(), 200, 150, stranger.data.clone()));
        }
    }
    // Wrong hints are refused in words; nothing is a valid hint.
    assert!(err(m.set_automatic_js(JsValue::from(3))).contains("must be an object"));
    let bad_key = js_sys::JSON::parse(r#"{"fov": 60}"#).unwrap();
    assert!(err(m.set_automatic_js(bad_key)).contains("unknown hint 'fov'"));
    let bad_hfov = js_sys::JSON::parse(r#"{"hfov": 400}"#).unwrap();
    assert!(err(m.set_automatic_js(bad_hfov)).contains("between 1° and 170°"));
    ok(m.set_automatic_js(js_sys::Object::new().into()));
    assert!(m.placing());
    let mut stages = Vec::new();
    let mut fractions = Vec::new();
    let mut aligning = 0;
    for _ in 0..2000 {
        let p = ok(m.step());
        if get(&p, "phase").as_string().as_deref() == Some("placing") {
            stages.push(get(&p, "stage").as_string().unwrap());
            fractions.push(get(&p, "fraction").as_f64().unwrap());
            continue;
        }
        aligning += 1;
        if get(&p, "done").as_bool() == Some(true) {
            break;
        }
    }
    assert!(m.done() && !m.placing() && aligning > 0);
    for s in ["features", "screening", "matching", "solving", "placed"] {
        assert!(stages.iter().any(|x| x == s), "no stage {s} in {stages:?}");
    }
    assert!(fractions.windows(2).all(|w| w[1] >= w[0]), "{fractions:?}");
    assert_eq!(fractions.last(), Some(&1.0));
    let cams = CameraSet::from_json_str(&ok(m.cameras_json())).unwrap();
    let json: serde_json::Value = serde_json::from_str(&ok(m.cameras_json())).unwrap();
    assert!(
        json["placement"]["focal"].as_f64().unwrap() > 0.0,
        "{}",
        json["placement"]
    );
    assert_eq!(json["images"][4]["name"], "stranger.png");
    assert_eq!(json["images"][4]["placed"], false);
    assert!(json["images"][4]["unplaced_reason"]
        .as_str()
        .is_some_and(|r| !r.is_empty()));
    let notes = ok(m.notes()).join("\n");
    assert!(notes.contains("stranger.png"), "{notes}");
    // The placed photos against the truth, in the truth's order.
    let mut got = Vec::new();
    let mut want = Vec::new();
    for (n, e) in cams.images.iter().enumerate() {
        if e.name == "stranger.png" {
            continue;
        }
        assert!(e.is_placed(), "{} was left out", e.name);
        let i = order[if n > 4 { n - 1 } else { n }];
        assert_eq!(e.name, set.truth.images[i].name);
        got.push(e.q);
        want.push(set.truth.images[i].q);
    }
    assert_eq!((cams.images[5].width, cams.images[5].height), (240, 320));
    let (rms, max) = pairwise_rotation_error_deg(&got, &want);
    let df = (cams.intrinsics.f - set.truth.intrinsics.f).abs() / set.truth.intrinsics.f;
    assert!(
        rms <= 0.01 && df <= 1e-3,
        "rotation RMS {rms}° (max {max}°), focal error {df}"
    );
}
