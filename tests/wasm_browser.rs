//! The same binding in headless Chromium (chromedriver + `webdriver.json`):
//! `CHROMEDRIVER=/usr/bin/chromedriver CARGO_TARGET_WASM32_UNKNOWN_UNKNOWN_RUNNER=wasm-bindgen-test-runner
//!  cargo test --target wasm32-unknown-unknown --test wasm_browser`
#![cfg(target_arch = "wasm32")]

mod wasm_support;

use spheremosaic::cameras::CameraSet;
use spheremosaic::synth::pairwise_rotation_error_deg;
use spheremosaic::wasm::Mosaic;
use wasm_bindgen::prelude::*;
use wasm_bindgen_test::*;

wasm_bindgen_test_configure!(run_in_browser);

fn msg(e: JsError) -> String {
    let v: JsValue = e.into();
    js_sys::Error::from(v).message().into()
}

#[wasm_bindgen_test]
fn aligns_in_the_browser_and_agrees_with_native() {
    let set = wasm_support::sample();
    let mut m = Mosaic::new();
    for (img, e) in set.images.iter().zip(&set.init.images) {
        m.add_image(e.name.clone(), img.width, img.height, img.data.clone())
            .map_err(msg)
            .unwrap();
    }
    m.set_init(&set.init.to_json_string()).map_err(msg).unwrap();
    let mut steps = 0;
    while !m.done() {
        m.step().map_err(msg).unwrap();
        steps += 1;
        assert!(steps < 1000);
    }
    let cams = CameraSet::from_json_str(&m.cameras_json().map_err(msg).unwrap()).unwrap();
    let (rms, _) = pairwise_rotation_error_deg(&cams.rotations(), &set.truth.rotations());
    assert!(rms < 0.05, "rotation RMS {rms}° in the browser");
    let native = CameraSet::from_json_str(wasm_support::NATIVE_RESULT).unwrap();
    let (_, d_max) = pairwise_rotation_error_deg(&cams.rotations(), &native.rotations());
    assert!(
        d_max < 1e-3,
        "browser and native disagree by up to {d_max}°"
    );
}

#[wasm_bindgen_test]
fn errors_are_js_errors_in_the_browser() {
    let mut m = Mosaic::new();
    let e = m
        .add_image("x.png".into(), 8, 8, vec![1, 2, 3])
        .map(|_| ())
        .map_err(msg)
        .unwrap_err();
    assert!(e.contains("x.png"), "{e}");
    let e = m.set_grid("0:", 60.0).map_err(msg).unwrap_err();
    assert!(e.contains("grid"), "{e}");
}

/// The page's seams are the native CLI's, in the browser too (see `wasm_node.rs`).
#[wasm_bindgen_test]
fn seams_in_the_browser_are_the_native_seams() {
    let set = wasm_support::sample();
    let native = CameraSet::from_json_str(wasm_support::NATIVE_RESULT).unwrap();
    let bytes = wasm_support::seam_bytes(&set, &native);
    let want = wasm_support::NATIVE_SEAMS;
    assert_eq!(bytes.len(), want.len());
    let n = bytes.len() / 8;
    assert!(
        bytes[..n * 4] == want[..n * 4],
        "the seam labels differ from native"
    );
    let d: Vec<i32> = (n * 4..bytes.len())
        .map(|i| (bytes[i] as i32 - want[i] as i32).abs())
        .filter(|&d| d > 0)
        .collect();
    assert!(
        d.len() <= 16 && d.iter().all(|&d| d <= 1),
        "mosaic bytes differ: {d:?}"
    );
}
