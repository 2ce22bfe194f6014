//! Image planes and the filters the correlation works on: f32 planes and RGBA photos
//! ([`Plane`], [`RgbaImage`]), Gaussian and difference-of-Gaussians band-pass filters and Sobel
//! gradients, and the coarse-to-fine [`Pyramid`] of band-passed luminance interleaved with its
//! gradient ([`GradPlane`]). Pixel conventions: [`crate::geometry`].

pub mod circle;
pub(crate) mod filter;
pub(crate) mod image;
pub(crate) mod pyramid;

pub use filter::{band_pass, gaussian_blur, gradient_plane, sobel};
pub use image::{GradPlane, Plane, RgbaImage};
pub use pyramid::{auto_levels, build_all, BandPass, Pyramid};
