//! Image planes: f32 luminance planes, RGBA8 images, and the interleaved value+gradient plane the
//! correlation samples.
//!
//! Pixel `(u, v)` is the centre of column u, row v (see [`crate::geometry::camera`]); bilinear sampling is
//! valid for `0 ≤ u ≤ W−1`, `0 ≤ v ≤ H−1`.

use crate::error::{Error, Result};

/// A single-channel f32 image, row-major.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Plane {
    pub width: usize,
    pub height: usize,
    pub data: Vec<f32>,
}

impl Plane {
    /// A plane filled with `value`.
    pub fn new(width: usize, height: usize, value: f32) -> Self {
        Self {
            width,
            height,
            data: vec![value; width * height],
        }
    }

    /// Makes this a `width × height` plane, keeping the buffer (values unspecified): for planes a
    /// filter overwrites.
    pub fn resize(&mut self, width: usize, height: usize) {
        self.width = width;
        self.height = height;
        self.data.resize(width * height, 0.0);
    }

    /// A plane with `f(u, v)` at each pixel.
    pub fn from_fn(width: usize, height: usize, mut f: impl FnMut(usize, usize) -> f32) -> Self {
        let mut data = Vec::with_capacity(width * height);
        for v in 0..height {
            for u in 0..width {
                data.push(f(u, v));
            }
        }
        Self {
            width,
            height,
            data,
        }
    }

    /// Value at integer pixel `(u, v)`.
    ///
    /// # Panics
    /// When `(u, v)` is outside the plane.
    #[inline]
    pub fn get(&self, u: usize, v: usize) -> f32 {
        self.data[v * self.width + u]
    }

    /// Bilinear sample; `None` outside `[0, W−1] × [0, H−1]`.
    #[inline]
    pub fn bilinear(&self, x: f32, y: f32) -> Option<f32> {
        let (x0, y0, fx, fy) = cell(x, y, self.width, self.height)?;
        let i = y0 * self.width + x0;
        let d = &self.data;
        let top = d[i] + fx * (d[i + 1] - d[i]);
        let bot = d[i + self.width] + fx * (d[i + self.width + 1] - d[i + self.width]);
        Some(top + fy * (bot - top))
    }

    /// Mean and standard deviation of the values.
    pub fn mean_std(&self) -> (f64, f64) {
        let n = self.data.len().max(1) as f64;
        let mean = self.data.iter().map(|&v| v as f64).sum::<f64>() / n;
        let var = self
            .data
            .iter()
            .map(|&v| (v as f64 - mean).powi(2))
            .sum::<f64>()
            / n;
        (mean, var.sqrt())
    }
}

/// Integer cell and fractions for bilinear sampling, clamped so the 2×2 neighbourhood is inside.
#[inline]
fn cell(x: f32, y: f32, w: usize, h: usize) -> Option<(usize, usize, f32, f32)> {
    if !(x >= 0.0 && y >= 0.0 && x <= (w - 1) as f32 && y <= (h - 1) as f32) || w < 2 || h < 2 {
        return None;
    }
    let x0 = (x as usize).min(w - 2);
    let y0 = (y as usize).min(h - 2);
    Some((x0, y0, x - x0 as f32, y - y0 as f32))
}

/// An 8-bit RGBA image, row-major, 4 bytes per pixel (straight alpha).
#[derive(Clone, Debug, PartialEq)]
pub struct RgbaImage {
    pub width: usize,
    pub height: usize,
    pub data: Vec<u8>,
}

impl RgbaImage {
    /// Wraps an RGBA buffer, checking its length.
    pub fn from_raw(name: &str, width: usize, height: usize, data: Vec<u8>) -> Result<Self> {
        check_buffer(name, width, height, 4, data.len())?;
        Ok(Self {
            width,
            height,
            data,
        })
    }

    /// Builds from RGB bytes (alpha 255).
    pub fn from_rgb(name: &str, width: usize, height: usize, rgb: &[u8]) -> Result<Self> {
        check_buffer(name, width, height, 3, rgb.len())?;
        let mut data = Vec::with_capacity(width * height * 4);
        for p in rgb.chunks_exact(3) {
            data.extend_from_slice(&[p[0], p[1], p[2], 255]);
        }
        Ok(Self {
            width,
            height,
            data,
        })
    }

    /// Rec. 709 luminance in [0, 1].
    pub fn luminance(&self) -> Plane {
        let data = self
            .data
            .chunks_exact(4)
            .map(|p| (0.2126 * p[0] as f32 + 0.7152 * p[1] as f32 + 0.0722 * p[2] as f32) / 255.0)
            .collect();
        Plane {
            width: self.width,
            height: self.height,
            data,
        }
    }

    /// Bilinear RGBA sample (values 0–255); `None` outside the image.
    #[inline]
    pub fn bilinear(&self, x: f32, y: f32) -> Option<[f32; 4]> {
        let (x0, y0, fx, fy) = cell(x, y, self.width, self.height)?;
        let w = self.width;
        let px = |i: usize, c: usize| self.data[i * 4 + c] as f32;
        let i = y0 * w + x0;
        let mut out = [0.0; 4];
        for (c, o) in out.iter_mut().enumerate() {
            let top = px(i, c) + fx * (px(i + 1, c) - px(i, c));
            let bot = px(i + w, c) + fx * (px(i + w + 1, c) - px(i + w, c));
            *o = top + fy * (bot - top);
        }
        Some(out)
    }
}

fn check_buffer(
    name: &str,
    width: usize,
    height: usize,
    channels: usize,
    len: usize,
) -> Result<()> {
    if width < 8 || height < 8 {
        return Err(Error::BadImage {
            name: name.into(),
            reason: format!("{width}×{height} is too small; photos must be at least 8×8 pixels"),
        });
    }
    let want = width
        .checked_mul(height)
        .and_then(|n| n.checked_mul(channels));
    if want != Some(len) {
        return Err(Error::BadImage {
            name: name.into(),
            reason: match want {
                Some(w) => format!("pixel buffer has {len} bytes but {width}×{height}×{channels} = {w} were expected"),
                None => format!("{width}×{height} is too large"),
            },
        });
    }
    Ok(())
}

/// Value and image gradient interleaved per pixel (`[L, ∂L/∂u, ∂L/∂v, 0]`), so one bilinear sample
/// reads 4 contiguous texels of 16 bytes each.
#[derive(Clone, Debug)]
pub struct GradPlane {
    pub width: usize,
    pub height: usize,
    pub data: Vec<[f32; 4]>,
}

impl GradPlane {
    /// Interleaves a value plane with its gradient planes (all the same size).
    ///
    /// # Panics
    /// When the planes differ in size.
    pub fn new(value: &Plane, gx: &Plane, gy: &Plane) -> Self {
        assert!(value.data.len() == gx.data.len() && gx.data.len() == gy.data.len());
        let data = (0..value.data.len())
            .map(|i| [value.data[i], gx.data[i], gy.data[i], 0.0])
            .collect();
        Self {
            width: value.width,
            height: value.height,
            data,
        }
    }

    /// Bilinear `[L, ∂L/∂u, ∂L/∂v]`; `None` outside `[0, W−1] × [0, H−1]`.
    #[inline(always)]
    pub fn sample(&self, x: f32, y: f32) -> Option<[f32; 3]> {
        let (x0, y0, fx, fy) = cell(x, y, self.width, self.height)?;
        let i = y0 * self.width + x0;
        let (a, b) = (self.data[i], self.data[i + 1]);
        let (c, d) = (self.data[i + self.width], self.data[i + self.width + 1]);
        let w00 = (1.0 - fx) * (1.0 - fy);
        let w10 = fx * (1.0 - fy);
        let w01 = (1.0 - fx) * fy;
        let w11 = fx * fy;
        let mut out = [0.0; 3];
        for k in 0..3 {
            out[k] = w00 * a[k] + w10 * b[k] + w01 * c[k] + w11 * d[k];
        }
        Some(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bilinear_is_exact_on_linear_ramps_and_none_outside() {
        let p = Plane::from_fn(10, 8, |u, v| 2.0 * u as f32 + 3.0 * v as f32);
        assert!((p.bilinear(3.25, 4.5).unwrap() - (6.5 + 13.5)).abs() < 1e-5);
        assert!((p.bilinear(9.0, 7.0).unwrap() - 39.0).abs() < 1e-5);
        assert!(p.bilinear(-0.01, 1.0).is_none());
        assert!(p.bilinear(1.0, 7.01).is_none());
        assert!(p.bilinear(f32::NAN, 1.0).is_none());
    }

    #[test]
    fn bad_buffers_are_errors() {
        assert!(RgbaImage::from_raw("a", 10, 10, vec![0; 399]).is_err());
        assert!(RgbaImage::from_raw("a", 2, 2, vec![0; 16]).is_err());
        assert!(RgbaImage::from_rgb("a", 10, 10, &[0; 300]).is_ok());
    }
}
