//! Separable Gaussian blur, band-pass difference of Gaussians, Sobel gradients and 2× decimation.
//! Borders replicate the edge pixel.

use crate::image::Plane;

/// Normalised 1-D Gaussian kernel of radius `ceil(3σ)` (sums to 1).
pub fn gaussian_kernel(sigma: f32) -> Vec<f32> {
    let r = (3.0 * sigma).ceil().max(1.0) as i32;
    let mut k: Vec<f32> = (-r..=r)
        .map(|i| (-(i * i) as f32 / (2.0 * sigma * sigma)).exp())
        .collect();
    let s: f32 = k.iter().sum();
    k.iter_mut().for_each(|v| *v /= s);
    k
}

/// Separable Gaussian blur of standard deviation `sigma` pixels.
pub fn gaussian_blur(src: &Plane, sigma: f32) -> Plane {
    let mut out = Plane::new(src.width, src.height, 0.0);
    gaussian_blur_into(src, sigma, &mut out);
    out
}

/// [`gaussian_blur`] into a caller's plane of the same size.
///
/// # Panics
/// When `dst` differs in size from `src`.
pub fn gaussian_blur_into(src: &Plane, sigma: f32, dst: &mut Plane) {
    assert_eq!((src.width, src.height), (dst.width, dst.height));
    let k = gaussian_kernel(sigma);
    let r = (k.len() / 2) as isize;
    let (w, h) = (src.width as isize, src.height as isize);
    let mut tmp = vec![0.0f32; src.data.len()];
    for y in 0..h {
        let row = &src.data[(y * w) as usize..((y + 1) * w) as usize];
        for x in 0..w {
            let mut s = 0.0;
            for (i, kv) in k.iter().enumerate() {
                let xx = (x + i as isize - r).clamp(0, w - 1);
                s += kv * row[xx as usize];
            }
            tmp[(y * w + x) as usize] = s;
        }
    }
    for y in 0..h {
        let out = &mut dst.data[(y * w) as usize..((y + 1) * w) as usize];
        out.iter_mut().for_each(|v| *v = 0.0);
        for (i, kv) in k.iter().enumerate() {
            let yy = (y + i as isize - r).clamp(0, h - 1);
            let row = &tmp[(yy * w) as usize..((yy + 1) * w) as usize];
            for (o, s) in out.iter_mut().zip(row) {
                *o += kv * s;
            }
        }
    }
}

/// Band-pass: difference of Gaussians `G(σ_fine) − G(σ_coarse)`. Removes the mean and slow
/// shading (textureless regions give no spurious gradient) and pixel noise, while staying smooth
/// so the derivatives are meaningful. Its DC response is exactly zero.
pub fn band_pass(src: &Plane, sigma_fine: f32, sigma_coarse: f32) -> Plane {
    let mut out = gaussian_blur(src, sigma_fine);
    let coarse = gaussian_blur(src, sigma_coarse);
    out.data
        .iter_mut()
        .zip(&coarse.data)
        .for_each(|(a, b)| *a -= b);
    out
}

/// Sobel derivatives `(∂/∂u, ∂/∂v)` normalised by 1/8, so a unit ramp has gradient 1 (y down).
pub fn sobel(src: &Plane) -> (Plane, Plane) {
    let (w, h) = (src.width as isize, src.height as isize);
    let at = |x: isize, y: isize| src.data[(y.clamp(0, h - 1) * w + x.clamp(0, w - 1)) as usize];
    let mut gx = Plane::new(src.width, src.height, 0.0);
    let mut gy = Plane::new(src.width, src.height, 0.0);
    for y in 0..h {
        for x in 0..w {
            let (a, b, c) = (at(x - 1, y - 1), at(x, y - 1), at(x + 1, y - 1));
            let (d, f) = (at(x - 1, y), at(x + 1, y));
            let (g, hh, i) = (at(x - 1, y + 1), at(x, y + 1), at(x + 1, y + 1));
            let idx = (y * w + x) as usize;
            gx.data[idx] = ((c + 2.0 * f + i) - (a + 2.0 * d + g)) / 8.0;
            gy.data[idx] = ((g + 2.0 * hh + i) - (a + 2.0 * b + c)) / 8.0;
        }
    }
    (gx, gy)
}

/// Halves the resolution by averaging 2×2 blocks (pixel k of the result is centred at full-resolution
/// 2k + ½, which is what [`crate::camera::Intrinsics::at_level`] assumes). An odd last row/column is
/// dropped.
pub fn downsample2(src: &Plane) -> Plane {
    let (w, h) = (src.width / 2, src.height / 2);
    Plane::from_fn(w, h, |u, v| {
        let i = 2 * v * src.width + 2 * u;
        0.25 * (src.data[i]
            + src.data[i + 1]
            + src.data[i + src.width]
            + src.data[i + src.width + 1])
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn band_pass_has_zero_dc_response() {
        let flat = Plane::new(40, 30, 0.73);
        let bp = band_pass(&flat, 1.0, 3.0);
        assert!(bp.data.iter().all(|v| v.abs() < 1e-6));
        let k = gaussian_kernel(2.5);
        assert!((k.iter().sum::<f32>() - 1.0).abs() < 1e-6);
        // A linear ramp is also removed away from the borders (a DoG has zero first moment too).
        let ramp = Plane::from_fn(60, 60, |u, _| u as f32 * 0.01);
        let bp = band_pass(&ramp, 1.0, 3.0);
        assert!(bp.get(30, 30).abs() < 1e-5);
    }

    #[test]
    fn band_pass_keeps_mid_frequencies() {
        let p = Plane::from_fn(64, 64, |u, _| {
            (u as f32 * std::f32::consts::TAU / 8.0).sin()
        });
        let bp = band_pass(&p, 1.0, 3.0);
        let (_, sd) = bp.mean_std();
        assert!(sd > 0.2, "period-8 sine should pass, std {sd}");
    }

    #[test]
    fn sobel_is_a_per_pixel_derivative() {
        let p = Plane::from_fn(20, 20, |u, v| 0.5 * u as f32 - 2.0 * v as f32);
        let (gx, gy) = sobel(&p);
        assert!((gx.get(10, 10) - 0.5).abs() < 1e-6);
        assert!((gy.get(10, 10) + 2.0).abs() < 1e-6);
    }

    #[test]
    fn downsample_averages_blocks() {
        let p = Plane::from_fn(5, 4, |u, v| (u + 10 * v) as f32);
        let d = downsample2(&p);
        assert_eq!((d.width, d.height), (2, 2));
        assert!((d.get(0, 0) - 5.5).abs() < 1e-6);
    }
}
