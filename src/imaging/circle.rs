//! A circular fisheye's image circle: found from a photo's dark surround, and the surround
//! filled so that filtering makes no edge at the rim.
//!
//! **Finding it** ([`find_circle`]): the luminance is blurred (σ = 1 px) and thresholded a sixth
//! of the way from the darkest percentile to the 90th; where each row and column first and
//! last crosses the threshold from the frame's edge inwards is a boundary point (a row that is
//! lit at the frame's edge gives none: a circle cut by the frame). A circle is fitted to those
//! by RANSAC over point triples and a least-squares refit to the inliers (Kåsa's algebraic fit),
//! and kept only when it is checked: most points on it, spread round at least half of it, and
//! what lies outside it dark while a clear share of the frame does. [`find_set_circle`] takes the
//! median of the photos' circles (one lens lights every photo alike; a photo whose rim meets
//! dark ground fails its check alone).
//!
//! **Filling** ([`fill_outside`]): every pixel outside the texture disc takes the value at the
//! disc's edge on its radius (the band-pass filters' replicated border, round the circle), so a
//! filter near the rim sees the rim's own values continued, not a step to black.

use crate::geometry::camera::ImageCircle;
use crate::imaging::filter::gaussian_blur;
use crate::imaging::image::Plane;

/// The image circle of one photo's luminance `p` (values 0..1), `None` when the photo has no
/// clear dark surround with a circular edge (a full-frame photo).
pub fn find_circle(p: &Plane) -> Option<ImageCircle> {
    let (w, h) = (p.width, p.height);
    if w < 32 || h < 32 {
        return None;
    }
    let b = gaussian_blur(p, 1.0);
    let mut sorted: Vec<f32> = b.data.iter().step_by(7).copied().collect();
    sorted.sort_by(f32::total_cmp);
    // (The lit level from the brighter tail: a small circle leaves most of the frame dark.)
    let dark = sorted[sorted.len() / 100];
    let lit = sorted[sorted.len() * 9 / 10];
    if lit - dark < 0.05 {
        return None;
    }
    let t = dark + (lit - dark) / 6.0;
    let pts = boundary_points(&b, t);
    if pts.len() < 24 {
        return None;
    }
    let tol = 1.5f64.max(0.004 * w.min(h) as f64);
    let c = ransac_circle(&pts, tol)?;
    let c = refit(&pts, c, tol)?;
    checked(&b, t, &pts, c, tol).then_some(c)
}

/// The circle of a set of photos of one lens: the median centre (as an offset from each photo's
/// own centre) and radius of the photos where one was found, in the first photo's pixels;
/// `None` unless it was found in at least half of them.
pub fn find_set_circle(planes: &[Plane]) -> Option<ImageCircle> {
    let found: Vec<(f64, f64, f64)> = planes
        .iter()
        .filter_map(|p| {
            let c = find_circle(p)?;
            let (ox, oy) = ((p.width as f64 - 1.0) / 2.0, (p.height as f64 - 1.0) / 2.0);
            Some((c.cx - ox, c.cy - oy, c.radius))
        })
        .collect();
    if found.is_empty() || 2 * found.len() < planes.len() {
        return None;
    }
    // (The upper median: one of the photos' own circles.)
    let median = |f: fn(&(f64, f64, f64)) -> f64| {
        let mut v: Vec<f64> = found.iter().map(f).collect();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let p0 = &planes[0];
    Some(ImageCircle {
        cx: median(|c| c.0) + (p0.width as f64 - 1.0) / 2.0,
        cy: median(|c| c.1) + (p0.height as f64 - 1.0) / 2.0,
        radius: median(|c| c.2),
    })
}

/// Replaces every pixel of `p` outside `c`'s texture disc by the value at the disc's edge on
/// its radius (see the module doc). Filling a filled plane again changes nothing.
pub fn fill_outside(p: &mut Plane, c: &ImageCircle) {
    // Kept: within the texture radius r; read: at r − 1.5, whose bilinear neighbours (within a
    // cell's diagonal) are all kept, so a second fill reads what the first did.
    let r = c.texture_radius().max(1.5);
    let (w, h) = (p.width, p.height);
    if w < 2 || h < 2 {
        return;
    }
    let src = p.clone();
    for v in 0..h {
        for u in 0..w {
            let (du, dv) = (u as f64 - c.cx, v as f64 - c.cy);
            let d = du.hypot(dv);
            if d <= r {
                continue;
            }
            let (x, y) = (c.cx + du * (r - 1.5) / d, c.cy + dv * (r - 1.5) / d);
            let x = x.clamp(0.0, (w - 1) as f64) as f32;
            let y = y.clamp(0.0, (h - 1) as f64) as f32;
            if let Some(val) = src.bilinear(x, y) {
                p.data[v * w + u] = val;
            }
        }
    }
}

/// Where rows and columns, read from the frame's edge inwards, first cross `t` (sub-pixel, by
/// linear interpolation), when they start dark.
fn boundary_points(b: &Plane, t: f32) -> Vec<[f64; 2]> {
    let (w, h) = (b.width, b.height);
    let step = (w.max(h) / 400).max(1);
    let mut pts = Vec::new();
    let scan = |vals: &dyn Fn(usize) -> f32, n: usize, at: &mut dyn FnMut(f64)| {
        for fwd in [true, false] {
            let idx = |i: usize| if fwd { i } else { n - 1 - i };
            if vals(idx(0)) >= t || vals(idx(1)) >= t {
                continue;
            }
            if let Some(i) = (2..n).find(|&i| vals(idx(i)) >= t) {
                let (a, c) = (vals(idx(i - 1)), vals(idx(i)));
                let frac = ((t - a) / (c - a)).clamp(0.0, 1.0) as f64;
                let pos = (i - 1) as f64 + frac;
                at(if fwd { pos } else { (n - 1) as f64 - pos });
            }
        }
    };
    for y in (0..h).step_by(step) {
        let row = &b.data[y * w..(y + 1) * w];
        scan(&|i| row[i], w, &mut |x| pts.push([x, y as f64]));
    }
    for x in (0..w).step_by(step) {
        scan(&|i| b.data[i * w + x], h, &mut |y| pts.push([x as f64, y]));
    }
    pts
}

/// The circle through three points, `None` when they are (nearly) on a line.
fn circle3(a: [f64; 2], b: [f64; 2], c: [f64; 2]) -> Option<ImageCircle> {
    let (bx, by) = (b[0] - a[0], b[1] - a[1]);
    let (cx, cy) = (c[0] - a[0], c[1] - a[1]);
    let d = 2.0 * (bx * cy - by * cx);
    if d.abs() < 1e-9 {
        return None;
    }
    let (b2, c2) = (bx * bx + by * by, cx * cx + cy * cy);
    let ux = (cy * b2 - by * c2) / d;
    let uy = (bx * c2 - cx * b2) / d;
    Some(ImageCircle {
        cx: a[0] + ux,
        cy: a[1] + uy,
        radius: ux.hypot(uy),
    })
}

fn distance(c: &ImageCircle, p: [f64; 2]) -> f64 {
    ((p[0] - c.cx).hypot(p[1] - c.cy) - c.radius).abs()
}

/// The circle with most points within `tol` among triples drawn by a fixed-seed generator
/// (deterministic: the same photo gives the same circle).
fn ransac_circle(pts: &[[f64; 2]], tol: f64) -> Option<ImageCircle> {
    let n = pts.len();
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    let mut next = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state % n as u64) as usize
    };
    let mut best: Option<(usize, ImageCircle)> = None;
    for _ in 0..400 {
        let (i, j, k) = (next(), next(), next());
        if i == j || j == k || i == k {
            continue;
        }
        let Some(c) = circle3(pts[i], pts[j], pts[k]) else {
            continue;
        };
        if !(c.radius.is_finite() && c.radius > 8.0) {
            continue;
        }
        let inl = pts.iter().filter(|&&p| distance(&c, p) <= tol).count();
        if best.as_ref().is_none_or(|b| inl > b.0) {
            best = Some((inl, c));
        }
    }
    best.map(|b| b.1)
}

/// Kåsa's least-squares circle through the points within `tol` of `c`, three rounds.
fn refit(pts: &[[f64; 2]], mut c: ImageCircle, tol: f64) -> Option<ImageCircle> {
    for _ in 0..3 {
        // x² + y² + D x + E y + F = 0, linear least squares in (D, E, F).
        let mut a = [[0.0f64; 3]; 3];
        let mut rhs = [0.0f64; 3];
        let mut n = 0;
        for &p in pts.iter().filter(|&&p| distance(&c, p) <= tol) {
            let (x, y) = (p[0] - c.cx, p[1] - c.cy);
            let row = [x, y, 1.0];
            let z = -(x * x + y * y);
            for r in 0..3 {
                for s in 0..3 {
                    a[r][s] += row[r] * row[s];
                }
                rhs[r] += row[r] * z;
            }
            n += 1;
        }
        if n < 3 {
            return None;
        }
        let m = glam::DMat3::from_cols_array_2d(&a);
        if m.determinant().abs() < 1e-12 {
            return None;
        }
        let s = m.inverse() * glam::DVec3::from_array(rhs);
        let (ux, uy) = (-s.x / 2.0, -s.y / 2.0);
        let r2 = ux * ux + uy * uy - s.z;
        if r2.is_nan() || r2 <= 0.0 {
            return None;
        }
        c = ImageCircle {
            cx: c.cx + ux,
            cy: c.cy + uy,
            radius: r2.sqrt(),
        };
    }
    Some(c)
}

/// The checks of the module doc.
fn checked(b: &Plane, t: f32, pts: &[[f64; 2]], c: ImageCircle, tol: f64) -> bool {
    let (w, h) = (b.width as f64, b.height as f64);
    if !(c.radius >= 0.2 * w.min(h) && (0.0..w).contains(&c.cx) && (0.0..h).contains(&c.cy)) {
        return false;
    }
    let on: Vec<&[f64; 2]> = pts.iter().filter(|&&p| distance(&c, p) <= tol).collect();
    if on.len() < 24 || 3 * on.len() < 2 * pts.len() {
        return false;
    }
    let mut sectors = [false; 12];
    for p in &on {
        let a = (p[1] - c.cy).atan2(p[0] - c.cx);
        let k = ((a + std::f64::consts::PI) / std::f64::consts::TAU * 12.0) as usize;
        sectors[k.min(11)] = true;
    }
    if sectors.iter().filter(|&&s| s).count() < 6 {
        return false;
    }
    let (mut outside, mut outside_dark, mut inside, mut inside_lit) = (0usize, 0usize, 0, 0);
    for (i, &v) in b.data.iter().enumerate().step_by(3) {
        let (u, y) = ((i % b.width) as f64, (i / b.width) as f64);
        let d = (u - c.cx).hypot(y - c.cy);
        if d > c.radius + 3.0 {
            outside += 1;
            outside_dark += usize::from(v < t);
        } else if d < c.radius - 3.0 {
            inside += 1;
            inside_lit += usize::from(v >= t);
        }
    }
    let total = (b.data.len() / 3).max(1);
    outside * 50 >= total && outside_dark * 100 >= outside * 97 && inside_lit * 10 >= inside * 6
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A textured disc of radius `r` about `(cx, cy)` on black, the rim anti-aliased over a pixel
    /// (as `synth.py --circle` renders it).
    fn disc(w: usize, h: usize, cx: f64, cy: f64, r: f64) -> Plane {
        let mut p = Plane::new(w, h, 0.0);
        for v in 0..h {
            for u in 0..w {
                let d = (u as f64 - cx).hypot(v as f64 - cy);
                let cover = (r + 0.5 - d).clamp(0.0, 1.0);
                let tex = 0.5 + 0.3 * ((u as f64 * 0.21).sin() * (v as f64 * 0.13).cos());
                p.data[v * w + u] = (cover * tex) as f32;
            }
        }
        p
    }

    #[test]
    fn finds_a_circle_inside_the_frame_and_one_cut_by_it() {
        for (w, h, cx, cy, r) in [
            (300usize, 200usize, 151.3, 98.2, 93.0),
            (300, 200, 149.5, 99.5, 125.0), // cut at the top and bottom
            (240, 240, 119.5, 121.0, 116.0),
        ] {
            let c = find_circle(&disc(w, h, cx, cy, r)).expect("a circle");
            assert!(
                (c.cx - cx).abs() < 0.5 && (c.cy - cy).abs() < 0.5 && (c.radius - r).abs() < 1.5,
                "{c:?} vs ({cx}, {cy}, {r})"
            );
        }
    }

    #[test]
    fn no_circle_in_a_full_frame_photo_or_a_dark_corner() {
        let mut p = disc(300, 200, 150.0, 100.0, 1000.0);
        assert_eq!(find_circle(&p), None);
        // A dark blob in one corner is no image circle.
        for v in 0..60 {
            for u in 0..60 {
                p.data[v * 300 + u] = 0.0;
            }
        }
        assert_eq!(find_circle(&p), None);
    }

    #[test]
    fn fill_continues_the_rim_and_is_idempotent() {
        let c = ImageCircle {
            cx: 100.0,
            cy: 80.0,
            radius: 70.0,
        };
        let mut p = disc(200, 160, c.cx, c.cy, c.radius);
        fill_outside(&mut p, &c);
        // No step at the rim: outside values are the texture disc's edge values.
        let r = c.texture_radius();
        for k in 0..16 {
            let a = k as f64 * std::f64::consts::TAU / 16.0;
            let edge = p
                .bilinear(
                    (c.cx + (r - 0.5) * a.cos()) as f32,
                    (c.cy + (r - 0.5) * a.sin()) as f32,
                )
                .unwrap();
            let out = p
                .bilinear(
                    (c.cx + (r + 10.0) * a.cos()) as f32,
                    (c.cy + (r + 10.0) * a.sin()) as f32,
                )
                .unwrap();
            assert!((edge - out).abs() < 0.05, "angle {a}: {edge} vs {out}");
        }
        let once = p.clone();
        fill_outside(&mut p, &c);
        assert!(p.data == once.data, "a second fill changed the plane");
    }
}
