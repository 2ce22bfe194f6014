//! spheremosaic: 360° spherical mosaics by global dense correlation (Coorg & Teller).
//!
//! Every photo's orientation is a unit quaternion; all orientations (and the shared focal length and
//! principal point) are refined together by Levenberg–Marquardt on the sum, over all adjacent pairs
//! and both directions, of squared differences of band-pass-filtered luminance.
//!
//! The crate is a pure-Rust core that builds natively and for `wasm32-unknown-unknown`; the native CLI
//! lives in `src/main.rs` and the wasm bindings in [`wasm`] (wasm32 only).
//!
//! Module map: [`rotation`] and [`camera`] hold the geometry and its conventions, [`image`],
//! [`filter`] and [`pyramid`] the image planes, [`adjacency`] the pair graph and capture grids,
//! [`correlation`] one pair's residuals and derivatives, [`solver`] the block-sparse LM step,
//! [`align`] the coarse-to-fine schedule, [`render`] the mosaic, [`formats`] `cameras.json`,
//! [`synth`] synthetic scenes with exact truth, [`error`] the one error type.

// Index loops read best in the matrix code here.
#![allow(clippy::needless_range_loop)]

pub mod align;
pub mod cameras;
pub mod correlation;
pub mod error;
pub mod formats;
pub mod geometry;
pub mod graph;
pub mod imaging;
pub mod init;
pub mod output;
pub mod photometric;
pub mod pipeline;
pub mod synth;

#[cfg(target_arch = "wasm32")]
pub mod wasm;

pub use error::{Error, Result};
