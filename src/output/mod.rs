pub mod blend;
pub mod cubemap;
pub mod feather;
pub mod multiband;
pub mod projection;
pub mod quality;
pub mod tiled;
pub mod warp;
