//! Multi-band blending (Burt–Adelson Laplacian pyramids) across seams.
//!
//! Output frame and pixel grid are those of [`crate::output::render`]: equirectangular pixel (x, y) of a
//! W×H output looks along `lon = ((x+½)/W − ½)·2π`, `lat = (½ − (y+½)/H)·π`; cylindrical rows are
//! linear in `tan(lat)`. Both are full 360° in longitude, so every pyramid filter wraps at ±180°
//! (columns modulo W) and clamps at the top and bottom rows.
//!
//! **Multi-band.** Each photo gets a binary seam mask (the pixels where its feather weight is the
//! largest) and a validity mask (where it covers). Per photo, a Gaussian pyramid of the
//! validity-premultiplied colour is normalised level by level (holes filled from the coarser level),
//! giving a Laplacian pyramid with no edge at the photo's border; band `l` is accumulated with
//! weight `G_l(seam) · G_l(valid)` and the normalised bands are collapsed. Low frequencies (exposure)
//! thus blend over wide regions, high frequencies (detail) switch at the seam, without ghosting.
//! Each photo's pyramids cover only its window in the output (see [`multiband`]); the full-size
//! buffers are the f32 RGBA accumulator pyramid, the labels and the output (about 30 bytes per
//! output pixel), so one plane is limited to 2²⁵ pixels; larger mosaics are blended band by band
//! ([`crate::output::render_multiband_tiled`]).

use crate::cameras::CameraSet;
use crate::error::Result;
use crate::imaging::image::RgbaImage;
use crate::output::projection::RenderOptions;
use crate::output::seams::{Exclusion, WORK_WIDTH};
use crate::output::warp::{for_rows, Warper};
use glam::Vec3;

/// A window of one pyramid level: columns `x0 .. x0 + xlen` (modulo the level width `w`, so a window
/// may wrap at ±180°) and rows `y0 .. y0 + ylen` of a `w × h` plane.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) struct Win {
    pub(super) w: usize,
    pub(super) h: usize,
    pub(super) x0: usize,
    pub(super) xlen: usize,
    pub(super) y0: usize,
    pub(super) ylen: usize,
}

impl Win {
    pub(super) fn full(w: usize, h: usize) -> Self {
        Self {
            w,
            h,
            x0: 0,
            xlen: w,
            y0: 0,
            ylen: h,
        }
    }

    /// The window of columns `lo..=hi` (unwrapped, may be negative or ≥ w) and rows `ylo..=yhi`
    /// (clamped to the plane).
    fn from_bounds(w: usize, h: usize, lo: isize, hi: isize, ylo: isize, yhi: isize) -> Self {
        let len = (hi - lo + 1).max(1) as usize;
        let (x0, xlen) = if len >= w {
            (0, w)
        } else {
            (lo.rem_euclid(w as isize) as usize, len)
        };
        let y0 = ylo.clamp(0, h as isize - 1) as usize;
        let y1 = yhi.clamp(y0 as isize, h as isize - 1) as usize;
        Self {
            w,
            h,
            x0,
            xlen,
            y0,
            ylen: y1 - y0 + 1,
        }
    }

    /// The window of the next coarser level (`⌈w/2⌉ × ⌈h/2⌉`) that holds everything this one's
    /// data can reach: the 5-tap decimation's support (±1 coarse pixel, +1 for the half-pixel shift
    /// of odd widths at the wrap) and the bilinear up-sampling's reads (±1 coarse pixel).
    pub(super) fn coarser(&self) -> Self {
        let (w2, h2) = (self.w.div_ceil(2), self.h.div_ceil(2));
        let lo = self.x0 as isize;
        let hi = lo + self.xlen as isize - 1;
        if self.xlen == self.w {
            return Self::from_bounds(
                w2,
                h2,
                0,
                w2 as isize - 1,
                (self.y0 as isize).div_euclid(2) - 2,
                (self.y0 + self.ylen - 1) as isize / 2 + 2,
            );
        }
        Self::from_bounds(
            w2,
            h2,
            lo.div_euclid(2) - 2,
            hi.div_euclid(2) + 2,
            (self.y0 as isize).div_euclid(2) - 2,
            (self.y0 + self.ylen - 1) as isize / 2 + 2,
        )
    }

    pub(super) fn len(&self) -> usize {
        self.xlen * self.ylen
    }

    /// Whether this window and `o` (of the same plane) share a pixel.
    pub(super) fn meets(&self, o: &Win) -> bool {
        let rows = self.y0 < o.y0 + o.ylen && o.y0 < self.y0 + self.ylen;
        // Columns: each arc's start lies in the other, or one is the full width.
        let inside = |x: usize, v: &Win| (x + v.w - v.x0) % v.w < v.xlen;
        rows && (inside(self.x0, o) || inside(o.x0, self))
    }

    /// Index into the window's data of plane pixel `(x, y)` (`x < w`, `y < h`), if inside.
    #[inline]
    pub(super) fn idx(&self, x: usize, y: usize) -> Option<usize> {
        let dx = if x >= self.x0 {
            x - self.x0
        } else {
            x + self.w - self.x0
        };
        (dx < self.xlen && y >= self.y0 && y < self.y0 + self.ylen)
            .then(|| (y - self.y0) * self.xlen + dx)
    }

    /// Plane column of window column `i`.
    #[inline]
    pub(super) fn col(&self, i: usize) -> usize {
        let x = self.x0 + i;
        if x >= self.w {
            x - self.w
        } else {
            x
        }
    }
}

/// Fills the pixels of weight 0 in `d` (RGBA, weight in A) with the mean colour of the others,
/// weight 1, and returns that fill (the coarsest level of a photo's pyramid).
fn fill_holes_with_mean(d: &mut [[f32; 4]]) -> [f32; 4] {
    let (mut m, mut c) = ([0.0f64; 3], 0.0f64);
    for p in d.iter() {
        if p[3] > 0.0 {
            for k in 0..3 {
                m[k] += p[k] as f64;
            }
            c += 1.0;
        }
    }
    let mean = m.map(|v| (v / c.max(1.0)) as f32);
    let fill = [mean[0], mean[1], mean[2], 1.0];
    for p in d.iter_mut() {
        if p[3] == 0.0 {
            *p = fill;
        }
    }
    fill
}

/// Data over a [`Win`]; pixels outside it have the value `outside`.
pub(super) struct WinBuf<const N: usize> {
    pub(super) win: Win,
    pub(super) d: Vec<[f32; N]>,
    pub(super) outside: [f32; N],
}

impl<const N: usize> WinBuf<N> {
    pub(super) fn zeros(win: Win) -> Self {
        Self {
            win,
            d: vec![[0.0; N]; win.len()],
            outside: [0.0; N],
        }
    }

    #[inline]
    pub(super) fn get(&self, x: usize, y: usize) -> [f32; N] {
        match self.win.idx(x, y) {
            Some(i) => self.d[i],
            None => self.outside,
        }
    }

    /// 5-tap binomial blur and 2× decimation into the coarser window; columns wrap, rows clamp,
    /// as over the full plane (outside this window the plane is `outside`, which must be 0).
    fn down(&self, to: Win) -> Self {
        const K: [f32; 5] = [1.0 / 16.0, 4.0 / 16.0, 6.0 / 16.0, 4.0 / 16.0, 1.0 / 16.0];
        let (w, h) = (self.win.w, self.win.h);
        // Horizontal pass at the even columns of the rows the vertical pass reads.
        let ya = (2 * to.y0).saturating_sub(2).min(h - 1);
        let yb = (2 * (to.y0 + to.ylen - 1) + 2).min(h - 1);
        let rows = yb - ya + 1;
        let mut tmp = vec![[0.0f32; N]; rows * to.xlen];
        for y in ya..=yb {
            if y < self.win.y0 || y >= self.win.y0 + self.win.ylen {
                continue; // all zero
            }
            let t_row = &mut tmp[(y - ya) * to.xlen..][..to.xlen];
            for (i, out) in t_row.iter_mut().enumerate() {
                let x = to.col(i);
                let mut a = [0.0f32; N];
                for (t, k) in K.iter().enumerate() {
                    let xs = (2 * x + w + t - 2) % w;
                    if let Some(j) = self.win.idx(xs, y) {
                        let v = self.d[j];
                        for c in 0..N {
                            a[c] += k * v[c];
                        }
                    }
                }
                *out = a;
            }
        }
        let mut out = Self::zeros(to);
        for j in 0..to.ylen {
            let y = to.y0 + j;
            let o_row = &mut out.d[j * to.xlen..][..to.xlen];
            for (i, o) in o_row.iter_mut().enumerate() {
                let mut a = [0.0f32; N];
                for (t, k) in K.iter().enumerate() {
                    let ys = (2 * y + t).saturating_sub(2).min(h - 1);
                    let v = tmp[(ys - ya) * to.xlen + i];
                    for c in 0..N {
                        a[c] += k * v[c];
                    }
                }
                *o = a;
            }
        }
        out
    }
}

impl WinBuf<4> {
    /// Divides the colour by the weight (channel 3) where it exceeds `eps`, weight 1 there;
    /// elsewhere all 0 (a hole). Rows in parallel.
    pub(super) fn normalise(&mut self, eps: f32) {
        let xl = self.win.xlen;
        for_rows(&mut self.d, xl, |_, line| {
            for p in line.iter_mut() {
                if p[3] > eps {
                    let inv = 1.0 / p[3];
                    *p = [p[0] * inv, p[1] * inv, p[2] * inv, 1.0];
                } else {
                    *p = [0.0; 4];
                }
            }
        });
    }

    /// Fills the holes (weight 0) and the outside with the mean colour of the rest (the
    /// coarsest level of a photo's pyramid).
    pub(super) fn fill_with_mean(&mut self) {
        self.outside = fill_holes_with_mean(&mut self.d);
    }

    /// Bilinear value of this (coarser) level at the centre of pixel `(x, y)` of a `w × h` level.
    #[inline]
    pub(super) fn up_at(&self, x: usize, y: usize, w: usize, h: usize) -> [f32; 4] {
        let (cw, ch) = (self.win.w, self.win.h);
        let xc = (x as f32 + 0.5) * cw as f32 / w as f32 - 0.5;
        let yc = ((y as f32 + 0.5) * ch as f32 / h as f32 - 0.5).clamp(0.0, (ch - 1) as f32);
        let x0f = xc.floor();
        let fx = xc - x0f;
        let x0 = (x0f as isize).rem_euclid(cw as isize) as usize;
        let x1 = (x0 + 1) % cw;
        let y0 = (yc as usize).min(ch - 1);
        let y1 = (y0 + 1).min(ch - 1);
        let fy = yc - y0 as f32;
        let (a, b, c, d) = (
            self.get(x0, y0),
            self.get(x1, y0),
            self.get(x0, y1),
            self.get(x1, y1),
        );
        let mut o = [0.0; 4];
        for k in 0..4 {
            let top = a[k] + fx * (b[k] - a[k]);
            let bot = c[k] + fx * (d[k] - c[k]);
            o[k] = top + fy * (bot - top);
        }
        o
    }
}

/// Number of pyramid levels below the full resolution for a `w × h` output (coarsest ≥ ~8 rows).
pub(super) fn auto_levels(h: usize) -> usize {
    let mut l = 0;
    while (h >> (l + 1)) >= 8 && l < 8 {
        l += 1;
    }
    l.max(1)
}

/// Per photo, which output columns (a bit set) and which rows it covers.
#[derive(Clone)]
pub(crate) struct Cover {
    pub(super) words: usize,
    pub(super) cols: Vec<u64>,
    pub(super) rows: Vec<(usize, usize)>,
}

impl Cover {
    pub(super) fn new(n: usize, w: usize) -> Self {
        let words = w.div_ceil(64);
        Self {
            words,
            cols: vec![0; n * words],
            rows: vec![(usize::MAX, 0); n],
        }
    }

    #[cfg(all(feature = "parallel", not(target_arch = "wasm32")))]
    pub(super) fn merge(mut self, o: Cover) -> Cover {
        for (a, b) in self.cols.iter_mut().zip(&o.cols) {
            *a |= b;
        }
        for (a, b) in self.rows.iter_mut().zip(&o.rows) {
            *a = (a.0.min(b.0), a.1.max(b.1));
        }
        self
    }

    /// Photo `i`'s level-0 window: its covered rows and the shortest arc of columns holding all its
    /// covered columns (the complement of the longest uncovered run, circularly). `None` when the
    /// photo covers nothing.
    pub(super) fn window(&self, i: usize, w: usize, h: usize) -> Option<Win> {
        let (ya, yb) = self.rows[i];
        if ya > yb {
            return None;
        }
        let bits = &self.cols[i * self.words..(i + 1) * self.words];
        arc_window(w, h, |x| bits[x / 64] >> (x % 64) & 1 == 1, (ya, yb))
    }

    /// The window holding every photo's coverage of a `w × h` plane (columns as one arc, the
    /// complement of the longest uncovered run); `None` when nothing is covered.
    pub(super) fn union(&self, w: usize, h: usize) -> Option<Win> {
        let (ya, yb) = self
            .rows
            .iter()
            .fold((usize::MAX, 0), |(a, b), r| (a.min(r.0), b.max(r.1)));
        let n = self.rows.len();
        let covered =
            |x: usize| (0..n).any(|i| self.cols[i * self.words + x / 64] >> (x % 64) & 1 == 1);
        arc_window(w, h, covered, (ya, yb))
    }
}

/// The window of rows `ya..=yb` whose columns are the shortest arc holding every `covered`
/// column of a `w × h` plane: it starts at the covered column ending the longest uncovered run
/// and has `w − run` columns. `None` when no column is covered.
pub(super) fn arc_window(
    w: usize,
    h: usize,
    covered: impl Fn(usize) -> bool,
    (ya, yb): (usize, usize),
) -> Option<Win> {
    let (gap, end) = longest_gap(w, covered)?;
    let lo = end as isize;
    let hi = lo + (w - gap) as isize - 1;
    Some(Win::from_bounds(w, h, lo, hi, ya as isize, yb as isize))
}

/// What a mosaic's photos cover, measured on a copy of it at most [`WORK_WIDTH`] wide, in the
/// mosaic's pixels (one working pixel more each side): from column `x0` (wrapping at ±180°)
/// `cols` columns, rows `[top, bottom)`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Covered {
    pub(crate) x0: usize,
    pub(crate) cols: usize,
    pub(crate) top: usize,
    pub(crate) bottom: usize,
}

/// Where the photos cover the `opts` mosaic ([`Covered`]), without a full-size map; `None` when
/// no photo covers anything.
pub(crate) fn covered_window(
    images: &[RgbaImage],
    cams: &CameraSet,
    opts: &RenderOptions,
) -> Result<Option<Covered>> {
    let (w, h) = crate::output::projection::output_size(cams, opts);
    let s = (w / WORK_WIDTH).max(1).next_power_of_two();
    let small = RenderOptions {
        width: w
            .div_ceil(s)
            .max(crate::output::projection::MIN_OUTPUT_WIDTH),
        projection: opts.projection,
    };
    let ws = Warper::new(images, cams, &small)?;
    let (_, cover) = nearest_labels(&ws);
    let Some(win) = cover.union(ws.width, ws.height) else {
        return Ok(None);
    };
    // Working pixel k spans mosaic pixels [k·w/cw, (k+1)·w/cw).
    let (cw, ch) = (ws.width, ws.height);
    let top = win.y0.saturating_sub(1) * h / ch;
    let bottom = ((win.y0 + win.ylen + 1).min(ch) * h / ch).min(h);
    let (x0, cols) = if win.xlen + 2 >= cw {
        (0, w)
    } else {
        let lo = (win.x0 + cw - 1) % cw;
        (lo * w / cw, ((win.xlen + 2) * w).div_ceil(cw).min(w))
    };
    Ok(Some(Covered {
        x0,
        cols,
        top,
        bottom,
    }))
}

/// The longest circular run of columns `0..w` that are not `covered`: its length and the covered
/// column that ends it; `None` when no column is covered.
pub(super) fn longest_gap(w: usize, covered: impl Fn(usize) -> bool) -> Option<(usize, usize)> {
    let start = (0..w).find(|&x| covered(x))?;
    let (mut best_len, mut best_end, mut run) = (0, start, 0);
    for k in 1..=w {
        let x = (start + k) % w;
        if covered(x) {
            if run > best_len {
                best_len = run;
                best_end = x;
            }
            run = 0;
        } else {
            run += 1;
        }
    }
    Some((best_len, best_end))
}

impl Warper<'_> {
    /// Feather weight of photo `i` in direction `d` (as [`Self::sample`], without the colour).
    #[inline]
    pub(super) fn weight(&self, i: usize, d: Vec3) -> Option<f32> {
        let v = &self.views[i];
        let (u, vv) = v.pixel(d)?;
        let (iw, ih) = ((v.img.width - 1) as f32, (v.img.height - 1) as f32);
        Some((1.0 - (2.0 * u / iw - 1.0).abs()) * (1.0 - (2.0 * vv / ih - 1.0).abs()) + 1e-6)
    }

    /// Seam labels of row `y` into `line`, and the photos' coverage into `cover`.
    pub(super) fn label_row(&self, y: usize, line: &mut [u32], cover: &mut Cover) {
        let lat = self.row_lat(y);
        for (x, l) in line.iter_mut().enumerate() {
            let d = self.dir(x, lat);
            let mut best = 0.0f32;
            for i in 0..self.views.len() {
                if let Some(wt) = self.weight(i, d) {
                    cover.cols[i * cover.words + x / 64] |= 1 << (x % 64);
                    let r = &mut cover.rows[i];
                    *r = (r.0.min(y), r.1.max(y));
                    if wt > best {
                        best = wt;
                        *l = i as u32;
                    }
                }
            }
        }
    }
}

/// The seam labels of the mosaic `render_blended` draws for these inputs: per output pixel the
/// photo with the largest feather weight (`u32::MAX` where none covers), row-major, with the
/// output's width and height. Multi-band blending switches detail at these seams.
pub fn seam_labels(
    images: &[RgbaImage],
    cams: &CameraSet,
    opts: &RenderOptions,
) -> Result<(usize, usize, Vec<u32>)> {
    let wp = Warper::new(images, cams, opts)?;
    let (w, h) = (wp.width, wp.height);
    let mut label = vec![u32::MAX; w * h];
    let mut cover = Cover::new(wp.views.len(), w);
    for (y, line) in label.chunks_mut(w).enumerate() {
        wp.label_row(y, line, &mut cover);
    }
    Ok((w, h, label))
}

/// Photo `i`'s Laplacian bands, already weighted: per level over its window, `[w·(G − ↑G'), w]` with
/// `w = G_l(seam)·G_l(valid)` (pixels with `w = 0` add nothing). `None` when it covers nothing.
fn photo_bands(
    wp: &Warper,
    label: &[u32],
    exclusion: Option<&Exclusion>,
    i: usize,
    win0: Win,
    levels: usize,
) -> Option<Vec<WinBuf<4>>> {
    let w = wp.width;
    // Level 0 over the window: colour with validity in channel 3; the seam mask separately.
    let mut p0 = WinBuf::<4>::zeros(win0);
    let mut s0 = WinBuf::<1>::zeros(win0);
    // Where this photo and the chosen one disagree (a moving thing), its colour is a hole in
    // the pyramid (filled from around it, so no frequency of it spreads), and goes back into the
    // finest band only; `raw` keeps it, `c0` the coverage the band weights use there.
    let mut raw: Vec<(usize, [f32; 3])> = Vec::new();
    let mut c0: Option<WinBuf<1>> = None;
    let mut any = false;
    for j in 0..win0.ylen {
        let y = win0.y0 + j;
        let lat = wp.row_lat(y);
        for k in 0..win0.xlen {
            let x = win0.col(k);
            let idx = j * win0.xlen + k;
            if let Some((c, _)) = wp.sample(i, wp.dir(x, lat)) {
                if exclusion.is_some_and(|e| {
                    let (gx, gy) = wp.global(x, y);
                    e.excludes(i, gx, gy)
                }) {
                    raw.push((idx, c));
                    c0.get_or_insert_with(|| WinBuf::<1>::zeros(win0)).d[idx] = [1.0];
                } else {
                    p0.d[idx] = [c[0], c[1], c[2], 1.0];
                    if let Some(c0) = c0.as_mut() {
                        c0.d[idx] = [1.0];
                    }
                    any = true;
                }
            }
            if label[y * w + x] == i as u32 {
                s0.d[idx] = [1.0];
            }
        }
    }
    if !any {
        if raw.is_empty() {
            return None;
        }
        // All of it disagrees (e.g. a photo of something else): no holes then.
        for &(idx, c) in &raw {
            p0.d[idx] = [c[0], c[1], c[2], 1.0];
        }
        raw.clear();
        c0 = None;
    }
    if let Some(c0) = c0.as_mut() {
        // Coverage before the first hole was found.
        for (c, p) in c0.d.iter_mut().zip(&p0.d) {
            if p[3] > 0.0 {
                *c = [1.0];
            }
        }
    }
    let mut gp = vec![p0];
    let mut sp = vec![s0];
    let mut cp: Vec<WinBuf<1>> = c0.into_iter().collect();
    for l in 0..levels {
        let to = gp[l].win.coarser();
        let next = gp[l].down(to);
        gp.push(next);
        let next = sp[l].down(to);
        sp.push(next);
        if let Some(next) = cp.last().map(|c| c.down(to)) {
            cp.push(next);
        }
    }
    // Band weights G_l(seam)·G_l(coverage), then normalise the colours (holes are filled below).
    let weights: Vec<Vec<f32>> = if cp.is_empty() {
        gp.iter()
            .zip(&sp)
            .map(|(g, s)| g.d.iter().zip(&s.d).map(|(g, s)| s[0] * g[3]).collect())
            .collect()
    } else {
        cp.iter()
            .zip(&sp)
            .map(|(c, s)| c.d.iter().zip(&s.d).map(|(c, s)| s[0] * c[0]).collect())
            .collect()
    };
    drop(sp);
    drop(cp);
    for g in gp.iter_mut() {
        g.normalise(1e-4);
    }
    // Fill holes coarse to fine: the coarsest by the mean colour, others from the level above.
    // Everything a window reads of the next coarser level lies inside that level's window.
    gp[levels].fill_with_mean();
    for l in (0..levels).rev() {
        let (coarse, fine) = {
            let (a, b) = gp.split_at_mut(l + 1);
            (&b[0], &mut a[l])
        };
        let fw = fine.win;
        for j in 0..fw.ylen {
            for k in 0..fw.xlen {
                let p = &mut fine.d[j * fw.xlen + k];
                if p[3] == 0.0 {
                    *p = coarse.up_at(fw.col(k), fw.y0 + j, fw.w, fw.h);
                }
            }
        }
        fine.outside = coarse.outside;
    }
    for &(idx, c) in &raw {
        gp[0].d[idx] = [c[0], c[1], c[2], 1.0];
    }
    // Weighted Laplacian bands, in place from the finest level (each reads only the next coarser).
    for l in 0..=levels {
        let (cur, rest) = gp[l..].split_first_mut()?;
        let fw = cur.win;
        for j in 0..fw.ylen {
            for k in 0..fw.xlen {
                let idx = j * fw.xlen + k;
                let wt = weights[l][idx];
                let p = &mut cur.d[idx];
                if wt <= 0.0 {
                    *p = [0.0; 4];
                    continue;
                }
                let up = match rest.first() {
                    Some(c) => c.up_at(fw.col(k), fw.y0 + j, fw.w, fw.h),
                    None => [0.0; 4],
                };
                *p = [
                    wt * (p[0] - up[0]),
                    wt * (p[1] - up[1]),
                    wt * (p[2] - up[2]),
                    wt,
                ];
            }
        }
    }
    Some(gp)
}

/// Multi-band blend (see the module doc). `levels = 0` picks them from the output height.
///
/// Each photo's pyramids cover only its window (its bounding box in the output, wrapping at ±180°,
/// grown by 2 pixels per level), not the full output: every value the full-plane algorithm would read
/// there is inside the window or known (0 for the Gaussian pyramids, the mean colour for the
/// hole-filled ones), so the result is the same. Photos are processed in parallel (a batch per
/// thread count) and added to the full-size accumulator in photo order, so the output is
/// deterministic.
#[cfg(test)]
pub(crate) fn multiband(wp: &Warper, levels: usize) -> Result<RgbaImage> {
    let (label, cover) = nearest_labels(wp);
    multiband_labelled(wp, &label, None, &cover, levels)
}

/// The nearest seam labels of `wp`'s mosaic (the photo with the largest feather weight,
/// `u32::MAX` where none covers) and every photo's coverage, rows in parallel.
pub(crate) fn nearest_labels(wp: &Warper) -> (Vec<u32>, Cover) {
    let (w, h) = (wp.width, wp.height);
    let n = wp.views.len();
    let mut label = vec![u32::MAX; w * h];
    #[cfg(all(feature = "parallel", not(target_arch = "wasm32")))]
    let cover = {
        use rayon::prelude::*;
        label
            .par_chunks_mut(w)
            .enumerate()
            .fold(
                || Cover::new(n, w),
                |mut c, (y, line)| {
                    wp.label_row(y, line, &mut c);
                    c
                },
            )
            .reduce(|| Cover::new(n, w), Cover::merge)
    };
    #[cfg(not(all(feature = "parallel", not(target_arch = "wasm32"))))]
    let cover = {
        let mut c = Cover::new(n, w);
        for (y, line) in label.chunks_mut(w).enumerate() {
            wp.label_row(y, line, &mut c);
        }
        c
    };
    (label, cover)
}

/// [`multiband`] across the seams `label` (one photo per output pixel, `u32::MAX` where none
/// covers; each pixel's photo must cover it), with the coverage `cover` of [`nearest_labels`].
/// With `exclusion` ([`crate::output::seams::optimise`]), a photo is left out wherever it
/// disagrees with the photo the seams chose, so the seams alone decide what is shown there.
pub(crate) fn multiband_labelled(
    wp: &Warper,
    label: &[u32],
    exclusion: Option<&Exclusion>,
    cover: &Cover,
    levels: usize,
) -> Result<RgbaImage> {
    let (w, h) = (wp.width, wp.height);
    let n = wp.views.len();
    let levels = if levels == 0 { auto_levels(h) } else { levels };
    // Accumulated bands: rgb·weight and weight.
    let mut acc: Vec<WinBuf<4>> = Vec::with_capacity(levels + 1);
    {
        let mut win = Win::full(w, h);
        for _ in 0..=levels {
            acc.push(WinBuf::zeros(win));
            win = Win::full(win.w.div_ceil(2), win.h.div_ceil(2));
        }
    }
    let jobs: Vec<(usize, Win)> = (0..n)
        .filter_map(|i| cover.window(i, w, h).map(|win| (i, win)))
        .collect();
    #[cfg(all(feature = "parallel", not(target_arch = "wasm32")))]
    let batch = rayon::current_num_threads().max(1);
    #[cfg(not(all(feature = "parallel", not(target_arch = "wasm32"))))]
    let batch = 1;
    for chunk in jobs.chunks(batch) {
        let run = |&(i, win): &(usize, Win)| photo_bands(wp, label, exclusion, i, win, levels);
        #[cfg(all(feature = "parallel", not(target_arch = "wasm32")))]
        let bands: Vec<Option<Vec<WinBuf<4>>>> = {
            use rayon::prelude::*;
            chunk.par_iter().map(run).collect()
        };
        #[cfg(not(all(feature = "parallel", not(target_arch = "wasm32"))))]
        let bands: Vec<Option<Vec<WinBuf<4>>>> = chunk.iter().map(run).collect();
        for b in bands.into_iter().flatten() {
            for (a, band) in acc.iter_mut().zip(&b) {
                let bw = band.win;
                for j in 0..bw.ylen {
                    let y = bw.y0 + j;
                    for k in 0..bw.xlen {
                        let v = band.d[j * bw.xlen + k];
                        if v[3] <= 0.0 {
                            continue;
                        }
                        let o = &mut a.d[y * a.win.w + bw.col(k)];
                        for c in 0..3 {
                            o[c] += v[c];
                        }
                        o[3] += v[3];
                    }
                }
            }
        }
    }
    // Normalise each band and collapse from the coarsest.
    for a in acc.iter_mut() {
        a.normalise(1e-8);
    }
    for l in (0..levels).rev() {
        let (coarse, fine) = {
            let (a, b) = acc.split_at_mut(l + 1);
            (&b[0], &mut a[l])
        };
        let (fw, fh) = (fine.win.w, fine.win.h);
        for_rows(&mut fine.d, fw, |y, line| {
            for (x, p) in line.iter_mut().enumerate() {
                let u = coarse.up_at(x, y, fw, fh);
                for k in 0..3 {
                    p[k] += u[k];
                }
            }
        });
    }
    let mut out = RgbaImage {
        width: w,
        height: h,
        data: vec![0; w * h * 4],
    };
    for (i, (p, &l)) in acc[0].d.iter().zip(label).enumerate() {
        if l != u32::MAX {
            let o = &mut out.data[i * 4..i * 4 + 4];
            for k in 0..3 {
                o[k] = (p[k] + 0.5).clamp(0.0, 255.0) as u8;
            }
            o[3] = 255;
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::output::blend::{render_blended, Blend};
    use crate::output::projection::Projection;
    use crate::output::tiled::{render_tiled, render_tiled_rgb};

    // ---- the former full-plane implementation, kept as the reference ----

    /// An f32 RGBA plane (the fourth channel is a weight).
    #[derive(Clone)]
    struct Plane4 {
        w: usize,
        h: usize,
        d: Vec<[f32; 4]>,
    }

    impl Plane4 {
        fn new(w: usize, h: usize) -> Self {
            Self {
                w,
                h,
                d: vec![[0.0; 4]; w * h],
            }
        }

        /// 5-tap binomial blur and 2× decimation; columns wrap, rows clamp.
        fn down(&self) -> Plane4 {
            const K: [f32; 5] = [1.0 / 16.0, 4.0 / 16.0, 6.0 / 16.0, 4.0 / 16.0, 1.0 / 16.0];
            let (w2, h2) = (self.w.div_ceil(2), self.h.div_ceil(2));
            // Horizontal pass at the even columns, then the vertical pass at the even rows.
            let mut tmp = Plane4::new(w2, self.h);
            for y in 0..self.h {
                let row = &self.d[y * self.w..(y + 1) * self.w];
                for x in 0..w2 {
                    let mut a = [0.0f32; 4];
                    for (t, k) in K.iter().enumerate() {
                        let xs = (2 * x + self.w + t - 2) % self.w;
                        for c in 0..4 {
                            a[c] += k * row[xs][c];
                        }
                    }
                    tmp.d[y * w2 + x] = a;
                }
            }
            let mut out = Plane4::new(w2, h2);
            for y in 0..h2 {
                for x in 0..w2 {
                    let mut a = [0.0f32; 4];
                    for (t, k) in K.iter().enumerate() {
                        let ys = (2 * y + t).saturating_sub(2).min(self.h - 1);
                        for c in 0..4 {
                            a[c] += k * tmp.d[ys * w2 + x][c];
                        }
                    }
                    out.d[y * w2 + x] = a;
                }
            }
            out
        }

        /// Bilinear value of this (coarser) plane at the centre of pixel `(x, y)` of a `w × h` plane.
        #[inline]
        fn up_at(&self, x: usize, y: usize, w: usize, h: usize) -> [f32; 4] {
            let xc = (x as f32 + 0.5) * self.w as f32 / w as f32 - 0.5;
            let yc =
                ((y as f32 + 0.5) * self.h as f32 / h as f32 - 0.5).clamp(0.0, (self.h - 1) as f32);
            let x0f = xc.floor();
            let fx = xc - x0f;
            let x0 = (x0f as isize).rem_euclid(self.w as isize) as usize;
            let x1 = (x0 + 1) % self.w;
            let y0 = (yc as usize).min(self.h - 1);
            let y1 = (y0 + 1).min(self.h - 1);
            let fy = yc - y0 as f32;
            let p = |xx: usize, yy: usize| self.d[yy * self.w + xx];
            let (a, b, c, d) = (p(x0, y0), p(x1, y0), p(x0, y1), p(x1, y1));
            let mut o = [0.0; 4];
            for k in 0..4 {
                let top = a[k] + fx * (b[k] - a[k]);
                let bot = c[k] + fx * (d[k] - c[k]);
                o[k] = top + fy * (bot - top);
            }
            o
        }
    }

    /// The full-plane multi-band blend the windowed [`multiband`] must equal (the former code).
    fn multiband_reference(wp: &Warper, levels: usize) -> Result<RgbaImage> {
        let (w, h) = (wp.width, wp.height);
        let n = wp.views.len();
        let levels = if levels == 0 { auto_levels(h) } else { levels };
        // Seam labels: the photo with the largest feather weight (u32::MAX where none covers).
        let mut label = vec![u32::MAX; w * h];
        for_rows(&mut label, w, |y, line| {
            let lat = wp.row_lat(y);
            for (x, l) in line.iter_mut().enumerate() {
                let d = wp.dir(x, lat);
                let mut best = 0.0f32;
                for i in 0..n {
                    if let Some((_, wt)) = wp.sample(i, d) {
                        if wt > best {
                            best = wt;
                            *l = i as u32;
                        }
                    }
                }
            }
        });
        // Accumulated bands: rgb·weight and weight.
        let mut acc: Vec<Plane4> = Vec::with_capacity(levels + 1);
        {
            let (mut lw, mut lh) = (w, h);
            for _ in 0..=levels {
                acc.push(Plane4::new(lw, lh));
                lw = lw.div_ceil(2);
                lh = lh.div_ceil(2);
            }
        }
        for i in 0..n {
            // Level 0: premultiplied colour with validity in channel 3; the seam mask separately.
            let mut p0 = Plane4::new(w, h);
            for_rows(&mut p0.d, w, |y, line| {
                let lat = wp.row_lat(y);
                for (x, px) in line.iter_mut().enumerate() {
                    if let Some((c, _)) = wp.sample(i, wp.dir(x, lat)) {
                        *px = [c[0], c[1], c[2], 1.0];
                    }
                }
            });
            if !p0.d.iter().any(|p| p[3] > 0.0) {
                continue;
            }
            let mut s0 = Plane4::new(w, h);
            for (s, &l) in s0.d.iter_mut().zip(&label) {
                if l == i as u32 {
                    s[0] = 1.0;
                }
            }
            let mut gp = vec![p0];
            let mut sp = vec![s0];
            for l in 0..levels {
                let next = gp[l].down();
                gp.push(next);
                let next = sp[l].down();
                sp.push(next);
            }
            // Band weights G_l(seam)·G_l(valid), then normalise the colours (holes stay at weight 0).
            let weights: Vec<Vec<f32>> = (0..=levels)
                .map(|l| {
                    gp[l]
                        .d
                        .iter()
                        .zip(&sp[l].d)
                        .map(|(g, s)| s[0] * g[3])
                        .collect()
                })
                .collect();
            for g in gp.iter_mut() {
                for p in g.d.iter_mut() {
                    if p[3] > 1e-4 {
                        let inv = 1.0 / p[3];
                        *p = [p[0] * inv, p[1] * inv, p[2] * inv, 1.0];
                    } else {
                        *p = [0.0; 4];
                    }
                }
            }
            // Fill holes coarse to fine: the coarsest by the mean colour, others from the level above.
            fill_holes_with_mean(&mut gp[levels].d);
            for l in (0..levels).rev() {
                let (coarse, fine) = {
                    let (a, b) = gp.split_at_mut(l + 1);
                    (&b[0], &mut a[l])
                };
                let (fw, fh) = (fine.w, fine.h);
                for y in 0..fh {
                    for x in 0..fw {
                        if fine.d[y * fw + x][3] == 0.0 {
                            fine.d[y * fw + x] = coarse.up_at(x, y, fw, fh);
                        }
                    }
                }
            }
            // Laplacian bands into the accumulator.
            for l in 0..=levels {
                let (lw, lh) = (gp[l].w, gp[l].h);
                let a = &mut acc[l];
                for y in 0..lh {
                    for x in 0..lw {
                        let wt = weights[l][y * lw + x];
                        if wt <= 0.0 {
                            continue;
                        }
                        let g = gp[l].d[y * lw + x];
                        let up = if l < levels {
                            gp[l + 1].up_at(x, y, lw, lh)
                        } else {
                            [0.0; 4]
                        };
                        let o = &mut a.d[y * lw + x];
                        for k in 0..3 {
                            o[k] += wt * (g[k] - up[k]);
                        }
                        o[3] += wt;
                    }
                }
            }
        }
        // Normalise each band and collapse from the coarsest.
        for a in acc.iter_mut() {
            for p in a.d.iter_mut() {
                if p[3] > 1e-8 {
                    let inv = 1.0 / p[3];
                    *p = [p[0] * inv, p[1] * inv, p[2] * inv, 1.0];
                } else {
                    *p = [0.0; 4];
                }
            }
        }
        for l in (0..levels).rev() {
            let (coarse, fine) = {
                let (a, b) = acc.split_at_mut(l + 1);
                (&b[0], &mut a[l])
            };
            let (fw, fh) = (fine.w, fine.h);
            for y in 0..fh {
                for x in 0..fw {
                    let u = coarse.up_at(x, y, fw, fh);
                    let p = &mut fine.d[y * fw + x];
                    for k in 0..3 {
                        p[k] += u[k];
                    }
                }
            }
        }
        let mut out = RgbaImage {
            width: w,
            height: h,
            data: vec![0; w * h * 4],
        };
        for (i, (p, &l)) in acc[0].d.iter().zip(&label).enumerate() {
            if l != u32::MAX {
                let o = &mut out.data[i * 4..i * 4 + 4];
                for k in 0..3 {
                    o[k] = (p[k] + 0.5).clamp(0.0, 255.0) as u8;
                }
                o[3] = 255;
            }
        }
        Ok(out)
    }
    use crate::cameras::CameraEntry;
    use crate::geometry::camera::Intrinsics;
    use crate::geometry::rotation::from_yaw_pitch_roll;
    use crate::synth::{render_view, Scene};

    /// A flat grey world, so the only change across the seam is the exposure step.
    struct Grey;
    impl Scene for Grey {
        fn color(&self, d: glam::DVec3) -> [f32; 3] {
            let _ = d;
            [160.0, 160.0, 160.0]
        }
    }

    fn two_exposures(scene: &dyn Scene) -> (Vec<RgbaImage>, CameraSet) {
        let (w, h) = (96, 72);
        let k = Intrinsics::from_hfov(60.0, w, h).unwrap();
        let qs = [
            from_yaw_pitch_roll(0.0, 0.0, 0.0),
            from_yaw_pitch_roll(40f64.to_radians(), 0.0, 0.0),
        ];
        let mut images: Vec<RgbaImage> = qs
            .iter()
            .map(|&q| render_view(scene, q, &k, w, h, 1))
            .collect();
        // The second photo is exposed 0.6×.
        for p in images[1].data.chunks_exact_mut(4) {
            for c in &mut p[..3] {
                *c = (*c as f32 * 0.6).round() as u8;
            }
        }
        let entries = qs
            .iter()
            .enumerate()
            .map(|(i, &q)| CameraEntry::new(format!("{i}.png"), w, h, q))
            .collect();
        let cams = CameraSet::new(k, entries);
        (images, cams)
    }

    /// Luminance along the horizon (mean of the 9 rows about it) over longitudes [lo, hi] degrees.
    fn horizon(img: &RgbaImage, lo: f64, hi: f64) -> Vec<f32> {
        let w = img.width;
        let rows = img.height / 2 - 4..img.height / 2 + 5;
        (0..w)
            .filter(|&x| {
                let lon = ((x as f64 + 0.5) / w as f64 - 0.5) * 360.0;
                lon >= lo && lon <= hi
            })
            .map(|x| {
                rows.clone()
                    .map(|y| {
                        let p = &img.data[(y * w + x) * 4..][..4];
                        assert_eq!(p[3], 255);
                        (p[0] as f32 + p[1] as f32 + p[2] as f32) / 3.0
                    })
                    .sum::<f32>()
                    / 9.0
            })
            .collect()
    }

    #[test]
    fn multiband_seam_is_smoother_than_feather() {
        let (images, cams) = two_exposures(&Grey);
        let opts = RenderOptions {
            width: 360,
            projection: Projection::Equirectangular,
        };
        let fe = render_blended(&images, &cams, &opts, Blend::Feather).unwrap();
        let mb = render_blended(&images, &cams, &opts, Blend::MultiBand).unwrap();
        // Across the seam region (the overlap is lon 10°..30°), with wide margins: multi-band
        // spreads the exposure step's low frequencies beyond the overlap, feather cannot.
        let stats = |img: &RgbaImage| {
            let l = horizon(img, -20.0, 60.0);
            let g: Vec<f32> = l.windows(2).map(|p| p[1] - p[0]).collect();
            let max_g = g.iter().fold(0.0f32, |m, v| m.max(v.abs()));
            let kink = g.windows(2).fold(0.0f32, |m, p| m.max((p[1] - p[0]).abs()));
            (max_g, kink, l[0] - l[l.len() - 1])
        };
        let (gf, kf, stepf) = stats(&fe);
        let (gm, km, stepm) = stats(&mb);
        eprintln!(
            "F {:?}\nM {:?}",
            horizon(&fe, 0.0, 40.0),
            horizon(&mb, 0.0, 40.0)
        );
        eprintln!("feather: max |∂L| {gf:.2}, max |∂²L| {kf:.2}, step {stepf:.1}");
        eprintln!("multiband: max |∂L| {gm:.2}, max |∂²L| {km:.2}, step {stepm:.1}");
        assert!((stepf - stepm).abs() < 3.0, "both reach the two exposures");
        assert!(
            gm < 0.85 * gf,
            "max gradient: multiband {gm} vs feather {gf}"
        );
        assert!(km < kf, "gradient kink: multiband {km} vs feather {kf}");
    }

    #[test]
    fn tiled_render_matches_the_full_render_and_multiband_wraps() {
        let scene = crate::synth::ProceduralScene { seed: 4 };
        let grid = crate::graph::grid::Grid::parse("0:6").unwrap();
        let o = crate::synth::SynthOptions {
            width: 64,
            height: 48,
            hfov_deg: 80.0,
            supersample: 1,
            ..Default::default()
        };
        let set = crate::synth::synth_set(&scene, &grid, &o).unwrap();
        let opts = RenderOptions {
            width: 200,
            projection: Projection::Equirectangular,
        };
        let full = crate::output::feather::render(&set.images, &set.truth, &opts).unwrap();
        let mut tiled = vec![0u8; full.data.len()];
        let mut calls = 0;
        let (w, h) = render_tiled(&set.images, &set.truth, &opts, 7, &mut |y0, band| {
            tiled[y0 * 200 * 4..][..band.len()].copy_from_slice(band);
            calls += 1;
            Ok(())
        })
        .unwrap();
        assert_eq!((w, h, calls), (200, 100, 15));
        assert!(tiled == full.data);
        let m = render_tiled_rgb(&set.images, &set.truth, &opts, 16).unwrap();
        assert!(m.rows.0 > 0 && m.rows.1 < 100 && m.rows.0 < m.rows.1);
        // Multi-band: no seam at ±180° (the first and last columns continue each other).
        let mb = render_blended(&set.images, &set.truth, &opts, Blend::MultiBand).unwrap();
        let y = 50;
        let px = |x: usize| mb.data[(y * 200 + x) * 4] as i32;
        let wrap = (px(0) - px(199)).abs();
        let inner: i32 = (1..199).map(|x| (px(x) - px(x - 1)).abs()).max().unwrap();
        assert!(
            wrap <= inner,
            "wrap step {wrap} vs largest inner step {inner}"
        );
        let err = full
            .data
            .iter()
            .zip(&mb.data)
            .map(|(a, b)| (*a as f64 - *b as f64).abs())
            .sum::<f64>()
            / full.data.len() as f64;
        assert!(
            err < 6.0,
            "multiband differs from feather by {err} on exact cameras"
        );
    }

    /// The windowed multi-band blend equals the former full-plane one (up to the rounding of the
    /// coarsest level's mean colour): a ring that wraps at ±180°, a zenith photo (windows that are
    /// the full width and reach the top row), odd level widths, the cylindrical projection.
    #[test]
    fn windowed_multiband_equals_the_full_plane_reference() {
        let scene = crate::synth::ProceduralScene { seed: 9 };
        let grid = crate::graph::grid::Grid::parse("0:6:15,55:4,90:1").unwrap();
        let o = crate::synth::SynthOptions {
            width: 64,
            height: 48,
            hfov_deg: 80.0,
            supersample: 1,
            ..Default::default()
        };
        let set = crate::synth::synth_set(&scene, &grid, &o).unwrap();
        for (width, projection) in [
            (200, Projection::Equirectangular),
            (203, Projection::Equirectangular),
            (150, Projection::Cylindrical),
        ] {
            let opts = RenderOptions { width, projection };
            let wp = Warper::new(&set.images, &set.init, &opts).unwrap();
            // The windows are what is being tested: partial ones, one across ±180°, a full-width one.
            let (w, h) = (wp.width, wp.height);
            let mut label = vec![u32::MAX; w * h];
            let mut cover = Cover::new(wp.views.len(), w);
            for (y, line) in label.chunks_mut(w).enumerate() {
                wp.label_row(y, line, &mut cover);
            }
            let wins: Vec<Win> = (0..wp.views.len())
                .filter_map(|i| cover.window(i, w, h))
                .collect();
            assert_eq!(wins.len(), wp.views.len());
            assert!(wins.iter().any(|v| v.xlen < w / 2 && v.ylen < h / 2));
            assert!(wins.iter().any(|v| v.xlen < w && v.x0 + v.xlen > w));
            assert!(wins.iter().any(|v| v.xlen == w && v.y0 == 0));
            for levels in [0, 2] {
                let new = multiband(&wp, levels).unwrap();
                let old = multiband_reference(&wp, levels).unwrap();
                assert_eq!((new.width, new.height), (old.width, old.height));
                let diff: Vec<i32> = new
                    .data
                    .iter()
                    .zip(&old.data)
                    .map(|(a, b)| (*a as i32 - *b as i32).abs())
                    .collect();
                let max = diff.iter().copied().max().unwrap();
                let n = diff.iter().filter(|&&d| d > 0).count();
                eprintln!("{width} {projection:?} levels {levels}: {n} bytes differ, max {max}");
                assert!(max <= 1 && n * 1000 <= diff.len(), "{n} differ, max {max}");
            }
        }
        let (images, cams) = two_exposures(&Grey);
        let opts = RenderOptions {
            width: 360,
            projection: Projection::Equirectangular,
        };
        let wp = Warper::new(&images, &cams, &opts).unwrap();
        assert!(multiband(&wp, 0).unwrap() == multiband_reference(&wp, 0).unwrap());
    }
}
