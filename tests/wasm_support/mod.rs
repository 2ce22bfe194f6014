//! Shared by the wasm tests (`tests/wasm_node.rs`, `tests/wasm_browser.rs`) and the native side of
//! the parity check (`tests/wasm_parity_native.rs`): one small procedural set, aligned the same way
//! on both targets. The native result is written to [`NATIVE_RESULT_PATH`] (not committed) by
//! `SPHEREMOSAIC_WRITE_PARITY=1 cargo test --release --test wasm_parity_native`, which
//! `scripts/test-web.sh` runs first; the wasm tests compile it in and compare.
#![allow(dead_code)]

use spheremosaic::align::{AlignOptions, Aligner};
use spheremosaic::cameras::CameraSet;
use spheremosaic::graph::Grid;
use spheremosaic::synth::{synth_set, ProceduralScene, SynthOptions, SynthSet};

/// Where the native result for [`sample`] goes (relative to the crate root; git-ignored).
pub const NATIVE_RESULT_PATH: &str = "tests/fixtures/wasm_parity.native.json";

/// The native result, compiled into the wasm tests (run the native side first: see above).
#[cfg(target_arch = "wasm32")]
pub const NATIVE_RESULT: &str = include_str!("../fixtures/wasm_parity.native.json");

/// 8 views (one row) of 256×192, hfov 70°, ±2° roll; init off by 2° and 5 %.
pub fn sample() -> SynthSet {
    let grid = Grid::parse("0:8").expect("grid");
    let o = SynthOptions {
        width: 256,
        height: 192,
        hfov_deg: 70.0,
        roll_jitter_deg: 2.0,
        init_rot_deg: 2.0,
        init_f_pct: 5.0,
        seed: 7,
        ..SynthOptions::default()
    };
    synth_set(&ProceduralScene { seed: 7 }, &grid, &o).expect("synth")
}

/// Aligns with the core directly (what the wasm `Mosaic` wraps).
pub fn align(set: &SynthSet) -> (CameraSet, usize) {
    let lumas = set.images.iter().map(|i| i.luminance()).collect();
    let mut a = Aligner::new(lumas, &set.init, AlignOptions::default()).expect("aligner");
    let mut steps = 0;
    loop {
        steps += 1;
        if a.step().expect("step").done {
            break;
        }
        assert!(steps < 1000, "alignment did not finish");
    }
    (a.cameras(), steps)
}
