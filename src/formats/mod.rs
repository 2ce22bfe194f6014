pub mod pto;
pub mod xmp;
