//! Shared by the wasm tests (`tests/wasm_node.rs`, `tests/wasm_browser.rs`) and the native side of
//! the parity check (`tests/wasm_parity_native.rs`): one small procedural set, aligned the same way
//! on both targets. The native result is written to [`NATIVE_RESULT_PATH`] (not committed) by
//! `SPHEREMOSAIC_WRITE_PARITY=1 cargo test --release --test wasm_parity_native`, which
//! `scripts/test-web.sh` runs first; the wasm tests compile it in and compare.
#![allow(dead_code)]

use spheremosaic::align::{AlignOptions, Aligner};
use spheremosaic::cameras::CameraSet;
use spheremosaic::graph::Grid;
use spheremosaic::output::projection::{Projection, RenderOptions};
use spheremosaic::output::{render_with_seams, seam_labels_with, Blend, Seams};
use spheremosaic::synth::{synth_set, ProceduralScene, SynthOptions, SynthSet};

/// Where the native result for [`sample`] goes (relative to the crate root; git-ignored).
pub const NATIVE_RESULT_PATH: &str = "tests/fixtures/wasm_parity.native.json";

/// The native result, compiled into the wasm tests (run the native side first: see above).
#[cfg(target_arch = "wasm32")]
pub const NATIVE_RESULT: &str = include_str!("../fixtures/wasm_parity.native.json");

/// Where the native seam labels and mosaic of [`seam_case`] go (git-ignored, as above).
pub const NATIVE_SEAMS_PATH: &str = "tests/fixtures/wasm_parity.seams.native.bin";

/// The native seam labels (u32 LE per pixel) then the RGBA mosaic, compiled into the wasm tests.
#[cfg(target_arch = "wasm32")]
pub const NATIVE_SEAMS: &[u8] = include_bytes!("../fixtures/wasm_parity.seams.native.bin");

/// The seam parity case: the sample's photos with a magenta disc (a mover) painted into photo 2
/// where its seam with photo 3 runs, rendered 512 wide from `cams` (the native alignment, read
/// back from its JSON on both sides): `(images, options)`.
pub fn seam_case(set: &SynthSet) -> (Vec<spheremosaic::imaging::RgbaImage>, RenderOptions) {
    let mut images = set.images.clone();
    let img = &mut images[2];
    let (cx, cy, r) = (img.width as f32 * 0.9, img.height as f32 * 0.45, 12.0f32);
    for y in 0..img.height {
        for x in 0..img.width {
            if (x as f32 - cx).hypot(y as f32 - cy) <= r {
                img.data[(y * img.width + x) * 4..][..3].copy_from_slice(&[255, 0, 255]);
            }
        }
    }
    let opts = RenderOptions {
        width: 512,
        projection: Projection::Equirectangular,
    };
    (images, opts)
}

/// The seam labels and the multi-band mosaic with optimal seams of [`seam_case`], as bytes:
/// labels (u32 LE) then RGBA.
pub fn seam_bytes(set: &SynthSet, cams: &CameraSet) -> Vec<u8> {
    let (images, opts) = seam_case(set);
    let (_, _, labels) = seam_labels_with(&images, cams, &opts, Seams::Optimal).expect("labels");
    let pano =
        render_with_seams(&images, cams, &opts, Blend::MultiBand, Seams::Optimal).expect("render");
    let mut out: Vec<u8> = labels.iter().flat_map(|l| l.to_le_bytes()).collect();
    out.extend_from_slice(&pano.data);
    out
}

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
