//! Native side of the wasm/native agreement check: aligns the shared sample natively, checks it
//! against the truth, and — with `SPHEREMOSAIC_WRITE_PARITY=1` (as `scripts/test-web.sh` runs it) —
//! writes the result to `tests/fixtures/wasm_parity.native.json`, which `tests/wasm_node.rs` and
//! `tests/wasm_browser.rs` compile in and compare the wasm result with.
#![cfg(not(target_arch = "wasm32"))]

mod wasm_support;

use spheremosaic::synth::pairwise_rotation_error_deg;

#[test]
fn native_alignment_of_the_parity_sample() {
    let set = wasm_support::sample();
    let (cams, _) = wasm_support::align(&set);
    let (rms, max) = pairwise_rotation_error_deg(&cams.rotations(), &set.truth.rotations());
    assert!(rms < 0.05, "native rotation RMS {rms}° (max {max}°)");
    let df = (cams.intrinsics.f - set.truth.intrinsics.f).abs() / set.truth.intrinsics.f;
    assert!(df < 0.005, "native focal error {df}");
    if std::env::var_os("SPHEREMOSAIC_WRITE_PARITY").is_some() {
        let path =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(wasm_support::NATIVE_RESULT_PATH);
        std::fs::create_dir_all(path.parent().expect("parent")).expect("create tests/fixtures");
        std::fs::write(&path, cams.to_json_string() + "\n")
            .expect("write the native parity result");
    }
}

/// The seams of the mover case, from the cameras as the wasm side reads them (the JSON above).
#[test]
fn native_seams_of_the_parity_sample() {
    let set = wasm_support::sample();
    let (cams, _) = wasm_support::align(&set);
    let cams = spheremosaic::cameras::CameraSet::from_json_str(&cams.to_json_string()).unwrap();
    let bytes = wasm_support::seam_bytes(&set, &cams);
    let n = 512 * 256;
    assert_eq!(bytes.len(), n * 8);
    // The disc is in the mosaic whole or not at all (its seam goes around it).
    let magenta = bytes[n * 4..]
        .chunks_exact(4)
        .filter(|p| p[0] > 200 && p[1] < 60 && p[2] > 200)
        .count();
    eprintln!("{magenta} magenta pixels");
    assert!(
        !(10..=300).contains(&magenta),
        "{magenta} magenta pixels: a cut disc"
    );
    if std::env::var_os("SPHEREMOSAIC_WRITE_PARITY").is_some() {
        let path =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(wasm_support::NATIVE_SEAMS_PATH);
        std::fs::create_dir_all(path.parent().expect("parent")).expect("create tests/fixtures");
        std::fs::write(&path, bytes).expect("write the native seams");
    }
}
