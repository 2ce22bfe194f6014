//! spheremosaic: 360° spherical mosaics by global dense correlation (Coorg & Teller).
//!
//! Every photo's orientation is a unit quaternion; all orientations (and the shared focal length,
//! lens and principal point) are refined together by Levenberg–Marquardt on the sum, over all
//! adjacent pairs and both directions, of squared differences of band-pass-filtered luminance.
//!
//! The crate is a pure-Rust core that builds natively and for `wasm32-unknown-unknown`, in layers
//! whose imports point one way (each uses only those above it):
//!
//! | layer | what |
//! |---|---|
//! | [`geometry`] | rotations, cameras and lenses, and the conventions every layer follows |
//! | [`imaging`] | f32 planes, filters, pyramids of band-passed luminance |
//! | [`graph`] | capture grids, which photos overlap, cycles and loop closure |
//! | [`cameras`] | the typed camera model of a capture and the report of its alignment |
//! | [`photometric`] | exposure gains and vignetting from the overlaps |
//! | [`correlation`] | one pair's residuals and derivatives (the kernel), the LM normal equations |
//! | [`init`] | starting cameras: the coarse pairwise search, the local baseline |
//! | [`align`] | the coarse-to-fine schedule of the global alignment |
//! | [`output`] | projections, feather and multi-band blending, tiled renders, cube maps, quality |
//! | [`formats`] | cameras.json, Hugin `.pto`, GPano XMP |
//! | [`pipeline`] | what both front ends run: grid → cameras, alignment with its report, render plan, file codecs |
//! | [`synth`] | synthetic scenes and capture sets with exact truth (tests, benchmarks, the sample) |
//!
//! The front ends sit outside the core: the native CLI in `src/cli/`, the wasm bindings in
//! [`wasm`] (wasm32 only). [`error`] holds the one error type.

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

pub use align::{AlignOptions, Aligner, IntrinsicsMode, Progress};
pub use cameras::{AlignReport, CameraEntry, CameraSet, Method, Placement};
pub use error::{Error, Result};
pub use geometry::{Intrinsics, Quat, RadialTerms};
pub use graph::Grid;
pub use imaging::{Plane, RgbaImage};
pub use output::{Blend, Projection, RenderOptions};
pub use pipeline::{Alignment, RenderSettings};
