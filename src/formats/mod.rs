//! File formats at the edge of the core: `cameras.json` (the serialisation of
//! [`crate::cameras::CameraSet`]), Hugin `.pto` projects, and GPano XMP for 360° JPEGs.

mod cameras_json;
pub mod pto;
pub mod xmp;
