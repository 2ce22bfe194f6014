//! Separable Gaussian blur, band-pass difference of Gaussians, Sobel gradients and 2× decimation.
//! Borders replicate the edge pixel.

use crate::imaging::image::{GradPlane, Plane};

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
    gaussian_blur_with(src, sigma, &mut Vec::new(), dst);
}

/// [`gaussian_blur_into`] with a caller's scratch buffer for the horizontal pass (resized as
/// needed), so a pyramid's filters allocate nothing per level.
///
/// # Panics
/// When `dst` differs in size from `src`.
pub fn gaussian_blur_with(src: &Plane, sigma: f32, tmp: &mut Vec<f32>, dst: &mut Plane) {
    assert_eq!((src.width, src.height), (dst.width, dst.height));
    let k = gaussian_kernel(sigma);
    let r = k.len() / 2;
    let (w, h) = (src.width, src.height);
    if w == 0 || h == 0 {
        return;
    }
    // Horizontal pass over a row padded with its replicated edge pixels, one tap pair at a time over
    // the whole row (contiguous slices, so it vectorises). The kernel is symmetric: taps i and
    // 2r − i share one multiplication.
    tmp.clear();
    tmp.resize(src.data.len(), 0.0);
    let mut pad = vec![0.0f32; w + 2 * r];
    for (row, out) in src.data.chunks_exact(w).zip(tmp.chunks_exact_mut(w)) {
        pad[..r].fill(row[0]);
        pad[r..r + w].copy_from_slice(row);
        pad[r + w..].fill(row[w - 1]);
        for (o, s) in out.iter_mut().zip(&pad[r..r + w]) {
            *o = k[r] * s;
        }
        for (i, &kv) in k[..r].iter().enumerate() {
            add_pair(out, kv, &pad[i..i + w], &pad[2 * r - i..2 * r - i + w]);
        }
    }
    let h = h as isize;
    for y in 0..h {
        let out = &mut dst.data[(y as usize) * w..(y as usize + 1) * w];
        for (o, s) in out.iter_mut().zip(&tmp[y as usize * w..]) {
            *o = k[r] * s;
        }
        for (i, kv) in k[..r].iter().enumerate() {
            let d = (r - i) as isize;
            let ya = (y - d).clamp(0, h - 1) as usize;
            let yb = (y + d).clamp(0, h - 1) as usize;
            add_pair(
                out,
                *kv,
                &tmp[ya * w..(ya + 1) * w],
                &tmp[yb * w..(yb + 1) * w],
            );
        }
    }
}

/// `out += k (a + b)`, elementwise over equal lengths (indexed: a zip of three slices did not
/// vectorise and was slower than two separate taps).
#[inline(always)]
#[allow(clippy::needless_range_loop)]
fn add_pair(out: &mut [f32], k: f32, a: &[f32], b: &[f32]) {
    let n = out.len();
    let (a, b) = (&a[..n], &b[..n]);
    for x in 0..n {
        out[x] += k * (a[x] + b[x]);
    }
}

/// Band-pass: difference of Gaussians `G(σ_fine) − G(σ_coarse)`. Removes the mean and slow
/// shading (textureless regions give no spurious gradient) and pixel noise, while staying smooth
/// so the derivatives are meaningful. Its DC response is exactly zero.
pub fn band_pass(src: &Plane, sigma_fine: f32, sigma_coarse: f32) -> Plane {
    let mut out = Plane::new(src.width, src.height, 0.0);
    band_pass_with(
        src,
        sigma_fine,
        sigma_coarse,
        &mut BandPassScratch::default(),
        &mut out,
    );
    out
}

/// Buffers [`band_pass_with`] reuses from call to call.
#[derive(Default)]
pub struct BandPassScratch {
    pub(crate) tmp: Vec<f32>,
    coarse: Plane,
}

/// [`band_pass`] into a caller's plane of the same size, with reusable buffers.
///
/// # Panics
/// When `dst` differs in size from `src`.
pub fn band_pass_with(
    src: &Plane,
    sigma_fine: f32,
    sigma_coarse: f32,
    scratch: &mut BandPassScratch,
    dst: &mut Plane,
) {
    let BandPassScratch { tmp, coarse } = scratch;
    coarse.resize(src.width, src.height);
    gaussian_blur_with(src, sigma_fine, tmp, dst);
    gaussian_blur_with(src, sigma_coarse, tmp, coarse);
    dst.data
        .iter_mut()
        .zip(&coarse.data)
        .for_each(|(a, b)| *a -= b);
}

/// Sobel derivatives `(∂/∂u, ∂/∂v)` normalised by 1/8, so a unit ramp has gradient 1 (y down).
pub fn sobel(src: &Plane) -> (Plane, Plane) {
    let (w, h) = (src.width, src.height);
    let mut gx = Plane::new(w, h, 0.0);
    let mut gy = Plane::new(w, h, 0.0);
    if w == 0 || h == 0 {
        return (gx, gy);
    }
    let d = &src.data;
    for y in 0..h {
        // Rows above and below, replicated at the top and bottom edges.
        let (ra, rb, rc) = (y.saturating_sub(1) * w, y * w, (y + 1).min(h - 1) * w);
        let (up, mid, dn) = (&d[ra..ra + w], &d[rb..rb + w], &d[rc..rc + w]);
        let (ox, oy) = (&mut gx.data[rb..rb + w], &mut gy.data[rb..rb + w]);
        let mut one = |x0: usize, x: usize, x1: usize| {
            let (a, b, c) = (up[x0], up[x], up[x1]);
            let (dd, f) = (mid[x0], mid[x1]);
            let (g, hh, i) = (dn[x0], dn[x], dn[x1]);
            ox[x] = ((c + 2.0 * f + i) - (a + 2.0 * dd + g)) / 8.0;
            oy[x] = ((g + 2.0 * hh + i) - (a + 2.0 * b + c)) / 8.0;
        };
        one(0, 0, 1.min(w - 1));
        for x in 1..w.saturating_sub(1) {
            one(x - 1, x, x + 1);
        }
        if w > 1 {
            one(w - 2, w - 1, w - 1);
        }
    }
    (gx, gy)
}

/// `src` with its [`sobel`] derivatives, interleaved: equal to
/// `GradPlane::new(src, &gx, &gy)` for `(gx, gy) = sobel(src)`, without the two gradient planes.
pub fn gradient_plane(src: &Plane) -> GradPlane {
    let (w, h) = (src.width, src.height);
    // Filled by pushes, not zeroed first: a zeroed buffer of this size is fresh memory whose
    // page faults cost more than the filter.
    let mut data = Vec::with_capacity(w * h);
    let d = &src.data;
    for y in (0..h).filter(|_| w > 0) {
        let (ra, rb, rc) = (y.saturating_sub(1) * w, y * w, (y + 1).min(h - 1) * w);
        let (up, mid, dn) = (&d[ra..ra + w], &d[rb..rb + w], &d[rc..rc + w]);
        // Same expression and order as `sobel`, so the results are bit-identical.
        let g = |x0: usize, x: usize, x1: usize| {
            let (a, b, c) = (up[x0], up[x], up[x1]);
            let (dd, f) = (mid[x0], mid[x1]);
            let (g, hh, i) = (dn[x0], dn[x], dn[x1]);
            [
                mid[x],
                ((c + 2.0 * f + i) - (a + 2.0 * dd + g)) / 8.0,
                ((g + 2.0 * hh + i) - (a + 2.0 * b + c)) / 8.0,
                0.0,
            ]
        };
        data.push(g(0, 0, 1.min(w - 1)));
        // Interior: three-wide windows of the rows, no index clamps.
        let inner = up.windows(3).zip(mid.windows(3)).zip(dn.windows(3));
        data.extend(inner.map(|((u, m), n)| {
            [
                m[1],
                ((u[2] + 2.0 * m[2] + n[2]) - (u[0] + 2.0 * m[0] + n[0])) / 8.0,
                ((n[0] + 2.0 * n[1] + n[2]) - (u[0] + 2.0 * u[1] + u[2])) / 8.0,
                0.0,
            ]
        }));
        if w > 1 {
            data.push(g(w - 2, w - 1, w - 1));
        }
    }
    GradPlane {
        width: w,
        height: h,
        data,
    }
}

/// Halves the resolution by averaging 2×2 blocks (pixel k of the result is centred at full-resolution
/// 2k + ½, which is what [`crate::geometry::camera::Intrinsics::at_level`] assumes). An odd last row/column is
/// dropped.
pub fn downsample2(src: &Plane) -> Plane {
    let (w, h) = (src.width / 2, src.height / 2);
    let mut data = Vec::with_capacity(w * h);
    for v in 0..h {
        let top = &src.data[2 * v * src.width..][..2 * w];
        let bot = &src.data[(2 * v + 1) * src.width..][..2 * w];
        data.extend(
            top.chunks_exact(2)
                .zip(bot.chunks_exact(2))
                .map(|(t, b)| 0.25 * (t[0] + t[1] + b[0] + b[1])),
        );
    }
    Plane {
        width: w,
        height: h,
        data,
    }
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

    /// The straightforward clamped-index versions of the filters.
    fn blur_reference(src: &Plane, sigma: f32) -> Plane {
        let k = gaussian_kernel(sigma);
        let r = (k.len() / 2) as isize;
        let (w, h) = (src.width as isize, src.height as isize);
        let at =
            |x: isize, y: isize| src.data[(y.clamp(0, h - 1) * w + x.clamp(0, w - 1)) as usize];
        let tmp = Plane::from_fn(src.width, src.height, |x, y| {
            let mut s = 0.0;
            for (i, kv) in k.iter().enumerate() {
                s += kv * at(x as isize + i as isize - r, y as isize);
            }
            s
        });
        let at = |x: isize, y: isize| tmp.data[(y.clamp(0, h - 1) * w + x) as usize];
        Plane::from_fn(src.width, src.height, |x, y| {
            let mut s = 0.0;
            for (i, kv) in k.iter().enumerate() {
                s += kv * at(x as isize, y as isize + i as isize - r);
            }
            s
        })
    }

    fn sobel_reference(src: &Plane) -> (Plane, Plane) {
        let (w, h) = (src.width as isize, src.height as isize);
        let at =
            |x: isize, y: isize| src.data[(y.clamp(0, h - 1) * w + x.clamp(0, w - 1)) as usize];
        let g = |x: usize, y: usize| {
            let (x, y) = (x as isize, y as isize);
            let (a, b, c) = (at(x - 1, y - 1), at(x, y - 1), at(x + 1, y - 1));
            let (d, f) = (at(x - 1, y), at(x + 1, y));
            let (g, hh, i) = (at(x - 1, y + 1), at(x, y + 1), at(x + 1, y + 1));
            (
                ((c + 2.0 * f + i) - (a + 2.0 * d + g)) / 8.0,
                ((g + 2.0 * hh + i) - (a + 2.0 * b + c)) / 8.0,
            )
        };
        (
            Plane::from_fn(src.width, src.height, |x, y| g(x, y).0),
            Plane::from_fn(src.width, src.height, |x, y| g(x, y).1),
        )
    }

    /// Equal up to f32 rounding (the fast blur pairs symmetric taps: another summation order).
    fn assert_close(a: &Plane, b: &Plane) {
        assert_eq!((a.width, a.height), (b.width, b.height));
        let scale = b.data.iter().fold(1e-3f32, |m, v| m.max(v.abs()));
        for (x, y) in a.data.iter().zip(&b.data) {
            assert!((x - y).abs() <= 2e-6 * scale, "{x} vs {y}");
        }
    }

    #[test]
    fn fast_filters_equal_the_straightforward_ones() {
        let mut scratch = BandPassScratch::default();
        for (w, h) in [(37, 23), (1, 5), (6, 1), (2, 2), (64, 48), (0, 3), (3, 0)] {
            let p = Plane::from_fn(w, h, |u, v| {
                ((u * 7 + v * 13) % 17) as f32 * 0.1 + u as f32 * 0.01
            });
            for sigma in [0.5, 1.0, 4.0] {
                // Wider than the image too (radius 12 on a 6-pixel row).
                assert_close(&gaussian_blur(&p, sigma), &blur_reference(&p, sigma));
            }
            let ((gx, gy), (rx, ry)) = (sobel(&p), sobel_reference(&p));
            assert_eq!(
                gradient_plane(&p).data,
                GradPlane::new(&p, &rx, &ry).data,
                "{w}×{h}"
            );
            assert_eq!((gx.data, gy.data), (rx.data, ry.data), "{w}×{h}");
            // The band-pass with buffers reused from the other sizes.
            let mut out = Plane::new(w, h, 0.0);
            for _ in 0..2 {
                band_pass_with(&p, 0.5, 4.0, &mut scratch, &mut out);
                let coarse = blur_reference(&p, 4.0);
                let mut want = blur_reference(&p, 0.5);
                want.data
                    .iter_mut()
                    .zip(&coarse.data)
                    .for_each(|(a, b)| *a -= b);
                assert_close(&out, &want);
            }
        }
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
