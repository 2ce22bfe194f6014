//! Corner detection: FAST-9 candidates, Harris scores, non-maximum suppression, an even spread
//! over the photo, sub-pixel positions and the intensity-centroid orientation.
//!
//! Why these choices: FAST is the cheapest corner test there is (most pixels are rejected by four
//! comparisons), which keeps 28 photos of 640×480 in tens of milliseconds; the Harris response is
//! a better ranking than FAST's own score (it is what ORB does too). The even spread (a quota per
//! cell of a grid) matters more than raw strength for panoramas: overlaps are at the photo's edges,
//! and a weakly textured part (sky, water) still gets its best few corners instead of none. The
//! orientation steers the descriptor, since photos of different rows, or a zenith shot, see each
//! other rolled by any angle.

use super::plane::Plane;

/// One corner in working-plane pixels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Corner {
    pub x: f32,
    pub y: f32,
    /// Harris response (for ranking).
    pub score: f32,
    /// Orientation (radians) of the intensity centroid of the patch around it.
    pub angle: f32,
}

/// Detector settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DetectOptions {
    /// Largest number of corners kept.
    pub max_corners: usize,
    /// How many of them (first in the list) form the screening set, itself spread evenly.
    pub screen_corners: usize,
    /// FAST threshold, in units of the plane's standard deviation (planes are normalised).
    pub threshold: f32,
    /// Lowest FAST threshold in luminance (0..1) units: below it, corners are sensor noise (a
    /// plain sky normalised to unit deviation would otherwise fill its quota with noise that
    /// matches other skies by chance).
    pub min_contrast: f32,
    /// Pixels at the border where no corner is kept (the descriptor's patch must fit).
    pub margin: usize,
}

impl Default for DetectOptions {
    fn default() -> Self {
        Self {
            max_corners: 1000,
            screen_corners: 300,
            threshold: 0.4,
            min_contrast: 0.015,
            margin: 20,
        }
    }
}

/// The 16 pixels of the radius-3 Bresenham circle, clockwise from the top.
const CIRCLE: [(isize, isize); 16] = [
    (0, -3),
    (1, -3),
    (2, -2),
    (3, -1),
    (3, 0),
    (3, 1),
    (2, 2),
    (1, 3),
    (0, 3),
    (-1, 3),
    (-2, 2),
    (-3, 1),
    (-3, 0),
    (-3, -1),
    (-2, -2),
    (-1, -3),
];

/// Whether a 16-bit circular mask has 9 contiguous set bits.
#[inline]
fn has_arc9(m: u32) -> bool {
    let d = m | (m << 16);
    let mut a = d;
    for k in 1..9 {
        a &= d >> k;
    }
    a != 0
}

/// FAST-9 candidates at threshold `t` inside the margin.
fn fast9(p: &Plane, t: f32, margin: usize) -> Vec<(usize, usize)> {
    let w = p.width as isize;
    let offs: Vec<isize> = CIRCLE.iter().map(|&(dx, dy)| dy * w + dx).collect();
    let d = &p.data;
    let mut out = Vec::new();
    let m = margin.max(3);
    if p.width <= 2 * m || p.height <= 2 * m {
        return out;
    }
    for y in m..p.height - m {
        for x in m..p.width - m {
            let i = (y * p.width + x) as isize;
            let c = d[i as usize];
            let hi = c + t;
            let lo = c - t;
            // Compass points: an arc of 9 covers at least two of them.
            let at = |k: usize| d[(i + offs[k]) as usize];
            let (a0, a4, a8, a12) = (at(0), at(4), at(8), at(12));
            let nb = (a0 > hi) as u8 + (a4 > hi) as u8 + (a8 > hi) as u8 + (a12 > hi) as u8;
            let nd = (a0 < lo) as u8 + (a4 < lo) as u8 + (a8 < lo) as u8 + (a12 < lo) as u8;
            if nb < 2 && nd < 2 {
                continue;
            }
            let mut mb = 0u32;
            let mut md = 0u32;
            for (k, &o) in offs.iter().enumerate() {
                let v = d[(i + o) as usize];
                mb |= ((v > hi) as u32) << k;
                md |= ((v < lo) as u32) << k;
            }
            if has_arc9(mb) || has_arc9(md) {
                out.push((x, y));
            }
        }
    }
    out
}

/// Harris response `det − 0.04 tr²` of the structure tensor over a 7×7 window at (x, y), from
/// central differences (the window must be inside the plane, which the margin ensures).
fn harris(p: &Plane, x: usize, y: usize) -> f32 {
    let w = p.width;
    let d = &p.data;
    let (mut sxx, mut syy, mut sxy) = (0.0f32, 0.0f32, 0.0f32);
    for yy in y - 3..=y + 3 {
        let r = yy * w;
        for xx in x - 3..=x + 3 {
            let gx = d[r + xx + 1] - d[r + xx - 1];
            let gy = d[r + w + xx] - d[r - w + xx];
            sxx += gx * gx;
            syy += gy * gy;
            sxy += gx * gy;
        }
    }
    sxx * syy - sxy * sxy - 0.04 * (sxx + syy) * (sxx + syy)
}

/// Intensity-centroid orientation over a disc of radius 15 (ORB's measure).
fn orientation(p: &Plane, x: usize, y: usize) -> f32 {
    const R: isize = 15;
    let w = p.width as isize;
    let (mut m10, mut m01) = (0.0f32, 0.0f32);
    for dy in -R..=R {
        let span = ((R * R - dy * dy) as f32).sqrt() as isize;
        let row = (y as isize + dy) * w + x as isize;
        for dx in -span..=span {
            let v = p.data[(row + dx) as usize];
            m10 += dx as f32 * v;
            m01 += dy as f32 * v;
        }
    }
    m01.atan2(m10)
}

/// Detects up to `opt.max_corners` corners spread over `p` (a normalised plane): FAST candidates
/// (the threshold is lowered until there are enough), Harris-ranked, 3×3 non-maxima removed, then
/// a quota per cell of an 8×6 grid first and the strongest of the rest after. `smooth` is the
/// blurred plane the orientation is measured on. Also returns how many of the corners, first in
/// the list, are the screening set.
pub fn detect(
    p: &Plane,
    smooth: &Plane,
    opt: &DetectOptions,
    luma_sd: f64,
) -> (Vec<Corner>, usize) {
    let floor = (opt.min_contrast as f64 / luma_sd.max(1e-9)) as f32;
    // Lower the threshold until there are three candidates per corner wanted (a photo of sky
    // and a photo of forest differ by 10× in corners at one threshold).
    let mut t = opt.threshold.max(floor);
    let mut cand = fast9(p, t, opt.margin);
    for _ in 0..4 {
        if cand.len() >= 3 * opt.max_corners || t <= floor {
            break;
        }
        t = (t * 0.55).max(floor);
        cand = fast9(p, t, opt.margin);
    }
    if cand.is_empty() {
        return (Vec::new(), 0);
    }
    // Harris scores on a sparse map for the 3×3 non-maximum test.
    let w = p.width;
    let mut score = vec![f32::NEG_INFINITY; p.data.len()];
    for &(x, y) in &cand {
        score[y * w + x] = harris(p, x, y);
    }
    let mut kept: Vec<(usize, usize, f32)> = cand
        .iter()
        .filter_map(|&(x, y)| {
            let s = score[y * w + x];
            if s <= 0.0 {
                return None;
            }
            for dy in [-1isize, 0, 1] {
                for dx in [-1isize, 0, 1] {
                    if dx == 0 && dy == 0 {
                        continue;
                    }
                    let j = ((y as isize + dy) as usize) * w + (x as isize + dx) as usize;
                    // Ties broken by position so that exactly one of a plateau survives.
                    if score[j] > s || (score[j] == s && (dy < 0 || (dy == 0 && dx < 0))) {
                        return None;
                    }
                }
            }
            Some((x, y, s))
        })
        .collect();
    kept.sort_by(|a, b| b.2.total_cmp(&a.2));
    let mut chosen = spread(&kept, p.width, p.height, opt.max_corners);
    let mut n_screen = chosen.len();
    // The first `screen_corners` are themselves an even spread (the screening pass uses them).
    if opt.screen_corners < chosen.len() {
        let first = spread(&kept, p.width, p.height, opt.screen_corners);
        let key = |c: &(usize, usize, f32)| c.1 * p.width + c.0;
        let mut is_first = vec![false; p.data.len()];
        for c in &first {
            is_first[key(c)] = true;
        }
        chosen.sort_by_key(|c| !is_first[key(c)]);
        n_screen = chosen.iter().filter(|c| is_first[key(c)]).count();
    }
    let corners = chosen
        .into_iter()
        .map(|(x, y, s)| {
            let (ox, oy) = subpixel(p, x, y, s);
            Corner {
                x: x as f32 + ox,
                y: y as f32 + oy,
                score: s,
                angle: orientation(smooth, x, y),
            }
        })
        .collect();
    (corners, n_screen)
}

/// Keeps up to `max` of `sorted` (strongest first): half the budget as equal quotas of an 8×6
/// grid of cells, the rest by strength.
fn spread(
    sorted: &[(usize, usize, f32)],
    w: usize,
    h: usize,
    max: usize,
) -> Vec<(usize, usize, f32)> {
    const GX: usize = 8;
    const GY: usize = 6;
    let quota = (max / 2 / (GX * GY)).max(1);
    let mut count = [0usize; GX * GY];
    let mut taken = vec![false; sorted.len()];
    let mut out = Vec::with_capacity(max);
    for (k, &(x, y, s)) in sorted.iter().enumerate() {
        let c = (y * GY / h.max(1)).min(GY - 1) * GX + (x * GX / w.max(1)).min(GX - 1);
        if count[c] < quota && out.len() < max {
            count[c] += 1;
            taken[k] = true;
            out.push((x, y, s));
        }
    }
    for (k, &c) in sorted.iter().enumerate() {
        if out.len() >= max {
            break;
        }
        if !taken[k] {
            out.push(c);
        }
    }
    out
}

/// Sub-pixel offset of a Harris maximum by a parabola through its neighbours on each axis.
fn subpixel(p: &Plane, x: usize, y: usize, s: f32) -> (f32, f32) {
    let fit = |a: f32, c: f32| {
        let den = a - 2.0 * s + c;
        if den < 0.0 {
            (0.5 * (a - c) / den).clamp(-0.5, 0.5)
        } else {
            0.0
        }
    };
    let ox = fit(harris(p, x - 1, y), harris(p, x + 1, y));
    let oy = fit(harris(p, x, y - 1), harris(p, x, y + 1));
    (ox, oy)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arc_test() {
        assert!(has_arc9(0b1_1111_1111));
        assert!(!has_arc9(0b1111_1111));
        // Wrapping arc: bits 12..15 and 0..4.
        assert!(has_arc9(0b1111_0000_0001_1111));
    }

    #[test]
    fn finds_the_corners_of_a_square() {
        let mut p = Plane::new(96, 96, 0.0);
        for y in 30..60 {
            for x in 30..60 {
                p.data[y * 96 + x] = 1.0;
            }
        }
        let s = p.clone();
        let (c, _) = detect(&p, &s, &DetectOptions::default(), 1.0);
        assert!(c.len() >= 4, "{c:?}");
        for (cx, cy) in [(30.0, 30.0), (59.0, 30.0), (30.0, 59.0), (59.0, 59.0)] {
            assert!(
                c.iter()
                    .any(|k| (k.x - cx).abs() < 2.5 && (k.y - cy).abs() < 2.5),
                "no corner near ({cx}, {cy}): {c:?}"
            );
        }
    }
}

#[cfg(all(test, feature = "codec"))]
mod bench {
    use super::*;

    #[test]
    #[ignore]
    fn fast_speed() {
        let Ok(path) = std::env::var("AUTO_BENCH_IMG") else {
            return;
        };
        let img = image::open(path).unwrap().to_luma32f();
        let mut p = Plane {
            width: img.width() as usize,
            height: img.height() as usize,
            data: img.into_raw(),
        };
        crate::init::auto::plane::normalise(&mut p);
        for t in [0.6f32, 0.4, 0.25, 0.12] {
            let c = std::time::Instant::now();
            let v = fast9(&p, t, 20);
            let s1 = c.elapsed().as_secs_f64();
            let c = std::time::Instant::now();
            let mut acc = 0.0;
            for &(x, y) in &v {
                acc += harris(&p, x, y);
            }
            let s2 = c.elapsed().as_secs_f64();
            eprintln!(
                "t {t}: {} candidates, fast {:.1} ms, harris {:.1} ms {acc}",
                v.len(),
                s1 * 1e3,
                s2 * 1e3
            );
        }
    }
}
