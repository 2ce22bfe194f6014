//! The mosaic: output projections ([`Projection`], frame in [`projection`]'s doc), the per-pixel
//! warp every blend shares, feather and multi-band blending, bounded-memory tiled renders, cube
//! maps and horizon levelling, and the quality figures of a camera set (overlap residual, seam
//! visibility, where the photos disagree).

pub(crate) mod blend;
pub(crate) mod covered;
pub(crate) mod cubemap;
pub(crate) mod disagreement;
pub(crate) mod feather;
pub(crate) mod maxflow;
pub(crate) mod multiband;
pub mod projection;
pub(crate) mod quality;
pub(crate) mod seams;
pub(crate) mod tiled;
pub(crate) mod warp;

pub use blend::{render_blended, render_with_seams, seam_labels_with, Blend};
pub use covered::{COVERED_BYTES_PER_PIXEL, COVERED_MAX_PIXELS};
pub use cubemap::{
    equirect_to_cubemap, estimate_up, face_direction, level_horizon, rotate_output, rotate_world,
    FACE_NAMES,
};
pub use disagreement::{disagreement_map, Disagreement};
pub use feather::{render, render_into, render_region};
pub use multiband::seam_labels;
pub use projection::{output_size, Projection, RenderOptions};
pub use quality::{overlap_residual, seam_visibility, OverlapResidual, SeamVisibility};
pub use seams::{seam_lines, Seams};
pub use tiled::{
    covered_cost, render_multiband_covered, render_multiband_tiled, render_tiled,
    render_tiled_covered, render_tiled_rgb, CoveredCost, RgbMosaic, FEATHER_BAND_ROWS, TILE_PIXELS,
};
