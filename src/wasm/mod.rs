//! WebAssembly bindings (compiled only for `wasm32`): a thin [`Mosaic`] object over the shared
//! [`crate::pipeline`] for the page's Web Worker, plus the free functions in [`tools`]
//! ([`synth_sample`] for the page's "Try the sample" button, [`parse_grid`], [`add_gpano_xmp`]).
//!
//! JS usage (see `js/worker.mjs` and `js/node.mjs`, the JS library's two backends):
//! ```js
//! const m = new Mosaic();
//! m.addImage(name, width, height, rgbaUint8Array);      // once per photo, in capture order
//! m.setRenderImage(i, w, h, rgba);                       // optional: a larger copy for the render
//! m.setPhotoSize(i, fileWidth, fileHeight);              // optional: cameras.json in the photos' own pixels
//! m.setGrid("-30:8,0:12,30:8", 60);  // or m.setInit(camerasJsonText), or m.setAutomatic({}):
//!                                      // step() then places the photos first ({phase: "placing", …})
//! m.setOptions({ max_iterations: 30 });                  // optional
//! for (;;) { const p = m.step(); if (p.done) break; }    // cancel = stop calling step()
//! const json = m.camerasJson();                          // cameras.json text (with its report)
//! const out = new Uint8Array(w * (w / 2) * 4); m.renderEquirect(w, out);  // or suggestedPanoWidth()
//! const r = m.render({ width: 4096, blend: "multiband" });  // the CLI's render: r.images[0].rgba
//! parseGrid("0:6:0:20");                                 // [{pitch, count, yaw0, step}], as the CLI parses it
//! ```
//! The Node build (feature `wasm-codec`, `scripts/build-node.sh` → `pkg-node/`) adds the native
//! codecs: `m.addEncodedImage(name, fileBytes)`, `decodeImage(name, bytes)`,
//! `encodeImage(w, h, rgba, "png" | "jpg")`, `equirectJpeg(w, h, rgba)` (cropped, with GPano).
//!
//! Every failure is a JS `Error` whose message is the core's plain-words [`Error`] text; bad input
//! never traps: every exported function takes its arguments as `JsValue`s and checks their types
//! and ranges (`args`), since wasm-bindgen's own conversions would coerce or trap. A panic (a bug) is reported on the console by `console_error_panic_hook`.

mod args;
#[cfg(feature = "wasm-codec")]
mod codec;
mod mosaic;
mod tools;

#[cfg(feature = "wasm-codec")]
pub use codec::{decode_image, encode_image, equirect_jpeg_bytes};
pub use mosaic::Mosaic;
#[cfg(feature = "wasm-codec")]
pub use tools::cameras_from_pto;
pub use tools::{
    add_gpano_xmp, add_gpano_xmp_js, parse_grid, parse_grid_js, synth_sample, synth_sample_js,
};

use wasm_bindgen::prelude::*;

use crate::error::Error;

fn js(e: Error) -> JsError {
    JsError::new(&e.to_string())
}

fn bad(msg: impl Into<String>) -> JsError {
    JsError::new(&msg.into())
}

/// Installs the panic hook (runs when the module is instantiated).
#[wasm_bindgen(start)]
pub fn start() {
    console_error_panic_hook::set_once();
}

/// The crate version.
#[wasm_bindgen]
pub fn version() -> String {
    env!("CARGO_PKG_VERSION").to_string()
}
