pub mod filter;
pub mod image;
pub mod pyramid;
