//! The pipeline both front ends run (the native CLI in `src/cli/` and the wasm module in
//! `src/wasm/`), so they cannot drift apart: starting cameras from a capture grid, one set of
//! alignment options with one validation, the alignment run with its report (loop closure
//! included), plain-words notes on the result, the verdict on it ([`verdict`]), and the preparation of a render (exposure
//! compensation, levelling, output width). The front ends keep only argument handling, I/O and
//! printing. Photos are aligned on reduced working copies ([`WorkingSize`]). Natively (and in the Node build of the wasm module), [`codec`] reads and writes the
//! image files.

mod align;
mod circle;
mod render;
mod start;
pub mod verdict;
mod working;

#[cfg(any(
    all(feature = "codec", not(target_arch = "wasm32")),
    all(feature = "wasm-codec", target_arch = "wasm32")
))]
pub mod codec;

pub use align::{align, local_options, notes, with_loops, Alignment};
pub use circle::{choose_circle, fill_surrounds, fill_surrounds_with, CircleChoice};
pub use render::{
    check_render_width, check_renderable, covered_render_cost, native_width, plan_render,
    render_covered, render_covered_timed, seam_window, OutputWidth, RenderPlan, RenderSettings,
};
pub use start::{
    cameras_from_grid, cameras_from_photos, exif_hint, options_for_placed, plausible_exif_fov,
    FovHint, PhotoPlacer, PlaceStep,
};
pub use verdict::{verdict, with_verdict, Evidence};
pub use working::{
    to_photo_pixels, to_working, working_copy, WorkingPhoto, WorkingSize, DEFAULT_ALIGN_MAX_SIDE,
};
