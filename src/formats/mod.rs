pub mod cameras_json;
pub mod pto;
pub mod xmp;
