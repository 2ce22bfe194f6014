pub mod blend;
pub mod cubemap;
pub mod quality;
pub mod render;
