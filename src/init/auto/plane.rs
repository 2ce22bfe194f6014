//! Working planes: the reduced, normalised luminance copies the detector and descriptor run on.
//!
//! A photo of `W × H` becomes a plane of `w × h` with `w = round(s W)`, `h = round(s H)`; the two
//! axes keep their own exact factors `sx = w / W`, `sy = h / H`, so a working pixel `(u, v)` is the
//! full-resolution pixel `U = (u + ½)/sx − ½`, `V = (v + ½)/sy − ½` (pixel centres, as the crate's
//! camera convention). All geometry downstream is in full-resolution pixels, so the working scale
//! never enters the focal length.

pub use crate::imaging::Plane;

/// Box-filter resampling of `src` (`w × h`, row-major) to `nw × nh` (each output pixel averages
/// the input area it covers, with fractional weights at the edges: no aliasing when reducing a
/// 3888-pixel photo by 5×). Non-finite input values count as 0.
pub fn resample_area(src: &[f32], w: usize, h: usize, nw: usize, nh: usize) -> Plane {
    // Horizontal pass into nw × h, then vertical into nw × nh.
    let wx = weights(w, nw);
    let wy = weights(h, nh);
    let mut tmp = vec![0.0f32; nw * h];
    for y in 0..h {
        let row = &src[y * w..(y + 1) * w];
        let out = &mut tmp[y * nw..(y + 1) * nw];
        for (o, ws) in out.iter_mut().zip(&wx) {
            let mut acc = 0.0f32;
            for &(i, k) in ws {
                let v = row[i];
                acc += if v.is_finite() { v * k } else { 0.0 };
            }
            *o = acc;
        }
    }
    let mut data = vec![0.0f32; nw * nh];
    for (oy, ws) in wy.iter().enumerate() {
        let out = &mut data[oy * nw..(oy + 1) * nw];
        for &(iy, k) in ws {
            let row = &tmp[iy * nw..(iy + 1) * nw];
            for (o, v) in out.iter_mut().zip(row) {
                *o += v * k;
            }
        }
    }
    Plane {
        width: nw,
        height: nh,
        data,
    }
}

/// Per output index, the input indices and weights (summing to 1) of its footprint.
fn weights(n: usize, nn: usize) -> Vec<Vec<(usize, f32)>> {
    let scale = n as f64 / nn as f64;
    (0..nn)
        .map(|o| {
            let a = o as f64 * scale;
            let b = ((o + 1) as f64 * scale).min(n as f64);
            let mut v = Vec::new();
            let mut i = a.floor() as usize;
            while (i as f64) < b && i < n {
                let lo = a.max(i as f64);
                let hi = b.min(i as f64 + 1.0);
                if hi > lo {
                    v.push((i, ((hi - lo) / (b - a)) as f32));
                }
                i += 1;
            }
            if v.is_empty() {
                v.push((n.saturating_sub(1).min(a as usize), 1.0));
            }
            v
        })
        .collect()
}

/// Separable Gaussian blur with standard deviation `sigma` (clamped borders).
pub fn gaussian(p: &Plane, sigma: f32) -> Plane {
    let r = (3.0 * sigma).ceil().max(1.0) as isize;
    let mut k: Vec<f32> = (-r..=r)
        .map(|i| (-(i * i) as f32 / (2.0 * sigma * sigma)).exp())
        .collect();
    let s: f32 = k.iter().sum();
    k.iter_mut().for_each(|v| *v /= s);
    let (w, h) = (p.width as isize, p.height as isize);
    let mut tmp = vec![0.0f32; p.data.len()];
    let ru = r as usize;
    let mut padded = vec![0.0f32; p.width + 2 * ru];
    for y in 0..h as usize {
        // The row with clamped borders, so the interior loop has no branch.
        let row = &p.data[y * p.width..(y + 1) * p.width];
        padded[ru..ru + p.width].copy_from_slice(row);
        let (first, last) = (row[0], row[p.width - 1]);
        padded[..ru].iter_mut().for_each(|v| *v = first);
        padded[ru + p.width..].iter_mut().for_each(|v| *v = last);
        let out = &mut tmp[y * p.width..(y + 1) * p.width];
        for (x, o) in out.iter_mut().enumerate() {
            *o = padded[x..x + k.len()]
                .iter()
                .zip(&k)
                .map(|(a, b)| a * b)
                .sum();
        }
    }
    let mut out = vec![0.0f32; p.data.len()];
    for y in 0..h {
        let o = &mut out[(y * w) as usize..((y + 1) * w) as usize];
        for (i, kv) in k.iter().enumerate() {
            let yy = (y + i as isize - r).clamp(0, h - 1) as usize;
            let row = &tmp[yy * w as usize..(yy + 1) * w as usize];
            for (ov, v) in o.iter_mut().zip(row) {
                *ov += kv * v;
            }
        }
    }
    Plane {
        width: p.width,
        height: p.height,
        data: out,
    }
}

/// Scales the plane to zero mean and unit standard deviation (a photo's gain and exposure then
/// do not change the detector's thresholds); a flat plane stays flat at 0. Returns the standard
/// deviation it divided by.
pub fn normalise(p: &mut Plane) -> f64 {
    let n = p.data.len().max(1) as f64;
    let mean = p.data.iter().map(|&v| v as f64).sum::<f64>() / n;
    let var = p
        .data
        .iter()
        .map(|&v| (v as f64 - mean).powi(2))
        .sum::<f64>()
        / n;
    let sd = var.sqrt();
    let inv = if sd > 1e-9 { 1.0 / sd } else { 0.0 };
    for v in &mut p.data {
        *v = ((*v as f64 - mean) * inv) as f32;
    }
    sd
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn area_resampling_keeps_the_mean_and_a_ramp() {
        let (w, h) = (37, 23);
        let src: Vec<f32> = (0..w * h).map(|i| (i % w) as f32).collect();
        let p = resample_area(&src, w, h, 10, 6);
        let m: f32 = p.data.iter().sum::<f32>() / p.data.len() as f32;
        assert!((m - (w - 1) as f32 / 2.0).abs() < 1e-3, "{m}");
        // Pixel centre mapping: output u covers input [u·s, (u+1)·s), centre (u+½)·s − ½.
        let s = w as f32 / 10.0;
        for u in 0..10 {
            let want = (u as f32 + 0.5) * s - 0.5;
            // Box averages of a piecewise-constant ramp: within a few hundredths.
            assert!(
                (p.get(u, 3) - want).abs() < 0.06,
                "{} vs {want}",
                p.get(u, 3)
            );
        }
    }

    #[test]
    fn gaussian_keeps_a_constant() {
        let p = Plane::new(9, 7, 2.0);
        let g = gaussian(&p, 1.5);
        assert!(g.data.iter().all(|v| (v - 2.0).abs() < 1e-5));
    }
}
