//! Seam finding: which photo each mosaic pixel takes its detail from, for multi-band blending.
//!
//! [`Seams::Nearest`]: the photo whose centre is nearest (the largest feather weight), as before.
//! [`Seams::Optimal`]: seams routed where the photos agree and away from where they differ (a
//! moving thing, parallax), so nothing is cut in two, doubled or ghosted. A labelling `l(p)` of
//! the mosaic's pixels minimises
//!
//! `E(l) = Σ_p D_p(l_p) + Σ_{p~q, l_p ≠ l_q} V(p, q)`
//!
//! over 4-neighbours (columns wrap at ±180°). `V` is the seam's cost where it runs between `p` and
//! `q`: `1 + ‖X(p) − Y(p)‖ + ‖X(q) − Y(q)‖ + ½‖∇X − ∇Y‖` for the two photos `X`, `Y` it separates,
//! on the exposure-compensated colours (0–255) the render uses, so a seam costs little where the
//! photos agree and much across a mover; where only one photo covers a point the seam pays a fixed
//! [`BORDER`] (a seam on a photo's edge leaves no room to blend). `D` is a weak prior for the
//! nearest photo (`PRIOR · w_other / (w_self + w_other)` in feather weights), which only decides
//! where the photos agree everywhere. A pixel may only take a photo that covers it.
//!
//! Method (after OpenCV's GraphCutSeamFinder and Boykov–Veksler–Zabih α-β swaps): start from the
//! nearest labels on a working mosaic [`WORK_WIDTH`] wide whatever the output's width (photos
//! box-filtered to its scale), then for every pair of overlapping photos solve the binary choice
//! between them over the pixels either now holds and both cover, as a minimum cut
//! ([`crate::output::maxflow`]); [`SWEEPS`] sweeps over the pairs. The labels are then taken to the
//! full output and refined there: the same swap, at full resolution, on a band of `s + 1` pixels
//! each side of every seam (`s` output pixels per working pixel, rounded up), every other pixel
//! fixed. One working mosaic for all widths makes the seams of every size the same. Costs are integers (quantised ×[`Q`]) and the order of the
//! pairs is fixed, so the labels are the same natively and in wasm. Memory: the working planes
//! (16 bytes per working pixel per photo covering it) and the bands; nothing full-size besides the
//! label map the blend needs anyway.

use std::collections::HashMap;

use crate::cameras::CameraSet;
use crate::error::{Error, Result};
use crate::imaging::image::RgbaImage;
use crate::output::maxflow::Graph;
use crate::output::multiband::{longest_gap, nearest_labels, Cover, Win};
use crate::output::projection::output_size;
use crate::output::projection::RenderOptions;
use crate::output::warp::Warper;

/// Where multi-band blending switches from one photo's detail to another's.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Seams {
    /// Routed where the photos agree, around moving things (graph cut).
    #[default]
    Optimal,
    /// Each pixel from the photo whose centre is nearest.
    Nearest,
}

impl std::str::FromStr for Seams {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "optimal" => Ok(Self::Optimal),
            "nearest" => Ok(Self::Nearest),
            _ => Err(Error::BadOption(format!(
                "seams '{s}': use optimal or nearest"
            ))),
        }
    }
}

/// The seam lines of a `width × height` label map (as [`crate::output::seam_labels_with`] gives
/// it): 1 where a pixel's photo differs from its right neighbour's (columns wrap) or the one
/// below, both covered; 0 elsewhere. What a display draws over the mosaic.
pub fn seam_lines(width: usize, height: usize, label: &[u32]) -> Result<Vec<u8>> {
    if label.len() != width * height || width == 0 {
        return Err(Error::BadOption(format!(
            "seam lines: {} labels for a {width}×{height} mosaic",
            label.len()
        )));
    }
    let mut lines = vec![0u8; label.len()];
    for y in 0..height {
        for x in 0..width {
            let p = y * width + x;
            let l = label[p];
            let right = label[y * width + (x + 1) % width];
            let below = if y + 1 < height { label[p + width] } else { l };
            if l != NONE && ((right != NONE && right != l) || (below != NONE && below != l)) {
                lines[p] = 1;
            }
        }
    }
    Ok(lines)
}

/// The working mosaic's width (the output's, when that is narrower).
pub(crate) const WORK_WIDTH: usize = 1024;
/// Sweeps of α-β swaps over all pairs at the working scale.
const SWEEPS: usize = 1;
/// The nearest-photo prior at a photo's border, in 8-bit levels per pixel.
const PRIOR: f32 = 2.0;
/// Seam cost at a point only one of the two photos covers.
const BORDER: f32 = 30.0;
/// Weight of the gradient difference.
const GRAD: f32 = 0.5;
/// Seam cost per pixel of length.
const LENGTH: f32 = 1.0;
/// Quantisation of the costs (units per 8-bit level).
const Q: f32 = 2.0;
/// How far (working pixels) a seam keeps from where the photos differ.
const MARGIN: usize = 1;
/// The most (8-bit levels per pixel) keeping that distance may cost: far less than crossing a
/// moving thing, so going around one stays cheaper than cutting through it.
const MARGIN_CAP: f32 = 20.0;
/// No photo.
const NONE: u32 = u32::MAX;
/// Colour difference (8-bit levels) above which two photos disagree at a pixel.
const HOT: f32 = 40.0;
/// How much stronger one photo's edges must be along a disagreement's outline for it to hold
/// the moving thing.
const OUTLINE_RATIO: f32 = 1.5;
/// Data cost per pixel (8-bit levels) of showing a moving thing where the other photo shows what
/// is behind it.
const HIDE: f32 = 10.0;

/// Colour (compensated, 0–255) and feather weight of one photo at one mosaic pixel.
type Px = ([f32; 3], f32);

#[inline]
fn dist3(a: &[f32; 3], b: &[f32; 3]) -> f32 {
    let (r, g, b_) = (a[0] - b[0], a[1] - b[1], a[2] - b[2]);
    (r * r + g * g + b_ * b_).sqrt()
}

/// `V` for a seam between `p` (photo X) and `q` (photo Y): both photos' colours at both pixels.
fn seam_cost(xp: Option<&Px>, yp: Option<&Px>, xq: Option<&Px>, yq: Option<&Px>) -> f32 {
    let e = |a: Option<&Px>, b: Option<&Px>| match (a, b) {
        (Some(a), Some(b)) => dist3(&a.0, &b.0),
        _ => BORDER,
    };
    let mut v = LENGTH + e(xp, yp) + e(xq, yq);
    if let (Some(xp), Some(yp), Some(xq), Some(yq)) = (xp, yp, xq, yq) {
        let d = |k: usize| (xq.0[k] - xp.0[k]) - (yq.0[k] - yp.0[k]);
        v += GRAD * (d(0) * d(0) + d(1) * d(1) + d(2) * d(2)).sqrt();
    }
    v
}

#[inline]
fn quantise(v: f32) -> i64 {
    (v * Q).round() as i64
}

/// The 4-neighbours of pixel `p` on a `w × h` grid whose columns wrap.
#[inline]
fn neighbours(p: usize, w: usize, h: usize) -> impl Iterator<Item = usize> {
    let (x, y) = (p % w, p / w);
    let left = y * w + if x == 0 { w - 1 } else { x - 1 };
    let right = y * w + if x + 1 == w { 0 } else { x + 1 };
    let up = (y > 0).then(|| p - w);
    let down = (y + 1 < h).then(|| p + w);
    [Some(left), Some(right), up, down]
        .into_iter()
        .flatten()
        .filter(move |&q| q != p)
}

/// One α-β swap between photos `a` and `b` over `cand` (sorted pixel indices of a `w × h` label
/// map, each labelled `a` or `b`): the pixels both photos cover choose between them by a minimum
/// cut; the others stay. `px(i, p)` is photo `i` at pixel `p`. `dense`, when given, is a
/// `w × h` scratch map (all [`NONE`]) for finding nodes by pixel; otherwise they are searched.
/// With `hide`, moving things are hidden where the other photo shows what is behind them
/// ([`hide_costs`]). Returns how many labels changed.
fn swap(
    (w, h): (usize, usize),
    label: &mut [u32],
    (a, b): (u32, u32),
    cand: &[u32],
    hide: bool,
    mut dense: Option<&mut [u32]>,
    px: &mut impl FnMut(u32, usize) -> Option<Px>,
) -> usize {
    let mut nodes = Vec::new();
    let mut pa = Vec::new();
    let mut pb = Vec::new();
    for &p in cand {
        if let (Some(x), Some(y)) = (px(a, p as usize), px(b, p as usize)) {
            nodes.push(p);
            pa.push(x);
            pb.push(y);
        }
    }
    if nodes.is_empty() {
        return 0;
    }
    if let Some(d) = dense.as_deref_mut() {
        for (k, &p) in nodes.iter().enumerate() {
            d[p as usize] = k as u32;
        }
    }
    let find = |q: usize| -> Option<usize> {
        match dense.as_deref() {
            Some(d) => (d[q] != NONE).then_some(d[q] as usize),
            None => nodes.binary_search(&(q as u32)).ok(),
        }
    };
    let extra = if hide {
        hide_costs((w, h), (a, b), &nodes, &find, &pa, &pb, px)
    } else {
        Vec::new()
    };
    // At the working scale a seam keeps its distance from where the photos differ: what
    // differs by a fraction of a working pixel there (an outline that moved a little) is a
    // visible step at full size, and the refinement only looks a few pixels either side.
    let near = if hide {
        margin_differences(w, h, &nodes, &find, &pa, &pb)
    } else {
        Vec::new()
    };
    let mut g = Graph::new(nodes.len());
    for k in 0..nodes.len() {
        let p = nodes[k] as usize;
        let (wa, wb) = (pa[k].1, pb[k].1);
        let mut cost_a = PRIOR * wb / (wa + wb);
        let mut cost_b = PRIOR * wa / (wa + wb);
        if let Some(&(ea, eb)) = extra.get(k) {
            cost_a += ea;
            cost_b += eb;
        }
        for q in neighbours(p, w, h) {
            if let Some(m) = find(q) {
                if m > k {
                    let mut v = seam_cost(Some(&pa[k]), Some(&pb[k]), Some(&pa[m]), Some(&pb[m]));
                    if let (Some(&dk), Some(&dm)) = (near.get(k), near.get(m)) {
                        v += dk + dm;
                    }
                    let c = quantise(v).clamp(1, i32::MAX as i64) as i32;
                    g.add_edge(k, m, c, c);
                }
                continue;
            }
            let c = label[q];
            if c == NONE {
                continue;
            }
            let (cp, cq) = (px(c, p), px(c, q));
            if c != a {
                cost_a += seam_cost(Some(&pa[k]), cp.as_ref(), px(a, q).as_ref(), cq.as_ref());
            }
            if c != b {
                cost_b += seam_cost(Some(&pb[k]), cp.as_ref(), px(b, q).as_ref(), cq.as_ref());
            }
        }
        // Source side = photo a: it pays cost_a ("to sink"), the sink side pays cost_b.
        g.add_terminal(k, quantise(cost_b), quantise(cost_a));
    }
    let (_, side) = g.solve();
    if let Some(d) = dense {
        for &p in &nodes {
            d[p as usize] = NONE;
        }
    }
    let mut changed = 0;
    for (k, &p) in nodes.iter().enumerate() {
        let l = if side[k] { a } else { b };
        if label[p as usize] != l {
            label[p as usize] = l;
            changed += 1;
        }
    }
    changed
}

/// Per node, how much more the two photos differ within [`MARGIN`] pixels (4-connected steps
/// over the nodes) than at the node itself, at most [`MARGIN_CAP`]: the seam's extra cost for
/// passing there.
fn margin_differences(
    w: usize,
    h: usize,
    nodes: &[u32],
    find: &impl Fn(usize) -> Option<usize>,
    pa: &[Px],
    pb: &[Px],
) -> Vec<f32> {
    let own: Vec<f32> = pa.iter().zip(pb).map(|(x, y)| dist3(&x.0, &y.0)).collect();
    let mut d = own.clone();
    for _ in 0..MARGIN {
        let prev = d.clone();
        for (k, &p) in nodes.iter().enumerate() {
            for q in neighbours(p as usize, w, h) {
                if let Some(m) = find(q) {
                    d[k] = d[k].max(prev[m]);
                }
            }
        }
    }
    d.iter()
        .zip(&own)
        .map(|(d, o)| (d - o).min(MARGIN_CAP))
        .collect()
}

/// Extra data costs `(for a, for b)` per node that hide moving things: each 4-connected region
/// where photos `a` and `b` disagree by more than [`HOT`] is outlined by an edge in the photo that
/// shows the moving thing there and not in the one that shows what is behind it; showing the
/// former costs [`HIDE`] per pixel. A region outlined in both (parallax, two overlapping
/// positions of one mover) gets no preference.
fn hide_costs(
    (w, h): (usize, usize),
    (a, b): (u32, u32),
    nodes: &[u32],
    find: &impl Fn(usize) -> Option<usize>,
    pa: &[Px],
    pb: &[Px],
    px: &mut impl FnMut(u32, usize) -> Option<Px>,
) -> Vec<(f32, f32)> {
    let n = nodes.len();
    let hot: Vec<bool> = (0..n).map(|k| dist3(&pa[k].0, &pb[k].0) > HOT).collect();
    let mut extra = vec![(0.0f32, 0.0f32); n];
    let mut seen = vec![false; n];
    let mut stack = Vec::new();
    let mut comp = Vec::new();
    for k0 in 0..n {
        if !hot[k0] || seen[k0] {
            continue;
        }
        seen[k0] = true;
        stack.push(k0);
        comp.clear();
        while let Some(k) = stack.pop() {
            comp.push(k);
            for q in neighbours(nodes[k] as usize, w, h) {
                if let Some(m) = find(q) {
                    if hot[m] && !seen[m] {
                        seen[m] = true;
                        stack.push(m);
                    }
                }
            }
        }
        if comp.len() < 4 {
            continue;
        }
        // Edge strength of each photo along the region's outline (its pixels with a neighbour
        // outside it).
        let (mut ga, mut gb, mut count) = (0.0f32, 0.0f32, 0usize);
        for &k in &comp {
            let p = nodes[k] as usize;
            let outline = neighbours(p, w, h).any(|q| find(q).is_none_or(|m| !hot[m]));
            if outline {
                ga += gradient(a, p, (w, h), px);
                gb += gradient(b, p, (w, h), px);
                count += 1;
            }
        }
        if count == 0 {
            continue;
        }
        let cost = if ga > OUTLINE_RATIO * gb {
            (HIDE, 0.0)
        } else if gb > OUTLINE_RATIO * ga {
            (0.0, HIDE)
        } else {
            continue;
        };
        for &k in &comp {
            extra[k] = cost;
        }
    }
    extra
}

/// Gradient magnitude (central differences over RGB) of photo `i` at pixel `p`.
fn gradient(
    i: u32,
    p: usize,
    (w, h): (usize, usize),
    px: &mut impl FnMut(u32, usize) -> Option<Px>,
) -> f32 {
    let (x, y) = (p % w, p / w);
    let Some(c) = px(i, p) else { return 0.0 };
    let at = |q: usize, px: &mut dyn FnMut(u32, usize) -> Option<Px>| px(i, q).map_or(c.0, |v| v.0);
    let left = at(y * w + (x + w - 1) % w, px);
    let right = at(y * w + (x + 1) % w, px);
    let up = at(if y > 0 { p - w } else { p }, px);
    let down = at(if y + 1 < h { p + w } else { p }, px);
    let mut g = 0.0;
    for k in 0..3 {
        let (gx, gy) = (0.5 * (right[k] - left[k]), 0.5 * (down[k] - up[k]));
        g += gx * gx + gy * gy;
    }
    g.sqrt()
}

/// The photos box-filtered by the largest power of two (dividing their size) that keeps them at
/// least as fine as a mosaic `work_width` wide.
fn downscaled(images: &[RgbaImage], cams: &CameraSet, work_width: usize) -> Vec<RgbaImage> {
    images
        .iter()
        .enumerate()
        .map(|(i, img)| {
            let e = &cams.images[i];
            let f = cams.intrinsics_of(i).f * img.width as f64 / e.width.max(1) as f64;
            let ratio = std::f64::consts::TAU * f / work_width as f64;
            let mut d = 1usize;
            while (2 * d) as f64 <= ratio
                && d < 64
                && img.width.is_multiple_of(2 * d)
                && img.height.is_multiple_of(2 * d)
                && img.width / (2 * d) >= 2
                && img.height / (2 * d) >= 2
            {
                d *= 2;
            }
            box_filter(img, d)
        })
        .collect()
}

/// `img` averaged over `d × d` blocks (`d` divides its size).
fn box_filter(img: &RgbaImage, d: usize) -> RgbaImage {
    if d == 1 {
        return img.clone();
    }
    let (w, h) = (img.width / d, img.height / d);
    let mut data = vec![0u8; w * h * 4];
    let n = (d * d) as u32;
    for y in 0..h {
        for x in 0..w {
            let mut acc = [0u32; 4];
            for yy in y * d..(y + 1) * d {
                let row = &img.data[(yy * img.width + x * d) * 4..][..d * 4];
                for p in row.chunks_exact(4) {
                    for c in 0..4 {
                        acc[c] += p[c] as u32;
                    }
                }
            }
            for c in 0..4 {
                data[(y * w + x) * 4 + c] = ((acc[c] + n / 2) / n) as u8;
            }
        }
    }
    RgbaImage {
        width: w,
        height: h,
        data,
    }
}

/// Each photo's compensated colour and feather weight over its window of a mosaic (weight 0
/// where it does not cover).
struct Planes {
    wins: Vec<Option<Win>>,
    data: Vec<Vec<[f32; 4]>>,
    width: usize,
}

impl Planes {
    fn new(wp: &Warper, cover: &Cover) -> Self {
        let (w, h) = (wp.width, wp.height);
        let wins: Vec<Option<Win>> = (0..wp.views.len()).map(|i| cover.window(i, w, h)).collect();
        let plane = |i: usize| -> Vec<[f32; 4]> {
            let Some(win) = wins[i] else {
                return Vec::new();
            };
            let mut d = vec![[0.0f32; 4]; win.len()];
            for j in 0..win.ylen {
                let lat = wp.row_lat(win.y0 + j);
                for k in 0..win.xlen {
                    if let Some((c, wt)) = wp.sample(i, wp.dir(win.col(k), lat)) {
                        d[j * win.xlen + k] = [c[0], c[1], c[2], wt];
                    }
                }
            }
            d
        };
        #[cfg(all(feature = "parallel", not(target_arch = "wasm32")))]
        let data = {
            use rayon::prelude::*;
            (0..wp.views.len()).into_par_iter().map(plane).collect()
        };
        #[cfg(not(all(feature = "parallel", not(target_arch = "wasm32"))))]
        let data = (0..wp.views.len()).map(plane).collect();
        Self {
            wins,
            data,
            width: w,
        }
    }

    #[inline]
    fn get(&self, i: u32, p: usize) -> Option<Px> {
        let win = self.wins[i as usize]?;
        let v = self.data[i as usize][win.idx(p % self.width, p / self.width)?];
        (v[3] > 0.0).then_some(([v[0], v[1], v[2]], v[3]))
    }
}

/// Whether colour `c` agrees with `k` (the chosen photo's) at a pixel: closer than 60 levels, or
/// than 35 % of its luminance (an exposure difference the gains left is no disagreement).
#[inline]
fn agree(c: &[f32; 3], k: &[f32; 3]) -> bool {
    let luma = 0.299 * k[0] + 0.587 * k[1] + 0.114 * k[2];
    dist3(c, k) <= 60f32.max(0.35 * luma)
}

/// A photo's colour, another photo's colour and that photo, at one working pixel.
type Pair = ([f32; 3], [f32; 3], u32);

/// Half-size (working pixels) of the box over which a difference between two photos counts as
/// smooth: several times a moving thing's radius at the working scale, far less than a sky.
const SMOOTH_RADIUS: usize = 12;

/// The mean difference (photo − chosen photo) over the `(2r + 1)²` box about each pixel of a
/// `w × h` window, over the pixels where both are known (a summed-area table).
fn local_mean_difference(pix: &[Option<Pair>], w: usize, h: usize, r: usize) -> Vec<[f32; 3]> {
    let stride = w + 1;
    let mut sat = vec![[0.0f64; 4]; stride * (h + 1)];
    for j in 0..h {
        let mut row = [0.0f64; 4];
        for k in 0..w {
            if let Some((c, o, _)) = pix[j * w + k] {
                for ch in 0..3 {
                    row[ch] += (c[ch] - o[ch]) as f64;
                }
                row[3] += 1.0;
            }
            let above = sat[j * stride + k + 1];
            sat[(j + 1) * stride + k + 1] = std::array::from_fn(|ch| above[ch] + row[ch]);
        }
    }
    let mut out = vec![[0.0f32; 3]; w * h];
    for j in 0..h {
        let (y0, y1) = (j.saturating_sub(r), (j + r + 1).min(h));
        for k in 0..w {
            let (x0, x1) = (k.saturating_sub(r), (k + r + 1).min(w));
            let s = |y: usize, x: usize| sat[y * stride + x];
            let (a, b, c, d) = (s(y1, x1), s(y0, x1), s(y1, x0), s(y0, x0));
            let sum: [f64; 4] = std::array::from_fn(|ch| a[ch] - b[ch] - c[ch] + d[ch]);
            if sum[3] > 0.0 {
                out[j * w + k] = std::array::from_fn(|ch| (sum[ch] / sum[3]) as f32);
            }
        }
    }
    out
}

/// Where photos disagree with the photo the seams chose (a moving thing shown or hidden), for
/// that photo and the chosen one, found at the working scale and grown by one working pixel:
/// multi-band blending keeps such pixels out of every photo's coarser bands, so a moving thing
/// carries no low frequency into its surroundings (see [`crate::output::multiband`]).
pub(crate) struct Exclusion {
    work: (usize, usize),
    full: (usize, usize),
    wins: Vec<Option<Win>>,
    masks: Vec<Vec<bool>>,
}

impl Exclusion {
    fn new(planes: &Planes, label: &[u32], (w, h): (usize, usize), full: (usize, usize)) -> Self {
        let n = planes.wins.len();
        let mut masks: Vec<Vec<bool>> = planes
            .wins
            .iter()
            .map(|win| vec![false; win.map_or(0, |v| v.len())])
            .collect();
        // Photo i disagrees with the chosen photo l at p, beyond the smooth difference between
        // the two about p (an exposure or vignetting mismatch the gains left, which multi-band
        // blends away): both are marked there. The smooth difference is taken over all the pixels
        // both cover, whichever is chosen, so an island the seams carved around a moving thing
        // does not make the thing its own trend.
        for i in 0..n {
            let Some(win) = planes.wins[i] else { continue };
            let (xl, yl) = (win.xlen, win.ylen);
            let at = |j: usize, k: usize| (win.y0 + j) * w + win.col(k);
            let mut chosen: Vec<u32> = (0..yl)
                .flat_map(|j| (0..xl).map(move |k| (j, k)))
                .map(|(j, k)| label[at(j, k)])
                .filter(|&l| l != NONE && l != i as u32)
                .collect();
            chosen.sort_unstable();
            chosen.dedup();
            for l in chosen {
                // (photo i's colour, photo l's colour, l) wherever both cover.
                let mut pix: Vec<Option<Pair>> = vec![None; xl * yl];
                for j in 0..yl {
                    for k in 0..xl {
                        let p = at(j, k);
                        if let (Some(c), Some(o)) = (planes.get(i as u32, p), planes.get(l, p)) {
                            pix[j * xl + k] = Some((c.0, o.0, l));
                        }
                    }
                }
                let smooth = local_mean_difference(&pix, xl, yl, SMOOTH_RADIUS);
                for j in 0..yl {
                    for k in 0..xl {
                        let p = at(j, k);
                        let Some((c, o, _)) = pix[j * xl + k].filter(|_| label[p] == l) else {
                            continue;
                        };
                        let m = smooth[j * xl + k];
                        let detrended = [c[0] - m[0], c[1] - m[1], c[2] - m[2]];
                        if !agree(&detrended, &o) {
                            masks[i][j * xl + k] = true;
                            if let Some(q) =
                                planes.wins[l as usize].and_then(|v| v.idx(p % w, p / w))
                            {
                                masks[l as usize][q] = true;
                            }
                        }
                    }
                }
            }
        }
        // Grown by one pixel (the moving thing's blurred rim).
        for (m, win) in masks.iter_mut().zip(&planes.wins) {
            let Some(win) = win else { continue };
            let orig = m.clone();
            for j in 0..win.ylen {
                for k in 0..win.xlen {
                    if orig[j * win.xlen + k] {
                        for jj in j.saturating_sub(1)..(j + 2).min(win.ylen) {
                            for kk in k.saturating_sub(1)..(k + 2).min(win.xlen) {
                                m[jj * win.xlen + kk] = true;
                            }
                        }
                    }
                }
            }
        }
        Self {
            work: (w, h),
            full,
            wins: planes.wins.clone(),
            masks,
        }
    }

    /// Whether photo `i` is left out at full-size pixel `(x, y)`.
    #[inline]
    pub(crate) fn excludes(&self, i: usize, x: usize, y: usize) -> bool {
        let ((cw, ch), (w, h)) = (self.work, self.full);
        let cx = ((2 * x + 1) * cw / (2 * w)).min(cw - 1);
        let cy = ((2 * y + 1) * ch / (2 * h)).min(ch - 1);
        self.wins[i]
            .and_then(|win| win.idx(cx, cy))
            .is_some_and(|k| self.masks[i][k])
    }
}

/// Optimal labels of the working mosaic `ws` (see the module doc), with where each photo
/// disagrees with them.
fn working_labels(ws: &Warper, full: (usize, usize)) -> (Vec<u32>, Exclusion) {
    let (w, h) = (ws.width, ws.height);
    let (mut label, cover) = nearest_labels(ws);
    let planes = Planes::new(ws, &cover);
    let n = ws.views.len();
    // Pairs that share a covered pixel, in a fixed order.
    let mut pairs = Vec::new();
    for a in 0..n {
        let Some(wa) = planes.wins[a] else { continue };
        for b in a + 1..n {
            let Some(wb) = planes.wins[b] else { continue };
            if !wa.meets(&wb) {
                continue;
            }
            let shared = (0..wa.len()).any(|k| {
                let (x, y) = (wa.col(k % wa.xlen), wa.y0 + k / wa.xlen);
                let p = y * w + x;
                planes.get(a as u32, p).is_some() && planes.get(b as u32, p).is_some()
            });
            if shared {
                pairs.push((a as u32, b as u32));
            }
        }
    }
    let mut px = |i: u32, p: usize| planes.get(i, p);
    let mut dense = vec![NONE; w * h];
    for _ in 0..SWEEPS {
        let mut changed = 0;
        for &(a, b) in &pairs {
            let wa = planes.wins[a as usize].expect("a window");
            let mut cand: Vec<u32> = (0..wa.len())
                .map(|k| (wa.y0 + k / wa.xlen) * w + wa.col(k % wa.xlen))
                .filter(|&p| label[p] == a || label[p] == b)
                .map(|p| p as u32)
                .collect();
            cand.sort_unstable();
            changed += swap(
                (w, h),
                &mut label,
                (a, b),
                &cand,
                true,
                Some(&mut dense),
                &mut px,
            );
        }
        if changed == 0 {
            break;
        }
    }
    let exclusion = Exclusion::new(&planes, &label, (w, h), full);
    (label, exclusion)
}

/// The seams of a whole mosaic at the working scale: made once, then taken to the full size of
/// the whole mosaic or of each band of it ([`WorkingSeams::apply`]).
pub(crate) struct WorkingSeams {
    /// Working labels, `cw × ch`.
    label: Vec<u32>,
    cw: usize,
    ch: usize,
    /// Output pixels per working pixel, rounded up.
    s: usize,
    /// Where each photo disagrees with the chosen ones, for the blend.
    pub(crate) exclusion: Exclusion,
}

impl WorkingSeams {
    /// The working seams of the `opts` mosaic of `images` (in `cams` order).
    pub(crate) fn new(
        images: &[RgbaImage],
        cams: &CameraSet,
        opts: &RenderOptions,
    ) -> Result<Self> {
        let (w, h) = output_size(cams, opts);
        // The same working mosaic for every output width from 1024 up, so the seams are the
        // same at every size (and the same as the page's overlay, drawn at 1024).
        let work = RenderOptions {
            width: w.min(WORK_WIDTH),
            projection: opts.projection,
        };
        let s = w.div_ceil(work.width);
        let small = downscaled(images, cams, work.width);
        let ws = Warper::new(&small, cams, &work)?;
        let (label, exclusion) = working_labels(&ws, (w, h));
        Ok(Self {
            label,
            cw: ws.width,
            ch: ws.height,
            s,
            exclusion,
        })
    }

    /// Replaces the nearest labels `label` of the plane `wp` (the whole mosaic or a window of it,
    /// as [`nearest_labels`] gives them) by the optimal ones: the working labels, where their
    /// photo covers the pixel, refined at full resolution about every seam.
    pub(crate) fn apply(&self, wp: &Warper, label: &mut [u32]) {
        let (w, h) = (wp.width, wp.height);
        let (fw, fh) = wp.full;
        let (cw, ch) = (self.cw, self.ch);
        for y in 0..h {
            let lat = wp.row_lat(y);
            for x in 0..w {
                let (gx, gy) = wp.global(x, y);
                let cx = ((2 * gx + 1) * cw / (2 * fw)).min(cw - 1);
                let cy = ((2 * gy + 1) * ch / (2 * fh)).min(ch - 1);
                let l = self.label[cy * cw + cx];
                let p = y * w + x;
                if l != NONE && l != label[p] && wp.weight(l as usize, wp.dir(x, lat)).is_some() {
                    label[p] = l;
                }
            }
        }
        if self.s > 1 {
            refine(wp, label, self.s + 1);
        }
    }
}

/// Replaces the nearest labels `label` of the full mosaic `wp` (as [`nearest_labels`] gives them) by
/// optimal ones. `images` and `cams` are what `wp` was made from. Returns where each photo
/// disagrees with the chosen ones, for the blend.
pub(crate) fn optimise(
    wp: &Warper,
    images: &[RgbaImage],
    cams: &CameraSet,
    opts: &RenderOptions,
    label: &mut [u32],
) -> Result<Exclusion> {
    let seams = WorkingSeams::new(images, cams, opts)?;
    seams.apply(wp, label);
    Ok(seams.exclusion)
}

/// The full-resolution swap on a band of `radius` pixels about every seam.
fn refine(wp: &Warper, label: &mut [u32], radius: usize) {
    let (w, h) = (wp.width, wp.height);
    // Seam pixels per pair of photos.
    let mut seams: HashMap<(u32, u32), Vec<u32>> = HashMap::new();
    for y in 0..h {
        for x in 0..w {
            let p = y * w + x;
            let l = label[p];
            if l == NONE {
                continue;
            }
            let right = y * w + (x + 1) % w;
            for q in [Some(right), (y + 1 < h).then_some(p + w)]
                .into_iter()
                .flatten()
            {
                let m = label[q];
                if m != NONE && m != l {
                    let e = seams.entry((l.min(m), l.max(m))).or_default();
                    e.push(p as u32);
                    e.push(q as u32);
                }
            }
        }
    }
    let mut pairs: Vec<(u32, u32)> = seams.keys().copied().collect();
    pairs.sort_unstable();

    // Each node's two photos are sampled once; only the fixed pixels next to the band are
    // sampled again, a few times each.
    let mut px = |i: u32, p: usize| wp.sample(i as usize, wp.dir(p % w, wp.row_lat(p / w)));
    for (a, b) in pairs {
        let cand = band(&seams[&(a, b)], (w, h), radius, label, (a, b));
        swap((w, h), label, (a, b), &cand, false, None, &mut px);
    }
}

/// The pixels labelled `a` or `b` within `radius` (Chebyshev) of the seam pixels `seam`, sorted.
fn band(
    seam: &[u32],
    (w, h): (usize, usize),
    radius: usize,
    label: &[u32],
    (a, b): (u32, u32),
) -> Vec<u32> {
    // A local bitmap over the seam's bounding box, columns from `x0` (wrapping).
    let mut cols = vec![false; w];
    let (mut ya, mut yb) = (h, 0);
    for &p in seam {
        cols[p as usize % w] = true;
        ya = ya.min(p as usize / w);
        yb = yb.max(p as usize / w);
    }
    let (best_len, best_end) = longest_gap(w, |x| cols[x]).unwrap_or((0, 0));
    let span = (w - best_len + 2 * radius).min(w);
    let x0 = (best_end + w - radius.min(w)) % w;
    let y0 = ya.saturating_sub(radius);
    let y1 = (yb + radius).min(h - 1);
    let bh = y1 - y0 + 1;
    let mut mark = vec![false; span * bh];
    for &p in seam {
        let (x, y) = (p as usize % w, p as usize / w);
        let bx = (x + w - x0) % w;
        for yy in y.saturating_sub(radius).max(y0)..=(y + radius).min(y1) {
            let row = &mut mark[(yy - y0) * span..][..span];
            let lo = bx.saturating_sub(radius);
            let hi = (bx + radius).min(span - 1);
            row[lo..=hi].iter_mut().for_each(|m| *m = true);
        }
    }
    let mut out = Vec::new();
    for by in 0..bh {
        for bx in 0..span {
            if mark[by * span + bx] {
                let p = (y0 + by) * w + (x0 + bx) % w;
                if label[p] == a || label[p] == b {
                    out.push(p as u32);
                }
            }
        }
    }
    out.sort_unstable();
    out.dedup();
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::graph::grid::Grid;
    use crate::output::blend::{render_with_seams, Blend};
    use crate::output::projection::Projection;
    use crate::synth::{synth_set, ProceduralScene, SynthOptions, SynthSet};

    /// Six photos of `width × height` at 90° around the procedural scene, 60° apart.
    fn ring_set(width: usize, height: usize) -> SynthSet {
        let o = SynthOptions {
            width,
            height,
            hfov_deg: 90.0,
            supersample: 1,
            ..Default::default()
        };
        synth_set(
            &ProceduralScene { seed: 3 },
            &Grid::parse("0:6").unwrap(),
            &o,
        )
        .unwrap()
    }

    /// A magenta disc painted into photo 0 where its nearest seam with photo 1 runs (a person in
    /// one shot only). Per pixel of the mosaic, how far it moved from the plain mosaic toward
    /// magenta, as `bench/ghosts.py` measures: `(partial, shown)` pixel counts (0.15–0.85 and
    /// above 0.5) over the disc's neighbourhood.
    fn mover_in_the_seam(seams: Seams) -> (usize, usize, usize) {
        let set = ring_set(96, 72);
        let mut moved = set.images.clone();
        // Photo 0 looks at yaw 0 with f = 48: yaw 30° (the nearest seam) is column 47.5 + 48·tan 30°.
        let (cx, cy, r) = (75.2f32, 35.5f32, 6.5f32);
        let img = &mut moved[0];
        for y in 0..img.height {
            for x in 0..img.width {
                if (x as f32 - cx).hypot(y as f32 - cy) <= r {
                    img.data[(y * img.width + x) * 4..][..3].copy_from_slice(&[255, 0, 255]);
                }
            }
        }
        let opts = RenderOptions {
            width: 720,
            projection: Projection::Equirectangular,
        };
        let plain =
            render_with_seams(&set.images, &set.truth, &opts, Blend::MultiBand, seams).unwrap();
        let mosaic = render_with_seams(&moved, &set.truth, &opts, Blend::MultiBand, seams).unwrap();
        let (mut partial, mut shown, mut seen) = (0, 0, 0);
        for (a, b) in plain.data.chunks_exact(4).zip(mosaic.data.chunks_exact(4)) {
            let m = [255.0 - a[0] as f32, -(a[1] as f32), 255.0 - a[2] as f32];
            let d = [0, 1, 2].map(|k| b[k] as f32 - a[k] as f32);
            let mm = m[0] * m[0] + m[1] * m[1] + m[2] * m[2];
            if mm < 80.0 * 80.0 || (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]) < 12.0 * 12.0 {
                continue;
            }
            seen += 1;
            let alpha = (d[0] * m[0] + d[1] * m[1] + d[2] * m[2]) / mm;
            if alpha > 0.15 && alpha < 0.85 {
                partial += 1;
            }
            if alpha > 0.5 {
                shown += 1;
            }
        }
        (partial, shown, seen)
    }

    #[test]
    fn the_optimal_seam_goes_around_a_mover_the_nearest_one_cuts() {
        // The disc covers about π·(6.5 · 720/(2π·48))² ≈ 760 mosaic pixels.
        let disc = 760;
        let (partial, shown, seen) = mover_in_the_seam(Seams::Nearest);
        eprintln!("nearest: {partial} partial, {shown} shown of {seen}");
        assert!(
            shown > disc / 10 && shown < disc * 8 / 10,
            "the nearest seam should cut the disc: {shown} shown"
        );
        let (partial, shown, seen) = mover_in_the_seam(Seams::Optimal);
        eprintln!("optimal: {partial} partial, {shown} shown of {seen}");
        // Photo 1 shows what is behind the disc: it is hidden, with no ghost of it.
        assert!(shown < disc / 20, "{shown} shown");
        assert!(partial < disc / 20, "{partial} partial");
    }

    /// The working pixels the seams keep out of the coarser bands ([`Exclusion`]) when photo 1 of
    /// the six-photo ring is changed by `change` (its pixels, its size).
    fn excluded_pixels(change: impl Fn(&mut [u8], usize, usize)) -> usize {
        let set = ring_set(320, 240);
        let mut images = set.images.clone();
        let (w, h) = (images[1].width, images[1].height);
        change(&mut images[1].data, w, h);
        let opts = RenderOptions {
            width: 720,
            projection: Projection::Equirectangular,
        };
        let wp = Warper::new(&images, &set.truth, &opts).unwrap();
        let (mut label, _) = nearest_labels(&wp);
        let ex = optimise(&wp, &images, &set.truth, &opts, &mut label).unwrap();
        ex.masks
            .iter()
            .map(|m| m.iter().filter(|&&b| b).count())
            .sum()
    }

    #[test]
    fn a_smooth_exposure_mismatch_is_not_kept_out_of_the_low_bands_but_a_mover_is() {
        // Brightened from ×1 at the centre to ×1.7 at the left and right edges: a mismatch the
        // gains do not model, which multi-band must blend away (no step in the sky).
        let ramp = excluded_pixels(|px, w, h| {
            for y in 0..h {
                for x in 0..w {
                    let g = 1.0 + 1.4 * (x as f32 / (w - 1) as f32 - 0.5).abs();
                    for v in &mut px[(y * w + x) * 4..][..3] {
                        *v = (*v as f32 * g).min(255.0) as u8;
                    }
                }
            }
        });
        // A magenta disc of radius 20 near photo 1's left edge, in the overlap with photo 0.
        let disc = excluded_pixels(|px, w, _| {
            for y in 100..141usize {
                for x in 20..61usize {
                    if (x as f32 - 40.0).hypot(y as f32 - 120.0) <= 20.0 {
                        px[(y * w + x) * 4..][..3].copy_from_slice(&[255, 0, 255]);
                    }
                }
            }
        });
        // Unchanged, resampling leaves some disagreement at the scene's sharp edges already.
        let none = excluded_pixels(|_, _, _| {});
        eprintln!("excluded: none {none}, ramp {ramp}, disc {disc}");
        // Measured: none 5472, ramp 8506 (21908 when the smooth difference is not taken out
        // first), disc 7192.
        assert!(
            ramp < none + 5000,
            "a smooth mismatch was kept out of the low bands: {ramp} pixels against {none}"
        );
        assert!(
            disc > none + 400,
            "a mover was not kept out of the low bands: {disc} pixels against {none}"
        );
    }

    #[test]
    fn a_seam_pays_to_pass_next_to_a_difference_but_less_than_to_cross_it() {
        // A 7 × 1 strip of nodes; the photos differ by 100 levels at node 3 and by 5 at node 5.
        let (w, h) = (7, 1);
        let nodes: Vec<u32> = (0..7).collect();
        let find = |q: usize| (q < 7).then_some(q);
        let grey = |v: f32| ([v, v, v], 1.0f32);
        let pa: Vec<Px> = (0..7).map(|_| grey(100.0)).collect();
        let mut pb = pa.clone();
        pb[3] = grey(100.0 + 100.0 / 3f32.sqrt());
        pb[5] = grey(100.0 + 5.0 / 3f32.sqrt());
        let near = margin_differences(w, h, &nodes, &find, &pa, &pb);
        let want = [0.0, 0.0, MARGIN_CAP, 0.0, MARGIN_CAP, 0.0, 5.0];
        for (k, (got, want)) in near.iter().zip(want).enumerate() {
            assert!((got - want).abs() < 1e-3, "node {k}: {got} (want {want})");
        }
    }

    #[test]
    fn seam_lines_mark_where_the_photo_changes_and_not_the_mosaic_edge() {
        // Photo 0 on the left, 1 on the right, nothing in the last row.
        let (w, h) = (4, 3);
        let label = [0, 0, 1, 1, 0, 0, 1, 1, NONE, NONE, NONE, NONE];
        let lines = seam_lines(w, h, &label).unwrap();
        // Columns wrap: the last column meets the first.
        assert_eq!(lines, [0, 1, 0, 1, 0, 1, 0, 1, 0, 0, 0, 0]);
        assert!(seam_lines(w, h, &label[..5]).is_err());
    }

    #[test]
    fn seams_parse_from_the_command_line_words() {
        assert_eq!("optimal".parse::<Seams>().unwrap(), Seams::Optimal);
        assert_eq!("nearest".parse::<Seams>().unwrap(), Seams::Nearest);
        assert!("best"
            .parse::<Seams>()
            .unwrap_err()
            .to_string()
            .contains("optimal"));
        assert_eq!(Seams::default(), Seams::Optimal);
    }
}
