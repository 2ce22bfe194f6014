pub mod camera;
pub mod linalg;
pub mod rotation;
