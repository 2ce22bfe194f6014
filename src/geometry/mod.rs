pub mod camera;
pub mod rotation;
