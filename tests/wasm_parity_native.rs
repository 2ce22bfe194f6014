//! Native half of the wasm/native agreement check: aligns the shared sample natively and compares
//! it with `tests/fixtures/wasm_parity.json`, which `tests/wasm_node.rs` compares the wasm result
//! with too. Regenerate with `SPHEREMOSAIC_UPDATE_FIXTURES=1 cargo test --release --test wasm_parity_native`.
#![cfg(not(target_arch = "wasm32"))]

mod wasm_support;

use spheremosaic::formats::CameraSet;
use spheremosaic::synth::pairwise_rotation_error_deg;

#[test]
fn native_alignment_matches_the_fixture() {
    let set = wasm_support::sample();
    let (cams, _) = wasm_support::align(&set);
    if std::env::var_os("SPHEREMOSAIC_UPDATE_FIXTURES").is_some() {
        std::fs::write(wasm_support::FIXTURE_PATH, cams.to_json_string() + "\n")
            .expect("write fixture");
        return;
    }
    let (truth_rms, _) = pairwise_rotation_error_deg(&cams.rotations(), &set.truth.rotations());
    assert!(truth_rms < 0.05, "native rotation RMS {truth_rms}°");
    let fixture = CameraSet::from_json_str(wasm_support::NATIVE_FIXTURE).expect("fixture parses");
    let (rms, max) = pairwise_rotation_error_deg(&cams.rotations(), &fixture.rotations());
    assert!(
        max < 1e-3,
        "native result moved from the fixture: rms {rms}°, max {max}°; regenerate it if intended"
    );
    let df = (cams.intrinsics.f - fixture.intrinsics.f).abs() / fixture.intrinsics.f;
    assert!(df < 1e-5, "focal moved from the fixture by {df}");
}
