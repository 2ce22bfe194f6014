//! Geometry, and the conventions every other layer follows, stated once:
//!
//! - **Rotations** ([`rotation`]): unit quaternions `q = [w, x, y, z]`; `R(q)` maps a WORLD ray to
//!   the CAMERA ray, `ray_cam = R(q) ray_world`. World frame: x right, y down, z forward
//!   (longitude 0), i.e. the base photo's camera at yaw, pitch and roll 0.
//! - **Cameras** ([`Intrinsics`]): the camera looks along +z with x right and y down; pixel
//!   `(u, v)` is the centre of column u, row v; `ray_cam = K⁻¹ [u, v, 1]` with
//!   `K = [[f, 0, cx], [0, f, cy], [0, 0, 1]]`, the principal point at `((W−1)/2, (H−1)/2)` by
//!   default; radial distortion `x_d = x_u (1 + k1 r² + k2 r⁴)` on f-normalised coordinates.
//!   So pixel x of photo i maps into photo j by `x_j ~ K R_j R_iᵀ K⁻¹ x_i`.
//! - **Lenses** ([`lens`]): a fisheye maps the angle θ off the axis to the f-normalised radius
//!   `L(θ)` (rectilinear `tan θ`, the pinhole above), before k1/k2 act on it.
//! - [`linalg`]: the small dense solves the rest rests on.

pub(crate) mod camera;
pub mod lens;
pub(crate) mod linalg;
pub mod rotation;

pub use camera::ImageCircle;
pub use camera::{
    warp_intrinsics_jacobian, warp_point, warp_point_between, Intrinsics, RadialTerms, WarpPoint,
};
pub use lens::Lens;
pub use rotation::Quat;
